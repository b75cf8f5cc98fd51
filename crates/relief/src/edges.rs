//! The edge table of the base mesh (the seed's "keep track of shared edges").
//!
//! Input: a mesh whose corners all have UVs and normals.
//! Output: an [`EdgeTable`]: every edge identified by its canonical vertex
//! pair `(lo, hi)`, `lo < hi` (position indices), found in a chain of
//! `lo`'s edges;
//! each triangle side refers to its edge by a [`SignedEdge`] whose sign tells
//! whether the side runs `lo -> hi` or back, as in the seed. Each edge knows
//! its kind (smooth, crease, boundary) and groups its faces into UV classes
//! and normal classes (faces that agree on the attribute at both ends), so
//! that split points on a shared edge are made once, by the edge, with one
//! UV per side of a seam and one normal per side of a crease.
//!
//! Invariant: ids are given in order of first appearance (triangle order),
//! so the table depends on nothing but the triangles.

use glam::Vec3;

use crate::mesh::Mesh;

/// An edge index with a direction: `+(id + 1)` for a side running from the
/// edge's `lo` to its `hi` vertex, `-(id + 1)` for the reverse.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SignedEdge(i32);

impl SignedEdge {
    fn new(id: usize, forward: bool) -> Self {
        let s = id as i32 + 1;
        SignedEdge(if forward { s } else { -s })
    }
    /// The edge's index.
    pub fn id(self) -> usize {
        self.0.unsigned_abs() as usize - 1
    }
    /// True when the side runs from `lo` to `hi`.
    pub fn forward(self) -> bool {
        self.0 > 0
    }
}

/// What an edge is for midpoints and displacement (DESIGN.md).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EdgeKind {
    /// Two faces that use the same normals at both ends: Hermite midpoints.
    Smooth,
    /// Two or more faces that disagree on the normals: straight midpoints.
    Crease,
    /// One face: straight midpoints.
    Boundary,
}

/// The base mesh's edges, and each triangle side's edge.
#[derive(Clone, Debug, Default)]
pub struct EdgeTable {
    /// Canonical end positions `[lo, hi]`, `lo < hi`, per edge.
    pub ends: Vec<[u32; 2]>,
    pub kinds: Vec<EdgeKind>,
    /// Per triangle, the edge of side `k` (corner `k` to corner `k + 1`).
    pub sides: Vec<[SignedEdge; 3]>,
    /// Per triangle side, its UV class on its edge.
    pub uv_class: Vec<[u32; 3]>,
    /// Per triangle side, its normal class on its edge.
    pub normal_class: Vec<[u32; 3]>,
    /// Every edge's triangle sides `(triangle, side)`, in triangle order:
    /// edge `e`'s are `face_sides[face_first[e]..face_first[e + 1]]`.
    pub face_sides: Vec<(u32, u8)>,
    pub face_first: Vec<u32>,
    /// Per edge, how many UV classes and normal classes it has.
    pub uv_classes: Vec<u32>,
    pub normal_classes: Vec<u32>,
    /// Per edge, one triangle side `(triangle, side)` of each class, in
    /// class order: `[first_uv_class_start[e]..]` indexes these.
    pub uv_class_sides: Vec<(u32, u8)>,
    pub uv_class_first: Vec<u32>,
    pub normal_class_sides: Vec<(u32, u8)>,
    pub normal_class_first: Vec<u32>,
}

impl EdgeTable {
    /// Builds the table for `mesh`.
    pub fn new(mesh: &Mesh) -> Self {
        let mut table = EdgeTable::default();
        // The arrays the walk fills are backed by both threads first: the
        // walk is serial, and faulting fresh pages in was a large part of
        // it (see `classify`).
        crate::memory::reserve_populated_in_parallel(&mut table.sides, mesh.triangles.len());
        // Each `lo` position's edges, chained: a position has a few, and
        // the chains are read near where the triangles' indices point,
        // where a hash map of every edge missed the cache on most probes
        // (a 1 M-triangle mesh: 0.79 s for the table, most of it there).
        let mut first = vec![NONE; mesh.positions.len()];
        let mut next: Vec<u32> = Vec::new();
        crate::memory::reserve_populated_in_parallel(&mut next, mesh.triangles.len() * 3 / 2 + 3);
        crate::memory::reserve_populated_in_parallel(&mut table.ends, mesh.triangles.len() * 3 / 2 + 3);
        for tri in mesh.corner_triangles() {
            table.sides.push(std::array::from_fn(|k| {
                let (a, b) = (tri[k].position, tri[(k + 1) % 3].position);
                let (lo, hi) = (a.min(b), a.max(b));
                let mut e = first[lo as usize];
                while e != NONE && table.ends[e as usize][1] != hi {
                    e = next[e as usize];
                }
                if e == NONE {
                    e = table.ends.len() as u32;
                    table.ends.push([lo, hi]);
                    next.push(first[lo as usize]);
                    first[lo as usize] = e;
                }
                SignedEdge::new(e as usize, a < b)
            }));
        }
        table.classify(mesh);
        table
    }

