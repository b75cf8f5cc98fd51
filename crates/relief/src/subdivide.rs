//! Building the refined mesh from the split decisions (the seed's
//! "Subdividing A Triangle" and "Repairing the Mesh After Subdivision").
//!
//! Input: the base mesh (every corner with a UV and a unit normal), its
//! [`EdgeTable`], one [`Tree`] per base triangle, and the midpoint rule.
//! Output: a [`Refined`] mesh, not yet displaced.
//!
//! Steps, each over flat arrays:
//! 1. base slots — each base position's distinct UVs and normals;
//! 2. edge points — each base edge merges the split points its faces put on
//!    it, so a shared edge is split once, by the edge;
//! 3. edge vertices — positions (Hermite on smooth edges), and one UV per UV
//!    class and one normal per normal class (per side of a seam or crease);
//! 4. per base triangle, in parallel: interior vertices in creation order
//!    (runs of up to four that are not each other's parents at once, in
//!    [`midpoint::split4`]'s lanes), then every leaf triangulated over the
//!    vertices on its sides (repair);
//!    the tree is freed once used;
//! 5. concatenation in base-triangle order, ids given by prefix sums, round
//!    by round (a round is about [`ROUND_LEAVES`] leaves), so that only one
//!    round's parts exist beside the output.
//!
//! A tree every base triangle shares (uniform subdivision) is turned into a
//! plan once, and step 4 draws each triangle from it by vertex number,
//! with no lattice key looked up ([`subdivide_shared_with`]), making the
//! interior vertices four at a time by depth ([`midpoint::split4`]) but
//! numbering them in creation order, as the per-triangle path does. As
//! every triangle then makes the same counts, step 5 goes: each triangle
//! writes straight into its place in the output, in parallel.
//!
//! Vertices (distinct corners) are numbered as they are made: the base
//! corners' first, then each edge's points, one vertex per pair of UV and
//! normal classes the edge's sides use ([`EdgePairs`]), then the interior
//! vertices in order, which are one position, UV slot and normal slot
//! each and so follow by rule ([`Refined::vertex_table`]). Triangles are
//! three vertex ids.
//!
//! Invariants of the output: positions are shared wherever the base mesh
//! shares them (so a watertight base stays watertight); each position's UV
//! and normal slots are contiguous ([`Refined::uv_slots`],
//! [`Refined::normal_slots`]); no two vertices are equal and every one is
//! used; triangles keep the base winding; nothing depends on the thread
//! count.

use glam::{Vec2, Vec3};
use rayon::prelude::*;

use crate::butterfly::{Butterfly, Memo};
use crate::edges::{EdgeKind, EdgeTable};
use crate::error::{Error, Result};
use crate::jobs::{self, Pool};
use crate::key_map::{KeyMap, KeySet};
use crate::keys::VertexKeys;
use crate::lattice::{self, Key};
use crate::mesh::{Corner, Mesh, VertexList, Vertices};
use crate::midpoint::{self, Frame, MidpointRule};
use crate::refine::{Tree, LONG};
use crate::repair::{self, Repair};

/// A refined, undisplaced mesh whose attribute slots are grouped by
/// position ([`Refined::uv_slots`], [`Refined::normal_slots`]). The base
/// and edge positions come first: position `p` of those owns UV slots
/// `uv_first[p]..uv_first[p + 1]` and normal slots
/// `normal_first[p]..normal_first[p + 1]`. Every later position is an
/// interior vertex with one UV and one normal slot, in order from the
/// arrays' last entries: written out, those entries were 8 bytes a vertex
/// of fresh pages (16 MB at level 6 on Suzanne) that said nothing.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Refined {
    pub positions: Vec<Vec3>,
    pub uvs: Vec<Vec2>,
    pub uv_first: Vec<u32>,
    /// The base normals, interpolated by the midpoint rule: the directions
    /// of displacement.
    pub normals: Vec<Vec3>,
    pub normal_first: Vec<u32>,
    /// The distinct corners (see [`Mesh::vertices`]) of the base and edge
    /// positions; the interior vertices' follow by rule
    /// ([`Refined::vertex_table`]).
    pub vertices: Vec<Corner>,
    /// The first interior vertex's position, UV slot and normal slot:
    /// interior vertices have one of each, in order, and one vertex id.
    pub interior_first: Corner,
    pub triangles: Vec<[u32; 3]>,
    /// Per base triangle, its first triangle (and the count at the end):
    /// triangles come in base-triangle order, base triangle `b` making
    /// `triangle_first[b]..triangle_first[b + 1]`. Not a base triangle per
    /// triangle: 4 bytes a triangle that most jobs never read.
    pub triangle_first: Vec<u32>,
}

impl Refined {
    /// Triangle `t`'s three corners.
    #[inline]
    pub fn corners(&self, t: usize) -> [Corner; 3] {
        self.vertex_table().corners(&self.triangles[t])
    }

    /// Every triangle's corners, in order.
    pub fn corner_triangles(&self) -> impl ExactSizeIterator<Item = [Corner; 3]> + '_ {
        crate::mesh::corner_triangles(self.vertex_table(), &self.triangles)
    }

    /// [`Refined::corner_triangles`] in parallel.
    pub fn par_corner_triangles(&self) -> impl IndexedParallelIterator<Item = [Corner; 3]> + '_ {
        crate::mesh::par_corner_triangles(self.vertex_table(), &self.triangles)
    }

    /// Every vertex: the listed ones, then the interior ones.
    pub fn vertex_table(&self) -> Vertices<'_> {
        Vertices { listed: &self.vertices, next: self.interior_first }
    }

    /// Every vertex, as a [`Mesh`] holds them: the listed ones taken, the
    /// interior ones by rule, counted by the UVs (the interior vertices'
    /// are the last, one each), which the pipeline still has here.
    pub fn take_all_vertices(&mut self) -> VertexList {
        let made = (self.uvs.len() - self.interior_first.uv as usize) as u32;
        VertexList { listed: std::mem::take(&mut self.vertices), made, next: self.interior_first }
    }

    /// Position `p`'s UV slots.
    #[inline]
    pub fn uv_slots(&self, p: usize) -> std::ops::Range<usize> {
        slots(&self.uv_first, p)
    }

    /// Position `p`'s normal slots.
    #[inline]
    pub fn normal_slots(&self, p: usize) -> std::ops::Range<usize> {
        slots(&self.normal_first, p)
    }

    /// Per triangle, the value of the base triangle it came from.
    pub fn per_triangle<T: Copy>(&self, per_base: &[T]) -> Vec<T> {
        let counts = self.triangle_first.windows(2).map(|w| (w[1] - w[0]) as usize);
        counts.zip(per_base).flat_map(|(n, &v)| std::iter::repeat_n(v, n)).collect()
    }

    /// The base triangle each triangle came from.
    pub fn base_triangles(&self) -> Vec<u32> {
        let bases: Vec<u32> = (0..self.triangle_first.len().saturating_sub(1) as u32).collect();
        self.per_triangle(&bases)
    }
}

/// Position `p`'s slots under a `first` array of the positions before the
/// interior vertices (see [`Refined`]).
#[inline]
fn slots(first: &[u32], p: usize) -> std::ops::Range<usize> {
    let listed = first.len() - 1;
    match p < listed {
        true => first[p] as usize..first[p + 1] as usize,
        false => {
            let slot = first[listed] as usize + (p - listed);
            slot..slot + 1
        }
    }
}

/// How [`subdivide`] places vertices and repairs leaves.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Settings {
    pub midpoint: MidpointRule,
    pub repair: Repair,
    pub max_triangles: u64,
}

/// Builds the refined mesh; fails if it would exceed the triangle cap.
/// Consumes the trees: each is freed once its triangles are made.
pub fn subdivide(mesh: &Mesh, edges: &EdgeTable, trees: Vec<Tree>, settings: &Settings) -> Result<Refined> {
    subdivide_with(mesh, edges, trees, settings, &crate::progress::Silent)
}

/// Leaves per round of parallel part building: each round's parts are
/// appended to the output while the next round's are filled, then their
/// buffers are refilled, so the peak is the output plus two rounds
/// (keeping every part to the end made it twice the output, with the trees
/// on top). Two rounds of 2^17 hold what one of 2^18 did before the
/// overlap (bench speed 2M: 134 bytes per output triangle with two rounds
/// of 2^18, 112 with two of 2^17). Rounds of 2^15: the parts' buffers are
/// fresh pages, faulted in at ~2.5 us each on these machines, and smaller
/// rounds fault fewer (Blender peer job 57 K -> 49 K faults, subdivide
/// 0.140 -> 0.125 s, medians of 6 interleaved runs; bench speed 2M
/// subdivide 0.24-0.26 -> 0.18-0.20 s, peak 215 -> 194 MiB; 10M unchanged,
/// 1.06 against 1.07 s).
const ROUND_LEAVES: usize = 1 << 15;

/// Freed memory goes back to the system ([`crate::memory`]) each time
/// this share of all leaves has been made: the trees freed in between stay
/// resident until then, and every return makes the next rounds fault their
/// pages in anew, at a cost that grows with the heap. Measured, bench speed
/// 10M: peak 104 bytes per output triangle with no returns, 76-78 after
/// every round, 79-81 after every fourth; subdivide 1.7 s, 2.3-2.7 s and
/// 2.0-2.6 s (noisy); at 50M every fourth round took subdivide to 16 s.
/// Never more often than every [`TRIM_MIN_LEAVES`] leaves (eight rounds of
/// 2^17; the figures were measured with rounds of 2^18, every fourth): below ~8M
/// leaves the memory kept is small, and the returns cost most there
/// (Blender peer job, 1.4M triangles: subdivide 0.18-0.21 s returning
/// after every round, 0.16-0.18 s without).
const TRIM_SHARE: usize = 8;
const TRIM_MIN_LEAVES: usize = 1 << 20;

/// [`subdivide`], reporting each finished base triangle to `progress`.
pub fn subdivide_with(
    mesh: &Mesh,
    edges: &EdgeTable,
    trees: Vec<Tree>,
    settings: &Settings,
    progress: &dyn crate::progress::Progress,
) -> Result<Refined> {
    assemble(mesh, edges, Forest::Each(trees), settings, progress)
}

/// [`subdivide_with`] for base triangles that all have the same `tree`
/// (uniform subdivision: [`crate::refine::uniform_tree`]). Every triangle
/// is drawn from one plan made of the tree, with no lattice key looked up:
/// the same output as `subdivide_with` given a copy of the tree per
/// triangle (a test compares them), in two thirds of its time (Suzanne at
/// level 6: 0.369 -> 0.243 s, medians of 7). A tree the plan cannot draw alone (leaves with points on their
/// sides, or sides split unlike each other) is copied, and drawn so.
pub fn subdivide_shared_with(
    mesh: &Mesh,
    edges: &EdgeTable,
    tree: Tree,
    settings: &Settings,
    progress: &dyn crate::progress::Progress,
) -> Result<Refined> {
    let forest = match Plan::new(&tree, settings.repair) {
        Some(plan) => Forest::Shared { plan, count: mesh.triangles.len() },
        None => Forest::Each(vec![tree; mesh.triangles.len()]),
    };
    assemble(mesh, edges, forest, settings, progress)
}

