//! What a run gives: N_eff's summary, the stages' timings, the result itself, and the
//! warnings a user must see when the model does not explain the log.

use crate::inference::{DerivedScales, StepReport};
use crate::program::Program;
use crate::scoring::{quantile, Score};
use crate::symbols::Symbols;

/// Summary statistics of N_eff over a run (the paper's Table I).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NeffStats {
    pub mean: f64,
    pub max: f64,
    pub min: f64,
    pub iqr: f64,
}

impl NeffStats {
    pub fn of(reports: &[StepReport]) -> Self {
        let mut v: Vec<f64> = reports.iter().map(|r| r.n_eff).collect();
        v.sort_by(|a, b| a.total_cmp(b));
        let q = |f: f64| quantile(&v, f);
        NeffStats {
            // No steps (change-point segmentation): no N_eff, not a mean of zero.
            mean: if v.is_empty() {
                f64::NAN
            } else {
                v.iter().sum::<f64>() / v.len() as f64
            },
            max: v.last().copied().unwrap_or(f64::NAN),
            min: v.first().copied().unwrap_or(f64::NAN),
            iqr: q(0.75) - q(0.25),
        }
    }
}

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Timings {
    /// Building the prior (for attribution, its saliency maps). Runs that share a prepared
    /// prior (a sweep's seeds) each record the time it took once.
    pub prior_s: f64,
    pub filter_s: f64,
    pub symbols_s: f64,
    pub induce_s: f64,
    pub score_s: f64,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct RunResult {
    pub prior: String,
    pub seed: u64,
    pub samples: usize,
    pub particles: usize,
    pub derived: DerivedScales,
    pub n_eff: NeffStats,
    pub symbols: Symbols,
    pub program: Program,
    pub score: Option<Score>,
    pub timings: Timings,
    /// What the user should know about how well the model fits the log.
    pub warnings: Vec<String>,
    #[serde(skip)]
    pub reports: Vec<StepReport>,
}

/// What the user must be told when the model does not explain the log.
pub(super) fn fit_warnings(
    reports: &[StepReport],
    unweighable: &[usize],
    symbols: &Symbols,
    particles: usize,
) -> Vec<String> {
    let mut w = Vec::new();
    let n = reports.len().max(1);
    if !unweighable.is_empty() {
        w.push(format!(
            "{} step(s) could not be weighed: no controller gives the observed velocity a finite likelihood (first at sample {}); check those samples' values",
            unweighable.len(),
            unweighable[0]
        ));
    }
    // A cloud with the weight of one or two particles has lost track of the controller.
    let collapsed = reports.iter().filter(|r| r.n_eff < 2.0).count();
    if collapsed * 2 > n {
        w.push(format!(
            "the switching-controller model explains this log poorly: N_eff fell below 2 (of N = {particles}) in {:.0}% of steps. \
             Is the motion goal-directed (reach, pause, reach again)? Check that the modelled joints are the arm's (load options `chain` and `topics`), \
             or raise the setting control_noise_scale (e.g. to 10) if the velocities are noisier than their second differences suggest",
            100.0 * collapsed as f64 / n as f64
        ));
    }
    // The motion reading says itself that the moves are not proportional control.
    if let Some(seg) = symbols
        .segmentation
        .as_ref()
        .filter(|_| symbols.segment_ends.is_empty())
    {
        if seg.r_squared < 0.5 {
            w.push(format!(
                "proportional controllers explain only {:.0}% of the velocity's variance: the program below describes this log loosely",
                100.0 * seg.r_squared
            ));
        }
    }
    w.extend(symbols.warnings.iter().cloned());
    if symbols.trace.is_empty() {
        w.push("no controller was found, so the program is empty: the log may be too short or hold no motion".into());
    }
    w
}
