//! Time-series panels (the soak's RSS, CPU, loop latency and drops over time), PNG + SVG; the
//! captions with each panel's range and the series' colours are in the SVG only (no font engine
//! for the PNG here).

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
            .margin_top(30)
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

/// Writes `stem.png` and `stem.svg`: the panels two per row, x from 0 (minutes in the soak).
pub fn panels(stem: &Path, x_name: &str, panels: &[Panel]) -> Result<()> {
    let (w, h) = (1200u32, 330 * panels.len().div_ceil(2) as u32);
    let rows = panels.len().div_ceil(2);
    let labels: Vec<Label> = panels
        .iter()
        .enumerate()
        .map(|(k, p)| {
            let (xmax, _, hi) = p.range();
            let names: Vec<String> = p
                .series
                .iter()
                .enumerate()
                .map(|(i, s)| format!("{} {}", s.0, NAMES[i % NAMES.len()]))
                .collect();
            let x = if k % 2 == 0 { 12 } else { w as i32 / 2 + 12 };
            let y = (k / 2) as i32 * (h as i32 / rows as i32) + 20;
            (
                x,
                y,
                format!(
                    "{} (0 … {hi:.1}; {x_name} 0 … {xmax:.0}): {}",
                    p.title,
                    names.join(", ")
                ),
            )
        })
        .collect();
    both(stem, (w, h), &labels, &|r| draw(r, panels), &|r| {
        draw(r, panels)
    })
    .with_context(|| format!("draw {}", stem.display()))
}
