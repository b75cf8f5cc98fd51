//! Vector displacement: moving positions by an RGB map's vectors (the
//! seed's "arbitrary vector"), in tangent space or object space.
//!
//! Input: the [`Refined`] mesh, the base mesh it came from (prepared: every
//! corner has a unit normal), the three channel maps and the [`Space`].
//! Output: displaced positions, `p' = p + strength * frame * (v - midlevel)`.
//!
//! Channel conventions. Object space: R, G, B are X, Y, Z in the mesh's
//! coordinates (for glTF, the scene's: node transforms are applied on
//! reading). Tangent space, [`Order::Tnb`] (the default): R along the
//! tangent, G along the normal, B along the bitangent — Blender's Vector
//! Displacement node, Maya's and Mudbox's "Absolute Tangent" maps; ZBrush
//! writes this with its Mudbox preset. [`Order::Tbn`]: R tangent, G
//! bitangent, B normal (the normal-map order some tools use).
//!
//! The tangent frame is MikkTSpace's (through `bevy_mikktspace`, byte for
//! byte the reference implementation, as bakers use), computed on the base
//! mesh and interpolated across each base triangle by the corner's UV,
//! then made orthonormal against the interpolated normal; the bitangent is
//! `sign * normal x tangent`.
//!
//! Invariants: every position moves once — by the mean of the vectors its
//! corners give (they differ only at UV seams and creases), or not at all
//! at a crease under `Crease::None` — so a watertight mesh stays watertight.

use bevy_mikktspace::{generate_tangents, Geometry, TangentSpace};
use glam::{Vec2, Vec3, Vec4};
use rayon::prelude::*;

use crate::displace::{Crease, Displacement};
use crate::height_map::HeightMap;
use crate::mesh::Mesh;
use crate::subdivide::Refined;

/// Where a vector map's vectors live.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Space {
    /// The surface's tangent frame, channels in the given order.
    Tangent(Order),
    /// The mesh's own coordinates.
    Object,
}

/// Which channel goes along which axis of the tangent frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Order {
    /// R tangent, G normal, B bitangent (Blender, Maya, Mudbox).
    #[default]
    Tnb,
    /// R tangent, G bitangent, B normal.
    Tbn,
}

/// A vector displacement map: three channels, and where they live.
#[derive(Clone, Debug)]
pub struct VectorMap {
    pub channels: [HeightMap; 3],
    pub space: Space,
}

/// MikkTSpace tangents of every base corner: xyz and the bitangent's sign.
pub fn tangents(base: &Mesh) -> Vec<[Vec4; 3]> {
    struct Faces<'a> {
        mesh: &'a Mesh,
        out: Vec<[Vec4; 3]>,
    }
    impl Geometry for Faces<'_> {
        fn num_faces(&self) -> usize {
            self.mesh.triangles.len()
        }
        fn num_vertices_of_face(&self, _: usize) -> usize {
            3
        }
        fn position(&self, face: usize, vert: usize) -> [f32; 3] {
            self.mesh.positions[self.mesh.corners(face)[vert].position as usize].to_array()
        }
        fn normal(&self, face: usize, vert: usize) -> [f32; 3] {
            self.mesh.normals[self.mesh.corners(face)[vert].normal as usize].to_array()
        }
        fn tex_coord(&self, face: usize, vert: usize) -> [f32; 2] {
            self.mesh.uvs[self.mesh.corners(face)[vert].uv as usize].to_array()
        }
        fn set_tangent(&mut self, space: Option<TangentSpace>, face: usize, vert: usize) {
            // No tangent (a degenerate face with no neighbour): any
            // direction perpendicular to the normal will do.
            self.out[face][vert] = space.map_or(Vec4::ZERO, |s| Vec4::from_array(s.tangent_encoded()));
        }
    }
    let mut faces = Faces { mesh: base, out: vec![[Vec4::ZERO; 3]; base.triangles.len()] };
    // The error type has no variants: generation cannot fail.
    let _ = generate_tangents(&mut faces);
    faces.out
}

