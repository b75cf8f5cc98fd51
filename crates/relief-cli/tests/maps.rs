//! Map inputs beyond one height image: masks and UDIM tile sets, run
//! through the CLI.

mod common;

use std::path::Path;

use common::*;

/// A grid mesh over x in [0, w], y in [0, 1], z = 0, with UV = (x, y) and
/// 8 quads per unit.
fn grid_obj(path: &Path, w: usize) {
    let (nx, ny) = (8 * w, 8);
    let mut text = String::new();
    for j in 0..=ny {
        for i in 0..=nx {
            let (x, y) = (i as f32 / 8.0, j as f32 / 8.0);
            text += &format!("v {x} {y} 0\nvt {x} {y}\n");
        }
    }
    text += "vn 0 0 1\n";
    let id = |i: usize, j: usize| j * (nx + 1) + i + 1;
    for j in 0..ny {
        for i in 0..nx {
            let [a, b, c, d] = [id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)];
            text += &format!("f {a}/{a}/1 {b}/{b}/1 {c}/{c}/1\nf {a}/{a}/1 {c}/{c}/1 {d}/{d}/1\n");
        }
    }
    std::fs::write(path, text).unwrap();
}

fn grey_png(path: &Path, size: u32, value: impl Fn(u32, u32) -> u16) {
    image::ImageBuffer::<image::Luma<u16>, _>::from_fn(size, size, |x, y| image::Luma([value(x, y)]))
        .save(path)
        .unwrap();
}

#[test]
fn a_mask_scales_the_displacement_and_the_refinement() {
    let dir = tempfile::tempdir().unwrap();
    let (mesh, map) = (data("cases/plane_bumps/base.obj"), data("cases/plane_bumps/map.png"));
    // Black (no displacement) left of u = 0.3, white right of u = 0.7, a
    // smooth ramp between (a sharp edge would be a cliff to refine).
    let mask = dir.path().join("mask.png");
    grey_png(&mask, 64, |x, _| {
        let u = (x as f32 + 0.5) / 64.0;
        let t = ((u - 0.3) / 0.4).clamp(0.0, 1.0);
        (t * t * (3.0 - 2.0 * t) * 65535.0).round() as u16
    });
    let (full, masked) = (dir.path().join("full.obj"), dir.path().join("masked.obj"));
    // The mask wraps as the map does: clamp, or u = 0 would blend black with white.
    let args = ["--strength", "0.1", "--tolerance", "5e-4", "--wrap", "clamp", "-q"];
    relief_ok(displace_args(&mesh, &map, &full, &args));
    let mut with_mask = args.to_vec();
    with_mask.extend(["--mask", mask.to_str().unwrap()]);
    relief_ok(displace_args(&mesh, &map, &masked, &with_mask));
    let (full, masked) = (relief::io::obj::read(&full).unwrap(), relief::io::obj::read(&masked).unwrap());
    let left = |m: &relief::Mesh| {
        m.corner_triangles().filter(|t| t.iter().all(|c| m.positions[c.position as usize].x < 0.25)).count()
    };
    assert!(left(&masked) * 10 < left(&full), "masked off, so not refined: {} vs {}", left(&masked), left(&full));
    let mut moved_right = 0;
    for p in &masked.positions {
        if p.x < 0.25 {
            assert!(p.z.abs() < 1e-6, "masked off, yet moved: {p}");
        }
        if p.x > 0.55 && p.z.abs() > 1e-3 {
            moved_right += 1;
        }
    }
    assert!(moved_right > 100, "{moved_right}");
    assert_sound(&masked, false);
}

#[test]
fn udim_tiles_are_sampled_by_uv_and_the_uvs_come_back_unchanged() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = dir.path().join("two_tiles.obj");
    grid_obj(&mesh, 2);
    std::fs::copy(data("cases/plane_bumps/map.png"), dir.path().join("height.1001.png")).unwrap();
    grey_png(&dir.path().join("height.1002.png"), 128, |_, _| 32768);
    let out = dir.path().join("out.glb");
    let pattern = dir.path().join("height.<UDIM>.png");
    let args = ["--strength", "0.1", "--tolerance", "5e-4", "-q"];
    relief_ok(displace_args(&mesh, &pattern, &out, &args));
    let result = relief::io::read(&out, &Default::default()).unwrap().mesh;
    assert_sound(&result, false);
    let max_u = result.uvs.iter().fold(0.0f32, |m, t| m.max(t.x));
    assert_eq!(max_u, 2.0, "the UVs are UDIM UVs again");
    let centre_u = |tri: &[relief::mesh::Corner; 3]| tri.iter().map(|c| result.uvs[c.uv as usize].x).sum::<f32>() / 3.0;
    let left = result.corner_triangles().filter(|t| centre_u(t) < 1.0).count();
    // Balancing grades the refinement down near the tiles' shared edge;
    // the far half of the flat tile keeps its base triangles.
    let far_right = result.corner_triangles().filter(|t| centre_u(t) > 1.5).count();
    assert_eq!(far_right, 2 * 8 * 4, "the flat tile's far half is not refined");
    assert!(left > 1000, "the bumpy tile refines: {left}");
    for (p, t) in
        result.corner_triangles().flatten().map(|c| (result.positions[c.position as usize], result.uvs[c.uv as usize]))
    {
        assert!((p.x - t.x).abs() < 1e-6, "positions and UVs agree: {p} {t}");
        if t.x > 1.05 {
            assert!(p.z.abs() < 1e-5, "tile 1002 is flat at the midlevel: {p}");
        }
    }
    // The same mesh with tile 1002 gone.
    std::fs::remove_file(dir.path().join("height.1002.png")).unwrap();
    std::fs::remove_file(&out).unwrap();
    let run = relief(displace_args(&mesh, &pattern, &out, &args));
    assert_fails_cleanly(&run, &["two_tiles.obj", "UDIM tile 1002", "height.1002.png"], &out);
}

