//! The paper's linear-Gaussian comparison as it describes it: "linear motion primitives
//! learned using the conditional Gaussian mixture model approach" of Levine et al. A
//! Gaussian mixture with full covariances is fitted by EM (linfa's
//! `GaussianMixtureModel`) to the tuples (θ(t−1), u(t−1), θ(t)); each component,
//! conditioned on its first two parts, is the linear model θ(t) = A θ(t−1) + B u(t−1) + c
//! with Gaussian noise; BIC over the number of components chooses how many models the
//! demonstration needs.
//!
//! linfa's own restarts (`n_runs`) carry on from the previous run's parameters rather
//! than start afresh, and its normaliser sums exponentials directly, so each restart
//! here is its own one-run fit from a seeded K-means start, the coordinates are
//! standardised (keeping log densities in a range its sums survive), and the
//! log-likelihood behind BIC is computed here with a log-sum-exp. On long logs EM runs on
//! evenly spaced tuples ([`CgmmParams::max_fit_tuples`]) and the chosen mixture labels
//! them all.

use super::fit::{by_first_appearance, Form, LgsFit};
use crate::log::Demo;
use anyhow::{bail, Result};
use linfa::prelude::*;
use linfa_clustering::GaussianMixtureModel;
use nalgebra::{DMatrix, DVector};
use ndarray::Array2;
use rand::SeedableRng;

/// How the mixture is fitted.
#[derive(Debug, Clone)]
pub struct CgmmParams {
    /// Largest number of components tried (K = 1..=max_k).
    pub max_k: usize,
    /// EM runs per K, each from its own seeded start; the most likely is kept.
    pub restarts: usize,
    pub seed: u64,
    /// Added to each covariance's diagonal, in standardised units: the tuples hold
    /// θ(t) ≈ θ(t−1) + dt u(t−1) almost exactly, which would make covariances singular.
    pub reg_covariance: f64,
    pub max_iterations: u64,
    /// EM runs on at most this many tuples, evenly spaced (every k-th); every tuple is
    /// then labelled. A log at hundreds of Hz holds many nearly equal tuples, and EM's
    /// cost grows with tuples x components x dimensions².
    pub max_fit_tuples: usize,
}

impl Default for CgmmParams {
    fn default() -> Self {
        CgmmParams {
            max_k: 20,
            restarts: 3,
            seed: 0,
            reg_covariance: 1e-4,
            max_iterations: 200,
            max_fit_tuples: 5000,
        }
    }
}

/// One component as a linear model: θ(t) = a [θ(t−1); u(t−1)] + c, in the log's units.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LinearModel {
    /// Mixture weight.
    pub weight: f64,
    /// Rows: joints of θ(t); columns: θ(t−1) then u(t−1).
    pub a: Vec<Vec<f64>>,
    pub c: Vec<f64>,
    /// Standard deviation of θ(t) given the inputs, per joint.
    pub noise_sd: Vec<f64>,
}

/// A fitted mixture for one K.
struct Fitted {
    means: Vec<DVector<f64>>,
    covariances: Vec<DMatrix<f64>>,
    weights: Vec<f64>,
}

impl Fitted {
    /// Per sample, the log of each component's weighted density.
    fn weighted_log_densities(&self, z: &[DVector<f64>]) -> Option<Vec<Vec<f64>>> {
        let dim = z[0].len();
        let mut per_component = Vec::with_capacity(self.means.len());
        for ((mu, cov), w) in self.means.iter().zip(&self.covariances).zip(&self.weights) {
            let chol = cov.clone().cholesky()?;
            let log_det: f64 = 2.0 * chol.l().diagonal().iter().map(|d| d.ln()).sum::<f64>();
            let konst = w.ln() - 0.5 * (log_det + dim as f64 * (2.0 * std::f64::consts::PI).ln());
            per_component.push(
                z.iter()
                    .map(|x| {
                        let r = x - mu;
                        let s = chol.l().solve_lower_triangular(&r).unwrap_or(r);
                        konst - 0.5 * s.norm_squared()
                    })
                    .collect::<Vec<f64>>(),
            );
        }
        Some(
            (0..z.len())
                .map(|i| per_component.iter().map(|c| c[i]).collect())
                .collect(),
        )
    }
}

fn log_sum_exp(v: &[f64]) -> f64 {
    let m = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !m.is_finite() {
        return m;
    }
    m + v.iter().map(|x| (x - m).exp()).sum::<f64>().ln()
}

