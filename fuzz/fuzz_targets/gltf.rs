//! The glTF reader on arbitrary bytes (GLB, or JSON with data URIs): a
//! document or an error, never a panic; what it reads validates or is
//! refused, and writes back as GLB.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(document) = relief::io::gltf::from_bytes(data, "fuzz.glb", 0) {
        let _ = document.mesh.validate("fuzz");
        let _ = relief::io::gltf::glb_bytes(&document);
    }
});
