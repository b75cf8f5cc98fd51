//! Flags, commands and the end-of-run summary.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::{Args, CommandFactory, Parser, Subcommand, ValueEnum};
use relief::{Crease, HeightMap, MidpointRule, Normals, Options, Refine, Repair, Wrap};

/// Adaptive displacement mapping: subdivide a mesh only where its height map
/// has detail, displace it along its normals, write a crack-free mesh.
///
/// With no command, runs the bundled example (examples/ in the repository).
#[derive(Parser, Debug)]
#[command(name = "relief", version, about, long_about)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    /// Worker threads (default: one per core). The output does not depend on it.
    #[arg(long, global = true, value_name = "N")]
    threads: Option<usize>,
    /// Wait for every output to reach the disk (fsync) before it replaces
    /// the target: durable against a power cut, at the disk's speed.
    #[arg(long, global = true)]
    sync: bool,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Subdivide and displace MESH by a height map.
    Displace(DisplaceArgs),
    /// Write the seed's derivative map of a height map as an image.
    Derivative(DerivativeArgs),
    /// Report what the invariant checkers see in a mesh: boundary,
    /// non-manifold and misoriented edges, T-junctions, degenerate triangles.
    Check {
        /// The mesh (.obj, .ply, .gltf, .glb).
        mesh: PathBuf,
        /// Print the report as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Draw a mesh to a PNG image (a CPU z-buffer renderer: shaded, with an
    /// optional wireframe).
    Render {
        /// The mesh (.obj, .ply, .gltf, .glb).
        mesh: PathBuf,
        /// The image (.png).
        #[arg(short, long, value_name = "VIEW.png")]
        output: PathBuf,
        /// Draw every triangle's edges over the shading.
        #[arg(long)]
        wireframe: bool,
        #[command(flatten)]
        view: ViewArgs,
    },
    /// Convert a mesh between formats (.obj, .ply, .gltf, .glb), keeping
    /// positions, UVs, normals and materials.
    Convert {
        /// The input mesh.
        input: PathBuf,
        /// The output mesh, its format told by the extension.
        output: PathBuf,
        /// glTF input: which TEXCOORD_n to keep as the UVs.
        #[arg(long, default_value_t = 0, value_name = "N")]
        uv_set: u32,
        /// PLY output: ASCII instead of binary.
        #[arg(long)]
        ascii: bool,
    },
    /// Benchmarks.
    #[command(subcommand)]
    Bench(BenchCommand),
    /// Print a shell completion script (bash, zsh, fish, elvish, powershell).
    Completions {
        /// The shell.
        shell: clap_complete::Shell,
    },
    /// Print the man page (roff), e.g. `relief man > relief.1`.
    Man,
}

/// Where pictures are taken from, and their size.
#[derive(Args, Debug, Clone)]
struct ViewArgs {
    /// Image size in pixels.
    #[arg(long, default_value = "1024x768", value_name = "WxH", value_parser = parse_size)]
    size: (u32, u32),
    /// Camera azimuth around +Y and elevation, in degrees.
    #[arg(long, default_value = "30,20", value_name = "AZIMUTH,ELEVATION", value_parser = parse_view, allow_hyphen_values = true)]
    view: (f32, f32),
}

impl ViewArgs {
    fn view(&self, wireframe: bool) -> relief::render::View {
        let ((width, height), (azimuth, elevation)) = (self.size, self.view);
        relief::render::View { width, height, azimuth, elevation, wireframe }
    }
}

fn parse_size(text: &str) -> std::result::Result<(u32, u32), String> {
    let bad = || format!("'{text}' is not a size like 1024x768 (1 to 8192 each way)");
    let (w, h) = text.split_once(['x', 'X']).ok_or_else(bad)?;
    let (w, h): (u32, u32) = (w.trim().parse().map_err(|_| bad())?, h.trim().parse().map_err(|_| bad())?);
    ((1..=8192).contains(&w) && (1..=8192).contains(&h)).then_some((w, h)).ok_or_else(bad)
}

fn parse_view(text: &str) -> std::result::Result<(f32, f32), String> {
    let bad = || format!("'{text}' is not AZIMUTH,ELEVATION in degrees (elevation -90..90)");
    let (a, e) = text.split_once(',').ok_or_else(bad)?;
    let (a, e): (f32, f32) = (a.trim().parse().map_err(|_| bad())?, e.trim().parse().map_err(|_| bad())?);
    (a.is_finite() && (-90.0..=90.0).contains(&e)).then_some((a, e)).ok_or_else(bad)
}

