//! Bad input: one clear line naming the file (and the line or element), a
//! non-zero exit, no panic, and no output file.

mod common;

use std::path::Path;

use common::*;

/// Runs `relief displace` and returns what it did.
fn run_displace(mesh: &Path, map: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    relief(displace_args(mesh, map, out, extra))
}

/// Runs `displace` on `mesh` and `map` with `extra` flags into a fresh
/// folder and checks the failure.
fn fails(mesh: &Path, map: &Path, extra: &[&str], needles: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.obj");
    assert_fails_cleanly(&run_displace(mesh, map, &out, extra), needles, &out);
}

fn write(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

fn plane() -> (std::path::PathBuf, std::path::PathBuf) {
    (data("cases/plane_bumps/base.obj"), data("cases/plane_bumps/map.png"))
}

#[test]
fn bench_pipeline_names_bad_inputs_and_settings() {
    let (mesh, map) = plane();
    let (mesh, map) = (mesh.to_str().unwrap(), map.to_str().unwrap());
    for (args, needles) in [
        (vec!["no/such/mesh.obj", "--map", map], vec!["no/such/mesh.obj", "No such file"]),
        (vec![mesh, "--map", "no/such/map.png"], vec!["no/such/map.png", "No such file"]),
        (vec![mesh, "--map", map, "--tolerance", "-1"], vec!["tolerance"]),
    ] {
        let out = relief(["bench", "pipeline"].into_iter().chain(args.iter().copied()).chain(["--runs", "1"]));
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && !stderr.contains("panicked"), "{args:?}: {stderr}");
        assert!(needles.iter().all(|n| stderr.contains(n)), "{args:?}: {stderr}");
    }
}

#[test]
fn missing_files_are_named() {
    let (mesh, map) = plane();
    fails(Path::new("no/such/mesh.obj"), &map, &[], &["no/such/mesh.obj", "No such file"]);
    fails(&mesh, Path::new("no/such/map.png"), &[], &["no/such/map.png", "No such file"]);
}

#[test]
fn malformed_obj_names_the_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let map = plane().1;
    let head = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\n";
    let cases = [
        ("bad_index.obj", format!("{head}f 1/1 2/2 9/3\n"), "bad_index.obj:7", "out of range"),
        (
            "nan.obj",
            "v 0 0 0\nv nan 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/1 3/1\n".to_string(),
            "nan.obj:2",
            "not a finite number",
        ),
        ("msvc_nan.obj", "v 0 0 0\nv 1.#IND 0 0\n".to_string(), "msvc_nan.obj:2", "bad number"),
        ("no_faces.obj", head.to_string(), "no_faces.obj:", "no faces"),
        ("zero.obj", format!("{head}f 0/1 1/2 2/3\n"), "zero.obj:7", "index 0"),
        ("word.obj", format!("{head}f 1/1 2/x 3/3\n"), "word.obj:7", "bad texture coordinate index"),
    ];
    for (name, text, place, what) in cases {
        let mesh = write(dir.path(), name, &text);
        fails(&mesh, &map, &[], &[place, what]);
    }
}

#[test]
fn uvs_too_far_for_the_maps_texels_are_refused_in_every_mode() {
    // A UV of 1e16 never finished refining: single-precision texel
    // coordinates there are ~10^12 texels apart.
    let dir = tempfile::tempdir().unwrap();
    let map = plane().1;
    let head = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\n";
    for (name, vt) in [("far_u.obj", "vt 1e16 0"), ("far_v.obj", "vt 0.5 -3e7")] {
        let mesh = write(dir.path(), name, &format!("{head}{vt}\nf 1/1 2/2 3/3\n"));
        for mode in ["error", "derivative", "uniform"] {
            fails(&mesh, &map, &["--refine", mode], &[name, "texture coordinate 3", "too far"]);
        }
    }
    // A triangle tiling the map a hundred times is fine.
    let mesh = write(dir.path(), "tiled.obj", &format!("{head}vt 0 100\nf 1/1 2/2 3/3\n"));
    let out = dir.path().join("tiled.ply");
    let run = run_displace(&mesh, &map, &out, &["--max-level", "3"]);
    assert!(run.status.success() && out.exists(), "{}", String::from_utf8_lossy(&run.stderr));
}

