use super::config::{CheckedConfig, Config, DerivedScales, Resampling};
use super::normal::NoiseStream;
use super::prior::GoalPrior;
use crate::log::Demo;
use anyhow::Result;
use rand::{Rng, RngCore, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::sync::Arc;

/// Particles per block in the propagate-and-weigh loop (a multiple of the normal
/// batch of 8); its jitters, 9 x 256 doubles for 8 joints, fit in L1.
const BLOCK: usize = 256;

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
    ones: Vec<f64>,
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
            ones: vec![1.0; n],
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
    pub fn reports(&self) -> &[StepReport] {
        &self.reports
    }
    /// Hand over the reports of a finished run without copying them.
    pub fn take_reports(&mut self) -> Vec<StepReport> {
        std::mem::take(&mut self.reports)
    }
    /// Steps between checkpoints in this run.
    pub fn checkpoint_every(&self) -> usize {
        self.checkpoint_every
    }
    /// Steps run so far at which no particle gave the observation a finite likelihood.
    pub fn unweighable_steps(&self) -> &[usize] {
        &self.unweighable
    }
    /// Goal of particle `k` after the last resampling.
    pub fn particle_goal(&self, k: usize) -> Vec<f64> {
        let n = self.cfg.particles;
        (0..self.demo.dof())
            .map(|j| self.state.goals[j * n + k])
            .collect()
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
        self.reports.push(report);
        self.reports.last()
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

    /// Use CPU-specific vector code where available (the default). Off gives the
    /// portable code path, to check that results do not depend on the CPU.
    pub fn set_simd(&mut self, on: bool) {
        self.simd = on;
    }

    /// One step of Algorithm 1 at `self.state.t`: propagate, weigh, report, resample.
    #[inline(always)]
    fn advance(&mut self) -> StepReport {
        let t = self.state.t;
        let d = self.demo.dof();
        let n = self.cfg.particles;
        let theta = self.demo.position(t);
        let u = self.demo.velocity(t);
        let p = self.cfg.switch_probability;
        let state = &mut self.state;
        // Random numbers in a fixed order: switch decisions, then every jitter, then the
        // prior's draws for the particles that switched.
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
        // The jitters come in batches from a stream seeded from the filter's RNG, so a
        // step is still replayed exactly from a checkpoint. Particles are taken a block
        // at a time so that the jitters stay in L1 cache between drawing and use.
        // The prior answers every switching particle of the step at once (Algorithm 2
        // weighs a batch of candidates per step).
        self.switch_goals.resize(self.switching.len() * d, 0.0);
        if !self.switching.is_empty() {
            self.prior
                .sample(&self.demo, t, &mut state.rng, &mut self.switch_goals);
        }
        let mut noise = NoiseStream::new(state.rng.next_u64());
        if !self.simd {
            noise = noise.portable();
        }
        let qk = self.scales.gain_jitter;
        let mut next_switch = 0;
        // The first of the highest weights is the MAP particle.
        let (mut map_k, mut max) = (0, f64::NEG_INFINITY);
        for k0 in (0..n).step_by(BLOCK) {
            let k1 = (k0 + BLOCK).min(n);
            let b = k1 - k0;
            let z = &mut self.noise[..(d + 1) * b];
            noise.fill(z);
            for j in 0..d {
                let q = self.scales.goal_jitter[j];
                for (g, z) in state.goals[j * n + k0..j * n + k1]
                    .iter_mut()
                    .zip(&z[j * b..(j + 1) * b])
                {
                    *g += q * z;
                }
            }
            while next_switch < self.switching.len() && self.switching[next_switch] < k1 {
                let k = self.switching[next_switch];
                let row = &self.switch_goals[next_switch * d..(next_switch + 1) * d];
                for j in 0..d {
                    state.goals[j * n + k] = row[j];
                }
                // A new controller brings its own gain (paper: the gain is redrawn at a
                // switch), log-uniform over the derived range.
                if self.cfg.switch_redraws_gain {
                    let (lo, hi) = self.scales.gain_range;
                    state.gains[k] = state.rng.gen_range(lo.ln()..=hi.ln()).exp();
                }
                next_switch += 1;
            }
            // Reflect at zero: a gain is a rate and stays positive.
            let gains = &mut state.gains[k0..k1];
            for (g, z) in gains.iter_mut().zip(&z[d * b..]) {
                *g = (*g + qk * z).abs();
            }
            // Log likelihood of the observed control under each particle's controller.
            let logw = &mut self.logw[k0..k1];
            logw.fill(0.0);
            for j in 0..d {
                let (uj, xj, h) = (u[j], theta[j], self.half_inv_var[j]);
                for ((ll, &gj), &gain) in logw
                    .iter_mut()
                    .zip(&state.goals[j * n + k0..j * n + k1])
                    .zip(&*gains)
                {
                    let r = uj - gain * (gj - xj);
                    *ll -= r * r * h;
                }
            }
            for (k, &ll) in logw.iter().enumerate() {
                if ll > max {
                    max = ll;
                    map_k = k0 + k;
                }
            }
        }
        let switched = self.switching.len();
        // No particle gives the observation a finite likelihood (an absurd value in the
        // log): the step carries no information, so every particle keeps equal weight.
        let unweighable = !max.is_finite();
        if unweighable {
            self.logw.fill(0.0);
            max = 0.0;
            self.unweighable.push(t);
        }

        // Unnormalised weights and their sums; resampling works with these.
        let table = exp2_table();
        for w in self.logw.iter_mut() {
            *w = exp_nonpositive(*w - max, table);
        }
        let w = &self.logw;
        let sum = dot(w, &self.ones[..n]);
        let sum_sq = dot(w, w);
        let log_likelihood = if unweighable {
            f64::NEG_INFINITY
        } else {
            max + sum.ln() - (n as f64).ln() + self.log_norm
        };
        self.weight_sum = sum;
        let map = Controller {
            goal: (0..d).map(|j| state.goals[j * n + map_k]).collect(),
            gain: state.gains[map_k],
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

    /// Draw the next generation; returns the weighted mean controller of this one.
    #[inline(always)]
    fn resample(&mut self) -> Controller {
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
        let mut mean_goal = Vec::with_capacity(d);
        for j in 0..d {
            let src = &self.state.goals[j * n..(j + 1) * n];
            mean_goal.push(dot(src, w) / sum);
            for (dst, &a) in self.new_goals[j * n..(j + 1) * n]
                .iter_mut()
                .zip(&self.ancestors)
            {
                *dst = src[a];
            }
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
        &self.reports
    }

    /// Go to step `t` (the next step to run becomes `t`), backwards or forwards.
    pub fn seek(&mut self, t: usize) {
        let t = t.min(self.demo.len());
        if t < self.state.t {
            // Replay at least one step, so the cloud of step t - 1 is the one in view.
            let cp = self
                .checkpoints
                .iter()
                .rev()
                .find(|c| c.t < t || c.t == 0)
                .expect("the initial checkpoint is at t = 0")
                .clone();
            self.reports.truncate(cp.t);
            self.unweighable.retain(|&s| s < cp.t);
            self.state = cp;
        }
        while self.state.t < t {
            self.step();
        }
    }
}

/// Dot product with four independent partial sums: a single running sum is one long
/// chain of dependent additions, four let the CPU overlap them. The order is fixed, so
/// results stay bit-identical run to run.
#[inline(always)]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0f64; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for i in 0..4 {
            acc[i] += x[i] * y[i];
        }
    }
    let tail: f64 = ra.iter().zip(rb).map(|(x, y)| x * y).sum();
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

const EXP_TABLE_BITS: u32 = 8;

/// 2^(i/256) for i in 0..256.
fn exp2_table() -> &'static [f64; 1 << EXP_TABLE_BITS] {
    static T: std::sync::OnceLock<[f64; 1 << EXP_TABLE_BITS]> = std::sync::OnceLock::new();
    T.get_or_init(|| std::array::from_fn(|i| (i as f64 / (1 << EXP_TABLE_BITS) as f64).exp2()))
}

/// e^x for x <= 0, inlined so the weight loop has no libm call: x = (256 k + i) ln2/256 +
/// r with |r| <= ln2/512, e^x = 2^k 2^(i/256) e^r, and e^r from five Taylor terms
/// (error below 1e-17 at |r| = 0.00136). Within 2 ulps of `f64::exp`. Below -708 the
/// value is under f64's normal range and, next to the largest weight (1), adds nothing
/// to any sum: 0.
// The ln 2 split is fdlibm's, digit for digit.
#[allow(clippy::excessive_precision)]
#[inline(always)]
fn exp_nonpositive(x_in: f64, table: &[f64; 1 << EXP_TABLE_BITS]) -> f64 {
    // Branch-free, so the weight loop vectorises: out-of-range inputs (and NaN) are
    // computed at -708 and then zeroed by the mask.
    let in_range = x_in >= -708.0;
    let x = if in_range { x_in } else { -708.0 };
    const N: f64 = (1 << EXP_TABLE_BITS) as f64;
    const LN2_HI: f64 = 6.93147180369123816490e-01 / N;
    const LN2_LO: f64 = 1.90821492927058770002e-10 / N;
    // Round to nearest by the 1.5 * 2^52 trick: `f64::round` is a libm call on x86-64
    // without SSE4.1.
    const SHIFT: f64 = 6755399441055744.0;
    let shifted = x * (std::f64::consts::LOG2_E * N) + SHIFT;
    let m = shifted - SHIFT;
    // The integer sits in the low mantissa bits of `shifted`: no float-to-int
    // conversion, which AVX2 lacks for 64-bit integers.
    let mi = shifted.to_bits() as i64 - SHIFT.to_bits() as i64;
    let r = (x - m * LN2_HI) - m * LN2_LO;
    let (k, i) = (
        mi >> EXP_TABLE_BITS,
        (mi & ((1 << EXP_TABLE_BITS) - 1)) as usize,
    );
    let p = 1.0 + r * (1.0 + r * (0.5 + r * (1.0 / 6.0 + r * (1.0 / 24.0 + r * (1.0 / 120.0)))));
    // k >= -1022 here, so 2^k is a normal number.
    let e = p * table[i] * f64::from_bits(((k + 1023) as u64) << 52);
    f64::from_bits(e.to_bits() & (in_range as u64).wrapping_neg())
}

#[cfg(test)]
mod tests {
    use super::{exp2_table, exp_nonpositive as exp_with};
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
