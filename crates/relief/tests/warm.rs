//! A process that keeps freed memory for its next run
//! ([`relief::memory::keep_freed`]) makes the same meshes as one that
//! returns it. In a test binary of its own: the setting is the process's,
//! and cannot be undone.

use relief::{synthetic, Options, Refine};

#[test]
fn runs_after_keeping_freed_memory_make_the_same_meshes() {
    let mesh = synthetic::plane_mesh(6);
    let map = synthetic::plane_map(128, synthetic::noise_2d);
    let jobs = [
        Options { strength: 0.05, tolerance: Some(2e-4), ..Options::default() },
        Options { strength: 0.05, refine: Refine::Uniform, max_level: 5, ..Options::default() },
    ];
    let before: Vec<_> = jobs.iter().map(|o| relief::displace(&mesh, &map, o).unwrap().mesh).collect();
    relief::memory::keep_freed();
    for round in 0..2 {
        for (options, want) in jobs.iter().zip(&before) {
            let got = relief::displace(&mesh, &map, options).unwrap().mesh;
            assert!(got.triangles.len() > 10_000, "{:?}: {}", options.refine, got.triangles.len());
            assert!(&got == want, "{:?}, round {round}: the mesh changed", options.refine);
        }
    }
}
