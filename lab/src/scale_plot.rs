//! `laei scale`'s report: the markdown table of every N and the figures of the metrics against N
//! (SVG and PNG of one drawing, with the captions and the values).

use crate::scale_report::Row;
use anyhow::Result;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

const COLORS: [(RGBColor, &str); 5] = [
    (RGBColor(31, 119, 180), "blue"),
    (RGBColor(255, 127, 14), "orange"),
    (RGBColor(44, 160, 44), "green"),
    (RGBColor(214, 39, 40), "red"),
    (RGBColor(148, 103, 189), "purple"),
];

fn err<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow::anyhow!("{e}")
}

fn ms(r: &Row, kind: &str, q: &str) -> Option<f64> {
    r.supervisor[kind][q].as_f64().map(|us| us / 1e3)
}

fn usage(r: &Row, kind: &str) -> (f64, f64) {
    r.usage
        .get(kind)
        .map_or((0.0, 0.0), |u| (u.cpu_pct_sum, u.peak_rss_mb_sum))
}

fn f(x: Option<f64>, p: usize) -> String {
    x.filter(|v| v.is_finite())
        .map_or("-".into(), |v| format!("{v:.p$}"))
}

/// The summary table, one column per N.
pub fn markdown(rows: &[Row], command: &str) -> String {
    let mut s = format!("# laei scale\n\n`{command}`\n\n| metric |");
    for r in rows {
        s.push_str(&format!(" N = {} |", r.uavs));
    }
    s.push_str("\n| --- |");
    for _ in rows {
        s.push_str(" ---: |");
    }
    s.push('\n');
    let mut line = |name: &str, cell: &dyn Fn(&Row) -> String| {
        s.push_str(&format!("| {name} |"));
        for r in rows {
            s.push_str(&format!(" {} |", cell(r)));
        }
        s.push('\n');
    };
    line("arena side (units) / obstacles", &|r| {
        format!("{:.2} / {}", r.arena_side, r.obstacles)
    });
    line("mission ok", &|r| {
        (if r.ok { "yes" } else { "**no**" }).into()
    });
    line("survivors at goal", &|r| {
        format!("{}/{}", r.reached, r.survivors)
    });
    line("completion (s from first take-off)", &|r| {
        f(r.completion_s, 1)
    });
    line("wall time of the run (s)", &|r| format!("{:.0}", r.wall_s));
    line("collisions", &|r| r.collisions.to_string());
    line("min separation (m)", &|r| f(r.min_separation_m, 2));
    line(
        "killed UAV (at s)",
        &|r| match (r.killed_uav, r.kill_at_s) {
            (Some(id), Some(at)) => format!("{id} ({at:.1})"),
            _ => "-".into(),
        },
    );
    line("kill → failure detected (s)", &|r| {
        f(r.kill_to_detect_s, 2)
    });
    line("kill → recovery sent (s)", &|r| {
        f(r.kill_to_recovery_s, 2)
    });
    line("recovery compute (ms)", &|r| f(r.recovery_compute_ms, 2));
    for (kind, name) in [
        ("tick", "supervisor tick compute"),
        ("round", "supervisor round (tick + journal + sends)"),
        ("message", "one swarm message"),
        ("admin", "one admin request in the loop"),
    ] {
        line(&format!("{name} median / p99 / max (ms)"), &|r| {
            format!(
                "{} / {} / {}",
                f(ms(r, kind, "median_us"), 3),
                f(ms(r, kind, "p99_us"), 3),
                f(ms(r, kind, "max_us"), 1)
            )
        });
    }
    line("tick period p99 / max (ms, 20 nominal)", &|r| {
        format!(
            "{} / {}",
            f(ms(r, "tick_period", "p99_us"), 1),
            f(ms(r, "tick_period", "max_us"), 1)
        )
    });
    line("swarm messages handled by the primary", &|r| {
        r.supervisor["message"]["count"]
            .as_u64()
            .map_or("-".into(), |c| c.to_string())
    });
    line("console GET /status median / p99 / max (ms)", &|r| {
        let c = &r.console_api;
        format!("{:.2} / {:.2} / {:.1}", c.median_ms, c.p99_ms, c.max_ms)
    });
    line("console probes (failed)", &|r| {
        format!("{} ({})", r.console_api.count, r.console_api.failures)
    });
    line("`laei fleet status` median / max (ms)", &|r| {
        let c = &r.console_cli;
        format!("{} / {}", f(Some(c.median_ms), 0), f(Some(c.max_ms), 0))
    });
    for (kind, name) in [
        ("mothership-primary", "primary mothership"),
        ("mothership-backup", "backup mothership"),
        ("mock-px4", "mock PX4 (all vehicles)"),
        ("demo", "demo (relay + watcher)"),
    ] {
        line(&format!("{name} CPU % / peak RSS (MB)"), &|r| {
            let (c, m) = usage(r, kind);
            format!("{c:.1} / {m:.1}")
        });
    }
    line("bridges CPU % sum / per bridge (mean)", &|r| {
        r.usage.get("bridge").map_or("-".into(), |u| {
            format!(
                "{:.0} / {:.1}",
                u.cpu_pct_sum,
                u.cpu_pct_sum / u.processes.max(1) as f64
            )
        })
    });
    line("bridges peak RSS sum / per bridge max (MB)", &|r| {
        r.usage.get("bridge").map_or("-".into(), |u| {
            format!("{:.0} / {:.1}", u.peak_rss_mb_sum, u.peak_rss_mb_max)
        })
    });
    line("all processes' RSS at once, peak (MB)", &|r| {
        format!("{:.0}", r.peak_total_rss_mb)
    });
    line(
        "swarm relay: datagrams the kernel dropped (relay behind)",
        &|r| r.relay_kernel_drops.map_or("-".into(), |d| d.to_string()),
    );
    line("load average before the run (1 min)", &|r| {
        f(r.load_avg_1m_before, 2)
    });
    s.push_str(
        "\nCPU % is of one core over each process's life (the machine has the cores in \
         summary.json); RSS is VmHWM.\n",
    );
    s
}

