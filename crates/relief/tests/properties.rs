//! Property tests: random meshes — closed and open, with duplicate
//! positions, degenerate and zero-area triangles, flipped faces, UVs far
//! outside [0, 1], coordinates near 1e-30 and 1e30 — and random maps and
//! options through the whole pipeline. It never panics; it either fails
//! with an error or returns a mesh with no NaN; with no T-junction where
//! the input had none; and, where the input was closed and consistently
//! wound, watertight. The triangle counts the budget's search relies on
//! are what subdivision makes.

use glam::{Vec2, Vec3};
use proptest::prelude::*;
use relief::mesh::Corner;
use relief::{check, HeightMap, Mesh, MidpointRule, Options, Refine, Repair, Wrap};

/// An octahedron (closed, consistently wound) scaled by `scale`, with
/// per-face UV islands offset by `uv_offset`.
fn octahedron(scale: f32, jitter: &[f32], uv_offset: Vec2, uv_scale: f32) -> Mesh {
    let mut positions = vec![Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z];
    for (p, j) in positions.iter_mut().zip(jitter.chunks(3)) {
        *p = (*p + Vec3::new(j[0], j[1], j[2]) * 0.3) * scale;
    }
    let faces = [[0u32, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]];
    let mut mesh = Mesh { positions, ..Mesh::default() };
    let mut triangles = Vec::new();
    for (f, face) in faces.iter().enumerate() {
        let base = mesh.uvs.len() as u32;
        let o = uv_offset + Vec2::new((f % 4) as f32, (f / 4) as f32) * uv_scale;
        mesh.uvs.extend([o, o + Vec2::X * uv_scale, o + Vec2::Y * uv_scale]);
        triangles.push(std::array::from_fn(|k| Corner::new(face[k], base + k as u32, relief::mesh::NONE)));
    }
    mesh.with_corners(&triangles)
}

fn map(seed: u64, size: usize, wrap: Wrap) -> HeightMap {
    let mut x = seed | 1;
    let texels = (0..size * size)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x % 1000) as f32 / 1000.0
        })
        .collect();
    HeightMap::new(size, size, texels, wrap).unwrap()
}

fn options(mode: u8, midpoint: u8, seed_repair: bool, tolerance: f32) -> Options {
    Options {
        strength: 0.05,
        refine: [Refine::Error, Refine::Derivative, Refine::Uniform][mode as usize % 3],
        tolerance: Some(tolerance),
        midpoint: [MidpointRule::Hermite, MidpointRule::Linear, MidpointRule::Pn, MidpointRule::Butterfly]
            [midpoint as usize % 4],
        repair: if seed_repair { Repair::Seed } else { Repair::Balanced },
        max_level: 4,
        max_triangles: 60_000,
        ..Options::default()
    }
}

