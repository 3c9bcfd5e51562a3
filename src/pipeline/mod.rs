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
pub mod overlay;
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
