use super::args::{RunFilterArgs, StoreArgs};
use super::print::report_problems;
use anyhow::Result;
use clap::{Args, Subcommand};
use std::path::PathBuf;

#[derive(Args)]
pub(crate) struct SessionsArgs {
    #[command(subcommand)]
    pub(crate) action: Option<SessionsAction>,
    #[command(flatten)]
    pub(crate) store: StoreArgs,
}

#[derive(Subcommand)]
pub(crate) enum SessionsAction {
    /// One line per stored run, oldest first (the default action).
    List {
        #[command(flatten)]
        filter: RunFilterArgs,
        #[command(flatten)]
        store: StoreArgs,
        /// Print machine-readable JSON (one object per run, without step tables).
        #[arg(long)]
        json: bool,
    },
    /// One run in full: spec, derived scales, summary, trace, program, score.
    Show {
        /// Run id, a unique part of it, or `last`.
        run: String,
        #[command(flatten)]
        store: StoreArgs,
        /// Print the whole record as JSON (the same as `funnel run --json`).
        #[arg(long)]
        json: bool,
    },
    /// Remove stored runs.
    Rm {
        /// Run ids, unique parts of them, or `last`.
        #[arg(required = true)]
        runs: Vec<String>,
        #[command(flatten)]
        store: StoreArgs,
    },
    /// Delete saves left unfinished by runs killed while saving (untouched for 10 minutes).
    Clean {
        #[command(flatten)]
        store: StoreArgs,
    },
}

pub(crate) fn sessions(a: SessionsArgs) -> Result<()> {
    let action = a.action.unwrap_or(SessionsAction::List {
        filter: RunFilterArgs::default(),
        store: a.store.clone(),
        json: false,
    });
    match action {
        SessionsAction::List {
            filter,
            store,
            json,
        } => list(&pick_store(&a.store, &store), &filter, json),
        SessionsAction::Show { run, store, json } => {
            let store = pick_store(&a.store, &store);
            let record = store.load(&store.resolve(&run)?)?;
            if json {
                println!("{}", serde_json::to_string(&record)?);
            } else {
                print!("{}", record.to_text());
                println!("config:\n{}", record.spec.config_toml.trim_end());
                println!(
                    "stored in {} ({} bytes)",
                    store.session_dir(&record.id).display(),
                    store.size_of(&record.id)
                );
            }
            Ok(())
        }
        SessionsAction::Rm { runs, store } => {
            let store = pick_store(&a.store, &store);
            let ids = runs
                .iter()
                .map(|r| store.resolve(r))
                .collect::<Result<Vec<_>>>()?;
            for id in ids {
                store.remove(&id)?;
                println!("removed {id}");
            }
            Ok(())
        }
        SessionsAction::Clean { store } => {
            let store = pick_store(&a.store, &store);
            let n = store.clean(std::time::Duration::from_secs(600))?;
            println!(
                "removed {n} unfinished save(s) from {}",
                store.root().display()
            );
            Ok(())
        }
    }
}

/// `--sessions` may come before or after the action's name.
pub(crate) fn pick_store(outer: &StoreArgs, inner: &StoreArgs) -> crate::session::Store {
    if inner.sessions.is_some() {
        inner.store()
    } else {
        outer.store()
    }
}

