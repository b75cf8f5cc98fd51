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
        let mut table = EdgeTable { sides: Vec::with_capacity(mesh.triangles.len()), ..EdgeTable::default() };
        // Each `lo` position's edges, chained: a position has a few, and
        // the chains are read near where the triangles' indices point,
        // where a hash map of every edge missed the cache on most probes
        // (a 1 M-triangle mesh: 0.79 s for the table, most of it there).
        let mut first = vec![NONE; mesh.positions.len()];
        let mut next: Vec<u32> = Vec::with_capacity(mesh.triangles.len() * 3 / 2 + 3);
        table.ends.reserve(mesh.triangles.len() * 3 / 2 + 3);
        for tri in &mesh.triangles {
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
        self.face_sides = vec![(0, 0); self.sides.len() * 3];
        for (t, sides) in self.sides.iter().enumerate() {
            for (k, s) in sides.iter().enumerate() {
                self.face_sides[count[s.id()] as usize] = (t as u32, k as u8);
                count[s.id()] += 1;
            }
        }
    }

    /// Groups each edge's sides into UV and normal classes and sets its kind.
    fn classify(&mut self, mesh: &Mesh) {
        self.gather_faces();
        let triangles = self.sides.len();
        self.uv_class = vec![[0; 3]; triangles];
        self.normal_class = vec![[0; 3]; triangles];
        self.uv_class_first.push(0);
        self.normal_class_first.push(0);
        // Moved out for the loop, which writes the per-side classes.
        let face_sides = std::mem::take(&mut self.face_sides);
        // Reused from edge to edge: allocated per edge, they were most of
        // the classification's time on large meshes.
        let (mut uv, mut normal) = (Groups::default(), Groups::default());
        for e in 0..self.len() {
            let faces = &face_sides[self.face_first[e] as usize..self.face_first[e + 1] as usize];
            let uv_key = |&(t, k): &(u32, u8)| self.canonical_pair(mesh, t, k, |c| mesh.uvs[c.uv as usize].extend(0.0));
            let n_key = |&(t, k): &(u32, u8)| self.canonical_pair(mesh, t, k, |c| mesh.normals[c.normal as usize]);
            uv.group(faces, uv_key);
            normal.group(faces, n_key);
            for (&(t, k), (&u, &n)) in faces.iter().zip(uv.classes.iter().zip(&normal.classes)) {
                self.uv_class[t as usize][k as usize] = u;
                self.normal_class[t as usize][k as usize] = n;
            }
            self.kinds.push(match (faces.len(), normal.representatives.len()) {
                (1, _) => EdgeKind::Boundary,
                (2, 1) => EdgeKind::Smooth,
                _ => EdgeKind::Crease,
            });
            self.uv_classes.push(uv.representatives.len() as u32);
            self.normal_classes.push(normal.representatives.len() as u32);
            self.uv_class_sides.extend_from_slice(&uv.representatives);
            self.normal_class_sides.extend_from_slice(&normal.representatives);
            self.uv_class_first.push(self.uv_class_sides.len() as u32);
            self.normal_class_first.push(self.normal_class_sides.len() as u32);
        }
        self.face_sides = face_sides;
    }

    /// An attribute at the side's `lo` and `hi` ends, as bit patterns.
    fn canonical_pair(&self, mesh: &Mesh, t: u32, k: u8, attribute: impl Fn(&crate::mesh::Corner) -> Vec3) -> [u32; 6] {
        let tri = &mesh.triangles[t as usize];
        let (a, b) = (&tri[k as usize], &tri[(k as usize + 1) % 3]);
        let (lo, hi) = if self.sides[t as usize][k as usize].forward() { (a, b) } else { (b, a) };
        let (x, y) = (attribute(lo).to_array(), attribute(hi).to_array());
        [x[0], x[1], x[2], y[0], y[1], y[2]].map(f32::to_bits)
    }
}

/// One edge's faces grouped by a key: each face's class, in order of
/// first appearance, and one representative face per class.
#[derive(Default)]
struct Groups {
    keys: Vec<[u32; 6]>,
    classes: Vec<u32>,
    representatives: Vec<(u32, u8)>,
}

impl Groups {
    /// Groups `faces` by `key`, forgetting the last edge's.
    fn group(&mut self, faces: &[(u32, u8)], key: impl Fn(&(u32, u8)) -> [u32; 6]) {
        self.keys.clear();
        self.classes.clear();
        self.representatives.clear();
        for f in faces {
            let k = key(f);
            let class = match self.keys.iter().position(|x| *x == k) {
                Some(c) => c as u32,
                None => {
                    self.keys.push(k);
                    self.representatives.push(*f);
                    self.keys.len() as u32 - 1
                }
            };
            self.classes.push(class);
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
            triangles,
            ..Mesh::default()
        };
        let table = EdgeTable::new(&mesh);
        // The reference: a map of every edge, ids in order of first use.
        let mut ids = std::collections::HashMap::new();
        let mut ends = Vec::new();
        for (t, tri) in mesh.triangles.iter().enumerate() {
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
                        let tri = mesh.triangles[t as usize];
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
        }
        assert!(table.kinds.contains(&EdgeKind::Smooth) && table.kinds.contains(&EdgeKind::Crease));
        assert!(table.uv_classes.iter().any(|&c| c > 1) && table.normal_classes.iter().any(|&c| c > 1));
    }
}
