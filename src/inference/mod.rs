//! The generative switching proportional-controller model and its particle filter
//! (paper, Algorithm 1).
//!
//! Sign convention: Funnel writes a controller as u = k (θd − θ) with gain k > 0, which
//! is the paper's u = Kp (θ − θd) with Kp = −k. Gains shown by Funnel are k.

mod config;
mod filter;
mod normal;
mod prior;

pub use config::{
    checks_so_far, CheckedConfig, ClusterConfig, Config, ConfigError, DerivedScales, KCriterion,
    PeakConfig, Resampling, SegmentConfig, Segmenter, SymbolMethod,
};
pub use filter::{filter_bytes, Controller, Filter, Particles, StepReport};
pub use prior::{Attribution, AttributionPrior, BaselinePrior, GoalPrior};
