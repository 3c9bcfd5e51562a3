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
    /// With no command: the workbench on the bundled demo (`funnel tui`).
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// The workbench: step through inference on a log in the terminal, watch the
    /// program form, compare two priors side by side (default log: the bundled demo).
    Tui(TuiArgs),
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
    /// Train the end-to-end network of the attribution prior on the camera frames of one
    /// or more logs (each frame with the joint state and velocity nearest in time).
    Train(TrainArgs),
    /// Write the network's saliency map of every camera frame of a log as a sidecar MCAP
    /// (channel /funnel/saliency, sensor_msgs/msg/Image 32FC1, the frames' stamps).
    Saliency(SaliencyArgs),
    /// Segment a log by another method, for comparison with Funnel's.
    Baseline {
        #[command(subcommand)]
        method: BaselineMethod,
    },
    /// Evaluate the pipeline on labelled logs (ground truth from the simulator's channel
    /// or a LOG.truth.json sidecar): one row per log, the aggregate, and breakdowns by
    /// program shape, sample rate and noise level.
    Eval(EvalArgs),
    /// Induce a program from a trace of integers (comma or space separated).
    Induce {
        /// File with the trace, or - for standard input.
        #[arg(default_value = "-")]
        input: String,
        #[arg(long, value_enum, default_value_t = Format::Python)]
        format: Format,
    },
    /// List, show or remove stored runs (sessions).
    Sessions(SessionsArgs),
    /// Compare stored runs in a table: N_eff mean, max, min and IQR (the paper's Table
    /// I), controllers, K, program size, boundary F1, exact-program rate and runtime per
    /// group, as mean ± sd (count), and with two groups their difference over paired
    /// runs and whether it holds (sign test).
    Compare(CompareArgs),
    /// Run every log x prior x seed in parallel, saving each run as a session; an
    /// interrupted sweep, run again, skips the runs already stored.
    Sweep(SweepArgs),
    /// Write a stored run's trace, steps, controllers, clusters, elbow curve or program
    /// as CSV, Parquet, JSON or Python, or its N_eff, MAP controller and symbol per step as
    /// MCAP channels on the log's own timestamps.
    Export(ExportArgs),
    /// Ground a stored run's symbols: train one perception network per controller symbol
    /// (goal from image) on augmented demo images, then measure the goals' projection error
    /// on rearranged simulated scenes (table and SVG box plot).
    Ground(GroundArgs),
    /// Run a stored run's program in the simulator on a scene, goals read off the images by
    /// the grounding networks: a new log (MCAP with ground truth), the objects visited, and
    /// for the end-to-end network alone the same; over many scenes, success rates.
    Execute(ExecuteArgs),
    /// Print the default configuration as TOML.
    Config,
    /// Print a shell completion script: `funnel completions bash > ~/.local/share/bash-completion/completions/funnel`
    /// (zsh: a file `_funnel` on $fpath; fish: ~/.config/fish/completions/funnel.fish).
    Completions {
        shell: clap_complete::Shell,
    },
}

