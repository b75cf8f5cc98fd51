//! Deciding where to split (the seed's "Determining Triangle Subdivision").
//!
//! Input: the base mesh, its derivative map and the split options.
//! Output: per base triangle a [`Tree`]: the leaves of its 1-to-4 quadtree,
//! the interior vertices the splits make (each with the edge it splits) and
//! the split points on each of its three sides. No mesh is built here.
//!
//! The test (DESIGN.md's reading of the seed): a triangle splits while
//! `area * max_der > tolerance`, `area` its 3D area in texels and `max_der`
//! the largest derivative over the texels it covers, found by scan-converting
//! it in texture space. The scan is conservative: every texel the triangle
//! touches counts, so a triangle smaller than a texel still tests the texels
//! under its corners; wrapping follows the map. The scan stops at the first
//! texel above `tolerance / area`, which is the seed's "pre-computed
//! threshold".
//!
//! The error mode ([`ErrorTest::decide`]) asks how far a triangle is from
//! the displaced surface. One over the tolerance is not always split in
//! four: if cutting it at one or two of its side midpoints (drawn as the
//! repair's red-green pattern for them) brings every piece within the
//! tolerance, it stays a leaf with those midpoints as vertices
//! ([`Split::Cut`]). The neighbour across a cut side sees the midpoint as a
//! T-junction and the repair cuts it too, so a cut costs one or two
//! triangles where a split costs three plus up to three more in the
//! neighbours: measured by the scorer, a third fewer triangles at equal
//! error on the noise and bricks planes. A cut whose midpoints move the
//! interpolation by less than the node is over the tolerance cannot bring
//! it within, and is passed over unscanned.
//!
//! Uniform subdivision needs no decisions: [`uniform_tree`] is the one
//! tree every base triangle has, built once.
//!
//! Invariants: the work per base triangle is independent (run in parallel,
//! results in triangle order); the total number of leaves never exceeds the
//! cap without the run ending in [`Error::TooManyTriangles`].

use std::sync::atomic::{AtomicU64, Ordering};

use glam::Vec2;
use rayon::prelude::*;

use crate::derivative::DerivativeMap;
use crate::deviation::{Deviation, HeightCache, Peak, ScanMemo, ScanSize};
use crate::error::{Error, Result};
use crate::finite::{bounds, greater, lesser, whole};
use crate::jobs::{self, Pool};
use crate::key_map::KeySet;
use crate::keys::{Pass, VertexKeys};
use crate::lattice::{self, Key};
use crate::mesh::Mesh;
use crate::repair::{self, Flat};

/// The refinement of one base triangle.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Tree {
    /// Leaf triangles, corners in the base triangle's winding.
    pub leaves: Vec<[Key; 3]>,
    /// Vertices made inside the triangle: `[vertex, end, end]` of the edge
    /// each one splits, in creation order (parents before children).
    pub interior: Vec<[Key; 3]>,
    /// Per side, the split points' distances from the side's first corner.
    pub side_points: [Vec<u32>; 3],
    /// Per leaf (aligned with `leaves`), how it was last found within the
    /// tolerance: the sides drawn with their midpoints, as bits (0 for a
    /// whole leaf, the cut sides for a [`Split::Cut`]), [`LONG`] or
    /// [`UNTESTED`]. A leaf still drawn so needs no second look in the
    /// repair check.
    pub tested: Vec<u8>,
    /// The error mode's largest estimated deviation over the leaves (0 in
    /// the derivative mode).
    pub max_error: f32,
    /// Whether `tested` says how the repair draws every leaf: the marks the
    /// repair check leaves (see [`crate::verify`]), where each leaf's bits
    /// are exactly its sides holding their midpoint and nothing more, or
    /// [`LONG`]. Subdivision then draws those leaves without looking up
    /// their sides' vertices.
    pub drawn: bool,
}

/// [`Tree::tested`] of a leaf never tested as it is drawn.
pub const UNTESTED: u8 = u8::MAX;

/// [`Tree::tested`] of a leaf found within the tolerance with a side
/// holding more vertices than its midpoint (drawn as no cut is), which the
/// repair check looks at again whenever its sides change.
pub const LONG: u8 = 0x80;

/// The seed's split test over a derivative map.
pub struct SplitTest<'a> {
    map: &'a DerivativeMap,
    row_max: Vec<f32>,
    max: f32,
    tolerance: f64,
    /// World area of one texel.
    texel_area: f64,
    max_level: u32,
}

impl<'a> SplitTest<'a> {
    /// A test with the given `tolerance` (> 0) and deepest level.
    pub fn new(map: &'a DerivativeMap, tolerance: f64, texel_size: f64, max_level: u32) -> Self {
        let row_max: Vec<f32> =
            map.values.chunks_exact(map.width).map(|r| r.iter().fold(0.0f32, |a, &b| a.max(b))).collect();
        let max = row_max.iter().fold(0.0f32, |a, &b| a.max(b));
        SplitTest {
            map,
            row_max,
            max,
            tolerance,
            texel_area: texel_size * texel_size,
            max_level: max_level.min(lattice::MAX_LEVEL),
        }
    }

    /// Whether a triangle with texel-space corners `p` and `area` (in
    /// texels) splits.
    pub fn splits(&self, p: [Vec2; 3], area: f64) -> bool {
        if area * self.max as f64 <= self.tolerance {
            return false;
        }
        self.any_above(p, (self.tolerance / area) as f32)
    }

    /// True when a texel the triangle touches exceeds `threshold`.
    fn any_above(&self, p: [Vec2; 3], threshold: f32) -> bool {
        let (w, h) = (self.map.width as i64, self.map.height as i64);
        let (lo, hi) = bounds(p);
        // Texel-space points of finite UVs: `whole` converts them.
        let (j0, j1) = (whole(lo.y.floor()), whole(hi.y.floor()));
        // Inside one texel (common among the leaves of jobs finer than
        // their map): that texel alone.
        let i0 = whole(lo.x.floor());
        let i1 = whole(hi.x.floor());
        if j0 == j1 && i0 == i1 {
            return self.map.get(i0, j0) > threshold;
        }
        // Within 2 x 2 texels (most other leaves of such jobs): when none
        // of the box's texels is above, none the triangle touches is (they
        // are among them); else the scan below tells.
        if j1 - j0 <= 1 && i1 - i0 <= 1 {
            let (a, b) = (greater(self.map.get(i0, j0), self.map.get(i1, j0)), self.map.get(i0, j1));
            let box_max = greater(greater(a, b), self.map.get(i1, j1));
            if box_max <= threshold {
                return false;
            }
        }
        if j1 - j0 >= 2 * h || (hi.x - lo.x) as i64 >= 2 * w {
            // Covers the map several times over: every texel counts.
            return self.max > threshold;
        }
        for j in j0..=j1 {
            let Some((x0, x1)) = slab_extent(p, j as f32, (j + 1) as f32) else {
                continue;
            };
            let (i0, i1) = (whole(x0.floor()), whole(x1.floor()));
            if i1 - i0 + 1 >= w {
                if self.row_max[self.map.wrap.index(j, self.map.height)] > threshold {
                    return true;
                }
                continue;
            }
            // Most rows lie on the map: a slice of the row, not a wrap of
            // every texel's indices.
            let (w, row) = (self.map.width, self.map.wrap.index(j, self.map.height) * self.map.width);
            let above = match (usize::try_from(i0), usize::try_from(i1)) {
                (Ok(a), Ok(b)) if b < w => self.map.values[row + a..=row + b].iter().any(|&v| v > threshold),
                _ => (i0..=i1).any(|i| self.map.values[row + self.map.wrap.index(i, w)] > threshold),
            };
            if above {
                return true;
            }
        }
        false
    }
}

/// `4^level` (an area's shrink at `level`), made exactly as the power of
/// two it is: `powi` is a library call, and this runs for every node.
fn four_to_the(level: u32) -> f64 {
    f64::from_bits((1023 + 2 * level.min(500) as u64) << 52)
}

/// The x extent of triangle `p` within the slab `y0 <= y <= y1`.
fn slab_extent(p: [Vec2; 3], y0: f32, y1: f32) -> Option<(f32, f32)> {
    let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
    let mut extend = |x: f32| {
        lo = lesser(lo, x);
        hi = greater(hi, x);
    };
    for k in 0..3 {
        let (a, b) = (p[k], p[(k + 1) % 3]);
        if (y0..=y1).contains(&a.y) {
            extend(a.x);
        }
        for yc in [y0, y1] {
            if (a.y - yc) * (b.y - yc) < 0.0 {
                extend(a.x + (yc - a.y) / (b.y - a.y) * (b.x - a.x));
            }
        }
    }
    (lo <= hi).then_some((lo, hi))
}

/// Counts leaves across threads and stops the run at the cap.
pub struct Budget {
    used: AtomicU64,
    cap: u64,
}

impl Budget {
    /// A budget of `cap` leaves.
    pub fn new(cap: u64) -> Self {
        Budget { used: AtomicU64::new(0), cap }
    }

    fn take(&self, n: u64) -> Result<()> {
        let before = self.used.fetch_add(n, Ordering::Relaxed);
        if before + n > self.cap {
            return Err(Error::TooManyTriangles { limit: self.cap });
        }
        Ok(())
    }
}

