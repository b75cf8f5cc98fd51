//! Refinement to a triangle budget: worst error first.
//!
//! Input: the base mesh, its edge table, the error test and a budget `N`.
//! Output: one [`Tree`] per base triangle whose repaired mesh has at most `N`
//! triangles, and the estimated largest deviation left.
//!
//! Refining worst first until the worst left is `tau` splits exactly the
//! nodes whose deviation exceeds `tau`, which is the error mode at tolerance
//! `tau`. So the budget is met by searching the tolerance: the smallest
//! `tau` (not below the given tolerance) whose error-mode refinement —
//! cuts, balancing and the repair check included — makes at most `N`
//! triangles. The output is then the error mode's own at that tolerance,
//! with every one of its guarantees, and as good at equal triangle count.
//!
//! The search works in `log tau`: the triangle count falls about as a
//! power of the tolerance, so it steps by secants in log-log through the
//! two runs nearest the goal, inside the bracket of a tolerance that fits
//! and one that does not; when steps stop closing in, it interpolates
//! between the bracket's ends, then bisects it. It stops within one percent
//! below `N`. Every evaluation is deterministic, so the result is too.
//!
//! Each run but the first replays the decisions of the last run that fit
//! (made at a larger tolerance) where they still stand
//! ([`refine::refine_replaying`]); only the rest are decided again. The
//! runs after the first few differ from the one before by a few percent
//! of tolerance, and most of their decisions stand (Blender peer job,
//! `--budget 1500000`: the last two runs replayed 44% and 91%; refinement
//! 1.69 -> 1.16 s with the same output bytes, before the growth
//! extrapolation and the 1% stop saved one run of four).
//!
//! The first full run's tolerance comes from probes (`probe`): the
//! same search on one base triangle in eight, without the repair check,
//! each probe costing about an eighth of a run. They take the place of
//! the full runs far from the budget the search made before, and give
//! the growth its next step extrapolates with (Suzanne on four maps, 28
//! budgets from 10 k to 3 M, `scripts/budget_runs.sh`: 155 runs -> 85,
//! their refine stages 27.8-29.9 s -> 17.7-19.5 s, two rounds each).

use crate::edges::EdgeTable;
use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::refine::{self, ErrorTest, Record, Tree};
use crate::repair::Repair;
use crate::subdivide;
use crate::verify;

/// Close enough below the budget: the search stops at this share of it.
/// Each run closer costs one more error-mode run (a quarter of the budget
/// mode's time on the Blender peer job) for under a percent of triangles.
const CLOSE: f64 = 0.99;

/// At most this many refinements are tried (each a full error-mode run).
const MAX_RUNS: usize = 40;

/// One error-mode run at a tolerance.
struct Run {
    tolerance: f32,
    /// Output triangles, or `None` when the leaves alone exceed the budget.
    count: Option<u64>,
    trees: Vec<Tree>,
    /// Its decisions, for the runs at smaller tolerances to replay.
    record: Option<Record>,
}

/// What the search found.
pub struct Found {
    /// Balanced and checked as the repair needs.
    pub trees: Vec<Tree>,
    /// The estimated deviation left.
    pub left: f32,
    /// The error-mode refinements it ran, the unrefined one included.
    pub runs: usize,
    /// The probes it ran before them (refinements of a sample of the base
    /// triangles).
    pub probes: usize,
}

/// Refines `mesh` worst first to at most `target` output triangles; the
/// test's tolerance is the floor (`0` for none) and is left at the one
/// used.
pub fn refine(mesh: &Mesh, edges: &EdgeTable, test: &mut ErrorTest, target: u64, repair: Repair) -> Result<Found> {
    let floor = test.tolerance;
    let mut runs = 0;
    // Each run replays the decisions of the last fitting one (made at a
    // larger tolerance) where they stand.
    let mut run = |test: &mut ErrorTest, tolerance: f32, previous: Option<&Record>, built| -> Result<Run> {
        runs += 1;
        run_at(mesh, edges, test, target, repair, (tolerance, previous, built))
    };
    // Nothing splits at the worst root's deviation: the coarsest answer.
    let mut hi = run(test, f32::MAX, None, Vec::new())?;
    if !hi.fits(target) {
        // Refinement stopped at the budget only when the base mesh alone
        // has more triangles, which is then the count.
        let least = hi.count.unwrap_or(mesh.triangles.len() as u64);
        return Err(Error::Option {
            name: "budget",
            message: format!("{target} is below the {least} triangles of the unrefined mesh: nothing coarser is made"),
        });
    }
    let mut lo = None;
    if floor > 0.0 {
        let r = run(test, floor, hi.record.as_ref(), Vec::new())?;
        if r.fits(target) {
            return Ok(finish(r, runs, 0));
        }
        lo = Some(r);
    }
    // Nothing splits at any tolerance from the worst root's deviation up.
    hi.tolerance = worst_left(&hi.trees).max(f32::MIN_POSITIVE);
    let probed = match lo {
        None => probe(mesh, test, target, &hi)?,
        Some(_) => Probed::default(),
    };
    let probes = probed.probes;
    let found =
        search(hi, lo, target, probed, &mut |tolerance, previous, built| run(test, tolerance, previous, built))?;
    Ok(finish(found, runs, probes))
}

