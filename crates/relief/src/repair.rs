//! T-junction repair (the seed's "Repairing the Mesh After Subdivision").
//!
//! Input: a leaf triangle's three sides as vertex chains — side `k` from
//! corner `k` to corner `k + 1`, both ends included, with every vertex that
//! a finer neighbour put on it. Output: triangles over exactly those
//! vertices, in the leaf's winding. No vertex is added, so no new
//! T-junction can appear, and a polygon of `V` chain vertices always gives
//! `V - 2` triangles.
//!
//! The seed's rule: if all three sides are split, split 1-to-4 at their
//! midpoints (which are on the chains, the lattice being dyadic) and repair
//! the children; otherwise take an unsplit side `AB` and zigzag along the
//! other two sides, `AC` and `BC`, from `AB` towards `C`, alternating sides,
//! until one side reaches its second-last vertex; then fan from that vertex
//! over what remains of the other side.
//!
//! After balancing ([`crate::balance`]) every side holds at most its
//! midpoint, and [`triangulate_balanced`] uses the four red-green patterns
//! instead: 1, 2 (bisection from the opposite corner), 3 (a corner triangle
//! and a quad cut along its better diagonal) or 4 (1-to-4) triangles.

use glam::Vec3;

use crate::finite::{greater, lesser};
use crate::lattice::{self, Key};

/// Which repair makes the triangles of a leaf with split sides.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Repair {
    /// Balance neighbours to one level apart, then red-green patterns with
    /// the better diagonal: no slivers. Default.
    #[default]
    Balanced,
    /// The seed's zigzag and fan, with no balancing.
    Seed,
}

/// A base triangle on its flat corners, as the balanced repair and the cut
/// decisions draw on it: the points of lattice keys, and which diagonal
/// cuts the quad of a split of two sides.
///
/// Why the diagonal is known per base triangle: every node of a tree is
/// its base triangle scaled by a power of two, turned a half turn or not,
/// its corners renamed by a rotation (so are the four children of a split),
/// and [`second_diagonal`] compares angles, which none of that changes. So
/// a node's answer for side `u` is the base triangle's for the base side
/// its side `u` runs along, three answers found once, rather than four
/// angle measures for every node that asks (3.5% of the error mode's
/// samples on the Blender peer job). Only where the two diagonals are
/// equally good (an equilateral base, say) could a node's own rounding
/// have picked otherwise; the base's pick holds for all of them.
#[derive(Clone, Copy, Debug)]
pub struct Flat {
    corners: [Vec3; 3],
    /// [`second_diagonal`] of the base triangle, side by side.
    second: [bool; 3],
}

impl Flat {
    /// The base triangle on `corners`.
    pub fn new(corners: [Vec3; 3]) -> Self {
        let keys: [Key; 6] = std::array::from_fn(|i| match i {
            0..3 => lattice::CORNERS[i],
            _ => lattice::midpoint(lattice::CORNERS[i - 3], lattice::CORNERS[(i - 2) % 3]).expect("corners are even"),
        });
        let mut flat = Flat { corners, second: [false; 3] };
        flat.second = std::array::from_fn(|u| second_diagonal(u, |i| flat.position(keys[i])));
        flat
    }

    /// A key's point on the flat triangle.
    pub fn position(&self, k: Key) -> Vec3 {
        let w = lattice::weights(k);
        self.corners[0] * w[0] + self.corners[1] * w[1] + self.corners[2] * w[2]
    }

    /// [`second_diagonal`] for side `u` of a node of the tree whose first
    /// two corners are `k0` and `k1`.
    pub fn second_diagonal(&self, k0: Key, k1: Key, u: usize) -> bool {
        self.second[(u + base_side(k0, k1)) % 3]
    }
}

/// The base side that the side from `k0` to `k1` of a node runs along,
/// either way: side 0 runs along the first lattice axis, side 2 along the
/// second, side 1 along neither.
fn base_side(k0: Key, k1: Key) -> usize {
    let ((a0, b0), (a1, b1)) = (lattice::coords(k0), lattice::coords(k1));
    match (b0 == b1, a0 == a1) {
        (true, _) => 0,
        (_, true) => 2,
        _ => 1,
    }
}

