//! tinyobjloader's OBJ edge cases (tests/data/obj-edge-cases, MIT): each
//! file loads with the right content, or `relief check` fails with one clear
//! line naming the file and line.

mod common;

use common::*;
use glam::Vec3;
use relief::mesh::NONE;

fn read(name: &str) -> relief::Mesh {
    relief::io::obj::read(&data(&format!("obj-edge-cases/{name}"))).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn fails(name: &str, place: &str, what: &str) {
    let run = relief(["check", data(&format!("obj-edge-cases/{name}")).to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(1), "{name}: {stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    assert!(stderr.contains(&format!("{name}:{place}")) && stderr.contains(what), "{name}: {stderr}");
}

#[test]
fn cubes_with_and_without_w_components_are_the_same_closed_cube() {
    let (plain, w) = (read("cube.obj"), read("cube-vertex-w-component.obj"));
    assert_eq!(plain.triangles.len(), 12);
    assert_eq!(plain.positions, w.positions, "w is ignored");
    assert_eq!(plain.positions[0], Vec3::new(0.0, 2.0, 2.0));
    assert!(check(&plain).watertight());
    assert!(plain.smoothing.is_none());
}

#[test]
fn index_zero_is_refused_with_its_line() {
    fails("issue-140-zero-face-idx.obj", "16", "index 0");
}

#[test]
fn mixed_corner_forms_load_with_their_uvs() {
    let m = read("issue-161-inconsistent-f.obj");
    assert_eq!(m.triangles.len(), 12);
    assert!(check(&m).watertight());
    assert_eq!(m.smoothing.as_ref().unwrap()[0], 1);
    // `f 1/1 2/2 3/3` and `f 1 2 3` both appear: UVs where given, none else.
    assert!(m.corner_triangles().flatten().any(|c| c.uv != NONE));
}

#[test]
fn smoothing_groups_off_zero_and_numbered_are_kept() {
    let m = read("issue-162-smoothing-group.obj");
    let groups = m.smoothing.unwrap();
    assert_eq!(groups.len(), 12);
    assert!(groups.contains(&0), "s off / s 0 read as 0");
    assert!(groups.iter().any(|&g| g > 0));
    let squares = read("smoothing-group-two-squares.obj");
    assert_eq!(squares.triangles.len(), 3);
    assert!(
        squares.corner_triangles().flatten().all(|c| c.normal == NONE),
        "dangling vn indices with no vn are ignored"
    );
    let normal = read("smoothing-normal.obj");
    assert_eq!(normal.triangles.len(), 6);
    assert_eq!(normal.smoothing.unwrap(), vec![1, 1, 1, 1, 0, 0]);
}

#[test]
fn quads_that_broke_a_triangulator_triangulate() {
    let m = read("issue-295-trianguation-failure.obj");
    assert_eq!(m.triangles.len(), 28);
    let r = check(&m);
    assert_eq!(r.degenerate_triangles, 0);
    assert!(r.watertight());
}

#[test]
fn leading_dots_and_exponents_parse() {
    for name in ["leading-decimal-dot-issue-201.obj", "leading-zero-in-exponent-notation-issue-210.obj"] {
        let m = read(name);
        assert_eq!(m.positions[0], Vec3::new(0.08, -70.0, -5.532511), "{name}");
        assert_eq!(m.positions[1].x, 0.575869);
    }
}

#[test]
fn files_of_lines_or_points_only_have_no_faces() {
    fails("line-prim.obj", "", "no faces");
    fails("points-prim.obj", "", "no faces");
}

#[test]
fn nan_and_infinite_coordinates_are_refused_with_their_line() {
    fails("test-nan.obj", "12", "not a finite number");
}
