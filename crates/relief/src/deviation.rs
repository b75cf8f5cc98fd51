//! The error-driven split test: how far, in world units, a triangle is from
//! the displaced surface it stands for.
//!
//! Input: a triangle's texel-space corners, its corner heights, the base
//! curvature term of its base triangle and its level. Output: an estimate
//! of its largest deviation, `|strength| * max |h - lerp(h_corners)|` over
//! the texel centres it covers (the map term) plus the base surface's
//! curvature term (the midpoint rule's bulge, quartered per level).
//!
//! Fast path: a min/max pyramid of the map bounds the map term by the
//! height range over the triangle's bounding box (the linear interpolation
//! of corner heights stays inside that range), so flat regions decide in
//! O(1); only triangles near the tolerance are scanned, and a scan stops at
//! the first texel over the threshold. A triangle with sides under half a
//! texel and no texel centre near has nothing to scan. Within one split
//! decision, side scans and corner heights are remembered ([`ScanMemo`]):
//! the cut candidates' pieces share most of them. Scans also keep where
//! they found their largest difference ([`Peak`]), for the cut trials to
//! check cuts there before scanning them.

use glam::{Vec2, Vec3, Vec4};

use crate::finite::{bounds, greater, lesser, whole};
use crate::height_map::{HeightMap, Wrap};
use crate::key_map::EMPTY;
use crate::lattice::Key;
use crate::midpoint::{self, Frame, MidpointRule};

/// Min/max of the map over power-of-two cells: level `k` has cells of
/// `2^k x 2^k` texels (clipped at the border).
pub struct MinMaxPyramid {
    levels: Vec<Level>,
}

struct Level {
    width: usize,
    height: usize,
    min: Vec<f32>,
    max: Vec<f32>,
}

impl MinMaxPyramid {
    /// Builds the pyramid up to a single cell.
    pub fn new(map: &HeightMap) -> Self {
        let mut levels =
            vec![Level { width: map.width, height: map.height, min: map.texels.clone(), max: map.texels.clone() }];
        while levels.last().is_some_and(|l| l.width > 1 || l.height > 1) {
            let next = levels.last().unwrap().halve();
            levels.push(next);
        }
        MinMaxPyramid { levels }
    }

    /// (min, max) over the cells covering texels `i0..=i1` x `j0..=j1`
    /// (unwrapped indices, wrapped or clamped by `wrap`): a bound of the
    /// texels' range, their own range within 2 x 2 texels.
    pub fn range(&self, wrap: Wrap, i: (i64, i64), j: (i64, i64)) -> (f32, f32) {
        let base = &self.levels[0];
        // Most rectangles lie on the map, where neither wrap nor clamp
        // changes an index.
        if i.0 >= 0 && j.0 >= 0 && i.1 < base.width as i64 && j.1 < base.height as i64 {
            return self.range_inside((i.0 as usize, i.1 as usize), (j.0 as usize, j.1 as usize));
        }
        self.range_pieces(wrap, i, j)
    }

    /// [`MinMaxPyramid::range`] by the rectangle's pieces on the map: one
    /// or two spans per axis, wrapped or clamped.
    fn range_pieces(&self, wrap: Wrap, i: (i64, i64), j: (i64, i64)) -> (f32, f32) {
        let base = &self.levels[0];
        let ((x0, x1), (y0, y1)) = (spans(wrap, i, base.width), spans(wrap, j, base.height));
        let mut out = self.range_inside(x0, y0);
        let mut add = |x, y| {
            let r = self.range_inside(x, y);
            out = (lesser(out.0, r.0), greater(out.1, r.1));
        };
        if let Some(x1) = x1 {
            add(x1, y0);
        }
        if let Some(y1) = y1 {
            add(x0, y1);
            if let Some(x1) = x1 {
                add(x1, y1);
            }
        }
        out
    }

    /// (min, max) over an in-range rectangle, from at most 2x2 cells.
    /// Always inlined: an estimate asks for one, and the call was ~1% of
    /// the error mode's instructions (callgrind `--threads 1`, peer job:
    /// 5.220 -> 5.185 G, the same bytes).
    #[inline(always)]
    fn range_inside(&self, (x0, x1): (usize, usize), (y0, y1): (usize, usize)) -> (f32, f32) {
        // The first level whose cells cover the span in two is at the
        // span's binary logarithm or one above.
        let span = (x1 - x0).max(y1 - y0);
        // Within 2 x 2 texels (most triangles of jobs finer than their
        // map): level 0, whose minima and maxima are the texels, so one
        // array's four values.
        if span <= 1 {
            let texels = &self.levels[0].min;
            let (r0, r1) = (y0 * self.levels[0].width, y1 * self.levels[0].width);
            let v = [texels[r0 + x0], texels[r0 + x1], texels[r1 + x0], texels[r1 + x1]];
            let min = lesser(lesser(v[0], v[1]), lesser(v[2], v[3]));
            return (min, greater(greater(v[0], v[1]), greater(v[2], v[3])));
        }
        let top = self.levels.len() - 1;
        let mut k = if span > 1 { (span.ilog2() as usize).min(top) } else { 0 };
        if k < top && ((x1 >> k) - (x0 >> k) > 1 || (y1 >> k) - (y0 >> k) > 1) {
            k += 1;
        }
        let level = &self.levels[k];
        // The 2x2 cells, a cell twice where the rectangle covers one.
        let (rows, cx) = ([(y0 >> k) * level.width, (y1 >> k) * level.width], [x0 >> k, x1 >> k]);
        let cells = [rows[0] + cx[0], rows[0] + cx[1], rows[1] + cx[0], rows[1] + cx[1]];
        let min = cells.iter().fold(f32::INFINITY, |m, &c| lesser(m, level.min[c]));
        let max = cells.iter().fold(f32::NEG_INFINITY, |m, &c| greater(m, level.max[c]));
        (min, max)
    }
}

