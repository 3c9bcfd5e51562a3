//! Explaining a demonstration while it is being recorded.
//!
//! [`LiveRun`] takes the demonstration as it stands after each new chunk ([`LiveRun::update`])
//! and runs the filter on the new samples, stopping [`LiveRun::behind`] samples short of the
//! newest: a step draws goals from the next M states (the horizon), and an estimated
//! velocity needs the samples either side of it, so a step closer to the end than that
//! would see inputs that are still to come.
//!
//! The log's scales (noise, jitter, gain, horizon; see [`DerivedScales`]) are medians
//! and ranges over the whole log, so they move as it grows. The filter keeps the scales
//! it started with; each time the log has doubled in length they are derived again, and
//! if they have moved by more than [`SCALES_TOLERANCE`] (or the joints, the velocity
//! window or samples already stepped over change) the filter runs again from the first
//! step with the scales of what has arrived: the work stays linear in the log's length,
//! and a long recording whose scales have settled is not stalled by a rerun.
//! Symbols are read on their own thread (see [`SYMBOLS_SPACING`]). What is shown while
//! recording is therefore the explanation of the log so far, and the final result, once
//! the writer has closed the file, is the batch run of the finished file
//! ([`super::Job::explain`]), identical to `funnel run` on it.

use super::stepper::{RunInputs, Stepper};
use super::{Prepared, PriorSpec};
use crate::inference::{BaselinePrior, DerivedScales, GoalPrior};
use crate::log::growing::{Change, GrowingLog};
use crate::log::{Demo, LoadOptions};
use anyhow::{Context, Result};
use std::collections::BTreeMap;
use std::sync::Arc;

/// What one update did.
#[derive(Debug, Clone, Default)]
pub struct LiveUpdate {
    /// Steps run in this update.
    pub stepped: usize,
    /// Why the filter started again from the first step, if it did.
    pub restarted: Option<String>,
    /// Saliency maps made in this update.
    pub maps_made: usize,
    /// A reading of the symbols started in this update.
    pub symbols_started: bool,
    /// A reading finished and is now shown: how long it took.
    pub symbols_read: Option<f64>,
}

/// Reading the symbols costs time that grows with the log (clustering and the motion
/// reading run over every confirmed sample), so while following they are read on their
/// own thread, the filter going on meanwhile, and a new reading starts only after this
/// many times the last one's length has passed: readings take at most about a quarter of
/// the CPU.
const SYMBOLS_SPACING: f64 = 3.0;

/// Relative change in a derived scale (a joint's control noise, the gain scale) that
/// makes the filter start again on a grown log: below it the run's likelihoods are
/// close to those of the fresh scales, and the final run derives its own anyway.
pub const SCALES_TOLERANCE: f64 = 0.25;

/// A reading of the symbols under way: its thread and when it started.
struct Reading {
    handle: std::thread::JoinHandle<Result<super::stepper::SymbolsSoFar>>,
    started: std::time::Instant,
}

/// The run of a log still being recorded.
pub struct LiveRun {
    inputs: RunInputs,
    stepper: Option<Stepper>,
    /// Samples in the log when the scales in use were derived.
    derived_at: usize,
    /// Times the filter started again with new scales.
    pub restarts: usize,
    /// The model's saliency maps by frame stamp, made as frames land (attribution prior).
    maps: BTreeMap<u64, Vec<f32>>,
    model: Option<crate::attribution::Model>,
    /// When the symbols may be read again.
    symbols_due: std::time::Instant,
    reading: Option<Reading>,
}

impl LiveRun {
    pub fn new(inputs: RunInputs) -> Self {
        LiveRun {
            inputs,
            stepper: None,
            derived_at: 0,
            restarts: 0,
            maps: BTreeMap::new(),
            model: None,
            symbols_due: std::time::Instant::now(),
            reading: None,
        }
    }

    pub fn inputs(&self) -> &RunInputs {
        &self.inputs
    }

    /// The stepper over the log so far (`None` before the first update that could start
    /// one).
    pub fn stepper(&self) -> Option<&Stepper> {
        self.stepper.as_ref()
    }
    pub fn stepper_mut(&mut self) -> Option<&mut Stepper> {
        self.stepper.as_mut()
    }

