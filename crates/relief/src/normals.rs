//! Vertex normals: completing an input mesh's, and the output's.
//!
//! Input: a mesh (positions, triangles; smoothing groups if any).
//! Output: unit normals per corner, angle-weighted (a corner contributes
//! its face's unit normal times its angle there), so that sliver triangles
//! do not skew shading — the seed's "future work" on normals.
//!
//! For input meshes without normals, corners get the angle-weighted normal
//! of the faces around their position that are smooth with them: the same
//! smoothing group (OBJ `s`, 0 = flat), or, when the mesh has no smoothing
//! groups, faces whose normals lie within the crease angle of theirs.

use glam::Vec3;
use rayon::prelude::*;
use rustc_hash::FxHashMap;

use crate::mesh::{Corner, Mesh, NONE};

/// Unit face normal and the three corner angles of a triangle.
pub fn face_normal_and_angles(p: [Vec3; 3]) -> (Vec3, [f32; 3]) {
    let normal = (p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero();
    let angles = std::array::from_fn(|k| {
        let a = p[(k + 1) % 3] - p[k];
        let b = p[(k + 2) % 3] - p[k];
        a.cross(b).length().atan2(a.dot(b))
    });
    (normal, angles)
}

/// Gives every corner without a normal one, from smoothing groups when the
/// mesh has them, else from `crease_angle` (radians). Corners that have
/// normals keep them. Normals are deduplicated by value.
pub fn complete(mesh: &mut Mesh, crease_angle: f32) {
    if mesh.has_normals() {
        return;
    }
    let faces: Vec<(Vec3, [f32; 3])> = mesh
        .triangles
        .par_iter()
        .map(|t| face_normal_and_angles(t.map(|c| mesh.positions[c.position as usize])))
        .collect();
    let around = corners_around_positions(mesh);
    let cos_crease = crease_angle.cos();
    let smooth = |a: usize, b: usize| match &mesh.smoothing {
        Some(groups) => a == b || (groups[a] != 0 && groups[a] == groups[b]),
        None => a == b || faces[a].0.dot(faces[b].0) >= cos_crease,
    };
    let mut index: FxHashMap<[u32; 3], u32> = FxHashMap::default();
    let mut normals = std::mem::take(&mut mesh.normals);
    for t in 0..mesh.triangles.len() {
        for k in 0..3 {
            let corner = mesh.triangles[t][k];
            if corner.normal != NONE && (corner.normal as usize) < normals.len() {
                continue;
            }
            let mut sum = Vec3::ZERO;
            for &(u, j) in &around[corner.position as usize] {
                if smooth(t, u as usize) {
                    sum += faces[u as usize].0 * faces[u as usize].1[j as usize];
                }
            }
            let n = sum.normalize_or_zero();
            let id = *index
                .entry(n.to_array().map(f32::to_bits))
                .or_insert_with(|| {
                    normals.push(n);
                    normals.len() as u32 - 1
                });
            mesh.triangles[t][k].normal = id;
        }
    }
    mesh.normals = normals;
}

/// For each position, the (triangle, corner) pairs that use it.
fn corners_around_positions(mesh: &Mesh) -> Vec<Vec<(u32, u8)>> {
    let mut around = vec![Vec::new(); mesh.positions.len()];
    for (t, tri) in mesh.triangles.iter().enumerate() {
        for (k, c) in tri.iter().enumerate() {
            around[c.position as usize].push((t as u32, k as u8));
        }
    }
    around
}

/// Output normals: for `slots` normal slots, the normalised angle-weighted
/// sum of the faces whose corners use each slot. Deterministic whatever the
/// thread count: per-corner terms are computed in parallel, then summed in
/// triangle order.
pub fn angle_weighted(positions: &[Vec3], triangles: &[[Corner; 3]], slots: usize) -> Vec<Vec3> {
    let terms: Vec<[Vec3; 3]> = triangles
        .par_iter()
        .map(|t| {
            let (n, angles) = face_normal_and_angles(t.map(|c| positions[c.position as usize]));
            angles.map(|a| n * a)
        })
        .collect();
    let mut sums = vec![Vec3::ZERO; slots];
    for (tri, term) in triangles.iter().zip(&terms) {
        for (c, t) in tri.iter().zip(term) {
            sums[c.normal as usize] += *t;
        }
    }
    sums.par_iter_mut()
        .for_each(|n| *n = n.normalize_or(Vec3::Z));
    sums
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec2;

    /// Two triangles folded 90 degrees along the x axis.
    fn fold(smoothing: Option<Vec<u32>>) -> Mesh {
        Mesh {
            positions: vec![
                Vec3::new(0.0, 0.0, 0.0),
                Vec3::new(1.0, 0.0, 0.0),
                Vec3::new(0.0, 1.0, 0.0),
                Vec3::new(0.0, 0.0, 1.0),
            ],
            uvs: vec![Vec2::ZERO],
            normals: vec![],
            triangles: vec![
                [0, 1, 2].map(|p| Corner::new(p, 0, NONE)),
                [1, 0, 3].map(|p| Corner::new(p, 0, NONE)),
            ],
            smoothing,
        }
    }

    #[test]
    fn crease_angle_splits_sharp_folds() {
        let mut sharp = fold(None);
        complete(&mut sharp, 30f32.to_radians());
        assert_eq!(sharp.normals.len(), 2);
        let mut smooth = fold(None);
        complete(&mut smooth, 100f32.to_radians());
        // The shared corners average the two faces; the others keep theirs.
        let shared = smooth.normals[smooth.triangles[0][0].normal as usize];
        assert!((shared - Vec3::new(0.0, 1.0, 1.0).normalize()).length() < 1e-6);
    }

    #[test]
    fn smoothing_groups_decide_when_present() {
        let mut same = fold(Some(vec![1, 1]));
        complete(&mut same, 0.0);
        assert_eq!(same.triangles[0][0].normal, same.triangles[1][1].normal);
        let mut off = fold(Some(vec![0, 0]));
        complete(&mut off, std::f32::consts::PI);
        assert_ne!(off.triangles[0][0].normal, off.triangles[1][1].normal);
    }

    #[test]
    fn angle_weights_ignore_triangle_size() {
        // A vertex shared by a tiny and a huge triangle at the same angle,
        // in two perpendicular planes: the normal is their exact bisector.
        let positions = vec![
            Vec3::ZERO,
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(0.0, 0.0, -100.0),
            Vec3::new(100.0, 0.0, 0.0),
        ];
        let tris = vec![
            [0, 1, 2].map(|p| Corner::new(p, 0, 0)),
            [0, 4, 3].map(|p| Corner::new(p, 0, 0)),
        ];
        let n = angle_weighted(&positions, &tris, 1)[0];
        assert!((n - Vec3::new(0.0, 1.0, 1.0).normalize()).length() < 1e-6);
    }
}
