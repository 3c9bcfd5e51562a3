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

    /// These inputs with a line of settings, `prior=P seed=S N=K segmenter=X KEY=VALUE ...`
    /// (the workbench's `:set`; KEY=VALUE as `--set` takes it), checked as any run's are.
    pub fn with_settings(&self, text: &str) -> anyhow::Result<RunInputs> {
        let (mut prior, mut seed) = (self.prior.clone(), self.seed);
        let mut overrides = Vec::new();
        for item in text.split_whitespace() {
            let (k, v) = item
                .split_once('=')
                .ok_or_else(|| anyhow::anyhow!("'{item}' is not KEY=VALUE"))?;
            match k {
                "prior" => {
                    prior = match PriorSpec::parse(v)? {
                        PriorSpec::Attribution { .. } => match &self.prior {
                            a @ PriorSpec::Attribution { .. } => a.clone(),
                            _ => PriorSpec::parse("attribution")?,
                        },
                        b => b,
                    }
                }
                "seed" => {
                    seed = v
                        .parse()
                        .map_err(|_| anyhow::anyhow!("seed: '{v}' is not a whole number"))?
                }
                "N" | "n" | "particles" => overrides.push(format!("particles={v}")),
                "segmenter" => overrides.push(format!("segments.segmenter=\"{v}\"")),
                _ => overrides.push(item.to_string()),
            }
        }
        let config = self.config.with_overrides(&overrides)?;
        Ok(RunInputs::new(prior, config, seed, self.tolerance)?
            .with_memory_limit(self.memory_limit)
            .with_saliency_cache(self.saliency_cache.clone()))
    }
}
