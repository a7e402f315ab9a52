//! Incremental coverage for the perturbation step of fault-aware recovery (§3.2.3).
//!
//! [`CoverTracker`] holds the candidate points and a goal set and answers, for a proposed move
//! of one goal, whether the exact integer count of covered points would strictly increase
//! ([`CoverTracker::improves`]), then applies accepted moves ([`CoverTracker::apply_move`]). Its
//! answers equal recounting `Coverage(P, D, r)` from scratch (`coverage_brute_force`), with
//! the "within `r`" test of [`Radius::within`]; the tests below check that against brute force.

use crate::grid::{PointGrid, Radius};
use laei_transforms::VmasPos;

/// The tracker buckets the candidate points in cells of side `r / 4`, so a query for a disc of
/// radius `r` scans little more than the disc itself (see [`PointGrid::for_each_run`]).
const TRACKER_CELLS_PER_R: f64 = 4.0;
/// [`CoverTracker`] tag of a point no goal covers.
const UNCOVERED: u32 = u32::MAX;
/// [`CoverTracker`] tag of a point two or more goals cover.
const SHARED: u32 = u32::MAX - 1;
/// Up to this many uncovered points, [`CoverTracker::improves`] tests them all (one vectorised
/// pass over a packed list); beyond it, it scans the cells near the proposal that hold any.
const SCAN_ALL_UNCOVERED: usize = 1024;
/// [`CoverTracker::improves`] counts lost points in chunks of this many, stopping as soon as
/// the count shows the move cannot improve coverage.
const LOST_CHUNK: usize = 64;
/// Proposals within this many `r` of the goal count their gain from the goal's list of nearby
/// uncovered points (see [`CoverTracker`]). A Gaussian step of `σ = r/4` per axis goes farther
/// with probability `e^(−4.5)` ≈ 1 %.
const NEAR_STEP_OVER_R: f64 = 0.75;

/// The tag of a point covered by `count` goals whose indices XOR to `owner`.
fn tag_of(count: u32, owner: u32) -> u32 {
    match count {
        0 => UNCOVERED,
        1 => owner,
        _ => SHARED,
    }
}

/// Points `p` of `ps` with `rad.within(p, at) == inside` and, when `ts` is given, tag
/// `ts[i] == want`. Branch-free (so it vectorises); the rare squared distances too close to `r²`
/// to decide are counted and then settled exactly in a second pass.
#[inline]
fn count_tagged(
    ps: &[VmasPos],
    ts: Option<&[u32]>,
    want: u32,
    at: VmasPos,
    rad: &Radius,
    inside: bool,
) -> u32 {
    // An undecided point is neither surely inside nor surely outside.
    let decide = |p: &VmasPos| {
        let (dx, dy) = (p.x - at.x, p.y - at.y);
        let (sure_in, ambiguous) = rad.classify(dx * dx + dy * dy);
        let decided = if inside {
            sure_in
        } else {
            !sure_in & !ambiguous
        };
        (decided, ambiguous)
    };
    let (mut n, mut ambiguous_n) = (0u32, 0u32);
    match ts {
        Some(ts) => {
            for (p, &t) in ps.iter().zip(ts) {
                let (decided, ambiguous) = decide(p);
                let tagged = t == want;
                n += u32::from(tagged & decided);
                ambiguous_n += u32::from(tagged & ambiguous);
            }
        }
        None => {
            for p in ps {
                let (decided, ambiguous) = decide(p);
                n += u32::from(decided);
                ambiguous_n += u32::from(ambiguous);
            }
        }
    }
    if ambiguous_n > 0 {
        for (i, p) in ps.iter().enumerate() {
            let tagged = ts.is_none_or(|ts| ts[i] == want);
            n += u32::from(tagged && decide(p).1 && rad.within(*p, at) == inside);
        }
    }
    n
}

/// Of `lists` tag lists, the one of tag `t`: goal `t`'s, the last one for [`UNCOVERED`], none
/// for [`SHARED`].
fn list_of(t: u32, lists: usize) -> Option<usize> {
    match t {
        UNCOVERED => lists.checked_sub(1),
        SHARED => None,
        g => Some(g as usize),
    }
}

