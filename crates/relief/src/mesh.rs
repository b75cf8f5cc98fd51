//! The mesh model shared by every stage.
//!
//! Positions are shared between triangles; UVs and normals are per corner
//! (wedges), so UV seams and creases are data, not special cases. A
//! [`Corner`] names a position, a UV and a normal; the mesh's vertices are
//! its distinct corners, and a triangle is three vertex ids in
//! counter-clockwise order, all indices `u32`. That is the layout PLY,
//! glTF and renderers use: the pipeline writes it as it goes, where a
//! triangle of three corners took 36 bytes instead of 12, and the writers
//! had to find the distinct corners again, in a serial walk (143 MB of the
//! ~250 MB of fresh pages at level 6 on Suzanne, and 8% of that job's CPU).
//!
//! Invariants of a mesh that passed [`Mesh::validate`]: every index is in
//! range, every coordinate is finite, every corner has a UV, and no triangle
//! repeats a position. Meshes made by [`Mesh::from_corners`] (every reader)
//! and by the pipeline also have no two equal vertices and no vertex
//! unused.

use glam::{Vec2, Vec3};
use rayon::prelude::*;

use crate::error::{Error, Result};

/// Index value meaning "this corner has no such attribute".
pub const NONE: u32 = u32::MAX;

/// One triangle corner: indices into the mesh's attribute arrays.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct Corner {
    pub position: u32,
    pub uv: u32,
    pub normal: u32,
}

impl Corner {
    /// A corner with all three indices given.
    pub const fn new(position: u32, uv: u32, normal: u32) -> Self {
        Corner { position, uv, normal }
    }

    /// This corner with `j` added to each index: the `j`th vertex made by
    /// rule after it ([`Vertices`]).
    #[inline]
    pub const fn ahead(self, j: u32) -> Self {
        Corner::new(self.position + j, self.uv + j, self.normal + j)
    }
}

/// A triangle mesh with shared positions and per-corner UVs and normals.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    pub positions: Vec<Vec3>,
    pub uvs: Vec<Vec2>,
    pub normals: Vec<Vec3>,
    /// The distinct corners: what PLY and glTF call vertices.
    pub vertices: VertexList,
    /// Per triangle, its three vertices.
    pub triangles: Vec<[u32; 3]>,
    /// Smoothing group of each triangle (0 = off: flat), when the source
    /// said anything about smoothing (OBJ `s` lines); `None` otherwise.
    pub smoothing: Option<Vec<u32>>,
    /// Material of each triangle (an index into the file's material list),
    /// when the source named any; `None` otherwise. Carried to the output
    /// triangles each base triangle makes.
    pub material: Option<Vec<u32>>,
}

impl Mesh {
    /// A mesh of `triangles` given corner by corner: its vertices are their
    /// distinct corners, in order of first use ([`index_corners`]).
    pub fn from_corners(positions: Vec<Vec3>, uvs: Vec<Vec2>, normals: Vec<Vec3>, triangles: &[[Corner; 3]]) -> Self {
        let mut mesh = Mesh { positions, uvs, normals, ..Default::default() };
        mesh.set_corners(triangles);
        mesh
    }

    /// This mesh with `triangles` (given corner by corner) in place of its
    /// own ([`Mesh::set_corners`]).
    pub fn with_corners(mut self, triangles: &[[Corner; 3]]) -> Self {
        self.set_corners(triangles);
        self
    }

    /// Replaces the triangles (and vertices) by `triangles` given corner by
    /// corner; the per-triangle lists are kept.
    pub fn set_corners(&mut self, triangles: &[[Corner; 3]]) {
        let (vertices, triangles) = index_corners(self.positions.len(), triangles);
        (self.vertices, self.triangles) = (vertices.into(), triangles);
    }

    /// Triangle `t`'s three corners.
    #[inline]
    pub fn corners(&self, t: usize) -> [Corner; 3] {
        self.vertex_table().corners(&self.triangles[t])
    }

