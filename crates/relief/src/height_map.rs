//! Height maps: decoding to `f32`, wrap modes and bilinear sampling.
//!
//! Input: PNG (8/16-bit), JPEG, TIFF (8/16-bit) through `image`; 32-bit
//! float TIFF through `tiff`; OpenEXR through `exr` (which, unlike `image`,
//! reads single-channel files).
//! Output: a [`HeightMap`] of heights in the units DESIGN.md fixes — 8-bit
//! value/255, 16-bit value/65535, float as stored — from the first channel.
//!
//! Invariants: rows are stored bottom-up, so texel `(i, j)` has its centre at
//! `((i + 0.5) / W, (j + 0.5) / H)` in UV space (UV origin bottom-left); every
//! texel is finite.

use std::path::Path;

use glam::{Vec2, Vec4};

use crate::error::{Error, Result};
use crate::finite::{bounds, greater, lesser, whole, whole_f64};

/// How UVs outside [0, 1] and the texels beyond the border are found.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Wrap {
    /// Tiled: texel indices are taken modulo the size. Default.
    #[default]
    Repeat,
    /// Texel indices are clamped to the border.
    Clamp,
}

impl Wrap {
    /// Maps a texel index onto `0..n`.
    #[inline]
    pub fn index(self, i: i64, n: usize) -> usize {
        match self {
            // Most lookups of untiled UVs are inside the map: no division there.
            Wrap::Repeat if (0..n as i64).contains(&i) => i as usize,
            Wrap::Repeat => i.rem_euclid(n as i64) as usize,
            Wrap::Clamp => i.clamp(0, n as i64 - 1) as usize,
        }
    }

    /// The wrapped indices of `i` and `i + 1`, with one division at most.
    #[inline]
    pub fn pair(self, i: i64, n: usize) -> (usize, usize) {
        let a = self.index(i, n);
        (a, self.step(a, i + 1, n))
    }

    /// The wrapped index of `next`, knowing `current` is that of `next - 1`
    /// (no division).
    #[inline]
    pub fn step(self, current: usize, next: i64, n: usize) -> usize {
        match self {
            Wrap::Repeat if current + 1 < n => current + 1,
            Wrap::Repeat => 0,
            Wrap::Clamp => self.index(next, n),
        }
    }
}

/// A single-channel height field, bottom row first.
#[derive(Clone, Debug, PartialEq)]
pub struct HeightMap {
    pub width: usize,
    pub height: usize,
    /// `width * height` heights, row `j` (from the bottom) at `j * width`.
    pub texels: Vec<f32>,
    pub wrap: Wrap,
    /// `(width, height)` as floats, kept: converted at each sample, they
    /// were ~1% of the error mode's instructions (the fields are public
    /// but never changed after [`HeightMap::new`]).
    size: Vec2,
}

impl HeightMap {
    /// A map from bottom-up rows; `None` when the sizes disagree or are 0.
    pub fn new(width: usize, height: usize, texels: Vec<f32>, wrap: Wrap) -> Option<Self> {
        let size = Vec2::new(width as f32, height as f32);
        (width > 0 && height > 0 && texels.len() == width * height).then_some(HeightMap {
            width,
            height,
            texels,
            wrap,
            size,
        })
    }

    /// Reads an image file; the kind is told by its content, EXR by name.
    /// Non-finite texels are an error.
    pub fn load(path: &Path, wrap: Wrap) -> Result<Self> {
        Self::load_replacing(path, wrap, None)
    }

    /// Like [`HeightMap::load`], but NaN and infinite texels become `nan`
    /// when it is given (an error otherwise).
    pub fn load_replacing(path: &Path, wrap: Wrap, nan: Option<f32>) -> Result<Self> {
        Ok(Self::load_channels(path, wrap, nan, 1)?.remove(0))
    }

