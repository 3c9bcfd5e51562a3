//! Many runs at once (logs x priors x seeds), each saved as a session the moment it
//! finishes, so an interrupted sweep resumes where it stopped, and shards of one sweep
//! run on different machines.

use super::Store;
use crate::inference::Config;
use crate::log::{load_demo, Demo, LoadOptions};
use crate::pipeline::record::{RunRecord, RunSpec};
use crate::pipeline::{run_prepared, Prepared, PriorSpec};
use anyhow::{bail, Result};
use std::collections::HashSet;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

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
    pub logs: Vec<PathBuf>,
    pub priors: Vec<PriorSpec>,
    pub seeds: Vec<u64>,
    pub config: Config,
    pub tolerance: usize,
    pub load: LoadOptions,
    pub tags: Vec<String>,
    pub shard: Shard,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Job {
    pub log: usize,
    pub prior: usize,
    pub seed: u64,
}

/// Every job of the sweep in a fixed order (log, prior, seed), then this shard's share.
pub fn plan(spec: &SweepSpec) -> Vec<Job> {
    let mut all = Vec::new();
    for log in 0..spec.logs.len() {
        for prior in 0..spec.priors.len() {
            for &seed in &spec.seeds {
                all.push(Job { log, prior, seed });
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
    demo: Mutex<Option<Arc<Demo>>>,
    prepared: Vec<Mutex<Option<Prepared>>>,
}

pub fn run(
    store: &Store,
    spec: &SweepSpec,
    jobs: usize,
    progress: impl Fn(&Progress) + Sync,
) -> Result<SweepReport> {
    spec.config.validate()?;
    if spec.logs.is_empty() || spec.priors.is_empty() || spec.seeds.is_empty() {
        bail!("a sweep needs at least one log, one prior and one seed");
    }
    let t0 = std::time::Instant::now();
    // Job keys need each log's content hash; a log that cannot be read fails its jobs.
    let hashes: Vec<Result<String, String>> = spec
        .logs
        .iter()
        .map(|l| crate::log::mcap_scan::content_hash(l).map_err(|e| format!("{e:#}")))
        .collect();
    let planned = plan(spec);
    let key_of = |j: &Job| -> Option<RunSpec> {
        let h = hashes[j.log].as_ref().ok()?;
        Some(RunSpec::new(
            &spec.logs[j.log].display().to_string(),
            h,
            &spec.priors[j.prior],
            &spec.config,
            j.seed,
            spec.tolerance,
        ))
    };
    let listing = store.list()?;
    let done_keys: HashSet<String> = listing.runs.iter().map(|r| r.spec.key()).collect();
    let todo: Vec<(Job, Option<RunSpec>)> = planned
        .iter()
        .map(|j| (*j, key_of(j)))
        .filter(|(_, s)| s.as_ref().is_none_or(|s| !done_keys.contains(&s.key())))
        .collect();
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
            demo: Mutex::new(None),
            prepared: spec.priors.iter().map(|_| Mutex::new(None)).collect(),
        })
        .collect();
    let next = AtomicUsize::new(0);
    let ids = Mutex::new(Vec::new());
    let failures = Mutex::new(Vec::new());
    let run_one = |job: &Job, run_spec: &Option<RunSpec>| -> Result<String> {
        let run_spec = match run_spec {
            Some(s) => s.clone(),
            None => bail!(
                "{}",
                hashes[job.log].as_ref().err().cloned().unwrap_or_default()
            ),
        };
        let cache = &caches[job.log];
        let t = std::time::Instant::now();
        let demo = {
            // Held while loading, so a log is loaded once however many threads want it.
            let mut d = cache.demo.lock().unwrap();
            if d.is_none() {
                *d = Some(Arc::new(load_demo(&spec.logs[job.log], &spec.load)?));
            }
            d.clone().expect("loaded")
        };
        let load_s = t.elapsed().as_secs_f64();
        let prepared = {
            let mut p = cache.prepared[job.prior].lock().unwrap();
            if p.is_none() {
                *p = Some(Prepared::new(&demo, &spec.priors[job.prior], &spec.config)?);
            }
            p.clone().expect("prepared")
        };
        let res = run_prepared(
            demo.clone(),
            &prepared,
            &spec.config,
            job.seed,
            spec.tolerance,
            |_, _| {},
        )?;
        let mut record = RunRecord::new(run_spec, &demo, res, load_s);
        record.tags = spec.tags.clone();
        store.save(&record)?;
        Ok(record.id)
    };
    std::thread::scope(|s| {
        for _ in 0..jobs.clamp(1, todo.len().max(1)) {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::SeqCst);
                let Some((job, run_spec)) = todo.get(i) else {
                    break;
                };
                let outcome = run_one(job, run_spec);
                let mut st = state.lock().unwrap();
                match outcome {
                    Ok(id) => {
                        st.done += 1;
                        ids.lock().unwrap().push((i, id));
                    }
                    Err(e) => {
                        st.failed += 1;
                        let name = spec.priors[job.prior].name();
                        failures.lock().unwrap().push((
                            i,
                            super::Problem {
                                path: format!(
                                    "{} (prior {name}, seed {})",
                                    spec.logs[job.log].display(),
                                    job.seed
                                ),
                                error: format!("{e:#}"),
                            },
                        ));
                    }
                }
                progress(&st);
            });
        }
    });
    let mut ids = ids.into_inner().unwrap();
    ids.sort();
    let mut failures = failures.into_inner().unwrap();
    failures.sort_by_key(|(i, _)| *i);
    let st = state.into_inner().unwrap();
    Ok(SweepReport {
        planned: planned.len(),
        already_done: st.already,
        ran: st.done,
        run_ids: ids.into_iter().map(|(_, id)| id).collect(),
        failures: failures.into_iter().map(|(_, p)| p).collect(),
        seconds: t0.elapsed().as_secs_f64(),
    })
}
