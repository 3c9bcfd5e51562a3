//! A finished run as one typed record: what `funnel run` prints, what `--json` writes and
//! what the session store keeps. One schema, versioned by [`RECORD_SCHEMA`].

use super::{NeffStats, RunResult, Timings};
use crate::inference::DerivedScales;
use crate::log::Demo;
use crate::program::{self, Program};
use crate::scoring::Score;
use serde::{Deserialize, Serialize};

/// Bumped whenever a field of the record, or a column of the store, changes meaning.
pub const RECORD_SCHEMA: u32 = 1;

/// What was run: enough to run it again and to know whether two runs are the same job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSpec {
    pub log: String,
    /// SHA-256 of the log's bytes (every file of a rosbag2 folder, in order).
    pub log_hash: String,
    pub prior: String,
    pub saliency: Option<String>,
    pub model: Option<String>,
    /// How the model's saliency maps were made (`SaliencyParams::tag`), for attribution
    /// runs whose maps the model made.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub saliency_method: Option<String>,
    pub particles: usize,
    pub seed: u64,
    /// Boundary tolerance in samples when scoring.
    pub tolerance: usize,
    /// `segments.method` and `segments.segmenter`, spelled as in the config.
    pub method: String,
    pub segmenter: String,
    /// The whole configuration, as TOML.
    pub config_toml: String,
    /// The episode of a LeRobot dataset `log` names (its hash covers it too).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub episode: Option<usize>,
    /// The arm of a two-armed robot this run explains (`left` or `right`); none for the
    /// whole robot.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub arm: Option<String>,
}

impl RunSpec {
    pub fn new(log: &str, log_hash: &str, inputs: &super::RunInputs) -> Self {
        let (cfg, seed, tolerance) = (&inputs.config, inputs.seed, inputs.tolerance);
        let (name, saliency, model, saliency_method) = match &inputs.prior {
            super::PriorSpec::Baseline => ("baseline", None, None, None),
            super::PriorSpec::Attribution {
                saliency,
                model,
                maps,
                ..
            } => (
                "attribution",
                saliency.as_ref().map(|p| p.display().to_string()),
                model.as_ref().map(|p| p.display().to_string()),
                saliency.is_none().then(|| maps.tag()),
            ),
        };
        RunSpec {
            log: log.to_string(),
            log_hash: log_hash.to_string(),
            prior: name.into(),
            saliency,
            model,
            saliency_method,
            particles: cfg.particles,
            seed,
            tolerance,
            method: word(&cfg.segments.method),
            segmenter: word(&cfg.segments.segmenter),
            config_toml: toml::to_string(cfg.config()).unwrap_or_default(),
            episode: None,
            arm: None,
        }
    }

    /// Identifies the job: runs with equal keys did the same work on the same bytes.
    pub fn key(&self) -> String {
        use sha2::Digest;
        let mut h = sha2::Sha256::new();
        for part in [
            self.log_hash.as_str(),
            &self.prior,
            self.saliency.as_deref().unwrap_or(""),
            self.model.as_deref().unwrap_or(""),
            &self.particles.to_string(),
            &self.seed.to_string(),
            &self.tolerance.to_string(),
            &self.config_toml,
        ] {
            h.update(part.as_bytes());
            h.update([0u8]);
        }
        // Runs from before maps could be made another way keep their keys, and so do
        // whole-robot runs since arms were explained apart.
        for part in [&self.saliency_method, &self.arm].into_iter().flatten() {
            h.update(part.as_bytes());
            h.update([0u8]);
        }
        format!("{:x}", h.finalize())[..16].to_string()
    }
}

/// A config enum as the word its TOML uses.
fn word<T: Serialize>(v: &T) -> String {
    serde_json::to_value(v)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default()
}

/// The run's headline figures, one value each.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    pub samples: usize,
    pub dof: usize,
    pub duration_s: f64,
    pub n_eff: NeffStats,
    pub switch_dips: usize,
    /// Controllers found (N_eff peaks, or segments).
    pub controllers: usize,
    /// Distinct controllers (clusters).
    pub k: usize,
    pub trace_len: usize,
    /// Instructions in the program, each node counted once.
    pub program_size: usize,
    /// Share of the velocity's variance the segment controllers explain (segments method).
    pub r_squared: Option<f64>,
}