    /// Number of edges.
    pub fn len(&self) -> usize {
        self.ends.len()
    }

    /// True when there are no edges.
    pub fn is_empty(&self) -> bool {
        self.ends.is_empty()
    }

    /// The triangle sides `(triangle, side)` on edge `e`.
    pub fn faces(&self, e: usize) -> &[(u32, u8)] {
        &self.face_sides[self.face_first[e] as usize..self.face_first[e + 1] as usize]
    }

    /// Lists each edge's sides, by a counting sort (stable: triangle order).
    fn gather_faces(&mut self) {
        let mut count = vec![0u32; self.len() + 1];
        self.sides.iter().flatten().for_each(|s| count[s.id() + 1] += 1);
        for e in 0..self.len() {
            count[e + 1] += count[e];
        }
        self.face_first = count.clone();
        crate::memory::reserve_populated_in_parallel(&mut self.face_sides, self.sides.len() * 3);
        self.face_sides.resize(self.sides.len() * 3, (0, 0));
        for (t, sides) in self.sides.iter().enumerate() {
            for (k, s) in sides.iter().enumerate() {
                self.face_sides[count[s.id()] as usize] = (t as u32, k as u8);
                count[s.id()] += 1;
            }
        }
    }

    /// Groups each edge's sides into UV and normal classes and sets its kind.
    /// Edges are classified in parallel blocks, each block's results then
    /// appended in edge order; each side's class is then found in parallel,
    /// in triangle order, among its edge's classes (most edges have one).
    /// Serial, with each side's class written as its edge was classified,
    /// this was most of the table's time on a 1 M-triangle mesh; with the
    /// arrays' pages backed by both threads first (here and in the walk),
    /// the `edges` stage there went 0.32 -> 0.21 s (medians of 7
    /// interleaved runs, 2 threads).
    fn classify(&mut self, mesh: &Mesh) {
        use rayon::prelude::*;
        self.gather_faces();
        let blocks: Vec<Classified> = (0..self.len().div_ceil(CLASSIFY_BLOCK))
            .into_par_iter()
            .map(|b| self.classify_block(mesh, b * CLASSIFY_BLOCK..((b + 1) * CLASSIFY_BLOCK).min(self.len())))
            .collect();
        // Backed by both threads before they are filled: fresh pages were
        // most of the appends' time.
        let edges = self.len();
        let (uv_reps, normal_reps) =
            blocks.iter().fold((0, 0), |(u, n), b| (u + b.uv_sides.len(), n + b.normal_sides.len()));
        crate::memory::reserve_populated_in_parallel(&mut self.kinds, edges);
        crate::memory::reserve_populated_in_parallel(&mut self.uv_classes, edges);
        crate::memory::reserve_populated_in_parallel(&mut self.normal_classes, edges);
        crate::memory::reserve_populated_in_parallel(&mut self.uv_class_first, edges + 1);
        crate::memory::reserve_populated_in_parallel(&mut self.normal_class_first, edges + 1);
        crate::memory::reserve_populated_in_parallel(&mut self.uv_class_sides, uv_reps);
        crate::memory::reserve_populated_in_parallel(&mut self.normal_class_sides, normal_reps);
        self.uv_class_first.push(0);
        self.normal_class_first.push(0);
        for block in &blocks {
            self.kinds.extend_from_slice(&block.kinds);
            self.uv_classes.extend_from_slice(&block.uv_classes);
            self.normal_classes.extend_from_slice(&block.normal_classes);
            for (classes, first, sides, reps) in [
                (&block.uv_classes, &mut self.uv_class_first, &mut self.uv_class_sides, &block.uv_sides),
                (
                    &block.normal_classes,
                    &mut self.normal_class_first,
                    &mut self.normal_class_sides,
                    &block.normal_sides,
                ),
            ] {
                sides.extend_from_slice(reps);
                let mut last = *first.last().expect("starts with 0");
                first.extend(classes.iter().map(|&c| {
                    last += c;
                    last
                }));
            }
        }
        let class_of = |t: usize, k: usize, first: &[u32], reps: &[(u32, u8)], key: &dyn Fn(u32, u8) -> [u32; 6]| {
            let e = self.sides[t][k].id();
            let reps = &reps[first[e] as usize..first[e + 1] as usize];
            if reps.len() == 1 {
                return 0;
            }
            let mine = key(t as u32, k as u8);
            reps.iter().position(|&(u, j)| key(u, j) == mine).expect("a side's key is one of its edge's") as u32
        };
        let uv_key = |t, k| self.uv_pair(mesh, t, k);
        let n_key = |t, k| self.normal_pair(mesh, t, k);
        let (uv_class, normal_class) = (0..self.sides.len())
            .into_par_iter()
            .map(|t| {
                let uv = std::array::from_fn(|k| class_of(t, k, &self.uv_class_first, &self.uv_class_sides, &uv_key));
                let n =
                    std::array::from_fn(|k| class_of(t, k, &self.normal_class_first, &self.normal_class_sides, &n_key));
                (uv, n)
            })
            .unzip();
        (self.uv_class, self.normal_class) = (uv_class, normal_class);
    }