/// The points split by tag into packed lists: one per goal (the points it alone covers) and
/// one of the uncovered points; shared points are in none. Each entry keeps the point's sorted
/// position so it can be removed in O(1) (swap with the last).
#[derive(Debug, Default)]
struct TagLists {
    /// Per list: the member points.
    pts: Vec<Vec<VmasPos>>,
    /// Per list: the members' sorted positions.
    ids: Vec<Vec<u32>>,
    /// Per sorted point: its index in its list (meaningless for shared points).
    slot: Vec<u32>,
}

impl TagLists {
    /// The lists of the sorted points `pts` with tags `tag`, for `goals` goals.
    fn build(pts: &[VmasPos], tag: &[u32], goals: usize) -> Self {
        // Sized up front: one pass to count, none to regrow.
        let mut len = vec![0usize; goals + 1];
        for &t in tag {
            if let Some(i) = list_of(t, goals + 1) {
                len[i] += 1;
            }
        }
        let mut l = Self {
            pts: len.iter().map(|&n| Vec::with_capacity(n)).collect(),
            ids: len.iter().map(|&n| Vec::with_capacity(n)).collect(),
            slot: vec![0; pts.len()],
        };
        for (k, (p, &t)) in pts.iter().zip(tag).enumerate() {
            if let Some(i) = l.list(t) {
                l.slot[k] = l.ids[i].len() as u32;
                l.pts[i].push(*p);
                l.ids[i].push(k as u32);
            }
        }
        l
    }

    /// The list of tag `t` (see [`list_of`]).
    fn list(&self, t: u32) -> Option<usize> {
        list_of(t, self.pts.len())
    }

    fn members(&self, t: u32) -> &[VmasPos] {
        self.list(t)
            .and_then(|l| self.pts.get(l))
            .map_or(&[], |v| v)
    }

    /// Moves sorted point `k` (at `p`) from the list of tag `from` to that of tag `to`.
    fn retag(&mut self, k: usize, p: VmasPos, from: u32, to: u32) {
        if let Some(l) = self.list(from) {
            let s = self.slot[k] as usize;
            self.pts[l].swap_remove(s);
            self.ids[l].swap_remove(s);
            if let Some(&moved) = self.ids[l].get(s) {
                self.slot[moved as usize] = s as u32;
            }
        }
        if let Some(l) = self.list(to) {
            self.slot[k] = self.ids[l].len() as u32;
            self.pts[l].push(p);
            self.ids[l].push(k as u32);
        }
    }
}

/// Squared distance, as [`Radius`] computes it.
fn d2(a: VmasPos, b: VmasPos) -> f64 {
    let (dx, dy) = (a.x - b.x, a.y - b.y);
    dx * dx + dy * dy
}

/// The reach of the per-goal lists of nearby uncovered points (see [`CoverTracker`]), as squared
/// distances with a relative margin of 10⁻⁶ over the rounding of any squared distance.
#[derive(Debug, Clone, Copy)]
struct Reach {
    /// Proposals at most `NEAR_STEP_OVER_R · r` from the goal use its list.
    step2: f64,
    /// The list radius `(1 + NEAR_STEP_OVER_R)·r` (with margin) …
    list_r: f64,
    /// … and its square.
    list2: f64,
    /// A move of another goal changes the list only if it starts or ends this close.
    stale2: f64,
}

impl Reach {
    /// `None` when the squares would leave the normal range (then only the grid path is used).
    fn new(rad: &Radius) -> Option<Self> {
        let m = 1.0 + 1e-6;
        let r = rad.r();
        let step = NEAR_STEP_OVER_R * r;
        let list_r = (r + step) * m;
        let stale = (list_r + r) * m;
        let all_normal = [r * r, step * step, list_r * list_r, stale * stale]
            .iter()
            .all(|s| s.is_normal() && *s < 1e300 && *s > 1e-300);
        (all_normal && rad.decides_by_squares()).then_some(Self {
            step2: step * step,
            list_r,
            list2: list_r * list_r,
            stale2: stale * stale,
        })
    }
}

