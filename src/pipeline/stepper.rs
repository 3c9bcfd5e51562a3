//! The whole pipeline as one object that steps: the filter advances by n steps or seeks
//! to any step (exactly, through its checkpoints), the symbols and program known so far
//! follow it, and a snapshot gives a viewer plain data it can own. [`super::Job::explain`]
//! is a loop over it.
//!
//! When a symbol is final: the filter's candidate switches are N_eff dips below a
//! fraction of N (`segments.candidate_fraction`, or `peaks.dip_fraction` for the paper's
//! method) at least `peaks.min_separation_seconds` apart, and peaks sit on N_eff smoothed
//! over `peaks.smoothing_seconds`. Steps after a dip can still move it (a deeper dip
//! within the separation replaces it) and move the peak before it (the smoothing window),
//! so a dip is *confirmed* once the filter has run past it by the separation plus the
//! smoothing window. Symbols so far are read on the samples before the last confirmed
//! dip; the interval after it is open. They are re-read only when a new dip is confirmed.
//! At the end of the log they are read once on the whole log, exactly as a batch run.

pub use super::inputs::RunInputs;
mod snapshot;

use super::prepared::Prepared;
use super::result::{fit_warnings, NeffStats, RunResult, Timings};
use crate::inference::{CheckedConfig, Filter, Particles, Segmenter, StepReport, SymbolMethod};
use crate::log::Demo;
use crate::program;
use crate::scoring;
use crate::symbols::{self, Symbols};
use anyhow::{bail, Result};
use snapshot::so_far_of;
pub use snapshot::{ArmColumns, History, HistoryRows, Snapshot, SymbolsSoFar, WeightedGoal};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// Pause or cancel a stepper from another thread.
#[derive(Debug, Default)]
pub struct PauseCancel {
    paused: AtomicBool,
    cancelled: AtomicBool,
}

impl PauseCancel {
    pub fn pause(&self, on: bool) {
        self.paused.store(on, Ordering::SeqCst);
    }
    pub fn cancel(&self) {
        self.cancelled.store(true, Ordering::SeqCst);
    }
    pub fn is_paused(&self) -> bool {
        self.paused.load(Ordering::SeqCst)
    }
    pub fn is_cancelled(&self) -> bool {
        self.cancelled.load(Ordering::SeqCst)
    }
}

/// A reading of the symbols on a run's first steps, with what it needs copied out of the
/// stepper, so that it can be made on another thread while the filter goes on.
pub struct SymbolsJob {
    reports: Vec<StepReport>,
    /// The first steps of what the filter stepped on.
    stream: Demo,
    rate: SymbolRate,
    full: Arc<Demo>,
    scales: crate::inference::DerivedScales,
    config: CheckedConfig,
    seed: u64,
    upto: usize,
}

impl SymbolsJob {
    pub fn run(self) -> Result<SymbolsSoFar> {
        let symbols = read_on_stream(
            &self.reports,
            &self.stream,
            &self.full,
            &self.rate,
            ReadWith {
                scales: &self.scales,
                config: &self.config,
                seed: self.seed,
            },
            symbols::Tell::nobody(),
        )?;
        Ok(so_far_of(symbols, self.upto))
    }
}

/// How far a batch run is through its long stages.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Progress {
    /// The filter has made `done` of its `total` steps.
    Filter { done: usize, total: usize },
    /// The filter is through, and this share (0 to 1) of reading the symbols is done.
    Symbols { share: f64 },
}

/// Where the symbols of a run whose filter steps on a thinned stream are read.
#[derive(Debug, Clone)]
enum SymbolRate {
    /// On what the filter stepped on: every sample, or (a long log) the thinned stream,
    /// its switches placed on the recording's samples after ([`symbols::full_rate`]).
    Stream { every: usize },
    /// On every sample of the recording (with its own scales), each step's report
    /// standing for each of its samples.
    Recording {
        every: usize,
        scales: crate::inference::DerivedScales,
    },
}

