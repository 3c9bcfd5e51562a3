use super::*;
use crate::log::{self};
use anyhow::{Context, Result};
use clap::Args;
use std::path::PathBuf;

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
    let set = attr::TrainingSet::collect(&a.logs, &a.load.options()?, |path, n| {
        eprintln!("{}: {n} image/velocity pairs", path.display())
    })?;
    let pairs = set.pairs.len();
    let cfg = attr::TrainConfig {
        epochs: a.epochs,
        learning_rate: a.learning_rate,
        seed: a.seed,
        ..Default::default()
    };
    let bar = Progress::bar("epoch", a.epochs as u64);
    let (model, report) = set.train(&cfg, |epoch, total, loss| {
        bar.note(
            epoch as u64,
            &format!("epoch {epoch}/{total}: loss {loss:.4}"),
        )
    })?;
    bar.finish();
    model.save(&a.out)?;
    let (w, m) = attr::Model::files(&a.out);
    println!(
        "trained on {pairs} pairs in {:.1} s, final loss {:.4}; wrote {} and {}",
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
    let bar = Progress::bar("saliency", demo.images.len() as u64);
    let maps = model.saliency_of(&demo, counter(&bar))?;
    bar.finish();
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
    if let Some(budgets) = attr::saliency_budgets(&demo, &maps) {
        println!(
            "where each frame's saliency goes, over {} frames (median [quartiles]):",
            budgets.len()
        );
        let spread = |f: &dyn Fn(&attr::SaliencyBudget) -> f64| {
            let mut v: Vec<f64> = budgets.iter().map(f).collect();
            v.sort_by(|a, b| a.total_cmp(b));
            let q = |x: f64| crate::scoring::quantile(&v, x) * 100.0;
            format!("{:.1}% [{:.1} to {:.1}]", q(0.5), q(0.25), q(0.75))
        };
        println!(
            "  on the objects {} (they cover {})",
            spread(&|b| b.objects),
            spread(&|b| b.objects_area)
        );
        println!(
            "  on the arm     {} (it covers {}; its pixels from forward kinematics and the camera)",
            spread(&|b| b.arm),
            spread(&|b| b.arm_area)
        );
        println!("  elsewhere      {}", spread(&|b| b.rest));
    }
    Ok(())
}
