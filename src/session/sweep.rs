//! Many runs at once (logs x priors x seeds), each saved as a session the moment it
//! finishes, so an interrupted sweep resumes where it stopped, and shards of one sweep
//! run on different machines.

use super::Store;
use crate::inference::Config;
use crate::log::LoadOptions;
use crate::pipeline::record::RunSpec;
use crate::pipeline::{Job, LoadedLog, Prepared, PriorSpec, RunInputs};
use anyhow::{bail, Result};
use std::collections::HashSet;
use std::sync::Mutex;

/// This machine's part of a sweep: job `i` (counting from 0) is ours when
/// `i % count == index - 1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Default for Shard {
    fn default() -> Self {
        Shard { index: 1, count: 1 }
    }
}

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("'{s}' is not a shard: I/N with 1 <= I <= N, e.g. 2/8");
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count) = (
            i.trim().parse::<usize>().map_err(|_| bad())?,
            n.trim().parse::<usize>().map_err(|_| bad())?,
        );
        if index == 0 || count == 0 || index > count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

/// Seeds from `A..B` (inclusive), `A..=B`, or a comma list.
pub fn parse_seeds(s: &str) -> Result<Vec<u64>, String> {
    let bad = || format!("'{s}' is not a seed list: A..B (inclusive) or A,B,C");
    if let Some((a, b)) = s.split_once("..") {
        let b = b.strip_prefix('=').unwrap_or(b);
        let (a, b) = (
            a.trim().parse::<u64>().map_err(|_| bad())?,
            b.trim().parse::<u64>().map_err(|_| bad())?,
        );
        if b < a || b - a >= 1_000_000 {
            return Err(bad());
        }
        return Ok((a..=b).collect());
    }
    let v: Vec<u64> = s
        .split(',')
        .map(|x| x.trim().parse::<u64>().map_err(|_| bad()))
        .collect::<Result<_, _>>()?;
    if v.is_empty() {
        return Err(bad());
    }
    Ok(v)
}

#[derive(Debug, Clone)]
pub struct SweepSpec {
    pub logs: Vec<crate::log::LogSource>,
    pub priors: Vec<PriorSpec>,
    pub seeds: Vec<u64>,
    pub config: Config,
    pub tolerance: usize,
    /// The most memory one run may take (bytes); `None`: what is available.
    pub memory_limit: Option<u64>,
    /// Where the model's saliency maps are kept between runs.
    pub saliency_cache: Option<crate::attribution::cache::SaliencyCache>,
    pub load: LoadOptions,
    pub tags: Vec<String>,
    pub shard: Shard,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Planned {
    pub log: usize,
    pub prior: usize,
    pub seed: u64,
}

/// Every job of the sweep in a fixed order (log, prior, seed), then this shard's share.
pub fn plan(spec: &SweepSpec) -> Vec<Planned> {
    let mut all = Vec::new();
    for log in 0..spec.logs.len() {
        for prior in 0..spec.priors.len() {
            for &seed in &spec.seeds {
                all.push(Planned { log, prior, seed });
            }
        }
    }
    all.into_iter()
        .enumerate()
        .filter(|(i, _)| i % spec.shard.count == spec.shard.index - 1)
        .map(|(_, j)| j)
        .collect()
}

/// How far a sweep has come.
#[derive(Debug, Clone, Default)]
pub struct Progress {
    pub total: usize,
    /// Found in the store already.
    pub already: usize,
    pub done: usize,
    pub failed: usize,
}

#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct SweepReport {
    pub planned: usize,
    pub already_done: usize,
    pub ran: usize,
    pub run_ids: Vec<String>,
    pub failures: Vec<super::Problem>,
    pub seconds: f64,
}

/// A log loaded once, and its prepared prior per prior spec, shared by every seed.
struct LogCache {
    log: Mutex<Option<LoadedLog>>,
    prepared: Vec<Mutex<Option<Prepared>>>,
}

