//! The session store: every run as Parquet tables (polars stays inside this module).
//!
//! Layout, readable by any Parquet engine as one dataset per table:
//!
//! ```text
//! STORE/runs/<run id>/run.parquet          one row: spec, config, derived scales, summary, score
//! STORE/runs/<run id>/steps.parquet        one row per filter step
//! STORE/runs/<run id>/controllers.parquet  one row per controller found
//! STORE/runs/<run id>/clusters.parquet     one row per cluster
//! STORE/runs/<run id>/elbow.parquet        the curve K was chosen on
//! STORE/index.jsonl                        every run row, a cache for listing (index.rs)
//! ```
//!
//! Every table carries `run_id`, so `STORE/runs/*/steps.parquet` read together joins to
//! `STORE/runs/*/run.parquet`. Run ids hold the time and a random part, so stores
//! gathered from many machines merge by copying folders. A session is written under
//! `STORE/.incoming/` and renamed into `runs/` whole: a run killed while saving leaves
//! nothing in `runs/`, and concurrent writers never share a folder.

pub mod annotate;
mod annotate_meta;
pub mod compare;
pub mod dataset;
pub mod export;
pub mod index;
pub mod sweep;
pub mod tables;

use crate::pipeline::record::{RunRecord, RECORD_SCHEMA};
use anyhow::{anyhow, bail, Context, Result};
use polars::prelude::*;
use std::path::{Path, PathBuf};

/// The store's default folder, relative to the working directory.
pub const DEFAULT_STORE: &str = "sessions";

pub struct Store {
    root: PathBuf,
}

/// A file of the store that could not be read, and why.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Problem {
    pub path: String,
    pub error: String,
}

/// What listing the store found.
#[derive(Debug, Default)]
pub struct Listing {
    /// Run rows, oldest first (step and controller tables not loaded).
    pub runs: Vec<RunRecord>,
    pub problems: Vec<Problem>,
    /// Saves that never finished (a run killed while saving); never listed as runs.
    pub unfinished: usize,
}

/// Which runs to list.
#[derive(Debug, Clone, Default)]
pub struct Filter {
    /// Substring of the log's path, or a prefix of its content hash.
    pub log: Option<String>,
    pub prior: Option<String>,
    pub particles: Option<usize>,
    pub seed: Option<u64>,
    pub tag: Option<String>,
}

impl Filter {
    pub fn matches(&self, r: &RunRecord) -> bool {
        self.log.as_ref().is_none_or(|l| {
            r.spec.log.contains(l.as_str()) || r.spec.log_hash.starts_with(l.as_str())
        }) && self.prior.as_ref().is_none_or(|p| &r.spec.prior == p)
            && self.particles.is_none_or(|n| r.spec.particles == n)
            && self.seed.is_none_or(|s| r.spec.seed == s)
            && self
                .tag
                .as_ref()
                .is_none_or(|t| r.tags.iter().any(|x| x == t))
    }
}

fn write_parquet(path: &Path, mut df: DataFrame) -> Result<()> {
    let file =
        std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut w = std::io::BufWriter::new(file);
    ParquetWriter::new(&mut w)
        .finish(&mut df)
        .map_err(|e| anyhow!("cannot write {}: {e}", path.display()))?;
    let file = w
        .into_inner()
        .map_err(|e| anyhow!("cannot write {}: {}", path.display(), e.error()))?;
    file.sync_all()
        .with_context(|| format!("cannot sync {}", path.display()))?;
    Ok(())
}

pub fn read_parquet(path: &Path) -> Result<DataFrame> {
    crate::log::parquet_footer::check_file(path)?;
    let file =
        std::fs::File::open(path).with_context(|| format!("cannot open {}", path.display()))?;
    ParquetReader::new(file)
        .finish()
        .map_err(|e| anyhow!("{}: not a readable Parquet file ({e})", path.display()))
}

fn sync_dir(path: &Path) {
    // Makes the rename durable; not every file system lets a folder be opened for it.
    if let Ok(d) = std::fs::File::open(path) {
        let _ = d.sync_all();
    }
}

/// Read a run table, refusing one written by another store schema.
fn read_run_table(path: &Path) -> Result<RunRecord> {
    let df = read_parquet(path)?;
    let version = tables::schema_of(&df, path).map_err(|_| {
        anyhow!(
            "{}: not a Funnel run table (no schema_version)",
            path.display()
        )
    })?;
    if version != RECORD_SCHEMA as u64 {
        let who = if version > RECORD_SCHEMA as u64 {
            "a newer Funnel; upgrade Funnel to read it"
        } else {
            "an older Funnel; this version cannot read it, re-run it"
        };
        bail!("{}: written with store schema {version} by {who} (this Funnel {} reads schema {RECORD_SCHEMA})", path.display(), env!("CARGO_PKG_VERSION"));
    }
    tables::record_from_run(&df, path)
}

