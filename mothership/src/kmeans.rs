//! 2-D k-means for the virtual goals `D*` of fault-aware recovery (paper §3.2.3).
//!
//! * Initialisation: k-means++ (first centre uniform, each next one with probability ∝ squared
//!   distance to the nearest chosen centre; uniform among the points when all those distances are
//!   zero), drawn from the caller's seeded rng, so a seed fixes the result.
//! * Lloyd iterations: assign each point to its nearest centroid (ties → lowest index), move each
//!   centroid to the mean of its points; stop when no label changes or after `max_iters`.
//! * Empty clusters: a centroid that lost all its points is moved onto the point farthest from its
//!   current centroid (taken from a cluster with ≥ 2 points), which keeps all `k` centroids in use.

use crate::grid::{PointGrid, bbox};
use crate::{MothershipError, Result, check_finite};
use laei_transforms::VmasPos;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// From this many clusters on, the assignment step buckets the centroids in a grid (about two
/// per cell) and searches outward from each point's cell instead of testing all `k` centroids;
/// the answer (nearest centroid, ties to the lowest index) is the same.
const GRID_FROM_K: usize = 24;

/// k-means settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KMeansParams {
    /// Lloyd iteration cap (≥ 1).
    pub max_iters: usize,
}

impl Default for KMeansParams {
    fn default() -> Self {
        Self { max_iters: 100 }
    }
}

/// The clustering.
#[derive(Debug, Clone, PartialEq)]
pub struct KMeansResult {
    /// `k` centroids.
    pub centroids: Vec<VmasPos>,
    /// For each point, the index of its centroid.
    pub labels: Vec<usize>,
    /// Lloyd iterations run.
    pub iterations: usize,
    /// Sum of squared distances of points to their centroid.
    pub inertia: f64,
    /// True when the labels stopped changing before the cap.
    pub converged: bool,
}

fn d2(a: VmasPos, b: VmasPos) -> f64 {
    let (dx, dy) = (a.x - b.x, a.y - b.y);
    dx * dx + dy * dy
}

/// Points per block of [`assign_nearest`], so a block's coordinates, distances and labels stay
/// in the L1 cache across its passes (one per four centroids).
const ASSIGN_BLOCK: usize = 256;

/// `next[i]` = the nearest of `cs` to point `(xs[i], ys[i])`, exactly [`nearest`]'s answer
/// (squared distance, strict `<`, so ties go to the lowest index), computed over blocks of
/// points, up to four centroids per pass, so the comparisons run branch-free and vectorise.
/// `best` is scratch.
fn assign_nearest(xs: &[f64], ys: &[f64], cs: &[VmasPos], best: &mut [f64], next: &mut [usize]) {
    let blocks = xs.chunks(ASSIGN_BLOCK).zip(ys.chunks(ASSIGN_BLOCK)).zip(
        best.chunks_mut(ASSIGN_BLOCK)
            .zip(next.chunks_mut(ASSIGN_BLOCK)),
    );
    for ((bx, by), (bb, bn)) in blocks {
        bb.fill(f64::INFINITY);
        bn.fill(0);
        for (g, group) in cs.chunks(4).enumerate() {
            let j0 = 4 * g;
            match *group {
                [a, b, c, d] => assign_group(bx, by, [a, b, c, d], j0, bb, bn),
                [a, b, c] => assign_group(bx, by, [a, b, c], j0, bb, bn),
                [a, b] => assign_group(bx, by, [a, b], j0, bb, bn),
                [a] => assign_group(bx, by, [a], j0, bb, bn),
                _ => {}
            }
        }
    }
}

/// One pass of [`assign_nearest`]: centroids `cs` (indices `j0..j0 + G`) tested in order
/// against each point's best so far, kept in registers across the group.
#[inline]
fn assign_group<const G: usize>(
    xs: &[f64],
    ys: &[f64],
    cs: [VmasPos; G],
    j0: usize,
    best: &mut [f64],
    next: &mut [usize],
) {
    for ((x, y), (b, l)) in xs.iter().zip(ys).zip(best.iter_mut().zip(next.iter_mut())) {
        let (mut bv, mut lv) = (*b, *l);
        for (jj, c) in cs.iter().enumerate() {
            let (dx, dy) = (x - c.x, y - c.y);
            let d = dx * dx + dy * dy;
            // Selects, not branches, so the loop vectorises (the label by a mask).
            let closer = usize::from(d < bv).wrapping_neg();
            lv ^= (lv ^ (j0 + jj)) & closer;
            bv = if d < bv { d } else { bv };
        }
        *b = bv;
        *l = lv;
    }
}

