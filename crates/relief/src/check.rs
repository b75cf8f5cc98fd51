//! Invariant checkers for any triangle mesh, shared by the tests and the
//! library's users.
//!
//! Input: positions and position triangles. Output: a [`Report`] counting
//! what is wrong. "Watertight by position" means every edge, taken as a
//! pair of position indices, is used by exactly two triangles in opposite
//! directions (so winding is consistent too).

use glam::Vec3;
use rustc_hash::FxHashMap;

/// What the checkers found.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Report {
    pub triangles: usize,
    /// Edges used by one triangle.
    pub boundary_edges: usize,
    /// Edges used by more than two triangles.
    pub nonmanifold_edges: usize,
    /// Edges used twice in the same direction.
    pub misoriented_edges: usize,
    /// Vertices lying strictly inside a boundary edge (they make cracks).
    pub t_junctions: usize,
    /// Triangles with a repeated position or (near) zero area.
    pub degenerate_triangles: usize,
    /// Positions with a non-finite coordinate.
    pub non_finite_positions: usize,
    /// Used positions whose coordinates equal another used position's.
    pub coincident_positions: usize,
}

impl Report {
    /// Nothing lies on anything else: no coincident positions, degenerate
    /// triangles, T-junctions or non-manifold edges. Only for such inputs
    /// can a pipeline promise outputs without T-junctions.
    pub fn clean(&self) -> bool {
        self.coincident_positions == 0
            && self.degenerate_triangles == 0
            && self.t_junctions == 0
            && self.nonmanifold_edges == 0
    }

    /// No boundary, no non-manifold or misoriented edge, no T-junction.
    pub fn watertight(&self) -> bool {
        self.boundary_edges == 0 && self.nonmanifold_edges == 0 && self.misoriented_edges == 0 && self.t_junctions == 0
    }
}

/// Checks a mesh by its positions.
pub fn check_mesh(mesh: &crate::Mesh) -> Report {
    let triangles: Vec<[u32; 3]> = mesh.corner_triangles().map(|t| t.map(|c| c.position)).collect();
    check(&mesh.positions, &triangles)
}

/// Checks `triangles` (position indices) over `positions`.
pub fn check(positions: &[Vec3], triangles: &[[u32; 3]]) -> Report {
    let mut report = Report {
        triangles: triangles.len(),
        non_finite_positions: positions.iter().filter(|p| !p.is_finite()).count(),
        coincident_positions: coincident(positions, triangles),
        ..Report::default()
    };
    // (lo, hi) -> (uses lo->hi, uses hi->lo)
    let mut edges: FxHashMap<(u32, u32), (u32, u32)> = FxHashMap::default();
    for t in triangles {
        if is_degenerate(positions, t) {
            report.degenerate_triangles += 1;
        }
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            let entry = edges.entry((a.min(b), a.max(b))).or_default();
            if a < b {
                entry.0 += 1
            } else {
                entry.1 += 1
            }
        }
    }
    let mut boundary = Vec::new();
    let mut keys: Vec<_> = edges.iter().collect();
    keys.sort_unstable_by_key(|(k, _)| **k);
    for (&(a, b), &(f, r)) in keys {
        match f + r {
            1 => {
                report.boundary_edges += 1;
                boundary.push((a, b));
            }
            2 if f != 1 => report.misoriented_edges += 1,
            2 => {}
            _ => report.nonmanifold_edges += 1,
        }
    }
    report.t_junctions = count_t_junctions(positions, &boundary);
    report
}

/// Used positions that share their coordinates with another used one.
fn coincident(positions: &[Vec3], triangles: &[[u32; 3]]) -> usize {
    let mut used: Vec<u32> = triangles.iter().flatten().copied().collect();
    used.sort_unstable();
    used.dedup();
    let mut coords: Vec<[u32; 3]> = used.iter().map(|&p| positions[p as usize].to_array().map(f32::to_bits)).collect();
    coords.sort_unstable();
    let distinct = coords.windows(2).filter(|w| w[0] != w[1]).count() + usize::from(!coords.is_empty());
    used.len() - distinct
}

