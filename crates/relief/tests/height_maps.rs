//! Every height-map kind of the contract decodes to DESIGN.md's values:
//! 8-bit v/255, 16-bit v/65535, float as stored, first channel, rows
//! bottom-up. Real files (a 16-bit PNG and single- and three-channel EXRs of
//! the same elevation model) and files written here by the `image` crate.

use std::path::Path;

use relief::{HeightMap, Wrap};

fn fixture(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(name)
}

#[test]
fn a_16_bit_png_and_float_exrs_of_one_dem_agree() {
    let png = HeightMap::load(&fixture("dem_jacksboro_u16.png"), Wrap::Clamp).unwrap();
    let grey = HeightMap::load(&fixture("dem_jacksboro_norm_f32_Y.exr"), Wrap::Clamp).unwrap();
    let rgb = HeightMap::load(&fixture("dem_jacksboro_norm_f32_rgb.exr"), Wrap::Clamp).unwrap();
    assert_eq!((png.width, png.height), (403, 344));
    assert_eq!((grey.width, grey.height), (403, 344));
    assert_eq!(grey.texels, rgb.texels);
    let worst = png.texels.iter().zip(&grey.texels).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    // u16 = round(e * 65535): within half a step of the float value.
    assert!(worst <= 1.0 / 131070.0 + 1e-7, "{worst}");
    assert!(png.texels.iter().all(|&h| (0.0..=1.0).contains(&h)));
}

/// A 4x2 image whose top-left pixel is `top_left` and the rest 0, saved in
/// `format`; returns the decoded map.
fn round_trip(dir: &Path, name: &str, image: image::DynamicImage) -> HeightMap {
    let path = dir.join(name);
    image.save(&path).unwrap();
    HeightMap::load(&path, Wrap::Repeat).unwrap()
}

#[test]
fn png_tiff_and_jpeg_decode_to_the_contract_units() {
    let dir = tempfile::tempdir().unwrap();
    let mut g8 = image::GrayImage::new(4, 2);
    g8.put_pixel(0, 0, image::Luma([51]));
    let mut g16 = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::new(4, 2);
    g16.put_pixel(0, 0, image::Luma([13107]));
    let mut rgb = image::RgbImage::new(4, 2);
    rgb.put_pixel(0, 0, image::Rgb([51, 255, 255]));
    for (name, img) in [
        ("g8.png", image::DynamicImage::from(g8.clone())),
        ("g16.png", g16.clone().into()),
        ("g8.tif", g8.clone().into()),
        ("g16.tif", g16.into()),
        ("rgb.png", rgb.into()),
    ] {
        let map = round_trip(dir.path(), name, img);
        // The top-left pixel is texel (0, H-1): rows are stored bottom-up.
        assert_eq!(map.texels[map.width], 0.2, "{name}");
        assert_eq!(map.texels[0], 0.0, "{name}");
        assert_eq!(map.texels.iter().filter(|&&v| v != 0.0).count(), 1, "{name}: first channel only");
    }
    let mut flat = image::GrayImage::new(8, 8);
    flat.pixels_mut().for_each(|p| *p = image::Luma([128]));
    let jpeg = round_trip(dir.path(), "flat.jpg", flat.into());
    assert!(jpeg.texels.iter().all(|&v| (v - 128.0 / 255.0).abs() < 2.0 / 255.0));
}

#[test]
fn a_float_tiff_keeps_its_values() {
    let raw = HeightMap::load(&fixture("dem_jacksboro_raw_f32.tif"), Wrap::Clamp).unwrap();
    let norm = HeightMap::load(&fixture("dem_jacksboro_norm_f32_Y.exr"), Wrap::Clamp).unwrap();
    assert_eq!((raw.width, raw.height), (403, 344));
    // Raw elevations, not scaled: 236..1076 m, and (e - 236) / 840 = the EXR.
    let (lo, hi) = raw.texels.iter().fold((f32::MAX, f32::MIN), |(a, b), &x| (a.min(x), b.max(x)));
    assert_eq!((lo, hi), (236.0, 1076.0));
    for (e, n) in raw.texels.iter().zip(&norm.texels) {
        assert!(((e - 236.0) / 840.0 - n).abs() < 1e-5);
    }
}

#[test]
fn non_finite_texels_are_refused_or_replaced() {
    use tiff::encoder::{colortype::Gray32Float, TiffEncoder};
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("holes.tif");
    let mut texels = vec![0.25f32; 16];
    texels[5] = f32::NAN;
    texels[6] = f32::INFINITY;
    let file = std::fs::File::create(&path).unwrap();
    TiffEncoder::new(file).unwrap().write_image::<Gray32Float>(4, 4, &texels).unwrap();
    let err = HeightMap::load(&path, Wrap::Repeat).unwrap_err().to_string();
    assert!(err.contains("holes.tif") && err.contains("column 1, row 1") && err.contains("--nan"), "{err}");
    let filled = HeightMap::load_replacing(&path, Wrap::Repeat, Some(0.5)).unwrap();
    assert_eq!(filled.texels.iter().filter(|&&h| h == 0.5).count(), 2);
    assert_eq!(filled.texels.iter().filter(|&&h| h == 0.25).count(), 14);
}