/// The run's scales, settings and seed, which every reading of its symbols takes.
#[derive(Clone, Copy)]
struct ReadWith<'a> {
    scales: &'a crate::inference::DerivedScales,
    config: &'a CheckedConfig,
    seed: u64,
}

/// The symbols read on `reports` of `stream` (what the filter stepped on, its first
/// steps), on the samples of the recording `full`.
fn read_on_stream(
    reports: &[StepReport],
    stream: &Demo,
    full: &Demo,
    rate: &SymbolRate,
    with: ReadWith,
    tell: symbols::Tell,
) -> Result<Symbols> {
    let ReadWith {
        scales,
        config,
        seed,
    } = with;
    match rate {
        SymbolRate::Stream { every } => {
            let symbols = symbols::extract_telling(reports, stream, scales, config, seed, tell)?;
            Ok(symbols::full_rate::to_full_rate(
                symbols,
                full,
                *every,
                stream.len(),
            ))
        }
        SymbolRate::Recording { every, scales } => {
            // The whole recording once the filter is through; before, its whole steps.
            let n = if stream.len() * every + every > full.len() {
                full.len()
            } else {
                stream.len() * every
            };
            let prefix;
            let recording = if n == full.len() {
                full
            } else {
                prefix = full.prefix(n);
                &prefix
            };
            let per_sample = per_sample(reports, *every, n);
            symbols::extract_telling(&per_sample, recording, scales, config, seed, tell)
        }
    }
}

/// `reports`, one per step of `every` samples, as one per sample of the first `n`: each
/// step's for each of its samples (those after the last whole step take the last's).
fn per_sample(reports: &[StepReport], every: usize, n: usize) -> Vec<StepReport> {
    if reports.is_empty() {
        return Vec::new();
    }
    (0..n)
        .map(|t| {
            let mut r = reports[(t / every).min(reports.len() - 1)].clone();
            r.t = t;
            r
        })
        .collect()
}

/// The heaviest particles a snapshot carries (for the camera view).
const HEAVIEST: usize = 64;

pub struct Stepper {
    /// The recording: every index a stepper hands out is one of its samples.
    demo: Arc<Demo>,
    /// Its arms, when it has two ([`Snapshot::arms`]): found at the first snapshot, so a
    /// batch run, which takes none, never pays for them.
    arms: std::sync::OnceLock<ArmColumns>,
    /// What the filter steps on: the recording, or its block means of `every` samples
    /// (see [`Prepared::stream`]).
    stream: Arc<Demo>,
    /// The stream's median sample interval, found once per stream (it sorts every
    /// interval, too slow to do at every step of a long log).
    stream_interval: f64,
    every: usize,
    /// Where symbols are read (see [`SymbolRate`]).
    rate: SymbolRate,
    inputs: RunInputs,
    prepared: Prepared,
    filter: Filter,
    pause_cancel: Arc<PauseCancel>,
    times: Arc<Vec<f64>>,
    positions: Arc<Vec<f64>>,
    so_far: Option<Arc<SymbolsSoFar>>,
    /// Recent readings by frontier, so stepping back and forth re-reads nothing.
    so_far_cache: Vec<Arc<SymbolsSoFar>>,
    final_result: Option<Arc<SymbolsSoFar>>,
    /// Steps of history the viewer holds from earlier snapshots.
    viewer_has: usize,
    filter_s: f64,
    /// Steps leave the symbols as they are (a log being followed reads them on its own
    /// schedule, through [`Stepper::symbols_job`]).
    defer_symbols: bool,
    /// A reading of the symbols so far being made on another thread (a long log's: the
    /// filter steps on meanwhile), and what the last reading cost per sample.
    reading: Option<(
        usize,
        Instant,
        std::thread::JoinHandle<Result<SymbolsSoFar>>,
    )>,
    read_s_per_sample: Option<f64>,
    /// Told the share done of the final reading (the whole log's, when the filter reaches
    /// the end), which a viewer waits for.
    final_tell: Option<FinalTell>,
}

