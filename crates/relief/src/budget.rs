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

use crate::edges::EdgeTable;
use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::refine::{self, ErrorTest, Record, Tree};
use crate::repair::Repair;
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
}

/// Refines `mesh` worst first to at most `target` output triangles; the
/// test's tolerance is the floor (`0` for none) and is left at the one
/// used.
pub fn refine(mesh: &Mesh, edges: &EdgeTable, test: &mut ErrorTest, target: u64, repair: Repair) -> Result<Found> {
    let floor = test.tolerance;
    let mut runs = 0;
    // Each run replays the decisions of the last fitting one (made at a
    // larger tolerance) where they stand.
    let mut run = |tolerance: f32, previous: Option<&Record>| -> Result<Run> {
        runs += 1;
        test.tolerance = tolerance;
        let (mut trees, record) = match refine::refine_replaying(mesh, test, target, previous) {
            Ok(done) => done,
            Err(Error::TooManyTriangles { .. }) => {
                return Ok(Run { tolerance, count: None, trees: Vec::new(), record: None });
            }
            Err(e) => return Err(e),
        };
        let count = Some(verify::verify_counting(mesh, edges, &mut trees, test, repair));
        Ok(Run { tolerance, count, trees, record: Some(record) })
    };
    // Nothing splits at the worst root's deviation: the coarsest answer.
    let mut hi = run(f32::MAX, None)?;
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
        let r = run(floor, hi.record.as_ref())?;
        if r.fits(target) {
            return Ok(finish(r, runs));
        }
        lo = Some(r);
    }
    // Nothing splits at any tolerance from the worst root's deviation up.
    hi.tolerance = worst_left(&hi.trees).max(f32::MIN_POSITIVE);
    let found = search(hi, lo, target, &mut run)?;
    Ok(finish(found, runs))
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
    run: &mut impl FnMut(f32, Option<&Record>) -> Result<Run>,
) -> Result<Run> {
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
        let guess = match secant(&seen, goal) {
            Some(t) if stalls == 0 && inside(t) => t,
            _ => next_tolerance(&hi, lo.as_ref(), goal, stalls >= 2),
        };
        if !inside(guess) {
            break;
        }
        let nearest = seen.iter().map(|p| distance(p.1, goal)).fold(f64::INFINITY, f64::min);
        let r = run(guess, hi.record.as_ref())?;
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
    let mut near: Vec<(f32, u64)> = seen.iter().copied().filter(|p| distance(p.1, goal) <= 4f64.ln()).collect();
    near.sort_by(|a, b| distance(a.1, goal).total_cmp(&distance(b.1, goal)));
    let [(ta, ca), (tb, cb)] = [*near.first()?, *near.get(1)?].map(|(t, c)| (t as f64, c as f64));
    if ta == tb {
        return None;
    }
    let k = (cb / ca).ln() / (ta / tb).ln();
    if !(0.25..=4.0).contains(&k) {
        return None;
    }
    Some((ta * (ca / goal).powf(1.0 / k)) as f32)
}

impl Run {
    /// True when the run's output has at most `target` triangles.
    fn fits(&self, target: u64) -> bool {
        self.count.is_some_and(|c| c <= target)
    }
}

/// The output of a run: its trees and the deviation its leaves leave;
/// `runs` were made in all.
fn finish(run: Run, runs: usize) -> Found {
    let left = worst_left(&run.trees);
    Found { trees: run.trees, left, runs }
}

/// The largest estimated deviation over the leaves of `trees`.
fn worst_left(trees: &[Tree]) -> f32 {
    trees.iter().map(|t| t.max_error).fold(0.0f32, f32::max)
}

/// The next tolerance to try, below the fitting `hi` and above the
/// failing `lo` (if known): log-log interpolation between them towards
/// `goal`, or their geometric midpoint when bisecting or when `lo`'s count is
/// unknown; with no `lo` yet, extrapolation as if the count grew like
/// `1 / tolerance`.
fn next_tolerance(hi: &Run, lo: Option<&Run>, goal: f64, bisect: bool) -> f32 {
    let (t_hi, c_hi) = (hi.tolerance as f64, hi.count.unwrap_or(1).max(1) as f64);
    let Some(lo) = lo else {
        // At most a factor 1024 per step: an overshoot costs little, as a
        // run stops once its leaves alone exceed the budget.
        return (t_hi * (c_hi / goal).max(1.0 / 1024.0)) as f32;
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
    let s = (goal.ln() - c_hi.ln()) / (c_lo.ln() - c_hi.ln());
    (t_hi.ln() + s.clamp(0.0, 1.0) * (t_lo.ln() - t_hi.ln())).exp() as f32
}

#[cfg(test)]
mod tests {
    use super::*;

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
