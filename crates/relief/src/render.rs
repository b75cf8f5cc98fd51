//! Pictures of meshes: a CPU z-buffer renderer, and the split-level image.
//!
//! Input: a mesh and a [`View`] (image size, azimuth and elevation around
//! the mesh's bounding sphere, wireframe on or off). Output: an RGB image,
//! shaded by two lights with the mesh's normals (faces' own where it has
//! none), optionally with every triangle edge drawn over it, hidden lines
//! hidden; 2x2 supersampled.
//!
//! Written by hand: the one crate that rasterises with a depth buffer
//! (`euc`) is unmaintained and does no clipping, and CRATES.md's spike
//! found it matched this ~200-line renderer pixel for pixel. The camera
//! stays outside the bounding sphere, so no triangle needs clipping.
//!
//! Invariants: the picture depends only on the mesh and the view, never on
//! the thread count (bands of rows are drawn independently, triangles in
//! mesh order, the nearer of equal depths kept by order).

use std::ops::RangeInclusive;

use glam::{Mat4, Vec2, Vec3};
use image::RgbImage;
use rayon::prelude::*;

use crate::mesh::{Mesh, NONE};

/// What to draw and from where.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    pub width: u32,
    pub height: u32,
    /// Degrees around the up axis (+Y), 0 looking from +Z.
    pub azimuth: f32,
    /// Degrees above the horizon.
    pub elevation: f32,
    pub wireframe: bool,
}

impl Default for View {
    fn default() -> Self {
        View { width: 1024, height: 768, azimuth: 30.0, elevation: 20.0, wireframe: false }
    }
}

/// Supersampling factor per axis.
const SS: u32 = 2;
/// Rows per band drawn by one worker (at the supersampled size).
const BAND: u32 = 32;
const BACKGROUND: Vec3 = Vec3::new(0.17, 0.18, 0.2);
const SURFACE: Vec3 = Vec3::new(0.82, 0.8, 0.76);
const WIRE: Vec3 = Vec3::new(0.08, 0.09, 0.12);

/// The camera that frames a bounding box from a view.
#[derive(Clone, Copy, Debug)]
pub struct Camera {
    to_clip: Mat4,
    eye: Vec3,
    /// Unit direction from the framed centre to the eye.
    toward_eye: Vec3,
}

impl Camera {
    /// Frames the box `[lo, hi]` (so "before" and "after" pictures can share one camera).
    pub fn framing(lo: Vec3, hi: Vec3, view: &View) -> Camera {
        let centre = (lo + hi) * 0.5;
        let radius = ((hi - lo).length() * 0.5).max(1e-12);
        let (az, el) = (view.azimuth.to_radians(), view.elevation.to_radians());
        let direction = Vec3::new(el.cos() * az.sin(), el.sin(), el.cos() * az.cos());
        let fov = 30f32.to_radians();
        let aspect = view.width as f32 / view.height as f32;
        let up = if direction.y.abs() > 0.99 { Vec3::Z } else { Vec3::Y };
        // The nearest distance at which every corner of the box is in the
        // picture (view space: the camera looks down -z, z toward it).
        let rotation = Mat4::look_at_rh(direction, Vec3::ZERO, up);
        let (ty, tx) = ((fov * 0.5).tan(), (fov * 0.5).tan() * aspect);
        let corners = (0..8).map(|k| {
            let pick = |bit: usize, a: f32, b: f32| if k & bit == 0 { a } else { b };
            rotation
                .transform_vector3(Vec3::new(pick(1, lo.x, hi.x), pick(2, lo.y, hi.y), pick(4, lo.z, hi.z)) - centre)
        });
        let distance = corners.fold(radius * 1e-3, |d, v| d.max(v.z + v.x.abs() / tx).max(v.z + v.y.abs() / ty)) * 1.08;
        let eye = centre + direction * distance;
        let look = Mat4::look_at_rh(eye, centre, up);
        let near = (distance - radius).max(distance * 1e-3);
        let projection = Mat4::perspective_rh(fov, aspect, near, distance + radius);
        Camera { to_clip: projection * look, eye, toward_eye: direction }
    }

    /// Frames `mesh`.
    pub fn fitting(mesh: &Mesh, view: &View) -> Camera {
        let (lo, hi) = bounds(mesh);
        Camera::framing(lo, hi, view)
    }
}

