//! Evaluation: how well a run explains a demonstration whose truth is known.

mod score;
pub mod stages;

pub use score::{best_assignment, levenshtein, per_sample, relabel, score, true_trace, Score};

/// The `f` quantile of sorted values, interpolating linearly between closest ranks; NaN
/// for none.
pub fn quantile(sorted: &[f64], f: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let pos = f * (sorted.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64)
}
