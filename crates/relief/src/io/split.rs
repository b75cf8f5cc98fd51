//! Splitting welded positions into per-vertex attributes, for the formats
//! that store attributes per vertex (PLY, glTF).
//!
//! Input: a mesh whose corners index positions, UVs and normals apart.
//! Output: one vertex per distinct corner (position, UV, normal), in the
//! order of their first use in the triangles, and each corner's vertex.
//!
//! A position has few distinct corners (one per UV seam side and crease
//! side), so each position keeps a chain of its vertices, searched
//! linearly: two flat arrays instead of a hash map of every corner, which
//! took most of the PLY and GLB writers' time and memory. The vertices are
//! made by one serial walk over the corners; a corner's vertex is then a
//! read-only look-up, which the writers make in parallel while formatting,
//! instead of keeping a vertex-index copy of every triangle (17 MB of fresh
//! pages on the Blender peer job, where a page fault costs ~2.7 us).
//!
//! Invariants: vertices are numbered in first-use order, whatever the
//! number of threads; [`Split::vertex`] is only asked of the mesh's own
//! corners.

use rayon::prelude::*;

use crate::mesh::{Corner, Mesh};

const NONE: u32 = u32::MAX;

/// A mesh's vertices, and where each corner's is found.
pub struct Split {
    /// One per distinct corner, in first-use order.
    pub vertices: Vec<Corner>,
    /// Per position, its first vertex.
    first: Vec<u32>,
    /// Per vertex, the next vertex at its position ([`NONE`] at the end).
    next: Vec<u32>,
}

impl Split {
    /// The vertices of `mesh`'s corners.
    pub fn new(mesh: &Mesh) -> Self {
        // At least one vertex per used position, and a few more at seams
        // and creases: room for them up front. Room costs address space
        // only until used, while growing past it would copy the vertices
        // into fresh pages (~2 K page faults on the Blender peer job, which
        // has 0.4% more vertices than positions).
        // The vertices expected (one per position) are backed by memory
        // before the serial walk fills them: populated at once, a page
        // costs ~40% less than a fault taken as it is first written (the
        // walk's three arrays are ~3.5 K pages on the Blender peer job).
        let n = mesh.positions.len();
        let room = (n + n / 4).min(3 * mesh.triangles.len());
        let mut split = Split { vertices: Vec::with_capacity(room), first: Vec::new(), next: Vec::with_capacity(room) };
        crate::memory::reserve_populated(&mut split.vertices, n.min(room));
        crate::memory::reserve_populated(&mut split.next, n.min(room));
        crate::memory::reserve_populated(&mut split.first, n);
        split.first.resize(n, NONE);
        for &c in mesh.triangles.as_flattened() {
            split.find_or_add(c);
        }
        split
    }

    fn find_or_add(&mut self, c: Corner) {
        let mut v = self.first[c.position as usize];
        let mut last = NONE;
        while v != NONE {
            if self.vertices[v as usize] == c {
                return;
            }
            (last, v) = (v, self.next[v as usize]);
        }
        let id = self.vertices.len() as u32;
        self.vertices.push(c);
        self.next.push(NONE);
        match last {
            NONE => self.first[c.position as usize] = id,
            _ => self.next[last as usize] = id,
        }
    }

    /// The vertex of corner `c`, one of the mesh's.
    #[inline]
    pub fn vertex(&self, c: Corner) -> u32 {
        let mut v = self.first[c.position as usize];
        while self.vertices[v as usize] != c {
            v = self.next[v as usize];
        }
        v
    }

    /// Triangle `t`'s three vertex ids as little-endian `u32`s into `out`
    /// (12 bytes), as the binary writers store them.
    pub fn put_vertices(&self, t: &[Corner; 3], out: &mut [u8]) {
        for (o, c) in out.chunks_exact_mut(4).zip(t) {
            o.copy_from_slice(&self.vertex(*c).to_le_bytes());
        }
    }

    /// Each triangle's vertices (in parallel).
    pub fn triangles(&self, triangles: &[[Corner; 3]]) -> Vec<[u32; 3]> {
        triangles.par_iter().map(|t| [self.vertex(t[0]), self.vertex(t[1]), self.vertex(t[2])]).collect()
    }
}

/// One vertex per distinct corner (first-use order), and each triangle's
/// three vertex ids.
pub fn split_vertices(mesh: &Mesh) -> (Vec<Corner>, Vec<[u32; 3]>) {
    let split = Split::new(mesh);
    let triangles = split.triangles(&mesh.triangles);
    (split.vertices, triangles)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The serial walk the module's result must equal.
    fn serial(mesh: &Mesh) -> (Vec<Corner>, Vec<[u32; 3]>) {
        let mut vertices: Vec<Corner> = Vec::new();
        let triangles = mesh
            .triangles
            .iter()
            .map(|t| {
                t.map(|c| match vertices.iter().position(|v| *v == c) {
                    Some(v) => v as u32,
                    None => {
                        vertices.push(c);
                        vertices.len() as u32 - 1
                    }
                })
            })
            .collect();
        (vertices, triangles)
    }

    #[test]
    fn equals_the_serial_walk_whatever_the_thread_count() {
        // Positions used all over the triangles, with up to three UVs
        // (seams) and two normals (creases): chains of several vertices,
        // looked up in parallel.
        let mut rng = crate::synthetic::TestRandom(12345);
        let mut random = |n: u32| rng.below(n);
        let triangles: Vec<[Corner; 3]> =
            (0..3000).map(|_| std::array::from_fn(|_| Corner::new(random(400), random(3), random(2)))).collect();
        let mesh = Mesh { positions: vec![glam::Vec3::ZERO; 400], triangles, ..Default::default() };
        let expected = serial(&mesh);
        for threads in [1, 2, 3, 7] {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            assert_eq!(pool.install(|| split_vertices(&mesh)), expected, "{threads} threads");
        }
    }
}