/// The mesh's bounding box.
pub fn bounds(mesh: &Mesh) -> (Vec3, Vec3) {
    let lo = mesh.positions.iter().fold(Vec3::splat(f32::INFINITY), |a, &p| a.min(p));
    let hi = mesh.positions.iter().fold(Vec3::splat(f32::NEG_INFINITY), |a, &p| a.max(p));
    if lo.is_finite() && hi.is_finite() {
        (lo, hi)
    } else {
        (Vec3::ZERO, Vec3::ONE)
    }
}

/// Renders `mesh` as `view` says, framed by `camera`.
pub fn render(mesh: &Mesh, view: &View, camera: &Camera) -> RgbImage {
    let (w, h) = (view.width * SS, view.height * SS);
    let screen: Vec<Vec3> = mesh
        .positions
        .par_iter()
        .map(|&p| {
            let c = camera.to_clip * p.extend(1.0);
            let ndc = c.truncate() / c.w;
            Vec3::new((ndc.x * 0.5 + 0.5) * w as f32, (0.5 - ndc.y * 0.5) * h as f32, ndc.z)
        })
        .collect();
    let bands = bin(mesh, &screen, h);
    let key = camera.toward_eye;
    let pixels: Vec<Vec<Vec3>> = bands
        .par_iter()
        .enumerate()
        .map(|(b, tris)| draw_band(mesh, &screen, tris, b as u32, (w, h), view.wireframe, camera, key))
        .collect();
    downsample(&pixels.concat(), view.width, view.height)
}

/// Each band's triangles, in mesh order.
fn bin(mesh: &Mesh, screen: &[Vec3], h: u32) -> Vec<Vec<u32>> {
    let count = h.div_ceil(BAND) as usize;
    let mut bands = vec![Vec::new(); count];
    for (t, tri) in mesh.corner_triangles().enumerate() {
        let ys = tri.map(|c| screen[c.position as usize].y);
        let (lo, hi) = (ys[0].min(ys[1]).min(ys[2]), ys[0].max(ys[1]).max(ys[2]));
        if !(lo.is_finite() && hi.is_finite()) || hi < 0.0 || lo >= h as f32 {
            continue;
        }
        let first = (lo.max(0.0) as u32 / BAND) as usize;
        let last = ((hi.min(h as f32 - 1.0)) as u32 / BAND) as usize;
        for band in &mut bands[first..=last.min(count - 1)] {
            band.push(t as u32);
        }
    }
    bands
}

/// Draws one band of rows; returns its pixels, row-major.
#[allow(clippy::too_many_arguments)]
fn draw_band(
    mesh: &Mesh,
    screen: &[Vec3],
    tris: &[u32],
    band: u32,
    (w, h): (u32, u32),
    wireframe: bool,
    camera: &Camera,
    key: Vec3,
) -> Vec<Vec3> {
    let (y0, y1) = (band * BAND, ((band + 1) * BAND).min(h));
    let rows = (y1 - y0) as usize;
    let mut depth = vec![f32::INFINITY; rows * w as usize];
    let mut colour = vec![BACKGROUND; rows * w as usize];
    for &t in tris {
        let tri = &mesh.corners(t as usize);
        let p = tri.map(|c| screen[c.position as usize]);
        let world = tri.map(|c| mesh.positions[c.position as usize]);
        let face = (world[1] - world[0]).cross(world[2] - world[0]).normalize_or_zero();
        let normals = tri.map(|c| match c.normal {
            NONE => face,
            n => mesh.normals.get(n as usize).copied().unwrap_or(face),
        });
        let area = edge(p[0], p[1], p[2]);
        if area.abs() < 1e-12 || !area.is_finite() {
            continue;
        }
        let lengths =
            [(p[2] - p[1]).truncate().length(), (p[0] - p[2]).truncate().length(), (p[1] - p[0]).truncate().length()];
        let Some((columns, rows)) = pixel_box(&p, w, y0..y1) else {
            continue;
        };
        let view_dir = (camera.eye - (world[0] + world[1] + world[2]) / 3.0).normalize_or_zero();
        for y in rows {
            for x in columns.clone() {
                let Some(e) = cover(&p, area, x, y) else {
                    continue;
                };
                let b = e.map(|v| v / area);
                let z = b[0] * p[0].z + b[1] * p[1].z + b[2] * p[2].z;
                let k = (y - y0) as usize * w as usize + x as usize;
                if z >= depth[k] {
                    continue;
                }
                depth[k] = z;
                let n = (normals[0] * b[0] + normals[1] * b[1] + normals[2] * b[2]).normalize_or_zero();
                let mut c = shade(n, view_dir, key);
                if wireframe {
                    // Pixels from the nearest edge: the edge function over the edge's length.
                    let d = (0..3).map(|i| e[i].abs() / lengths[i].max(1e-12)).fold(f32::INFINITY, f32::min);
                    let ink = (1.5 - d).clamp(0.0, 1.0);
                    c = c.lerp(WIRE, ink * 0.85);
                }
                colour[k] = c;
            }
        }
    }
    colour
}