#[derive(Subcommand, Debug)]
enum BenchCommand {
    /// Error against triangle count on analytic planes and spheres, for
    /// uniform subdivision and every refinement mode: a table and an SVG plot.
    Fidelity {
        /// Folder for fidelity.md and fidelity.svg.
        #[arg(short, long, default_value = "out/fidelity", value_name = "DIR")]
        output: PathBuf,
        /// Small maps (128 texels) for a fast check.
        #[arg(long)]
        quick: bool,
    },
    /// The pipeline's speed and peak memory on a generated job of about N
    /// output triangles (a grid tiling a noise map).
    Speed {
        /// Output triangles to aim for (the job lands within a few percent).
        #[arg(long, default_value_t = 2_000_000, value_name = "N")]
        triangles: u64,
        /// Timed runs; the median is printed.
        #[arg(long, default_value_t = 3, value_name = "R")]
        runs: usize,
        /// Uniform subdivision (every grid triangle to level 4) instead of the error mode.
        #[arg(long)]
        uniform: bool,
    },
    /// The pipeline's speed on your own job: reads MESH and the map once, then
    /// displaces them R times in this process (writing nothing) and prints
    /// each run's seconds and stages.
    Pipeline {
        #[command(flatten)]
        job: JobArgs,
        /// Timed runs, in one process.
        #[arg(long, default_value_t = 5, value_name = "R")]
        runs: usize,
        /// Keep the memory a run frees for the next, as a long-lived host does
        /// (Blender, an editor): runs after the first then write pages the
        /// process has, not fresh ones the system must back.
        #[arg(long)]
        warm: bool,
        /// Print the runs as JSON.
        #[arg(long)]
        json: bool,
    },
}

/// A displacement job's inputs and settings: `displace`'s, and what
/// `bench pipeline` times.
#[derive(Args, Debug)]
struct JobArgs {
    /// Input mesh with UVs: .obj, .ply, .gltf or .glb.
    mesh: PathBuf,
    /// Height map: PNG (8/16-bit), JPEG, TIFF (8/16-bit, 32-bit float) or OpenEXR;
    /// a UDIM tile set when the name holds <UDIM> (e.g. 'height.<UDIM>.exr').
    #[arg(long, value_name = "MAP")]
    map: PathBuf,
    /// Grey image in the same UVs that scales the displacement (1 = full, 0 = none),
    /// like Blender's vertex group; a UDIM set when the map is one.
    #[arg(long, value_name = "MASK")]
    mask: Option<PathBuf>,
    /// glTF input: which TEXCOORD_n places the map.
    #[arg(long, default_value_t = 0, value_name = "N")]
    uv_set: u32,
    #[command(flatten)]
    settings: Settings,
}

#[derive(Args, Debug)]
struct DisplaceArgs {
    #[command(flatten)]
    job: JobArgs,
    /// Output mesh: .obj, .ply (binary), .gltf (+ .bin) or .glb, told by the extension.
    #[arg(short, long, value_name = "OUT")]
    output: PathBuf,
    /// PLY output: ASCII instead of binary.
    #[arg(long)]
    ascii: bool,
    /// Write a JSON report of the run (counts, seconds per stage, settings).
    #[arg(long, value_name = "REPORT.json")]
    report: Option<PathBuf>,
    /// Also write before/after pictures (shaded and wireframe) and the split
    /// level over the UV layout into this folder (--size and --view apply).
    #[arg(long, value_name = "DIR")]
    preview: Option<PathBuf>,
    #[command(flatten)]
    view: ViewArgs,
    /// Print nothing but errors.
    #[arg(short, long)]
    quiet: bool,
}

