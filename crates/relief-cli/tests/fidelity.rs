//! Fidelity features through the CLI: the error mode keeps its tolerance,
//! the budget lands within 1% below N, balanced repair makes no slivers,
//! analytic normals match the surface, and curved midpoint rules beat the
//! straight one on a sphere.

mod common;

use common::*;
use glam::{Vec2, Vec3};
use relief::{HeightMap, Mesh, Wrap};

fn plane_map() -> HeightMap {
    HeightMap::load(&data("cases/plane_bumps/map.png"), Wrap::Repeat).unwrap()
}

/// Largest vertical distance to the displaced plane over a grid of points
/// on every triangle.
fn plane_error(mesh: &Mesh, map: &HeightMap) -> f32 {
    let mut worst = 0.0f32;
    for tri in mesh.corner_triangles() {
        let [a, b, c] = tri.map(|k| mesh.positions[k.position as usize]);
        for i in 0..=8 {
            for j in 0..=8 - i {
                let (u, v) = (i as f32 / 8.0, j as f32 / 8.0);
                let p = a * (1.0 - u - v) + b * u + c * v;
                worst = worst.max((p.z - 0.1 * (map.sample(Vec2::new(p.x, p.y)) - 0.5)).abs());
            }
        }
    }
    worst
}

#[test]
fn the_error_mode_keeps_its_tolerance() {
    let dir = tempfile::tempdir().unwrap();
    let map = plane_map();
    for (tol, repair) in [(2e-3f32, "balanced"), (5e-4, "balanced"), (5e-4, "seed")] {
        let report = dir.path().join("r.json");
        let args = ["--tolerance", &tol.to_string(), "--repair", repair, "--report", report.to_str().unwrap()];
        let mesh = displace_case("plane_bumps", &dir.path().join("o.obj"), &args);
        let err = plane_error(&mesh, &map);
        assert!(err <= 1.25 * tol, "tolerance {tol}, {repair} repair: error {err}");
        let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
        assert!(json["estimated_max_error"].as_f64().unwrap() <= tol as f64 * 1.0001);
    }
}

#[test]
fn the_budget_lands_within_one_percent_below_it() {
    let dir = tempfile::tempdir().unwrap();
    for n in [500usize, 2000, 8000, 30000] {
        let mesh = displace_case("plane_bumps", &dir.path().join("o.obj"), &["--budget", &n.to_string()]);
        let got = mesh.triangles.len();
        assert!(got <= n && got * 100 >= n * 99, "budget {n}: {got}");
        assert_sound(&mesh, false);
    }
}

#[test]
fn the_budget_is_the_error_mode_at_the_tolerance_it_reaches() {
    // Worst first to a budget splits exactly what the error mode splits at
    // the deviation left, so both runs make the same mesh.
    let dir = tempfile::tempdir().unwrap();
    let report = dir.path().join("r.json");
    let budget = displace_case(
        "plane_bumps",
        &dir.path().join("b.obj"),
        &["--budget", "6000", "--report", report.to_str().unwrap()],
    );
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let left = json["estimated_max_error"].as_f64().unwrap() as f32;
    // The unrefined run and at least one search step, its tolerance
    // chosen by probes (the plane has 128 base triangles: enough to
    // sample).
    assert!(json["budget_runs"].as_u64().unwrap() >= 2, "{json}");
    assert!(json["budget_probes"].as_u64().unwrap() >= 1, "{json}");
    let error = displace_case("plane_bumps", &dir.path().join("e.obj"), &["--tolerance", &left.to_string()]);
    assert_eq!(budget.triangles.len(), error.triangles.len());
    assert_eq!(budget.positions, error.positions);
}

/// Share of triangles whose smallest angle, in the plane's (x, y), is
/// under 10 degrees.
fn sliver_share(mesh: &Mesh) -> f64 {
    let slivers = mesh
        .corner_triangles()
        .filter(|t| {
            let p = t.map(|k| {
                let q = mesh.positions[k.position as usize];
                Vec3::new(q.x, q.y, 0.0)
            });
            let (_, angles) = relief::normals::face_normal_and_angles(p);
            angles.iter().fold(f32::MAX, |a, &b| a.min(b)) < 10f32.to_radians()
        })
        .count();
    slivers as f64 / mesh.triangles.len() as f64
}

