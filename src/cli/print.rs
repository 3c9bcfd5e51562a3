//! The one report printer: a report as JSON with `--json`, else as its text.

use anyhow::Result;
use serde::Serialize;

/// Print `report` on stdout: JSON when `json`, else `text(report)`.
pub(crate) fn emit<T: Serialize>(
    report: &T,
    json: bool,
    text: impl FnOnce(&T) -> String,
) -> Result<()> {
    if json {
        println!("{}", serde_json::to_string(report)?);
    } else {
        print!("{}", text(report));
    }
    Ok(())
}

/// What a store listing skipped, on stderr.
pub(crate) fn report_problems(listing: &crate::session::Listing) {
    for p in &listing.problems {
        eprintln!("warning: skipped {}: {}", p.path, p.error);
    }
    if listing.unfinished > 0 {
        eprintln!(
            "note: {} save(s) in progress or left unfinished by interrupted runs are not listed (`funnel sessions clean` removes old ones)",
            listing.unfinished
        );
    }
}