/// One series: its name and (N, value) points.
type Series = (String, Vec<(f64, f64)>);

struct Panel {
    title: String,
    unit: String,
    series: Vec<Series>,
}

const W: u32 = 520;
const H: u32 = 380;
const MARGIN: i32 = 14;
const TOP: i32 = 56;
const BOTTOM: i32 = 30;

fn bounds(p: &Panel) -> (f64, f64) {
    let xmax = p
        .series
        .iter()
        .flat_map(|s| s.1.iter().map(|q| q.0))
        .fold(1.0, f64::max)
        * 1.08;
    let ymax = p
        .series
        .iter()
        .flat_map(|s| s.1.iter().map(|q| q.1))
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max)
        .max(1e-6)
        * 1.15;
    (xmax, ymax)
}

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, panels: &[Panel]) -> Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let areas = root.split_evenly((1, panels.len()));
    for (p, area) in panels.iter().zip(&areas) {
        let (xmax, ymax) = bounds(p);
        let mut chart = ChartBuilder::on(area)
            .margin(MARGIN)
            .margin_top(TOP)
            .margin_bottom(BOTTOM)
            .build_cartesian_2d(0.0..xmax, 0.0..ymax)
            .map_err(err)?;
        let grey = RGBColor(120, 120, 120);
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(0.0, ymax), (0.0, 0.0), (xmax, 0.0)],
                grey.stroke_width(2),
            )))
            .map_err(err)?;
        for (i, (_, pts)) in p.series.iter().enumerate() {
            let c = COLORS[i % COLORS.len()].0;
            let pts: Vec<(f64, f64)> = pts.iter().copied().filter(|q| q.1.is_finite()).collect();
            // A line needs two points: a series with one N (a `--quick` run) or none is drawn by
            // its markers alone (an empty polyline makes resvg warn, once per series).
            if pts.len() >= 2 {
                chart
                    .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))
                    .map_err(err)?;
            }
            chart
                .draw_series(pts.iter().map(|q| Circle::new(*q, 4, c.filled())))
                .map_err(err)?;
        }
    }
    Ok(())
}