    /// The first `count` channels of an image file as maps (EXR: `R G B`,
    /// else `X Y Z`, else the first ones; a grey image has one channel).
    /// Fewer channels than `count` is an error; non-finite texels too,
    /// unless `nan` replaces them.
    pub fn load_channels(path: &Path, wrap: Wrap, nan: Option<f32>, count: usize) -> Result<Vec<Self>> {
        let fail = |message: String| Error::Image { path: path.to_path_buf(), message };
        let ext = crate::io::extension(path);
        let (width, height, channels) = if ext == "exr" {
            decode_exr(path, count)?
        } else if let Some(float) = (ext == "tif" || ext == "tiff").then(|| decode_float_tiff(path, count)).flatten() {
            float
        } else {
            decode_image(path, count)?
        };
        if channels.len() < count {
            let n = channels.len();
            return Err(fail(format!("{n} channel(s), and {count} are needed (a vector map is RGB)")));
        }
        channels
            .into_iter()
            .map(|mut top_down| {
                if let Some(value) = nan {
                    top_down.iter_mut().filter(|h| !h.is_finite()).for_each(|h| *h = value);
                }
                let map =
                    from_top_down(width, height, top_down, wrap).ok_or_else(|| fail("the image is empty".into()))?;
                map.check_finite().map_err(fail)?;
                Ok(map)
            })
            .collect()
    }

    /// Decodes an image (not EXR) from memory; for fuzzing and for callers
    /// that hold the bytes. The error says what was wrong.
    pub fn from_image_bytes(bytes: Vec<u8>, wrap: Wrap) -> std::result::Result<Self, String> {
        let (width, height, mut channels) = decode_image_bytes(bytes, 1)?;
        let top_down = channels.remove(0);
        let map = from_top_down(width, height, top_down, wrap).ok_or("the image is empty")?;
        map.check_finite()?;
        Ok(map)
    }

    /// Row `j` (wrapped) of the texels.
    #[inline]
    pub fn row(&self, j: i64) -> &[f32] {
        let j = self.wrap.index(j, self.height);
        &self.texels[j * self.width..(j + 1) * self.width]
    }

    /// Height of texel `(i, j)`, wrapped.
    #[inline]
    pub fn texel(&self, i: i64, j: i64) -> f32 {
        let i = self.wrap.index(i, self.width);
        let j = self.wrap.index(j, self.height);
        self.texels[j * self.width + i]
    }

    /// Bilinear height at `uv`, between texel centres.
    pub fn sample(&self, uv: Vec2) -> f32 {
        // f64: UVs far outside [0, 1] (tiling) keep their sub-texel position.
        // Sizes through u32, as in `size`: a cast from usize is branchy.
        let (w, h) = (self.width as u32 as f64, self.height as u32 as f64);
        let (x, y) = (uv.x as f64 * w - 0.5, uv.y as f64 * h - 0.5);
        // The rounding instruction of the x86-64-v2 target these builds
        // use, where the hand-made `floor` costs a saturating cast (the
        // same value for every finite coordinate).
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = ((x - x0) as f32, (y - y0) as f32);
        // Most samples lie between texel centres of the map, where neither
        // wrap nor clamp changes an index: no index mapped (every output
        // vertex is displaced by a sample), as in `blend_inside`.
        if x0 >= 0.0 && y0 >= 0.0 && x0 < w - 1.0 && y0 < h - 1.0 {
            return self.blend_cell(whole_f64(x0) as i32, whole_f64(y0) as i32, (fx, fy));
        }
        // Tiling UVs: the same cell of the map, found by a floating-point
        // floor rather than the integer division of `Wrap::index` (13% of
        // `sample`'s CPU samples on `bench speed --uniform`, whose UVs
        // tile the map). Exact: the corner is an integer, and its quotient
        // by the size, within 2^-53 of its value relatively, cannot round
        // across an integer while the corner is below 2^53 (farther ones
        // take the general path).
        const EXACT: f64 = (1u64 << 53) as f64;
        if self.wrap == Wrap::Repeat && x0.abs() < EXACT && y0.abs() < EXACT {
            let (xi, yi) = (x0 - w * (x0 / w).floor(), y0 - h * (y0 / h).floor());
            if xi >= 0.0 && yi >= 0.0 && xi < w - 1.0 && yi < h - 1.0 {
                return self.blend_cell(whole_f64(xi) as i32, whole_f64(yi) as i32, (fx, fy));
            }
        }
        let (i0, i1) = self.wrap.pair(x0 as i64, self.width);
        let (j0, j1) = self.wrap.pair(y0 as i64, self.height);
        self.blend((i0, i1), (j0, j1), (fx, fy))
    }

