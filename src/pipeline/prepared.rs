//! What every seed of one (log, prior, config) shares, built once: the derived scales,
//! the thinned stream when the log is recorded far faster than its motion needs, and the
//! prior.

use super::inputs::RunInputs;
use super::memory;
use super::prior::{make_prior_cached, PriorSpec};
use crate::inference::{DerivedScales, GoalPrior};
use crate::log::Demo;
use anyhow::Result;
use std::sync::Arc;
use std::time::Instant;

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
    pub(super) prior: Box<dyn GoalPrior>,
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
