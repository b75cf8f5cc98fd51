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
