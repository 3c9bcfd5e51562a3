//! A dataset's annotated copy (`funnel dataset DATASET --annotate OUT`): a new dataset
//! root with Funnel's reading of every episode in the columns LeRobot reads, the source
//! never changed. The copy is made in a temporary folder beside OUT and renamed into
//! place whole, so a kill leaves the source and no half-written root.
//!
//! What is written, after LeRobot's own schema (`lerobot/datasets/language.py`:
//! `LANGUAGE_PERSISTENT`, `LANGUAGE_EVENTS`, `language_feature_info`; rows of `role`,
//! `content`, `style`, `timestamp` (persistent rows only), `camera`, `tool_calls`):
//! - `language_persistent` on every frame of an episode: a `subtask` row per step of its
//!   trace (the dataset's symbol, `S3`) and a `motion` row per controller (its goal per
//!   joint and gain, as JSON), each stamped with the frame it starts at;
//! - `language_events`: at each switch frame, a row saying which symbol starts;
//! - `subtask_index` per frame (the dataset's symbol, -1 where the episode was not
//!   explained) with `meta/subtasks.parquet` (`subtask_index`, `subtask`), the older form;
//! - `info.json` declaring the three features as LeRobot declares them.
//!
//! With `--trim-idle` the frames where an episode idles at its start and at its end are
//! left out of the copy: `frame_index` counts from 0 in each episode and `index` runs on
//! across the dataset, and the episodes' lengths, index ranges and `total_frames` follow.
//! Timestamps are kept, since they locate each frame in its video; rests inside an
//! episode are kept, since LeRobot checks that an episode's timestamps are evenly spaced
//! (`check_timestamps_sync`). With `--sarm`, SARM's subtask columns
//! ([`super::annotate_meta`]).

use super::annotate_meta::{
    int_column, read_checked, write_new, write_parquet, EpisodeSpan, Stages,
};
use super::dataset::DatasetReport;
use crate::log::lerobot::Dataset;
use crate::pipeline::record::RunRecord;
use anyhow::{anyhow, bail, Context, Result};
use polars::prelude::*;
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

/// What the copy carries beyond the language columns.
#[derive(Debug, Clone, Copy, Default)]
pub struct AnnotateOptions {
    /// Leave out the frames where an episode idles at its start and end.
    pub trim_idle: bool,
    /// Write SARM's subtask columns and temporal proportions.
    pub sarm: bool,
}

/// What was written.
#[derive(Debug, serde::Serialize)]
pub struct Annotated {
    pub root: PathBuf,
    pub data_files: usize,
    /// Frames in the copy.
    pub frames: usize,
    /// Frames left out by `--trim-idle`.
    pub trimmed: usize,
    pub annotated_episodes: usize,
}

/// Per episode, the frames `from..to` the copy keeps (all, unless trimmed).
type Keep = HashMap<usize, (usize, usize)>;

/// What the data files told about each episode as the copy has it.
#[derive(Default)]
struct Written {
    spans: HashMap<usize, EpisodeSpan>,
    stages: HashMap<usize, Stages>,
    /// The copy's next global `index`.
    next_index: usize,
    trimmed: usize,
}

/// One row of a language column.
struct LanguageRow {
    content: String,
    style: Option<&'static str>,
    timestamp: f64,
}

/// Write `report`'s reading of `source` as a new dataset root at `out`.
pub fn annotate(
    source: &Path,
    out: &Path,
    report: &DatasetReport,
    opts: AnnotateOptions,
) -> Result<Annotated> {
    if out.exists() {
        bail!(
            "{} exists: the annotated copy goes to a new folder (the source is never changed)",
            out.display()
        );
    }
    let source = source
        .canonicalize()
        .with_context(|| format!("cannot read {}", source.display()))?;
    let parent = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if parent.canonicalize().is_ok_and(|p| p.starts_with(&source)) {
        bail!("{} is inside the dataset it annotates", out.display());
    }
    let name = out
        .file_name()
        .map_or("annotated".into(), |n| n.to_string_lossy().into_owned());
    // What a killed earlier call left: never a root, only its temporary folder.
    let stale = format!(".{name}.partial-");
    if let Ok(rd) = std::fs::read_dir(parent) {
        for e in rd.flatten() {
            if e.file_name().to_string_lossy().starts_with(&stale) {
                let _ = std::fs::remove_dir_all(e.path());
            }
        }
    }
    let tmp = parent.join(format!("{stale}{}", std::process::id()));
    let result = write_copy(&source, &tmp, report, opts);
    match result {
        Ok(mut a) => {
            std::fs::rename(&tmp, out)
                .with_context(|| format!("cannot move the annotated copy to {}", out.display()))?;
            a.root = out.to_path_buf();
            Ok(a)
        }
        Err(e) => {
            let _ = std::fs::remove_dir_all(&tmp);
            Err(e)
        }
    }
}

