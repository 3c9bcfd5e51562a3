//! The whole headless pipeline on a loaded demo: filter, symbols, program, score.
//! A run's inputs are checked once ([`inputs`]), its prior and shared scales prepared
//! once ([`prepared`], [`prior`]), and a [`stepper::Stepper`] steps it; [`job`] makes the
//! run's record.

pub mod arms;
pub mod batch;
pub mod dataset;
pub mod inputs;
pub mod job;
pub mod live;
pub mod memory;
pub mod prepared;
pub mod prior;
pub mod record;
pub mod result;
pub mod stepper;
mod steps;
pub mod suite;
pub mod synthesis;

pub use crate::scoring::quantile;
pub use inputs::RunInputs;
pub use job::{Job, LoadedLog};
pub use memory::{MemoryError, MemoryEstimate, MemoryLimit};
pub use prepared::Prepared;
pub use prior::{make_prior_cached, make_prior_for, make_prior_with_progress, PriorSpec};
pub use result::{NeffStats, RunResult, Timings};
pub use stepper::Progress;

use crate::inference::Config;
use crate::log::Demo;
use anyhow::Result;
use std::sync::Arc;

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

/// [`run`] with a full prior spec: checks the settings, prepares the prior and runs.
/// Without a record; [`Job::explain`] makes one.
pub fn run_with(
    demo: Arc<Demo>,
    prior: &PriorSpec,
    cfg: &Config,
    seed: u64,
    tolerance: usize,
    mut progress: impl FnMut(usize, usize),
) -> Result<RunResult> {
    let inputs = RunInputs::new(prior.clone(), cfg.clone(), seed, tolerance)?;
    let prepared = Prepared::new(&demo, &inputs)?;
    stepper::Stepper::with_prepared(demo, inputs, prepared).finish_with_progress(|p| {
        if let Progress::Filter { done, total } = p {
            progress(done, total)
        }
    })
}
