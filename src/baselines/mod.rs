//! Other ways to segment a demonstration, for comparison with Funnel's method in the
//! same tables: a mixture of linear-Gaussian dynamical models (paper, Comparison with
//! linear Gaussian systems). The change-point segmenter lives with the controller
//! segments (`symbols::segments`), since it shares their cost.

pub mod cgmm;
pub mod fit;
pub mod lgs;
pub mod timeline;