/// The trees subdivision draws: one per base triangle, each freed once
/// drawn, or one that every base triangle shares, as its [`Plan`].
enum Forest {
    Each(Vec<Tree>),
    Shared { plan: Plan, count: usize },
}

impl Forest {
    fn len(&self) -> usize {
        match self {
            Forest::Each(trees) => trees.len(),
            Forest::Shared { count, .. } => *count,
        }
    }

    /// Base triangle `t`'s leaves (none once an `Each` tree is drawn; for
    /// a shared tree, its plan's triangles, a leaf's sides being bare).
    fn leaves(&self, t: usize) -> usize {
        match self {
            Forest::Each(trees) => trees[t].leaves.len(),
            Forest::Shared { plan, .. } => plan.triangles.len(),
        }
    }

    /// Base triangle `t`'s interior vertices.
    fn interior(&self, t: usize) -> usize {
        match self {
            Forest::Each(trees) => trees[t].interior.len(),
            Forest::Shared { plan, .. } => plan.interior.len(),
        }
    }

    fn all_leaves(&self) -> usize {
        (0..self.len()).map(|t| self.leaves(t)).sum()
    }

    /// Per base edge, the split points ([`edge_points`]).
    fn edge_points(&self, edges: &EdgeTable) -> EdgePoints {
        match self {
            Forest::Each(trees) => EdgePoints::Each(edge_points(edges, trees)),
            // Every side holds the same points, the same from either end:
            // one list, not a copy per edge (1.5 M small arrays for a
            // million-triangle base mesh at level 1).
            Forest::Shared { plan, .. } => EdgePoints::Same(plan.side_points.clone()),
        }
    }
}

/// Each base edge's split points: its own, or one list every edge has.
enum EdgePoints {
    Each(Vec<Vec<u32>>),
    Same(Vec<u32>),
}

impl EdgePoints {
    fn get(&self, e: usize) -> &[u32] {
        match self {
            EdgePoints::Each(points) => &points[e],
            EdgePoints::Same(points) => points,
        }
    }
}

/// [`subdivide_with`] of either kind of [`Forest`].
fn assemble(
    mesh: &Mesh,
    edges: &EdgeTable,
    mut forest: Forest,
    settings: &Settings,
    progress: &dyn crate::progress::Progress,
) -> Result<Refined> {
    let count = forest.len();
    progress.stage("subdivide", count as u64);
    let rule = settings.midpoint;
    let base = BaseSlots::new(mesh);
    let points = forest.edge_points(edges);
    let butterfly = (rule == MidpointRule::Butterfly).then(|| Butterfly::new(mesh, edges));
    let butterfly = butterfly.as_ref();
    let edge_verts = EdgeVertices::new(mesh, edges, &points, rule, butterfly);
    let layout = Layout::new(mesh, edges, &base, &edge_verts, &forest);
    let mut out = Assembly::new(mesh, edges, &base, &edge_verts, &layout, &forest);
    let inputs = PartInputs {
        mesh,
        edges,
        base: &base,
        points: &points,
        edge_verts: &edge_verts,
        layout: &layout,
        settings,
        butterfly,
    };
    let trees = match &mut forest {
        Forest::Shared { plan, count } => {
            out.draw_shared(&inputs, plan, *count, progress)?;
            return Ok(out.finish());
        }
        Forest::Each(trees) => trees,
    };
    let all_leaves = trees.iter().map(|t| t.leaves.len()).sum::<usize>();
    // Two pools: one round's parts are appended to the output while the
    // next round's are filled. The append is a serial copy into fresh
    // pages, ~15 ms a round on the peer job; overlapped, the stage went
    // 0.214 -> 0.183 s there (2 threads, medians of 12 interleaved runs).
    // Edge vertices are read from `edge_verts`, not the output, for that.
    let mut pools: [Vec<TrianglePart>; 2] = Default::default();
    let locals = Pool::<Local>::new();
    let mut waiting: Option<usize> = None;
    let mut start = 0;
    let (trim_leaves, mut untrimmed) = ((all_leaves / TRIM_SHARE).max(TRIM_MIN_LEAVES), 0);
    while start < count || waiting.is_some() {
        let end = round_end(trees, start);
        untrimmed += trees[start..end].iter().map(|t| t.leaves.len()).sum::<usize>();
        let [filling, filled] = &mut pools;
        filling.resize_with(filling.len().max(end - start), TrianglePart::default);
        let parts = &mut filling[..end - start];
        rayon::join(
            || waiting.map(|n| out.append(&filled[..n])),
            || {
                let tasks = trees[start..end].par_iter_mut().zip(parts).enumerate();
                tasks.with_max_len(jobs::TREES_PER_JOB).for_each_init(
                    || locals.lend(),
                    |local, (i, (tree, part))| {
                        // Freed once drawn: see `ROUND_LEAVES`.
                        let tree = std::mem::take(tree);
                        part.fill(&inputs, start + i, &tree, local);
                        progress.advance(1);
                    },
                )
            },
        );
        if untrimmed >= trim_leaves {
            crate::memory::release_for(all_leaves);
            untrimmed = 0;
        }
        if out.triangles.len() as u64 > settings.max_triangles {
            return Err(Error::TooManyTriangles { limit: settings.max_triangles });
        }
        waiting = (end > start).then_some(end - start);
        pools.swap(0, 1);
        start = end;
    }
    // Read by every round: freed only now.
    drop(edge_verts);
    Ok(out.finish())
}

/// The end of the round of trees starting at `start`: at least one tree,
/// then as many as fit in [`ROUND_LEAVES`].
fn round_end(trees: &[Tree], start: usize) -> usize {
    let mut leaves = 0;
    let mut end = start;
    while end < trees.len() && (end == start || leaves + trees[end].leaves.len() <= ROUND_LEAVES) {
        leaves += trees[end].leaves.len();
        end += 1;
    }
    end
}

/// Each base position's distinct UVs and normals (by value), and each base
/// corner's slot among them.
struct BaseSlots {
    uv_first: Vec<u32>,
    uvs: Vec<Vec2>,
    normal_first: Vec<u32>,
    normals: Vec<Vec3>,
    /// The distinct corners of those slots (the output's first vertices),
    /// and each base corner's.
    vertices: Vec<Corner>,
    corner_vertex: Vec<[u32; 3]>,
}

impl BaseSlots {
    fn new(mesh: &Mesh) -> Self {
        let (uv_first, uvs, corner_uv) = distinct_per_position(mesh, |c| mesh.uvs[c.uv as usize]);
        let (normal_first, normals, corner_normal) = distinct_per_position(mesh, |c| mesh.normals[c.normal as usize]);
        let slotted: Vec<[Corner; 3]> = (0..mesh.triangles.len())
            .map(|t| {
                let c = mesh.corners(t);
                std::array::from_fn(|k| Corner::new(c[k].position, corner_uv[t][k], corner_normal[t][k]))
            })
            .collect();
        let (vertices, corner_vertex) = crate::mesh::index_corners(mesh.positions.len(), &slotted);
        BaseSlots { uv_first, uvs, normal_first, normals, vertices, corner_vertex }
    }
}

/// Groups an attribute's distinct values by position: `(first, values,
/// slot of each corner)`, values in order of first use.
///
/// Each position's distinct values are chained in one flat array (a
/// position has one, or a few at seams and creases): a list per position
/// made a million small allocations on a mesh of a million triangles.
fn distinct_per_position<T: Copy + PartialEq>(
    mesh: &Mesh,
    value: impl Fn(&Corner) -> T,
) -> (Vec<u32>, Vec<T>, Vec<[u32; 3]>) {
    const NONE: u32 = u32::MAX;
    /// A distinct value, the next one at its position and its place there.
    struct Link<T> {
        value: T,
        next: u32,
        local: u32,
    }
    let n = mesh.positions.len();
    let (mut head, mut tail, mut count) = (vec![NONE; n], vec![NONE; n], vec![0u32; n]);
    let mut links: Vec<Link<T>> = Vec::with_capacity(n);
    let local: Vec<[u32; 3]> = mesh
        .corner_triangles()
        .map(|tri| {
            tri.map(|c| {
                let (p, v) = (c.position as usize, value(&c));
                let mut e = head[p];
                // Exact comparison: equal values mean the same attribute.
                while e != NONE && links[e as usize].value != v {
                    e = links[e as usize].next;
                }
                if e != NONE {
                    return links[e as usize].local;
                }
                let id = links.len() as u32;
                links.push(Link { value: v, next: NONE, local: count[p] });
                match tail[p] {
                    NONE => head[p] = id,
                    last => links[last as usize].next = id,
                }
                tail[p] = id;
                count[p] += 1;
                count[p] - 1
            })
        })
        .collect();
    let first = prefix_sums(count.iter().copied());
    let mut values = Vec::with_capacity(links.len());
    for &h in &head {
        let mut e = h;
        while e != NONE {
            values.push(links[e as usize].value);
            e = links[e as usize].next;
        }
    }
    let corner = mesh
        .corner_triangles()
        .zip(&local)
        .map(|(tri, l)| std::array::from_fn(|k| first[tri[k].position as usize] + l[k]))
        .collect();
    (first, values, corner)
}

/// `[0, a, a + b, ...]`: the running sums of `counts`, one more than them.
fn prefix_sums(counts: impl Iterator<Item = u32>) -> Vec<u32> {
    let mut out = vec![0u32];
    let mut sum = 0u32;
    for c in counts {
        sum += c;
        out.push(sum);
    }
    out
}

/// Per base edge, the sorted split points in lattice units from its `lo`
/// end, merged from all its faces; `trees` has one tree per base triangle.
pub fn edge_points(edges: &EdgeTable, trees: &[Tree]) -> Vec<Vec<u32>> {
    // Per edge, in parallel, from its faces: a serial gather over the
    // trees held the other core idle (the balance and the repair check
    // then merge again only what changed: `edge_points_after`).
    debug_assert_eq!(trees.len(), edges.sides.len(), "one tree per base triangle");
    (0..edges.len()).into_par_iter().map(|e| merged_points(edges, trees, e)).collect()
}

/// [`edge_points`] after the trees flagged in `split` split leaves, from
/// the points `before`, and which edges changed. A tree's side points grow
/// only when it splits, so only those trees' edges are merged again, the
/// others' points kept: the balance and the repair check ask after every
/// pass, and late passes split few trees (the peer job's ten calls, each
/// merging every edge, took 6.4-9.5 ms).
fn edge_points_after(
    edges: &EdgeTable,
    trees: &[Tree],
    before: Vec<Vec<u32>>,
    split: &[bool],
) -> (Vec<Vec<u32>>, Vec<bool>) {
    before
        .into_par_iter()
        .enumerate()
        .map(|(e, old)| match edges.faces(e).iter().any(|&(t, _)| split[t as usize]) {
            true => {
                let new = merged_points(edges, trees, e);
                let changed = new != old;
                (new, changed)
            }
            false => (old, false),
        })
        .unzip()
}

