//! A whole dataset's episodes explained and stored (`funnel dataset`), each saved as a
//! session the moment it finishes, so a second call explains only what is missing or
//! changed (a run is found again by its job key: the episode's content hash and the
//! settings); then read together ([`crate::pipeline::dataset`]) and written as a table.

use super::Store;
use crate::log::{LoadOptions, LogSource};
use crate::pipeline::dataset::{self, DatasetSummary, EpisodeInput, IdleSpan};
use crate::pipeline::record::RunRecord;
use crate::pipeline::{Job, LoadedLog, RunInputs};
use anyhow::{bail, Result};
use polars::prelude::*;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// What to explain.
pub struct DatasetSpec {
    pub root: PathBuf,
    /// The episodes chosen (default: all).
    pub episodes: Option<Vec<usize>>,
    /// This machine's share of them.
    pub shard: super::sweep::Shard,
    pub inputs: RunInputs,
    pub load: LoadOptions,
    pub tags: Vec<String>,
}

/// The dataset read, and what it took.
#[derive(serde::Serialize)]
pub struct DatasetReport {
    #[serde(flatten)]
    pub summary: DatasetSummary,
    /// Episodes explained now, found in the store, and failed.
    pub explained: usize,
    pub from_store: usize,
    pub failed: usize,
    pub seconds: f64,
    /// Each explained episode's run, by episode.
    #[serde(skip)]
    pub runs: Vec<(usize, RunRecord)>,
}

/// One episode's work: its run (found or made), idle spans and joint travel.
struct Episode {
    record: RunRecord,
    from_store: bool,
    idle: Vec<IdleSpan>,
    travel: Vec<(String, f64, f64)>,
}

/// Explain the dataset's chosen episodes on `jobs` threads (saving each run to `store`
/// unless it is none), telling `progress(done, total)`, then read them together.
pub fn run(
    store: Option<&Store>,
    spec: &DatasetSpec,
    jobs: usize,
    progress: impl Fn(usize, usize) + Sync,
) -> Result<DatasetReport> {
    let t0 = std::time::Instant::now();
    if !crate::log::is_dataset(&spec.root) {
        bail!(
            "{} is not a LeRobot dataset (no meta/info.json)",
            spec.root.display()
        );
    }
    let all: Vec<usize> = LogSource::of(&spec.root, None)?
        .into_iter()
        .filter_map(|s| s.episode)
        .collect();
    if let Some(wanted) = &spec.episodes {
        if let Some(missing) = wanted.iter().find(|e| !all.contains(e)) {
            bail!(
                "{}: no episode {missing} (it has {} episodes, {}..{})",
                spec.root.display(),
                all.len(),
                all.first().copied().unwrap_or(0),
                all.last().copied().unwrap_or(0)
            );
        }
    }
    let chosen: Vec<usize> = all
        .iter()
        .copied()
        .filter(|e| spec.episodes.as_ref().is_none_or(|w| w.contains(e)))
        .enumerate()
        .filter(|(i, _)| i % spec.shard.count == spec.shard.index - 1)
        .map(|(_, e)| e)
        .collect();
    // Runs already stored, by job key.
    let stored: HashMap<String, String> = match store {
        Some(s) => s
            .list()?
            .runs
            .into_iter()
            .map(|r| (r.spec.key(), r.id))
            .collect(),
        None => HashMap::new(),
    };
    let done = AtomicUsize::new(0);
    progress(0, chosen.len());
    let one = |episode: usize| -> Result<Episode> {
        let opts = LoadOptions {
            episode: Some(episode),
            ..spec.load.clone()
        };
        let log = LoadedLog::read(&spec.root, &opts)?;
        let job = Job::new(log, spec.inputs.clone()).with_tags(spec.tags.clone());
        // A two-armed robot one of whose arms idles is read by the arm that works (Reachy
        // 2's right arm); with both at work, the whole robot as one stream.
        let job = match crate::pipeline::arms::parts(job.demo()) {
            Some(parts) if parts[0].idle != parts[1].idle => {
                let working = parts.iter().find(|p| !p.idle).expect("one works");
                job.for_arm(working)
            }
            _ => job,
        };
        let demo = job.demo().clone();
        let idle = dataset::idle_spans(episode, &demo);
        let d = demo.dof();
        let travel = demo
            .joint_names
            .iter()
            .enumerate()
            .map(|(j, name)| {
                let (lo, hi) = (0..demo.len())
                    .map(|t| demo.positions[t * d + j])
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                        (a.min(p), b.max(p))
                    });
                (name.clone(), lo, hi)
            })
            .collect();
        let key = job.spec().key();
        let found = match (store, stored.get(&key)) {
            (Some(s), Some(id)) => s.load(id).ok(),
            _ => None,
        };
        let (record, from_store) = match found {
            Some(r) => (r, true),
            None => {
                let r = job.explain(|_| {})?;
                if let Some(s) = store {
                    s.save(&r)?;
                }
                (r, false)
            }
        };
        Ok(Episode {
            record,
            from_store,
            idle,
            travel,
        })
    };
    let outcomes = crate::log::lerobot::remembering_files(|| {
        crate::pipeline::batch::run_all(
            chosen.len(),
            jobs,
            |i| one(chosen[i]).map_err(|e| format!("{e:#}")),
            |_, _| progress(done.fetch_add(1, Ordering::SeqCst) + 1, chosen.len()),
        )
    });
    // Each joint's travel over the dataset, joints in the order episodes name them.
    let mut travel: Vec<(String, f64, f64)> = Vec::new();
    for t in outcomes.iter().flatten().flat_map(|e| &e.travel) {
        match travel.iter_mut().find(|x| x.0 == t.0) {
            Some(x) => {
                x.1 = x.1.min(t.1);
                x.2 = x.2.max(t.2);
            }
            None => travel.push(t.clone()),
        }
    }
    let inputs: Vec<EpisodeInput> = chosen
        .iter()
        .zip(&outcomes)
        .map(|(&episode, o)| EpisodeInput {
            episode,
            outcome: o.as_ref().map(|e| &e.record).map_err(|e| e.clone()),
        })
        .collect();
    let idle: Vec<IdleSpan> = outcomes
        .iter()
        .flatten()
        .flat_map(|e| e.idle.iter().cloned())
        .collect();
    let summary = dataset::summarise(&inputs, &travel, idle);
    let from_store = outcomes.iter().flatten().filter(|e| e.from_store).count();
    let failed = outcomes.iter().filter(|o| o.is_err()).count();
    let runs = chosen
        .iter()
        .zip(outcomes)
        .filter_map(|(&e, o)| o.ok().map(|o| (e, o.record)))
        .collect();
    Ok(DatasetReport {
        summary,
        explained: chosen.len() - failed - from_store,
        from_store,
        failed,
        seconds: t0.elapsed().as_secs_f64(),
        runs,
    })
}

