//! UDIM tile sets: many maps, one per unit square of UV space.
//!
//! Input: a path pattern with `<UDIM>` where the tile number goes
//! (`height.<UDIM>.exr`); tile `1001 + u + 10 v` covers UVs `[u, u+1) x
//! [v, v+1)`, `u` in 0..10. Output: one [`HeightMap`] atlas and the
//! [`Tiles`] layout, so every later stage samples one map.
//!
//! The atlas holds the tiles side by side in a grid of `cols x rows` slots,
//! both powers of two, and the mesh's UVs are divided by `(cols, rows)` for
//! the pipeline and multiplied back after it: scaling by a power of two is
//! exact in floating point, so the output's UVs are bit for bit those a
//! single map would give. Tiles that touch are sampled as one continuous
//! map (what painting across tiles makes), and a triangle may straddle
//! them; a triangle reaching into a tile that has no file is an error.
//!
//! Invariants: every tile has the same size; the atlas wraps by clamping.

use std::path::{Path, PathBuf};

use glam::Vec2;

use crate::error::{Error, Result};
use crate::height_map::{HeightMap, Wrap};
use crate::mesh::Mesh;

/// Where the tiles sit in the atlas.
#[derive(Clone, Debug, PartialEq)]
pub struct Tiles {
    /// Slots across and down, powers of two.
    pub cols: u32,
    pub rows: u32,
    /// Which slots have a tile, row-major from the bottom.
    pub present: Vec<bool>,
    /// The pattern, for error messages.
    pub pattern: String,
}

/// The marker a map path holds when it names a tile set.
pub const MARKER: &str = "<UDIM>";

/// True when `path` names a UDIM tile set.
pub fn is_pattern(path: &Path) -> bool {
    path.to_string_lossy().contains(MARKER)
}

/// Loads every tile the pattern matches into one atlas.
pub fn load(pattern: &Path, nan: Option<f32>) -> Result<(HeightMap, Tiles)> {
    let text = pattern.to_string_lossy().into_owned();
    let fail = |message: String| Error::Image { path: pattern.to_path_buf(), message };
    let tiles = find_tiles(pattern).map_err(fail)?;
    if tiles.is_empty() {
        return Err(fail("no tile matches (looked for 1001..1100 in place of <UDIM>)".into()));
    }
    let maps: Vec<(u32, HeightMap)> = tiles
        .iter()
        .map(|(number, path)| HeightMap::load_replacing(path, Wrap::Clamp, nan).map(|m| (*number, m)))
        .collect::<Result<_>>()?;
    let (w, h) = (maps[0].1.width, maps[0].1.height);
    if let Some((n, m)) = maps.iter().find(|(_, m)| (m.width, m.height) != (w, h)) {
        let first = tiles[0].0;
        return Err(fail(format!(
            "tile {n} is {}x{}, tile {first} is {w}x{h} (the tiles of a set must share one size)",
            m.width, m.height
        )));
    }
    let (max_u, max_v) = maps.iter().fold((0, 0), |(a, b), (n, _)| (a.max((n - 1001) % 10), b.max((n - 1001) / 10)));
    let (cols, rows) = ((max_u + 1).next_power_of_two(), (max_v + 1).next_power_of_two());
    let mut present = vec![false; (cols * rows) as usize];
    let (aw, ah) = (w * cols as usize, h * rows as usize);
    // Four times one map's limit: ten 4096^2 tiles in a row fit (16 slots).
    if (aw as u128) * (ah as u128) > 4 * crate::height_map::MAX_TEXELS as u128 {
        return Err(fail(format!("the tiles' atlas would be {aw}x{ah} texels, more than Relief holds")));
    }
    let mut texels = vec![0.0f32; aw * ah];
    for (n, map) in &maps {
        let (u, v) = ((n - 1001) % 10, (n - 1001) / 10);
        present[(v * cols + u) as usize] = true;
        for j in 0..h {
            let row = (v as usize * h + j) * aw + u as usize * w;
            texels[row..row + w].copy_from_slice(&map.texels[j * w..(j + 1) * w]);
        }
    }
    pad_missing(&mut texels, (w, h), (cols, rows), &present);
    let atlas = HeightMap::new(aw, ah, texels, Wrap::Clamp).ok_or_else(|| fail("the tiles are empty".into()))?;
    Ok((atlas, Tiles { cols, rows, present, pattern: text }))
}

