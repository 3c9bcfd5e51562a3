//! The whole pipeline as one object that steps: the filter advances by n steps or seeks
//! to any step (exactly, through its checkpoints), the symbols and program known so far
//! follow it, and a snapshot gives a viewer plain data it can own. [`super::run_prepared`]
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

use super::{fit_warnings, NeffStats, Prepared, PriorSpec, RunResult, Timings};
use crate::eval::{self, Score};
use crate::inference::{CheckedConfig, Filter, Particles, Segmenter, StepReport, SymbolMethod};
use crate::log::{Demo, Frame};
use crate::program::{self, ListingLine, Program};
use crate::symbols::{self, Symbols};
use anyhow::{bail, Result};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// Pause or cancel a stepper from another thread.
#[derive(Debug, Default)]
pub struct Control {
    paused: AtomicBool,
    cancelled: AtomicBool,
}

impl Control {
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

/// What a run is: checked once ([`RunInputs::new`]), then stepped.
#[derive(Debug, Clone)]
pub struct RunInputs {
    pub prior: PriorSpec,
    pub config: CheckedConfig,
    pub seed: u64,
    pub tolerance: usize,
}

/// The symbols and program read on samples `[0, upto)`.
#[derive(Debug, Clone)]
pub struct SoFar {
    pub upto: usize,
    /// Read on the whole log after its last step: the run's result.
    pub is_final: bool,
    pub symbols: Symbols,
    pub program: Program,
    pub listing: Vec<ListingLine>,
    /// Against ground truth, once final.
    pub score: Option<Score>,
}

impl SoFar {
    /// The trace position in force at sample `t`.
    pub fn position_at(&self, t: usize) -> Option<usize> {
        if self.symbols.trace.is_empty() || t >= self.upto && !self.is_final {
            return None;
        }
        Some(self.symbols.boundaries.partition_point(|&b| b <= t))
    }
}

/// A goal of one particle through forward kinematics and the camera, in image pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProjectedGoal {
    pub u: f32,
    pub v: f32,
    pub weight: f32,
}

/// Plain data for a viewer: the run up to step `t`.
#[derive(Debug, Clone)]
pub struct Snapshot {
    /// Steps run (the next step to run).
    pub t: usize,
    pub len: usize,
    pub prior: &'static str,
    pub particles: usize,
    pub seed: u64,
    pub joints: Vec<String>,
    /// Seconds since the first sample, per sample of the log.
    pub times: Arc<Vec<f64>>,
    /// Joint positions of the whole log, row-major.
    pub positions: Arc<Vec<f64>>,
    /// Per step run: N_eff, MAP goal (row-major, `t x dof`), MAP gain.
    pub n_eff: Vec<f64>,
    pub map_goal: Vec<f64>,
    pub map_gain: Vec<f64>,
    /// The filter's candidate-switch threshold on N_eff.
    pub threshold: f64,
    pub so_far: Option<Arc<SoFar>>,
    /// The camera frame at the current step, its saliency (row-major, side `saliency_side`),
    /// and the projections of the heaviest particles' goals.
    pub frame: Option<Arc<Frame>>,
    pub saliency: Option<Arc<Vec<f32>>>,
    pub saliency_side: usize,
    pub projected: Vec<ProjectedGoal>,
    /// With grounding networks loaded: the goal the symbol in force reads off this frame,
    /// projected (symbol, pixel).
    pub grounded: Option<(usize, ProjectedGoal)>,
    pub done: bool,
}

impl Snapshot {
    pub fn dof(&self) -> usize {
        self.joints.len()
    }
}

/// The heaviest particles drawn on the camera image.
const PROJECTED_PARTICLES: usize = 64;

