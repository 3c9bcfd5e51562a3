use super::args::{LoadArgs, MethodArgs, StoreArgs};
use super::print::emit;
use super::progress::Progress;
use anyhow::Result;
use clap::Args;
use std::path::PathBuf;

#[derive(Args)]
pub(crate) struct DatasetArgs {
    /// A LeRobot dataset folder (with meta/info.json).
    pub(crate) dataset: PathBuf,
    /// The episodes to explain: indices and ranges, e.g. 0,3,10..20 (a range includes its
    /// end); default: every episode.
    #[arg(long, value_parser = parse_episodes)]
    pub(crate) episodes: Option<Episodes>,
    /// Episodes explained at once (default: the number of cores).
    #[arg(long)]
    pub(crate) jobs: Option<usize>,
    /// This machine's share of the episodes, I/N (episode i of the chosen is ours when
    /// i % N == I - 1); shards' stores merge by copying their runs/ folders together, and
    /// a call without --shard on the merged store reads every episode from it.
    #[arg(long)]
    pub(crate) shard: Option<crate::session::sweep::Shard>,
    #[command(flatten)]
    pub(crate) method: MethodArgs,
    #[command(flatten)]
    pub(crate) load: LoadArgs,
    #[command(flatten)]
    pub(crate) store: StoreArgs,
    /// Do not save the runs as sessions (and so find none from an earlier call).
    #[arg(long)]
    pub(crate) no_save: bool,
    /// Write an annotated copy of the dataset to this new folder: LeRobot's language
    /// columns (subtask and motion rows, switch events), subtask_index with
    /// meta/subtasks.parquet, the features declared in info.json; the source unchanged.
    #[arg(long, value_name = "DIR")]
    pub(crate) annotate: Option<PathBuf>,
    /// In the annotated copy, leave out the frames where an episode idles at its start
    /// and end (rests inside an episode are kept: LeRobot expects evenly spaced
    /// timestamps); frame_index, index, the episodes' lengths and total_frames follow.
    #[arg(long, requires = "annotate")]
    pub(crate) trim_idle: bool,
    /// In the annotated copy, also write SARM's subtask columns in the episodes'
    /// metadata (sparse_subtask_names, _start_frames, ...) and
    /// meta/temporal_proportions_sparse.json.
    #[arg(long, requires = "annotate")]
    pub(crate) sarm: bool,
    /// Write a report here (SVG): every episode on one time axis coloured by the
    /// dataset's symbols, the furthest from the task's program first.
    #[arg(long, value_name = "FILE")]
    pub(crate) report: Option<PathBuf>,
    /// Also write the episodes' table here: .csv, .parquet or .json.
    #[arg(long, value_name = "FILE")]
    pub(crate) table: Option<PathBuf>,
    /// Print one JSON object: episodes, symbols, task_program, idle.
    #[arg(long)]
    pub(crate) json: bool,
}

/// Episode indices, sorted, each once.
#[derive(Clone, Debug)]
pub(crate) struct Episodes(Vec<usize>);

/// `0,3,10..20` as episode indices.
fn parse_episodes(s: &str) -> Result<Episodes, String> {
    let bad = |p: &str| format!("'{p}' is not an episode or a range (e.g. 0,3,10..20)");
    let mut out = Vec::new();
    for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        match part.split_once("..") {
            Some((a, b)) => {
                let (a, b): (usize, usize) = (
                    a.trim().parse().map_err(|_| bad(part))?,
                    b.trim().parse().map_err(|_| bad(part))?,
                );
                if b < a || b - a > 1 << 20 {
                    return Err(bad(part));
                }
                out.extend(a..=b);
            }
            None => out.push(part.parse().map_err(|_| bad(part))?),
        }
    }
    if out.is_empty() {
        return Err("no episodes given".into());
    }
    out.sort_unstable();
    out.dedup();
    Ok(Episodes(out))
}