/// One filter step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepRow {
    pub sample: usize,
    /// The sample's own timestamp in the log, nanoseconds.
    pub stamp_ns: u64,
    pub n_eff: f64,
    pub log_likelihood: f64,
    /// Goal of the particle of highest weight, one value per modelled joint.
    pub map_goal: Vec<f64>,
    pub map_gain: f64,
    /// Particles that drew a new goal from the prior at this step.
    pub switched: usize,
}

/// One controller found: an N_eff peak (paper's method) or a segment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ControllerRow {
    pub index: usize,
    /// First sample of the controller's segment (segments method).
    pub start: Option<usize>,
    /// The N_eff peak: the clearest moment of the controller.
    pub peak: usize,
    pub peak_stamp_ns: u64,
    pub goal: Vec<f64>,
    pub gain: f64,
    pub cluster: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClusterRow {
    pub cluster: usize,
    pub goal: Vec<f64>,
    pub gain: f64,
    /// Controllers in the cluster.
    pub size: usize,
}

/// One point of the curve K is chosen on: K-means inertia (paper's method) or the
/// grouping's BIC (segments method), where computed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ElbowRow {
    pub k: usize,
    pub measure: String,
    pub value: Option<f64>,
}

/// One symbol of the trace and where it starts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TraceRow {
    pub position: usize,
    pub symbol: usize,
    pub start: usize,
    pub start_ns: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunTimings {
    pub load_s: f64,
    #[serde(flatten)]
    pub stages: Timings,
}

/// When the run explains a log made by executing a program (`funnel execute`): how the
/// execution went.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExecutionOutcome {
    /// keypoint, paper (the grounded program) or end-to-end.
    pub method: String,
    /// The executed program's source run.
    pub source_run: String,
    pub scene_seed: Option<u64>,
    pub intended: Vec<usize>,
    pub visited: Vec<usize>,
    pub success: bool,
    /// Per move, metres from where it ended to its object's goal (grounded methods).
    #[serde(default)]
    pub reach_errors_m: Vec<f64>,
}

/// A finished run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    pub schema_version: u32,
    pub funnel_version: String,
    /// Unique across machines: creation time, then a random part.
    pub id: String,
    /// Milliseconds since the Unix epoch.
    pub created_ms: i64,
    pub tags: Vec<String>,
    pub spec: RunSpec,
    pub joints: Vec<String>,
    pub derived: DerivedScales,
    pub summary: RunSummary,
    pub steps: Vec<StepRow>,
    pub controllers: Vec<ControllerRow>,
    pub clusters: Vec<ClusterRow>,
    pub elbow: Vec<ElbowRow>,
    pub trace: Vec<TraceRow>,
    pub program: Program,
    /// The program as Python, in the style of the paper's Listing 1.
    pub program_text: String,
    pub score: Option<Score>,
    /// How the controllers cover the task's named stages (logs whose scene names them,
    /// such as the tower task's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stages: Option<crate::scoring::stages::StageReport>,
    pub timings: RunTimings,
    pub warnings: Vec<String>,
    pub notes: Vec<String>,
    pub execution: Option<ExecutionOutcome>,
}

