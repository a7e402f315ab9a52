//! Spatial helpers shared by coverage (§3.2.3), candidate sampling and k-means: an exact fast
//! "within `r`" predicate and a dense bucket grid with contiguous, cell-sorted storage.
//!
//! Both are internal accelerations; every answer equals the plain definition
//! (`a.distance(b) <= r`, nearest centroid by squared distance with ties to the lowest index).

use laei_transforms::VmasPos;

/// Relative margin around `r²` inside which [`Radius::within`] falls back to the exact test.
const REL_MARGIN: f64 = 1e-9;

/// The predicate `a.distance(b) <= r` (`distance` is `hypot`), answered from the squared
/// distance when that is far enough from `r²` to be unambiguous and by `hypot` otherwise, so the
/// answer is always exactly that of `a.distance(b) <= r`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Radius {
    r: f64,
    lo: f64,
    hi: f64,
    exact_only: bool,
}

impl Radius {
    /// `r` finite and `> 0` (validated by the caller).
    pub(crate) fn new(r: f64) -> Self {
        let r2 = r * r;
        // Squares of tiny or huge radii lose precision (subnormal / overflow): always use hypot.
        let exact_only = !(r2.is_normal() && r2 < 1e300 && r2 > 1e-300);
        Self {
            r,
            lo: r2 * (1.0 - REL_MARGIN),
            hi: r2 * (1.0 + REL_MARGIN),
            exact_only,
        }
    }

    /// The radius.
    pub(crate) fn r(&self) -> f64 {
        self.r
    }

    /// False when every test takes the exact path (squares of `r` too small or large).
    pub(crate) fn decides_by_squares(&self) -> bool {
        !self.exact_only
    }

    /// `(sure_inside, ambiguous)` from the squared distance `s`: when `ambiguous` is false,
    /// `sure_inside` is exactly `distance <= r`; otherwise call [`Radius::within`].
    #[inline]
    pub(crate) fn classify(&self, s: f64) -> (bool, bool) {
        let inside = (s < self.lo) & !self.exact_only;
        let ambiguous = ((s >= self.lo) & (s <= self.hi)) | self.exact_only;
        (inside, ambiguous)
    }

    /// Exactly `a.distance(b) <= r`.
    #[inline]
    pub(crate) fn within(&self, a: VmasPos, b: VmasPos) -> bool {
        let (dx, dy) = (a.x - b.x, a.y - b.y);
        let s = dx * dx + dy * dy;
        if s < self.lo && !self.exact_only {
            true
        } else if s > self.hi && !self.exact_only {
            false
        } else {
            a.distance(b) <= self.r
        }
    }
}

/// Lower-left and upper-right corners of the bounding box (`(0,0)` twice when empty).
pub(crate) fn bbox(ps: &[VmasPos]) -> (VmasPos, VmasPos) {
    let Some(first) = ps.first() else {
        return (VmasPos::ZERO, VmasPos::ZERO);
    };
    ps.iter().fold((*first, *first), |(lo, hi), p| {
        (
            VmasPos::new(lo.x.min(p.x), lo.y.min(p.y)),
            VmasPos::new(hi.x.max(p.x), hi.y.max(p.y)),
        )
    })
}

/// Most cells a [`PointGrid`] allocates; coarser cells are used beyond that.
const MAX_CELLS: usize = 1 << 21;

/// A dense uniform grid over a fixed set of finite points. Items are stored sorted by cell
/// (row-major), so a run of cells in one row is one contiguous slice of [`PointGrid::pts`].
#[derive(Debug, Clone)]
pub(crate) struct PointGrid {
    origin: VmasPos,
    cell: f64,
    inv: f64,
    nx: usize,
    ny: usize,
    /// Absolute slack added to query radii so rounding can never drop an item.
    pad: f64,
    /// `starts[c]..starts[c + 1]` are the sorted positions of cell `c`.
    starts: Vec<u32>,
    /// Sorted position → original index.
    order: Vec<u32>,
    /// Items in sorted order.
    pts: Vec<VmasPos>,
}

