//! Relief: adaptive displacement mapping of triangle meshes.
//!
//! Give it a mesh with UVs and a height map; it subdivides the triangles
//! only where the map has detail, moves the vertices along their normals and
//! returns a crack-free mesh. The method is the one of the seed article
//! ("Displacement Mapping", Rhythm & Hues); the conventions are DESIGN.md's.
//!
//! ```text
//!  mesh ──► prepare ──► edges ────────────────────────────────┐
//!  map ───► error test (or derivative map) ──► refine ──► repair check / balance
//!      ──► subdivide ──► displace ──► normals ──► mesh
//! ```
//!
//! [`displace()`](fn@displace) runs every stage; each stage is also public
//! ([`prepare`], [`error_test`], [`derivative::DerivativeMap`],
//! [`edges::EdgeTable`], [`refine::refine`] or [`budget::refine`],
//! [`verify::verify`], [`balance::balance`], [`subdivide::subdivide`],
//! [`displace::displace`], [`normals::angle_weighted`] or
//! [`normals::analytic`]) for people who want them one by one.
//!
//! ```
//! use relief::{HeightMap, Mesh, Options, Wrap};
//! use relief::mesh::Corner;
//! use glam::{Vec2, Vec3};
//!
//! // One triangle, UVs over the unit square, and a 16x16 map with a bump.
//! // Each corner names a position, a UV and a normal.
//! let mesh = Mesh::from_corners(
//!     vec![Vec3::ZERO, Vec3::X, Vec3::Y],
//!     vec![Vec2::ZERO, Vec2::X, Vec2::Y],
//!     vec![Vec3::Z],
//!     &[[Corner::new(0, 0, 0), Corner::new(1, 1, 0), Corner::new(2, 2, 0)]],
//! );
//! let texels = (0..256).map(|i| if i == 3 * 16 + 3 { 1.0 } else { 0.5 }).collect();
//! let map = HeightMap::new(16, 16, texels, Wrap::Clamp).unwrap();
//! let out = relief::displace(&mesh, &map, &Options { strength: 0.1, ..Options::default() })?;
//! assert!(out.mesh.triangles.len() > 1);
//! // Triangles are vertex ids; a vertex is a distinct corner.
//! let [a, b, c] = out.mesh.corners(0);
//! assert!(a.position != b.position && b.position != c.position);
//! # Ok::<(), relief::Error>(())
//! ```

pub mod balance;
pub mod budget;
pub mod butterfly;
pub mod check;
pub mod derivative;
pub mod deviation;
pub mod displace;
pub mod edges;
pub mod error;
mod finite;
pub mod height_map;
pub mod io;
mod jobs;
pub mod key_map;
pub mod keys;
pub mod lanes;
pub mod lattice;
pub mod memory;
pub mod mesh;
pub mod midpoint;
pub mod normals;
pub mod progress;
pub mod refine;
pub mod render;
pub mod repair;
pub mod subdivide;
pub mod synthetic;
pub mod udim;
pub mod vector;
pub mod verify;

use std::time::Instant;

use glam::Vec2;
use rayon::prelude::*;

pub use displace::Crease;
pub use error::{Error, Result};
pub use height_map::{HeightMap, Wrap};
pub use mesh::Mesh;
pub use midpoint::MidpointRule;
pub use repair::Repair;

/// How refinement decides where to split.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Refine {
    /// Split while the estimated deviation from the displaced surface, in
    /// world units, exceeds the tolerance. Default.
    #[default]
    Error,
    /// The seed's test: split while area (in texels) times the largest
    /// derivative (radians) under the triangle exceeds the tolerance.
    Derivative,
    /// Every triangle split down to `max_level`: uniform subdivision, for
    /// comparison.
    Uniform,
}

/// Where output normals come from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Normals {
    /// Angle-weighted average of the displaced facets. Default.
    #[default]
    Angle,
    /// The displaced surface's own normal, from the map's gradient in the
    /// base surface's frame.
    Analytic,
}