/// Where the final reading of the symbols tells how far it is.
pub type FinalTell = Arc<dyn Fn(f64) + Send + Sync>;

/// Readings of the symbols so far expected to take longer than this are made on another
/// thread, one at a time, so that a step never waits for one (a long log's prefix takes
/// a second or more to read again); shorter ones are read at once, where they are asked.
const READ_IN_STEP_S: f64 = 0.02;
/// Without a reading to go by, prefixes up to this many samples are read at once.
const READ_IN_STEP_SAMPLES: usize = 20_000;

impl Stepper {
    /// Prepare the prior (for attribution, its saliency maps: the slow part) and start.
    pub fn new(demo: Arc<Demo>, inputs: RunInputs) -> Result<Self> {
        let prepared = Prepared::new(&demo, &inputs)?;
        Ok(Self::with_prepared(demo, inputs, prepared).started())
    }

    pub fn with_prepared(demo: Arc<Demo>, inputs: RunInputs, prepared: Prepared) -> Self {
        let (stream, every, rate) = match &prepared.stream {
            Some((stream, recording_scales)) => {
                let every = prepared.scales.filter_every.max(1);
                let rate = if demo.len() <= inputs.config.segments.full_rate_samples {
                    SymbolRate::Recording {
                        every,
                        scales: recording_scales.clone(),
                    }
                } else {
                    SymbolRate::Stream { every }
                };
                (stream.clone(), every, rate)
            }
            None => (demo.clone(), 1, SymbolRate::Stream { every: 1 }),
        };
        let filter = Filter::with_scales(
            stream.clone(),
            prepared.prior.clone_box(),
            &inputs.config,
            prepared.scales.clone(),
            inputs.seed,
        );
        Stepper {
            arms: std::sync::OnceLock::new(),
            times: Arc::new(demo.times.clone()),
            positions: Arc::new(demo.positions.clone()),
            demo,
            stream_interval: stream.sample_interval(),
            stream,
            every,
            rate,
            inputs,
            prepared,
            filter,
            pause_cancel: Arc::new(PauseCancel::default()),
            so_far: None,
            so_far_cache: Vec::new(),
            final_result: None,
            viewer_has: 0,
            filter_s: 0.0,
            defer_symbols: false,
            reading: None,
            read_s_per_sample: None,
            final_tell: None,
        }
    }

    /// For a viewer: read the symbols at once when there are no steps to take
    /// (change-point segmenter).
    pub fn started(mut self) -> Self {
        if self.skips_filter() {
            self.update_symbols();
        }
        self
    }

    /// Carry on over a longer recording of the same log ([`Filter::grow`]): `prior` is
    /// the run's prior built on `demo`.
    /// A thinned stream is thinned again from `demo` (its whole blocks stay as they were),
    /// and `prior` must then be built on it.
    pub fn grow(&mut self, demo: Arc<Demo>, prior: Box<dyn crate::inference::GoalPrior>) {
        self.stream = if self.every > 1 {
            Arc::new(demo.decimated(self.every))
        } else {
            demo.clone()
        };
        self.stream_interval = self.stream.sample_interval();
        self.filter.grow(self.stream.clone(), prior);
        self.times = Arc::new(demo.times.clone());
        self.positions = Arc::new(demo.positions.clone());
        self.demo = demo;
        // Readings so far stay: the samples they were read on are unchanged.
        self.final_result = None;
    }

    /// The prepared prior and scales this stepper runs with.
    pub fn prepared(&self) -> &Prepared {
        &self.prepared
    }

