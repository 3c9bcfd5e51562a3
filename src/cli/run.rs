use super::args::{LoadArgs, MethodArgs, StoreArgs};
use super::print::emit;
use super::progress::{counter, Progress};
use anyhow::Result;
use clap::Args;
use std::path::PathBuf;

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
    /// Follow a log still being recorded: explain new samples as each chunk lands,
    /// printing controllers as they are confirmed, then the whole log once the writer
    /// closes it (the same result as a run on the finished file).
    #[arg(long)]
    pub(crate) follow: bool,
    /// With --follow: finish after this many seconds without new data (a writer that
    /// stopped without closing the file).
    #[arg(long, value_name = "SECS", default_value_t = 30.0)]
    pub(crate) quiet_after: f64,
    /// With --follow: look for new data this often (milliseconds).
    #[arg(long, value_name = "MS", default_value_t = 50)]
    pub(crate) poll_ms: u64,
    /// A robot with two arms that both move: explain each arm on its own, on one time
    /// axis (each), or both as one controller stream (together).
    #[arg(long, value_enum, default_value_t = Arms::Each)]
    pub(crate) arms: Arms,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum Arms {
    Each,
    Together,
}

/// `funnel run` on a finished log (`--follow` goes to [`super::follow`]).
pub(crate) fn run_pipeline(a: RunArgs) -> Result<()> {
    let job = crate::pipeline::Job::load(&a.log, &a.load.options()?, a.method.inputs()?)?;
    explain_job(job, &a)
}

/// Prepare, run, save and print a loaded job, as `funnel run` does; a robot's two arms
/// each on its own, then read together.
pub(crate) fn explain_job(job: crate::pipeline::Job, a: &RunArgs) -> Result<()> {
    let job = job.with_tags(a.tag.clone());
    let mut saved = Vec::new();
    let both = match a.arms {
        Arms::Each => crate::pipeline::arms::explain_each(&job, |arm_job, part| {
            if !a.json {
                eprintln!("the {} arm:", part.side.name());
            }
            let (record, dir) = explain_saved(arm_job, a)?;
            saved.extend(dir.map(|d| (record.id.clone(), d)));
            Ok(record)
        }),
        Arms::Together => None,
    };
    let Some(both) = both else {
        let (record, saved) = explain_saved(&job, a)?;
        emit(&record, a.json, |r| r.to_text())?;
        if let Some(dir) = saved {
            eprintln!("saved run {} to {}", record.id, dir.display());
        }
        return Ok(());
    };
    let both = both?;
    emit(&both, a.json, two_arms_text)?;
    for (id, dir) in saved {
        eprintln!("saved run {id} to {}", dir.display());
    }
    Ok(())
}

fn two_arms_text(both: &crate::pipeline::arms::TwoArms) -> String {
    let mut out = String::new();
    for arm in &both.arms {
        match &arm.record {
            Some(r) => {
                out.push_str(&format!("== the {} arm ==\n", arm.side.name()));
                out.push_str(&r.to_text());
            }
            None => out.push_str(&format!(
                "== the {} arm ({}) ==\nidle: {}; held throughout, not explained\n",
                arm.side.name(),
                arm.joints.join(", "),
                arm.idle_why.as_deref().unwrap_or("it does not move"),
            )),
        }
        out.push('\n');
    }
    out.push_str("== both arms ==\n");
    out.push_str(&both.program_text);
    out
}

/// Prepare, run and save one job (unless --no-save), with progress on stderr.
fn explain_saved(
    job: &crate::pipeline::Job,
    a: &RunArgs,
) -> Result<(crate::pipeline::record::RunRecord, Option<PathBuf>)> {
    let prepared = {
        let maps = Progress::new("saliency", job.demo().images.len() as u64, a.json);
        let prepared = job.prepare(&counter(&maps))?;
        maps.finish();
        prepared
    };
    if let (Some(e), false) = (&prepared.memory, a.json) {
        use crate::pipeline::memory::human_bytes;
        eprintln!(
            "memory: about {} at the peak ({} resident, filter {}, prior {}, frames and saliency {})",
            human_bytes(e.total),
            human_bytes(e.resident),
            human_bytes(e.filter),
            human_bytes(e.prior),
            human_bytes(e.images)
        );
    }
    if let (Some(cache), false) = (&prepared.saliency_cache, a.json) {
        eprintln!("{cache}");
    }
    let bar = Progress::new("filter", job.demo().len() as u64, a.json);
    // The symbols get their own bar once the filter is through: on a long log they take
    // a while too, and the time left is theirs.
    let mut symbols: Option<Progress> = None;
    let record = job.explain_prepared(&prepared, |p| match p {
        crate::pipeline::Progress::Filter { done, .. } => bar.set(done as u64, ""),
        crate::pipeline::Progress::Symbols { share } => {
            let s = symbols.get_or_insert_with(|| {
                bar.finish();
                Progress::share("symbols", a.json)
            });
            s.set((share * 1000.0).round() as u64, "");
        }
    })?;
    bar.finish();
    if let Some(s) = symbols {
        s.finish();
    }
    let saved = (!a.no_save)
        .then(|| a.store.store().save(&record))
        .transpose()?;
    Ok((record, saved))
}
