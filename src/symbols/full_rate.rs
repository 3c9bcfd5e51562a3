//! Symbols read on a thinned stream (a log filtered on block means of `every` samples,
//! see `log::decimate`) placed back on the recording's own samples. Every switch between
//! two segments is put where the two segments' controllers, u = k (g − θ), explain the
//! recording's velocities best, searched over the two blocks either side of the thinned
//! switch: the switch keeps the accuracy of a sample, not of a block. Dips, peaks and
//! holds, which mark stretches rather than switches, go to their blocks' samples.

use super::Symbols;
use crate::log::Demo;

/// `symbols`, read on the first `stream_len` thinned samples, on the samples of `full`
/// (the recording, at least `stream_len * every` samples; those after the last whole
/// block belong to the last segment).
pub fn to_full_rate(mut symbols: Symbols, full: &Demo, every: usize, stream_len: usize) -> Symbols {
    if every <= 1 {
        return symbols;
    }
    let n = full.len();
    let centre = |i: usize| (i * every + every / 2).min(n.saturating_sub(1));
    let edge = |i: usize| if i >= stream_len { n } else { i * every };
    symbols.dips.iter_mut().for_each(|d| *d = centre(*d));
    symbols.peaks.iter_mut().for_each(|p| *p = centre(*p));
    symbols
        .holds
        .iter_mut()
        .for_each(|(a, b)| (*a, *b) = (edge(*a), edge(*b)));
    match symbols.segmentation.as_mut() {
        Some(seg) => {
            let placed = place_switches(seg, full, every, n);
            // Boundaries are the starts of segments whose label differs from the last.
            symbols.boundaries = (1..placed.len())
                .filter(|&i| seg.labels[i] != seg.labels[i - 1])
                .map(|i| placed[i])
                .collect();
            seg.starts = placed;
        }
        None => symbols.boundaries.iter_mut().for_each(|b| *b = centre(*b)),
    }
    symbols
}

/// The recording's sample at which each segment starts (see the module).
fn place_switches(
    seg: &super::segments::Segmentation,
    full: &Demo,
    every: usize,
    n: usize,
) -> Vec<usize> {
    let d = full.dof();
    let continuous = full.continuous_joints();
    let weights: Vec<f64> = (0..d)
        .map(|j| {
            let s = seg.noise.get(j).copied().unwrap_or(1.0);
            1.0 / (s * s).max(1e-24)
        })
        .collect();
    // Weighted squared residual of segment `i`'s controller at sample `t`.
    let residual = |i: usize, t: usize| -> f64 {
        let (theta, u) = (full.position(t), full.velocity(t));
        let (goal, gain) = (&seg.goals[i], seg.gains[i]);
        (0..d)
            .map(|j| {
                let mut to_go = goal[j] - theta[j];
                if continuous[j] {
                    to_go = (to_go + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                        - std::f64::consts::PI;
                }
                let r = u[j] - gain * to_go;
                weights[j] * r * r
            })
            .sum()
    };
    let mut placed = Vec::with_capacity(seg.starts.len());
    for (i, &s) in seg.starts.iter().enumerate() {
        if i == 0 {
            placed.push(0);
            continue;
        }
        let before: usize = placed[i - 1];
        let next = seg.starts.get(i + 1).map_or(n, |&b| (b * every).min(n));
        let lo = (s.saturating_sub(1) * every).max(before + 1);
        let hi = ((s + 1) * every).min(next.saturating_sub(1)).min(n);
        if lo >= hi || seg.goals.len() <= i {
            placed.push((s * every).clamp(before + 1, n.saturating_sub(1).max(before + 1)));
            continue;
        }
        // cost(c) = Σ_{lo..c} r_{i-1} + Σ_{c..hi} r_i, over c in lo..=hi.
        let mut cost: f64 = (lo..hi).map(|t| residual(i, t)).sum();
        let (mut best, mut best_cost) = (lo, cost);
        for c in lo..hi {
            cost += residual(i - 1, c) - residual(i, c);
            if cost < best_cost {
                (best, best_cost) = (c + 1, cost);
            }
        }
        placed.push(best);
    }
    placed
}