    /// Every triangle's corners, in order.
    pub fn corner_triangles(&self) -> impl ExactSizeIterator<Item = [Corner; 3]> + '_ {
        corner_triangles(self.vertex_table(), &self.triangles)
    }

    /// [`Mesh::corner_triangles`] in parallel.
    pub fn par_corner_triangles(&self) -> impl IndexedParallelIterator<Item = [Corner; 3]> + '_ {
        par_corner_triangles(self.vertex_table(), &self.triangles)
    }

    /// The vertices, as the stages that take either kind read them.
    pub fn vertex_table(&self) -> Vertices<'_> {
        self.vertices.table()
    }

    /// True when every corner has a normal.
    pub fn has_normals(&self) -> bool {
        self.vertices.iter().all(|c| c.normal != NONE && (c.normal as usize) < self.normals.len())
    }

    /// Checks the invariants listed in the module doc; `what` names the
    /// mesh (its file) in the error.
    pub fn validate(&self, what: &str) -> Result<()> {
        if self.triangles.is_empty() {
            return Err(Error::mesh(what, "the mesh has no faces"));
        }
        check_finite(what, "position", self.positions.iter().map(|p| p.to_array()))?;
        check_finite(what, "texture coordinate", self.uvs.iter().map(|t| [t.x, t.y, 0.0]))?;
        check_finite(what, "normal", self.normals.iter().map(|n| n.to_array()))?;
        for (t, tri) in self.triangles.iter().enumerate() {
            if tri.iter().any(|&v| v as usize >= self.vertices.len()) {
                return Err(Error::mesh(what, format!("triangle {t}: vertex index out of range")));
            }
            self.check_triangle(what, t, &self.corners(t))?;
        }
        if self.smoothing.as_ref().is_some_and(|g| g.len() != self.triangles.len()) {
            return Err(Error::mesh(what, "smoothing groups do not match the triangles"));
        }
        if self.material.as_ref().is_some_and(|m| m.len() != self.triangles.len()) {
            return Err(Error::mesh(what, "materials do not match the triangles"));
        }
        Ok(())
    }

    /// Checks that a map of `width` x `height` texels can be placed at
    /// every used texture coordinate: single-precision texel coordinates
    /// are exact to half a texel only up to [`MAX_TEXELS_FROM_ORIGIN`]
    /// texels from the map's origin. Beyond, points of a triangle run
    /// together, and a triangle spanning that many texels took hours to
    /// refine (`vt 1e16 0` never ended).
    pub fn check_map_reach(&self, what: &str, width: usize, height: usize) -> Result<()> {
        let size = Vec2::new(width as f32, height as f32);
        let far = self.corner_triangles().flatten().find(|c| {
            let texels = self.uvs[c.uv as usize].abs() * size;
            texels.max_element() >= MAX_TEXELS_FROM_ORIGIN
        });
        match far {
            None => Ok(()),
            Some(c) => {
                let uv = self.uvs[c.uv as usize];
                let message = format!(
                    "texture coordinate {} ({}, {}) lies too far from the map's 0..1 square: over {} texels \
                     from its origin ({width}x{height} texels), where single-precision coordinates cannot \
                     tell texels apart (move the UVs nearer 0..1)",
                    c.uv + 1,
                    uv.x,
                    uv.y,
                    MAX_TEXELS_FROM_ORIGIN
                );
                Err(Error::mesh(what, message))
            }
        }
    }

    fn check_triangle(&self, what: &str, t: usize, tri: &[Corner; 3]) -> Result<()> {
        for c in tri {
            if c.position as usize >= self.positions.len() {
                return Err(Error::mesh(what, format!("triangle {t}: position index out of range")));
            }
            if c.uv == NONE {
                return Err(Error::mesh(what, format!("triangle {t} has no texture coordinates (the mesh needs UVs)")));
            }
            if c.uv as usize >= self.uvs.len() {
                return Err(Error::mesh(what, format!("triangle {t}: UV index out of range")));
            }
            if c.normal != NONE && c.normal as usize >= self.normals.len() {
                return Err(Error::mesh(what, format!("triangle {t}: normal index out of range")));
            }
        }
        Ok(())
    }

    /// Removes triangles that repeat a position (they have no area and no
    /// well-defined edges); returns how many were removed.
    pub fn remove_degenerate(&mut self) -> usize {
        let keep: Vec<bool> = self
            .corner_triangles()
            .map(|[a, b, c]| a.position != b.position && b.position != c.position && c.position != a.position)
            .collect();
        let removed = keep.iter().filter(|k| !**k).count();
        if removed > 0 {
            let mut it = keep.iter();
            let kept: Vec<[Corner; 3]> = self.corner_triangles().filter(|_| *it.next().unwrap()).collect();
            // Indexed anew: a vertex only the removed triangles used goes.
            self.set_corners(&kept);
            for per_triangle in [&mut self.smoothing, &mut self.material].into_iter().flatten() {
                let mut it = keep.iter();
                per_triangle.retain(|_| *it.next().unwrap());
            }
        }
        removed
    }

    /// Appends `other`'s triangles and attributes (indices shifted). Per-
    /// triangle lists are kept when either mesh has them (0 = off / the
    /// first material for the side that had none).
    pub fn append(&mut self, other: &Mesh) {
        let base = [self.positions.len(), self.uvs.len(), self.normals.len()].map(|n| n as u32);
        let shift = |i: u32, by: u32| if i == NONE { NONE } else { i + by };
        let (before, added) = (self.triangles.len(), other.triangles.len());
        let first_vertex = self.vertices.len() as u32;
        self.vertices.listed_mut().extend(
            other
                .vertices
                .iter()
                .map(|c| Corner::new(shift(c.position, base[0]), shift(c.uv, base[1]), shift(c.normal, base[2]))),
        );
        self.triangles.extend(other.triangles.iter().map(|t| t.map(|v| v + first_vertex)));
        self.positions.extend_from_slice(&other.positions);
        self.uvs.extend_from_slice(&other.uvs);
        self.normals.extend_from_slice(&other.normals);
        for (mine, theirs) in [(&mut self.smoothing, &other.smoothing), (&mut self.material, &other.material)] {
            if mine.is_some() || theirs.is_some() {
                let list = mine.get_or_insert_with(|| vec![0; before]);
                match theirs {
                    Some(t) => list.extend_from_slice(t),
                    None => list.resize(before + added, 0),
                }
            }
        }
    }

    /// Position of corner `k` of triangle `t`.
    pub fn corner_position(&self, t: usize, k: usize) -> Vec3 {
        self.positions[self.corners(t)[k].position as usize]
    }

    /// Total 3D area and total (absolute) UV area of the triangles, in f64
    /// so that coordinates near 1e-30 or 1e30 neither underflow nor overflow.
    pub fn areas(&self) -> (f64, f64) {
        let mut area = 0.0f64;
        let mut uv_area = 0.0f64;
        for tri in self.corner_triangles() {
            let [a, b, c] = tri.map(|k| self.positions[k.position as usize].as_dvec3());
            area += 0.5 * (b - a).cross(c - a).length();
            let [ta, tb, tc] = tri.map(|k| self.uvs[k.uv as usize].as_dvec2());
            uv_area += 0.5 * (tb - ta).perp_dot(tc - ta).abs();
        }
        (area, uv_area)
    }
}