/// Incremental coverage for perturbation (§3.2.3): the candidate points bucketed once (cells of
/// `r / 4`, stored cell-sorted), how many goals cover each point, which goal covers a point when
/// exactly one does (the XOR of the covering goals' indices), the points split into packed lists
/// by that tag (per goal the points only it covers, and the uncovered ones), per cell how many of
/// its points no goal covers, and per goal a list of the uncovered points near it.
///
/// Moving goal `g` to `new` changes the covered count by `gained − lost`, where
/// `gained = |{p uncovered : p ∈ B(new)}|` and `lost = |{p covered by g alone : p ∉ B(new)}|`.
/// `lost` tests `g`'s own list. `gained` tests `g`'s list of uncovered points within
/// `(1 + NEAR_STEP_OVER_R)·r` when `new` is within `NEAR_STEP_OVER_R · r` of `g` (the triangle
/// inequality, with margin, puts every point of `B(new)` in it); that list is rebuilt only after
/// a move that could change it (one starting or ending near `g`). Farther proposals test all
/// uncovered points, or when there are many, those in the cells near `new` that hold any. A
/// proposal is accepted only when `gained > lost`, so [`CoverTracker::improves`] skips `lost`
/// when nothing is gained and stops counting it once it reaches `gained`. All counts are exact
/// integers.
#[derive(Debug)]
pub(crate) struct CoverTracker {
    grid: PointGrid,
    rad: Radius,
    reach: Option<Reach>,
    /// Per sorted point: its cell.
    cell: Vec<u32>,
    /// Per sorted point: number of goals within `r`.
    counts: Vec<u32>,
    /// Per sorted point: XOR of the indices of the goals within `r`.
    owner: Vec<u32>,
    /// Per sorted point: [`UNCOVERED`], the one covering goal's index, or [`SHARED`].
    tag: Vec<u32>,
    lists: TagLists,
    /// Per cell: its points no goal covers.
    uncovered: Vec<u32>,
    /// Per goal: the uncovered points within the [`Reach`] list radius, when `near_fresh`.
    near: Vec<Vec<VmasPos>>,
    near_fresh: Vec<bool>,
    goals: Vec<VmasPos>,
    covered: usize,
    /// Up to this many uncovered points they are tested from their packed list
    /// ([`SCAN_ALL_UNCOVERED`]; the tests lower it to exercise the cell scan).
    scan_all: usize,
}

impl CoverTracker {
    /// `points` non-empty and finite (fewer than 2³²), goals finite (fewer than 2³² − 2), `r > 0`
    /// finite (validated by the caller).
    pub(crate) fn new(points: &[VmasPos], goals: &[VmasPos], r: f64) -> Self {
        let grid = PointGrid::new(points, r / TRACKER_CELLS_PER_R, None);
        let mut cell = vec![0u32; points.len()];
        for c in 0..grid.cells() {
            let (row, col) = (c / grid.nx(), c % grid.nx());
            for k in grid.run(row, col..col + 1) {
                cell[k] = c as u32;
            }
        }
        let rad = Radius::new(r);
        let mut t = Self {
            grid,
            rad,
            reach: Reach::new(&rad),
            cell,
            counts: Vec::new(),
            owner: Vec::new(),
            tag: Vec::new(),
            lists: TagLists::default(),
            uncovered: Vec::new(),
            near: Vec::new(),
            near_fresh: Vec::new(),
            goals: Vec::new(),
            covered: 0,
            scan_all: SCAN_ALL_UNCOVERED,
        };
        t.reset(goals);
        t
    }

    /// Starts over with `goals` (finite, fewer than 2³² − 2) on the same points.
    pub(crate) fn reset(&mut self, goals: &[VmasPos]) {
        let n = self.cell.len();
        let Self {
            grid,
            rad,
            cell,
            counts,
            owner,
            tag,
            uncovered,
            ..
        } = self;
        counts.clear();
        counts.resize(n, 0);
        owner.clear();
        owner.resize(n, 0);
        // Counts and owners goal by goal; tags, totals and lists once at the end.
        let pts = grid.pts();
        for (g, at) in goals.iter().enumerate() {
            grid.for_each_run(*at, rad.r(), |run| {
                let (ps, cs, os) = (&pts[run.clone()], &mut counts[run.clone()], &mut owner[run]);
                for ((p, c), o) in ps.iter().zip(cs).zip(os) {
                    let (sure_in, ambiguous) = rad.classify(d2(*p, *at));
                    let w = sure_in || (ambiguous && rad.within(*p, *at));
                    *c += u32::from(w);
                    *o ^= g as u32 & u32::from(w).wrapping_neg();
                }
            });
        }
        tag.clear();
        tag.extend(counts.iter().zip(owner.iter()).map(|(c, o)| tag_of(*c, *o)));
        uncovered.clear();
        uncovered.resize(grid.cells(), 0);
        for (c, &k) in counts.iter().zip(cell.iter()) {
            uncovered[k as usize] += u32::from(*c == 0);
        }
        self.covered = counts.iter().filter(|c| **c > 0).count();
        self.lists = TagLists::build(pts, tag, goals.len());
        self.goals = goals.to_vec();
        self.near = vec![Vec::new(); goals.len()];
        self.near_fresh = vec![false; goals.len()];
    }