/// The settings shared by `displace` and the bundled example.
#[derive(Args, Debug, Clone)]
struct Settings {
    /// World distance of one unit of height (Blender's Strength).
    #[arg(long, default_value_t = 1.0, value_name = "S", allow_negative_numbers = true)]
    strength: f32,
    /// Height that stays put (Blender's Midlevel); 0 for maps whose zero is black
    /// [default: 0.5; 0 with --vector, as float vector maps are signed].
    #[arg(long, value_name = "M", allow_negative_numbers = true)]
    midlevel: Option<f32>,
    /// Read the map as an RGB vector displacement map: in the tangent frame
    /// (R tangent, G normal, B bitangent: Blender, Maya, Mudbox), tangent-tbn
    /// (R tangent, G bitangent, B normal), or object space (R, G, B = X, Y, Z).
    #[arg(long, value_enum, value_name = "SPACE")]
    vector: Option<VectorArg>,
    /// How to decide where to split: by estimated world-space error, or by the seed's derivative test.
    #[arg(long, value_enum, default_value_t = RefineArg::Error, value_name = "MODE")]
    refine: RefineArg,
    /// Error mode: largest deviation allowed, in world units [default: |strength|/256].
    /// Derivative mode: area (in texels) * largest derivative (radians) [default: 1].
    #[arg(long, value_name = "T", allow_negative_numbers = true)]
    tolerance: Option<f32>,
    /// Refine worst error first until the output has at most N triangles, and at least 99% of N (error mode).
    #[arg(long, value_name = "N")]
    budget: Option<u64>,
    /// Deepest 1-to-4 split below a base triangle (0..=15).
    #[arg(long, default_value_t = 10, value_name = "N")]
    max_level: u32,
    /// Fail rather than make more output triangles than this.
    #[arg(long, default_value_t = 20_000_000, value_name = "N")]
    max_triangles: u64,
    /// How UVs outside [0,1] sample the map.
    #[arg(long, value_enum, default_value_t = WrapArg::Repeat, value_name = "W")]
    wrap: WrapArg,
    /// Replace NaN and infinite texels by this height (they are an error otherwise).
    #[arg(long, value_name = "VALUE", allow_negative_numbers = true)]
    nan: Option<f32>,
    /// How positions with several normals (creases, corners) move.
    #[arg(long, value_enum, default_value_t = CreaseArg::Average, value_name = "C")]
    crease: CreaseArg,
    /// Where new vertices on smooth edges go.
    #[arg(long, value_enum, default_value_t = MidpointArg::Hermite, value_name = "R")]
    midpoint: MidpointArg,
    /// How triangles next to finer neighbours are mended.
    #[arg(long, value_enum, default_value_t = RepairArg::Balanced, value_name = "R")]
    repair: RepairArg,
    /// Where output normals come from.
    #[arg(long, value_enum, default_value_t = NormalsArg::Angle, value_name = "N")]
    normals: NormalsArg,
    /// For meshes without normals or smoothing groups: faces meeting at less
    /// than this many degrees are smooth.
    #[arg(long, default_value_t = 30.0, value_name = "DEG")]
    crease_angle: f32,
}

#[derive(Args, Debug)]
struct DerivativeArgs {
    /// Height map to differentiate.
    map: PathBuf,
    /// Output image: .png/.tif (16-bit, white = the largest value) or .exr (radians).
    #[arg(short, long, value_name = "DER")]
    output: PathBuf,
    /// Mesh whose texel size sets the height scale (default: the map spans a unit square).
    #[arg(long, value_name = "MESH")]
    mesh: Option<PathBuf>,
    /// World distance of one unit of height.
    #[arg(long, default_value_t = 1.0, value_name = "S", allow_negative_numbers = true)]
    strength: f32,
    /// How the border's neighbours are found.
    #[arg(long, value_enum, default_value_t = WrapArg::Repeat, value_name = "W")]
    wrap: WrapArg,
    /// Print nothing but errors.
    #[arg(short, long)]
    quiet: bool,
}

#[derive(ValueEnum, Clone, Copy, Debug)]
enum WrapArg {
    Repeat,
    Clamp,
}

#[derive(ValueEnum, Clone, Copy, Debug)]
enum VectorArg {
    /// MikkTSpace tangent frame; R tangent, G normal, B bitangent.
    Tangent,
    /// MikkTSpace tangent frame; R tangent, G bitangent, B normal.
    TangentTbn,
    /// The mesh's coordinates: R, G, B = X, Y, Z.
    Object,
}

impl VectorArg {
    fn space(self) -> relief::vector::Space {
        use relief::vector::{Order, Space};
        match self {
            VectorArg::Tangent => Space::Tangent(Order::Tnb),
            VectorArg::TangentTbn => Space::Tangent(Order::Tbn),
            VectorArg::Object => Space::Object,
        }
    }
}

#[derive(ValueEnum, Clone, Copy, Debug)]
enum CreaseArg {
    /// Along the normalised sum of their normals.
    Average,
    /// Not at all.
    None,
}

