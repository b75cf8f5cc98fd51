//! Helpers shared by the CLI tests: running the binary the way a user does,
//! and the invariant checks every output must pass.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use relief::check::Report;
use relief::Mesh;

/// The folder of test fixtures.
pub fn data(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(rel)
}

/// The repository's examples folder.
pub fn example(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples").join(rel)
}

/// Runs `relief` with `args`.
pub fn relief<I, S>(args: I) -> Output
where
    I: IntoIterator<Item = S>,
    S: AsRef<std::ffi::OsStr>,
{
    Command::new(env!("CARGO_BIN_EXE_relief")).args(args).env("RUST_BACKTRACE", "1").output().expect("the binary runs")
}

/// Runs `relief` and asserts success.
pub fn relief_ok<I, S>(args: I) -> Output
where
    I: IntoIterator<Item = S>,
    S: AsRef<std::ffi::OsStr>,
{
    let out = relief(args);
    assert!(out.status.success(), "relief failed: {}", String::from_utf8_lossy(&out.stderr));
    out
}

/// The arguments of `relief displace MESH --map MAP -o OUT EXTRA...`.
pub fn displace_args(mesh: &Path, map: &Path, out: &Path, extra: &[&str]) -> Vec<String> {
    let mut args: Vec<String> = vec!["displace".into(), mesh.display().to_string(), "--map".into()];
    args.extend([map.display().to_string(), "-o".into(), out.display().to_string()]);
    args.extend(extra.iter().map(|s| s.to_string()));
    args
}

/// Runs `relief displace` on a generated case folder with its S and M.
pub fn displace_case(case: &str, out: &Path, extra: &[&str]) -> Mesh {
    let dir = data(&format!("cases/{case}"));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("case.json")).unwrap()).unwrap();
    let (s, m) = (json["S"].as_f64().unwrap().to_string(), json["M"].as_f64().unwrap().to_string());
    let mut args: Vec<String> = vec!["displace".into(), dir.join("base.obj").display().to_string()];
    args.extend(["--map".into(), dir.join("map.png").display().to_string()]);
    args.extend(["-o".into(), out.display().to_string(), "-q".into()]);
    args.extend(["--strength".into(), s, "--midlevel".into(), m]);
    args.extend(extra.iter().map(|s| s.to_string()));
    relief_ok(&args);
    relief::io::obj::read(out).expect("the output reads back")
}

/// The invariant checkers' view of a mesh.
pub fn check(mesh: &Mesh) -> Report {
    relief::check::check_mesh(mesh)
}

/// Asserts the invariants every output holds: no T-junction, consistent
/// winding, no degenerate or NaN triangle, finite unit normals; and, for a
/// closed input, watertight.
pub fn assert_sound(mesh: &Mesh, closed: bool) {
    let r = check(mesh);
    assert_eq!(r.t_junctions, 0, "{r:?}");
    assert_eq!(r.misoriented_edges, 0, "{r:?}");
    assert_eq!(r.nonmanifold_edges, 0, "{r:?}");
    assert_eq!(r.degenerate_triangles, 0, "{r:?}");
    assert_eq!(r.non_finite_positions, 0, "{r:?}");
    if closed {
        assert!(r.watertight(), "{r:?}");
    }
    for n in &mesh.normals {
        assert!((n.length() - 1.0).abs() < 1e-4, "normal {n}");
    }
}

/// Asserts that a failed run printed one clear line containing `needles`,
/// exited with 1, and left no file at `output`.
pub fn assert_fails_cleanly(out: &Output, needles: &[&str], output: &Path) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "one line: {stderr}");
    assert!(stderr.starts_with("error: "), "{stderr}");
    for n in needles {
        assert!(stderr.contains(n), "{stderr:?} should contain {n:?}");
    }
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(!output.exists(), "no output file may be left");
    let dir = output.parent().unwrap();
    let leftovers: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains("relief-tmp"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
}