/// How refinement decides to split.
pub enum Criterion<'a> {
    /// The seed's test: `area * max_derivative > tolerance`.
    Derivative(SplitTest<'a>),
    /// Estimated world-space deviation above `tolerance`.
    Error(&'a ErrorTest<'a>),
    /// Every triangle down to this level: uniform subdivision, the baseline.
    Uniform { max_level: u32, width: usize, height: usize },
}

/// The error-driven test with its per-base-triangle curvature terms.
pub struct ErrorTest<'a> {
    pub deviation: Deviation<'a>,
    /// A vector map's other channels: a node's estimate is the largest of
    /// every channel's (so each component stays within the tolerance).
    pub extra: Vec<Deviation<'a>>,
    pub tolerance: f32,
    /// Per base triangle, [`crate::deviation::curvature_term`] at level 0.
    pub curvature: Vec<f32>,
    /// Per base triangle, [`crate::deviation::spread_term`] at level 0.
    pub spread: Vec<f32>,
    /// Per base triangle, its flat triangle: cuts choose diagonals on it
    /// as the repair does.
    pub flats: Vec<Flat>,
    /// The height that does not move.
    pub midlevel: f32,
    pub max_level: u32,
}

/// Cuts are tried only for nodes within this factor of the tolerance: a
/// cut halves at most two sides, which divides a smooth interpolation error
/// by less than the four of a 1-to-4 split, so beyond it they cannot do and
/// would only cost scans.
const CUT_RANGE: f32 = 4.0;

impl ErrorTest<'_> {
    /// The estimated deviation of a node; `stop` ends a scan early (the
    /// caller only needs to know it exceeds the tolerance).
    pub fn estimate(&self, t: usize, node: &Node, stop: bool) -> f32 {
        self.estimate_until(t, node, if stop { self.tolerance } else { f32::INFINITY }, None)
    }

    /// The estimated deviation of a node, the scan ending early once it is
    /// over `limit`; the map's scans and heights are shared through
    /// `memos` (the other channels of a vector map have their own heights,
    /// and are rare).
    fn estimate_until(&self, t: usize, node: &Node, limit: f32, memos: Option<&mut Memos>) -> f32 {
        let mut worst = self.channel_estimate(&self.deviation, t, node, limit, memos);
        for channel in &self.extra {
            if worst > limit {
                break;
            }
            worst = worst.max(self.channel_estimate(channel, t, node, limit, None));
        }
        worst
    }

    /// The error mode's decision for a node, and the estimate of what it
    /// leaves (the node's, or the worst piece's): a node within the
    /// tolerance stays whole; one over it but within [`CUT_RANGE`] times it
    /// is cut at one or two side midpoints if some such cut brings every
    /// piece within the tolerance (one or two triangles more, and one cut
    /// in each neighbour across, instead of three and up to three);
    /// otherwise it splits in four.
    /// `siblings` carries scans between the children of one node.
    pub fn decide(&self, t: usize, node: &Node, siblings: &mut Siblings) -> (Split, f32) {
        let d = self.decide_recorded(t, node, siblings);
        (d.split, d.estimate)
    }

    /// [`ErrorTest::decide`] with what a replay at a smaller tolerance
    /// checks it by.
    fn decide_recorded(&self, t: usize, node: &Node, siblings: &mut Siblings) -> Decided {
        siblings.start(node);
        // The corners the memo's keys are made of, placed once.
        let tiled = self.deviation.into_tile(node.uv);
        let decision = self.decide_with(t, node, tiled, &mut siblings.work);
        siblings.hand_on(node, tiled);
        decision
    }

    /// [`ErrorTest::decide_recorded`] with the decision's memo and the
    /// node's tiled corners.
    fn decide_with(&self, t: usize, node: &Node, tiled: [Vec2; 3], work: &mut Work) -> Decided {
        let can_split = node.level < self.max_level;
        let limit = if can_split { CUT_RANGE * self.tolerance } else { f32::INFINITY };
        let e = self.estimate_until(
            t,
            node,
            limit,
            Some(&mut Memos { scans: &mut work.scans, heights: &mut work.heights }),
        );
        let decided = |split, estimate, need| Decided { split, estimate, node: e, need };
        if !can_split || e <= self.tolerance {
            return decided(Split::Keep, e, e);
        }
        if e > limit {
            return decided(Split::Four, e, e);
        }
        match self.first_cut(t, node, e, tiled, work) {
            Some((cut, worst, need)) => decided(Split::Cut(cut), worst, need),
            None => decided(Split::Four, e, e),
        }
    }

    /// The first cut (single sides longest first, then pairs) whose pieces
    /// are all within the tolerance, with the worst piece's estimate and
    /// the least tolerance the cut passes at (its worst piece, fix and
    /// peak: see [`Decided::need`]); `e` is the node's, `tiled` its tiled
    /// corners; `pieces` is scratch.
    fn first_cut(
        &self,
        t: usize,
        node: &Node,
        e: f32,
        tiled: [Vec2; 3],
        work: &mut Work,
    ) -> Option<([bool; 3], f32, f32)> {
        let Work { scans, heights, pieces, memo } = work;
        let fixes = self.midpoint_fixes(node, tiled, heights);
        let strength = self.deviation.strength();
        // Every candidate below cuts at some of the sides, and all the
        // sides are cut by some: when even the largest fix leaves the node
        // over the tolerance, every candidate fails its first gate, and
        // nothing else need be made: 110 K of the 194 K decisions that try
        // cuts and split in four on the Blender peer job (callgrind
        // `--threads 1` 9.19 -> 8.94 G).
        if let Some(fixes) = fixes {
            let largest = fixes.iter().fold(0.0f32, |a, f| greater(a, f.abs() * strength));
            if e - largest > self.tolerance {
                return None;
            }
        }
        let length: [f32; 3] = std::array::from_fn(|s| (node.uv[(s + 1) % 3] - node.uv[s]).length_squared());
        let mut sides = [0, 1, 2];
        sides.sort_by(|&a, &b| length[b].total_cmp(&length[a]));
        // Side `s` alone (`v`), or the two others.
        let cut = |s: usize, v: bool| {
            let mut c = [!v; 3];
            c[s] = v;
            c
        };
        let singles = [cut(sides[0], true), cut(sides[1], true), cut(sides[2], true)];
        let pairs = [cut(sides[0], false), cut(sides[1], false), cut(sides[2], false)];
        // Candidates share pieces (12 distinct among their 15): each is
        // estimated once, and a candidate holding a piece already known to
        // fail is passed over without a scan.
        memo.clear();
        let points = node.cut_points();
        // Where the node's scans found their largest differences (each
        // side's and the interior's), before the pieces' scans follow: the
        // memo started empty of interior scans ([`Siblings::start`] clears
        // it and hands on sides only), so the interior's is the node's.
        let (mut peaks, mut found) = ([Peak::default(); 4], 0);
        for (slot, peak) in peaks.iter_mut().zip(scans.peaks(tiled)) {
            (*slot, found) = (peak, found + 1);
        }
        let peaks = &peaks[..found];
        let flat = &self.flats[t];
        let second = |u: usize| flat.second_diagonal(node.keys[0], node.keys[1], u);
        for cut in singles.into_iter().chain(pairs) {
            // Passed over unscanned: a cut whose interpolation is still
            // over the tolerance at a point where the node's scans found a
            // difference. A cut moves the node's interpolation by hat
            // functions scaled by its midpoints' fixes (`cut_lift`): first
            // by at most its largest fix anywhere (a fifth of the bench's
            // piece scans), then by exactly its lift at the node's peaks
            // inside it or on sides the cut keeps whole, points its pieces'
            // scans see too (nine tenths of the failing cuts' samples that
            // remained). Pieces sample halved sides at other points than
            // the node, so now and then (a few in 10^5 cuts tried) theirs
            // would have missed the first test's difference and passed:
            // such a cut is rightly passed over.
            // The largest of the node's estimate less the fix and the
            // strays at the peaks: the cut is passed over when it is over
            // the tolerance (found in full: one pass over the peaks cost
            // fewer instructions on the Blender peer job than stopping at
            // the first stray over the tolerance and going on for cuts
            // that pass).
            let mut gate = 0.0f32;
            if let Some(fixes) = fixes {
                let fix = (0..3).filter(|&s| cut[s]).fold(0.0f32, |a, s| greater(a, fixes[s].abs() * strength));
                gate = e - fix;
                if gate > self.tolerance {
                    continue;
                }
                let off = off_diagonal(cut, second);
                let stray = |p: &Peak| match p.side.is_none_or(|k| !cut[k]) {
                    true => (p.delta - cut_lift(cut, off, fixes, p.weights)).abs() * strength,
                    false => 0.0,
                };
                gate = peaks.iter().fold(gate, |g, p| greater(g, stray(p)));
                if gate > self.tolerance {
                    continue;
                }
            }
            pieces.clear();
            let sets = node.cut_with(cut, &points, second, pieces);
            let sets = &sets[..pieces.len()];
            if sets.iter().any(|&set| memo.get(set).is_some_and(|e| e > self.tolerance)) {
                continue;
            }
            let mut worst = 0.0f32;
            for (piece, &set) in pieces.iter().zip(sets) {
                let e = memo.get(set).unwrap_or_else(|| {
                    let mut memos = Memos { scans: &mut *scans, heights: &mut *heights };
                    memo.put(set, self.estimate_until(t, piece, self.tolerance, Some(&mut memos)))
                });
                worst = greater(worst, e);
                if worst > self.tolerance {
                    break;
                }
            }
            if worst <= self.tolerance {
                return Some((cut, worst, gate.max(worst)));
            }
        }
        None
    }

    /// Per side, how far using its midpoint as a vertex moves the node's
    /// interpolation there: `h(mid) - mean of the side's ends` (unscaled;
    /// the cut's interpolation is the node's plus hat functions scaled by
    /// these, so the largest move anywhere is the largest of them). `None`
    /// for a vector map, whose other channels move too (no cut is passed
    /// over). `tiled` are the node's tiled corners; the heights come from,
    /// and go to, the tree's `heights`.
    fn midpoint_fixes(&self, node: &Node, tiled: [Vec2; 3], heights: &mut HeightCache) -> Option<[f32; 3]> {
        if !self.extra.is_empty() {
            return None;
        }
        let d = &self.deviation;
        let (keys, mids) = node.side_midpoints();
        let corners = d.heights_cached(node.keys, tiled, heights);
        let mids = d.heights_cached(keys, d.into_tile(mids), heights);
        Some(std::array::from_fn(|s| mids[s] - (corners[s] + corners[(s + 1) % 3]) * 0.5))
    }

    /// One channel's estimate.
    fn channel_estimate(
        &self,
        deviation: &Deviation,
        t: usize,
        node: &Node,
        limit: f32,
        mut memos: Option<&mut Memos>,
    ) -> f32 {
        let shrink = four_to_the(node.level) as f32;
        let uv = deviation.into_tile(node.uv);
        let (min, max) = deviation.height_range(uv);
        let lift = greater((max - self.midlevel).abs(), (min - self.midlevel).abs()) * deviation.strength();
        // Terms that do not depend on the scan: the base's bulge and the
        // bending of displacement along turning normals.
        let curvature = (self.curvature[t] + lift * self.spread[t]) / shrink;
        let bound = (max - min) * deviation.strength() + curvature;
        // A bound decides only a pass: over the tolerance, the scan says
        // by how much (cuts are tried within a range of it).
        let passes = |bound: f32| bound <= lesser(self.tolerance, limit) && limit < f32::INFINITY;
        if passes(bound) {
            return bound;
        }
        // Nothing for the scan to sample (the map term is 0): most nodes of
        // jobs finer than their map, whose scan set-up and corner heights
        // gained nothing (callgrind, Blender peer job: 10.37 -> 9.52 G).
        // The estimate is the curvature term; the corner bound below would
        // pass the same nodes, at a value above it.
        let size = deviation.scan_size(uv);
        if size == ScanSize::Nothing {
            if let Some(memos) = memos {
                memos.scans.forget_interior();
            }
            return curvature;
        }
        let h = match memos.as_deref_mut() {
            Some(memos) => deviation.heights_cached(node.keys, uv, memos.heights),
            None => deviation.heights(uv),
        };
        // Every difference the scan can find is between a texel of the
        // range and an interpolation of the corner heights, so the range's
        // ends against the corners' bound it more tightly.
        let (lo, hi) = (lesser(lesser(h[0], h[1]), h[2]), greater(greater(h[0], h[1]), h[2]));
        let tight = greater(greater(max - lo, hi - min), 0.0) * deviation.strength() + curvature;
        if passes(tight) {
            return tight;
        }
        // Too many texels to scan: the bound, which splits the node (or,
        // at the deepest level, is its estimate).
        if size == ScanSize::TooMany {
            if let Some(memos) = memos {
                memos.scans.forget_interior();
            }
            return tight;
        }
        let scans = memos.map(|m| &mut *m.scans);
        lesser(deviation.map_error(uv, h, limit - curvature, scans) + curvature, tight)
    }
}

