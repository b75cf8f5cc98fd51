//! The `relief` binary on generated analytic cases (made by
//! `../shared/eval/gen_cases.py --res 128`, committed under tests/data) and
//! on real meshes: the invariants hold, the displacement follows DESIGN.md's
//! formula, and the output does not depend on the thread count.

mod common;

use common::*;
use glam::Vec2;
use relief::{HeightMap, Wrap};

#[test]
fn plane_refines_where_the_map_has_detail_and_displaces_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("plane.obj");
    let mesh = displace_case("plane_bumps", &out, &[]);
    assert_sound(&mesh, false);
    assert!(mesh.triangles.len() > 4 * 128, "refined: {}", mesh.triangles.len());
    // Every vertex sits at z = S (h(uv) - M) over its (x, y) = uv.
    let map = HeightMap::load(&data("cases/plane_bumps/map.png"), Wrap::Repeat).unwrap();
    for tri in mesh.corner_triangles() {
        for c in tri {
            let p = mesh.positions[c.position as usize];
            let h = map.sample(Vec2::new(p.x, p.y));
            assert!((p.z - 0.1 * (h - 0.5)).abs() < 1e-6, "{p} vs {h}");
            assert!((mesh.uvs[c.uv as usize] - Vec2::new(p.x, p.y)).length() < 1e-6);
        }
    }
}

#[test]
fn a_smaller_tolerance_refines_more() {
    let dir = tempfile::tempdir().unwrap();
    for (mode, coarse, fine) in [("error", "4e-3", "2e-4"), ("derivative", "4", "0.25")] {
        let run = |name: &str, extra: &[&str]| {
            let args: Vec<&str> = ["--refine", mode].iter().chain(extra).copied().collect();
            displace_case("plane_bumps", &dir.path().join(name), &args)
        };
        let (c, f) = (run("a.obj", &["--tolerance", coarse]), run("b.obj", &["--tolerance", fine]));
        assert!(f.triangles.len() > 2 * c.triangles.len(), "{mode}");
        let capped = run("c.obj", &["--tolerance", fine, "--max-level", "1"]);
        assert!(capped.triangles.len() <= 128 * 4, "{mode}");
    }
}

#[test]
fn closed_cases_stay_watertight_across_seams_and_poles() {
    let dir = tempfile::tempdir().unwrap();
    for case in ["sphere_bumps", "torus_noise"] {
        for midpoint in ["hermite", "linear", "pn", "butterfly"] {
            let mesh = displace_case(case, &dir.path().join("o.obj"), &["--midpoint", midpoint]);
            assert!(mesh.triangles.len() > 1300, "{case}: {}", mesh.triangles.len());
            assert_sound(&mesh, true);
        }
    }
}

#[test]
fn cube_creases_stay_closed_whether_averaged_or_fixed() {
    let dir = tempfile::tempdir().unwrap();
    for crease in ["average", "none"] {
        let mesh = displace_case("cube_bricks", &dir.path().join("o.obj"), &["--crease", crease]);
        assert!(mesh.triangles.len() > 48 * 4);
        assert_sound(&mesh, true);
        // Output normals split at the creases: the 8 corners have 3 each.
        assert!(mesh.normals.len() > mesh.positions.len());
    }
}

#[test]
fn butterfly_vertices_do_not_depend_on_the_refinement_pattern() {
    // Undisplaced (strength 0), every vertex of a uniform level-1 sphere is
    // also, bit for bit, a vertex of level 2 and of an adaptive refinement:
    // Butterfly places each vertex as uniform subdivision would.
    let dir = tempfile::tempdir().unwrap();
    let case = data("cases/sphere_bumps");
    let run = |name: &str, extra: &[&str]| {
        let out = dir.path().join(name);
        let (base, map) = (case.join("base.obj"), case.join("map.png"));
        let args = ["displace", base.to_str().unwrap(), "--map", map.to_str().unwrap(), "-o", out.to_str().unwrap()];
        relief_ok(args.iter().chain(&["-q", "--strength", "0", "--midpoint", "butterfly"]).chain(extra));
        let mesh = relief::io::obj::read(&out).unwrap();
        assert_sound(&mesh, true);
        mesh.positions.iter().map(|p| p.to_array().map(f32::to_bits)).collect::<std::collections::HashSet<_>>()
    };
    let level1 = run("l1.obj", &["--refine", "uniform", "--max-level", "1"]);
    let level2 = run("l2.obj", &["--refine", "uniform", "--max-level", "2"]);
    let adaptive = run("a.obj", &["--tolerance", "1e-5", "--max-level", "3"]);
    assert!(level1.len() > 1000);
    assert!(level1.is_subset(&level2));
    assert!(level1.is_subset(&adaptive), "{} of {}", level1.intersection(&adaptive).count(), level1.len());
}