impl Level {
    fn halve(&self) -> Level {
        let (w, h) = (self.width.div_ceil(2), self.height.div_ceil(2));
        let mut min = vec![f32::INFINITY; w * h];
        let mut max = vec![f32::NEG_INFINITY; w * h];
        for j in 0..self.height {
            for i in 0..self.width {
                let (c, s) = ((j / 2) * w + i / 2, j * self.width + i);
                min[c] = min[c].min(self.min[s]);
                max[c] = max[c].max(self.max[s]);
            }
        }
        Level { width: w, height: h, min, max }
    }
}

/// An unwrapped index range as one or two in-range spans (the second
/// `None` when unused); no allocation, as this runs for every estimate.
fn spans(wrap: Wrap, (a, b): (i64, i64), n: usize) -> ((usize, usize), Option<(usize, usize)>) {
    let n = n as i64;
    let (first, second) = match wrap {
        Wrap::Clamp => ((a.clamp(0, n - 1), b.clamp(0, n - 1)), None),
        // Most ranges of tiled corners lie on the map: no division there.
        Wrap::Repeat if a >= 0 && b < n => ((a, b), None),
        Wrap::Repeat if b - a + 1 >= n => ((0, n - 1), None),
        Wrap::Repeat => {
            let (s, e) = (a.rem_euclid(n), a.rem_euclid(n) + (b - a));
            if e < n {
                ((s, e), None)
            } else {
                ((s, n - 1), Some((0, e - n)))
            }
        }
    };
    let span = |(x, y): (i64, i64)| (x as usize, y as usize);
    (span(first), second.map(span))
}

/// The error-driven test over one height map.
pub struct Deviation<'a> {
    map: &'a HeightMap,
    pyramid: MinMaxPyramid,
    strength: f32,
}

impl<'a> Deviation<'a> {
    /// A test for displacement by `strength`.
    pub fn new(map: &'a HeightMap, strength: f32) -> Self {
        Deviation { map, pyramid: MinMaxPyramid::new(map), strength: strength.abs() }
    }

    /// The map's width in texels.
    pub fn width(&self) -> usize {
        self.map.width
    }

    /// The map's height in texels.
    pub fn height_texels(&self) -> usize {
        self.map.height
    }

    /// Height at a texel-space point.
    pub fn height(&self, p: Vec2) -> f32 {
        self.map.sample_texel(p)
    }

    /// `p` moved by whole repeats of the map next to it (see
    /// [`HeightMap::into_tile`]): estimate on these.
    pub fn into_tile(&self, p: [Vec2; 3]) -> [Vec2; 3] {
        self.map.into_tile(p)
    }

    /// A cheap upper bound of the map term: the height range over the
    /// triangle's texels (one texel of margin for bilinear corners).
    pub fn bound(&self, p: [Vec2; 3]) -> f32 {
        let (min, max) = self.height_range(p);
        (max - min) * self.strength
    }

    /// The range of heights over the triangle's texels (one texel of margin).
    pub fn height_range(&self, p: [Vec2; 3]) -> (f32, f32) {
        let (lo, hi) = bounds(p);
        let i = (whole((lo.x - 0.5).floor()), whole((hi.x - 0.5).floor()) + 1);
        let j = (whole((lo.y - 0.5).floor()), whole((hi.y - 0.5).floor()) + 1);
        self.pyramid.range(self.map.wrap, i, j)
    }

    /// `|strength|`.
    pub fn strength(&self) -> f32 {
        self.strength
    }

    /// The map's heights at `p` (a tree's decisions keep theirs:
    /// [`Deviation::heights_cached`]).
    pub fn heights(&self, p: [Vec2; 3]) -> [f32; 3] {
        // Written out rather than through an array map, which was not
        // inlined here (callgrind).
        [self.height(p[0]), self.height(p[1]), self.height(p[2])]
    }

    /// [`Deviation::heights`] of a node of one tree, its corners' lattice
    /// `keys` finding them in the tree's `cache`. Always inlined, as its
    /// callers are the estimates and the cut trials (callgrind `--threads
    /// 1`, peer job: 5.185 -> 5.122 G, the same bytes).
    #[inline(always)]
    pub fn heights_cached(&self, keys: [Key; 3], p: [Vec2; 3], cache: &mut HeightCache) -> [f32; 3] {
        let mut height = |k: Key, q: Vec2| cache.get_or(k, q, |q| self.height(q));
        [height(keys[0], p[0]), height(keys[1], p[1]), height(keys[2], p[2])]
    }

    /// The map term: `|strength| * max |h - lerp|` over the places where
    /// the bilinear map can differ most from a plane — the texel centres
    /// inside the triangle and, since along a slanted edge the difference
    /// is quadratic between grid lines, points every half texel along its
    /// sides. Stops early once it exceeds `stop`. Side scans are looked up
    /// in and added to `memo`.
    pub fn map_error(&self, p: [Vec2; 3], h: [f32; 3], stop: f32, mut memo: Option<&mut ScanMemo>) -> f32 {
        let mut edges = 0.0f32;
        for k in 0..3 {
            let (a, b) = ((p[k], h[k]), (p[(k + 1) % 3], h[(k + 1) % 3]));
            // A side under half a texel has no point to sample (39% of the
            // sides on the Blender peer job): its scan finds 0 and is
            // complete, and its peak, at a corner, bounds no cut, so it is
            // neither made nor remembered.
            let steps = side_steps(a.0, b.0);
            if steps <= 1 {
                continue;
            }
            edges = greater(
                edges,
                match memo.as_deref_mut() {
                    Some(memo) => memo.side_or(a.0, b.0, stop, || self.side_error(a, b, steps, stop)),
                    None => self.side_error(a, b, steps, stop).worst,
                },
            );
            if edges > stop {
                return edges;
            }
        }
        let (e, peak) = self.interior_error(p, h, stop);
        if let Some(memo) = memo {
            memo.interior = peak;
        }
        greater(e, edges)
    }

