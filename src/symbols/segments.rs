//! Controller segments: the switches that the particle filter's N_eff dips propose are
//! checked against the proportional-controller model itself. Between candidate switches
//! each segment gets its least-squares controller u = k (g − θ) (closed form from
//! running sums); adjacent segments that one controller explains as well, by the
//! Bayesian information criterion, are merged; each switch is moved to where the two
//! controllers on either side fit best; and segments are grouped into controllers that
//! share a goal (with a gain of their own per visit) by the same criterion. No threshold
//! here is a fraction of N or a constant in radians: the noise scale comes from the
//! residuals of the log's own fits, and the penalty from the number of observations.

use fit::inner;
use fit::Model;
use grouping::group;
use grouping::shared_rss;
use grouping::Merged;
mod fit;
mod grouping;

use super::near::Ordered;
use crate::log::Demo;
pub use fit::{across_gaps, fit_shared, fit_single, rss_at_goal, Fit, Prefix, Sums};

#[derive(Debug, Clone)]
pub struct SegmentSettings {
    /// Multiplies the BIC penalty (1 = the textbook criterion).
    pub penalty_scale: f64,
    /// Joints whose angle wraps (continuous joints).
    pub continuous: Vec<bool>,
    /// Segment by exact change-point detection (PELT) instead of refining candidates.
    pub changepoint: bool,
    /// Samples next to each switch that belong to neither controller and are left out of
    /// both fits: 1 when velocities are central differences of positions (the sample at
    /// a switch mixes the two controls), 0 when the log carries velocities.
    pub halo: usize,
}

/// The result: segments, their controllers, and the controllers they share.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Segmentation {
    /// First sample of every segment (the first is 0).
    pub starts: Vec<usize>,
    /// Least-squares controller of each segment: (gain, goal).
    pub gains: Vec<f64>,
    pub goals: Vec<Vec<f64>>,
    /// Shared-goal controller label of each segment, by first appearance.
    pub labels: Vec<usize>,
    /// Goal of each label.
    pub label_goals: Vec<Vec<f64>>,
    /// Noise standard deviation per joint, from the residuals of the segment fits.
    pub noise: Vec<f64>,
    /// Residual autocorrelation at lag 1 and the evidence factor it implies.
    pub autocorrelation: f64,
    /// How much more visits to one goal scatter than their fits imply (1 = not at all);
    /// the grouping's evidence is divided by it.
    pub dispersion: f64,
    /// Share of the velocity's variance (noise-weighted) that the segment controllers
    /// explain.
    pub r_squared: f64,
    /// BIC of the grouping for K = number of segments down to 1 (index K − 1), where
    /// computed.
    pub bic: Vec<Option<f64>>,
}

/// Merge adjacent segments while one controller explains two as well (by BIC), most
/// favourable first (ties: the earliest switch). A heap of the candidate merges, each
/// refreshed when a neighbour merges, keeps this O(s log s) in the number of segments.
fn merge_adjacent(model: &Model, starts: &mut Vec<usize>, n: usize) {
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;
    let s = starts.len();
    if s < 2 {
        return;
    }
    // Segments as a linked list; switch i is the start of segment i.
    let mut prev: Vec<usize> = (0..s).map(|i| i.wrapping_sub(1)).collect();
    let mut next: Vec<usize> = (1..=s).collect();
    let mut alive = vec![true; s];
    let mut version = vec![0u32; s];
    let end_of = |next: &[usize], i: usize| if next[i] < s { starts[next[i]] } else { n };
    let mut heap: BinaryHeap<Reverse<(Ordered, usize, u32)>> = BinaryHeap::new();
    let gain_at = |prev: &[usize], next: &[usize], i: usize| {
        model.merge_gain(starts[prev[i]], starts[i], end_of(next, i))
    };
    for i in 1..s {
        let g = gain_at(&prev, &next, i);
        if g < 0.0 {
            heap.push(Reverse((Ordered(g), i, 0)));
        }
    }
    while let Some(Reverse((_, i, v))) = heap.pop() {
        if !alive[i] || version[i] != v {
            continue;
        }
        // Remove switch i: segment prev[i] now runs to next[i].
        alive[i] = false;
        let (p, q) = (prev[i], next[i]);
        next[p] = q;
        if q < s {
            prev[q] = p;
        }
        for j in [p, q] {
            if j == 0 || j >= s {
                continue;
            }
            version[j] += 1;
            let g = gain_at(&prev, &next, j);
            if g < 0.0 {
                heap.push(Reverse((Ordered(g), j, version[j])));
            }
        }
    }
    let kept: Vec<usize> = (0..s).filter(|&i| alive[i]).map(|i| starts[i]).collect();
    *starts = kept;
}

