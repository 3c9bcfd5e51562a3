//! A run record as tables and back: the only place the store's columns are named.

use crate::inference::DerivedScales;
use crate::pipeline::record::*;
use crate::pipeline::{NeffStats, Timings};
use crate::scoring::Score;
use anyhow::{anyhow, bail, Context, Result};
use polars::prelude::*;
use std::path::Path;

/// The tables of one session, by file name.
pub const TABLES: [&str; 5] = ["run", "steps", "controllers", "clusters", "elbow"];

/// Columns under construction.
#[derive(Default)]
struct Cols(Vec<Column>);

fn list_series(name: &str, inner: DataType, rows: Vec<Series>) -> Result<Series> {
    let dtype = DataType::List(Box::new(inner));
    if rows.is_empty() {
        return Ok(Series::new_empty(name.into(), &dtype));
    }
    Ok(Series::new(name.into(), rows).cast(&dtype)?)
}

impl Cols {
    fn push(&mut self, s: Series) -> &mut Self {
        self.0.push(s.into());
        self
    }
    fn u64(&mut self, name: &str, v: impl IntoIterator<Item = u64>) -> &mut Self {
        self.push(Series::new(
            name.into(),
            v.into_iter().collect::<Vec<u64>>(),
        ))
    }
    fn opt_u64(&mut self, name: &str, v: impl IntoIterator<Item = Option<u64>>) -> &mut Self {
        self.push(Series::new(
            name.into(),
            v.into_iter().collect::<Vec<Option<u64>>>(),
        ))
    }
    fn i64(&mut self, name: &str, v: impl IntoIterator<Item = i64>) -> &mut Self {
        self.push(Series::new(
            name.into(),
            v.into_iter().collect::<Vec<i64>>(),
        ))
    }
    fn f64(&mut self, name: &str, v: impl IntoIterator<Item = f64>) -> &mut Self {
        self.push(Series::new(
            name.into(),
            v.into_iter().collect::<Vec<f64>>(),
        ))
    }
    fn opt_f64(&mut self, name: &str, v: impl IntoIterator<Item = Option<f64>>) -> &mut Self {
        self.push(Series::new(
            name.into(),
            v.into_iter().collect::<Vec<Option<f64>>>(),
        ))
    }
    fn bool(&mut self, name: &str, v: impl IntoIterator<Item = bool>) -> &mut Self {
        self.push(Series::new(
            name.into(),
            v.into_iter().collect::<Vec<bool>>(),
        ))
    }
    fn opt_bool(&mut self, name: &str, v: impl IntoIterator<Item = Option<bool>>) -> &mut Self {
        self.push(Series::new(
            name.into(),
            v.into_iter().collect::<Vec<Option<bool>>>(),
        ))
    }
    fn str(&mut self, name: &str, v: impl IntoIterator<Item = String>) -> &mut Self {
        self.push(Series::new(
            name.into(),
            v.into_iter().collect::<Vec<String>>(),
        ))
    }
    fn opt_str(&mut self, name: &str, v: impl IntoIterator<Item = Option<String>>) -> &mut Self {
        self.push(Series::new(
            name.into(),
            v.into_iter().collect::<Vec<Option<String>>>(),
        ))
    }
    fn list_f64(&mut self, name: &str, v: impl IntoIterator<Item = Vec<f64>>) -> Result<&mut Self> {
        let rows = v.into_iter().map(|r| Series::new("".into(), r)).collect();
        Ok(self.push(list_series(name, DataType::Float64, rows)?))
    }
    fn list_u64(&mut self, name: &str, v: impl IntoIterator<Item = Vec<u64>>) -> Result<&mut Self> {
        let rows = v.into_iter().map(|r| Series::new("".into(), r)).collect();
        Ok(self.push(list_series(name, DataType::UInt64, rows)?))
    }
    fn list_str(
        &mut self,
        name: &str,
        v: impl IntoIterator<Item = Vec<String>>,
    ) -> Result<&mut Self> {
        let rows = v.into_iter().map(|r| Series::new("".into(), r)).collect();
        Ok(self.push(list_series(name, DataType::String, rows)?))
    }
    fn frame(self) -> Result<DataFrame> {
        Ok(DataFrame::new_infer_height(self.0)?)
    }
}

