//! Generated test cases: flat grids and functions sampled into maps, for
//! the benchmarks (`relief bench speed`, `relief bench fidelity`, the
//! criterion benches), so that they need no files and scale to any size.
//!
//! Input: a size. Output: a [`Mesh`] or a [`HeightMap`], built the same way
//! every time (no randomness), so runs compare.

use std::f32::consts::TAU;

use glam::{Vec2, Vec3};

use crate::height_map::{HeightMap, Wrap};
use crate::mesh::{Corner, Mesh};
use crate::Options;

/// The unit square as an `n x n` grid of quads, two triangles each, UVs
/// equal to the positions, one normal (+Z).
pub fn plane_mesh(n: u32) -> Mesh {
    let mut mesh = Mesh { normals: vec![Vec3::Z], ..Mesh::default() };
    for j in 0..=n {
        for i in 0..=n {
            let (x, y) = (i as f32 / n as f32, j as f32 / n as f32);
            mesh.positions.push(Vec3::new(x, y, 0.0));
            mesh.uvs.push(Vec2::new(x, y));
        }
    }
    let id = |i: u32, j: u32| j * (n + 1) + i;
    let mut triangles = Vec::with_capacity(2 * (n * n) as usize);
    for j in 0..n {
        for i in 0..n {
            let c = |v: u32| Corner::new(v, v, 0);
            let (a, b, cc, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            triangles.push([c(a), c(b), c(cc)]);
            triangles.push([c(a), c(cc), c(d)]);
        }
    }
    mesh.set_corners(&triangles);
    mesh
}

/// [`plane_mesh`] with UVs that repeat every 8 quads: with a repeating map
/// the output grows with `n^2` at a constant density.
pub fn tiled_grid(n: u32) -> Mesh {
    let mut mesh = plane_mesh(n);
    let scale = n as f32 / 8.0;
    mesh.uvs.iter_mut().for_each(|t| *t *= scale);
    mesh
}

/// A `res x res` repeating map of `f` sampled at the texel centres (UVs in
/// `[0, 1]`).
pub fn plane_map(res: usize, f: fn(Vec2) -> f32) -> HeightMap {
    let texels = (0..res * res)
        .map(|k| f(Vec2::new(((k % res) as f32 + 0.5) / res as f32, ((k / res) as f32 + 0.5) / res as f32)))
        .collect();
    HeightMap::new(res, res, texels, Wrap::Repeat).expect("sizes agree")
}

/// Band-limited noise on the unit square, periodic over it: 24 plane waves
/// of whole frequencies 2..40 with amplitudes falling as `f^-1.2`, about
/// 0.5 on average.
pub fn noise_2d(p: Vec2) -> f32 {
    let mut h = 0.5;
    for k in 1..=24u32 {
        let f = k as f32 * 1.7 % 38.0 + 2.0;
        let (fx, fy) = ((f * (k as f32 * 2.4).cos()).round(), (f * (k as f32 * 2.4).sin()).round());
        h += 0.25 / (f.powf(1.2) * 0.35) * (TAU * (fx * p.x + fy * p.y) + k as f32).sin() / 6.0;
    }
    h
}

/// The speed benchmarks' job: a [`tiled_grid`] over a 256 x 256
/// [`noise_2d`] map in the default error mode at strength 0.05, the grid
/// sized for about `triangles` output triangles (calibrated on a 32 x 32
/// grid, the density being constant).
pub fn speed_case(triangles: u64) -> crate::Result<(Mesh, HeightMap, Options)> {
    let map = plane_map(256, noise_2d);
    let options = Options { strength: 0.05, max_triangles: u64::MAX / 2, ..Options::default() };
    let probe = crate::displace(&tiled_grid(32), &map, &options)?;
    let per_base = probe.mesh.triangles.len() as f64 / (2.0 * 32.0 * 32.0);
    let n = ((triangles as f64 / per_base / 2.0).sqrt().round() as u32).max(8);
    Ok((tiled_grid(n), map, options))
}

/// Levels of [`uniform_speed_case`]: 256 triangles per base triangle.
pub const UNIFORM_SPEED_LEVEL: u32 = 4;

/// [`speed_case`] in uniform subdivision: the grid with every triangle
/// split to [`UNIFORM_SPEED_LEVEL`], about `triangles` in all.
pub fn uniform_speed_case(triangles: u64) -> (Mesh, HeightMap, Options) {
    let per_base = 4f64.powi(UNIFORM_SPEED_LEVEL as i32);
    let n = ((triangles as f64 / per_base / 2.0).sqrt().round() as u32).max(1);
    let options = Options {
        strength: 0.05,
        refine: crate::Refine::Uniform,
        max_level: UNIFORM_SPEED_LEVEL,
        max_triangles: u64::MAX / 2,
        ..Options::default()
    };
    (tiled_grid(n), plane_map(256, noise_2d), options)
}

/// The tests' reproducible random numbers: a linear congruential
/// generator (Numerical Recipes' constants), its top 24 bits used.
#[cfg(test)]
pub(crate) struct TestRandom(pub u32);

#[cfg(test)]
impl TestRandom {
    fn next(&mut self) -> u32 {
        self.0 = self.0.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        self.0 >> 8
    }

    /// An integer below `n`.
    pub(crate) fn below(&mut self, n: u32) -> u32 {
        self.next() % n
    }

    /// A float in `[0, 1)`.
    pub(crate) fn unit(&mut self) -> f32 {
        self.next() as f32 / (1 << 24) as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_speed_case_makes_about_the_triangles_asked_for() {
        let (mesh, map, options) = speed_case(100_000).unwrap();
        let made = crate::displace(&mesh, &map, &options).unwrap().mesh.triangles.len() as f64;
        assert!((made / 100_000.0 - 1.0).abs() < 0.15, "{made}");
        // The tiles repeat the map, so the UVs reach past 1.
        assert!(mesh.uvs.iter().any(|uv| uv.x > 1.0));
        let (mesh, map, options) = uniform_speed_case(100_000);
        let made = crate::displace(&mesh, &map, &options).unwrap().mesh.triangles.len() as f64;
        assert!((made / 100_000.0 - 1.0).abs() < 0.15, "{made}");
    }
}