/// Edge `e`'s split points, merged from its faces' side points.
fn merged_points(edges: &EdgeTable, trees: &[Tree], e: usize) -> Vec<u32> {
    let faces = edges.faces(e);
    let side_points =
        |&(t, k): &(u32, u8)| (edges.sides[t as usize][k as usize], &trees[t as usize].side_points[k as usize]);
    let mut points = Vec::with_capacity(faces.iter().map(|f| side_points(f).1.len()).sum());
    for (side, ts) in faces.iter().map(side_points) {
        points.extend(ts.iter().map(|&t| side_distance(side, t)));
    }
    points.sort_unstable();
    points.dedup();
    points
}

/// Every vertex key base triangle `t` sees: its corners, its interior
/// vertices and the merged split points on its sides.
pub fn vertex_keys(edges: &EdgeTable, points: &[Vec<u32>], t: usize, tree: &Tree) -> KeySet {
    let sides = edges.sides[t].map(|side| points[side.id()].iter().map(move |&c| side_distance(side, c)));
    keys_with_sides(tree, sides)
}

/// `tree`'s corners and interior vertices, and on each side `k` the points
/// at the distances `sides[k]` gives from the side's first corner.
pub(crate) fn keys_with_sides<I: ExactSizeIterator<Item = u32>>(tree: &Tree, sides: [I; 3]) -> KeySet {
    let on_sides: usize = sides.iter().map(ExactSizeIterator::len).sum();
    let mut keys = KeySet::with_capacity(3 + tree.interior.len() + on_sides);
    keys.extend(lattice::CORNERS);
    keys.extend(tree.interior.iter().map(|v| v[0]));
    for (k, distances) in sides.into_iter().enumerate() {
        keys.extend(distances.map(|d| lattice::on_side(k, d)));
    }
    keys
}

/// [`vertex_keys`] of every base triangle, for stages that keep them up to
/// date as trees split ([`Tree::register_split`] adds interior keys) and
/// edges gain points ([`add_new_points`]) instead of rebuilding them.
pub fn all_vertex_keys(edges: &EdgeTable, points: &[Vec<u32>], trees: &[Tree]) -> Vec<VertexKeys> {
    trees
        .par_iter()
        .enumerate()
        .map(|(t, tree)| VertexKeys::new(vertex_keys(edges, points, t, tree), tree.leaves.len()))
        .collect()
}

/// The edges' points now, the trees flagged in `split` having split
/// leaves since `before`; where they differ from `before`, adds them to
/// both faces' `keys` and flags the faces in `dirty` (a leaf is drawn anew
/// only when a point appears on its side: a neighbour's change inside its
/// own triangle changes nothing here).
pub fn add_new_points(
    edges: &EdgeTable,
    trees: &[Tree],
    before: Vec<Vec<u32>>,
    split: &[bool],
    keys: &mut [VertexKeys],
    dirty: &mut [bool],
) -> Vec<Vec<u32>> {
    let (after, changed) = edge_points_after(edges, trees, before, split);
    // Per triangle, in parallel: early rounds change nearly every edge.
    keys.par_iter_mut().zip(dirty.par_iter_mut()).enumerate().for_each(|(t, (keys, dirty))| {
        for (k, side) in edges.sides[t].iter().enumerate() {
            if changed[side.id()] {
                keys.add_points(after[side.id()].iter().map(|&c| lattice::on_side(k, side_distance(*side, c))));
                *dirty = true;
            }
        }
    });
    after
}

/// A canonical edge parameter as a distance from the side's first corner,
/// and back (the mapping is its own inverse).
fn side_distance(side: crate::edges::SignedEdge, canonical: u32) -> u32 {
    if side.forward() {
        canonical
    } else {
        lattice::N - canonical
    }
}

/// How many triangles [`subdivide`] will make, without making them.
pub fn count_triangles(edges: &EdgeTable, trees: &[Tree]) -> u64 {
    let points = edge_points(edges, trees);
    trees
        .par_iter()
        .enumerate()
        .map(|(t, tree)| {
            let on_sides: usize = edges.sides[t].iter().map(|side| points[side.id()].len()).sum();
            drawn_triangles(3 + tree.interior.len() + on_sides, tree.interior.len())
        })
        .sum()
}

/// How many triangles a base triangle is drawn as, from how many vertices
/// it sees (its corners, interior vertices and the points on its sides,
/// each once) and how many of them are interior: `vertices + interior - 2`.
///
/// Why no walk over the leaves is needed: the drawing is a triangulation
/// of the base triangle whose vertices are exactly those (the repair draws
/// each leaf by diagonals between the vertices on its sides, adding none),
/// and Euler's formula gives a triangulated disk with `V` vertices, `B` of
/// them on its boundary, `2V - B - 2` triangles. Walking the leaves'
/// sides, as the count did before, took 18 ms of every budget run on the
/// Blender peer job, and 4 ms of every probe.
pub(crate) fn drawn_triangles(vertices: usize, interior: usize) -> u64 {
    (vertices + interior) as u64 - 2
}

/// The vertices on the base edges, edge by edge in flat arrays: edge `e`'s
/// `position_first[e]..position_first[e + 1]`, each with
/// `edges.uv_classes[e]` UVs and `edges.normal_classes[e]` normals
/// (vertex-major) from `uv_first[e]` and `normal_first[e]`. Flat rather
/// than three arrays per edge: a million-triangle base mesh has 1.5 M
/// edges, whose 88-byte records alone were 130 MB of fresh pages.
struct EdgeVertices {
    position_first: Vec<u32>,
    positions: Vec<Vec3>,
    uv_first: Vec<u32>,
    uvs: Vec<Vec2>,
    normal_first: Vec<u32>,
    normals: Vec<Vec3>,
}

/// Edges whose vertices one task makes.
const EDGE_BLOCK: usize = 1 << 10;

/// One block's share of the [`EdgeVertices`] arrays.
struct EdgeBlock<'a> {
    edges: std::ops::Range<usize>,
    positions: &'a mut [Vec3],
    uvs: &'a mut [Vec2],
    normals: &'a mut [Vec3],
}

impl<'a> EdgeBlock<'a> {
    /// The arrays cut into blocks of [`EDGE_BLOCK`] edges by their `firsts`
    /// (positions', UVs' and normals').
    fn split(
        firsts: [&[u32]; 3],
        (mut p, mut u, mut m): (&'a mut [Vec3], &'a mut [Vec2], &'a mut [Vec3]),
    ) -> Vec<EdgeBlock<'a>> {
        let n = firsts[0].len() - 1;
        let mut blocks = Vec::with_capacity(n.div_ceil(EDGE_BLOCK));
        for e0 in (0..n).step_by(EDGE_BLOCK) {
            let e1 = (e0 + EDGE_BLOCK).min(n);
            let [tp, tu, tm] = firsts.map(|f| (f[e1] - f[e0]) as usize);
            let (positions, uvs, normals);
            (positions, p) = std::mem::take(&mut p).split_at_mut(tp);
            (uvs, u) = std::mem::take(&mut u).split_at_mut(tu);
            (normals, m) = std::mem::take(&mut m).split_at_mut(tm);
            blocks.push(EdgeBlock { edges: e0..e1, positions, uvs, normals });
        }
        blocks
    }
}

impl EdgeVertices {
    fn new(mesh: &Mesh, edges: &EdgeTable, points: &EdgePoints, rule: MidpointRule, bf: Option<&Butterfly>) -> Self {
        let n = edges.len();
        let count = |e: usize| points.get(e).len() as u32;
        let position_first = prefix_sums((0..n).map(count));
        let uv_first = prefix_sums((0..n).map(|e| count(e) * edges.uv_classes[e]));
        let normal_first = prefix_sums((0..n).map(|e| count(e) * edges.normal_classes[e]));
        let mut positions = vec![Vec3::ZERO; position_first[n] as usize];
        let mut uvs = vec![Vec2::ZERO; uv_first[n] as usize];
        let mut normals = vec![Vec3::ZERO; normal_first[n] as usize];
        let firsts = [&position_first[..], &uv_first[..], &normal_first[..]];
        let blocks = EdgeBlock::split(firsts, (&mut positions, &mut uvs, &mut normals));
        blocks.into_par_iter().for_each(|block| {
            let [p0, u0, n0] = firsts.map(|f| f[block.edges.start] as usize);
            for e in block.edges.clone() {
                let [p, u, m] = firsts.map(|f| f[e] as usize..f[e + 1] as usize);
                let out = (
                    &mut block.positions[p.start - p0..p.end - p0],
                    &mut block.uvs[u.start - u0..u.end - u0],
                    &mut block.normals[m.start - n0..m.end - n0],
                );
                fill_edge(mesh, edges, e, points.get(e), rule, bf, out);
            }
        });
        EdgeVertices { position_first, positions, uv_first, uvs, normal_first, normals }
    }

    /// Edge `e`'s vertex count.
    fn count(&self, e: usize) -> usize {
        (self.position_first[e + 1] - self.position_first[e]) as usize
    }
}

/// Edge `e`'s vertices at its split points `ts` into `out`: positions,
/// UVs and normals (vertex-major, a UV per UV class and a normal per normal
/// class).
fn fill_edge(
    mesh: &Mesh,
    edges: &EdgeTable,
    e: usize,
    ts: &[u32],
    rule: MidpointRule,
    bf: Option<&Butterfly>,
    (positions, uvs, normals): (&mut [Vec3], &mut [Vec2], &mut [Vec3]),
) {
    let uv_classes = edges.uv_classes[e] as usize;
    let normal_classes = edges.normal_classes[e] as usize;
    let ends = |(t, k): (u32, u8)| {
        let tri = mesh.corners(t as usize);
        let (a, b) = (tri[k as usize], tri[(k as usize + 1) % 3]);
        if edges.sides[t as usize][k as usize].forward() {
            (a, b)
        } else {
            (b, a)
        }
    };
    let uv_side = |c: usize| ends(edges.uv_class_sides[edges.uv_class_first[e] as usize + c]);
    let n_side = |c: usize| ends(edges.normal_class_sides[edges.normal_class_first[e] as usize + c]);
    let [lo, hi] = edges.ends[e].map(|p| mesh.positions[p as usize]);
    if let Some(bf) = bf {
        let (t, k) = edges.uv_class_sides[edges.uv_class_first[e] as usize];
        let side = edges.sides[t as usize][k as usize];
        let mut memo = Memo::default();
        for (out, &c) in positions.iter_mut().zip(ts) {
            *out = bf.position(&mut memo, t as usize, lattice::on_side(k as usize, side_distance(side, c)));
        }
    } else if edges.kinds[e] == EdgeKind::Smooth {
        let (a, b) = n_side(0);
        let frame = |c: Corner, p| Frame { position: p, normal: mesh.normals[c.normal as usize] };
        let (fa, fb) = (frame(a, lo), frame(b, hi));
        if rule == MidpointRule::Pn {
            // The edge's own curve at each point: exact, not recursive.
            for (out, &t) in positions.iter_mut().zip(ts) {
                *out = midpoint::pn_edge(fa, fb, t as f32 / lattice::N as f32).position;
            }
        } else {
            let mid = |x: Frame, y: Frame| midpoint::split(rule, true, x, y);
            fill_dyadic(ts, fa, fb, mid, |i, f| positions[i] = f.position);
        }
    } else {
        fill_dyadic(ts, lo, hi, |x, y| (x + y) * 0.5, |i, p| positions[i] = p);
    }
    for c in 0..uv_classes {
        let (a, b) = uv_side(c);
        let (ua, ub) = (mesh.uvs[a.uv as usize], mesh.uvs[b.uv as usize]);
        fill_dyadic(ts, ua, ub, |x, y| (x + y) * 0.5, |i, v| uvs[i * uv_classes + c] = v);
    }
    for c in 0..normal_classes {
        let (a, b) = n_side(c);
        let (na, nb) = (mesh.normals[a.normal as usize], mesh.normals[b.normal as usize]);
        if rule == MidpointRule::Pn && edges.kinds[e] == EdgeKind::Smooth {
            let (fa, fb) = (Frame { position: lo, normal: na }, Frame { position: hi, normal: nb });
            for (i, &t) in ts.iter().enumerate() {
                normals[i * normal_classes + c] = midpoint::pn_edge(fa, fb, t as f32 / lattice::N as f32).normal;
            }
        } else {
            fill_dyadic(ts, na, nb, midpoint::mean_normal, |i, v| normals[i * normal_classes + c] = v);
        }
    }
}

