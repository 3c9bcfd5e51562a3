//! Parquet files of a dataset read with their damage caught: the size bounded, the frame
//! and footer checked before polars trusts the offsets, a panic inside the reader turned
//! into an error naming the column.

use crate::log::quiet::quietly;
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
