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
