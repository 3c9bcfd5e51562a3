// The command-line layer: parse arguments, call the library, print. No pipeline logic here.

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use funnel::log::{self, LoadOptions, TopicOverrides};
use funnel::robot::{ChainSpec, RobotModel};
use funnel::sim;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "funnel", version, about = "Explain a robot demonstration as an interpretable program")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Record a simulated demonstration as a ROS 2 MCAP log.
    Simulate {
        #[command(subcommand)]
        task: SimTask,
    },
    /// Describe a log: channels, roles, time span, joints found and modelled.
    Info {
        /// MCAP file or rosbag2 folder.
        log: PathBuf,
        #[command(flatten)]
        load: LoadArgs,
        /// Print machine-readable JSON.
        #[arg(long)]
        json: bool,
    },
    /// Explain a demonstration: filter, symbols, program, and a score when the log has
    /// ground truth.
    Run(RunArgs),
    /// Induce a program from a trace of integers (comma or space separated).
    Induce {
        /// File with the trace, or - for standard input.
        #[arg(default_value = "-")]
        input: String,
        #[arg(long, value_enum, default_value_t = Format::Python)]
        format: Format,
    },
    /// Print the default configuration as TOML.
    Config,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum Format {
    Python,
    Json,
}

#[derive(Args)]
struct RunArgs {
    /// MCAP file or rosbag2 folder.
    log: PathBuf,
    /// Goal prior for switching particles.
    #[arg(long, default_value = "baseline")]
    prior: String,
    /// Number of particles (overrides the config).
    #[arg(long)]
    particles: Option<usize>,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// TOML config; flags override it.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Override one config setting, KEY=VALUE with dotted keys for sections
    /// (e.g. --set switch_probability=0.1 --set peaks.dip_fraction=0.3); repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Boundary tolerance in samples when scoring against ground truth.
    #[arg(long, default_value_t = 5)]
    tolerance: usize,
    #[command(flatten)]
    load: LoadArgs,
    /// Print machine-readable JSON (program as JSON and as Python text).
    #[arg(long)]
    json: bool,
}

#[derive(Subcommand)]
enum SimTask {
    /// The paper's running example: inspect four blocks and a duck, reversing at the duck.
    Inspection(InspectionArgs),
}

#[derive(Args)]
struct InspectionArgs {
    /// Output MCAP file.
    #[arg(long)]
    out: PathBuf,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Jitter object positions by up to this many metres (training scenes).
    #[arg(long, default_value_t = 0.0)]
    randomize_objects: f64,
    /// Multiply measurement and actuation noise.
    #[arg(long, default_value_t = 1.0)]
    noise_scale: f64,
    /// Multiply every controller gain.
    #[arg(long, default_value_t = 1.0)]
    gain_scale: f64,
    /// Number of moves the demonstrator makes.
    #[arg(long, default_value_t = sim::MOVES)]
    moves: usize,
    /// One image every this many joint samples.
    #[arg(long, default_value_t = 3)]
    image_every: usize,
    /// Also write the image at joint sample N as a PNG, to check the scene by eye.
    #[arg(long, value_names = ["FILE", "N"], num_args = 2)]
    preview: Option<Vec<String>>,
}

#[derive(Args, Clone, Default)]
pub struct LoadArgs {
    /// URDF file (default: the log's /robot_description, else the bundled PR2 arm).
    #[arg(long)]
    urdf: Option<PathBuf>,
    /// Serial chain to model, BASE:TIP (default base_link:r_gripper_tool_frame).
    #[arg(long)]
    chain: Option<ChainSpec>,
    /// Use TOPIC for ROLE (joints, image, camera_info, tf_static, robot_description,
    /// ground_truth, scene); repeatable.
    #[arg(long = "topic", value_name = "ROLE=TOPIC")]
    topics: Vec<String>,
    /// Camera optical-frame pose in the chain's base frame, x,y,z,qx,qy,qz,qw
    /// (default: from /tf_static).
    #[arg(long, value_name = "POSE")]
    camera_pose: Option<String>,
}

impl LoadArgs {
    fn options(&self) -> Result<LoadOptions> {
        Ok(LoadOptions {
            urdf: self.urdf.clone(),
            chain: self.chain.clone(),
            topics: TopicOverrides::parse(&self.topics)?,
            camera_pose: self.camera_pose.as_deref().map(log::parse_pose).transpose()?,
            ..Default::default()
        })
    }
}

pub fn run() -> ExitCode {
    let cli = Cli::parse();
    match dispatch(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let _ = writeln!(std::io::stderr(), "error: {e:#}");
            ExitCode::from(1)
        }
    }
}