    /// Bilinear height at texel-space point `p` (`uv * (W, H)`), in `f32`:
    /// for points near the map (see [`HeightMap::into_tile`]), where `f32`
    /// keeps a thousandth of a texel.
    #[inline]
    pub fn sample_texel(&self, p: Vec2) -> f32 {
        let (x, y) = (p.x - 0.5, p.y - 0.5);
        // Most points are on the map, where nothing wraps.
        let last = self.size() - Vec2::ONE;
        if x >= 0.0 && y >= 0.0 && x < last.x && y < last.y {
            return self.blend_inside(x, y);
        }
        self.blend_wrapped(x, y)
    }

    /// The blend at texel offsets `(x, y)` anywhere: indices wrap or clamp.
    fn blend_wrapped(&self, x: f32, y: f32) -> f32 {
        let (x0, y0) = (floor(x as f64) as f32, floor(y as f64) as f32);
        let (fx, fy) = (x - x0, y - y0);
        let (i0, i1) = self.wrap.pair(x0 as i64, self.width);
        let (j0, j1) = self.wrap.pair(y0 as i64, self.height);
        self.blend((i0, i1), (j0, j1), (fx, fy))
    }

    /// [`HeightMap::sample_texel`] for points known to lie in
    /// `[0.5, W - 0.5) x [0.5, H - 0.5)`, where no index wraps or clamps and
    /// the floor is a truncation: the same value, for half the work (the
    /// error test samples every half texel along triangle sides).
    #[inline]
    pub fn sample_inside(&self, p: Vec2) -> f32 {
        self.blend_inside(p.x - 0.5, p.y - 0.5)
    }

    /// The blend at texel offsets `0 <= x < W - 1`, `0 <= y < H - 1`.
    #[inline(always)]
    fn blend_inside(&self, x: f32, y: f32) -> f32 {
        // Truncated, exact here: Rust's saturating casts make one to usize
        // (and back to f32) a dozen instructions, to i32 a few, and
        // `finite::whole` one.
        let (i, j) = (whole(x) as i32, whole(y) as i32);
        self.blend_cell(i, j, (x - i as f32, y - j as f32))
    }

    /// The blend of texels `(i, j)` to `(i + 1, j + 1)` (all on the map)
    /// at fractions `f`.
    #[inline(always)]
    fn blend_cell(&self, i: i32, j: i32, f: (f32, f32)) -> f32 {
        let k = j as usize * self.width + i as usize;
        // The two rows' pairs as slices: two bounds checks, not four.
        let (r0, r1) = (&self.texels[k..k + 2], &self.texels[k + self.width..k + self.width + 2]);
        bilinear(1.0, [r0[0], r0[1]], [r1[0], r1[1]], f)
    }

    /// [`HeightMap::sample_inside`] at four points (`x`, `y` their
    /// coordinates), lane by lane the same operations, so the same bits;
    /// the arithmetic runs four wide.
    #[inline]
    pub fn sample_inside4(&self, x: Vec4, y: Vec4) -> Vec4 {
        let (x, y) = (x - Vec4::splat(0.5), y - Vec4::splat(0.5));
        // Non-negative here, so the floor is the scalar path's truncation.
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let (i, j) = (exact_index(x0), exact_index(y0));
        let w = self.width;
        let mut corners = [[0.0f32; 4]; 4];
        for lane in 0..4 {
            // One slice from the lower pair to the upper: one bounds check.
            let k = j[lane] * w + i[lane];
            let quad = &self.texels[k..k + w + 2];
            corners[0][lane] = quad[0];
            corners[1][lane] = quad[1];
            corners[2][lane] = quad[w];
            corners[3][lane] = quad[w + 1];
        }
        let [b0, b1, t0, t1] = corners.map(Vec4::from_array);
        bilinear(Vec4::ONE, [b0, b1], [t0, t1], (fx, fy))
    }