    /// Samples the filter stays behind the newest: the horizon plus the velocity
    /// estimate's half window, plus the newest sample itself.
    pub fn behind(demo: &Demo, scales: &DerivedScales) -> usize {
        scales.horizon + demo.velocity_half_window + 1
    }

    /// The step the filter may run up to on `demo` (exclusive).
    pub fn limit(&self) -> usize {
        self.stepper.as_ref().map_or(0, |s| {
            s.len()
                .saturating_sub(Self::behind(s.demo(), &s.prepared().scales))
        })
    }

    /// The saliency maps made so far, in time order.
    pub fn maps(&self) -> Vec<(u64, Vec<f32>)> {
        self.maps.iter().map(|(s, m)| (*s, m.clone())).collect()
    }

    /// Take in the log as it stands and step the filter as far as its inputs are whole.
    /// `progress(done, total)` follows the saliency maps made.
    pub fn update(
        &mut self,
        demo: Arc<Demo>,
        progress: &dyn Fn(usize, usize),
    ) -> Result<LiveUpdate> {
        self.update_with(demo, progress, true)
    }

    /// [`LiveRun::update`], stepping to the newest step only when `step` (a viewer looking
    /// at an earlier step keeps it).
    pub fn update_with(
        &mut self,
        demo: Arc<Demo>,
        progress: &dyn Fn(usize, usize),
        step: bool,
    ) -> Result<LiveUpdate> {
        let mut out = LiveUpdate::default();
        let restart = match &self.stepper {
            None => Some("first samples".to_string()),
            Some(s) => self.why_restart(s, &demo),
        };
        let restart = match restart {
            Some(why) => Some(why),
            None => self.scales_moved(&demo)?,
        };
        out.maps_made = self.make_maps(&demo, progress)?;
        let scales = match &restart {
            // Derived only on a restart: the horizon in use stays while the log grows.
            Some(_) => DerivedScales::derive(&demo, &self.inputs.config)?,
            None => self
                .stepper
                .as_ref()
                .expect("running")
                .prepared()
                .scales
                .clone(),
        };
        let prior = self.prior(&demo, &scales)?;
        match restart {
            Some(why) => {
                if self.stepper.is_some() {
                    self.restarts += 1;
                    out.restarted = Some(why);
                }
                self.derived_at = demo.len();
                // A log still being written is filtered on every sample: its thinned
                // stream would change with every block.
                let prepared = Prepared {
                    scales,
                    stream: None,
                    prior,
                    spec: self.inputs.prior.clone(),
                    seconds: 0.0,
                    saliency_cache: None,
                    memory: None,
                };
                let mut stepper = Stepper::with_prepared(demo, self.inputs.clone(), prepared);
                // Symbols are read on their own thread (below), so a reading never holds
                // up the filter's steps on new samples.
                stepper.defer_symbols(true);
                self.stepper = Some(stepper.started());
            }
            None => self.stepper.as_mut().expect("running").grow(demo, prior),
        }
        let limit = self.limit();
        let s = self.stepper.as_mut().expect("running");
        if step && s.t() < limit {
            out.stepped = s.step(limit - s.t());
        }
        out.symbols_read = self.take_symbols();
        if self.reading.is_none() && std::time::Instant::now() >= self.symbols_due {
            if let Some(job) = self.stepper.as_ref().and_then(|s| s.symbols_job()) {
                self.reading = Some(Reading {
                    handle: std::thread::spawn(move || job.run()),
                    started: std::time::Instant::now(),
                });
                out.symbols_started = true;
            }
        }
        Ok(out)
    }

    /// Show a reading of the symbols that has finished; returns how long it took.
    pub fn take_symbols(&mut self) -> Option<f64> {
        if !self.reading.as_ref()?.handle.is_finished() {
            return None;
        }
        let r = self.reading.take()?;
        let took = r.started.elapsed();
        self.symbols_due = std::time::Instant::now() + took.mul_f64(SYMBOLS_SPACING);
        // A reading that failed leaves the last one in view.
        if let (Ok(Ok(so_far)), Some(s)) = (r.handle.join(), self.stepper.as_mut()) {
            s.set_so_far(so_far);
        }
        Some(took.as_secs_f64())
    }