/// Values at the sorted dyadic points `ts` of `[0, N]`, each the `mid` of
/// the values at the ends of the interval it halves, given to `put` with
/// their index in `ts`.
///
/// Each interval searches only its own points (`go`'s `ts`, which start
/// at index `first` of the whole list), and one with none stops at once:
/// searched in the whole list, with every empty half visited, the search
/// and the recursion were 60% of the function's instructions (callgrind
/// `--threads 1`, Suzanne uniform level 5: 514.2 -> 504.1 M instructions
/// in all).
fn fill_dyadic<T: Copy>(ts: &[u32], lo: T, hi: T, mid: impl Fn(T, T) -> T, mut put: impl FnMut(usize, T)) {
    #[allow(clippy::too_many_arguments)]
    fn go<T: Copy>(
        ts: &[u32],
        first: usize,
        a: u32,
        b: u32,
        va: T,
        vb: T,
        mid: &impl Fn(T, T) -> T,
        put: &mut impl FnMut(usize, T),
    ) {
        if ts.is_empty() || b - a < 2 {
            return;
        }
        let m = (a + b) / 2;
        if let Ok(i) = ts.binary_search(&m) {
            let v = mid(va, vb);
            put(first + i, v);
            go(&ts[..i], first, a, m, va, v, mid, put);
            go(&ts[i + 1..], first + i + 1, m, b, v, vb, mid, put);
        }
    }
    go(ts, 0, 0, lattice::N, lo, hi, &mid, &mut put);
}

/// Where each kind of vertex and slot starts in the output arrays.
struct Layout {
    /// Per edge, its first vertex's position id, UV slot and normal slot.
    edge_position: Vec<u32>,
    edge_uv: Vec<u32>,
    edge_normal: Vec<u32>,
    /// Per edge, its first vertex id: each of its points has one vertex
    /// per pair of classes its sides use ([`EdgePairs`]), point by point.
    edge_vertex: Vec<u32>,
    pairs: EdgePairs,
    /// Per base triangle, its first interior vertex's id.
    tri_vertex: Vec<u32>,
    /// The first interior vertex's position, UV slot and normal slot:
    /// interior vertices have one of each, in order, and one vertex id.
    interior_first: Corner,
}

impl Layout {
    fn new(mesh: &Mesh, edges: &EdgeTable, base: &BaseSlots, edge_verts: &EdgeVertices, forest: &Forest) -> Self {
        let offset = |start: usize, v: &[u32]| v.iter().map(|x| x + start as u32).collect::<Vec<u32>>();
        let edge_position = offset(mesh.positions.len(), &edge_verts.position_first);
        let edge_uv = offset(base.uvs.len(), &edge_verts.uv_first);
        let edge_normal = offset(base.normals.len(), &edge_verts.normal_first);
        let pairs = EdgePairs::new(edges);
        let per_edge = (0..edges.len()).map(|e| edge_verts.count(e) as u32 * pairs.count(e));
        let edge_vertex = offset(base.vertices.len(), &prefix_sums(per_edge));
        let interior = prefix_sums((0..forest.len()).map(|t| forest.interior(t) as u32));
        let last = |v: &[u32]| *v.last().expect("a first array ends with the count");
        Layout {
            tri_vertex: offset(last(&edge_vertex) as usize, &interior),
            interior_first: Corner::new(last(&edge_position), last(&edge_uv), last(&edge_normal)),
            edge_position,
            edge_uv,
            edge_normal,
            edge_vertex,
            pairs,
        }
    }

    /// The base and edge vertices, in id order.
    fn listed_vertices(&self, base: &BaseSlots, edges: &EdgeTable, edge_verts: &EdgeVertices) -> Vec<Corner> {
        let mut out = base.vertices.clone();
        let edge: Vec<Corner> = (0..edges.len())
            .into_par_iter()
            .flat_map_iter(|e| {
                let (uv_classes, normal_classes) = (edges.uv_classes[e], edges.normal_classes[e]);
                let classes = self.pairs.classes(e);
                (0..edge_verts.count(e) as u32).flat_map(move |i| {
                    classes.iter().map(move |&[uc, nc]| {
                        Corner::new(
                            self.edge_position[e] + i,
                            self.edge_uv[e] + i * uv_classes + uc,
                            self.edge_normal[e] + i * normal_classes + nc,
                        )
                    })
                })
            })
            .collect();
        out.extend_from_slice(&edge);
        out
    }
}

/// Per base edge, the distinct pairs of a UV class and a normal class its
/// sides use, in order of first use: a point on the edge is one vertex per
/// pair (a UV seam along a crease is two vertices, not four).
struct EdgePairs {
    /// Per edge, its first pair in `classes` (and the count at the end).
    first: Vec<u32>,
    /// Per pair, its UV class and normal class.
    classes: Vec<[u32; 2]>,
    /// Per base triangle side, its pair's index among its edge's.
    side: Vec<[u32; 3]>,
}

impl EdgePairs {
    fn new(edges: &EdgeTable) -> Self {
        const NONE: u32 = u32::MAX;
        let n = edges.len();
        // Every pair an edge could have, numbered `uv class * normal
        // classes + normal class`: one for almost every edge.
        let codes = |e: usize| edges.uv_classes[e] * edges.normal_classes[e];
        let code_first = prefix_sums((0..n).map(codes));
        let mut pair_of = vec![NONE; code_first[n] as usize];
        let mut count = vec![0u32; n];
        let side: Vec<[u32; 3]> = (0..edges.sides.len())
            .map(|t| {
                std::array::from_fn(|k| {
                    let e = edges.sides[t][k].id();
                    let code = edges.uv_class[t][k] * edges.normal_classes[e] + edges.normal_class[t][k];
                    let pair = &mut pair_of[(code_first[e] + code) as usize];
                    if *pair == NONE {
                        *pair = count[e];
                        count[e] += 1;
                    }
                    *pair
                })
            })
            .collect();
        let first = prefix_sums(count.iter().copied());
        let mut classes = vec![[0u32; 2]; first[n] as usize];
        for e in 0..n {
            let codes = code_first[e] as usize..code_first[e + 1] as usize;
            let normal_classes = edges.normal_classes[e];
            for (code, &pair) in pair_of[codes].iter().enumerate() {
                if pair != NONE {
                    let code = code as u32;
                    classes[(first[e] + pair) as usize] = [code / normal_classes, code % normal_classes];
                }
            }
        }
        EdgePairs { first, classes, side }
    }

    /// Edge `e`'s pair count.
    fn count(&self, e: usize) -> u32 {
        self.first[e + 1] - self.first[e]
    }

    /// Edge `e`'s pairs.
    fn classes(&self, e: usize) -> &[[u32; 2]] {
        &self.classes[self.first[e] as usize..self.first[e + 1] as usize]
    }
}

/// A vertex as one base triangle sees it: its output id and attributes.
#[derive(Clone, Copy)]
struct Vertex {
    id: u32,
    frame: Frame,
    uv: Vec2,
}

/// What one base triangle contributes: its interior vertices (in creation
/// order) and its output triangles. Parts are kept and refilled round
/// after round, so that returning freed memory does not take theirs.
#[derive(Default)]
struct TrianglePart {
    /// The triangle's interior vertices, from `first_interior`: the whole
    /// scratch list they were made in when it is long, swapped in rather
    /// than copied (2 M vertices of 44 bytes at level 6).
    verts: Vec<Vertex>,
    first_interior: usize,
    triangles: Vec<[u32; 3]>,
}

/// Interior vertices from which a part takes its scratch list whole
/// ([`TrianglePart::keep_vertices`]).
const SWAP_MIN_VERTICES: usize = 256;

/// What every part reads.
#[derive(Clone, Copy)]
struct PartInputs<'a> {
    mesh: &'a Mesh,
    edges: &'a EdgeTable,
    base: &'a BaseSlots,
    points: &'a EdgePoints,
    edge_verts: &'a EdgeVertices,
    layout: &'a Layout,
    settings: &'a Settings,
    butterfly: Option<&'a Butterfly<'a>>,
}

impl TrianglePart {
    /// Refills this part with base triangle `t`'s; `local` is scratch.
    fn fill(&mut self, inputs: &PartInputs, t: usize, tree: &Tree, local: &mut Local) {
        let PartInputs { edges, points, settings, .. } = *inputs;
        let mut memo = Memo::default();
        // Room for every vertex at once: growing the map rehashes it, and
        // rayon makes a new `Local` for each task it splits off.
        let on_sides: usize = edges.sides[t].iter().map(|s| points.get(s.id()).len()).sum();
        local.reset(3 + on_sides + tree.interior.len());
        for (k, &key) in lattice::CORNERS.iter().enumerate() {
            local.add(key, corner_vertex(inputs, t, k));
        }
        for k in 0..3 {
            let side = edges.sides[t][k];
            for (i, &c) in points.get(side.id()).iter().enumerate() {
                local.add(lattice::on_side(k, side_distance(side, c)), side_vertex(inputs, t, k, i));
            }
        }
        let first_interior = local.verts.len();
        let patch = pn_patch(inputs, t, &local.verts);
        let lanes = splits_in_lanes(inputs, patch.as_ref());
        let mut l = 0;
        while l < tree.interior.len() {
            let n = if lanes { independent_run(&tree.interior[l..]) } else { 1 };
            if n == 1 {
                let [m, a, b] = tree.interior[l];
                let parents = [local.get(a), local.get(b)];
                let frame = interior_frame(inputs, t, m, parents, patch.as_ref(), &mut memo);
                local.add(m, interior_vertex(inputs, t, l, parents.map(|p| p.uv), frame));
            } else {
                add_four(inputs, t, &tree.interior[l..l + n], l, local);
            }
            l += n;
        }
        self.triangles.clear();
        let marks = tree.drawn.then_some(&tree.tested[..]);
        triangulate_leaves(&tree.leaves, marks, local, settings.repair, &mut self.triangles);
        self.keep_vertices(&mut local.verts, first_interior);
    }

    fn interior(&self) -> &[Vertex] {
        &self.verts[self.first_interior..]
    }

