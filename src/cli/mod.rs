//! The command-line layer: arguments to typed engine values, calls into the library,
//! printing. No pipeline logic here.

mod args;
mod baseline;
mod dataset;
mod eval;
mod execute;
mod follow;
mod ground;
mod induce;
mod info;
mod print;
mod progress;
mod run;
mod sessions;
mod simulate;
mod sweep;
mod train;
mod tui;

use anyhow::Result;
use args::{bundled_demo, LoadArgs};
use baseline::{lgs, BaselineMethod};
use clap::{Parser, Subcommand};
use dataset::{dataset, DatasetArgs};
use eval::{evaluate, EvalArgs};
use execute::{execute, ExecuteArgs};
use follow::follow_run;
use ground::{ground, GroundArgs};
use induce::{induce, Format};
use info::info;
use run::{run_pipeline, RunArgs};
use sessions::{compare, export, sessions, CompareArgs, ExportArgs, SessionsArgs};
use simulate::{simulate, simulate_arm, simulate_suite, SimTask};
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use sweep::{sweep, SweepArgs};
use train::{saliency, train, SaliencyArgs, TrainArgs};
use tui::{tui, TuiArgs};

#[derive(Parser)]
#[command(
    name = "funnel",
    version,
    about = "Explain a robot demonstration as an interpretable program"
)]
pub(crate) struct Cli {
    /// With no command: the workbench on the bundled demo (`funnel tui`).
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
pub(crate) enum Command {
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
    /// Explain every episode of a LeRobot dataset (in parallel, each run stored; a second
    /// call explains only what is missing or changed), then read them together: one
    /// symbol table, the task's program and each episode's distance from it (ranked, with
    /// the reason), and idle spans as frame ranges.
    Dataset(DatasetArgs),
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
    Completions { shell: clap_complete::Shell },
}

pub fn run() -> ExitCode {
    let cli = Cli::parse();
    match dispatch(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let message = format!("{e:#}");
            let _ = writeln!(std::io::stderr(), "error: {message}");
            if let Some(hint) = flag_hint(&e) {
                let _ = writeln!(std::io::stderr(), "hint: {hint}");
            }
            ExitCode::from(1)
        }
    }
}

/// The library's errors carry what mends them ([`crate::mend`], and the typed errors of
/// settings, topics and memory); on the command line those are flags.
fn flag_hint(e: &anyhow::Error) -> Option<String> {
    use crate::mend::{Knob, LoadOption};
    let mut flags: Vec<String> = Vec::new();
    let mut add = |f: String| {
        if !flags.contains(&f) {
            flags.push(f);
        }
    };
    for knob in crate::mend::knobs_of(e) {
        add(match knob {
            Knob::Load(o) => match o {
                LoadOption::Chain => "--chain BASE:TIP",
                LoadOption::Urdf => "--urdf FILE",
                LoadOption::Robot => "--robot NAME",
                LoadOption::Joints => "--joints NAMES",
                LoadOption::Episode => "--episode N",
                LoadOption::Units => "--units radians|degrees|normalised",
                LoadOption::CameraPose => "--camera-pose x,y,z,qx,qy,qz,qw",
                LoadOption::CameraInfo => "--camera-info FILE.yaml",
                LoadOption::Topics => "--topic ROLE=TOPIC",
                LoadOption::JointTopics => "--topic joints=TOPIC",
                LoadOption::Window => "--from SECONDS / --to SECONDS",
            }
            .into(),
            Knob::Setting(None) => "--set KEY=VALUE".into(),
            Knob::Setting(Some(key)) => setting_flag(&key),
            // `funnel simulate` puts the simulator option's flag before its message.
            Knob::Sim(_) => continue,
            Knob::Prior => "--prior baseline".into(),
            Knob::GroundingMethod => "--method paper".into(),
        });
    }
    for cause in e.chain() {
        if let Some(c) = cause.downcast_ref::<crate::inference::ConfigError>() {
            add(setting_flag(&c.key));
        }
        if let Some(m) = cause.downcast_ref::<crate::pipeline::MemoryError>() {
            add(match m.fits {
                Some(n) => format!("--particles {n} (or --memory-limit SIZE)"),
                None => "--memory-limit SIZE".into(),
            });
        }
        if let Some(l) = cause.downcast_ref::<crate::log::LogError>() {
            use crate::log::LogError as E;
            if matches!(
                l,
                E::BadOverride { .. } | E::UnknownRole { .. } | E::NoSuchTopic { .. }
            ) {
                add("--topic ROLE=TOPIC".into());
            }
        }
    }
    (!flags.is_empty()).then(|| format!("on the command line: {}", flags.join(", ")))
}

/// The flag that sets a setting: its own where it has one, else `--set`.
fn setting_flag(key: &str) -> String {
    match key {
        "particles" => "--particles N".into(),
        "segments.segmenter" => "--segmenter filter|changepoint|rests".into(),
        other => format!("--set {other}=VALUE (or --config FILE)"),
    }
}

pub(crate) fn dispatch(cli: Cli) -> Result<()> {
    let Some(command) = cli.command else {
        if !std::io::IsTerminal::is_terminal(&std::io::stdout())
            || !std::io::IsTerminal::is_terminal(&std::io::stdin())
        {
            anyhow::bail!(
                "`funnel` with no command opens the workbench, which needs a terminal. Without one, run \
                 `funnel run {}` (or `funnel --help` for every command)",
                bundled_demo().display()
            );
        }
        // The workbench's own defaults, as clap gives them to `funnel tui`.
        #[derive(Parser)]
        struct Defaults {
            #[command(flatten)]
            tui: TuiArgs,
        }
        return tui(Defaults::try_parse_from(["funnel"])?.tui);
    };
    match command {
        Command::Tui(a) => tui(a),
        Command::Simulate {
            task: SimTask::Inspection(a),
        } => simulate(a.options()?, &a.sim),
        Command::Simulate {
            task: SimTask::Tower(a),
        } => simulate(a.options()?, &a.sim),
        Command::Simulate {
            task: SimTask::Suite(a),
        } => simulate_suite(a),
        Command::Simulate {
            task: SimTask::Arm(a),
        } => simulate_arm(&a),
        Command::Info { log, load, json } => info(log, load, json),
        Command::Run(a) if a.follow => follow_run(a),
        Command::Run(a) => run_pipeline(a),
        Command::Eval(a) => evaluate(a),
        Command::Dataset(a) => dataset(a),
        Command::Train(a) => train(a),
        Command::Baseline {
            method: BaselineMethod::Lgs(a),
        } => lgs(a),
        Command::Saliency(a) => saliency(a),
        Command::Induce { input, format } => induce(&input, format),
        Command::Sessions(a) => sessions(a),
        Command::Compare(a) => compare(a),
        Command::Sweep(a) => sweep(a),
        Command::Ground(a) => ground(a),
        Command::Execute(a) => execute(a),
        Command::Export(a) => export(a),
        Command::Completions { shell } => {
            clap_complete::generate(
                shell,
                &mut <Cli as clap::CommandFactory>::command(),
                "funnel",
                &mut std::io::stdout(),
            );
            Ok(())
        }
        Command::Config => {
            print!(
                "{}",
                toml::to_string_pretty(&crate::inference::Config::default())?
            );
            Ok(())
        }
    }
}
