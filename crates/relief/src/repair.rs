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

use crate::lattice::{self, Key};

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
        let m =
            lattice::midpoint(side[0], side[side.len() - 1]).expect("a split side has a midpoint");
        side.iter()
            .position(|&k| k == m)
            .expect("a split side holds its midpoint")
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

    #[test]
    fn an_unsplit_leaf_stays_whole() {
        assert_eq!(run([&[C0, C1], &[C1, C2], &[C2, C0]]), vec![[C0, C1, C2]]);
    }

    #[test]
    fn one_split_side_fans_from_the_opposite_corner() {
        let m0 = key(N / 2, 0);
        assert_eq!(
            run([&[C0, m0, C1], &[C1, C2], &[C2, C0]]),
            vec![[C1, C2, m0], [m0, C2, C0]]
        );
    }

    #[test]
    fn two_split_sides_zigzag_then_fan() {
        let (a, m0, b) = (key(N / 4, 0), key(N / 2, 0), key(3 * N / 4, 0));
        let m1 = key(N / 2, N / 2);
        let got = run([&[C0, a, m0, b, C1], &[C1, m1, C2], &[C2, C0]]);
        // Unsplit side C2-C0: zigzag from it, P = C2 m1 C1, Q = C0 a m0 b C1;
        // one step on P reaches m1, P's second-last vertex: fan from m1.
        let expected = vec![
            [C2, C0, m1],
            [m1, C0, a],
            [m1, a, m0],
            [m1, m0, b],
            [m1, b, C1],
        ];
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
        assert_eq!(
            got,
            vec![
                [m[0], m[2], a],
                [a, m[2], C0],
                [m[0], C1, m[1]],
                [m[2], m[1], C2],
                [m[0], m[1], m[2]],
            ]
        );
        // V - 2 triangles for V = 7 boundary vertices.
        assert_eq!(got.len(), 5);
    }
}
