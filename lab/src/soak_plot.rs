//! Time-series panels (the soak's RSS, CPU, loop latency and drops over time), SVG and PNG of
//! one drawing, with captions giving each panel's range and the series' colours.

use crate::eval_plot::{COLORS, Label, both, err, frame};
use anyhow::{Context, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// One panel: a title and named series of (x, y) points.
#[derive(Debug, Clone)]
pub struct Panel {
    pub title: String,
    pub series: Vec<(String, Vec<(f64, f64)>)>,
}

impl Panel {
    fn range(&self) -> (f64, f64, f64) {
        let pts = self.series.iter().flat_map(|s| s.1.iter());
        let (xmax, ymax) = pts.fold((1e-9, 1e-9), |(x, y), p| {
            (f64::max(x, p.0), f64::max(y, p.1))
        });
        (xmax, 0.0, ymax * 1.1)
    }
}

const NAMES: [&str; 8] = [
    "blue", "orange", "green", "red", "purple", "brown", "pink", "cyan",
];

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, panels: &[Panel]) -> Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let rows = panels.len().div_ceil(2);
    let areas = root.split_evenly((rows, 2));
    for (p, area) in panels.iter().zip(areas.iter()) {
        let (xmax, lo, hi) = p.range();
        let mut chart = ChartBuilder::on(area)
            .margin(12)
            .margin_top(top_margin(panels))
            .build_cartesian_2d(0.0..xmax, lo..hi)
            .map_err(err)?;
        frame(&mut chart, [0.0, lo, xmax, hi])?;
        // Light grid: a line at each fifth of the range.
        for k in 1..5 {
            let y = lo + (hi - lo) * f64::from(k) / 5.0;
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(0.0, y), (xmax, y)],
                    RGBColor(225, 225, 225),
                )))
                .map_err(err)?;
        }
        for (i, (_, pts)) in p.series.iter().enumerate() {
            chart
                .draw_series(LineSeries::new(
                    pts.iter().copied(),
                    COLORS[i % COLORS.len()].stroke_width(2),
                ))
                .map_err(err)?;
        }
    }
    Ok(())
}

/// Caption lines per panel: its title and range, then its series' colours, wrapped to the panel.
fn caption(p: &Panel, x_name: &str) -> Vec<String> {
    let (xmax, _, hi) = p.range();
    let mut lines = vec![format!("{} (0 … {hi:.1}; {x_name} 0 … {xmax:.0})", p.title)];
    let mut line = String::new();
    for (i, s) in p.series.iter().enumerate() {
        let item = format!("{} {}", s.0, NAMES[i % NAMES.len()]);
        if !line.is_empty() && line.chars().count() + item.chars().count() + 2 > LEGEND_CHARS {
            lines.push(std::mem::take(&mut line));
        }
        if !line.is_empty() {
            line.push_str(", ");
        }
        line.push_str(&item);
    }
    if !line.is_empty() {
        lines.push(line);
    }
    lines
}

/// Characters of legend per caption line (13 px text in a 600 px panel).
const LEGEND_CHARS: usize = 80;
const LINE_PX: i32 = 17;

/// Room above each panel's plot for the longest caption.
fn top_margin(panels: &[Panel]) -> i32 {
    let lines = panels
        .iter()
        .map(|p| caption(p, "").len())
        .max()
        .unwrap_or(1);
    10 + LINE_PX * lines as i32
}

/// Writes `stem.png` and `stem.svg`: the panels two per row, x from 0 (minutes in the soak).
pub fn panels(stem: &Path, x_name: &str, panels: &[Panel]) -> Result<()> {
    let rows = panels.len().div_ceil(2);
    let (w, h) = (1200u32, (300 + top_margin(panels) as u32) * rows as u32);
    let labels: Vec<Label> = panels
        .iter()
        .enumerate()
        .flat_map(|(k, p)| {
            let x = if k % 2 == 0 { 12 } else { w as i32 / 2 + 12 };
            let y = (k / 2) as i32 * (h as i32 / rows as i32) + 18;
            caption(p, x_name)
                .into_iter()
                .enumerate()
                .map(move |(i, t)| (x, y + LINE_PX * i as i32, t))
        })
        .collect();
    both(stem, (w, h), &labels, 13, &|r| draw(r, panels))
        .with_context(|| format!("draw {}", stem.display()))
}
