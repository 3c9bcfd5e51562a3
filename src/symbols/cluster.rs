use crate::inference::{ClusterConfig, Controller, KCriterion};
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
    /// Consecutive controllers given the same label, for K = 1, 2, …
    pub repeats: Vec<usize>,
    /// Label per controller, numbered in order of first appearance.
    pub labels: Vec<usize>,
    /// Mean goal and gain of each cluster, by label.
    pub centroids: Vec<Controller>,
}

/// The elbow of an inertia curve (K = 1, 2, …): the K where the curve bends most, read
/// as the largest second difference of log inertia (where the slope on a log scale
/// flattens most). Log scale, because the first split of well-separated clusters removes
/// most of the inertia and would otherwise always look like the elbow. A curve whose
/// slope never flattens by at least `MIN_BEND` (in log units) has no elbow: K = 1.
pub fn elbow(inertia: &[f64]) -> usize {
    const MIN_BEND: f64 = 0.25;
    let m = inertia.len();
    if m < 3 || !(inertia[0] > 0.0) {
        return 1;
    }
    // Exact clusters give zero inertia; keep the logarithm finite.
    let floor = inertia[0] * 1e-12;
    let log: Vec<f64> = inertia.iter().map(|i| i.max(floor).ln()).collect();
    let mut best = (1, MIN_BEND);
    for k in 1..m - 1 {
        let bend = (log[k + 1] - log[k]) - (log[k] - log[k - 1]);
        if bend > best.1 {
            best = (k + 1, bend);
        }
    }
    best.0
}

/// The smallest K (1-based) whose repeat count is within `slack` of the fewest.
pub fn fewest_repeats(repeats: &[usize], slack: f64) -> usize {
    let fewest = repeats.iter().copied().min().unwrap_or(0);
    repeats
        .iter()
        .position(|&r| r as f64 <= fewest as f64 + slack)
        .map_or(1, |i| i + 1)
}

/// Cluster controllers by goal with K-means (K-means++ seeding, seeded RNG), choosing K
/// by the elbow of the inertia curve unless fixed in the config.
pub fn cluster_controllers(
    ctrls: &[Controller],
    cfg: &ClusterConfig,
    seed: u64,
) -> Result<Clustering> {
    let n = ctrls.len();
    if n == 0 {
        return Ok(Clustering {
            k: 0,
            inertia: vec![],
            repeats: vec![],
            labels: vec![],
            centroids: vec![],
        });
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
    let repeats: Vec<usize> = fits
        .iter()
        .map(|l| l.windows(2).filter(|w| w[0] == w[1]).count())
        .collect();
    let k = match (cfg.k, cfg.criterion) {
        (Some(k), _) => k.min(n),
        (None, KCriterion::Elbow) => elbow(&inertia),
        (None, KCriterion::Switches) => fewest_repeats(&repeats, cfg.repeat_slack * n as f64),
    };
    let raw = &fits[k - 1];
    // Number labels by first appearance so traces read the same across seeds.
    let mut order: Vec<usize> = Vec::new();
    for &l in raw {
        if !order.contains(&l) {
            order.push(l);
        }
    }
    let labels: Vec<usize> = raw
        .iter()
        .map(|l| order.iter().position(|o| o == l).unwrap())
        .collect();
    let centroids = (0..order.len())
        .map(|c| {
            let members: Vec<&Controller> = labels
                .iter()
                .zip(ctrls)
                .filter(|(l, _)| **l == c)
                .map(|(_, x)| x)
                .collect();
            let m = members.len() as f64;
            Controller {
                goal: (0..d)
                    .map(|j| members.iter().map(|x| x.goal[j]).sum::<f64>() / m)
                    .collect(),
                gain: members.iter().map(|x| x.gain).sum::<f64>() / m,
            }
        })
        .collect();
    Ok(Clustering {
        k: order.len(),
        inertia,
        repeats,
        labels,
        centroids,
    })
}