/// Exact change-point detection by PELT (Killick et al. 2012) with the same segment cost
/// (the least-squares controller's residual) and the same BIC penalty per segment: the
/// optimal partition, pruned so that the cost stays near linear in the length.
fn pelt(model: &Model, n: usize, min_len: usize) -> Vec<usize> {
    let d = model.w.len() as f64;
    let beta = 0.5 * (d + 1.0) * model.penalty;
    let cost = |a: usize, b: usize| model.evidence * 0.5 * model.rss(a, b);
    let mut f = vec![f64::INFINITY; n + 1];
    let mut last = vec![0usize; n + 1];
    f[0] = -beta;
    let mut alive: Vec<usize> = vec![0];
    for t in min_len..=n {
        let mut best = (f64::INFINITY, 0usize);
        let mut costs = Vec::with_capacity(alive.len());
        for &s in &alive {
            let c = if t - s >= min_len {
                f[s] + cost(s, t) + beta
            } else {
                f64::INFINITY
            };
            costs.push(c);
            if c < best.0 {
                best = (c, s);
            }
        }
        f[t] = best.0;
        last[t] = best.1;
        // Prune: a start that is already worse than the best by more than the penalty
        // can never become optimal later.
        let keep: Vec<usize> = alive
            .iter()
            .zip(&costs)
            .filter(|(&s, &c)| t - s < min_len || c - beta <= f[t])
            .map(|(&s, _)| s)
            .collect();
        alive = keep;
        if t + min_len <= n || t == n {
            alive.push(t);
        }
    }
    let mut starts = Vec::new();
    let mut t = n;
    while t > 0 {
        let s = last[t];
        starts.push(s);
        t = s;
    }
    starts.reverse();
    if starts.first() != Some(&0) {
        starts.insert(0, 0);
    }
    starts
}

/// The switch inside `a..b` where two controllers fit best, and their residual sum;
/// `None` when the stretch is too short for two segments of `min_len`.
fn best_split(model: &Model, a: usize, b: usize, min_len: usize) -> Option<(usize, f64)> {
    if b - a <= 2 * min_len {
        return None;
    }
    let costs: Vec<f64> = if b - a > PARALLEL_SPLIT {
        use rayon::prelude::*;
        (a + min_len..b - min_len + 1)
            .into_par_iter()
            .with_min_len(PARALLEL_SPLIT / 4)
            .map(|m| model.rss(a, m) + model.rss(m, b))
            .collect()
    } else {
        (a + min_len..=b - min_len)
            .map(|m| model.rss(a, m) + model.rss(m, b))
            .collect()
    };
    // The first of equal minima, as a sequential scan finds it.
    costs
        .into_iter()
        .enumerate()
        .map(|(i, c)| (a + min_len + i, c))
        .min_by(|x, y| x.1.total_cmp(&y.1))
}

/// Stretches longer than this look for their best switch on all cores.
const PARALLEL_SPLIT: usize = 8192;

/// Each stretch's best switch under one model, found once: the rounds of refining,
/// splitting and pruning ask again for the stretches that did not change since the last
/// round, which on a long log are nearly all of them.
struct Splits<'m> {
    model: &'m Model<'m>,
    min_len: usize,
    found: std::collections::HashMap<(usize, usize), Option<(usize, f64)>>,
}

impl<'m> Splits<'m> {
    fn new(model: &'m Model<'m>, min_len: usize) -> Self {
        Splits {
            model,
            min_len,
            found: Default::default(),
        }
    }
    fn best(&mut self, a: usize, b: usize) -> Option<(usize, f64)> {
        let (model, min_len) = (self.model, self.min_len);
        *self
            .found
            .entry((a, b))
            .or_insert_with(|| best_split(model, a, b, min_len))
    }
}

/// Split segments where two controllers explain a segment better than one (by BIC),
/// recursively: binary segmentation, for switches the filter's N_eff did not mark.
fn split(splits: &mut Splits, starts: &mut Vec<usize>, n: usize) {
    let model = splits.model;
    let mut out = Vec::with_capacity(starts.len());
    let mut stack: Vec<(usize, usize)> = Vec::new();
    for i in (0..starts.len()).rev() {
        stack.push((starts[i], starts.get(i + 1).copied().unwrap_or(n)));
    }
    let d = model.w.len() as f64;
    while let Some((a, b)) = stack.pop() {
        if let Some((m, parts)) = splits.best(a, b) {
            let whole = model.rss(a, b);
            if model.evidence * 0.5 * (parts - whole) + 0.5 * (d + 1.0) * model.penalty < 0.0 {
                // Left part first, so starts stay in order.
                stack.push((m, b));
                stack.push((a, m));
                continue;
            }
        }
        out.push(a);
    }
    *starts = out;
}