#[test]
fn butterfly_keeps_a_plane_flat_and_displaces_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = displace_case("plane_bumps", &dir.path().join("b.obj"), &["--midpoint", "butterfly"]);
    assert_sound(&mesh, false);
    let map = HeightMap::load(&data("cases/plane_bumps/map.png"), Wrap::Repeat).unwrap();
    for p in &mesh.positions {
        assert!((p.z - 0.1 * (map.sample(Vec2::new(p.x, p.y)) - 0.5)).abs() < 1e-6);
    }
}

#[test]
fn hermite_midpoints_bulge_the_sphere_outwards() {
    // Barely displaced (strength 1e-6), the fully refined sphere's vertices lie on the unit
    // sphere far better with Hermite midpoints than with linear ones.
    let dir = tempfile::tempdir().unwrap();
    let worst = |midpoint: &str| {
        let case = data("cases/sphere_bumps");
        let out = dir.path().join(format!("{midpoint}.obj"));
        let map = case.join("map.png").display().to_string();
        let base = case.join("base.obj").display().to_string();
        let args = ["displace", &base, "--map", &map, "-o", out.to_str().unwrap(), "-q", "--strength", "1e-6"];
        relief_ok(args.iter().chain(&["--midpoint", midpoint, "--max-level", "3", "--tolerance", "1e-20"]));
        let mesh = relief::io::obj::read(&out).unwrap();
        mesh.positions.iter().map(|p| (1.0 - p.length()).abs()).fold(0.0f32, f32::max)
    };
    let (hermite, linear) = (worst("hermite"), worst("linear"));
    assert!(hermite < linear / 10.0, "hermite {hermite} linear {linear}");
}

#[test]
fn output_bytes_do_not_depend_on_the_thread_count_or_sync() {
    let dir = tempfile::tempdir().unwrap();
    let run = |global: &[&str], mode: &[&str]| {
        let out = dir.path().join(format!("{}{}.obj", global.join(""), mode.join("")));
        let mesh = example("spot_quadrangulated.obj").display().to_string();
        let map = example("bricks.png").display().to_string();
        let args = ["displace", &mesh, "--map", &map, "-o", out.to_str().unwrap(), "--strength", "0.02", "-q"];
        relief_ok(global.iter().chain(&args).chain(mode));
        std::fs::read(out).unwrap()
    };
    // The error mode, and uniform subdivision's shared tree.
    for mode in [&["--tolerance", "1e-3"][..], &["--refine", "uniform", "--max-level", "2"]] {
        let one = run(&["--threads", "1"], mode);
        assert!(one.len() > 100_000);
        assert!(one == run(&["--threads", "2"], mode), "{mode:?}: outputs differ between 1 and 2 threads");
        // Waiting for the disk changes nothing written.
        assert!(one == run(&["--sync"], mode), "{mode:?}: outputs differ with --sync");
    }
}

#[test]
fn bench_speed_times_the_error_mode_and_uniform_subdivision() {
    for extra in [None, Some("--uniform")] {
        let args = ["bench", "speed", "--triangles", "20000", "--runs", "1"].into_iter().chain(extra);
        let out = relief_ok(args);
        let text = String::from_utf8_lossy(&out.stdout);
        // "grid AxA (B base triangles) -> C triangles: ..."
        let made: f64 = text.split(" -> ").nth(1).and_then(|s| s.split(' ').next()).unwrap().parse().unwrap();
        assert!((made / 20_000.0 - 1.0).abs() < 0.2, "{extra:?}: {text}");
        assert!(text.contains("stages of the median run: "), "{text}");
    }
}

