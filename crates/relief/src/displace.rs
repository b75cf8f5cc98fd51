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
    move_in_place::<false>(refined, map, params);
}

/// [`displace_in_place`], handing back the directions' buffer zeroed, for
/// the output normals to be summed into
/// ([`crate::normals::angle_weighted_onto`]): each interior direction is
/// zeroed as it is read, rather than all of them again in a pass of their
/// own (a 96 MB one at level 7 on Suzanne).
pub fn displace_taking_directions(refined: &mut Refined, map: &HeightMap, params: &Displacement) -> Vec<Vec3> {
    move_in_place::<true>(refined, map, params);
    std::mem::take(&mut refined.normals)
}

/// Both of the above: `ZERO` the directions once read (a constant, so
/// that the loop does not test it).
fn move_in_place<const ZERO: bool>(refined: &mut Refined, map: &HeightMap, params: &Displacement) {
    let mut positions = std::mem::take(&mut refined.positions);
    let first = refined.interior_first;
    let (listed, interior) = positions.split_at_mut(first.position as usize);
    listed.par_iter_mut().enumerate().for_each(|(p, x)| *x += offset(refined, map, params, p));
    let mut directions = std::mem::take(&mut refined.normals);
    let (listed_directions, interior_directions) = directions.split_at_mut(first.normal as usize);
    let uvs = &refined.uvs[first.uv as usize..];
    interior.par_iter_mut().zip(uvs).zip(interior_directions).for_each(|((x, &uv), n)| {
        *x += along(map, params, uv, *n);
        if ZERO {
            *n = Vec3::ZERO;
        }
    });
    if ZERO {
        listed_directions.fill(Vec3::ZERO);
    }
    refined.positions = positions;
    refined.normals = directions;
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::edges::EdgeTable;
    use crate::subdivide::{self, Settings};

    #[test]
    fn displacing_in_place_moves_as_displace_does_and_hands_back_zeros() {
        // A plane whose base triangles refine to level 3: listed base and
        // edge positions, and interior ones.
        let mesh = crate::synthetic::plane_mesh(3);
        let map = crate::synthetic::plane_map(32, crate::synthetic::noise_2d);
        let edges = EdgeTable::new(&mesh);
        let tree = crate::refine::uniform_tree(3, mesh.triangles.len(), u64::MAX).unwrap();
        let settings = Settings { max_triangles: u64::MAX, ..Settings::default() };
        let refined =
            subdivide::subdivide_shared_with(&mesh, &edges, tree, &settings, &crate::progress::Silent).unwrap();
        let params = Displacement { strength: 0.3, midlevel: 0.5, crease: Crease::Average };
        let expected = displace(&refined, &map, &params);
        let (mut plain, mut taking) = (refined.clone(), refined.clone());
        displace_in_place(&mut plain, &map, &params);
        let zeros = displace_taking_directions(&mut taking, &map, &params);
        assert!(refined.interior_first.position > 0 && (refined.interior_first.position as usize) < expected.len());
        assert_eq!(plain.positions, expected);
        assert_eq!(taking.positions, expected);
        assert_eq!(zeros.len(), refined.normals.len());
        assert!(zeros.iter().all(|n| n.to_array().map(f32::to_bits) == [0; 3]), "positive zeros");
    }
}