/// Bilinear sampling reaches half a texel past a tile's edge: where the
/// slot there has no tile, copy the tile's edge texels into the slot's
/// adjacent line, so a tile's border is sampled as if clamped (never mixed
/// with the empty slot's zeros).
fn pad_missing(texels: &mut [f32], (w, h): (usize, usize), (cols, rows): (u32, u32), present: &[bool]) {
    let aw = w * cols as usize;
    let has = |u: i64, v: i64| {
        u >= 0 && v >= 0 && u < cols as i64 && v < rows as i64 && present[(v * cols as i64 + u) as usize]
    };
    for v in 0..rows as i64 {
        for u in 0..cols as i64 {
            if has(u, v) {
                continue;
            }
            let (x0, y0) = (u as usize * w, v as usize * h);
            for j in 0..h {
                let row = (y0 + j) * aw;
                if has(u - 1, v) {
                    texels[row + x0] = texels[row + x0 - 1];
                }
                if has(u + 1, v) {
                    texels[row + x0 + w - 1] = texels[row + x0 + w];
                }
            }
            for i in 0..w {
                if has(u, v - 1) {
                    texels[y0 * aw + x0 + i] = texels[(y0 - 1) * aw + x0 + i];
                }
                if has(u, v + 1) {
                    texels[(y0 + h - 1) * aw + x0 + i] = texels[(y0 + h) * aw + x0 + i];
                }
            }
        }
    }
}

/// The tiles beside the pattern: `(number, path)` in number order.
fn find_tiles(pattern: &Path) -> std::result::Result<Vec<(u32, PathBuf)>, String> {
    let name = pattern.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let (prefix, suffix) = name.split_once(MARKER).ok_or("the <UDIM> marker must be in the file name")?;
    let folder = match pattern.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let entries = std::fs::read_dir(&folder).map_err(|e| format!("cannot list {}: {e}", folder.display()))?;
    let mut tiles: Vec<(u32, PathBuf)> = entries
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let file = e.file_name().to_string_lossy().into_owned();
            let digits = file.strip_prefix(prefix)?.strip_suffix(suffix)?;
            let n: u32 = digits.parse().ok().filter(|_| digits.len() == 4)?;
            (1001..=1100).contains(&n).then(|| (n, folder.join(&file)))
        })
        .collect();
    tiles.sort();
    Ok(tiles)
}

impl Tiles {
    /// The scale from UDIM UVs to atlas UVs.
    fn scale(&self) -> Vec2 {
        Vec2::new(self.cols as f32, self.rows as f32)
    }

    /// `mesh` with UVs in atlas space, after checking that every triangle
    /// lies in tiles that exist.
    pub fn to_atlas(&self, mesh: &Mesh) -> Result<Mesh> {
        for (t, tri) in mesh.corner_triangles().enumerate() {
            let uvs = tri.map(|c| mesh.uvs[c.uv as usize]);
            self.check_triangle(t, &uvs).map_err(|m| Error::mesh("mesh", m))?;
        }
        let mut out = mesh.clone();
        let scale = self.scale();
        out.uvs.iter_mut().for_each(|t| *t /= scale);
        Ok(out)
    }

    /// `mesh` (a pipeline output) with UVs back in UDIM space.
    pub fn from_atlas(&self, mut mesh: Mesh) -> Mesh {
        let scale = self.scale();
        mesh.uvs.iter_mut().for_each(|t| *t *= scale);
        mesh
    }