/// The captions and every point's value, at the pixels where `draw` puts them.
fn labels(panels: &[Panel]) -> Vec<(i32, i32, String)> {
    let mut out = Vec::new();
    for (k, p) in panels.iter().enumerate() {
        let x0 = k as i32 * W as i32;
        let (xmax, ymax) = bounds(p);
        out.push((x0 + MARGIN, 20, p.title.clone()));
        let names: Vec<String> = p
            .series
            .iter()
            .enumerate()
            .map(|(i, s)| format!("{} ({})", s.0, COLORS[i % COLORS.len()].1))
            .collect();
        out.push((x0 + MARGIN, 40, names.join(", ")));
        let (pw, ph) = (
            f64::from(W as i32 - 2 * MARGIN),
            f64::from(H as i32 - TOP - BOTTOM),
        );
        let px = |x: f64, y: f64| {
            (
                x0 + MARGIN + (x / xmax * pw) as i32,
                TOP + ((1.0 - y / ymax) * ph) as i32,
            )
        };
        for (_, pts) in &p.series {
            for &(x, y) in pts.iter().filter(|q| q.1.is_finite()) {
                let (a, b) = px(x, y);
                out.push((a + 6, b - 6, format!("{y:.3} {}", p.unit)));
            }
        }
        let mut xs: Vec<f64> = p
            .series
            .iter()
            .flat_map(|s| s.1.iter().map(|q| q.0))
            .collect();
        xs.sort_by(f64::total_cmp);
        xs.dedup();
        for x in xs {
            let (a, _) = px(x, 0.0);
            out.push((a - 14, H as i32 - 8, format!("N = {x:.0}")));
        }
    }
    out
}

fn figure(stem: &Path, panels: &[Panel]) -> Result<()> {
    let size = (W * panels.len() as u32, H);
    crate::eval_plot::both(stem, size, &labels(panels), 13, &|r| draw(r, panels))
}

fn series(name: &str, rows: &[Row], y: &dyn Fn(&Row) -> Option<f64>) -> Series {
    (
        name.to_string(),
        rows.iter()
            .filter_map(|r| Some((r.uavs as f64, y(r)?)))
            .collect(),
    )
}

/// `OUT/scale-responsiveness`, `scale-resources` and `scale-mission` (.png and .svg).
pub fn figures(out: &Path, rows: &[Row]) -> Result<()> {
    let resp = [
        Panel {
            title: "supervisor, ms per round vs N UAVs".into(),
            unit: "ms".into(),
            series: vec![
                series("round p99 (tick, journal, sends)", rows, &|r| {
                    ms(r, "round", "p99_us")
                }),
                series("tick compute p99", rows, &|r| ms(r, "tick", "p99_us")),
                series("admin request p99", rows, &|r| ms(r, "admin", "p99_us")),
            ],
        },
        Panel {
            title: "console GET /status, ms vs N UAVs".into(),
            unit: "ms".into(),
            series: vec![
                series("median", rows, &|r| Some(r.console_api.median_ms)),
                series("p99", rows, &|r| Some(r.console_api.p99_ms)),
            ],
        },
    ];
    figure(&out.join("scale-responsiveness"), &resp)?;
    let res = [
        Panel {
            title: "CPU, % of one core vs N UAVs".into(),
            unit: "%".into(),
            series: vec![
                series("bridges (sum)", rows, &|r| Some(usage(r, "bridge").0)),
                series("mock PX4", rows, &|r| Some(usage(r, "mock-px4").0)),
                series("primary mothership", rows, &|r| {
                    Some(usage(r, "mothership-primary").0)
                }),
                series("relay + demo", rows, &|r| Some(usage(r, "demo").0)),
            ],
        },
        Panel {
            title: "peak RSS, MB vs N UAVs".into(),
            unit: "MB".into(),
            series: vec![
                series("bridges (sum)", rows, &|r| Some(usage(r, "bridge").1)),
                series("mock PX4", rows, &|r| Some(usage(r, "mock-px4").1)),
                series("primary mothership", rows, &|r| {
                    Some(usage(r, "mothership-primary").1)
                }),
            ],
        },
    ];
    figure(&out.join("scale-resources"), &res)?;
    let mission = [
        Panel {
            title: "mission completion, s from first take-off vs N".into(),
            unit: "s".into(),
            series: vec![series("last survivor at goal", rows, &|r| r.completion_s)],
        },
        Panel {
            title: "one UAV killed: s after the kill vs N".into(),
            unit: "s".into(),
            series: vec![
                series("failure detected", rows, &|r| r.kill_to_detect_s),
                series("recovery sent", rows, &|r| r.kill_to_recovery_s),
            ],
        },
    ];
    figure(&out.join("scale-mission"), &mission)
}