pub struct Stepper {
    demo: Arc<Demo>,
    inputs: RunInputs,
    prepared: Prepared,
    filter: Filter,
    control: Arc<Control>,
    times: Arc<Vec<f64>>,
    positions: Arc<Vec<f64>>,
    so_far: Option<Arc<SoFar>>,
    /// Recent readings by frontier, so stepping back and forth re-reads nothing.
    so_far_cache: Vec<Arc<SoFar>>,
    final_result: Option<Arc<SoFar>>,
    /// The attribution model, for the saliency of the frame in view.
    model: Option<crate::attribution::Model>,
    saliency_cache: Option<(usize, Arc<Vec<f32>>)>,
    /// Every symbol's reading of the frame in view, by frame index: a reading runs the
    /// network over the whole image and solves IK per symbol, and the frame in view
    /// changes far less often than snapshots are taken.
    grounding_cache: Option<(usize, Arc<Vec<crate::grounding::GoalReading>>)>,
    grounding: Option<crate::grounding::Grounding>,
    filter_s: f64,
}

impl Stepper {
    /// Prepare the prior (for attribution, its saliency maps: the slow part) and start.
    pub fn new(demo: Arc<Demo>, inputs: RunInputs) -> Result<Self> {
        let prepared = Prepared::new(&demo, &inputs)?;
        Ok(Self::with_prepared(demo, inputs, prepared).started())
    }