/// A run's tolerance, the record it replays and the trees it takes as
/// they are ([`refine::refine_replaying`]).
type RunAt<'a> = (f32, Option<&'a Record>, Vec<Option<Tree>>);

/// One error-mode run at a tolerance, replaying a record, with its repair
/// check and count.
fn run_at(
    mesh: &Mesh,
    edges: &EdgeTable,
    test: &mut ErrorTest,
    target: u64,
    repair: Repair,
    (tolerance, previous, built): RunAt,
) -> Result<Run> {
    test.tolerance = tolerance;
    let (mut trees, record) = match refine::refine_replaying(mesh, test, target, previous, built) {
        Ok(done) => done,
        Err(Error::TooManyTriangles { .. }) => {
            return Ok(Run { tolerance, count: None, trees: Vec::new(), record: None });
        }
        Err(e) => return Err(e),
    };
    let count = Some(verify::verify_counting(mesh, edges, &mut trees, test, repair));
    Ok(Run { tolerance, count, trees, record: Some(record) })
}

/// Base triangles a probe refines: one in this many, in mesh order.
const STRIDE: usize = 8;

/// Meshes with fewer base triangles are not probed: their sample would
/// say little of the rest, and their runs are cheap.
const PROBE_MIN: usize = 64;

/// The share of the goal the probes aim the first full run at: below it,
/// as a sample is a few percent off the whole and the repair check adds
/// triangles a probe does not count (a run over the budget cannot be
/// replayed by the next, which is then made afresh).
const AIM: f64 = 0.96;

/// Probes stop within this distance of their aim (a log ratio: 3%).
/// Closer costs probes and gains little: the first full run is several
/// percent from the probes' count anyway.
const PROBE_CLOSE: f64 = 0.03;

/// Probes at most.
const MAX_PROBES: usize = 8;

/// A probe stops once its sample's leaves are this many times its share
/// of the aim: it is over the aim (a sample draws more triangles than it
/// has leaves), and cannot be replayed. The first probe, extrapolated
/// from the unrefined run, landed at up to 9.5 times the aim on rough
/// maps, costing most of a full run for a count the next probe's
/// bisection of the bracket does not use. Suzanne on four maps, 28
/// budgets (`scripts/budget_runs.sh`'s, callgrind `--threads 1`):
/// 166.76 -> 165.40 G in all, up to -11.5% for one budget, +3.4% for one
/// whose path changed; the same runs, 110 -> 111 probes; the Blender peer
/// job's path and bytes unchanged.
const PROBE_CAP: f64 = 2.0;

/// What the probes found for the search: the tolerance its first full
/// run is made at, and how the count grew with the tolerance there.
#[derive(Default)]
struct Probed {
    first: Option<f32>,
    /// The probe's decisions at `first`, for the whole mesh.
    record: Option<Record>,
    /// Its trees, per base triangle (`None` off the sample): the first run
    /// takes them rather than decide them again.
    built: Vec<Option<Tree>>,
    /// `k` of a count growing as `tolerance^-k`, from the two probes
    /// nearest their aim.
    growth: Option<f64>,
    probes: usize,
}

