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

use rayon::prelude::*;
use rustc_hash::FxHashSet;

use crate::edges::EdgeTable;
use crate::lattice::{self, Key};
use crate::refine::{Node, Tree};
use crate::subdivide;

/// Balances `trees` in place.
pub fn balance(edges: &EdgeTable, trees: &mut [Tree]) {
    loop {
        let points = subdivide::edge_points(edges, trees);
        let changed: Vec<bool> = trees
            .par_iter_mut()
            .enumerate()
            .map(|(t, tree)| balance_tree(tree, subdivide::vertex_keys(edges, &points, t, tree)))
            .collect();
        if !changed.contains(&true) {
            return;
        }
    }
}

/// Splits leaves of one tree until each side holds at most its midpoint;
/// `keys` are all the vertices the tree can see. True if anything split.
fn balance_tree(tree: &mut Tree, mut keys: FxHashSet<Key>) -> bool {
    let mut seen: FxHashSet<Key> = tree.interior.iter().map(|v| v[0]).collect();
    let mut changed = false;
    loop {
        let mut split_any = false;
        let mut next = Vec::with_capacity(tree.leaves.len());
        for leaf in std::mem::take(&mut tree.leaves) {
            if !needs_split(&leaf, &keys) {
                next.push(leaf);
                continue;
            }
            split_any = true;
            let node = Node { keys: leaf, uv: Default::default(), level: 0 };
            let (children, mid) = node.children();
            tree.register_split(&mut seen, leaf, mid);
            keys.extend(mid);
            next.extend(children.iter().map(|c| c.keys));
        }
        tree.leaves = next;
        if !split_any {
            return changed;
        }
        changed = true;
    }
}

/// True when a side of `leaf` holds a vertex besides its midpoint.
fn needs_split(leaf: &[Key; 3], keys: &FxHashSet<Key>) -> bool {
    let has = |a: Key, b: Key| lattice::midpoint(a, b).filter(|m| keys.contains(m));
    (0..3).any(|k| {
        let (a, b) = (leaf[k], leaf[(k + 1) % 3]);
        has(a, b).is_some_and(|m| has(a, m).is_some() || has(m, b).is_some())
    })
}
