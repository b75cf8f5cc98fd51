//! `relief bench fidelity`: error against triangle count, measured against
//! analytic surfaces, for uniform subdivision and every refinement mode.
//!
//! Cases (built here, no files needed): a unit plane (8x8 grid, 128
//! triangles, strength 0.1) and a unit UV sphere (36x18, 1 224 triangles,
//! strength 0.2), each with a smooth-bump map and a band-limited noise map.
//! Sphere maps are functions of the direction, so they agree across the UV
//! seam and at the poles. Error: at every output vertex and at the centroid
//! and side midpoints of every triangle, the distance to the true displaced
//! surface along its normal line (vertical for the plane, radial for the
//! sphere); the table gives the maximum and the RMS.

use std::f32::consts::{PI, TAU};
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::Path;

use anyhow::Result;
use glam::{Vec2, Vec3};
use relief::mesh::Corner;
use relief::synthetic::{noise_2d, plane_map, plane_mesh};
use relief::{HeightMap, Mesh, MidpointRule, Options, Refine, Wrap};

/// One analytic case.
struct Case {
    name: &'static str,
    mesh: Mesh,
    map: HeightMap,
    strength: f32,
    sphere: bool,
}

/// One measured run.
struct Point {
    case: &'static str,
    mode: String,
    setting: String,
    triangles: usize,
    max: f64,
    rms: f64,
}

/// Runs the benchmark and writes `fidelity.md` and `fidelity.svg` to `dir`.
pub fn fidelity(dir: &Path, quick: bool) -> Result<()> {
    std::fs::create_dir_all(dir)?;
    let mut points = Vec::new();
    for case in cases(quick) {
        eprintln!("case {}", case.name);
        points.extend(sweep(&case)?);
    }
    let table = table(&points);
    relief::io::write_atomically(&dir.join("fidelity.md"), |w| w.write_all(table.as_bytes()))?;
    let svg = plot(&points);
    relief::io::write_atomically(&dir.join("fidelity.svg"), |w| w.write_all(svg.as_bytes()))?;
    write!(std::io::stdout(), "{table}")?;
    say!("wrote {} and {}", dir.join("fidelity.md").display(), dir.join("fidelity.svg").display());
    Ok(())
}

fn cases(quick: bool) -> Vec<Case> {
    let res = if quick { 128 } else { 512 };
    let plane = plane_mesh(8);
    let sphere = sphere_mesh(36, 18);
    vec![
        Case { name: "plane_bumps", mesh: plane.clone(), map: plane_map(res, bumps_2d), strength: 0.1, sphere: false },
        Case { name: "plane_noise", mesh: plane, map: plane_map(res, noise_2d), strength: 0.1, sphere: false },
        Case {
            name: "sphere_bumps",
            mesh: sphere.clone(),
            map: sphere_map(res, bumps_3d),
            strength: 0.2,
            sphere: true,
        },
        Case { name: "sphere_noise", mesh: sphere, map: sphere_map(res, noise_3d), strength: 0.2, sphere: true },
    ]
}

/// Uniform levels, then each refinement mode over its sweep.
fn sweep(case: &Case) -> Result<Vec<Point>> {
    let mut out = Vec::new();
    let base = Options { strength: case.strength, max_triangles: 50_000_000, ..Options::default() };
    let uniform_rule = if case.sphere { MidpointRule::Linear } else { MidpointRule::Hermite };
    for level in 0..=6 {
        let o = Options {
            refine: Refine::Uniform,
            max_level: level,
            midpoint: uniform_rule,
            repair: relief::Repair::Seed,
            ..base.clone()
        };
        out.push(measure(case, "uniform", format!("level {level}"), &o)?);
    }
    for tol in [4e-3, 2e-3, 1e-3, 5e-4, 2.5e-4, 1.25e-4] {
        let o = Options { tolerance: Some(tol), ..base.clone() };
        out.push(measure(case, "error", format!("tolerance {tol:e}"), &o)?);
    }
    for tol in [16.0, 4.0, 1.0, 0.25, 0.0625] {
        let o = Options { refine: Refine::Derivative, tolerance: Some(tol), ..base.clone() };
        out.push(measure(case, "derivative", format!("tolerance {tol}"), &o)?);
    }
    for n in [10_000u64, 50_000, 200_000] {
        let o = Options { budget: Some(n), ..base.clone() };
        out.push(measure(case, "budget", format!("budget {n}"), &o)?);
    }
    if case.sphere {
        for rule in [MidpointRule::Pn, MidpointRule::Butterfly, MidpointRule::Linear] {
            for tol in [2e-3, 1e-3, 5e-4] {
                let o = Options { tolerance: Some(tol), midpoint: rule, ..base.clone() };
                out.push(measure(case, &format!("error+{rule:?}").to_lowercase(), format!("tolerance {tol:e}"), &o)?);
            }
        }
    }
    Ok(out)
}