/// Columns of a table read back, each error naming the file and the column.
pub struct Read<'a> {
    pub df: &'a DataFrame,
    pub file: &'a Path,
}

macro_rules! getter {
    ($name:ident, $opt:ident, $acc:ident, $t:ty) => {
        fn $opt(&self, col: &str) -> Result<Vec<Option<$t>>> {
            let s = self.column(col)?;
            let ca = s.$acc().map_err(|e| self.err(col, e))?;
            Ok(ca.iter().collect())
        }
        fn $name(&self, col: &str) -> Result<Vec<$t>> {
            self.$opt(col)?
                .into_iter()
                .enumerate()
                .map(|(i, v)| {
                    v.ok_or_else(|| {
                        anyhow!(
                            "{}: column '{col}' is empty in row {i}",
                            self.file.display()
                        )
                    })
                })
                .collect()
        }
    };
}

impl Read<'_> {
    fn one_u(&self, c: &str) -> Result<u64> {
        self.one(self.u64(c)?, c)
    }
    fn one_us(&self, c: &str) -> Result<usize> {
        Ok(self.one_u(c)? as usize)
    }
    fn one_f(&self, c: &str) -> Result<f64> {
        self.one(self.f64(c)?, c)
    }
    fn one_s(&self, c: &str) -> Result<String> {
        self.one(self.str(c)?, c)
    }
    fn one_ou(&self, c: &str) -> Result<Option<usize>> {
        Ok(self.one(self.opt_u64(c)?, c)?.map(|v| v as usize))
    }
    fn one_of(&self, c: &str) -> Result<Option<f64>> {
        self.one(self.opt_f64(c)?, c)
    }
    fn err(&self, col: &str, e: impl std::fmt::Display) -> anyhow::Error {
        anyhow!("{}: column '{col}': {e}", self.file.display())
    }
    fn column(&self, col: &str) -> Result<&Series> {
        Ok(self
            .df
            .column(col)
            .map_err(|_| anyhow!("{}: has no column '{col}'", self.file.display()))?
            .as_materialized_series())
    }
    getter!(u64, opt_u64, u64, u64);
    getter!(i64, opt_i64, i64, i64);
    getter!(f64, opt_f64, f64, f64);
    getter!(bool, opt_bool, bool, bool);
    fn usize(&self, col: &str) -> Result<Vec<usize>> {
        Ok(self.u64(col)?.into_iter().map(|v| v as usize).collect())
    }
    fn opt_str(&self, col: &str) -> Result<Vec<Option<String>>> {
        let ca = self.column(col)?.str().map_err(|e| self.err(col, e))?;
        Ok(ca.iter().map(|v| v.map(str::to_string)).collect())
    }
    fn str(&self, col: &str) -> Result<Vec<String>> {
        self.opt_str(col)?
            .into_iter()
            .enumerate()
            .map(|(i, v)| {
                v.ok_or_else(|| {
                    anyhow!(
                        "{}: column '{col}' is empty in row {i}",
                        self.file.display()
                    )
                })
            })
            .collect()
    }
    fn lists(&self, col: &str) -> Result<Vec<Series>> {
        let ca = self.column(col)?.list().map_err(|e| self.err(col, e))?;
        (0..ca.len())
            .map(|i| {
                ca.get_as_series(i).ok_or_else(|| {
                    anyhow!(
                        "{}: column '{col}' is empty in row {i}",
                        self.file.display()
                    )
                })
            })
            .collect()
    }
    fn list_f64(&self, col: &str) -> Result<Vec<Vec<f64>>> {
        self.lists(col)?
            .iter()
            .map(|s| {
                Ok(s.f64()
                    .map_err(|e| self.err(col, e))?
                    .iter()
                    .map(|v| v.unwrap_or(f64::NAN))
                    .collect())
            })
            .collect()
    }
    fn list_u64(&self, col: &str) -> Result<Vec<Vec<u64>>> {
        self.lists(col)?
            .iter()
            .map(|s| {
                Ok(s.u64()
                    .map_err(|e| self.err(col, e))?
                    .iter()
                    .map(|v| v.unwrap_or(0))
                    .collect())
            })
            .collect()
    }
    fn list_str(&self, col: &str) -> Result<Vec<Vec<String>>> {
        self.lists(col)?
            .iter()
            .map(|s| {
                Ok(s.str()
                    .map_err(|e| self.err(col, e))?
                    .iter()
                    .map(|v| v.unwrap_or("").to_string())
                    .collect())
            })
            .collect()
    }
    fn one<T>(&self, v: Vec<T>, col: &str) -> Result<T> {
        v.into_iter()
            .next()
            .ok_or_else(|| anyhow!("{}: column '{col}' has no row", self.file.display()))
    }
}