/// Everything [`displace()`](fn@displace) can be told. Defaults follow Blender's Displace
/// modifier where it has a word for the setting.
#[derive(Clone, Debug, PartialEq)]
pub struct Options {
    /// World distance of one unit of height. Default value: 1.
    pub strength: f32,
    /// Height that does not move. Default value: 0.5 (use 0 for maps whose
    /// zero is black).
    pub midlevel: f32,
    /// The split criterion. Default value: error.
    pub refine: Refine,
    /// The criterion's tolerance: world units in the error mode, area in
    /// texels times radians in the derivative mode. Default value: `None`,
    /// which means `|strength| / 256` (about one 8-bit height step) in the
    /// error mode, none with a budget, and 1 in the derivative mode.
    pub tolerance: Option<f32>,
    /// Refine worst error first until the output has at most this many
    /// triangles (error mode; the tolerance still stops it early). Default
    /// value: `None`.
    pub budget: Option<u64>,
    /// Deepest 1-to-4 split below a base triangle, at most 15. Default
    /// value: 10.
    pub max_level: u32,
    /// The run fails rather than make more output triangles than this.
    /// Default value: 20 000 000.
    pub max_triangles: u64,
    /// How crease and corner positions move. Default value: average.
    pub crease: Crease,
    /// Where new vertices on smooth edges go. Default value: hermite.
    pub midpoint: MidpointRule,
    /// How leaves next to finer neighbours are triangulated. Default value:
    /// balanced.
    pub repair: Repair,
    /// Where output normals come from. Default value: angle.
    pub normals: Normals,
    /// For meshes without normals or smoothing groups: faces meeting at a
    /// smaller angle than this (degrees) are smooth. Default value: 30.
    pub crease_angle: f32,
    /// Texels per unit of height for the derivative map; `None` uses
    /// DESIGN.md's `strength / texel_size`. Default value: `None`.
    pub height_scale: Option<f32>,
    /// Also give each output triangle's split level ([`Displaced::levels`],
    /// for pictures). Default value: false.
    pub levels: bool,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            strength: 1.0,
            midlevel: 0.5,
            refine: Refine::Error,
            tolerance: None,
            budget: None,
            max_level: 10,
            max_triangles: 20_000_000,
            crease: Crease::Average,
            midpoint: MidpointRule::Hermite,
            repair: Repair::Balanced,
            normals: Normals::Angle,
            crease_angle: 30.0,
            height_scale: None,
            levels: false,
        }
    }
}

impl Options {
    /// Checks every field's range.
    pub fn validate(&self) -> Result<()> {
        let bad = |name, message: &str| Err(Error::Option { name, message: message.into() });
        if !self.strength.is_finite() {
            return bad("strength", "must be a finite number");
        }
        if !self.midlevel.is_finite() {
            return bad("midlevel", "must be a finite number");
        }
        if self.tolerance.is_some_and(|t| !(t.is_finite() && t > 0.0)) {
            return bad("tolerance", "must be a number greater than 0");
        }
        if self.max_level > lattice::MAX_LEVEL {
            return bad("max-level", "must be at most 15");
        }
        if self.max_triangles == 0 {
            return bad("max-triangles", "must be at least 1");
        }
        if self.budget.is_some_and(|b| b == 0 || b > self.max_triangles) {
            return bad("budget", "must be at least 1 and at most --max-triangles");
        }
        if self.budget.is_some() && self.refine != Refine::Error {
            return bad("budget", "works with the error refinement only");
        }
        if !(0.0..=180.0).contains(&self.crease_angle) {
            return bad("crease-angle", "must be between 0 and 180 degrees");
        }
        if self.height_scale.is_some_and(|s| !s.is_finite()) {
            return bad("height-scale", "must be a finite number");
        }
        Ok(())
    }

    /// The tolerance in use: the given one, or the mode's default (none
    /// with a budget: then only the budget stops refinement).
    pub fn tolerance_for(&self, texel_size: f64) -> f32 {
        self.tolerance.unwrap_or(match (self.refine, self.budget) {
            (Refine::Derivative, _) => 1.0,
            (Refine::Uniform, _) => 0.0,
            (Refine::Error, Some(_)) => 0.0,
            (Refine::Error, None) => (self.strength.abs() / 256.0).max(texel_size as f32 * 1e-3),
        })
    }
}

/// How long one stage took.
#[derive(Clone, Debug, PartialEq)]
pub struct Stage {
    pub name: &'static str,
    pub seconds: f64,
}

/// The result of [`displace()`](fn@displace): the output mesh and what it took.
#[derive(Clone, Debug)]
pub struct Displaced {
    /// The displaced mesh: shared positions, per-corner UVs and normals.
    pub mesh: Mesh,
    pub input_triangles: usize,
    /// Base triangles dropped because they repeat a position.
    pub degenerate_removed: usize,
    /// World length of one texel (DESIGN.md).
    pub texel_size: f64,
    /// Texels per unit of height used by the derivative map.
    pub height_scale: f32,
    /// The largest value of the derivative map, radians (derivative mode).
    pub max_derivative: Option<f32>,
    /// The tolerance used: in the budget mode, the one its search reached.
    pub tolerance: f32,
    /// Leaves of the refinement before repair (each becomes one or more
    /// output triangles).
    pub leaves: usize,
    /// The error and budget modes' estimate of the largest deviation left.
    pub estimated_max_error: Option<f32>,
    /// The budget mode's error-mode refinements, its search's runs (the
    /// unrefined one included).
    pub budget_runs: Option<usize>,
    /// The budget mode's probes: refinements of one base triangle in eight
    /// that chose its first full run's tolerance.
    pub budget_probes: Option<usize>,
    /// Each output triangle's split level below its base triangle (empty
    /// unless [`Options::levels`]): `floor(log4)` of their UV areas' ratio,
    /// so a repair's half of a level-`L` leaf counts as `L`.
    pub levels: Vec<u8>,
    pub stages: Vec<Stage>,
}

