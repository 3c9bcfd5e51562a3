//! One path from a log to a stored run. A [`Job`] is a loaded log (with the hash of the
//! bytes it was read from) and checked [`RunInputs`]; [`Job::explain`] runs every stage
//! and makes the run's record. `funnel run`, `eval`, `sweep`, `execute` and the
//! workbench's worker all go through here, so a run is recorded the same way wherever it
//! was made.

use super::inputs::RunInputs;
use super::memory::{resident_bytes, MemoryError, MemoryEstimate, MemoryLimit};
use super::prepared::Prepared;
use super::prior::PriorSpec;
use super::record::{RunRecord, RunSpec};
use super::result::RunResult;
use super::stepper::{Progress, Stepper};
use crate::log::{Demo, LoadOptions};
use anyhow::Result;
use std::path::Path;
use std::sync::Arc;

/// A log read once: the demonstration, the SHA-256 of its bytes (computed in the same
/// read) and how long reading took. Shared by every job on the same log.
#[derive(Clone)]
pub struct LoadedLog {
    /// The log as the user named it, as runs record it.
    pub path: String,
    pub hash: String,
    pub demo: Arc<Demo>,
    pub load_s: f64,
}

/// The two ways a log is loaded: whole, or the whole records of one still being written.
impl LoadedLog {
    /// A whole log, read and hashed in one pass.
    pub fn read(path: &Path, opts: &LoadOptions) -> Result<Self> {
        let read = crate::log::load_hashed(path, opts)?;
        Ok(LoadedLog {
            path: path.display().to_string(),
            hash: read.hash,
            demo: Arc::new(read.demo),
            load_s: read.seconds,
        })
    }

    /// A demonstration already in memory (a simulation, a test's, a bench's), named by
    /// its source; no bytes were read, so it has no content hash.
    pub fn in_memory(demo: Arc<Demo>) -> Self {
        LoadedLog {
            path: demo.source.display().to_string(),
            hash: String::new(),
            demo,
            load_s: 0.0,
        }
    }

    /// The whole records a growing log holds so far (`data`, from
    /// [`crate::log::growing::GrowingLog::data`]), hashed as they are; `note` joins the
    /// demo's notes (why a log that has not ended is explained as it stands).
    pub fn growing(
        path: &Path,
        data: crate::log::mcap_scan::LogData,
        opts: &LoadOptions,
        note: Option<String>,
    ) -> Result<Self> {
        let t0 = std::time::Instant::now();
        let hash = data.content_hash();
        let mut demo = crate::log::load_growing(path, data, opts)?;
        demo.notes.extend(note);
        Ok(LoadedLog {
            path: path.display().to_string(),
            hash,
            demo: Arc::new(demo),
            load_s: t0.elapsed().as_secs_f64(),
        })
    }
}

/// What making saliency maps takes beside the frames: the network's activations and
/// gradients (candle also computes the kernels' gradients), about 35 MB plus 4 MB a
/// thread measured on the fixture with the bundled network.
const NETWORK_WORKING_BYTES: u64 = 44 << 20;

/// A log and what to run on it, checked.
#[derive(Clone)]
pub struct Job {
    pub log: LoadedLog,
    pub inputs: RunInputs,
    /// What the record is tagged with (`funnel run --tag`, a suite's name, `workbench`).
    pub tags: Vec<String>,
    /// For the explanation of a program's execution: what the execution did.
    pub execution: Option<super::record::ExecutionOutcome>,
    /// The arm of a two-armed robot this job explains ([`super::arms`]).
    pub arm: Option<crate::robot::arms::Side>,
}

impl Job {
    pub fn new(log: LoadedLog, inputs: RunInputs) -> Self {
        Job {
            log,
            inputs,
            tags: Vec::new(),
            execution: None,
            arm: None,
        }
    }

    /// The same job, its record tagged with `tags`.
    pub fn with_tags(mut self, tags: Vec<String>) -> Self {
        self.tags = tags;
        self
    }

    /// The same job, its record the explanation of this execution of a program.
    pub fn with_execution(mut self, outcome: super::record::ExecutionOutcome) -> Self {
        self.execution = Some(outcome);
        self
    }

    /// Read the log (hashing it in the same pass) for these settings.
    pub fn load(path: &Path, opts: &LoadOptions, inputs: RunInputs) -> Result<Self> {
        Ok(Job::new(LoadedLog::read(path, opts)?, inputs))
    }

    pub fn demo(&self) -> &Arc<Demo> {
        &self.log.demo
    }

    /// The log's scales and the prior (for attribution, its saliency maps), told
    /// `progress(done, total)` as saliency maps are made. Seeds of one job share it.
    pub fn prepare(&self, progress: &dyn Fn(usize, usize)) -> Result<Prepared> {
        let memory = self.check_memory()?;
        let mut prepared =
            Prepared::for_log(&self.log.demo, Some(&self.log.hash), &self.inputs, progress)?;
        prepared.memory = Some(memory);
        Ok(prepared)
    }