    fn check_triangle(&self, t: usize, uvs: &[Vec2; 3]) -> std::result::Result<(), String> {
        let lo = uvs[0].min(uvs[1]).min(uvs[2]);
        let hi = uvs[0].max(uvs[1]).max(uvs[2]);
        // A corner on a tile's right or top edge belongs to that tile.
        let first = lo.floor();
        let last = (hi.ceil() - Vec2::ONE).max(first);
        if first.x < 0.0 || first.y < 0.0 || last.x > 9.0 {
            return Err(format!("triangle {t} has UVs outside the UDIM range (u in 0..10, v >= 0): {lo} to {hi}"));
        }
        for v in first.y as u32..=last.y as u32 {
            for u in first.x as u32..=last.x as u32 {
                let present = u < self.cols && v < self.rows && self.present[(v * self.cols + u) as usize];
                if !present {
                    let file = self.pattern.replace(MARKER, &(1001 + u + 10 * v).to_string());
                    return Err(format!(
                        "triangle {t} lies in UDIM tile {}, which has no file ({file})",
                        1001 + u + 10 * v
                    ));
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::Corner;

    fn write_tile(dir: &Path, n: u32, value: u16) {
        let img = image::ImageBuffer::<image::Luma<u16>, _>::from_pixel(4, 4, image::Luma([value]));
        img.save(dir.join(format!("h.{n}.png"))).unwrap();
    }

    fn quad_at(u0: f32) -> Mesh {
        let uvs = vec![Vec2::new(u0, 0.0), Vec2::new(u0 + 1.0, 0.0), Vec2::new(u0, 1.0)];
        let positions = vec![glam::Vec3::ZERO, glam::Vec3::X, glam::Vec3::Y];
        let triangles = vec![[0, 1, 2].map(|k| Corner::new(k, k, crate::mesh::NONE))];
        Mesh { positions, uvs, ..Mesh::default() }.with_corners(&triangles)
    }

    #[test]
    fn tiles_land_in_their_slots_and_uvs_scale_exactly() {
        let dir = tempfile::tempdir().unwrap();
        write_tile(dir.path(), 1001, 0);
        write_tile(dir.path(), 1003, 65535);
        write_tile(dir.path(), 1011, 32768);
        let (atlas, tiles) = load(&dir.path().join("h.<UDIM>.png"), None).unwrap();
        assert_eq!((tiles.cols, tiles.rows), (4, 2));
        assert_eq!((atlas.width, atlas.height), (16, 8));
        let mesh = quad_at(2.0);
        let scaled = tiles.to_atlas(&mesh).unwrap();
        // Beside the empty slot of 1002, tile 1003's border reads as clamped.
        assert_eq!(atlas.sample(scaled.uvs[0] + Vec2::new(0.01, 0.5) / tiles.scale()), 1.0);
        assert_eq!(atlas.sample(Vec2::new(0.5, 1.5) / tiles.scale()), 32768.0 / 65535.0);
        assert_eq!(tiles.from_atlas(scaled).uvs, mesh.uvs);
        let e = tiles.to_atlas(&quad_at(1.0)).unwrap_err().to_string();
        assert!(e.contains("tile 1002, which has no file") && e.contains("h.1002.png"), "{e}");
        assert!(tiles.to_atlas(&quad_at(-0.5)).is_err());
    }

    #[test]
    fn a_missing_set_and_mixed_sizes_are_named() {
        let dir = tempfile::tempdir().unwrap();
        assert!(load(&dir.path().join("h.<UDIM>.png"), None).unwrap_err().to_string().contains("no tile matches"));
        write_tile(dir.path(), 1001, 0);
        image::ImageBuffer::<image::Luma<u16>, _>::new(8, 8).save(dir.path().join("h.1002.png")).unwrap();
        let e = load(&dir.path().join("h.<UDIM>.png"), None).unwrap_err().to_string();
        assert!(e.contains("tile 1002 is 8x8, tile 1001 is 4x4"), "{e}");
    }
}