/// Writes a 32-bit float RGB TIFF; `f(u, v)` gives the texel whose centre is
/// at `(u, v)` (UV origin bottom left).
fn rgb_tiff(path: &Path, size: u32, f: impl Fn(f32, f32) -> [f32; 3]) {
    use tiff::encoder::{colortype::RGB32Float, TiffEncoder};
    let mut texels = Vec::with_capacity((size * size * 3) as usize);
    for row in 0..size {
        for col in 0..size {
            let (u, v) = ((col as f32 + 0.5) / size as f32, 1.0 - (row as f32 + 0.5) / size as f32);
            texels.extend(f(u, v));
        }
    }
    let file = std::fs::File::create(path).unwrap();
    TiffEncoder::new(file).unwrap().write_image::<RGB32Float>(size, size, &texels).unwrap();
}

#[test]
fn object_space_vectors_move_every_vertex_by_the_map() {
    let dir = tempfile::tempdir().unwrap();
    let (mesh, map) = (dir.path().join("grid.obj"), dir.path().join("constant.tif"));
    grid_obj(&mesh, 1);
    rgb_tiff(&map, 16, |_, _| [0.1, -0.2, 0.3]);
    let out = dir.path().join("out.obj");
    relief_ok(displace_args(&mesh, &map, &out, &["--vector", "object", "--strength", "0.5", "-q"]));
    let (before, after) = (relief::io::obj::read(&mesh).unwrap(), relief::io::obj::read(&out).unwrap());
    assert_eq!(after.triangles.len(), before.triangles.len(), "a constant field needs no splits");
    for (p, q) in before.positions.iter().zip(&after.positions) {
        assert!((*q - *p - glam::Vec3::new(0.05, -0.1, 0.15)).length() < 1e-6, "{p} -> {q}");
    }
}

#[test]
fn tangent_space_channels_follow_the_tangent_normal_and_bitangent() {
    let dir = tempfile::tempdir().unwrap();
    let (mesh, map) = (dir.path().join("grid.obj"), dir.path().join("waves.tif"));
    grid_obj(&mesh, 1);
    let tau = std::f32::consts::TAU;
    rgb_tiff(&map, 64, |u, v| [0.05 * (tau * u).sin(), 0.08 * (tau * v).cos(), 0.0]);
    let channels = relief::HeightMap::load_channels(&map, relief::Wrap::Repeat, None, 3).unwrap();
    for (order, along) in [("tangent", glam::Vec3::Z), ("tangent-tbn", glam::Vec3::Y)] {
        let out = dir.path().join(format!("{order}.obj"));
        relief_ok(displace_args(&mesh, &map, &out, &["--vector", order, "--tolerance", "2e-4", "-q"]));
        let after = relief::io::obj::read(&out).unwrap();
        assert!(after.triangles.len() > 1000, "the waves refine: {}", after.triangles.len());
        assert_sound(&after, false);
        // Plane z = 0 with UV = XY: tangent +X, bitangent +Y, normal +Z.
        for c in after.corner_triangles().flatten() {
            let (q, uv) = (after.positions[c.position as usize], after.uvs[c.uv as usize]);
            let [r, g, _] = [0, 1, 2].map(|k| channels[k].sample(uv));
            let expected = uv.extend(0.0) + glam::Vec3::X * r + along * g;
            assert!((q - expected).length() < 1e-5, "{order}: {uv} -> {q}, expected {expected}");
        }
    }
}

#[test]
fn vector_displacement_keeps_a_closed_mesh_closed_across_its_seams() {
    let dir = tempfile::tempdir().unwrap();
    let map = dir.path().join("swirl.tif");
    let tau = std::f32::consts::TAU;
    rgb_tiff(&map, 64, |u, v| [0.3 * (tau * 3.0 * v).sin(), 0.2 * (tau * 4.0 * u).cos(), 0.25 * (tau * 2.0 * u).sin()]);
    let out = dir.path().join("sphere.ply");
    let sphere = data("cases/sphere_bumps/base.obj");
    for space in ["tangent", "object"] {
        relief_ok(displace_args(&sphere, &map, &out, &["--vector", space, "--strength", "0.1", "-q"]));
        let after = relief::io::read(&out, &Default::default()).unwrap().mesh;
        assert_sound(&after, true);
    }
    let grey = data("gravel.png");
    let run = relief(displace_args(&sphere, &grey, &dir.path().join("x.obj"), &["--vector", "tangent"]));
    assert_fails_cleanly(&run, &["gravel.png", "1 channel(s), and 3 are needed"], &dir.path().join("x.obj"));
}