/// For a cut of two sides, the side whose midpoint the quad's diagonal
/// leaves out; `second` as [`repair::red_green_with`] asks it.
fn off_diagonal(cut: [bool; 3], second: impl FnOnce(usize) -> bool) -> Option<usize> {
    if cut.iter().filter(|&&c| c).count() != 2 {
        return None;
    }
    let u = cut.iter().position(|&c| !c)?;
    // Diagonal b-ma leaves out side u + 1's midpoint, a-mb side u + 2's.
    Some(if second(u) { (u + 1) % 3 } else { (u + 2) % 3 })
}

/// How far a cut's interpolation lies above the node's at the point with
/// node weights `w`: its midpoints' hat functions scaled by their `fixes`.
/// A midpoint's hat is `2 min` of its side's end weights, except for the
/// one a two-side cut's diagonal leaves out (`off`), whose hat stops at
/// the diagonal: `2 clamp(w_apex - w_diagonal_end, 0, w_far_end)`.
fn cut_lift(cut: [bool; 3], off: Option<usize>, fixes: [f32; 3], w: [f32; 3]) -> f32 {
    let mut lift = 0.0;
    for s in (0..3).filter(|&s| cut[s]) {
        let (near, far) = (w[s], w[(s + 1) % 3]);
        let hat = match off {
            // Side s runs near -> far; for the off side, of the two cut
            // sides the apex is their shared corner.
            Some(o) if o == s => {
                let (apex, end) = if cut[(s + 2) % 3] { (near, far) } else { (far, near) };
                let diagonal = w[(s + 2) % 3];
                // Not `clamp`: weights a rounding below 0 would make its
                // bounds cross.
                lesser(greater(apex - diagonal, 0.0), end)
            }
            _ => lesser(near, far),
        };
        lift += 2.0 * hat * fixes[s];
    }
    lift
}

/// Scans handed from decision to decision within one base triangle: a
/// node's centre child has for sides the corner children's sides opposite
/// their corners, and depth first those are decided just before it, so
/// what they found of those sides starts the centre child's memo. One carry per level, as the corner children's own
/// subtrees come in between.
/// The decisions' memo lives here too, emptied for each decision rather
/// than made anew (its arrays are most of a kilobyte).
#[derive(Default)]
pub struct Siblings {
    work: Work,
    levels: Vec<ScanMemo>,
}

/// What a decision's estimates share: its side scans and the recent
/// heights (the other channels of a vector map share neither).
struct Memos<'a> {
    scans: &'a mut ScanMemo,
    heights: &'a mut HeightCache,
}

/// What a decision works in: its scan memo, the recent heights (kept
/// across decisions and trees: they are the map's, wherever asked) and its
/// cut trials' pieces.
#[derive(Default)]
struct Work {
    scans: ScanMemo,
    heights: HeightCache,
    /// The cut trials' pieces and their estimates (scratch kept from
    /// decision to decision: a fresh memo zeroed 256 bytes a decision).
    pieces: Vec<Node>,
    memo: Memo,
}

impl Siblings {
    /// Forgets the scans, for a new tree (heights stay true).
    fn reset(&mut self) {
        self.work.scans.clear();
        self.levels.iter_mut().for_each(ScanMemo::clear);
        self.work.pieces.clear();
    }

    /// Starts `node`'s decision's memo: its carry, or empty.
    fn start(&mut self, node: &Node) {
        match (node.child, self.levels.get_mut(node.level as usize)) {
            // The carry's few sides copied, not the memos swapped: a
            // swap moved both whole arrays, most of a kilobyte each.
            (3, Some(carry)) => self.work.scans.take_from(carry),
            _ => self.work.scans.clear(),
        }
    }

    /// After a corner child's decision: hands on its side opposite its
    /// corner from the decision's memo (keyed by the tiled corners `uv`).
    fn hand_on(&mut self, node: &Node, uv: [Vec2; 3]) {
        let k = node.child as usize;
        if k == 3 || node.level == 0 {
            return;
        }
        let level = node.level as usize;
        if self.levels.len() <= level {
            self.levels.resize_with(level + 1, ScanMemo::default);
        }
        let carry = &mut self.levels[level];
        if k == 0 {
            carry.clear();
        }
        self.work.scans.hand_on(uv[(k + 1) % 3], uv[(k + 2) % 3], carry);
    }
}

/// The estimates of one decision's cut pieces, by the set of the node's
/// six points (corners and side midpoints) each piece is made of, as bits
/// ([`Node::cut_with`]): one slot per set, found without a search (a list
/// searched by sorted corner keys was 2% of the Blender peer job's
/// instructions). A slot answers only when written in the current
/// decision, so a decision starts empty without clearing the table.
struct Memo {
    entries: [(u32, f32); 64],
    decision: u32,
}

impl Default for Memo {
    fn default() -> Self {
        Memo { entries: [(0, 0.0); 64], decision: 1 }
    }
}

impl Memo {
    /// Forgets every estimate, for the next decision.
    fn clear(&mut self) {
        self.decision = self.decision.wrapping_add(1);
        // After 2^32 decisions, stale slots could look current.
        if self.decision == 0 {
            *self = Memo::default();
        }
    }

    // A set of six bits is below 64 already; the mask tells the compiler,
    // so the look-up needs no bounds check.
    fn get(&self, set: u8) -> Option<f32> {
        let (decision, e) = self.entries[set as usize & 63];
        (decision == self.decision).then_some(e)
    }

    fn put(&mut self, set: u8, e: f32) -> f32 {
        self.entries[set as usize & 63] = (self.decision, e);
        e
    }
}

/// A triangle of a base triangle's quadtree, as a split decision sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Node {
    /// Lattice corners, in the base triangle's winding.
    pub keys: [Key; 3],
    /// Texel-space corners (`uv * (W, H)`).
    pub uv: [Vec2; 3],
    pub level: u32,
    /// Which of its parent's children it is (0, 1, 2 at the corners, 3 the
    /// centre; 0 for a root or a cut's piece).
    pub child: u8,
}

