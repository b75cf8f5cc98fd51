//! Mesh formats: OBJ, PLY and glTF read and written by the CLI, round trips
//! that keep positions, UVs and normals, real files from other tools, and
//! bad input for each reader.

mod common;

use std::path::{Path, PathBuf};

use common::*;
use relief::io::{read, Document, ReadOptions};

fn load(path: &Path) -> Document {
    read(path, &ReadOptions::default()).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn convert(from: &Path, to: &Path, extra: &[&str]) {
    let mut args = vec!["convert".to_string(), from.display().to_string(), to.display().to_string()];
    args.extend(extra.iter().map(|s| s.to_string()));
    relief_ok(args);
}

/// Each triangle corner's (position, UV, normal), in triangle order.
fn corners(mesh: &relief::Mesh) -> Vec<([f32; 3], [f32; 2], [f32; 3])> {
    mesh.corner_triangles()
        .flatten()
        .map(|c| {
            let n = mesh.normals[c.normal as usize].normalize();
            (mesh.positions[c.position as usize].to_array(), mesh.uvs[c.uv as usize].to_array(), n.to_array())
        })
        .collect()
}

fn assert_same_corners(a: &relief::Mesh, b: &relief::Mesh) {
    let (ca, cb) = (corners(a), corners(b));
    assert_eq!(ca.len(), cb.len());
    for (i, (x, y)) in ca.iter().zip(&cb).enumerate() {
        assert_eq!(x.0, y.0, "corner {i}: position");
        let close = |p: &[f32], q: &[f32], tol: f32| p.iter().zip(q).all(|(a, b)| (a - b).abs() <= tol);
        // glTF stores v as 1 - v: one rounding.
        assert!(close(&x.1, &y.1, 1e-6), "corner {i}: uv {:?} {:?}", x.1, y.1);
        assert!(close(&x.2, &y.2, 1e-6), "corner {i}: normal {:?} {:?}", x.2, y.2);
    }
}

#[test]
fn obj_to_ply_to_glb_to_obj_keeps_positions_uvs_and_normals() {
    let dir = tempfile::tempdir().unwrap();
    let input = data("suzanne/suzanne_blender_tri.obj");
    let steps = ["a.ply", "b.glb", "c.gltf", "d.ply", "e.obj"].map(|n| dir.path().join(n));
    convert(&input, &steps[0], &[]);
    convert(&steps[0], &steps[1], &[]);
    convert(&steps[1], &steps[2], &[]);
    convert(&steps[2], &steps[3], &["--ascii"]);
    convert(&steps[3], &steps[4], &[]);
    assert!(std::fs::read_to_string(&steps[3]).unwrap().starts_with("ply\nformat ascii"));
    assert!(dir.path().join("c.bin").exists(), "a .gltf output has its .bin beside it");
    let original = load(&input).mesh;
    for step in &steps {
        assert_same_corners(&original, &load(step).mesh);
    }
    // The OBJ's two coincident positions are welded by the per-vertex formats.
    assert_eq!(load(&steps[4]).mesh.positions.len(), original.positions.len() - 2);
}

#[test]
fn materials_survive_obj_and_gltf_round_trips() {
    let dir = tempfile::tempdir().unwrap();
    let input = data("bob/bob_tri.obj");
    let (glb, obj) = (dir.path().join("bob.glb"), dir.path().join("bob.obj"));
    convert(&input, &glb, &[]);
    convert(&glb, &obj, &[]);
    let text = std::fs::read_to_string(&obj).unwrap();
    let original = std::fs::read_to_string(&input).unwrap();
    let name = original.lines().find_map(|l| l.strip_prefix("usemtl ")).unwrap();
    assert!(text.contains(&format!("usemtl {name}")), "the material name is kept");
    let direct = dir.path().join("direct.obj");
    convert(&input, &direct, &[]);
    let direct = std::fs::read_to_string(&direct).unwrap();
    assert!(direct.lines().any(|l| l.starts_with("mtllib ")), "an OBJ output names the input's material library");
}

#[test]
fn gltf_materials_images_and_untextured_primitives_are_kept() {
    let dir = tempfile::tempdir().unwrap();
    let input = data("gltf/CesiumMilkTruck.glb");
    let out = dir.path().join("truck.glb");
    let args = ["--strength", "0.05", "--tolerance", "0.02", "-q"];
    relief_ok(displace_args(&input, &data("gravel.png"), &out, &args));
    let (before, after) = (load(&input), load(&out));
    let (b, a) = (before.gltf.as_ref().unwrap(), after.gltf.as_ref().unwrap());
    assert_eq!(a.materials.len(), b.materials.len());
    assert_eq!(a.textures.len(), b.textures.len());
    assert_eq!(a.images.len(), b.images.len());
    assert_eq!(a.images[0].bytes, b.images[0].bytes, "the texture travels inside the output");
    assert!(!before.unchanged.triangles.is_empty(), "the truck has primitives without UVs");
    assert!(after.mesh.triangles.len() > before.mesh.triangles.len(), "the textured parts are refined");
    // Unchanged triangles come back with UVs (0,0) now, so they are part of
    // the displaceable mesh on re-reading; their positions are the input's.
    let out_positions: std::collections::HashSet<[u32; 3]> =
        after.mesh.positions.iter().map(|p| p.to_array().map(f32::to_bits)).collect();
    assert!(before.unchanged.positions.iter().all(|p| out_positions.contains(&p.to_array().map(f32::to_bits))));
}

/// A `.gltf` whose one node moves, scales and mirrors the mesh.
fn transformed_gltf(dir: &Path) -> PathBuf {
    let plain = dir.join("plain.gltf");
    convert(&data("cases/plane_bumps/base.obj"), &plain, &[]);
    let mut json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&plain).unwrap()).unwrap();
    json["nodes"][0]["translation"] = serde_json::json!([10.0, 20.0, 30.0]);
    json["nodes"][0]["scale"] = serde_json::json!([-2.0, 2.0, 2.0]);
    let moved = dir.join("moved.gltf");
    // The .bin stays beside it, named by the JSON as before.
    std::fs::write(&moved, json.to_string()).unwrap();
    moved
}

