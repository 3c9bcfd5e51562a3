mod kernels;

use super::config::{CheckedConfig, Config, DerivedScales, Resampling};
use super::normal::NoiseStream;
use super::prior::GoalPrior;
use crate::log::Demo;
use anyhow::Result;
use kernels::{dot, gather_row, weigh_block, SharedSlice};
use rand::{Rng, RngCore, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::sync::Arc;

/// Particles per block in the propagate-and-weigh loop (a multiple of the normal
/// batch of 8); its jitters, 9 x 256 doubles for 8 joints, fit in L1.
const BLOCK: usize = 256;

/// Blocks from which a step is split across threads: below it, waking the pool costs
/// more than the work.
const PARALLEL_BLOCKS: usize = 8;

/// A proportional controller: goal θd and gain k (u = k (θd − θ)).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Controller {
    pub goal: Vec<f64>,
    pub gain: f64,
}

/// What one filter step found.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct StepReport {
    pub t: usize,
    /// Effective sample size 1 / Σ w² of the normalised weights, before resampling.
    pub n_eff: f64,
    /// log p(u_t | u_0..t-1): the log mean likelihood of the step.
    pub log_likelihood: f64,
    /// The particle of highest weight.
    pub map: Controller,
    /// Weighted mean of goals and gains.
    pub mean: Controller,
    /// How many particles drew a new goal from the prior this step.
    pub switched: usize,
}

/// The filter's complete state between steps: enough to replay exactly.
#[derive(Clone)]
struct State {
    t: usize,
    /// Joint-major: goal of particle k for joint j at `j * N + k`, so that the hot loops
    /// run over particles with unit stride and vectorise.
    goals: Vec<f64>,
    gains: Vec<f64>,
    rng: Xoshiro256PlusPlus,
}

/// The particles of one step, borrowed from the filter.
#[derive(Debug, Clone, Copy)]
pub struct Particles<'a> {
    pub n: usize,
    pub goals: &'a [f64],
    pub gains: &'a [f64],
    pub weights: &'a [f64],
    pub weight_sum: f64,
}

impl Particles<'_> {
    pub fn goal(&self, k: usize, j: usize) -> f64 {
        self.goals[j * self.n + k]
    }
    /// Normalised weight of particle `k`.
    pub fn weight(&self, k: usize) -> f64 {
        self.weights[k] / self.weight_sum
    }
}

/// The most memory all of a run's checkpoints may take together.
pub const CHECKPOINT_BUDGET_BYTES: usize = 16 << 20;

/// Checkpoint spacing for a demo of `len` steps: at least `every`, and wide enough that
/// the checkpoints (N x (d + 1) numbers each) fit the budget. Seeking replays at most
/// this many steps.
pub fn checkpoint_spacing(every: usize, len: usize, particles: usize, dof: usize) -> usize {
    let state = particles * (dof + 1) * 8 + 64;
    let fit = CHECKPOINT_BUDGET_BYTES / state.max(1);
    every.max(len.div_ceil(fit.max(1)))
}

/// Bytes a filter of `particles` over a demo of `len` steps and `dof` joints holds at
/// its peak, from the same sizes [`Filter::with_scales`] allocates: the particle arrays
/// (current and next generation, weights, ancestors, switch lists), the checkpoints and
/// one report per step. Saturates instead of overflowing, for absurd counts.
pub fn filter_bytes(particles: usize, dof: usize, len: usize, checkpoint_every: usize) -> u64 {
    let (n, d, len) = (particles as u64, dof as u64, len as u64);
    let f64s = |count: u64| count.saturating_mul(8);
    // Goals and next goals, gains and next gains, weights, ancestors; the switch list
    // and the prior's goals for up to a tenth switching. (The initial draw's rows are
    // freed before the next generation's arrays are first written, and untouched
    // capacity is not resident: neither adds to the peak.)
    let particles_now =
        f64s(n.saturating_mul(2 * d + 4)).saturating_add(f64s((n / 10).saturating_mul(d + 1)));
    let state = f64s(n.saturating_mul(d + 1)).saturating_add(64);
    let spacing = checkpoint_spacing(checkpoint_every, len as usize, particles, dof) as u64;
    let checkpoints = state.saturating_mul(1 + len / spacing.max(1));
    // Each report: the struct and two controllers' goals, each a heap block with the
    // allocator's header.
    let report = std::mem::size_of::<StepReport>() as u64 + 2 * (f64s(d).next_multiple_of(16) + 16);
    particles_now
        .saturating_add(checkpoints)
        .saturating_add(report.saturating_mul(len))
}