/// The run's row: everything but the per-step and per-controller tables.
pub fn run_frame(r: &RunRecord) -> Result<DataFrame> {
    let mut c = Cols::default();
    let s = &r.spec;
    let d = &r.derived;
    let m = &r.summary;
    let sc = r.score.as_ref();
    let t = &r.timings;
    c.str("run_id", [r.id.clone()])
        .u64("schema_version", [r.schema_version as u64])
        .str("funnel_version", [r.funnel_version.clone()])
        .i64("created_ms", [r.created_ms])
        .str("created", [utc_stamp(r.created_ms.div_euclid(1000))]);
    c.list_str("tags", [r.tags.clone()])?;
    c.str("log", [s.log.clone()])
        .str("log_hash", [s.log_hash.clone()])
        .str("job_key", [s.key()])
        .str("prior", [s.prior.clone()])
        .opt_str("saliency", [s.saliency.clone()])
        .opt_str("model", [s.model.clone()])
        .opt_str("saliency_method", [s.saliency_method.clone()])
        .u64("particles", [s.particles as u64])
        .u64("seed", [s.seed])
        .u64("tolerance", [s.tolerance as u64])
        .str("method", [s.method.clone()])
        .str("segmenter", [s.segmenter.clone()])
        .str("config_toml", [s.config_toml.clone()])
        .opt_u64("episode", [s.episode.map(|e| e as u64)])
        .opt_str("arm", [s.arm.clone()]);
    c.list_str("joints", [r.joints.clone()])?;
    c.list_f64("control_noise", [d.control_noise.clone()])?;
    c.bool("control_noise_derived", [d.control_noise_derived]);
    c.list_f64("goal_jitter", [d.goal_jitter.clone()])?;
    c.f64("gain_scale", [d.gain_scale])
        .f64("gain_lo", [d.gain_range.0])
        .f64("gain_hi", [d.gain_range.1])
        .f64("gain_jitter", [d.gain_jitter])
        .u64("horizon", [d.horizon as u64])
        .f64("sample_interval", [d.sample_interval])
        .u64("filter_every", [d.filter_every as u64]);
    c.u64("samples", [m.samples as u64])
        .u64("dof", [m.dof as u64])
        .f64("duration_s", [m.duration_s])
        .f64("n_eff_mean", [m.n_eff.mean])
        .f64("n_eff_max", [m.n_eff.max])
        .f64("n_eff_min", [m.n_eff.min])
        .f64("n_eff_iqr", [m.n_eff.iqr])
        .u64("switch_dips", [m.switch_dips as u64])
        .u64("controllers", [m.controllers as u64])
        .u64("k", [m.k as u64])
        .u64("trace_len", [m.trace_len as u64])
        .u64("program_size", [m.program_size as u64])
        .opt_f64("r_squared", [m.r_squared]);
    c.list_u64("trace", [r.trace.iter().map(|x| x.symbol as u64).collect()])?;
    c.list_u64(
        "trace_start",
        [r.trace.iter().map(|x| x.start as u64).collect()],
    )?;
    c.list_u64(
        "trace_start_ns",
        [r.trace.iter().map(|x| x.start_ns).collect()],
    )?;
    c.str("program_json", [serde_json::to_string(&r.program)?])
        .str("program_text", [r.program_text.clone()]);
    // The stage report whole, and its headline figure as a column of its own.
    let st = r.stages.as_ref();
    c.opt_str("stages_json", [st.map(serde_json::to_string).transpose()?])
        .opt_f64(
            "stage_controllers_per_move",
            [st.and_then(|s| s.controllers_per_move())],
        );
    let u = |f: fn(&Score) -> usize| [sc.map(|s| f(s) as u64)];
    c.opt_u64("true_boundaries", u(|s| s.true_boundaries))
        .opt_u64("found_boundaries", u(|s| s.found_boundaries))
        .opt_u64("matched", u(|s| s.matched))
        .opt_f64("precision", [sc.map(|s| s.precision)])
        .opt_f64("recall", [sc.map(|s| s.recall)])
        .opt_f64("f1", [sc.map(|s| s.f1)])
        .opt_u64("true_controllers", u(|s| s.true_controllers))
        .opt_u64("found_controllers", u(|s| s.found_controllers))
        .opt_u64("true_trace_len", u(|s| s.true_trace_len))
        .opt_u64("scored_trace_len", u(|s| s.trace_len))
        .opt_u64("edit_distance", u(|s| s.edit_distance))
        .opt_bool("exact", [sc.map(|s| s.program_matches)]);
    c.f64("load_s", [t.load_s])
        .f64("prior_s", [t.stages.prior_s])
        .f64("filter_s", [t.stages.filter_s])
        .f64("symbols_s", [t.stages.symbols_s])
        .f64("induce_s", [t.stages.induce_s])
        .f64("score_s", [t.stages.score_s])
        .f64("runtime_s", [r.runtime_s()]);
    c.list_str("warnings", [r.warnings.clone()])?;
    c.list_str("notes", [r.notes.clone()])?;
    let e = r.execution.as_ref();
    c.opt_str("exec_method", [e.map(|e| e.method.clone())])
        .opt_str("exec_source_run", [e.map(|e| e.source_run.clone())])
        .opt_u64("exec_scene_seed", [e.and_then(|e| e.scene_seed)])
        .opt_bool("exec_success", [e.map(|e| e.success)]);
    c.list_u64(
        "exec_intended",
        [e.map_or(vec![], |e| e.intended.iter().map(|&x| x as u64).collect())],
    )?;
    c.list_u64(
        "exec_visited",
        [e.map_or(vec![], |e| e.visited.iter().map(|&x| x as u64).collect())],
    )?;
    c.list_f64(
        "exec_reach_errors_m",
        [e.map_or(vec![], |e| e.reach_errors_m.clone())],
    )?;
    c.frame()
}

