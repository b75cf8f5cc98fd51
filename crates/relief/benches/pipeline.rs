//! The whole pipeline and each stage, throughput in output triangles:
//! - `spot_bricks_1M`: the bundled example refined to about a million
//!   triangles (Spot, 5 856 triangles, with the brick map, strength 0.02,
//!   error tolerance 1.5e-4);
//! - `grid_noise_<N>`: the generated job of `relief bench speed`
//!   ([`relief::synthetic::speed_case`]) at about `N` output triangles, for
//!   each `N` in `RELIEF_BENCH_SIZES` (comma-separated; default 2000000,
//!   `2000000,10000000,50000000` for the cost's growth with size — the
//!   50M group takes hours, its stages being run ten times each);
//! - `grid_uniform_<N>`: the same sizes in uniform subdivision
//!   ([`relief::synthetic::uniform_speed_case`]): the pipeline and its
//!   subdivision from the shared tree.
//!
//! In `spot_bricks_1M` and each `grid_noise_<N>`, `pipeline_budget` runs
//! the budget mode at the count `pipeline` makes: the cost of its
//! tolerance search against one error-mode run, in the same process.
//!
//! Run: `cargo bench -p relief --bench pipeline`

use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use relief::{balance, edges, normals, refine, subdivide, HeightMap, Options, Wrap};

fn setup() -> (relief::Mesh, HeightMap, Options) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples");
    let mesh = relief::io::obj::read(&root.join("spot_quadrangulated.obj")).unwrap();
    let map = HeightMap::load(&root.join("bricks.png"), Wrap::Repeat).unwrap();
    let options = Options { strength: 0.02, tolerance: Some(1.5e-4), ..Options::default() };
    (mesh, map, options)
}

fn bench(c: &mut Criterion) {
    let (mesh, map, options) = setup();
    stages(c, "spot_bricks_1M", &mesh, &map, &options);
    let sizes = std::env::var("RELIEF_BENCH_SIZES").unwrap_or_else(|_| "2000000".into());
    for size in sizes.split(',').map(|s| s.trim().parse::<u64>().expect("RELIEF_BENCH_SIZES: comma-separated counts")) {
        let (mesh, map, options) = relief::synthetic::speed_case(size).unwrap();
        stages(c, &format!("grid_noise_{size}"), &mesh, &map, &options);
        uniform(c, size);
    }
}

/// `relief bench speed --uniform`'s job: the pipeline and subdivision from
/// the shared tree (the stage that does nearly all of its work).
fn uniform(c: &mut Criterion, size: u64) {
    let (mesh, map, options) = relief::synthetic::uniform_speed_case(size);
    let out = relief::displace(&mesh, &map, &options).unwrap();
    let mut group = c.benchmark_group(format!("grid_uniform_{size}"));
    group.sample_size(10);
    group.throughput(Throughput::Elements(out.mesh.triangles.len() as u64));
    group.bench_function("pipeline", |b| b.iter(|| relief::displace(&mesh, &map, &options).unwrap()));
    let (base, _) = relief::prepare(&mesh, &options).unwrap();
    let table = edges::EdgeTable::new(&base);
    let settings = subdivide::Settings { max_triangles: u64::MAX, ..Default::default() };
    let silent = &relief::progress::Silent;
    group.bench_function("subdivide", |b| {
        b.iter(|| {
            let tree = refine::uniform_tree(options.max_level, base.triangles.len(), u64::MAX).unwrap();
            subdivide::subdivide_shared_with(&base, &table, tree, &settings, silent).unwrap()
        })
    });
    group.finish();
}

/// The pipeline, then each stage on the previous stage's output.
fn stages(c: &mut Criterion, name: &str, mesh: &relief::Mesh, map: &HeightMap, options: &Options) {
    let out = relief::displace(mesh, map, options).unwrap();
    let triangles = out.mesh.triangles.len() as u64;
    println!(
        "{name}: {} base triangles -> {triangles} triangles, {} vertices",
        mesh.triangles.len(),
        out.mesh.positions.len()
    );

    let mut group = c.benchmark_group(name);
    group.sample_size(10);
    group.throughput(Throughput::Elements(triangles));
    group.bench_function("pipeline", |b| b.iter(|| relief::displace(mesh, map, options).unwrap()));
    // The budget mode at the error mode's count: its tolerance search
    // against the one error-mode run above, in the same process.
    let budget = Options { budget: Some(triangles), tolerance: None, ..options.clone() };
    group.bench_function("pipeline_budget", |b| b.iter(|| relief::displace(mesh, map, &budget).unwrap()));

    // The stages one by one, each on the previous stage's output.
    let (base, _) = relief::prepare(mesh, options).unwrap();
    let texel = relief::derivative::texel_size(&base, map).unwrap();
    let table = edges::EdgeTable::new(&base);
    let test = || relief::error_test(&base, map, options, texel);
    let error_test = test();
    let criterion = refine::Criterion::Error(&error_test);
    group.bench_function("error_bounds", |b| b.iter(test));
    group.bench_function("refine", |b| b.iter(|| refine::refine(&base, &criterion, u64::MAX).unwrap()));
    let mut trees = refine::refine(&base, &criterion, u64::MAX).unwrap();
    group.bench_function("balance", |b| {
        b.iter_batched(
            || trees.clone(),
            |mut t| balance::balance(&base, &table, &mut t),
            criterion::BatchSize::LargeInput,
        )
    });
    balance::balance(&base, &table, &mut trees);
    let mut checked = trees.clone();
    group.bench_function("repair_check", |b| {
        b.iter_batched(
            || checked.clone(),
            |mut t| relief::verify::verify(&base, &table, &mut t, &test(), options.repair),
            criterion::BatchSize::LargeInput,
        )
    });
    relief::verify::verify(&base, &table, &mut checked, &test(), options.repair);
    let trees = checked;
    let settings = subdivide::Settings { max_triangles: u64::MAX, ..Default::default() };
    group.bench_function("subdivide", |b| {
        b.iter_batched(
            || trees.clone(),
            |t| subdivide::subdivide(&base, &table, t, &settings).unwrap(),
            criterion::BatchSize::LargeInput,
        )
    });
    let refined = subdivide::subdivide(&base, &table, trees, &settings).unwrap();
    let params = relief::displace::Displacement {
        strength: options.strength,
        midlevel: options.midlevel,
        crease: options.crease,
    };
    group.bench_function("displace", |b| b.iter(|| relief::displace::displace(&refined, map, &params)));
    let positions = relief::displace::displace(&refined, map, &params);
    group.bench_function("normals", |b| {
        b.iter(|| {
            normals::angle_weighted(&positions, refined.vertex_table(), &refined.triangles, refined.normals.len())
        })
    });
    group.bench_function("write_obj", |b| {
        b.iter(|| {
            let mut sink = Vec::with_capacity(64 << 20);
            relief::io::obj::write_to(&mut sink, &out.mesh).unwrap();
            sink
        })
    });
    group.bench_function("write_ply", |b| {
        b.iter(|| {
            let mut sink = Vec::with_capacity(64 << 20);
            relief::io::ply::write_to(&mut sink, &out.mesh, false).unwrap();
            sink
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