#[test]
fn a_mesh_without_uvs_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = write(dir.path(), "no_uv.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
    fails(&mesh, &plane().1, &[], &["no_uv.obj", "triangle 0", "no texture coordinates"]);
}

#[test]
fn a_glb_whose_header_is_shorter_than_itself_is_refused() {
    // The header's length field says 0 bytes (found by fuzzing: the glTF
    // crate's subtraction overflowed).
    let dir = tempfile::tempdir().unwrap();
    let mesh = dir.path().join("short.glb");
    std::fs::write(&mesh, b"glTF\x02\0\0\0\0\0\0\0").unwrap();
    fails(&mesh, &plane().1, &[], &["short.glb", "length of 0 bytes"]);
}

#[test]
fn a_file_that_is_not_an_image_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let fake = write(dir.path(), "fake.png", "this is not an image\n");
    fails(&plane().0, &fake, &[], &["fake.png", "not an image"]);
    let truncated = dir.path().join("truncated.png");
    let bytes = std::fs::read(plane().1).unwrap();
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    fails(&plane().0, &truncated, &[], &["truncated.png", "cannot decode"]);
    let fake_exr = write(dir.path(), "fake.exr", "nope");
    fails(&plane().0, &fake_exr, &[], &["fake.exr", "EXR"]);
}

#[test]
fn options_out_of_range_are_refused() {
    let (mesh, map) = plane();
    fails(&mesh, &map, &["--tolerance", "0"], &["tolerance", "greater than 0"]);
    fails(&mesh, &map, &["--tolerance", "-1"], &["tolerance"]);
    fails(&mesh, &map, &["--strength", "NaN"], &["strength", "finite"]);
    fails(&mesh, &map, &["--max-level", "16"], &["max-level"]);
    fails(&mesh, &map, &["--budget", "0"], &["budget", "at least 1"]);
    fails(&mesh, &map, &["--budget", "1000", "--refine", "derivative"], &["budget", "error refinement"]);
    fails(&mesh, &map, &["--budget", "100", "--max-triangles", "50"], &["budget", "max-triangles"]);
    // Below the base mesh: nothing coarser exists, and an empty mesh is no answer.
    fails(&mesh, &map, &["--budget", "1"], &["budget", "1 is below the", "of the unrefined mesh"]);
}

#[test]
fn the_triangle_cap_ends_the_run() {
    let (mesh, map) = plane();
    fails(&mesh, &map, &["--tolerance", "1e-6", "--max-triangles", "5000"], &["more than 5000 triangles"]);
}

#[test]
fn unknown_formats_and_overwriting_the_input_are_refused() {
    let (mesh, map) = plane();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.stl");
    let run = run_displace(&mesh, &map, &out, &[]);
    assert_fails_cleanly(&run, &["out.stl", "unsupported mesh format"], &out);
    let copy = dir.path().join("in.obj");
    std::fs::copy(&mesh, &copy).unwrap();
    let before = std::fs::read(&copy).unwrap();
    let run = run_displace(&copy, &map, &copy, &[]);
    assert_eq!(run.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&run.stderr).contains("overwrite an input"));
    assert_eq!(std::fs::read(&copy).unwrap(), before, "the input is untouched");
}

#[test]
fn usage_errors_exit_with_2() {
    let run = relief(["displace", "--bogus"]);
    assert_eq!(run.status.code(), Some(2));
}

