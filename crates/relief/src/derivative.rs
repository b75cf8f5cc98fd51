//! The seed's derivative map: per texel, the largest angle between the
//! normals of a fan of 8 triangles over its 3x3 neighbourhood.
//!
//! Input: a [`HeightMap`] and a height scale `s` (texels per unit of height;
//! DESIGN.md: `strength / texel_size` by default, see [`height_scale`]).
//! Output: a [`DerivativeMap`] of the same size, in radians, in [0, pi].
//!
//! Follows "Determining Triangle Subdivision" in the seed: the 3x3 block is
//! a height field with unit texel spacing; a fan of 8 triangles joins the
//! centre to its 8 neighbours, and the texel's value is the greatest angle
//! between the normals of any two of them. A plane (flat or a ramp) gives 0.
//! The map's wrap mode supplies the neighbours at the border.

use std::path::Path;

use glam::Vec3;
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::height_map::{HeightMap, Wrap};
use crate::mesh::Mesh;

/// The eight neighbours in counter-clockwise order, so that consecutive
/// pairs form the fan's triangles with upward normals.
const RING: [(i64, i64); 8] = [(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1)];

/// Per-texel derivative values, laid out like the height map.
#[derive(Clone, Debug, PartialEq)]
pub struct DerivativeMap {
    pub width: usize,
    pub height: usize,
    /// Radians, row `j` from the bottom at `j * width`.
    pub values: Vec<f32>,
    pub wrap: Wrap,
}

impl DerivativeMap {
    /// Computes the map for heights scaled by `scale` (texels per unit of h).
    pub fn new(map: &HeightMap, scale: f32) -> Self {
        let scale = scale.abs();
        let mut values = vec![0.0f32; map.width * map.height];
        values.par_chunks_mut(map.width).enumerate().for_each(|(j, row)| {
            for (i, value) in row.iter_mut().enumerate() {
                *value = texel_derivative(map, i as i64, j as i64, scale);
            }
        });
        DerivativeMap { width: map.width, height: map.height, values, wrap: map.wrap }
    }

    /// The value of texel `(i, j)`, wrapped.
    #[inline]
    pub fn get(&self, i: i64, j: i64) -> f32 {
        let i = self.wrap.index(i, self.width);
        let j = self.wrap.index(j, self.height);
        self.values[j * self.width + i]
    }

    /// The largest value.
    pub fn max(&self) -> f32 {
        self.values.iter().fold(0.0, |a, &b| a.max(b))
    }

    /// Writes the map as an image, like the seed's figures: `.exr` keeps the
    /// radians as 32-bit floats; other extensions (PNG, TIFF) get 16-bit grey
    /// scaled so that white is [`DerivativeMap::max`]. Top row first.
    pub fn save(&self, path: &Path) -> Result<()> {
        let rows = self.values.chunks_exact(self.width).rev();
        let (w, h) = (self.width as u32, self.height as u32);
        let ext = crate::io::extension(path);
        let image: image::DynamicImage = if ext == "exr" {
            let rgb: Vec<f32> = rows.flatten().flat_map(|&v| [v, v, v]).collect();
            image::Rgb32FImage::from_raw(w, h, rgb).expect("sizes agree").into()
        } else {
            let max = self.max().max(f32::MIN_POSITIVE);
            let grey: Vec<u16> = rows.flatten().map(|&v| (v / max * 65535.0).round() as u16).collect();
            image::ImageBuffer::<image::Luma<u16>, _>::from_raw(w, h, grey).expect("sizes agree").into()
        };
        let format = image::ImageFormat::from_extension(&ext).ok_or_else(|| Error::Image {
            path: path.to_path_buf(),
            message: "unknown image extension (use .png, .tif or .exr)".into(),
        })?;
        crate::io::write_image(path, &image, format)
    }
}

