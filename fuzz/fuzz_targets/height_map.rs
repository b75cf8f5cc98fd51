//! Height-map decoding on arbitrary bytes: a map of finite texels or an
//! error, never a panic or an abort (decoder limits refuse huge sizes).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(map) = relief::HeightMap::from_image_bytes(data.to_vec(), relief::Wrap::Repeat) {
        assert!(map.texels.iter().all(|h| h.is_finite()));
        let _ = map.sample(glam::Vec2::new(0.3, 0.7));
    }
});
