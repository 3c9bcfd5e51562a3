#![allow(unused_imports)]
use super::*;
use crate::log::{self, LoadOptions, TopicOverrides};
use crate::robot::{ChainSpec, RobotModel};
use crate::sim;
use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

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
    let logs = suite::collect_logs(&a.logs)?;
    let inputs = a.method.inputs()?;
    let mut load = a.load.options()?;
    load.skip_images = inputs.prior == crate::pipeline::PriorSpec::Baseline;
    let spec = suite::EvalSpec { inputs, load };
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
    let jobs = a
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let show = !a.json && std::io::IsTerminal::is_terminal(&std::io::stderr());
    let report = suite::evaluate(
        &logs,
        &spec,
        jobs,
        |done, total, log| {
            if show {
                eprint!("\r\x1b[2K[{done}/{total}] {}", log.display());
                if done == total {
                    eprintln!();
                }
            }
        },
        |mut record| {
            let Some(store) = &store else { return Ok(None) };
            record.tags = tags.clone();
            store.save(&record)?;
            Ok(Some(record.id))
        },
    )?;
    if let Some(store) = &store {
        eprintln!(
            "saved {} runs to {} (tag suite:{suite_name})",
            report.rows.len(),
            store.root().display()
        );
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    println!(
        "prior {}, N = {}, seed {}, boundary tolerance {} samples",
        report.prior, report.particles, report.seed, spec.inputs.tolerance
    );
    println!(
        "{:<40} {:>10} {:>6} {:>5} {:>6} {:>6} {:>5} {:>5} {:>8} {:>7}",
        "log", "shape", "Hz", "noise", "F1", "K/true", "edit", "exact", "Neff", "time s"
    );
    for r in &report.rows {
        let name = std::path::Path::new(&r.log)
            .file_name()
            .map_or(r.log.clone(), |f| f.to_string_lossy().into_owned());
        println!(
            "{:<40} {:>10} {:>6.0} {:>5} {:>6.3} {:>6} {:>5} {:>5} {:>8} {:>7.2}",
            name,
            r.shape,
            r.rate_hz,
            r.noise.map_or("-".into(), |x| format!("{x:.1}")),
            r.f1,
            format!("{}/{}", r.k_found, r.k_true),
            r.edit_distance,
            if r.exact { "yes" } else { "no" },
            if r.n_eff_mean.is_finite() {
                format!("{:.0}/{:.1}", r.n_eff_mean, r.n_eff_min)
            } else {
                "-".into()
            },
            r.time_s
        );
        for w in &r.warnings {
            println!("    warning: {w}");
        }
    }
    for f in &report.skipped {
        eprintln!("skipped {}: {}", f.log, f.error);
    }
    println!(
        "\n{:<18} {:>5} {:>12} {:>8} {:>8} {:>7} {:>8}",
        "group", "demos", "exact", "F1 mean", "F1 min", "K right", "time s"
    );
    let line = |g: &suite::Aggregate| {
        println!(
            "{:<18} {:>5} {:>12} {:>8.3} {:>8.3} {:>7} {:>8.2}",
            g.group,
            g.demos,
            format!("{} ({:.0}%)", g.exact, 100.0 * g.exact_rate),
            g.f1_mean,
            g.f1_min,
            g.k_right,
            g.time_mean_s
        )
    };
    line(&report.total);
    for g in report
        .by_shape
        .iter()
        .chain(&report.by_rate)
        .chain(&report.by_noise)
    {
        line(g);
    }
    if !report.skipped.is_empty() && report.rows.is_empty() {
        anyhow::bail!("no log could be evaluated");
    }
    Ok(())
}