    /// What [`Deviation::map_error`] of triangle `p` would sample.
    pub fn scan_size(&self, p: [Vec2; 3]) -> ScanSize {
        let (lo, hi) = bounds(p);
        let extent = hi - lo;
        // Sides under half a texel fit in a box half a texel wide: most
        // triangles that have samples are found here, without a square
        // root.
        if extent.max_element() > 0.5 {
            // A triangle's box holds twice its area: over the cap, the box
            // is over 2048 texels a side (one test for most).
            let large = extent.max_element() > 2048.0 && extent.x * extent.y * 0.5 > MAX_SCAN_TEXELS;
            return match large && Self::too_large_to_scan(p) {
                true => ScanSize::TooMany,
                false => ScanSize::Texels,
            };
        }
        match self.samples_nothing_within((lo, hi), p) {
            true => ScanSize::Nothing,
            false => ScanSize::Texels,
        }
    }

    /// Whether triangle `p` covers more texels than a scan visits
    /// ([`MAX_SCAN_TEXELS`]).
    pub fn too_large_to_scan(p: [Vec2; 3]) -> bool {
        (p[1] - p[0]).perp_dot(p[2] - p[0]).abs() * 0.5 > MAX_SCAN_TEXELS
    }

    /// Whether [`Deviation::map_error`] of a triangle `p` within half a
    /// texel each way, whose bounds are `(lo, hi)`, has nothing to sample:
    /// no side reaches a half-texel step, and no texel centre lies in its
    /// bounding box (with a margin over the rounding of the scan's row
    /// spans). Such a scan finds 0.
    fn samples_nothing_within(&self, (lo, hi): (Vec2, Vec2), p: [Vec2; 3]) -> bool {
        let short = |k: usize| side_steps(p[k], p[(k + 1) % 3]) <= 1;
        if !(short(0) && short(1) && short(2)) {
            return false;
        }
        let rows = texel_rows(lo.y, hi.y);
        if rows.is_empty() {
            return true;
        }
        let margin = 1e-3 + hi.x.abs().max(lo.x.abs()) * 1e-6;
        texel_rows(lo.x - margin, hi.x + margin).is_empty()
    }

    /// The largest difference along the side from `a` to `b` (points with
    /// their heights), whether the scan went to the end (it stops once
    /// over `stop`), and where it was found. Scanned from the lesser end,
    /// so that a side shared by two triangles gives the same bits either
    /// way.
    /// `steps` is [`side_steps`] of the two (the same either way round).
    fn side_error(&self, a: (Vec2, f32), b: (Vec2, f32), steps: u32, stop: f32) -> SideScan {
        let ((a, ha), (b, hb)) = lesser_first(a, b);
        let inside = self.map.holds_inside(a, b);
        let mut scan = SideScan { worst: 0.0, complete: false, t: 0.0, delta: 0.0 };
        let mut first = 1;
        if inside && steps > SCALAR_STEPS {
            // Four samples at a time, each lane computed as the loop below
            // computes one: the same values, and the same answer (over the
            // stop, the lanes are taken in order). A last group short of
            // four repeats the last sample, which changes no maximum.
            let (d, dh, n) = (b - a, hb - ha, Vec4::splat(steps as f32));
            let (mut s, last) = (Vec4::new(1.0, 2.0, 3.0, 4.0), Vec4::splat(steps as f32 - 1.0));
            while first < steps {
                let t = s.min(last) / n;
                let lerp = Vec4::splat(ha) + Vec4::splat(dh) * t;
                let (x, y) = (Vec4::splat(a.x) + Vec4::splat(d.x) * t, Vec4::splat(a.y) + Vec4::splat(d.y) * t);
                let signed = self.map.sample_inside4(x, y) - lerp;
                let diff = signed.abs() * Vec4::splat(self.strength);
                let most = diff.max_element();
                // Over the stop is over the worst so far, which is not.
                if most > scan.worst {
                    let diff = diff.to_array();
                    if most > stop {
                        scan.worst = diff.into_iter().find(|&e| e > stop).unwrap_or(most);
                        return scan;
                    }
                    let lane = diff.iter().position(|&e| e == most).unwrap_or(0);
                    scan = SideScan {
                        worst: most,
                        complete: false,
                        t: t.to_array()[lane],
                        delta: signed.to_array()[lane],
                    };
                }
                first += 4;
                s += Vec4::splat(4.0);
            }
        }
        // One sample, at the side's middle (most sides of jobs finer than
        // their map): `t` is exactly 1/2, without the division. Written out
        // as the loop is: one closure for both made the peer job's scans
        // slower (callgrind 6.61 -> 6.70 G, refine 0.478 -> 0.495 s).
        if steps == 2 {
            let t = 0.5;
            let lerp = ha + (hb - ha) * t;
            let q = a + (b - a) * t;
            let height = if inside { self.map.sample_inside(q) } else { self.height(q) };
            let e = (height - lerp).abs() * self.strength;
            // As the loop below leaves it: a difference only if above 0
            // (not NaN), the scan cut short only if that is over `stop`.
            return match e > 0.0 {
                true => SideScan { worst: e, complete: e <= stop || stop.is_nan(), t, delta: height - lerp },
                false => SideScan { worst: 0.0, complete: true, t: 0.0, delta: 0.0 },
            };
        }
        for s in first..steps {
            let t = s as f32 / steps as f32;
            let lerp = ha + (hb - ha) * t;
            let q = a + (b - a) * t;
            let height = if inside { self.map.sample_inside(q) } else { self.height(q) };
            let e = (height - lerp).abs() * self.strength;
            if e > scan.worst {
                scan = SideScan { worst: e, complete: false, t, delta: height - lerp };
                if e > stop {
                    return scan;
                }
            }
        }
        scan.complete = true;
        scan
    }