#[test]
fn bench_pipeline_times_a_users_job_as_displace_makes_it() {
    // Bob with the gravel map: what `displace` writes, `bench pipeline`
    // makes in each of its runs, cold or warm (keeping freed memory
    // changes no result).
    let dir = tempfile::tempdir().unwrap();
    let (mesh, map) = (data("bob/bob_tri.obj"), data("gravel.png"));
    let (mesh, map) = (mesh.to_str().unwrap(), map.to_str().unwrap());
    let settings = ["--strength", "0.01", "--tolerance", "5e-4"];
    let (out, report) = (dir.path().join("bob.ply"), dir.path().join("report.json"));
    let (out, report) = (out.to_str().unwrap(), report.to_str().unwrap());
    let args = ["displace", mesh, "--map", map, "-o", out, "--report", report, "-q"];
    relief_ok(args.iter().chain(&settings));
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(report).unwrap()).unwrap();
    let written = report["output_triangles"].as_u64().unwrap();
    for warm in [None, Some("--warm")] {
        let args = ["bench", "pipeline", mesh, "--map", map, "--runs", "2", "--json"];
        let out = relief_ok(args.iter().chain(&settings).copied().chain(warm));
        let runs: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(runs["triangles"].as_u64(), Some(written), "{warm:?}");
        assert_eq!(runs["warm"].as_bool(), Some(warm.is_some()));
        let seconds = runs["seconds"].as_array().unwrap();
        assert!(seconds.len() == 2 && seconds.iter().all(|s| s.as_f64().unwrap() > 0.0), "{runs}");
        for stages in runs["stages"].as_array().unwrap() {
            assert!(stages["refine"].as_f64().is_some() && stages["subdivide"].as_f64().is_some(), "{stages}");
        }
    }
    // The text form names the job, its count and the median.
    let out = relief_ok(["bench", "pipeline", mesh, "--map", map, "--runs", "1"].iter().chain(&settings));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains(&format!("bob_tri.obj + gravel.png -> {written} triangles")), "{text}");
    assert!(text.contains("median ") && text.contains("stages of the median run"), "{text}");
}

#[test]
fn real_meshes_come_out_sound() {
    let dir = tempfile::tempdir().unwrap();
    // Spot (quads, no normals: crease angle) and Bob (triangles, normals, groups).
    let cases = [
        (example("spot_quadrangulated.obj"), example("bricks.png"), true),
        (data("bob/bob_tri.obj"), data("gravel.png"), true),
    ];
    for (mesh, map, closed) in cases {
        let out = dir.path().join("real.obj");
        let args = ["displace", mesh.to_str().unwrap(), "--map", map.to_str().unwrap(), "-o", out.to_str().unwrap()];
        relief_ok(args.iter().chain(&["--strength", "0.01", "--tolerance", "5e-4", "-q"]));
        let result = relief::io::obj::read(&out).unwrap();
        assert_sound(&result, closed);
    }
}

#[test]
fn report_json_has_the_counts_stages_and_settings() {
    let dir = tempfile::tempdir().unwrap();
    let report = dir.path().join("r.json");
    let mesh = displace_case("plane_bumps", &dir.path().join("o.obj"), &["--report", report.to_str().unwrap()]);
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(json["input_triangles"], 128);
    assert_eq!(json["output_triangles"], mesh.triangles.len());
    assert_eq!(json["output_vertices"], mesh.positions.len());
    assert!(json["seconds"].as_f64().unwrap() > 0.0);
    for stage in ["refine", "subdivide", "displace", "normals", "output mesh", "write"] {
        assert!(json["stages"][stage].is_number(), "{stage}");
    }
    // The error mode's default tolerance: |strength| / 256.
    assert!((json["tolerance"].as_f64().unwrap() - 0.1 / 256.0).abs() < 1e-9);
    assert!(json["estimated_max_error"].as_f64().unwrap() <= 0.1 / 256.0 + 1e-9);
    assert_eq!(json["settings"]["refine"], "error");
    assert_eq!(json["settings"]["repair"], "balanced");
    assert_eq!(json["settings"]["midpoint"], "hermite");
}