fn write_copy(
    source: &Path,
    tmp: &Path,
    report: &DatasetReport,
    opts: AnnotateOptions,
) -> Result<Annotated> {
    let ds = Dataset::open(source)?;
    let data_files: Vec<PathBuf> = {
        let mut f: Vec<PathBuf> = ds.episodes.iter().map(|e| e.file.clone()).collect();
        f.sort();
        f.dedup();
        f
    };
    copy_tree(source, tmp, &data_files)?;
    let runs: HashMap<usize, &RunRecord> = report.runs.iter().map(|(e, r)| (*e, r)).collect();
    let rows: HashMap<usize, &crate::pipeline::dataset::EpisodeRow> = report
        .summary
        .episodes
        .iter()
        .map(|r| (r.episode, r))
        .collect();
    // The frames kept: all but an idle start and end, where asked.
    let mut keep: Keep = HashMap::new();
    if opts.trim_idle {
        use crate::pipeline::dataset::IdleKind;
        for span in &report.summary.idle {
            let k = keep.entry(span.episode).or_insert((0, usize::MAX));
            match span.kind {
                IdleKind::Start => k.0 = k.0.max(span.to_frame),
                IdleKind::End => k.1 = k.1.min(span.from_frame),
                IdleKind::Inside => {}
            }
        }
    }
    let mut frames = 0;
    let mut annotated = 0;
    let mut written = Written::default();
    for file in &data_files {
        let (n, eps) = annotate_file(
            file,
            &tmp.join(file.strip_prefix(source)?),
            &runs,
            &rows,
            &keep,
            &mut written,
        )?;
        frames += n;
        annotated += eps;
    }
    let spans = opts.trim_idle.then_some(&written.spans);
    let stages = opts.sarm.then_some(&written.stages);
    if spans.is_some() || stages.is_some() {
        super::annotate_meta::rewrite(source, tmp, spans, stages, ds.fps)?;
    }
    if let Some(stages) = stages {
        super::annotate_meta::write_proportions(tmp, stages)?;
    }
    write_subtasks(tmp, report)?;
    write_info(source, tmp, opts.trim_idle.then_some(written.trimmed))?;
    Ok(Annotated {
        root: tmp.to_path_buf(),
        data_files: data_files.len(),
        frames,
        trimmed: written.trimmed,
        annotated_episodes: annotated,
    })
}

/// Every file of `source` in `to`, linked where the filesystem allows (they are never
/// written to: every file this copy changes is written anew and renamed over its link),
/// except `skip` (the data files, written anew) and info.json.
fn copy_tree(source: &Path, to: &Path, skip: &[PathBuf]) -> Result<()> {
    let mut stack = vec![source.to_path_buf()];
    let mut seen = 0usize;
    while let Some(dir) = stack.pop() {
        let rel = dir.strip_prefix(source)?;
        std::fs::create_dir_all(to.join(rel))
            .with_context(|| format!("cannot create {}", to.join(rel).display()))?;
        for entry in
            std::fs::read_dir(&dir).with_context(|| format!("cannot list {}", dir.display()))?
        {
            let path = entry?.path();
            seen += 1;
            if seen > 10_000_000 {
                bail!("{} holds more than ten million files", source.display());
            }
            let meta = std::fs::symlink_metadata(&path)?;
            if meta.is_dir() {
                stack.push(path);
            } else if meta.is_file()
                && !skip.contains(&path)
                && path != source.join("meta/info.json")
            {
                let dest = to.join(path.strip_prefix(source)?);
                if std::fs::hard_link(&path, &dest).is_err() {
                    std::fs::copy(&path, &dest).with_context(|| {
                        format!("cannot copy {} to {}", path.display(), dest.display())
                    })?;
                }
            }
        }
    }
    Ok(())
}

