//! Running the pipeline over many labelled logs (`funnel eval`): one row per log, and
//! aggregates by program shape, sample rate and noise level.

use super::record::RunRecord;
use super::{Job, RunInputs};
use crate::log::{LoadOptions, LogSource};
use anyhow::{bail, Context, Result};
use std::path::PathBuf;
use std::time::Instant;

/// What to run on every log.
#[derive(Debug, Clone)]
pub struct EvalSpec {
    pub inputs: RunInputs,
    pub load: LoadOptions,
    /// What each run's record is tagged with.
    pub tags: Vec<String>,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct EvalRow {
    pub log: String,
    /// Program shape, from the simulator's scene record ("-" for other logs).
    pub shape: String,
    pub rate_hz: f64,
    /// Velocity noise relative to the simulator's default, when known.
    pub noise: Option<f64>,
    pub samples: usize,
    pub f1: f64,
    pub precision: f64,
    pub recall: f64,
    pub k_found: usize,
    pub k_true: usize,
    /// Controllers in the found trace, and in the true one (one per visit).
    pub controllers: usize,
    pub true_controllers: usize,
    pub edit_distance: usize,
    pub exact: bool,
    pub n_eff_mean: f64,
    pub n_eff_min: f64,
    pub time_s: f64,
    pub warnings: Vec<String>,
    /// The stored session of this run, when it was kept.
    pub run_id: Option<String>,
}

/// A log that could not be evaluated, and why.
#[derive(Debug, Clone, serde::Serialize)]
pub struct EvalFailure {
    pub log: String,
    pub error: String,
}

#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct Aggregate {
    pub group: String,
    pub demos: usize,
    pub exact: usize,
    pub exact_rate: f64,
    pub f1_mean: f64,
    pub f1_min: f64,
    pub k_right: usize,
    /// Demos whose controller count is within 10% of the true one.
    pub controllers_close: usize,
    pub edit_distance_mean: f64,
    pub time_mean_s: f64,
}

impl EvalRow {
    /// The controller count within 10% of the true visits.
    pub fn controllers_close(&self) -> bool {
        self.controllers.abs_diff(self.true_controllers) as f64
            <= 0.1 * self.true_controllers as f64
    }
}