#[derive(Args)]
pub(crate) struct CompareArgs {
    /// Run ids (or unique parts of them); default: every run the filters select.
    pub(crate) runs: Vec<String>,
    /// Every stored run the filters select (the default when no run is named).
    #[arg(long)]
    pub(crate) all: bool,
    /// Group by prior, seed, log or N; several as prior,N.
    #[arg(long, default_value = "prior")]
    pub(crate) by: String,
    #[arg(long, value_enum, default_value_t = TableFormat::Table)]
    pub(crate) format: TableFormat,
    #[command(flatten)]
    pub(crate) filter: RunFilterArgs,
    #[command(flatten)]
    pub(crate) store: StoreArgs,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum TableFormat {
    Table,
    Csv,
    Markdown,
    Json,
}

pub(crate) fn compare(a: CompareArgs) -> Result<()> {
    use crate::session::compare::{self as cmp, By};
    let by: Vec<By> =
        a.by.split(',')
            .map(|b| b.trim().parse::<By>())
            .collect::<Result<_, String>>()
            .map_err(|e| anyhow::anyhow!("--by: {e}"))?;
    let store = a.store.store();
    let listing = store.list()?;
    report_problems(&listing);
    let f = a.filter.filter();
    let runs: Vec<_> = if a.runs.is_empty() || a.all {
        listing.runs.into_iter().filter(|r| f.matches(r)).collect()
    } else {
        let ids = a
            .runs
            .iter()
            .map(|r| store.resolve(r))
            .collect::<Result<Vec<_>>>()?;
        listing
            .runs
            .into_iter()
            .filter(|r| ids.contains(&r.id))
            .collect()
    };
    if runs.is_empty() {
        anyhow::bail!("no stored runs in {} match", store.root().display());
    }
    let c = cmp::compare(&runs, &by)?;
    match a.format {
        TableFormat::Table => print!("{}", cmp::to_table(&c)),
        TableFormat::Markdown => print!("{}", cmp::to_markdown(&c)),
        TableFormat::Csv => print!("{}", cmp::to_csv(&c)),
        TableFormat::Json => println!("{}", serde_json::to_string_pretty(&c)?),
    }
    Ok(())
}

#[derive(Args)]
pub(crate) struct ExportArgs {
    /// Run id, a unique part of it, or `last`.
    pub(crate) run: String,
    /// trace, steps, controllers, clusters, elbow or program (ignored for mcap, which
    /// writes N_eff, the MAP controller and the symbol per step).
    #[arg(long, default_value = "trace")]
    pub(crate) what: String,
    /// csv, parquet, json, python or mcap.
    #[arg(long, default_value = "csv")]
    pub(crate) format: String,
    /// Output file, or - for standard output.
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// With --format mcap: the run's own log's messages too (an MCAP file, unchanged
    /// since the run), so Foxglove shows the controllers and symbols on the log's
    /// timeline (topic /funnel/segments: start, end, label, goal, gain).
    #[arg(long)]
    pub(crate) with_log: bool,
    #[command(flatten)]
    pub(crate) store: StoreArgs,
}

pub(crate) fn export(a: ExportArgs) -> Result<()> {
    use crate::session::export::{self, Format, What};
    let what: What = a
        .what
        .parse()
        .map_err(|e: String| anyhow::anyhow!("--what: {e}"))?;
    let format: Format = a
        .format
        .parse()
        .map_err(|e: String| anyhow::anyhow!("--format: {e}"))?;
    let store = a.store.store();
    let record = store.load(&store.resolve(&a.run)?)?;
    if a.with_log {
        if !matches!(format, Format::Mcap) {
            anyhow::bail!("--with-log goes with --format mcap");
        }
        let bytes = export::mcap_beside_log(&record, std::path::Path::new(&record.spec.log))?;
        export::write_bytes(&bytes, format, &a.out)?;
        eprintln!(
            "wrote {} (the log's messages and the run's channels)",
            a.out.display()
        );
        return Ok(());
    }
    export::write(&record, what, format, &a.out)?;
    if a.out != std::path::Path::new("-") {
        eprintln!("wrote {}", a.out.display());
    }
    Ok(())
}

/// `funnel sessions list`: the runs that match, as a table or JSON.
fn list(store: &crate::session::Store, filter: &RunFilterArgs, json: bool) -> Result<()> {
    let listing = store.list()?;
    report_problems(&listing);
    let f = filter.filter();
    let runs: Vec<_> = listing.runs.iter().filter(|r| f.matches(r)).collect();
    if json {
        println!("{}", serde_json::to_string(&runs)?);
        return Ok(());
    }
    if runs.is_empty() {
        println!(
            "no runs in {}{}",
            store.root().display(),
            if listing.runs.is_empty() {
                ""
            } else {
                " match the filters"
            }
        );
        return Ok(());
    }
    println!(
        "{:<28} {:<12} {:>5} {:>5} {:>8} {:>3} {:>6} {:>6}  {:<24} log",
        "run", "prior", "N", "seed", "N_eff", "K", "F1", "time s", "tags"
    );
    for r in &runs {
        println!(
            "{:<28} {:<12} {:>5} {:>5} {:>8.2} {:>3} {:>6} {:>6.2}  {:<24} {}",
            r.id,
            r.spec.prior,
            r.spec.particles,
            r.spec.seed,
            r.summary.n_eff.mean,
            r.summary.k,
            r.score
                .as_ref()
                .map_or("-".into(), |s| format!("{:.3}", s.f1)),
            r.runtime_s(),
            r.tags.join(","),
            r.spec.log
        );
    }
    println!(
        "{} of {} runs in {}",
        runs.len(),
        listing.runs.len(),
        store.root().display()
    );
    Ok(())
}
