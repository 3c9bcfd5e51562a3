//! The whole headless pipeline on a loaded demo: filter, symbols, program, score.

pub mod batch;
pub mod execute;
pub mod follow;
pub mod job;
pub mod memory;
pub mod record;
pub mod stepper;
pub mod suite;

pub use job::{Job, LoadedLog};
pub use memory::{MemoryError, MemoryEstimate, MemoryLimit};
pub use stepper::RunInputs;

use crate::eval::Score;
use crate::inference::{BaselinePrior, Config, DerivedScales, GoalPrior, StepReport};
use crate::log::Demo;
use crate::program::Program;
use crate::symbols::Symbols;
use anyhow::{bail, Context, Result};
use std::sync::Arc;
use std::time::Instant;

/// Summary statistics of N_eff over a run (the paper's Table I).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NeffStats {
    pub mean: f64,
    pub max: f64,
    pub min: f64,
    pub iqr: f64,
}

pub use crate::eval::quantile;

impl NeffStats {
    pub fn of(reports: &[StepReport]) -> Self {
        let mut v: Vec<f64> = reports.iter().map(|r| r.n_eff).collect();
        v.sort_by(|a, b| a.total_cmp(b));
        let q = |f: f64| quantile(&v, f);
        NeffStats {
            // No steps (change-point segmentation): no N_eff, not a mean of zero.
            mean: if v.is_empty() {
                f64::NAN
            } else {
                v.iter().sum::<f64>() / v.len() as f64
            },
            max: v.last().copied().unwrap_or(f64::NAN),
            min: v.first().copied().unwrap_or(f64::NAN),
            iqr: q(0.75) - q(0.25),
        }
    }
}

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Timings {
    /// Building the prior (for attribution, its saliency maps). Runs that share a prepared
    /// prior (a sweep's seeds) each record the time it took once.
    pub prior_s: f64,
    pub filter_s: f64,
    pub symbols_s: f64,
    pub induce_s: f64,
    pub score_s: f64,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct RunResult {
    pub prior: String,
    pub seed: u64,
    pub samples: usize,
    pub particles: usize,
    pub derived: DerivedScales,
    pub n_eff: NeffStats,
    pub symbols: Symbols,
    pub program: Program,
    pub score: Option<Score>,
    pub timings: Timings,
    /// What the user should know about how well the model fits the log.
    pub warnings: Vec<String>,
    #[serde(skip)]
    pub reports: Vec<StepReport>,
}

/// Which prior a run uses, and for the attribution prior where its saliency comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum PriorSpec {
    Baseline,
    Attribution {
        /// Saliency maps from this MCAP file (a sidecar or the log itself)...
        saliency: Option<std::path::PathBuf>,
        saliency_topic: String,
        /// ...or made with this model (default: the bundled one).
        model: Option<std::path::PathBuf>,
    },
}

impl PriorSpec {
    pub fn name(&self) -> &'static str {
        match self {
            PriorSpec::Baseline => "baseline",
            PriorSpec::Attribution { .. } => "attribution",
        }
    }

    /// Where this prior's saliency maps are read from, with their topic: its sidecar file,
    /// or the log's own saliency channel when it has one and no model was named. `None`
    /// when a model makes them, and for the baseline prior.
    pub fn saliency_file<'a>(&'a self, demo: &Demo) -> Option<(std::path::PathBuf, &'a str)> {
        let PriorSpec::Attribution {
            saliency,
            saliency_topic,
            model,
        } = self
        else {
            return None;
        };
        match (saliency, model) {
            (Some(path), _) => Some((path.clone(), saliency_topic)),
            // The catalogue lists the log's topics without another pass over the log.
            (None, None) if demo.topics.iter().any(|t| t == saliency_topic) => {
                Some((demo.source.clone(), saliency_topic))
            }
            _ => None,
        }
    }

    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "baseline" => Ok(PriorSpec::Baseline),
            "attribution" => Ok(PriorSpec::Attribution {
                saliency: None,
                saliency_topic: crate::attribution::SALIENCY_TOPIC.into(),
                model: None,
            }),
            other => bail!("unknown prior '{other}' (available: baseline, attribution)"),
        }
    }
}

/// Build the prior of a spec for this demo: for attribution, saliency maps from a file,
/// from the log's own saliency channel, or made by the model.
pub fn make_prior_for(
    spec: &PriorSpec,
    demo: &Demo,
    scales: &DerivedScales,
    cfg: &Config,
) -> Result<Box<dyn GoalPrior>> {
    make_prior_with_progress(spec, demo, scales, cfg, &|_, _| {})
}