pub fn steps_frame(r: &RunRecord) -> Result<DataFrame> {
    let mut c = Cols::default();
    let s = &r.steps;
    c.str("run_id", s.iter().map(|_| r.id.clone()))
        .u64("sample", s.iter().map(|x| x.sample as u64))
        .u64("stamp_ns", s.iter().map(|x| x.stamp_ns))
        .f64("n_eff", s.iter().map(|x| x.n_eff))
        .f64("log_likelihood", s.iter().map(|x| x.log_likelihood));
    c.list_f64("map_goal", s.iter().map(|x| x.map_goal.clone()))?;
    c.f64("map_gain", s.iter().map(|x| x.map_gain))
        .u64("switched", s.iter().map(|x| x.switched as u64));
    c.frame()
}

pub fn controllers_frame(r: &RunRecord) -> Result<DataFrame> {
    let mut c = Cols::default();
    let s = &r.controllers;
    c.str("run_id", s.iter().map(|_| r.id.clone()))
        .u64("index", s.iter().map(|x| x.index as u64))
        .opt_u64("start", s.iter().map(|x| x.start.map(|v| v as u64)))
        .u64("peak", s.iter().map(|x| x.peak as u64))
        .u64("peak_stamp_ns", s.iter().map(|x| x.peak_stamp_ns));
    c.list_f64("goal", s.iter().map(|x| x.goal.clone()))?;
    c.f64("gain", s.iter().map(|x| x.gain))
        .u64("cluster", s.iter().map(|x| x.cluster as u64));
    c.frame()
}