/// Replace three adjacent segments by the best two where BIC prefers it: removes a
/// short segment that straddles a switch (one sample of each controller), which neither
/// merging nor moving one switch can undo.
fn prune(splits: &mut Splits, starts: &mut Vec<usize>, n: usize) {
    let model = splits.model;
    let d = model.w.len() as f64;
    let mut i = 1;
    while i + 1 < starts.len() {
        let (a, m1, m2) = (starts[i - 1], starts[i], starts[i + 1]);
        let b = starts.get(i + 2).copied().unwrap_or(n);
        let three = model.rss(a, m1) + model.rss(m1, m2) + model.rss(m2, b);
        if let Some((m, rss)) = splits.best(a, b) {
            if model.evidence * 0.5 * (rss - three) - 0.5 * (d + 1.0) * model.penalty < 0.0 {
                starts[i] = m;
                starts.remove(i + 1);
                continue;
            }
        }
        i += 1;
    }
}

/// Move each switch to the sample where the controllers on either side fit best.
fn refine(splits: &mut Splits, starts: &mut [usize], n: usize) {
    for i in 1..starts.len() {
        let (a, b) = (starts[i - 1], starts.get(i + 1).copied().unwrap_or(n));
        if let Some((m, _)) = splits.best(a, b) {
            starts[i] = m;
        }
    }
}

/// Per-joint residual variance and lag-1 autocorrelation of the segment fits.
fn residual_noise(
    demo: &Demo,
    prefix: &Prefix,
    starts: &[usize],
    w: &[f64],
    k_min: f64,
    halo: usize,
) -> (Vec<f64>, f64) {
    let (n, d) = (demo.len(), demo.dof());
    let mut ss = vec![0.0; d];
    let (mut lag, mut zero) = (0.0, 0.0);
    let mut used = 0usize;
    for (i, &a) in starts.iter().enumerate() {
        let (a, b) = inner(a, starts.get(i + 1).copied().unwrap_or(n), halo);
        used += b - a;
        let f = fit_single(&prefix.range(a, b), w, k_min);
        let mut prev: Option<Vec<f64>> = None;
        for t in a..b {
            let (th, u) = (demo.position(t), demo.velocity(t));
            let r: Vec<f64> = (0..d)
                .map(|j| u[j] - f.gain * (f.goal[j] - (th[j] - prefix.offset[j])))
                .collect();
            for j in 0..d {
                ss[j] += r[j] * r[j];
                zero += w[j] * r[j] * r[j];
                if let Some(p) = &prev {
                    lag += w[j] * r[j] * p[j];
                }
            }
            prev = Some(r);
        }
    }
    let dof = (used as f64 - starts.len() as f64 * 2.0).max(1.0);
    let var = ss.iter().map(|s| s / dof).collect();
    (var, if zero > 0.0 { lag / zero } else { 0.0 })
}

