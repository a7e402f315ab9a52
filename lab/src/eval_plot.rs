//! `laei eval`'s figures: a trajectory panel per method (the paper's Fig. 5–10 side by side), the
//! coverage before/after panel of the failure case (the paper's Fig. 4) and the training reward
//! curves. Each is drawn once as SVG; the PNG is that SVG rasterized.

use anyhow::{Context, Result};
use laei_sim::episode::{Episode, Scenario};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

pub(crate) const COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

pub(crate) fn err<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow::anyhow!("{e}")
}

fn disc(c: [f64; 2], r: f64) -> Vec<(f64, f64)> {
    (0..=48)
        .map(|k| {
            let a = std::f64::consts::TAU * f64::from(k) / 48.0;
            (c[0] + r * a.cos(), c[1] + r * a.sin())
        })
        .collect()
}

/// A caption at a pixel position, written into the SVG as a text element (and so into the PNG,
/// which is the SVG rasterized: `src/figure.rs`).
pub(crate) type Label = (i32, i32, String);

/// Writes `stem.svg` of `draw` with `labels` (at `font_size` px), and `stem.png`, the same picture.
pub(crate) fn both(
    stem: &Path,
    size: (u32, u32),
    labels: &[Label],
    font_size: u32,
    draw: &dyn Fn(&DrawingArea<SVGBackend<'_>, Shift>) -> Result<()>,
) -> Result<()> {
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, size).into_drawing_area();
        draw(&root)?;
        root.present().map_err(err)?;
    }
    let text = crate::figure::with_labels(&text, labels, font_size);
    let svg = stem.with_extension("svg");
    std::fs::write(&svg, &text).with_context(|| format!("write {}", svg.display()))?;
    crate::figure::write_png(&text, &stem.with_extension("png"))
}

pub(crate) type Chart<'a, DB> = ChartContext<
    'a,
    DB,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// A chart over `b` with room above for the SVG caption, framed.
fn map_chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    b: [f64; 4],
) -> Result<Chart<'a, DB>> {
    let mut chart = ChartBuilder::on(area)
        .margin(10)
        .margin_top(28)
        .build_cartesian_2d(b[0]..b[2], b[1]..b[3])
        .map_err(err)?;
    frame(&mut chart, b)?;
    Ok(chart)
}

pub(crate) fn frame<DB: DrawingBackend>(chart: &mut Chart<'_, DB>, b: [f64; 4]) -> Result<()> {
    chart
        .draw_series(std::iter::once(PathElement::new(
            vec![
                (b[0], b[1]),
                (b[2], b[1]),
                (b[2], b[3]),
                (b[0], b[3]),
                (b[0], b[1]),
            ],
            RGBColor(120, 120, 120),
        )))
        .map_err(err)?;
    Ok(())
}

fn map_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    scn: &Scenario,
    ep: &Episode,
) -> Result<()> {
    let mut chart = map_chart(area, scn.bounds())?;
    for o in scn.obstacles() {
        chart
            .draw_series(std::iter::once(Polygon::new(
                disc([o.center.x, o.center.y], o.radius),
                RGBColor(150, 150, 150).filled(),
            )))
            .map_err(err)?;
    }
    for (i, t) in ep.tracks.iter().enumerate() {
        let c = COLORS[i % COLORS.len()];
        chart
            .draw_series(LineSeries::new(
                t.positions.iter().map(|p| (p[0], p[1])),
                c.stroke_width(2),
            ))
            .map_err(err)?;
        if let Some(s) = t.positions.first() {
            chart
                .draw_series(std::iter::once(Circle::new((s[0], s[1]), 4, c.filled())))
                .map_err(err)?;
        }
        if t.goal[0].is_finite() {
            chart
                .draw_series(std::iter::once(Cross::new(
                    (t.goal[0], t.goal[1]),
                    6,
                    c.stroke_width(2),
                )))
                .map_err(err)?;
        }
        if t.failed_at.is_some()
            && let Some(p) = t.positions.last()
        {
            chart
                .draw_series(std::iter::once(TriangleMarker::new(
                    (p[0], p[1]),
                    8,
                    BLACK.filled(),
                )))
                .map_err(err)?;
        }
    }
    Ok(())
}

fn panels<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    scn: &Scenario,
    episodes: &[&Episode],
) -> Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let areas = root.split_evenly((rows_of(episodes.len()), COLS));
    for (area, ep) in areas.iter().zip(episodes) {
        map_panel(area, scn, ep)?;
    }
    Ok(())
}

const COLS: usize = 3;
const PANEL: u32 = 420;

fn rows_of(n: usize) -> usize {
    n.div_ceil(COLS).max(1)
}

/// One map per method, three per row.
pub fn trajectories(stem: &Path, scn: &Scenario, episodes: &[&Episode]) -> Result<()> {
    let rows = rows_of(episodes.len()) as u32;
    let labels: Vec<Label> = episodes
        .iter()
        .enumerate()
        .map(|(k, ep)| {
            (
                (k % COLS) as i32 * PANEL as i32 + 12,
                (k / COLS) as i32 * PANEL as i32 + 20,
                format!(
                    "{}: {} steps{}, {} collisions, coverage {:.2}",
                    ep.method,
                    ep.steps,
                    if ep.completed { "" } else { " (not completed)" },
                    ep.collisions(),
                    ep.coverage
                ),
            )
        })
        .collect();
    both(
        stem,
        (PANEL * COLS as u32, PANEL * rows),
        &labels,
        15,
        &|r| panels(r, scn, episodes),
    )
    .with_context(|| format!("draw {}", stem.display()))
}