/// A mesh's vertices: the corners `listed`, then `made` more by rule,
/// vertex `listed.len() + j` being `next` with `j` added to each of its
/// indices ([`Vertices`]). Subdivision's interior vertices are so (one
/// position, UV slot and normal slot each, in order): listed, they were 12
/// bytes a vertex of fresh pages (96 MB at level 7 on Suzanne) written at
/// the end of the pipeline, for the writers to read back. Readers and
/// [`Mesh::from_corners`] list every vertex. Edit through
/// [`VertexList::listed_mut`]: a corner pushed on `listed` while `made` is
/// not 0 would renumber the made ones.
#[derive(Clone, Debug, Default)]
pub struct VertexList {
    pub listed: Vec<Corner>,
    pub made: u32,
    pub next: Corner,
}

impl VertexList {
    /// How many vertices there are.
    pub fn len(&self) -> usize {
        self.listed.len() + self.made as usize
    }

    /// True when there is no vertex.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The vertices as the stages read them.
    pub fn table(&self) -> Vertices<'_> {
        Vertices { listed: &self.listed, next: self.next }
    }

    /// Vertex `v` (`v < len()`).
    #[inline]
    pub fn get(&self, v: u32) -> Corner {
        self.table().get(v)
    }

    /// Every vertex, in order.
    pub fn iter(&self) -> impl ExactSizeIterator<Item = Corner> + '_ {
        let table = self.table();
        (0..self.len() as u32).map(move |v| table.get(v))
    }

    /// Vertices `range`, in order, to `f`: the listed ones in range, then
    /// the made ones, without a test for each (a vertex at a time, the
    /// writers took 37 M more instructions at level 6 on Suzanne).
    pub fn each(&self, range: std::ops::Range<usize>, mut f: impl FnMut(Corner)) {
        let n = self.listed.len();
        self.listed[range.start.min(n)..range.end.min(n)].iter().copied().for_each(&mut f);
        for j in (range.start.max(n) - n) as u32..(range.end.max(n) - n) as u32 {
            f(self.next.ahead(j));
        }
    }

    /// Every vertex as a list, to change: the vertices made by rule are
    /// listed first.
    pub fn listed_mut(&mut self) -> &mut Vec<Corner> {
        if self.made > 0 {
            let made = self.listed.len() as u32..self.len() as u32;
            let more: Vec<Corner> = made.map(|v| self.get(v)).collect();
            self.listed.extend(more);
            self.made = 0;
        }
        &mut self.listed
    }
}

