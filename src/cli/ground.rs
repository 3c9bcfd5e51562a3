#![allow(unused_imports)]
use super::*;
use crate::log::{self, LoadOptions, TopicOverrides};
use crate::robot::{ChainSpec, RobotModel};
use crate::sim;
use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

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
    #[arg(long, default_value = "keypoint", value_parser = ["keypoint", "paper", "both"])]
    pub(crate) method: String,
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
    use crate::grounding::{self, execute as ex, keypoint, BoxStats, Method, Recipe};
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
    let recipe = Recipe {
        per_symbol: a.per_symbol,
        seed: a.seed,
        ..Default::default()
    };
    let mut training = std::collections::BTreeMap::new();
    for (m, base) in [
        (Method::Keypoint, keypoint::training_defaults()),
        (Method::Paper, grounding::training_defaults()),
    ] {
        training.insert(
            m.name(),
            grounding::NetTraining {
                epochs: a.epochs.unwrap_or(base.epochs),
                seed: a.seed,
                ..base
            },
        );
    }
    let tty = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let groundings = if a.test_only {
        grounding::load_groundings(&a.out)?
    } else {
        let g = grounding::ground_methods(
            &demo,
            &record,
            &methods,
            &recipe,
            &training,
            &a.out,
            |line| {
                if tty || !line.starts_with("training images:") || !line.contains('/') {
                    eprintln!("{line}");
                }
            },
        )?;
        eprintln!(
            "trained {} in {:.1} s; wrote {}",
            g.iter()
                .map(|g| format!("{} ({:.1} s)", g.method().name(), g.training_seconds()))
                .collect::<Vec<_>>()
                .join(" and "),
            t0.elapsed().as_secs_f64(),
            a.out.display()
        );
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
                labels.push(if groundings.len() > 1 {
                    format!("s{s} {}", g.method().name())
                } else {
                    format!("symbol {s}")
                });
                boxes.push(BoxStats::of(e));
                fills.push(if g.method() == Method::Keypoint {
                    "#9cf"
                } else {
                    "#fc9"
                });
            }
        }
    }
    let svg = grounding::box_plot_svg_filled(
        &format!(
            "goal projection error on {} rearranged scenes",
            a.test_scenes
        ),
        &labels,
        &boxes,
        &fills,
        "pixels (160x120 image)",
    );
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
    std::fs::write(
        a.out.join("projection-error.json"),
        serde_json::to_string_pretty(&report)?,
    )?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    println!(
        "goal projection error (pixels) on {} rearranged scenes, {}:",
        a.test_scenes,
        a.out.display()
    );
    println!(
        "{:<9} {:<8} {:>7} {:>6} {:>7} {:>6} {:>7} {:>11} {:>7} {:>9}",
        "method", "symbol", "object", "n", "median", "q1", "q3", "whiskers", "max", "not found"
    );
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
        println!(
            "{:<9} {:<8} {:>7} {:>6} {:>7.2} {:>6.2} {:>7.2}   (trained in {:.1} s)",
            g.method().name(),
            "all",
            "-",
            all.n,
            all.median,
            all.q1,
            all.q3,
            g.training_seconds()
        );
    }
    println!("box plot: {}", a.out.join("projection-error.svg").display());
    Ok(())
}

/// The stored run and its demo, checked to be the same bytes.
pub(crate) fn run_and_demo(
    store: &crate::session::Store,
    run: &str,
    load: &LoadArgs,
) -> Result<(
    crate::pipeline::record::RunRecord,
    std::sync::Arc<log::Demo>,
)> {
    let record = store.load(&store.resolve(run)?)?;
    let path = PathBuf::from(&record.spec.log);
    let read = log::load_hashed(&path, &load.options()?)
        .with_context(|| format!("loading the run's log {}", path.display()))?;
    if read.hash != record.spec.log_hash {
        anyhow::bail!(
            "{} has changed since run {} explained it (content hash differs)",
            path.display(),
            record.id
        );
    }
    Ok((record, std::sync::Arc::new(read.demo)))
}

/// The simulator scene a demo was recorded in (the paper's, or its recorded settings).
pub(crate) fn demo_scene(demo: &log::Demo) -> Result<sim::Scene> {
    let Some(scene) = &demo.scene else {
        anyhow::bail!(
            "{} has no /funnel/scene record: execution runs in the simulator's inspection scenes",
            demo.source.display()
        );
    };
    let opts = match scene.get("params") {
        Some(p) => serde_json::from_value(p.clone()).context("the log's scene parameters")?,
        None => sim::InspectionOptions::default(),
    };
    Ok(sim::build_scene(&RobotModel::bundled_pr2_arm(), &opts))
}