#[test]
fn the_summary_gives_counts_and_stage_times() {
    let dir = tempfile::tempdir().unwrap();
    let case = data("cases/plane_bumps");
    let out = dir.path().join("o.obj");
    let (base, map) = (case.join("base.obj"), case.join("map.png"));
    let args = ["displace", base.to_str().unwrap(), "--map", map.to_str().unwrap()];
    let run = relief_ok(args.iter().chain(&["-o", out.to_str().unwrap()]));
    let text = String::from_utf8_lossy(&run.stdout);
    assert!(text.contains("128 triangles in"), "{text}");
    assert!(text.contains("stages (s): read mesh"), "{text}");
    let quiet = relief_ok(args.iter().chain(&["-o", out.to_str().unwrap(), "-q"]));
    assert!(quiet.stdout.is_empty());
}

#[test]
fn derivative_command_writes_an_image_of_the_map() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("der.png");
    let map = data("cases/plane_bumps/map.png");
    let mesh = data("cases/plane_bumps/base.obj");
    let run = relief_ok([
        "derivative",
        map.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--mesh",
        mesh.to_str().unwrap(),
        "--strength",
        "0.1",
    ]);
    assert!(String::from_utf8_lossy(&run.stdout).contains("largest derivative"));
    let der = HeightMap::load(&out, Wrap::Repeat).unwrap();
    assert_eq!((der.width, der.height), (128, 128));
    // Bumps on a flat field: the flat texels are 0, the largest is white.
    assert!(der.texels.contains(&0.0));
    assert!(der.texels.contains(&1.0));
    let exr = dir.path().join("der.exr");
    relief_ok(["derivative", map.to_str().unwrap(), "-o", exr.to_str().unwrap()]);
    let raw = HeightMap::load(&exr, Wrap::Repeat).unwrap();
    assert!(raw.texels.iter().all(|&v| (0.0..=std::f32::consts::PI).contains(&v)));
}

#[test]
fn with_no_arguments_it_runs_the_bundled_example() {
    let run = relief_ok(std::iter::empty::<&str>());
    let text = String::from_utf8_lossy(&run.stdout);
    assert!(text.contains("wrote the bundled example to"), "{text}");
    let path = text.lines().last().unwrap().trim_start_matches("wrote the bundled example to ").trim();
    let mesh = relief::io::obj::read(std::path::Path::new(path)).unwrap();
    assert_sound(&mesh, true);
}

#[test]
fn check_reports_what_the_invariant_checkers_see() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o.obj");
    displace_case("sphere_bumps", &out, &[]);
    let run = relief_ok(["check", out.to_str().unwrap(), "--json"]);
    let json: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    assert_eq!(json["watertight"], true);
    assert_eq!(json["t_junctions"], 0);
    // A square whose bottom edge is split on one side only: a T-junction.
    let tj = dir.path().join("tj.obj");
    let text = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0.5 0 0\nv 0.5 -1 0\nf 1 2 3\nf 1 3 4\nf 1 6 5\nf 5 6 2\n";
    std::fs::write(&tj, text).unwrap();
    let run = relief_ok(["check", tj.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&run.stdout);
    assert!(text.contains("t_junctions: 1"), "{text}");
    assert!(text.contains("watertight: no"), "{text}");
}

#[test]
fn version_completions_and_man_page_are_printed() {
    let version = relief_ok(["--version"]);
    assert!(String::from_utf8_lossy(&version.stdout).starts_with("relief 0."));
    let bash = relief_ok(["completions", "bash"]);
    let text = String::from_utf8_lossy(&bash.stdout);
    assert!(text.contains("_relief()") && text.contains("--midpoint"), "{}", &text[..200.min(text.len())]);
    let man = relief_ok(["man"]);
    let text = String::from_utf8_lossy(&man.stdout);
    assert!(text.contains(".TH relief 1") && text.contains("displace"));
}
