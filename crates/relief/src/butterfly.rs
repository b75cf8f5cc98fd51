//! The modified Butterfly scheme (Dyn, Levin and Gregory 1990; Zorin,
//! Schroeder and Sweldens 1996) as a midpoint rule for adaptive refinement.
//!
//! Input: the base mesh and its edge table. Output: the position of any
//! lattice vertex on the Butterfly surface.
//!
//! Butterfly interpolates: a vertex, once made, never moves, and a vertex of
//! level `l` is a fixed combination of level `l - 1` vertices around the
//! edge it splits. Those may not exist in an adaptive mesh (neighbours
//! refined less), so they are computed as *virtual* vertices, recursively
//! and memoised: every real vertex lands exactly where uniform Butterfly
//! subdivision would put it, whatever its neighbours' levels, so the
//! surface does not depend on the refinement pattern and shared edges
//! agree. Stencil points are found by walking the base mesh: lattice
//! coordinates map across each base edge by an affine map.
//!
//! Rules: the regular 8-point stencil (1/2, 1/8, -1/16); Zorin's rule for
//! edges at a base vertex, from its ring of edges (averaged when both ends
//! are base vertices); the 4-point rule (9/16, -1/16) along crease and
//! boundary edges. Where a stencil would cross a crease or boundary, or pass
//! exactly through a base vertex, or a base vertex is not an interior
//! manifold smooth vertex, the straight midpoint of the Butterfly ends is
//! used instead (documented in the README).

use glam::Vec3;
use rustc_hash::FxHashMap;

use crate::edges::{EdgeKind, EdgeTable};
use crate::lattice::{self, Key, N};
use crate::mesh::Mesh;

const DIRS: [(i64, i64); 6] = [(1, 0), (0, 1), (-1, 1), (-1, 0), (0, -1), (1, -1)];

/// What the scheme needs of the base mesh.
pub struct Butterfly<'a> {
    mesh: &'a Mesh,
    edges: &'a EdgeTable,
    /// Per triangle side: the neighbour `(triangle, side, same direction)`
    /// across a smooth manifold edge.
    across: Vec<[Option<(u32, u8, bool)>; 3]>,
    /// Per edge, one side `(triangle, side)` that computes its vertices.
    owner: Vec<(u32, u8)>,
    /// Per position, its wedges `(triangle, corner)` in counter-clockwise
    /// order, when it is an interior manifold vertex with smooth edges.
    rings: Vec<Option<Vec<(u32, u8)>>>,
}

/// Memoised positions, by canonical address.
pub type Memo = FxHashMap<u64, Vec3>;

impl<'a> Butterfly<'a> {
    /// Prepares the scheme for `mesh`.
    pub fn new(mesh: &'a Mesh, edges: &'a EdgeTable) -> Self {
        let across = (0..mesh.triangles.len())
            .map(|t| {
                std::array::from_fn(|k| {
                    let e = edges.sides[t][k];
                    let faces = edges.faces(e.id());
                    if edges.kinds[e.id()] != EdgeKind::Smooth || faces.len() != 2 {
                        return None;
                    }
                    let &(u, j) = faces.iter().find(|&&(u, j)| (u as usize, j as usize) != (t, k))?;
                    Some((u, j, edges.sides[u as usize][j as usize].forward() == e.forward()))
                })
            })
            .collect();
        let owner = (0..edges.len()).map(|e| edges.faces(e)[0]).collect();
        let mut b = Butterfly { mesh, edges, across, owner, rings: Vec::new() };
        b.rings = b.build_rings();
        b
    }