/// Triangulates a leaf of a balanced refinement of the base triangle
/// `flat`, which chooses diagonals by their smallest angle. Sides holding
/// at most their midpoint use the red-green patterns; longer sides (where
/// balancing let a finer neighbour be, its angles being good enough) the
/// triangulation with the widest smallest angle.
pub fn triangulate_balanced(sides: [&[Key]; 3], flat: &Flat, out: &mut Vec<[Key; 3]>) {
    if sides.iter().any(|s| s.len() > 3) {
        return triangulate_widest(sides, |k| flat.position(k), out);
    }
    // Corners 0, 1, 2 and side k's midpoint (if any) as point 3 + k.
    let mut keys = [0; 6];
    for (k, s) in sides.iter().enumerate() {
        keys[k] = s[0];
        keys[3 + k] = s[s.len() / 2];
    }
    let split = sides.map(|s| s.len() == 3);
    let mut triangles = [[0; 3]; 4];
    let n = red_green_with(split, |u| flat.second_diagonal(keys[0], keys[1], u), &mut triangles);
    out.extend(triangles[..n].iter().map(|t| t.map(|i| keys[i])));
}

/// For a triangle split at the midpoints of its two sides other than `u`:
/// whether the quad `a = u, b = u + 1`, then the midpoints `mb` of side
/// `u + 1` and `ma` of side `u + 2`, takes the diagonal `b-ma` (true) or
/// `a-mb` (false): the one whose triangles' smallest angle is larger
/// (`a-mb` on ties). `position` places the points as [`red_green_with`]'s.
pub fn second_diagonal(u: usize, position: impl Fn(usize) -> Vec3) -> bool {
    let (a, b) = (u, (u + 1) % 3);
    let (mb, ma) = (3 + (u + 1) % 3, 3 + (u + 2) % 3);
    let [pa, pb, pmb, pma] = [a, b, mb, ma].map(&position);
    let m = [[pa, pb, pmb], [pa, pmb, pma], [pa, pb, pma], [pb, pmb, pma]].map(min_angle);
    let first = m[0].min(m[1]);
    m[2] > first && m[3] > first
}

/// The red-green pattern of a triangle whose side `k` is split at its
/// midpoint where `split[k]`: its triangles, as points 0, 1, 2 (the
/// corners) and 3 + k (side k's midpoint), written to `out`; returns how
/// many. `second(u)` says which diagonal cuts a quad, as
/// [`second_diagonal`] answers (asked only for a split of two sides). The
/// cut decisions of refinement draw their pieces with this too, so what
/// they test is what the repair makes.
pub fn red_green_with(split: [bool; 3], second: impl FnOnce(usize) -> bool, out: &mut [[usize; 3]; 4]) -> usize {
    match split.iter().filter(|&&s| s).count() {
        0 => {
            out[0] = [0, 1, 2];
            1
        }
        1 => {
            let s = split.iter().position(|&s| s).unwrap();
            out[0] = [s, 3 + s, (s + 2) % 3];
            out[1] = [3 + s, (s + 1) % 3, (s + 2) % 3];
            2
        }
        2 => {
            let u = split.iter().position(|&s| !s).unwrap();
            let (a, b, apex) = (u, (u + 1) % 3, (u + 2) % 3);
            let (mb, ma) = (3 + (u + 1) % 3, 3 + (u + 2) % 3);
            out[0] = [mb, apex, ma];
            // The quad a, b, mb, ma split by either diagonal.
            [out[1], out[2]] = if second(u) { [[a, b, ma], [b, mb, ma]] } else { [[a, b, mb], [a, mb, ma]] };
            3
        }
        _ => {
            *out = [[0, 3, 5], [3, 1, 4], [5, 4, 2], [3, 4, 5]];
            4
        }
    }
}

/// Polygons up to this many vertices get the widest triangulation; beyond
/// it (a leaf beside a far finer neighbour, which balancing splits anyway)
/// the seed's rule, as the search grows with the cube of the count.
const WIDEST_MAX: usize = 16;

