//! Evaluation: how well a run explains a demonstration whose truth is known.

mod score;
pub mod stages;

pub use score::{best_assignment, levenshtein, per_sample, relabel, score, true_trace, Score};
