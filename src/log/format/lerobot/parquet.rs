//! Parquet files of a dataset read with their damage caught: the size bounded, the frame
//! and footer checked before polars trusts the offsets, a panic inside the reader turned
//! into an error naming the column.

use anyhow::{anyhow, bail, Context, Result};
use polars::prelude::*;
use std::path::Path;

pub(super) const MAX_DATA_BYTES: u64 = 8 << 30;

pub(super) fn read_columns(path: &Path, columns: &[&str]) -> Result<DataFrame> {
    columns_in(path, &read_data(path)?, columns)
}

/// A Parquet file's bytes, its size bounded and its frame and footer checked first.
pub(super) fn read_data(path: &Path) -> Result<Vec<u8>> {
    let len = std::fs::metadata(path)
        .with_context(|| format!("cannot read {}", path.display()))?
        .len();
    if len > MAX_DATA_BYTES {
        bail!(
            "{} is {len} bytes; at most {MAX_DATA_BYTES} are read",
            path.display()
        );
    }
    crate::log::parquet_footer::check_file(path)?;
    std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))
}

/// `columns` of the Parquet file `path` whose bytes are `bytes`.
pub(super) fn columns_in(path: &Path, bytes: &[u8], columns: &[&str]) -> Result<DataFrame> {
    let read = |columns: &[&str]| {
        quietly(|| {
            ParquetReader::new(std::io::Cursor::new(bytes))
                .with_columns(Some(columns.iter().map(|c| c.to_string()).collect()))
                // On this thread, so a failure inside the reader is caught here.
                .read_parallel(ParallelStrategy::None)
                .finish()
        })
    };
    let why = match read(columns) {
        Ok(Ok(df)) => return Ok(df),
        Ok(Err(e)) => e.to_string(),
        Err(panic) => format!("damaged: {panic}"),
    };
    // Which column the damage is in, read one at a time.
    let column = columns.iter().find(|c| !matches!(read(&[**c]), Ok(Ok(_))));
    Err(anyhow!(
        "{}: not a readable Parquet file with columns {columns:?}{} ({why})",
        path.display(),
        column.map_or(String::new(), |c| format!(": column {c} cannot be read"))
    ))
}

/// Run `read`, turning a panic inside it into an error that says what failed, with no
/// message of its own on stderr: polars' Parquet reader trusts the offsets in a file and
/// slices past the end of a damaged one. Only this thread's panics are kept quiet.
pub(super) fn quietly<T>(read: impl FnOnce() -> T) -> std::result::Result<T, String> {
    use std::cell::Cell;
    thread_local! {
        static QUIET: Cell<bool> = const { Cell::new(false) };
    }
    static HOOK: std::sync::Once = std::sync::Once::new();
    HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !QUIET.with(Cell::get) {
                previous(info);
            }
        }));
    });
    let was = QUIET.with(|q| q.replace(true));
    let out = std::panic::catch_unwind(std::panic::AssertUnwindSafe(read));
    QUIET.with(|q| q.set(was));
    out.map_err(|payload| {
        payload
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "the reader stopped".into())
    })
}