    /// The classes of edges `range`.
    fn classify_block(&self, mesh: &Mesh, range: std::ops::Range<usize>) -> Classified {
        let mut out = Classified::default();
        let (mut uv, mut normal) = (Groups::default(), Groups::default());
        for e in range {
            let faces = self.faces(e);
            uv.group(faces, |&(t, k)| self.uv_pair(mesh, t, k));
            normal.group(faces, |&(t, k)| self.normal_pair(mesh, t, k));
            out.kinds.push(match (faces.len(), normal.representatives.len()) {
                (1, _) => EdgeKind::Boundary,
                (2, 1) => EdgeKind::Smooth,
                _ => EdgeKind::Crease,
            });
            out.uv_classes.push(uv.representatives.len() as u32);
            out.normal_classes.push(normal.representatives.len() as u32);
            out.uv_sides.extend_from_slice(&uv.representatives);
            out.normal_sides.extend_from_slice(&normal.representatives);
        }
        out
    }

    /// The UVs at the side's `lo` and `hi` ends, as bit patterns.
    fn uv_pair(&self, mesh: &Mesh, t: u32, k: u8) -> [u32; 6] {
        self.canonical_pair(mesh, t, k, |c| mesh.uvs[c.uv as usize].extend(0.0))
    }

    /// The normals at the side's `lo` and `hi` ends, as bit patterns.
    fn normal_pair(&self, mesh: &Mesh, t: u32, k: u8) -> [u32; 6] {
        self.canonical_pair(mesh, t, k, |c| mesh.normals[c.normal as usize])
    }

    /// An attribute at the side's `lo` and `hi` ends, as bit patterns.
    fn canonical_pair(&self, mesh: &Mesh, t: u32, k: u8, attribute: impl Fn(&crate::mesh::Corner) -> Vec3) -> [u32; 6] {
        let tri = &mesh.corners(t as usize);
        let (a, b) = (&tri[k as usize], &tri[(k as usize + 1) % 3]);
        let (lo, hi) = if self.sides[t as usize][k as usize].forward() { (a, b) } else { (b, a) };
        let (x, y) = (attribute(lo).to_array(), attribute(hi).to_array());
        [x[0], x[1], x[2], y[0], y[1], y[2]].map(f32::to_bits)
    }
}

/// Edges one task classifies: blocks of them keep the per-block results
/// few and large (one per edge were a million small allocations).
const CLASSIFY_BLOCK: usize = 1 << 12;

/// The classes of a block of edges, in edge order: per edge its kind,
/// class counts and one side per class.
#[derive(Default)]
struct Classified {
    kinds: Vec<EdgeKind>,
    uv_classes: Vec<u32>,
    normal_classes: Vec<u32>,
    uv_sides: Vec<(u32, u8)>,
    normal_sides: Vec<(u32, u8)>,
}

/// One edge's classes of faces by a key: one representative face per
/// class, in order of first appearance (a face's class is the one whose
/// representative has its key: `EdgeTable::classify`).
#[derive(Default)]
struct Groups {
    keys: Vec<[u32; 6]>,
    representatives: Vec<(u32, u8)>,
}

impl Groups {
    /// Groups `faces` by `key`, forgetting the last edge's.
    fn group(&mut self, faces: &[(u32, u8)], key: impl Fn(&(u32, u8)) -> [u32; 6]) {
        self.keys.clear();
        self.representatives.clear();
        for f in faces {
            let k = key(f);
            if !self.keys.contains(&k) {
                self.keys.push(k);
                self.representatives.push(*f);
            }
        }
    }
}

