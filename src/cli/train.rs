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
pub(crate) struct TrainArgs {
    /// MCAP files or rosbag2 folders with camera images.
    #[arg(required = true)]
    pub(crate) logs: Vec<PathBuf>,
    /// Model to write: MODEL.safetensors (weights) and MODEL.json (metadata).
    #[arg(long)]
    pub(crate) out: PathBuf,
    #[arg(long, default_value_t = 20)]
    pub(crate) epochs: usize,
    /// Adam learning rate.
    #[arg(long, default_value_t = 1e-3)]
    pub(crate) learning_rate: f64,
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
    #[command(flatten)]
    pub(crate) load: LoadArgs,
}

#[derive(Args)]
pub(crate) struct SaliencyArgs {
    pub(crate) log: PathBuf,
    /// The model (MODEL.json beside MODEL.safetensors); default the bundled one.
    #[arg(long)]
    pub(crate) model: Option<PathBuf>,
    /// Sidecar MCAP file to write.
    #[arg(long)]
    pub(crate) out: PathBuf,
    #[command(flatten)]
    pub(crate) load: LoadArgs,
}

pub(crate) fn train(a: TrainArgs) -> Result<()> {
    use crate::attribution as attr;
    let mut pairs = Vec::new();
    let mut logs = Vec::new();
    let mut joints: Option<Vec<String>> = None;
    for path in &a.logs {
        let demo = log::load_demo(path, &a.load.options()?)?;
        if demo.images.is_empty() {
            anyhow::bail!("{}: no camera images to train on", path.display());
        }
        match &joints {
            Some(j) if *j != demo.joint_names => anyhow::bail!(
                "{}: models joints {:?}, the first log {:?}",
                path.display(),
                demo.joint_names,
                j
            ),
            _ => joints = Some(demo.joint_names.clone()),
        }
        let p = attr::training_pairs(&demo)?;
        eprintln!("{}: {} image/velocity pairs", path.display(), p.len());
        pairs.extend(p);
        logs.push((
            path.display().to_string(),
            log::mcap_scan::content_hash(path)?,
        ));
    }
    let cfg = attr::TrainConfig {
        epochs: a.epochs,
        learning_rate: a.learning_rate,
        seed: a.seed,
        ..Default::default()
    };
    if !(cfg.learning_rate > 0.0 && cfg.learning_rate.is_finite()) || cfg.epochs == 0 {
        anyhow::bail!("--learning-rate must be positive and --epochs at least 1");
    }
    let tty = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let (model, report) = attr::train(
        &pairs,
        joints.unwrap_or_default(),
        logs,
        &cfg,
        |epoch, total, loss| {
            let bar = "#".repeat(20 * epoch / total) + &".".repeat(20 - 20 * epoch / total);
            if tty {
                eprintln!("[{bar}] epoch {epoch}/{total}: loss {loss:.4}");
            } else {
                eprintln!("epoch {epoch}/{total}: loss {loss:.4}");
            }
        },
    )?;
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

pub(crate) fn saliency(a: SaliencyArgs) -> Result<()> {
    use crate::attribution as attr;
    let demo = log::load_demo(&a.log, &a.load.options()?)?;
    let path = a.model.clone().unwrap_or_else(attr::bundled_model_path);
    let model = attr::Model::load(&path)
        .with_context(|| format!("loading the model {}", path.display()))?;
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
    let frame_id = demo
        .camera
        .as_ref()
        .map(|c| c.frame_id.clone())
        .unwrap_or_default();
    attr::write_saliency(&a.out, &maps, &frame_id)?;
    println!(
        "wrote {} saliency maps ({}x{}) to {} ({per:.1} ms a frame)",
        maps.maps.len(),
        maps.width,
        maps.height,
        a.out.display()
    );
    if let Some(focus) = attr::object_focus(&demo, &maps) {
        println!("saliency on the scene's objects: {focus:.2}x their share of the image");
    }
    Ok(())
}