fn dispatch(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Simulate { task: SimTask::Inspection(a) } => simulate(a),
        Command::Info { log, load, json } => info(log, load, json),
        Command::Run(a) => run_pipeline(a),
        Command::Induce { input, format } => induce(&input, format),
        Command::Config => {
            print!("{}", toml::to_string_pretty(&funnel::inference::Config::default())?);
            Ok(())
        }
    }
}

fn simulate(a: InspectionArgs) -> Result<()> {
    if !(a.noise_scale >= 0.0 && a.gain_scale > 0.0 && a.randomize_objects >= 0.0 && a.image_every > 0) {
        anyhow::bail!("--noise-scale must be >= 0, --gain-scale > 0, --randomize-objects >= 0, --image-every > 0");
    }
    let opts = sim::InspectionOptions {
        seed: a.seed,
        randomize_objects: a.randomize_objects,
        noise_scale: a.noise_scale,
        gain_scale: a.gain_scale,
        moves: a.moves,
        image_every: a.image_every,
        ..Default::default()
    };
    let robot = RobotModel::bundled_pr2_arm();
    eprintln!("simulating {} moves (seed {})...", opts.moves, opts.seed);
    let (scene, rec) = sim::simulate_inspection(&robot, &opts);
    sim::write_mcap(&a.out, funnel::robot::PR2_ARM_URDF, &scene, &rec)?;
    if let Some(p) = &a.preview {
        let n: usize = p[1].parse().context("--preview FILE N: N is a joint sample index")?;
        let img = rec.images.iter().rev().find(|(i, _)| *i <= n).context("no image at or before that sample")?;
        write_png(std::path::Path::new(&p[0]), scene.camera.width, scene.camera.height, &img.1)?;
    }
    let size = std::fs::metadata(&a.out).map(|m| m.len()).unwrap_or(0);
    println!(
        "wrote {}: {} joint samples, {} images, {} moves, {:.1} MB",
        a.out.display(),
        rec.positions.len(),
        rec.images.len(),
        rec.visits.len(),
        size as f64 / 1e6
    );
    Ok(())
}

fn info(path: PathBuf, load: LoadArgs, json: bool) -> Result<()> {
    let info = log::describe(&path, &load.options()?)?;
    if json {
        println!("{}", serde_json::to_string_pretty(&info).context("JSON")?);
        return Ok(());
    }
    let mut out = String::new();
    use std::fmt::Write as _;
    writeln!(out, "{}", info.files.join(", ")).unwrap();
    writeln!(
        out,
        "profile '{}', library '{}', {} messages, {} schemas, {} attachments, {} metadata",
        info.profile, info.library, info.messages, info.schemas, info.attachments, info.metadata
    )
    .unwrap();
    if let Some(d) = info.duration_s {
        writeln!(out, "time span {:.3} s (from {} ns)", d, info.start_ns.unwrap_or(0)).unwrap();
    }
    writeln!(out, "\n{:<28} {:<32} {:<6} {:>8} {:>9}  role", "topic", "schema", "enc", "count", "rate Hz").unwrap();
    for c in &info.channels {
        writeln!(
            out,
            "{:<28} {:<32} {:<6} {:>8} {:>9}  {}",
            c.topic,
            if c.schema.is_empty() { "-" } else { &c.schema },
            c.message_encoding,
            c.count,
            c.rate_hz.map(|r| format!("{r:.1}")).unwrap_or_else(|| "-".into()),
            c.role.map(|r| r.name()).unwrap_or("-")
        )
        .unwrap();
    }
    if !info.joints_found.is_empty() {
        writeln!(out, "\njoints found ({}): {}", info.joints_found.len(), info.joints_found.join(", ")).unwrap();
        writeln!(out, "modelled ({}): {}", info.modelled_joints.len(), info.modelled_joints.join(", ")).unwrap();
    }
    match &info.demonstration_problem {
        None => writeln!(out, "\ndemonstration: loadable").unwrap(),
        Some(p) => writeln!(out, "\ndemonstration: {p}").unwrap(),
    }
    print!("{out}");
    Ok(())
}

fn write_png(path: &std::path::Path, w: u32, h: u32, rgb: &[u8]) -> Result<()> {
    let file = std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.write_header()?.write_image_data(rgb)?;
    Ok(())
}

