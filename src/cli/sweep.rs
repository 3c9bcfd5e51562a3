use super::args::{LoadArgs, SaliencySourceArgs, SettingsArgs, StoreArgs};
use super::print::emit;
use super::progress::Progress;
use anyhow::{Context, Result};
use clap::Args;
use std::path::PathBuf;

#[derive(Args)]
pub(crate) struct SweepArgs {
    /// MCAP files, rosbag2 folders, or folders of them.
    #[arg(required = true)]
    pub(crate) logs: Vec<PathBuf>,
    /// Priors, comma separated.
    #[arg(long, default_value = "baseline")]
    pub(crate) priors: String,
    /// Seeds: A..B (inclusive) or A,B,C.
    #[arg(long, default_value = "0")]
    pub(crate) seeds: String,
    #[command(flatten)]
    pub(crate) source: SaliencySourceArgs,
    #[command(flatten)]
    pub(crate) settings: SettingsArgs,
    /// Runs at once (default: the number of cores).
    #[arg(long)]
    pub(crate) jobs: Option<usize>,
    /// Run only share I of N of the sweep's runs (1 <= I <= N), for spreading a sweep
    /// over machines; the shards' stores merge by copying their runs/ folders together.
    #[arg(long, value_name = "I/N")]
    pub(crate) shard: Option<String>,
    /// Tag every run (repeatable); `funnel sessions list --tag T` selects them.
    #[arg(long)]
    pub(crate) tag: Vec<String>,
    #[command(flatten)]
    pub(crate) load: LoadArgs,
    #[command(flatten)]
    pub(crate) store: StoreArgs,
    /// Print the sweep's report as JSON.
    #[arg(long)]
    pub(crate) json: bool,
}

pub(crate) fn sweep(a: SweepArgs) -> Result<()> {
    use crate::session::sweep;
    let cfg = a.settings.config()?;
    let logs = crate::pipeline::suite::collect_logs(&a.logs, a.load.episode)?;
    let priors = a
        .priors
        .split(',')
        .map(|p| a.source.prior(p.trim()))
        .collect::<Result<Vec<_>>>()
        .context("--priors")?;
    let seeds = sweep::parse_seeds(&a.seeds).map_err(|e| anyhow::anyhow!("--seeds: {e}"))?;
    let shard = match &a.shard {
        Some(s) => s
            .parse()
            .map_err(|e: String| anyhow::anyhow!("--shard: {e}"))?,
        None => sweep::Shard::default(),
    };
    let load = crate::pipeline::PriorSpec::load_options_for(&priors, a.load.options()?);
    let mut tags = a.tag.clone();
    if !tags.iter().any(|t| t == "sweep") {
        tags.push("sweep".into());
    }
    let spec = sweep::SweepSpec {
        logs,
        priors,
        seeds,
        config: cfg,
        tolerance: a.settings.tolerance,
        memory_limit: a.settings.memory_limit,
        saliency_cache: a.source.cache(),
        load,
        tags,
        shard,
    };
    let jobs = a
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let store = a.store.store();
    let bar = Progress::new("runs", 0, a.json);
    let report = sweep::run(&store, &spec, jobs, |p| {
        let todo = (p.total - p.already) as u64;
        let mut message = String::new();
        if p.already > 0 {
            message += &format!("({} already stored)", p.already);
        }
        if p.failed > 0 {
            message += &format!(" {} failed", p.failed);
        }
        bar.set_length(todo);
        bar.set((p.done + p.failed) as u64, &message);
    })?;
    bar.finish();
    for f in &report.failures {
        eprintln!("failed: {}: {}", f.path, f.error);
    }
    emit(&report, a.json, |report| {
        format!(
            "sweep: {} runs planned{}, {} already stored, {} run and saved to {} in {:.1} s ({:.2} runs/s), {} failed\n",
            report.planned,
            if shard.count > 1 { format!(" in shard {}/{}", shard.index, shard.count) } else { String::new() },
            report.already_done,
            report.ran,
            store.root().display(),
            report.seconds,
            report.ran as f64 / report.seconds.max(1e-9),
            report.failures.len()
        )
    })?;
    if !report.failures.is_empty() {
        anyhow::bail!(
            "{} of {} runs failed",
            report.failures.len(),
            report.planned - report.already_done
        );
    }
    Ok(())
}