/// Searches, on every [`STRIDE`]th base triangle alone, for a tolerance
/// whose trees, scaled to the whole mesh, make [`AIM`] of the goal;
/// `unrefined` is the unrefined run. A probe costs about `1 / STRIDE` of
/// a run and no repair check, and counts the triangles each sampled tree
/// draws with its own vertices (cuts and the repair inside it; not its
/// neighbours' points, nor the balance's and the check's splits). It
/// takes the place of the full runs far from the budget that the search
/// made before (on the Blender peer job, runs at 59% and 94% of it). The
/// first run takes the sampled trees of the probe nearest the aim, made
/// at its tolerance, rather than decide them again (the same trees:
/// budget peer job 0.834 -> 0.797 s, medians of 8 interleaved runs, when
/// it replayed them).
fn probe(mesh: &Mesh, test: &mut ErrorTest, target: u64, unrefined: &Run) -> Result<Probed> {
    let triangles = mesh.triangles.len();
    let Some(count) = unrefined.count.filter(|_| triangles >= PROBE_MIN) else {
        return Ok(Probed::default());
    };
    let sample: Vec<u32> = (0..triangles as u32).step_by(STRIDE).collect();
    let scale = triangles as f64 / sample.len() as f64;
    let aim = AIM * goal(target);
    // A probe far over the aim is stopped, its count unknown: its leaves
    // alone exceed the cap (a sample draws more triangles than leaves).
    let cap = ((PROBE_CAP * aim / scale).ceil() as u64).min(target);
    let mut seen = vec![(unrefined.tolerance, count)];
    // The bracket: the probe under the aim with the smallest tolerance
    // (with its record, which probes at smaller tolerances replay), and
    // the one over it with the largest.
    let (mut under, mut over): (Option<(f32, usize)>, Option<f32>) = (None, None);
    // Every probe's decisions, kept for the probes after it and the first
    // run (a probe's are an eighth of a run's).
    let mut records: Vec<Record> = Vec::new();
    let Some(mut t) = next_probe(&seen, aim, unrefined.tolerance, None) else {
        // The unrefined mesh is at the aim already.
        return Ok(Probed::default());
    };
    let mut probes = 0;
    // The probe nearest the aim: its distance, tolerance and record, and
    // its trees.
    let mut nearest: Option<(f64, f32, usize)> = None;
    let mut nearest_trees = Vec::new();
    while probes < MAX_PROBES {
        probes += 1;
        test.tolerance = t;
        let previous = under.map(|u| &records[u.1]);
        let c = match refine::refine_replaying_of(mesh, test, cap, previous, &sample, Vec::new()) {
            Ok((trees, record)) => {
                let c = (trees.iter().map(drawn_alone).sum::<u64>() as f64 * scale).round() as u64;
                seen.push((t, c));
                let d = distance(c, aim);
                records.push(record);
                let id = records.len() - 1;
                if nearest.is_none_or(|n| d < n.0) {
                    nearest = Some((d, t, id));
                    nearest_trees = trees;
                }
                if c as f64 <= aim {
                    under = Some((t, id));
                } else {
                    over = Some(t);
                }
                Some(c)
            }
            Err(Error::TooManyTriangles { .. }) => {
                over = Some(t);
                None
            }
            Err(e) => return Err(e),
        };
        if c.is_some_and(|c| distance(c, aim) <= PROBE_CLOSE) {
            break;
        }
        let hi = under.map_or(unrefined.tolerance, |u| u.0);
        let Some(next) = next_probe(&seen, aim, hi, over) else {
            break;
        };
        t = next;
    }
    let growth = growth(&seen, aim);
    let (first, record, built) = match nearest {
        Some((_, t, id)) => (
            Some(t),
            Some(records.swap_remove(id).spread(&sample, triangles)),
            refine::spread_trees(nearest_trees, &sample, triangles),
        ),
        None => (None, None, Vec::new()),
    };
    Ok(Probed { first, record, built, growth, probes })
}

/// The next probe's tolerance, inside the bracket of `hi` (under the
/// aim) and `over` (over it, if known): the secant through the two
/// probes nearest the aim, else the bracket's geometric midpoint, else an
/// extrapolation from `hi` as if the count grew like `1 / tolerance` (at
/// most a factor 1024); `None` when that is not inside (the bracket is
/// closed within the floats' precision, or `hi` is at the aim already).
fn next_probe(seen: &[(f32, u64)], aim: f64, hi: f32, over: Option<f32>) -> Option<f32> {
    let inside = |g: f32| g < hi && over.is_none_or(|o| g > o);
    let next = match (secant(seen, aim), over) {
        (Some(g), _) if inside(g) => g,
        (_, Some(o)) => (hi * o).sqrt(),
        (_, None) => {
            let count = seen.iter().find(|p| p.0 == hi).map_or(1, |p| p.1.max(1));
            (hi as f64 * (count as f64 / aim).max(1.0 / 1024.0)) as f32
        }
    };
    inside(next).then_some(next)
}