    pub fn with_prepared(demo: Arc<Demo>, inputs: RunInputs, prepared: Prepared) -> Self {
        let filter = Filter::with_scales(
            demo.clone(),
            prepared.prior.clone_box(),
            &inputs.config,
            prepared.scales.clone(),
            inputs.seed,
        );
        Stepper {
            times: Arc::new(demo.times.clone()),
            positions: Arc::new(demo.positions.clone()),
            demo,
            inputs,
            prepared,
            filter,
            control: Arc::new(Control::default()),
            so_far: None,
            so_far_cache: Vec::new(),
            final_result: None,
            model: None,
            saliency_cache: None,
            grounding_cache: None,
            grounding: None,
            filter_s: 0.0,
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

    /// Show the saliency of the frame in view with this model.
    pub fn set_saliency_model(&mut self, model: crate::attribution::Model) {
        self.model = Some(model);
    }

    /// Show the goal the symbol in force reads off the frame in view.
    pub fn set_grounding(&mut self, grounding: crate::grounding::Grounding) {
        self.grounding = Some(grounding);
        self.grounding_cache = None;
    }

    fn grounded_goal(
        &mut self,
        sample: usize,
        frame_index: Option<usize>,
        frame: Option<&Arc<Frame>>,
    ) -> Option<(usize, ProjectedGoal)> {
        let (i, f, grounding) = (frame_index?, frame?, self.grounding.as_ref()?);
        let cam = self.demo.camera.as_ref()?;
        let so_far = self.so_far.as_ref()?;
        let symbol = *so_far.symbols.trace.get(so_far.position_at(sample)?)?;
        let readings = match &self.grounding_cache {
            Some((at, r)) if *at == i => r.clone(),
            _ => {
                let r = Arc::new(grounding.readings(&self.demo.robot, cam, &f.rgb).ok()?);
                self.grounding_cache = Some((i, r.clone()));
                r
            }
        };
        let reading = readings.get(symbol)?;
        // A symbol whose object this frame hides (the arm over it) has no goal to show.
        if reading.not_found.is_some() {
            return None;
        }
        let q = &reading.goal;
        let (u, v) = cam
            .project(&self.demo.robot.chain.tool_position(q))
            .pixel()?;
        Some((
            symbol,
            ProjectedGoal {
                u: u as f32,
                v: v as f32,
                weight: 1.0,
            },
        ))
    }

    pub fn control(&self) -> Arc<Control> {
        self.control.clone()
    }
    pub fn demo(&self) -> &Arc<Demo> {
        &self.demo
    }
    pub fn inputs(&self) -> &RunInputs {
        &self.inputs
    }
    /// Steps run so far.
    pub fn t(&self) -> usize {
        if self.skips_filter() {
            self.demo.len()
        } else {
            self.filter.t()
        }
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

    /// Run up to `n` steps; stops early at the end, or when paused or cancelled. Returns
    /// the steps run.
    pub fn step(&mut self, n: usize) -> usize {
        let t0 = Instant::now();
        let mut done = 0;
        while done < n
            && !self.control.is_paused()
            && !self.control.is_cancelled()
            && self.filter.step().is_some()
        {
            done += 1;
        }
        self.filter_s += t0.elapsed().as_secs_f64();
        self.update_symbols();
        done
    }

    /// Go to step `t` exactly, backwards or forwards.
    pub fn seek(&mut self, t: usize) {
        let t0 = Instant::now();
        self.filter.seek(t);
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

    /// The last sample before which symbols can no longer change (see the module's rule).
    fn confirmed_frontier(&self) -> usize {
        let cfg = &self.inputs.config;
        let dt = self.demo.sample_interval();
        let to_samples = |s: f64| ((s / dt).round() as usize).max(1);
        let separation = to_samples(cfg.peaks.min_separation_seconds);
        let settle = separation + to_samples(cfg.peaks.smoothing_seconds);
        let n_eff: Vec<f64> = self.filter.reports().iter().map(|r| r.n_eff).collect();
        let t = n_eff.len();
        symbols::find_dips(&n_eff, self.threshold(), separation)
            .into_iter()
            .rfind(|&d| d + settle < t)
            .unwrap_or(0)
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
        let frontier = self.confirmed_frontier();
        if frontier == 0 {
            self.so_far = None;
        } else if self.so_far.as_ref().is_none_or(|s| s.upto != frontier) {
            if let Some(hit) = self.so_far_cache.iter().find(|s| s.upto == frontier) {
                self.so_far = Some(hit.clone());
                return;
            }
            self.so_far = self.read_symbols(frontier, false).ok().map(Arc::new);
            if let Some(s) = &self.so_far {
                if self.so_far_cache.len() >= 16 {
                    self.so_far_cache.remove(0);
                }
                self.so_far_cache.push(s.clone());
            }
        }
    }

    fn read_symbols(&self, upto: usize, is_final: bool) -> Result<SoFar> {
        let cfg = &self.inputs.config;
        let reports = &self.filter.reports()[..upto.min(self.filter.reports().len())];
        let symbols = if is_final {
            symbols::extract(
                reports,
                &self.demo,
                self.filter.scales(),
                cfg,
                self.inputs.seed,
            )?
        } else {
            symbols::extract(
                reports,
                &self.demo.prefix(upto),
                self.filter.scales(),
                cfg,
                self.inputs.seed,
            )?
        };
        let program = program::induce(&symbols.trace);
        let score = if is_final {
            self.demo.truth.as_ref().map(|truth| {
                eval::score(
                    truth,
                    &symbols.trace,
                    &symbols.boundaries,
                    self.inputs.tolerance,
                )
            })
        } else {
            None
        };
        Ok(SoFar {
            upto,
            is_final,
            listing: program::listing(&program),
            symbols,
            program,
            score,
        })
    }

    /// The symbols known so far (the final ones after the last step).
    pub fn so_far(&self) -> Option<&Arc<SoFar>> {
        self.so_far.as_ref()
    }

    /// Plain data for a viewer. Computes the saliency of the frame in view when a model
    /// is set (cached per frame).
    pub fn snapshot(&mut self) -> Snapshot {
        let t = self.t();
        let d = self.demo.dof();
        let sample = t.saturating_sub(1).min(self.len().saturating_sub(1));
        let time = self.times.get(sample).copied().unwrap_or(0.0);
        let frame_index = self.demo.images.index_at(time);
        let frame = frame_index.and_then(|i| self.demo.images.frame(i).ok());
        let grounded = self.grounded_goal(sample, frame_index, frame.as_ref());
        let reports = self.filter.reports();
        let mut map_goal = Vec::with_capacity(reports.len() * d);
        for r in reports {
            map_goal.extend_from_slice(&r.map.goal);
        }
        let saliency = match (&self.model, frame_index, &frame) {
            (Some(model), Some(i), Some(f)) => match &self.saliency_cache {
                Some((j, map)) if *j == i => Some(map.clone()),
                _ => {
                    let theta: Vec<f32> = self
                        .demo
                        .position(sample)
                        .iter()
                        .map(|&x| x as f32)
                        .collect();
                    let map = model
                        .saliency(&crate::attribution::image_input(f), &theta)
                        .ok()
                        .map(Arc::new);
                    if let Some(m) = &map {
                        self.saliency_cache = Some((i, m.clone()));
                    }
                    map
                }
            },
            _ => None,
        };
        Snapshot {
            t,
            len: self.len(),
            prior: self.inputs.prior.name(),
            particles: self.inputs.config.particles,
            seed: self.inputs.seed,
            joints: self.demo.joint_names.clone(),
            times: self.times.clone(),
            positions: self.positions.clone(),
            n_eff: reports.iter().map(|r| r.n_eff).collect(),
            map_gain: reports.iter().map(|r| r.map.gain).collect(),
            map_goal,
            threshold: self.threshold(),
            so_far: self.so_far.clone(),
            frame,
            saliency,
            saliency_side: crate::attribution::INPUT_SIZE,
            projected: self.projected_goals(),
            grounded,
            done: self.is_done(),
        }
    }

    /// The heaviest particles' goals as image pixels, where the camera sees them.
    fn projected_goals(&self) -> Vec<ProjectedGoal> {
        let (Some(p), Some(cam)) = (self.filter.particles(), self.demo.camera.as_ref()) else {
            return Vec::new();
        };
        let d = self.demo.dof();
        let mut order: Vec<usize> = (0..p.n).collect();
        order.sort_by(|&a, &b| p.weights[b].total_cmp(&p.weights[a]).then(a.cmp(&b)));
        let mut q = vec![0.0; d];
        order
            .into_iter()
            .take(PROJECTED_PARTICLES)
            .filter_map(|k| {
                for (j, x) in q.iter_mut().enumerate() {
                    *x = p.goal(k, j);
                }
                let (u, v) = cam
                    .project(&self.demo.robot.chain.tool_position(&q))
                    .pixel()?;
                Some(ProjectedGoal {
                    u: u as f32,
                    v: v as f32,
                    weight: p.weight(k) as f32,
                })
            })
            .collect()
    }

    /// Run to the end (waiting while paused) and read the result, as a batch run would.
    pub fn finish(self) -> Result<RunResult> {
        self.finish_with_progress(|_, _| {})
    }

    /// [`Stepper::finish`] with `progress(done, total)` every 250 steps (no symbols so
    /// far: the result is read once at the end).
    pub fn finish_with_progress(
        mut self,
        mut progress: impl FnMut(usize, usize),
    ) -> Result<RunResult> {
        if !self.skips_filter() {
            let t0 = Instant::now();
            let total = self.len();
            while !self.filter.is_done() {
                if self.control.is_cancelled() {
                    bail!(
                        "the run was cancelled at step {} of {}",
                        self.filter.t(),
                        total
                    );
                }
                if self.control.is_paused() {
                    std::thread::sleep(std::time::Duration::from_millis(5));
                    continue;
                }
                while self.filter.step().is_some() && !self.filter.t().is_multiple_of(250) {}
                progress(self.filter.t(), total);
            }
            self.filter_s += t0.elapsed().as_secs_f64();
        }
        self.into_result()
    }

    fn into_result(mut self) -> Result<RunResult> {
        let reports = self.filter.take_reports();
        self.result_from(reports)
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
        self.result_from(self.filter.reports().to_vec())
    }

    fn result_from(&self, reports: Vec<StepReport>) -> Result<RunResult> {
        let cfg = self.inputs.config.clone();
        let t1 = Instant::now();
        let symbols = symbols::extract(
            &reports,
            &self.demo,
            self.filter.scales(),
            &cfg,
            self.inputs.seed,
        )?;
        let symbols_s = t1.elapsed().as_secs_f64();
        let warnings = fit_warnings(
            &reports,
            self.filter.unweighable_steps(),
            &symbols,
            cfg.particles,
        );
        let t2 = Instant::now();
        let program = program::induce(&symbols.trace);
        let induce_s = t2.elapsed().as_secs_f64();
        let t3 = Instant::now();
        let score = self.demo.truth.as_ref().map(|truth| {
            eval::score(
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
            particles: cfg.particles,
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
