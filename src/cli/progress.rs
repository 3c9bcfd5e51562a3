//! The one progress facility of the command line: a bar on stderr when it is a terminal
//! (indicatif draws nothing otherwise), and log lines that go above the bar, or plainly to
//! stderr when there is no bar.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;

pub(crate) struct Progress {
    bar: ProgressBar,
}

impl Progress {
    /// A bar for `total` steps of `what`; hidden off a terminal or when `quiet`.
    pub(crate) fn bar(what: &str, total: u64) -> Self {
        Self::new(what, total, false)
    }

    pub(crate) fn new(what: &str, total: u64, quiet: bool) -> Self {
        let bar = if quiet || !std::io::stderr().is_terminal() {
            ProgressBar::hidden()
        } else {
            let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr());
            let template = format!("{what}: [{{bar:24}}] {{pos}}/{{len}} {{msg}} ({{eta}} left)");
            bar.set_style(
                ProgressStyle::with_template(&template)
                    .expect("a valid template")
                    .progress_chars("#>."),
            );
            bar
        };
        Progress { bar }
    }

    /// A bar for a stage that tells its share done (0 to 1), drawn in thousandths.
    pub(crate) fn share(what: &str, quiet: bool) -> Self {
        let bar = Self::new(what, 1000, quiet);
        bar.bar.set_style(
            ProgressStyle::with_template(&format!(
                "{what}: [{{bar:24}}] {{percent:>3}}% ({{eta}} left)"
            ))
            .expect("a valid template")
            .progress_chars("#>."),
        );
        bar
    }

    /// A bar for reading a log, shown only for logs of 64 MB or more (small ones read in
    /// a blink).
    pub(crate) fn reading() -> crate::log::mcap_scan::Progress {
        let bar = Self::new("reading", 0, false);
        bar.bar.set_style(
            ProgressStyle::with_template("reading: [{bar:24}] {bytes}/{total_bytes} ({eta} left)")
                .expect("a valid template")
                .progress_chars("#>."),
        );
        crate::log::mcap_scan::Progress(Some(std::sync::Arc::new(move |done: u64, total: u64| {
            if total >= 64 << 20 {
                bar.bar.set_length(total);
                bar.bar.set_position(done);
                if done >= total {
                    bar.finish();
                }
            }
        })))
    }

    /// `done` of the total, with a short message beside the bar.
    pub(crate) fn set(&self, done: u64, message: &str) {
        self.bar.set_position(done);
        if !message.is_empty() {
            self.bar.set_message(message.to_string());
        }
    }

    /// `done` of the total, and a line the user should keep (above the bar, or on
    /// stderr when there is no bar).
    pub(crate) fn note(&self, done: u64, line: &str) {
        self.bar.set_position(done);
        if self.bar.is_hidden() {
            eprintln!("{line}");
        } else {
            self.bar.println(line);
        }
    }

    pub(crate) fn set_length(&self, total: u64) {
        self.bar.set_length(total);
    }

    pub(crate) fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

/// A callback for the library's `progress(done, total)` reports, drawing this bar.
pub(crate) fn counter(p: &Progress) -> impl Fn(usize, usize) + Sync + '_ {
    move |done, _| p.set(done as u64, "")
}