/// The nearest of `cs` to `p` by a plain scan (the reference for [`assign_nearest`]).
#[cfg(test)]
fn nearest(p: VmasPos, cs: &[VmasPos]) -> (usize, f64) {
    let mut best = (0, f64::INFINITY);
    for (j, c) in cs.iter().enumerate() {
        let d = d2(p, *c);
        if d < best.1 {
            best = (j, d);
        }
    }
    best
}

/// Clusters `points` into `k` clusters. Errors: `k = 0`, fewer than `k` points, non-finite
/// points, `max_iters = 0`.
pub fn kmeans(
    points: &[VmasPos],
    k: usize,
    params: &KMeansParams,
    rng: &mut ChaCha8Rng,
) -> Result<KMeansResult> {
    check_inputs(points, k, params)?;
    let mut centroids = seed_plus_plus(points, k, rng);
    let mut lloyd = Lloyd::new(points, k);
    let mut iterations = 0;
    let mut converged = false;
    while iterations < params.max_iters {
        iterations += 1;
        if !lloyd.step(&mut centroids) {
            converged = true;
            break;
        }
    }
    let labels = lloyd.labels;
    let inertia = labels
        .iter()
        .zip(points)
        .map(|(l, p)| d2(*p, centroids[*l]))
        .sum();
    Ok(KMeansResult {
        centroids,
        labels,
        iterations,
        inertia,
        converged,
    })
}

/// The errors of [`kmeans`], in its order: `k = 0`, non-finite points, too few points,
/// `max_iters = 0`.
fn check_inputs(points: &[VmasPos], k: usize, params: &KMeansParams) -> Result<()> {
    if k == 0 {
        return Err(MothershipError::ZeroClusters);
    }
    check_finite("points", points)?;
    if points.len() < k {
        return Err(MothershipError::TooFewPoints {
            k,
            points: points.len(),
        });
    }
    if params.max_iters == 0 {
        return Err(MothershipError::InvalidParameter {
            name: "max_iters",
            value: 0.0,
            reason: "must be ≥ 1",
        });
    }
    Ok(())
}

/// k-means++ seeding: `k` initial centroids drawn from `rng` (needs `1 ≤ k ≤ points.len()`).
fn seed_plus_plus(points: &[VmasPos], k: usize, rng: &mut ChaCha8Rng) -> Vec<VmasPos> {
    let n = points.len();
    let mut centroids = Vec::with_capacity(k);
    centroids.push(points[rng.gen_range(0..n)]);
    let mut dist: Vec<f64> = points.iter().map(|p| d2(*p, centroids[0])).collect();
    while centroids.len() < k {
        let total: f64 = dist.iter().sum();
        let pick = if total > 0.0 && total.is_finite() {
            let mut u = rng.gen_range(0.0..total);
            let mut pick = n - 1;
            for (i, d) in dist.iter().enumerate() {
                if u < *d {
                    pick = i;
                    break;
                }
                u -= d;
            }
            pick
        } else {
            rng.gen_range(0..n)
        };
        let c = points[pick];
        centroids.push(c);
        for (d, p) in dist.iter_mut().zip(points) {
            *d = d.min(d2(*p, c));
        }
    }
    centroids
}

/// How the assignment step finds each point's nearest centroid.
enum Assigner {
    /// Fewer than [`GRID_FROM_K`] centroids: [`assign_nearest`] over structure-of-arrays copies
    /// of the points, with its scratch.
    Scan {
        xs: Vec<f64>,
        ys: Vec<f64>,
        best: Vec<f64>,
        next: Vec<usize>,
    },
    /// Many centroids: a [`PointGrid`] of them with this cell size over the points' extent.
    Grid {
        cell: f64,
        extent: (VmasPos, VmasPos),
    },
}

