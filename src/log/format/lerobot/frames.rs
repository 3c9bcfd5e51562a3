//! A LeRobot dataset's data files: Parquet read once for both an episode's rows and its
//! content hash, damage caught and named by column, and files held while unchanged
//! inside [`remembering_files`] (a v3.0 file packs many episodes).

use super::super::super::LoadOptions;
use super::meta::{Dataset, Episode};
use super::parquet::{columns_in, read_data};
use anyhow::{anyhow, bail, Context, Result};
use polars::prelude::*;
use std::path::{Path, PathBuf};

/// Every row of the state column, `width` numbers a row: fixed-size lists (LeRobot's own
/// writer) or variable-length lists (as some publishers write them, e.g. Reachy 2), each
/// row checked against info.json's shape.
pub(super) fn state_values(state: &Column, width: usize, f: &Path) -> Result<Vec<f64>> {
    let err = |e: PolarsError| anyhow!("{}: observation.state: {e}", f.display());
    let numbers = |s: &Series| -> Result<Vec<Option<f64>>> {
        Ok(s.cast(&DataType::Float64)
            .map_err(err)?
            .f64()
            .map_err(err)?
            .iter()
            .collect())
    };
    let values: Vec<Option<f64>> = match state.dtype() {
        DataType::Array(_, w) if *w == width => {
            if state.null_count() > 0 {
                bail!("{}: observation.state has missing rows", f.display());
            }
            numbers(&state.array().map_err(err)?.get_inner())?
        }
        DataType::List(inner) if inner.is_primitive_numeric() => {
            let lists = state.list().map_err(err)?;
            let mut out = Vec::with_capacity(lists.len() * width);
            for (row, list) in lists.amortized_iter().enumerate() {
                let list = list.ok_or_else(|| {
                    anyhow!("{}: observation.state row {row} is missing", f.display())
                })?;
                let row_values = numbers(list.as_ref())?;
                if row_values.len() != width {
                    bail!(
                        "{}: observation.state row {row} has {} numbers; info.json's shape says {width}",
                        f.display(),
                        row_values.len()
                    );
                }
                out.extend(row_values);
            }
            out
        }
        other => bail!(
            "{}: observation.state is {other}; expected lists of {width} numbers (info.json's shape)",
            f.display()
        ),
    };
    values
        .into_iter()
        .enumerate()
        .map(|(i, v)| {
            v.ok_or_else(|| {
                anyhow!(
                    "{}: observation.state row {} has a missing value",
                    f.display(),
                    i / width
                )
            })
        })
        .collect()
}

/// Inside [`remembering_files`]: read each data file once.
pub(super) static REMEMBERING: std::sync::atomic::AtomicUsize =
    std::sync::atomic::AtomicUsize::new(0);

/// Run `work` with each dataset file read (and hashed) once while it is unchanged: a v3.0
/// data file packs many episodes, and `funnel dataset` reads every one. Outside it, every
/// load reads its file afresh (a file rewritten within the clock's resolution at the same
/// length would otherwise look unchanged).
pub fn remembering_files<T>(work: impl FnOnce() -> T) -> T {
    use std::sync::atomic::Ordering;
    REMEMBERING.fetch_add(1, Ordering::SeqCst);
    let out = work();
    if REMEMBERING.fetch_sub(1, Ordering::SeqCst) == 1 {
        DATA_FILES.clear();
        DATA_HASHES.clear();
    }
    out
}

/// What a file holds, read once while it is unchanged (the same length and modification
/// time), inside [`remembering_files`]. A few files are held; the oldest goes first.
pub(super) struct Memo<T> {
    held: std::sync::Mutex<Vec<(FileKey, std::sync::Arc<T>)>>,
}

pub(super) type FileKey = (PathBuf, u64, Option<std::time::SystemTime>);

pub(super) const MEMO_FILES: usize = 4;

pub(super) fn file_key(path: &Path) -> Result<FileKey> {
    let m = std::fs::metadata(path).with_context(|| format!("cannot read {}", path.display()))?;
    Ok((path.to_path_buf(), m.len(), m.modified().ok()))
}

impl<T> Memo<T> {
    const fn new() -> Self {
        Memo {
            held: std::sync::Mutex::new(Vec::new()),
        }
    }

    /// The file's value, made by `make` unless held. Made outside the lock, so files are
    /// read side by side (two threads may both make one the first time).
    fn clear(&self) {
        self.held.lock().unwrap_or_else(|e| e.into_inner()).clear();
    }

    fn get(&self, path: &Path, make: impl FnOnce() -> Result<T>) -> Result<std::sync::Arc<T>> {
        if REMEMBERING.load(std::sync::atomic::Ordering::SeqCst) == 0 {
            return Ok(std::sync::Arc::new(make()?));
        }
        let key = file_key(path)?;
        let held = |h: &Vec<(FileKey, std::sync::Arc<T>)>| {
            h.iter().find(|(k, _)| *k == key).map(|(_, v)| v.clone())
        };
        if let Some(v) = held(&self.held.lock().unwrap_or_else(|e| e.into_inner())) {
            return Ok(v);
        }
        let value = std::sync::Arc::new(make()?);
        let mut h = self.held.lock().unwrap_or_else(|e| e.into_inner());
        if held(&h).is_none() {
            h.push((key, value.clone()));
            if h.len() > MEMO_FILES {
                h.remove(0);
            }
        }
        Ok(value)
    }
}