/// The columns (of `0..width`) and rows (of `rows`) whose pixel centres
/// the screen triangle `p` may cover; `None` when it misses them all.
fn pixel_box(
    p: &[Vec3; 3],
    width: u32,
    rows: std::ops::Range<u32>,
) -> Option<(RangeInclusive<u32>, RangeInclusive<u32>)> {
    let lo = p[0].min(p[1]).min(p[2]);
    let hi = p[0].max(p[1]).max(p[2]);
    let (x0, x1) = (lo.x.floor().max(0.0) as i64, (hi.x.ceil() as i64).min(width as i64 - 1));
    let (y0, y1) = (lo.y.floor().max(rows.start as f32) as i64, (hi.y.ceil() as i64).min(rows.end as i64 - 1));
    (x0 <= x1 && y0 <= y1).then_some((x0 as u32..=x1 as u32, y0 as u32..=y1 as u32))
}

/// The edge functions at pixel `(x, y)`'s centre when it is inside `p`
/// (of signed doubled area `area`, either winding).
fn cover(p: &[Vec3; 3], area: f32, x: u32, y: u32) -> Option<[f32; 3]> {
    let q = Vec3::new(x as f32 + 0.5, y as f32 + 0.5, 0.0);
    let e = [edge(p[1], p[2], q), edge(p[2], p[0], q), edge(p[0], p[1], q)];
    let inside = if area >= 0.0 { e.iter().all(|&v| v >= 0.0) } else { e.iter().all(|&v| v <= 0.0) };
    inside.then_some(e)
}

/// Twice the signed area of `(a, b, c)` in screen space.
fn edge(a: Vec3, b: Vec3, c: Vec3) -> f32 {
    (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x)
}

/// Two-sided Lambert: a key light from above the camera, a fill from it.
fn shade(n: Vec3, view_dir: Vec3, key: Vec3) -> Vec3 {
    let n = if n.dot(view_dir) < 0.0 { -n } else { n };
    let key_light = (key + Vec3::Y * 0.6).normalize_or_zero();
    let diffuse = 0.65 * n.dot(key_light).max(0.0) + 0.3 * n.dot(view_dir).max(0.0);
    SURFACE * (0.12 + diffuse)
}

/// Averages each SS x SS block into one pixel.
fn downsample(pixels: &[Vec3], width: u32, height: u32) -> RgbImage {
    let w = (width * SS) as usize;
    RgbImage::from_fn(width, height, |x, y| {
        let mut sum = Vec3::ZERO;
        for dy in 0..SS {
            for dx in 0..SS {
                sum += pixels[(y * SS + dy) as usize * w + (x * SS + dx) as usize];
            }
        }
        let c = (sum / (SS * SS) as f32).clamp(Vec3::ZERO, Vec3::ONE) * 255.0;
        image::Rgb([c.x.round() as u8, c.y.round() as u8, c.z.round() as u8])
    })
}