impl PointGrid {
    /// Buckets `items` (finite, fewer than 2³² of them) in square cells of side about `cell`
    /// (finite, `> 0`; enlarged when the extent would need more than [`MAX_CELLS`] cells).
    /// `extent_of` optionally widens the covered box (items outside it are clamped to the edge).
    pub(crate) fn new(items: &[VmasPos], cell: f64, extent_of: Option<(VmasPos, VmasPos)>) -> Self {
        let (mut lo, mut hi) = bbox(items);
        if let Some((a, b)) = extent_of {
            lo = VmasPos::new(lo.x.min(a.x), lo.y.min(a.y));
            hi = VmasPos::new(hi.x.max(b.x), hi.y.max(b.y));
        }
        let (wx, wy) = ((hi.x - lo.x).max(0.0), (hi.y - lo.y).max(0.0));
        let fits = |c: f64| {
            let n = ((wx / c).floor() + 1.0) * ((wy / c).floor() + 1.0);
            n.is_finite() && n <= MAX_CELLS as f64
        };
        let mut cell = cell;
        let mut doublings = 0;
        while !fits(cell) && doublings < 64 {
            cell *= 2.0;
            doublings += 1;
        }
        // Extents too wide for any finite cell (coordinates near f64::MAX): one cell.
        let (nx, ny) = if fits(cell) {
            (
                (wx / cell).floor() as usize + 1,
                (wy / cell).floor() as usize + 1,
            )
        } else {
            cell = f64::INFINITY;
            (1, 1)
        };
        let scale = lo.x.abs().max(lo.y.abs()).max(hi.x.abs()).max(hi.y.abs());
        let mut g = Self {
            origin: lo,
            cell,
            inv: 1.0 / cell,
            nx,
            ny,
            pad: 1e-12 * scale + 1e-9 * cell,
            starts: vec![0; nx * ny + 1],
            order: Vec::with_capacity(items.len()),
            pts: Vec::with_capacity(items.len()),
        };
        let keys: Vec<usize> = items.iter().map(|p| g.cell_of(*p)).collect();
        for &k in &keys {
            g.starts[k + 1] += 1;
        }
        for c in 0..nx * ny {
            g.starts[c + 1] += g.starts[c];
        }
        let mut next: Vec<u32> = g.starts[..nx * ny].to_vec();
        g.order = vec![0; items.len()];
        g.pts = vec![VmasPos::ZERO; items.len()];
        for (i, (&k, p)) in keys.iter().zip(items).enumerate() {
            let s = next[k] as usize;
            next[k] += 1;
            g.order[s] = i as u32;
            g.pts[s] = *p;
        }
        g
    }

    /// `floor((x − origin.x) / cell)` clamped to the columns (NaN → 0). For `t ≥ 0` the
    /// truncating cast is the floor, and it saturates, so no libm `floor` call is needed.
    fn ix(&self, x: f64) -> usize {
        let t = (x - self.origin.x) * self.inv;
        if t >= 0.0 {
            (t as usize).min(self.nx - 1)
        } else {
            0
        }
    }

    /// The row of `y`, as [`PointGrid::ix`].
    fn iy(&self, y: f64) -> usize {
        let t = (y - self.origin.y) * self.inv;
        if t >= 0.0 {
            (t as usize).min(self.ny - 1)
        } else {
            0
        }
    }

    fn cell_of(&self, p: VmasPos) -> usize {
        self.iy(p.y) * self.nx + self.ix(p.x)
    }

    /// Items in sorted order.
    pub(crate) fn pts(&self) -> &[VmasPos] {
        &self.pts
    }

    /// Original index of the item at sorted position `k`.
    #[cfg(test)]
    pub(crate) fn original(&self, k: usize) -> usize {
        self.order[k] as usize
    }

    /// Calls `f(range)` with ranges of sorted positions that together hold every item within
    /// `r` of `q` (and possibly more): per cell row, only the cells the disc's chord can reach.
    #[inline]
    pub(crate) fn for_each_run(
        &self,
        q: VmasPos,
        r: f64,
        mut f: impl FnMut(std::ops::Range<usize>),
    ) {
        self.for_each_row(q, r, |row, cols| {
            let run = self.run(row, cols);
            if !run.is_empty() {
                f(run);
            }
        });
    }

    /// Number of cells (row-major indices `0..cells()`).
    pub(crate) fn cells(&self) -> usize {
        self.nx * self.ny
    }

    /// Columns per row: cell `(row, col)` has index `row · nx + col`.
    pub(crate) fn nx(&self) -> usize {
        self.nx
    }

    /// Sorted positions of the items in columns `cols` of row `row`.
    #[inline]
    pub(crate) fn run(&self, row: usize, cols: std::ops::Range<usize>) -> std::ops::Range<usize> {
        let base = row * self.nx;
        self.starts[base + cols.start] as usize..self.starts[base + cols.end] as usize
    }

    /// Calls `f(row, cols)` for each cell row the disc `B(q, r)` may reach, with the columns
    /// (non-empty, half-open) its chord can reach; the cells visited hold every item within `r`
    /// of `q`. The ranges of [`PointGrid::for_each_run`] are these cells' items.
    #[inline]
    pub(crate) fn for_each_row(
        &self,
        q: VmasPos,
        r: f64,
        mut f: impl FnMut(usize, std::ops::Range<usize>),
    ) {
        let rr = r * (1.0 + 1e-6) + self.pad;
        let (y0, y1) = (q.y - rr, q.y + rr);
        let hi_y = self.origin.y + self.ny as f64 * self.cell;
        if y1 < self.origin.y - self.cell || y0 > hi_y + self.cell {
            return;
        }
        let hi_x = self.origin.x + self.nx as f64 * self.cell;
        if q.x + rr < self.origin.x - self.cell || q.x - rr > hi_x + self.cell {
            return;
        }
        let (ra, rb) = (self.iy(y0), self.iy(y1));
        let rr2 = rr * rr;
        for row in ra..=rb {
            // Nearest |y − q.y| over the row band (slightly shrunk for rounding, via `rr`).
            let band_lo = self.origin.y + row as f64 * self.cell;
            let band_hi = band_lo + self.cell;
            let dy = (band_lo - q.y).max(q.y - band_hi).max(0.0);
            let w2 = rr2 - dy * dy;
            if w2 < 0.0 && row != ra && row != rb {
                continue;
            }
            let w = w2.max(0.0).sqrt() + self.pad;
            let (ca, cb) = (self.ix(q.x - w), self.ix(q.x + w));
            f(row, ca..cb + 1);
        }
    }