fn measure(case: &Case, mode: &str, setting: String, options: &Options) -> Result<Point> {
    let done = relief::displace(&case.mesh, &case.map, options)?;
    let (max, rms) = surface_error(case, &done.mesh);
    Ok(Point { case: case.name, mode: mode.to_string(), setting, triangles: done.mesh.triangles.len(), max, rms })
}

/// Max and RMS distance to the true surface along its normal line.
fn surface_error(case: &Case, mesh: &Mesh) -> (f64, f64) {
    let error = |p: Vec3| -> f64 {
        if case.sphere {
            let d = p.normalize();
            let h = case.map.sample(sphere_uv(d));
            (p.length() - (1.0 + case.strength * (h - 0.5))).abs() as f64
        } else {
            let h = case.map.sample(Vec2::new(p.x, p.y));
            (p.z - case.strength * (h - 0.5)).abs() as f64
        }
    };
    let (mut max, mut sum, mut n) = (0.0f64, 0.0f64, 0usize);
    let mut add = |e: f64| {
        max = max.max(e);
        sum += e * e;
        n += 1;
    };
    mesh.positions.iter().for_each(|&p| add(error(p)));
    for tri in mesh.corner_triangles() {
        let [a, b, c] = tri.map(|k| mesh.positions[k.position as usize]);
        for p in [(a + b + c) / 3.0, (a + b) * 0.5, (b + c) * 0.5, (c + a) * 0.5] {
            add(error(p));
        }
    }
    (max, (sum / n.max(1) as f64).sqrt())
}

/// The scorer's UV sphere: positions shared across the seam, UVs doubled
/// there, one position per pole with a UV per fan triangle, exact normals.
fn sphere_mesh(segments: u32, rings: u32) -> Mesh {
    let mut mesh = Mesh::default();
    let dir = |i: u32, j: u32| {
        let (lon, lat) = (TAU * i as f32 / segments as f32, PI * j as f32 / rings as f32 - PI / 2.0);
        Vec3::new(lat.cos() * lon.cos(), lat.cos() * lon.sin(), lat.sin())
    };
    // Positions: south pole, rings 1..rings-1 (segments each), north pole.
    mesh.positions.push(Vec3::new(0.0, 0.0, -1.0));
    for j in 1..rings {
        for i in 0..segments {
            mesh.positions.push(dir(i, j));
        }
    }
    mesh.positions.push(Vec3::new(0.0, 0.0, 1.0));
    mesh.normals = mesh.positions.clone();
    let north = mesh.positions.len() as u32 - 1;
    let pos = |i: u32, j: u32| {
        if j == 0 {
            0
        } else if j == rings {
            north
        } else {
            1 + (j - 1) * segments + i % segments
        }
    };
    let uv = |mesh: &mut Mesh, u: f32, v: f32| {
        mesh.uvs.push(Vec2::new(u, v));
        mesh.uvs.len() as u32 - 1
    };
    let mut triangles = Vec::new();
    for j in 0..rings {
        for i in 0..segments {
            let (u0, u1) = (i as f32 / segments as f32, (i + 1) as f32 / segments as f32);
            let (v0, v1) = (j as f32 / rings as f32, (j + 1) as f32 / rings as f32);
            let corner = |mesh: &mut Mesh, ii: u32, jj: u32, u: f32, v: f32| {
                let p = pos(ii, jj);
                Corner::new(p, uv(mesh, u, v), p)
            };
            let um = (i as f32 + 0.5) / segments as f32;
            if j == 0 {
                let t = [
                    corner(&mut mesh, i, 0, um, 0.0),
                    corner(&mut mesh, i + 1, 1, u1, v1),
                    corner(&mut mesh, i, 1, u0, v1),
                ];
                triangles.push(t);
            } else if j == rings - 1 {
                let t = [
                    corner(&mut mesh, i, j, u0, v0),
                    corner(&mut mesh, i + 1, j, u1, v0),
                    corner(&mut mesh, i, rings, um, 1.0),
                ];
                triangles.push(t);
            } else {
                let a = corner(&mut mesh, i, j, u0, v0);
                let b = corner(&mut mesh, i + 1, j, u1, v0);
                let c = corner(&mut mesh, i + 1, j + 1, u1, v1);
                let d = corner(&mut mesh, i, j + 1, u0, v1);
                triangles.push([a, b, c]);
                triangles.push([a, c, d]);
            }
        }
    }
    mesh.set_corners(&triangles);
    mesh
}