/// Displaced positions of `refined` by `map`.
pub fn displace(base: &Mesh, refined: &Refined, map: &VectorMap, params: &Displacement) -> Vec<Vec3> {
    let tangents = match map.space {
        Space::Tangent(_) => tangents(base),
        Space::Object => Vec::new(),
    };
    let corner_offsets: Vec<[Vec3; 3]> = refined
        .par_corner_triangles()
        .zip(&refined.base_triangles())
        .map(|(tri, &b)| {
            tri.map(|c| {
                let uv = refined.uvs[c.uv as usize];
                let v = Vec3::from(map.channels.each_ref().map(|m| m.sample(uv))) - Vec3::splat(params.midlevel);
                let v = v * params.strength;
                match map.space {
                    Space::Object => v,
                    Space::Tangent(order) => {
                        let normal = refined.normals[c.normal as usize];
                        let (t, bt) = frame(base, b as usize, &tangents[b as usize], uv, normal);
                        match order {
                            Order::Tnb => t * v.x + normal * v.y + bt * v.z,
                            Order::Tbn => t * v.x + bt * v.y + normal * v.z,
                        }
                    }
                }
            })
        })
        .collect();
    // One displacement per position: the mean over its corners, summed in
    // corner order so the result does not depend on the thread count.
    let mut sums = vec![Vec3::ZERO; refined.positions.len()];
    let mut counts = vec![0u32; refined.positions.len()];
    for (tri, offsets) in refined.corner_triangles().zip(&corner_offsets) {
        for (c, o) in tri.iter().zip(offsets) {
            sums[c.position as usize] += *o;
            counts[c.position as usize] += 1;
        }
    }
    (0..refined.positions.len())
        .into_par_iter()
        .map(|p| {
            let crease = refined.normal_slots(p).len() > 1;
            let still = counts[p] == 0 || (crease && params.crease == Crease::None);
            refined.positions[p] + if still { Vec3::ZERO } else { sums[p] / counts[p] as f32 }
        })
        .collect()
}

/// The orthonormal tangent and bitangent at `uv` inside base triangle `b`.
fn frame(base: &Mesh, b: usize, corners: &[Vec4; 3], uv: Vec2, normal: Vec3) -> (Vec3, Vec3) {
    let w = barycentric(base.corners(b).map(|c| base.uvs[c.uv as usize]), uv);
    let mixed = corners[0] * w[0] + corners[1] * w[1] + corners[2] * w[2];
    let along = mixed.truncate() - normal * normal.dot(mixed.truncate());
    let tangent = along.try_normalize().unwrap_or_else(|| normal.any_orthonormal_vector());
    let sign = if mixed.w < 0.0 { -1.0 } else { 1.0 };
    (tangent, normal.cross(tangent) * sign)
}

/// Barycentric weights of `p` in the UV triangle `t` (the centroid's when
/// the triangle has no UV area).
fn barycentric(t: [Vec2; 3], p: Vec2) -> [f32; 3] {
    let area = (t[1] - t[0]).perp_dot(t[2] - t[0]);
    if area.abs() < f32::MIN_POSITIVE * 16.0 {
        return [1.0 / 3.0; 3];
    }
    let w1 = (p - t[0]).perp_dot(t[2] - t[0]) / area;
    let w2 = (t[1] - t[0]).perp_dot(p - t[0]) / area;
    [1.0 - w1 - w2, w1, w2]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::Corner;

    /// A unit square in the XY plane facing +Z, UV = XY.
    fn square() -> Mesh {
        let positions = vec![Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y];
        let uvs = positions.iter().map(|p| p.truncate()).collect();
        let triangles = vec![[0, 1, 2].map(|k| Corner::new(k, k, 0)), [0, 2, 3].map(|k| Corner::new(k, k, 0))];
        Mesh { positions, uvs, normals: vec![Vec3::Z], ..Mesh::default() }.with_corners(&triangles)
    }

    #[test]
    fn mikktspace_tangents_follow_u_and_bitangents_v() {
        let mesh = square();
        for corners in tangents(&mesh) {
            for t in corners {
                assert!((t.truncate() - Vec3::X).length() < 1e-6, "{t}");
                assert_eq!(t.w, 1.0);
            }
        }
        let (t, b) = frame(&mesh, 0, &tangents(&mesh)[0], Vec2::new(0.7, 0.2), Vec3::Z);
        assert!((t - Vec3::X).length() < 1e-6 && (b - Vec3::Y).length() < 1e-6, "{t} {b}");
    }

    #[test]
    fn barycentric_weights_rebuild_the_point() {
        let t = [Vec2::ZERO, Vec2::new(2.0, 0.0), Vec2::new(0.0, 1.0)];
        let w = barycentric(t, Vec2::new(0.5, 0.25));
        let p = t[0] * w[0] + t[1] * w[1] + t[2] * w[2];
        assert!((p - Vec2::new(0.5, 0.25)).length() < 1e-6);
    }
}
