//! The trajectory picture: obstacles, starts, goals and flown paths, seen from above in the VMAS
//! frame (x east to the right, y north up). SVG with labels, and its PNG (the SVG rasterized).

use anyhow::{Context, Result};
use laei_config::Fleet;
use laei_mock_px4::WorldReport;
use std::fmt::Write as _;
use std::path::Path;

const SIZE: u32 = 800;
const MARGIN: f64 = 40.0;
const COLORS: [(u8, u8, u8); 8] = [
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (23, 190, 207),
];

struct View {
    b: [f64; 4],
    scale: f64,
}

impl View {
    fn new(fleet: &Fleet) -> Self {
        let b = fleet.mission.bounds;
        let scale = (f64::from(SIZE) - 2.0 * MARGIN) / (b[2] - b[0]).max(b[3] - b[1]);
        Self { b, scale }
    }
    fn px(&self, x: f64, y: f64) -> (f64, f64) {
        (
            MARGIN + (x - self.b[0]) * self.scale,
            MARGIN + (self.b[3] - y) * self.scale,
        )
    }
}

/// What the picture adds to the fleet: the fleet file's goals (dashed, where the supervisor
/// moved them) and a few lines of what the supervisor did.
#[derive(Debug, Clone, Default)]
pub struct Notes {
    pub fleet_goals: Vec<[f64; 2]>,
    pub lines: Vec<String>,
}

/// The trajectories over the map; `fleet`'s goals are the ones finally flown to.
pub fn trajectories(
    fleet: &Fleet,
    notes: &Notes,
    report: &WorldReport,
    svg: &Path,
    png: &Path,
) -> Result<()> {
    let view = View::new(fleet);
    let text = render_svg(fleet, notes, report, &view);
    std::fs::write(svg, &text).with_context(|| format!("write {}", svg.display()))?;
    crate::figure::write_png(&text, png)
}

fn render_svg(fleet: &Fleet, notes: &Notes, report: &WorldReport, v: &View) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{SIZE}" height="{SIZE}" font-family="sans-serif" font-size="13">"#
    );
    let _ = writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
    let (x0, y0) = v.px(v.b[0], v.b[3]);
    let (x1, y1) = v.px(v.b[2], v.b[1]);
    let _ = writeln!(
        s,
        r##"<rect x="{x0:.1}" y="{y0:.1}" width="{:.1}" height="{:.1}" fill="none" stroke="#999" stroke-dasharray="4 4"/>"##,
        x1 - x0,
        y1 - y0
    );
    let _ = writeln!(
        s,
        r#"<text x="{MARGIN}" y="24" font-size="15">{} — trajectories (VMAS frame, x east, y north; {} m per unit)</text>"#,
        fleet.mission.name, fleet.transform.scale_m
    );
    for (i, line) in notes.lines.iter().enumerate() {
        let _ = writeln!(
            s,
            r##"<text x="{MARGIN}" y="{}" font-size="12" fill="#333">{}</text>"##,
            SIZE as f64 - 12.0 - 16.0 * (notes.lines.len() - 1 - i) as f64,
            line.replace('&', "&amp;")
                .replace('<', "&lt;")
                .replace('>', "&gt;")
        );
    }
    for (g, u) in notes.fleet_goals.iter().zip(&fleet.uavs) {
        if (g[0] - u.goal[0]).hypot(g[1] - u.goal[1]) < 1e-6 {
            continue;
        }
        let (gx, gy) = v.px(g[0], g[1]);
        let _ = writeln!(
            s,
            r##"<circle cx="{gx:.1}" cy="{gy:.1}" r="{:.1}" fill="none" stroke="#aaa" stroke-dasharray="3 3"/>"##,
            (fleet.mission.goal_radius * v.scale).max(5.0)
        );
    }
    for o in &fleet.obstacles {
        let (cx, cy) = v.px(o.center[0], o.center[1]);
        let _ = writeln!(
            s,
            r##"<circle cx="{cx:.1}" cy="{cy:.1}" r="{:.1}" fill="#777" fill-opacity="0.6"/>"##,
            o.radius * v.scale
        );
    }
    for (i, u) in fleet.uavs.iter().enumerate() {
        let (r, g, b) = COLORS[i % COLORS.len()];
        let color = format!("rgb({r},{g},{b})");
        if let Some(veh) = report.vehicles.iter().find(|x| x.id == u.id) {
            let pts: Vec<String> = veh
                .trajectory
                .iter()
                .map(|p| {
                    let (x, y) = v.px(p.x, p.y);
                    format!("{x:.1},{y:.1}")
                })
                .collect();
            // Consecutive equal pixels add nothing, and a line of one point has no direction to
            // stroke (resvg warns "path stroking failed"): a UAV that never left its start, as
            // one whose PX4 link was cut in the climb, is drawn by its start marker alone.
            let mut pts = pts;
            pts.dedup();
            if pts.len() >= 2 {
                let _ = writeln!(
                    s,
                    r#"<polyline points="{}" fill="none" stroke="{color}" stroke-width="2"/>"#,
                    pts.join(" ")
                );
            }
            if veh.killed
                && let Some(last) = veh.trajectory.last()
            {
                let (x, y) = v.px(last.x, last.y);
                let _ = writeln!(
                    s,
                    r#"<text x="{:.1}" y="{:.1}" fill="{color}" font-weight="bold">✕ killed</text>"#,
                    x + 6.0,
                    y - 6.0
                );
            }
        }
        let (sx, sy) = v.px(u.start[0], u.start[1]);
        let (gx, gy) = v.px(u.goal[0], u.goal[1]);
        let _ = writeln!(
            s,
            r#"<circle cx="{sx:.1}" cy="{sy:.1}" r="5" fill="{color}"/><text x="{:.1}" y="{:.1}">UAV {}</text>"#,
            sx - 18.0,
            sy - 9.0,
            u.id
        );
        let killed = report.vehicles.iter().any(|x| x.id == u.id && x.killed);
        if killed {
            continue; // a lost UAV has no goal any more
        }
        let _ = writeln!(
            s,
            r#"<circle cx="{gx:.1}" cy="{gy:.1}" r="{:.1}" fill="none" stroke="{color}" stroke-width="2"/><text x="{:.1}" y="{:.1}" fill="{color}">goal {}</text>"#,
            (fleet.mission.goal_radius * v.scale).max(5.0),
            gx + 8.0,
            gy + 4.0,
            u.id
        );
    }
    s.push_str("</svg>\n");
    s
}
