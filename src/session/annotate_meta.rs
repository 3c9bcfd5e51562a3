//! The annotated copy's episode metadata: lengths and index ranges after `--trim-idle`,
//! and with `--sarm` the subtask columns SARM's reward model reads.
//!
//! SARM's columns follow LeRobot's own annotator
//! (`lerobot/data_processing/sarm_annotations/subtask_annotation.py`,
//! `save_annotations_to_dataset` and `compute_temporal_proportions`): per episode, in
//! `meta/episodes/*.parquet` (v3.x) or `meta/episodes.jsonl` (v2.x),
//! `sparse_subtask_names`, `sparse_subtask_start_times`, `sparse_subtask_end_times`
//! (seconds from the episode's start), `sparse_subtask_start_frames` and
//! `sparse_subtask_end_frames` (frames, one step's end the next one's start), the same
//! five without the `sparse_` prefix (the older names it still reads), and
//! `meta/temporal_proportions_sparse.json`: each subtask's mean share of an episode's
//! frames over the episodes that have it, normalised to sum to one (SARM's formula 1).

use anyhow::{anyhow, Context, Result};
use polars::io::parquet::write::KeyValueMetadata;
use polars::prelude::*;
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

/// An episode as the copy has it, after any trimming.
#[derive(Debug, Clone, Default)]
pub struct EpisodeSpan {
    pub length: usize,
    /// The copy's global `index` of its first frame and one past its last.
    pub from_index: usize,
    pub to_index: usize,
}

/// One episode's steps as SARM's stages: name and frames `start..end` in the copy.
#[derive(Debug, Clone, Default)]
pub struct Stages {
    pub names: Vec<String>,
    pub start_frames: Vec<i64>,
    pub end_frames: Vec<i64>,
}

/// The five columns of one prefix ("sparse_" or "", the older names).
const COLUMNS: [&str; 5] = [
    "subtask_names",
    "subtask_start_times",
    "subtask_end_times",
    "subtask_start_frames",
    "subtask_end_frames",
];

/// Rewrite the episode metadata of `tmp` (a copy of `source`): with `spans`, each
/// episode's length and index range; with `stages`, SARM's columns. The files of `tmp`
/// may be links to the source's: each is written anew and renamed over its link.
pub fn rewrite(
    source: &Path,
    tmp: &Path,
    spans: Option<&HashMap<usize, EpisodeSpan>>,
    stages: Option<&HashMap<usize, Stages>>,
    fps: f64,
) -> Result<()> {
    let jsonl = source.join("meta").join("episodes.jsonl");
    if jsonl.is_file() {
        return rewrite_jsonl(
            &jsonl,
            &tmp.join("meta").join("episodes.jsonl"),
            spans,
            stages,
            fps,
        );
    }
    let dir = source.join("meta").join("episodes");
    if !dir.is_dir() {
        // A v2.0 copy with only info.json: nothing lists the episodes to rewrite.
        return Ok(());
    }
    let files = crate::log::lerobot::episode_tables(source)?;
    for f in files {
        let to = tmp.join(f.strip_prefix(source)?);
        rewrite_parquet(&f, &to, spans, stages, fps)?;
    }
    Ok(())
}