pub(crate) fn dataset(a: DatasetArgs) -> Result<()> {
    let spec = crate::session::dataset::DatasetSpec {
        root: a.dataset.clone(),
        episodes: a.episodes.clone().map(|e| e.0),
        shard: a.shard.unwrap_or_default(),
        inputs: a.method.inputs()?,
        load: a.load.options()?,
        tags: vec![
            "dataset".to_string(),
            format!(
                "dataset:{}",
                a.dataset
                    .file_name()
                    .map_or("-".into(), |n| n.to_string_lossy())
            ),
        ],
    };
    let store = (!a.no_save).then(|| a.store.store());
    let jobs = a
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let bar = Progress::new("episodes", 0, a.json);
    let report = crate::session::dataset::run(store.as_ref(), &spec, jobs, |done, total| {
        bar.set_length(total as u64);
        bar.set(done as u64, "");
    })?;
    bar.finish();
    if let Some(out) = &a.annotate {
        let opts = crate::session::annotate::AnnotateOptions {
            trim_idle: a.trim_idle,
            sarm: a.sarm,
        };
        let done = crate::session::annotate::annotate(&a.dataset, out, &report, opts)?;
        eprintln!(
            "wrote the annotated dataset to {} ({} episode(s) annotated, {} frames in {} data file(s){})",
            done.root.display(),
            done.annotated_episodes,
            done.frames,
            done.data_files,
            if a.trim_idle {
                format!("; {} idle frame(s) at episodes' starts and ends left out", done.trimmed)
            } else {
                String::new()
            }
        );
    }
    if let Some(out) = &a.report {
        let name = a
            .dataset
            .file_name()
            .map_or("dataset".into(), |n| n.to_string_lossy());
        let svg = crate::pipeline::dataset::report_svg(&name, &report.summary, &report.runs);
        std::fs::write(out, svg)
            .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", out.display()))?;
        eprintln!("wrote the report to {}", out.display());
    }
    if let Some(out) = &a.table {
        crate::session::dataset::write_table(&report.summary, out)?;
        eprintln!("wrote the episodes' table to {}", out.display());
    }
    if let Some(store) = &store {
        eprintln!(
            "{} episode(s) explained and saved to {}, {} found there already",
            report.explained,
            store.root().display(),
            report.from_store
        );
    }
    emit(&report, a.json, dataset_text)?;
    if report.failed > 0 {
        anyhow::bail!(
            "{} of {} episode(s) could not be explained (their rows say why); the others are explained and saved",
            report.failed,
            report.summary.episodes.len()
        );
    }
    Ok(())
}

fn dataset_text(r: &crate::session::dataset::DatasetReport) -> String {
    use std::fmt::Write;
    let s = &r.summary;
    let mut out = String::new();
    let t = &s.task_program;
    let _ = writeln!(
        out,
        "task program (shared exactly by {} of {} episodes): {}",
        t.shared_by, t.of, t.program
    );
    let _ = writeln!(
        out,
        "symbols: {} over {} episode(s); a goal no alignment placed joins a symbol within {:.3} ({})",
        s.symbols.len(),
        s.episodes.len(),
        s.tolerance,
        s.tolerance_from
    );
    let _ = writeln!(
        out,
        "\n{:>7} {:>5} {:>3} {:>4}  program  (reason)",
        "episode", "ctrl", "K", "dist"
    );
    let mut rows: Vec<&crate::pipeline::dataset::EpisodeRow> = s.episodes.iter().collect();
    // Furthest from the task's program first: the episodes to watch.
    rows.sort_by(|a, b| b.distance.cmp(&a.distance).then(a.episode.cmp(&b.episode)));
    for e in rows {
        match &e.error {
            Some(err) => {
                let _ = writeln!(out, "{:>7}     -   -    -  not explained: {err}", e.episode);
            }
            None => {
                let _ = writeln!(
                    out,
                    "{:>7} {:>5} {:>3} {:>4}  {}  ({})",
                    e.episode, e.controllers, e.k, e.distance, e.program, e.reason
                );
            }
        }
    }
    let idle: Vec<String> = s
        .idle
        .iter()
        .map(|i| {
            format!(
                "episode {} {:?} frames {}..{} ({:.1} s)",
                i.episode, i.kind, i.from_frame, i.to_frame, i.seconds
            )
            .to_lowercase()
        })
        .collect();
    let _ = writeln!(out, "\nidle spans ({}):", idle.len());
    for i in idle.iter().take(40) {
        let _ = writeln!(out, "  {i}");
    }
    if idle.len() > 40 {
        let _ = writeln!(
            out,
            "  ... and {} more (--json or --table lists all)",
            idle.len() - 40
        );
    }
    let _ = writeln!(out, "\n{:.1} s", r.seconds);
    out
}

#[cfg(test)]
mod tests {
    #[test]
    fn episodes_as_indices_and_ranges() {
        assert_eq!(
            super::parse_episodes("0,3,10..12").unwrap().0,
            vec![0, 3, 10, 11, 12]
        );
        assert_eq!(super::parse_episodes("5, 2,2").unwrap().0, vec![2, 5]);
        assert!(super::parse_episodes("3..1").is_err());
        assert!(super::parse_episodes("x").is_err());
        assert!(super::parse_episodes("").is_err());
    }
}