impl Assigner {
    /// The assigner for `k` clusters of `points`.
    fn new(points: &[VmasPos], k: usize) -> Self {
        let n = points.len();
        if k < GRID_FROM_K {
            let (xs, ys) = points.iter().map(|p| (p.x, p.y)).unzip();
            Self::Scan {
                xs,
                ys,
                best: vec![f64::INFINITY; n],
                next: vec![0usize; n],
            }
        } else {
            let extent = bbox(points);
            Self::Grid {
                cell: grid_cell(extent, k),
                extent,
            }
        }
    }

    /// Sets each point's label to its nearest centroid (ties → lowest index); true when any
    /// label changed.
    fn assign(&mut self, points: &[VmasPos], centroids: &[VmasPos], labels: &mut [usize]) -> bool {
        let mut changed = false;
        match self {
            Self::Scan { xs, ys, best, next } => {
                assign_nearest(xs, ys, centroids, best, next);
                for (l, &j) in labels.iter_mut().zip(next.iter()) {
                    changed |= *l != j;
                    *l = j;
                }
            }
            Self::Grid { cell, extent } => {
                let grid = PointGrid::new(centroids, *cell, Some(*extent));
                for (l, p) in labels.iter_mut().zip(points) {
                    let j = grid.nearest(*p).map_or(0, |(j, _)| j);
                    if *l != j {
                        *l = j;
                        changed = true;
                    }
                }
            }
        }
        changed
    }
}

/// The grid cell size for `k` centroids over `extent`: about two centroids per cell.
fn grid_cell(extent: (VmasPos, VmasPos), k: usize) -> f64 {
    let (lo, hi) = extent;
    let area = ((hi.x - lo.x) * (hi.y - lo.y)).max(0.0);
    let c = (2.0 * area / k as f64).sqrt();
    if c.is_finite() && c > 0.0 {
        c
    } else {
        ((hi.x - lo.x).max(hi.y - lo.y) / k as f64).max(1e-9)
    }
}

/// The state of the Lloyd iterations over `points`: labels, and per-cluster sizes and sums.
struct Lloyd<'a> {
    points: &'a [VmasPos],
    labels: Vec<usize>,
    sizes: Vec<usize>,
    sum: Vec<(f64, f64)>,
    assigner: Assigner,
}

impl<'a> Lloyd<'a> {
    /// Unassigned labels and empty accumulators for `k` clusters.
    fn new(points: &'a [VmasPos], k: usize) -> Self {
        Self {
            points,
            labels: vec![usize::MAX; points.len()],
            sizes: vec![0usize; k],
            sum: vec![(0.0f64, 0.0f64); k],
            assigner: Assigner::new(points, k),
        }
    }

    /// One Lloyd iteration: assign, refill empty clusters, move the centroids; true when any
    /// label changed.
    fn step(&mut self, centroids: &mut [VmasPos]) -> bool {
        let mut changed = self
            .assigner
            .assign(self.points, centroids, &mut self.labels);
        self.accumulate();
        if self.sizes.contains(&0) && self.refill_empty(centroids) {
            changed = true;
        }
        self.move_centroids(centroids);
        changed
    }

    /// Each non-empty cluster's centroid moved to the mean of its points.
    fn move_centroids(&self, centroids: &mut [VmasPos]) {
        for (c, (&size, &(sx, sy))) in centroids.iter_mut().zip(self.sizes.iter().zip(&self.sum)) {
            if size > 0 {
                let m = size as f64;
                *c = VmasPos::new(sx / m, sy / m);
            }
        }
    }

    /// Sizes and sums in one pass (each waits on its own stores; together they overlap).
    fn accumulate(&mut self) {
        self.sizes.fill(0);
        self.sum.fill((0.0, 0.0));
        for (l, p) in self.labels.iter().zip(self.points) {
            self.sizes[*l] += 1;
            self.sum[*l].0 += p.x;
            self.sum[*l].1 += p.y;
        }
    }