impl Node {
    /// The whole base triangle with texel-space corners `uv`.
    pub fn root(uv: [Vec2; 3]) -> Self {
        Node { keys: lattice::CORNERS, uv, level: 0, child: 0 }
    }

    /// The four children: corners 0, 1, 2, then the centre; the midpoints
    /// of sides 0, 1, 2 are `mid[0..3]`.
    pub fn children(&self) -> ([Node; 4], [Key; 3]) {
        let (k, p) = (self.keys, self.uv);
        let (m, q) = self.side_midpoints();
        let level = self.level + 1;
        let node = |keys, uv, child| Node { keys, uv, level, child };
        let children = [
            node([k[0], m[0], m[2]], [p[0], q[0], q[2]], 0),
            node([m[0], k[1], m[1]], [q[0], p[1], q[1]], 1),
            node([m[2], m[1], k[2]], [q[2], q[1], p[2]], 2),
            node([m[0], m[1], m[2]], [q[0], q[1], q[2]], 3),
        ];
        (children, m)
    }

    /// The midpoints of sides 0, 1, 2: lattice keys and texel-space points.
    fn side_midpoints(&self) -> ([Key; 3], [Vec2; 3]) {
        let (k, p) = (self.keys, self.uv);
        let m = std::array::from_fn(|i| {
            lattice::midpoint(k[i], k[(i + 1) % 3]).expect("levels stay above the lattice's resolution")
        });
        (m, std::array::from_fn(|i| (p[i] + p[(i + 1) % 3]) * 0.5))
    }

    /// The node's corners and side midpoints, as [`Node::cut`] draws from.
    pub fn cut_points(&self) -> CutPoints {
        let (m, q) = self.side_midpoints();
        let keys: [Key; 6] = std::array::from_fn(|i| if i < 3 { self.keys[i] } else { m[i - 3] });
        let uv = std::array::from_fn(|i| if i < 3 { self.uv[i] } else { q[i - 3] });
        CutPoints { keys, uv }
    }

    /// The triangles the repair draws for this node of the tree of base
    /// triangle `flat` with the midpoints of the flagged sides as vertices
    /// (see [`repair::red_green_with`]), appended to `out`; `points` are this
    /// node's [`Node::cut_points`]. They keep the node's level: each keeps
    /// one of its sides whole or nearly.
    pub fn cut(&self, sides: [bool; 3], points: &CutPoints, flat: &Flat, out: &mut Vec<Node>) {
        self.cut_with(sides, points, |u| flat.second_diagonal(self.keys[0], self.keys[1], u), out);
    }

    /// [`Node::cut`] with a two-side cut's diagonal given by `second` (as
    /// [`Flat::second_diagonal`] answers for this node); returns each
    /// piece's points among the node's six as a set of bits (a piece's
    /// name among one decision's candidates: see [`Memo`]), the first as
    /// many as it appended to `out` meaningful.
    fn cut_with(
        &self,
        sides: [bool; 3],
        points: &CutPoints,
        second: impl FnOnce(usize) -> bool,
        out: &mut Vec<Node>,
    ) -> [u8; 4] {
        let mut triangles = [[0; 3]; 4];
        let n = repair::red_green_with(sides, second, &mut triangles);
        out.extend(triangles[..n].iter().map(|t| Node {
            keys: t.map(|i| points.keys[i]),
            uv: t.map(|i| points.uv[i]),
            level: self.level,
            child: 0,
        }));
        triangles.map(|t| t.iter().fold(0, |set, &i| set | 1 << i))
    }
}

/// A node's corners (0, 1, 2) and side midpoints (3 + side): lattice keys
/// and texel-space points, made once per decision for all the cuts it
/// tries.
pub struct CutPoints {
    keys: [Key; 6],
    uv: [Vec2; 6],
}

/// Refines every base triangle of `mesh` by `criterion` (in parallel;
/// deterministic).
pub fn refine(mesh: &Mesh, criterion: &Criterion, max_triangles: u64) -> Result<Vec<Tree>> {
    refine_with(mesh, criterion, max_triangles, &crate::progress::Silent)
}

/// [`refine`], reporting each finished base triangle to `progress`.
pub fn refine_with(
    mesh: &Mesh,
    criterion: &Criterion,
    max_triangles: u64,
    progress: &dyn crate::progress::Progress,
) -> Result<Vec<Tree>> {
    progress.stage("refine", mesh.triangles.len() as u64);
    let budget = Budget::new(max_triangles);
    let (w, h) = match criterion {
        Criterion::Derivative(test) => (test.map.width, test.map.height),
        Criterion::Error(test) => (test.deviation.width(), test.deviation.height_texels()),
        Criterion::Uniform { width, height, .. } => (*width, *height),
    };
    let scale = Vec2::new(w as f32, h as f32);
    let pool = Pool::<Scratch>::new();
    mesh.par_corner_triangles()
        .enumerate()
        .with_max_len(jobs::TREES_PER_JOB)
        .map_init(
            || pool.lend(),
            |scratch, (t, tri)| {
                let uv = tri.map(|k| mesh.uvs[k.uv as usize] * scale);
                match criterion {
                    Criterion::Derivative(test) => {
                        let [a, b, c] = tri.map(|k| mesh.positions[k.position as usize]);
                        let area = 0.5 * (b - a).cross(c - a).length() as f64 / test.texel_area;
                        build_tree_bisected_in(scratch, uv, &budget, |node| {
                            node.level < test.max_level && test.splits(node.uv, area / four_to_the(node.level))
                        })
                    }
                    Criterion::Uniform { max_level, .. } => {
                        build_tree_bisected_in(scratch, uv, &budget, |node| node.level < *max_level)
                    }
                    Criterion::Error(test) => error_tree(scratch, test, t, uv, &budget, &mut Replay::new(None, false)),
                }
            },
        )
        .inspect(|_| progress.advance(1))
        .collect()
}

/// The tree of uniform subdivision to `level`, which every base triangle
/// shares: it is made in lattice keys, and the uniform criterion looks at
/// nothing but a node's level, so [`refine`] with
/// [`Criterion::Uniform`] builds this same tree for every triangle (a test
/// checks it). Fails, before building anything, when `count` triangles of
/// it would exceed `max_triangles`.
pub fn uniform_tree(level: u32, count: usize, max_triangles: u64) -> Result<Tree> {
    let level = level.min(lattice::MAX_LEVEL);
    let leaves = (count as u128) << (2 * level);
    if leaves > max_triangles as u128 {
        return Err(Error::TooManyTriangles { limit: max_triangles });
    }
    let budget = Budget::new(u64::MAX);
    build_tree_bisected_in(&mut Scratch::default(), [Vec2::ZERO; 3], &budget, |node| node.level < level)
}

/// One error-mode run's decisions, made at `tolerance`: per base triangle,
/// each node's in the order they were made (depth first). A run at a
/// tolerance no larger replays them ([`refine_replaying`]).
pub struct Record {
    tolerance: f32,
    trees: Vec<Decisions>,
    /// How many of the run's decisions came from the record it replayed.
    pub replayed: usize,
}

impl Record {
    /// This record of the base triangles `sample` (in order) as one of
    /// all `triangles`, holding no decision for the others: a run of the
    /// whole mesh at its tolerance replays the sample's trees whole and
    /// decides the rest.
    pub fn spread(self, sample: &[u32], triangles: usize) -> Record {
        let mut trees = vec![Decisions::default(); triangles];
        for (&t, decided) in sample.iter().zip(self.trees) {
            trees[t as usize] = decided;
        }
        Record { trees, ..self }
    }
}

/// Trees of the base triangles `sample` (in order), as one of all
/// `triangles`: `None` for the others. With the record of the run that made
/// them, spread the same way, a run at its tolerance takes them as they are
/// ([`refine_replaying`]).
pub fn spread_trees(trees: Vec<Tree>, sample: &[u32], triangles: usize) -> Vec<Option<Tree>> {
    let mut spread = vec![None; triangles];
    for (&t, tree) in sample.iter().zip(trees) {
        spread[t as usize] = Some(tree);
    }
    spread
}

/// The error mode's refinement at `test`'s tolerance, replaying the
/// decisions of `previous` (made at a tolerance at least as large) that
/// stand at this one, and recording its own for the next run: the budget's
/// search runs the error mode at falling tolerances, each close to the
/// last, and most decisions are the same.
///
/// Why they stand, at a tolerance `t2 <= t1`:
/// - A node split in four at `t1` splits at `t2`. Its estimate was over
///   `4 t1` (a scan stopped there is a lower bound), or within it with
///   every cut failing on a piece, a fix or a peak over `t1`, so over `t2`.
/// - A leaf kept whole with an estimate within `t2` is kept with it: the
///   scan was complete, and is again.
/// - A cut whose [`Decided::need`] is within `t2` is made again: the cuts
///   tried before it failed over `t1`, and its own pieces, fix and peaks
///   are the same complete scans. One whose node is over `4 t2` splits.
///
/// Every other recorded leaf is decided again. Depth first, the recorded
/// nodes come in their recorded order, each new subtree right after its
/// root, which is what the replay walks. The trees are a fresh run's, but
/// where a scan's sample lies within a rounding of where it stops (a fresh
/// run may then try cuts where the replay splits); no leaf is ever left
/// over the tolerance.
///
/// At the record's own tolerance every decision stands, and the replay
/// builds the tree that made the record again: `built` (per base
/// triangle, or empty) holds such trees, taken as they are instead (the
/// budget's first run takes the sampled trees of the probe it was aimed
/// by, 170 K decisions on the Blender peer job: callgrind `--threads 1`,
/// 5.400 -> 5.361 G, the same bytes).
pub fn refine_replaying(
    mesh: &Mesh,
    test: &ErrorTest,
    max_triangles: u64,
    previous: Option<&Record>,
    built: Vec<Option<Tree>>,
) -> Result<(Vec<Tree>, Record)> {
    let all: Vec<u32> = (0..mesh.triangles.len() as u32).collect();
    refine_replaying_of(mesh, test, max_triangles, previous, &all, built)
}

