//! Which prior a run uses, and building it for a demo: the baseline's direct draws, or
//! the attribution prior's saliency maps from a file, the log's own channel or a model
//! (kept in a cache between runs when one is given).

use crate::inference::{BaselinePrior, Config, DerivedScales, GoalPrior};
use crate::log::{Demo, LoadOptions};
use crate::mend::{Knob, Mend};
use anyhow::{bail, Context, Result};
use std::sync::Arc;

/// Which prior a run uses, and for the attribution prior where its saliency comes from.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum PriorSpec {
    #[default]
    Baseline,
    Attribution {
        /// Saliency maps from this MCAP file (a sidecar or the log itself)...
        saliency: Option<std::path::PathBuf>,
        saliency_topic: String,
        /// ...or made with this model (default: the bundled one)...
        model: Option<std::path::PathBuf>,
        /// ...in this way.
        maps: crate::attribution::SaliencyParams,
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
            ..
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

    /// Whether runs with this prior look at the log's camera images (the attribution
    /// prior weighs goals by their saliency; the baseline prior never opens a frame).
    pub fn needs_images(&self) -> bool {
        matches!(self, PriorSpec::Attribution { .. })
    }

    /// `opts` for logs that runs with any of `priors` explain: their images are indexed
    /// only when one of the priors looks at them.
    pub fn load_options_for(priors: &[PriorSpec], opts: LoadOptions) -> LoadOptions {
        LoadOptions {
            skip_images: opts.skip_images || !priors.iter().any(PriorSpec::needs_images),
            ..opts
        }
    }

    /// Every prior by the name flags and records give it.
    pub const NAMES: [&'static str; 2] = ["baseline", "attribution"];

    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "baseline" => Ok(PriorSpec::Baseline),
            "attribution" => Ok(PriorSpec::Attribution {
                saliency: None,
                saliency_topic: crate::attribution::SALIENCY_TOPIC.into(),
                model: None,
                maps: Default::default(),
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
            saliency,
            model,
            maps,
            ..
        } => {
            if demo.images.is_empty() && saliency.is_none() {
                return Err(Mend::new([Knob::Prior], "the attribution prior weighs goals by the saliency of camera images, and this log has none; \
                     the baseline prior needs no images").into());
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
                                attr::cache::MapSource {
                                    model_path: &path,
                                    model: &load,
                                    params: maps,
                                },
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
                        None => load()?.saliency_each(demo, maps, progress, |stamp, map| {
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
