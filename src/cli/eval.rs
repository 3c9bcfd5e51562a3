use super::args::{LoadArgs, MethodArgs, StoreArgs};
use super::print::emit;
use super::progress::Progress;
use anyhow::Result;
use clap::Args;
use std::path::PathBuf;

#[derive(Args)]
pub(crate) struct EvalArgs {
    /// MCAP files, rosbag2 folders, or folders of them.
    #[arg(required = true)]
    pub(crate) logs: Vec<PathBuf>,
    #[command(flatten)]
    pub(crate) method: MethodArgs,
    /// Logs evaluated at once (default: the number of cores).
    #[arg(long)]
    pub(crate) jobs: Option<usize>,
    #[command(flatten)]
    pub(crate) load: LoadArgs,
    #[command(flatten)]
    pub(crate) store: StoreArgs,
    /// Do not save the runs as sessions.
    #[arg(long)]
    pub(crate) no_save: bool,
    /// The suite's name in the tag suite:NAME of its runs (default: the folder's name).
    #[arg(long)]
    pub(crate) suite: Option<String>,
    /// Print machine-readable JSON.
    #[arg(long)]
    pub(crate) json: bool,
}

pub(crate) fn evaluate(a: EvalArgs) -> Result<()> {
    use crate::pipeline::suite;
    let logs = suite::collect_logs(&a.logs, a.load.episode)?;
    let inputs = a.method.inputs()?;
    let load = crate::pipeline::PriorSpec::load_options_for(
        std::slice::from_ref(&inputs.prior),
        a.load.options()?,
    );
    // The suite's runs are sessions, tagged with its name.
    let suite_name = a.suite.clone().unwrap_or_else(|| {
        let p = &a.logs[0];
        let named = if p.is_dir() {
            Some(p.as_path())
        } else {
            p.parent()
        };
        named
            .and_then(|d| d.file_name())
            .map_or("-".into(), |n| n.to_string_lossy().into_owned())
    });
    let store = (!a.no_save).then(|| a.store.store());
    let tags = vec!["eval".to_string(), format!("suite:{suite_name}")];
    let spec = suite::EvalSpec { inputs, load, tags };
    let jobs = a
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let bar = Progress::new("logs", logs.len() as u64, a.json);
    let report = suite::evaluate(
        &logs,
        &spec,
        jobs,
        |done, _, log| bar.set(done as u64, &log.label()),
        |record| {
            let Some(store) = &store else { return Ok(None) };
            store.save(&record)?;
            Ok(Some(record.id))
        },
    )?;
    bar.finish();
    if let Some(store) = &store {
        eprintln!(
            "saved {} runs to {} (tag suite:{suite_name})",
            report.rows.len(),
            store.root().display()
        );
    }
    for f in &report.skipped {
        eprintln!("skipped {}: {}", f.log, f.error);
    }
    emit(&report, a.json, |r| r.to_text())?;
    if !report.skipped.is_empty() && report.rows.is_empty() {
        anyhow::bail!("no log could be evaluated");
    }
    Ok(())
}
