//! What a stepper hands a viewer: a snapshot of the run at a step (plain data it can
//! own), the rows of history since the last one, and the symbols and program read so far.

use crate::program::{self, ListingLine, Program};
use crate::scoring::Score;
use crate::symbols::Symbols;
use std::sync::Arc;

/// The symbols and program read on samples `[0, upto)`.
#[derive(Debug, Clone)]
pub struct SymbolsSoFar {
    pub upto: usize,
    /// Read on the whole log after its last step: the run's result.
    pub is_final: bool,
    pub symbols: Symbols,
    pub program: Program,
    pub listing: Vec<ListingLine>,
    /// Against ground truth, once final.
    pub score: Option<Score>,
}

impl SymbolsSoFar {
    /// The trace position in force at sample `t`.
    pub fn position_at(&self, t: usize) -> Option<usize> {
        if self.symbols.trace.is_empty() || t >= self.upto && !self.is_final {
            return None;
        }
        Some(self.symbols.boundaries.partition_point(|&b| b <= t))
    }
}

/// One of the heaviest particles' goals (joint angles) and its weight.
#[derive(Debug, Clone, PartialEq)]
pub struct WeightedGoal {
    pub goal: Vec<f64>,
    pub weight: f64,
}

/// The per-step history a viewer has not seen yet: rows from step `from` on replace
/// whatever it holds from there (a seek back starts them earlier).
#[derive(Debug, Clone, Default)]
pub struct HistoryRows {
    pub from: usize,
    /// N_eff, MAP goal (row-major, `rows x dof`), MAP gain.
    pub n_eff: Vec<f64>,
    pub map_goal: Vec<f64>,
    pub map_gain: Vec<f64>,
}

/// The whole per-step history, as a viewer keeps it from [`HistoryRows`].
#[derive(Debug, Clone, Default)]
pub struct History {
    pub n_eff: Vec<f64>,
    pub map_goal: Vec<f64>,
    pub map_gain: Vec<f64>,
}

impl History {
    /// Take in the rows of a new snapshot.
    pub fn apply(&mut self, rows: &HistoryRows, dof: usize) {
        let from = rows.from.min(self.n_eff.len());
        self.n_eff.truncate(from);
        self.map_gain.truncate(from);
        self.map_goal.truncate(from * dof);
        self.n_eff.extend_from_slice(&rows.n_eff);
        self.map_gain.extend_from_slice(&rows.map_gain);
        self.map_goal.extend_from_slice(&rows.map_goal);
    }
}

/// Plain data for a viewer: the run up to step `t`. The step history comes as the rows
/// this stepper has not handed out before ([`History::apply`] keeps the whole of it);
/// overlays on the camera image are the viewer's to compute.
#[derive(Debug, Clone)]
pub struct Snapshot {
    /// Steps run (the next step to run).
    pub t: usize,
    pub len: usize,
    pub prior: &'static str,
    pub particles: usize,
    pub seed: u64,
    pub joints: Vec<String>,
    /// Seconds since the first sample, per sample of the log.
    pub times: Arc<Vec<f64>>,
    /// Joint positions of the whole log, row-major.
    pub positions: Arc<Vec<f64>>,
    pub rows: HistoryRows,
    /// The filter's candidate-switch threshold on N_eff.
    pub threshold: f64,
    pub so_far: Option<Arc<SymbolsSoFar>>,
    /// The heaviest particles of the last step, heaviest first.
    pub heaviest: Vec<WeightedGoal>,
    pub done: bool,
    /// Camera frames in the log (none: the workbench gives the camera's space to plots).
    pub frames: usize,
    /// A two-armed robot's arms: each side's name and joint columns (empty for one arm).
    pub arms: ArmColumns,
}

/// A two-armed robot's arms: each side's name and its joint columns.
pub type ArmColumns = Arc<Vec<(String, Vec<usize>)>>;

impl Snapshot {
    pub fn dof(&self) -> usize {
        self.joints.len()
    }
}

/// The program of symbols read on the recording's first `upto` samples, not the final
/// reading: no score.
pub(super) fn so_far_of(symbols: Symbols, upto: usize) -> SymbolsSoFar {
    let program = program::induce(&symbols.trace);
    SymbolsSoFar {
        upto,
        is_final: false,
        listing: program::listing(&program),
        symbols,
        program,
        score: None,
    }
}
