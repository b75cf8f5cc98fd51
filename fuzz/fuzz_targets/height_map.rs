//! Height-map decoding on arbitrary bytes: a map of finite texels or an
//! error, never a panic or an abort (decoder limits refuse huge sizes).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    // Maps up to relief's limit (16384^2) are legitimately large: a few
    // bytes of JPEG can claim 200M texels. Under the fuzzer's 2 GB they are
    // skipped; the limit itself is tested in the CLI's bad-input tests.
    let claimed = image::ImageReader::new(std::io::Cursor::new(data))
        .with_guessed_format()
        .ok()
        .and_then(|r| r.into_dimensions().ok());
    if claimed.is_some_and(|(w, h)| w as u64 * h as u64 > 1 << 24) {
        return;
    }
    if let Ok(map) = relief::HeightMap::from_image_bytes(data.to_vec(), relief::Wrap::Repeat) {
        assert!(map.texels.iter().all(|h| h.is_finite()));
        let _ = map.sample(glam::Vec2::new(0.3, 0.7));
    }
});
