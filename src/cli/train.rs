use super::args::{LoadArgs, SaliencyMethodArg};
use super::progress::{counter, Progress};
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
    /// Paint the arm out of every training image (its pixels from forward kinematics
    /// through the camera), so the network learns the arm from the joint state and can
    /// learn from the image only where the objects are; its saliency maps paint it out
    /// the same way.
    #[arg(long)]
    pub(crate) erase_arm: bool,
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
    /// How maps are made: robust (integrated gradients from a median-filtered image, the arm's
    /// own pixels left out) or paper (gradient times input over the whole image).
    #[arg(long, value_enum, default_value_t = SaliencyMethodArg::Robust)]
    pub(crate) method: SaliencyMethodArg,
    /// Robust maps: points along the path from the median-filtered image.
    #[arg(long)]
    pub(crate) steps: Option<usize>,
    /// Robust maps: the radius of the median filter's window, in the network's input
    /// pixels.
    #[arg(long)]
    pub(crate) median_radius: Option<usize>,
    /// Keep the arm's own pixels in the map.
    #[arg(long)]
    pub(crate) keep_arm: bool,
    /// Print where the saliency goes as JSON.
    #[arg(long)]
    pub(crate) json: bool,
    #[command(flatten)]
    pub(crate) load: LoadArgs,
}

impl SaliencyArgs {
    fn params(&self) -> Result<crate::attribution::SaliencyParams> {
        use crate::attribution::SaliencyMethod;
        let mut p = self.method.params();
        if let SaliencyMethod::IntegratedGradients {
            steps,
            median_radius,
        } = &mut p.method
        {
            *steps = self.steps.unwrap_or(*steps);
            *median_radius = self.median_radius.unwrap_or(*median_radius);
        } else if self.steps.is_some() || self.median_radius.is_some() {
            anyhow::bail!(
                "--steps and --median-radius shape robust maps; --method paper has neither"
            );
        }
        if self.keep_arm {
            p.leave_out_arm = false;
        }
        p.check()
    }
}

pub(crate) fn train(a: TrainArgs) -> Result<()> {
    use crate::attribution as attr;
    let set = attr::TrainingSet::collect(&a.logs, &a.load.options()?, a.erase_arm, |path, n| {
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
    let params = a.params()?;
    let t0 = std::time::Instant::now();
    let bar = Progress::bar("saliency", demo.images.len() as u64);
    let maps = model.saliency_of(&demo, &params, counter(&bar))?;
    bar.finish();
    let per = t0.elapsed().as_secs_f64() * 1e3 / maps.maps.len().max(1) as f64;
    let frame_id = demo
        .camera
        .as_ref()
        .map(|c| c.frame_id.clone())
        .unwrap_or_default();
    attr::write_saliency(&a.out, &maps, &frame_id)?;
    let focus = attr::object_focus(&demo, &maps);
    let budgets = attr::saliency_budgets(&demo, &maps);
    let spread = |f: &dyn Fn(&attr::SaliencyBudget) -> f64| {
        let mut v: Vec<f64> = budgets
            .iter()
            .flatten()
            .map(f)
            .filter(|x| !x.is_nan())
            .collect();
        v.sort_by(|a, b| a.total_cmp(b));
        let q = |x: f64| crate::scoring::quantile(&v, x);
        serde_json::json!({"median": q(0.5), "q25": q(0.25), "q75": q(0.75), "min": q(0.0), "max": q(1.0)})
    };
    if a.json {
        let out = serde_json::json!({
            "maps": maps.maps.len(),
            "width": maps.width,
            "height": maps.height,
            "out": a.out.display().to_string(),
            "method": params.to_string(),
            "ms_per_frame": per,
            "object_focus": focus,
            "budget": budgets.as_ref().map(|_| serde_json::json!({
                "objects": spread(&|b| b.objects),
                "arm": spread(&|b| b.arm),
                "rest": spread(&|b| b.rest),
                "objects_area": spread(&|b| b.objects_area),
                "arm_area": spread(&|b| b.arm_area),
                "goal_object": spread(&|b| b.goal_object.unwrap_or(f64::NAN)),
                "frames_objects_at_least_half": budgets.iter().flatten().filter(|b| b.objects >= 0.5).count(),
            })),
            "frames": budgets,
        });
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    println!(
        "wrote {} saliency maps ({}x{}) to {} ({per:.1} ms a frame; {params})",
        maps.maps.len(),
        maps.width,
        maps.height,
        a.out.display()
    );
    if let Some(focus) = focus {
        println!("saliency on the scene's objects: {focus:.2}x their share of the image");
    }
    if let Some(budgets) = &budgets {
        let pct = |v: serde_json::Value| {
            let g = |k: &str| v[k].as_f64().unwrap_or(f64::NAN) * 100.0;
            format!("{:.1}% [{:.1} to {:.1}]", g("median"), g("q25"), g("q75"))
        };
        println!(
            "where each frame's saliency goes, over {} frames (median [quartiles]):",
            budgets.len()
        );
        println!(
            "  on the objects {} (they cover {}); at least half on them in {} of {} frames",
            pct(spread(&|b| b.objects)),
            pct(spread(&|b| b.objects_area)),
            budgets.iter().filter(|b| b.objects >= 0.5).count(),
            budgets.len()
        );
        println!(
            "  on the arm     {} (it covers {}; its pixels from forward kinematics and the camera)",
            pct(spread(&|b| b.arm)),
            pct(spread(&|b| b.arm_area))
        );
        println!("  elsewhere      {}", pct(spread(&|b| b.rest)));
        let heading = budgets.iter().filter(|b| b.goal_object.is_some()).count();
        if heading > 0 {
            println!(
                "  on the object the arm is heading to (ground truth) {}, over {heading} frames",
                pct(spread(&|b| b.goal_object.unwrap_or(f64::NAN)))
            );
        }
    }
    Ok(())
}