/// The episodes' table: one row per episode.
fn episodes_frame(s: &DatasetSummary) -> Result<DataFrame> {
    let e = &s.episodes;
    let trace = |r: &dataset::EpisodeRow| {
        r.trace
            .iter()
            .map(|x| format!("S{x}"))
            .collect::<Vec<_>>()
            .join(" ")
    };
    Ok(DataFrame::new_infer_height(vec![
        Series::new(
            "episode".into(),
            e.iter().map(|r| r.episode as u64).collect::<Vec<_>>(),
        )
        .into(),
        Series::new(
            "run_id".into(),
            e.iter().map(|r| r.run_id.clone()).collect::<Vec<_>>(),
        )
        .into(),
        Series::new("trace".into(), e.iter().map(trace).collect::<Vec<_>>()).into(),
        Series::new(
            "program".into(),
            e.iter().map(|r| r.program.clone()).collect::<Vec<_>>(),
        )
        .into(),
        Series::new(
            "controllers".into(),
            e.iter().map(|r| r.controllers as u64).collect::<Vec<_>>(),
        )
        .into(),
        Series::new("k".into(), e.iter().map(|r| r.k as u64).collect::<Vec<_>>()).into(),
        Series::new(
            "distance".into(),
            e.iter().map(|r| r.distance as u64).collect::<Vec<_>>(),
        )
        .into(),
        Series::new(
            "reason".into(),
            e.iter().map(|r| r.reason.clone()).collect::<Vec<_>>(),
        )
        .into(),
        Series::new(
            "error".into(),
            e.iter().map(|r| r.error.clone()).collect::<Vec<_>>(),
        )
        .into(),
    ])?)
}

/// Write the episodes' table to `out`, as its extension says (csv, parquet or json), whole
/// (a temporary file renamed into place).
pub fn write_table(s: &DatasetSummary, out: &Path) -> Result<()> {
    let mut df = episodes_frame(s)?;
    let ext = out.extension().and_then(|e| e.to_str()).unwrap_or("");
    let mut bytes: Vec<u8> = Vec::new();
    match ext {
        // By hand, as the other exports: polars' CSV writer is a feature not built.
        "csv" => {
            let names: Vec<String> = df
                .get_column_names()
                .iter()
                .map(|n| n.to_string())
                .collect();
            let mut text = names.join(",") + "\n";
            for i in 0..df.height() {
                let row: Vec<String> = df
                    .columns()
                    .iter()
                    .map(|c| match c.get(i) {
                        Ok(AnyValue::Null) | Err(_) => String::new(),
                        Ok(AnyValue::String(v)) => super::compare::csv_field(v),
                        Ok(AnyValue::StringOwned(v)) => super::compare::csv_field(&v),
                        Ok(v) => v.to_string(),
                    })
                    .collect();
                text.push_str(&row.join(","));
                text.push('\n');
            }
            bytes = text.into_bytes();
        }
        "parquet" => {
            ParquetWriter::new(&mut bytes).finish(&mut df)?;
        }
        "json" => bytes = serde_json::to_vec_pretty(&s.episodes)?,
        other => bail!(
            "{}: the table's format comes from its extension: csv, parquet or json (not '{other}')",
            out.display()
        ),
    }
    let tmp = out.with_extension(format!("{ext}.tmp"));
    std::fs::write(&tmp, &bytes)
        .and_then(|_| std::fs::rename(&tmp, out))
        .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", out.display()))
}