/// Runs the whole pipeline: subdivides `mesh` where `map` has detail and
/// displaces it. The map's own [`Wrap`] mode applies.
pub fn displace(mesh: &Mesh, map: &HeightMap, options: &Options) -> Result<Displaced> {
    displace_with_progress(mesh, map, options, &progress::Silent)
}

/// [`displace`], telling `progress` as stages begin and base triangles
/// finish. The result does not depend on it.
pub fn displace_with_progress(
    mesh: &Mesh,
    map: &HeightMap,
    options: &Options,
    progress: &dyn progress::Progress,
) -> Result<Displaced> {
    displace_field(mesh, Field::Height(map), options, progress)
}

/// What moves the surface.
#[derive(Clone, Copy, Debug)]
pub enum Field<'a> {
    /// A height map, along the normals.
    Height(&'a HeightMap),
    /// A vector map ([`vector`]); the split tests bound each channel.
    Vector(&'a vector::VectorMap),
}

impl<'a> Field<'a> {
    /// The map that places the texels (the first channel of a vector map).
    pub fn primary(&self) -> &'a HeightMap {
        match self {
            Field::Height(map) => map,
            Field::Vector(v) => &v.channels[0],
        }
    }

    /// A vector map's other channels.
    fn others(&self) -> &'a [HeightMap] {
        match self {
            Field::Height(_) => &[],
            Field::Vector(v) => &v.channels[1..],
        }
    }
}