/// One data file with the annotation columns added and only the frames `keep` keeps; its
/// frames in the copy and annotated episodes. Files are taken in the dataset's order, so
/// the copy's global index runs on from one to the next.
fn annotate_file(
    from: &Path,
    to: &Path,
    runs: &HashMap<usize, &RunRecord>,
    rows: &HashMap<usize, &crate::pipeline::dataset::EpisodeRow>,
    keep: &Keep,
    written: &mut Written,
) -> Result<(usize, usize)> {
    let mut df = read_checked(from)?;
    for taken in ["language_persistent", "language_events", "subtask_index"] {
        if df.column(taken).is_ok() {
            bail!("{}: already has a {taken} column", from.display());
        }
    }
    let episodes: Vec<Option<i64>> = int_column(&df, "episode_index", from)?;
    let stamps: Vec<Option<f64>> = df
        .column("timestamp")
        .and_then(|c| c.cast(&DataType::Float64))
        .map_err(|e| anyhow!("{}: timestamp: {e}", from.display()))?
        .f64()
        .map_err(|e| anyhow!("{}: timestamp: {e}", from.display()))?
        .iter()
        .collect();
    // Each episode's frames in file order: frame k of an episode is its sample k.
    let mut frame_of = vec![0usize; episodes.len()];
    let mut count: BTreeMap<i64, usize> = BTreeMap::new();
    let mut stamps_of: HashMap<i64, Vec<f64>> = HashMap::new();
    for (i, e) in episodes.iter().enumerate() {
        if let Some(e) = e {
            let c = count.entry(*e).or_default();
            frame_of[i] = *c;
            *c += 1;
            stamps_of
                .entry(*e)
                .or_default()
                .push(stamps[i].unwrap_or(f64::NAN));
        }
    }
    // Per episode: the symbol at each sample, the persistent rows, the switch events.
    struct Reading {
        symbol_at: Vec<i64>,
        persistent: Vec<LanguageRow>,
        events: HashMap<usize, LanguageRow>,
    }
    let mut readings: HashMap<i64, Reading> = HashMap::new();
    for (&e, &n) in &count {
        let (Some(run), Some(row)) = (runs.get(&(e as usize)), rows.get(&(e as usize))) else {
            continue;
        };
        let map: HashMap<usize, usize> = row.symbols.iter().copied().collect();
        // The frame's own timestamp, as LeRobot stamps language rows.
        let own = &stamps_of[&e];
        let stamp_at = |sample: usize| -> f64 { own[sample.min(n - 1)] };
        let mut symbol_at = vec![-1i64; n];
        let mut persistent = Vec::new();
        let mut events = HashMap::new();
        for (k, t) in run.trace.iter().enumerate() {
            let end = run.trace.get(k + 1).map_or(n, |x| x.start.min(n));
            let symbol = map.get(&t.symbol).copied();
            for s in symbol_at.iter_mut().take(end).skip(t.start.min(n)) {
                *s = symbol.map_or(-1, |v| v as i64);
            }
            let Some(symbol) = symbol else { continue };
            persistent.push(LanguageRow {
                content: format!("S{symbol}"),
                style: Some("subtask"),
                timestamp: stamp_at(t.start),
            });
            if k > 0 && t.start < n {
                events.insert(
                    t.start,
                    LanguageRow {
                        content: format!("switch to S{symbol}"),
                        style: None,
                        timestamp: stamp_at(t.start),
                    },
                );
            }
        }
        for c in &run.controllers {
            let start = c.start.unwrap_or(c.peak).min(n.saturating_sub(1));
            let goal: serde_json::Map<String, serde_json::Value> = run
                .joints
                .iter()
                .zip(&c.goal)
                .map(|(j, g)| (j.clone(), serde_json::json!(g)))
                .collect();
            persistent.push(LanguageRow {
                content: serde_json::json!({
                    "symbol": map.get(&c.cluster),
                    "goal": goal,
                    "gain": c.gain,
                    "law": "u = gain * (goal - position)",
                })
                .to_string(),
                style: Some("motion"),
                timestamp: stamp_at(start),
            });
        }
        persistent.sort_by(|a, b| a.timestamp.total_cmp(&b.timestamp));
        written
            .stages
            .insert(e as usize, stages_of(run, &map, n, keep.get(&(e as usize))));
        readings.insert(
            e,
            Reading {
                symbol_at,
                persistent,
                events,
            },
        );
    }
    let persistent_of = |rows: &[LanguageRow]| language_series(rows, true);
    let empty_persistent = persistent_of(&[])?;
    let empty_event = language_series(&[], false)?;
    let mut persistent_cache: HashMap<i64, Series> = HashMap::new();
    for (e, r) in &readings {
        persistent_cache.insert(*e, persistent_of(&r.persistent)?);
    }
    let mut persistent: Vec<Series> = Vec::with_capacity(episodes.len());
    let mut events: Vec<Series> = Vec::with_capacity(episodes.len());
    let mut subtask: Vec<i64> = Vec::with_capacity(episodes.len());
    for (i, e) in episodes.iter().enumerate() {
        let reading = e.and_then(|e| readings.get(&e));
        persistent.push(
            e.and_then(|e| persistent_cache.get(&e))
                .cloned()
                .unwrap_or_else(|| empty_persistent.clone()),
        );
        events.push(match reading.and_then(|r| r.events.get(&frame_of[i])) {
            Some(row) => language_series(std::slice::from_ref(row), false)?,
            None => empty_event.clone(),
        });
        subtask.push(reading.map_or(-1, |r| r.symbol_at.get(frame_of[i]).copied().unwrap_or(-1)));
    }
    df.with_column(Series::new("language_persistent".into(), persistent).into())
        .and_then(|d| d.with_column(Series::new("language_events".into(), events).into()))
        .and_then(|d| d.with_column(Series::new("subtask_index".into(), subtask).into()))
        .map_err(|e| anyhow!("{}: {e}", from.display()))?;
    if !keep.is_empty() {
        trim(&mut df, &episodes, &frame_of, keep, written, from)?;
    }
    write_parquet(to, &mut df)?;
    Ok((df.height(), readings.len()))
}