/// [`refine_replaying`] of the base triangles `triangles` alone: their
/// trees in that order, and a record that only a run of the same
/// triangles replays (the budget's probes run on a sample of them).
pub fn refine_replaying_of(
    mesh: &Mesh,
    test: &ErrorTest,
    max_triangles: u64,
    previous: Option<&Record>,
    triangles: &[u32],
    mut built: Vec<Option<Tree>>,
) -> Result<(Vec<Tree>, Record)> {
    let previous = previous.filter(|r| r.tolerance >= test.tolerance && r.trees.len() == triangles.len());
    // Built trees are the record's run's, so this run's only at its
    // tolerance.
    if previous.is_none_or(|r| r.tolerance != test.tolerance) {
        built.clear();
    }
    built.resize_with(triangles.len(), || None);
    let budget = Budget::new(max_triangles);
    let scale = Vec2::new(test.deviation.width() as f32, test.deviation.height_texels() as f32);
    let pool = Pool::<Scratch>::new();
    let (trees, decisions): (Vec<Tree>, Vec<(Decisions, usize)>) = triangles
        .par_iter()
        .zip(built)
        .enumerate()
        .with_max_len(jobs::TREES_PER_JOB)
        .map_init(
            || pool.lend(),
            |scratch, (i, (&t, built))| {
                let recorded = previous.map(|r| &r.trees[i]);
                if let (Some(tree), Some(decided)) = (built, recorded) {
                    budget.take(tree.leaves.len() as u64)?;
                    return Ok((tree, (decided.clone(), decided.len())));
                }
                let t = t as usize;
                let uv = mesh.corners(t).map(|k| mesh.uvs[k.uv as usize] * scale);
                let mut replay = Replay::new(recorded, true);
                let tree = error_tree(scratch, test, t, uv, &budget, &mut replay)?;
                Ok((tree, (replay.decisions, replay.replayed)))
            },
        )
        .collect::<Result<Vec<_>>>()?
        .into_iter()
        .unzip();
    let replayed = decisions.iter().map(|d| d.1).sum();
    let trees_decided = decisions.into_iter().map(|d| d.0).collect();
    Ok((trees, Record { tolerance: test.tolerance, trees: trees_decided, replayed }))
}

/// Base triangle `t`'s tree in the error mode (texel-space corners `uv`),
/// its decisions walked alongside `replay`'s record.
fn error_tree(
    scratch: &mut Scratch,
    test: &ErrorTest,
    t: usize,
    uv: [Vec2; 3],
    budget: &Budget,
    replay: &mut Replay,
) -> Result<Tree> {
    // Nothing a tree's scans found is handed to the next tree.
    let mut siblings = std::mem::take(&mut scratch.siblings);
    siblings.reset();
    let mut worst = 0.0f32;
    let tree = build_tree_in(scratch, uv, budget, |node| {
        let d = replay.next(node, test).unwrap_or_else(|| test.decide_recorded(t, node, &mut siblings));
        replay.made(node, d);
        if d.split != Split::Four {
            worst = greater(worst, d.estimate);
        }
        d.split
    });
    scratch.siblings = siblings;
    Ok(Tree { max_error: worst, ..tree? })
}

/// Walking one base triangle's recorded decisions alongside its new run.
struct Replay<'a> {
    recorded: &'a Decisions,
    /// The next recorded node.
    cursor: Cursor,
    /// While inside a subtree the record does not hold: its root's level.
    new_below: Option<u32>,
    /// The recorded decision of the node being decided, if it has one.
    current: Option<Decided>,
    /// This run's decisions (if `record`), and how many came from the
    /// record.
    record: bool,
    decisions: Decisions,
    replayed: usize,
}

impl<'a> Replay<'a> {
    fn new(recorded: Option<&'a Decisions>, record: bool) -> Self {
        static NONE: Decisions = Decisions { tags: Vec::new(), values: Vec::new() };
        let recorded = recorded.unwrap_or(&NONE);
        let decisions = Decisions::default();
        Replay { recorded, cursor: Cursor::default(), new_below: None, current: None, record, decisions, replayed: 0 }
    }

    /// The decision for `node` at `test`'s tolerance, if its recorded one
    /// tells it; `None` to decide it.
    fn next(&mut self, node: &Node, test: &ErrorTest) -> Option<Decided> {
        self.current = None;
        if self.new_below.is_some_and(|level| node.level > level) {
            return None;
        }
        self.new_below = None;
        let r = self.recorded.read(&mut self.cursor)?;
        self.current = Some(r);
        let tolerance = test.tolerance;
        let stands = match r.split {
            Split::Four => Some(r),
            Split::Keep => (r.estimate <= tolerance || node.level >= test.max_level).then_some(r),
            Split::Cut(_) if r.node > CUT_RANGE * tolerance => {
                Some(Decided { split: Split::Four, estimate: r.node, ..r })
            }
            Split::Cut(_) => (r.need <= tolerance).then_some(r),
        };
        self.replayed += stands.is_some() as usize;
        stands
    }

    /// Records the decision made for `node`: a recorded leaf that now
    /// splits starts a subtree the record does not hold.
    fn made(&mut self, node: &Node, d: Decided) {
        if d.split == Split::Four && self.current.is_some_and(|r| r.split != Split::Four) {
            self.new_below = Some(node.level);
        }
        if self.record {
            self.decisions.push(d);
        }
    }
}

/// Builds one base triangle's quadtree, depth first, splitting the nodes
/// `split` says to.
pub fn build_tree(uv: [Vec2; 3], budget: &Budget, split: impl FnMut(&Node) -> bool) -> Result<Tree> {
    build_tree_bisected_in(&mut Scratch::default(), uv, budget, split)
}

/// [`build_tree`] in a worker's `scratch`.
fn build_tree_bisected_in(
    scratch: &mut Scratch,
    uv: [Vec2; 3],
    budget: &Budget,
    mut split: impl FnMut(&Node) -> bool,
) -> Result<Tree> {
    build_tree_in(scratch, uv, budget, |n| if split(n) { Split::Four } else { Split::Keep })
}

/// What becomes of a node.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Split {
    /// A leaf, drawn whole (unless neighbours cut it).
    Keep,
    /// A leaf with the midpoints of the flagged sides (one or two) as
    /// vertices: drawn as the repair's red-green pattern for them, and the
    /// neighbours across those sides are cut there too.
    Cut([bool; 3]),
    /// Four children.
    Four,
}

/// A decision of the error mode, with what a replay at a smaller
/// tolerance checks it by ([`refine_replaying`]).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Decided {
    split: Split,
    /// What it leaves: the node's estimate, or a cut's worst piece's.
    estimate: f32,
    /// The node's estimate.
    node: f32,
    /// A cut's: the least tolerance it passes at, the largest of its worst
    /// piece, the node's estimate less its fix and its strays at the
    /// node's peaks (each a scan's complete value). Nothing else of the
    /// cut depends on the tolerance.
    need: f32,
}

/// One base triangle's decisions in the order they were made, packed: a
/// tag each (its split) and only the values a replay checks it by — none
/// for a split in four, which always stands; one for a leaf kept whole,
/// its estimate, which is also its node's and its need; three for a cut.
/// About 5 bytes a decision instead of a [`Decided`]'s 16: the budget's
/// full runs record every decision (1.37 M on the Blender peer job), each
/// page faulted in (budget peer job: ~20.2 K -> ~16.4 K page faults, the
/// error mode's ~13.6 K).
#[derive(Clone, Debug, Default, PartialEq)]
struct Decisions {
    tags: Vec<u8>,
    values: Vec<f32>,
}

/// A [`Decisions`] tag: a split in four; a leaf kept whole is 0, a cut its
/// sides' bits.
const FOUR: u8 = 0x80;

/// Where a replay is in a [`Decisions`]: the next tag and value.
#[derive(Clone, Copy, Default)]
struct Cursor {
    tag: usize,
    value: usize,
}

impl Decisions {
    fn len(&self) -> usize {
        self.tags.len()
    }

    fn push(&mut self, d: Decided) {
        match d.split {
            Split::Four => self.tags.push(FOUR),
            Split::Keep => {
                self.tags.push(0);
                self.values.push(d.estimate);
            }
            Split::Cut(sides) => {
                self.tags.push(side_bits(sides));
                self.values.extend([d.estimate, d.node, d.need]);
            }
        }
    }

    /// The decision at `at`, moving `at` past it; `None` after the last.
    fn read(&self, at: &mut Cursor) -> Option<Decided> {
        let &tag = self.tags.get(at.tag)?;
        at.tag += 1;
        let v = |k: usize| self.values[at.value + k];
        let d = match tag {
            // A split in four's values are never read: it stands whatever
            // the tolerance, and leaves nothing.
            FOUR => return Some(Decided { split: Split::Four, estimate: 0.0, node: 0.0, need: 0.0 }),
            0 => Decided { split: Split::Keep, estimate: v(0), node: v(0), need: v(0) },
            bits => Decided {
                split: Split::Cut(std::array::from_fn(|s| bits & 1 << s != 0)),
                estimate: v(0),
                node: v(1),
                need: v(2),
            },
        };
        at.value += if tag == 0 { 1 } else { 3 };
        Some(d)
    }
}