/// The tuples, standardised per coordinate: (z, mean, scale).
fn tuples(demo: &Demo) -> (Vec<DVector<f64>>, Vec<f64>, Vec<f64>) {
    let raw: Vec<Vec<f64>> = (1..demo.len())
        .map(|t| {
            let mut v = demo.position(t - 1).to_vec();
            v.extend_from_slice(demo.velocity(t - 1));
            v.extend_from_slice(demo.position(t));
            v
        })
        .collect();
    let dim = raw[0].len();
    let n = raw.len() as f64;
    let mean: Vec<f64> = (0..dim)
        .map(|j| raw.iter().map(|v| v[j]).sum::<f64>() / n)
        .collect();
    let scale: Vec<f64> = (0..dim)
        .map(|j| {
            let var = raw.iter().map(|v| (v[j] - mean[j]).powi(2)).sum::<f64>() / n;
            // A joint that never moves: any scale keeps it at zero.
            if var > 0.0 {
                var.sqrt()
            } else {
                1.0
            }
        })
        .collect();
    let z = raw
        .iter()
        .map(|v| DVector::from_iterator(dim, (0..dim).map(|j| (v[j] - mean[j]) / scale[j])))
        .collect();
    (z, mean, scale)
}

fn fit_once(z: &Array2<f64>, k: usize, p: &CgmmParams, seed: u64) -> Option<Fitted> {
    let rng = rand_xoshiro::Xoshiro256Plus::seed_from_u64(seed);
    let data = DatasetBase::from(z.clone());
    let model = GaussianMixtureModel::params_with_rng(k, rng)
        .n_runs(1)
        .reg_covariance(p.reg_covariance)
        .max_n_iterations(p.max_iterations)
        .tolerance(1e-6)
        .fit(&data)
        .ok()?;
    let dim = z.ncols();
    let means = model
        .means()
        .rows()
        .into_iter()
        .map(|r| DVector::from_iterator(dim, r.iter().copied()))
        .collect();
    let covariances = model
        .covariances()
        .outer_iter()
        .map(|c| DMatrix::from_fn(dim, dim, |i, j| c[[i, j]]))
        .collect();
    let weights = model.weights().to_vec();
    Some(Fitted {
        means,
        covariances,
        weights,
    })
}

/// The conditional linear model of a component, in the log's units.
fn condition(f: &Fitted, c: usize, d: usize, mean: &[f64], scale: &[f64]) -> Option<LinearModel> {
    let (mu, cov) = (&f.means[c], &f.covariances[c]);
    let nx = 2 * d;
    let sxx = cov.view((0, 0), (nx, nx)).into_owned();
    let syx = cov.view((nx, 0), (d, nx)).into_owned();
    let syy = cov.view((nx, nx), (d, d)).into_owned();
    let sxx_inv = sxx.cholesky()?.inverse();
    let a_std = &syx * &sxx_inv;
    let c_std = mu.rows(nx, d) - &a_std * mu.rows(0, nx);
    let noise = &syy - &a_std * syx.transpose();
    // Back to the log's units: y = m_y + s_y y', x' = (x − m_x) / s_x.
    let a: Vec<Vec<f64>> = (0..d)
        .map(|i| {
            (0..nx)
                .map(|j| a_std[(i, j)] * scale[nx + i] / scale[j])
                .collect()
        })
        .collect();
    let c_out = (0..d)
        .map(|i| {
            mean[nx + i] + scale[nx + i] * c_std[i]
                - (0..nx).map(|j| a[i][j] * mean[j]).sum::<f64>()
        })
        .collect();
    Some(LinearModel {
        weight: f.weights[c],
        a,
        c: c_out,
        noise_sd: (0..d)
            .map(|i| noise[(i, i)].max(0.0).sqrt() * scale[nx + i])
            .collect(),
    })
}