#[derive(ValueEnum, Clone, Copy, Debug)]
enum RefineArg {
    /// Split while the estimated deviation from the displaced surface exceeds the tolerance.
    Error,
    /// The seed's test: split while area * largest derivative exceeds the tolerance.
    Derivative,
    /// Every triangle down to --max-level (uniform subdivision, for comparison).
    Uniform,
}

#[derive(ValueEnum, Clone, Copy, Debug)]
enum RepairArg {
    /// Neighbours at most one level apart, then well-shaped patterns: no slivers.
    Balanced,
    /// The seed's zigzag and fan.
    Seed,
}

#[derive(ValueEnum, Clone, Copy, Debug)]
enum NormalsArg {
    /// Angle-weighted average of the displaced facets.
    Angle,
    /// The displaced surface's own normal, from the map's gradient.
    Analytic,
}

#[derive(ValueEnum, Clone, Copy, Debug)]
enum MidpointArg {
    /// The seed's Hermite curve from endpoint positions and normals.
    Hermite,
    /// The straight midpoint.
    Linear,
    /// PN triangles: cubic patches from corner positions and normals.
    Pn,
    /// The modified Butterfly scheme (interpolating; its stencil reaches the neighbours).
    Butterfly,
}

impl WrapArg {
    fn wrap(self) -> Wrap {
        match self {
            WrapArg::Repeat => Wrap::Repeat,
            WrapArg::Clamp => Wrap::Clamp,
        }
    }
    fn name(self) -> &'static str {
        match self {
            WrapArg::Repeat => "repeat",
            WrapArg::Clamp => "clamp",
        }
    }
}

impl Settings {
    fn midlevel(&self) -> f32 {
        self.midlevel.unwrap_or(if self.vector.is_some() { 0.0 } else { 0.5 })
    }

    fn options(&self) -> Options {
        Options {
            strength: self.strength,
            midlevel: self.midlevel(),
            refine: match self.refine {
                RefineArg::Error => Refine::Error,
                RefineArg::Derivative => Refine::Derivative,
                RefineArg::Uniform => Refine::Uniform,
            },
            tolerance: self.tolerance,
            budget: self.budget,
            max_level: self.max_level,
            max_triangles: self.max_triangles,
            repair: match self.repair {
                RepairArg::Balanced => Repair::Balanced,
                RepairArg::Seed => Repair::Seed,
            },
            normals: match self.normals {
                NormalsArg::Angle => Normals::Angle,
                NormalsArg::Analytic => Normals::Analytic,
            },
            crease: match self.crease {
                CreaseArg::Average => Crease::Average,
                CreaseArg::None => Crease::None,
            },
            midpoint: match self.midpoint {
                MidpointArg::Hermite => MidpointRule::Hermite,
                MidpointArg::Linear => MidpointRule::Linear,
                MidpointArg::Pn => MidpointRule::Pn,
                MidpointArg::Butterfly => MidpointRule::Butterfly,
            },
            crease_angle: self.crease_angle,
            height_scale: None,
            levels: false,
        }
    }

    fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "strength": self.strength,
            "midlevel": self.midlevel(),
            "vector": self.vector.map(|v| format!("{v:?}").to_lowercase()),
            "refine": format!("{:?}", self.refine).to_lowercase(),
            "tolerance": self.tolerance,
            "budget": self.budget,
            "max_level": self.max_level,
            "max_triangles": self.max_triangles,
            "wrap": self.wrap.name(),
            "crease": format!("{:?}", self.crease).to_lowercase(),
            "midpoint": format!("{:?}", self.midpoint).to_lowercase(),
            "repair": format!("{:?}", self.repair).to_lowercase(),
            "normals": format!("{:?}", self.normals).to_lowercase(),
            "crease_angle": self.crease_angle,
            "nan": self.nan,
        })
    }
}