/// The end of an edge chain.
const NONE: u32 = u32::MAX;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::Corner;

    #[test]
    fn edges_are_numbered_by_first_use_and_grouped_by_their_ends_attributes() {
        // Random triangles over few positions: edges with one to many
        // faces, either way round, and seams and creases among them.
        let mut rng = crate::synthetic::TestRandom(777);
        let triangles: Vec<[Corner; 3]> = (0..4000)
            .filter_map(|_| {
                let p = [rng.below(300), rng.below(300), rng.below(300)];
                let distinct = p[0] != p[1] && p[1] != p[2] && p[2] != p[0];
                distinct.then(|| p.map(|p| Corner::new(p, p * 2 + rng.below(2), rng.below(3))))
            })
            .collect();
        let mesh = Mesh {
            positions: vec![Vec3::ZERO; 300],
            uvs: (0..600).map(|i| glam::Vec2::new((i / 2) as f32, (i % 2) as f32)).collect(),
            normals: vec![Vec3::X, Vec3::Y, Vec3::X],
            ..Mesh::default()
        }
        .with_corners(&triangles);
        let table = EdgeTable::new(&mesh);
        // The reference: a map of every edge, ids in order of first use.
        let mut ids = std::collections::HashMap::new();
        let mut ends = Vec::new();
        for (t, tri) in mesh.corner_triangles().enumerate() {
            for k in 0..3 {
                let (a, b) = (tri[k].position, tri[(k + 1) % 3].position);
                let id = *ids.entry((a.min(b), a.max(b))).or_insert_with(|| {
                    ends.push([a.min(b), a.max(b)]);
                    ends.len() - 1
                });
                assert_eq!(table.sides[t][k], SignedEdge::new(id, a < b));
            }
        }
        assert_eq!(table.ends, ends);
        // Two sides of an edge share a class exactly when their ends carry
        // the same values (normals 0 and 2 are equal values, uvs 2p and 2p + 1 are not).
        for e in 0..table.len() {
            let faces = table.faces(e);
            for f in faces {
                for g in faces {
                    let values = |&(t, k): &(u32, u8)| {
                        let tri = mesh.corners(t as usize);
                        let (a, b) = (tri[k as usize], tri[(k as usize + 1) % 3]);
                        let (lo, hi) = if table.sides[t as usize][k as usize].forward() { (a, b) } else { (b, a) };
                        let uv = [mesh.uvs[lo.uv as usize], mesh.uvs[hi.uv as usize]];
                        let n = [mesh.normals[lo.normal as usize], mesh.normals[hi.normal as usize]];
                        (uv, n)
                    };
                    let class = |&(t, k): &(u32, u8)| {
                        (table.uv_class[t as usize][k as usize], table.normal_class[t as usize][k as usize])
                    };
                    let ((uf, nf), (ug, ng)) = (values(f), values(g));
                    assert_eq!(uf == ug, class(f).0 == class(g).0);
                    assert_eq!(nf == ng, class(f).1 == class(g).1);
                }
            }
            let kind = match (faces.len(), table.normal_classes[e]) {
                (1, _) => EdgeKind::Boundary,
                (2, 1) => EdgeKind::Smooth,
                _ => EdgeKind::Crease,
            };
            assert_eq!(table.kinds[e], kind);
            // Classes are numbered by first appearance, each represented
            // by the side it first appears on.
            for (first, sides, count, class_of) in [
                (&table.uv_class_first, &table.uv_class_sides, table.uv_classes[e], 0),
                (&table.normal_class_first, &table.normal_class_sides, table.normal_classes[e], 1),
            ] {
                let class = |&(t, k): &(u32, u8)| match class_of {
                    0 => table.uv_class[t as usize][k as usize],
                    _ => table.normal_class[t as usize][k as usize],
                };
                let mut seen = 0;
                let mut firsts = Vec::new();
                for f in faces {
                    assert!(class(f) <= seen && class(f) < count);
                    if class(f) == seen {
                        firsts.push(*f);
                        seen += 1;
                    }
                }
                assert_eq!(&sides[first[e] as usize..first[e + 1] as usize], &firsts[..]);
            }
        }
        // Edges in several of the parallel blocks, appended in order.
        assert!(table.len() > 2 * CLASSIFY_BLOCK);
        assert!(table.kinds.contains(&EdgeKind::Smooth) && table.kinds.contains(&EdgeKind::Crease));
        assert!(table.uv_classes.iter().any(|&c| c > 1) && table.normal_classes.iter().any(|&c| c > 1));
    }
}