    /// Keeps `verts`' interior vertices: a long list by taking it whole
    /// (swapping its buffer for this part's old one), a short one by
    /// copying. Swapped, the scratch buffer of the next triangle is the old
    /// buffer of some part, cold in the cache: a million base triangles
    /// at level 0 made subdivision 0.69-0.71 -> 0.79-0.83 s (`--threads 1`)
    /// before short lists were copied again.
    fn keep_vertices(&mut self, verts: &mut Vec<Vertex>, first_interior: usize) {
        if verts.len() - first_interior >= SWAP_MIN_VERTICES {
            std::mem::swap(&mut self.verts, verts);
            self.first_interior = first_interior;
        } else {
            self.verts.clear();
            self.verts.extend_from_slice(&verts[first_interior..]);
            self.first_interior = 0;
        }
    }
}

/// Whether [`interior_frame`] is the midpoint rule's `split` (no PN patch,
/// no Butterfly stencil), which [`midpoint::split4`] makes four at a time
/// with the same bits.
fn splits_in_lanes(inputs: &PartInputs, patch: Option<&midpoint::PnPatch>) -> bool {
    patch.is_none() && inputs.butterfly.is_none()
}

/// How many of `interior`'s first vertices (at most four) can be made at
/// once: none of them is a parent of another.
fn independent_run(interior: &[[Key; 3]]) -> usize {
    let mut n = 1;
    while n < interior.len().min(4) {
        let [_, a, b] = interior[n];
        if interior[..n].iter().any(|e| e[0] == a || e[0] == b) {
            break;
        }
        n += 1;
    }
    n
}

/// `group`'s two to four interior vertices (the `l`-th on), none a parent
/// of another, made in the lanes of [`midpoint::split4`] (a short group's
/// last lanes repeat its first vertex and are dropped) and added in order:
/// the vertices [`interior_frame`] makes one by one, with the same bits.
/// Adaptive trees make their vertices mostly in twos and threes, the
/// midpoints of one split, hence the padding; one by one, each vertex's
/// Hermite chain of divisions and square roots barely overlapped the next
/// (error peer job, subdivide on 1 thread, interleaved: medians 162 -> 124
/// ms over 7 runs in a busy spell and 135 -> 126 ms over 11 later, fastest
/// 140 -> 118 and 124 -> 120 ms). Batches of four only, unpadded, had
/// gained nothing (the third session).
fn add_four(inputs: &PartInputs, t: usize, group: &[[Key; 3]], l: usize, local: &mut Local) {
    let parents: [[Vertex; 2]; 4] = std::array::from_fn(|i| {
        let [_, a, b] = group[if i < group.len() { i } else { 0 }];
        [local.get(a), local.get(b)]
    });
    let end = |k: usize| [0, 1, 2, 3].map(|i| &parents[i][k].frame);
    let frames = midpoint::split4(inputs.settings.midpoint, end(0), end(1));
    for (i, &[m, _, _]) in group.iter().enumerate() {
        let [a, b] = parents[i];
        local.add(m, interior_vertex(inputs, t, l + i, [a.uv, b.uv], frames[i]));
    }
}

/// Base triangle `t`'s vertices drawn from a shared tree's `plan`
/// into `verts` (by their number in the plan); returns where its
/// interior vertices start. The same vertices, made in the same order
/// by the same operations, as [`TrianglePart::fill`] makes of the tree.
fn planned_vertices(inputs: &PartInputs, t: usize, plan: &Plan, verts: &mut Vec<Vertex>) -> usize {
    let mut memo = Memo::default();
    verts.clear();
    verts.extend((0..3).map(|k| corner_vertex(inputs, t, k)));
    let n = plan.side_points.len();
    for k in 0..3 {
        // The plan numbers a side's points from the side's first
        // corner; the edge lists them from its `lo` end.
        let forward = inputs.edges.sides[t][k].forward();
        verts.extend((0..n).map(|j| side_vertex(inputs, t, k, if forward { j } else { n - 1 - j })));
    }
    let first_interior = verts.len();
    let patch = pn_patch(inputs, t, verts);
    if splits_in_lanes(inputs, patch.as_ref()) {
        // Four at a time, in the plan's schedule, each into its place.
        verts.resize(first_interior + plan.interior.len(), verts[0]);
        for group in &plan.schedule {
            let parents = group.map(|l| plan.interior[l as usize].1);
            let end = |k: usize| parents.map(|p| &verts[p[k] as usize].frame);
            let frames = midpoint::split4(inputs.settings.midpoint, end(0), end(1));
            // By index: zipping the arrays by value copied them through
            // `memcpy` calls (1.5% of the instructions at level 5).
            for i in 0..4 {
                let (l, [a, b]) = (group[i] as usize, parents[i]);
                let uvs = [verts[a as usize].uv, verts[b as usize].uv];
                verts[first_interior + l] = interior_vertex(inputs, t, l, uvs, frames[i]);
            }
        }
    } else {
        for (l, &(m, [a, b])) in plan.interior.iter().enumerate() {
            let parents = [verts[a as usize], verts[b as usize]];
            let frame = interior_frame(inputs, t, m, parents, patch.as_ref(), &mut memo);
            verts.push(interior_vertex(inputs, t, l, parents.map(|p| p.uv), frame));
        }
    }
    first_interior
}

/// Base triangle `t`'s corner `k` as a vertex.
fn corner_vertex(inputs: &PartInputs, t: usize, k: usize) -> Vertex {
    let PartInputs { mesh, base, .. } = *inputs;
    let c = mesh.corners(t)[k];
    let frame = Frame { position: mesh.positions[c.position as usize], normal: mesh.normals[c.normal as usize] };
    Vertex { id: base.corner_vertex[t][k], frame, uv: mesh.uvs[c.uv as usize] }
}

/// The `i`-th vertex of the edge on base triangle `t`'s side `k` (in the
/// edge's order), with the UV and normal of the triangle's side of it.
fn side_vertex(inputs: &PartInputs, t: usize, k: usize, i: usize) -> Vertex {
    let PartInputs { edges, edge_verts, layout, .. } = *inputs;
    let e = edges.sides[t][k].id();
    let (uv_classes, normal_classes) = (edges.uv_classes[e], edges.normal_classes[e]);
    let (uc, nc) = (edges.uv_class[t][k], edges.normal_class[t][k]);
    let i32 = i as u32;
    let pairs = &layout.pairs;
    let id = layout.edge_vertex[e] + i32 * pairs.count(e) + pairs.side[t][k];
    let ev = edge_verts;
    let (p, u, n) = (
        ev.position_first[e] + i32,
        ev.uv_first[e] + i32 * uv_classes + uc,
        ev.normal_first[e] + i32 * normal_classes + nc,
    );
    let frame = Frame { position: ev.positions[p as usize], normal: ev.normals[n as usize] };
    Vertex { id, frame, uv: ev.uvs[u as usize] }
}

/// PN triangles' patch of base triangle `t`, whose corners are the first
/// three of `verts`; `None` under the other rules.
fn pn_patch(inputs: &PartInputs, t: usize, verts: &[Vertex]) -> Option<midpoint::PnPatch> {
    (inputs.settings.midpoint == MidpointRule::Pn).then(|| {
        let smooth = inputs.edges.sides[t].map(|s| inputs.edges.kinds[s.id()] == EdgeKind::Smooth);
        midpoint::PnPatch::new(std::array::from_fn(|k| verts[k].frame), smooth)
    })
}

/// Base triangle `t`'s `l`-th interior vertex, at `frame`
/// ([`interior_frame`]) and the mean of its parents' `uvs`.
fn interior_vertex(inputs: &PartInputs, t: usize, l: usize, uvs: [Vec2; 2], frame: Frame) -> Vertex {
    let id = inputs.layout.tri_vertex[t] + l as u32;
    Vertex { id, frame, uv: (uvs[0] + uvs[1]) * 0.5 }
}

/// The position and normal of base triangle `t`'s interior vertex of key
/// `m`, splitting the edge between `parents`, under the midpoint rule.
fn interior_frame(
    inputs: &PartInputs,
    t: usize,
    m: Key,
    parents: [Vertex; 2],
    patch: Option<&midpoint::PnPatch>,
    memo: &mut Memo,
) -> Frame {
    let [va, vb] = parents;
    match (patch, inputs.butterfly) {
        (Some(patch), _) => patch.eval(lattice::weights(m)),
        (None, Some(bf)) => {
            Frame { position: bf.position(memo, t, m), normal: midpoint::mean_normal(va.frame.normal, vb.frame.normal) }
        }
        (None, None) => midpoint::split(inputs.settings.midpoint, true, va.frame, vb.frame),
    }
}

/// A shared tree drawn by number: a base triangle's vertices are numbered
/// its corners 0, 1, 2, then each side's points from the side's first
/// corner (side `k`'s `j`-th is `3 + k n + j`, `n` points a side), then the
/// interior vertices in creation order.
///
/// Invariants: every side holds the same points, a set the same from
/// either end, so that every edge holds them whichever way its faces run;
/// every leaf's sides hold no vertex but their ends, so each leaf is drawn
/// as the repair draws it, whatever the triangle's shape.
struct Plan {
    /// Each side's points, distances from its first corner, sorted.
    side_points: Vec<u32>,
    /// Per interior vertex, its key and its parents' numbers.
    interior: Vec<(Key, [u32; 2])>,
    /// The interior vertices (by index in `interior`) four at a time, in
    /// an order that makes every vertex's parents before it: by depth
    /// (parents' depth plus one), each depth's in creation order, its last
    /// group filled up by repeating its first (made twice, the same).
    schedule: Vec<[u32; 4]>,
    /// The triangles, as vertex numbers.
    triangles: Vec<[u32; 3]>,
}

impl Plan {
    /// `tree`'s plan under `repair`; `None` where it breaks the invariants.
    fn new(tree: &Tree, repair: Repair) -> Option<Plan> {
        let [a, b, c] = tree.side_points.each_ref().map(|s| {
            let mut s = s.clone();
            s.sort_unstable();
            s.dedup();
            s
        });
        let mirrored = a.iter().rev().map(|&s| lattice::N - s);
        if a != b || a != c || !mirrored.eq(a.iter().copied()) {
            return None;
        }
        let side_points = a;
        let n = side_points.len();
        let mut number = KeyMap::default();
        number.reset(3 + 3 * n + tree.interior.len());
        for (k, &key) in lattice::CORNERS.iter().enumerate() {
            number.insert(key, k as u32);
        }
        for k in 0..3 {
            for (j, &s) in side_points.iter().enumerate() {
                number.insert(lattice::on_side(k, s), (3 + k * n + j) as u32);
            }
        }
        let first_interior = 3 + 3 * n;
        for (l, v) in tree.interior.iter().enumerate() {
            number.insert(v[0], (first_interior + l) as u32);
        }
        let interior = tree
            .interior
            .iter()
            .map(|&[m, a, b]| Some((m, [number.get(a)?, number.get(b)?])))
            .collect::<Option<Vec<_>>>()?;
        let schedule = schedule(&interior, first_interior);
        let (mut chains, mut keys) = (Chains::default(), Vec::new());
        let has = |m: Key| number.contains(m);
        // Bare sides: the repair does not look at the triangle's shape.
        let flat = repair::Flat::new([Vec3::ZERO, Vec3::X, Vec3::Y]);
        let mut triangles = Vec::with_capacity(tree.leaves.len());
        for leaf in &tree.leaves {
            chains.find(leaf, &has);
            if chains.sides().iter().any(|c| c.len() != 2) {
                return None;
            }
            keys.clear();
            chains.repair(&flat, repair, &mut keys);
            triangles.extend(keys.iter().map(|tri| tri.map(|k| number.get(k).expect("a leaf's corners are vertices"))));
        }
        Some(Plan { side_points, interior, schedule, triangles })
    }
}

