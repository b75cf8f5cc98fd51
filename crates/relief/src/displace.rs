//! Moving every position once along its direction (DESIGN.md's formula).
//!
//! Input: a [`Refined`] mesh and the height map. Output: displaced
//! positions, `p' = p + strength * (h - midlevel) * d`.
//!
//! A position with several UVs (a seam) takes the mean of their heights; a
//! position with several normals (a crease or corner) takes the normalised
//! sum of them as `d` (`Crease::Average`) or stays where it is
//! (`Crease::None`). So every position moves exactly once and a watertight
//! mesh stays watertight.

use glam::Vec3;
use rayon::prelude::*;

use crate::height_map::HeightMap;
use crate::subdivide::Refined;

/// How positions with several normals (creases, corners) move.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Crease {
    /// Along the normalised sum of their normals. Default.
    #[default]
    Average,
    /// Not at all.
    None,
}

/// The displacement's parameters, in Blender's words.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Displacement {
    pub strength: f32,
    pub midlevel: f32,
    pub crease: Crease,
}

/// Displaced positions of `refined` (in parallel; deterministic).
pub fn displace(refined: &Refined, map: &HeightMap, params: &Displacement) -> Vec<Vec3> {
    (0..refined.positions.len())
        .into_par_iter()
        .map(|p| refined.positions[p] + offset(refined, map, params, p))
        .collect()
}

/// [`displace`] in place: `refined`'s positions become the displaced ones.
/// The pipeline's way: a new array would be fresh pages, and a first touch
/// costs ~2.5 us a page on these machines (2 K pages on the Blender peer
/// job). The interior vertices (most of the output), which have one UV
/// and one normal each, in order, are zipped with them rather than looked
/// up through [`offset`]: the same bits, for less work per vertex
/// (callgrind `--threads 1`, Suzanne uniform level 5: 552.2 -> 521.8 M
/// instructions; level 6 on 2 threads, 11 interleaved runs: displace
/// 26 -> 16 ms, median, 18 -> 14 ms fastest).
pub fn displace_in_place(refined: &mut Refined, map: &HeightMap, params: &Displacement) {
    let mut positions = std::mem::take(&mut refined.positions);
    let first = refined.interior_first;
    let (listed, interior) = positions.split_at_mut(first.position as usize);
    listed.par_iter_mut().enumerate().for_each(|(p, x)| *x += offset(refined, map, params, p));
    let uvs = &refined.uvs[first.uv as usize..];
    let normals = &refined.normals[first.normal as usize..];
    interior.par_iter_mut().zip(uvs).zip(normals).for_each(|((x, &uv), &n)| *x += along(map, params, uv, n));
    refined.positions = positions;
}

/// The displacement of a vertex with one UV and one normal.
#[inline]
fn along(map: &HeightMap, params: &Displacement, uv: glam::Vec2, normal: Vec3) -> Vec3 {
    normal * (params.strength * (map.sample(uv) - params.midlevel))
}

/// The displacement vector of position `p` (reads no position).
fn offset(refined: &Refined, map: &HeightMap, params: &Displacement, p: usize) -> Vec3 {
    let (uv, normal) = (refined.uv_slots(p), refined.normal_slots(p));
    // One UV and one normal: every interior vertex, most of the output.
    // The general arm below gives the same bits (a sum of one height, by
    // one) for more work.
    if uv.len() == 1 && normal.len() == 1 {
        return along(map, params, refined.uvs[uv.start], refined.normals[normal.start]);
    }
    let (uvs, normals) = (&refined.uvs[uv], &refined.normals[normal]);
    if uvs.is_empty() || normals.is_empty() || (normals.len() > 1 && params.crease == Crease::None) {
        return Vec3::ZERO;
    }
    let h = uvs.iter().map(|&uv| map.sample(uv)).sum::<f32>() / uvs.len() as f32;
    let d = match normals {
        [n] => *n,
        many => many.iter().copied().sum::<Vec3>().normalize_or_zero(),
    };
    d * (params.strength * (h - params.midlevel))
}