    /// Why the scales must be derived again for `demo` (`None`: carry on).
    fn why_restart(&self, s: &Stepper, demo: &Demo) -> Option<String> {
        let old = s.demo();
        let scales = &s.prepared().scales;
        if old.joint_names != demo.joint_names {
            return Some(format!(
                "the modelled joints are now {}",
                demo.joint_names.join(", ")
            ));
        }
        // The horizon in use stays until then too (the median interval, and so M, wavers
        // by a sample as the log grows): the final run derives its own.
        if old.velocity_half_window != demo.velocity_half_window {
            return Some(format!(
                "velocities are now estimated over ±{} samples (was ±{})",
                demo.velocity_half_window, old.velocity_half_window
            ));
        }
        // Inputs of the steps already run (with their horizon) must be as they were.
        let reach = (s.t() + scales.horizon + demo.velocity_half_window + 1)
            .min(old.len())
            .min(demo.len());
        let d = demo.dof();
        if old.positions[..reach * d] != demo.positions[..reach * d]
            || old.velocities[..reach * d] != demo.velocities[..reach * d]
            || old.times[..reach] != demo.times[..reach]
        {
            return Some("samples already explained changed (late or repaired messages)".into());
        }
        None
    }

    /// Once the log has doubled since its scales were derived, derive them again; a
    /// restart (the filter over all steps again, a stall of seconds on a long log) only
    /// when they have moved by more than [`SCALES_TOLERANCE`].
    fn scales_moved(&mut self, demo: &Demo) -> Result<Option<String>> {
        let Some(s) = &self.stepper else {
            return Ok(None);
        };
        if demo.len() < 2 * self.derived_at {
            return Ok(None);
        }
        let fresh = DerivedScales::derive(demo, &self.inputs.config)?;
        let old = &s.prepared().scales;
        let moved = |a: f64, b: f64| (a - b).abs() > SCALES_TOLERANCE * a.abs().max(b.abs());
        let noise = old
            .control_noise
            .iter()
            .zip(&fresh.control_noise)
            .any(|(&a, &b)| moved(a, b));
        let gain = moved(old.gain_scale, fresh.gain_scale);
        self.derived_at = demo.len();
        Ok((noise || gain).then(|| {
            format!(
                "the log has doubled to {} samples and its {} moved by more than {:.0}%",
                demo.len(),
                if noise { "control noise" } else { "gain scale" },
                100.0 * SCALES_TOLERANCE
            )
        }))
    }

    /// Make the maps of frames that have landed and whose nearest joint sample is known
    /// (a later sample exists); returns how many were made.
    fn make_maps(&mut self, demo: &Demo, progress: &dyn Fn(usize, usize)) -> Result<usize> {
        let PriorSpec::Attribution {
            saliency: None,
            model,
            maps: params,
            ..
        } = &self.inputs.prior
        else {
            return Ok(0);
        };
        if demo.images.is_empty() {
            return Ok(0);
        }
        let last = *demo.times.last().expect("samples");
        let due: Vec<usize> = (0..demo.images.len())
            .filter(|&i| demo.images.time(i) <= last)
            .filter(|&i| !self.maps.contains_key(&demo.images.stamp(i)))
            .collect();
        if due.is_empty() {
            return Ok(0);
        }
        if self.model.is_none() {
            let path = model
                .clone()
                .unwrap_or_else(crate::attribution::bundled_model_path);
            self.model =
                Some(crate::attribution::Model::load(&path).with_context(|| {
                    format!("loading the attribution model {}", path.display())
                })?);
        }
        let model = self.model.as_ref().expect("loaded");
        let mut made = 0;
        model.saliency_frames(demo, &due, params, progress, |stamp, map| {
            self.maps.insert(stamp, map);
            made += 1;
            Ok(())
        })?;
        Ok(made)
    }

