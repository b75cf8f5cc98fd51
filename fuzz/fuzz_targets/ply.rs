//! The PLY reader on arbitrary bytes (ASCII or binary): a document or an
//! error, never a panic; what it reads validates or is refused, and writes.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(document) = relief::io::ply::from_bytes(data, "fuzz.ply") {
        let _ = document.mesh.validate("fuzz");
        let mut out = Vec::new();
        relief::io::ply::write_to(&mut out, &document.mesh, data.first() == Some(&b'a')).unwrap();
    }
});
