//! The store's index: every session's run row in one file (`STORE/index.json`), so that
//! listing 10,000 runs reads one file instead of 10,000 Parquet tables.
//!
//! The index is a cache of the sessions, never their source: an entry counts only while
//! its session's `run.parquet` has the size and modification time recorded with it, new
//! sessions are read from their tables and added, removed ones dropped. So concurrent
//! writers need no lock (the last index written wins and the next listing mends it), and a
//! missing, damaged or foreign index only costs one slow listing. It is replaced by a
//! rename, never written in place. Only rows that come back from JSON exactly as they
//! were are kept in it (a row holding a NaN, which JSON cannot carry, is read from its
//! table each time).

use crate::pipeline::record::{RunRecord, RECORD_SCHEMA};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::Path;

pub const INDEX_FILE: &str = "index.json";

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

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Entry {
    pub id: String,
    pub stamp: Stamp,
    /// `None`: the row cannot be held here (it does not survive JSON, or its table
    /// could not be read); it is read from its table each time.
    pub run: Option<RunRecord>,
}

#[derive(Debug, Default, Serialize, Deserialize)]
pub struct Index {
    pub schema: u32,
    pub entries: Vec<Entry>,
}

impl Index {
    /// The index at `path`, or an empty one when it is missing, unreadable or of another
    /// schema.
    pub fn read(path: &Path) -> Index {
        std::fs::read(path)
            .ok()
            .and_then(|bytes| serde_json::from_slice::<Index>(&bytes).ok())
            .filter(|i| i.schema == RECORD_SCHEMA)
            .unwrap_or_default()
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
        let ok = serde_json::to_vec(self)
            .ok()
            .is_some_and(|bytes| std::fs::write(&tmp, bytes).is_ok())
            && std::fs::rename(&tmp, store.join(INDEX_FILE)).is_ok();
        if !ok {
            let _ = std::fs::remove_file(&tmp);
        }
        ok
    }
}

/// Whether a run row survives the index unchanged.
pub fn round_trips(run: &RunRecord) -> bool {
    serde_json::to_vec(run)
        .ok()
        .and_then(|b| serde_json::from_slice::<RunRecord>(&b).ok())
        .is_some_and(|back| &back == run)
}
