//! A mixture of linear-Gaussian models with the number of models chosen by BIC: the kind
//! of dynamical primitives guided policy search fits. Three forms: the paper's, a
//! conditional Gaussian mixture over (θ(t−1), u(t−1), θ(t)) ("cgmm", see
//! [`super::cgmm`]); and two mixtures of regressions fitted by hard EM,
//! θ(t) = A_j θ(t−1) + B_j u(t−1) + c_j ("next-state") and u(t) = A_j θ(t) + b_j
//! ("velocity", affine controllers without the shared-goal structure), each model with
//! its own noise variance per joint.

pub use super::fit::{by_first_appearance, Form, LgsFit};
use crate::log::Demo;
use anyhow::{bail, Result};
use nalgebra::{DMatrix, DVector};

/// Inputs and outputs of the regressions: next-state (`true`) or velocity form.
fn design(demo: &Demo, next_state: bool) -> (Vec<DVector<f64>>, Vec<DVector<f64>>, usize) {
    let d = demo.dof();
    match next_state {
        true => {
            let xs = (1..demo.len())
                .map(|t| {
                    let mut v: Vec<f64> = demo.position(t - 1).to_vec();
                    v.extend_from_slice(demo.velocity(t - 1));
                    v.push(1.0);
                    DVector::from_vec(v)
                })
                .collect();
            let ys = (1..demo.len())
                .map(|t| DVector::from_column_slice(demo.position(t)))
                .collect();
            (xs, ys, 1)
        }
        false => {
            let xs = (0..demo.len())
                .map(|t| {
                    let mut v: Vec<f64> = demo.position(t).to_vec();
                    v.push(1.0);
                    DVector::from_vec(v)
                })
                .collect();
            let ys = (0..demo.len())
                .map(|t| DVector::from_column_slice(demo.velocity(t)))
                .collect();
            let _ = d;
            (xs, ys, 0)
        }
    }
}

struct Component {
    w: DMatrix<f64>,
    var: Vec<f64>,
    log_weight: f64,
}

fn fit_component(
    xs: &[DVector<f64>],
    ys: &[DVector<f64>],
    members: &[usize],
    n_total: usize,
    floor: &[f64],
) -> Component {
    let (p, d) = (xs[0].len(), ys[0].len());
    let mut xtx = DMatrix::<f64>::zeros(p, p);
    let mut xty = DMatrix::<f64>::zeros(p, d);
    for &i in members {
        xtx += &xs[i] * xs[i].transpose();
        xty += &xs[i] * ys[i].transpose();
    }
    for j in 0..p {
        xtx[(j, j)] += 1e-9 * (1.0 + xtx[(j, j)]);
    }
    let w = xtx
        .lu()
        .solve(&xty)
        .unwrap_or_else(|| DMatrix::zeros(p, d))
        .transpose();
    let mut var = vec![0.0; d];
    for &i in members {
        let r = &ys[i] - &w * &xs[i];
        for j in 0..d {
            var[j] += r[j] * r[j];
        }
    }
    let m = members.len().max(1) as f64;
    let var = var
        .iter()
        .zip(floor)
        .map(|(v, f)| (v / m).max(*f))
        .collect();
    Component {
        w,
        var,
        log_weight: (m / n_total as f64).ln(),
    }
}

fn log_lik(c: &Component, x: &DVector<f64>, y: &DVector<f64>) -> f64 {
    let r = y - &c.w * x;
    c.log_weight
        - 0.5
            * (0..y.len())
                .map(|j| r[j] * r[j] / c.var[j] + (2.0 * std::f64::consts::PI * c.var[j]).ln())
                .sum::<f64>()
}