/// [`displace_with_progress`] for any [`Field`].
pub fn displace_field(
    mesh: &Mesh,
    field: Field<'_>,
    options: &Options,
    progress: &dyn progress::Progress,
) -> Result<Displaced> {
    options.validate()?;
    if matches!(field, Field::Vector(_)) && options.normals == Normals::Analytic {
        let message = "analytic normals need a height map (use angle-weighted normals with a vector map)";
        return Err(Error::Option { name: "normals", message: message.into() });
    }
    let map = field.primary();
    let mut clock = Clock::new(progress);
    let (base, degenerate_removed) = prepare(mesh, options)?;
    base.check_map_reach("mesh", map.width, map.height)?;
    clock.lap("prepare");
    let texel_size = derivative::texel_size(&base, map)
        .ok_or_else(|| Error::mesh("mesh", "the UVs cover no area, so the map cannot be placed"))?;
    let height_scale = options.height_scale.unwrap_or_else(|| derivative::height_scale(options.strength, texel_size));
    let tolerance = options.tolerance_for(texel_size);
    let edges = edges::EdgeTable::new(&base);
    clock.lap("edges");
    progress.stage("error bounds", 0);
    let mut test = (options.refine == Refine::Error).then(|| {
        let mut test = error_test(&base, map, options, texel_size);
        test.extra = field.others().iter().map(|m| deviation::Deviation::new(m, options.strength)).collect();
        test
    });
    clock.lap("error bounds");
    let settings = subdivide::Settings {
        midpoint: options.midpoint,
        repair: options.repair,
        max_triangles: options.max_triangles,
    };
    let (mut refined, leaves, told) = if options.refine == Refine::Uniform {
        let (refined, leaves) = subdivide_uniform(&base, &edges, options, &settings, &mut clock)?;
        (refined, leaves, Told::default())
    } else {
        let (mut trees, told) =
            decide_splits(&base, &edges, field, options, (texel_size, height_scale), test.as_mut(), &mut clock)?;
        clock.lap("refine");
        // The budget's search runs the repair check with every refinement.
        if let (Some(test), None) = (&test, options.budget) {
            // The keys the check kept (for counting) are not needed here.
            drop(verify::verify_with(&base, &edges, &mut trees, test, options.repair, progress));
            clock.lap("repair check");
        } else if options.repair == Repair::Balanced && test.is_none() {
            progress.stage("balance", 0);
            balance::balance(&base, &edges, &mut trees);
            clock.lap("balance");
        }
        // Refinement's and the check's scratch is free now: give it back
        // before the output grows (see `memory`).
        let leaves = trees.iter().map(|t| t.leaves.len()).sum();
        memory::release_for(leaves);
        let refined = subdivide::subdivide_with(&base, &edges, trees, &settings, progress)?;
        memory::release_for(leaves);
        clock.lap("subdivide");
        (refined, leaves, told)
    };
    // The budget's search leaves its test at the tolerance it reached.
    let tolerance = test.as_ref().map_or(tolerance, |t| t.tolerance);
    let params =
        displace::Displacement { strength: options.strength, midlevel: options.midlevel, crease: options.crease };
    progress.stage("displace", 0);
    // With angle-weighted normals, the displacement hands back the
    // directions' buffer zeroed, for the normals to sum into.
    let mut zeros = None;
    let positions = match field {
        Field::Height(map) if options.normals == Normals::Angle => {
            zeros = Some(displace::displace_taking_directions(&mut refined, map, &params));
            std::mem::take(&mut refined.positions)
        }
        Field::Height(map) => {
            displace::displace_in_place(&mut refined, map, &params);
            std::mem::take(&mut refined.positions)
        }
        Field::Vector(vectors) => vector::displace(&base, &refined, vectors, &params),
    };
    clock.lap("displace");
    progress.stage("normals", 0);
    let normals = match options.normals {
        Normals::Angle => match zeros {
            Some(zeros) => normals::angle_weighted_onto(&positions, refined.vertex_table(), &refined.triangles, zeros),
            None => {
                let buffer = std::mem::take(&mut refined.normals);
                normals::angle_weighted_into(&positions, refined.vertex_table(), &refined.triangles, buffer)
            }
        },
        Normals::Analytic => normals::analytic(&base, &refined, map, options.strength),
    };
    clock.lap("normals");
    let levels = if options.levels { split_levels(&base, &refined) } else { Vec::new() };
    let material = base.material.as_ref().map(|m| refined.per_triangle(m));
    let vertices = refined.take_all_vertices();
    let mesh_out = Mesh {
        positions,
        uvs: refined.uvs,
        normals,
        vertices,
        triangles: refined.triangles,
        smoothing: None,
        material,
    };
    // The output's vertex list is part of the finished mesh, so of the
    // pipeline's time: unlapped, it fell between the stages (8.5-9 ms at
    // uniform level 6 on two threads).
    clock.lap("output mesh");
    Ok(Displaced {
        mesh: mesh_out,
        input_triangles: mesh.triangles.len(),
        degenerate_removed,
        texel_size,
        height_scale,
        max_derivative: told.max_derivative,
        tolerance,
        leaves,
        estimated_max_error: told.estimated_max_error,
        budget_runs: told.budget_runs,
        budget_probes: told.budget_probes,
        levels,
        stages: clock.stages,
    })
}

/// Each refined triangle's level (see [`Displaced::levels`]).
fn split_levels(base: &Mesh, refined: &subdivide::Refined) -> Vec<u8> {
    let uv_area = |uvs: [Vec2; 3]| (uvs[1] - uvs[0]).perp_dot(uvs[2] - uvs[0]).abs() as f64;
    refined
        .par_corner_triangles()
        .zip(&refined.base_triangles())
        .map(|(tri, &b)| {
            let whole = uv_area(base.corners(b as usize).map(|c| base.uvs[c.uv as usize]));
            let part = uv_area(tri.map(|c| refined.uvs[c.uv as usize]));
            match part > 0.0 {
                true => ((whole / part).log(4.0) + 1e-3).floor().clamp(0.0, 15.0) as u8,
                false => 0,
            }
        })
        .collect()
}

/// Uniform subdivision to `--max-level`: one tree, which every base
/// triangle shares ([`refine::uniform_tree`]), drawn from one plan
/// ([`subdivide::subdivide_shared_with`]); returns the mesh and its leaf
/// count. No balance: every leaf is at one level, so no side holds a
/// vertex but its ends (a test in `balance` checks it).
fn subdivide_uniform(
    base: &Mesh,
    edges: &edges::EdgeTable,
    options: &Options,
    settings: &subdivide::Settings,
    clock: &mut Clock<'_>,
) -> Result<(subdivide::Refined, usize)> {
    clock.progress.stage("refine", 0);
    let tree = refine::uniform_tree(options.max_level, base.triangles.len(), options.max_triangles)?;
    clock.lap("refine");
    let leaves = tree.leaves.len() * base.triangles.len();
    let refined = subdivide::subdivide_shared_with(base, edges, tree, settings, clock.progress)?;
    clock.lap("subdivide");
    Ok((refined, leaves))
}