/// [`Plan::schedule`] of `interior` vertices, numbered from `first`.
fn schedule(interior: &[(Key, [u32; 2])], first: usize) -> Vec<[u32; 4]> {
    let mut depth = vec![0u32; first + interior.len()];
    let mut by_depth: Vec<Vec<u32>> = Vec::new();
    for (l, &(_, [a, b])) in interior.iter().enumerate() {
        let d = depth[a as usize].max(depth[b as usize]) + 1;
        depth[first + l] = d;
        by_depth.resize_with(by_depth.len().max(d as usize), Vec::new);
        by_depth[d as usize - 1].push(l as u32);
    }
    let groups = by_depth.iter().flat_map(|level| level.chunks(4));
    groups.map(|g| std::array::from_fn(|i| g.get(i).copied().unwrap_or(g[0]))).collect()
}

/// The vertices one base triangle knows, found by lattice key.
#[derive(Default)]
struct Local {
    index: KeyMap,
    verts: Vec<Vertex>,
}

impl Local {
    fn add(&mut self, key: Key, v: Vertex) {
        self.index.insert(key, self.verts.len() as u32);
        self.verts.push(v);
    }

    fn get(&self, key: Key) -> Vertex {
        self.verts[self.index.get(key).expect("a leaf's corners are vertices") as usize]
    }

    /// Forgets the last base triangle's, with room for `n` vertices.
    fn reset(&mut self, n: usize) {
        self.index.reset(n);
        self.verts.clear();
        self.verts.reserve(n);
    }
}

/// Every leaf triangulated over the vertices on its sides: found from the
/// repair check's `marks` ([`Tree::drawn`]) where they tell them, else by
/// looking its sides' points up. The marks tell all but a few in a
/// thousand leaves (those with a side holding more than its midpoint), and
/// their look-ups were 2.6% of the error peer job's instructions
/// (callgrind `--threads 1` 5.553 -> 5.411 G, the same bytes).
fn triangulate_leaves(
    leaves: &[[Key; 3]],
    marks: Option<&[u8]>,
    local: &Local,
    repair: Repair,
    out: &mut Vec<[u32; 3]>,
) {
    let mut keys: Vec<[Key; 3]> = Vec::new();
    let mut chains = Chains::default();
    let flat = repair::Flat::new(std::array::from_fn(|k| local.verts[k].frame.position));
    let has = |m: Key| local.index.contains(m);
    for (l, leaf) in leaves.iter().enumerate() {
        // A mark's bits are the sides holding their midpoint alone.
        let mark = marks.map(|m| m[l]).filter(|&m| m & LONG == 0);
        if mark.map_or_else(|| bare(leaf, &has), |m| m == 0) {
            out.push(leaf.map(|k| local.get(k).id));
            continue;
        }
        keys.clear();
        match mark {
            Some(sides) => {
                chains.with_midpoints(leaf, sides);
                chains.repair(&flat, repair, &mut keys);
            }
            None => repair_leaf(leaf, &has, &flat, repair, &mut chains, &mut keys),
        }
        out.extend(keys.iter().map(|t| t.map(|k| local.get(k).id)));
    }
}

/// Reusable side chains of one leaf.
#[derive(Default)]
pub(crate) struct Chains([Vec<Key>; 3]);

impl Chains {
    /// The chains of the last leaf repaired, side `k` from corner `k`.
    pub(crate) fn sides(&self) -> &[Vec<Key>; 3] {
        &self.0
    }
}

/// The triangles of one leaf (as keys): its side chains found through
/// `has`, then the repair. Balanced repair chooses diagonals on the flat
/// base triangle `flat`, so the choice does not depend on the midpoint
/// rule and can be checked before any vertex is placed.
pub(crate) fn repair_leaf(
    leaf: &[Key; 3],
    has: &impl Fn(Key) -> bool,
    flat: &repair::Flat,
    repair: Repair,
    chains: &mut Chains,
    out: &mut Vec<[Key; 3]>,
) {
    chains.find(leaf, has);
    chains.repair(flat, repair, out);
}

impl Chains {
    /// The vertices on each side of `leaf`, found through `has`.
    pub(crate) fn find(&mut self, leaf: &[Key; 3], has: &impl Fn(Key) -> bool) {
        for (k, chain) in self.0.iter_mut().enumerate() {
            chain.clear();
            side_chain(leaf[k], leaf[(k + 1) % 3], has, chain);
        }
    }

    /// The chains of `leaf` whose sides flagged in `sides` (bit `k` for
    /// side `k`) hold their midpoint and nothing more, the others nothing.
    fn with_midpoints(&mut self, leaf: &[Key; 3], sides: u8) {
        for (k, chain) in self.0.iter_mut().enumerate() {
            let (a, b) = (leaf[k], leaf[(k + 1) % 3]);
            chain.clear();
            chain.push(a);
            if sides & (1 << k) != 0 {
                chain.push(lattice::midpoint(a, b).expect("a marked side has a midpoint"));
            }
            chain.push(b);
        }
    }

    /// The triangles (as keys) of the leaf whose chains these are.
    pub(crate) fn repair(&self, flat: &repair::Flat, repair: Repair, out: &mut Vec<[Key; 3]>) {
        let sides = [&self.0[0][..], &self.0[1], &self.0[2]];
        match repair {
            Repair::Balanced => repair::triangulate_balanced(sides, flat, out),
            Repair::Seed => repair::triangulate(sides, out),
        }
    }
}

/// Whether no side of `leaf` holds a vertex but its ends (most leaves'
/// sides): then its chains would be its sides' ends alone, and the repair
/// draws the leaf itself. Found by one look-up a side, without making the
/// chains: finding the chains of every leaf, in the repair check, the
/// count and here, was 4% of the error mode's instructions and 11% of the
/// budget mode's samples on the Blender peer job. With this, callgrind
/// `--threads 1`: error mode 7.71 -> 7.40 G, budget 13.99 -> 13.28 G;
/// subdivide 0.161 -> 0.150 s (error mode) and 0.178 -> 0.145 s
/// (derivative mode), 2 threads, medians of 5-7 interleaved runs.
#[inline]
pub(crate) fn bare(leaf: &[Key; 3], has: &impl Fn(Key) -> bool) -> bool {
    (0..3).all(|k| lattice::midpoint(leaf[k], leaf[(k + 1) % 3]).is_none_or(|m| !has(m)))
}

/// The vertices on the segment `a`-`b`, ends included, in order; `has`
/// says whether a key is a vertex. Vertices on a lattice segment are found
/// by halving, since all splits are dyadic.
fn side_chain(a: Key, b: Key, has: &impl Fn(Key) -> bool, out: &mut Vec<Key>) {
    fn inner(a: Key, b: Key, has: &impl Fn(Key) -> bool, out: &mut Vec<Key>) {
        if let Some(m) = lattice::midpoint(a, b).filter(|&m| has(m)) {
            inner(a, m, has, out);
            out.push(m);
            inner(m, b, has, out);
        }
    }
    out.push(a);
    inner(a, b, has, out);
    out.push(b);
}

/// The output being concatenated: base, edge and interior vertices, then
/// each round's triangles, in base-triangle order.
struct Assembly {
    positions: Vec<Vec3>,
    uvs: Vec<Vec2>,
    normals: Vec<Vec3>,
    /// [`Refined::uv_first`] and [`Refined::normal_first`]: the base and
    /// edge positions' (interior vertices need none).
    uv_first: Vec<u32>,
    normal_first: Vec<u32>,
    /// The base and edge vertices; the interior ones follow by rule
    /// ([`Refined::vertex_table`]).
    vertices: Vec<Corner>,
    /// The first interior vertex's position and slots ([`Layout`]).
    interior_first: Corner,
    triangles: Vec<[u32; 3]>,
    triangle_first: Vec<u32>,
}

/// Appends `n` positions of `slots` slots each to a `first` array.
fn extend_first(first: &mut Vec<u32>, slots: u32, n: usize) {
    let last = *first.last().expect("a first array starts with 0");
    first.extend((1..=n as u32).map(|i| last + i * slots));
}

impl Assembly {
    /// Base and edge vertices, with room for every interior vertex (their
    /// count is known) and for one triangle per leaf (a lower bound).
    fn new(
        mesh: &Mesh,
        edges: &EdgeTable,
        base: &BaseSlots,
        edge_verts: &EdgeVertices,
        layout: &Layout,
        forest: &Forest,
    ) -> Self {
        let interior: usize = (0..forest.len()).map(|t| forest.interior(t)).sum();
        let leaves = forest.all_leaves();
        let edge = edge_verts.positions.len();
        let mut out = Assembly {
            positions: Vec::with_capacity(mesh.positions.len() + edge + interior),
            uvs: Vec::with_capacity(base.uvs.len() + edge_verts.uvs.len() + interior),
            normals: Vec::with_capacity(base.normals.len() + edge_verts.normals.len() + interior),
            uv_first: Vec::with_capacity(mesh.positions.len() + edge + 1),
            normal_first: Vec::with_capacity(mesh.positions.len() + edge + 1),
            vertices: layout.listed_vertices(base, edges, edge_verts),
            interior_first: layout.interior_first,
            triangles: Vec::with_capacity(leaves),
            triangle_first: Vec::with_capacity(forest.len() + 1),
        };
        out.triangle_first.push(0);
        out.positions.extend_from_slice(&mesh.positions);
        out.uvs.extend_from_slice(&base.uvs);
        out.normals.extend_from_slice(&base.normals);
        out.uv_first.extend_from_slice(&base.uv_first);
        out.normal_first.extend_from_slice(&base.normal_first);
        out.positions.extend_from_slice(&edge_verts.positions);
        out.uvs.extend_from_slice(&edge_verts.uvs);
        out.normals.extend_from_slice(&edge_verts.normals);
        for e in 0..edges.len() {
            extend_first(&mut out.uv_first, edges.uv_classes[e], edge_verts.count(e));
            extend_first(&mut out.normal_first, edges.normal_classes[e], edge_verts.count(e));
        }
        out
    }

    /// One round's parts, in base-triangle order.
    fn append(&mut self, parts: &[TrianglePart]) {
        let triangles: usize = parts.iter().map(|p| p.triangles.len()).sum();
        let interior: usize = parts.iter().map(|p| p.interior().len()).sum();
        crate::memory::reserve_populated(&mut self.triangles, triangles);
        crate::memory::reserve_populated(&mut self.positions, interior);
        crate::memory::reserve_populated(&mut self.uvs, interior);
        crate::memory::reserve_populated(&mut self.normals, interior);
        for part in parts {
            for v in part.interior() {
                self.positions.push(v.frame.position);
                self.uvs.push(v.uv);
                self.normals.push(v.frame.normal);
            }
            self.triangles.extend_from_slice(&part.triangles);
            self.triangle_first.push(self.triangles.len() as u32);
        }
    }