fn rewrite_parquet(
    from: &Path,
    to: &Path,
    spans: Option<&HashMap<usize, EpisodeSpan>>,
    stages: Option<&HashMap<usize, Stages>>,
    fps: f64,
) -> Result<()> {
    let mut df = read_checked(from)?;
    let episodes: Vec<Option<usize>> = int_column(&df, "episode_index", from)?
        .into_iter()
        .map(|v| v.filter(|v| *v >= 0).map(|v| v as usize))
        .collect();
    let err = |e: PolarsError| anyhow!("{}: {e}", from.display());
    if let Some(spans) = spans {
        for (name, pick) in [
            (
                "length",
                (|s: &EpisodeSpan| s.length) as fn(&EpisodeSpan) -> usize,
            ),
            ("dataset_from_index", |s| s.from_index),
            ("dataset_to_index", |s| s.to_index),
        ] {
            let Ok(old) = df.column(name) else { continue };
            let dtype = old.dtype().clone();
            let before: Vec<Option<i64>> = old
                .cast(&DataType::Int64)
                .map_err(err)?
                .i64()
                .map_err(err)?
                .iter()
                .collect();
            let values: Vec<Option<i64>> = episodes
                .iter()
                .zip(before)
                .map(|(e, v)| match e.and_then(|e| spans.get(&e)) {
                    Some(s) => Some(pick(s) as i64),
                    None => v,
                })
                .collect();
            let s = Series::new(name.into(), values).cast(&dtype).map_err(err)?;
            df.with_column(s.into_column()).map_err(err)?;
        }
    }
    if let Some(stages) = stages {
        for prefix in ["sparse_", ""] {
            for (k, column) in COLUMNS.iter().enumerate() {
                let cells: Vec<Option<Series>> = episodes
                    .iter()
                    .map(|e| {
                        e.and_then(|e| stages.get(&e))
                            .map(|s| stage_cell(s, k, fps))
                    })
                    .collect();
                let dtype = match k {
                    0 => DataType::String,
                    1 | 2 => DataType::Float64,
                    _ => DataType::Int64,
                };
                let mut s = Series::new(format!("{prefix}{column}").into(), cells);
                if s.dtype() != &DataType::List(Box::new(dtype.clone())) {
                    // Every cell empty: the list's inner type is not known from them.
                    s = s.cast(&DataType::List(Box::new(dtype))).map_err(err)?;
                }
                df.with_column(s.into_column()).map_err(err)?;
            }
        }
    }
    write_parquet(to, &mut df)
}

/// Frames as seconds from the episode's start, as LeRobot's annotator counts them.
fn seconds(frames: &[i64], fps: f64) -> Vec<f64> {
    frames.iter().map(|&x| x as f64 / fps).collect()
}

/// One cell of SARM's column `k` (in [`COLUMNS`] order) for an episode.
fn stage_cell(s: &Stages, k: usize, fps: f64) -> Series {
    let times = |f: &[i64]| seconds(f, fps);
    match k {
        0 => Series::new("".into(), s.names.clone()),
        1 => Series::new("".into(), times(&s.start_frames)),
        2 => Series::new("".into(), times(&s.end_frames)),
        3 => Series::new("".into(), s.start_frames.clone()),
        _ => Series::new("".into(), s.end_frames.clone()),
    }
}

fn rewrite_jsonl(
    from: &Path,
    to: &Path,
    spans: Option<&HashMap<usize, EpisodeSpan>>,
    stages: Option<&HashMap<usize, Stages>>,
    fps: f64,
) -> Result<()> {
    let text =
        std::fs::read_to_string(from).with_context(|| format!("cannot read {}", from.display()))?;
    let mut out = String::with_capacity(text.len());
    for (n, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let mut v: serde_json::Value = serde_json::from_str(line)
            .with_context(|| format!("{} line {}: not JSON", from.display(), n + 1))?;
        let episode = v["episode_index"].as_u64().map(|e| e as usize);
        let obj = v
            .as_object_mut()
            .ok_or_else(|| anyhow!("{} line {}: not a JSON object", from.display(), n + 1))?;
        if let Some(s) = episode.and_then(|e| spans.and_then(|m| m.get(&e))) {
            obj.insert("length".into(), s.length.into());
        }
        if let Some(s) = episode.and_then(|e| stages.and_then(|m| m.get(&e))) {
            let times = |f: &[i64]| seconds(f, fps);
            for prefix in ["sparse_", ""] {
                let values = [
                    serde_json::json!(s.names),
                    serde_json::json!(times(&s.start_frames)),
                    serde_json::json!(times(&s.end_frames)),
                    serde_json::json!(s.start_frames),
                    serde_json::json!(s.end_frames),
                ];
                for (column, value) in COLUMNS.iter().zip(values) {
                    obj.insert(format!("{prefix}{column}"), value);
                }
            }
        }
        out.push_str(&serde_json::to_string(&v)?);
        out.push('\n');
    }
    write_new(to, out.as_bytes())
}

