//! The edge table of the base mesh (the seed's "keep track of shared edges").
//!
//! Input: a mesh whose corners all have UVs and normals.
//! Output: an [`EdgeTable`]: every edge identified by its canonical vertex
//! pair `(lo, hi)`, `lo < hi` (position indices), found by hashing that pair;
//! each triangle side refers to its edge by a [`SignedEdge`] whose sign tells
//! whether the side runs `lo -> hi` or back, as in the seed. Each edge knows
//! its kind (smooth, crease, boundary) and groups its faces into UV classes
//! and normal classes (faces that agree on the attribute at both ends), so
//! that split points on a shared edge are made once, by the edge, with one
//! UV per side of a seam and one normal per side of a crease.
//!
//! Invariant: ids are given in order of first appearance (triangle order),
//! so the table never depends on hash-map iteration order.

use glam::Vec3;
use rustc_hash::FxHashMap;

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
        let mut index: FxHashMap<(u32, u32), u32> = FxHashMap::default();
        for tri in &mesh.triangles {
            table.sides.push(std::array::from_fn(|k| {
                let (a, b) = (tri[k].position, tri[(k + 1) % 3].position);
                let key = (a.min(b), a.max(b));
                let id = *index.entry(key).or_insert_with(|| {
                    table.ends.push([key.0, key.1]);
                    table.ends.len() as u32 - 1
                });
                SignedEdge::new(id as usize, a < b)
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
        for e in 0..self.len() {
            let faces = &face_sides[self.face_first[e] as usize..self.face_first[e + 1] as usize];
            let uv_key = |&(t, k): &(u32, u8)| self.canonical_pair(mesh, t, k, |c| mesh.uvs[c.uv as usize].extend(0.0));
            let n_key = |&(t, k): &(u32, u8)| self.canonical_pair(mesh, t, k, |c| mesh.normals[c.normal as usize]);
            let uv = group(faces, uv_key);
            let normal = group(faces, n_key);
            for (&(t, k), (&u, &n)) in faces.iter().zip(uv.0.iter().zip(&normal.0)) {
                self.uv_class[t as usize][k as usize] = u;
                self.normal_class[t as usize][k as usize] = n;
            }
            self.kinds.push(match (faces.len(), normal.1.len()) {
                (1, _) => EdgeKind::Boundary,
                (2, 1) => EdgeKind::Smooth,
                _ => EdgeKind::Crease,
            });
            self.uv_classes.push(uv.1.len() as u32);
            self.normal_classes.push(normal.1.len() as u32);
            self.uv_class_sides.extend(uv.1);
            self.normal_class_sides.extend(normal.1);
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

/// Class of each face by `key`, in order of first appearance, and one
/// representative face per class.
fn group(faces: &[(u32, u8)], key: impl Fn(&(u32, u8)) -> [u32; 6]) -> (Vec<u32>, Vec<(u32, u8)>) {
    let mut keys: Vec<[u32; 6]> = Vec::new();
    let mut representatives = Vec::new();
    let classes = faces
        .iter()
        .map(|f| {
            let k = key(f);
            match keys.iter().position(|x| *x == k) {
                Some(c) => c as u32,
                None => {
                    keys.push(k);
                    representatives.push(*f);
                    keys.len() as u32 - 1
                }
            }
        })
        .collect();
    (classes, representatives)
}
