//! Checking the repaired triangles against the tolerance (error mode).
//!
//! Input: the error test, the edge table and the refined trees. Output:
//! the trees, balanced when the repair balances ([`crate::balance`]'s
//! invariant), and refined until every triangle the repair will make — not
//! just every leaf — is within the tolerance, each leaf marked with how the
//! repair draws it ([`Tree::drawn`]).
//!
//! Why: a leaf next to finer neighbours is not drawn as one flat triangle;
//! the repair cuts it at the neighbours' vertices, and the cut pieces
//! interpolate the map differently from the leaf (the new vertex is exact,
//! the lines to it are not). Measured on the scorer's noise plane, leaving
//! this unchecked let the true maximum reach 1.17x the tolerance.
//!
//! Rounds: in parallel per base triangle, re-triangulate each leaf as the
//! repair will, and split it when a piece exceeds the tolerance — or, with
//! the balanced repair, when it would be a sliver (the balance, in the same
//! look); merge the edges' new points; repeat until nothing splits. A leaf
//! is looked at again whenever its sides change, so when nothing splits
//! every leaf meets both tests as it is drawn. Each round
//! looks only at the base triangles that split or whose sides got new
//! points, and in them only at the leaves next to vertices added since
//! ([`crate::keys`]); a leaf drawn exactly as refinement tested it (whole,
//! or with the midpoints it was cut at) is skipped.

use glam::Vec2;
use rayon::prelude::*;

use crate::balance;
use crate::edges::EdgeTable;
use crate::jobs;
use crate::keys::{Pass, VertexKeys};
use crate::lattice::{self, Key};
use crate::mesh::Mesh;
use crate::refine::{ErrorTest, Node, Tree, LONG, UNTESTED};
use crate::repair::{Flat, Repair};
use crate::subdivide::{self, Chains};

/// Refines `trees` until the repaired triangles meet `test`'s tolerance.
pub fn verify(mesh: &Mesh, edges: &EdgeTable, trees: &mut [Tree], test: &ErrorTest, repair: Repair) {
    verify_with(mesh, edges, trees, test, repair, &crate::progress::Silent);
}

/// [`verify`], returning how many triangles the repair will make of the
/// trees: what [`subdivide::count_triangles`] counts, from the vertex keys
/// the check keeps.
pub fn verify_counting(mesh: &Mesh, edges: &EdgeTable, trees: &mut [Tree], test: &ErrorTest, repair: Repair) -> u64 {
    let keys = verify_with(mesh, edges, trees, test, repair, &crate::progress::Silent);
    trees.iter().zip(&keys).map(|(tree, keys)| subdivide::drawn_triangles(keys.count(), tree.interior.len())).sum()
}

/// [`verify`], reporting each pass's checked base triangles to `progress`;
/// returns every tree's vertex keys.
pub fn verify_with(
    mesh: &Mesh,
    edges: &EdgeTable,
    trees: &mut [Tree],
    test: &ErrorTest,
    repair: Repair,
    progress: &dyn crate::progress::Progress,
) -> Vec<VertexKeys> {
    let scale = Vec2::new(test.deviation.width() as f32, test.deviation.height_texels() as f32);
    // Leaves are known to be within the tolerance when drawn as they were
    // tested (`Tree::tested`): refinement tested every one of its leaves,
    // whole or cut, so only new leaves and leaves drawn otherwise need a
    // look. Cuts were tested as balanced repair draws them; the seed's
    // zigzag draws two midpoints otherwise, so there they are looked at
    // again.
    if repair != Repair::Balanced {
        trees.par_iter_mut().for_each(|t| t.tested.iter_mut().filter(|b| **b != 0).for_each(|b| *b = UNTESTED));
    }
    let mut dirty = vec![true; trees.len()];
    let mut points = subdivide::edge_points(edges, trees);
    // Every triangle's vertex keys, built once and kept up to date: they
    // only ever grow (rebuilding them each round took a third of the check).
    let mut keys = subdivide::all_vertex_keys(edges, &points, trees);
    loop {
        progress.stage("repair check", dirty.iter().filter(|d| **d).count() as u64);
        let changed: Vec<bool> = trees
            .par_iter_mut()
            .zip(keys.par_iter_mut())
            .enumerate()
            .with_max_len(jobs::TREES_PER_JOB)
            .map(|(t, (tree, keys))| {
                if !dirty[t] {
                    return false;
                }
                let tri = &mesh.corners(t);
                let uv: [Vec2; 3] = tri.map(|c| mesh.uvs[c.uv as usize] * scale);
                // Whether a piece of a leaf's drawing is over the tolerance
                // (never at the deepest level, where nothing splits).
                let strays = |leaf: &[Key; 3], pieces: &[[Key; 3]]| {
                    let level = level_of(leaf);
                    let node = |p: &[Key; 3]| Node { keys: *p, uv: p.map(|k| texel_point(&uv, k)), level, child: 0 };
                    level < test.max_level && pieces.iter().any(|p| test.estimate(t, &node(p), true) > test.tolerance)
                };
                let flat = &test.flats[t];
                let changed = match repair {
                    Repair::Balanced => balance_and_check_tree(tree, keys, flat, strays),
                    Repair::Seed => verify_tree(tree, keys, flat, strays, repair),
                };
                progress.advance(1);
                changed
            })
            .collect();
        if !changed.contains(&true) {
            // Every leaf was looked at since its sides last changed (each
            // kind of pass starts by looking at every leaf), so its mark
            // is how it is drawn.
            trees.iter_mut().for_each(|t| t.drawn = true);
            return keys;
        }
        dirty.clone_from(&changed);
        points = subdivide::add_new_points(edges, trees, points, &changed, &mut keys, &mut dirty);
    }
}

