//! Refinement to a triangle budget: worst error first.
//!
//! Input: the base mesh, its edge table, the error test and a budget `N`.
//! Output: one [`Tree`] per base triangle whose repaired mesh has at most `N`
//! triangles, and the estimated largest deviation left.
//!
//! Steps: a max-heap of leaves keyed by their estimated deviation (ties by
//! age, so the order is deterministic) is split worst first until the
//! tolerance is met or the leaves alone reach `N`; that gives a sequence of
//! splits. Every prefix of it is a valid refinement and its repaired
//! triangle count grows with its length, so a binary search finds the
//! longest prefix whose count (after balancing, when the repair balances)
//! fits the budget.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use glam::Vec2;
use rayon::prelude::*;
use rustc_hash::FxHashSet;

use crate::balance;
use crate::edges::EdgeTable;
use crate::error::Result;
use crate::lattice::Key;
use crate::mesh::Mesh;
use crate::refine::{build_tree, Budget, ErrorTest, Node, Tree};
use crate::repair::Repair;
use crate::subdivide;

/// A leaf waiting in the heap.
#[derive(PartialEq, Eq, PartialOrd, Ord)]
struct Entry {
    /// Deviation as ordered bits (non-negative floats order as integers).
    error: u32,
    age: Reverse<u64>,
    triangle: u32,
    node: NodeKey,
}

/// A node, ordered by its keys (for the heap's `Ord` only).
#[derive(PartialEq, Eq, PartialOrd, Ord, Clone, Copy)]
struct NodeKey {
    keys: [Key; 3],
    level: u32,
    uv: [[u32; 2]; 3],
}

impl NodeKey {
    fn new(n: &Node) -> Self {
        NodeKey { keys: n.keys, level: n.level, uv: n.uv.map(|p| [p.x.to_bits(), p.y.to_bits()]) }
    }
    fn node(&self) -> Node {
        Node {
            keys: self.keys,
            level: self.level,
            uv: self.uv.map(|[x, y]| Vec2::new(f32::from_bits(x), f32::from_bits(y))),
        }
    }
}

/// Refines `mesh` worst first to at most `target` output triangles.
pub fn refine(
    mesh: &Mesh,
    edges: &EdgeTable,
    test: &ErrorTest,
    target: u64,
    repair: Repair,
) -> Result<(Vec<Tree>, f32)> {
    let roots = root_nodes(mesh, test);
    let (splits, errors) = split_sequence(test, &roots, target);
    // The deviation left after k splits: the (k+1)-th worst, or the worst
    // that could not split.
    let left = |k: usize| errors.get(k).copied().unwrap_or(errors.last().copied().unwrap_or(0.0));
    let build = |k: usize| -> Result<Vec<Tree>> {
        let mut trees = trees_from(&roots, &splits[..k])?;
        if repair == Repair::Balanced {
            balance::balance(mesh, edges, &mut trees);
        }
        Ok(trees)
    };
    let count = |k: usize| -> Result<(u64, Vec<Tree>)> {
        let trees = build(k)?;
        Ok((subdivide::count_triangles(edges, &trees), trees))
    };
    // The longest prefix whose count fits: bracketed between `lo` (fits)
    // and `hi` (does not), narrowed by interpolation — the count grows
    // almost linearly with the prefix — with a bisection whenever an
    // interpolation step fails to halve the bracket, so it takes a few
    // builds where a plain binary search takes ~20, and finds the same k.
    let (all, trees) = count(splits.len())?;
    if all <= target {
        return Ok((trees, left(splits.len())));
    }
    let (mut lo, mut hi) = (0usize, splits.len());
    let (mut count_lo, mut count_hi) = (count(0)?.0, all);
    let mut best = None;
    let mut bisect = false;
    while hi - lo > 1 {
        let guess = match bisect || count_hi <= count_lo || target < count_lo {
            true => lo + (hi - lo) / 2,
            false => lo + ((target - count_lo) as u128 * (hi - lo) as u128 / (count_hi - count_lo) as u128) as usize,
        };
        let guess = guess.clamp(lo + 1, hi - 1);
        let (c, trees) = count(guess)?;
        let before = hi - lo;
        if c <= target {
            (lo, count_lo, best) = (guess, c, Some(trees));
        } else {
            (hi, count_hi) = (guess, c);
        }
        bisect = !bisect && (hi - lo) * 2 > before;
    }
    let trees = match best {
        Some(trees) => trees,
        None => build(lo)?,
    };
    Ok((trees, left(lo)))
}

/// Each base triangle's root node, in texel space.
fn root_nodes(mesh: &Mesh, test: &ErrorTest) -> Vec<Node> {
    let scale = Vec2::new(test.deviation.width() as f32, test.deviation.height_texels() as f32);
    mesh.triangles.iter().map(|tri| Node::root(tri.map(|k| mesh.uvs[k.uv as usize] * scale))).collect()
}

/// The worst-first split sequence `(triangle, node keys)` and, per split
/// and one past the end, the deviation of the node split (or left).
fn split_sequence(test: &ErrorTest, roots: &[Node], target: u64) -> (Vec<(u32, [Key; 3])>, Vec<f32>) {
    let first: Vec<f32> = roots.par_iter().enumerate().map(|(t, n)| test.estimate(t, n, false)).collect();
    let mut heap = BinaryHeap::new();
    let mut age = 0u64;
    let mut push = |heap: &mut BinaryHeap<Entry>, t: u32, node: &Node, e: f32| {
        heap.push(Entry { error: e.max(0.0).to_bits(), age: Reverse(age), triangle: t, node: NodeKey::new(node) });
        age += 1;
    };
    for (t, (n, &e)) in roots.iter().zip(&first).enumerate() {
        push(&mut heap, t as u32, n, e);
    }
    let (mut splits, mut errors) = (Vec::new(), Vec::new());
    let mut leaves = roots.len() as u64;
    let mut stuck = 0.0f32;
    while let Some(entry) = heap.pop() {
        let e = f32::from_bits(entry.error);
        if e <= test.tolerance || leaves + 3 > target {
            errors.push(e.max(stuck));
            break;
        }
        let node = entry.node.node();
        if node.level >= test.max_level {
            stuck = stuck.max(e);
            continue;
        }
        splits.push((entry.triangle, node.keys));
        errors.push(e);
        leaves += 3;
        let (children, _) = node.children();
        let t = entry.triangle as usize;
        // In parallel only while the nodes are big (their scans long):
        // below that the threads' overhead outweighs the work.
        let estimate = |c: &Node| test.estimate(t, c, false);
        let child_errors: Vec<f32> = match node.level < 4 {
            true => children.par_iter().map(estimate).collect(),
            false => children.iter().map(estimate).collect(),
        };
        for (c, e) in children.iter().zip(child_errors) {
            push(&mut heap, entry.triangle, c, e);
        }
    }
    if errors.len() == splits.len() {
        errors.push(stuck);
    }
    (splits, errors)
}

/// The trees of a prefix of the split sequence.
fn trees_from(roots: &[Node], splits: &[(u32, [Key; 3])]) -> Result<Vec<Tree>> {
    let mut per_triangle: Vec<FxHashSet<[Key; 3]>> = vec![FxHashSet::default(); roots.len()];
    for (t, keys) in splits {
        per_triangle[*t as usize].insert(*keys);
    }
    let unlimited = Budget::new(u64::MAX);
    roots
        .par_iter()
        .zip(&per_triangle)
        .map(|(root, set)| build_tree(root.uv, &unlimited, |n| set.contains(&n.keys)))
        .collect()
}