    pub fn pause_cancel(&self) -> Arc<PauseCancel> {
        self.pause_cancel.clone()
    }
    pub fn demo(&self) -> &Arc<Demo> {
        &self.demo
    }
    pub fn inputs(&self) -> &RunInputs {
        &self.inputs
    }
    /// Samples of the recording the filter has run over (it steps `every` at a time).
    pub fn t(&self) -> usize {
        if self.skips_filter() || self.filter.is_done() {
            self.demo.len()
        } else {
            self.filter.t() * self.every
        }
    }
    /// How many of the recording's samples the filter takes as one step (1: every
    /// sample; more when the log is recorded far faster than its motion needs).
    pub fn filter_every(&self) -> usize {
        self.every
    }
    pub fn len(&self) -> usize {
        self.demo.len()
    }
    pub fn is_empty(&self) -> bool {
        self.demo.is_empty()
    }
    pub fn is_done(&self) -> bool {
        self.t() >= self.len()
    }
    /// The filter's reports, one per step (of `filter_every` samples).
    pub fn reports(&self) -> &[StepReport] {
        self.filter.reports()
    }
    /// The weighted cloud of the last step run, borrowed from the filter.
    pub fn particles(&self) -> Option<Particles<'_>> {
        self.filter.particles()
    }

    /// The change-point and rests segmenters read the log without the filter.
    fn skips_filter(&self) -> bool {
        self.inputs.config.segments.segmenter != Segmenter::Filter
    }

    /// Run over up to `n` more samples (at least one step of the filter); stops early at
    /// the end, or when paused or cancelled. Returns the samples run over.
    pub fn step(&mut self, n: usize) -> usize {
        let t0 = Instant::now();
        let before = self.t();
        let n = n.div_ceil(self.every);
        let mut done = 0;
        while done < n
            && !self.pause_cancel.is_paused()
            && !self.pause_cancel.is_cancelled()
            && self.filter.step().is_some()
        {
            done += 1;
        }
        self.filter_s += t0.elapsed().as_secs_f64();
        if !self.defer_symbols {
            self.update_symbols();
        }
        self.t() - before
    }

    fn read_with(&self) -> ReadWith<'_> {
        ReadWith {
            scales: self.filter.scales(),
            config: &self.inputs.config,
            seed: self.inputs.seed,
        }
    }

    /// Tell `f` the share done of the final reading of the symbols, as it goes.
    pub fn tell_final_reading(&mut self, f: FinalTell) {
        self.final_tell = Some(f);
    }

    /// Leave the symbols alone while stepping (`true`): the caller reads them with
    /// [`Stepper::symbols_job`] on its own schedule.
    pub fn defer_symbols(&mut self, on: bool) {
        self.defer_symbols = on;
    }

    /// Go to sample `t` exactly, backwards or forwards (to the step that holds it when
    /// the filter steps several samples at a time).
    pub fn seek(&mut self, t: usize) {
        let t0 = Instant::now();
        self.filter.seek(t / self.every);
        self.viewer_has = self.viewer_has.min(self.t());
        self.filter_s += t0.elapsed().as_secs_f64();
        self.update_symbols();
    }

    fn threshold(&self) -> f64 {
        let cfg = &self.inputs.config;
        let fraction = match cfg.segments.method {
            SymbolMethod::Segments => cfg.segments.candidate_fraction,
            SymbolMethod::Paper => cfg.peaks.dip_fraction,
        };
        fraction * cfg.particles as f64
    }

    /// The last sample before which symbols can no longer change (see the module's rule),
    /// a sample of the recording at the start of a step.
    fn confirmed_frontier(&self) -> usize {
        let cfg = &self.inputs.config;
        let dt = self.stream_interval;
        let to_samples = |s: f64| ((s / dt).round() as usize).max(1);
        let separation = to_samples(cfg.peaks.min_separation_seconds);
        let settle = separation + to_samples(cfg.peaks.smoothing_seconds);
        let n_eff: Vec<f64> = self.filter.reports().iter().map(|r| r.n_eff).collect();
        let t = n_eff.len();
        symbols::find_dips(&n_eff, self.threshold(), separation)
            .into_iter()
            .rfind(|&d| d + settle < t)
            .unwrap_or(0)
            * self.every
    }

    fn update_symbols(&mut self) {
        if self.is_done() {
            if self.final_result.is_none() {
                self.final_result = self.read_symbols(self.len(), true).ok().map(Arc::new);
            }
            self.so_far = self.final_result.clone();
            return;
        }
        // Once the whole log has been read, the result stays in view as the cursor moves.
        if self.final_result.is_some() {
            self.so_far = self.final_result.clone();
            return;
        }
        self.take_finished_reading();
        let frontier = self.confirmed_frontier();
        if frontier == 0 {
            self.so_far = None;
        } else if self.so_far.as_ref().is_none_or(|s| s.upto != frontier) {
            if let Some(hit) = self.so_far_cache.iter().find(|s| s.upto == frontier) {
                self.so_far = Some(hit.clone());
                return;
            }
            // A reading made for a later frontier than a seek back has left is not shown.
            if self.so_far.as_ref().is_some_and(|s| s.upto > frontier) {
                self.so_far = None;
            }
            let expected = self
                .read_s_per_sample
                .map(|c| c * frontier as f64 <= READ_IN_STEP_S)
                .unwrap_or(frontier <= READ_IN_STEP_SAMPLES);
            if expected {
                let t0 = Instant::now();
                let read = self.read_symbols(frontier, false).ok().map(Arc::new);
                self.read_s_per_sample = Some(t0.elapsed().as_secs_f64() / frontier as f64);
                if let Some(s) = read {
                    self.keep_reading(s);
                }
            } else if self.reading.is_none() {
                let job = self.symbols_job_at(frontier);
                let thread = std::thread::spawn(move || job.run());
                self.reading = Some((frontier, Instant::now(), thread));
            }
        }
    }

    /// Take in the reading made on another thread, once it is done.
    fn take_finished_reading(&mut self) {
        if !self
            .reading
            .as_ref()
            .is_some_and(|(_, _, h)| h.is_finished())
        {
            return;
        }
        let (upto, started, handle) = self.reading.take().expect("a reading");
        self.read_s_per_sample = Some(started.elapsed().as_secs_f64() / upto.max(1) as f64);
        if let Ok(Ok(s)) = handle.join() {
            if s.upto <= self.t() {
                self.keep_reading(Arc::new(s));
            }
        }
    }

    /// Show a reading of the symbols so far, and keep it for stepping back to it.
    fn keep_reading(&mut self, s: Arc<SymbolsSoFar>) {
        if self.so_far_cache.len() >= 16 {
            self.so_far_cache.remove(0);
        }
        self.so_far_cache.push(s.clone());
        self.so_far = Some(s);
    }

    /// A reading of the symbols so far is being made on another thread.
    pub fn is_reading(&self) -> bool {
        self.reading.is_some()
    }

    /// Take in a reading made on another thread if it is done, and start the next one
    /// the filter's position calls for; whether the symbols shown changed.
    pub fn refresh_symbols(&mut self) -> bool {
        let before = self.so_far.as_ref().map(|s| s.upto);
        if !self.defer_symbols {
            self.update_symbols();
        }
        self.so_far.as_ref().map(|s| s.upto) != before
    }

    /// The symbols on the recording's first `upto` samples (a step's first sample).
    fn read_symbols(&self, upto: usize, is_final: bool) -> Result<SymbolsSoFar> {
        if !is_final {
            let steps = (upto / self.every).min(self.filter.reports().len());
            let symbols = read_on_stream(
                &self.filter.reports()[..steps],
                &self.stream.prefix(steps),
                &self.demo,
                &self.rate,
                self.read_with(),
                symbols::Tell::nobody(),
            )?;
            return Ok(so_far_of(symbols, upto));
        }
        let tell = match &self.final_tell {
            Some(f) => symbols::Tell::to(f.as_ref()),
            None => symbols::Tell::nobody(),
        };
        let symbols = read_on_stream(
            self.filter.reports(),
            &self.stream,
            &self.demo,
            &self.rate,
            self.read_with(),
            tell,
        )?;
        let program = program::induce(&symbols.trace);
        let score = self.demo.truth.as_ref().map(|truth| {
            scoring::score(
                truth,
                &symbols.trace,
                &symbols.boundaries,
                self.inputs.tolerance,
            )
        });
        Ok(SymbolsSoFar {
            upto,
            is_final,
            listing: program::listing(&program),
            symbols,
            program,
            score,
        })
    }

    fn symbols_job_at(&self, upto: usize) -> SymbolsJob {
        let steps = (upto / self.every).min(self.filter.reports().len());
        SymbolsJob {
            reports: self.filter.reports()[..steps].to_vec(),
            stream: self.stream.prefix(steps),
            full: self.demo.clone(),
            rate: self.rate.clone(),
            scales: self.filter.scales().clone(),
            config: self.inputs.config.clone(),
            seed: self.inputs.seed,
            upto,
        }
    }

    /// A reading of the symbols on the steps confirmed so far, to make on another thread
    /// (with [`Stepper::defer_symbols`]); `None` when the reading in hand is of them.
    pub fn symbols_job(&self) -> Option<SymbolsJob> {
        let frontier = self.confirmed_frontier();
        (frontier > 0 && self.so_far.as_ref().is_none_or(|s| s.upto != frontier))
            .then(|| self.symbols_job_at(frontier))
    }

    /// Take in a reading made by one of this stepper's [`SymbolsJob`]s.
    pub fn set_so_far(&mut self, so_far: SymbolsSoFar) {
        if so_far.upto <= self.t() && self.final_result.is_none() {
            self.so_far = Some(Arc::new(so_far));
        }
    }

    /// The symbols known so far (the final ones after the last step).
    pub fn so_far(&self) -> Option<&Arc<SymbolsSoFar>> {
        self.so_far.as_ref()
    }

    /// Plain data for a viewer: what changed since the last snapshot, cheaply.
    /// The history has a row per sample of the recording: a step's report stands for each
    /// of its samples.
    pub fn snapshot(&mut self) -> Snapshot {
        let reports = self.filter.reports();
        let rows_now = if reports.is_empty() { 0 } else { self.t() };
        let from = self.viewer_has.min(rows_now);
        let new: Vec<&StepReport> = (from..rows_now)
            .map(|r| &reports[(r / self.every).min(reports.len() - 1)])
            .collect();
        let mut map_goal = Vec::with_capacity(new.len() * self.demo.dof());
        for r in &new {
            map_goal.extend_from_slice(&r.map.goal);
        }
        let rows = HistoryRows {
            from,
            n_eff: new.iter().map(|r| r.n_eff).collect(),
            map_goal,
            map_gain: new.iter().map(|r| r.map.gain).collect(),
        };
        self.viewer_has = rows_now;
        Snapshot {
            t: self.t(),
            len: self.len(),
            prior: self.inputs.prior.name(),
            particles: self.inputs.config.particles,
            seed: self.inputs.seed,
            joints: self.demo.joint_names.clone(),
            times: self.times.clone(),
            positions: self.positions.clone(),
            rows,
            threshold: self.threshold(),
            so_far: self.so_far.clone(),
            heaviest: self.heaviest(),
            done: self.is_done(),
            frames: self.demo.images.len(),
            arms: self
                .arms
                .get_or_init(|| {
                    Arc::new(
                        super::arms::parts(&self.demo)
                            .map(|parts| {
                                parts
                                    .iter()
                                    .map(|p| (p.side.name().to_string(), p.columns.clone()))
                                    .collect()
                            })
                            .unwrap_or_default(),
                    )
                })
                .clone(),
        }
    }

    /// The heaviest particles' goals and weights.
    fn heaviest(&self) -> Vec<WeightedGoal> {
        let Some(p) = self.filter.particles() else {
            return Vec::new();
        };
        let d = self.demo.dof();
        let mut order: Vec<usize> = (0..p.n).collect();
        order.sort_by(|&a, &b| p.weights[b].total_cmp(&p.weights[a]).then(a.cmp(&b)));
        order
            .into_iter()
            .take(HEAVIEST)
            .map(|k| WeightedGoal {
                goal: (0..d).map(|j| p.goal(k, j)).collect(),
                weight: p.weight(k),
            })
            .collect()
    }

    /// Run to the end (waiting while paused) and read the result, as a batch run would.
    pub fn finish(self) -> Result<RunResult> {
        self.finish_with_progress(|_| {})
    }

    /// [`Stepper::finish`], telling `progress` every 250 steps of the filter and as the
    /// symbols are read (no symbols so far: the result is read once at the end).
    pub fn finish_with_progress(mut self, mut progress: impl FnMut(Progress)) -> Result<RunResult> {
        if !self.skips_filter() {
            let t0 = Instant::now();
            let total = self.len();
            while !self.filter.is_done() {
                if self.pause_cancel.is_cancelled() {
                    bail!(
                        "the run was cancelled at step {} of {}",
                        self.filter.t(),
                        total
                    );
                }
                if self.pause_cancel.is_paused() {
                    std::thread::sleep(std::time::Duration::from_millis(5));
                    continue;
                }
                while self.filter.step().is_some() && !self.filter.t().is_multiple_of(250) {}
                progress(Progress::Filter {
                    done: self.t(),
                    total,
                });
            }
            self.filter_s += t0.elapsed().as_secs_f64();
        }
        let reports = self.filter.take_reports();
        let progress = std::cell::RefCell::new(progress);
        let symbols_done = |share: f64| (progress.borrow_mut())(Progress::Symbols { share });
        self.result_from(reports, symbols::Tell::to(&symbols_done))
    }

    /// The result of a run that has reached its end, leaving the stepper as it is (to
    /// save it, or step back through it).
    pub fn result(&self) -> Result<RunResult> {
        if !self.is_done() {
            bail!(
                "the run is at step {} of {}: run it to the end first",
                self.t(),
                self.len()
            );
        }
        self.result_from(self.filter.reports().to_vec(), symbols::Tell::nobody())
    }

    fn result_from(&self, reports: Vec<StepReport>, tell: symbols::Tell) -> Result<RunResult> {
        let particles = self.inputs.config.particles;
        let t1 = Instant::now();
        let symbols = read_on_stream(
            &reports,
            &self.stream,
            &self.demo,
            &self.rate,
            self.read_with(),
            tell,
        )?;
        let symbols_s = t1.elapsed().as_secs_f64();
        let reports = if self.every == 1 {
            reports
        } else {
            per_sample(&reports, self.every, self.demo.len())
        };
        let unweighable: Vec<usize> = self
            .filter
            .unweighable_steps()
            .iter()
            .map(|t| t * self.every)
            .collect();
        let warnings = fit_warnings(&reports, &unweighable, &symbols, particles);
        let t2 = Instant::now();
        let program = program::induce(&symbols.trace);
        let induce_s = t2.elapsed().as_secs_f64();
        let t3 = Instant::now();
        let score = self.demo.truth.as_ref().map(|truth| {
            scoring::score(
                truth,
                &symbols.trace,
                &symbols.boundaries,
                self.inputs.tolerance,
            )
        });
        let score_s = t3.elapsed().as_secs_f64();
        Ok(RunResult {
            prior: self.filter.prior_name().to_string(),
            seed: self.inputs.seed,
            samples: self.demo.len(),
            particles,
            derived: self.filter.scales().clone(),
            n_eff: NeffStats::of(&reports),
            symbols,
            program,
            score,
            timings: Timings {
                prior_s: self.prepared.seconds,
                filter_s: self.filter_s,
                symbols_s,
                induce_s,
                score_s,
            },
            warnings,
            reports,
        })
    }
}
