use super::config::{Config, DerivedScales, Resampling};
use super::prior::GoalPrior;
use crate::log::Demo;
use anyhow::Result;
use rand::{Rng, SeedableRng};
use super::normal::fill_standard_normal;
use rand_xoshiro::Xoshiro256PlusPlus;
use std::sync::Arc;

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
    goals: Vec<f64>,
    gains: Vec<f64>,
    rng: Xoshiro256PlusPlus,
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
    /// Sum of the unnormalised weights in `logw` after a step.
    weight_sum: f64,
    half_inv_var: Vec<f64>,
    log_norm: f64,
}

impl Filter {
    pub fn new(demo: Arc<Demo>, prior: Box<dyn GoalPrior>, cfg: &Config, seed: u64) -> Result<Self> {
        cfg.validate()?;
        let scales = DerivedScales::derive(&demo, cfg)?;
        Ok(Self::with_scales(demo, prior, cfg, scales, seed))
    }

    pub fn with_scales(
        demo: Arc<Demo>,
        mut prior: Box<dyn GoalPrior>,
        cfg: &Config,
        scales: DerivedScales,
        seed: u64,
    ) -> Self {
        let (n, d) = (cfg.particles, demo.dof());
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let mut goals = vec![0.0; n * d];
        prior.sample(&demo, 0, &mut rng, &mut goals);
        let (lo, hi) = scales.gain_range;
        let gains = (0..n).map(|_| (rng.gen_range(lo.ln()..=hi.ln())).exp()).collect();
        let half_inv_var = scales.control_noise.iter().map(|s| 0.5 / (s * s)).collect();
        let log_norm = -scales
            .control_noise
            .iter()
            .map(|s| (s * (2.0 * std::f64::consts::PI).sqrt()).ln())
            .sum::<f64>();
        let state = State { t: 0, goals, gains, rng };
        Filter {
            demo,
            prior,
            cfg: cfg.clone(),
            scales,
            checkpoints: vec![state.clone()],
            state,
            reports: Vec::new(),
            logw: vec![0.0; n],
            new_goals: vec![0.0; n * d],
            new_gains: vec![0.0; n],
            noise: vec![0.0; d + 1],
            weight_sum: 0.0,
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
    /// Current particles: goals (row-major) and gains, after the last resampling.
    pub fn particles(&self) -> (&[f64], &[f64]) {
        (&self.state.goals, &self.state.gains)
    }

    /// Run one step; `None` at the end of the demonstration.
    pub fn step(&mut self) -> Option<&StepReport> {
        if self.is_done() {
            return None;
        }
        let t = self.state.t;
        let d = self.demo.dof();
        let n = self.cfg.particles;
        let theta = self.demo.position(t);
        let u = self.demo.velocity(t);
        let p = self.cfg.switch_probability;
        let state = &mut self.state;
        let mut switched = 0;
        let mut max = f64::NEG_INFINITY;
        let mut map_k = 0;
        // One goal jitter per joint and one gain jitter per particle.
        let noise = &mut self.noise[..d + 1];
        for k in 0..n {
            let goal = &mut state.goals[k * d..(k + 1) * d];
            let switch = p > 0.0 && state.rng.gen::<f64>() < p;
            fill_standard_normal(&mut state.rng, noise);
            if switch {
                self.prior.sample(&self.demo, t, &mut state.rng, goal);
                switched += 1;
            } else {
                for ((g, q), z) in goal.iter_mut().zip(&self.scales.goal_jitter).zip(noise.iter()) {
                    *g += q * z;
                }
            }
            // Reflect at zero: a gain is a rate and stays positive.
            let gain = (state.gains[k] + self.scales.gain_jitter * noise[d]).abs();
            state.gains[k] = gain;
            let mut ll = 0.0;
            for (((&uj, &gj), &xj), &h) in u.iter().zip(goal.iter()).zip(theta).zip(&self.half_inv_var) {
                let r = uj - gain * (gj - xj);
                ll -= r * r * h;
            }
            self.logw[k] = ll;
            // The first of the highest weights is the MAP particle.
            if ll > max {
                max = ll;
                map_k = k;
            }
        }

        // One pass in log space: unnormalised weights, their sum and square sum, and the
        // weighted means; resampling works with the unnormalised weights and their sum.
        let mut sum = 0.0;
        let mut sum_sq = 0.0;
        let mut mean_goal = vec![0.0; d];
        let mut mean_gain = 0.0;
        for ((w, g), &gain) in self.logw.iter_mut().zip(state.goals.chunks_exact(d)).zip(&state.gains) {
            let e = (*w - max).exp();
            *w = e;
            sum += e;
            sum_sq += e * e;
            for (m, x) in mean_goal.iter_mut().zip(g) {
                *m += e * x;
            }
            mean_gain += e * gain;
        }
        let log_likelihood = max + sum.ln() - (n as f64).ln() + self.log_norm;
        mean_goal.iter_mut().for_each(|m| *m /= sum);
        mean_gain /= sum;
        self.weight_sum = sum;
        let report = StepReport {
            t,
            n_eff: sum * sum / sum_sq,
            log_likelihood,
            map: Controller {
                goal: state.goals[map_k * d..(map_k + 1) * d].to_vec(),
                gain: state.gains[map_k],
            },
            mean: Controller { goal: mean_goal, gain: mean_gain },
            switched,
        };

        self.resample();
        self.state.t += 1;
        if self.state.t % self.cfg.checkpoint_every == 0
            && self.checkpoints.last().is_none_or(|c| c.t < self.state.t)
        {
            self.checkpoints.push(self.state.clone());
        }
        self.reports.push(report);
        self.reports.last()
    }

    fn resample(&mut self) {
        let n = self.cfg.particles;
        let d = self.demo.dof();
        let rng = &mut self.state.rng;
        let w = &self.logw;
        let copy = |dst: usize, src: usize, goals: &[f64], gains: &[f64], ng: &mut [f64], nk: &mut [f64]| {
            ng[dst * d..(dst + 1) * d].copy_from_slice(&goals[src * d..(src + 1) * d]);
            nk[dst] = gains[src];
        };
        match self.cfg.resampling {
            Resampling::Systematic => {
                let step = self.weight_sum / n as f64;
                let mut u = rng.gen::<f64>() * step;
                let mut cum = w[0];
                let mut i = 0;
                for dst in 0..n {
                    while u > cum && i < n - 1 {
                        i += 1;
                        cum += w[i];
                    }
                    copy(dst, i, &self.state.goals, &self.state.gains, &mut self.new_goals, &mut self.new_gains);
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
                for dst in 0..n {
                    let r = rng.gen::<f64>() * c;
                    let i = cdf.partition_point(|x| *x < r).min(n - 1);
                    copy(dst, i, &self.state.goals, &self.state.gains, &mut self.new_goals, &mut self.new_gains);
                }
            }
        }
        std::mem::swap(&mut self.state.goals, &mut self.new_goals);
        std::mem::swap(&mut self.state.gains, &mut self.new_gains);
    }

    /// Run to the end, calling `progress(done, total)` now and then.
    pub fn run(&mut self, mut progress: impl FnMut(usize, usize)) -> &[StepReport] {
        let total = self.demo.len();
        while self.step().is_some() {
            if self.state.t % 250 == 0 {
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
            let cp = self
                .checkpoints
                .iter()
                .rev()
                .find(|c| c.t <= t)
                .expect("the initial checkpoint is at t = 0")
                .clone();
            self.reports.truncate(cp.t);
            self.state = cp;
        }
        while self.state.t < t {
            self.step();
        }
    }
}