impl Store {
    pub fn new(root: impl Into<PathBuf>) -> Self {
        Store { root: root.into() }
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    fn runs_dir(&self) -> PathBuf {
        self.root.join("runs")
    }

    pub fn session_dir(&self, id: &str) -> PathBuf {
        self.runs_dir().join(id)
    }

    /// Write a session whole, or not at all.
    pub fn save(&self, record: &RunRecord) -> Result<PathBuf> {
        let incoming = self.root.join(".incoming");
        std::fs::create_dir_all(&incoming)
            .with_context(|| format!("cannot create the session store {}", self.root.display()))?;
        std::fs::create_dir_all(self.runs_dir())
            .with_context(|| format!("cannot create {}", self.runs_dir().display()))?;
        let tmp = incoming.join(format!("{}.{}", record.id, std::process::id()));
        std::fs::create_dir(&tmp).with_context(|| format!("cannot create {}", tmp.display()))?;
        let written = (|| -> Result<()> {
            for t in tables::TABLES {
                write_parquet(
                    &tmp.join(format!("{t}.parquet")),
                    tables::frame_of(t, record)?,
                )?;
            }
            Ok(())
        })();
        if let Err(e) = written {
            let _ = std::fs::remove_dir_all(&tmp);
            return Err(e);
        }
        sync_dir(&tmp);
        let dest = self.session_dir(&record.id);
        // rename(2) does not replace a non-empty folder: a second session with this id
        // (which only a clock going backwards could give) fails rather than clobbers.
        std::fs::rename(&tmp, &dest)
            .with_context(|| format!("cannot move the session into {}", dest.display()))?;
        sync_dir(&self.runs_dir());
        Ok(dest)
    }

    /// Every session's run row; damaged or foreign ones are reported, not fatal.
    pub fn list(&self) -> Result<Listing> {
        let mut listing = Listing::default();
        if let Ok(rd) = std::fs::read_dir(self.root.join(".incoming")) {
            listing.unfinished = rd.filter_map(|e| e.ok()).count();
        }
        let dir = self.runs_dir();
        let entries = match std::fs::read_dir(&dir) {
            Ok(rd) => rd,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                if self.root.exists() && !self.root.is_dir() {
                    bail!("{} is not a folder", self.root.display());
                }
                return Ok(listing);
            }
            Err(e) => return Err(anyhow!("cannot list {}: {e}", dir.display())),
        };
        let mut dirs: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.is_dir())
            .collect();
        dirs.sort();
        // Rows come from the index where it holds this version of a session's table,
        // else from the table, and then the index is brought up to date.
        let mut known = index::Index::read(&self.root.join(index::INDEX_FILE)).by_id();
        let mut fresh = index::Index {
            schema: RECORD_SCHEMA,
            entries: Vec::with_capacity(dirs.len()),
        };
        let mut changed = false;
        // Rows in directory order: taken from the index's entries at the end (no copy of
        // a row on the way), or read from their tables.
        enum Row {
            Indexed(usize),
            Read(Box<RunRecord>),
        }
        let mut rows = Vec::with_capacity(dirs.len());
        for d in dirs {
            let path = d.join("run.parquet");
            let id = d
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            let stamp = index::Stamp::of(&path);
            let entry = known.remove(&id).filter(|e| Some(e.stamp) == stamp);
            if entry.as_ref().is_some_and(|e| e.run.is_some()) {
                rows.push(Row::Indexed(fresh.entries.len()));
                fresh.entries.extend(entry);
                continue;
            }
            // Not in the index, changed since, or a row the index cannot hold.
            changed |= entry.is_none();
            let read = read_run_table(&path);
            if let Some(stamp) = stamp {
                let run = read.as_ref().ok().filter(|r| index::round_trips(r));
                fresh.entries.push(index::Entry {
                    id,
                    stamp,
                    run: run.cloned(),
                });
            }
            match read {
                Ok(r) => rows.push(Row::Read(Box::new(r))),
                Err(e) => listing.problems.push(Problem {
                    path: path.display().to_string(),
                    error: format!("{e:#}"),
                }),
            }
        }
        if changed || !known.is_empty() {
            fresh.write(&self.root);
        }
        for row in rows {
            match row {
                Row::Indexed(i) => listing.runs.extend(fresh.entries[i].run.take()),
                Row::Read(r) => listing.runs.push(*r),
            }
        }
        listing.runs.sort_by(|a, b| {
            a.created_ms
                .cmp(&b.created_ms)
                .then_with(|| a.id.cmp(&b.id))
        });
        Ok(listing)
    }

    /// The run an id names: the whole id, a unique prefix, or `last` (newest); a name
    /// that names none or several is a [`StoreError`].
    pub fn resolve(&self, name: &str) -> Result<String> {
        let listing = self.list()?;
        if name == "last" || name == "latest" {
            return listing.runs.last().map(|r| r.id.clone()).ok_or_else(|| {
                StoreError::Empty {
                    store: self.root.clone(),
                }
                .into()
            });
        }
        if self.session_dir(name).join("run.parquet").exists() {
            return Ok(name.to_string());
        }
        let hits: Vec<&RunRecord> = listing
            .runs
            .iter()
            .filter(|r| r.id.starts_with(name) || r.id.ends_with(name))
            .collect();
        match hits.len() {
            1 => Ok(hits[0].id.clone()),
            0 => Err(StoreError::NoSuchRun {
                name: name.to_string(),
                store: self.root.clone(),
            }
            .into()),
            n => Err(StoreError::Ambiguous {
                name: name.to_string(),
                runs: n,
                store: self.root.clone(),
            }
            .into()),
        }
    }

    /// A run with all its tables.
    /// The stored run `name` names ([`Store::resolve`]) and the log it explained, read
    /// again and checked to be the same bytes.
    pub fn run_and_log(
        &self,
        name: &str,
        opts: &crate::log::LoadOptions,
    ) -> Result<(RunRecord, crate::pipeline::LoadedLog)> {
        let record = self.load(&self.resolve(name)?)?;
        let path = Path::new(&record.spec.log);
        let log = crate::pipeline::LoadedLog::read(path, opts)
            .with_context(|| format!("loading run {}'s log {}", record.id, path.display()))?;
        if log.hash != record.spec.log_hash {
            bail!(
                "{} has changed since run {} explained it (content hash differs)",
                path.display(),
                record.id
            );
        }
        Ok((record, log))
    }

    pub fn load(&self, id: &str) -> Result<RunRecord> {
        let dir = self.session_dir(id);
        let mut r = read_run_table(&dir.join("run.parquet"))?;
        let table = |name: &str| -> Result<(DataFrame, PathBuf)> {
            let p = dir.join(format!("{name}.parquet"));
            Ok((read_parquet(&p)?, p))
        };
        let (df, p) = table("steps")?;
        r.steps = tables::steps_from(&df, &p)?;
        let (df, p) = table("controllers")?;
        r.controllers = tables::controllers_from(&df, &p)?;
        let (df, p) = table("clusters")?;
        r.clusters = tables::clusters_from(&df, &p)?;
        let (df, p) = table("elbow")?;
        r.elbow = tables::elbow_from(&df, &p)?;
        Ok(r)
    }

    /// Remove a session: it leaves the listing in one rename, then its files go.
    pub fn remove(&self, id: &str) -> Result<()> {
        let dir = self.session_dir(id);
        if !dir.is_dir() {
            return Err(StoreError::NoSuchRun {
                name: id.to_string(),
                store: self.root.clone(),
            }
            .into());
        }
        let trash = self.root.join(".trash");
        std::fs::create_dir_all(&trash)
            .with_context(|| format!("cannot create {}", trash.display()))?;
        let gone = trash.join(format!("{id}.{}", std::process::id()));
        std::fs::rename(&dir, &gone).with_context(|| format!("cannot remove {}", dir.display()))?;
        std::fs::remove_dir_all(&gone)
            .with_context(|| format!("cannot delete {}", gone.display()))?;
        Ok(())
    }

    /// Delete saves that never finished and removals that never completed, when no
    /// process could still be writing them (untouched for `min_age`).
    pub fn clean(&self, min_age: std::time::Duration) -> Result<usize> {
        let mut n = 0;
        for sub in [".incoming", ".trash"] {
            let Ok(rd) = std::fs::read_dir(self.root.join(sub)) else {
                continue;
            };
            for e in rd.filter_map(|e| e.ok()) {
                let old = e
                    .metadata()
                    .and_then(|m| m.modified())
                    .ok()
                    .and_then(|t| t.elapsed().ok())
                    .is_some_and(|a| a >= min_age);
                if old && std::fs::remove_dir_all(e.path()).is_ok() {
                    n += 1;
                }
            }
        }
        Ok(n)
    }

    /// Bytes on disk of one session.
    pub fn size_of(&self, id: &str) -> u64 {
        std::fs::read_dir(self.session_dir(id))
            .map(|rd| {
                rd.filter_map(|e| e.ok()?.metadata().ok())
                    .map(|m| m.len())
                    .sum()
            })
            .unwrap_or(0)
    }
}

/// A name that does not pick out one stored run.
#[derive(Debug, Clone, thiserror::Error)]
pub enum StoreError {
    #[error("the store {} holds no runs", store.display())]
    Empty { store: PathBuf },
    #[error("no run '{name}' in {} (see `funnel sessions list`)", store.display())]
    NoSuchRun { name: String, store: PathBuf },
    #[error("'{name}' names {runs} runs in {}; give more of the id", store.display())]
    Ambiguous {
        name: String,
        runs: usize,
        store: PathBuf,
    },
}