    /// Each position's ordered wedges, or `None` where Zorin's rule does
    /// not apply.
    fn build_rings(&self) -> Vec<Option<Vec<(u32, u8)>>> {
        let mut wedges: Vec<Vec<(u32, u8)>> = vec![Vec::new(); self.mesh.positions.len()];
        for (t, tri) in self.mesh.corner_triangles().enumerate() {
            for (j, c) in tri.iter().enumerate() {
                wedges[c.position as usize].push((t as u32, j as u8));
            }
        }
        wedges
            .into_iter()
            .map(|w| {
                let first = *w.first()?;
                let mut ring = vec![first];
                // The next wedge counter-clockwise is across the side from
                // this wedge's corner j + 2 back to its corner j.
                while ring.len() <= w.len() {
                    let (t, j) = *ring.last().unwrap();
                    let (u, side, same) = self.across[t as usize][(j as usize + 2) % 3]?;
                    if same {
                        return None;
                    }
                    let next = (u, side);
                    if next == first {
                        return (ring.len() == w.len()).then_some(ring);
                    }
                    ring.push(next);
                }
                None
            })
            .collect()
    }

    /// The canonical address of key `k` of triangle `t`.
    fn address(&self, t: usize, k: Key) -> u64 {
        if let Some(c) = lattice::CORNERS.iter().position(|&c| c == k) {
            return self.mesh.corners(t)[c].position as u64;
        }
        if let Some((side, s)) = lattice::side_of(k) {
            let e = self.edges.sides[t][side];
            let canonical = if e.forward() { s } else { N - s };
            return (1 << 62) | ((e.id() as u64) << 16) | canonical as u64;
        }
        (2 << 62) | ((t as u64) << 32) | k as u64
    }

    /// The Butterfly position of key `k` of triangle `t`.
    pub fn position(&self, memo: &mut Memo, t: usize, k: Key) -> Vec3 {
        let address = self.address(t, k);
        if address >> 62 == 0 {
            return self.mesh.positions[address as usize];
        }
        if let Some(p) = memo.get(&address) {
            return *p;
        }
        // Vertices on a base edge are computed in its owner's lattice, so
        // both faces get the same bits.
        let (t, k) = if address >> 62 == 1 {
            let e = ((address >> 16) & ((1 << 46) - 1)) as usize;
            let (u, side) = self.owner[e];
            let c = (address & 0xffff) as u32;
            let s = if self.edges.sides[u as usize][side as usize].forward() { c } else { N - c };
            (u as usize, lattice::on_side(side as usize, s))
        } else {
            (t, k)
        };
        let p = self.compute(memo, t, k);
        memo.insert(address, p);
        p
    }

    /// Applies the rule for the edge that vertex `k` of `t` splits.
    fn compute(&self, memo: &mut Memo, t: usize, k: Key) -> Vec3 {
        let (a, b) = lattice::coords(k);
        let h = 1u32 << a.trailing_zeros().min(b.trailing_zeros());
        let (ah, bh) = (a / h, b / h);
        let (dir, p) = match (ah % 2, bh % 2) {
            (1, 0) => (0, (a - h, b)),
            (0, 1) => (1, (a, b - h)),
            _ => (5, (a - h, b + h)),
        };
        let step = 2 * h as i64;
        let p = (p.0 as i64, p.1 as i64);
        let at = |d: usize, n: i64| (p.0 + DIRS[d % 6].0 * step * n, p.1 + DIRS[d % 6].1 * step * n);
        let q = at(dir, 1);
        let (pk, qk) = (key_of(p), key_of(q));
        let corner = |x: Key| lattice::CORNERS.iter().position(|&c| c == x);
        match (corner(pk), corner(qk)) {
            (None, None) => {}
            (cp, cq) => return self.at_base_vertex(memo, t, (pk, cp), (qk, cq)),
        }
        if let Some(side) = shared_side(pk, qk) {
            if self.across[t][side].is_none() {
                // Along a crease or boundary: the 4-point rule on the side.
                let (before, after) = (at(dir + 3, 1), at(dir, 2));
                let pts = [before, p, q, after].map(|x| self.position(memo, t, key_of(x)));
                return (pts[1] + pts[2]) * (9.0 / 16.0) - (pts[0] + pts[3]) / 16.0;
            }
        }
        let wings = [
            at(dir + 1, 1),
            at(dir + 5, 1),
            at(dir + 2, 1),
            add(at(dir, 1), dir + 1, step),
            at(dir + 4, 1),
            add(at(dir, 1), dir + 5, step),
        ];
        let mut pts = [Vec3::ZERO; 6];
        for (slot, w) in pts.iter_mut().zip(wings) {
            match self.locate(t, p, w) {
                Some((u, key)) => *slot = self.position(memo, u, key),
                None => return self.straight(memo, t, pk, qk),
            }
        }
        let (pp, qp) = (self.position(memo, t, pk), self.position(memo, t, qk));
        (pp + qp) * 0.5 + (pts[0] + pts[1]) / 8.0 - (pts[2] + pts[3] + pts[4] + pts[5]) / 16.0
    }