/// A key's texel-space point.
fn texel_point(uv: &[Vec2; 3], k: Key) -> Vec2 {
    let w = lattice::weights(k);
    uv[0] * w[0] + uv[1] * w[1] + uv[2] * w[2]
}

/// One pass over a tree's leaves; true when any leaf split. `strays`
/// says whether a leaf's drawing has a piece over the tolerance.
fn verify_tree(
    tree: &mut Tree,
    keys: &mut VertexKeys,
    flat: &Flat,
    strays: impl Fn(&[Key; 3], &[[Key; 3]]) -> bool,
    repair: Repair,
) -> bool {
    let (mut chains, mut pieces) = (Chains::default(), Vec::new());
    tree.split_leaves(keys, Pass::Check, |leaf, tested, keys| {
        let has = |m: Key| keys.contains(m);
        // Drawn whole, as it was tested: the common case, without chains.
        if tested == 0 && subdivide::bare(leaf, &has) {
            return Some(0);
        }
        chains.find(leaf, &has);
        let drawn = midpoint_sides(&chains);
        if drawn == Some(tested) {
            return Some(tested);
        }
        pieces.clear();
        chains.repair(flat, repair, &mut pieces);
        // Not only leaves the repair cuts: leaves that balancing made were
        // never tested, and a child can stray further from the map than
        // its parent did.
        // Marked as drawn, for subdivision (with a side holding more than
        // its midpoint, `LONG`: no drawing the pieces were tested as).
        (!strays(leaf, &pieces)).then(|| drawn.unwrap_or(LONG))
    })
}

/// Passes over a tree's leaves until none splits, each leaf balanced and
/// checked in one look (the balanced repair); true when any leaf split.
///
/// A leaf next to much finer ones that would repair into a sliver is split
/// (as [`balance`] splits it); any other leaf not drawn as it was tested is
/// split when a piece of its drawing is over the tolerance. One look, not
/// the balance's rounds to the end and then the check's, each pass finding
/// the sides' midpoints again (the first of each over every leaf): on the
/// Blender peer job, callgrind `--threads 1`, 4.812 -> 4.467 G in all,
/// with 10 triangles more of 1.42 M (the order of the splits differs, and
/// so, now and then, where they end).
fn balance_and_check_tree(
    tree: &mut Tree,
    keys: &mut VertexKeys,
    flat: &Flat,
    strays: impl Fn(&[Key; 3], &[[Key; 3]]) -> bool,
) -> bool {
    let (mut chains, mut pieces) = (Chains::default(), Vec::new());
    let mut changed = false;
    while tree.split_leaves(keys, Pass::Check, |leaf, tested, keys| {
        let has = |m: Key| keys.contains(m);
        let midpoints = side_midpoints(leaf, has);
        // Drawn as it was tested: the common case, without chains.
        if midpoints == Some(tested) {
            return Some(tested);
        }
        chains.find(leaf, &has);
        pieces.clear();
        chains.repair(flat, Repair::Balanced, &mut pieces);
        if midpoints.is_none() && balance::slivers(&pieces, flat) {
            return None;
        }
        (!strays(leaf, &pieces)).then_some(midpoints.unwrap_or(LONG))
    }) {
        changed = true;
    }
    changed
}