/// The triangles `tree` draws with its own vertices alone: its corners,
/// interior vertices and side points (a probe's count).
fn drawn_alone(tree: &Tree) -> u64 {
    // Refinement splits or cuts a leaf side at most once, so a side's
    // points are distinct (only the balance and the repair check, which
    // may split a cut leaf, register its cut points twice; probes run
    // neither).
    let on_sides: usize = tree.side_points.iter().map(Vec::len).sum();
    subdivide::drawn_triangles(3 + tree.interior.len() + on_sides, tree.interior.len())
}

/// Narrows the bracket between `hi` (fits) and `lo` (does not, or not yet
/// found) until `hi` is close below the budget; returns the best fitting
/// run.
///
/// Each step is a secant through the two runs nearest the goal, while
/// steps keep halving the distance to it; after a step that does not, one
/// interpolates between the bracket's ends, after two one bisects it, and
/// then the secant is tried again.
///
/// Interpolating between the ends alone stalled when one end stayed far
/// away: on Suzanne with the gravel map, `--budget 3000000`, every run
/// overshot while the fitting end stayed the unrefined run, and the
/// bisections that broke the stall ran at 92 k and 723 k triangles (9
/// runs, now 5; over 28 budgets on four maps, 173 runs, now 155:
/// `scripts/budget_runs.sh`).
fn search(
    mut hi: Run,
    mut lo: Option<Run>,
    target: u64,
    probed: Probed,
    run: &mut impl FnMut(f32, Option<&Record>, Vec<Option<Tree>>) -> Result<Run>,
) -> Result<Run> {
    let Probed { first, record: first_record, built, growth, .. } = probed;
    let mut first = first.map(|t| (t, built));
    let goal = goal(target);
    // Every run's tolerance and count, for the secant.
    let mut seen: Vec<(f32, u64)> =
        std::iter::once(&hi).chain(lo.as_ref()).filter_map(|r| Some((r.tolerance, r.count?))).collect();
    let mut stalls = 0;
    for _ in 0..MAX_RUNS {
        match hi.count {
            Some(count) if (count as f64) < CLOSE * target as f64 => {}
            _ => break,
        }
        let inside = |t: f32| t < hi.tolerance && lo.as_ref().is_none_or(|l| t > l.tolerance);
        let (guess, record, built) = match (first.take(), secant(&seen, goal)) {
            (Some((t, built)), _) if inside(t) => (t, first_record.as_ref().or(hi.record.as_ref()), built),
            (_, Some(t)) if stalls == 0 && inside(t) => (t, hi.record.as_ref(), Vec::new()),
            _ => (next_tolerance(&hi, lo.as_ref(), goal, stalls >= 2, growth), hi.record.as_ref(), Vec::new()),
        };
        if !inside(guess) {
            break;
        }
        let nearest = seen.iter().map(|p| distance(p.1, goal)).fold(f64::INFINITY, f64::min);
        let r = run(guess, record, built)?;
        stalls = match r.count {
            Some(c) if distance(c, goal) * 2.0 <= nearest => 0,
            _ => (stalls + 1) % 3,
        };
        seen.extend(r.count.map(|c| (r.tolerance, c)));
        if r.fits(target) {
            hi = r;
        } else {
            lo = Some(r);
        }
    }
    Ok(hi)
}

/// The count the search aims at: the middle of the window it stops in, so
/// that a step a little off still lands inside it (on the peer job and the
/// gravel map, ten budgets from 10k to 1.5M took 54 runs, 58 aiming at
/// 99.9%).
fn goal(target: u64) -> f64 {
    (1.0 + CLOSE) / 2.0 * target as f64
}

/// How far a count is from the goal, as the log of their ratio.
fn distance(count: u64, goal: f64) -> f64 {
    (count.max(1) as f64 / goal).ln().abs()
}