/// The triangulation of the leaf's boundary polygon whose smallest angle is
/// largest: dynamic programming over the polygon's chords (the polygon is
/// convex with collinear runs, so every chord splits it in two). Triangles
/// on three collinear vertices have angle 0 and lose to any real choice;
/// ties keep the first, so the result is deterministic.
fn triangulate_widest(sides: [&[Key]; 3], position: impl Fn(Key) -> Vec3, out: &mut Vec<[Key; 3]>) {
    let n: usize = sides.iter().map(|s| s.len() - 1).sum();
    if n > WIDEST_MAX {
        return triangulate(sides, out);
    }
    // On the stack: a leaf's polygon is small, and three heap blocks a
    // leaf cost more than the search on the Blender peer job's ~6-vertex
    // polygons.
    let mut v = [0; WIDEST_MAX];
    for (slot, &k) in v.iter_mut().zip(sides.iter().flat_map(|s| &s[..s.len() - 1])) {
        *slot = k;
    }
    let mut p = [Vec3::ZERO; WIDEST_MAX];
    for (q, &k) in p.iter_mut().zip(&v[..n]) {
        *q = position(k);
    }
    // best[i][j]: widest smallest angle over v[i..=j] closed by chord i-j;
    // apex[i][j]: the vertex its triangle on that chord uses.
    let mut best = [[f32::INFINITY; WIDEST_MAX]; WIDEST_MAX];
    let mut apex = [[0usize; WIDEST_MAX]; WIDEST_MAX];
    for span in 2..n {
        for i in 0..n - span {
            let j = i + span;
            best[i][j] = f32::NEG_INFINITY;
            for k in i + 1..j {
                let score = lesser(lesser(best[i][k], best[k][j]), min_angle([p[i], p[k], p[j]]));
                if score > best[i][j] {
                    (best[i][j], apex[i][j]) = (score, k);
                }
            }
        }
    }
    // The chords still to draw: at most one a vertex.
    let (mut stack, mut top) = ([(0, 0); WIDEST_MAX], 1);
    stack[0] = (0, n - 1);
    while top > 0 {
        top -= 1;
        let (i, j) = stack[top];
        if j - i >= 2 {
            let k = apex[i][j];
            out.push([v[i], v[k], v[j]]);
            (stack[top], stack[top + 1]) = ((k, j), (i, k));
            top += 2;
        }
    }
}

/// The squared sine of a triangle's smallest angle: ordered as the angle
/// itself (which is at most 60 degrees) and free of trigonometry, which
/// dominated the cut decisions' cost. The smallest angle lies between the
/// two longest sides, so its sine is `|e1 x e2|` over their lengths. 0 for
/// a degenerate triangle.
pub(crate) fn min_angle(p: [Vec3; 3]) -> f32 {
    // Sides scaled to about unit size, against overflow and underflow.
    let (e1, e2) = (p[1] - p[0], p[2] - p[0]);
    let scale = e1.abs().max_element().max(e2.abs().max_element());
    if !(scale > 0.0 && scale.is_finite()) {
        return 0.0;
    }
    let (a, b) = (e1 / scale, e2 / scale);
    let l = [a.length_squared(), b.length_squared(), (b - a).length_squared()];
    // The two longest sides' product is the largest of the three pairwise
    // products (rounding is monotonic, so exactly so), without a sort.
    let longest = greater(greater(l[1] * l[2], l[0] * l[2]), l[0] * l[1]);
    if longest > 0.0 {
        a.cross(b).length_squared() / longest
    } else {
        0.0
    }
}

/// Triangulates a leaf with side chains `sides`, appending to `out`.
pub fn triangulate(sides: [&[Key]; 3], out: &mut Vec<[Key; 3]>) {
    debug_assert!(sides.iter().all(|s| s.len() >= 2));
    match sides.iter().position(|s| s.len() == 2) {
        Some(unsplit) => zigzag(sides, unsplit, out),
        None => split_four(sides, out),
    }
}

/// All three sides are split: 1-to-4 at the side midpoints, then repair.
fn split_four(s: [&[Key]; 3], out: &mut Vec<[Key; 3]>) {
    let mid = |side: &[Key]| {
        let m = lattice::midpoint(side[0], side[side.len() - 1]).expect("a split side has a midpoint");
        side.iter().position(|&k| k == m).expect("a split side holds its midpoint")
    };
    let [i0, i1, i2] = s.map(mid);
    let [m0, m1, m2] = [s[0][i0], s[1][i1], s[2][i2]];
    triangulate([&s[0][..=i0], &[m0, m2], &s[2][i2..]], out);
    triangulate([&s[0][i0..], &s[1][..=i1], &[m1, m0]], out);
    triangulate([&[m2, m1], &s[1][i1..], &s[2][..=i2]], out);
    out.push([m0, m1, m2]);
}