/// The seed's measure at texel `(i, j)`: the largest angle between the
/// normals of the fan's triangles, the heights multiplied by `scale`.
pub fn texel_derivative(map: &HeightMap, i: i64, j: i64, scale: f32) -> f32 {
    let centre = map.texel(i, j) * scale;
    let point = |(di, dj): (i64, i64)| Vec3::new(di as f32, dj as f32, map.texel(i + di, j + dj) * scale - centre);
    let ring = RING.map(point);
    let normals: [Vec3; 8] = std::array::from_fn(|k| ring[k].cross(ring[(k + 1) % 8]).normalize());
    largest_angle(&normals)
}

/// The largest angle between any two of `normals` (unit vectors). Pairs
/// are compared by chord length `|a - b|`, which grows with the angle over
/// all of [0, pi] and, unlike a dot product near 1, keeps its precision for
/// the tiny angles of gentle maps; the angle is `2 asin(|a - b| / 2)`.
fn largest_angle(normals: &[Vec3; 8]) -> f32 {
    let mut chord2 = 0.0f32;
    for a in 0..8 {
        for b in a + 1..8 {
            chord2 = chord2.max((normals[a] - normals[b]).length_squared());
        }
    }
    2.0 * (chord2.sqrt() * 0.5).min(1.0).asin()
}

/// The mesh's mean world length of one texel: sqrt(3D area / UV area),
/// divided by sqrt(W * H) (DESIGN.md). `None` when the mesh has no UV area.
pub fn texel_size(mesh: &Mesh, map: &HeightMap) -> Option<f64> {
    let (area, uv_area) = mesh.areas();
    (uv_area > 0.0 && area > 0.0).then(|| (area / uv_area).sqrt() / ((map.width * map.height) as f64).sqrt())
}

/// DESIGN.md's default height scale: `strength / texel_size`, in texels per
/// unit of height.
pub fn height_scale(strength: f32, texel_size: f64) -> f32 {
    (strength as f64 / texel_size) as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 3x3 map (rows given top first, as drawn) and its centre's value.
    fn centre(rows_top_first: [[f32; 3]; 3], scale: f32) -> f32 {
        let texels: Vec<f32> = rows_top_first.iter().rev().flatten().copied().collect();
        let map = HeightMap::new(3, 3, texels, Wrap::Clamp).unwrap();
        texel_derivative(&map, 1, 1, scale)
    }

    #[test]
    fn planes_give_zero() {
        assert_eq!(centre([[0.5; 3]; 3], 10.0), 0.0);
        let ramp = [[0.0, 1.0, 2.0], [0.0, 1.0, 2.0], [0.0, 1.0, 2.0]];
        assert!(centre(ramp, 3.0) < 1e-6);
        let diagonal = [[2.0, 3.0, 4.0], [1.0, 2.0, 3.0], [0.0, 1.0, 2.0]];
        assert!(centre(diagonal, 1.0) < 1e-6);
    }

    #[test]
    fn a_step_gives_the_angle_of_its_riser() {
        // Right column raised by 1: the fan's right triangles lean at 45 deg.
        let step = [[0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0]];
        assert!((centre(step, 1.0) - std::f32::consts::FRAC_PI_4).abs() < 1e-6);
        // Scaled by 2 the riser's normal is (-2, 0, 1): atan(2) from vertical.
        assert!((centre(step, 2.0) - 2f32.atan()).abs() < 1e-6);
    }

    #[test]
    fn a_ridge_gives_a_right_angle() {
        // z = |x|: the two flanks' normals (-1,0,1) and (1,0,1) are 90 deg apart.
        let ridge = [[1.0, 0.0, 1.0], [1.0, 0.0, 1.0], [1.0, 0.0, 1.0]];
        assert!((centre(ridge, 1.0) - std::f32::consts::FRAC_PI_2).abs() < 1e-6);
        // A point peak: opposite flanks (-1,0,1)/(1,0,1) again 90 deg apart.
        let peak = [[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]];
        assert!((centre(peak, 1.0) - std::f32::consts::FRAC_PI_2).abs() < 1e-6);
    }

    #[test]
    fn scale_sign_does_not_matter() {
        let step = [[0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0]];
        assert_eq!(centre(step, 1.0), centre(step, -1.0));
    }
}