    /// The run's prior on `demo` with these scales.
    fn prior(&self, demo: &Demo, scales: &DerivedScales) -> Result<Box<dyn GoalPrior>> {
        match &self.inputs.prior {
            PriorSpec::Baseline => Ok(Box::new(BaselinePrior {
                horizon: scales.horizon,
            })),
            PriorSpec::Attribution { saliency: None, .. } => {
                let mut builder =
                    crate::attribution::AttributionBuilder::new(demo, scales.horizon)?;
                for (stamp, map) in &self.maps {
                    builder.push(
                        *stamp,
                        crate::attribution::INPUT_SIZE,
                        crate::attribution::INPUT_SIZE,
                        map.clone(),
                    )?;
                }
                let attribution = if self.maps.is_empty() {
                    // No frame yet: every candidate weighs nothing, so draws are the
                    // baseline's until the first map is made.
                    Default::default()
                } else {
                    builder.finish()?
                };
                Ok(Box::new(crate::inference::AttributionPrior {
                    horizon: scales.horizon,
                    candidates: self.inputs.config.particles.min(1000),
                    attribution: Arc::new(attribution),
                }))
            }
            // Maps from a sidecar file are read whole each time.
            spec @ PriorSpec::Attribution { .. } => {
                super::make_prior_for(spec, demo, scales, &self.inputs.config)
            }
        }
    }
}

/// The attribution maps made while following are the finished log's maps (each frame's
/// image and nearest joint state are the same): keep them in the job's saliency cache,
/// so that its run reads them instead of making them again. Says what it did (`Err`:
/// why the maps could not be kept); `Ok(None)` when there is nothing to keep.
pub fn keep_live_maps(live: &LiveRun, job: &super::Job) -> Result<Option<String>, String> {
    let (
        PriorSpec::Attribution {
            saliency: None,
            model,
            maps: params,
            ..
        },
        Some(cache),
    ) = (&job.inputs.prior, &job.inputs.saliency_cache)
    else {
        return Ok(None);
    };
    let maps = live.maps();
    let images = &job.demo().images;
    let all = maps.len() == images.len()
        && maps
            .iter()
            .enumerate()
            .all(|(i, (stamp, _))| *stamp == images.stamp(i));
    if !all {
        return Ok(Some(format!(
            "saliency maps made while following: {} of the log's {} frames; the rest are made now",
            maps.len(),
            images.len()
        )));
    }
    let path = model
        .clone()
        .unwrap_or_else(crate::attribution::bundled_model_path);
    match cache.store(&job.log.hash, &path, params, &maps) {
        Ok(file) => Ok(Some(format!(
            "kept the {} saliency maps made while following in {}",
            maps.len(),
            file.display()
        ))),
        Err(e) => Err(format!("note: {e:#}")),
    }
}

/// How a followed log ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ending {
    /// The writer closed the file (its footer arrived).
    Closed,
    /// No new data for the quiet period.
    Quiet,
}

/// What one look at a followed log found.
#[derive(Default)]
pub struct Polled {
    /// The file was replaced or cut short: the explanation starts again (why).
    pub restarted: Option<String>,
    /// New records were explained: what the update did, and the demonstration now.
    pub updated: Option<(LiveUpdate, Arc<Demo>)>,
    /// New records that do not load yet (too few samples, a topic still to come): why.
    pub not_yet: Option<String>,
    /// How long ago the file last changed, when an update explained new records.
    pub landed: Option<std::time::Duration>,
    /// The log has ended; [`Follower::finish`] makes its job.
    pub ended: Option<Ending>,
}

/// The end of following: the job for the whole log, and what to tell the user.
pub struct Finished {
    pub job: super::Job,
    /// Why the log is explained as it stands (it stopped growing without a footer).
    pub note: Option<String>,
    /// What became of the saliency maps made while following.
    pub maps: Option<String>,
}

/// Following one log in one place: the growing file, the run on it, and when it has
/// ended. The command line and the workbench only poll it and show what it found.
pub struct Follower {
    path: std::path::PathBuf,
    options: LoadOptions,
    quiet: std::time::Duration,
    log: GrowingLog,
    live: LiveRun,
    last_growth: std::time::Instant,
}