/// A cut's sides as bits, side `s` at bit `s` (a [`Tree::tested`] mark).
fn side_bits(sides: [bool; 3]) -> u8 {
    (0..3).filter(|&s| sides[s]).map(|s| 1u8 << s).sum()
}

/// [`build_tree`] with bisected leaves.
pub fn build_tree_with(uv: [Vec2; 3], budget: &Budget, split: impl FnMut(&Node) -> Split) -> Result<Tree> {
    build_tree_in(&mut Scratch::default(), uv, budget, split)
}

/// What building a tree uses besides the tree, kept by each worker from
/// tree to tree: the tree is built in `tree`'s arrays, which grow once per
/// worker, and copied out at about its size. Grown from empty in every
/// tree, the leaves doubled into fresh pages, copying as they went (7.7 K
/// of the derivative peer job's 18.7 K page faults were the trees').
#[derive(Default)]
pub struct Scratch {
    tree: Tree,
    seen: KeySet,
    stack: Vec<Node>,
    siblings: Siblings,
}

impl Scratch {
    /// Forgets the last tree (which may have ended in an error).
    fn start(&mut self, uv: [Vec2; 3]) {
        let t = &mut self.tree;
        t.leaves.clear();
        t.interior.clear();
        t.side_points.iter_mut().for_each(Vec::clear);
        t.tested.clear();
        self.seen.reset(self.seen.len());
        self.stack.clear();
        self.stack.push(Node::root(uv));
    }

    /// The tree built in `self.tree`, with a little room to grow.
    fn copy_tree(&self) -> Tree {
        let t = &self.tree;
        // With a sixteenth more room than the tree holds: the balance and
        // the repair check go on splitting leaves, and a tree copied at its
        // size doubled its arrays into fresh pages at their first split
        // (peer job: the check's page faults 5.0 K -> 2.6 K, the whole
        // process's 25.5-26.2 K -> 22.6-23.3 K, peak 95-97 -> 90-92 MB;
        // `bench speed --triangles 10000000`: repair check 1.19 -> 0.77 s).
        fn roomy<T: Clone>(v: &[T]) -> Vec<T> {
            let mut out = Vec::with_capacity(v.len() + v.len() / 16 + 8);
            out.extend_from_slice(v);
            out
        }
        Tree {
            leaves: roomy(&t.leaves),
            interior: roomy(&t.interior),
            side_points: t.side_points.clone(),
            tested: roomy(&t.tested),
            max_error: 0.0,
            drawn: false,
        }
    }
}

/// [`build_tree_with`] in a worker's `scratch`.
pub fn build_tree_in(
    scratch: &mut Scratch,
    uv: [Vec2; 3],
    budget: &Budget,
    mut split: impl FnMut(&Node) -> Split,
) -> Result<Tree> {
    scratch.start(uv);
    let Scratch { tree, seen, stack, .. } = scratch;
    let mut pending = 0u64;
    while let Some(node) = stack.pop() {
        let decision = split(&node);
        if decision != Split::Four {
            let mut bits = 0;
            if let Split::Cut(sides) = decision {
                bits = side_bits(sides);
                for side in (0..3).filter(|&s| sides[s]) {
                    let (a, b) = (node.keys[side], node.keys[(side + 1) % 3]);
                    let m = lattice::midpoint(a, b).expect("levels stay above the lattice's resolution");
                    tree.register(seen, m, a, b);
                }
            }
            tree.leaves.push(node.keys);
            tree.tested.push(bits);
            pending += 1;
            if pending == 4096 {
                budget.take(std::mem::take(&mut pending))?;
            }
            continue;
        }
        let (children, mid) = node.children();
        tree.register_split(seen, node.keys, mid);
        stack.extend(children.into_iter().rev());
    }
    budget.take(pending)?;
    Ok(scratch.copy_tree())
}

impl Tree {
    /// One pass over the leaves with their test marks: `keep(leaf, mark,
    /// keys)` gives the mark a leaf keeps, or `None` to split it in four.
    /// A split's children are untested, and its midpoints are registered
    /// and join `keys` (all the vertices the tree can see; they double as
    /// the set of interior vertices registered), so later leaves of the
    /// pass see them. True if any leaf split.
    pub(crate) fn split_leaves(
        &mut self,
        keys: &mut VertexKeys,
        pass: Pass,
        mut keep: impl FnMut(&[Key; 3], u8, &VertexKeys) -> Option<u8>,
    ) -> bool {
        // A tree built without test marks (not by refinement) is untested.
        self.tested.resize(self.leaves.len(), UNTESTED);
        // A leaf whose sides got no vertex since this kind of pass last
        // began would be decided as it was then: it keeps its mark.
        keys.begin(pass);
        let mut keep = |leaf: &[Key; 3], mark: u8, keys: &VertexKeys| match keys.touched(leaf) {
            true => keep(leaf, mark, keys),
            false => Some(mark),
        };
        // In place up to the first split: most passes (the last of every
        // balance and check) split nothing, and copying every leaf for them
        // cost (criterion: balance 55 -> 48 ms, repair check 115 -> 102).
        let mut first = 0;
        while first < self.leaves.len() {
            let Some(mark) = keep(&self.leaves[first], self.tested[first], keys) else {
                break;
            };
            self.tested[first] = mark;
            first += 1;
        }
        if first == self.leaves.len() {
            return false;
        }
        // The kept prefix stays; the rest is redrawn after it.
        let (rest, marks) = (self.leaves.split_off(first), self.tested.split_off(first));
        // `keep` said no to leaf `first` already.
        self.split_leaf(keys, rest[0]);
        for (&leaf, &mark) in rest[1..].iter().zip(&marks[1..]) {
            match keep(&leaf, mark, keys) {
                Some(mark) => {
                    self.leaves.push(leaf);
                    self.tested.push(mark);
                }
                None => self.split_leaf(keys, leaf),
            }
        }
        true
    }

    /// Appends `leaf`'s four untested children, registering its midpoints
    /// and adding them to `keys`.
    fn split_leaf(&mut self, keys: &mut VertexKeys, leaf: [Key; 3]) {
        let (children, mid) = Node { keys: leaf, uv: Default::default(), level: 0, child: 0 }.children();
        self.register_split(keys.set_mut(), leaf, mid);
        keys.add_split(mid);
        self.leaves.extend(children.iter().map(|c| c.keys));
        self.tested.extend([UNTESTED; 4]);
    }

    /// Records the three midpoints `mid` of a split of the node `keys`.
    pub(crate) fn register_split(&mut self, seen: &mut KeySet, keys: [Key; 3], mid: [Key; 3]) {
        for (i, m) in mid.into_iter().enumerate() {
            self.register(seen, m, keys[i], keys[(i + 1) % 3]);
        }
    }

