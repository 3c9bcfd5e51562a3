use super::args::{LoadArgs, StoreArgs};
use super::print::emit;
use super::progress::{counter, Progress};
use anyhow::Result;
use clap::Args;
use std::path::PathBuf;

#[derive(Args)]
pub(crate) struct GroundArgs {
    /// Run id (or a unique part of it, or `last`).
    pub(crate) run: String,
    /// Folder for the networks (symbolN.safetensors + symbolN.json, grounding.json).
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// How: `keypoint` (default: a keypoint network finds each object in the full image,
    /// the camera and inverse kinematics turn its pixel into the goal), `paper` (the
    /// paper's regression of the goal from a 64x64 image, a network per symbol), or
    /// `both` (each in its own subfolder, measured side by side).
    #[arg(long, value_enum, default_value_t = GroundMethods::Keypoint)]
    pub(crate) method: GroundMethods,
    /// Training images per symbol (the paper used 3,200 in all; a keypoint image holds
    /// every symbol's object, so it trains on this many images in all).
    #[arg(long, default_value_t = 640)]
    pub(crate) per_symbol: usize,
    /// Training epochs (default: 10 for keypoint, 12 for paper).
    #[arg(long)]
    pub(crate) epochs: Option<usize>,
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
    /// Rearranged test scenes for the projection-error measurement (0: none).
    #[arg(long, default_value_t = 400)]
    pub(crate) test_scenes: usize,
    /// Measure the networks already in --out instead of training them.
    #[arg(long)]
    pub(crate) test_only: bool,
    #[command(flatten)]
    pub(crate) store: StoreArgs,
    #[command(flatten)]
    pub(crate) load: LoadArgs,
    #[arg(long)]
    pub(crate) json: bool,
}

pub(crate) fn ground(a: GroundArgs) -> Result<()> {
    use crate::grounding::{self, study, Method};
    let methods = match a.method {
        GroundMethods::Both => Method::ALL.to_vec(),
        GroundMethods::Keypoint => vec![Method::Keypoint],
        GroundMethods::Paper => vec![Method::Paper],
    };
    let (record, log) = a.store.store().run_and_log(&a.run, &a.load.options()?)?;
    let run = record.symbols_to_ground();
    let t0 = std::time::Instant::now();
    let groundings = if a.test_only {
        grounding::load_groundings(&a.out)?
    } else {
        let plan = study::TrainingPlan {
            methods,
            per_symbol: a.per_symbol,
            epochs: a.epochs,
            seed: a.seed,
        };
        let bar = Progress::bar("training", 0);
        // Counts of images made go beside the bar; everything else is kept as a line.
        let g = plan.train(&log.demo, &run, &a.out, |line| {
            if line.starts_with("training images:") && line.contains('/') {
                bar.set(0, line)
            } else {
                bar.note(0, line)
            }
        })?;
        bar.finish();
        let each: Vec<String> = g
            .iter()
            .map(|g| format!("{} ({:.1} s)", g.method().name(), g.training_seconds()))
            .collect();
        let took = t0.elapsed().as_secs_f64();
        eprintln!(
            "trained {} in {took:.1} s; wrote {}",
            each.join(" and "),
            a.out.display()
        );
        g
    };
    if a.test_scenes == 0 {
        return Ok(());
    }
    let bar = Progress::bar("projection error: scene", a.test_scenes as u64);
    let report = study::measure_projection(
        &log.demo,
        &run,
        &groundings,
        a.per_symbol,
        a.test_scenes,
        &a.out,
        counter(&bar),
    )?;
    bar.finish();
    emit(&report, a.json, |r| r.to_text(&a.out))
}

/// Which groundings `funnel ground` trains.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum GroundMethods {
    Keypoint,
    Paper,
    Both,
}