/// Only the frames `keep` keeps, renumbered: `frame_index` from 0 in each episode, `index`
/// on across the dataset; each episode's span in the copy recorded in `written`.
fn trim(
    df: &mut DataFrame,
    episodes: &[Option<i64>],
    frame_of: &[usize],
    keep: &Keep,
    written: &mut Written,
    from: &Path,
) -> Result<()> {
    let kept: Vec<bool> = episodes
        .iter()
        .zip(frame_of)
        .map(|(e, &k)| match e.and_then(|e| keep.get(&(e as usize))) {
            Some(&(a, b)) => a <= k && k < b,
            None => true,
        })
        .collect();
    let mut frame_index = Vec::with_capacity(episodes.len());
    let mut index = Vec::with_capacity(episodes.len());
    for ((e, &k), &kept) in episodes.iter().zip(frame_of).zip(&kept) {
        let first = e.and_then(|e| keep.get(&(e as usize))).map_or(0, |k| k.0);
        frame_index.push(k.saturating_sub(first) as i64);
        index.push(written.next_index as i64);
        if kept {
            written.next_index += 1;
            if let Some(e) = e {
                let span = written.spans.entry(*e as usize).or_insert(EpisodeSpan {
                    from_index: written.next_index - 1,
                    ..EpisodeSpan::default()
                });
                span.length += 1;
                span.to_index = written.next_index;
            }
        }
    }
    let err = |e: PolarsError| anyhow!("{}: {e}", from.display());
    for (name, values) in [("frame_index", frame_index), ("index", index)] {
        let Ok(old) = df.column(name) else { continue };
        let dtype = old.dtype().clone();
        let s = Series::new(name.into(), values).cast(&dtype).map_err(err)?;
        df.with_column(s.into_column()).map_err(err)?;
    }
    *df = df
        .filter(&BooleanChunked::new("kept".into(), &kept))
        .map_err(err)?;
    written.trimmed += kept.iter().filter(|k| !**k).count();
    Ok(())
}

