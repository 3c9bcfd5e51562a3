//! The store's index: every session's run row in one file (`STORE/index.jsonl`), so that
//! listing 10,000 runs reads one file instead of 10,000 Parquet tables.
//! (`index.json`, the single-document form of earlier versions, is removed when this
//! one is written.)
//!
//! The index is a cache of the sessions, never their source: an entry counts only while
//! its session's `run.parquet` has the size and modification time recorded with it, new
//! sessions are read from their tables and added, removed ones dropped. So concurrent
//! writers need no lock (the last index written wins and the next listing mends it), and a
//! missing, damaged or foreign index only costs one slow listing. It is replaced by a
//! rename, never written in place. Only rows that come back from JSON exactly as they
//! were are kept in it (a row holding a NaN, which JSON cannot carry, is read from its
//! table each time).

use crate::pipeline::record::{RunRecord, TraceRow, RECORD_SCHEMA};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::Path;

pub const INDEX_FILE: &str = "index.jsonl";

/// What identifies the version of a session's run table an entry was read from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Stamp {
    pub size: u64,
    pub modified_ns: u128,
}

impl Stamp {
    pub fn of(path: &Path) -> Option<Stamp> {
        let m = std::fs::metadata(path).ok()?;
        let modified_ns = m
            .modified()
            .ok()?
            .duration_since(std::time::UNIX_EPOCH)
            .ok()?
            .as_nanos();
        Some(Stamp {
            size: m.len(),
            modified_ns,
        })
    }
}

#[derive(Debug, Clone)]
pub struct Entry {
    pub id: String,
    pub stamp: Stamp,
    /// `None`: the row cannot be held here (it does not survive JSON, or its table
    /// could not be read); it is read from its table each time.
    pub run: Option<RunRecord>,
}

/// An entry as one line of the file: the row with its trace in columns (a trace of
/// symbols as objects is most of a row's bytes, and a listing reads every row).
#[derive(Serialize, Deserialize)]
struct Line {
    id: String,
    stamp: Stamp,
    run: Option<RunRecord>,
    #[serde(default)]
    trace: TraceColumns,
}

#[derive(Default, Serialize, Deserialize)]
struct TraceColumns {
    symbol: Vec<usize>,
    start: Vec<usize>,
    start_ns: Vec<u64>,
}

impl Line {
    fn of(e: &Entry) -> Line {
        let mut run = e.run.clone();
        let trace = run
            .as_mut()
            .map(|r| {
                let t = std::mem::take(&mut r.trace);
                TraceColumns {
                    symbol: t.iter().map(|x| x.symbol).collect(),
                    start: t.iter().map(|x| x.start).collect(),
                    start_ns: t.iter().map(|x| x.start_ns).collect(),
                }
            })
            .unwrap_or_default();
        Line {
            id: e.id.clone(),
            stamp: e.stamp,
            run,
            trace,
        }
    }

    /// `None` when the columns disagree in length (a damaged line).
    fn entry(self) -> Option<Entry> {
        let t = self.trace;
        if t.start.len() != t.symbol.len() || t.start_ns.len() != t.symbol.len() {
            return None;
        }
        let mut run = self.run;
        if let Some(r) = run.as_mut() {
            r.trace = (0..t.symbol.len())
                .map(|i| TraceRow {
                    position: i,
                    symbol: t.symbol[i],
                    start: t.start[i],
                    start_ns: t.start_ns[i],
                })
                .collect();
        }
        Some(Entry {
            id: self.id,
            stamp: self.stamp,
            run,
        })
    }
}

#[derive(Serialize, Deserialize)]
struct Header {
    schema: u32,
}

/// The file: a header line, then one line per entry (JSON Lines), so that the lines
/// are parsed on every core.
#[derive(Debug, Default)]
pub struct Index {
    pub schema: u32,
    pub entries: Vec<Entry>,
}

impl Index {
    /// The index at `path`, or an empty one when it is missing, unreadable, damaged or
    /// of another schema.
    pub fn read(path: &Path) -> Index {
        Self::parse(&std::fs::read(path).unwrap_or_default()).unwrap_or_default()
    }

    fn parse(bytes: &[u8]) -> Option<Index> {
        use rayon::prelude::*;
        let mut lines = bytes.split(|&b| b == b'\n').filter(|l| !l.is_empty());
        let header: Header = serde_json::from_slice(lines.next()?).ok()?;
        if header.schema != RECORD_SCHEMA {
            return None;
        }
        let lines: Vec<&[u8]> = lines.collect();
        let entries = lines
            .par_iter()
            .map(|l| serde_json::from_slice::<Line>(l).ok()?.entry())
            .collect::<Option<Vec<Entry>>>()?;
        Some(Index {
            schema: header.schema,
            entries,
        })
    }

    fn to_bytes(&self) -> Option<Vec<u8>> {
        let mut out = serde_json::to_vec(&Header {
            schema: self.schema,
        })
        .ok()?;
        for e in &self.entries {
            out.push(b'\n');
            serde_json::to_writer(&mut out, &Line::of(e)).ok()?;
        }
        out.push(b'\n');
        Some(out)
    }

    /// Entries by session id.
    pub fn by_id(self) -> HashMap<String, Entry> {
        self.entries
            .into_iter()
            .map(|e| (e.id.clone(), e))
            .collect()
    }

    /// Write it under `store`: to a temporary file, then renamed over the old one.
    /// Failure is not an error (the index is only a cache); says whether it was written.
    pub fn write(&self, store: &Path) -> bool {
        let tmp = store.join(format!(".{INDEX_FILE}.{}", std::process::id()));
        let ok = self
            .to_bytes()
            .is_some_and(|bytes| std::fs::write(&tmp, bytes).is_ok())
            && std::fs::rename(&tmp, store.join(INDEX_FILE)).is_ok();
        if !ok {
            let _ = std::fs::remove_file(&tmp);
        } else {
            // Earlier versions' index, a cache like this one: nothing else reads it.
            let _ = std::fs::remove_file(store.join("index.json"));
        }
        ok
    }
}

/// Whether a run row survives the index unchanged.
pub fn round_trips(run: &RunRecord) -> bool {
    let entry = Entry {
        id: String::new(),
        stamp: Stamp {
            size: 0,
            modified_ns: 0,
        },
        run: Some(run.clone()),
    };
    serde_json::to_vec(&Line::of(&entry))
        .ok()
        .and_then(|b| serde_json::from_slice::<Line>(&b).ok()?.entry())
        .is_some_and(|back| back.run.as_ref() == Some(run))
}