    /// Every base triangle's vertices and triangles from a shared `plan`,
    /// written in parallel straight into their places: every triangle
    /// makes the plan's counts, so where each one's go is known before any
    /// is made. Nothing is kept and copied, as the rounds of per-triangle
    /// trees are ([`Assembly::append`]), and the output's fresh pages are
    /// backed by both threads rather than by the append's one.
    fn draw_shared(
        &mut self,
        inputs: &PartInputs,
        plan: &Plan,
        count: usize,
        progress: &dyn crate::progress::Progress,
    ) -> Result<()> {
        let (per_triangle, per_interior) = (plan.triangles.len(), plan.interior.len());
        let triangles = count * per_triangle;
        let max = inputs.settings.max_triangles;
        if (self.triangles.len() + triangles) as u64 > max {
            return Err(Error::TooManyTriangles { limit: max });
        }
        let interior = count * per_interior;
        crate::memory::reserve_populated_in_parallel(&mut self.triangles, triangles);
        crate::memory::reserve_populated_in_parallel(&mut self.positions, interior);
        crate::memory::reserve_populated_in_parallel(&mut self.uvs, interior);
        crate::memory::reserve_populated_in_parallel(&mut self.normals, interior);
        let first_triangle = *self.triangle_first.last().expect("triangle_first starts with 0");
        self.triangle_first.extend((1..=count).map(|t| first_triangle + (t * per_triangle) as u32));
        // Written in place, not first filled with zeros and then written
        // (the zeros' pass over the ~200 MB of level 6 took ~10 ms of the
        // stage's ~0.19 s).
        let out = Drawn {
            triangles: ids_of(&mut self.triangles.spare_capacity_mut()[..triangles]),
            positions: &mut self.positions.spare_capacity_mut()[..interior],
            uvs: &mut self.uvs.spare_capacity_mut()[..interior],
            normals: &mut self.normals.spare_capacity_mut()[..interior],
        };
        draw_planned(inputs, plan, 0..count, out, progress);
        // SAFETY: `draw_planned` has written every element of the four
        // ranges: each base triangle writes its `per_triangle` triangles
        // and `per_interior` vertices, or panics (and these lengths are
        // never set).
        unsafe {
            self.triangles.set_len(self.triangles.len() + triangles);
            self.positions.set_len(self.positions.len() + interior);
            self.uvs.set_len(self.uvs.len() + interior);
            self.normals.set_len(self.normals.len() + interior);
        }
        Ok(())
    }

    fn finish(self) -> Refined {
        Refined {
            vertices: self.vertices,
            interior_first: self.interior_first,
            positions: self.positions,
            uvs: self.uvs,
            uv_first: self.uv_first,
            normals: self.normals,
            normal_first: self.normal_first,
            triangles: self.triangles,
            triangle_first: self.triangle_first,
        }
    }
}

/// Uninitialised triangles as their uninitialised vertex ids.
fn ids_of(triangles: &mut [std::mem::MaybeUninit<[u32; 3]>]) -> &mut [[std::mem::MaybeUninit<u32>; 3]] {
    // SAFETY: `MaybeUninit<T>` has `T`'s size and alignment, so
    // `MaybeUninit<[u32; 3]>` and `[MaybeUninit<u32>; 3]` have the same
    // layout (the standard library's unstable `MaybeUninit::transpose` is
    // this cast), and neither type asks anything of its bytes.
    unsafe { std::slice::from_raw_parts_mut(triangles.as_mut_ptr().cast(), triangles.len()) }
}

/// The room a range of base triangles draws from a shared plan into:
/// their triangles and their interior vertices' positions, UVs and
/// normals, in base-triangle order, not yet written.
struct Drawn<'a> {
    triangles: &'a mut [[std::mem::MaybeUninit<u32>; 3]],
    positions: &'a mut [std::mem::MaybeUninit<Vec3>],
    uvs: &'a mut [std::mem::MaybeUninit<Vec2>],
    normals: &'a mut [std::mem::MaybeUninit<Vec3>],
}

impl<'a> Drawn<'a> {
    /// The first `n` base triangles' output, and the rest's.
    fn split(self, n: usize, plan: &Plan) -> (Drawn<'a>, Drawn<'a>) {
        let (t, v) = (n * plan.triangles.len(), n * plan.interior.len());
        let (ta, tb) = self.triangles.split_at_mut(t);
        let (pa, pb) = self.positions.split_at_mut(v);
        let (ua, ub) = self.uvs.split_at_mut(v);
        let (na, nb) = self.normals.split_at_mut(v);
        (
            Drawn { triangles: ta, positions: pa, uvs: ua, normals: na },
            Drawn { triangles: tb, positions: pb, uvs: ub, normals: nb },
        )
    }
}

/// The leaves one task draws from a shared plan, at most: a range of base
/// triangles is halved until it holds one triangle or no more leaves.
const DRAW_LEAVES: usize = 1 << 12;

/// Base triangles `range` drawn from `plan` into `out`, halving the range
/// between the threads; every element of `out` is written.
fn draw_planned(
    inputs: &PartInputs,
    plan: &Plan,
    range: std::ops::Range<usize>,
    out: Drawn,
    progress: &dyn crate::progress::Progress,
) {
    if range.len() > 1 && range.len() * plan.triangles.len() > DRAW_LEAVES {
        let half = range.len() / 2;
        let (a, b) = out.split(half, plan);
        let mid = range.start + half;
        rayon::join(
            || draw_planned(inputs, plan, range.start..mid, a, progress),
            || draw_planned(inputs, plan, mid..range.end, b, progress),
        );
        return;
    }
    let (per_triangle, per_interior) = (plan.triangles.len(), plan.interior.len());
    let (mut verts, mut ids) = (Vec::new(), Vec::new());
    for (i, t) in range.enumerate() {
        let first_interior = planned_vertices(inputs, t, plan, &mut verts);
        // The ids apart, for the triangles' three look-ups each: a
        // level-6 triangle's vertices are 94 KB, their ids 9 KB, which
        // stay in the L1 cache (callgrind `--threads 1`, Suzanne uniform
        // level 5: 521.8 -> 514.2 M instructions; level 6 subdivide on 1
        // thread, 9 interleaved runs in a busy spell: 171 -> 164 ms).
        ids.clear();
        ids.extend(verts.iter().map(|v| v.id));
        let at = i * per_interior..(i + 1) * per_interior;
        let interior = &verts[first_interior..];
        assert_eq!(interior.len(), per_interior, "a plan's triangle makes its interior vertices");
        for (((v, p), uv), n) in
            interior.iter().zip(&mut out.positions[at.clone()]).zip(&mut out.uvs[at.clone()]).zip(&mut out.normals[at])
        {
            p.write(v.frame.position);
            uv.write(v.uv);
            n.write(v.frame.normal);
        }
        let triangles = &mut out.triangles[i * per_triangle..(i + 1) * per_triangle];
        // Corner by corner: a whole triangle's write was put together on
        // the stack and copied 16 bytes at a time, loads the 12-byte
        // stores could not forward to (a quarter of the function's CPU
        // samples).
        for (o, tri) in triangles.iter_mut().zip(&plan.triangles) {
            for (o, &v) in o.iter_mut().zip(tri) {
                o.write(ids[v as usize]);
            }
        }
        progress.advance(1);
    }
}

#[cfg(test)]
mod tests {
    use glam::{Vec2, Vec3};

    use super::{count_triangles, subdivide, EdgeTable, MidpointRule, Settings};
    use crate::check;
    use crate::height_map::{HeightMap, Wrap};
    use crate::mesh::{Corner, Mesh};
    use crate::{displace, Crease, Options, Refine, Repair};

    /// A 64x64 map with one sharp bump in the cell around (0.2, 0.2).
    fn bump_map() -> HeightMap {
        let texels = (0..64 * 64)
            .map(|k| {
                let (i, j) = ((k % 64) as f32, (k / 64) as f32);
                let d2 = (i - 12.8).powi(2) + (j - 12.8).powi(2);
                0.5 + 0.5 * (-d2 / 8.0).exp()
            })
            .collect();
        HeightMap::new(64, 64, texels, Wrap::Clamp).unwrap()
    }

    /// A regular tetrahedron with flat normals (every edge a crease) and a
    /// UV island per face (every edge a seam); face 0's island holds the bump.
    fn tetrahedron() -> Mesh {
        let positions = vec![
            Vec3::new(1.0, 1.0, 1.0),
            Vec3::new(1.0, -1.0, -1.0),
            Vec3::new(-1.0, 1.0, -1.0),
            Vec3::new(-1.0, -1.0, 1.0),
        ];
        let faces = [[0u32, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]];
        let island = [Vec2::new(0.0, 0.0), Vec2::new(0.45, 0.0), Vec2::new(0.0, 0.45)];
        let offsets = [Vec2::ZERO, Vec2::new(0.5, 0.0), Vec2::new(0.0, 0.5), Vec2::new(0.5, 0.5)];
        let mut mesh = Mesh { positions, ..Mesh::default() };
        let mut triangles = Vec::new();
        for (f, face) in faces.iter().enumerate() {
            let [a, b, c] = face.map(|p| mesh.positions[p as usize]);
            mesh.normals.push((b - a).cross(c - a).normalize());
            let uv0 = mesh.uvs.len() as u32;
            mesh.uvs.extend(island.iter().map(|&t| t + offsets[f]));
            triangles.push(std::array::from_fn(|k| Corner::new(face[k], uv0 + k as u32, f as u32)));
        }
        mesh.with_corners(&triangles)
    }

    fn position_triangles(mesh: &Mesh) -> Vec<[u32; 3]> {
        mesh.corner_triangles().map(|t| t.map(|c| c.position)).collect()
    }

    /// Every refinement mode with every repair.
    fn variants() -> Vec<Options> {
        let mut out = Vec::new();
        for (refine, tolerance) in [(Refine::Derivative, 0.05), (Refine::Error, 0.002)] {
            for repair in [Repair::Balanced, Repair::Seed] {
                out.push(Options { strength: 0.3, refine, tolerance: Some(tolerance), repair, ..Options::default() });
            }
        }
        out
    }

    /// The tetrahedron with face 0 refined over the bump (derivative
    /// mode), its neighbours not: its edge table and trees.
    fn one_face_refined() -> (Mesh, EdgeTable, Vec<crate::refine::Tree>) {
        let (mesh, map) = (tetrahedron(), bump_map());
        let der = crate::derivative::DerivativeMap::new(&map, 1.0);
        let test = crate::refine::SplitTest::new(&der, 0.5, 1.0 / 64.0, 6);
        let trees = crate::refine::refine(&mesh, &crate::refine::Criterion::Derivative(test), u64::MAX).unwrap();
        let edges = EdgeTable::new(&mesh);
        (mesh, edges, trees)
    }

    #[test]
    fn the_count_is_the_triangles_subdivision_makes() {
        // Face 0 refined over the bump, its neighbours not: leaves with
        // vertices on their sides (drawn by the repair) beside bare ones.
        let (mesh, edges, trees) = one_face_refined();
        let (count, leaves) = (count_triangles(&edges, &trees), trees.iter().map(|t| t.leaves.len()).sum::<usize>());
        assert!(count > leaves as u64, "{count} triangles of {leaves} leaves: none repaired");
        for repair in [Repair::Balanced, Repair::Seed] {
            let settings = Settings { repair, max_triangles: u64::MAX, ..Settings::default() };
            let out = subdivide(&mesh, &edges, trees.clone(), &settings).unwrap();
            assert_eq!(out.triangles.len() as u64, count, "{repair:?}");
        }
    }