    /// Empty clusters take the farthest point of a cluster that can spare one, then the sums are
    /// redone; true when a point moved.
    fn refill_empty(&mut self, centroids: &[VmasPos]) -> bool {
        let (points, labels, sizes) = (self.points, &mut self.labels, &mut self.sizes);
        let mut changed = false;
        for j in 0..sizes.len() {
            if sizes[j] == 0 {
                let far = (0..points.len())
                    .filter(|&i| sizes[labels[i]] >= 2)
                    .max_by(|&a, &b| {
                        d2(points[a], centroids[labels[a]])
                            .total_cmp(&d2(points[b], centroids[labels[b]]))
                    });
                if let Some(i) = far {
                    sizes[labels[i]] -= 1;
                    labels[i] = j;
                    sizes[j] = 1;
                    changed = true;
                }
            }
        }
        // The sums again, in point order, for the labels as they now are.
        self.sum.fill((0.0, 0.0));
        for (l, p) in self.labels.iter().zip(self.points) {
            self.sum[*l].0 += p.x;
            self.sum[*l].1 += p.y;
        }
        changed
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::collection::vec;
    use proptest::prelude::{ProptestConfig, any, prop_assert_eq, proptest};
    use rand::SeedableRng;

    /// The plain algorithm the module docs describe (every point scans every centroid, sizes and
    /// sums in separate passes): [`kmeans`] must give bit-for-bit the same result.
    fn kmeans_reference(
        points: &[VmasPos],
        k: usize,
        params: &KMeansParams,
        rng: &mut ChaCha8Rng,
    ) -> KMeansResult {
        let n = points.len();
        let mut centroids = Vec::with_capacity(k);
        centroids.push(points[rng.gen_range(0..n)]);
        let mut dist: Vec<f64> = points.iter().map(|p| d2(*p, centroids[0])).collect();
        while centroids.len() < k {
            let total: f64 = dist.iter().sum();
            let pick = if total > 0.0 && total.is_finite() {
                let mut u = rng.gen_range(0.0..total);
                let mut pick = n - 1;
                for (i, d) in dist.iter().enumerate() {
                    if u < *d {
                        pick = i;
                        break;
                    }
                    u -= d;
                }
                pick
            } else {
                rng.gen_range(0..n)
            };
            let c = points[pick];
            centroids.push(c);
            for (d, p) in dist.iter_mut().zip(points) {
                *d = d.min(d2(*p, c));
            }
        }
        let (mut labels, mut iterations, mut converged) = (vec![usize::MAX; n], 0, false);
        let (mut sizes, mut sum) = (vec![0usize; k], vec![(0.0f64, 0.0f64); k]);
        while iterations < params.max_iters {
            iterations += 1;
            let mut changed = false;
            for (l, p) in labels.iter_mut().zip(points) {
                let j = nearest(*p, &centroids).0;
                if *l != j {
                    *l = j;
                    changed = true;
                }
            }
            sizes.fill(0);
            for l in &labels {
                sizes[*l] += 1;
            }
            for j in 0..k {
                if sizes[j] == 0 {
                    let far = (0..n).filter(|&i| sizes[labels[i]] >= 2).max_by(|&a, &b| {
                        d2(points[a], centroids[labels[a]])
                            .total_cmp(&d2(points[b], centroids[labels[b]]))
                    });
                    if let Some(i) = far {
                        sizes[labels[i]] -= 1;
                        labels[i] = j;
                        sizes[j] = 1;
                        changed = true;
                    }
                }
            }
            sum.fill((0.0, 0.0));
            for (l, p) in labels.iter().zip(points) {
                sum[*l].0 += p.x;
                sum[*l].1 += p.y;
            }
            for j in 0..k {
                if sizes[j] > 0 {
                    let m = sizes[j] as f64;
                    centroids[j] = VmasPos::new(sum[j].0 / m, sum[j].1 / m);
                }
            }
            if !changed {
                converged = true;
                break;
            }
        }
        let inertia = labels
            .iter()
            .zip(points)
            .map(|(l, p)| d2(*p, centroids[*l]))
            .sum();
        KMeansResult {
            centroids,
            labels,
            iterations,
            inertia,
            converged,
        }
    }

    /// Every number of the result, floats by their bits.
    fn bits(r: &KMeansResult) -> Vec<u64> {
        let c = r
            .centroids
            .iter()
            .flat_map(|c| [c.x.to_bits(), c.y.to_bits()]);
        let l = r.labels.iter().map(|l| *l as u64);
        let rest = [
            r.iterations as u64,
            r.inertia.to_bits(),
            u64::from(r.converged),
        ];
        c.chain(l).chain(rest).collect()
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(96))]