fn sphere_uv(d: Vec3) -> Vec2 {
    let u = d.y.atan2(d.x) / TAU;
    Vec2::new(u.rem_euclid(1.0), (d.z.clamp(-1.0, 1.0).asin() + PI / 2.0) / PI)
}

fn sphere_map(res: usize, f: fn(Vec3) -> f32) -> HeightMap {
    let (w, h) = (2 * res, res);
    let texels = (0..w * h)
        .map(|k| {
            let (u, v) = (((k % w) as f32 + 0.5) / w as f32, ((k / w) as f32 + 0.5) / h as f32);
            let (lon, lat) = (u * TAU, v * PI - PI / 2.0);
            let d = Vec3::new(lat.cos() * lon.cos(), lat.cos() * lon.sin(), lat.sin());
            // Flat near the poles, so each pole has one height (as the scorer's maps).
            let fade = ((75f32.to_radians() - lat.abs()) / 10f32.to_radians()).clamp(0.0, 1.0);
            0.5 + (f(d) - 0.5) * fade
        })
        .collect();
    HeightMap::new(w, h, texels, Wrap::Repeat).expect("sizes agree")
}

fn bumps_2d(p: Vec2) -> f32 {
    const B: [(f32, f32, f32, f32); 5] = [
        (0.3, 0.3, 0.06, 0.5),
        (0.7, 0.4, 0.04, 0.4),
        (0.45, 0.75, 0.08, 0.3),
        (0.8, 0.8, 0.03, 0.45),
        (0.15, 0.6, 0.05, -0.3),
    ];
    let mut h = 0.3;
    for (x, y, r, a) in B {
        // Tileable: the nearest copy of each bump.
        let d = (p - Vec2::new(x, y)).map(|c| c - c.round());
        h += a * (-d.length_squared() / (2.0 * r * r)).exp();
    }
    h
}

fn bumps_3d(d: Vec3) -> f32 {
    const B: [([f32; 3], f32, f32); 6] = [
        ([1.0, 0.0, 0.2], 0.25, 0.4),
        ([0.0, 1.0, -0.3], 0.15, 0.35),
        ([-1.0, 0.2, 0.5], 0.3, -0.3),
        ([0.3, -1.0, 0.0], 0.2, 0.3),
        ([-0.5, -0.6, -0.4], 0.1, 0.4),
        ([0.6, 0.6, 0.6], 0.2, -0.25),
    ];
    let mut h = 0.5;
    for (c, r, a) in B {
        let c = Vec3::from(c).normalize();
        h += a * (-(d - c).length_squared() / (2.0 * r * r)).exp();
    }
    h
}

fn noise_3d(d: Vec3) -> f32 {
    let mut h = 0.5;
    for k in 1..=40u32 {
        let kf = k as f32;
        let dir = Vec3::new((kf * 1.3).sin() * (kf * 2.1).cos(), (kf * 1.3).sin() * (kf * 2.1).sin(), (kf * 1.3).cos());
        let f = 2.0 + kf * 0.45;
        h += 0.3 / f.powf(1.2) * (f * TAU * dir.dot(d) / 2.0 + kf).sin() / 3.0;
    }
    h
}

fn table(points: &[Point]) -> String {
    let mut s = String::from(
        "| case | mode | setting | triangles | max error | rms error |\n| --- | --- | --- | --- | --- | --- |\n",
    );
    for p in points {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {:.3e} | {:.3e} |",
            p.case, p.mode, p.setting, p.triangles, p.max, p.rms
        );
    }
    s
}

