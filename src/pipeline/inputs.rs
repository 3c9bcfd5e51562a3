//! What a run is: its prior, checked config, seed and scoring tolerance, checked once by
//! the one constructor, then stepped.

use super::prior::PriorSpec;
use crate::inference::{CheckedConfig, Config, ConfigError};

/// What a run is: checked once ([`RunInputs::new`]), then stepped.
#[derive(Debug, Clone)]
pub struct RunInputs {
    pub prior: PriorSpec,
    pub config: CheckedConfig,
    pub seed: u64,
    pub tolerance: usize,
    /// The most memory the run may take (bytes); `None`: what the machine has available.
    /// Not part of what the run is: it only decides whether it may start.
    pub memory_limit: Option<u64>,
    /// Where the attribution prior keeps the model's saliency maps between runs
    /// (`None`: made every time). Not part of what the run is either.
    pub saliency_cache: Option<crate::attribution::cache::SaliencyCache>,
}

impl RunInputs {
    /// The one constructor of a run's settings, and the one place its config is checked.
    pub fn new(
        prior: PriorSpec,
        config: Config,
        seed: u64,
        tolerance: usize,
    ) -> Result<Self, ConfigError> {
        Ok(RunInputs {
            prior,
            config: config.check()?,
            seed,
            tolerance,
            memory_limit: None,
            saliency_cache: None,
        })
    }

    /// The same inputs with a ceiling on the run's memory (`None`: what is available).
    pub fn with_memory_limit(mut self, bytes: Option<u64>) -> Self {
        self.memory_limit = bytes;
        self
    }

    /// The same inputs keeping saliency maps in `cache`.
    pub fn with_saliency_cache(
        mut self,
        cache: Option<crate::attribution::cache::SaliencyCache>,
    ) -> Self {
        self.saliency_cache = cache;
        self
    }
}