impl From<Vec<Corner>> for VertexList {
    fn from(listed: Vec<Corner>) -> Self {
        VertexList { listed, made: 0, next: Corner::default() }
    }
}

/// The same vertices, however many of them are listed.
impl PartialEq for VertexList {
    fn eq(&self, other: &Self) -> bool {
        self.len() == other.len() && self.iter().eq(other.iter())
    }
}

/// Vertex ids to corners: a list, then vertices made by rule, vertex
/// `listed.len() + j` being `next` with `j` added to each of its indices.
/// Subdivision's interior vertices are so (one position, UV slot and
/// normal slot each, in order): read from a list instead, they cost the
/// normals a dependent load per corner, in their gather and their sums
/// (level 6 on Suzanne, 1 thread: normals 0.096 -> 0.127 s).
#[derive(Clone, Copy, Debug)]
pub struct Vertices<'a> {
    pub listed: &'a [Corner],
    pub next: Corner,
}

impl<'a> Vertices<'a> {
    /// The vertices `listed`, and no others.
    pub fn listed(listed: &'a [Corner]) -> Self {
        Vertices { listed, next: Corner::new(NONE, NONE, NONE) }
    }

    /// Vertex `v`.
    #[inline]
    pub fn get(&self, v: u32) -> Corner {
        match self.listed.get(v as usize) {
            Some(&c) => c,
            None => self.next.ahead(v - self.listed.len() as u32),
        }
    }

    /// Triangle `tri`'s corners.
    #[inline]
    pub fn corners(&self, tri: &[u32; 3]) -> [Corner; 3] {
        [self.get(tri[0]), self.get(tri[1]), self.get(tri[2])]
    }
}

/// Every one of `triangles`' corners, in order.
pub fn corner_triangles<'a>(
    vertices: Vertices<'a>,
    triangles: &'a [[u32; 3]],
) -> impl ExactSizeIterator<Item = [Corner; 3]> + 'a {
    triangles.iter().map(move |t| vertices.corners(t))
}

/// [`corner_triangles`] in parallel.
pub fn par_corner_triangles<'a>(
    vertices: Vertices<'a>,
    triangles: &'a [[u32; 3]],
) -> impl IndexedParallelIterator<Item = [Corner; 3]> + 'a {
    triangles.par_iter().map(move |t| vertices.corners(t))
}

/// The distinct corners of `triangles` (a mesh of `positions` positions),
/// in order of first use, and each triangle's as their indices.
///
/// A position has few distinct corners (one per UV seam side and crease
/// side), so each position keeps a chain of its vertices, searched
/// linearly: two flat arrays instead of a hash map of every corner.
pub fn index_corners(positions: usize, triangles: &[[Corner; 3]]) -> (Vec<Corner>, Vec<[u32; 3]>) {
    // Per position its first vertex, per vertex the next at its position.
    let (mut first, mut next) = (vec![NONE; positions], Vec::with_capacity(positions));
    let mut vertices: Vec<Corner> = Vec::with_capacity(positions);
    let mut id = |c: Corner| {
        // A position out of range (a mesh [`Mesh::validate`] will refuse)
        // gets a vertex of its own rather than a panic here.
        let Some(&head) = first.get(c.position as usize) else {
            vertices.push(c);
            next.push(NONE);
            return vertices.len() as u32 - 1;
        };
        let mut v = head;
        let mut last = NONE;
        while v != NONE {
            if vertices[v as usize] == c {
                return v;
            }
            (last, v) = (v, next[v as usize]);
        }
        let id = vertices.len() as u32;
        vertices.push(c);
        next.push(NONE);
        match last {
            NONE => first[c.position as usize] = id,
            _ => next[last as usize] = id,
        }
        id
    };
    let ids = triangles.iter().map(|t| [id(t[0]), id(t[1]), id(t[2])]).collect();
    (vertices, ids)
}