    /// The bilinear blend of texels `i0, i1` in rows `j0, j1` (already
    /// wrapped) at fractions `f`: the samplers differ only in how they find
    /// those.
    #[inline]
    fn blend(&self, (i0, i1): (usize, usize), (j0, j1): (usize, usize), f: (f32, f32)) -> f32 {
        let (r0, r1) = (&self.texels[j0 * self.width..], &self.texels[j1 * self.width..]);
        bilinear(1.0, [r0[i0], r0[i1]], [r1[i0], r1[i1]], f)
    }

    /// The map's size in texels.
    #[inline]
    fn size(&self) -> Vec2 {
        self.size
    }

    /// True when the segment `a`-`b` lies where [`HeightMap::sample_inside`]
    /// applies, with a hundredth of a texel to spare for the rounding of
    /// points between them.
    pub fn holds_inside(&self, a: Vec2, b: Vec2) -> bool {
        let lo = Vec2::new(lesser(a.x, b.x), lesser(a.y, b.y));
        let hi = Vec2::new(greater(a.x, b.x), greater(a.y, b.y));
        let top = self.size() - Vec2::splat(0.51);
        lo.cmpge(Vec2::splat(0.51)).all() && hi.cmplt(top).all()
    }

    /// Texel-space points `p` moved by whole map repeats so that their
    /// lower corner lies on the map (repeating maps; clamped ones keep
    /// them): the same heights, and index wrapping without a division.
    pub fn into_tile(&self, p: [Vec2; 3]) -> [Vec2; 3] {
        if self.wrap == Wrap::Clamp {
            return p;
        }
        let size = self.size();
        let lo = bounds(p).0;
        // Already on the map (UVs in [0, 1)): no division. `lo / size`
        // stays below 1 there, so the general path gives zero too.
        if lo.cmpge(Vec2::ZERO).all() && lo.cmplt(size).all() {
            return p;
        }
        let shift = (lo / size).floor() * size;
        if shift == Vec2::ZERO {
            return p;
        }
        p.map(|q| q - shift)
    }

    /// This map with its displacement scaled by `mask` (Blender's vertex
    /// group): each texel becomes `midlevel + m * (h - midlevel)`, `m` the
    /// mask sampled bilinearly at the texel's centre (the mask may have
    /// another size; it is placed in the same UVs). So the split tests see
    /// the masked heights too and refine nothing where the mask is black.
    pub fn masked(&self, mask: &HeightMap, midlevel: f32) -> HeightMap {
        let (w, h) = (self.width, self.height);
        let texels = (0..w * h)
            .map(|k| {
                let (i, j) = (k % w, k / w);
                let uv = Vec2::new((i as f32 + 0.5) / w as f32, (j as f32 + 0.5) / h as f32);
                midlevel + mask.sample(uv) * (self.texels[k] - midlevel)
            })
            .collect();
        HeightMap { width: w, height: h, texels, wrap: self.wrap, size: self.size }
    }

    fn check_finite(&self) -> std::result::Result<(), String> {
        match self.texels.iter().position(|h| !h.is_finite()) {
            None => Ok(()),
            Some(k) => {
                let (i, j) = (k % self.width, k / self.width);
                Err(format!(
                    "texel at column {i}, row {} (from the top) is {} (heights must be finite; --nan VALUE replaces them)",
                    self.height - 1 - j,
                    self.texels[k]
                ))
            }
        }
    }
}

/// Whole numbers `0 <= v < 2^23` as indices: adding 2^23 puts `v` in the
/// mantissa's low bits, which a saturating cast per lane would cost a dozen
/// instructions to find.
#[inline(always)]
fn exact_index(v: Vec4) -> [usize; 4] {
    (v + Vec4::splat(8_388_608.0)).to_array().map(|f| (f.to_bits() & 0x7f_ffff) as usize)
}

/// The bilinear blend of a bottom and a top pair of texels at fractions
/// `(fx, fy)`, for one sample (`f32`) or four (`Vec4`, lane by lane): one
/// formula for every sampler, so they agree to the bit.
#[inline(always)]
fn bilinear<T>(one: T, bottom: [T; 2], top: [T; 2], (fx, fy): (T, T)) -> T
where
    T: Copy + std::ops::Add<Output = T> + std::ops::Sub<Output = T> + std::ops::Mul<Output = T>,
{
    let bottom = bottom[0] * (one - fx) + bottom[1] * fx;
    let top = top[0] * (one - fx) + top[1] * fx;
    bottom * (one - fy) + top * fy
}

