//! The whole pipeline on small random meshes, maps and options: no panic,
//! any mesh it returns has no NaN, and no T-junction unless the input had
//! them already (coincident positions, zero-area faces and overlapping
//! soups put vertices on other edges before Relief does anything).
#![no_main]
use arbitrary::Arbitrary;
use glam::{Vec2, Vec3};
use libfuzzer_sys::fuzz_target;
use relief::mesh::{Corner, NONE};
use relief::{MidpointRule, Options, Refine, Repair};

#[derive(Arbitrary, Debug)]
struct Input {
    points: Vec<(i8, i8, i8)>,
    uvs: Vec<(i8, i8)>,
    faces: Vec<(u8, u8, u8)>,
    texels: Vec<u8>,
    mode: u8,
    midpoint: u8,
    seed_repair: bool,
    tolerance: u8,
    budget: Option<u16>,
}

fuzz_target!(|input: Input| {
    if input.points.len() < 3 || input.uvs.is_empty() || input.faces.is_empty() || input.texels.len() < 4 {
        return;
    }
    let positions: Vec<Vec3> = input.points.iter().take(32).map(|&(x, y, z)| Vec3::new(x as f32, y as f32, z as f32) / 16.0).collect();
    let uvs: Vec<Vec2> = input.uvs.iter().take(32).map(|&(u, v)| Vec2::new(u as f32, v as f32) / 32.0).collect();
    let (np, nu) = (positions.len(), uvs.len());
    let triangles: Vec<[Corner; 3]> = input
        .faces
        .iter()
        .take(24)
        .map(|&(a, b, c)| [a, b, c].map(|i| Corner::new(i as u32 % np as u32, i as u32 % nu as u32, NONE)))
        .collect();
    let side = (input.texels.len() as f64).sqrt() as usize;
    let texels = input.texels[..side * side].iter().map(|&t| t as f32 / 255.0).collect();
    let map = relief::HeightMap::new(side, side, texels, relief::Wrap::Repeat).unwrap();
    let mesh = relief::Mesh::from_corners(positions, uvs, vec![], &triangles);
    let options = Options {
        strength: 0.1,
        refine: [Refine::Error, Refine::Derivative, Refine::Uniform][input.mode as usize % 3],
        tolerance: Some((input.tolerance as f32 + 1.0) / 256.0),
        budget: input.budget.map(|b| b as u64 + 1).filter(|_| input.mode % 3 == 0),
        midpoint: [MidpointRule::Hermite, MidpointRule::Linear, MidpointRule::Pn, MidpointRule::Butterfly][input.midpoint as usize % 4],
        repair: if input.seed_repair { Repair::Seed } else { Repair::Balanced },
        max_level: 4,
        max_triangles: 100_000,
        ..Options::default()
    };
    let clean = relief::check::check_mesh(&mesh).clean();
    if let Ok(out) = relief::displace(&mesh, &map, &options) {
        let tris: Vec<[u32; 3]> = out.mesh.corner_triangles().map(|t| t.map(|c| c.position)).collect();
        let report = relief::check::check(&out.mesh.positions, &tris);
        assert_eq!(report.non_finite_positions, 0);
        if clean {
            assert_eq!(report.t_junctions, 0, "{report:?}");
        }
    }
});