/// Segment the demo starting from candidate switch samples.
pub fn segment(
    demo: &Demo,
    candidates: &[usize],
    noise_sd: &[f64],
    settings: &SegmentSettings,
    tell: super::Tell,
) -> Segmentation {
    // The fits of the switches take about a third of the time, the groupings the rest.
    let (fitting, groupings) = (tell.part(0.0, 1.0 / 3.0), tell.part(1.0 / 3.0, 1.0));
    let (n, d) = (demo.len(), demo.dof());
    let prefix = Prefix::new(demo);
    let duration = (demo.times.last().copied().unwrap_or(1.0) - demo.times[0]).max(1e-9);
    let k_min = 1.0 / duration;
    // A segment must hold samples that belong to it alone: beyond the halo at each end,
    // where estimated velocities mix the controls on either side.
    let min_len = 2 * settings.halo + 2;
    let mut starts: Vec<usize> = std::iter::once(0)
        .chain(
            candidates
                .iter()
                .copied()
                .filter(|&c| c >= min_len && c + min_len <= n),
        )
        .collect();
    starts.dedup();
    let penalty = ((n * d) as f64).ln() * settings.penalty_scale;
    // Noise scale: first from the log's velocity noise, then twice from the residuals of
    // the segmentation it gives (which also carry whatever the model misses).
    let mut w: Vec<f64> = noise_sd.iter().map(|s| 1.0 / (s * s).max(1e-300)).collect();
    let mut evidence = 1.0;
    let mut rho = 0.0;
    let mut var: Vec<f64> = noise_sd.iter().map(|s| s * s).collect();
    let mut current = starts.clone();
    for round in 0..3 {
        fitting.done(round as f64 / 3.0);
        let model = Model {
            prefix: &prefix,
            w: w.clone(),
            k_min,
            evidence,
            penalty,
            halo: settings.halo,
        };
        current = starts.clone();
        if settings.changepoint {
            current = pelt(&model, n, min_len);
        } else {
            merge_adjacent(&model, &mut current, n);
        }
        // Split, merge and move switches until nothing changes (a few rounds at most).
        let mut splits = Splits::new(&model, min_len);
        for _ in 0..if settings.changepoint { 0 } else { 6 } {
            let before = current.clone();
            refine(&mut splits, &mut current, n);
            split(&mut splits, &mut current, n);
            merge_adjacent(&model, &mut current, n);
            prune(&mut splits, &mut current, n);
            if current == before {
                break;
            }
        }
        let (v, r) = residual_noise(demo, &prefix, &current, &model.w, k_min, settings.halo);
        var = v.iter().map(|x| x.max(1e-18)).collect();
        rho = r.clamp(0.0, 0.95);
        w = var.iter().map(|v| 1.0 / v).collect();
        evidence = (1.0 - rho) / (1.0 + rho);
    }
    let model = Model {
        prefix: &prefix,
        w,
        k_min,
        evidence,
        penalty,
        halo: settings.halo,
    };
    let sums: Vec<Sums> = (0..current.len())
        .map(|i| {
            let (a, b) = inner(
                current[i],
                current.get(i + 1).copied().unwrap_or(n),
                settings.halo,
            );
            prefix.range(a, b)
        })
        .collect();
    let fits: Vec<Fit> = sums
        .iter()
        .map(|s| fit_single(s, &model.w, k_min))
        .collect();
    // Visits to one goal scatter more than each visit's own fit implies (a demonstrator
    // never stops at exactly the same place, and small misfits add up over many visits):
    // estimate that over-dispersion from the groups found, as quasi-likelihood does, and
    // group again with the evidence scaled down by it.
    let mut dispersion = 1.0;
    let merged = Merged::default();
    // Up to four groupings: the first, then again for each estimate of the dispersion.
    let pass = |i: usize| groupings.part(i as f64 / 4.0, (i + 1) as f64 / 4.0);
    let (mut labels, mut label_goals, mut bic) =
        group(&sums, &fits, &model, &settings.continuous, &merged, pass(0));
    for again in 1..4 {
        let (mut excess, mut dof) = (0.0, 0.0);
        for (l, goal) in label_goals.iter().enumerate() {
            let members: Vec<usize> = (0..labels.len()).filter(|&i| labels[i] == l).collect();
            if members.len() < 2 {
                continue;
            }
            let (rss, _) = shared_rss(&members, &sums, &fits, &model, &settings.continuous, goal);
            excess += rss - members.iter().map(|&m| fits[m].rss).sum::<f64>();
            dof += d as f64 * (members.len() - 1) as f64;
        }
        let next = if dof > 0.0 {
            (excess / dof).max(1.0)
        } else {
            1.0
        };
        if (next - dispersion).abs() < 0.05 * dispersion {
            break;
        }
        dispersion = next;
        let grouping = Model {
            evidence: model.evidence / dispersion,
            ..model.clone()
        };
        (labels, label_goals, bic) = group(
            &sums,
            &fits,
            &grouping,
            &settings.continuous,
            &merged,
            pass(again),
        );
    }
    let all = prefix.range(0, n);
    let tss = all.weighted_tss(&model.w);
    let rss: f64 = fits.iter().map(|f| f.rss).sum();
    let r_squared = if tss > 0.0 {
        (1.0 - rss / tss).clamp(0.0, 1.0)
    } else {
        0.0
    };
    Segmentation {
        gains: fits.iter().map(|f| f.gain).collect(),
        goals: fits
            .iter()
            .map(|f| {
                f.goal
                    .iter()
                    .zip(&prefix.offset)
                    .map(|(g, o)| g + o)
                    .collect()
            })
            .collect(),
        starts: current,
        labels,
        label_goals: label_goals
            .iter()
            .map(|g| g.iter().zip(&prefix.offset).map(|(g, o)| g + o).collect())
            .collect(),
        noise: var.iter().map(|v| v.sqrt()).collect(),
        autocorrelation: rho,
        dispersion,
        r_squared,
        bic,
    }
}