    /// Adds goal `g` at `at` to the points within `r` of it except those within `r` of `skip`.
    fn add(&mut self, g: usize, at: VmasPos, skip: VmasPos) {
        let Self {
            grid,
            rad,
            cell,
            counts,
            owner,
            tag,
            lists,
            uncovered,
            covered,
            ..
        } = self;
        let pts = grid.pts();
        grid.for_each_run(at, rad.r(), |run| {
            for k in run {
                if rad.within(pts[k], at) && !rad.within(pts[k], skip) {
                    if counts[k] == 0 {
                        *covered += 1;
                        uncovered[cell[k] as usize] -= 1;
                    }
                    counts[k] += 1;
                    owner[k] ^= g as u32;
                    let t = tag_of(counts[k], owner[k]);
                    if t != tag[k] {
                        lists.retag(k, pts[k], tag[k], t);
                        tag[k] = t;
                    }
                }
            }
        });
    }

    /// Removes goal `g` at `at` from the points within `r` of it except those within `r` of
    /// `keep`, as [`CoverTracker::add`].
    fn remove(&mut self, g: usize, at: VmasPos, keep: VmasPos) {
        let Self {
            grid,
            rad,
            cell,
            counts,
            owner,
            tag,
            lists,
            uncovered,
            covered,
            ..
        } = self;
        let pts = grid.pts();
        grid.for_each_run(at, rad.r(), |run| {
            for k in run {
                if counts[k] > 0 && rad.within(pts[k], at) && !rad.within(pts[k], keep) {
                    counts[k] -= 1;
                    owner[k] ^= g as u32;
                    if counts[k] == 0 {
                        *covered -= 1;
                        uncovered[cell[k] as usize] += 1;
                    }
                    let t = tag_of(counts[k], owner[k]);
                    if t != tag[k] {
                        lists.retag(k, pts[k], tag[k], t);
                        tag[k] = t;
                    }
                }
            }
        });
    }

    /// The tracked position of goal `g` (`g < goals.len()`).
    pub(crate) fn goal(&self, g: usize) -> VmasPos {
        self.goals[g]
    }

    /// Calls `f(points)` with the uncovered points of the cells that hold every point within
    /// `radius` of `at` (and possibly more), cell by cell (`f` sees the cell's points and tags).
    fn for_each_uncovered_cell(
        &self,
        at: VmasPos,
        radius: f64,
        mut f: impl FnMut(&[VmasPos], &[u32]),
    ) {
        let (grid, pts, nx) = (&self.grid, self.grid.pts(), self.grid.nx());
        grid.for_each_row(at, radius, |row, cols| {
            for col in cols {
                if self.uncovered[row * nx + col] > 0 {
                    let run = grid.run(row, col..col + 1);
                    f(&pts[run.clone()], &self.tag[run]);
                }
            }
        });
    }

    /// Uncovered points within `r` of `at`: the points a goal moved there would gain.
    fn gained(&self, at: VmasPos) -> u32 {
        let all = self.lists.members(UNCOVERED);
        if all.len() <= self.scan_all {
            return count_tagged(all, None, 0, at, &self.rad, true);
        }
        let mut n = 0;
        self.for_each_uncovered_cell(at, self.rad.r(), |ps, ts| {
            n += count_tagged(ps, Some(ts), UNCOVERED, at, &self.rad, true);
        });
        n
    }

    /// [`CoverTracker::gained`] for goal `g` moving to `new`, from `g`'s list of nearby
    /// uncovered points when `new` is within its reach.
    fn gained_moving_to(&mut self, g: usize, new: VmasPos) -> u32 {
        let old = self.goals[g];
        let Some(reach) = self.reach.filter(|rc| d2(new, old) <= rc.step2) else {
            return self.gained(new);
        };
        if !self.near_fresh[g] {
            let mut near = std::mem::take(&mut self.near[g]);
            near.clear();
            let all = self.lists.members(UNCOVERED);
            if all.len() <= self.scan_all {
                near.extend(all.iter().filter(|p| d2(**p, old) <= reach.list2));
            } else {
                self.for_each_uncovered_cell(old, reach.list_r, |ps, ts| {
                    let both = ps.iter().zip(ts);
                    near.extend(
                        both.filter(|(p, t)| **t == UNCOVERED && d2(**p, old) <= reach.list2)
                            .map(|(p, _)| *p),
                    );
                });
            }
            self.near[g] = near;
            self.near_fresh[g] = true;
        }
        count_tagged(&self.near[g], None, 0, new, &self.rad, true)
    }