/// Sequential importance resampling over controllers (paper, Algorithm 1), one step at a
/// time. Checkpoints let any earlier step be revisited: `seek` restores the nearest one
/// and replays, giving bit-identical reports.
pub struct Filter {
    demo: Arc<Demo>,
    prior: Box<dyn GoalPrior>,
    cfg: Config,
    scales: DerivedScales,
    state: State,
    checkpoints: Vec<State>,
    /// Every step's report reached so far; those from `state.t` on are kept after a seek
    /// back (a replay gives the same bits), so a seek forward over them replays from the
    /// nearest checkpoint, not from where the filter stands.
    reports: Vec<StepReport>,
    // Per-step scratch, kept to avoid allocation in the hot loop. `logw` holds log
    // likelihoods, then unnormalised weights.
    logw: Vec<f64>,
    new_goals: Vec<f64>,
    new_gains: Vec<f64>,
    noise: Vec<f64>,
    switching: Vec<usize>,
    ancestors: Vec<usize>,
    /// Goals the prior drew for this step's switching particles, row-major.
    switch_goals: Vec<f64>,
    /// Gains redrawn for this step's switching particles, in particle order.
    redrawn_gains: Vec<f64>,
    /// Per block: the highest log likelihood and its particle; then the weight sums.
    block_best: Vec<(f64, usize)>,
    block_sums: Vec<(f64, f64)>,
    simd: bool,
    /// Sum of the unnormalised weights in `logw` after a step.
    weight_sum: f64,
    /// Steps at which no particle could be weighed (non-finite likelihood everywhere).
    unweighable: Vec<usize>,
    /// Steps between checkpoints: the configured spacing, widened on long demos so that
    /// all checkpoints together stay within [`CHECKPOINT_BUDGET_BYTES`].
    checkpoint_every: usize,
    half_inv_var: Vec<f64>,
    log_norm: f64,
}

impl Filter {
    pub fn new(
        demo: Arc<Demo>,
        prior: Box<dyn GoalPrior>,
        cfg: &CheckedConfig,
        seed: u64,
    ) -> Result<Self> {
        let scales = DerivedScales::derive(&demo, cfg)?;
        Ok(Self::with_scales(demo, prior, cfg, scales, seed))
    }

    pub fn with_scales(
        demo: Arc<Demo>,
        mut prior: Box<dyn GoalPrior>,
        cfg: &CheckedConfig,
        scales: DerivedScales,
        seed: u64,
    ) -> Self {
        let (n, d) = (cfg.particles, demo.dof());
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let mut rows = vec![0.0; n * d];
        prior.sample(&demo, 0, &mut rng, &mut rows);
        let goals = (0..d * n).map(|i| rows[(i % n) * d + i / n]).collect();
        let (lo, hi) = scales.gain_range;
        let gains = (0..n)
            .map(|_| (rng.gen_range(lo.ln()..=hi.ln())).exp())
            .collect();
        let half_inv_var = scales.control_noise.iter().map(|s| 0.5 / (s * s)).collect();
        let log_norm = -scales
            .control_noise
            .iter()
            .map(|s| (s * (2.0 * std::f64::consts::PI).sqrt()).ln())
            .sum::<f64>();
        let state = State {
            t: 0,
            goals,
            gains,
            rng,
        };
        let demo_len = demo.len();
        Filter {
            demo,
            prior,
            cfg: cfg.config().clone(),
            scales,
            checkpoints: vec![state.clone()],
            state,
            reports: Vec::with_capacity(demo_len),
            logw: vec![0.0; n],
            new_goals: vec![0.0; n * d],
            new_gains: vec![0.0; n],
            noise: vec![0.0; (d + 1) * BLOCK.min(n)],
            switching: Vec::with_capacity(n),
            ancestors: vec![0; n],
            switch_goals: Vec::with_capacity(n * d / 10 + d),
            redrawn_gains: Vec::new(),
            block_best: Vec::with_capacity(n.div_ceil(BLOCK)),
            block_sums: Vec::with_capacity(n.div_ceil(BLOCK)),
            simd: true,
            weight_sum: 0.0,
            unweighable: Vec::new(),
            checkpoint_every: checkpoint_spacing(cfg.checkpoint_every, demo_len, n, d),
            half_inv_var,
            log_norm,
        }
    }