/// `x.floor()` without the library call that baseline x86-64 (no SSE4.1
/// rounding instruction) makes of it: sampling is the error test's inner
/// loop. Exact for |x| < 2^63; the map's texel coordinates are far smaller.
#[inline]
fn floor(x: f64) -> f64 {
    let t = x as i64 as f64;
    if t > x {
        t - 1.0
    } else {
        t
    }
}

fn from_top_down(width: usize, height: usize, mut texels: Vec<f32>, wrap: Wrap) -> Option<HeightMap> {
    if width == 0 || texels.len() != width * height {
        return None;
    }
    // Flipped in place: a copy would double the peak memory of a big map.
    for j in 0..height / 2 {
        let (top, bottom) = texels.split_at_mut((height - 1 - j) * width);
        top[j * width..(j + 1) * width].swap_with_slice(&mut bottom[..width]);
    }
    HeightMap::new(width, height, texels, wrap)
}

/// The most texels a map may have (16384 x 16384), and the most bytes an
/// EXR may decode to: beyond them a file is refused, not allocated. (PNG,
/// JPEG and TIFF also go through `image`'s and `tiff`'s own decoder
/// limits, 512 MB per allocation.)
pub const MAX_TEXELS: usize = 1 << 28;
const MAX_DECODED_BYTES: usize = 4 << 30;

/// Decoded image: width, height and up to the asked number of channels,
/// each top-down.
type Decoded = (usize, usize, Vec<Vec<f32>>);

/// Decodes with `image`, keeping up to `count` channels at their native depth.
fn decode_image(path: &Path, count: usize) -> Result<Decoded> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    decode_image_bytes(bytes, count).map_err(|message| Error::Image { path: path.to_path_buf(), message })
}

fn decode_image_bytes(bytes: Vec<u8>, count: usize) -> std::result::Result<Decoded, String> {
    // Told by content, not by name: a misnamed file still reads, and a
    // file that is no image says so.
    let format = image::guess_format(&bytes)
        .map_err(|_| "not an image in a format Relief reads (PNG, JPEG, TIFF, EXR)".to_string())?;
    let (w, h) = image::ImageReader::with_format(std::io::Cursor::new(&bytes), format)
        .into_dimensions()
        .map_err(|e| format!("cannot decode the image: {e}"))?;
    if w as u64 * h as u64 > MAX_TEXELS as u64 {
        return Err(format!("the image claims {w}x{h} pixels, more than Relief decodes ({MAX_TEXELS} texels)"));
    }
    let reader = image::ImageReader::with_format(std::io::Cursor::new(bytes), format);
    let image = reader.decode().map_err(|e| format!("cannot decode the image: {e}"))?;
    let (w, h) = (image.width() as usize, image.height() as usize);
    Ok((w, h, channels(&image, count)))
}

/// Up to `count` colour channels of any `image` pixel type (alpha is not
/// one), as DESIGN.md normalises them. `to_luma32f` would mix RGB with
/// luma weights, which the contract forbids.
fn channels(image: &image::DynamicImage, count: usize) -> Vec<Vec<f32>> {
    use image::DynamicImage as D;
    fn take<T: Copy>(raw: &[T], n: usize, colours: usize, count: usize, f: impl Fn(T) -> f32) -> Vec<Vec<f32>> {
        (0..colours.min(count)).map(|k| raw.chunks_exact(n).map(|px| f(px[k])).collect()).collect()
    }
    let n = image.color().channel_count() as usize;
    let colours = if image.color().has_color() { 3 } else { 1 };
    let (u8s, u16s) = (|v: u8| v as f32 / 255.0, |v: u16| v as f32 / 65535.0);
    match image {
        D::ImageLuma8(b) => take(b.as_raw(), n, colours, count, u8s),
        D::ImageLumaA8(b) => take(b.as_raw(), n, colours, count, u8s),
        D::ImageRgb8(b) => take(b.as_raw(), n, colours, count, u8s),
        D::ImageRgba8(b) => take(b.as_raw(), n, colours, count, u8s),
        D::ImageLuma16(b) => take(b.as_raw(), n, colours, count, u16s),
        D::ImageLumaA16(b) => take(b.as_raw(), n, colours, count, u16s),
        D::ImageRgb16(b) => take(b.as_raw(), n, colours, count, u16s),
        D::ImageRgba16(b) => take(b.as_raw(), n, colours, count, u16s),
        D::ImageRgb32F(b) => take(b.as_raw(), n, colours, count, |v| v),
        D::ImageRgba32F(b) => take(b.as_raw(), n, colours, count, |v| v),
        other => take(other.to_rgb32f().as_raw(), 3, 3, count, |v| v),
    }
}