    /// Points only goal `g` covers that are not within `r` of `new` (the points it would lose by
    /// moving there). Counting stops once the count reaches `cap` (the result is then `≥ cap`).
    fn lost(&self, g: usize, new: VmasPos, cap: u32) -> u32 {
        let own = self.lists.members(g as u32);
        let count = |n: &mut u32, chunk: &[VmasPos]| {
            *n += count_tagged(chunk, None, 0, new, &self.rad, false);
            *n >= cap
        };
        // The lists start in cell order (by rows, so by y) and mostly stay so: the points a move
        // loses lie behind it, so scanning from that end reaches `cap` sooner.
        let mut n = 0u32;
        if new.y >= self.goals[g].y {
            let _ = own.chunks(LOST_CHUNK).any(|c| count(&mut n, c));
        } else {
            let _ = own.rchunks(LOST_CHUNK).any(|c| count(&mut n, c));
        }
        n
    }

    /// Covered points gained minus lost if goal `g` moved to `new`.
    #[cfg(test)]
    pub(crate) fn delta(&mut self, g: usize, new: VmasPos) -> i64 {
        i64::from(self.gained_moving_to(g, new)) - i64::from(self.lost(g, new, u32::MAX))
    }

    /// Whether moving goal `g` to `new` would strictly increase the covered count
    /// (`gained > lost`, deciding `lost` only as far as needed).
    pub(crate) fn improves(&mut self, g: usize, new: VmasPos) -> bool {
        let gained = self.gained_moving_to(g, new);
        gained > 0 && self.lost(g, new, gained) < gained
    }

    /// Moves goal `g` to `new`, updating the counts.
    pub(crate) fn apply_move(&mut self, g: usize, new: VmasPos) {
        // Points within r of both positions keep their counts, owners and tags: only the two
        // crescents change (the same end state as removing `g` and adding it back at `new`).
        let old = self.goals[g];
        self.remove(g, old, new);
        self.add(g, new, old);
        self.goals[g] = new;
        // Only points within r of `old` or `new` changed; lists reaching none of them stand.
        if let Some(reach) = self.reach {
            for (h, (p, fresh)) in self.goals.iter().zip(&mut self.near_fresh).enumerate() {
                if h == g || d2(*p, old) <= reach.stale2 || d2(*p, new) <= reach.stale2 {
                    *fresh = false;
                }
            }
        }
    }

    /// Covered share of the points.
    pub(crate) fn ratio(&self) -> f64 {
        self.covered as f64 / self.counts.len() as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::coverage::coverage_brute_force;
    use proptest::prelude::*;

    fn pos(s: f64) -> impl Strategy<Value = VmasPos> {
        (-s..s, -s..s).prop_map(|(x, y)| VmasPos::new(x, y))
    }

    /// Points within `r` of some goal, by the plain definition.
    fn covered(points: &[VmasPos], goals: &[VmasPos], r: f64) -> i64 {
        let n = points
            .iter()
            .filter(|p| goals.iter().any(|g| p.distance(*g) <= r));
        n.count() as i64
    }

    /// The tag lists hold exactly the points each goal alone covers, and the uncovered ones.
    fn lists_match(t: &CoverTracker, points: &[VmasPos], goals: &[VmasPos], r: f64) -> bool {
        let by = |p: &VmasPos| -> Vec<usize> {
            (0..goals.len())
                .filter(|&g| p.distance(goals[g]) <= r)
                .collect()
        };
        let mut want = vec![Vec::new(); goals.len() + 1];
        for p in points {
            match by(p)[..] {
                [] => want[goals.len()].push(*p),
                [g] => want[g].push(*p),
                _ => {}
            }
        }
        let key = |v: &[VmasPos]| {
            let mut k: Vec<(u64, u64)> = v.iter().map(|p| (p.x.to_bits(), p.y.to_bits())).collect();
            k.sort_unstable();
            k
        };
        let tags = (0..goals.len() as u32).chain([UNCOVERED]);
        tags.zip(&want)
            .all(|(tag, w)| key(t.lists.members(tag)) == key(w))
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(96))]

