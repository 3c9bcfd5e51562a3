use super::*;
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
}

pub(crate) fn run_pipeline(a: RunArgs) -> Result<()> {
    if a.follow {
        return super::follow::follow_run(a);
    }
    let job = crate::pipeline::Job::load(&a.log, &a.load.options()?, a.method.inputs()?)?;
    explain_job(job, &a)
}

/// Prepare, run, save and print a loaded job, as `funnel run` does.
pub(crate) fn explain_job(job: crate::pipeline::Job, a: &RunArgs) -> Result<()> {
    let job = job.with_tags(a.tag.clone());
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
    emit(&record, a.json, |r| r.to_text())?;
    if let Some(dir) = saved {
        eprintln!("saved run {} to {}", record.id, dir.display());
    }
    Ok(())
}