    /// The largest difference at texel centres inside the triangle, and
    /// where it was found.
    fn interior_error(&self, p: [Vec2; 3], h: [f32; 3], stop: f32) -> (f32, Option<Peak>) {
        let ymin = lesser(lesser(p[0].y, p[1].y), p[2].y);
        let ymax = greater(greater(p[0].y, p[1].y), p[2].y);
        let rows = texel_rows(ymin, ymax);
        // No row of texel centres crosses it: nothing to interpolate (and
        // no barycentric inverse, four divisions, to make).
        if rows.is_empty() {
            return (0.0, None);
        }
        let Some(bary) = Barycentric::new(p) else {
            return (0.0, None);
        };
        let (mut worst, mut peak) = (0.0f32, None);
        for j in rows {
            let y = j as f32 + 0.5;
            let Some((x0, x1)) = row_span(p, y) else {
                continue;
            };
            // One wrap per row; along it the column index steps and wraps.
            let row = self.map.row(j);
            let first = whole((x0 - 0.5).ceil());
            let mut column = self.map.wrap.index(first, self.map.width);
            for i in first..=whole((x1 - 0.5).floor()) {
                let c = Vec2::new(i as f32 + 0.5, y);
                let w = bary.weights(c);
                let lerp = w[0] * h[0] + w[1] * h[1] + w[2] * h[2];
                let e = (row[column] - lerp).abs() * self.strength;
                if e > worst {
                    (worst, peak) = (e, Some(Peak { weights: w, delta: row[column] - lerp, side: None }));
                    if e > stop {
                        return (worst, peak);
                    }
                }
                column = self.map.wrap.step(column, i + 1, self.map.width);
            }
        }
        (worst, peak)
    }
}

/// One side scan: its largest difference (scaled by the strength), whether
/// it went to the end, and where that difference was found: at `t` from
/// the lesser end, the height minus the side's interpolation being `delta`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct SideScan {
    worst: f32,
    complete: bool,
    t: f32,
    delta: f32,
}

/// A point where a scan found a difference: its weights on the scanned
/// triangle's corners, the map's height there less their interpolation
/// (unscaled), and the side it lies on (`None` inside). Any such point
/// bounds, from below, how far another interpolation over the same
/// triangle strays (see the cut trials of [`crate::refine`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Peak {
    pub weights: [f32; 3],
    pub delta: f32,
    pub side: Option<usize>,
}

/// A side's ends (points with data), the lesser point (by x, then y)
/// first: the order its scan runs in, whichever triangle asks.
fn lesser_first<T>(a: (Vec2, T), b: (Vec2, T)) -> ((Vec2, T), (Vec2, T)) {
    if (b.0.x, b.0.y) < (a.0.x, a.0.y) {
        (b, a)
    } else {
        (a, b)
    }
}

/// Side scans already made during one decision, by their exact points: a
/// node's cut candidates have twelve distinct pieces, which share most
/// sides with each other and with the node (15 distinct sides among 39).
/// A fixed array searched linearly: a decision makes at most a few dozen.
/// (The corners' heights, which the pieces share too, are kept per tree:
/// [`HeightCache`].)
#[derive(Default)]
pub struct ScanMemo {
    sides: [([u32; 4], SideScan); 24],
    side_count: usize,
    /// The last interior scan's largest difference.
    interior: Option<Peak>,
}

impl ScanMemo {
    /// The side's key, its ends in the order [`Deviation::side_error`]
    /// scans them.
    fn side_key(a: Vec2, b: Vec2) -> [u32; 4] {
        let ((a, _), (b, _)) = lesser_first((a, ()), (b, ()));
        [a.x.to_bits(), a.y.to_bits(), b.x.to_bits(), b.y.to_bits()]
    }

    /// The largest difference along side `a`-`b` found by a scan stopping
    /// at `stop`: a known scan's if it answers that (a complete one, or one
    /// that stopped over `stop` already), else a new scan by `scan`, which
    /// is remembered, in place of a shorter one made before (stopped
    /// earlier): [`ScanMemo::peaks`] then gives the fullest scan's,
    /// whichever decision made it first.
    fn side_or(&mut self, a: Vec2, b: Vec2, stop: f32, scan: impl FnOnce() -> SideScan) -> f32 {
        let key = ScanMemo::side_key(a, b);
        let known = self.sides[..self.side_count].iter().position(|s| s.0 == key);
        if let Some(i) = known {
            let found = self.sides[i].1;
            if found.complete || found.worst > stop {
                return found.worst;
            }
        }
        let scan = scan();
        match known {
            Some(i) => self.sides[i].1 = scan,
            None => self.put_side(key, scan),
        }
        scan.worst
    }

    fn find_side(&self, a: Vec2, b: Vec2) -> Option<&SideScan> {
        let key = ScanMemo::side_key(a, b);
        self.sides[..self.side_count].iter().find(|s| s.0 == key).map(|s| &s.1)
    }

    fn put_side(&mut self, key: [u32; 4], scan: SideScan) {
        if self.side_count < self.sides.len() {
            self.sides[self.side_count] = (key, scan);
            self.side_count += 1;
        }
    }