/// Log-log panels, one per case: max error against triangles, a line per mode.
fn plot(points: &[Point]) -> String {
    let cases: Vec<&str> = points.iter().map(|p| p.case).fold(Vec::new(), |mut v, c| {
        if !v.contains(&c) {
            v.push(c);
        }
        v
    });
    let (pw, ph, m) = (460.0, 340.0, 60.0);
    let width = pw * 2.0;
    let height = ph * cases.len().div_ceil(2) as f64;
    let colours = ["#444", "#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b"];
    // Plot area inside a panel, with a legend column on its right.
    let (plot_w, plot_h) = (pw - 1.2 * m - 100.0, ph - 1.7 * m);
    let mut s = format!("<svg xmlns='http://www.w3.org/2000/svg' width='{width}' height='{height}' font-family='sans-serif' font-size='11'>\n<rect width='100%' height='100%' fill='white'/>\n");
    for (ci, case) in cases.iter().enumerate() {
        let (ox, oy) = ((ci % 2) as f64 * pw, (ci / 2) as f64 * ph);
        let pts: Vec<&Point> = points.iter().filter(|p| p.case == *case && p.max > 0.0).collect();
        let lx = |v: f64| v.max(1.0).log10();
        let (x0, x1) = (
            pts.iter().map(|p| lx(p.triangles as f64)).fold(f64::MAX, f64::min).floor(),
            pts.iter().map(|p| lx(p.triangles as f64)).fold(f64::MIN, f64::max).ceil(),
        );
        let (y0, y1) = (
            pts.iter().map(|p| p.max.log10()).fold(f64::MAX, f64::min).floor(),
            pts.iter().map(|p| p.max.log10()).fold(f64::MIN, f64::max).ceil(),
        );
        let px = |v: f64| ox + m + (lx(v) - x0) / (x1 - x0).max(1e-9) * plot_w;
        let py = |e: f64| oy + ph - m + (e.log10() - y0) / (y1 - y0).max(1e-9) * -plot_h;
        let _ = writeln!(
            s,
            "<text x='{}' y='{}' font-size='13' font-weight='bold'>{case}: max error vs triangles</text>",
            ox + m,
            oy + 20.0
        );
        let _ = writeln!(
            s,
            "<rect x='{}' y='{}' width='{}' height='{}' fill='none' stroke='#999'/>",
            ox + m,
            oy + 0.7 * m,
            plot_w,
            plot_h
        );
        for d in x0 as i32..=x1 as i32 {
            let x = px(10f64.powi(d));
            let _ = writeln!(s, "<text x='{x}' y='{}' text-anchor='middle'>1e{d}</text>", oy + ph - m + 14.0);
        }
        for d in y0 as i32..=y1 as i32 {
            let y = py(10f64.powi(d));
            let _ = writeln!(s, "<text x='{}' y='{y}' text-anchor='end'>1e{d}</text>", ox + m - 4.0);
        }
        let modes: Vec<&str> = pts.iter().map(|p| p.mode.as_str()).fold(Vec::new(), |mut v, c| {
            if !v.contains(&c) {
                v.push(c);
            }
            v
        });
        for (mi, mode) in modes.iter().enumerate() {
            let colour = colours[mi % colours.len()];
            let mut line: Vec<&&Point> = pts.iter().filter(|p| p.mode == *mode).collect();
            line.sort_by_key(|p| p.triangles);
            let path: Vec<String> =
                line.iter().map(|p| format!("{:.1},{:.1}", px(p.triangles as f64), py(p.max))).collect();
            let _ =
                writeln!(s, "<polyline points='{}' fill='none' stroke='{colour}' stroke-width='1.8'/>", path.join(" "));
            for p in &line {
                let _ = writeln!(
                    s,
                    "<circle cx='{:.1}' cy='{:.1}' r='2.5' fill='{colour}'/>",
                    px(p.triangles as f64),
                    py(p.max)
                );
            }
            let _ = writeln!(
                s,
                "<text x='{}' y='{}' fill='{colour}'>{mode}</text>",
                ox + m + plot_w + 8.0,
                oy + 0.7 * m + 14.0 * (mi + 1) as f64
            );
        }
    }
    s + "</svg>\n"
}