pub fn clusters_frame(r: &RunRecord) -> Result<DataFrame> {
    let mut c = Cols::default();
    let s = &r.clusters;
    c.str("run_id", s.iter().map(|_| r.id.clone()))
        .u64("cluster", s.iter().map(|x| x.cluster as u64));
    c.list_f64("goal", s.iter().map(|x| x.goal.clone()))?;
    c.f64("gain", s.iter().map(|x| x.gain))
        .u64("size", s.iter().map(|x| x.size as u64));
    c.frame()
}

pub fn elbow_frame(r: &RunRecord) -> Result<DataFrame> {
    let mut c = Cols::default();
    let s = &r.elbow;
    c.str("run_id", s.iter().map(|_| r.id.clone()))
        .u64("k", s.iter().map(|x| x.k as u64))
        .str("measure", s.iter().map(|x| x.measure.clone()))
        .opt_f64("value", s.iter().map(|x| x.value));
    c.frame()
}

pub fn frame_of(table: &str, r: &RunRecord) -> Result<DataFrame> {
    match table {
        "run" => run_frame(r),
        "steps" => steps_frame(r),
        "controllers" => controllers_frame(r),
        "clusters" => clusters_frame(r),
        "elbow" => elbow_frame(r),
        other => bail!("no table '{other}' (tables: {})", TABLES.join(", ")),
    }
}

/// The schema version a run table says it was written with.
pub fn schema_of(df: &DataFrame, file: &Path) -> Result<u64> {
    let r = Read { df, file };
    r.one(r.u64("schema_version")?, "schema_version")
}

/// The record of a run row, with empty step, controller, cluster and elbow tables.
pub fn record_from_run(df: &DataFrame, file: &Path) -> Result<RunRecord> {
    let r = Read { df, file };
    if df.height() != 1 {
        bail!(
            "{}: a run table holds one row, this one {}",
            file.display(),
            df.height()
        );
    }
    let spec = spec_from(&r)?;
    let derived = derived_from(&r)?;
    let summary = summary_from(&r)?;
    let symbols = r.one(r.list_u64("trace")?, "trace")?;
    let starts = r.one(r.list_u64("trace_start")?, "trace_start")?;
    let starts_ns = r.one(r.list_u64("trace_start_ns")?, "trace_start_ns")?;
    if starts.len() != symbols.len() || starts_ns.len() != symbols.len() {
        bail!(
            "{}: trace, trace_start and trace_start_ns differ in length",
            file.display()
        );
    }
    let trace = (0..symbols.len())
        .map(|i| TraceRow {
            position: i,
            symbol: symbols[i] as usize,
            start: starts[i] as usize,
            start_ns: starts_ns[i],
        })
        .collect();
    let program = serde_json::from_str(&r.one_s("program_json")?)
        .with_context(|| format!("{}: column 'program_json'", file.display()))?;
    // Tables saved before stage reports were kept have no such column.
    let stages = match r.df.column("stages_json") {
        Err(_) => None,
        Ok(_) => match r.one(r.opt_str("stages_json")?, "stages_json")? {
            None => None,
            Some(text) => Some(
                serde_json::from_str(&text)
                    .with_context(|| format!("{}: column 'stages_json'", file.display()))?,
            ),
        },
    };
    let score = score_from(&r, spec.tolerance)?;
    Ok(RunRecord {
        schema_version: r.one_u("schema_version")? as u32,
        funnel_version: r.one_s("funnel_version")?,
        id: r.one_s("run_id")?,
        created_ms: r.one(r.i64("created_ms")?, "created_ms")?,
        tags: r.one(r.list_str("tags")?, "tags")?,
        spec,
        joints: r.one(r.list_str("joints")?, "joints")?,
        derived,
        summary,
        steps: Vec::new(),
        controllers: Vec::new(),
        clusters: Vec::new(),
        elbow: Vec::new(),
        trace,
        program,
        program_text: r.one_s("program_text")?,
        score,
        stages,
        timings: RunTimings {
            load_s: r.one_f("load_s")?,
            stages: Timings {
                prior_s: r.one_f("prior_s")?,
                filter_s: r.one_f("filter_s")?,
                symbols_s: r.one_f("symbols_s")?,
                induce_s: r.one_f("induce_s")?,
                score_s: r.one_f("score_s")?,
            },
        },
        warnings: r.one(r.list_str("warnings")?, "warnings")?,
        notes: r.one(r.list_str("notes")?, "notes")?,
        execution: execution_from(&r)?,
    })
}