    /// The points where the scans of triangle `p` (tiled corners) found
    /// their largest differences: each side's and the interior's, as far
    /// as this memo holds them; the last interior scan must be `p`'s.
    pub fn peaks(&self, p: [Vec2; 3]) -> impl Iterator<Item = Peak> + '_ {
        let sides = (0..3).filter_map(move |k| {
            let (a, b) = (p[k], p[(k + 1) % 3]);
            let scan = self.find_side(a, b)?;
            // `t` runs from the lesser end.
            let t = if lesser_first((a, ()), (b, ())).0 .0 == a { scan.t } else { 1.0 - scan.t };
            let mut weights = [0.0; 3];
            (weights[k], weights[(k + 1) % 3]) = (1.0 - t, t);
            Some(Peak { weights, delta: scan.delta, side: Some(k) })
        });
        sides.chain(self.interior)
    }

    /// Records that the last interior scan found nothing.
    pub fn forget_interior(&mut self) {
        self.interior = None;
    }

    /// Becomes what `other` holds, which is emptied.
    pub fn take_from(&mut self, other: &mut ScanMemo) {
        let n = other.side_count;
        self.sides[..n].copy_from_slice(&other.sides[..n]);
        (self.side_count, self.interior) = (n, other.interior);
        other.clear();
    }

    /// Forgets everything.
    pub fn clear(&mut self) {
        (self.side_count, self.interior) = (0, None);
    }

    /// Copies what this memo knows of side `a`-`b` into `to`.
    pub fn hand_on(&self, a: Vec2, b: Vec2, to: &mut ScanMemo) {
        // Decisions with nothing to scan leave nothing.
        if self.side_count == 0 {
            return;
        }
        if let Some(&scan) = self.find_side(a, b) {
            if to.find_side(a, b).is_none() {
                to.put_side(ScanMemo::side_key(a, b), scan);
            }
        }
    }

    /// How many side scans it holds.
    pub fn side_count(&self) -> usize {
        self.side_count
    }
}

/// Recent heights, by the point they were sampled at: a point is a corner
/// of up to six nodes of its level, of their cut pieces and of its
/// parents' midpoint fixes, decided at different times, and a decision's
/// [`ScanMemo`] only knew the heights of its own.
///
/// A height is a function of the texel-space point alone (one cache serves
/// one map: a worker's scratch, made anew for every refinement), so the table
/// keeps `(key, point, height)` in a slot found from the lattice key and
/// answers only for the very point (its coordinates' bits) it sampled: a
/// height found here is the one sampling gives, bit for bit, whichever
/// tree or tiling asked before. Direct-mapped: a slot holds the last point
/// that fell in it and a miss samples again, so nothing is ever cleared
/// and no index is kept. Against the per-tree hash map of every point it
/// replaces: callgrind `--threads 1` on the Blender peer job 6.294 -> 6.203
/// G, refine 0.441 -> 0.424 s on 1 thread (medians of 9 interleaved runs),
/// the same output bytes.
pub struct HeightCache {
    /// A fixed array, so that a slot's index (a hash's top bits) needs no
    /// bounds check (callgrind `--threads 1`, peer job: 4.964 -> 4.943 G).
    slots: Box<[Slot; SLOTS]>,
}

impl Default for HeightCache {
    /// Every slot empty: made with the worker's scratch, so that a look-up
    /// on the hot path needs no test for a table not made yet.
    fn default() -> Self {
        HeightCache { slots: Box::new([Slot([EMPTY, 0, 0, 0]); SLOTS]) }
    }
}

/// A cached height: the key it was asked for (its slot's hash, and
/// [`crate::key_map`]'s empty key for a slot never written), the point's
/// coordinates and the height, as bits.
#[derive(Clone, Copy)]
#[repr(align(16))]
struct Slot([u32; 4]);

/// Slots per cache: 4 KiB. A tree's decisions go depth first, so the
/// heights asked again are mostly recent ones: 256 slots sample about as
/// rarely as a map of the tree's every point (1.06 M samples against 1.05
/// M on the Blender peer job) and stay in the L1 cache, which 4096 did not
/// (fewer instructions, but refine 0.455 -> 0.511 s on 1 thread, medians
/// of 7 interleaved runs); 64 sample 4% more often.
const SLOTS: usize = 1 << 8;

impl HeightCache {
    /// The height at lattice point `k`, at texel-space `p`: kept, or
    /// `height(p)`, which is then kept.
    #[inline]
    fn get_or(&mut self, k: Key, p: Vec2, height: impl FnOnce(Vec2) -> f32) -> f32 {
        let (x, y) = (p.x.to_bits(), p.y.to_bits());
        let slot = &mut self.slots[(k.wrapping_mul(0x9e37_79b9) >> (32 - SLOTS.trailing_zeros())) as usize];
        if slot.0[0] == k && slot.0[1] == x && slot.0[2] == y {
            return f32::from_bits(slot.0[3]);
        }
        let h = height(p);
        *slot = Slot([k, x, y, h.to_bits()]);
        h
    }
}

/// Side scans of up to this many steps (two samples) sample one point at a
/// time: four lanes computed two or three samples for nothing, and short
/// sides are most of the scans on jobs finer than their map (callgrind,
/// Blender peer job: 10.09 -> 9.86 G; bench 200k unchanged).
const SCALAR_STEPS: u32 = 3;

/// How many steps a side scan takes from `a` to `b`: one per half texel
/// (as u32: their conversions to f32 are one instruction). It samples at
/// steps `1..steps`.
/// What a node's scan would sample ([`Deviation::scan_size`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ScanSize {
    /// No texel and no side step: the scan finds 0.
    Nothing,
    Texels,
    /// Over [`MAX_SCAN_TEXELS`]: not scanned.
    TooMany,
}