    /// Records the new vertex `m` splitting edge `a`-`b`.
    #[inline(always)]
    pub(crate) fn register(&mut self, seen: &mut KeySet, m: Key, a: Key, b: Key) {
        match lattice::side_of(m) {
            Some((side, t)) => self.side_points[side].push(t),
            None if seen.insert(m) => self.interior.push([m, a, b]),
            None => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::height_map::{HeightMap, Wrap};
    use glam::Vec3;

    /// The one base triangle of the tests' error tests.
    const FLAT: [Vec3; 3] = [Vec3::X, Vec3::Y, Vec3::ZERO];

    /// A 4x4 derivative map, zero but for texel (2, 1).
    fn spike() -> DerivativeMap {
        let mut values = vec![0.0; 16];
        values[4 + 2] = 1.0;
        let map = HeightMap::new(4, 4, vec![0.0; 16], Wrap::Repeat).unwrap();
        DerivativeMap { values, ..DerivativeMap::new(&map, 1.0) }
    }

    #[test]
    fn splits_only_triangles_that_cover_a_high_texel() {
        let der = spike();
        let test = SplitTest::new(&der, 0.5, 1.0, 8);
        let covers = [Vec2::new(2.2, 1.2), Vec2::new(2.8, 1.3), Vec2::new(2.5, 1.8)];
        let misses = [Vec2::new(0.2, 3.2), Vec2::new(0.8, 3.3), Vec2::new(0.5, 3.8)];
        assert!(test.splits(covers, 1.0));
        assert!(!test.splits(covers, 0.4), "area * der = 0.4 is below the tolerance");
        assert!(!test.splits(misses, 1.0));
        // Smaller than a texel, but its corner lies on the high texel.
        let tiny = [Vec2::new(2.99, 1.99), Vec2::new(3.01, 1.99), Vec2::new(3.0, 2.01)];
        assert!(test.splits(tiny, 1.0));
        // Wrapped: u outside [0, 1] reaches the same texel.
        let wrapped = covers.map(|p| p + Vec2::new(-4.0, 8.0));
        assert!(test.splits(wrapped, 1.0));
    }

    /// A `w` x `w` repeating map of hashed heights in 0..1.
    fn noise_map(w: usize) -> HeightMap {
        let texels = (0..w * w).map(|k| ((k * 7919 + k / w * 104_729) % 97) as f32 / 97.0).collect();
        HeightMap::new(w, w, texels, Wrap::Repeat).unwrap()
    }

    /// An error test over `map` on one flat base triangle.
    fn error_test(map: &HeightMap, tolerance: f32) -> ErrorTest<'_> {
        ErrorTest {
            deviation: Deviation::new(map, 1.0),
            extra: Vec::new(),
            tolerance,
            curvature: vec![0.0],
            spread: vec![0.0],
            flats: vec![Flat::new(FLAT)],
            midlevel: 0.0,
            max_level: 8,
        }
    }

    #[test]
    fn a_ridge_under_one_median_is_cut_not_split() {
        // A tent along the diagonal i == j, linear on each side of it: the
        // triangle's interpolation misses its crest by ~0.9, while the two
        // halves cut at the hypotenuse's midpoint (meeting on the crest)
        // follow it to within the bilinear dip (1/32) and the clamped
        // border (1/16). So it is cut there, once, and not split (the miss
        // being within CUT_RANGE times the tolerance).
        let w = 16usize;
        let texels = (0..w * w).map(|k| 1.0 - (k % w).abs_diff(k / w) as f32 / w as f32).collect();
        let map = HeightMap::new(w, w, texels, Wrap::Clamp).unwrap();
        let test = error_test(&map, 0.25);
        let uv = [Vec2::new(16.0, 0.0), Vec2::new(0.0, 16.0), Vec2::new(0.0, 0.0)];
        let node = Node::root(uv);
        assert!(test.estimate(0, &node, false) > 0.5);
        let (split, left) = test.decide(0, &node, &mut Siblings::default());
        assert_eq!(split, Split::Cut([true, false, false]));
        assert!(left <= 0.1, "{left}");
        let mut siblings = Siblings::default();
        let tree = build_tree_with(uv, &Budget::new(100), |n| test.decide(0, n, &mut siblings).0).unwrap();
        assert_eq!(tree.leaves.len(), 1);
        assert_eq!((&tree.leaves, &tree.tested), (&vec![node.keys], &vec![1]));
        assert_eq!(tree.side_points[0], vec![lattice::N / 2]);
    }

    #[test]
    fn nodes_too_large_to_scan_are_bounded_and_split() {
        // A triangle tiling a noise map 200 times each way: 5.1 M texels,
        // over the scan's cap. Its estimate bounds what the scan finds
        // (within the scan's rounding), unscanned, and it splits.
        let map = noise_map(16);
        let test = error_test(&map, 0.05);
        let uv = [Vec2::ZERO, Vec2::new(3200.0, 0.0), Vec2::new(0.0, 3200.0)];
        assert!(Deviation::too_large_to_scan(uv) && !Deviation::too_large_to_scan(uv.map(|p| p * 0.9)));
        let node = Node::root(uv);
        let tiled = test.deviation.into_tile(uv);
        let d = &test.deviation;
        let scanned = d.map_error(tiled, d.heights(tiled), f32::INFINITY, None);
        let estimate = test.estimate(0, &node, false);
        assert!(scanned > 0.5 && estimate >= scanned * (1.0 - 1e-6), "{estimate} against the scan's {scanned}");
        assert_eq!(test.decide(0, &node, &mut Siblings::default()).0, Split::Four);
    }

    #[test]
    fn siblings_carried_scans_change_no_decision() {
        // On a noisy map, a tree whose centre children start from their
        // siblings' scans is the tree made with every decision scanning
        // afresh, and the carry is used (the centre children scan less).
        let map = noise_map(64);
        let test = error_test(&map, 0.05);
        let uv = [Vec2::new(3.0, 2.0), Vec2::new(60.0, 9.0), Vec2::new(20.0, 61.0)];
        let mut siblings = Siblings::default();
        let carried = build_tree_with(uv, &Budget::new(1 << 20), |n| test.decide(0, n, &mut siblings).0).unwrap();
        let fresh =
            build_tree_with(uv, &Budget::new(1 << 20), |n| test.decide(0, n, &mut Siblings::default()).0).unwrap();
        assert!(carried.leaves.len() > 100, "{}", carried.leaves.len());
        assert_eq!(carried, fresh);
        // A centre child's memo starts with what its siblings scanned.
        let (children, _) = Node::root(uv).children();
        let mut siblings = Siblings::default();
        for child in &children[..3] {
            test.decide(0, child, &mut siblings);
        }
        siblings.start(&children[3]);
        assert!(siblings.work.scans.side_count() > 0);
    }

    #[test]
    fn replayed_runs_are_fresh_runs() {
        // At falling tolerances, each run replaying the last one's record
        // makes the fresh run's tree, and most decisions come from the
        // record.
        let w = 64usize;
        let texels = (0..w * w).map(|k| ((k * 7919 + k / w * 104_729) % 97) as f32 / 97.0 * 0.3).collect();
        let map = HeightMap::new(w, w, texels, Wrap::Repeat).unwrap();
        let mut test = error_test(&map, 0.0);
        let uv = [Vec2::new(3.0, 2.0), Vec2::new(60.0, 9.0), Vec2::new(20.0, 61.0)];
        let mesh =
            Mesh { positions: FLAT.to_vec(), uvs: uv.iter().map(|&p| p / w as f32).collect(), ..Mesh::default() }
                .with_corners(&[std::array::from_fn(|k| {
                    crate::mesh::Corner::new(k as u32, k as u32, crate::mesh::NONE)
                })]);
        let (mut record, mut sizes, mut replayed) = (None, Vec::new(), 0);
        // Steps of 0.2% to 40%: most decisions stand, or few.
        let mut tolerance = 0.1;
        let steps = [0.6, 0.998, 0.97, 0.9, 0.99, 0.995].into_iter().cycle().take(30);
        for step in steps {
            tolerance *= step;
            test.tolerance = tolerance;
            let (trees, next) = refine_replaying(&mesh, &test, 1 << 20, record.as_ref(), Vec::new()).unwrap();
            assert_eq!(trees, refine(&mesh, &Criterion::Error(&test), 1 << 20).unwrap(), "{tolerance}");
            sizes.push(trees[0].leaves.len());
            replayed += next.replayed;
            record = Some(next);
        }
        let decisions: usize = record.iter().map(|r| r.trees[0].len()).sum();
        assert!(sizes.windows(2).all(|s| s[0] <= s[1]) && sizes[0] > 50 && sizes[29] > 4 * sizes[0], "{sizes:?}");
        assert!(replayed > decisions, "{replayed} of the last run's {decisions}");
    }

    #[test]
    fn a_samples_record_spread_to_the_mesh_replays_its_trees() {
        // The budget's first run takes the nearest probe's trees, made at
        // its tolerance on one base triangle in eight: the whole run is the
        // fresh one, whether it replays the sampled trees from the record
        // or takes them built, and so is its record.
        let mesh = crate::synthetic::plane_mesh(4);
        let map = crate::synthetic::plane_map(64, crate::synthetic::noise_2d);
        let options = crate::Options { strength: 0.05, ..crate::Options::default() };
        let texel = crate::derivative::texel_size(&mesh, &map).unwrap();
        let mut test = crate::error_test(&mesh, &map, &options, texel);
        test.tolerance = 2e-4;
        let sample: Vec<u32> = (0..mesh.triangles.len() as u32).step_by(8).collect();
        let (sampled, record) = refine_replaying_of(&mesh, &test, u64::MAX, None, &sample, Vec::new()).unwrap();
        let decided: usize = record.trees.iter().map(Decisions::len).sum();
        let record = record.spread(&sample, mesh.triangles.len());
        let fresh = refine_replaying(&mesh, &test, u64::MAX, None, Vec::new()).unwrap();
        let built = spread_trees(sampled.clone(), &sample, mesh.triangles.len());
        for built in [Vec::new(), built] {
            let (trees, next) = refine_replaying(&mesh, &test, u64::MAX, Some(&record), built).unwrap();
            assert_eq!(trees, fresh.0);
            assert_eq!(next.trees, fresh.1.trees);
            for (&t, tree) in sample.iter().zip(&sampled) {
                assert_eq!(&trees[t as usize], tree);
            }
            assert!(decided > 100 && next.replayed == decided, "{} of {decided}", next.replayed);
        }
        // Built trees are taken only at their record's tolerance.
        test.tolerance = 1.5e-4;
        let built = spread_trees(sampled, &sample, mesh.triangles.len());
        let (trees, _) = refine_replaying(&mesh, &test, u64::MAX, Some(&record), built).unwrap();
        assert_eq!(trees, refine(&mesh, &Criterion::Error(&test), u64::MAX).unwrap());
    }

    #[test]
    fn packed_decisions_read_back_as_made() {
        // A split in four's values are not kept (never read).
        let d = |split, estimate, node, need| Decided { split, estimate, node, need };
        let made = [
            d(Split::Four, 0.0, 0.0, 0.0),
            d(Split::Keep, 0.25, 0.25, 0.25),
            d(Split::Cut([true, false, true]), 0.5, 1.5, 0.75),
            d(Split::Cut([false, true, false]), 0.125, 0.375, 0.25),
            d(Split::Four, 0.0, 0.0, 0.0),
            d(Split::Keep, 1e-6, 1e-6, 1e-6),
        ];
        let mut packed = Decisions::default();
        made.iter().for_each(|&m| packed.push(m));
        assert_eq!(packed.len(), made.len());
        let mut at = Cursor::default();
        let read: Vec<Decided> = std::iter::from_fn(|| packed.read(&mut at)).collect();
        assert_eq!(read, made);
        assert_eq!(packed.values.len(), 1 + 3 + 3 + 1);
    }

    #[test]
    fn midpoint_fixes_are_the_midpoints_distances_from_the_interpolation() {
        // A bump under side 0's midpoint: only that side's midpoint moves
        // the interpolation, by the bump's height (strength 1).
        let w = 16usize;
        let texels = (0..w * w).map(|k| if (k % w, k / w) == (7, 7) { 0.8 } else { 0.0 }).collect();
        let map = HeightMap::new(w, w, texels, Wrap::Clamp).unwrap();
        let test = error_test(&map, 0.1);
        // Side 0 runs from (4.5, 10.5) to (10.5, 4.5): its midpoint is the
        // bump's texel centre (7.5, 7.5); the other sides stay on zeros.
        let node = Node::root([Vec2::new(4.5, 10.5), Vec2::new(10.5, 4.5), Vec2::new(14.5, 14.5)]);
        let points = node.cut_points();
        let tiled = test.deviation.into_tile(node.uv);
        let fixes = test.midpoint_fixes(&node, tiled, &mut HeightCache::default()).unwrap();
        assert_eq!(fixes, [0.8, 0.0, 0.0]);
        // The node is 0.8 off; cuts at sides 1 or 2 move nothing, so they
        // are passed over, and rightly: a piece of each is still 0.8 off.
        let e = test.estimate(0, &node, false);
        assert!((e - 0.8).abs() < 1e-6, "{e}");
        for side in [1, 2] {
            let mut pieces = Vec::new();
            node.cut(std::array::from_fn(|s| s == side), &points, &test.flats[0], &mut pieces);
            let worst = pieces.iter().map(|p| test.estimate(0, p, false)).fold(0.0f32, f32::max);
            assert!(worst >= e - fixes[side] - 1e-6, "{side}: {worst}");
        }
    }

    #[test]
    fn cut_lifts_are_the_pieces_interpolations() {
        // At points all over a node, the node's interpolation plus a cut's
        // lift is what the cut's piece holding the point interpolates, for
        // every cut of one or two sides and both diagonals of the latter
        // (two base triangles, slanted either way).
        let bases = [
            [Vec3::ZERO, Vec3::new(3.0, 0.2, 0.0), Vec3::new(0.7, 1.3, 0.4)],
            [Vec3::ZERO, Vec3::new(0.8, 0.1, 0.0), Vec3::new(1.9, 2.3, 0.4)],
        ];
        let heights = [0.3, -0.2, 0.9, 0.15, 0.6, -0.4];
        let (mut offs, mut checked) = (rustc_hash::FxHashSet::default(), 0);
        for corners in bases {
            let node = Node::root([Vec2::new(1.0, 2.0), Vec2::new(9.0, 3.0), Vec2::new(4.0, 8.0)]);
            let (points, flat) = (node.cut_points(), Flat::new(corners));
            let height = |uv: Vec2| points.uv.iter().position(|&q| q == uv).map(|i| heights[i]).unwrap();
            let fixes = std::array::from_fn(|s| heights[3 + s] - (heights[s] + heights[(s + 1) % 3]) * 0.5);
            for bits in 1..7u8 {
                let cut: [bool; 3] = std::array::from_fn(|s| bits & (1 << s) != 0);
                if cut.iter().all(|&c| c) {
                    continue;
                }
                let mut pieces = Vec::new();
                node.cut(cut, &points, &flat, &mut pieces);
                let off = off_diagonal(cut, |u| flat.second_diagonal(node.keys[0], node.keys[1], u));
                offs.insert((bits, off));
                for i in 0..=20 {
                    for j in 0..=20 - i {
                        let w = [i as f32 / 20.0, j as f32 / 20.0, (20 - i - j) as f32 / 20.0];
                        let p = node.uv[0] * w[0] + node.uv[1] * w[1] + node.uv[2] * w[2];
                        let flat = heights[0] * w[0] + heights[1] * w[1] + heights[2] * w[2];
                        let lifted = flat + cut_lift(cut, off, fixes, w);
                        // The piece holding p (all its weights >= 0).
                        let piece = pieces.iter().find_map(|piece| {
                            let [a, b, c] = piece.uv;
                            let det = (b - a).perp_dot(c - a);
                            let (v, w) = ((p - a).perp_dot(c - a) / det, (b - a).perp_dot(p - a) / det);
                            let b = [1.0 - v - w, v, w];
                            b.iter()
                                .all(|&x| x > -1e-5)
                                .then(|| (0..3).map(|k| b[k] * height(piece.uv[k])).sum::<f32>())
                        });
                        assert!((lifted - piece.unwrap()).abs() < 1e-5, "cut {cut:?} off {off:?} at {w:?}");
                        checked += 1;
                    }
                }
            }
        }
        // Both diagonals of some two-side cut were drawn.
        assert!(offs.len() > 6, "{offs:?}");
        assert!(checked > 2000);
    }

    #[test]
    fn cut_pieces_are_the_repairs_triangles() {
        // What a cut is tested as must be what the repair draws: for every
        // set of midpoints, on a slanted base triangle (so diagonals differ)
        // and on a child of each orientation.
        let corners = [Vec3::ZERO, Vec3::new(3.0, 0.2, 0.0), Vec3::new(0.7, 1.3, 0.4)];
        let flat = Flat::new(corners);
        let root = Node::root([Vec2::ZERO, Vec2::new(8.0, 0.0), Vec2::new(0.0, 8.0)]);
        let (children, _) = root.children();
        for node in [root, children[1], children[3]] {
            let points = node.cut_points();
            for bits in 1..8u8 {
                let sides: [bool; 3] = std::array::from_fn(|s| bits >> s & 1 == 1);
                let mut pieces = Vec::new();
                node.cut(sides, &points, &flat, &mut pieces);
                let chains: Vec<Vec<Key>> = (0..3)
                    .map(|s| {
                        let (a, b) = (node.keys[s], node.keys[(s + 1) % 3]);
                        match sides[s] {
                            true => vec![a, lattice::midpoint(a, b).unwrap(), b],
                            false => vec![a, b],
                        }
                    })
                    .collect();
                let mut drawn = Vec::new();
                repair::triangulate_balanced([&chains[0], &chains[1], &chains[2]], &flat, &mut drawn);
                assert_eq!(pieces.iter().map(|p| p.keys).collect::<Vec<_>>(), drawn, "{bits}");
                for p in &pieces {
                    let uv = p.keys.map(|k| {
                        let w = lattice::weights(k);
                        root.uv[0] * w[0] + root.uv[1] * w[1] + root.uv[2] * w[2]
                    });
                    assert!((0..3).all(|i| (uv[i] - p.uv[i]).length() < 1e-5));
                }
            }
        }
    }

    #[test]
    fn powers_of_four_are_powi_s() {
        for level in 0..=lattice::MAX_LEVEL {
            assert_eq!(four_to_the(level), 4f64.powi(level as i32));
            assert_eq!(four_to_the(level) as f32, 4f32.powi(level as i32));
        }
    }

    #[test]
    fn a_uniform_split_makes_a_full_quadtree() {
        let der = DerivativeMap { values: vec![1.0; 16], ..spike() };
        let test = SplitTest::new(&der, 1e-9, 1.0, 2);
        let uv = [Vec2::ZERO, Vec2::new(4.0, 0.0), Vec2::new(0.0, 4.0)];
        let decide = |n: &Node| n.level < test.max_level && test.splits(n.uv, 8.0 / 4f64.powi(n.level as i32));
        let tree = build_tree(uv, &Budget::new(100), decide).unwrap();
        assert_eq!(tree.leaves.len(), 16);
        // 15 vertices in all at level 2: 3 corners, 3 * 3 on the sides, 3 inside.
        assert_eq!(tree.interior.len(), 3);
        for side in &tree.side_points {
            let mut s = side.clone();
            s.sort();
            assert_eq!(s, vec![lattice::N / 4, lattice::N / 2, 3 * lattice::N / 4]);
        }
        assert!(matches!(build_tree(uv, &Budget::new(15), decide), Err(Error::TooManyTriangles { limit: 15 })));
    }

    #[test]
    fn every_triangle_refined_uniformly_has_the_shared_tree() {
        let mesh = crate::synthetic::plane_mesh(3);
        for level in [0, 1, 3] {
            let criterion = Criterion::Uniform { max_level: level, width: 16, height: 16 };
            let trees = refine(&mesh, &criterion, u64::MAX).unwrap();
            let shared = uniform_tree(level, mesh.triangles.len(), u64::MAX).unwrap();
            assert_eq!(shared.leaves.len(), 1 << (2 * level));
            for tree in &trees {
                assert_eq!(tree.leaves, shared.leaves);
                assert_eq!(tree.interior, shared.interior);
                assert_eq!(tree.side_points, shared.side_points);
            }
        }
        // The cap, met exactly and exceeded, whatever the level.
        let n = mesh.triangles.len();
        assert!(uniform_tree(2, n, 16 * n as u64).is_ok());
        let too_many =
            |r: Result<Tree>| matches!(r, Err(Error::TooManyTriangles { limit }) if limit == 16 * n as u64 - 1);
        assert!(too_many(uniform_tree(2, n, 16 * n as u64 - 1)));
        assert!(too_many(uniform_tree(lattice::MAX_LEVEL + 5, n, 16 * n as u64 - 1)));
    }
}