/// Parses the command line and runs it.
pub fn run() -> Result<()> {
    let cli = Cli::parse();
    if let Some(n) = cli.threads {
        rayon::ThreadPoolBuilder::new().num_threads(n).build_global().context("cannot start the worker threads")?;
    }
    relief::io::set_sync(cli.sync);
    match cli.command {
        Some(Command::Displace(args)) => displace(&args),
        Some(Command::Derivative(args)) => derivative(&args),
        Some(Command::Bench(BenchCommand::Fidelity { output, quick })) => crate::bench::fidelity(&output, quick),
        Some(Command::Bench(BenchCommand::Speed { triangles, runs, uniform })) => {
            crate::bench::speed(triangles, runs, uniform)
        }
        Some(Command::Bench(BenchCommand::Pipeline { job, runs, warm, json })) => {
            bench_pipeline(&job, runs, warm, json)
        }
        Some(Command::Check { mesh, json }) => check(&mesh, json),
        Some(Command::Render { mesh, output, wireframe, view }) => render(&mesh, &output, &view.view(wireframe)),
        Some(Command::Convert { input, output, uv_set, ascii }) => convert(&input, &output, uv_set, ascii),
        Some(Command::Completions { shell }) => {
            clap_complete::generate(shell, &mut Cli::command(), "relief", &mut std::io::stdout());
            Ok(())
        }
        Some(Command::Man) => Ok(clap_mangen::Man::new(Cli::command()).render(&mut std::io::stdout())?),
        None => example(),
    }
}

/// The bundled example: the public-domain Spot cow and a CC0 brick map.
fn example() -> Result<()> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples");
    let output = root.join("../out/spot_bricks.obj");
    std::fs::create_dir_all(output.parent().unwrap()).context("cannot create the out/ folder")?;
    let args = DisplaceArgs {
        job: JobArgs {
            mesh: root.join("spot_quadrangulated.obj"),
            map: root.join("bricks.png"),
            mask: None,
            uv_set: 0,
            settings: Settings::parse_example(),
        },
        output: output.clone(),
        ascii: false,
        report: None,
        preview: None,
        view: ViewArgs { size: (1024, 768), view: (30.0, 20.0) },
        quiet: false,
    };
    displace(&args)?;
    say!("wrote the bundled example to {}", output.canonicalize().unwrap_or(output).display());
    Ok(())
}

impl Settings {
    /// The example's settings: the defaults, with a strength that suits the
    /// cow's size (about one unit long) and a tolerance of 5% of it.
    fn parse_example() -> Settings {
        #[derive(Parser)]
        struct Only {
            #[command(flatten)]
            settings: Settings,
        }
        let mut s = Only::parse_from(["relief"]).settings;
        s.strength = 0.02;
        s.tolerance = Some(1e-3);
        s
    }
}

fn displace(args: &DisplaceArgs) -> Result<()> {
    let job = &args.job;
    check_output(&args.output, &[&job.mesh, &job.map])?;
    relief::io::check_writable(&args.output)?;
    if let Some(dir) = &args.preview {
        if !dir.is_dir() {
            bail!("{}: the preview folder does not exist", dir.display());
        }
    }
    let options = Options { levels: args.preview.is_some(), ..job.settings.options() };
    options.validate()?;
    let started = Instant::now();
    let Loaded { document, map, tiles, load_mesh, load_map } = load_job(job, args.quiet)?;
    let mesh = atlas_mesh(job, &document, &tiles)?;
    let bars = (!args.quiet).then(crate::progress::Bars::new);
    let sink: &dyn relief::progress::Progress = match &bars {
        Some(bars) => bars,
        None => &relief::progress::Silent,
    };
    let mut done =
        relief::displace_field(&mesh, map.field(), &options, sink).map_err(|e| with_mesh_name(e, &job.mesh))?;
    if let Some(tiles) = &tiles {
        done.mesh = tiles.from_atlas(std::mem::take(&mut done.mesh));
    }
    let write_started = Instant::now();
    // The displaced mesh moves into the output document and back.
    let output = document.with_mesh(std::mem::take(&mut done.mesh));
    sink.stage("write", 0);
    relief::io::write(&args.output, &output, &relief::io::WriteOptions { ascii: args.ascii })?;
    let write = write_started.elapsed().as_secs_f64();
    let preview_started = Instant::now();
    if let Some(dir) = &args.preview {
        sink.stage("preview", 0);
        preview(dir, &with_normals(document.combined().into_owned()), &output.combined(), &done.levels, &args.view)?;
    }
    let preview_seconds = preview_started.elapsed().as_secs_f64();
    drop(bars);
    let unchanged = output.unchanged.triangles.len();
    done.mesh = output.mesh;
    let mut stages = vec![("read mesh", load_mesh), ("read map", load_map)];
    stages.extend(done.stages.iter().map(|s| (s.name, s.seconds)));
    stages.push(("write", write));
    if args.preview.is_some() {
        stages.push(("preview", preview_seconds));
    }
    let total = started.elapsed().as_secs_f64();
    let report = serde_json::json!({
        "input": job.mesh.display().to_string(),
        "map": job.map.display().to_string(),
        "mask": job.mask.as_ref().map(|m| m.display().to_string()),
        "output": args.output.display().to_string(),
        "input_triangles": done.input_triangles,
        "degenerate_triangles_removed": done.degenerate_removed,
        "output_triangles": done.mesh.triangles.len(),
        "unchanged_triangles": unchanged,
        "leaves": done.leaves,
        "output_vertices": done.mesh.positions.len(),
        "map_size": map.size(),
        "texel_size": done.texel_size,
        "height_scale": done.height_scale,
        "max_derivative": done.max_derivative,
        "tolerance": done.tolerance,
        "estimated_max_error": done.estimated_max_error,
        "budget_runs": done.budget_runs,
        "budget_probes": done.budget_probes,
        "seconds": total,
        "stages": stages.iter().map(|(n, s)| (n.to_string(), serde_json::json!(s))).collect::<serde_json::Map<_, _>>(),
        "settings": job.settings.json(),
    });
    if let Some(path) = &args.report {
        let text = serde_json::to_string_pretty(&report)? + "\n";
        relief::io::write_atomically(path, |w| std::io::Write::write_all(w, text.as_bytes()))?;
    }
    if !args.quiet {
        print_summary(&done, unchanged, &stages, total)?;
    }
    Ok(())
}