/// [`make_prior_for`], telling `progress(done, total)` how many saliency maps are made.
pub fn make_prior_with_progress(
    spec: &PriorSpec,
    demo: &Demo,
    scales: &DerivedScales,
    cfg: &Config,
    progress: &dyn Fn(usize, usize),
) -> Result<Box<dyn GoalPrior>> {
    Ok(make_prior_cached(spec, demo, scales, cfg, None, progress)?.0)
}

/// [`make_prior_with_progress`], keeping the model's saliency maps in `cache` under the
/// log's hash (given both); says where the maps came from when a cache was asked for.
pub fn make_prior_cached(
    spec: &PriorSpec,
    demo: &Demo,
    scales: &DerivedScales,
    cfg: &Config,
    cache: Option<(&crate::attribution::cache::SaliencyCache, &str)>,
    progress: &dyn Fn(usize, usize),
) -> Result<(
    Box<dyn GoalPrior>,
    Option<crate::attribution::cache::CacheUse>,
)> {
    use crate::attribution as attr;
    match spec {
        PriorSpec::Baseline => Ok((
            Box::new(BaselinePrior {
                horizon: scales.horizon,
            }),
            None,
        )),
        PriorSpec::Attribution {
            saliency, model, ..
        } => {
            if demo.images.is_empty() && saliency.is_none() {
                bail!(
                    "the attribution prior weighs goals by the saliency of camera images, and this log has none; \
                     the baseline prior needs no images"
                );
            }
            // Maps stream into the prior's weights one at a time: a long log's maps are
            // never all in memory.
            let builder =
                std::cell::RefCell::new(attr::AttributionBuilder::new(demo, scales.horizon)?);
            let mut used = None;
            match spec.saliency_file(demo) {
                Some((path, topic)) => {
                    attr::read_saliency_each(&path, topic, |stamp, w, h, map| {
                        builder.borrow_mut().push(stamp, w, h, map)
                    })?
                }
                None => {
                    let path = model.clone().unwrap_or_else(attr::bundled_model_path);
                    let load = || {
                        attr::Model::load(&path).with_context(|| {
                            format!("loading the attribution model {}", path.display())
                        })
                    };
                    match cache {
                        Some((cache, log_hash)) => {
                            used = Some(cache.maps_each(
                                log_hash,
                                &path,
                                &load,
                                demo,
                                progress,
                                attr::cache::MapSink {
                                    each: &mut |stamp, w, h, map| {
                                        builder.borrow_mut().push(stamp, w, h, map)
                                    },
                                    restart: &mut || {
                                        *builder.borrow_mut() =
                                            attr::AttributionBuilder::new(demo, scales.horizon)?;
                                        Ok(())
                                    },
                                },
                            )?);
                        }
                        None => load()?.saliency_each(demo, progress, |stamp, map| {
                            builder.borrow_mut().push(
                                stamp,
                                attr::INPUT_SIZE,
                                attr::INPUT_SIZE,
                                map,
                            )
                        })?,
                    }
                }
            }
            let attribution = builder.into_inner().finish()?;
            Ok((
                Box::new(crate::inference::AttributionPrior {
                    horizon: scales.horizon,
                    candidates: cfg.particles.min(1000),
                    attribution: Arc::new(attribution),
                }),
                used,
            ))
        }
    }
}

/// What the user must be told when the model does not explain the log.
fn fit_warnings(
    reports: &[StepReport],
    unweighable: &[usize],
    symbols: &Symbols,
    particles: usize,
) -> Vec<String> {
    let mut w = Vec::new();
    let n = reports.len().max(1);
    if !unweighable.is_empty() {
        w.push(format!(
            "{} step(s) could not be weighed: no controller gives the observed velocity a finite likelihood (first at sample {}); check those samples' values",
            unweighable.len(),
            unweighable[0]
        ));
    }
    // A cloud with the weight of one or two particles has lost track of the controller.
    let collapsed = reports.iter().filter(|r| r.n_eff < 2.0).count();
    if collapsed * 2 > n {
        w.push(format!(
            "the switching-controller model explains this log poorly: N_eff fell below 2 (of N = {particles}) in {:.0}% of steps. \
             Is the motion goal-directed (reach, pause, reach again)? Check that the modelled joints are the arm's (load options `chain` and `topics`), \
             or raise the setting control_noise_scale (e.g. to 10) if the velocities are noisier than their second differences suggest",
            100.0 * collapsed as f64 / n as f64
        ));
    }
    // The motion reading says itself that the moves are not proportional control.
    if let Some(seg) = symbols
        .segmentation
        .as_ref()
        .filter(|_| symbols.segment_ends.is_empty())
    {
        if seg.r_squared < 0.5 {
            w.push(format!(
                "proportional controllers explain only {:.0}% of the velocity's variance: the program below describes this log loosely",
                100.0 * seg.r_squared
            ));
        }
    }
    w.extend(symbols.warnings.iter().cloned());
    if symbols.trace.is_empty() {
        w.push("no controller was found, so the program is empty: the log may be too short or hold no motion".into());
    }
    w
}

