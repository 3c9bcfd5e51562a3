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
pub(crate) struct RunArgs {
    /// MCAP file or rosbag2 folder.
    pub(crate) log: PathBuf,
    #[command(flatten)]
    pub(crate) method: MethodArgs,
    #[command(flatten)]
    pub(crate) load: LoadArgs,
    #[command(flatten)]
    pub(crate) store: StoreArgs,
    /// Do not save the run as a session.
    #[arg(long)]
    pub(crate) no_save: bool,
    /// Tag the saved run (repeatable).
    #[arg(long)]
    pub(crate) tag: Vec<String>,
    /// Print the run's record as JSON (the session store's schema).
    #[arg(long)]
    pub(crate) json: bool,
}

pub(crate) fn run_pipeline(a: RunArgs) -> Result<()> {
    let job = crate::pipeline::Job::load(&a.log, &a.load.options()?, a.method.inputs()?)?;
    let demo = job.demo().clone();
    let quiet = a.json || !std::io::IsTerminal::is_terminal(&std::io::stderr());
    let mut record = job.explain(|done, total| {
        if !quiet {
            eprint!("\rfilter: {done}/{total} samples");
            if done == total {
                eprintln!();
            }
        }
    })?;
    record.tags = a.tag.clone();
    let saved = if a.no_save {
        None
    } else {
        Some(a.store.store().save(&record)?)
    };
    if a.json {
        println!("{}", serde_json::to_string(&record)?);
    } else {
        print_record(&record);
        let starts: Vec<usize> = record.trace.iter().map(|t| t.start).collect();
        if let Some(rep) = crate::eval::stages::stage_report(&demo, &starts, &record.symbols()) {
            print_stage_report(&rep);
        }
    }
    if let Some(dir) = saved {
        eprintln!("saved run {} to {}", record.id, dir.display());
    }
    Ok(())
}