fn position_triangles(mesh: &Mesh) -> Vec<[u32; 3]> {
    mesh.corner_triangles().map(|t| t.map(|c| c.position)).collect()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, ..ProptestConfig::default() })]

    #[test]
    fn closed_meshes_stay_watertight(
        jitter in prop::collection::vec(-1.0f32..1.0, 18),
        scale_exp in -25i32..25,
        uv_offset in (-1000.0f32..1000.0, -1000.0f32..1000.0),
        uv_scale in 0.01f32..3.0,
        seed in any::<u64>(),
        clamp in any::<bool>(),
        mode in 0u8..3, midpoint in 0u8..4, seed_repair in any::<bool>(),
        tolerance in 1e-4f32..1.0,
    ) {
        let scale = 10f32.powi(scale_exp);
        let mesh = octahedron(scale, &jitter, Vec2::new(uv_offset.0, uv_offset.1), uv_scale);
        let m = map(seed, 16, if clamp { Wrap::Clamp } else { Wrap::Repeat });
        let o = Options { strength: 0.05 * scale, ..options(mode, midpoint, seed_repair, tolerance * scale) };
        let result = relief::displace(&mesh, &m, &o);
        prop_assert!(result.is_ok(), "{:?}", result.as_ref().err());
        if let Ok(out) = result {
            let r = check::check(&out.mesh.positions, &position_triangles(&out.mesh));
            prop_assert_eq!(r.non_finite_positions, 0);
            prop_assert!(out.mesh.normals.iter().all(|n| n.is_finite()));
            prop_assert!(r.watertight(), "{:?}", r);
        }
    }

    #[test]
    fn any_soup_never_panics_and_leaves_no_t_junction(
        points in prop::collection::vec((-2.0f32..2.0, -2.0f32..2.0, -0.5f32..0.5), 3..9),
        faces in prop::collection::vec((0u32..9, 0u32..9, 0u32..9), 1..12),
        uvs in prop::collection::vec((-50.0f32..50.0, -50.0f32..50.0), 3..9),
        seed in any::<u64>(),
        mode in 0u8..3, midpoint in 0u8..4, seed_repair in any::<bool>(),
        tolerance in 1e-3f32..1.0,
    ) {
        let positions: Vec<Vec3> = points.iter().map(|&(x, y, z)| Vec3::new(x, y, z)).collect();
        // Duplicate a position, so that coincident vertices appear too.
        let mut positions = positions;
        positions.push(positions[0]);
        let uv: Vec<Vec2> = uvs.iter().map(|&(u, v)| Vec2::new(u, v)).collect();
        let n = positions.len() as u32;
        let triangles: Vec<[Corner; 3]> = faces
            .iter()
            .map(|&(a, b, c)| [a % n, b % n, c % n].map(|p| Corner::new(p, p % uv.len() as u32, relief::mesh::NONE)))
            .collect();
        let mesh = Mesh::from_corners(positions, uv, vec![], &triangles);
        let m = map(seed, 8, Wrap::Repeat);
        let clean = relief::check::check_mesh(&mesh).clean();
        match relief::displace(&mesh, &m, &options(mode, midpoint, seed_repair, tolerance)) {
            Ok(out) => {
                let r = check::check(&out.mesh.positions, &position_triangles(&out.mesh));
                prop_assert_eq!(r.non_finite_positions, 0);
                if clean {
                    prop_assert_eq!(r.t_junctions, 0, "{:?}", r);
                }
            }
            Err(e) => prop_assert!(!e.to_string().is_empty()),
        }
    }

    #[test]
    fn counted_triangles_are_the_triangles_subdivision_makes(
        jitter in prop::collection::vec(-1.0f32..1.0, 18),
        uv_offset in (-10.0f32..10.0, -10.0f32..10.0),
        uv_scale in 0.05f32..2.0,
        seed in any::<u64>(),
        seed_repair in any::<bool>(),
        tolerance in 1e-4f32..1e-2,
    ) {
        use relief::{edges::EdgeTable, refine, subdivide, verify};
        let mesh = octahedron(1.0, &jitter, Vec2::new(uv_offset.0, uv_offset.1), uv_scale);
        let m = map(seed, 16, Wrap::Repeat);
        let o = Options { max_level: 6, ..options(0, 0, seed_repair, tolerance) };
        let (base, _) = relief::prepare(&mesh, &o).unwrap();
        let texel = relief::derivative::texel_size(&base, &m).unwrap();
        let test = relief::error_test(&base, &m, &o, texel);
        let edges = EdgeTable::new(&base);
        let Ok(mut trees) = refine::refine(&base, &refine::Criterion::Error(&test), 200_000) else {
            return Ok(());
        };
        let count = verify::verify_counting(&base, &edges, &mut trees, &test, o.repair);
        prop_assert_eq!(count, subdivide::count_triangles(&edges, &trees));
        let settings = subdivide::Settings { repair: o.repair, max_triangles: u64::MAX, ..Default::default() };
        let made = subdivide::subdivide(&base, &edges, trees, &settings).unwrap().triangles.len() as u64;
        prop_assert_eq!(count, made);
    }
}