fn spec_from(r: &Read) -> Result<RunSpec> {
    Ok(RunSpec {
        log: r.one_s("log")?,
        log_hash: r.one_s("log_hash")?,
        prior: r.one_s("prior")?,
        saliency: r.one(r.opt_str("saliency")?, "saliency")?,
        model: r.one(r.opt_str("model")?, "model")?,
        // Tables saved before maps could be made another way have no such column.
        saliency_method: match r.df.column("saliency_method") {
            Err(_) => None,
            Ok(_) => r.one(r.opt_str("saliency_method")?, "saliency_method")?,
        },
        particles: r.one_us("particles")?,
        seed: r.one_u("seed")?,
        tolerance: r.one_us("tolerance")?,
        method: r.one_s("method")?,
        segmenter: r.one_s("segmenter")?,
        config_toml: r.one_s("config_toml")?,
        // Tables saved before datasets were read have no such column.
        episode: match r.df.column("episode") {
            Err(_) => None,
            Ok(_) => r.one_ou("episode")?,
        },
        // Nor before arms were explained apart.
        arm: match r.df.column("arm") {
            Err(_) => None,
            Ok(_) => r.one(r.opt_str("arm")?, "arm")?,
        },
    })
}

fn derived_from(r: &Read) -> Result<DerivedScales> {
    Ok(DerivedScales {
        control_noise: r.one(r.list_f64("control_noise")?, "control_noise")?,
        control_noise_derived: r.one(r.bool("control_noise_derived")?, "control_noise_derived")?,
        goal_jitter: r.one(r.list_f64("goal_jitter")?, "goal_jitter")?,
        gain_scale: r.one_f("gain_scale")?,
        gain_range: (r.one_f("gain_lo")?, r.one_f("gain_hi")?),
        gain_jitter: r.one_f("gain_jitter")?,
        horizon: r.one_us("horizon")?,
        sample_interval: r.one_f("sample_interval")?,
        // Tables saved before the filter could thin a log filtered every sample.
        filter_every: match r.df.column("filter_every") {
            Err(_) => 1,
            Ok(_) => r.one_us("filter_every")?,
        },
    })
}

fn summary_from(r: &Read) -> Result<RunSummary> {
    Ok(RunSummary {
        samples: r.one_us("samples")?,
        dof: r.one_us("dof")?,
        duration_s: r.one_f("duration_s")?,
        n_eff: NeffStats {
            mean: r.one_f("n_eff_mean")?,
            max: r.one_f("n_eff_max")?,
            min: r.one_f("n_eff_min")?,
            iqr: r.one_f("n_eff_iqr")?,
        },
        switch_dips: r.one_us("switch_dips")?,
        controllers: r.one_us("controllers")?,
        k: r.one_us("k")?,
        trace_len: r.one_us("trace_len")?,
        program_size: r.one_us("program_size")?,
        r_squared: r.one_of("r_squared")?,
    })
}

fn score_from(r: &Read, tolerance: usize) -> Result<Option<Score>> {
    Ok(match r.one_of("f1")? {
        None => None,
        Some(f1) => Some(Score {
            tolerance,
            true_boundaries: r.one_ou("true_boundaries")?.unwrap_or(0),
            found_boundaries: r.one_ou("found_boundaries")?.unwrap_or(0),
            matched: r.one_ou("matched")?.unwrap_or(0),
            precision: r.one_of("precision")?.unwrap_or(f64::NAN),
            recall: r.one_of("recall")?.unwrap_or(f64::NAN),
            f1,
            true_controllers: r.one_ou("true_controllers")?.unwrap_or(0),
            found_controllers: r.one_ou("found_controllers")?.unwrap_or(0),
            true_trace_len: r.one_ou("true_trace_len")?.unwrap_or(0),
            trace_len: r.one_ou("scored_trace_len")?.unwrap_or(0),
            edit_distance: r.one_ou("edit_distance")?.unwrap_or(0),
            program_matches: r.one(r.opt_bool("exact")?, "exact")?.unwrap_or(false),
        }),
    })
}

