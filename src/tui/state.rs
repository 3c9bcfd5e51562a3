//! Everything the workbench shows, in one struct: the panes render it and nothing else.

use super::view::ShownRun;
use crate::pipeline::stepper::RunInputs;

/// One run on screen (A, or B in A/B mode).
pub struct Side {
    pub inputs: RunInputs,
    pub snap: Option<ShownRun>,
    /// What the run is busy with when it cannot step yet (preparing the prior).
    pub busy: Option<String>,
    pub error: Option<String>,
    /// A command is with the worker and its snapshot has not come back.
    pub in_flight: bool,
    /// Where a recording being followed stands (`None`: not following).
    pub live: Option<String>,
}

impl Side {
    pub fn new(inputs: RunInputs) -> Self {
        Side {
            inputs,
            snap: None,
            busy: Some("starting".into()),
            error: None,
            in_flight: false,
            live: None,
        }
    }
    pub fn label(&self) -> String {
        format!(
            "{} N={} seed {}",
            self.inputs.prior.name(),
            self.inputs.config.particles,
            self.inputs.seed
        )
    }
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PromptKind {
    Time,
    Settings,
    ExportTrace,
    ExportProgram,
    Filter,
}

impl PromptKind {
    pub fn label(&self) -> &'static str {
        match self {
            PromptKind::Time => "jump to time (s): ",
            PromptKind::Settings => {
                "rerun with (prior=, seed=, N=, KEY=VALUE; a: or b: first for one side): "
            }
            PromptKind::ExportTrace => "export trace to (.csv, .json, .py, .parquet, .mcap): ",
            PromptKind::ExportProgram => "export program to (.py or .json): ",
            PromptKind::Filter => "filter runs (text in log, prior or tags): ",
        }
    }
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Mode {
    Main,
    Help,
    Compare,
    Dataset,
}

/// A LeRobot dataset's episodes read together (`D`), as `funnel dataset` reads them.
#[derive(Debug, Default)]
pub struct DatasetView {
    pub loading: bool,
    /// The episodes, furthest from the task's program first.
    pub rows: Vec<crate::pipeline::dataset::EpisodeRow>,
    /// The task's program, and how many of the explained episodes share it exactly.
    pub task: String,
    pub shared: (usize, usize),
    pub error: Option<String>,
    pub selected: usize,
}

/// One stored run in the compare view.
#[derive(Debug, Clone)]
pub struct CompareRow {
    pub id: String,
    pub prior: String,
    pub particles: usize,
    pub seed: u64,
    pub n_eff_mean: f64,
    pub k: usize,
    pub f1: Option<f64>,
    pub runtime_s: f64,
    pub tags: String,
    pub log: String,
}

pub const COMPARE_COLUMNS: [&str; 10] = [
    "run", "prior", "N", "seed", "N_eff", "K", "F1", "time s", "tags", "log",
];

#[derive(Debug, Default)]
pub struct CompareView {
    pub rows: Vec<CompareRow>,
    pub problems: Vec<String>,
    pub loading: bool,
    pub sort: usize,
    pub descending: bool,
    pub filter: String,
    pub selected: usize,
}

impl CompareView {
    /// The rows the filter keeps, sorted.
    pub fn visible(&self) -> Vec<&CompareRow> {
        let f = self.filter.to_lowercase();
        let mut rows: Vec<&CompareRow> = self
            .rows
            .iter()
            .filter(|r| {
                f.is_empty()
                    || r.log.to_lowercase().contains(&f)
                    || r.prior.contains(&f)
                    || r.tags.to_lowercase().contains(&f)
                    || r.id.contains(&f)
            })
            .collect();
        let key = self.sort;
        rows.sort_by(|a, b| {
            let o = match key {
                1 => a.prior.cmp(&b.prior),
                2 => a.particles.cmp(&b.particles),
                3 => a.seed.cmp(&b.seed),
                4 => a.n_eff_mean.total_cmp(&b.n_eff_mean),
                5 => a.k.cmp(&b.k),
                6 => a.f1.unwrap_or(-1.0).total_cmp(&b.f1.unwrap_or(-1.0)),
                7 => a.runtime_s.total_cmp(&b.runtime_s),
                8 => a.tags.cmp(&b.tags),
                9 => a.log.cmp(&b.log),
                _ => a.id.cmp(&b.id),
            };
            if self.descending {
                o.reverse()
            } else {
                o
            }
        });
        rows
    }
}

pub struct State {
    pub log_name: String,
    pub a: Side,
    pub b: Option<Side>,
    /// The joint in the joint plot.
    pub joint: usize,
    /// The camera in view (0: the one modelled), of `1 + demo.other_cameras.len()`.
    pub camera: usize,
    pub playing: bool,
    /// Steps per second while playing.
    pub speed: f64,
    pub mode: Mode,
    pub prompt: Option<(PromptKind, String)>,
    pub message: Option<String>,
    pub mouse: bool,
    pub compare: CompareView,
    pub dataset: DatasetView,
    pub store: std::path::PathBuf,
    /// The segment strip: shown, and the baseline's segmentation once computed
    /// (name, (first sample, label) per segment).
    pub strip: bool,
    pub baseline: Option<(String, Vec<(usize, usize)>)>,
    /// The two arms' pane in place of the program: shown, and each arm's run once the
    /// engine has explained it (or why it could not).
    pub arms_shown: bool,
    pub arms: Option<Result<crate::pipeline::arms::TwoArms, String>>,
    /// A terminal image protocol for camera frames, when the terminal offers one.
    pub graphics: Option<super::graphics::Graphics>,
    /// When the log is an execution of a program (`funnel execute --out`): how it went.
    pub execution: Option<String>,
    /// Why the camera pane draws no goals, when the robot has no description.
    pub camera_note: Option<String>,
    /// A rerun (`:` settings) has not been saved since; `q` then asks once.
    pub unsaved_rerun: bool,
    pub quit_armed: bool,
}

pub const SPEEDS: [f64; 8] = [10.0, 30.0, 100.0, 300.0, 1000.0, 3000.0, 10000.0, 30000.0];

impl State {
    pub fn new(log_name: String, a: RunInputs, store: std::path::PathBuf, mouse: bool) -> Self {
        State {
            log_name,
            a: Side::new(a),
            b: None,
            joint: 0,
            camera: 0,
            playing: false,
            speed: 300.0,
            mode: Mode::Main,
            prompt: None,
            message: None,
            mouse,
            compare: CompareView::default(),
            dataset: DatasetView::default(),
            store,
            strip: false,
            baseline: None,
            arms_shown: false,
            arms: None,
            graphics: None,
            execution: None,
            camera_note: None,
            unsaved_rerun: false,
            quit_armed: false,
        }
    }

    pub fn sides(&self) -> impl Iterator<Item = &Side> {
        std::iter::once(&self.a).chain(self.b.as_ref())
    }

    /// The step in view (the A side's).
    pub fn t(&self) -> usize {
        self.a.snap.as_ref().map_or(0, |s| s.t)
    }

    pub fn steps_total(&self) -> usize {
        self.a.snap.as_ref().map_or(0, |s| s.len)
    }
}