/// The split level of each triangle drawn over the UV layout: each output
/// triangle filled in UV space with a colour from a ramp, coarse (dark
/// blue) to fine (yellow), `levels[t]` being triangle `t`'s level; the
/// square `[0,1]^2` (or the UVs' bounds, if wider) fills the image.
pub fn level_image(mesh: &Mesh, levels: &[u8], size: u32) -> RgbImage {
    let lo = mesh.uvs.iter().fold(Vec2::ZERO, |a, &t| a.min(t));
    let hi = mesh.uvs.iter().fold(Vec2::ONE, |a, &t| a.max(t));
    let span = (hi - lo).max_element().max(1e-12);
    let top = levels.iter().copied().max().unwrap_or(0).max(1) as f32;
    let to_px = |t: Vec2| Vec3::new((t.x - lo.x) / span * size as f32, (1.0 - (t.y - lo.y) / span) * size as f32, 0.0);
    let mut image = RgbImage::from_pixel(size, size, image::Rgb([24, 26, 30]));
    for (t, tri) in mesh.corner_triangles().enumerate() {
        let p = tri.map(|c| to_px(mesh.uvs[c.uv as usize]));
        let colour = ramp(levels.get(t).copied().unwrap_or(0) as f32 / top);
        fill(&mut image, p, colour);
    }
    image
}

/// A dark-blue to yellow ramp over `[0, 1]`.
fn ramp(x: f32) -> image::Rgb<u8> {
    let stops =
        [Vec3::new(0.1, 0.12, 0.4), Vec3::new(0.1, 0.55, 0.6), Vec3::new(0.45, 0.8, 0.3), Vec3::new(0.98, 0.9, 0.2)];
    let s = x.clamp(0.0, 1.0) * (stops.len() - 1) as f32;
    let i = (s.floor() as usize).min(stops.len() - 2);
    let c = stops[i].lerp(stops[i + 1], s - i as f32) * 255.0;
    image::Rgb([c.x as u8, c.y as u8, c.z as u8])
}

/// Fills a screen-space triangle (pixel centres inside), no depth.
fn fill(image: &mut RgbImage, p: [Vec3; 3], colour: image::Rgb<u8>) {
    let area = edge(p[0], p[1], p[2]);
    let Some((columns, rows)) = pixel_box(&p, image.width(), 0..image.height()) else {
        return;
    };
    for y in rows {
        for x in columns.clone() {
            if cover(&p, area, x, y).is_some() {
                image.put_pixel(x, y, colour);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::Corner;

    fn square() -> Mesh {
        let positions = vec![
            Vec3::new(-1.0, -1.0, 0.0),
            Vec3::new(1.0, -1.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(-1.0, 1.0, 0.0),
        ];
        let uvs = vec![Vec2::ZERO, Vec2::X, Vec2::ONE, Vec2::Y];
        let triangles = vec![[0, 1, 2].map(|k| Corner::new(k, k, NONE)), [0, 2, 3].map(|k| Corner::new(k, k, NONE))];
        Mesh { positions, uvs, ..Mesh::default() }.with_corners(&triangles)
    }

    #[test]
    fn a_square_seen_face_on_fills_the_middle_and_not_the_corners() {
        let view = View { width: 64, height: 64, azimuth: 0.0, elevation: 0.0, wireframe: false };
        let mesh = square();
        let image = render(&mesh, &view, &Camera::fitting(&mesh, &view));
        let bg = downsample(&[BACKGROUND; 4], 1, 1).get_pixel(0, 0).0;
        assert_ne!(image.get_pixel(32, 32).0, bg, "the square covers the centre");
        assert_eq!(image.get_pixel(0, 0).0, bg, "the corner is background");
    }

    #[test]
    fn the_wireframe_darkens_the_diagonal() {
        let view = View { width: 64, height: 64, azimuth: 0.0, elevation: 0.0, wireframe: true };
        let mesh = square();
        let camera = Camera::fitting(&mesh, &view);
        let (plain, wired) =
            (render(&mesh, &View { wireframe: false, ..view }, &camera), render(&mesh, &view, &camera));
        let sum = |p: &image::Rgb<u8>| p.0.iter().map(|&c| c as u32).sum::<u32>();
        assert!(sum(wired.get_pixel(32, 32)) < sum(plain.get_pixel(32, 32)), "the diagonal runs through the centre");
        assert_eq!(wired.get_pixel(40, 20), plain.get_pixel(40, 20), "away from edges nothing changes");
    }

    #[test]
    fn levels_colour_the_uv_layout() {
        let mesh = square();
        let image = level_image(&mesh, &[0, 3], 32);
        assert_ne!(image.get_pixel(28, 20), image.get_pixel(4, 12));
    }
}
