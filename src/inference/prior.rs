use crate::log::Demo;
use rand::Rng;
use rand_xoshiro::Xoshiro256PlusPlus;

/// Where switching particles draw their new goal: the paper's Φ(θ).
pub trait GoalPrior: Send {
    fn name(&self) -> &'static str;
    /// Write `goals.len() / dof` goal samples for step `t` into `goals` (row-major).
    fn sample(&mut self, demo: &Demo, t: usize, rng: &mut Xoshiro256PlusPlus, goals: &mut [f64]);
    fn clone_box(&self) -> Box<dyn GoalPrior>;
}

/// A uniform draw from the next M demonstration states θ(t .. t+M).
#[derive(Debug, Clone)]
pub struct BaselinePrior {
    pub horizon: usize,
}

impl GoalPrior for BaselinePrior {
    fn name(&self) -> &'static str {
        "baseline"
    }

    fn sample(&mut self, demo: &Demo, t: usize, rng: &mut Xoshiro256PlusPlus, goals: &mut [f64]) {
        let d = demo.dof();
        let last = (t + self.horizon).min(demo.len() - 1);
        for g in goals.chunks_exact_mut(d) {
            let s = rng.gen_range(t..=last);
            g.copy_from_slice(demo.position(s));
        }
    }

    fn clone_box(&self) -> Box<dyn GoalPrior> {
        Box::new(self.clone())
    }
}

/// Saliency at the image projection of the demonstration states a frame's steps can
/// draw: what the attribution prior weighs candidate goals by. Plain numbers, so the
/// filter never touches the network; per frame only the states within reach of its steps
/// (from the frame to the next one, plus the horizon) are kept, so memory grows with the
/// number of frames times the horizon, not with the maps' pixels.
#[derive(Debug, Clone, Default)]
pub struct Attribution {
    /// Joint sample index of each frame's time (frames in time order).
    pub frame_sample: Vec<usize>,
    /// First state of each frame's window, and the saliency of each state in it.
    pub window_start: Vec<usize>,
    pub weights: Vec<Vec<f32>>,
}

impl Attribution {
    /// The frame shown at joint sample `t`: the latest at or before it.
    fn frame_at(&self, t: usize) -> usize {
        self.frame_sample
            .partition_point(|&s| s <= t)
            .saturating_sub(1)
    }
    /// The weights of the frame shown at `t`: its first state and the saliency of each
    /// state from there (empty without frames).
    pub fn window(&self, t: usize) -> (usize, &[f32]) {
        if self.weights.is_empty() {
            return (0, &[]);
        }
        let f = self.frame_at(t);
        (self.window_start[f], &self.weights[f])
    }
}

/// The paper's attribution prior (Algorithm 2): draw candidates from the next M
/// demonstration states as the baseline does, weigh each by the end-to-end network's
/// saliency at its goal's image projection, and resample the switching particles' goals
/// from those weights. Candidates that project behind the camera or outside the image
/// weigh nothing; where every candidate weighs nothing the draw is the baseline's.
/// The filter's goal jitter follows at the next step. The prior keeps no state between
/// steps, so checkpoints replay it exactly.
#[derive(Debug, Clone)]
pub struct AttributionPrior {
    pub horizon: usize,
    /// Candidates drawn per step.
    pub candidates: usize,
    pub attribution: std::sync::Arc<Attribution>,
}

impl GoalPrior for AttributionPrior {
    fn name(&self) -> &'static str {
        "attribution"
    }

    fn sample(&mut self, demo: &Demo, t: usize, rng: &mut Xoshiro256PlusPlus, goals: &mut [f64]) {
        let d = demo.dof();
        let last = (t + self.horizon).min(demo.len() - 1);
        let candidates: Vec<usize> = (0..self.candidates.max(1))
            .map(|_| rng.gen_range(t..=last))
            .collect();
        // One frame serves the whole step: look its weights up once.
        let (start, weights) = self.attribution.window(t);
        let mut cdf = Vec::with_capacity(candidates.len());
        let mut total = 0.0;
        for &s in &candidates {
            total += s
                .checked_sub(start)
                .and_then(|i| weights.get(i))
                .map_or(0.0, |&v| v as f64);
            cdf.push(total);
        }
        for g in goals.chunks_exact_mut(d) {
            let pick = if total > 0.0 {
                let r = rng.gen::<f64>() * total;
                candidates[cdf.partition_point(|&c| c <= r).min(candidates.len() - 1)]
            } else {
                candidates[rng.gen_range(0..candidates.len())]
            };
            g.copy_from_slice(demo.position(pick));
        }
    }

    fn clone_box(&self) -> Box<dyn GoalPrior> {
        Box::new(self.clone())
    }
}