    #[test]
    fn every_corner_uses_its_positions_slots_and_the_slots_tile_the_arrays() {
        // Seams and creases on every edge of the tetrahedron; refined per
        // triangle (face 0 over the bump) and from a shared tree.
        let (mesh, edges, trees) = one_face_refined();
        let settings = Settings { max_triangles: u64::MAX, ..Settings::default() };
        let tree = crate::refine::uniform_tree(3, mesh.triangles.len(), u64::MAX).unwrap();
        let shared = super::subdivide_shared_with(&mesh, &edges, tree, &settings, &crate::progress::Silent).unwrap();
        for out in [subdivide(&mesh, &edges, trees, &settings).unwrap(), shared] {
            for c in out.corner_triangles().flatten() {
                assert!(out.uv_slots(c.position as usize).contains(&(c.uv as usize)), "{c:?}");
                assert!(out.normal_slots(c.position as usize).contains(&(c.normal as usize)), "{c:?}");
            }
            let (mut uv, mut normal) = (0, 0);
            for p in 0..out.positions.len() {
                let (u, n) = (out.uv_slots(p), out.normal_slots(p));
                assert_eq!((u.start, n.start), (uv, normal), "position {p}");
                (uv, normal) = (u.end, n.end);
            }
            assert_eq!((uv, normal), (out.uvs.len(), out.normals.len()));
            assert!(out.uv_first.len() < out.positions.len(), "interior vertices listed");
        }
    }

    #[test]
    fn the_vertices_are_the_distinct_corners_and_every_one_is_used() {
        // Every edge of the tetrahedron is a UV seam and a crease at once:
        // two classes of each, of which only two pairs are used (a point
        // is two vertices, not four). Per triangle and from a shared tree,
        // with each midpoint rule's way of making the vertices.
        let (mesh, edges, trees) = one_face_refined();
        for midpoint in [MidpointRule::Hermite, MidpointRule::Pn, MidpointRule::Butterfly] {
            let settings = Settings { midpoint, max_triangles: u64::MAX, ..Settings::default() };
            let tree = crate::refine::uniform_tree(3, mesh.triangles.len(), u64::MAX).unwrap();
            let shared = super::subdivide_shared_with(&mesh, &edges, tree, &settings, &crate::progress::Silent);
            for mut out in [subdivide(&mesh, &edges, trees.clone(), &settings).unwrap(), shared.unwrap()] {
                let listed = out.vertices.len();
                let table: Vec<Corner> = (0..listed + 10).map(|v| out.vertex_table().get(v as u32)).collect();
                let all = out.take_all_vertices();
                assert_eq!(all.listed.len(), listed, "the listed vertices are taken");
                out.vertices = all.iter().collect();
                assert_eq!(&out.vertices[..listed + 10], &table[..], "the rule is the list");
                let mut used = vec![false; out.vertices.len()];
                out.triangles.iter().flatten().for_each(|&v| used[v as usize] = true);
                assert!(used.iter().all(|u| *u), "{midpoint:?}: a vertex no triangle uses");
                let distinct: std::collections::HashSet<_> = out.vertices.iter().collect();
                assert_eq!(distinct.len(), out.vertices.len(), "{midpoint:?}: two equal vertices");
                // The shared edges' points: two vertices each at seams.
                let on_edges = out.vertices.iter().filter(|c| {
                    let p = c.position as usize;
                    p >= mesh.positions.len() && p < out.uv_first.len() - 1
                });
                let edge_positions = out.uv_first.len() - 1 - mesh.positions.len();
                assert_eq!(on_edges.count(), 2 * edge_positions, "{midpoint:?}");
            }
        }
    }

    #[test]
    fn seams_and_creases_stay_watertight_when_one_side_refines() {
        for (crease, base) in
            [Crease::Average, Crease::None].into_iter().flat_map(|c| variants().into_iter().map(move |v| (c, v)))
        {
            let options = Options { crease, ..base };
            let out = displace(&tetrahedron(), &bump_map(), &options).unwrap();
            let report = check::check(&out.mesh.positions, &position_triangles(&out.mesh));
            assert!(report.watertight(), "{options:?}: {report:?}");
            assert_eq!(report.degenerate_triangles, 0);
            // Face 0 refined, the others (flat map) not: 3 unsplit faces.
            assert!(out.mesh.triangles.len() > 20, "{}", out.mesh.triangles.len());
        }
    }

    #[test]
    fn a_refined_triangle_next_to_a_coarse_one_leaves_no_t_junction() {
        // Two triangles of a unit square, smooth, sharing the diagonal; the
        // bump lies under the first only.
        let mesh = Mesh {
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y],
            uvs: vec![Vec2::ZERO, Vec2::X, Vec2::ONE, Vec2::Y],
            normals: vec![Vec3::Z],
            ..Mesh::default()
        }
        .with_corners(&[[0, 1, 3].map(|p| Corner::new(p, p, 0)), [1, 2, 3].map(|p| Corner::new(p, p, 0))]);
        for options in variants() {
            let out = displace(&mesh, &bump_map(), &options).unwrap();
            assert!(out.mesh.triangles.len() > 20, "{}", out.mesh.triangles.len());
            let report = check::check(&out.mesh.positions, &position_triangles(&out.mesh));
            assert_eq!(report.t_junctions, 0, "{report:?}");
            assert_eq!(report.misoriented_edges, 0);
            assert_eq!(report.nonmanifold_edges, 0);
            // Only the square's outline is boundary: no crack inside.
            let outline: f32 = 4.0;
            let boundary_length: f32 = boundary_edges(&out.mesh).iter().map(|(a, b)| (*a - *b).length()).sum();
            assert!(boundary_length < outline * 1.05, "{boundary_length}");
        }
    }

    #[test]
    fn base_slots_group_each_positions_distinct_values_in_first_use_order() {
        // Positions with one to three distinct UVs, met in any order.
        let mut rng = crate::synthetic::TestRandom(99);
        let triangles: Vec<[Corner; 3]> =
            (0..2000).map(|_| std::array::from_fn(|_| Corner::new(rng.below(200), rng.below(600), 0))).collect();
        let uvs = (0..600).map(|i| Vec2::new((i % 3) as f32, 0.0)).collect();
        let mesh = Mesh { positions: vec![Vec3::ZERO; 201], uvs, ..Mesh::default() }.with_corners(&triangles);
        let (first, values, corner) = super::distinct_per_position(&mesh, |c| mesh.uvs[c.uv as usize]);
        // The reference: a list per position, searched.
        let mut lists: Vec<Vec<Vec2>> = vec![Vec::new(); 201];
        for (tri, slots) in mesh.corner_triangles().zip(&corner) {
            for (c, &slot) in tri.iter().zip(slots) {
                let (list, v) = (&mut lists[c.position as usize], mesh.uvs[c.uv as usize]);
                let i = list.iter().position(|x| *x == v).unwrap_or_else(|| {
                    list.push(v);
                    list.len() - 1
                });
                assert_eq!(slot, first[c.position as usize] + i as u32);
            }
        }
        assert_eq!(values, lists.concat());
        assert_eq!(first.len(), 202);
        assert_eq!(first[200], first[201], "position 200 is never used");
    }

    #[test]
    fn independent_runs_stop_at_a_child_and_at_four() {
        use super::independent_run;
        // 12 is 10's child, 13 is 11's, 14 nobody's.
        let interior = [[10, 0, 1], [11, 1, 2], [12, 10, 2], [13, 0, 11], [14, 0, 2]];
        assert_eq!(independent_run(&interior), 2);
        assert_eq!(independent_run(&interior[2..]), 3);
        // Five midpoints between corners 0-3: at most four at once.
        let corners = [[10, 0, 1], [11, 1, 2], [14, 0, 2], [15, 1, 3], [16, 2, 3]];
        assert_eq!(independent_run(&corners), 4);
        assert_eq!(independent_run(&corners[4..]), 1);
    }

    #[test]
    fn a_shared_tree_is_drawn_as_its_copies_are() {
        use crate::edges::EdgeTable;
        use crate::midpoint::MidpointRule;
        use crate::refine::{self, Budget};
        use crate::subdivide::{subdivide_shared_with, subdivide_with, Plan, Settings};
        // Seams and creases on every edge, and a smooth grid whose
        // triangles run both ways along its edges.
        let meshes = [tetrahedron(), crate::prepare(&crate::synthetic::plane_mesh(3), &Options::default()).unwrap().0];
        let rules = [MidpointRule::Hermite, MidpointRule::Linear, MidpointRule::Pn, MidpointRule::Butterfly];
        for (mesh, level, rule, repair) in meshes.iter().flat_map(|m| {
            [0, 1, 3].into_iter().flat_map(move |l| {
                rules.into_iter().flat_map(move |r| [Repair::Balanced, Repair::Seed].map(|p| (m, l, r, p)))
            })
        }) {
            let edges = EdgeTable::new(mesh);
            let settings = Settings { midpoint: rule, repair, max_triangles: u64::MAX };
            let tree = refine::uniform_tree(level, mesh.triangles.len(), u64::MAX).unwrap();
            assert!(Plan::new(&tree, repair).is_some());
            let copies = vec![tree.clone(); mesh.triangles.len()];
            let silent = &crate::progress::Silent;
            let each = subdivide_with(mesh, &edges, copies, &settings, silent).unwrap();
            let shared = subdivide_shared_with(mesh, &edges, tree, &settings, silent).unwrap();
            assert_eq!(shared.triangles.len(), mesh.triangles.len() << (2 * level));
            // Bit for bit (NaN-free: `==` on floats is enough here).
            assert!(shared == each, "level {level}, {rule:?}, {repair:?}");
        }
        // A tree with a leaf finer than the others has no plan, and is
        // drawn as its copies are all the same.
        let uneven = refine::build_tree([Vec2::ZERO, Vec2::X, Vec2::Y], &Budget::new(u64::MAX), |n| {
            n.level == 0 || (n.level == 1 && n.child == 0)
        })
        .unwrap();
        assert!(Plan::new(&uneven, Repair::Balanced).is_none());
        let mesh = &meshes[1];
        let edges = EdgeTable::new(mesh);
        let settings = Settings { max_triangles: u64::MAX, ..Settings::default() };
        let silent = &crate::progress::Silent;
        let copies = vec![uneven.clone(); mesh.triangles.len()];
        let each = subdivide_with(mesh, &edges, copies, &settings, silent).unwrap();
        assert!(subdivide_shared_with(mesh, &edges, uneven, &settings, silent).unwrap() == each);
    }

    fn boundary_edges(mesh: &Mesh) -> Vec<(Vec3, Vec3)> {
        let mut count = std::collections::HashMap::new();
        for t in position_triangles(mesh) {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                *count.entry((a.min(b), a.max(b))).or_insert(0) += 1;
            }
        }
        let p = |i: u32| mesh.positions[i as usize];
        count.into_iter().filter(|(_, n)| *n == 1).map(|((a, b), _)| (p(a), p(b))).collect()
    }
}
