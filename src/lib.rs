//! Funnel: explain one robot demonstration as an interpretable program.
//!
//! The modules follow the pipeline of Burke, Penkov & Ramamoorthy (RSS 2019):
//! [`robot`] (URDF chain, kinematics, camera) → [`log`] (ROS 2 MCAP in, a [`log::Demo`]
//! out) → [`inference`] (switching proportional-controller particle filter) →
//! [`symbols`] (N_eff peaks, K-means, symbol trace) → [`program`] (loops, palindromes,
//! sequences). [`sim`] records the paper's running example as a ROS 2 log.
//!
//! Without the default feature `full`, only [`log`], [`robot`] and [`truth`] are built:
//! the readers of untrusted input, for the fuzz targets and other narrow builds.

#[cfg(feature = "full")]
pub mod attribution;
#[cfg(feature = "full")]
pub mod baselines;
#[cfg(feature = "full")]
pub mod cli;
#[cfg(feature = "full")]
pub mod grounding;
#[cfg(feature = "full")]
pub mod inference;
pub mod log;
pub mod mend;
#[cfg(feature = "full")]
pub mod nets;
#[cfg(feature = "full")]
pub mod pipeline;
#[cfg(feature = "full")]
pub mod program;
pub mod robot;
#[cfg(feature = "full")]
pub mod scoring;
#[cfg(feature = "full")]
pub mod session;
#[cfg(feature = "full")]
pub mod sim;
#[cfg(feature = "full")]
pub mod symbols;
pub mod truth;
#[cfg(feature = "full")]
pub mod tui;