/// `relief bench pipeline`: the job read once, displaced `runs` times.
fn bench_pipeline(job: &JobArgs, runs: usize, warm: bool, json: bool) -> Result<()> {
    let options = job.settings.options();
    options.validate()?;
    if warm {
        relief::memory::keep_freed();
    }
    let Loaded { document, map, tiles, .. } = load_job(job, json)?;
    let mesh = atlas_mesh(job, &document, &tiles)?;
    let name = |p: &Path| p.file_name().map_or_else(|| p.display().to_string(), |n| n.to_string_lossy().into_owned());
    let label = format!("{} + {}", name(&job.mesh), name(&job.map));
    let run = || relief::displace_field(&mesh, map.field(), &options, &relief::progress::Silent);
    crate::bench::pipeline(&label, runs, warm, json, || run().map_err(|e| with_mesh_name(e, &job.mesh)))
}

/// A job's inputs, read, and the seconds their reading took.
struct Loaded {
    document: relief::io::Document,
    map: Maps,
    tiles: Option<relief::udim::Tiles>,
    load_mesh: f64,
    load_map: f64,
}

/// Reads a job's mesh (printing its notes unless `quiet`) and maps.
fn load_job(job: &JobArgs, quiet: bool) -> Result<Loaded> {
    let started = Instant::now();
    let document = relief::io::read(&job.mesh, &relief::io::ReadOptions { uv_set: job.uv_set })?;
    if !quiet {
        document.notes.iter().for_each(|n| eprintln!("note: {}: {n}", job.mesh.display()));
    }
    let load_mesh = started.elapsed().as_secs_f64();
    let (map, tiles) = load_maps(job)?;
    let load_map = started.elapsed().as_secs_f64() - load_mesh;
    Ok(Loaded { document, map, tiles, load_mesh, load_map })
}

/// The mesh the pipeline displaces: the document's, or its UDIM tiles
/// moved into the atlas.
fn atlas_mesh<'a>(
    job: &JobArgs,
    document: &'a relief::io::Document,
    tiles: &Option<relief::udim::Tiles>,
) -> Result<std::borrow::Cow<'a, relief::Mesh>> {
    Ok(match tiles {
        Some(tiles) => {
            std::borrow::Cow::Owned(tiles.to_atlas(&document.mesh).map_err(|e| with_mesh_name(e, &job.mesh))?)
        }
        None => std::borrow::Cow::Borrowed(&document.mesh),
    })
}

/// The displacement's maps: a height map or a vector map's channels.
enum Maps {
    Height(HeightMap),
    Vector(relief::vector::VectorMap),
}

impl Maps {
    fn field(&self) -> relief::Field<'_> {
        match self {
            Maps::Height(map) => relief::Field::Height(map),
            Maps::Vector(v) => relief::Field::Vector(v),
        }
    }

    fn size(&self) -> (usize, usize) {
        let map = self.field().primary();
        (map.width, map.height)
    }
}