#[derive(Args)]
struct GroundArgs {
    /// Run id (or a unique part of it, or `last`).
    run: String,
    /// Folder for the networks (symbolN.safetensors + symbolN.json, grounding.json).
    #[arg(long)]
    out: PathBuf,
    /// How: `keypoint` (default: a keypoint network finds each object in the full image,
    /// the camera and inverse kinematics turn its pixel into the goal), `paper` (the
    /// paper's regression of the goal from a 64x64 image, a network per symbol), or
    /// `both` (each in its own subfolder, measured side by side).
    #[arg(long, default_value = "keypoint", value_parser = ["keypoint", "paper", "both"])]
    method: String,
    /// Training images per symbol (the paper used 3,200 in all; a keypoint image holds
    /// every symbol's object, so it trains on this many images in all).
    #[arg(long, default_value_t = 640)]
    per_symbol: usize,
    /// Training epochs (default: 10 for keypoint, 12 for paper).
    #[arg(long)]
    epochs: Option<usize>,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Rearranged test scenes for the projection-error measurement (0: none).
    #[arg(long, default_value_t = 400)]
    test_scenes: usize,
    /// Measure the networks already in --out instead of training them.
    #[arg(long)]
    test_only: bool,
    #[command(flatten)]
    store: StoreArgs,
    #[command(flatten)]
    load: LoadArgs,
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct ExecuteArgs {
    /// Run id (or a unique part of it, or `last`) whose program is executed.
    run: String,
    /// Grounding networks from `funnel ground`.
    #[arg(long)]
    grounding: PathBuf,
    /// Which grounding in --grounding runs on one scene: keypoint (the default when the
    /// folder has it) or paper. With --scenes, every grounding in the folder runs.
    #[arg(long, value_parser = ["keypoint", "paper"])]
    method: Option<String>,
    /// The scene: `original` (the demo's), or a seed for a rearranged one.
    #[arg(long, default_value = "original")]
    scene: String,
    /// Instead of one scene: this many rearranged scenes (seeds 1..N), every grounding in
    /// --grounding and the end-to-end network alone, each execution explained and stored
    /// as a session (tags execute, method:M).
    #[arg(long)]
    scenes: Option<usize>,
    /// Write the execution as an MCAP log.
    #[arg(long)]
    out: Option<PathBuf>,
    /// The end-to-end network for the comparison (default: the bundled one).
    #[arg(long)]
    model: Option<PathBuf>,
    #[command(flatten)]
    store: StoreArgs,
    #[command(flatten)]
    load: LoadArgs,
    #[arg(long)]
    json: bool,
}

#[derive(Args, Default)]
struct TuiArgs {
    /// MCAP file or rosbag2 folder (default: the bundled demo).
    log: Option<PathBuf>,
    #[command(flatten)]
    method: MethodArgs,
    #[command(flatten)]
    load: LoadArgs,
    #[command(flatten)]
    store: StoreArgs,
    /// Colours: auto (256, or 24-bit when COLORTERM says so), 256, truecolor, none.
    /// NO_COLOR turns colour off whatever this says.
    #[arg(long, default_value = "auto")]
    color: String,
    /// Start with the mouse off (it blocks the terminal's text selection over SSH); m
    /// toggles it.
    #[arg(long)]
    no_mouse: bool,
    /// Camera frames: auto (a terminal image protocol, kitty, sixel or iTerm2, when the
    /// terminal answers with one; not asked inside tmux), halfblocks, or protocol (ask
    /// even inside tmux).
    #[arg(long, default_value = "auto")]
    images: String,
    /// Grounding networks (from `funnel ground`): the camera pane marks G where the
    /// symbol in force reads its goal off the frame.
    #[arg(long, value_name = "DIR")]
    grounding: Option<PathBuf>,
}

#[derive(Args)]
struct SessionsArgs {
    #[command(subcommand)]
    action: Option<SessionsAction>,
    #[command(flatten)]
    store: StoreArgs,
}

#[derive(Subcommand)]
enum SessionsAction {
    /// One line per stored run, oldest first (the default action).
    List {
        #[command(flatten)]
        filter: RunFilterArgs,
        #[command(flatten)]
        store: StoreArgs,
        /// Print machine-readable JSON (one object per run, without step tables).
        #[arg(long)]
        json: bool,
    },
    /// One run in full: spec, derived scales, summary, trace, program, score.
    Show {
        /// Run id, a unique part of it, or `last`.
        run: String,
        #[command(flatten)]
        store: StoreArgs,
        /// Print the whole record as JSON (the same as `funnel run --json`).
        #[arg(long)]
        json: bool,
    },
    /// Remove stored runs.
    Rm {
        /// Run ids, unique parts of them, or `last`.
        #[arg(required = true)]
        runs: Vec<String>,
        #[command(flatten)]
        store: StoreArgs,
    },
    /// Delete saves left unfinished by runs killed while saving (untouched for 10 minutes).
    Clean {
        #[command(flatten)]
        store: StoreArgs,
    },
}

#[derive(Args)]
struct CompareArgs {
    /// Run ids (or unique parts of them); default: every run the filters select.
    runs: Vec<String>,
    /// Every stored run the filters select (the default when no run is named).
    #[arg(long)]
    all: bool,
    /// Group by prior, seed, log or N; several as prior,N.
    #[arg(long, default_value = "prior")]
    by: String,
    #[arg(long, value_enum, default_value_t = TableFormat::Table)]
    format: TableFormat,
    #[command(flatten)]
    filter: RunFilterArgs,
    #[command(flatten)]
    store: StoreArgs,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum TableFormat {
    Table,
    Csv,
    Markdown,
    Json,
}

#[derive(Args)]
struct SweepArgs {
    /// MCAP files, rosbag2 folders, or folders of them.
    #[arg(required = true)]
    logs: Vec<PathBuf>,
    /// Priors, comma separated.
    #[arg(long, default_value = "baseline")]
    priors: String,
    /// Seeds: A..B (inclusive) or A,B,C.
    #[arg(long, default_value = "0")]
    seeds: String,
    #[command(flatten)]
    source: SaliencySourceArgs,
    #[command(flatten)]
    settings: SettingsArgs,
    /// Runs at once (default: the number of cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Run only share I of N of the sweep's runs (1 <= I <= N), for spreading a sweep
    /// over machines; the shards' stores merge by copying their runs/ folders together.
    #[arg(long, value_name = "I/N")]
    shard: Option<String>,
    /// Tag every run (repeatable); `funnel sessions list --tag T` selects them.
    #[arg(long)]
    tag: Vec<String>,
    #[command(flatten)]
    load: LoadArgs,
    #[command(flatten)]
    store: StoreArgs,
    /// Print the sweep's report as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct ExportArgs {
    /// Run id, a unique part of it, or `last`.
    run: String,
    /// trace, steps, controllers, clusters, elbow or program (ignored for mcap, which
    /// writes N_eff, the MAP controller and the symbol per step).
    #[arg(long, default_value = "trace")]
    what: String,
    /// csv, parquet, json, python or mcap.
    #[arg(long, default_value = "csv")]
    format: String,
    /// Output file, or - for standard output.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    store: StoreArgs,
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
    #[command(flatten)]
    method: MethodArgs,
    #[command(flatten)]
    load: LoadArgs,
    #[command(flatten)]
    store: StoreArgs,
    /// Do not save the run as a session.
    #[arg(long)]
    no_save: bool,
    /// Tag the saved run (repeatable).
    #[arg(long)]
    tag: Vec<String>,
    /// Print the run's record as JSON (the session store's schema).
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct EvalArgs {
    /// MCAP files, rosbag2 folders, or folders of them.
    #[arg(required = true)]
    logs: Vec<PathBuf>,
    #[command(flatten)]
    method: MethodArgs,
    /// Logs evaluated at once (default: the number of cores).
    #[arg(long)]
    jobs: Option<usize>,
    #[command(flatten)]
    load: LoadArgs,
    #[command(flatten)]
    store: StoreArgs,
    /// Do not save the runs as sessions.
    #[arg(long)]
    no_save: bool,
    /// The suite's name in the tag suite:NAME of its runs (default: the folder's name).
    #[arg(long)]
    suite: Option<String>,
    /// Print machine-readable JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Subcommand)]
enum BaselineMethod {
    /// A mixture of linear-Gaussian models (guided policy search's dynamical primitives),
    /// the number of models chosen by BIC.
    Lgs {
        log: PathBuf,
        /// next-state: θ(t) = A θ(t−1) + B u(t−1) + c (the paper's); velocity:
        /// u(t) = A θ(t) + b.
        #[arg(long, default_value = "next-state")]
        form: String,
        /// Largest number of models tried.
        #[arg(long, default_value_t = 20)]
        max_k: usize,
        /// Boundary tolerance in samples when scoring against ground truth.
        #[arg(long, default_value_t = 5)]
        tolerance: usize,
        /// Write ground truth, Funnel's segmentation and this baseline's on one time axis
        /// (SVG).
        #[arg(long, value_name = "FILE.svg")]
        plot: Option<PathBuf>,
        /// Funnel's segmentation from this stored run (default: a fresh run with the
        /// default settings).
        #[arg(long)]
        run: Option<String>,
        #[command(flatten)]
        store: StoreArgs,
        #[command(flatten)]
        load: LoadArgs,
        #[arg(long)]
        json: bool,
    },
}

#[derive(Args)]
struct TrainArgs {
    /// MCAP files or rosbag2 folders with camera images.
    #[arg(required = true)]
    logs: Vec<PathBuf>,
    /// Model to write: MODEL.safetensors (weights) and MODEL.json (metadata).
    #[arg(long)]
    out: PathBuf,
    #[arg(long, default_value_t = 20)]
    epochs: usize,
    /// Adam learning rate.
    #[arg(long, default_value_t = 1e-3)]
    learning_rate: f64,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[command(flatten)]
    load: LoadArgs,
}

#[derive(Args)]
struct SaliencyArgs {
    log: PathBuf,
    /// The model (MODEL.json beside MODEL.safetensors); default the bundled one.
    #[arg(long)]
    model: Option<PathBuf>,
    /// Sidecar MCAP file to write.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    load: LoadArgs,
}

/// The method settings shared by `run`, `eval` and `sweep`.
#[derive(Args, Default)]
struct SettingsArgs {
    /// Number of particles (overrides the config).
    #[arg(long)]
    particles: Option<usize>,
    /// Where switches come from: filter (N_eff dips of the particle filter, checked
    /// against the controller model), changepoint (PELT on the controller model alone) or
    /// rests (zero-velocity crossings: moves between rests, a classic baseline).
    #[arg(long)]
    segmenter: Option<String>,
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
}

/// Where the attribution prior's saliency comes from.
#[derive(Args, Default)]
struct SaliencySourceArgs {
    /// Attribution prior: saliency maps from this MCAP file (a sidecar from `funnel
    /// saliency`, or any log with a 32FC1 saliency channel).
    #[arg(long)]
    saliency: Option<PathBuf>,
    /// The saliency channel's topic.
    #[arg(long, default_value = "/funnel/saliency")]
    saliency_topic: String,
    /// Attribution prior: make saliency with this model (default: the bundled one).
    #[arg(long)]
    model: Option<PathBuf>,
}

impl SaliencySourceArgs {
    fn prior(&self, name: &str) -> Result<funnel::pipeline::PriorSpec> {
        use funnel::pipeline::PriorSpec;
        Ok(match PriorSpec::parse(name)? {
            PriorSpec::Attribution { .. } => PriorSpec::Attribution {
                saliency: self.saliency.clone(),
                saliency_topic: self.saliency_topic.clone(),
                model: self.model.clone(),
            },
            PriorSpec::Baseline => PriorSpec::Baseline,
        })
    }
}

#[derive(Args, Default)]
struct MethodArgs {
    /// Goal prior for switching particles: baseline (the next M demonstration states) or
    /// attribution (the same draws weighed by the end-to-end network's saliency).
    #[arg(long, default_value = "baseline")]
    prior: String,
    #[command(flatten)]
    source: SaliencySourceArgs,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[command(flatten)]
    settings: SettingsArgs,
}

impl MethodArgs {
    fn prior(&self) -> Result<funnel::pipeline::PriorSpec> {
        let spec = self.source.prior(&self.prior)?;
        if spec == funnel::pipeline::PriorSpec::Baseline && (self.source.saliency.is_some() || self.source.model.is_some()) {
            anyhow::bail!("--saliency and --model are for --prior attribution");
        }
        Ok(spec)
    }
}

impl SettingsArgs {
    fn config(&self) -> Result<funnel::inference::Config> {
        let mut cfg = match &self.config {
            Some(p) => funnel::inference::Config::from_toml_file(p)?,
            None => funnel::inference::Config::default(),
        };
        cfg = cfg.with_overrides(&self.set)?;
        if let Some(n) = self.particles {
            cfg.particles = n;
        }
        if let Some(s) = &self.segmenter {
            cfg.segments.segmenter = match s.as_str() {
                "filter" => funnel::inference::Segmenter::Filter,
                "changepoint" => funnel::inference::Segmenter::Changepoint,
                "rests" => funnel::inference::Segmenter::Rests,
                other => anyhow::bail!("--segmenter: '{other}' is not a segmenter (filter, changepoint, rests)"),
            };
        }
        Ok(cfg)
    }
}

impl MethodArgs {
    /// The run's settings, checked: the one check of a run's configuration.
    fn inputs(&self) -> Result<funnel::pipeline::RunInputs> {
        Ok(funnel::pipeline::RunInputs::new(self.prior()?, self.settings.config()?, self.seed, self.settings.tolerance)?)
    }
}

/// Where sessions are stored.
#[derive(Args, Clone, Default)]
struct StoreArgs {
    /// Session store folder (default: $FUNNEL_SESSIONS, else ./sessions).
    #[arg(long, value_name = "DIR")]
    sessions: Option<PathBuf>,
}

impl StoreArgs {
    fn store(&self) -> funnel::session::Store {
        let root = self
            .sessions
            .clone()
            .or_else(|| std::env::var_os("FUNNEL_SESSIONS").filter(|v| !v.is_empty()).map(PathBuf::from))
            .unwrap_or_else(|| PathBuf::from(funnel::session::DEFAULT_STORE));
        funnel::session::Store::new(root)
    }
}

/// Which stored runs: filters shared by `sessions list` and `compare`.
#[derive(Args, Clone, Default)]
struct RunFilterArgs {
    /// Runs of logs whose path contains TEXT, or whose content hash starts with it.
    #[arg(long, value_name = "TEXT")]
    log: Option<String>,
    #[arg(long)]
    prior: Option<String>,
    /// Runs with this many particles.
    #[arg(long = "particles", short = 'N', value_name = "N")]
    particles: Option<usize>,
    #[arg(long)]
    seed: Option<u64>,
    /// Runs carrying this tag (`funnel eval` tags its runs suite:NAME).
    #[arg(long)]
    tag: Option<String>,
}

impl RunFilterArgs {
    fn filter(&self) -> funnel::session::Filter {
        funnel::session::Filter { log: self.log.clone(), prior: self.prior.clone(), particles: self.particles, seed: self.seed, tag: self.tag.clone() }
    }
}

#[derive(Subcommand)]
enum SimTask {
    /// A PR2 visiting objects on a table: by default the paper's running example (four
    /// blocks and a duck, reversing at the duck); `--shape` and `--goals` give others.
    Inspection(InspectionArgs),
    /// The paper's tower task: the PR2 moves blocks from one tower to another with its
    /// gripper (above block, lower, close, lift, above goal, lower, open, raise); the
    /// gripper joint is in the log, and each stage of each block move is a controller.
    Tower(TowerArgs),
    /// An arm with a trajectory controller, as ROS 2 users record one: a UR5, Franka
    /// Panda, Unitree Z1 or the PR2 arm moving between joint-space goals with minimum-jerk,
    /// trapezoidal, lagging-servo or curved via-point profiles, resting at each goal, from
    /// a park pose, optionally closing and opening its gripper while the arm rests; stamp
    /// jitter, drops, encoder noise, the driver's joint order.
    Arm(ArmArgs),
    /// Write an evaluation suite: demos whose settings are drawn over the ranges real
    /// demonstrations vary in (rate, noise, gains, early switches, shapes, joints), then
    /// tower-task demos drawn the same way.
    Suite(SuiteArgs),
}

#[derive(Args)]
struct SuiteArgs {
    /// Which suite: tuning (for choosing settings) or heldout (for reporting).
    #[arg(long, value_parser = clap::value_parser!(String))]
    split: String,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// Number of demos of the inspection task's shapes.
    #[arg(long, default_value_t = 42)]
    count: usize,
    /// Number of tower-task demos, written after them.
    #[arg(long, default_value_t = sim::suite::TOWERS)]
    towers: usize,
    /// Number of arm demos (other robots, trajectory profiles, rests, grippers), written
    /// after the tower demos.
    #[arg(long, default_value_t = sim::suite::ARMS)]
    arms: usize,
}

#[derive(Args)]
struct ArmArgs {
    /// Output MCAP file.
    #[arg(long)]
    out: PathBuf,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Bundled robot: ur5, panda, z1 or pr2.
    #[arg(long, default_value = "ur5")]
    robot: String,
    /// Speed profile of each move: minjerk, trapezoid, lag, via or mixed (one per move).
    #[arg(long, default_value = "mixed")]
    profile: String,
    /// Program shape over the goals: loop, patrol, sequence, nested or random.
    #[arg(long, default_value = "loop")]
    shape: String,
    /// Distinct goals, 2 to 10.
    #[arg(long, default_value_t = 4)]
    goals: usize,
    /// Visits (0: the shape's default).
    #[arg(long, default_value_t = 0)]
    moves: usize,
    /// Joint-state rate in Hz.
    #[arg(long, default_value_t = 250.0)]
    rate: f64,
    /// Stamp jitter as a share of the sample interval.
    #[arg(long, default_value_t = 0.02)]
    jitter: f64,
    /// Share of messages dropped at random.
    #[arg(long, default_value_t = 0.01)]
    drop_rate: f64,
    /// No burst of dropped messages.
    #[arg(long)]
    no_drop_burst: bool,
    /// Encoder noise (radians, standard deviation).
    #[arg(long, default_value_t = 3e-4)]
    encoder_noise: f64,
    /// Seconds per move, MIN..MAX.
    #[arg(long, default_value = "0.8..4")]
    move_seconds: String,
    /// Seconds of rest at each goal, MIN..MAX (0..0 sets off again at once).
    #[arg(long, default_value = "0..1.5")]
    rest_seconds: String,
    /// Set off from the start pose at once rather than resting at it first (a park pose).
    #[arg(long)]
    no_park: bool,
    /// Close and open the gripper (panda, z1) while the arm rests after each move.
    #[arg(long)]
    gripper: bool,
    /// Leave velocities out of the joint messages.
    #[arg(long)]
    no_velocities: bool,
    /// Leave the robot description out of the log.
    #[arg(long)]
    no_description: bool,
    /// List joints alphabetically in the messages, as the UR driver does.
    #[arg(long)]
    alphabetical: bool,
}

fn parse_range(flag: &str, s: &str) -> Result<(f64, f64)> {
    let (a, b) = s.split_once("..").ok_or_else(|| anyhow::anyhow!("{flag} takes MIN..MAX, got '{s}'"))?;
    let (a, b): (f64, f64) = (a.trim().parse().map_err(|_| anyhow::anyhow!("{flag}: '{a}' is not a number"))?, b.trim().parse().map_err(|_| anyhow::anyhow!("{flag}: '{b}' is not a number"))?);
    if !(a.is_finite() && b.is_finite() && a >= 0.0 && a <= b) {
        anyhow::bail!("{flag} takes MIN..MAX with 0 <= MIN <= MAX, got '{s}'");
    }
    Ok((a, b))
}

impl ArmArgs {
    fn options(&self) -> Result<sim::ArmOptions> {
        if funnel::robot::select::bundled(&self.robot).is_none() {
            anyhow::bail!("--robot: '{}' is not a bundled robot (ur5, panda, z1, pr2)", self.robot);
        }
        let profile: sim::Profile = self.profile.parse().map_err(|e: String| anyhow::anyhow!("--profile: {e}"))?;
        let shape: sim::Shape = self.shape.parse().map_err(|e: String| anyhow::anyhow!("--shape: {e}"))?;
        if shape == sim::Shape::Inspection {
            anyhow::bail!("--shape: inspection is the PR2 task of `simulate inspection`; arm shapes are loop, patrol, sequence, nested, random");
        }
        if !(2..=10).contains(&self.goals) {
            anyhow::bail!("--goals must be 2 to 10, got {}", self.goals);
        }
        if !(self.rate.is_finite() && (10.0..=2000.0).contains(&self.rate)) {
            anyhow::bail!("--rate must be 10 to 2000 Hz, got {}", self.rate);
        }
        if !(0.0..=0.2).contains(&self.jitter) || !(0.0..=0.5).contains(&self.drop_rate) || !(0.0..=0.1).contains(&self.encoder_noise) {
            anyhow::bail!("--jitter must be in [0, 0.2], --drop-rate in [0, 0.5] and --encoder-noise in [0, 0.1]");
        }
        let move_seconds = parse_range("--move-seconds", &self.move_seconds)?;
        if move_seconds.0 < 0.05 {
            anyhow::bail!("--move-seconds: moves take at least 0.05 s");
        }
        Ok(sim::ArmOptions {
            seed: self.seed,
            robot: self.robot.clone(),
            profile,
            shape,
            goals: self.goals,
            moves: self.moves,
            rate_hz: self.rate,
            stamp_jitter: self.jitter,
            drop_rate: self.drop_rate,
            drop_burst: !self.no_drop_burst,
            encoder_noise: self.encoder_noise,
            velocities: !self.no_velocities,
            move_seconds,
            rest_seconds: parse_range("--rest-seconds", &self.rest_seconds)?,
            park: !self.no_park,
            gripper: self.gripper,
            description: !self.no_description,
            alphabetical: self.alphabetical,
            ..Default::default()
        })
    }
}

fn simulate_arm(a: &ArmArgs) -> Result<()> {
    let opts = a.options()?;
    let (path, rec) = write_arm_demo(&a.out, &opts)?;
    println!("wrote {}: {} joint samples of {} joints, {} moves", path.display(), rec.positions.len(), rec.joint_names.len(), rec.truth.last().map_or(0, |t| t.segment + 1));
    Ok(())
}

fn write_arm_demo(out: &std::path::Path, opts: &sim::ArmOptions) -> Result<(PathBuf, sim::Recording)> {
    let bundled = funnel::robot::select::bundled(&opts.robot).context("a bundled robot")?;
    let robot = RobotModel::bundled(&opts.robot)?;
    let (scene, rec) = sim::simulate_arm(&robot, opts);
    let mut params = serde_json::to_value(opts)?;
    params["shape"] = serde_json::Value::String(format!("arm-{}", opts.profile.name()));
    params["program_shape"] = serde_json::Value::String(opts.shape.name().into());
    sim::write_mcap_with(out, &robot, opts.description.then_some(bundled.text), &scene, &rec, Some(params))?;
    Ok((out.to_path_buf(), rec))
}

/// Settings every simulated task shares.
#[derive(Args)]
struct SimArgs {
    /// Output MCAP file.
    #[arg(long)]
    out: PathBuf,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Multiply measurement and actuation noise.
    #[arg(long, default_value_t = 1.0)]
    noise_scale: f64,
    /// Multiply the velocity measurement noise (on top of --noise-scale).
    #[arg(long, default_value_t = 1.0)]
    velocity_noise: f64,
    /// Multiply every controller gain.
    #[arg(long, default_value_t = 1.0)]
    gain_scale: f64,
    /// Vary the gain per visit by a log-uniform factor in [1/(1+S), 1+S].
    #[arg(long, default_value_t = 0.0)]
    gain_spread: f64,
    /// Switch to the next goal after covering this fraction of the way (1: on arrival).
    #[arg(long, default_value_t = 1.0)]
    switch_at: f64,
    /// Joint sample rate, Hz.
    #[arg(long, default_value_t = 100.0)]
    rate: f64,
    /// One image every this many joint samples.
    #[arg(long, default_value_t = 3)]
    image_every: usize,
    /// Camera frames per second (overrides --image-every).
    #[arg(long)]
    fps: Option<f64>,
    /// Camera image size, WxH.
    #[arg(long, default_value = "160x120")]
    image_size: String,
    /// Record no camera.
    #[arg(long)]
    no_images: bool,
    /// Leave joint velocities out of the JointState messages (as many recorders do).
    #[arg(long)]
    no_velocities: bool,
    /// Camera sensor noise, standard deviation in 8-bit levels.
    #[arg(long, default_value_t = 0.0)]
    image_noise: f64,
    /// Also write the image at joint sample N as a PNG, to check the scene by eye.
    #[arg(long, value_names = ["FILE", "N"], num_args = 2)]
    preview: Option<Vec<String>>,
}

#[derive(Args)]
struct InspectionArgs {
    #[command(flatten)]
    sim: SimArgs,
    /// Program the demonstrator follows: inspection, loop, patrol, sequence, nested, random.
    #[arg(long, default_value = "inspection")]
    shape: String,
    /// Distinct goals (objects) for shapes other than inspection, 2 to 10.
    #[arg(long, default_value_t = 5)]
    goals: usize,
    /// Least distance between generated objects, metres.
    #[arg(long, default_value_t = 0.12)]
    goal_separation: f64,
    /// Jitter object positions by up to this many metres (training scenes).
    #[arg(long, default_value_t = 0.0)]
    randomize_objects: f64,
    /// Number of moves the demonstrator makes (default: the shape's own length).
    #[arg(long)]
    moves: Option<usize>,
    /// List this many extra joints that never move (as a full robot's joint_states does).
    #[arg(long, default_value_t = 0)]
    extra_joints: usize,
    /// List the joints in a shuffled order.
    #[arg(long)]
    shuffle_joints: bool,
}

#[derive(Args)]
struct TowerArgs {
    #[command(flatten)]
    sim: SimArgs,
    /// Blocks on the first tower, 2 to 6 (the paper's demo moved four).
    #[arg(long, default_value_t = 4)]
    blocks: usize,
    /// Jitter both towers' positions by up to this many metres.
    #[arg(long, default_value_t = 0.0)]
    randomize_towers: f64,
}

impl SimArgs {
    /// The settings shared by every task, checked; task settings are filled in after.
    fn options(&self) -> Result<sim::InspectionOptions> {
        let positive = |name: &str, v: f64| -> Result<()> {
            if !(v.is_finite() && v > 0.0) {
                anyhow::bail!("{name} must be a positive number, got {v}");
            }
            Ok(())
        };
        positive("--gain-scale", self.gain_scale)?;
        positive("--rate", self.rate)?;
        if !(self.image_noise >= 0.0 && self.image_noise.is_finite()) {
            anyhow::bail!("--image-noise must be >= 0, got {}", self.image_noise);
        }
        if !(self.noise_scale >= 0.0 && self.velocity_noise >= 0.0 && self.gain_spread >= 0.0) {
            anyhow::bail!("--noise-scale, --velocity-noise and --gain-spread must be >= 0");
        }
        if !(self.switch_at > 0.0 && self.switch_at <= 1.0) {
            anyhow::bail!("--switch-at must be in (0, 1], got {}", self.switch_at);
        }
        if self.image_every == 0 {
            anyhow::bail!("--image-every must be at least 1");
        }
        let (w, h) = self
            .image_size
            .split_once('x')
            .and_then(|(w, h)| Some((w.parse::<u32>().ok()?, h.parse::<u32>().ok()?)))
            .filter(|(w, h)| (8..=4096).contains(w) && (8..=4096).contains(h))
            .ok_or_else(|| anyhow::anyhow!("--image-size takes WxH with sides 8 to 4096, got '{}'", self.image_size))?;
        let image_every = match self.fps {
            Some(f) if f.is_finite() && f > 0.0 => ((self.rate / f).round() as usize).max(1),
            Some(f) => anyhow::bail!("--fps must be a positive number, got {f}"),
            None => self.image_every,
        };
        Ok(sim::InspectionOptions {
            seed: self.seed,
            noise_scale: self.noise_scale,
            velocity_noise_scale: self.velocity_noise,
            gain_scale: self.gain_scale,
            gain_spread: self.gain_spread,
            joint_rate_hz: self.rate,
            image_every,
            images: !self.no_images,
            image_width: w,
            image_height: h,
            switch_at: self.switch_at,
            image_noise: self.image_noise,
            velocities: !self.no_velocities,
            ..Default::default()
        })
    }
}

impl InspectionArgs {
    /// The simulator's options, checked.
    fn options(&self) -> Result<sim::InspectionOptions> {
        let shape: sim::Shape = self.shape.parse().map_err(|e: String| anyhow::anyhow!("--shape: {e}"))?;
        if !(self.goal_separation.is_finite() && self.goal_separation > 0.0) {
            anyhow::bail!("--goal-separation must be a positive number, got {}", self.goal_separation);
        }
        if !(self.randomize_objects >= 0.0) {
            anyhow::bail!("--randomize-objects must be >= 0, got {}", self.randomize_objects);
        }
        if !(2..=10).contains(&self.goals) {
            anyhow::bail!("--goals must be 2 to 10, got {}", self.goals);
        }
        Ok(sim::InspectionOptions {
            randomize_objects: self.randomize_objects,
            moves: self.moves.unwrap_or(if shape == sim::Shape::Inspection { sim::MOVES } else { 0 }),
            shape,
            goals: self.goals,
            goal_separation: self.goal_separation,
            extra_joints: self.extra_joints,
            shuffle_joints: self.shuffle_joints,
            ..self.sim.options()?
        })
    }
}

impl TowerArgs {
    fn options(&self) -> Result<sim::InspectionOptions> {
        if !(2..=6).contains(&self.blocks) {
            anyhow::bail!("--blocks must be 2 to 6, got {}", self.blocks);
        }
        if !(self.randomize_towers >= 0.0 && self.randomize_towers <= 0.1) {
            anyhow::bail!("--randomize-towers must be 0 to 0.1 metres, got {}", self.randomize_towers);
        }
        Ok(sim::InspectionOptions { shape: sim::Shape::Tower, goals: self.blocks, randomize_objects: self.randomize_towers, moves: 0, ..self.sim.options()? })
    }
}

#[derive(Args, Clone, Default)]
pub struct LoadArgs {
    /// URDF file (default: the log's robot_description topic, else the bundled robot
    /// whose arm the joint messages name: PR2 arm, UR5, Franka Panda, Unitree Z1).
    #[arg(long)]
    urdf: Option<PathBuf>,
    /// Serial chain to model, BASE:TIP (default: the chain with the most arm joints the
    /// messages name, to its tool link; base_link:r_gripper_tool_frame on a PR2).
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
    /// Ground truth from this JSON file (default: LOG.truth.json beside the log, when the
    /// log has no ground-truth channel).
    #[arg(long, value_name = "FILE")]
    truth: Option<PathBuf>,
}

/// Progress of reading a long log, on stderr when it is a terminal.
fn read_progress(label: &str) -> log::mcap_scan::Progress {
    if !std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        return log::mcap_scan::Progress::none();
    }
    let label = label.to_string();
    log::mcap_scan::Progress(Some(std::sync::Arc::new(move |done: u64, total: u64| {
        // Small logs read in a blink: say nothing.
        if total < 64 << 20 {
            return;
        }
        eprint!("\r\x1b[2K{label}: {:.0}% ({} of {} MB)", 100.0 * done as f64 / total as f64, done >> 20, total >> 20);
        if done >= total {
            eprintln!();
        }
    })))
}

impl LoadArgs {
    fn options(&self) -> Result<LoadOptions> {
        Ok(LoadOptions {
            progress: read_progress("reading"),
            urdf: self.urdf.clone(),
            chain: self.chain.clone(),
            topics: TopicOverrides::parse(&self.topics)?,
            camera_pose: self.camera_pose.as_deref().map(log::parse_pose).transpose()?,
            truth: self.truth.clone(),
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
    let Some(command) = cli.command else {
        if !std::io::IsTerminal::is_terminal(&std::io::stdout()) || !std::io::IsTerminal::is_terminal(&std::io::stdin()) {
            anyhow::bail!(
                "`funnel` with no command opens the workbench, which needs a terminal. Without one, run \
                 `funnel run {}` (or `funnel --help` for every command)",
                bundled_demo().display()
            );
        }
        return tui(TuiArgs { method: MethodArgs { prior: "baseline".into(), source: SaliencySourceArgs { saliency_topic: funnel::attribution::SALIENCY_TOPIC.into(), ..Default::default() }, settings: SettingsArgs { tolerance: 5, ..Default::default() }, ..Default::default() }, color: "auto".into(), images: "auto".into(), ..Default::default() });
    };
    match command {
        Command::Tui(a) => tui(a),
        Command::Simulate { task: SimTask::Inspection(a) } => simulate(a.options()?, &a.sim),
        Command::Simulate { task: SimTask::Tower(a) } => simulate(a.options()?, &a.sim),
        Command::Simulate { task: SimTask::Suite(a) } => simulate_suite(a),
        Command::Simulate { task: SimTask::Arm(a) } => simulate_arm(&a),
        Command::Info { log, load, json } => info(log, load, json),
        Command::Run(a) => run_pipeline(a),
        Command::Eval(a) => evaluate(a),
        Command::Train(a) => train(a),
        Command::Baseline { method: BaselineMethod::Lgs { log, form, max_k, tolerance, plot, run, store, load, json } } => {
            lgs(log, form, max_k, tolerance, load, json, plot.map(|p| (p, run, store)))
        }
        Command::Saliency(a) => saliency(a),
        Command::Induce { input, format } => induce(&input, format),
        Command::Sessions(a) => sessions(a),
        Command::Compare(a) => compare(a),
        Command::Sweep(a) => sweep(a),
        Command::Ground(a) => ground(a),
        Command::Execute(a) => execute(a),
        Command::Export(a) => export(a),
        Command::Completions { shell } => {
            clap_complete::generate(shell, &mut <Cli as clap::CommandFactory>::command(), "funnel", &mut std::io::stdout());
            Ok(())
        }
        Command::Config => {
            print!("{}", toml::to_string_pretty(&funnel::inference::Config::default())?);
            Ok(())
        }
    }
}

fn simulate(opts: sim::InspectionOptions, a: &SimArgs) -> Result<()> {
    let robot = RobotModel::bundled_pr2_arm();
    eprintln!("simulating {} (seed {})...", opts.shape.name(), opts.seed);
    let (scene, rec) = sim::simulate_inspection(&robot, &opts);
    let params = (opts != sim::InspectionOptions::default()).then_some(&opts);
    sim::write_mcap(&a.out, &robot, funnel::robot::PR2_ARM_URDF, &scene, &rec, params)?;
    if let Some(p) = &a.preview {
        let n: usize = p[1].parse().context("--preview FILE N: N is a joint sample index")?;
        let i = rec.frames.iter().rposition(|(s, _)| *s <= n).context("no image at or before that sample")?;
        write_png(std::path::Path::new(&p[0]), scene.camera.width, scene.camera.height, &rec.render_frame(&robot, &scene, i))?;
    }
    let size = std::fs::metadata(&a.out).map(|m| m.len()).unwrap_or(0);
    println!(
        "wrote {}: {} joint samples, {} images, {} moves, {:.1} MB",
        a.out.display(),
        rec.positions.len(),
        rec.frames.len(),
        rec.visits.len(),
        size as f64 / 1e6
    );
    Ok(())
}

fn simulate_suite(a: SuiteArgs) -> Result<()> {
    let split: sim::suite::Split = a.split.parse().map_err(|e: String| anyhow::anyhow!("--split: {e}"))?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("cannot create {}", a.out.display()))?;
    let robot = RobotModel::bundled_pr2_arm();
    let total = a.count + a.towers + a.arms;
    for i in 0..total {
        // Written under a temporary name and renamed, so an interrupted run leaves no
        // half-written demo in the suite.
        if i >= a.count + a.towers {
            let opts = sim::suite::draw_arm(split, i - a.count - a.towers);
            let path = a.out.join(sim::suite::arm_file_name(i, &opts));
            let tmp = path.with_extension("mcap.part");
            let (_, rec) = write_arm_demo(&tmp, &opts)?;
            std::fs::rename(&tmp, &path).with_context(|| format!("cannot rename {}", tmp.display()))?;
            eprintln!("[{}/{}] {}: {} samples, {} moves", i + 1, total, path.display(), rec.positions.len(), rec.truth.last().map_or(0, |t| t.segment + 1));
            continue;
        }
        let opts = if i < a.count { sim::suite::draw(split, i) } else { sim::suite::draw_tower(split, i - a.count) };
        let path = a.out.join(sim::suite::file_name(i, &opts));
        let (scene, rec) = sim::simulate_inspection(&robot, &opts);
        let tmp = path.with_extension("mcap.part");
        sim::write_mcap(&tmp, &robot, funnel::robot::PR2_ARM_URDF, &scene, &rec, Some(&opts))?;
        std::fs::rename(&tmp, &path).with_context(|| format!("cannot rename {}", tmp.display()))?;
        eprintln!("[{}/{}] {}: {} samples, {} moves", i + 1, total, path.display(), rec.positions.len(), rec.visits.len());
    }
    println!("wrote {} {} demos ({} tower, {} arm) to {}", total, split.name(), a.towers, a.arms, a.out.display());
    Ok(())
}

fn info(path: PathBuf, load: LoadArgs, json: bool) -> Result<()> {
    let info = log::describe(&path, &load.options()?)?;
    // A log that holds no loadable demonstration is described in full, then fails.
    let verdict = match &info.demonstration_problem {
        None => Ok(()),
        Some(p) => Err(anyhow::anyhow!("{}: the demonstration cannot be loaded: {p}", path.display())),
    };
    if json {
        println!("{}", serde_json::to_string_pretty(&info).context("JSON")?);
        return verdict;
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
        if !info.end_joints.is_empty() {
            writeln!(out, "end joints (modelled when they move): {}", info.end_joints.join(", ")).unwrap();
        }
    }
    for n in &info.notes {
        writeln!(out, "{n}").unwrap();
    }
    match &info.demonstration_problem {
        None => writeln!(out, "\ndemonstration: loadable").unwrap(),
        Some(_) => writeln!(out, "\ndemonstration: not loadable (see below)").unwrap(),
    }
    print!("{out}");
    verdict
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
    let job = funnel::pipeline::Job::load(&a.log, &a.load.options()?, a.method.inputs()?)?;
    let demo = job.demo().clone();
    let quiet = a.json || !std::io::IsTerminal::is_terminal(&std::io::stderr());
    let mut record = job.explain(|done, total| {
        if !quiet {
            eprint!("\rfilter: {done}/{total} samples");
            if done == total {
                eprintln!();
            }
        }
    })?;
    record.tags = a.tag.clone();
    let saved = if a.no_save { None } else { Some(a.store.store().save(&record)?) };
    if a.json {
        println!("{}", serde_json::to_string(&record)?);
    } else {
        print_record(&record);
        let starts: Vec<usize> = record.trace.iter().map(|t| t.start).collect();
        if let Some(rep) = funnel::eval::stages::stage_report(&demo, &starts, &record.symbols()) {
            print_stage_report(&rep);
        }
    }
    if let Some(dir) = saved {
        eprintln!("saved run {} to {}", record.id, dir.display());
    }
    Ok(())
}

/// How the found controllers cover the task's named stages (the tower task's rubric).
fn print_stage_report(rep: &funnel::eval::stages::StageReport) {
    let per_move: Vec<usize> = rep.moves.iter().map(|m| m.controllers.len()).collect();
    println!(
        "\nstages: {} named stages, {} controllers found over {} block moves ({} per move), {} unique symbols{}",
        rep.stage_names.len(),
        rep.found.len(),
        rep.moves.len(),
        per_move.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(" "),
        rep.unique_symbols,
        if rep.splits > 0 { format!(", {} controllers inside a stage (splits)", rep.splits) } else { String::new() }
    );
    println!("how the stages combine (each | is one controller):");
    for (pattern, count) in &rep.patterns {
        println!("  {count} move(s): {pattern}");
    }
}

/// A run as text: what was derived, found and scored.
fn print_record(r: &funnel::pipeline::record::RunRecord) {
    let (s, m, d) = (&r.spec, &r.summary, &r.derived);
    println!("{}: {} samples of {} joints, prior {}, N = {}, seed {} (run {})", s.log, m.samples, m.dof, s.prior, s.particles, s.seed, r.id);
    for w in &r.warnings {
        println!("  warning: {w}");
    }
    for n in &r.notes {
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
    let n = &m.n_eff;
    println!("N_eff: mean {:.2}  max {:.2}  min {:.2}  IQR {:.2}", n.mean, n.max, n.min, n.iqr);
    // The curve's first points, where K is chosen.
    let mut curve = r.elbow.iter().take(12).map(|e| e.value.map_or("-".into(), |v| format!("{v:.3}"))).collect::<Vec<_>>().join(" ");
    if r.elbow.len() > 12 {
        curve.push_str(" ...");
    }
    println!(
        "switch dips: {}; controllers found: {}; K = {} ({} method; {} for K = 1..{}: {})",
        m.switch_dips,
        m.controllers,
        m.k,
        s.method,
        r.elbow.first().map_or("curve", |e| e.measure.as_str()),
        r.elbow.len(),
        if curve.is_empty() { "-".into() } else { curve }
    );
    println!("trace ({}): {}", m.trace_len, r.symbols().iter().map(|x| x.to_string()).collect::<Vec<_>>().join(","));
    println!("\nprogram:\n{}", r.program_text);
    if let Some(sc) = &r.score {
        println!(
            "score vs ground truth: boundary P {:.3} R {:.3} F1 {:.3} (tolerance {} samples, {}/{} matched); controllers {} (true {}); trace edit distance {} (lengths {} vs {}); program matches: {}",
            sc.precision, sc.recall, sc.f1, sc.tolerance, sc.matched, sc.true_boundaries, sc.found_controllers, sc.true_controllers,
            sc.edit_distance, sc.trace_len, sc.true_trace_len, if sc.program_matches { "yes" } else { "no" }
        );
    }
    let t = &r.timings;
    println!(
        "time: load {:.3} s, prior {:.3} s, filter {:.3} s, symbols {:.3} s, induce {:.4} s, score {:.4} s",
        t.load_s, t.stages.prior_s, t.stages.filter_s, t.stages.symbols_s, t.stages.induce_s, t.stages.score_s
    );
}

/// The demo the repository ships.
fn bundled_demo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/inspection.mcap")
}

fn tui(a: TuiArgs) -> Result<()> {
    let color = funnel::tui::theme::ColorMode::detect(Some(&a.color)).map_err(|e| anyhow::anyhow!("--color: {e}"))?;
    if !std::io::IsTerminal::is_terminal(&std::io::stdout()) {
        anyhow::bail!("the workbench needs a terminal; for a log without one, use `funnel run LOG`");
    }
    let log = a.log.clone().unwrap_or_else(bundled_demo);
    let inputs = a.method.inputs()?;
    eprintln!("loading {}...", log.display());
    let loaded = funnel::pipeline::LoadedLog::read(&log, &a.load.options()?)?;
    let images = a.images.parse().map_err(|e: String| anyhow::anyhow!("--images: {e}"))?;
    funnel::tui::run(funnel::tui::Options { log: loaded, inputs, store: a.store.store().root().to_path_buf(), color, mouse: !a.no_mouse, images, grounding: a.grounding.clone() })
}

/// The stored run and its demo, checked to be the same bytes.
fn run_and_demo(store: &funnel::session::Store, run: &str, load: &LoadArgs) -> Result<(funnel::pipeline::record::RunRecord, std::sync::Arc<log::Demo>)> {
    let record = store.load(&store.resolve(run)?)?;
    let path = PathBuf::from(&record.spec.log);
    let read = log::load_hashed(&path, &load.options()?).with_context(|| format!("loading the run's log {}", path.display()))?;
    if read.hash != record.spec.log_hash {
        anyhow::bail!("{} has changed since run {} explained it (content hash differs)", path.display(), record.id);
    }
    Ok((record, std::sync::Arc::new(read.demo)))
}

/// The simulator scene a demo was recorded in (the paper's, or its recorded settings).
fn demo_scene(demo: &log::Demo) -> Result<sim::Scene> {
    let Some(scene) = &demo.scene else {
        anyhow::bail!("{} has no /funnel/scene record: execution runs in the simulator's inspection scenes", demo.source.display());
    };
    let opts = match scene.get("params") {
        Some(p) => serde_json::from_value(p.clone()).context("the log's scene parameters")?,
        None => sim::InspectionOptions::default(),
    };
    Ok(sim::build_scene(&RobotModel::bundled_pr2_arm(), &opts))
}

fn ground(a: GroundArgs) -> Result<()> {
    use funnel::grounding::{self, execute as ex, keypoint, BoxStats, Method, Recipe};
    if a.per_symbol < 2 || a.epochs == Some(0) {
        anyhow::bail!("--per-symbol must be at least 2 and --epochs at least 1");
    }
    let methods: Vec<Method> = match a.method.as_str() {
        "both" => Method::ALL.to_vec(),
        m => vec![Method::parse(m).expect("clap checked --method")],
    };
    let store = a.store.store();
    let (record, demo) = run_and_demo(&store, &a.run, &a.load)?;
    grounding::check_supported(&demo)?;
    let t0 = std::time::Instant::now();
    let recipe = Recipe { per_symbol: a.per_symbol, seed: a.seed, ..Default::default() };
    let mut training = std::collections::BTreeMap::new();
    for (m, base) in [(Method::Keypoint, keypoint::training_defaults()), (Method::Paper, grounding::training_defaults())] {
        training.insert(m.name(), grounding::NetTraining { epochs: a.epochs.unwrap_or(base.epochs), seed: a.seed, ..base });
    }
    let tty = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let groundings = if a.test_only {
        grounding::load_groundings(&a.out)?
    } else {
        let g = grounding::ground_methods(&demo, &record, &methods, &recipe, &training, &a.out, |line| {
            if tty || !line.starts_with("training images:") || !line.contains('/') {
                eprintln!("{line}");
            }
        })?;
        eprintln!("trained {} in {:.1} s; wrote {}", g.iter().map(|g| format!("{} ({:.1} s)", g.method().name(), g.training_seconds())).collect::<Vec<_>>().join(" and "), t0.elapsed().as_secs_f64(), a.out.display());
        g
    };
    if a.test_scenes == 0 {
        return Ok(());
    }
    let robot = RobotModel::bundled_pr2_arm();
    let objects = ex::symbol_objects(&demo_scene(&demo)?, &grounding::symbol_goals(&record));
    let errors = ex::projection_study(&robot, &groundings, &objects, a.test_scenes, |d, n| {
        if tty && (d % 20 == 0 || d == n) {
            eprint!("\rprojection error: scene {d}/{n}");
            if d == n {
                eprintln!();
            }
        }
    })?;
    let mut labels = Vec::new();
    let mut boxes = Vec::new();
    let mut fills = Vec::new();
    let symbols = groundings.iter().map(|g| g.symbols()).max().unwrap_or(0);
    for s in 0..symbols {
        for (g, e) in groundings.iter().zip(&errors) {
            if let Some(e) = e.get(s) {
                labels.push(if groundings.len() > 1 { format!("s{s} {}", g.method().name()) } else { format!("symbol {s}") });
                boxes.push(BoxStats::of(e));
                fills.push(if g.method() == Method::Keypoint { "#9cf" } else { "#fc9" });
            }
        }
    }
    let svg = grounding::box_plot_svg_filled(&format!("goal projection error on {} rearranged scenes", a.test_scenes), &labels, &boxes, &fills, "pixels (160x120 image)");
    std::fs::write(a.out.join("projection-error.svg"), svg)?;
    let per_method: Vec<serde_json::Value> = groundings
        .iter()
        .zip(&errors)
        .map(|(g, e)| {
            let stats: Vec<BoxStats> = e.iter().map(|e| BoxStats::of(e)).collect();
            let not_found: Vec<usize> = e.iter().map(|e| e.iter().filter(|x| !x.is_finite()).count()).collect();
            serde_json::json!({"method": g.method().name(), "train_s": g.training_seconds(), "per_symbol": stats, "not_found": not_found, "all": BoxStats::of(&e.concat())})
        })
        .collect();
    let report = serde_json::json!({"run": record.id, "images_per_symbol": a.per_symbol, "test_scenes": a.test_scenes, "objects": objects, "methods": per_method});
    std::fs::write(a.out.join("projection-error.json"), serde_json::to_string_pretty(&report)?)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    println!("goal projection error (pixels) on {} rearranged scenes, {}:", a.test_scenes, a.out.display());
    println!("{:<9} {:<8} {:>7} {:>6} {:>7} {:>6} {:>7} {:>11} {:>7} {:>9}", "method", "symbol", "object", "n", "median", "q1", "q3", "whiskers", "max", "not found");
    for (g, e) in groundings.iter().zip(&errors) {
        for (s, e) in e.iter().enumerate() {
            let st = BoxStats::of(e);
            println!(
                "{:<9} {:<8} {:>7} {:>6} {:>7.2} {:>6.2} {:>7.2} {:>11} {:>7.1} {:>9}",
                g.method().name(),
                s,
                objects[s],
                st.n,
                st.median,
                st.q1,
                st.q3,
                format!("{:.1}-{:.1}", st.whisker_lo, st.whisker_hi),
                st.max,
                e.len() - st.n
            );
        }
        let all = BoxStats::of(&e.concat());
        println!("{:<9} {:<8} {:>7} {:>6} {:>7.2} {:>6.2} {:>7.2}   (trained in {:.1} s)", g.method().name(), "all", "-", all.n, all.median, all.q1, all.q3, g.training_seconds());
    }
    println!("box plot: {}", a.out.join("projection-error.svg").display());
    Ok(())
}

fn execute(a: ExecuteArgs) -> Result<()> {
    use funnel::grounding::{self, execute as ex, Method};
    use funnel::pipeline::record::{ExecutionOutcome, RunRecord};
    let store = a.store.store();
    let (record, demo) = run_and_demo(&store, &a.run, &a.load)?;
    grounding::check_supported(&demo)?;
    let robot = RobotModel::bundled_pr2_arm();
    let goals = grounding::symbol_goals(&record);
    let groundings = grounding::load_groundings(&a.grounding)?;
    for g in &groundings {
        if g.symbols() != goals.len() {
            anyhow::bail!("{}: the {} grounding has {} symbols, run {} has {}", a.grounding.display(), g.method().name(), g.symbols(), record.id, goals.len());
        }
    }
    let original = demo_scene(&demo)?;
    let objects = ex::symbol_objects(&original, &goals);
    let trace = funnel::program::expand(&record.program);
    let gains: Vec<f64> = {
        let mut c = record.clusters.clone();
        c.sort_by_key(|c| c.cluster);
        c.iter().map(|c| c.gain).collect()
    };
    let write = |rec: &sim::Recording, scene: &sim::Scene, path: &std::path::Path| sim::write_mcap(path, &robot, funnel::robot::PR2_ARM_URDF, scene, rec, None);
    // An execution is explained with the demo run's own settings and the baseline prior.
    let cfg = funnel::inference::Config::from_toml_str(&record.spec.config_toml).with_context(|| format!("run {}'s stored configuration", record.id))?;
    let inputs = funnel::pipeline::RunInputs::new(funnel::pipeline::PriorSpec::Baseline, cfg, 0, record.spec.tolerance)?;
    // Explain an executed log like any demo, and keep it as a session.
    let explain = |path: &std::path::Path, outcome: &ex::Outcome, seed: Option<u64>| -> Result<RunRecord> {
        let job = funnel::pipeline::Job::load(path, &LoadOptions { skip_images: true, ..Default::default() }, inputs.clone())?;
        let mut r = job.explain(|_, _| {})?;
        r.tags = vec!["execute".into(), format!("method:{}", outcome.method)];
        r.execution = Some(ExecutionOutcome {
            method: outcome.method.clone(),
            source_run: record.id.clone(),
            scene_seed: seed,
            intended: outcome.intended.clone(),
            visited: outcome.visited.clone(),
            success: outcome.success,
            reach_errors_m: outcome.reach_errors_m.clone(),
        });
        Ok(r)
    };
    if let Some(n) = a.scenes {
        let model_path = a.model.clone().unwrap_or_else(funnel::attribution::bundled_model_path);
        let model = funnel::attribution::Model::load(&model_path).with_context(|| format!("loading the end-to-end network {}", model_path.display()))?;
        let dir = tempfile_dir()?;
        let names: Vec<String> = groundings.iter().map(|g| g.method().name().to_string()).chain(["end-to-end".to_string()]).collect();
        let mut tally: Vec<ex::Tally> = names.iter().map(|m| ex::Tally::new(m)).collect();
        let t0 = std::time::Instant::now();
        let intended: Vec<usize> = trace.iter().map(|&s| objects[s]).collect();
        for i in 1..=n as u64 {
            let scene = ex::rearranged_scene(&robot, i);
            let mut runs = Vec::new();
            for g in &groundings {
                match ex::run_grounded(&robot, &scene, &trace, &gains, g, &objects) {
                    Ok(run) => runs.push(Some(run)),
                    Err(e) => {
                        eprintln!("[{i}/{n}] scene {i}: {e:#}");
                        runs.push(None);
                    }
                }
            }
            runs.push(Some(ex::run_end_to_end(&robot, &scene, &model, &intended, demo.times.last().copied().unwrap_or(40.0))?));
            let mut line = Vec::new();
            for (k, run) in runs.iter_mut().enumerate() {
                let Some((rec, out)) = run.as_mut() else {
                    tally[k].add_unread(intended.len());
                    line.push(format!("{} not read", names[k]));
                    continue;
                };
                let path = dir.join(format!("scene{i}-{}.mcap", out.method));
                rec.frames.clear();
                write(rec, &scene, &path)?;
                let mut r = explain(&path, out, Some(i))?;
                r.spec.log = format!("execute:{}:scene{i}:{}", record.id, out.method);
                store.save(&r)?;
                let _ = std::fs::remove_file(&path);
                tally[k].add(out);
                line.push(format!("{} {} ({}/{} moves)", out.method, if out.success { "ok" } else { "FAILED" }, out.moves_right(), out.intended.len()));
            }
            eprintln!("[{i}/{n}] scene {i}: {}", line.join(", "));
        }
        let per = t0.elapsed().as_secs_f64() / n as f64;
        if a.json {
            println!("{}", serde_json::to_string_pretty(&serde_json::json!({"scenes": n, "methods": tally, "seconds_per_scene": per}))?);
        } else {
            println!("over {n} rearranged scenes ({per:.1} s per scene for all methods):");
            println!("{:<11} {:>13} {:>16} {:>22} {:>22}", "method", "scenes ok", "moves right", "goal error cm med/max", "reach error cm med/max");
            let cm = |(m, w): (f64, f64)| if m.is_finite() { format!("{:.2} / {:.2}", 100.0 * m, 100.0 * w) } else { "-".into() };
            for t in &tally {
                println!(
                    "{:<11} {:>13} {:>16} {:>22} {:>22}",
                    t.method,
                    format!("{}/{} ({:.0}%)", t.scenes_ok, t.scenes, 100.0 * t.scenes_ok as f64 / t.scenes.max(1) as f64),
                    format!("{}/{} ({:.0}%)", t.moves_right, t.moves, 100.0 * t.moves_right as f64 / t.moves.max(1) as f64),
                    cm(ex::Tally::median_worst(&t.goal_errors_m)),
                    cm(ex::Tally::median_worst(&t.reach_errors_m))
                );
            }
            println!("goal error: from a move's grounded goal to its object's true goal (tool frame); reach error: from where the move ended (within the switching radius of its goal, as the demonstrator's moves end) to that goal; a move is right when the arm ends within {} cm of its object's goal and nearer it than any other", 100.0 * ex::VISIT_RADIUS_M);
            println!("stored as sessions: funnel compare --tag execute --by method");
        }
        return Ok(());
    }
    let method = a.method.as_deref().map(|m| Method::parse(m).expect("clap checked --method"));
    let grounding = &groundings[grounding::pick_grounding(&groundings, method, &a.grounding)?];
    let want = grounding.method();
    let (scene, seed) = match a.scene.as_str() {
        "original" => (original.clone(), None),
        s => {
            let seed: u64 = s.parse().map_err(|_| anyhow::anyhow!("--scene: '{s}' is neither `original` nor a seed"))?;
            (ex::rearranged_scene(&robot, seed), Some(seed))
        }
    };
    let t0 = std::time::Instant::now();
    let (mut rec, outcome) = ex::run_grounded(&robot, &scene, &trace, &gains, grounding, &objects)?;
    let exec_s = t0.elapsed().as_secs_f64();
    // Rendering and compressing the camera frames is most of the writing; the explanation
    // does not read them, so only a log the user keeps has them.
    if a.out.is_none() {
        rec.frames.clear();
    }
    let tmp;
    let path = match &a.out {
        Some(p) => p.clone(),
        None => {
            tmp = tempfile_dir()?;
            tmp.join("execution.mcap")
        }
    };
    write(&rec, &scene, &path)?;
    let explained = explain(&path, &outcome, seed)?;
    let saved = store.save(&explained)?;
    let total_s = t0.elapsed().as_secs_f64();
    let same = ex::same_program(&trace, &funnel::program::expand(&explained.program));
    let mut report = serde_json::json!({"outcome": outcome, "execute_s": exec_s, "execute_and_explain_s": total_s, "log": path, "session": explained.id, "same_program": same, "k_demo": goals.len(), "k_executed": explained.summary.k});
    if seed.is_none() {
        let step = 10;
        let a_traj: Vec<Vec<f64>> = rec.positions.iter().step_by(step).cloned().collect();
        let b_traj: Vec<Vec<f64>> = (0..demo.len()).step_by(step).map(|t| demo.position(t).to_vec()).collect();
        let (dtw, rmse) = ex::dtw(&a_traj, &b_traj);
        report["fidelity"] = serde_json::json!({"dtw_mean_rad": dtw, "joint_rmse_rad": rmse, "demo_program": record.program_text, "executed_program": explained.program_text});
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    let show = |v: &[usize]| v.iter().map(|&o| if o == usize::MAX { "-".to_string() } else { o.to_string() }).collect::<Vec<_>>().join(",");
    println!(
        "executed run {}'s program ({} instructions, {} grounding) on {}: {}/{} moves reached the intended object (goal error median {:.2} cm, worst {:.2} cm; reach error median {:.2} cm, worst {:.2} cm): {}; {} samples in {exec_s:.2} s, {total_s:.2} s with the explanation\n  visited  {}\n  intended {}",
        record.id,
        trace.len(),
        want.name(),
        seed.map_or("the demo's scene".to_string(), |s| format!("rearranged scene {s}")),
        outcome.moves_right(),
        trace.len(),
        100.0 * ex::Tally::median_worst(&outcome.goal_errors_m).0,
        100.0 * ex::Tally::median_worst(&outcome.goal_errors_m).1,
        100.0 * ex::Tally::median_worst(&outcome.reach_errors_m).0,
        100.0 * ex::Tally::median_worst(&outcome.reach_errors_m).1,
        if outcome.success { "success" } else { "FAILED" },
        outcome.samples,
        show(&outcome.visited),
        show(&outcome.intended)
    );
    println!(
        "explaining the execution: K = {} (demo {}), {}",
        explained.summary.k,
        goals.len(),
        if same { "the same program (trace equal up to relabelling)".to_string() } else { format!("a different program: {}", explained.program_text) }
    );
    if let Some(f) = report.get("fidelity") {
        println!("fidelity to the demonstration: DTW {:.4} rad mean, joint RMSE {:.4} rad along the DTW path", f["dtw_mean_rad"].as_f64().unwrap_or(f64::NAN), f["joint_rmse_rad"].as_f64().unwrap_or(f64::NAN));
    }
    if a.out.is_some() {
        println!("wrote {}; explained as session {} ({})", path.display(), explained.id, saved.display());
    }
    Ok(())
}

/// A scratch folder for executions that are explained and then dropped.
fn tempfile_dir() -> Result<PathBuf> {
    let d = std::env::temp_dir().join(format!("funnel-execute-{}", std::process::id()));
    std::fs::create_dir_all(&d).with_context(|| format!("cannot create {}", d.display()))?;
    Ok(d)
}

fn sessions(a: SessionsArgs) -> Result<()> {
    let action = a.action.unwrap_or(SessionsAction::List { filter: RunFilterArgs::default(), store: a.store.clone(), json: false });
    match action {
        SessionsAction::List { filter, store, json } => {
            let store = pick_store(&a.store, &store);
            let listing = store.list()?;
            report_problems(&listing);
            let f = filter.filter();
            let runs: Vec<_> = listing.runs.iter().filter(|r| f.matches(r)).collect();
            if json {
                println!("{}", serde_json::to_string(&runs)?);
                return Ok(());
            }
            if runs.is_empty() {
                println!("no runs in {}{}", store.root().display(), if listing.runs.is_empty() { "" } else { " match the filters" });
                return Ok(());
            }
            println!("{:<28} {:<12} {:>5} {:>5} {:>8} {:>3} {:>6} {:>6}  {:<24} log", "run", "prior", "N", "seed", "N_eff", "K", "F1", "time s", "tags");
            for r in &runs {
                println!(
                    "{:<28} {:<12} {:>5} {:>5} {:>8.2} {:>3} {:>6} {:>6.2}  {:<24} {}",
                    r.id,
                    r.spec.prior,
                    r.spec.particles,
                    r.spec.seed,
                    r.summary.n_eff.mean,
                    r.summary.k,
                    r.score.as_ref().map_or("-".into(), |s| format!("{:.3}", s.f1)),
                    r.runtime_s(),
                    r.tags.join(","),
                    r.spec.log
                );
            }
            println!("{} of {} runs in {}", runs.len(), listing.runs.len(), store.root().display());
            Ok(())
        }
        SessionsAction::Show { run, store, json } => {
            let store = pick_store(&a.store, &store);
            let record = store.load(&store.resolve(&run)?)?;
            if json {
                println!("{}", serde_json::to_string(&record)?);
            } else {
                print_record(&record);
                println!("config:\n{}", record.spec.config_toml.trim_end());
                println!("stored in {} ({} bytes)", store.session_dir(&record.id).display(), store.size_of(&record.id));
            }
            Ok(())
        }
        SessionsAction::Rm { runs, store } => {
            let store = pick_store(&a.store, &store);
            let ids = runs.iter().map(|r| store.resolve(r)).collect::<Result<Vec<_>>>()?;
            for id in ids {
                store.remove(&id)?;
                println!("removed {id}");
            }
            Ok(())
        }
        SessionsAction::Clean { store } => {
            let store = pick_store(&a.store, &store);
            let n = store.clean(std::time::Duration::from_secs(600))?;
            println!("removed {n} unfinished save(s) from {}", store.root().display());
            Ok(())
        }
    }
}

/// `--sessions` may come before or after the action's name.
fn pick_store(outer: &StoreArgs, inner: &StoreArgs) -> funnel::session::Store {
    if inner.sessions.is_some() { inner.store() } else { outer.store() }
}

fn report_problems(listing: &funnel::session::Listing) {
    for p in &listing.problems {
        eprintln!("warning: skipped {}: {}", p.path, p.error);
    }
    if listing.unfinished > 0 {
        eprintln!(
            "note: {} save(s) in progress or left unfinished by interrupted runs are not listed (`funnel sessions clean` removes old ones)",
            listing.unfinished
        );
    }
}

fn compare(a: CompareArgs) -> Result<()> {
    use funnel::session::compare::{self as cmp, By};
    let by: Vec<By> = a.by.split(',').map(|b| b.trim().parse::<By>()).collect::<Result<_, String>>().map_err(|e| anyhow::anyhow!("--by: {e}"))?;
    let store = a.store.store();
    let listing = store.list()?;
    report_problems(&listing);
    let f = a.filter.filter();
    let runs: Vec<_> = if a.runs.is_empty() || a.all {
        listing.runs.into_iter().filter(|r| f.matches(r)).collect()
    } else {
        let ids = a.runs.iter().map(|r| store.resolve(r)).collect::<Result<Vec<_>>>()?;
        listing.runs.into_iter().filter(|r| ids.contains(&r.id)).collect()
    };
    if runs.is_empty() {
        anyhow::bail!("no stored runs in {} match", store.root().display());
    }
    let c = cmp::compare(&runs, &by)?;
    match a.format {
        TableFormat::Table => print!("{}", cmp::to_table(&c)),
        TableFormat::Markdown => print!("{}", cmp::to_markdown(&c)),
        TableFormat::Csv => print!("{}", cmp::to_csv(&c)),
        TableFormat::Json => println!("{}", serde_json::to_string_pretty(&c)?),
    }
    Ok(())
}

fn sweep(a: SweepArgs) -> Result<()> {
    use funnel::session::sweep;
    let cfg = a.settings.config()?;
    let logs = funnel::pipeline::suite::collect_logs(&a.logs)?;
    let priors = a.priors.split(',').map(|p| a.source.prior(p.trim())).collect::<Result<Vec<_>>>().context("--priors")?;
    let seeds = sweep::parse_seeds(&a.seeds).map_err(|e| anyhow::anyhow!("--seeds: {e}"))?;
    let shard = match &a.shard {
        Some(s) => s.parse().map_err(|e: String| anyhow::anyhow!("--shard: {e}"))?,
        None => sweep::Shard::default(),
    };
    let mut load = a.load.options()?;
    load.skip_images = priors.iter().all(|p| *p == funnel::pipeline::PriorSpec::Baseline);
    let mut tags = a.tag.clone();
    if !tags.iter().any(|t| t == "sweep") {
        tags.push("sweep".into());
    }
    let spec = sweep::SweepSpec { logs, priors, seeds, config: cfg, tolerance: a.settings.tolerance, load, tags, shard };
    let jobs = a.jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let store = a.store.store();
    let tty = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let started = std::time::Instant::now();
    let report = sweep::run(&store, &spec, jobs, |p| {
        let todo = p.total - p.already;
        let finished = p.done + p.failed;
        let rate = finished as f64 / started.elapsed().as_secs_f64().max(1e-9);
        let eta = if finished > 0 { format!(", about {:.0} s left", (todo - finished) as f64 / rate) } else { String::new() };
        let line = format!(
            "{}/{} runs{}{}, {:.2} runs/s{eta}",
            finished,
            todo,
            if p.already > 0 { format!(" ({} already stored)", p.already) } else { String::new() },
            if p.failed > 0 { format!(", {} failed", p.failed) } else { String::new() },
            rate
        );
        if tty {
            let width = 24;
            let filled = (width * finished).checked_div(todo).unwrap_or(width);
            eprint!("\r\x1b[2K[{}{}] {line}", "#".repeat(filled), ".".repeat(width - filled));
            if finished == todo {
                eprintln!();
            }
        } else if finished == todo || (todo >= 10 && finished % (todo / 10).max(1) == 0 && finished > 0) {
            eprintln!("sweep: {line}");
        }
    })?;
    for f in &report.failures {
        eprintln!("failed: {}: {}", f.path, f.error);
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "sweep: {} runs planned{}, {} already stored, {} run and saved to {} in {:.1} s ({:.2} runs/s), {} failed",
            report.planned,
            if shard.count > 1 { format!(" in shard {}/{}", shard.index, shard.count) } else { String::new() },
            report.already_done,
            report.ran,
            store.root().display(),
            report.seconds,
            report.ran as f64 / report.seconds.max(1e-9),
            report.failures.len()
        );
    }
    if !report.failures.is_empty() {
        anyhow::bail!("{} of {} runs failed", report.failures.len(), report.planned - report.already_done);
    }
    Ok(())
}

fn export(a: ExportArgs) -> Result<()> {
    use funnel::session::export::{self, Format, What};
    let what: What = a.what.parse().map_err(|e: String| anyhow::anyhow!("--what: {e}"))?;
    let format: Format = a.format.parse().map_err(|e: String| anyhow::anyhow!("--format: {e}"))?;
    let store = a.store.store();
    let record = store.load(&store.resolve(&a.run)?)?;
    export::write(&record, what, format, &a.out)?;
    if a.out != std::path::Path::new("-") {
        eprintln!("wrote {}", a.out.display());
    }
    Ok(())
}

fn lgs(path: PathBuf, form: String, max_k: usize, tolerance: usize, load: LoadArgs, json: bool, plot: Option<(PathBuf, Option<String>, StoreArgs)>) -> Result<()> {
    use funnel::baselines::lgs;
    let form: lgs::Form = form.parse().map_err(|e: String| anyhow::anyhow!("--form: {e}"))?;
    if max_k == 0 {
        anyhow::bail!("--max-k must be at least 1");
    }
    let mut opts = load.options()?;
    opts.skip_images = true;
    let demo = log::load_demo(&path, &opts)?;
    let fit = lgs::fit(&demo, form, max_k)?;
    // The same boundary score as Funnel's runs, with each run of one model as a symbol.
    let mut trace: Vec<usize> = Vec::new();
    for &l in &fit.labels {
        if trace.last() != Some(&l) {
            trace.push(l);
        }
    }
    let score = demo.truth.as_ref().map(|t| funnel::eval::score(t, &trace, &fit.boundaries, tolerance));
    if let Some((out, run, store)) = plot {
        use funnel::baselines::timeline::{segments_of, timeline_svg, Row};
        // Funnel's controllers: a stored run, or a fresh one with the defaults.
        let (funnel_segments, k) = match run {
            Some(r) => {
                let st = store.store();
                let rec = st.load(&st.resolve(&r)?)?;
                (rec.trace.iter().map(|t| (t.start, t.symbol)).collect::<Vec<_>>(), rec.summary.k)
            }
            None => {
                let cfg = funnel::inference::Config::default();
                let res = funnel::pipeline::run_with(std::sync::Arc::new(demo.clone()), &funnel::pipeline::PriorSpec::Baseline, &cfg, 0, tolerance, |_, _| {})?;
                let starts = std::iter::once(0).chain(res.symbols.boundaries.iter().copied());
                (starts.zip(res.symbols.trace.iter().copied()).collect(), res.symbols.clustering.k)
            }
        };
        let mut rows = Vec::new();
        if let Some(t) = &demo.truth {
            rows.push(Row { name: "ground truth".into(), segments: segments_of(&t.iter().map(|s| s.object).collect::<Vec<_>>(), 0) });
        }
        rows.push(Row { name: format!("Funnel (K = {k})"), segments: funnel_segments });
        rows.push(Row { name: format!("LGS {form:?} (K = {})", fit.k), segments: segments_of(&fit.labels, fit.first) });
        std::fs::write(&out, timeline_svg(&format!("{}: segmentations", path.display()), &demo.times, &rows)).with_context(|| format!("cannot write {}", out.display()))?;
        eprintln!("wrote {}", out.display());
    }
    if json {
        println!("{}", serde_json::to_string(&serde_json::json!({"fit": fit, "score": score}))?);
        return Ok(());
    }
    println!("{}: {} samples; linear-Gaussian models ({:?} form), K by BIC", path.display(), demo.len(), form);
    println!("BIC for K = 1..{}: {}", fit.bic.len(), fit.bic.iter().map(|b| format!("{b:.0}")).collect::<Vec<_>>().join(" "));
    println!("models chosen: {}; segments: {}", fit.k, fit.boundaries.len() + 1);
    if let Some(s) = score {
        println!(
            "score vs ground truth: boundary P {:.3} R {:.3} F1 {:.3}; models {} (true controllers {})",
            s.precision, s.recall, s.f1, s.found_controllers, s.true_controllers
        );
    }
    Ok(())
}

fn train(a: TrainArgs) -> Result<()> {
    use funnel::attribution as attr;
    let mut pairs = Vec::new();
    let mut logs = Vec::new();
    let mut joints: Option<Vec<String>> = None;
    for path in &a.logs {
        let demo = log::load_demo(path, &a.load.options()?)?;
        if demo.images.is_empty() {
            anyhow::bail!("{}: no camera images to train on", path.display());
        }
        match &joints {
            Some(j) if *j != demo.joint_names => anyhow::bail!("{}: models joints {:?}, the first log {:?}", path.display(), demo.joint_names, j),
            _ => joints = Some(demo.joint_names.clone()),
        }
        let p = attr::training_pairs(&demo)?;
        eprintln!("{}: {} image/velocity pairs", path.display(), p.len());
        pairs.extend(p);
        logs.push((path.display().to_string(), log::mcap_scan::content_hash(path)?));
    }
    let cfg = attr::TrainConfig { epochs: a.epochs, learning_rate: a.learning_rate, seed: a.seed, ..Default::default() };
    if !(cfg.learning_rate > 0.0 && cfg.learning_rate.is_finite()) || cfg.epochs == 0 {
        anyhow::bail!("--learning-rate must be positive and --epochs at least 1");
    }
    let tty = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let (model, report) = attr::train(&pairs, joints.unwrap_or_default(), logs, &cfg, |epoch, total, loss| {
        let bar = "#".repeat(20 * epoch / total) + &".".repeat(20 - 20 * epoch / total);
        if tty {
            eprintln!("[{bar}] epoch {epoch}/{total}: loss {loss:.4}");
        } else {
            eprintln!("epoch {epoch}/{total}: loss {loss:.4}");
        }
    })?;
    model.save(&a.out)?;
    let (w, m) = attr::Model::files(&a.out);
    println!(
        "trained on {} pairs in {:.1} s, final loss {:.4}; wrote {} and {}",
        pairs.len(),
        report.seconds,
        model.meta.final_loss,
        w.display(),
        m.display()
    );
    Ok(())
}

fn saliency(a: SaliencyArgs) -> Result<()> {
    use funnel::attribution as attr;
    let demo = log::load_demo(&a.log, &a.load.options()?)?;
    let path = a.model.clone().unwrap_or_else(attr::bundled_model_path);
    let model = attr::Model::load(&path).with_context(|| format!("loading the model {}", path.display()))?;
    let t0 = std::time::Instant::now();
    let tty = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let maps = model.saliency_of(&demo, |done, total| {
        if tty && (done % 50 == 0 || done == total) {
            eprint!("\r\x1b[2Ksaliency: {done}/{total} frames");
            if done == total {
                eprintln!();
            }
        }
    })?;
    let per = t0.elapsed().as_secs_f64() * 1e3 / maps.maps.len().max(1) as f64;
    let frame_id = demo.camera.as_ref().map(|c| c.frame_id.clone()).unwrap_or_default();
    attr::write_saliency(&a.out, &maps, &frame_id)?;
    println!("wrote {} saliency maps ({}x{}) to {} ({per:.1} ms a frame)", maps.maps.len(), maps.width, maps.height, a.out.display());
    if let Some(focus) = attr::object_focus(&demo, &maps) {
        println!("saliency on the scene's objects: {focus:.2}x their share of the image");
    }
    Ok(())
}

fn evaluate(a: EvalArgs) -> Result<()> {
    use funnel::pipeline::suite;
    let logs = suite::collect_logs(&a.logs)?;
    let inputs = a.method.inputs()?;
    let mut load = a.load.options()?;
    load.skip_images = inputs.prior == funnel::pipeline::PriorSpec::Baseline;
    let spec = suite::EvalSpec { inputs, load };
    // The suite's runs are sessions, tagged with its name.
    let suite_name = a.suite.clone().unwrap_or_else(|| {
        let p = &a.logs[0];
        let named = if p.is_dir() { Some(p.as_path()) } else { p.parent() };
        named.and_then(|d| d.file_name()).map_or("-".into(), |n| n.to_string_lossy().into_owned())
    });
    let store = (!a.no_save).then(|| a.store.store());
    let tags = vec!["eval".to_string(), format!("suite:{suite_name}")];
    let jobs = a.jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let show = !a.json && std::io::IsTerminal::is_terminal(&std::io::stderr());
    let report = suite::evaluate(
        &logs,
        &spec,
        jobs,
        |done, total, log| {
            if show {
                eprint!("\r\x1b[2K[{done}/{total}] {}", log.display());
                if done == total {
                    eprintln!();
                }
            }
        },
        |mut record| {
            let Some(store) = &store else { return Ok(None) };
            record.tags = tags.clone();
            store.save(&record)?;
            Ok(Some(record.id))
        },
    )?;
    if let Some(store) = &store {
        eprintln!("saved {} runs to {} (tag suite:{suite_name})", report.rows.len(), store.root().display());
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    println!("prior {}, N = {}, seed {}, boundary tolerance {} samples", report.prior, report.particles, report.seed, spec.inputs.tolerance);
    println!("{:<40} {:>10} {:>6} {:>5} {:>6} {:>6} {:>5} {:>5} {:>8} {:>7}", "log", "shape", "Hz", "noise", "F1", "K/true", "edit", "exact", "Neff", "time s");
    for r in &report.rows {
        let name = std::path::Path::new(&r.log).file_name().map_or(r.log.clone(), |f| f.to_string_lossy().into_owned());
        println!(
            "{:<40} {:>10} {:>6.0} {:>5} {:>6.3} {:>6} {:>5} {:>5} {:>8} {:>7.2}",
            name,
            r.shape,
            r.rate_hz,
            r.noise.map_or("-".into(), |x| format!("{x:.1}")),
            r.f1,
            format!("{}/{}", r.k_found, r.k_true),
            r.edit_distance,
            if r.exact { "yes" } else { "no" },
            if r.n_eff_mean.is_finite() { format!("{:.0}/{:.1}", r.n_eff_mean, r.n_eff_min) } else { "-".into() },
            r.time_s
        );
        for w in &r.warnings {
            println!("    warning: {w}");
        }
    }
    for f in &report.skipped {
        eprintln!("skipped {}: {}", f.log, f.error);
    }
    println!("\n{:<18} {:>5} {:>12} {:>8} {:>8} {:>7} {:>8}", "group", "demos", "exact", "F1 mean", "F1 min", "K right", "time s");
    let line = |g: &suite::Aggregate| {
        println!(
            "{:<18} {:>5} {:>12} {:>8.3} {:>8.3} {:>7} {:>8.2}",
            g.group,
            g.demos,
            format!("{} ({:.0}%)", g.exact, 100.0 * g.exact_rate),
            g.f1_mean,
            g.f1_min,
            g.k_right,
            g.time_mean_s
        )
    };
    line(&report.total);
    for g in report.by_shape.iter().chain(&report.by_rate).chain(&report.by_noise) {
        line(g);
    }
    if !report.skipped.is_empty() && report.rows.is_empty() {
        anyhow::bail!("no log could be evaluated");
    }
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