/// Fit K = 1..=max_k models and keep the K of lowest BIC (the cgmm form with
/// [`super::cgmm::CgmmParams`]' defaults otherwise).
pub fn fit(demo: &Demo, form: Form, max_k: usize) -> Result<LgsFit> {
    if form == Form::Cgmm {
        let params = super::cgmm::CgmmParams {
            max_k,
            ..Default::default()
        };
        return Ok(super::cgmm::fit(demo, &params)?.0);
    }
    if demo.len() < 10 {
        bail!(
            "the demonstration has {} samples; the linear-Gaussian baseline needs at least 10",
            demo.len()
        );
    }
    let (xs, ys, first) = design(demo, form == Form::NextState);
    let n = xs.len();
    let (p, d) = (xs[0].len(), ys[0].len());
    // A variance floor relative to each output's spread keeps a model that fits a few
    // samples exactly from an infinite likelihood.
    let floor: Vec<f64> = (0..d)
        .map(|j| {
            let mean = ys.iter().map(|y| y[j]).sum::<f64>() / n as f64;
            (ys.iter().map(|y| (y[j] - mean).powi(2)).sum::<f64>() / n as f64 * 1e-8).max(1e-18)
        })
        .collect();
    let mut best: Option<(f64, Vec<usize>)> = None;
    let mut bic = Vec::new();
    for k in 1..=max_k.min(n / (p + 1)).max(1) {
        // Start from k equal stretches of time, then alternate fits and assignments.
        let mut labels: Vec<usize> = (0..n).map(|i| i * k / n).collect();
        let mut comps = Vec::new();
        for _ in 0..30 {
            comps = (0..k)
                .map(|c| {
                    let members: Vec<usize> = (0..n).filter(|&i| labels[i] == c).collect();
                    fit_component(&xs, &ys, &members, n, &floor)
                })
                .collect();
            let next: Vec<usize> = (0..n)
                .map(|i| {
                    (0..k)
                        .max_by(|&a, &b| {
                            log_lik(&comps[a], &xs[i], &ys[i])
                                .total_cmp(&log_lik(&comps[b], &xs[i], &ys[i]))
                        })
                        .unwrap()
                })
                .collect();
            if next == labels {
                break;
            }
            labels = next;
        }
        let ll: f64 = (0..n)
            .map(|i| log_lik(&comps[labels[i]], &xs[i], &ys[i]))
            .sum();
        let params = k * (d * p + d) + (k - 1);
        let b = -2.0 * ll + params as f64 * ((n * d) as f64).ln();
        bic.push(b);
        if best.as_ref().is_none_or(|(bb, _)| b < *bb) {
            best = Some((b, labels));
        }
    }
    let (_, raw) = best.expect("K = 1 was fitted");
    let (labels, order, boundaries) = by_first_appearance(&raw, first);
    Ok(LgsFit {
        form,
        k: order.len(),
        bic,
        labels,
        first,
        boundaries,
        note: None,
    })
}

/// A fit scored as Funnel's runs are: each run of one model is a symbol.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LgsReport {
    pub fit: LgsFit,
    /// The chosen mixture's components as linear models (cgmm form).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub models: Vec<super::cgmm::LinearModel>,
    pub score: Option<crate::scoring::Score>,
    #[serde(skip)]
    pub samples: usize,
}

/// Fit and score against the demo's ground truth, when it has one. `cgmm` sets the
/// conditional mixture's fit (its `max_k` is `max_k`).
pub fn evaluate(
    demo: &Demo,
    form: Form,
    max_k: usize,
    cgmm: &super::cgmm::CgmmParams,
    tolerance: usize,
) -> Result<LgsReport> {
    if max_k == 0 {
        bail!("the linear-Gaussian baseline needs at least one model to try (max_k = 0)");
    }
    let (fit, models) = if form == Form::Cgmm {
        let params = super::cgmm::CgmmParams {
            max_k,
            ..cgmm.clone()
        };
        super::cgmm::fit(demo, &params)?
    } else {
        (fit(demo, form, max_k)?, Vec::new())
    };
    let score = demo
        .truth
        .as_ref()
        .map(|t| crate::scoring::score(t, &fit.trace(), &fit.boundaries, tolerance));
    Ok(LgsReport {
        fit,
        models,
        score,
        samples: demo.len(),
    })
}

impl LgsReport {
    pub fn to_text(&self, log: &std::path::Path) -> String {
        let f = &self.fit;
        let bic: Vec<String> = f.bic.iter().map(|b| format!("{b:.0}")).collect();
        let form = match f.form {
            Form::Cgmm => "conditional Gaussian mixture over (θ(t−1), u(t−1), θ(t))",
            Form::NextState => "next-state regressions",
            Form::Velocity => "velocity regressions",
        };
        let mut s = format!(
            "{}: {} samples; linear-Gaussian models ({form}), K by BIC\nBIC for K = 1..{}: {}\nmodels chosen: {}; segments: {}\n",
            log.display(),
            self.samples,
            f.bic.len(),
            bic.join(" "),
            f.k,
            f.boundaries.len() + 1
        );
        if let Some(note) = &f.note {
            s += &format!("note: {note}\n");
        }
        if let Some(sc) = &self.score {
            s += &format!(
                "score vs ground truth: boundary P {:.3} R {:.3} F1 {:.3}; models {} (true controllers {})\n",
                sc.precision, sc.recall, sc.f1, sc.found_controllers, sc.true_controllers
            );
        }
        for (i, m) in self.models.iter().enumerate() {
            let sd: Vec<String> = m.noise_sd.iter().map(|v| format!("{v:.2e}")).collect();
            s += &format!(
                "  model {i}: weight {:.3}; θ(t) = A [θ(t−1); u(t−1)] + c with noise sd {}\n",
                m.weight,
                sd.join(" ")
            );
        }
        s
    }
}