    /// The straight midpoint of two Butterfly vertices (the fallback).
    fn straight(&self, memo: &mut Memo, t: usize, p: Key, q: Key) -> Vec3 {
        (self.position(memo, t, p) + self.position(memo, t, q)) * 0.5
    }

    /// Zorin's rule for an edge with a base vertex at one or both ends.
    fn at_base_vertex(&self, memo: &mut Memo, t: usize, p: (Key, Option<usize>), q: (Key, Option<usize>)) -> Vec3 {
        let from_p = p.1.and_then(|c| self.extraordinary(memo, t, c, q.0));
        let from_q = q.1.and_then(|c| self.extraordinary(memo, t, c, p.0));
        match (p.1, q.1, from_p, from_q) {
            (Some(_), Some(_), Some(a), Some(b)) => (a + b) * 0.5,
            (Some(_), None, Some(a), _) | (None, Some(_), _, Some(a)) => a,
            _ => self.straight(memo, t, p.0, q.0),
        }
    }

    /// `3/4 v + sum s_j v_j` over the ring of base vertex `corner` of `t`
    /// at the step of the edge towards `other` (v_0 = other).
    fn extraordinary(&self, memo: &mut Memo, t: usize, corner: usize, other: Key) -> Option<Vec3> {
        let v = self.mesh.corners(t)[corner].position as usize;
        let ring = self.rings[v].as_ref()?;
        let c = lattice::CORNERS[corner];
        let (ca, cb) = lattice::coords(c);
        let (oa, ob) = lattice::coords(other);
        let step = (oa as i64 - ca as i64).abs().max((ob as i64 - cb as i64).abs()) as u32;
        let target = self.address(t, other);
        let points: Vec<(u64, u32, Key)> = ring
            .iter()
            .map(|&(u, j)| {
                let key = lattice::on_side(j as usize, step);
                (self.address(u as usize, key), u, key)
            })
            .collect();
        let start = points.iter().position(|p| p.0 == target)?;
        let n = points.len();
        let weights = zorin_weights(n);
        let mut sum = self.mesh.positions[v] * 0.75;
        for (j, w) in weights.iter().enumerate() {
            let (_, u, key) = points[(start + j) % n];
            sum += self.position(memo, u as usize, key) * *w;
        }
        Some(sum)
    }

    /// Walks from `from` (in or on `t`) to lattice point `to`, crossing
    /// smooth base edges; `None` at a crease, a boundary or a corner.
    fn locate(&self, t: usize, from: (i64, i64), to: (i64, i64)) -> Option<(usize, Key)> {
        let (mut t, mut from, mut to) = (t, (from.0 as f64, from.1 as f64), to);
        for _ in 0..8 {
            let w = bary(to);
            if w.iter().all(|&x| x >= 0) {
                return Some((t, key_of(to)));
            }
            // The side whose line the segment crosses first.
            let wf = bary_f(from);
            let mut best: Option<(f64, usize)> = None;
            let mut tie = false;
            for side in 0..3 {
                let (df, dt) = (wf[(side + 2) % 3], w[(side + 2) % 3] as f64);
                if dt < 0.0 {
                    let s = df / (df - dt);
                    match best {
                        Some((b, _)) if (s - b).abs() < 1e-12 => tie = true,
                        Some((b, _)) if s > b => {}
                        _ => {
                            best = Some((s, side));
                            tie = false;
                        }
                    }
                }
            }
            let (s, side) = best?;
            if tie {
                return None;
            }
            let (u, j, same) = self.across[t][side]?;
            let cross = (from.0 + (to.0 as f64 - from.0) * s, from.1 + (to.1 as f64 - from.1) * s);
            to = map_across(to, side, j as usize, same);
            let c = map_across_f(cross, side, j as usize, same);
            (t, from) = (u as usize, c);
        }
        None
    }
}