/// The map (a UDIM set's atlas and layout, when it is one), with the mask
/// applied.
fn load_maps(args: &JobArgs) -> Result<(Maps, Option<relief::udim::Tiles>)> {
    let (wrap, nan) = (args.settings.wrap.wrap(), args.settings.nan);
    let load = |path: &Path| -> Result<(HeightMap, Option<relief::udim::Tiles>)> {
        Ok(match relief::udim::is_pattern(path) {
            true => relief::udim::load(path, nan).map(|(m, t)| (m, Some(t)))?,
            false => (HeightMap::load_replacing(path, wrap, nan)?, None),
        })
    };
    let mask = args.mask.as_ref().map(|m| load(m).map(|loaded| (m, loaded))).transpose()?;
    let midlevel = args.settings.midlevel();
    let apply = |map: HeightMap| match &mask {
        Some((_, (mask, _))) => map.masked(mask, midlevel),
        None => map,
    };
    let (maps, tiles) = match args.settings.vector {
        Some(space) => {
            if relief::udim::is_pattern(&args.map) {
                bail!("{}: UDIM tile sets are height maps only (a vector map is one image)", args.map.display());
            }
            let channels: [HeightMap; 3] = HeightMap::load_channels(&args.map, wrap, nan, 3)?
                .into_iter()
                .map(apply)
                .collect::<Vec<_>>()
                .try_into()
                .expect("three channels");
            (Maps::Vector(relief::vector::VectorMap { channels, space: space.space() }), None)
        }
        None => {
            let (map, tiles) = load(&args.map)?;
            (Maps::Height(apply(map)), tiles)
        }
    };
    if let Some((path, (_, mask_tiles))) = &mask {
        let layout = |t: &Option<relief::udim::Tiles>| t.as_ref().map(|t| (t.cols, t.rows));
        if layout(&tiles) != layout(mask_tiles) {
            bail!("{}: a mask must be a UDIM set exactly when the map is one, with the same tiles", path.display());
        }
    }
    Ok((maps, tiles))
}

fn print_summary(done: &relief::Displaced, unchanged: usize, stages: &[(&str, f64)], total: f64) -> Result<()> {
    say!(
        "{} triangles in, {} triangles and {} vertices out ({:.1}x) in {:.3} s",
        done.input_triangles,
        done.mesh.triangles.len(),
        done.mesh.positions.len(),
        done.mesh.triangles.len() as f64 / done.input_triangles.max(1) as f64,
        total
    );
    if unchanged > 0 {
        say!("{unchanged} triangles without UVs written unchanged");
    }
    if let Some(runs) = done.budget_runs {
        let probes = done.budget_probes.unwrap_or(0);
        say!("budget met at tolerance {:e} after {runs} error-mode refinements and {probes} probes", done.tolerance);
    }
    let line: Vec<String> = stages.iter().map(|(n, s)| format!("{n} {s:.3}")).collect();
    say!("stages (s): {}", line.join(", "));
    Ok(())
}

fn derivative(args: &DerivativeArgs) -> Result<()> {
    if !args.strength.is_finite() {
        bail!("invalid strength: must be a finite number");
    }
    check_output(&args.output, &[&args.map])?;
    let map = HeightMap::load(&args.map, args.wrap.wrap())?;
    let texel_size = match &args.mesh {
        Some(path) => {
            let mesh = read_mesh(path)?;
            mesh.validate(&path.display().to_string())?;
            relief::derivative::texel_size(&mesh, &map)
                .with_context(|| format!("{}: the UVs cover no area", path.display()))?
        }
        None => 1.0 / ((map.width * map.height) as f64).sqrt(),
    };
    let scale = relief::derivative::height_scale(args.strength, texel_size);
    let der = relief::derivative::DerivativeMap::new(&map, scale);
    der.save(&args.output)?;
    if !args.quiet {
        say!(
            "wrote {} ({}x{}, largest derivative {:.4} rad, height scale {:.4} texels per unit)",
            args.output.display(),
            der.width,
            der.height,
            der.max(),
            scale
        );
    }
    Ok(())
}

/// `relief render`: one picture of a mesh.
fn render(mesh: &Path, output: &Path, view: &relief::render::View) -> Result<()> {
    check_output(output, &[mesh])?;
    let mesh = with_normals(read_mesh(mesh)?);
    let image = relief::render::render(&mesh, view, &relief::render::Camera::fitting(&mesh, view));
    save_png(output, image)
}