#[test]
fn node_transforms_are_applied_and_mirroring_keeps_the_winding() {
    let dir = tempfile::tempdir().unwrap();
    let moved = load(&transformed_gltf(dir.path())).mesh;
    let plain = load(&dir.path().join("plain.gltf")).mesh;
    for (p, q) in plain.positions.iter().zip(&moved.positions) {
        let expected = glam::Vec3::new(10.0 - 2.0 * p.x, 20.0 + 2.0 * p.y, 30.0 + 2.0 * p.z);
        assert!((expected - *q).length() < 1e-4, "{expected} {q}");
    }
    // Faces still agree with their normals after the mirror.
    for t in moved.corner_triangles() {
        let [a, b, c] = t.map(|c| moved.positions[c.position as usize]);
        let face = (b - a).cross(c - a);
        assert!(face.dot(moved.normals[t[0].normal as usize]) > 0.0);
    }
}

#[test]
fn real_ply_and_gltf_files_displace_soundly() {
    let dir = tempfile::tempdir().unwrap();
    for (input, out, args) in [
        ("ply/suzanne.ply", "suzanne.ply", vec!["--strength", "0.02", "--tolerance", "0.004"]),
        ("ply/cube_blender_uv.ply", "cube.obj", vec!["--strength", "0.05", "--tolerance", "0.005"]),
        ("gltf/BoxTextured.glb", "box.gltf", vec!["--strength", "0.05", "--tolerance", "0.005"]),
        ("gltf/monkey.glb", "monkey.glb", vec!["--strength", "0.02", "--tolerance", "0.004"]),
    ] {
        let out = dir.path().join(out);
        let mut args = args.clone();
        args.push("-q");
        relief_ok(displace_args(&data(input), &data("gravel.png"), &out, &args));
        let (before, after) = (load(&data(input)).mesh, load(&out).mesh);
        assert!(after.triangles.len() > 4 * before.triangles.len(), "{input}: {}", after.triangles.len());
        let closed = check(&before).watertight();
        assert_sound(&after, closed);
    }
}

#[test]
fn elevation_maps_of_every_kind_drive_the_cli() {
    let dir = tempfile::tempdir().unwrap();
    let maps = Path::new(env!("CARGO_MANIFEST_DIR")).join("../relief/tests/data");
    let mut counts = Vec::new();
    for (map, midlevel) in [
        ("dem_jacksboro_u16.png", "0"),
        ("dem_jacksboro_norm_f32_Y.exr", "0"),
        ("dem_jacksboro_norm_f32_rgb.exr", "0"),
        ("dem_jacksboro_raw_f32.tif", "236"),
    ] {
        let out = dir.path().join(format!("{map}.glb"));
        // The raw TIFF holds metres (236..1076): a strength of 1/840 puts it
        // on the normalised maps' scale.
        let strength = if map.ends_with(".tif") { (0.1f64 / 840.0).to_string() } else { "0.1".to_string() };
        let args = ["--strength", &strength, "--midlevel", midlevel, "--tolerance", "0.002", "--wrap", "clamp", "-q"];
        relief_ok(displace_args(&data("cases/plane_bumps/base.obj"), &maps.join(map), &out, &args));
        counts.push(load(&out).mesh.triangles.len());
    }
    assert!(counts[0] > 1000, "{counts:?}");
    let spread = counts.iter().max().unwrap() - counts.iter().min().unwrap();
    assert!(spread * 20 < counts[0], "the same terrain refines alike in every container: {counts:?}");
}