/// The sides of `leaf` holding their midpoint, as bits, or `None` when a
/// side holds more (the leaf is crowded: only then may it repair into a
/// sliver); `has` says whether a key is a vertex.
#[inline(always)]
fn side_midpoints(leaf: &[Key; 3], has: impl Fn(Key) -> bool) -> Option<u8> {
    let mut midpoints = 0;
    for k in 0..3 {
        let (a, b) = (leaf[k], leaf[(k + 1) % 3]);
        // Points on a side are dyadic: one without the midpoint is none.
        let Some(m) = lattice::midpoint(a, b).filter(|&m| has(m)) else { continue };
        if lattice::midpoint(a, m).is_some_and(&has) || lattice::midpoint(m, b).is_some_and(&has) {
            return None;
        }
        midpoints |= 1 << k;
    }
    Some(midpoints)
}

/// The sides of a leaf holding just their midpoint, as bits, when no side
/// holds more (the drawings [`crate::refine::Split::Cut`] tests).
fn midpoint_sides(chains: &Chains) -> Option<u8> {
    let mut bits = 0;
    for (k, chain) in chains.sides().iter().enumerate() {
        match chain.len() {
            2 => {}
            3 => bits |= 1 << k,
            _ => return None,
        }
    }
    Some(bits)
}

/// A leaf's level, from the lattice length of its first side.
fn level_of(leaf: &[Key; 3]) -> u32 {
    let ((a0, b0), (a1, b1)) = (lattice::coords(leaf[0]), lattice::coords(leaf[1]));
    let h = a0.abs_diff(a1).max(b0.abs_diff(b1)).max(1);
    lattice::MAX_LEVEL - h.ilog2()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::refine::{self, Criterion};
    use crate::{synthetic, Options};

    #[test]
    fn the_checks_count_is_the_triangles_subdivision_makes() {
        // A noise plane refined in the error mode: cut leaves, leaves the
        // check splits (some of them cut, whose cut points it registers
        // again) and repaired leaves beside bare ones.
        let mesh = synthetic::plane_mesh(3);
        let map = synthetic::plane_map(64, synthetic::noise_2d);
        for repair in [Repair::Balanced, Repair::Seed] {
            let options = Options { strength: 0.05, tolerance: Some(1e-3), repair, ..Options::default() };
            let (base, _) = crate::prepare(&mesh, &options).unwrap();
            let texel = crate::derivative::texel_size(&base, &map).unwrap();
            let test = crate::error_test(&base, &map, &options, texel);
            let edges = EdgeTable::new(&base);
            let mut trees = refine::refine(&base, &Criterion::Error(&test), u64::MAX).unwrap();
            let unchecked = trees.clone();
            let count = verify_counting(&base, &edges, &mut trees, &test, repair);
            assert_ne!(trees, unchecked, "{repair:?}: the check split nothing");
            assert_eq!(count, subdivide::count_triangles(&edges, &trees), "{repair:?}");
            let settings = subdivide::Settings { repair, max_triangles: u64::MAX, ..Default::default() };
            // Drawn from the check's marks, as from the sides' points.
            assert!(trees.iter().all(|t| t.drawn), "{repair:?}");
            let marks = trees.iter().flat_map(|t| &t.tested);
            // Leaves drawn with midpoints, and with longer sides (looked up).
            let (cut, long) =
                marks.fold((0, 0), |(c, l), &b| (c + (b != 0 && b != LONG) as usize, l + (b == LONG) as usize));
            assert!(cut > 100 && long > 5, "{repair:?}: {cut} cut, {long} long");
            let unmarked: Vec<Tree> = trees.iter().map(|t| Tree { drawn: false, ..t.clone() }).collect();
            let looked_up = subdivide::subdivide(&base, &edges, unmarked, &settings).unwrap();
            let marked = subdivide::subdivide(&base, &edges, trees, &settings).unwrap();
            assert!(marked == looked_up, "{repair:?}: the marks drew otherwise");
            assert_eq!(count, marked.triangles.len() as u64, "{repair:?}");
        }
    }
}