impl RunRecord {
    /// The record of a finished run on `demo`.
    /// Made by [`super::Job::record`] only.
    pub(super) fn new(spec: RunSpec, demo: &Demo, res: RunResult, load_s: f64) -> Self {
        let stamp = |t: usize| -> u64 {
            demo.start_ns + (demo.times.get(t).copied().unwrap_or(0.0) * 1e9).round() as u64
        };
        let steps = res
            .reports
            .iter()
            .map(|r| StepRow {
                sample: r.t,
                stamp_ns: stamp(r.t),
                n_eff: r.n_eff,
                log_likelihood: r.log_likelihood,
                map_goal: r.map.goal.clone(),
                map_gain: r.map.gain,
                switched: r.switched,
            })
            .collect();
        let sy = &res.symbols;
        let starts = sy.segmentation.as_ref().map(|s| s.starts.clone());
        let controllers = sy
            .controllers
            .iter()
            .enumerate()
            .map(|(i, c)| ControllerRow {
                index: i,
                start: starts.as_ref().and_then(|s| s.get(i).copied()),
                peak: sy.peaks.get(i).copied().unwrap_or(0),
                peak_stamp_ns: stamp(sy.peaks.get(i).copied().unwrap_or(0)),
                goal: c.goal.clone(),
                gain: c.gain,
                cluster: sy.peak_labels.get(i).copied().unwrap_or(0),
            })
            .collect();
        let clusters = sy
            .clustering
            .centroids
            .iter()
            .enumerate()
            .map(|(c, centroid)| ClusterRow {
                cluster: c,
                goal: centroid.goal.clone(),
                gain: centroid.gain,
                size: sy.peak_labels.iter().filter(|&&l| l == c).count(),
            })
            .collect();
        let elbow = match &sy.segmentation {
            Some(seg) => seg
                .bic
                .iter()
                .enumerate()
                .map(|(i, b)| ElbowRow {
                    k: i + 1,
                    measure: "bic".into(),
                    value: *b,
                })
                .collect(),
            None => sy
                .clustering
                .inertia
                .iter()
                .enumerate()
                .map(|(i, v)| ElbowRow {
                    k: i + 1,
                    measure: "inertia".into(),
                    value: Some(*v),
                })
                .collect(),
        };
        let trace = sy
            .trace
            .iter()
            .enumerate()
            .map(|(i, &symbol)| {
                let start = if i == 0 {
                    0
                } else {
                    sy.boundaries.get(i - 1).copied().unwrap_or(0)
                };
                TraceRow {
                    position: i,
                    symbol,
                    start,
                    start_ns: stamp(start),
                }
            })
            .collect::<Vec<TraceRow>>();
        let stages = crate::scoring::stages::stage_report(
            demo,
            &trace.iter().map(|t| t.start).collect::<Vec<_>>(),
            &trace.iter().map(|t| t.symbol).collect::<Vec<_>>(),
        );
        let summary = RunSummary {
            samples: res.samples,
            dof: demo.dof(),
            duration_s: demo.times.last().copied().unwrap_or(0.0),
            n_eff: res.n_eff.clone(),
            switch_dips: sy.dips.len(),
            controllers: sy.controllers.len(),
            k: sy.clustering.k,
            trace_len: sy.trace.len(),
            program_size: program::size(&res.program),
            r_squared: sy.segmentation.as_ref().map(|s| s.r_squared),
        };
        RunRecord {
            schema_version: RECORD_SCHEMA,
            funnel_version: env!("CARGO_PKG_VERSION").to_string(),
            id: new_run_id(),
            created_ms: now_ms(),
            tags: Vec::new(),
            spec,
            joints: demo.joint_names.clone(),
            derived: res.derived.clone(),
            summary,
            steps,
            controllers,
            clusters,
            elbow,
            trace,
            program_text: program::to_python(&res.program),
            program: res.program,
            score: res.score,
            stages,
            timings: RunTimings {
                load_s,
                stages: res.timings,
            },
            warnings: res.warnings,
            notes: demo.notes.iter().chain(&sy.remarks).cloned().collect(),
            execution: None,
        }
    }

    /// The trace's symbols alone.
    pub fn symbols(&self) -> Vec<usize> {
        self.trace.iter().map(|t| t.symbol).collect()
    }

    /// Time the run took, load included.
    pub fn runtime_s(&self) -> f64 {
        let t = &self.timings;
        t.load_s
            + t.stages.prior_s
            + t.stages.filter_s
            + t.stages.symbols_s
            + t.stages.induce_s
            + t.stages.score_s
    }
}

fn now_ms() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as i64)
}

/// `YYYYMMDDTHHMMSSZ-` and 10 hex digits from the clock, the process, a counter and the
/// host: sortable by time, and two machines or processes never make the same one.
pub fn new_run_id() -> String {
    use sha2::Digest;
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default();
    let mut h = sha2::Sha256::new();
    h.update(now.as_nanos().to_le_bytes());
    h.update(std::process::id().to_le_bytes());
    h.update(COUNTER.fetch_add(1, Ordering::Relaxed).to_le_bytes());
    h.update(std::fs::read("/etc/hostname").unwrap_or_default());
    h.update(std::fs::read("/proc/sys/kernel/random/boot_id").unwrap_or_default());
    let rand = format!("{:x}", h.finalize());
    format!("{}-{}", utc_stamp(now.as_secs() as i64), &rand[..10])
}

/// `YYYYMMDDTHHMMSSZ` of a Unix time.
pub fn utc_stamp(secs: i64) -> String {
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}{m:02}{d:02}T{:02}{:02}{:02}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

impl RunRecord {
    /// What grounding needs of this run: its symbols' goals, by symbol.
    pub fn symbols_to_ground(&self) -> crate::grounding::RunSymbols {
        let mut c = self.clusters.clone();
        c.sort_by_key(|c| c.cluster);
        crate::grounding::RunSymbols {
            run_id: self.id.clone(),
            log: self.spec.log.clone(),
            joints: self.joints.clone(),
            goals: c.into_iter().map(|c| c.goal).collect(),
        }
    }