/// `meta/temporal_proportions_sparse.json`: each stage's mean share of an episode's
/// frames, over the episodes that have it, normalised to sum to one; in symbol order.
pub fn write_proportions(tmp: &Path, stages: &HashMap<usize, Stages>) -> Result<()> {
    let mut shares: BTreeMap<usize, (String, f64, usize)> = BTreeMap::new();
    for s in stages.values() {
        let total: i64 = s
            .start_frames
            .iter()
            .zip(&s.end_frames)
            .map(|(a, b)| b - a)
            .sum();
        if total <= 0 {
            continue;
        }
        let mut own: BTreeMap<&str, i64> = BTreeMap::new();
        for ((name, a), b) in s.names.iter().zip(&s.start_frames).zip(&s.end_frames) {
            *own.entry(name).or_default() += b - a;
        }
        for (name, frames) in own {
            let order = name.trim_start_matches('S').parse().unwrap_or(usize::MAX);
            let e = shares.entry(order).or_insert((name.to_string(), 0.0, 0));
            e.1 += frames as f64 / total as f64;
            e.2 += 1;
        }
    }
    let sum: f64 = shares.values().map(|(_, s, n)| s / *n as f64).sum();
    let mut out = serde_json::Map::new();
    for (_, (name, s, n)) in shares {
        let mean = s / n as f64;
        out.insert(
            name,
            serde_json::json!(if sum > 0.0 { mean / sum } else { 0.0 }),
        );
    }
    write_new(
        &tmp.join("meta").join("temporal_proportions_sparse.json"),
        serde_json::to_string_pretty(&serde_json::Value::Object(out))?.as_bytes(),
    )
}

/// A Parquet file of the dataset, its pages and footer checked before polars reads it.
pub(super) fn read_checked(path: &Path) -> Result<DataFrame> {
    crate::log::parquet_footer::check_file(path)?;
    let file =
        std::fs::File::open(path).with_context(|| format!("cannot open {}", path.display()))?;
    ParquetReader::new(file)
        .finish()
        .map_err(|e| anyhow!("{}: {e}", path.display()))
}

/// A column of whole numbers, as i64 (null where a value is missing).
pub(super) fn int_column(df: &DataFrame, name: &str, path: &Path) -> Result<Vec<Option<i64>>> {
    Ok(df
        .column(name)
        .and_then(|c| c.cast(&DataType::Int64))
        .map_err(|e| anyhow!("{}: {name}: {e}", path.display()))?
        .i64()
        .map_err(|e| anyhow!("{}: {name}: {e}", path.display()))?
        .iter()
        .collect())
}

/// Write a Parquet file anew and rename it into place: the copy's files may be links to
/// the source's, which must never be written through.
pub(super) fn write_parquet(path: &Path, df: &mut DataFrame) -> Result<()> {
    let fresh = fresh_path(path)?;
    let f = std::fs::File::create(&fresh)
        .with_context(|| format!("cannot write {}", fresh.display()))?;
    // The Arrow schema in the footer with plain strings and lists, not views: pandas and
    // Hugging Face datasets read those.
    let arrow = df.schema().to_arrow(CompatLevel::oldest());
    let key = polars_parquet::write::schema_to_metadata_key(&arrow);
    ParquetWriter::new(f)
        .with_key_value_metadata(Some(KeyValueMetadata::Static(vec![key])))
        .finish(df)
        .map_err(|e| anyhow!("cannot write {}: {e}", path.display()))?;
    std::fs::rename(&fresh, path).with_context(|| format!("cannot write {}", path.display()))
}

/// Write a file anew and rename it into place (see [`write_parquet`]).
pub(super) fn write_new(path: &Path, bytes: &[u8]) -> Result<()> {
    let fresh = fresh_path(path)?;
    std::fs::write(&fresh, bytes).with_context(|| format!("cannot write {}", fresh.display()))?;
    std::fs::rename(&fresh, path).with_context(|| format!("cannot write {}", path.display()))
}

fn fresh_path(path: &Path) -> Result<PathBuf> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".new");
    Ok(path.with_file_name(name))
}