/// What the report tells of a mode's split decisions.
#[derive(Default)]
struct Told {
    /// The largest derivative (derivative mode).
    max_derivative: Option<f32>,
    /// The estimated deviation left (error modes).
    estimated_max_error: Option<f32>,
    /// The budget's search's refinements and probes (budget mode).
    budget_runs: Option<usize>,
    budget_probes: Option<usize>,
}

/// The split decisions of the chosen mode (not uniform).
fn decide_splits(
    base: &Mesh,
    edges: &edges::EdgeTable,
    field: Field<'_>,
    options: &Options,
    (texel_size, height_scale): (f64, f32),
    error_test: Option<&mut refine::ErrorTest>,
    clock: &mut Clock<'_>,
) -> Result<(Vec<refine::Tree>, Told)> {
    let tolerance = options.tolerance_for(texel_size);
    let map = field.primary();
    if options.refine == Refine::Derivative {
        let mut der = derivative::DerivativeMap::new(map, height_scale);
        // A vector map: the steepest channel at each texel.
        for other in field.others() {
            let more = derivative::DerivativeMap::new(other, height_scale);
            der.values.iter_mut().zip(&more.values).for_each(|(a, b)| *a = a.max(*b));
        }
        clock.lap("derivative");
        let test = refine::SplitTest::new(&der, tolerance as f64, texel_size, options.max_level);
        let criterion = refine::Criterion::Derivative(test);
        let trees = refine::refine_with(base, &criterion, options.max_triangles, clock.progress)?;
        return Ok((trees, Told { max_derivative: Some(der.max()), ..Told::default() }));
    }
    let test = error_test.expect("the error mode builds its test");
    if let Some(target) = options.budget {
        clock.progress.stage("refine", 0);
        let found = budget::refine(base, edges, test, target, options.repair)?;
        let told = Told {
            estimated_max_error: Some(found.left),
            budget_runs: Some(found.runs),
            budget_probes: Some(found.probes),
            ..Told::default()
        };
        return Ok((found.trees, told));
    }
    let trees = refine::refine_with(base, &refine::Criterion::Error(&*test), options.max_triangles, clock.progress)?;
    let worst = trees.iter().map(|t| t.max_error).fold(0.0f32, f32::max);
    Ok((trees, Told { estimated_max_error: Some(worst), ..Told::default() }))
}

/// The error-driven split test for `base` (prepared) and `map`: the map's
/// min/max pyramid and each base triangle's curvature term.
pub fn error_test<'a>(base: &Mesh, map: &'a HeightMap, options: &Options, texel_size: f64) -> refine::ErrorTest<'a> {
    let curvature = base
        .corner_triangles()
        .map(|tri| {
            let frames = tri.map(|c| midpoint::Frame {
                position: base.positions[c.position as usize],
                normal: base.normals[c.normal as usize],
            });
            deviation::curvature_term(options.midpoint, frames, [true; 3])
        })
        .collect();
    let spread =
        base.corner_triangles().map(|t| deviation::spread_term(t.map(|c| base.normals[c.normal as usize]))).collect();
    refine::ErrorTest {
        deviation: deviation::Deviation::new(map, options.strength),
        extra: Vec::new(),
        tolerance: options.tolerance_for(texel_size),
        curvature,
        spread,
        flats: base
            .corner_triangles()
            .map(|t| repair::Flat::new(t.map(|c| base.positions[c.position as usize])))
            .collect(),
        midlevel: options.midlevel,
        max_level: options.max_level.min(lattice::MAX_LEVEL),
    }
}

/// The base mesh as the stages need it: no degenerate triangles, valid,
/// every corner with a unit normal.
pub fn prepare(mesh: &Mesh, options: &Options) -> Result<(Mesh, usize)> {
    let mut base = mesh.clone();
    let removed = base.remove_degenerate();
    base.validate("mesh")?;
    for n in &mut base.normals {
        *n = n.normalize_or_zero();
    }
    normals::complete(&mut base, options.crease_angle.to_radians());
    Ok((base, removed))
}

/// Times consecutive stages, and carries the progress sink to them.
struct Clock<'a> {
    last: Instant,
    stages: Vec<Stage>,
    progress: &'a dyn progress::Progress,
}

impl<'a> Clock<'a> {
    fn new(progress: &'a dyn progress::Progress) -> Self {
        Clock { last: Instant::now(), stages: Vec::new(), progress }
    }

    fn lap(&mut self, name: &'static str) {
        let now = Instant::now();
        self.stages.push(Stage { name, seconds: (now - self.last).as_secs_f64() });
        self.last = now;
    }
}
