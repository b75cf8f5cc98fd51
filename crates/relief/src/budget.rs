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
//! power of the tolerance, so it interpolates in log-log between a tolerance
//! that fits and one that does not, bisecting whenever a step fails to
//! halve the bracket; it stops within one percent below `N`. Every
//! evaluation is deterministic, so the result is too.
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

/// Refines `mesh` worst first to at most `target` output triangles; the
/// test's tolerance is the floor (`0` for none) and is left at the one
/// used. Returns the trees (balanced and checked as the repair needs) and
/// the estimated deviation left.
pub fn refine(
    mesh: &Mesh,
    edges: &EdgeTable,
    test: &mut ErrorTest,
    target: u64,
    repair: Repair,
) -> Result<(Vec<Tree>, f32)> {
    let floor = test.tolerance;
    // Each run replays the decisions of the last fitting one (made at a
    // larger tolerance) where they stand.
    let mut run = |tolerance: f32, previous: Option<&Record>| -> Result<Run> {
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
            return Ok(finish(r));
        }
        lo = Some(r);
    }
    // Nothing splits at any tolerance from the worst root's deviation up.
    hi.tolerance = worst_left(&hi.trees).max(f32::MIN_POSITIVE);
    Ok(finish(search(hi, lo, target, &mut run)?))
}

/// Narrows the bracket between `hi` (fits) and `lo` (does not, or not yet
/// found) until `hi` is close below the budget; returns the best fitting
/// run.
fn search(
    mut hi: Run,
    mut lo: Option<Run>,
    target: u64,
    run: &mut impl FnMut(f32, Option<&Record>) -> Result<Run>,
) -> Result<Run> {
    let mut bisect = false;
    // The fitting run before `hi`, for the count's growth between them.
    let mut before_hi: Option<(f32, u64)> = None;
    for _ in 0..MAX_RUNS {
        match hi.count {
            Some(count) if (count as f64) < CLOSE * target as f64 => {}
            _ => break,
        }
        let growth = before_hi.and_then(|b| growth(b, (hi.tolerance, hi.count?), target));
        let guess = next_tolerance(&hi, lo.as_ref(), target, bisect, growth);
        if !(guess < hi.tolerance && lo.as_ref().is_none_or(|l| guess > l.tolerance)) {
            break;
        }
        let before = lo.as_ref().map(|l| (hi.tolerance / l.tolerance).ln());
        let r = run(guess, hi.record.as_ref())?;
        if r.fits(target) {
            before_hi = hi.count.map(|c| (hi.tolerance, c));
            hi = r;
        } else {
            lo = Some(r);
        }
        let after = lo.as_ref().map(|l| (hi.tolerance / l.tolerance).ln());
        bisect = matches!((before, after), (Some(b), Some(a)) if a * 2.0 > b) && !bisect;
    }
    Ok(hi)
}

impl Run {
    /// True when the run's output has at most `target` triangles.
    fn fits(&self, target: u64) -> bool {
        self.count.is_some_and(|c| c <= target)
    }
}

/// The output of a run: its trees and the deviation its leaves leave.
fn finish(run: Run) -> (Vec<Tree>, f32) {
    let left = worst_left(&run.trees);
    (run.trees, left)
}

/// The largest estimated deviation over the leaves of `trees`.
fn worst_left(trees: &[Tree]) -> f32 {
    trees.iter().map(|t| t.max_error).fold(0.0f32, f32::max)
}

/// How the count grows as the tolerance falls, as the exponent `k` of
/// `count ~ tolerance^-k` between two fitting runs `(tolerance, count)`:
/// `None` unless both are within a factor 4 of `target` (coarser runs are
/// in another regime) and `k` is plausible.
fn growth(a: (f32, u64), b: (f32, u64), target: u64) -> Option<f64> {
    let near = |c: u64| c as f64 * 4.0 >= target as f64;
    if !(near(a.1) && near(b.1)) || a.0 == b.0 {
        return None;
    }
    let k = (b.1 as f64 / a.1 as f64).ln() / (a.0 as f64 / b.0 as f64).ln();
    (0.25..=4.0).contains(&k).then_some(k)
}

/// The next tolerance to try, below the fitting `hi` and above the
/// failing `lo` (if known): log-log interpolation towards `target`, or the
/// geometric midpoint when bisecting or when `lo`'s count is unknown; with
/// no `lo` yet, extrapolation by the `growth` measured between the last two
/// fitting runs, or as if the count grew like `1 / tolerance` (measured on
/// the Blender peer job, `--budget 1500000`, the growth was 0.89, and
/// using it saved one of four runs).
fn next_tolerance(hi: &Run, lo: Option<&Run>, target: u64, bisect: bool, growth: Option<f64>) -> f32 {
    let (t_hi, c_hi) = (hi.tolerance as f64, hi.count.unwrap_or(1).max(1) as f64);
    // Aim at the middle of the window the search stops in, so that an
    // interpolation a little off still lands inside it (on the peer job
    // and the gravel map, ten budgets from 10k to 1.5M took 54 runs, 58
    // aiming at 99.9%).
    let goal = (1.0 + CLOSE) / 2.0 * target as f64;
    let Some(lo) = lo else {
        // At most a factor 1024 per step: an overshoot costs little, as a
        // run stops once its leaves alone exceed the budget.
        let k = growth.unwrap_or(1.0);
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
    let s = (goal.ln() - c_hi.ln()) / (c_lo.ln() - c_hi.ln());
    (t_hi.ln() + s.clamp(0.0, 1.0) * (t_lo.ln() - t_hi.ln())).exp() as f32
}