    /// Run every stage and make the run's record; `progress` follows the filter and the
    /// reading of the symbols.
    pub fn explain(&self, progress: impl FnMut(Progress)) -> Result<RunRecord> {
        let prepared = self.prepare(&|_, _| {})?;
        self.explain_prepared(&prepared, progress)
    }

    /// Every stage's result without a record (what tests and benches compare).
    pub fn result(&self, progress: impl FnMut(Progress)) -> Result<RunResult> {
        let prepared = self.prepare(&|_, _| {})?;
        self.stepper(prepared).finish_with_progress(progress)
    }

    /// [`Job::explain`] with a prior prepared already (for this log and these inputs'
    /// prior and config).
    pub fn explain_prepared(
        &self,
        prepared: &Prepared,
        progress: impl FnMut(Progress),
    ) -> Result<RunRecord> {
        let res = self
            .stepper(prepared.clone())
            .finish_with_progress(progress)?;
        Ok(self.record(res))
    }

    /// A stepper over this job, for stepping through it (the workbench).
    pub fn stepper(&self, prepared: Prepared) -> Stepper {
        Stepper::with_prepared(self.log.demo.clone(), self.inputs.clone(), prepared)
    }

    /// The run's expected peak memory, from the demo's size, the particle count and what
    /// the process already holds.
    pub fn memory_estimate(&self) -> MemoryEstimate {
        let demo = &self.log.demo;
        let cfg = &self.inputs.config;
        let horizon = crate::inference::DerivedScales::derive(demo, cfg)
            .map(|s| s.horizon)
            .unwrap_or(demo.len());
        let prior_windows = match self.inputs.prior {
            PriorSpec::Baseline => 0,
            // Each frame keeps the states from it to the next frame plus the horizon.
            PriorSpec::Attribution { .. } => {
                let frames = demo.images.len() as u64;
                (demo.len() as u64).saturating_add(frames.saturating_mul(horizon as u64 + 1))
            }
        };
        // Frames are decoded (into the frame cache) only when the network makes the
        // maps: not from a sidecar, the log's own channel or the cache.
        // A file the maps are read from is mapped while it is read: its pages count.
        let maps_file = match &self.inputs.prior {
            PriorSpec::Baseline => None,
            spec @ PriorSpec::Attribution { model, maps, .. } => {
                spec.saliency_file(demo).map(|(path, _)| path).or_else(|| {
                    let cache = self.inputs.saliency_cache.as_ref()?;
                    let path = model
                        .clone()
                        .unwrap_or_else(crate::attribution::bundled_model_path);
                    let m = crate::attribution::cache::model_hash(&path).ok()?;
                    Some(cache.file(&self.log.hash, &m, maps)).filter(|f| f.is_file())
                })
            }
        };
        let maps_made = prior_windows > 0 && maps_file.is_none();
        let (budget, held) = demo.images.cache_use();
        let images = if maps_made && !demo.images.is_empty() {
            budget.saturating_sub(held) as u64 + NETWORK_WORKING_BYTES
        } else {
            maps_file
                .and_then(|f| std::fs::metadata(f).ok())
                .map_or(0, |m| m.len())
        };
        MemoryEstimate::new(
            cfg.particles,
            demo.dof(),
            demo.len(),
            cfg.checkpoint_every,
            resident_bytes().unwrap_or(0),
            prior_windows,
            images,
        )
    }

    /// Stop before a run that would not fit under the inputs' memory limit (or, without
    /// one, in the memory available).
    pub fn check_memory(&self) -> Result<MemoryEstimate, MemoryError> {
        let estimate = self.memory_estimate();
        if let Some(limit) = MemoryLimit::resolve(self.inputs.memory_limit) {
            estimate.check(limit, self.inputs.config.checkpoint_every)?;
        }
        Ok(estimate)
    }

    /// What identifies this job in a store (before it has run).
    pub fn spec(&self) -> RunSpec {
        RunSpec {
            episode: self.log.demo.episode,
            arm: self.arm.map(|a| a.name().to_string()),
            ..RunSpec::new(&self.log.path, &self.log.hash, &self.inputs)
        }
    }

    /// The same job on one arm's joints alone ([`super::arms`]).
    pub fn for_arm(&self, part: &super::arms::ArmPart) -> Job {
        let note = format!(
            "the {} arm alone ({}), one of two arms explained apart on one time axis",
            part.side.name(),
            part.joints.join(", ")
        );
        let demo = self.log.demo.joints_only(&part.columns, note);
        let mut tags = self.tags.clone();
        tags.push(format!("arm:{}", part.side.name()));
        Job {
            log: LoadedLog {
                demo: Arc::new(demo),
                ..self.log.clone()
            },
            tags,
            arm: Some(part.side),
            ..self.clone()
        }
    }

    /// The record of this job's result: the one place a run record is made.
    /// Everything it holds is the job's: nothing is set on it afterwards.
    pub fn record(&self, res: RunResult) -> RunRecord {
        let mut record = RunRecord::new(self.spec(), &self.log.demo, res, self.log.load_s);
        record.tags = self.tags.clone();
        record.execution = self.execution.clone();
        record
    }
}
