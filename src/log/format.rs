//! Every input format behind one interface. A format says whether a path is its own,
//! which episodes it holds, loads one into a [`Demo`] with the content hash of what it
//! read (one read for both), and describes it for `funnel info`. To add a format: a
//! child module here that implements [`Format`] (a tabular one builds its `Demo` with
//! [`super::table::JointTable`]), and one line in [`FORMATS`].

use super::{Demo, HashedDemo, LoadOptions, LogInfo};
use anyhow::{Context, Result};
use std::path::Path;

#[cfg(feature = "lerobot")]
pub mod lerobot;
pub mod ros_log;
pub mod rtde;

/// One input format.
pub trait Format: Sync {
    /// How `info` and messages name it ("ROS 2 log", "LeRobot dataset").
    fn name(&self) -> &'static str;
    /// Whether `path` is this format's. Asked in [`FORMATS`] order; the first yes wins.
    fn detect(&self, path: &Path) -> bool;
    /// Whether a path of this format holds many episodes (a dataset), not one.
    fn holds_episodes(&self) -> bool {
        false
    }
    /// The episodes' indices, where [`Format::holds_episodes`].
    fn episodes(&self, path: &Path) -> Result<Vec<usize>> {
        let _ = path;
        Ok(Vec::new())
    }
    /// The demonstration (load option `episode` picks a dataset's), and the SHA-256 of
    /// what was read for it, from one read.
    fn load_hashed(&self, path: &Path, opts: &LoadOptions) -> Result<(Demo, String)>;
    /// The demonstration alone (a format may skip the hash).
    fn load(&self, path: &Path, opts: &LoadOptions) -> Result<Demo> {
        self.load_hashed(path, opts).map(|(demo, _)| demo)
    }
    /// The hash [`Format::load_hashed`] gives, without decoding the demonstration.
    fn content_hash(&self, path: &Path, opts: &LoadOptions) -> Result<String>;
    /// What `funnel info` says of it.
    fn describe(&self, path: &Path, opts: &LoadOptions) -> Result<LogInfo>;
}

/// The formats, asked in order; a ROS 2 log last, as it takes whatever is left (and
/// says what a file that is none of them lacks).
pub static FORMATS: &[&dyn Format] = &[
    &LEROBOT,
    &rtde::Rtde,
    // Last: whatever is left is read as a log.
    &ros_log::RosLog,
];

#[cfg(feature = "lerobot")]
static LEROBOT: lerobot::LeRobot = lerobot::LeRobot;
#[cfg(not(feature = "lerobot"))]
static LEROBOT: Unread = Unread;

/// The format `path` is in.
pub fn format_of(path: &Path) -> &'static dyn Format {
    FORMATS
        .iter()
        .copied()
        .find(|f| f.detect(path))
        .unwrap_or(&ros_log::RosLog)
}

/// Load the demonstration at `path` ([`Format::load`]).
pub fn load_demo(path: &Path, opts: &LoadOptions) -> Result<Demo> {
    format_of(path)
        .load(path, opts)
        .with_context(|| format!("cannot load demonstration {}", path.display()))
}

/// [`load_demo`] and the content hash in one read, timed.
pub fn load_hashed(path: &Path, opts: &LoadOptions) -> Result<HashedDemo> {
    let t0 = std::time::Instant::now();
    let (demo, hash) = format_of(path)
        .load_hashed(path, opts)
        .with_context(|| format!("cannot load demonstration {}", path.display()))?;
    Ok(HashedDemo {
        demo,
        hash,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// SHA-256 naming what a run on `path` explains ([`Format::content_hash`]).
pub fn content_hash(path: &Path, opts: &LoadOptions) -> Result<String> {
    format_of(path).content_hash(path, opts)
}

/// What `funnel info` says of `path` ([`Format::describe`]).
pub fn describe(path: &Path, opts: &LoadOptions) -> Result<LogInfo> {
    format_of(path).describe(path, opts)
}

/// A LeRobot dataset's folder: one with `meta/info.json` (told apart with or without its
/// reader, so a build without it says what it was given).
pub fn looks_like_lerobot(path: &Path) -> bool {
    path.is_dir() && path.join("meta").join("info.json").is_file()
}

/// A LeRobot dataset in a build without its reader: known, and said so.
#[cfg(not(feature = "lerobot"))]
struct Unread;

#[cfg(not(feature = "lerobot"))]
impl Unread {
    fn refuse<T>(path: &Path) -> Result<T> {
        anyhow::bail!(
            "{} is a LeRobot dataset, which this build (without feature `lerobot`) does not read",
            path.display()
        )
    }
}

#[cfg(not(feature = "lerobot"))]
impl Format for Unread {
    fn name(&self) -> &'static str {
        "LeRobot dataset"
    }
    fn detect(&self, path: &Path) -> bool {
        looks_like_lerobot(path)
    }
    fn holds_episodes(&self) -> bool {
        true
    }
    fn episodes(&self, path: &Path) -> Result<Vec<usize>> {
        Self::refuse(path)
    }
    fn load_hashed(&self, path: &Path, _: &LoadOptions) -> Result<(Demo, String)> {
        Self::refuse(path)
    }
    fn content_hash(&self, path: &Path, _: &LoadOptions) -> Result<String> {
        Self::refuse(path)
    }
    fn describe(&self, path: &Path, _: &LoadOptions) -> Result<LogInfo> {
        Self::refuse(path)
    }
}