fn is_degenerate(positions: &[Vec3], t: &[u32; 3]) -> bool {
    if t[0] == t[1] || t[1] == t[2] || t[2] == t[0] {
        return true;
    }
    // f64: huge or tiny coordinates neither overflow nor underflow.
    let [a, b, c] = t.map(|i| positions[i as usize].as_dvec3());
    let cross = (b - a).cross(c - a).length();
    let scale = (b - a).length_squared().max((c - a).length_squared()).max((c - b).length_squared());
    cross.is_nan() || cross <= scale * 1e-7
}

/// Vertices of boundary edges lying strictly inside another boundary edge
/// (within 1e-6 of its length): a T-junction always leaves such a pair.
/// Boundary vertices are bucketed in a uniform grid so that each edge only
/// tests the vertices near it.
fn count_t_junctions(positions: &[Vec3], boundary: &[(u32, u32)]) -> usize {
    let mut verts: Vec<u32> = boundary.iter().flat_map(|&(a, b)| [a, b]).collect();
    verts.sort_unstable();
    verts.dedup();
    if verts.is_empty() {
        return 0;
    }
    let (lo, hi) = verts.iter().fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), &v| {
        let p = positions[v as usize];
        (lo.min(p), hi.max(p))
    });
    // About one vertex per cell along the boundary's extent.
    let cell = ((hi - lo).max_element() / (verts.len() as f32).sqrt().max(1.0)).max(f32::MIN_POSITIVE);
    let index = |p: Vec3| ((p - lo) / cell).floor().as_ivec3();
    let mut grid: FxHashMap<glam::IVec3, Vec<u32>> = FxHashMap::default();
    for &v in &verts {
        grid.entry(index(positions[v as usize])).or_default().push(v);
    }
    let mut found = 0;
    for &(a, b) in boundary {
        let (pa, pb) = (positions[a as usize], positions[b as usize]);
        let e = pb - pa;
        let len2 = e.length_squared();
        if len2 == 0.0 || !len2.is_finite() {
            continue;
        }
        let (c0, c1) = (index(pa.min(pb)), index(pa.max(pb)));
        if (c1 - c0).as_i64vec3().element_product().abs() > 1_000_000 {
            continue; // a degenerate spread of positions; skip rather than hang
        }
        for x in c0.x..=c1.x {
            for y in c0.y..=c1.y {
                for z in c0.z..=c1.z {
                    for &v in grid.get(&glam::IVec3::new(x, y, z)).map(Vec::as_slice).unwrap_or(&[]) {
                        if v == a || v == b {
                            continue;
                        }
                        let d = positions[v as usize] - pa;
                        let t = d.dot(e) / len2;
                        if t > 1e-6 && t < 1.0 - 1e-6 && (d - e * t).length_squared() <= len2 * 1e-12 {
                            found += 1;
                        }
                    }
                }
            }
        }
    }
    found
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square() -> Vec<Vec3> {
        vec![Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y, Vec3::new(0.5, 0.0, 0.0)]
    }

    #[test]
    fn finds_a_t_junction_and_bad_winding() {
        let p = square();
        // The bottom edge 0-1 of one face is split at 4 by the other side's faces.
        let ok = check(&p, &[[0, 1, 2], [0, 2, 3]]);
        assert_eq!((ok.boundary_edges, ok.t_junctions, ok.misoriented_edges), (4, 0, 0));
        let flipped = check(&p, &[[0, 1, 2], [0, 3, 2]]);
        assert_eq!(flipped.misoriented_edges, 1);
        let tj = check(&p, &[[0, 4, 2], [4, 1, 2], [0, 2, 3], [1, 0, 3]]);
        assert!(tj.t_junctions >= 1);
        let degenerate = check(&p, &[[0, 4, 1]]);
        assert_eq!(degenerate.degenerate_triangles, 1);
    }

    #[test]
    fn a_closed_tetrahedron_is_watertight() {
        let p = vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::Z];
        let r = check(&p, &[[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]]);
        assert!(r.watertight(), "{r:?}");
    }
}
