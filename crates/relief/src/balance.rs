//! Balancing the refinement so that repair needs no slivers.
//!
//! Input: the base mesh's [`EdgeTable`] and one [`Tree`] per base triangle.
//! Output: the same trees, refined further until no leaf side carries more
//! than one extra vertex (its midpoint): neighbouring leaves differ by at
//! most one level, across base edges too. Repair then needs only the four
//! red-green patterns of [`crate::repair::triangulate_balanced`], whose
//! angles stay near the base triangles' own (no zigzag fans).
//!
//! Rounds: merge every edge's split points, balance each base triangle on
//! its own (in parallel), repeat until no side point changes. Splits only
//! ever follow from finer neighbours, so this ends within `MAX_LEVEL` rounds.
//! A pass looks only at the leaves next to vertices added since the last
//! balance pass began ([`crate::keys`]).

use rayon::prelude::*;

use crate::edges::EdgeTable;
use crate::jobs;
use crate::keys::{Pass, VertexKeys};
use crate::lattice::{self, Key};
use crate::mesh::Mesh;
use crate::refine::Tree;
use crate::repair::{self, Flat, Repair};
use crate::subdivide::{self, Chains};

/// Balances `trees` in place (the repair check balances as it checks:
/// [`crate::verify`]).
pub fn balance(mesh: &Mesh, edges: &EdgeTable, trees: &mut [Tree]) {
    let mut points = subdivide::edge_points(edges, trees);
    let mut keys = subdivide::all_vertex_keys(edges, &points, trees);
    // After the first round only the triangles whose sides got new points
    // are looked at again.
    let mut dirty = vec![true; trees.len()];
    loop {
        let changed: Vec<bool> = trees
            .par_iter_mut()
            .zip(keys.par_iter_mut())
            .enumerate()
            .with_max_len(jobs::TREES_PER_JOB)
            .map(|(t, (tree, keys))| {
                if !dirty[t] {
                    return false;
                }
                let flat = Flat::new(mesh.corners(t).map(|c| mesh.positions[c.position as usize]));
                balance_tree(tree, keys, &flat)
            })
            .collect();
        if !changed.contains(&true) {
            return;
        }
        // A split changes its leaves and its neighbours' sides: no mark
        // a repair check left says how a leaf is drawn any more.
        trees.iter_mut().for_each(|t| t.drawn = false);
        dirty.iter_mut().for_each(|d| *d = false);
        points = subdivide::add_new_points(edges, trees, points, &changed, &mut keys, &mut dirty);
    }
}

/// Splits leaves of one tree until none repairs into a sliver; `keys` are
/// all the vertices the tree can see, `flat` the flat base triangle.
/// True if anything split.
fn balance_tree(tree: &mut Tree, keys: &mut VertexKeys, flat: &Flat) -> bool {
    let (mut chains, mut pieces) = (Chains::default(), Vec::new());
    let mut changed = false;
    while tree.split_leaves(keys, Pass::Balance, |leaf, mark, keys| {
        (!needs_split(leaf, keys, flat, &mut chains, &mut pieces)).then_some(mark)
    }) {
        changed = true;
    }
    changed
}

/// Smallest angle (radians) a repaired leaf may have before it is split
/// instead: a leaf whose sides hold only their midpoints never needs it
/// (the red-green patterns keep at least ~18 degrees on right triangles),
/// and a leaf next to much finer neighbours is split only where the seed's
/// zigzag would really make a sliver.
const MIN_ANGLE: f32 = 15.0 * std::f32::consts::PI / 180.0;

/// [`MIN_ANGLE`] as [`repair::min_angle`] measures it (a squared sine).
fn min_angle_measure() -> f32 {
    MIN_ANGLE.sin().powi(2)
}

/// True when `leaf`, repaired over `keys`, would have an angle under
/// [`MIN_ANGLE`] on the flat base triangle (and holds more than midpoints).
fn needs_split(
    leaf: &[Key; 3],
    keys: &VertexKeys,
    flat: &Flat,
    chains: &mut Chains,
    pieces: &mut Vec<[Key; 3]>,
) -> bool {
    // Whether a side holds more than its midpoint, stopping at the first
    // (the check's `side_midpoints`, which finds every side's midpoint,
    // cost the derivative peer job 1.5% more instructions here).
    let has = |a: Key, b: Key| lattice::midpoint(a, b).filter(|&m| keys.contains(m));
    let crowded = (0..3).any(|k| {
        let (a, b) = (leaf[k], leaf[(k + 1) % 3]);
        has(a, b).is_some_and(|m| has(a, m).is_some() || has(m, b).is_some())
    });
    if !crowded {
        return false;
    }
    pieces.clear();
    subdivide::repair_leaf(leaf, &|m| keys.contains(m), flat, Repair::Balanced, chains, pieces);
    slivers(pieces, flat)
}

/// Whether a leaf's repaired `pieces` hold an angle under [`MIN_ANGLE`] on
/// the flat base triangle.
pub(crate) fn slivers(pieces: &[[Key; 3]], flat: &Flat) -> bool {
    pieces.iter().any(|p| repair::min_angle(p.map(|k| flat.position(k))) < min_angle_measure())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::refine::{self, Criterion};

    #[test]
    fn uniform_trees_are_balanced_already() {
        // The pipeline skips the balance for uniform subdivision on this.
        let mesh = crate::synthetic::plane_mesh(3);
        let edges = EdgeTable::new(&mesh);
        for max_level in 0..4 {
            let criterion = Criterion::Uniform { max_level, width: 8, height: 8 };
            let mut trees = refine::refine(&mesh, &criterion, u64::MAX).unwrap();
            let before = trees.clone();
            balance(&mesh, &edges, &mut trees);
            assert!(trees.iter().zip(&before).all(|(t, b)| t.leaves == b.leaves && t.interior == b.interior));
        }
        // A finer tree beside coarse ones is not: the check can fail.
        let criterion = Criterion::Uniform { max_level: 1, width: 8, height: 8 };
        let mut trees = refine::refine(&mesh, &criterion, u64::MAX).unwrap();
        trees[0] = refine::refine(&mesh, &Criterion::Uniform { max_level: 3, width: 8, height: 8 }, u64::MAX)
            .unwrap()
            .swap_remove(0);
        let before: usize = trees.iter().map(|t| t.leaves.len()).sum();
        // Marks a check left (as if) say nothing once a balance splits.
        trees.iter_mut().for_each(|t| t.drawn = true);
        balance(&mesh, &edges, &mut trees);
        assert!(trees.iter().map(|t| t.leaves.len()).sum::<usize>() > before);
        assert!(trees.iter().all(|t| !t.drawn), "marks kept after a split");
    }
}