/// An episode's steps (its trace, each run of one dataset symbol one step) as SARM's
/// stages, in the copy's frames: `n` frames in the source, `keep` the frames kept.
fn stages_of(
    run: &RunRecord,
    symbols: &HashMap<usize, usize>,
    n: usize,
    keep: Option<&(usize, usize)>,
) -> Stages {
    let (from, to) = keep.map_or((0, n), |&(a, b)| (a, b.min(n)));
    let length = to.saturating_sub(from) as i64;
    let mut out = Stages::default();
    for row in &run.trace {
        let Some(&symbol) = symbols.get(&row.symbol) else {
            continue;
        };
        if row.start >= to {
            break;
        }
        let name = format!("S{symbol}");
        let start = row.start.saturating_sub(from) as i64;
        if out.names.last() == Some(&name) {
            continue;
        }
        if let Some(end) = out.end_frames.last_mut() {
            *end = start;
        }
        if out.start_frames.last() == Some(&start) {
            // A step the trim left no frame of gives its place to the next.
            out.names.pop();
            out.start_frames.pop();
            out.end_frames.pop();
        }
        out.names.push(name);
        out.start_frames.push(start);
        out.end_frames.push(length);
    }
    out
}

/// A language column's rows for one frame, as LeRobot's schema has them: `role`,
/// `content`, `style`, `timestamp` (persistent rows only), `camera`, `tool_calls`.
fn language_series(rows: &[LanguageRow], persistent: bool) -> Result<Series> {
    let n = rows.len();
    let mut fields: Vec<Series> = vec![
        Series::new("role".into(), vec!["assistant"; n]),
        Series::new(
            "content".into(),
            rows.iter()
                .map(|r| Some(r.content.clone()))
                .collect::<Vec<_>>(),
        ),
        Series::new(
            "style".into(),
            rows.iter().map(|r| r.style).collect::<Vec<Option<&str>>>(),
        ),
    ];
    if persistent {
        fields.push(Series::new(
            "timestamp".into(),
            rows.iter()
                .map(|r| r.timestamp as f32)
                .collect::<Vec<f32>>(),
        ));
    }
    fields.push(Series::full_null("camera".into(), n, &DataType::String));
    fields.push(Series::full_null(
        "tool_calls".into(),
        n,
        &DataType::List(Box::new(DataType::String)),
    ));
    Ok(StructChunked::from_series("".into(), n, fields.iter())?.into_series())
}

/// `meta/subtasks.parquet`: each dataset symbol and its goal in words.
fn write_subtasks(tmp: &Path, report: &DatasetReport) -> Result<()> {
    let s = &report.summary;
    let text: Vec<String> = s
        .symbols
        .iter()
        .map(|sym| {
            let goal: Vec<String> = s
                .joints
                .iter()
                .zip(&sym.goal)
                .filter(|(_, g)| g.is_finite())
                .map(|(j, g)| format!("{j} {g:.3}"))
                .collect();
            format!("S{}: go to {}", sym.symbol, goal.join(", "))
        })
        .collect();
    let mut df = DataFrame::new_infer_height(vec![
        Series::new(
            "subtask_index".into(),
            s.symbols
                .iter()
                .map(|x| x.symbol as i64)
                .collect::<Vec<_>>(),
        )
        .into(),
        Series::new("subtask".into(), text).into(),
    ])?;
    write_parquet(&tmp.join("meta").join("subtasks.parquet"), &mut df)
}

/// info.json with the annotation features declared as LeRobot declares them, and its
/// frame count less the `trimmed` frames.
fn write_info(source: &Path, tmp: &Path, trimmed: Option<usize>) -> Result<()> {
    let path = source.join("meta").join("info.json");
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    let mut info: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))?;
    let features = info
        .get_mut("features")
        .and_then(|f| f.as_object_mut())
        .ok_or_else(|| anyhow!("{}: no features", path.display()))?;
    for key in ["language_persistent", "language_events"] {
        features.insert(
            key.into(),
            serde_json::json!({"dtype": "language", "shape": [1], "names": null}),
        );
    }
    features.insert(
        "subtask_index".into(),
        serde_json::json!({"dtype": "int64", "shape": [1], "names": null}),
    );
    if let (Some(trimmed), Some(total)) = (trimmed, info["total_frames"].as_u64()) {
        info["total_frames"] = (total.saturating_sub(trimmed as u64)).into();
    }
    write_new(
        &tmp.join("meta").join("info.json"),
        serde_json::to_string_pretty(&info)?.as_bytes(),
    )
}