/// The failure case's goals before and after the recovery, with their sensing discs.
#[derive(Debug, Clone)]
pub struct CoveragePanel {
    pub bounds: [f64; 4],
    pub r: f64,
    pub failed_goal: Option<[f64; 2]>,
    pub before: Vec<[f64; 2]>,
    pub after: Vec<[f64; 2]>,
    pub coverage_before: f64,
    pub coverage_after: f64,
}

fn coverage_draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    p: &CoveragePanel,
) -> Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let halves = root.split_evenly((1, 2));
    for (k, area) in halves.iter().enumerate() {
        let goals = if k == 0 { &p.before } else { &p.after };
        let mut chart = map_chart(area, p.bounds)?;
        if let Some(f) = p.failed_goal {
            chart
                .draw_series(std::iter::once(Polygon::new(
                    disc(f, p.r),
                    RGBColor(214, 39, 40).mix(0.12).filled(),
                )))
                .map_err(err)?;
            chart
                .draw_series(std::iter::once(Cross::new(
                    (f[0], f[1]),
                    7,
                    RED.stroke_width(2),
                )))
                .map_err(err)?;
        }
        for (i, g) in goals.iter().enumerate() {
            let c = COLORS[i % COLORS.len()];
            chart
                .draw_series(std::iter::once(Polygon::new(
                    disc(*g, p.r),
                    c.mix(0.25).filled(),
                )))
                .map_err(err)?;
            chart
                .draw_series(std::iter::once(Circle::new((g[0], g[1]), 4, c.filled())))
                .map_err(err)?;
        }
    }
    Ok(())
}

pub fn coverage(stem: &Path, p: &CoveragePanel) -> Result<()> {
    let labels = [
        (
            12,
            20,
            format!(
                "before: the surviving goals cover {:.2} % (the lost one in red)",
                100.0 * p.coverage_before
            ),
        ),
        (
            512,
            20,
            format!("after the recovery: {:.2} %", 100.0 * p.coverage_after),
        ),
    ];
    both(stem, (1000, 500), &labels, 15, &|r| coverage_draw(r, p))
        .with_context(|| format!("draw {}", stem.display()))
}

/// A model's reward curve: (environment steps, mean episode reward, success rate).
pub type Curve = (String, Vec<(f64, f64, f64)>);

/// Reads `reward_curve.csv` (`iteration, env_steps, mean_episode_reward, success_rate`).
pub fn read_curve(name: &str, path: &Path) -> Result<Curve> {
    let text = std::fs::read_to_string(path).with_context(|| format!("read {}", path.display()))?;
    let mut pts = Vec::new();
    for (n, line) in text.lines().enumerate().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let num = |k: usize| -> Result<f64> {
            f.get(k)
                .and_then(|s| s.trim().parse::<f64>().ok())
                .with_context(|| format!("{}: line {}: bad field {k}", path.display(), n + 1))
        };
        pts.push((num(1)?, num(2)?, num(3)?));
    }
    Ok((name.to_string(), pts))
}

fn curves_draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, curves: &[Curve]) -> Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let halves = root.split_evenly((1, 2));
    let xmax = curves
        .iter()
        .flat_map(|c| c.1.iter().map(|p| p.0))
        .fold(1.0, f64::max);
    for (k, area) in halves.iter().enumerate() {
        let (lo, hi) = if k == 0 {
            let ys = curves.iter().flat_map(|c| c.1.iter().map(|p| p.1));
            let (lo, hi) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| {
                (a.min(y), b.max(y))
            });
            (lo.min(0.0), hi.max(1.0))
        } else {
            (0.0, 1.0)
        };
        let mut chart = ChartBuilder::on(area)
            .margin(12)
            .margin_top(28)
            .build_cartesian_2d(0.0..xmax, lo..hi)
            .map_err(err)?;
        frame(&mut chart, [0.0, lo, xmax, hi])?;
        for (i, (_, pts)) in curves.iter().enumerate() {
            let c = COLORS[i % COLORS.len()];
            chart
                .draw_series(LineSeries::new(
                    pts.iter().map(|p| (p.0, if k == 0 { p.1 } else { p.2 })),
                    c.stroke_width(2),
                ))
                .map_err(err)?;
        }
    }
    Ok(())
}

pub fn reward_curves(stem: &Path, curves: &[Curve]) -> Result<()> {
    let xmax = curves
        .iter()
        .flat_map(|c| c.1.iter().map(|p| p.0))
        .fold(1.0, f64::max);
    let names: Vec<String> = curves
        .iter()
        .enumerate()
        .map(|(i, c)| format!("{} ({})", c.0, ["blue", "orange", "green", "red"][i % 4]))
        .collect();
    let labels = [
        (
            12,
            20,
            format!(
                "mean episode reward vs environment steps (0 … {xmax:.0}): {}",
                names.join(", ")
            ),
        ),
        (512, 20, "success rate (0 … 1)".to_string()),
    ];
    both(stem, (1000, 420), &labels, 15, &|r| curves_draw(r, curves))
        .with_context(|| format!("draw {}", stem.display()))
}