/// `relief bench speed`: the pipeline on a generated job of about
/// `triangles` output triangles — an n x n grid whose UVs tile a band-limited
/// noise map every 8 quads, so the output grows with n^2 at a constant
/// density — timed `runs` times. Prints the median seconds and output
/// triangles per second, and the process's peak resident memory per output
/// triangle (Linux: `VmHWM`). `uniform`: the same grid in uniform
/// subdivision, every triangle to level 4.
pub fn speed(triangles: u64, runs: usize, uniform: bool) -> Result<()> {
    let (mesh, map, options) = match uniform {
        true => relief::synthetic::uniform_speed_case(triangles),
        false => relief::synthetic::speed_case(triangles)?,
    };
    let n = ((mesh.triangles.len() / 2) as f64).sqrt().round() as u32;
    let mut timed = Vec::new();
    let mut out = 0;
    for _ in 0..runs.max(1) {
        let started = std::time::Instant::now();
        let done = relief::displace(&mesh, &map, &options)?;
        timed.push((started.elapsed().as_secs_f64(), done.stages));
        out = done.mesh.triangles.len();
    }
    timed.sort_by(|a, b| a.0.total_cmp(&b.0));
    let seconds: Vec<f64> = timed.iter().map(|t| t.0).collect();
    let median = seconds[seconds.len() / 2];
    let stages = &timed[timed.len() / 2].1;
    let peak = peak_resident_bytes();
    say!(
        "grid {n}x{n} ({} base triangles) -> {out} triangles: median {median:.3} s of {} runs, {:.2} M triangles/s, \
         peak resident {} MiB = {} bytes per output triangle, {} threads",
        2 * n * n,
        seconds.len(),
        out as f64 / median / 1e6,
        peak.map_or("?".to_string(), |b| (b >> 20).to_string()),
        peak.map_or("?".to_string(), |b| (b / out.max(1) as u64).to_string()),
        rayon::current_num_threads()
    );
    let stages: Vec<String> =
        stages.iter().filter(|s| s.seconds >= 0.005).map(|s| format!("{} {:.2} s", s.name, s.seconds)).collect();
    say!("stages of the median run: {}", stages.join(", "));
    Ok(())
}

/// `relief bench pipeline`: `run` (one displacement of a job read once)
/// made `runs` times in this process, each timed from the loaded inputs to
/// the output mesh in memory, as `relief displace --report`'s stages less
/// reading and writing; `warm` says whether the process keeps freed memory
/// ([`relief::memory::keep_freed`], set by the caller). Prints every run's
/// seconds in order (the first always in fresh pages), the median and the
/// fastest, as text or as one JSON object.
pub fn pipeline(
    label: &str,
    runs: usize,
    warm: bool,
    json: bool,
    mut run: impl FnMut() -> Result<relief::Displaced>,
) -> Result<()> {
    let mut seconds = Vec::new();
    let mut stages = Vec::new();
    let mut triangles = 0;
    for _ in 0..runs.max(1) {
        let started = std::time::Instant::now();
        // The output mesh is dropped here, before the next run, as a host
        // drops the mesh it replaces.
        let done = run()?;
        seconds.push(started.elapsed().as_secs_f64());
        triangles = done.mesh.triangles.len();
        stages.push(done.stages);
    }
    let mut sorted = seconds.clone();
    sorted.sort_by(f64::total_cmp);
    let (median, fastest) = (sorted[sorted.len() / 2], sorted[0]);
    if json {
        let stages: Vec<serde_json::Value> = stages
            .iter()
            .map(|s| s.iter().map(|s| (s.name.to_string(), serde_json::json!(s.seconds))).collect())
            .collect();
        let report = serde_json::json!({
            "job": label,
            "triangles": triangles,
            "threads": rayon::current_num_threads(),
            "warm": warm,
            "seconds": seconds,
            "stages": stages,
            "peak_resident_bytes": peak_resident_bytes(),
        });
        say!("{report}");
        return Ok(());
    }
    let rate = |s: f64| triangles as f64 / s / 1e6;
    let each: Vec<String> = seconds.iter().map(|s| format!("{s:.3}")).collect();
    say!(
        "{label} -> {triangles} triangles, {} runs in one process ({}, {} threads): {} s",
        seconds.len(),
        if warm { "warm: freed memory kept for the next run" } else { "freed memory returned" },
        rayon::current_num_threads(),
        each.join(", ")
    );
    say!(
        "median {median:.3} s ({:.2} M triangles/s), fastest {fastest:.3} s ({:.2} M triangles/s)",
        rate(median),
        rate(fastest)
    );
    let middle = seconds.iter().position(|&s| s == median).unwrap_or(0);
    let line: Vec<String> =
        stages[middle].iter().filter(|s| s.seconds >= 0.0005).map(|s| format!("{} {:.3}", s.name, s.seconds)).collect();
    say!("stages of the median run (s): {}", line.join(", "));
    Ok(())
}

/// The process's peak resident set size, where `/proc` tells it.
fn peak_resident_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}