/// Derive the log's scales once, build the named prior from them, and run every stage.
pub fn run(
    demo: Arc<Demo>,
    prior: &str,
    cfg: &Config,
    seed: u64,
    tolerance: usize,
    progress: impl FnMut(usize, usize),
) -> Result<RunResult> {
    run_with(
        demo,
        &PriorSpec::parse(prior)?,
        cfg,
        seed,
        tolerance,
        progress,
    )
}

/// What every seed of one (log, prior, config) shares: the log's derived scales and the
/// prior, whose saliency maps are the expensive part. Built once, run many times.
pub struct Prepared {
    /// The log's scales; with `filter_every` above 1, those of `stream`.
    pub scales: DerivedScales,
    /// What the filter steps on when the log is recorded far faster than its motion
    /// needs: the log thinned to block means of `scales.filter_every` samples, with the
    /// recording's own scales (for fitting segments on every sample). `None`: the log
    /// itself.
    pub stream: Option<(Arc<Demo>, DerivedScales)>,
    prior: Box<dyn GoalPrior>,
    pub spec: PriorSpec,
    /// Seconds it took to build.
    pub seconds: f64,
    /// Where the attribution prior's maps came from, when a cache was in play.
    pub saliency_cache: Option<crate::attribution::cache::CacheUse>,
    /// The run's memory estimate, checked before the prior was built (by a job).
    pub memory: Option<memory::MemoryEstimate>,
}

impl Clone for Prepared {
    fn clone(&self) -> Self {
        Prepared {
            scales: self.scales.clone(),
            stream: self.stream.clone(),
            prior: self.prior.clone_box(),
            spec: self.spec.clone(),
            seconds: self.seconds,
            saliency_cache: self.saliency_cache.clone(),
            memory: self.memory.clone(),
        }
    }
}

impl Prepared {
    pub fn new(demo: &Demo, inputs: &RunInputs) -> Result<Self> {
        Self::with_progress(demo, inputs, &|_, _| {})
    }

    /// [`Prepared::new`], telling `progress(done, total)` how the saliency maps come on.
    pub fn with_progress(
        demo: &Demo,
        inputs: &RunInputs,
        progress: &dyn Fn(usize, usize),
    ) -> Result<Self> {
        Prepared::for_log(demo, None, inputs, progress)
    }

    /// [`Prepared::with_progress`] for a log whose content hash is known, so the
    /// attribution prior's maps can come from (and go to) the inputs' saliency cache.
    pub fn for_log(
        demo: &Demo,
        log_hash: Option<&str>,
        inputs: &RunInputs,
        progress: &dyn Fn(usize, usize),
    ) -> Result<Self> {
        let t = Instant::now();
        let mut scales = DerivedScales::derive(demo, &inputs.config)?;
        let every = scales.thinning(&inputs.config, demo.len());
        let mut stream = None;
        if every > 1 {
            let thinned = Arc::new(demo.decimated(every));
            let mut thinned_scales = DerivedScales::derive(&thinned, &inputs.config)?;
            thinned_scales.filter_every = every;
            stream = Some((thinned, std::mem::replace(&mut scales, thinned_scales)));
        }
        let cache = inputs.saliency_cache.as_ref().zip(log_hash);
        let (built, cache_use) = make_prior_cached(
            &inputs.prior,
            stream.as_ref().map_or(demo, |(s, _)| s.as_ref()),
            &scales,
            &inputs.config,
            cache,
            progress,
        )?;
        Ok(Prepared {
            scales,
            stream,
            prior: built,
            spec: inputs.prior.clone(),
            seconds: t.elapsed().as_secs_f64(),
            saliency_cache: cache_use,
            memory: None,
        })
    }
}

/// [`run`] with a full prior spec: checks the settings, prepares the prior and runs.
/// Without a record; [`Job::explain`] makes one.
pub fn run_with(
    demo: Arc<Demo>,
    prior: &PriorSpec,
    cfg: &Config,
    seed: u64,
    tolerance: usize,
    progress: impl FnMut(usize, usize),
) -> Result<RunResult> {
    let inputs = RunInputs::new(prior.clone(), cfg.clone(), seed, tolerance)?;
    let prepared = Prepared::new(&demo, &inputs)?;
    stepper::Stepper::with_prepared(demo, inputs, prepared).finish_with_progress(progress)
}