/// Texels a node's scan visits at most (a 2048 x 2048 map's): a node over
/// more — a triangle tiling the map thousands of times — is estimated by
/// its bounds instead, and split until its children are small enough to
/// scan. Scanned whole, such a triangle's nodes took minutes each when the
/// map held no difference to stop the scan early.
pub const MAX_SCAN_TEXELS: f32 = (1u32 << 22) as f32;

fn side_steps(a: Vec2, b: Vec2) -> u32 {
    whole(lesser(((b - a).length() * 2.0).ceil(), 1e6)) as u32
}

/// The rows (or columns) of texel centres from `lo` to `hi`.
fn texel_rows(lo: f32, hi: f32) -> std::ops::RangeInclusive<i64> {
    whole((lo - 0.5).ceil())..=whole((hi - 0.5).floor())
}

/// The x extent of triangle `p` on the line `y`.
fn row_span(p: [Vec2; 3], y: f32) -> Option<(f32, f32)> {
    let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
    for k in 0..3 {
        let (a, b) = (p[k], p[(k + 1) % 3]);
        if (a.y - y) * (b.y - y) <= 0.0 && a.y != b.y {
            let x = a.x + (y - a.y) / (b.y - a.y) * (b.x - a.x);
            lo = lesser(lo, x);
            hi = greater(hi, x);
        } else if a.y == y {
            lo = lesser(lo, a.x);
            hi = greater(hi, a.x);
        }
    }
    (lo <= hi).then_some((lo, hi))
}

/// Barycentric coordinates in a 2D triangle.
struct Barycentric {
    origin: Vec2,
    inverse: [Vec2; 2],
}

impl Barycentric {
    fn new(p: [Vec2; 3]) -> Option<Self> {
        let (e1, e2) = (p[1] - p[0], p[2] - p[0]);
        let det = e1.perp_dot(e2);
        (det.abs() > 1e-12).then(|| Barycentric {
            origin: p[0],
            inverse: [Vec2::new(e2.y, -e2.x) / det, Vec2::new(-e1.y, e1.x) / det],
        })
    }

    fn weights(&self, q: Vec2) -> [f32; 3] {
        let d = q - self.origin;
        let (b, c) = (self.inverse[0].dot(d), self.inverse[1].dot(d));
        [1.0 - b - c, b, c]
    }
}

/// The base curvature term of a triangle with corner frames `f`: how far
/// the midpoint rule moves a midpoint off the flat triangle, times 4/3
/// (a curved patch bulges more at its centre than at its edge midpoints).
/// Zero for the linear rule, whose refinement stays on the flat triangle.
pub fn curvature_term(rule: MidpointRule, f: [Frame; 3], smooth: [bool; 3]) -> f32 {
    if rule == MidpointRule::Linear {
        return 0.0;
    }
    let mut worst = 0.0f32;
    for k in 0..3 {
        if smooth[k] {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            // Butterfly's bulge is estimated by Hermite's: both follow the
            // normals' turn to second order.
            let rule = if rule == MidpointRule::Butterfly { MidpointRule::Hermite } else { rule };
            let bulge = midpoint::split(rule, true, a, b).position - (a.position + b.position) * 0.5;
            worst = worst.max(bulge.length());
        }
    }
    worst * 4.0 / 3.0
}

