//! The area swept by a sensing disc along trajectories, on a 5 mm raster: discs are stamped
//! along every segment at most one cell apart, so the union's boundary is off by well under a
//! cell (a chord of a disc of radius `r` stamped `s` apart misses at most `s²/8r`).

use laei_transforms::VmasPos;

/// Raster cell (units).
pub const CELL: f64 = 0.005;

#[derive(Debug, Clone)]
pub struct SweptArea {
    x0: f64,
    y0: f64,
    nx: usize,
    ny: usize,
    r: f64,
    cells: Vec<u64>,
}

impl SweptArea {
    /// A raster over `bounds` grown by `r` (and a margin for UAVs that leave the arena).
    pub fn new(bounds: [f64; 4], r: f64) -> Self {
        let r = if r.is_finite() { r.max(0.0) } else { 0.0 };
        let pad = r + 0.5;
        let x0 = bounds[0] - pad;
        let y0 = bounds[1] - pad;
        let nx = (((bounds[2] + pad - x0) / CELL).ceil() as usize).max(1);
        let ny = (((bounds[3] + pad - y0) / CELL).ceil() as usize).max(1);
        Self {
            x0,
            y0,
            nx,
            ny,
            r,
            cells: vec![0; (nx * ny).div_ceil(64)],
        }
    }

    /// Marks every cell whose centre lies within `r` of `p`.
    pub fn stamp(&mut self, p: VmasPos) {
        if !p.is_finite() {
            return;
        }
        let (fx, fy) = ((p.x - self.x0) / CELL - 0.5, (p.y - self.y0) / CELL - 0.5);
        let rc = self.r / CELL;
        let y_lo = ((fy - rc).ceil() as i64).max(0);
        let y_hi = ((fy + rc).floor() as i64).min(self.ny as i64 - 1);
        for y in y_lo..=y_hi {
            let dy = y as f64 - fy;
            let h = (rc * rc - dy * dy).max(0.0).sqrt();
            let lo = ((fx - h).ceil() as i64).max(0);
            let hi = ((fx + h).floor() as i64).min(self.nx as i64 - 1);
            for x in lo..=hi {
                let k = y as usize * self.nx + x as usize;
                self.cells[k / 64] |= 1 << (k % 64);
            }
        }
    }

    /// Marks the discs along the segment `a → b` (`a` itself is assumed stamped).
    pub fn sweep(&mut self, a: VmasPos, b: VmasPos) {
        let d = a.distance(b);
        if !d.is_finite() {
            return;
        }
        let n = (d / CELL).ceil().max(1.0) as usize;
        for k in 1..=n {
            let t = k as f64 / n as f64;
            self.stamp(VmasPos::new(a.x + (b.x - a.x) * t, a.y + (b.y - a.y) * t));
        }
    }

    /// The marked area (units²).
    pub fn area(&self) -> f64 {
        let count: u64 = self.cells.iter().map(|w| u64::from(w.count_ones())).sum();
        count as f64 * CELL * CELL
    }

    pub fn radius(&self) -> f64 {
        self.r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_disc_and_a_stadium_have_their_areas() {
        let mut s = SweptArea::new([-1.0, -1.0, 1.0, 1.0], 0.1);
        s.stamp(VmasPos::new(0.0, 0.0));
        let disc = std::f64::consts::PI * 0.01;
        assert!((s.area() - disc).abs() / disc < 0.01, "{}", s.area());
        s.sweep(VmasPos::new(0.0, 0.0), VmasPos::new(1.0, 0.0));
        let stadium = disc + 0.2;
        assert!((s.area() - stadium).abs() / stadium < 0.005, "{}", s.area());
        // Going back over the same ground adds nothing.
        let before = s.area();
        s.sweep(VmasPos::new(1.0, 0.0), VmasPos::new(0.0, 0.0));
        assert_eq!(s.area(), before);
    }
}