    /// The run as text: what was derived, found and scored (`funnel run`).
    pub fn to_text(&self) -> String {
        let r = self;
        use std::fmt::Write;
        let mut out = String::new();
        let (s, m, d) = (&r.spec, &r.summary, &r.derived);
        let _ = writeln!(
            out,
            "{}: {} samples of {} joints, prior {}, N = {}, seed {} (run {})",
            s.log, m.samples, m.dof, s.prior, s.particles, s.seed, r.id
        );
        for w in &r.warnings {
            let _ = writeln!(out, "  warning: {w}");
        }
        for n in &r.notes {
            let _ = writeln!(out, "  note: {n}");
        }
        let _ = writeln!(
            out,
            "derived from the log: sample interval {:.4} s; horizon M = {} samples; gain scale {:.3}/s (initial gains {:.3}..{:.3}); control noise R sd {} [{}]",
            d.sample_interval,
            d.horizon,
            d.gain_scale,
            d.gain_range.0,
            d.gain_range.1,
            d.control_noise.iter().map(|x| format!("{x:.4}")).collect::<Vec<_>>().join(" "),
            if d.control_noise_derived { "velocity noise x control_noise_scale" } else { "from config" }
        );
        if d.filter_every > 1 {
            let _ = writeln!(
                out,
                "the filter stepped at {:.0} Hz, on block means of {} samples: the fastest gain it considers (a time constant of {:.2} s) spans {:.0} steps (setting steps_per_time_constant; 0 filters every sample); switches are placed on the recording's own samples (the interval and horizon above are in the filter's steps)",
                1.0 / d.sample_interval,
                d.filter_every,
                1.0 / d.gain_range.1,
                1.0 / d.gain_range.1 / d.sample_interval,
            );
        }
        let n = &m.n_eff;
        let _ = writeln!(
            out,
            "N_eff: mean {:.2}  max {:.2}  min {:.2}  IQR {:.2}",
            n.mean, n.max, n.min, n.iqr
        );
        // The curve's first points, where K is chosen.
        let mut curve = r
            .elbow
            .iter()
            .take(12)
            .map(|e| e.value.map_or("-".into(), |v| format!("{v:.3}")))
            .collect::<Vec<_>>()
            .join(" ");
        if r.elbow.len() > 12 {
            curve.push_str(" ...");
        }
        let _ = writeln!(
            out,
            "switch dips: {}; controllers found: {}; K = {} ({} method; {} for K = 1..{}: {})",
            m.switch_dips,
            m.controllers,
            m.k,
            s.method,
            r.elbow.first().map_or("curve", |e| e.measure.as_str()),
            r.elbow.len(),
            if curve.is_empty() { "-".into() } else { curve }
        );
        let _ = writeln!(
            out,
            "trace ({}): {}",
            m.trace_len,
            r.symbols()
                .iter()
                .map(|x| x.to_string())
                .collect::<Vec<_>>()
                .join(",")
        );
        let _ = writeln!(out, "\nprogram:\n{}", r.program_text);
        if let Some(sc) = &r.score {
            let _ = writeln!(
            out,
                "score vs ground truth: boundary P {:.3} R {:.3} F1 {:.3} (tolerance {} samples, {}/{} matched); controllers {} (true {}); trace edit distance {} (lengths {} vs {}); program matches: {}",
                sc.precision, sc.recall, sc.f1, sc.tolerance, sc.matched, sc.true_boundaries, sc.found_controllers, sc.true_controllers,
                sc.edit_distance, sc.trace_len, sc.true_trace_len, if sc.program_matches { "yes" } else { "no" }
            );
        }
        if let Some(st) = &r.stages {
            out += &st.to_text();
        }
        let t = &r.timings;
        let _ = writeln!(
            out,
            "time: load {:.3} s, prior {:.3} s, filter {:.3} s, symbols {:.3} s, induce {:.4} s, score {:.4} s",
            t.load_s, t.stages.prior_s, t.stages.filter_s, t.stages.symbols_s, t.stages.induce_s, t.stages.score_s
        );
        out
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn utc_stamps() {
        assert_eq!(super::utc_stamp(0), "19700101T000000Z");
        assert_eq!(super::utc_stamp(951_782_400), "20000229T000000Z");
        assert_eq!(super::utc_stamp(1_797_251_349), "20261214T122909Z");
    }
}