        #[test]
        fn improves_and_delta_match_a_recount(
            points in prop::collection::vec(pos(3.0), 1..300),
            mut goals in prop::collection::vec(pos(3.0), 1..8),
            steps in prop::collection::vec((0usize..8, pos(1.0), 0u8..4), 1..40),
            r in 0.1..1.5f64,
            scan_all_uncovered in any::<bool>(),
        ) {
            let mut t = CoverTracker::new(&points, &goals, r);
            if !scan_all_uncovered {
                t.scan_all = 0;
            }
            for (g, step, kind) in steps {
                let g = g % goals.len();
                // Mostly steps within the near-list reach, some beyond it; some moves are applied
                // whether or not they improve, so lists go stale in every way.
                let scale = if kind == 0 { 2.5 } else { 0.5 * r };
                let new = VmasPos::new(goals[g].x + scale * step.x, goals[g].y + scale * step.y);
                let before = covered(&points, &goals, r);
                let mut moved = goals.clone();
                moved[g] = new;
                let after = covered(&points, &moved, r);
                prop_assert_eq!(t.delta(g, new), after - before);
                let improves = t.improves(g, new);
                prop_assert_eq!(improves, after > before);
                if improves || kind == 3 {
                    t.apply_move(g, new);
                    goals = moved;
                }
                prop_assert_eq!(t.goal(g), goals[g]);
                prop_assert_eq!(t.ratio(), coverage_brute_force(&points, &goals, r).expect("ok"));
                prop_assert!(lists_match(&t, &points, &goals, r));
            }
        }

        #[test]
        fn reset_equals_a_fresh_tracker(
            points in prop::collection::vec(pos(3.0), 1..300),
            first in prop::collection::vec(pos(3.0), 1..8),
            second in prop::collection::vec(pos(3.0), 0..8),
            probes in prop::collection::vec(pos(3.0), 1..10),
            r in 0.1..1.5f64,
        ) {
            let mut t = CoverTracker::new(&points, &first, r);
            t.reset(&second);
            let mut fresh = CoverTracker::new(&points, &second, r);
            prop_assert_eq!(t.ratio(), fresh.ratio());
            prop_assert_eq!(t.ratio(), coverage_brute_force(&points, &second, r).expect("ok"));
            prop_assert!(lists_match(&t, &points, &second, r));
            for (i, q) in probes.iter().enumerate() {
                if !second.is_empty() {
                    let g = i % second.len();
                    prop_assert_eq!(t.delta(g, *q), fresh.delta(g, *q));
                }
            }
        }
    }

    #[test]
    fn points_at_exactly_r_count_as_covered() {
        // Distances of exactly r = 0.5 (and a hair beyond) from the goal positions used below.
        let points = [
            VmasPos::new(0.5, 0.0),
            VmasPos::new(0.0, -0.5),
            VmasPos::new(1.5, 0.0),
            VmasPos::new(1.0, 0.5),
            VmasPos::new(1.0 + 0.5 + 1e-15, 0.0),
            VmasPos::new(2.0, 0.0),
        ];
        let r = 0.5;
        let mut goals = vec![VmasPos::new(0.0, 0.0), VmasPos::new(3.0, 3.0)];
        for scan_all in [SCAN_ALL_UNCOVERED, 0] {
            let mut t = CoverTracker::new(&points, &goals, r);
            t.scan_all = scan_all;
            for to in [
                VmasPos::new(1.0, 0.0),
                VmasPos::new(0.5, 0.0),
                VmasPos::new(1.5, 0.5),
                VmasPos::new(2.0, 0.5),
            ] {
                let before = covered(&points, &goals, r);
                let mut moved = goals.clone();
                moved[0] = to;
                let after = covered(&points, &moved, r);
                assert_eq!(t.delta(0, to), after - before, "move to {to:?}");
                assert_eq!(t.improves(0, to), after > before);
                t.apply_move(0, to);
                goals = moved;
                assert_eq!(
                    t.ratio(),
                    coverage_brute_force(&points, &goals, r).expect("ok")
                );
            }
            goals[0] = VmasPos::new(0.0, 0.0);
        }
    }
}