    pub fn demo(&self) -> &Arc<Demo> {
        &self.demo
    }

    /// Carry on over a longer recording of the same demonstration (a log still being
    /// written): `demo` must start with the samples already stepped through, with the
    /// same joints, and `prior` must be this run's prior built on it. Steps already run
    /// stay as they are.
    pub fn grow(&mut self, demo: Arc<Demo>, prior: Box<dyn GoalPrior>) {
        assert_eq!(demo.joint_names, self.demo.joint_names, "same joints");
        assert!(demo.len() >= self.state.t, "no shorter than the steps run");
        self.demo = demo;
        self.prior = prior;
    }

    pub fn config(&self) -> &Config {
        &self.cfg
    }
    pub fn scales(&self) -> &DerivedScales {
        &self.scales
    }
    pub fn prior_name(&self) -> &'static str {
        self.prior.name()
    }
    /// The next step to run.
    pub fn t(&self) -> usize {
        self.state.t
    }
    pub fn is_done(&self) -> bool {
        self.state.t >= self.demo.len()
    }
    /// The reports of the steps run (before `t()`).
    pub fn reports(&self) -> &[StepReport] {
        &self.reports[..self.state.t]
    }
    /// Hand over the reports of the steps run without copying them.
    pub fn take_reports(&mut self) -> Vec<StepReport> {
        self.reports.truncate(self.state.t);
        std::mem::take(&mut self.reports)
    }
    /// Steps between checkpoints in this run.
    pub fn checkpoint_every(&self) -> usize {
        self.checkpoint_every
    }
    /// Steps run so far at which no particle gave the observation a finite likelihood.
    pub fn unweighable_steps(&self) -> &[usize] {
        let run = self.unweighable.partition_point(|&s| s < self.state.t);
        &self.unweighable[..run]
    }
    /// Gains of all particles after the last resampling.
    pub fn gains(&self) -> &[f64] {
        &self.state.gains
    }

    /// The weighted cloud of the last step run (before its resampling), borrowed: goals
    /// joint-major (`goals[j * n + k]`), gains and unnormalised weights per particle.
    /// `None` before the first step.
    pub fn particles(&self) -> Option<Particles<'_>> {
        (self.state.t > 0).then_some(Particles {
            n: self.cfg.particles,
            goals: &self.new_goals,
            gains: &self.new_gains,
            weights: &self.logw,
            weight_sum: self.weight_sum,
        })
    }

    /// Run one step; `None` at the end of the demonstration.
    pub fn step(&mut self) -> Option<&StepReport> {
        if self.is_done() {
            return None;
        }
        let report = self.advance_dispatch();
        self.state.t += 1;
        if self.state.t.is_multiple_of(self.checkpoint_every)
            && self.checkpoints.last().is_none_or(|c| c.t < self.state.t)
        {
            self.checkpoints.push(self.state.clone());
        }
        let t = self.state.t - 1;
        if t < self.reports.len() {
            debug_assert!(self.reports[t] == report, "a replay gives the same report");
            self.reports[t] = report;
        } else {
            self.reports.push(report);
        }
        self.reports.get(t)
    }

    /// The CPU-specific build of [`Self::advance`]: AVX2 where the CPU has it (wider
    /// vectors for the per-particle loops; no FMA, so every result is bit-identical to
    /// the portable build).
    fn advance_dispatch(&mut self) -> StepReport {
        #[cfg(target_arch = "x86_64")]
        if self.simd && std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: AVX2 is present, checked just above.
            return unsafe { self.advance_avx2() };
        }
        self.advance()
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn advance_avx2(&mut self) -> StepReport {
        self.advance()
    }

    /// Whether a step's blocks, weights and resampled rows are split across threads:
    /// from [`PARALLEL_BLOCKS`] blocks, with more than one thread to run them.
    fn parallel(&self) -> bool {
        self.cfg.particles.div_ceil(BLOCK) >= PARALLEL_BLOCKS && rayon::current_num_threads() > 1
    }

    /// Use CPU-specific vector code where available (the default). Off gives the
    /// portable code path, to check that results do not depend on the CPU.
    pub fn set_simd(&mut self, on: bool) {
        self.simd = on;
    }

    /// One step of Algorithm 1 at `self.state.t`: propagate, weigh, report, resample.
    #[inline(always)]
    fn advance(&mut self) -> StepReport {
        let parallel = self.parallel();
        let t = self.state.t;
        let d = self.demo.dof();
        let n = self.cfg.particles;
        let noise_seed = self.draw_switches(t);
        let (map_k, mut max) = self.propagate_and_weigh(t, noise_seed, parallel);
        let switched = self.switching.len();
        // No particle gives the observation a finite likelihood (an absurd value in the
        // log): the step carries no information, so every particle keeps equal weight.
        let unweighable = !max.is_finite();
        if unweighable {
            self.logw.fill(0.0);
            max = 0.0;
            // A replay of a step already reported has it listed.
            if t >= self.reports.len() {
                self.unweighable.push(t);
            }
        }
        let (sum, sum_sq) = self.weight_sums(max, parallel);
        let log_likelihood = if unweighable {
            f64::NEG_INFINITY
        } else {
            max + sum.ln() - (n as f64).ln() + self.log_norm
        };
        self.weight_sum = sum;
        let map = Controller {
            goal: (0..d).map(|j| self.state.goals[j * n + map_k]).collect(),
            gain: self.state.gains[map_k],
        };
        // Resampling reads every goal once more; the weighted means are taken on the way.
        let mean = self.resample();
        StepReport {
            t,
            n_eff: sum * sum / sum_sq,
            log_likelihood,
            map,
            mean,
            switched,
        }
    }

    /// The step's random draws, in a fixed order: switch decisions, the prior's goals for
    /// the particles that switched, the seed of every jitter, then redrawn gains. Returns
    /// the jitters' seed.
    #[inline(always)]
    fn draw_switches(&mut self, t: usize) -> u64 {
        let n = self.cfg.particles;
        let d = self.demo.dof();
        let p = self.cfg.switch_probability;
        let state = &mut self.state;
        self.switching.clear();
        if p >= 1.0 {
            self.switching.extend(0..n);
        } else if p > 0.0 {
            // Independent Bernoulli(p) trials, drawn as geometric gaps between switches:
            // about pN random numbers instead of N.
            let log_q = (1.0 - p).ln();
            let mut k = 0usize;
            loop {
                let gap = ((1.0 - state.rng.gen::<f64>()).ln() / log_q).floor();
                if gap >= (n - k) as f64 {
                    break;
                }
                k += gap as usize;
                self.switching.push(k);
                k += 1;
                if k >= n {
                    break;
                }
            }
        }
        // The prior answers every switching particle of the step at once (Algorithm 2
        // weighs a batch of candidates per step).
        self.switch_goals.resize(self.switching.len() * d, 0.0);
        if !self.switching.is_empty() {
            self.prior
                .sample(&self.demo, t, &mut state.rng, &mut self.switch_goals);
        }
        // The jitters come from one stream per block, seeded from the filter's RNG, so a
        // step is still replayed exactly from a checkpoint and blocks can run on any
        // thread in any order with the same result.
        let noise_seed = state.rng.next_u64();
        // A new controller brings its own gain (paper: the gain is redrawn at a switch),
        // log-uniform over the derived range; drawn here, in particle order, so that the
        // blocks share no RNG.
        self.redrawn_gains.clear();
        if self.cfg.switch_redraws_gain {
            let (lo, hi) = self.scales.gain_range;
            for _ in 0..self.switching.len() {
                let g = state.rng.gen_range(lo.ln()..=hi.ln()).exp();
                self.redrawn_gains.push(g);
            }
        }
        noise_seed
    }

    /// Propagate every particle and weigh it against sample `t`, block by block; returns
    /// the MAP particle (the first of the highest weights) and its log weight.
    #[inline(always)]
    fn propagate_and_weigh(&mut self, t: usize, noise_seed: u64, parallel: bool) -> (usize, f64) {
        let n = self.cfg.particles;
        let d = self.demo.dof();
        let blocks = n.div_ceil(BLOCK);
        let shared = BlockInputs {
            n,
            d,
            theta: self.demo.position(t),
            u: self.demo.velocity(t),
            noise_seed,
            simd: self.simd,
            goals: SharedSlice::new(&mut self.state.goals),
            gains: SharedSlice::new(&mut self.state.gains),
            logw: SharedSlice::new(&mut self.logw),
            switching: &self.switching,
            switch_goals: &self.switch_goals,
            redrawn_gains: &self.redrawn_gains,
            goal_jitter: &self.scales.goal_jitter,
            gain_jitter: self.scales.gain_jitter,
            half_inv_var: &self.half_inv_var,
        };
        let scratch_len = (d + 1) * BLOCK.min(n);
        self.block_best.clear();
        if parallel {
            use rayon::prelude::*;
            (0..blocks)
                .into_par_iter()
                .map_init(
                    || vec![0.0; scratch_len],
                    |z, b| {
                        // SAFETY: each block index is visited once, and blocks touch
                        // disjoint particles.
                        unsafe { shared.propagate_and_weigh(b, z) }
                    },
                )
                .collect_into_vec(&mut self.block_best);
        } else {
            for b in 0..blocks {
                // SAFETY: as above; one block at a time.
                let best = unsafe { shared.propagate_and_weigh(b, &mut self.noise) };
                self.block_best.push(best);
            }
        }
        let (mut map_k, mut max) = (0, f64::NEG_INFINITY);
        for &(m, k) in &self.block_best {
            if m > max {
                max = m;
                map_k = k;
            }
        }
        (map_k, max)
    }

    /// Unnormalised weights (relative to `max`) and their sum and sum of squares;
    /// resampling works with these. Per block, in block order, so the sums are the same
    /// on any number of threads.
    #[inline(always)]
    fn weight_sums(&mut self, max: f64, parallel: bool) -> (f64, f64) {
        let simd = self.simd;
        let weigh = |w: &mut [f64]| weigh_block(w, max, simd);
        if parallel {
            use rayon::prelude::*;
            self.logw
                .par_chunks_mut(BLOCK)
                .map(weigh)
                .collect_into_vec(&mut self.block_sums);
        } else {
            self.block_sums.clear();
            self.block_sums
                .extend(self.logw.chunks_mut(BLOCK).map(weigh));
        }
        let (mut sum, mut sum_sq) = (0.0, 0.0);
        for &(s, s2) in &self.block_sums {
            sum += s;
            sum_sq += s2;
        }
        (sum, sum_sq)
    }

    /// Draw the next generation; returns the weighted mean controller of this one.
    #[inline(always)]
    fn resample(&mut self) -> Controller {
        let parallel = self.parallel();
        let n = self.cfg.particles;
        let d = self.demo.dof();
        let rng = &mut self.state.rng;
        let w = &self.logw;
        match self.cfg.resampling {
            Resampling::Systematic => {
                let step = self.weight_sum / n as f64;
                let mut u = rng.gen::<f64>() * step;
                let mut cum = w[0];
                let mut i = 0;
                for a in self.ancestors.iter_mut() {
                    while u > cum && i < n - 1 {
                        i += 1;
                        cum += w[i];
                    }
                    *a = i;
                    u += step;
                }
            }
            Resampling::Multinomial => {
                let mut cdf = Vec::with_capacity(n);
                let mut c = 0.0;
                for x in w {
                    c += x;
                    cdf.push(c);
                }
                for a in self.ancestors.iter_mut() {
                    let r = rng.gen::<f64>() * c;
                    *a = cdf.partition_point(|x| *x < r).min(n - 1);
                }
            }
        }
        let sum = self.weight_sum;
        let ancestors = &self.ancestors;
        let goals = &self.state.goals;
        // One joint's row at a time: each row's mean and gather is the same computation
        // on any thread.
        let simd = self.simd;
        let row = |(j, dst): (usize, &mut [f64])| {
            gather_row(&goals[j * n..(j + 1) * n], dst, ancestors, w, simd) / sum
        };
        let mut mean_goal = Vec::with_capacity(d);
        if parallel {
            use rayon::prelude::*;
            self.new_goals[..n * d]
                .par_chunks_mut(n)
                .enumerate()
                .map(row)
                .collect_into_vec(&mut mean_goal);
        } else {
            mean_goal.extend(self.new_goals[..n * d].chunks_mut(n).enumerate().map(row));
        }
        let mean_gain = dot(&self.state.gains, w) / sum;
        for (dst, &a) in self.new_gains.iter_mut().zip(&self.ancestors) {
            *dst = self.state.gains[a];
        }
        std::mem::swap(&mut self.state.goals, &mut self.new_goals);
        std::mem::swap(&mut self.state.gains, &mut self.new_gains);
        Controller {
            goal: mean_goal,
            gain: mean_gain,
        }
    }

    /// Run to the end, calling `progress(done, total)` now and then.
    pub fn run(&mut self, mut progress: impl FnMut(usize, usize)) -> &[StepReport] {
        let total = self.demo.len();
        while self.step().is_some() {
            if self.state.t.is_multiple_of(250) {
                progress(self.state.t, total);
            }
        }
        progress(total, total);
        self.reports()
    }

    /// Go to step `t` (the next step to run becomes `t`), backwards or forwards.
    pub fn seek(&mut self, t: usize) {
        let t = t.min(self.demo.len());
        // Replay at least one step, so the cloud of step t - 1 is the one in view.
        let cp = self
            .checkpoints
            .iter()
            .rev()
            .find(|c| c.t < t || c.t == 0)
            .expect("the initial checkpoint is at t = 0");
        if t < self.state.t || cp.t > self.state.t {
            self.state = cp.clone();
        }
        while self.state.t < t {
            self.step();
        }
    }
}