/// The seed's zigzag and fan, `unsplit` being side `AB`.
fn zigzag(s: [&[Key]; 3], unsplit: usize, out: &mut Vec<[Key; 3]>) {
    // P runs A -> C (side u + 2 reversed), Q runs B -> C (side u + 1).
    let p: Vec<Key> = s[(unsplit + 2) % 3].iter().rev().copied().collect();
    let q = s[(unsplit + 1) % 3];
    let (m, n) = (p.len() - 1, q.len() - 1);
    let (mut i, mut j) = (0, 0);
    let mut on_p = true;
    loop {
        if i == m - 1 {
            out.extend((j..n).map(|j| [p[i], q[j], q[j + 1]]));
            return;
        }
        if j == n - 1 {
            out.extend((i..m).map(|i| [p[i], q[j], p[i + 1]]));
            return;
        }
        if on_p {
            out.push([p[i], q[j], p[i + 1]]);
            i += 1;
        } else {
            out.push([p[i], q[j], q[j + 1]]);
            j += 1;
        }
        on_p = !on_p;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use lattice::{key, N};

    const C0: Key = key(0, 0);
    const C1: Key = key(N, 0);
    const C2: Key = key(0, N);

    fn run(sides: [&[Key]; 3]) -> Vec<[Key; 3]> {
        let mut out = Vec::new();
        triangulate(sides, &mut out);
        out
    }

    fn balanced(sides: [&[Key]; 3]) -> Vec<[Key; 3]> {
        let flat = Flat::new([Vec3::ZERO, Vec3::new(N as f32, 0.0, 0.0), Vec3::new(0.0, N as f32, 0.0)]);
        let mut out = Vec::new();
        triangulate_balanced(sides, &flat, &mut out);
        out
    }

    #[test]
    fn every_nodes_diagonals_are_its_base_triangles() {
        // Down four levels of splits, every node of each slanted base
        // triangle (no two diagonals nearly equal) picks for each side what
        // its own points would pick.
        let bases = [
            [Vec3::ZERO, Vec3::new(3.0, 0.2, 0.0), Vec3::new(0.7, 1.3, 0.4)],
            [Vec3::ZERO, Vec3::new(0.8, 0.1, 0.0), Vec3::new(1.9, 2.3, 0.4)],
            [Vec3::new(1.0, 1.0, 1.0), Vec3::new(-2.0, 0.5, 0.0), Vec3::new(0.3, -0.4, 2.0)],
        ];
        let mut picked = [0; 2];
        for corners in bases {
            let flat = Flat::new(corners);
            let mut nodes = vec![lattice::CORNERS];
            for _ in 0..4 {
                let node = |keys| crate::refine::Node { keys, uv: Default::default(), level: 0, child: 0 };
                nodes = nodes.iter().flat_map(|&k| node(k).children().0.map(|c| c.keys)).collect();
                for k in &nodes {
                    let points: [Vec3; 6] = std::array::from_fn(|i| match i {
                        0..3 => flat.position(k[i]),
                        _ => flat.position(lattice::midpoint(k[i - 3], k[(i - 2) % 3]).unwrap()),
                    });
                    for u in 0..3 {
                        let own = second_diagonal(u, |i| points[i]);
                        assert_eq!(flat.second_diagonal(k[0], k[1], u), own, "{corners:?} {k:?} side {u}");
                        picked[own as usize] += 1;
                    }
                }
            }
        }
        assert!(picked.iter().all(|&n| n > 100), "{picked:?}");
    }

    #[test]
    fn balanced_patterns_bisect_and_pick_the_better_diagonal() {
        let m = [key(N / 2, 0), key(N / 2, N / 2), key(0, N / 2)];
        assert_eq!(balanced([&[C0, C1], &[C1, C2], &[C2, C0]]), vec![[C0, C1, C2]]);
        // The hypotenuse split: two right isosceles halves.
        assert_eq!(balanced([&[C0, C1], &[C1, m[1], C2], &[C2, C0]]), vec![[C1, m[1], C0], [m[1], C2, C0]]);
        // Sides 0 and 1 split, side 2 whole: corner triangle at C1, then the
        // quad C2 C0 m0 m1 cut along C0-m1 (45 deg) rather than C2-m0 (18.4 deg).
        let got = balanced([&[C0, m[0], C1], &[C1, m[1], C2], &[C2, C0]]);
        assert_eq!(got, vec![[m[0], C1, m[1]], [C2, C0, m[1]], [C0, m[0], m[1]]]);
        let all = balanced([&[C0, m[0], C1], &[C1, m[1], C2], &[C2, m[2], C0]]);
        assert_eq!(all.len(), 4);
    }

    #[test]
    fn a_crowded_side_gets_the_widest_triangulation() {
        // Three points on the hypotenuse: the seed rule zigzags from a leg,
        // the widest triangulation fans from the right angle (18.4 degrees
        // at worst).
        let h: Vec<Key> = (0..=4).map(|i| key(N - i * N / 4, i * N / 4)).collect();
        let got = balanced([&[C0, C1], &h, &[C2, C0]]);
        assert_eq!(got.len(), 4);
        assert!(got.iter().all(|t| t.contains(&C0)), "{got:?}");
        let place = |k: Key| {
            let (a, b) = lattice::coords(k);
            Vec3::new(a as f32, b as f32, 0.0)
        };
        let worst = got.iter().map(|t| min_angle(t.map(place))).fold(f32::MAX, f32::min);
        assert!((worst - 18.43f32.to_radians().sin().powi(2)).abs() < 1e-3, "{worst}");
    }

    #[test]
    fn an_unsplit_leaf_stays_whole() {
        assert_eq!(run([&[C0, C1], &[C1, C2], &[C2, C0]]), vec![[C0, C1, C2]]);
    }

    #[test]
    fn one_split_side_fans_from_the_opposite_corner() {
        let m0 = key(N / 2, 0);
        assert_eq!(run([&[C0, m0, C1], &[C1, C2], &[C2, C0]]), vec![[C1, C2, m0], [m0, C2, C0]]);
    }

    #[test]
    fn two_split_sides_zigzag_then_fan() {
        let (a, m0, b) = (key(N / 4, 0), key(N / 2, 0), key(3 * N / 4, 0));
        let m1 = key(N / 2, N / 2);
        let got = run([&[C0, a, m0, b, C1], &[C1, m1, C2], &[C2, C0]]);
        // Unsplit side C2-C0: zigzag from it, P = C2 m1 C1, Q = C0 a m0 b C1;
        // one step on P reaches m1, P's second-last vertex: fan from m1.
        let expected = vec![[C2, C0, m1], [m1, C0, a], [m1, a, m0], [m1, m0, b], [m1, b, C1]];
        assert_eq!(got, expected);
    }

    #[test]
    fn zigzag_alternates_between_the_sides() {
        let q: Vec<Key> = (0..=4).map(|i| key(i * N / 4, 0)).collect();
        let p: Vec<Key> = (0..=4).map(|i| key(N - i * N / 4, i * N / 4)).collect();
        // Side 0 and side 1 split in quarters, side 2 whole: A = C2, B = C0, C = C1.
        let got = run([&q, &p, &[C2, C0]]);
        let pr: Vec<Key> = p.iter().rev().copied().collect();
        let expected = vec![
            [pr[0], q[0], pr[1]],
            [pr[1], q[0], q[1]],
            [pr[1], q[1], pr[2]],
            [pr[2], q[1], q[2]],
            [pr[2], q[2], pr[3]],
            [pr[3], q[2], q[3]],
            [pr[3], q[3], q[4]],
        ];
        assert_eq!(got, expected);
    }

    #[test]
    fn three_split_sides_split_in_four_and_repair() {
        let m = [key(N / 2, 0), key(N / 2, N / 2), key(0, N / 2)];
        let a = key(N / 4, 0); // side 0 split again between C0 and m0
        let got = run([&[C0, a, m[0], C1], &[C1, m[1], C2], &[C2, m[2], C0]]);
        assert_eq!(got, vec![[m[0], m[2], a], [a, m[2], C0], [m[0], C1, m[1]], [m[2], m[1], C2], [m[0], m[1], m[2]],]);
        // V - 2 triangles for V = 7 boundary vertices.
        assert_eq!(got.len(), 5);
    }
}