fn run_pipeline(a: RunArgs) -> Result<()> {
    use funnel::pipeline;
    let mut cfg = match &a.config {
        Some(p) => funnel::inference::Config::from_toml_file(p)?,
        None => funnel::inference::Config::default(),
    };
    cfg = cfg.with_overrides(&a.set)?;
    if let Some(n) = a.particles {
        cfg.particles = n;
    }
    cfg.validate()?;
    let t0 = std::time::Instant::now();
    let demo = std::sync::Arc::new(log::load_demo(&a.log, &a.load.options()?)?);
    let load_s = t0.elapsed().as_secs_f64();
    let quiet = a.json || !std::io::IsTerminal::is_terminal(&std::io::stderr());
    let res = pipeline::run(demo.clone(), &a.prior, &cfg, a.seed, a.tolerance, |done, total| {
        if !quiet {
            eprint!("\rfilter: {done}/{total} samples");
            if done == total {
                eprintln!();
            }
        }
    })?;
    let python = funnel::program::to_python(&res.program);
    if a.json {
        let mut v = serde_json::to_value(&res)?;
        v["program_python"] = serde_json::Value::String(python);
        v["load_s"] = serde_json::json!(load_s);
        v["notes"] = serde_json::json!(demo.notes);
        v["n_eff_series"] = serde_json::json!(res.reports.iter().map(|r| r.n_eff).collect::<Vec<_>>());
        println!("{}", serde_json::to_string(&v)?);
        return Ok(());
    }
    let d = &res.derived;
    println!("{}: {} samples of {} joints, prior {}, N = {}, seed {}", a.log.display(), res.samples, demo.dof(), res.prior, res.particles, res.seed);
    for n in &demo.notes {
        println!("  note: {n}");
    }
    println!(
        "derived from the log: sample interval {:.4} s; horizon M = {} samples; gain scale {:.3}/s (initial gains {:.3}..{:.3}); control noise R sd {} [{}]",
        d.sample_interval,
        d.horizon,
        d.gain_scale,
        d.gain_range.0,
        d.gain_range.1,
        d.control_noise.iter().map(|x| format!("{x:.4}")).collect::<Vec<_>>().join(" "),
        if d.control_noise_derived { "velocity noise x control_noise_scale" } else { "from config" }
    );
    let s = &res.n_eff;
    println!("N_eff: mean {:.2}  max {:.2}  min {:.2}  IQR {:.2}", s.mean, s.max, s.min, s.iqr);
    let sy = &res.symbols;
    println!(
        "switch dips: {}; peaks (controllers found): {}; K = {} by {} (inertia {}; consecutive repeats {})",
        sy.dips.len(),
        sy.peaks.len(),
        sy.clustering.k,
        format!("{:?}", cfg.clustering.criterion).to_lowercase(),
        sy.clustering.inertia.iter().map(|x| format!("{x:.3}")).collect::<Vec<_>>().join(" "),
        sy.clustering.repeats.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(" ")
    );
    println!("trace ({}): {}", sy.trace.len(), sy.trace.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(","));
    println!("\nprogram:\n{python}");
    if let Some(sc) = &res.score {
        println!(
            "score vs ground truth: boundary P {:.3} R {:.3} F1 {:.3} (tolerance {} samples, {}/{} matched); controllers {} (true {}); trace edit distance {} (lengths {} vs {}); program matches: {}",
            sc.precision, sc.recall, sc.f1, sc.tolerance, sc.matched, sc.true_boundaries, sc.found_controllers, sc.true_controllers,
            sc.edit_distance, sc.trace_len, sc.true_trace_len, if sc.program_matches { "yes" } else { "no" }
        );
    }
    let t = &res.timings;
    println!("time: load {:.3} s, filter {:.3} s, symbols {:.3} s, induce {:.4} s", load_s, t.filter_s, t.symbols_s, t.induce_s);
    Ok(())
}

/// Parse a trace of non-negative integers separated by commas and/or white space.
fn parse_trace(text: &str, source: &str) -> Result<Vec<usize>> {
    text.split(|c: char| c == ',' || c.is_whitespace())
        .filter(|s| !s.is_empty())
        .enumerate()
        .map(|(i, s)| {
            s.parse::<usize>()
                .with_context(|| format!("{source}: item {} ('{s}') is not a non-negative integer", i + 1))
        })
        .collect()
}

fn induce(input: &str, format: Format) -> Result<()> {
    let (text, source) = if input == "-" {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut std::io::stdin(), &mut s).context("reading standard input")?;
        (s, "standard input".to_string())
    } else {
        (std::fs::read_to_string(input).with_context(|| format!("cannot read {input}"))?, input.to_string())
    };
    let trace = parse_trace(&text, &source)?;
    let program = funnel::program::induce(&trace);
    match format {
        Format::Python => print!("{}", funnel::program::to_python(&program)),
        Format::Json => println!("{}", serde_json::to_string_pretty(&funnel::program::to_json(&program))?),
    }
    Ok(())
}