/// A data file's rows: each row's episode, `width` positions and stamp; and the digest
/// of the info.json it was read under and its bytes, read once for both.
pub(super) struct Rows {
    width: usize,
    episodes: Vec<Option<i64>>,
    values: Vec<f64>,
    stamps: Vec<Option<f64>>,
    info: String,
    digest: sha2::Sha256,
}

pub(super) static DATA_FILES: Memo<Rows> = Memo::new();

pub(super) fn read_rows(f: &Path, width: usize, info: &str) -> Result<Rows> {
    use sha2::Digest;
    let bytes = read_data(f)?;
    let mut digest = sha2::Sha256::new();
    digest.update(info.as_bytes());
    digest.update(&bytes);
    let df = columns_in(
        f,
        &bytes,
        &["observation.state", "timestamp", "episode_index"],
    )?;
    drop(bytes);
    let episodes: Vec<Option<i64>> = df
        .column("episode_index")
        .and_then(|c| c.cast(&DataType::Int64))
        .map_err(|e| anyhow!("{}: episode_index: {e}", f.display()))?
        .i64()
        .map_err(|e| anyhow!("{}: episode_index: {e}", f.display()))?
        .iter()
        .collect();
    let state = df
        .column("observation.state")
        .map_err(|e| anyhow!("{}: {e}", f.display()))?;
    let values = state_values(state, width, f)?;
    if values.len() != episodes.len() * width {
        bail!(
            "{}: observation.state has {} values for {} rows of {width}",
            f.display(),
            values.len(),
            episodes.len()
        );
    }
    let stamps: Vec<Option<f64>> = df
        .column("timestamp")
        .and_then(|c| c.cast(&DataType::Float64))
        .map_err(|e| anyhow!("{}: timestamp: {e}", f.display()))?
        .f64()
        .map_err(|e| anyhow!("{}: timestamp: {e}", f.display()))?
        .iter()
        .collect();
    Ok(Rows {
        width,
        episodes,
        values,
        stamps,
        info: info.to_string(),
        digest,
    })
}

/// The rows of one episode: positions (row-major, `width` a row) and stamps (seconds).
/// And the episode's content hash ([`content_hash`]), from the same read of its file.
pub(super) fn episode_rows(ds: &Dataset, ep: &Episode) -> Result<(Vec<f64>, Vec<f64>, String)> {
    use sha2::Digest;
    let (width, info) = (ds.joint_names.len(), ds.info_text.as_str());
    let mut rows = DATA_FILES.get(&ep.file, || read_rows(&ep.file, width, info))?;
    if rows.width != width || rows.info != info {
        rows = std::sync::Arc::new(read_rows(&ep.file, width, info)?);
    }
    let mut digest = rows.digest.clone();
    digest.update(format!("episode {}", ep.index).as_bytes());
    let hash = format!("{:x}", digest.finalize());
    let mut positions = Vec::new();
    let mut times = Vec::new();
    for (row, e) in rows.episodes.iter().enumerate() {
        if *e == Some(ep.index as i64) {
            positions.extend_from_slice(&rows.values[row * width..(row + 1) * width]);
            times.push(rows.stamps[row].unwrap_or(f64::NAN));
        }
    }
    Ok((positions, times, hash))
}

/// SHA-256 naming what an episode's run explained: the dataset's info.json, the
/// episode's data file and its index.
pub fn content_hash(root: &Path, opts: &LoadOptions) -> Result<String> {
    use sha2::Digest;
    let ds = Dataset::open(root)?;
    let ep = match opts.episode {
        Some(i) => ds.episode(i)?,
        None => &ds.episodes[0],
    };
    let info = ds.info_text.clone();
    // The digest of the data file's bytes is taken once per file (a v3.0 file packs many
    // episodes); the info.json it follows is part of what is held.
    let data = DATA_HASHES.get(&ep.file, || {
        let bytes = std::fs::read(&ep.file)
            .with_context(|| format!("cannot read {}", ep.file.display()))?;
        let mut h = sha2::Sha256::new();
        h.update(info.as_bytes());
        h.update(&bytes);
        Ok((info.clone(), h))
    })?;
    let mut h = if data.0 == info {
        data.1.clone()
    } else {
        let mut h = sha2::Sha256::new();
        h.update(info.as_bytes());
        h.update(
            std::fs::read(&ep.file)
                .with_context(|| format!("cannot read {}", ep.file.display()))?,
        );
        h
    };
    h.update(format!("episode {}", ep.index).as_bytes());
    Ok(format!("{:x}", h.finalize()))
}

/// Each data file's digest so far (after info.json and the file), by file.
pub(super) static DATA_HASHES: Memo<(String, sha2::Sha256)> = Memo::new();
