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

#[derive(Subcommand)]
pub(crate) enum BaselineMethod {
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

pub(crate) fn lgs(
    path: PathBuf,
    form: String,
    max_k: usize,
    tolerance: usize,
    load: LoadArgs,
    json: bool,
    plot: Option<(PathBuf, Option<String>, StoreArgs)>,
) -> Result<()> {
    use crate::baselines::lgs;
    let form: lgs::Form = form
        .parse()
        .map_err(|e: String| anyhow::anyhow!("--form: {e}"))?;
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
    let score = demo
        .truth
        .as_ref()
        .map(|t| crate::eval::score(t, &trace, &fit.boundaries, tolerance));
    if let Some((out, run, store)) = plot {
        use crate::baselines::timeline::{segments_of, timeline_svg, Row};
        // Funnel's controllers: a stored run, or a fresh one with the defaults.
        let (funnel_segments, k) = match run {
            Some(r) => {
                let st = store.store();
                let rec = st.load(&st.resolve(&r)?)?;
                (
                    rec.trace
                        .iter()
                        .map(|t| (t.start, t.symbol))
                        .collect::<Vec<_>>(),
                    rec.summary.k,
                )
            }
            None => {
                let cfg = crate::inference::Config::default();
                let res = crate::pipeline::run_with(
                    std::sync::Arc::new(demo.clone()),
                    &crate::pipeline::PriorSpec::Baseline,
                    &cfg,
                    0,
                    tolerance,
                    |_, _| {},
                )?;
                let starts = std::iter::once(0).chain(res.symbols.boundaries.iter().copied());
                (
                    starts.zip(res.symbols.trace.iter().copied()).collect(),
                    res.symbols.clustering.k,
                )
            }
        };
        let mut rows = Vec::new();
        if let Some(t) = &demo.truth {
            rows.push(Row {
                name: "ground truth".into(),
                segments: segments_of(&t.iter().map(|s| s.object).collect::<Vec<_>>(), 0),
            });
        }
        rows.push(Row {
            name: format!("Funnel (K = {k})"),
            segments: funnel_segments,
        });
        rows.push(Row {
            name: format!("LGS {form:?} (K = {})", fit.k),
            segments: segments_of(&fit.labels, fit.first),
        });
        std::fs::write(
            &out,
            timeline_svg(
                &format!("{}: segmentations", path.display()),
                &demo.times,
                &rows,
            ),
        )
        .with_context(|| format!("cannot write {}", out.display()))?;
        eprintln!("wrote {}", out.display());
    }
    if json {
        println!(
            "{}",
            serde_json::to_string(&serde_json::json!({"fit": fit, "score": score}))?
        );
        return Ok(());
    }
    println!(
        "{}: {} samples; linear-Gaussian models ({:?} form), K by BIC",
        path.display(),
        demo.len(),
        form
    );
    println!(
        "BIC for K = 1..{}: {}",
        fit.bic.len(),
        fit.bic
            .iter()
            .map(|b| format!("{b:.0}"))
            .collect::<Vec<_>>()
            .join(" ")
    );
    println!(
        "models chosen: {}; segments: {}",
        fit.k,
        fit.boundaries.len() + 1
    );
    if let Some(s) = score {
        println!(
            "score vs ground truth: boundary P {:.3} R {:.3} F1 {:.3}; models {} (true controllers {})",
            s.precision, s.recall, s.f1, s.found_controllers, s.true_controllers
        );
    }
    Ok(())
}