#[test]
fn balanced_repair_makes_no_slivers_where_the_seed_zigzag_does() {
    let dir = tempfile::tempdir().unwrap();
    let balanced = displace_case("plane_bumps", &dir.path().join("b.obj"), &["--tolerance", "2e-4"]);
    let seed = displace_case("plane_bumps", &dir.path().join("s.obj"), &["--tolerance", "2e-4", "--repair", "seed"]);
    assert_eq!(sliver_share(&balanced), 0.0);
    assert!(sliver_share(&seed) > 0.0, "the seed zigzag makes some here");
    assert_sound(&balanced, false);
}

#[test]
fn analytic_normals_follow_the_map_gradient() {
    let dir = tempfile::tempdir().unwrap();
    let map = plane_map();
    let rms = |normals: &str| {
        let mesh = displace_case("plane_bumps", &dir.path().join("n.obj"), &["--normals", normals]);
        let (du, mut sum, mut n) = (0.5 / 128.0, 0.0f64, 0);
        for tri in mesh.corner_triangles() {
            for c in tri {
                let uv = mesh.uvs[c.uv as usize];
                let hx = (map.sample(uv + Vec2::new(du, 0.0)) - map.sample(uv - Vec2::new(du, 0.0))) / (2.0 * du);
                let hy = (map.sample(uv + Vec2::new(0.0, du)) - map.sample(uv - Vec2::new(0.0, du))) / (2.0 * du);
                let truth = Vec3::new(-0.1 * hx, -0.1 * hy, 1.0).normalize();
                let angle = mesh.normals[c.normal as usize].dot(truth).clamp(-1.0, 1.0).acos().to_degrees();
                sum += (angle * angle) as f64;
                n += 1;
            }
        }
        (sum / n as f64).sqrt()
    };
    let (analytic, angle) = (rms("analytic"), rms("angle"));
    assert!(analytic < 0.05, "analytic {analytic} deg");
    assert!(angle > 4.0 * analytic, "angle-weighted {angle} deg");
}

#[test]
fn curved_midpoints_beat_the_straight_one_on_a_sphere() {
    let dir = tempfile::tempdir().unwrap();
    let map = HeightMap::load(&data("cases/sphere_bumps/map.png"), Wrap::Repeat).unwrap();
    // Radial error at vertices and centroids against the analytic sphere.
    let error = |midpoint: &str| {
        let mesh =
            displace_case("sphere_bumps", &dir.path().join("s.obj"), &["--midpoint", midpoint, "--tolerance", "2e-3"]);
        assert_sound(&mesh, true);
        let radial = |p: Vec3| {
            let d = p.normalize();
            let uv = Vec2::new(
                (d.y.atan2(d.x) / std::f32::consts::TAU).rem_euclid(1.0),
                d.z.asin() / std::f32::consts::PI + 0.5,
            );
            (p.length() - (1.0 + 0.2 * (map.sample(uv) - 0.5))).abs()
        };
        mesh.corner_triangles()
            .map(|t| {
                let [a, b, c] = t.map(|k| mesh.positions[k.position as usize]);
                radial((a + b + c) / 3.0)
            })
            .fold(0.0f32, f32::max)
    };
    let linear = error("linear");
    for rule in ["hermite", "pn", "butterfly"] {
        let e = error(rule);
        assert!(e < 0.6 * linear, "{rule}: {e} against linear {linear}");
    }
}

#[test]
fn budget_and_butterfly_outputs_do_not_depend_on_the_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let case = data("cases/sphere_bumps");
    let (base, map) = (case.join("base.obj"), case.join("map.png"));
    for extra in
        [&["--budget", "20000"][..], &["--midpoint", "butterfly", "--tolerance", "1e-3"], &["--midpoint", "pn"]]
    {
        let run = |threads: &str| {
            let out = dir.path().join(format!("t{threads}.obj"));
            let args = ["--threads", threads, "displace", base.to_str().unwrap(), "--map", map.to_str().unwrap()];
            relief_ok(args.iter().chain(&["-o", out.to_str().unwrap(), "-q", "--strength", "0.2"]).chain(extra));
            std::fs::read(out).unwrap()
        };
        assert!(run("1") == run("2"), "{extra:?}: outputs differ between 1 and 2 threads");
    }
}
