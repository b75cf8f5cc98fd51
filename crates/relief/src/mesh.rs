//! The mesh model shared by every stage.
//!
//! Positions are shared between triangles; UVs and normals are per corner
//! (wedges), so UV seams and creases are data, not special cases. Triangles
//! are `[Corner; 3]` in counter-clockwise order, indices are `u32`.
//!
//! Invariants of a mesh that passed [`Mesh::validate`]: every index is in
//! range, every coordinate is finite, every corner has a UV, and no triangle
//! repeats a position.

use glam::{Vec2, Vec3};

use crate::error::{Error, Result};

/// Index value meaning "this corner has no such attribute".
pub const NONE: u32 = u32::MAX;

/// One triangle corner: indices into the mesh's attribute arrays.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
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
}

/// A triangle mesh with shared positions and per-corner UVs and normals.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    pub positions: Vec<Vec3>,
    pub uvs: Vec<Vec2>,
    pub normals: Vec<Vec3>,
    pub triangles: Vec<[Corner; 3]>,
    /// Smoothing group of each triangle (0 = off: flat), when the source
    /// said anything about smoothing (OBJ `s` lines); `None` otherwise.
    pub smoothing: Option<Vec<u32>>,
    /// Material of each triangle (an index into the file's material list),
    /// when the source named any; `None` otherwise. Carried to the output
    /// triangles each base triangle makes.
    pub material: Option<Vec<u32>>,
}

impl Mesh {
    /// True when every corner has a normal.
    pub fn has_normals(&self) -> bool {
        self.triangles.iter().flatten().all(|c| c.normal != NONE && (c.normal as usize) < self.normals.len())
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
            self.check_triangle(what, t, tri)?;
        }
        if self.smoothing.as_ref().is_some_and(|g| g.len() != self.triangles.len()) {
            return Err(Error::mesh(what, "smoothing groups do not match the triangles"));
        }
        if self.material.as_ref().is_some_and(|m| m.len() != self.triangles.len()) {
            return Err(Error::mesh(what, "materials do not match the triangles"));
        }
        Ok(())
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
            .triangles
            .iter()
            .map(|[a, b, c]| a.position != b.position && b.position != c.position && c.position != a.position)
            .collect();
        let removed = keep.iter().filter(|k| !**k).count();
        if removed > 0 {
            let mut it = keep.iter();
            self.triangles.retain(|_| *it.next().unwrap());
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
        self.triangles.extend(other.triangles.iter().map(|t| {
            t.map(|c| Corner::new(shift(c.position, base[0]), shift(c.uv, base[1]), shift(c.normal, base[2])))
        }));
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
        self.positions[self.triangles[t][k].position as usize]
    }

    /// Total 3D area and total (absolute) UV area of the triangles, in f64
    /// so that coordinates near 1e-30 or 1e30 neither underflow nor overflow.
    pub fn areas(&self) -> (f64, f64) {
        let mut area = 0.0f64;
        let mut uv_area = 0.0f64;
        for tri in &self.triangles {
            let [a, b, c] = tri.map(|k| self.positions[k.position as usize].as_dvec3());
            area += 0.5 * (b - a).cross(c - a).length();
            let [ta, tb, tc] = tri.map(|k| self.uvs[k.uv as usize].as_dvec2());
            uv_area += 0.5 * (tb - ta).perp_dot(tc - ta).abs();
        }
        (area, uv_area)
    }
}

fn check_finite(what: &str, kind: &str, values: impl Iterator<Item = [f32; 3]>) -> Result<()> {
    for (i, v) in values.enumerate() {
        if v.iter().any(|x| !x.is_finite()) {
            return Err(Error::mesh(what, format!("{kind} {} is not a finite number", i + 1)));
        }
    }
    Ok(())
}