/// Zorin's weights for valence `n` (`v_0` is the edge's other end).
fn zorin_weights(n: usize) -> Vec<f32> {
    match n {
        3 => vec![5.0 / 12.0, -1.0 / 12.0, -1.0 / 12.0],
        4 => vec![3.0 / 8.0, 0.0, -1.0 / 8.0, 0.0],
        _ => (0..n)
            .map(|j| {
                let x = std::f32::consts::TAU * j as f32 / n as f32;
                (0.25 + x.cos() + 0.5 * (2.0 * x).cos()) / n as f32
            })
            .collect(),
    }
}

fn add(p: (i64, i64), d: usize, step: i64) -> (i64, i64) {
    (p.0 + DIRS[d % 6].0 * step, p.1 + DIRS[d % 6].1 * step)
}

fn key_of(p: (i64, i64)) -> Key {
    lattice::key(p.0 as u32, p.1 as u32)
}

/// Barycentric lattice coordinates `(N - a - b, a, b)`.
fn bary((a, b): (i64, i64)) -> [i64; 3] {
    [N as i64 - a - b, a, b]
}

fn bary_f((a, b): (f64, f64)) -> [f64; 3] {
    [N as f64 - a - b, a, b]
}

/// The side two keys share, if they lie on one.
fn shared_side(p: Key, q: Key) -> Option<usize> {
    let on = |k: Key| -> [bool; 3] {
        let w = bary({
            let (a, b) = lattice::coords(k);
            (a as i64, b as i64)
        });
        // Side k is where w[(k + 2) % 3] == 0.
        std::array::from_fn(|s| w[(s + 2) % 3] == 0)
    };
    let (a, b) = (on(p), on(q));
    (0..3).find(|&s| a[s] && b[s])
}

/// A point of `t`'s lattice (beyond side `side`) in the lattice of the
/// neighbour whose side `j` is the same edge, run the other way (or the
/// same way, for inconsistent winding).
fn map_across(p: (i64, i64), side: usize, j: usize, same: bool) -> (i64, i64) {
    let w = bary(p);
    let (s, d) = (w[(side + 1) % 3], w[(side + 2) % 3]);
    let (s2, d2) = if same { (s + d, -d) } else { (N as i64 - s, -d) };
    from_side(j, s2, d2)
}

fn map_across_f(p: (f64, f64), side: usize, j: usize, same: bool) -> (f64, f64) {
    let w = bary_f(p);
    let (s, d) = (w[(side + 1) % 3], w[(side + 2) % 3]);
    let (s2, d2) = if same { (s + d, -d) } else { (N as f64 - s, -d) };
    let mut out = [0.0f64; 3];
    out[(j + 1) % 3] = s2;
    out[(j + 2) % 3] = d2;
    out[j] = N as f64 - s2 - d2;
    (out[1], out[2])
}

/// Lattice `(a, b)` of the point at distance `s` along side `j` and depth `d`.
fn from_side(j: usize, s: i64, d: i64) -> (i64, i64) {
    let mut w = [0i64; 3];
    w[(j + 1) % 3] = s;
    w[(j + 2) % 3] = d;
    w[j] = N as i64 - s - d;
    (w[1], w[2])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zorin_weights_sum_to_a_quarter() {
        for n in 3..12 {
            let s: f32 = zorin_weights(n).iter().sum();
            assert!((s - 0.25).abs() < 1e-5, "{n}: {s}");
        }
    }

    #[test]
    fn crossing_an_edge_and_back_is_the_identity() {
        for (side, j, same) in [(0, 0, false), (1, 2, false), (2, 1, true)] {
            let p = (1000i64, 3000i64);
            let q = map_across(p, side, j, same);
            // Crossing back maps the neighbour's side j onto side `side`.
            assert_eq!(map_across(q, j, side, same), p);
        }
    }
}