#[test]
fn bad_ply_and_gltf_files_fail_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, bytes: &[u8]| {
        let path = dir.path().join(name);
        std::fs::write(&path, bytes).unwrap();
        path
    };
    let glb = std::fs::read(data("gltf/BoxTextured.glb")).unwrap();
    let cases: Vec<(PathBuf, Vec<&str>)> = vec![
        (write("short.glb", &glb[..glb.len() / 2]), vec!["short.glb", "glTF"]),
        (write("junk.gltf", b"{\"asset\": {\"version\": \"2.0\"}, \"meshes\": 7}"), vec!["junk.gltf", "not a readable glTF"]),
        (write("nobin.gltf", br#"{"asset":{"version":"2.0"},"buffers":[{"uri":"gone.bin","byteLength":8}]}"#), vec!["nobin.gltf", "buffers"]),
        (write("empty.gltf", br#"{"asset":{"version":"2.0"}}"#), vec!["empty.gltf", "no triangles"]),
        (write("header.ply", b"ply\nformat ascii 1.0\nelement vertex two\nend_header\n"), vec!["header.ply", "PLY header"]),
        (
            write("index.ply", b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nproperty float s\nproperty float t\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0 0 0\n1 0 0 1 0\n0 1 0 0 1\n3 0 1 7\n"),
            vec!["index.ply", "face 0", "vertex index 7 is out of range"],
        ),
        (
            write("cut.ply", b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n\x00\x00"),
            vec!["cut.ply", "element 'vertex'"],
        ),
    ];
    // Found by fuzzing: a POSITION accessor that does not exist used to
    // panic inside gltf-json's validation.
    let fuzzed = data("fuzz/gltf_missing_position_accessor.glb");
    let float_indices = data("fuzz/gltf_float_indices.glb");
    let cases = cases.into_iter().chain([
        (fuzzed, vec!["gltf_missing_position_accessor.glb", "does not exist"]),
        // And float indices reached an `unreachable!()` in gltf's reader.
        (float_indices, vec!["gltf_float_indices.glb", "which indices cannot be"]),
        // And an image with no source unwrapped a None.
        (
            data("fuzz/gltf_image_without_source.glb"),
            vec!["gltf_image_without_source.glb", "neither a buffer view nor a URI"],
        ),
        // And an accessor overrunning its view tripped an assertion in gltf's reader.
        (data("fuzz/gltf_short_stride.glb"), vec!["gltf_short_stride.glb", "reaches past its buffer view"]),
    ]);
    for (input, needles) in cases {
        let out = dir.path().join("out.glb");
        let run = relief(displace_args(&input, &data("gravel.png"), &out, &[]));
        assert_fails_cleanly(&run, &needles, &out);
    }
}

#[test]
fn render_draws_a_mesh_and_preview_writes_the_five_pictures() {
    let dir = tempfile::tempdir().unwrap();
    let picture = dir.path().join("view.png");
    let mesh = data("gltf/monkey.glb");
    relief_ok([
        "render".as_ref(),
        mesh.as_os_str(),
        "-o".as_ref(),
        picture.as_os_str(),
        "--size".as_ref(),
        "120x90".as_ref(),
        "--view".as_ref(),
        "-20,35".as_ref(),
        "--wireframe".as_ref(),
    ]);
    let image = image::open(&picture).unwrap().to_rgb8();
    assert_eq!(image.dimensions(), (120, 90));
    let (corner, centre) = (image.get_pixel(0, 0), image.get_pixel(60, 45));
    assert_ne!(corner, centre, "the mesh is in the middle of the picture");

    let out = dir.path().join("out.obj");
    let args = [
        "--strength",
        "0.02",
        "--tolerance",
        "0.004",
        "--preview",
        dir.path().to_str().unwrap(),
        "--size",
        "80x60",
        "-q",
    ];
    relief_ok(displace_args(&mesh, &data("gravel.png"), &out, &args));
    for name in ["before", "before_wireframe", "after", "after_wireframe", "levels"] {
        let image = image::open(dir.path().join(format!("{name}.png"))).unwrap();
        assert_eq!(image.width(), if name == "levels" { 60 } else { 80 }, "{name}");
    }
    let (before, after) =
        (image::open(dir.path().join("before.png")).unwrap(), image::open(dir.path().join("after.png")).unwrap());
    assert_ne!(before.as_bytes(), after.as_bytes(), "displacement shows");
    let run = relief(["render", "nothing.obj", "-o", "x.png", "--size", "0x5"]);
    assert_eq!(run.status.code(), Some(2), "a bad size is a usage error");
}