pub fn run(
    store: &Store,
    spec: &SweepSpec,
    jobs: usize,
    progress: impl Fn(&Progress) + Sync,
) -> Result<SweepReport> {
    if spec.logs.is_empty() || spec.priors.is_empty() || spec.seeds.is_empty() {
        bail!("a sweep needs at least one log, one prior and one seed");
    }
    let t0 = std::time::Instant::now();
    // Job keys need each log's content hash before any log is loaded, to skip what is
    // stored; a log that cannot be read fails its jobs.
    let hashes: Vec<Result<String, String>> = spec
        .logs
        .iter()
        .map(|l| {
            crate::log::content_hash(&l.path, &l.options(&spec.load)).map_err(|e| format!("{e:#}"))
        })
        .collect();
    // One check of the settings per (prior, seed), as each would be checked alone.
    let inputs_of = |j: &Planned| -> Result<RunInputs> {
        Ok(RunInputs::new(
            spec.priors[j.prior].clone(),
            spec.config.clone(),
            j.seed,
            spec.tolerance,
        )?
        .with_memory_limit(spec.memory_limit)
        .with_saliency_cache(spec.saliency_cache.clone()))
    };
    let planned = plan(spec);
    let listing = store.list()?;
    let done_keys: HashSet<String> = listing.runs.iter().map(|r| r.spec.key()).collect();
    let mut todo: Vec<(Planned, RunInputs)> = Vec::new();
    for j in &planned {
        let inputs = inputs_of(j)?;
        let stored = hashes[j.log].as_ref().is_ok_and(|h| {
            let key = RunSpec::new(&spec.logs[j.log].path.display().to_string(), h, &inputs).key();
            done_keys.contains(&key)
        });
        if !stored {
            todo.push((*j, inputs));
        }
    }
    let state = Mutex::new(Progress {
        total: planned.len(),
        already: planned.len() - todo.len(),
        ..Default::default()
    });
    progress(&state.lock().unwrap());
    let caches: Vec<LogCache> = spec
        .logs
        .iter()
        .map(|_| LogCache {
            log: Mutex::new(None),
            prepared: spec.priors.iter().map(|_| Mutex::new(None)).collect(),
        })
        .collect();
    let run_one = |planned: &Planned, inputs: &RunInputs| -> Result<String> {
        let hash = match &hashes[planned.log] {
            Ok(h) => h.clone(),
            Err(e) => bail!("{e}"),
        };
        let cache = &caches[planned.log];
        let log = {
            // Held while loading, so a log is loaded once however many threads want it.
            let mut l = cache.log.lock().unwrap();
            if l.is_none() {
                let source = &spec.logs[planned.log];
                let read = LoadedLog::read(&source.path, &source.options(&spec.load))?;
                // The runs were planned on the hash taken first.
                if read.hash != hash {
                    bail!(
                        "{} changed while the sweep was planned (content hash differs)",
                        source.path.display()
                    );
                }
                *l = Some(read);
            }
            l.clone().expect("loaded")
        };
        let job = Job::new(log, inputs.clone()).with_tags(spec.tags.clone());
        let prepared = {
            let mut p = cache.prepared[planned.prior].lock().unwrap();
            if p.is_none() {
                *p = Some(job.prepare(&|_, _| {})?);
            }
            p.clone().expect("prepared")
        };
        let record = job.explain_prepared(&prepared, |_| {})?;
        store.save(&record)?;
        Ok(record.id)
    };
    let outcomes = crate::pipeline::batch::run_all(
        todo.len(),
        jobs,
        |i| run_one(&todo[i].0, &todo[i].1),
        |_, outcome| {
            let mut st = state.lock().unwrap();
            match outcome {
                Ok(_) => st.done += 1,
                Err(_) => st.failed += 1,
            }
            progress(&st);
        },
    );
    let mut run_ids = Vec::new();
    let mut failures = Vec::new();
    for ((job, _), outcome) in todo.iter().zip(outcomes) {
        match outcome {
            Ok(id) => run_ids.push(id),
            Err(e) => failures.push(super::Problem {
                path: format!(
                    "{} (prior {}, seed {})",
                    spec.logs[job.log].label(),
                    spec.priors[job.prior].name(),
                    job.seed
                ),
                error: format!("{e:#}"),
            }),
        }
    }
    let st = state.into_inner().unwrap();
    Ok(SweepReport {
        planned: planned.len(),
        already_done: st.already,
        ran: st.done,
        run_ids,
        failures,
        seconds: t0.elapsed().as_secs_f64(),
    })
}