/// The normal-spread term of a triangle with corner normals `n`: how far
/// the normalised mean normal leaves the plain mean, `1 - cos(theta / 2)`
/// for normals `theta` apart, times 4/3 as above. Displacing by `d` along
/// normals that turn bends the surface by about `d` times this, even where
/// the height is constant.
pub fn spread_term(n: [Vec3; 3]) -> f32 {
    let mut worst = 0.0f32;
    for k in 0..3 {
        let sum = (n[k] + n[(k + 1) % 3]) * 0.5;
        worst = worst.max((sum.normalize_or_zero() - sum).length());
    }
    worst * 4.0 / 3.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lattice;

    fn map(w: usize, h: usize, f: impl Fn(usize, usize) -> f32) -> HeightMap {
        HeightMap::new(w, h, (0..w * h).map(|k| f(k % w, k / w)).collect(), Wrap::Repeat).unwrap()
    }

    #[test]
    fn a_planar_ramp_has_no_map_error_and_a_bump_has_its_height() {
        let ramp = map(16, 16, |i, j| 0.01 * i as f32 + 0.02 * j as f32);
        let d = Deviation::new(&ramp, 2.0);
        let p = [Vec2::new(2.0, 2.0), Vec2::new(12.0, 3.0), Vec2::new(4.0, 13.0)];
        let h = p.map(|q| d.height(q));
        assert!(d.map_error(p, h, f32::INFINITY, None) < 1e-5);
        let bump = map(16, 16, |i, j| if (i, j) == (6, 6) { 1.0 } else { 0.0 });
        let d = Deviation::new(&bump, 2.0);
        let h = p.map(|q| d.height(q));
        assert!((d.map_error(p, h, f32::INFINITY, None) - 2.0).abs() < 1e-6);
        assert!(d.bound(p) >= 2.0);
        // Far from the bump, the bound alone says flat.
        let far = [Vec2::new(10.0, 10.0), Vec2::new(14.0, 10.0), Vec2::new(10.0, 14.0)];
        assert_eq!(d.bound(far), 0.0);
    }

    #[test]
    fn remembered_scans_give_the_scans_values_whichever_way_a_side_runs() {
        let m = map(32, 32, |i, j| ((i * 7 + j * 13) % 11) as f32 / 11.0);
        let d = Deviation::new(&m, 1.0);
        let (a, b, c, e) = (Vec2::new(3.3, 4.1), Vec2::new(17.9, 6.2), Vec2::new(9.4, 19.7), Vec2::new(21.5, 22.0));
        let mut memo = ScanMemo::default();
        // Two triangles sharing the side b-c, which they run in opposite
        // directions; then the first again with a stop the scans pass (a
        // stopped scan returns the first value over the stop, a remembered
        // complete one its largest: both say "over").
        for (p, stop) in [([a, b, c], f32::INFINITY), ([c, b, e], f32::INFINITY), ([a, b, c], 0.05)] {
            let h = d.heights(p);
            let plain = d.map_error(p, h, stop, None);
            let remembered = d.map_error(p, h, stop, Some(&mut memo));
            match stop.is_finite() {
                true => assert!(plain > stop && remembered > stop),
                false => assert_eq!(remembered, plain),
            }
        }
        assert_eq!(memo.side_count, 5);
    }

    #[test]
    fn cached_heights_are_the_sampled_ones_wherever_a_point_is_tiled() {
        let m = map(8, 8, |x, y| ((x * 7 + y * 3) % 5) as f32 / 4.0);
        let d = Deviation::new(&m, 1.0);
        let keys = [lattice::key(0, 0), lattice::key(4, 0), lattice::key(0, 4)];
        let p = [Vec2::new(1.3, 2.7), Vec2::new(5.2, 2.9), Vec2::new(1.1, 6.4)];
        let mut cache = HeightCache::default();
        assert_eq!(d.heights_cached(keys, p, &mut cache), d.heights(p));
        assert_eq!(d.heights_cached(keys, p, &mut cache), d.heights(p), "found again");
        // The same lattice point at other coordinates (another tiling) is
        // sampled there, not taken from the cache.
        let moved = p.map(|q| q + Vec2::new(8.0, 0.0));
        assert_eq!(d.heights_cached(keys, moved, &mut cache), d.heights(moved));
        assert_eq!(d.heights_cached(keys, p, &mut cache), d.heights(p));
        // Far more points than slots, asked twice over: every answer is the
        // sampled height, whatever the slots last held.
        for round in 0..2 {
            for k in 0..3 * SLOTS as u32 {
                let (a, b) = (k % 61, k / 61);
                let q = [Vec2::new(a as f32 * 0.13, b as f32 * 0.29), Vec2::new(a as f32 * 0.07, 7.9), Vec2::ZERO];
                let keys = [lattice::key(a, b), lattice::key(b, a), lattice::key(0, 0)];
                assert_eq!(d.heights_cached(keys, q, &mut cache), d.heights(q), "point {k}, round {round}");
            }
        }
    }

    #[test]
    fn side_scans_four_wide_give_the_one_at_a_time_answers() {
        // Against the plain loop (every sample through the general sampler,
        // one at a time), to the bit: complete scans and stopped ones, on
        // sides of every length class, inside the map and across its edge.
        let m = map(48, 40, |i, j| ((i * 7919 + j * 104_729) % 101) as f32 / 101.0);
        let d = Deviation::new(&m, 0.7);
        let plain = |(a, ha): (Vec2, f32), (b, hb): (Vec2, f32), stop: f32| {
            let ((a, ha), (b, hb)) = lesser_first((a, ha), (b, hb));
            let steps = ((b - a).length() * 2.0).ceil() as u32;
            let mut worst = 0.0f32;
            for s in 1..steps {
                let t = s as f32 / steps as f32;
                worst = worst.max((m.sample_texel(a + (b - a) * t) - (ha + (hb - ha) * t)).abs() * 0.7);
                if worst > stop {
                    return (worst, false);
                }
            }
            (worst, true)
        };
        let mut checked = [0; 2];
        for k in 0..400u32 {
            let f = |n: u32| (n.wrapping_mul(2_654_435_761) >> 8) as f32 / (1u32 << 24) as f32;
            let a = Vec2::new(0.6 + 46.0 * f(k), 0.6 + 38.0 * f(k + 1000));
            let len = [0.3, 0.8, 1.2, 2.1, 3.4, 7.7, 20.0][k as usize % 7];
            let b = a + Vec2::new(f(k + 2000) - 0.5, f(k + 3000) - 0.5).normalize_or_zero() * len;
            let (ha, hb) = (f(k + 4000), f(k + 5000));
            let stop = [f32::INFINITY, 0.3, 0.05][k as usize % 3];
            let got = d.side_error((a, ha), (b, hb), side_steps(a, b), stop);
            assert_eq!((got.worst, got.complete), plain((a, ha), (b, hb), stop), "{a} {b} {stop}");
            checked[m.holds_inside(a, b) as usize] += 1;
        }
        assert!(checked[0] > 20 && checked[1] > 200, "{checked:?}");
    }

    #[test]
    fn interior_scans_give_the_wrapped_texels_answers() {
        // Against a plain loop (each centre's texel looked up and wrapped on
        // its own), to the bit: the largest difference and its peak,
        // complete scans and stopped ones, on triangles of many sizes, on
        // the map, across its edges and off it, repeating and clamped.
        let f = |n: u32| (n.wrapping_mul(2_654_435_761) >> 8) as f32 / (1u32 << 24) as f32;
        let mut large = 0;
        for wrap in [Wrap::Repeat, Wrap::Clamp] {
            let m = HeightMap::new(29, 23, (0..29 * 23).map(|k| f(k as u32 + 77)).collect(), wrap).unwrap();
            let d = Deviation::new(&m, 0.7);
            let plain = |p: [Vec2; 3], h: [f32; 3], stop: f32| {
                let bary = Barycentric::new(p).unwrap();
                let (mut worst, mut peak) = (0.0f32, None);
                let (lo, hi) = (p[0].min(p[1]).min(p[2]), p[0].max(p[1]).max(p[2]));
                for j in texel_rows(lo.y, hi.y) {
                    let y = j as f32 + 0.5;
                    let Some((x0, x1)) = row_span(p, y) else { continue };
                    for i in (x0 - 0.5).ceil() as i64..=(x1 - 0.5).floor() as i64 {
                        let w = bary.weights(Vec2::new(i as f32 + 0.5, y));
                        let delta = m.texel(i, j) - (w[0] * h[0] + w[1] * h[1] + w[2] * h[2]);
                        if delta.abs() * 0.7 > worst {
                            (worst, peak) = (delta.abs() * 0.7, Some(Peak { weights: w, delta, side: None }));
                            if worst > stop {
                                return (worst, peak);
                            }
                        }
                    }
                }
                (worst, peak)
            };
            for k in 0..600u32 {
                let size = [0.7, 2.5, 6.0, 14.0, 40.0][k as usize % 5];
                let c = Vec2::new(60.0 * f(k) - 15.0, 50.0 * f(k + 1) - 12.0);
                let p = [0, 1, 2].map(|v| c + Vec2::new(f(k * 3 + v + 10) - 0.5, f(k * 3 + v + 20) - 0.5) * size);
                if Barycentric::new(p).is_none() {
                    continue;
                }
                let h = [f(k + 30), f(k + 40), f(k + 50)];
                let stop = [f32::INFINITY, 0.4, 0.1][k as usize % 3];
                assert_eq!(d.interior_error(p, h, stop), plain(p, h, stop), "{wrap:?} {p:?} {stop}");
                large += (size >= 6.0) as usize;
            }
        }
        assert!(large > 300, "{large}");
    }

    #[test]
    fn triangles_that_sample_nothing_scan_to_zero() {
        // Tiny triangles everywhere on a noisy map, some right at texel
        // centres: whenever the shortcut says there is nothing to sample,
        // the scan finds nothing; and the shortcut is taken often.
        let m = map(24, 20, |i, j| ((i * 7919 + j * 104_729) % 101) as f32 / 101.0);
        let d = Deviation::new(&m, 0.7);
        let f = |n: u32| (n.wrapping_mul(2_654_435_761) >> 8) as f32 / (1u32 << 24) as f32;
        let mut taken = 0;
        for k in 0..4000u32 {
            let size = [0.05, 0.2, 0.35, 0.5, 0.9][k as usize % 5];
            let mut a = Vec2::new(1.0 + 21.0 * f(k), 1.0 + 17.0 * f(k + 9000));
            if k % 7 == 0 {
                a = a.floor() + Vec2::splat(0.5);
            }
            let p = [a, a + Vec2::new(f(k + 1), f(k + 2)) * size, a + Vec2::new(-f(k + 3), f(k + 4)) * size];
            if d.scan_size(p) == ScanSize::Nothing {
                taken += 1;
                let h = p.map(|q| d.height(q));
                assert_eq!(d.map_error(p, h, f32::INFINITY, None), 0.0, "{p:?}");
            }
        }
        assert!(taken > 1000, "{taken}");
    }

    #[test]
    fn pyramid_ranges_wrap_and_clamp() {
        let m = map(5, 3, |i, j| (i + 10 * j) as f32);
        let p = MinMaxPyramid::new(&m);
        assert_eq!(p.range(Wrap::Repeat, (4, 5), (0, 0)), (0.0, 4.0));
        assert_eq!(p.range(Wrap::Repeat, (1, 2), (1, 2)), (11.0, 22.0));
        assert_eq!(p.range(Wrap::Clamp, (-3, 0), (5, 9)), (20.0, 20.0));
        assert_eq!(p.range(Wrap::Repeat, (-100, 100), (0, 2)), (0.0, 24.0));
    }

    #[test]
    fn pyramid_ranges_are_the_texels_own() {
        // Rectangles on the map (the fast path, which must give what the
        // pieces do), across its borders and larger than it, against
        // every texel they cover.
        let mut rng = crate::synthetic::TestRandom(9);
        let mut random = |n: u32| rng.below(n);
        let (w, h) = (37usize, 23usize);
        let texels: Vec<f32> = (0..w * h).map(|_| random(1000) as f32).collect();
        let m = HeightMap::new(w, h, texels.clone(), Wrap::Repeat).unwrap();
        let p = MinMaxPyramid::new(&m);
        for _ in 0..5000 {
            let (i0, j0) = (random(60) as i64 - 10, random(40) as i64 - 8);
            let (i1, j1) = (i0 + random(45) as i64, j0 + random(30) as i64);
            for wrap in [Wrap::Repeat, Wrap::Clamp] {
                let mut want = (f32::INFINITY, f32::NEG_INFINITY);
                for j in j0..=j1 {
                    for i in i0..=i1 {
                        let v = texels[wrap.index(j, h) * w + wrap.index(i, w)];
                        want = (want.0.min(v), want.1.max(v));
                    }
                }
                // Cells cover the rectangle: a bound of its texels' range.
                let got = p.range(wrap, (i0, i1), (j0, j1));
                assert!(got.0 <= want.0 && got.1 >= want.1, "{wrap:?} {i0}..{i1} {j0}..{j1}");
                if i0 >= 0 && j0 >= 0 && i1 < w as i64 && j1 < h as i64 {
                    assert_eq!(got, p.range_pieces(wrap, (i0, i1), (j0, j1)));
                }
                if i1 - i0 <= 1 && j1 - j0 <= 1 {
                    assert_eq!(got, want, "{wrap:?} {i0}..{i1} {j0}..{j1}");
                }
            }
        }
    }
}