/// The best fit so far: its BIC, the mixture, and each tuple's weighted log densities.
type Best = Option<(f64, Fitted, Vec<Vec<f64>>)>;
/// BIC for K = 1..=max_k and the best fit, with `params`' covariance floor.
fn search(
    arr: &Array2<f64>,
    z: &[DVector<f64>],
    params: &CgmmParams,
    max_k: usize,
    per_component: usize,
) -> (Vec<f64>, Best) {
    let n = z.len();
    let mut bic = Vec::with_capacity(max_k);
    let mut best: Option<(f64, Fitted, Vec<Vec<f64>>)> = None;
    for k in 1..=max_k {
        let mut chosen: Option<(f64, Fitted, Vec<Vec<f64>>)> = None;
        for r in 0..params.restarts {
            let seed = params.seed ^ ((k as u64) << 32) ^ r as u64;
            let Some(f) = fit_once(arr, k, params, seed) else {
                continue;
            };
            let Some(dens) = f.weighted_log_densities(z) else {
                continue;
            };
            let ll: f64 = dens.iter().map(|v| log_sum_exp(v)).sum();
            if ll.is_finite() && chosen.as_ref().is_none_or(|(l, _, _)| ll > *l) {
                chosen = Some((ll, f, dens));
            }
        }
        let Some((ll, f, dens)) = chosen else {
            // No restart fitted (a component emptied, EM did not converge): BIC is
            // undefined here; two such K in a row end the search.
            bic.push(f64::NAN);
            if bic.len() >= 2 && bic[bic.len() - 2].is_nan() {
                break;
            }
            continue;
        };
        let params_count = k * per_component + (k - 1);
        let b = -2.0 * ll + params_count as f64 * (n as f64).ln();
        bic.push(b);
        if best.as_ref().is_none_or(|(bb, _, _)| b < *bb) {
            best = Some((b, f, dens));
        }
    }
    (bic, best)
}

/// The conditional Gaussian mixture for K = 1..=max_k, keeping the K of lowest BIC; also
/// returns the chosen mixture's components as linear models.
pub fn fit(demo: &Demo, params: &CgmmParams) -> Result<(LgsFit, Vec<LinearModel>)> {
    if params.max_k == 0 || params.restarts == 0 {
        bail!(
            "the conditional Gaussian mixture needs at least one component and one restart to try"
        );
    }
    if demo.len() < 10 {
        bail!(
            "the demonstration has {} samples; the linear-Gaussian baseline needs at least 10",
            demo.len()
        );
    }
    let d = demo.dof();
    let (all, mean, scale) = tuples(demo);
    let stride = all.len().div_ceil(params.max_fit_tuples.max(1));
    let z: Vec<DVector<f64>> = all.iter().step_by(stride).cloned().collect();
    let (n, dim) = (z.len(), z[0].len());
    let arr = Array2::from_shape_fn((n, dim), |(i, j)| z[i][j]);
    let per_component = dim + dim * (dim + 1) / 2;
    // Each component needs more tuples than dimensions for a covariance of full rank.
    let max_k = params.max_k.min(n / (2 * (dim + 1))).max(1);
    // Tuples far outside the rest (a dropped message doubles a step) can underflow every
    // component's density at the smallest floor, and EM then fails for every K: raise
    // the floor tenfold until it fits, and say so.
    let mut reg = params.reg_covariance;
    let (bic, best) = loop {
        let p = CgmmParams {
            reg_covariance: reg,
            ..params.clone()
        };
        let (bic, best) = search(&arr, &z, &p, max_k, per_component);
        if best.is_some() || reg >= 0.1 {
            break (bic, best);
        }
        reg *= 10.0;
    };
    let note = (reg != params.reg_covariance).then(|| {
        format!(
            "covariance floor raised from {:e} to {reg:e} (standardised units): EM failed for every K at the lower floor",
            params.reg_covariance
        )
    });
    let Some((_, fitted, dens)) = best else {
        bail!("the conditional Gaussian mixture could not be fitted for any K (degenerate data)");
    };
    let dens = if stride == 1 {
        dens
    } else {
        fitted.weighted_log_densities(&all).ok_or_else(|| {
            anyhow::anyhow!("the chosen mixture's covariances are not positive definite")
        })?
    };
    // Each sample's model: the component most responsible for its tuple.
    let raw: Vec<usize> = dens
        .iter()
        .map(|v| {
            (0..v.len())
                .max_by(|&a, &b| v[a].total_cmp(&v[b]).then(b.cmp(&a)))
                .unwrap_or(0)
        })
        .collect();
    let (labels, order, boundaries) = by_first_appearance(&raw, 1);
    let models = order
        .iter()
        .filter_map(|&c| condition(&fitted, c, d, &mean, &scale))
        .collect();
    let chosen_k = bic
        .iter()
        .enumerate()
        .filter(|(_, b)| b.is_finite())
        .min_by(|a, b| a.1.total_cmp(b.1))
        .map_or(1, |(i, _)| i + 1);
    Ok((
        LgsFit {
            form: Form::Cgmm,
            // Components BIC chose (a component may be most responsible for no sample).
            k: chosen_k,
            note,
            bic,
            labels,
            first: 1,
            boundaries,
        },
        models,
    ))
}
