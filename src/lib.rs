//! Funnel: explain one robot demonstration as an interpretable program.
//!
//! The modules follow the pipeline of Burke, Penkov & Ramamoorthy (RSS 2019), arrows
//! running one way (cli -> tui / session -> pipeline -> stages -> robot / log):
//! - [`robot`]: URDF chains, forward kinematics, the camera, bundled arms, two-armed
//!   robots' sides; [`log`]: a demonstration in (MCAP files, rosbag2 folders in MCAP or
//!   sqlite3, LeRobot datasets), a checked [`log::Demo`] out; [`truth`]: ground truth.
//! - The stages: [`inference`] (the switching proportional-controller particle filter,
//!   Algorithm 1), [`attribution`] (the end-to-end network's saliency prior, Algorithm
//!   2), [`symbols`] (switches, controllers and symbols), [`program`] (loops,
//!   palindromes, sequences), [`scoring`], [`grounding`] (symbols from images, programs in
//!   new scenes), [`baselines`] (linear-Gaussian and other segmenters), [`nets`].
//! - [`pipeline`]: the engine (a `Job` from log to record, the stepper, two arms, a
//!   dataset read together); [`session`]: the store of runs, tables, exports, sweeps,
//!   datasets explained and annotated; [`tui`]: the workbench; [`cli`]: flags to engine
//!   values. [`sim`] simulates demonstrations (the paper's running example, arms, people)
//!   as logs, a test bed; [`mend`]: errors that say which option mends them.
//!
//! Without the default feature `full`, only [`log`], [`robot`], [`truth`] and [`mend`]
//! are built (with feature `lerobot`, the dataset reader too): the readers of untrusted
//! input, for the fuzz targets and other narrow builds.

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