/// The secant step in log-log through the two runs `(tolerance, count)`
/// of `seen` whose counts are nearest `goal`: `None` unless both are
/// within a factor 4 of it (coarser runs are in another regime) and the
/// count grows plausibly as the tolerance falls (as `tolerance^-k`, `k`
/// within 1/4 and 4). So a step goes at most a factor `4^4` from the
/// nearest run.
fn secant(seen: &[(f32, u64)], goal: f64) -> Option<f32> {
    let (t, c, k) = nearest_growth(seen, goal)?;
    Some((t * (c / goal).powf(1.0 / k)) as f32)
}

/// `k` of a count growing as `tolerance^-k` through the two runs of `seen`
/// nearest `goal` (see [`secant`]).
fn growth(seen: &[(f32, u64)], goal: f64) -> Option<f64> {
    nearest_growth(seen, goal).map(|g| g.2)
}

/// The run of `seen` nearest `goal` (tolerance, count) and the growth
/// through it and the next nearest, as [`secant`] accepts them.
fn nearest_growth(seen: &[(f32, u64)], goal: f64) -> Option<(f64, f64, f64)> {
    let mut near: Vec<(f32, u64)> = seen.iter().copied().filter(|p| distance(p.1, goal) <= 4f64.ln()).collect();
    near.sort_by(|a, b| distance(a.1, goal).total_cmp(&distance(b.1, goal)));
    let [(ta, ca), (tb, cb)] = [*near.first()?, *near.get(1)?].map(|(t, c)| (t as f64, c as f64));
    if ta == tb {
        return None;
    }
    let k = (cb / ca).ln() / (ta / tb).ln();
    (0.25..=4.0).contains(&k).then_some((ta, ca, k))
}

impl Run {
    /// True when the run's output has at most `target` triangles.
    fn fits(&self, target: u64) -> bool {
        self.count.is_some_and(|c| c <= target)
    }
}

/// The output of a run: its trees and the deviation its leaves leave;
/// `runs` and `probes` were made in all.
fn finish(run: Run, runs: usize, probes: usize) -> Found {
    let left = worst_left(&run.trees);
    Found { trees: run.trees, left, runs, probes }
}

/// The largest estimated deviation over the leaves of `trees`.
fn worst_left(trees: &[Tree]) -> f32 {
    trees.iter().map(|t| t.max_error).fold(0.0f32, f32::max)
}

