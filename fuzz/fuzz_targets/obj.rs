//! The OBJ reader on arbitrary text: it returns a mesh or an error, and a
//! mesh it returns passes validation or is refused by it, never a panic.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    if let Ok(mesh) = relief::io::obj::parse(&text) {
        let _ = mesh.validate("fuzz");
        let mut out = Vec::new();
        relief::io::obj::write_to(&mut out, &mesh).unwrap();
    }
});