/// `--preview DIR`: the input and the output from one camera, shaded and
/// wireframe, and the split levels over the UV layout.
fn preview(dir: &Path, before: &relief::Mesh, after: &relief::Mesh, levels: &[u8], view: &ViewArgs) -> Result<()> {
    let (plain, wired) = (view.view(false), view.view(true));
    let (lo, hi) = relief::render::bounds(after);
    let camera = relief::render::Camera::framing(lo, hi, &plain);
    for (name, mesh, view) in [
        ("before", before, plain),
        ("before_wireframe", before, wired),
        ("after", after, plain),
        ("after_wireframe", after, wired),
    ] {
        save_png(&dir.join(format!("{name}.png")), relief::render::render(mesh, &view, &camera))?;
    }
    let side = view.size.0.min(view.size.1);
    save_png(&dir.join("levels.png"), relief::render::level_image(after, levels, side))
}

/// A mesh to draw: corners without normals get smooth ones (smoothing
/// groups, else a 30 degree crease angle), as a viewer would show it.
fn with_normals(mut mesh: relief::Mesh) -> relief::Mesh {
    relief::normals::complete(&mut mesh, 30f32.to_radians());
    mesh
}

/// Saves a PNG atomically.
fn save_png(path: &Path, image: image::RgbImage) -> Result<()> {
    Ok(relief::io::write_image(path, &image.into(), image::ImageFormat::Png)?)
}

/// `relief convert`: read one format, write another.
fn convert(input: &Path, output: &Path, uv_set: u32, ascii: bool) -> Result<()> {
    check_output(output, &[input])?;
    relief::io::check_writable(output)?;
    let document = relief::io::read(input, &relief::io::ReadOptions { uv_set })?;
    document.notes.iter().for_each(|n| eprintln!("note: {}: {n}", input.display()));
    relief::io::write(output, &document, &relief::io::WriteOptions { ascii })?;
    Ok(())
}

/// `relief check`: the invariant checkers' report on any mesh.
fn check(path: &Path, json: bool) -> Result<()> {
    let mesh = read_mesh(path)?;
    let r = relief::check::check_mesh(&mesh);
    let fields = [
        ("triangles", r.triangles),
        ("positions", mesh.positions.len()),
        ("boundary_edges", r.boundary_edges),
        ("nonmanifold_edges", r.nonmanifold_edges),
        ("misoriented_edges", r.misoriented_edges),
        ("t_junctions", r.t_junctions),
        ("degenerate_triangles", r.degenerate_triangles),
        ("non_finite_positions", r.non_finite_positions),
        ("coincident_positions", r.coincident_positions),
    ];
    if json {
        let mut map: serde_json::Map<String, serde_json::Value> =
            fields.iter().map(|(k, v)| (k.to_string(), serde_json::json!(v))).collect();
        map.insert("watertight".into(), serde_json::json!(r.watertight()));
        say!("{}", serde_json::to_string_pretty(&map)?);
    } else {
        for (k, v) in fields {
            say!("{k}: {v}");
        }
        say!("watertight: {}", if r.watertight() { "yes" } else { "no" });
    }
    Ok(())
}

/// Reads a mesh (and the triangles it keeps unchanged), its format told by
/// the extension.
fn read_mesh(path: &Path) -> Result<relief::Mesh> {
    let document = relief::io::read(path, &relief::io::ReadOptions::default())?;
    Ok(document.combined().into_owned())
}

/// Library errors about "mesh" name the input file instead.
fn with_mesh_name(e: relief::Error, path: &Path) -> anyhow::Error {
    match e {
        relief::Error::Mesh { what, message } if what == "mesh" => {
            anyhow::anyhow!("{}: {message}", path.display())
        }
        other => other.into(),
    }
}

/// Before any work: the output's folder must exist, an existing output
/// must be a regular file (never a device like /dev/full), and the output
/// must not be an input (that would destroy it).
fn check_output(output: &Path, inputs: &[&Path]) -> Result<()> {
    let folder = match output.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    if !folder.is_dir() {
        bail!("{}: the output folder {} does not exist", output.display(), folder.display());
    }
    if output.exists() && !output.metadata().map(|m| m.is_file()).unwrap_or(false) {
        bail!("{}: the output exists and is not a regular file", output.display());
    }
    for input in inputs {
        let same = match (output.canonicalize(), input.canonicalize()) {
            (Ok(a), Ok(b)) => a == b,
            _ => false,
        };
        if same {
            bail!("{}: the output would overwrite an input file", output.display());
        }
    }
    Ok(())
}