/// The next tolerance to try, below the fitting `hi` and above the
/// failing `lo` (if known): log-log interpolation between them towards
/// `goal`, or their geometric midpoint when bisecting or when `lo`'s count is
/// unknown; with no `lo` yet, extrapolation as if the count grew like
/// `tolerance^-k`, `k` the probes' `growth` (else 1). With a growth, a
/// step from whichever end is nearer the goal comes before the
/// interpolation (after a first full run over the budget, the other end is
/// the unrefined run, far off).
fn next_tolerance(hi: &Run, lo: Option<&Run>, goal: f64, bisect: bool, growth: Option<f64>) -> f32 {
    let (t_hi, c_hi) = (hi.tolerance as f64, hi.count.unwrap_or(1).max(1) as f64);
    let k = growth.unwrap_or(1.0);
    let Some(lo) = lo else {
        // At most a factor 1024 per step: an overshoot costs little, as a
        // run stops once its leaves alone exceed the budget.
        return (t_hi * (c_hi / goal).powf(1.0 / k).max(1.0 / 1024.0)) as f32;
    };
    let t_lo = lo.tolerance as f64;
    let mid = (t_hi * t_lo).sqrt();
    let Some(c_lo) = lo.count.filter(|_| !bisect) else {
        return mid as f32;
    };
    let c_lo = c_lo as f64;
    if c_lo <= c_hi {
        return mid as f32;
    }
    if growth.is_some() {
        let (t, c) = if (c_lo / goal).ln().abs() < (c_hi / goal).ln().abs() { (t_lo, c_lo) } else { (t_hi, c_hi) };
        let step = t * (c / goal).powf(1.0 / k);
        if step > t_lo && step < t_hi {
            return step as f32;
        }
    }
    let s = (goal.ln() - c_hi.ln()) / (c_lo.ln() - c_hi.ln());
    (t_hi.ln() + s.clamp(0.0, 1.0) * (t_lo.ln() - t_hi.ln())).exp() as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_probe_counts_what_the_repair_draws_of_a_triangle_without_neighbours() {
        // One base triangle: no neighbour puts points on its sides, so the
        // triangles it draws with its own vertices are the whole count
        // before the repair check.
        let mut mesh = crate::synthetic::plane_mesh(1);
        let first: Vec<_> = mesh.corner_triangles().take(1).collect();
        mesh.set_corners(&first);
        let map = crate::synthetic::plane_map(64, crate::synthetic::noise_2d);
        let options = crate::Options { strength: 0.05, tolerance: Some(1e-3), ..crate::Options::default() };
        let (base, _) = crate::prepare(&mesh, &options).unwrap();
        let texel = crate::derivative::texel_size(&base, &map).unwrap();
        let test = crate::error_test(&base, &map, &options, texel);
        let trees = refine::refine(&base, &refine::Criterion::Error(&test), u64::MAX).unwrap();
        let edges = EdgeTable::new(&base);
        // Refined deep enough for leaves with midpoints on their sides.
        assert!(trees[0].leaves.len() > 100, "{}", trees[0].leaves.len());
        let drawn = drawn_alone(&trees[0]);
        assert!(drawn > trees[0].leaves.len() as u64);
        assert_eq!(drawn, subdivide::count_triangles(&edges, &trees));
    }

    #[test]
    fn growth_is_the_secants_and_extrapolates_from_the_end_nearer_the_goal() {
        let goal = goal(1_000_000);
        let k = 0.8;
        let seen = [0.8, 0.9].map(|s| {
            let t = tolerance_for(s * goal, k);
            (t, power_law(t, k).round() as u64)
        });
        assert!((growth(&seen, goal).unwrap() - k).abs() < 1e-3);
        // A first full run over the budget, the other end the unrefined
        // run, off the power law (another regime): the step goes from the
        // run over the budget, by the growth.
        let run = |t: f32, c: u64| Run { tolerance: t, count: Some(c), trees: Vec::new(), record: None };
        let over = tolerance_for(1.05 * goal, k);
        let (hi, lo) = (run(10.0, 1_000), run(over, power_law(over, k).round() as u64));
        let t = next_tolerance(&hi, Some(&lo), goal, false, Some(k));
        assert!((power_law(t, k) / goal - 1.0).abs() < 1e-3, "{}", power_law(t, k) / goal);
        // Without a growth, the log-log interpolation between the ends is
        // off by more than the window.
        let t = next_tolerance(&hi, Some(&lo), goal, false, None);
        assert!((power_law(t, k) / goal - 1.0).abs() > 0.01, "{}", power_law(t, k) / goal);
    }

    /// A count growing exactly as `tolerance^-k`, and its inverse.
    fn power_law(t: f32, k: f64) -> f64 {
        1e3 * (t as f64).powf(-k)
    }
    fn tolerance_for(count: f64, k: f64) -> f32 {
        (count / 1e3).powf(-1.0 / k) as f32
    }

    #[test]
    fn the_secant_lands_on_a_power_law() {
        let goal = goal(1_000_000);
        for k in [0.6, 0.9, 1.3, 2.0] {
            // Two runs under the goal, or one on each side.
            for shares in [[0.5, 0.8], [0.7, 1.3]] {
                let seen = shares.map(|s| {
                    let t = tolerance_for(s * goal, k);
                    (t, power_law(t, k).round() as u64)
                });
                let t = secant(&seen, goal).expect("a plausible growth");
                let c = power_law(t, k);
                assert!((c / goal - 1.0).abs() < 1e-3, "k {k}, {shares:?}: {c} for {goal}");
            }
        }
    }

    #[test]
    fn the_secant_needs_two_runs_near_the_goal_and_a_plausible_growth() {
        let goal = goal(1_000_000);
        // One run near, the other 20x away: no secant.
        assert_eq!(secant(&[(1e-3, 900_000), (1e-1, 50_000)], goal), None);
        // The count falling as the tolerance falls: no secant.
        assert_eq!(secant(&[(1e-3, 900_000), (2e-3, 950_000)], goal), None);
        // The nearest two are used: the far run changes nothing.
        let near = [(1e-3f32, 900_000u64), (9e-4, 990_000)];
        let with_far = [near[0], (1e-1, 50_000), near[1]];
        assert_eq!(secant(&near, goal), secant(&with_far, goal));
    }
}