    /// The item nearest to `p` by squared distance, ties to the lowest original index, as `(original index, squared distance)`; `None` when the grid is empty.
    /// Exactly the answer of a linear scan in original order with strict `<`.
    pub(crate) fn nearest(&self, p: VmasPos) -> Option<(usize, f64)> {
        if self.pts.is_empty() {
            return None;
        }
        let (cx, cy) = (self.ix(p.x), self.iy(p.y));
        let mut best: Option<(usize, f64)> = None;
        let max_ring = self.nx.max(self.ny);
        for ring in 0..=max_ring {
            let (x0, x1) = (cx.saturating_sub(ring), (cx + ring).min(self.nx - 1));
            let (y0, y1) = (cy.saturating_sub(ring), (cy + ring).min(self.ny - 1));
            for row in y0..=y1 {
                let on_edge_row = row + ring == cy || row == cy + ring;
                let base = row * self.nx;
                let mut visit = |a: usize, b: usize| {
                    let (s, e) = (
                        self.starts[base + a] as usize,
                        self.starts[base + b + 1] as usize,
                    );
                    for k in s..e {
                        let q = self.pts[k];
                        let (dx, dy) = (p.x - q.x, p.y - q.y);
                        let d = dx * dx + dy * dy;
                        let i = self.order[k] as usize;
                        match best {
                            Some((bi, bd)) if d > bd || (d == bd && i > bi) => {}
                            _ => best = Some((i, d)),
                        }
                    }
                };
                if on_edge_row {
                    visit(x0, x1);
                } else {
                    if cx >= ring {
                        visit(cx - ring, cx - ring);
                    }
                    if cx + ring < self.nx {
                        visit(cx + ring, cx + ring);
                    }
                }
            }
            // Everything not yet visited lies outside the block of cells [x0, x1] × [y0, y1].
            let mut bound = f64::INFINITY;
            if x0 > 0 {
                bound = bound.min(p.x - (self.origin.x + x0 as f64 * self.cell));
            }
            if x1 + 1 < self.nx {
                bound = bound.min(self.origin.x + (x1 + 1) as f64 * self.cell - p.x);
            }
            if y0 > 0 {
                bound = bound.min(p.y - (self.origin.y + y0 as f64 * self.cell));
            }
            if y1 + 1 < self.ny {
                bound = bound.min(self.origin.y + (y1 + 1) as f64 * self.cell - p.y);
            }
            if bound == f64::INFINITY {
                break;
            }
            let b = bound - self.pad;
            if let Some((_, bd)) = best
                && b > 0.0
                && bd < b * b * (1.0 - 1e-9)
            {
                break;
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn pos(s: f64) -> impl Strategy<Value = VmasPos> {
        (-s..s, -s..s).prop_map(|(x, y)| VmasPos::new(x, y))
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(96))]

        #[test]
        fn runs_hold_every_item_within_r(
            items in prop::collection::vec(pos(4.0), 1..300),
            q in pos(6.0),
            r in 0.01..2.0f64,
            cell_div in 1.0..6.0f64,
        ) {
            let g = PointGrid::new(&items, r / cell_div, None);
            let mut seen = vec![false; items.len()];
            g.for_each_run(q, r, |run| for k in run { seen[g.original(k)] = true; });
            let rad = Radius::new(r);
            for (i, p) in items.iter().enumerate() {
                prop_assert_eq!(rad.within(*p, q), p.distance(q) <= r);
                if p.distance(q) <= r {
                    prop_assert!(seen[i]);
                }
            }
        }

        #[test]
        fn nearest_equals_linear_scan(
            items in prop::collection::vec(pos(4.0), 1..200),
            q in pos(6.0),
            cell in 0.05..3.0f64,
        ) {
            let g = PointGrid::new(&items, cell, None);
            let mut best = (0, f64::INFINITY);
            for (j, c) in items.iter().enumerate() {
                let (dx, dy) = (q.x - c.x, q.y - c.y);
                let d = dx * dx + dy * dy;
                if d < best.1 {
                    best = (j, d);
                }
            }
            prop_assert_eq!(g.nearest(q), Some(best));
        }
    }

    #[test]
    fn nearest_ties_go_to_the_lowest_index() {
        let items = [
            VmasPos::new(1.0, 0.0),
            VmasPos::new(-1.0, 0.0),
            VmasPos::new(0.0, 1.0),
        ];
        let g = PointGrid::new(&items, 0.3, None);
        assert_eq!(g.nearest(VmasPos::ZERO), Some((0, 1.0)));
        let dup = [VmasPos::new(0.5, 0.5); 4];
        let g = PointGrid::new(&dup, 0.3, None);
        assert_eq!(g.nearest(VmasPos::ZERO).map(|b| b.0), Some(0));
    }
}