#[test]
fn an_interrupt_while_writing_leaves_no_file() {
    let (mesh, map) = plane();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("big.obj");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_relief"))
        .args(displace_args(&mesh, &map, &out, &["--refine", "uniform", "--max-level", "7", "-q"]))
        .spawn()
        .unwrap();
    // Wait for the temporary file, then interrupt the write.
    let started = std::time::Instant::now();
    let temporary = || {
        std::fs::read_dir(dir.path())
            .unwrap()
            .filter_map(|e| e.ok())
            .any(|e| e.file_name().to_string_lossy().contains("relief-tmp"))
    };
    while !temporary() && started.elapsed().as_secs() < 60 {
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    assert!(temporary(), "the write should have started");
    std::process::Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    let status = child.wait().unwrap();
    if status.code() == Some(0) {
        // The write won the race: then the file is complete.
        assert!(relief::io::obj::read(&out).is_ok());
        return;
    }
    assert_eq!(status.code(), Some(130));
    assert!(!out.exists());
    assert!(!temporary(), "the temporary file is removed");
}

#[test]
fn a_missing_or_unwritable_output_place_fails_before_any_work() {
    let (mesh, map) = plane();
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("no/such/folder/out.obj");
    let run = run_displace(&mesh, &map, &missing, &[]);
    assert_fails_cleanly(&run, &["out.obj", "does not exist"], &dir.path().join("out.obj"));
    // A device is never replaced by a file.
    let run = run_displace(&mesh, &map, Path::new("/dev/null"), &[]);
    assert_eq!(run.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&run.stderr).contains("not a regular file"));
    assert!(!std::fs::metadata("/dev/null").unwrap().is_file(), "/dev/null is still a device");
    // A folder is not an output either.
    let run = run_displace(&mesh, &map, dir.path(), &[]);
    assert_eq!(run.status.code(), Some(1));
}

#[test]
fn a_read_only_folder_gives_a_clear_error_and_no_file() {
    use std::os::unix::fs::PermissionsExt;
    let (mesh, map) = plane();
    let dir = tempfile::tempdir().unwrap();
    let locked = dir.path().join("locked");
    std::fs::create_dir(&locked).unwrap();
    std::fs::set_permissions(&locked, std::fs::Permissions::from_mode(0o555)).unwrap();
    let out = locked.join("out.obj");
    // Root ignores permissions; then there is nothing to test.
    if std::fs::File::create(locked.join("probe")).is_ok() {
        return;
    }
    let run = run_displace(&mesh, &map, &out, &[]);
    assert_fails_cleanly(&run, &["out.obj", "ermission denied"], &out);
}

#[test]
fn running_out_of_space_while_writing_leaves_no_file() {
    // A disk that fills up mid-write, made with the file size limit (the
    // write fails with EFBIG as it would with ENOSPC); /dev/full itself is
    // refused before any work (see above), since outputs are renamed into
    // place and a device is never replaced.
    // With `--sync` too: the error may then come from the `fsync`.
    let (mesh, map) = plane();
    let dir = tempfile::tempdir().unwrap();
    for (name, flags) in [("out.obj", &["-q"][..]), ("out.ply", &["-q"]), ("out.glb", &["-q", "--sync"])] {
        let out = dir.path().join(name);
        let args = displace_args(&mesh, &map, &out, flags).join("' '");
        let script = format!("ulimit -f 16; trap '' XFSZ; exec '{}' '{args}'", env!("CARGO_BIN_EXE_relief"));
        let run = std::process::Command::new("sh").args(["-c", &script]).output().unwrap();
        assert_fails_cleanly(&run, &[name, "File too large"], &out);
        let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert!(left.is_empty(), "{name}: the temporary file is removed: {left:?}");
    }
}

#[test]
fn an_exr_claiming_a_huge_size_is_refused_not_allocated() {
    // The DEM's EXR with its data and display windows forged to 200000^2.
    let mut bytes = std::fs::read(data("../../../relief/tests/data/dem_jacksboro_norm_f32_Y.exr")).unwrap();
    for name in [&b"dataWindow\0box2i\0"[..], &b"displayWindow\0box2i\0"[..]] {
        let at = bytes.windows(name.len()).position(|w| w == name).unwrap() + name.len() + 4;
        let window: Vec<u8> = [0i32, 0, 199_999, 199_999].iter().flat_map(|v| v.to_le_bytes()).collect();
        bytes[at..at + 16].copy_from_slice(&window);
    }
    let dir = tempfile::tempdir().unwrap();
    let map = dir.path().join("forged.exr");
    std::fs::write(&map, bytes).unwrap();
    fails(&plane().0, &map, &[], &["forged.exr", "claims 200000x200000 pixels", "more than Relief decodes"]);
}