impl Follower {
    /// Follow `path`, explaining it with `inputs`; it ends when its writer closes it or
    /// after `quiet` without new data.
    pub fn new(
        path: &std::path::Path,
        options: LoadOptions,
        inputs: RunInputs,
        quiet: std::time::Duration,
    ) -> Self {
        Follower {
            path: path.to_path_buf(),
            options,
            quiet,
            log: GrowingLog::new(path),
            live: LiveRun::new(inputs),
            last_growth: std::time::Instant::now(),
        }
    }

    pub fn live(&self) -> &LiveRun {
        &self.live
    }
    pub fn live_mut(&mut self) -> &mut LiveRun {
        &mut self.live
    }
    pub fn path(&self) -> &std::path::Path {
        &self.path
    }

    /// One look at the file: new whole records are explained, stepping to the newest
    /// step when `following` (a viewer at an earlier step stays there, through a
    /// restart of the filter too; a file started again is followed from its start).
    pub fn poll(&mut self, following: bool) -> Result<Polled> {
        let mut out = Polled::default();
        let change = self.log.poll()?;
        if let Change::Restarted(why) = &change {
            out.restarted = Some(why.clone());
            self.live = LiveRun::new(self.live.inputs().clone());
        }
        let following = following || out.restarted.is_some();
        if change != Change::Quiet {
            self.last_growth = std::time::Instant::now();
            if let Some(data) = self.log.data()? {
                match self.explain(data, following) {
                    Ok(updated) => {
                        out.landed = self
                            .log
                            .modified()
                            .and_then(|m| std::time::SystemTime::now().duration_since(m).ok());
                        out.updated = Some(updated);
                    }
                    Err(e) => out.not_yet = Some(format!("{e:#}")),
                }
            }
        }
        if self.log.finished() {
            out.ended = Some(Ending::Closed);
        } else if self.last_growth.elapsed() >= self.quiet {
            out.ended = Some(Ending::Quiet);
        }
        Ok(out)
    }

    fn explain(
        &mut self,
        data: crate::log::mcap_scan::LogData,
        following: bool,
    ) -> Result<(LiveUpdate, Arc<Demo>)> {
        let demo = Arc::new(crate::log::load_growing(&self.path, data, &self.options)?);
        let at = self.live.stepper().map(|s| s.t());
        let update = self.live.update_with(demo.clone(), &|_, _| {}, following)?;
        // Scales derived again start the filter over: back to where the viewer was.
        if let (Some(at), Some(_), false) = (at, &update.restarted, following) {
            let limit = self.live.limit();
            if let Some(s) = self.live.stepper_mut() {
                s.seek(at.min(limit));
            }
        }
        Ok((update, demo))
    }

    /// The job for the ended log: the whole file once its writer closed it, else its
    /// whole records so far, with a note saying so; the live saliency maps kept for it
    /// where they are the ones it would make.
    pub fn finish(self, ending: Ending) -> Result<Finished> {
        let inputs = self.live.inputs().clone();
        let (log, note) = match ending {
            Ending::Closed => (super::LoadedLog::read(&self.path, &self.options)?, None),
            Ending::Quiet => {
                let pending = self.log.pending_bytes();
                let data = self.log.data()?.with_context(|| {
                    format!(
                        "{}: no whole MCAP records arrived in {} s",
                        self.path.display(),
                        self.quiet.as_secs_f64()
                    )
                })?;
                let note = format!(
                    "the log stopped growing for {} s without a footer (the writer did not close it); explained its {} bytes of whole records{}",
                    self.quiet.as_secs_f64(),
                    self.log.complete_bytes(),
                    if pending > 0 {
                        format!(", leaving {pending} bytes of an unfinished record")
                    } else {
                        String::new()
                    }
                );
                let log =
                    super::LoadedLog::growing(&self.path, data, &self.options, Some(note.clone()))?;
                (log, Some(note))
            }
        };
        let job = super::Job::new(log, inputs);
        let maps = match keep_live_maps(&self.live, &job) {
            Ok(Some(m)) | Err(m) => Some(m),
            Ok(None) => None,
        };
        Ok(Finished { job, note, maps })
    }
}
