use super::args::{LoadArgs, StoreArgs};
use super::print::emit;
use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use std::path::PathBuf;

#[derive(Subcommand)]
pub(crate) enum BaselineMethod {
    /// A mixture of linear-Gaussian models (guided policy search's dynamical primitives),
    /// the number of models chosen by BIC.
    Lgs(LgsArgs),
}

#[derive(Args)]
pub(crate) struct LgsArgs {
    log: PathBuf,
    /// cgmm: the paper's conditional Gaussian mixture over (θ(t−1), u(t−1), θ(t)), each
    /// component a linear model θ(t) = A θ(t−1) + B u(t−1) + c; next-state: that linear
    /// model fitted as a mixture of regressions (hard EM); velocity: u(t) = A θ(t) + b.
    #[arg(long, value_enum, default_value_t = LgsForm::Cgmm)]
    form: LgsForm,
    /// Largest number of models tried.
    #[arg(long, default_value_t = 20)]
    max_k: usize,
    /// EM runs per number of components, each from its own seeded start (cgmm).
    #[arg(long, default_value_t = 3)]
    restarts: usize,
    /// Seed of the EM starts (cgmm).
    #[arg(long, default_value_t = 0)]
    seed: u64,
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
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub(crate) enum LgsForm {
    Cgmm,
    NextState,
    Velocity,
}

pub(crate) fn lgs(a: LgsArgs) -> Result<()> {
    use crate::baselines::lgs::{self, Form};
    let form = match a.form {
        LgsForm::Cgmm => Form::Cgmm,
        LgsForm::NextState => Form::NextState,
        LgsForm::Velocity => Form::Velocity,
    };
    let mut opts = a.load.options()?;
    opts.skip_images = true;
    let log = crate::pipeline::LoadedLog::read(&a.log, &opts)?;
    let cgmm = crate::baselines::cgmm::CgmmParams {
        restarts: a.restarts,
        seed: a.seed,
        ..Default::default()
    };
    let report = lgs::evaluate(&log.demo, form, a.max_k, &cgmm, a.tolerance)?;
    if let Some(out) = &a.plot {
        // Funnel's controllers: a stored run, or a fresh run with the defaults.
        let record = match &a.run {
            Some(r) => a.store.store().load(&a.store.store().resolve(r)?)?,
            None => {
                let inputs = crate::pipeline::RunInputs::new(
                    crate::pipeline::PriorSpec::Baseline,
                    Default::default(),
                    0,
                    a.tolerance,
                )?;
                crate::pipeline::Job::new(log.clone(), inputs).explain(|_| {})?
            }
        };
        let funnel = record.trace.iter().map(|t| (t.start, t.symbol)).collect();
        let svg = crate::baselines::timeline::comparison_svg(
            &log.demo,
            funnel,
            record.summary.k,
            &report.fit,
        );
        std::fs::write(out, svg).with_context(|| format!("cannot write {}", out.display()))?;
        eprintln!("wrote {}", out.display());
    }
    emit(&report, a.json, |r| r.to_text(&a.log))
}