/// Texels from the map's origin within which single-precision texel
/// coordinates are exact to half a texel (2^22): a 4096-texel map tiled
/// up to 1024 times, a 512-texel one up to 8192.
pub const MAX_TEXELS_FROM_ORIGIN: f32 = (1u32 << 22) as f32;

fn check_finite(what: &str, kind: &str, values: impl Iterator<Item = [f32; 3]>) -> Result<()> {
    for (i, v) in values.enumerate() {
        if v.iter().any(|x| !x.is_finite()) {
            return Err(Error::mesh(what, format!("{kind} {} is not a finite number", i + 1)));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn indexing_numbers_the_distinct_corners_in_first_use_order() {
        // Positions used all over, with up to three UVs (seams) and two
        // normals (creases): chains of several vertices.
        let mut rng = crate::synthetic::TestRandom(12345);
        let mut random = |n: u32| rng.below(n);
        let triangles: Vec<[Corner; 3]> =
            (0..3000).map(|_| std::array::from_fn(|_| Corner::new(random(400), random(3), random(2)))).collect();
        let (vertices, ids) = index_corners(400, &triangles);
        let (corners, ids) = (triangles.as_flattened(), ids.as_flattened());
        // The reference: a search of every vertex so far.
        let mut expected: Vec<Corner> = Vec::new();
        for (c, &id) in corners.iter().zip(ids) {
            let v = expected.iter().position(|v| v == c).unwrap_or_else(|| {
                expected.push(*c);
                expected.len() - 1
            });
            assert_eq!(id as usize, v);
        }
        assert_eq!(vertices, expected);
    }

    #[test]
    fn a_position_out_of_range_is_refused_by_validation_not_by_a_panic() {
        let c = |p: u32| Corner::new(p, 0, NONE);
        let mesh = Mesh::from_corners(vec![Vec3::ZERO; 3], vec![Vec2::ZERO], vec![], &[[c(0), c(1), c(7)]]);
        let message = mesh.validate("m.obj").unwrap_err().to_string();
        assert!(message.contains("m.obj") && message.contains("position index out of range"), "{message}");
    }

    #[test]
    fn vertices_made_by_rule_read_and_compare_as_listed_ones() {
        let listed = vec![Corner::new(0, 0, 0), Corner::new(1, 2, 3)];
        let made = VertexList { listed: listed.clone(), made: 3, next: Corner::new(5, 6, 7) };
        let all: Vec<Corner> = (0..3).map(|j| Corner::new(5 + j, 6 + j, 7 + j)).collect();
        let everything = [listed, all].concat();
        assert_eq!(made.len(), 5);
        assert_eq!(made.iter().collect::<Vec<_>>(), everything);
        assert_eq!((0..5).map(|v| made.get(v)).collect::<Vec<_>>(), everything);
        let plain = VertexList::from(everything.clone());
        assert_eq!(made, plain, "equal whatever is listed");
        assert_ne!(made, VertexList::from(everything[..4].to_vec()));
        let mut changed = made.clone();
        changed.listed_mut()[4].normal = 0;
        assert_eq!((changed.made, changed.listed.len()), (0, 5), "listed before a change");
        assert_eq!(changed.get(3), everything[3]);
        assert_eq!(changed.get(4), Corner::new(7, 8, 0));
    }

    #[test]
    fn removing_degenerate_triangles_drops_the_vertices_only_they_used() {
        let c = |p: u32| Corner::new(p, 0, NONE);
        let triangles = [[c(0), c(1), c(2)], [c(0), c(3), c(3)], [c(2), c(1), c(4)]];
        let mut mesh = Mesh::from_corners(vec![Vec3::ZERO; 5], vec![Vec2::ZERO], vec![], &triangles);
        mesh.material = Some(vec![7, 8, 9]);
        assert_eq!(mesh.vertices.len(), 5);
        assert_eq!(mesh.remove_degenerate(), 1);
        assert_eq!(mesh.corner_triangles().collect::<Vec<_>>(), vec![triangles[0], triangles[2]]);
        assert_eq!(mesh.vertices.len(), 4, "position 3's vertex goes");
        assert_eq!(mesh.material, Some(vec![7, 9]));
    }
}