impl Aggregate {
    pub fn of(group: &str, rows: &[&EvalRow]) -> Self {
        let n = rows.len();
        if n == 0 {
            return Aggregate {
                group: group.into(),
                ..Default::default()
            };
        }
        let exact = rows.iter().filter(|r| r.exact).count();
        Aggregate {
            group: group.into(),
            demos: n,
            exact,
            exact_rate: exact as f64 / n as f64,
            f1_mean: rows.iter().map(|r| r.f1).sum::<f64>() / n as f64,
            f1_min: rows.iter().map(|r| r.f1).fold(f64::INFINITY, f64::min),
            k_right: rows.iter().filter(|r| r.k_found == r.k_true).count(),
            controllers_close: rows.iter().filter(|r| r.controllers_close()).count(),
            edit_distance_mean: rows.iter().map(|r| r.edit_distance as f64).sum::<f64>() / n as f64,
            time_mean_s: rows.iter().map(|r| r.time_s).sum::<f64>() / n as f64,
        }
    }
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct EvalReport {
    pub prior: String,
    /// Boundary tolerance in samples.
    pub tolerance: usize,
    pub particles: usize,
    pub seed: u64,
    pub rows: Vec<EvalRow>,
    pub skipped: Vec<EvalFailure>,
    pub total: Aggregate,
    pub by_shape: Vec<Aggregate>,
    pub by_rate: Vec<Aggregate>,
    pub by_noise: Vec<Aggregate>,
}

/// The logs named: files, rosbag2 folders and LeRobot datasets as they are, other folders
/// searched (not recursively) for `.mcap` and `.db3` files and rosbag2 folders, in name order.
/// A LeRobot dataset gives each of its episodes (or `episode` alone).
pub fn collect_logs(paths: &[PathBuf], episode: Option<usize>) -> Result<Vec<LogSource>> {
    let mut out = Vec::new();
    for p in paths {
        let meta = std::fs::metadata(p).with_context(|| format!("cannot open {}", p.display()))?;
        if meta.is_dir() && !p.join("metadata.yaml").exists() && !crate::log::is_dataset(p) {
            let mut found: Vec<PathBuf> = std::fs::read_dir(p)
                .with_context(|| format!("cannot list {}", p.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|q| {
                    q.extension().is_some_and(|e| e == "mcap" || e == "db3")
                        || q.join("metadata.yaml").exists()
                })
                .collect();
            found.sort();
            if found.is_empty() {
                bail!(
                    "{} holds no .mcap or .db3 files or rosbag2 folders",
                    p.display()
                );
            }
            for f in found {
                out.extend(LogSource::of(&f, episode)?);
            }
        } else {
            out.extend(LogSource::of(p, episode)?);
        }
    }
    Ok(out)
}

fn band(value: f64, edges: &[(f64, &'static str)], last: &'static str) -> &'static str {
    edges
        .iter()
        .find(|(e, _)| value < *e)
        .map_or(last, |(_, name)| name)
}

fn rate_band(hz: f64) -> &'static str {
    band(
        hz,
        &[(40.0, "rate < 40 Hz"), (100.0, "rate 40-100 Hz")],
        "rate >= 100 Hz",
    )
}

fn noise_band(noise: Option<f64>) -> &'static str {
    match noise {
        None => "noise unknown",
        Some(x) => band(
            x,
            &[(1.0, "noise < x1"), (2.5, "noise x1-2.5")],
            "noise >= x2.5",
        ),
    }
}

fn evaluate_one(
    source: &LogSource,
    spec: &EvalSpec,
    keep: &(dyn Fn(RunRecord) -> Result<Option<String>> + Sync),
) -> Result<EvalRow> {
    let t0 = Instant::now();
    let path = &source.path;
    let job = Job::load(path, &source.options(&spec.load), spec.inputs.clone())?
        .with_tags(spec.tags.clone());
    let demo = job.demo().clone();
    if demo.truth.is_none() {
        #[cfg(feature = "full")]
        if let Some(e) = demo.episode {
            bail!(
                "no ground truth: there is no {}",
                crate::log::lerobot::truth_path(path, e).display()
            );
        }
        bail!(
            "no ground truth: the log has no {} channel and there is no {}",
            crate::truth::GROUND_TRUTH_TOPIC,
            crate::truth::sidecar_path(path).display()
        );
    }
    let params = demo.scene.as_ref().and_then(|s| s.get("params"));
    let shape = params
        .and_then(|p| p.get("shape"))
        .and_then(|s| s.as_str())
        .map(str::to_string)
        .unwrap_or_else(|| {
            if demo.scene.is_some() {
                "inspection".into()
            } else {
                "-".into()
            }
        });
    let noise = match params {
        Some(p) => {
            let f = |k: &str| p.get(k).and_then(|x| x.as_f64()).unwrap_or(1.0);
            Some(f("noise_scale") * f("velocity_noise_scale"))
        }
        None => demo.scene.is_some().then_some(1.0),
    };
    let record = job.explain(|_| {})?;
    let score = record.score.clone().expect("truth was checked");
    let (n_eff, warnings) = (record.summary.n_eff.clone(), record.warnings.clone());
    let run_id = keep(record)?;
    Ok(EvalRow {
        log: source.label(),
        shape,
        rate_hz: 1.0 / demo.sample_interval(),
        noise,
        samples: demo.len(),
        f1: score.f1,
        precision: score.precision,
        recall: score.recall,
        k_found: score.found_controllers,
        k_true: score.true_controllers,
        controllers: score.trace_len,
        true_controllers: score.true_trace_len,
        edit_distance: score.edit_distance,
        exact: score.program_matches,
        n_eff_mean: n_eff.mean,
        n_eff_min: n_eff.min,
        time_s: t0.elapsed().as_secs_f64(),
        warnings,
        run_id,
    })
}

/// Evaluate every log on `jobs` threads; rows come back in the order of `logs`,
/// `progress(done, total, log)` is called as each finishes, and `keep` is given each
/// run's record (to store it; it returns the stored id).
pub fn evaluate(
    logs: &[LogSource],
    spec: &EvalSpec,
    jobs: usize,
    progress: impl Fn(usize, usize, &LogSource) + Sync,
    keep: impl Fn(RunRecord) -> Result<Option<String>> + Sync,
) -> Result<EvalReport> {
    let done = std::sync::atomic::AtomicUsize::new(0);
    let results = super::batch::run_all(
        logs.len(),
        jobs,
        |i| evaluate_one(&logs[i], spec, &keep).map_err(|e| format!("{e:#}")),
        |i, _| {
            let n = done.fetch_add(1, std::sync::atomic::Ordering::SeqCst) + 1;
            progress(n, logs.len(), &logs[i])
        },
    );
    let mut rows = Vec::new();
    let mut skipped = Vec::new();
    for (i, r) in results.into_iter().enumerate() {
        match r {
            Ok(row) => rows.push(row),
            Err(error) => skipped.push(EvalFailure {
                log: logs[i].label(),
                error,
            }),
        }
    }
    let all: Vec<&EvalRow> = rows.iter().collect();
    let group = |key: &dyn Fn(&EvalRow) -> String| -> Vec<Aggregate> {
        let mut keys: Vec<String> = rows.iter().map(key).collect();
        keys.sort();
        keys.dedup();
        keys.iter()
            .map(|k| Aggregate::of(k, &rows.iter().filter(|r| &key(r) == k).collect::<Vec<_>>()))
            .collect()
    };
    Ok(EvalReport {
        prior: spec.inputs.prior.name().to_string(),
        tolerance: spec.inputs.tolerance,
        particles: spec.inputs.config.particles,
        seed: spec.inputs.seed,
        total: Aggregate::of("all", &all),
        by_shape: group(&|r| r.shape.clone()),
        by_rate: group(&|r| rate_band(r.rate_hz).to_string()),
        by_noise: group(&|r| noise_band(r.noise).to_string()),
        rows,
        skipped,
    })
}

impl EvalReport {
    /// One row per log, then the aggregates (`funnel eval`).
    pub fn to_text(&self) -> String {
        use std::fmt::Write;
        let report = self;
        let mut out = String::new();
        let _ = writeln!(
            out,
            "prior {}, N = {}, seed {}, boundary tolerance {} samples",
            report.prior, report.particles, report.seed, report.tolerance
        );
        let _ = writeln!(
            out,
            "{:<40} {:>16} {:>6} {:>5} {:>6} {:>6} {:>7} {:>5} {:>5} {:>8} {:>7}",
            "log",
            "shape",
            "Hz",
            "noise",
            "F1",
            "K/true",
            "n/true",
            "edit",
            "exact",
            "Neff",
            "time s"
        );
        for r in &report.rows {
            let name = std::path::Path::new(&r.log)
                .file_name()
                .map_or(r.log.clone(), |f| f.to_string_lossy().into_owned());
            let _ = writeln!(
                out,
                "{:<40} {:>16} {:>6.0} {:>5} {:>6.3} {:>6} {:>7} {:>5} {:>5} {:>8} {:>7.2}",
                name,
                r.shape,
                r.rate_hz,
                r.noise.map_or("-".into(), |x| format!("{x:.1}")),
                r.f1,
                format!("{}/{}", r.k_found, r.k_true),
                format!("{}/{}", r.controllers, r.true_controllers),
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
                let _ = writeln!(out, "    warning: {w}");
            }
        }
        let _ = writeln!(
            out,
            "\n{:<18} {:>5} {:>12} {:>8} {:>8} {:>7} {:>9} {:>8}",
            "group", "demos", "exact", "F1 mean", "F1 min", "K right", "n ±10%", "time s"
        );
        let mut line = |g: &Aggregate| {
            let _ = writeln!(
                out,
                "{:<18} {:>5} {:>12} {:>8.3} {:>8.3} {:>7} {:>9} {:>8.2}",
                g.group,
                g.demos,
                format!("{} ({:.0}%)", g.exact, 100.0 * g.exact_rate),
                g.f1_mean,
                g.f1_min,
                g.k_right,
                g.controllers_close,
                g.time_mean_s
            );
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
        out
    }
}