/// Decodes a floating-point TIFF with the `tiff` crate (which `image`
/// cannot: it refuses 32-bit float grey), up to `count` channels as stored;
/// `None` for integer TIFFs, which `image` reads with the contract's scaling.
fn decode_float_tiff(path: &Path, count: usize) -> Option<Decoded> {
    use tiff::decoder::{Decoder, DecodingResult};
    let file = std::io::BufReader::new(std::fs::File::open(path).ok()?);
    let mut decoder = Decoder::new(file).ok()?;
    let (w, h) = decoder.dimensions().ok()?;
    let (w, h) = (w as usize, h as usize);
    let values: Vec<f32> = match decoder.read_image().ok()? {
        DecodingResult::F32(v) => v,
        DecodingResult::F64(v) => v.into_iter().map(|x| x as f32).collect(),
        DecodingResult::F16(v) => v.into_iter().map(f32::from).collect(),
        _ => return None,
    };
    let n = values.len() / (w * h).max(1);
    let picked = (0..n.min(count)).map(|k| values.chunks_exact(n).map(|px| px[k]).collect()).collect();
    (n > 0).then_some((w, h, picked))
}

/// Decodes the first flat layer of an EXR. One channel: `R` if present,
/// else `Y`, else the first; three: `R G B`, else `X Y Z`, else the first
/// three.
fn decode_exr(path: &Path, count: usize) -> Result<Decoded> {
    let fail = |message: String| Error::Image { path: path.to_path_buf(), message };
    // The `exr` crate allocates what the header claims before it reads a
    // pixel: a forged header would abort the process. Check it first.
    let meta = exr::meta::MetaData::read_from_file(path, false)
        .map_err(|e| fail(format!("cannot decode the EXR image: {e}")))?;
    for header in &meta.headers {
        let (w, h) = (header.layer_size.x() as u128, header.layer_size.y() as u128);
        let bytes = w * h * header.channels.list.len() as u128 * 4;
        if w * h > MAX_TEXELS as u128 || bytes > MAX_DECODED_BYTES as u128 {
            return Err(fail(format!(
                "the EXR image claims {w}x{h} pixels in {} channels, more than Relief decodes \
                 ({MAX_TEXELS} texels, {} MiB)",
                header.channels.list.len(),
                MAX_DECODED_BYTES >> 20
            )));
        }
    }
    let image = exr::prelude::read_first_flat_layer_from_file(path)
        .map_err(|e| fail(format!("cannot decode the EXR image: {e}")))?;
    let layer = &image.layer_data;
    let list = &layer.channel_data.list;
    if list.is_empty() {
        return Err(fail("the EXR image has no channels".into()));
    }
    let named = |names: &[&str]| -> Option<Vec<usize>> {
        names.iter().map(|n| list.iter().position(|c| c.name.eq(n))).collect()
    };
    let picked: Vec<usize> = match count {
        1 => vec![named(&["R"]).or_else(|| named(&["Y"])).map_or(0, |v| v[0])],
        _ => named(&["R", "G", "B"])
            .or_else(|| named(&["X", "Y", "Z"]))
            .unwrap_or_else(|| (0..list.len().min(count)).collect()),
    };
    let values = picked.iter().map(|&k| list[k].sample_data.values_as_f32().collect()).collect();
    Ok((layer.size.width(), layer.size.height(), values))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map(width: usize, height: usize, texels: &[f32], wrap: Wrap) -> HeightMap {
        HeightMap::new(width, height, texels.to_vec(), wrap).unwrap()
    }

    #[test]
    fn samples_texel_centres_exactly_with_bottom_left_origin() {
        let m = map(2, 2, &[0.0, 1.0, 2.0, 3.0], Wrap::Clamp);
        assert_eq!(m.sample(Vec2::new(0.25, 0.25)), 0.0);
        assert_eq!(m.sample(Vec2::new(0.75, 0.25)), 1.0);
        assert_eq!(m.sample(Vec2::new(0.25, 0.75)), 2.0);
        assert_eq!(m.sample(Vec2::new(0.5, 0.5)), 1.5);
    }

    #[test]
    fn uv_sampling_between_texel_centres_equals_the_wrapped_blend() {
        // `sample`'s fast path against the index mapping it skips: the same
        // bits inside, at the last texel centres and past the borders.
        let texels: Vec<f32> = (0..35).map(|k| ((k * 7919) % 13) as f32 / 13.0).collect();
        for wrap in [Wrap::Repeat, Wrap::Clamp] {
            let map = HeightMap::new(7, 5, texels.clone(), wrap).unwrap();
            let mut rng = crate::synthetic::TestRandom(3);
            let mut points: Vec<Vec2> = (0..4000).map(|_| Vec2::new(rng.unit(), rng.unit()) * 1.4 - 0.2).collect();
            points.extend([Vec2::new(6.5 / 7.0, 4.5 / 5.0), Vec2::new(0.5 / 7.0, 0.5 / 5.0), Vec2::ONE, Vec2::ZERO]);
            // Tiled UVs, near and far, the map's last texels past each
            // tile's border among them.
            points.extend((0..4000).map(|_| (Vec2::new(rng.unit(), rng.unit()) - 0.5) * 400.0));
            points.extend([Vec2::new(17.0 + 6.6 / 7.0, -3.0 + 4.7 / 5.0), Vec2::new(-1e6, 3e5), Vec2::splat(1e30)]);
            for uv in points {
                let (x, y) = (uv.x as f64 * 7.0 - 0.5, uv.y as f64 * 5.0 - 0.5);
                let (x0, y0) = (x.floor(), y.floor());
                let f = ((x - x0) as f32, (y - y0) as f32);
                let general = map.blend(wrap.pair(x0 as i64, 7), wrap.pair(y0 as i64, 5), f);
                assert_eq!(map.sample(uv).to_bits(), general.to_bits(), "{uv} {wrap:?}");
            }
        }
    }

    #[test]
    fn sampling_inside_equals_the_general_sampler() {
        let texels = (0..35).map(|k| ((k * 7919) % 13) as f32 / 13.0).collect();
        let map = HeightMap::new(7, 5, texels, Wrap::Repeat).unwrap();
        for k in 0..400 {
            let p = Vec2::new(0.52 + (k % 20) as f32 * 0.297, 0.52 + (k / 20) as f32 * 0.197);
            if map.holds_inside(p, p) {
                assert_eq!(map.sample_inside(p), map.blend_wrapped(p.x - 0.5, p.y - 0.5), "{p}");
                assert_eq!(map.sample_texel(p), map.blend_wrapped(p.x - 0.5, p.y - 0.5), "{p}");
            }
        }
        assert!(!map.holds_inside(Vec2::new(0.6, 0.6), Vec2::new(6.6, 0.6)));
    }

    #[test]
    fn wrap_modes_differ_at_the_border() {
        let texels = [0.0, 1.0, 0.0, 1.0];
        let repeat = map(2, 2, &texels, Wrap::Repeat);
        let clamp = map(2, 2, &texels, Wrap::Clamp);
        // u = 0: halfway between the last column (wrapped) and the first.
        assert_eq!(repeat.sample(Vec2::new(0.0, 0.25)), 0.5);
        assert_eq!(clamp.sample(Vec2::new(0.0, 0.25)), 0.0);
        assert_eq!(repeat.sample(Vec2::new(3.25, -0.75)), 0.0);
    }

    #[test]
    fn a_mask_scales_the_displacement_about_the_midlevel() {
        let heights = map(2, 1, &[1.0, 0.0], Wrap::Clamp);
        let mask = map(2, 1, &[0.0, 0.5], Wrap::Clamp);
        let masked = heights.masked(&mask, 0.5);
        assert_eq!(masked.texels, vec![0.5, 0.25]);
    }
}
