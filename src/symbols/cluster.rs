use crate::inference::{ClusterConfig, Controller};
use anyhow::{anyhow, Result};
use linfa::prelude::*;
use linfa_clustering::{KMeans, KMeansInit};
use ndarray::Array2;
use rand::SeedableRng;

#[derive(Debug, Clone, serde::Serialize)]
pub struct Clustering {
    pub k: usize,
    /// Inertia (within-cluster sum of squares) for K = 1, 2, …: the elbow curve.
    pub inertia: Vec<f64>,
    /// Label per controller, numbered in order of first appearance.
    pub labels: Vec<usize>,
    /// Mean goal and gain of each cluster, by label.
    pub centroids: Vec<Controller>,
}

/// The elbow of a decreasing curve: the K (1-based) farthest below the chord joining its
/// first and last points, after scaling both axes to [0, 1]. A curve that never comes
/// more than 0.1 below the chord has no elbow and gives K = 1.
pub fn elbow(inertia: &[f64]) -> usize {
    let m = inertia.len();
    if m < 3 {
        return if m == 2 && inertia[1] < 0.5 * inertia[0] { 2 } else { 1 };
    }
    let (first, last) = (inertia[0], inertia[m - 1]);
    let span = (first - last).max(1e-300);
    let mut best = (1, 0.0);
    for (i, &y) in inertia.iter().enumerate() {
        let xn = i as f64 / (m - 1) as f64;
        let yn = (y - last) / span;
        // Distance below the chord from (0, 1) to (1, 0).
        let gap = (1.0 - xn) - yn;
        if gap > best.1 + 1e-12 {
            best = (i + 1, gap);
        }
    }
    // A featureless curve (all clusters equally good) has no elbow.
    if first <= 0.0 || best.1 < 0.1 {
        1
    } else {
        best.0
    }
}

/// Cluster controllers by goal with K-means (K-means++ seeding, seeded RNG), choosing K
/// by the elbow of the inertia curve unless fixed in the config.
pub fn cluster_controllers(ctrls: &[Controller], cfg: &ClusterConfig, seed: u64) -> Result<Clustering> {
    let n = ctrls.len();
    if n == 0 {
        return Ok(Clustering { k: 0, inertia: vec![], labels: vec![], centroids: vec![] });
    }
    let d = ctrls[0].goal.len();
    let data = Array2::from_shape_fn((n, d), |(i, j)| ctrls[i].goal[j]);
    let dataset = DatasetBase::from(data.clone());
    let max_k = cfg.max_k.min(n);
    let fit = |k: usize| -> Result<(f64, Vec<usize>)> {
        let rng = rand_xoshiro::Xoshiro256Plus::seed_from_u64(seed.wrapping_add(k as u64));
        let model = KMeans::params_with_rng(k, rng)
            .init_method(KMeansInit::KMeansPlusPlus)
            .n_runs(cfg.restarts)
            .max_n_iterations(300)
            .tolerance(1e-9)
            .fit(&dataset)
            .map_err(|e| anyhow!("K-means with K = {k}: {e}"))?;
        let labels = model.predict(&data).to_vec();
        // Recompute inertia from the labels so the curve does not depend on linfa's
        // internal normalisation.
        let mut inertia = 0.0;
        for (i, &l) in labels.iter().enumerate() {
            let c = model.centroids().row(l);
            inertia += (0..d).map(|j| (data[(i, j)] - c[j]).powi(2)).sum::<f64>();
        }
        Ok((inertia, labels))
    };
    let mut inertia = Vec::new();
    let mut fits = Vec::new();
    let ks: Vec<usize> = match cfg.k {
        Some(k) => (1..=k.min(n)).collect(),
        None => (1..=max_k).collect(),
    };
    for &k in &ks {
        let (i, l) = fit(k)?;
        inertia.push(i);
        fits.push(l);
    }
    let k = match cfg.k {
        Some(k) => k.min(n),
        None => elbow(&inertia),
    };
    let raw = &fits[k - 1];
    // Number labels by first appearance so traces read the same across seeds.
    let mut order: Vec<usize> = Vec::new();
    for &l in raw {
        if !order.contains(&l) {
            order.push(l);
        }
    }
    let labels: Vec<usize> = raw.iter().map(|l| order.iter().position(|o| o == l).unwrap()).collect();
    let centroids = (0..order.len())
        .map(|c| {
            let members: Vec<&Controller> = labels.iter().zip(ctrls).filter(|(l, _)| **l == c).map(|(_, x)| x).collect();
            let m = members.len() as f64;
            Controller {
                goal: (0..d).map(|j| members.iter().map(|x| x.goal[j]).sum::<f64>() / m).collect(),
                gain: members.iter().map(|x| x.gain).sum::<f64>() / m,
            }
        })
        .collect();
    Ok(Clustering { k: order.len(), inertia, labels, centroids })
}
