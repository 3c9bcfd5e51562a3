//! Funnel: explain one robot demonstration as an interpretable program.
//!
//! The modules follow the pipeline of Burke, Penkov & Ramamoorthy (RSS 2019):
//! [`robot`] (URDF chain, kinematics, camera) → [`log`] (ROS 2 MCAP in, a [`log::Demo`]
//! out) → [`inference`] (switching proportional-controller particle filter) →
//! [`symbols`] (N_eff peaks, K-means, symbol trace) → [`program`] (loops, palindromes,
//! sequences). [`sim`] records the paper's running example as a ROS 2 log.

pub mod attribution;
pub mod baselines;
pub mod cli;
pub mod eval;
pub mod grounding;
pub mod inference;
pub mod log;
pub mod nets;
pub mod pipeline;
pub mod program;
pub mod robot;
pub mod session;
pub mod sim;
pub mod symbols;
pub mod truth;
pub mod tui;