        #[test]
        fn equals_the_plain_algorithm(
            spread in vec((-5.0..5.0f64, -5.0..5.0f64), 1..300),
            lattice in vec((-3i8..3, -3i8..3), 0..100),
            k in 1usize..32,
            max_iters in 1usize..40,
            seed in any::<u64>(),
        ) {
            // Lattice points repeat, so ties and empty clusters happen.
            let points: Vec<VmasPos> = spread
                .iter()
                .map(|&(x, y)| VmasPos::new(x, y))
                .chain(lattice.iter().map(|&(x, y)| VmasPos::new(f64::from(x), f64::from(y))))
                .collect();
            let k = k.min(points.len());
            let params = KMeansParams { max_iters };
            let fast = kmeans(&points, k, &params, &mut ChaCha8Rng::seed_from_u64(seed)).expect("ok");
            let slow = kmeans_reference(&points, k, &params, &mut ChaCha8Rng::seed_from_u64(seed));
            prop_assert_eq!(bits(&fast), bits(&slow));
        }
    }

    fn blob(rng: &mut ChaCha8Rng, c: VmasPos, n: usize, s: f64) -> Vec<VmasPos> {
        (0..n)
            .map(|_| VmasPos::new(c.x + rng.gen_range(-s..s), c.y + rng.gen_range(-s..s)))
            .collect()
    }

    #[test]
    fn three_blobs_are_recovered() {
        let centres = [
            VmasPos::new(-5.0, 0.0),
            VmasPos::new(5.0, 1.0),
            VmasPos::new(0.0, 8.0),
        ];
        for seed in 0..20 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let mut pts = Vec::new();
            for c in centres {
                pts.extend(blob(&mut rng, c, 200, 0.5));
            }
            let r = kmeans(&pts, 3, &KMeansParams::default(), &mut rng).expect("ok");
            assert!(r.converged);
            for c in centres {
                let (_, d) = nearest(c, &r.centroids);
                assert!(
                    d.sqrt() < 0.1,
                    "seed {seed}: centre {c:?} missed by {}",
                    d.sqrt()
                );
            }
        }
    }

    #[test]
    fn k1_is_the_mean_and_seed_is_deterministic() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let pts = blob(&mut rng, VmasPos::new(2.0, -3.0), 101, 4.0);
        let mean = VmasPos::new(
            pts.iter().map(|p| p.x).sum::<f64>() / 101.0,
            pts.iter().map(|p| p.y).sum::<f64>() / 101.0,
        );
        let r = kmeans(&pts, 1, &KMeansParams::default(), &mut rng).expect("ok");
        assert!(r.centroids[0].distance(mean) < 1e-12);
        let a = kmeans(
            &pts,
            5,
            &KMeansParams::default(),
            &mut ChaCha8Rng::seed_from_u64(9),
        );
        let b = kmeans(
            &pts,
            5,
            &KMeansParams::default(),
            &mut ChaCha8Rng::seed_from_u64(9),
        );
        assert_eq!(a, b);
    }

    #[test]
    fn degenerate_inputs() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let same = vec![VmasPos::new(1.0, 1.0); 4];
        let r = kmeans(&same, 4, &KMeansParams::default(), &mut rng).expect("ok");
        assert_eq!(r.centroids.len(), 4);
        assert_eq!(r.inertia, 0.0);
        // k = n: every point its own cluster, no cluster empty.
        let pts = [
            VmasPos::new(0.0, 0.0),
            VmasPos::new(1.0, 0.0),
            VmasPos::new(0.0, 1.0),
        ];
        let r = kmeans(&pts, 3, &KMeansParams::default(), &mut rng).expect("ok");
        let mut l = r.labels.clone();
        l.sort_unstable();
        assert_eq!(l, vec![0, 1, 2]);
        assert_eq!(
            kmeans(&pts, 0, &KMeansParams::default(), &mut rng),
            Err(MothershipError::ZeroClusters)
        );
        assert!(kmeans(&pts, 4, &KMeansParams::default(), &mut rng).is_err());
        assert!(
            kmeans(
                &[VmasPos::new(f64::NAN, 0.0)],
                1,
                &KMeansParams::default(),
                &mut rng
            )
            .is_err()
        );
        assert!(kmeans(&pts, 1, &KMeansParams { max_iters: 0 }, &mut rng).is_err());
    }
}