#[test]
fn an_image_claiming_a_huge_size_is_refused_not_allocated() {
    // A valid PNG header for 100000 x 100000 pixels and no data: the
    // texel limit refuses it before any decoder allocates 10 GB.
    let dir = tempfile::tempdir().unwrap();
    let bomb = dir.path().join("bomb.png");
    let mut png = vec![0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a];
    let mut ihdr = b"IHDR".to_vec();
    ihdr.extend_from_slice(&100_000u32.to_be_bytes());
    ihdr.extend_from_slice(&100_000u32.to_be_bytes());
    ihdr.extend_from_slice(&[8, 0, 0, 0, 0]);
    png.extend_from_slice(&13u32.to_be_bytes());
    png.extend_from_slice(&ihdr);
    png.extend_from_slice(&crc32(&ihdr).to_be_bytes());
    // A tiny IDAT (a stored zlib block of zeros) and IEND: a complete file
    // whose data would inflate to 10 GB.
    let mut idat = b"IDAT".to_vec();
    idat.extend_from_slice(&[0x78, 0x01, 0x01, 0x04, 0x00, 0xfb, 0xff, 0, 0, 0, 0]);
    png.extend_from_slice(&(idat.len() as u32 - 4).to_be_bytes());
    png.extend_from_slice(&idat);
    png.extend_from_slice(&crc32(&idat).to_be_bytes());
    png.extend_from_slice(&0u32.to_be_bytes());
    png.extend_from_slice(b"IEND");
    png.extend_from_slice(&crc32(b"IEND").to_be_bytes());
    std::fs::write(&bomb, &png).unwrap();
    let started = std::time::Instant::now();
    fails(&plane().0, &bomb, &[], &["bomb.png", "claims 100000x100000 pixels", "more than Relief decodes"]);
    assert!(started.elapsed().as_secs() < 10);
}

/// PNG's CRC-32.
fn crc32(bytes: &[u8]) -> u32 {
    let mut c = 0xffff_ffffu32;
    for &b in bytes {
        c ^= b as u32;
        for _ in 0..8 {
            c = if c & 1 != 0 { 0xedb8_8320 ^ (c >> 1) } else { c >> 1 };
        }
    }
    !c
}

#[test]
fn non_finite_texels_fail_unless_nan_replaces_them() {
    use tiff::encoder::{colortype::Gray32Float, TiffEncoder};
    let dir = tempfile::tempdir().unwrap();
    let map = dir.path().join("holes.tif");
    let mut texels = vec![0.5f32; 64 * 64];
    texels[100] = f32::NAN;
    TiffEncoder::new(std::fs::File::create(&map).unwrap())
        .unwrap()
        .write_image::<Gray32Float>(64, 64, &texels)
        .unwrap();
    let mesh = plane().0;
    fails(&mesh, &map, &[], &["holes.tif", "heights must be finite", "--nan"]);
    let out = dir.path().join("ok.obj");
    relief_ok(displace_args(&mesh, &map, &out, &["--nan", "0.5", "-q"]));
    assert!(out.exists());
}

#[test]
fn a_reader_that_closes_the_pipe_ends_the_run_without_a_panic() {
    // The read end is closed before the tool writes a line: every write
    // fails as a closed pipe (`relief check ... | head -0`).
    for args in [vec!["check".to_string(), example("spot_quadrangulated.obj").display().to_string()], {
        let args = ["bench", "speed", "--triangles", "2000", "--runs", "1"];
        args.map(String::from).to_vec()
    }] {
        let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_relief"))
            .args(&args)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        drop(child.stdout.take());
        let out = child.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success() && !stderr.contains("panicked"), "{args:?}: {stderr}");
    }
}