fn execution_from(r: &Read) -> Result<Option<crate::pipeline::record::ExecutionOutcome>> {
    Ok(match r.one(r.opt_str("exec_method")?, "exec_method")? {
        None => None,
        Some(method) => Some(crate::pipeline::record::ExecutionOutcome {
            method,
            source_run: r
                .one(r.opt_str("exec_source_run")?, "exec_source_run")?
                .unwrap_or_default(),
            scene_seed: r.one(r.opt_u64("exec_scene_seed")?, "exec_scene_seed")?,
            intended: r
                .one(r.list_u64("exec_intended")?, "exec_intended")?
                .into_iter()
                .map(|x| x as usize)
                .collect(),
            visited: r
                .one(r.list_u64("exec_visited")?, "exec_visited")?
                .into_iter()
                .map(|x| x as usize)
                .collect(),
            success: r
                .one(r.opt_bool("exec_success")?, "exec_success")?
                .unwrap_or(false),
            // Sessions saved before reach errors were kept have no such column.
            reach_errors_m: if r.df.column("exec_reach_errors_m").is_ok() {
                r.one(r.list_f64("exec_reach_errors_m")?, "exec_reach_errors_m")?
            } else {
                vec![]
            },
        }),
    })
}

pub fn steps_from(df: &DataFrame, file: &Path) -> Result<Vec<StepRow>> {
    let r = Read { df, file };
    let (sample, stamp, n_eff, ll, goal, gain, sw) = (
        r.usize("sample")?,
        r.u64("stamp_ns")?,
        r.f64("n_eff")?,
        r.f64("log_likelihood")?,
        r.list_f64("map_goal")?,
        r.f64("map_gain")?,
        r.usize("switched")?,
    );
    Ok((0..sample.len())
        .map(|i| StepRow {
            sample: sample[i],
            stamp_ns: stamp[i],
            n_eff: n_eff[i],
            log_likelihood: ll[i],
            map_goal: goal[i].clone(),
            map_gain: gain[i],
            switched: sw[i],
        })
        .collect())
}

pub fn controllers_from(df: &DataFrame, file: &Path) -> Result<Vec<ControllerRow>> {
    let r = Read { df, file };
    let (index, start, peak, stamp, goal, gain, cluster) = (
        r.usize("index")?,
        r.opt_u64("start")?,
        r.usize("peak")?,
        r.u64("peak_stamp_ns")?,
        r.list_f64("goal")?,
        r.f64("gain")?,
        r.usize("cluster")?,
    );
    Ok((0..index.len())
        .map(|i| ControllerRow {
            index: index[i],
            start: start[i].map(|v| v as usize),
            peak: peak[i],
            peak_stamp_ns: stamp[i],
            goal: goal[i].clone(),
            gain: gain[i],
            cluster: cluster[i],
        })
        .collect())
}

pub fn clusters_from(df: &DataFrame, file: &Path) -> Result<Vec<ClusterRow>> {
    let r = Read { df, file };
    let (cluster, goal, gain, size) = (
        r.usize("cluster")?,
        r.list_f64("goal")?,
        r.f64("gain")?,
        r.usize("size")?,
    );
    Ok((0..cluster.len())
        .map(|i| ClusterRow {
            cluster: cluster[i],
            goal: goal[i].clone(),
            gain: gain[i],
            size: size[i],
        })
        .collect())
}

pub fn elbow_from(df: &DataFrame, file: &Path) -> Result<Vec<ElbowRow>> {
    let r = Read { df, file };
    let (k, measure, value) = (r.usize("k")?, r.str("measure")?, r.opt_f64("value")?);
    Ok((0..k.len())
        .map(|i| ElbowRow {
            k: k[i],
            measure: measure[i].clone(),
            value: value[i],
        })
        .collect())
}
