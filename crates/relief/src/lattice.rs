//! Dyadic lattice coordinates inside one base triangle.
//!
//! Every vertex that refinement makes inside base triangle `(c0, c1, c2)`
//! lies at `c0 + a/N (c1 - c0) + b/N (c2 - c0)` with integers `a, b >= 0`,
//! `a + b <= N`, `N = 2^MAX_LEVEL`. A [`Key`] packs `(a, b)` into a `u32`, so
//! that vertices are found by hashing one integer, and a side point is told
//! by its distance from the side's first corner in lattice units.
//!
//! Sides are numbered as triangle sides: side `k` runs from corner `k` to
//! corner `k + 1`.

/// Deepest refinement level: 1-to-4 splits below a base triangle.
pub const MAX_LEVEL: u32 = 15;
/// Lattice units along a base side.
pub const N: u32 = 1 << MAX_LEVEL;

/// A lattice point `(a, b)` packed as `a | b << 16`.
pub type Key = u32;

/// Packs `(a, b)`.
#[inline]
pub const fn key(a: u32, b: u32) -> Key {
    a | (b << 16)
}

/// Unpacks a key into `(a, b)`.
#[inline]
pub const fn coords(k: Key) -> (u32, u32) {
    (k & 0xffff, k >> 16)
}

/// The base triangle's corners.
pub const CORNERS: [Key; 3] = [key(0, 0), key(N, 0), key(0, N)];

/// The midpoint of `p`-`q`, if it is a lattice point.
///
/// Both coordinates are summed by one addition of the keys: a coordinate
/// is at most `N = 2^15`, so two distinct lattice points' sum below `2^16`
/// in each half (both at `N` only at one corner, the equal points handled
/// first), and nothing carries from one half into the other. The balance,
/// the repair check and subdivision ask this for every leaf side
/// (callgrind `--threads 1` on the Blender peer job: 5.066 -> 4.964 G,
/// the same bytes).
#[inline]
pub fn midpoint(p: Key, q: Key) -> Option<Key> {
    if p == q {
        return Some(p);
    }
    let sum = p + q;
    (sum & 0x0001_0001 == 0).then_some((sum >> 1) & 0x7fff_7fff)
}

/// The side a key lies on and its distance from that side's first corner,
/// or `None` for an interior point or a corner.
pub fn side_of(k: Key) -> Option<(usize, u32)> {
    let (a, b) = coords(k);
    match (a, b) {
        (0, 0) | (N, 0) | (0, N) => None,
        (a, 0) => Some((0, a)),
        (a, b) if a + b == N => Some((1, b)),
        (0, b) => Some((2, N - b)),
        _ => None,
    }
}

/// The key at distance `t` from the first corner of side `side`.
pub fn on_side(side: usize, t: u32) -> Key {
    match side {
        0 => key(t, 0),
        1 => key(N - t, t),
        _ => key(0, N - t),
    }
}

/// Barycentric weights `(w0, w1, w2)` of a key.
pub fn weights(k: Key) -> [f32; 3] {
    let (a, b) = coords(k);
    let (wa, wb) = (a as f32 / N as f32, b as f32 / N as f32);
    [1.0 - wa - wb, wa, wb]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sides_round_trip() {
        for side in 0..3 {
            for t in [1, 7, N / 2, N - 1] {
                assert_eq!(side_of(on_side(side, t)), Some((side, t)));
            }
        }
        assert_eq!(side_of(CORNERS[1]), None);
        assert_eq!(side_of(key(3, 5)), None);
    }

    #[test]
    fn midpoints_exist_only_on_the_lattice() {
        assert_eq!(midpoint(key(0, 0), key(N, 0)), Some(key(N / 2, 0)));
        assert_eq!(midpoint(key(0, 0), key(1, 0)), None);
        // Against the coordinates' own sums, over points of the whole
        // lattice (its corners and sides included) and equal points.
        let by_coords = |p: Key, q: Key| {
            let ((a0, b0), (a1, b1)) = (coords(p), coords(q));
            let (a, b) = (a0 + a1, b0 + b1);
            (a % 2 == 0 && b % 2 == 0).then(|| key(a / 2, b / 2))
        };
        let mut points = vec![CORNERS[0], CORNERS[1], CORNERS[2], key(N / 2, N / 2), key(N - 1, 1)];
        let mut x = 12345u32;
        for _ in 0..2000 {
            x = x.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            let a = (x >> 8) % (N + 1);
            x = x.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            points.push(key(a, (x >> 8) % (N - a + 1)));
        }
        for &p in &points {
            for &q in points.iter().step_by(7) {
                assert_eq!(midpoint(p, q), by_coords(p, q), "{:?} {:?}", coords(p), coords(q));
            }
        }
    }
}