// SAFETY: the slice is borrowed mutably for 'a, and users write disjoint ranges only
// (see `part`).
unsafe impl Send for SharedSlice<'_> {}
unsafe impl Sync for SharedSlice<'_> {}

/// What every block of a step reads, and the particle arrays it writes its part of.
struct BlockInputs<'a> {
    n: usize,
    d: usize,
    theta: &'a [f64],
    u: &'a [f64],
    noise_seed: u64,
    simd: bool,
    goals: SharedSlice<'a>,
    gains: SharedSlice<'a>,
    logw: SharedSlice<'a>,
    switching: &'a [usize],
    switch_goals: &'a [f64],
    redrawn_gains: &'a [f64],
    goal_jitter: &'a [f64],
    gain_jitter: f64,
    half_inv_var: &'a [f64],
}

/// The noise seed of block `b`: the step's own for block 0, so a filter of one block
/// draws exactly what it did before blocks had their own streams; a mixed one for the
/// others, so that no two streams overlap.
fn block_seed(seed: u64, b: usize) -> u64 {
    if b == 0 {
        return seed;
    }
    // MurmurHash3's 64-bit finaliser over the seed and the block index.
    let mut x = seed ^ (b as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    x ^= x >> 33;
    x = x.wrapping_mul(0xFF51_AFD7_ED55_8CCD);
    x ^= x >> 33;
    x = x.wrapping_mul(0xC4CE_B9FE_1A85_EC53);
    x ^ (x >> 33)
}

impl BlockInputs<'_> {
    /// Jitter, switch and weigh the particles of block `b`; returns the block's highest
    /// log likelihood and the first particle that has it. `z` is scratch of at least
    /// (d + 1) x block length.
    ///
    /// # Safety
    /// No two calls with the same `b` may run at once.
    unsafe fn propagate_and_weigh(&self, b: usize, z: &mut [f64]) -> (f64, usize) {
        #[cfg(target_arch = "x86_64")]
        if self.simd && std::arch::is_x86_feature_detected!("avx2") {
            return self.propagate_and_weigh_avx2(b, z);
        }
        self.propagate_and_weigh_portable(b, z)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn propagate_and_weigh_avx2(&self, b: usize, z: &mut [f64]) -> (f64, usize) {
        self.propagate_and_weigh_portable(b, z)
    }

    #[inline(always)]
    unsafe fn propagate_and_weigh_portable(&self, b: usize, z: &mut [f64]) -> (f64, usize) {
        let (n, d) = (self.n, self.d);
        let k0 = b * BLOCK;
        let k1 = (k0 + BLOCK).min(n);
        let len = k1 - k0;
        let z = &mut z[..(d + 1) * len];
        let mut noise = NoiseStream::new(block_seed(self.noise_seed, b));
        if !self.simd {
            noise = noise.portable();
        }
        noise.fill(z);
        // Goals jittered, joint by joint (each row of the joint-major array is the block's
        // part of one joint).
        for j in 0..d {
            let q = self.goal_jitter[j];
            let goals = self.goals.part(j * n + k0..j * n + k1);
            for (g, z) in goals.iter_mut().zip(&z[j * len..(j + 1) * len]) {
                *g += q * z;
            }
        }
        let gains = self.gains.part(k0..k1);
        let first = self.switching.partition_point(|&k| k < k0);
        let last = self.switching.partition_point(|&k| k < k1);
        for s in first..last {
            let k = self.switching[s];
            let row = &self.switch_goals[s * d..(s + 1) * d];
            for j in 0..d {
                self.goals.part(j * n + k..j * n + k + 1)[0] = row[j];
            }
            if let Some(&g) = self.redrawn_gains.get(s) {
                gains[k - k0] = g;
            }
        }
        // Reflect at zero: a gain is a rate and stays positive.
        let qk = self.gain_jitter;
        for (g, z) in gains.iter_mut().zip(&z[d * len..]) {
            *g = (*g + qk * z).abs();
        }
        // Log likelihood of the observed control under each particle's controller.
        let logw = self.logw.part(k0..k1);
        logw.fill(0.0);
        for j in 0..d {
            let (uj, xj, h) = (self.u[j], self.theta[j], self.half_inv_var[j]);
            let goals = self.goals.part(j * n + k0..j * n + k1);
            for ((ll, &gj), &gain) in logw.iter_mut().zip(&*goals).zip(&*gains) {
                let r = uj - gain * (gj - xj);
                *ll -= r * r * h;
            }
        }
        let (mut best, mut best_k) = (f64::NEG_INFINITY, k0);
        for (k, &ll) in logw.iter().enumerate() {
            if ll > best {
                best = ll;
                best_k = k0 + k;
            }
        }
        (best, best_k)
    }
}

#[cfg(test)]
mod tests {
    use super::kernels::{exp2_table, exp_nonpositive as exp_with};
    fn exp_nonpositive(x: f64) -> f64 {
        exp_with(x, exp2_table())
    }

    #[test]
    fn exp_is_within_two_ulps_of_the_standard_library() {
        let mut worst = 0.0f64;
        for i in 0..1_000_000 {
            let x = -(i as f64) * 7.08e-4 - 1e-7 * (i % 13) as f64;
            let (a, b) = (exp_nonpositive(x), x.exp());
            worst = worst.max(((a - b) / b).abs());
        }
        assert!(worst < 2.0 * f64::EPSILON, "relative error {worst}");
        assert_eq!(exp_nonpositive(0.0), 1.0);
        assert_eq!(exp_nonpositive(-800.0), 0.0);
        assert_eq!(exp_nonpositive(f64::NEG_INFINITY), 0.0);
    }
}
