//! Controller segments: the switches that the particle filter's N_eff dips propose are
//! checked against the proportional-controller model itself. Between candidate switches
//! each segment gets its least-squares controller u = k (g − θ) (closed form from
//! running sums); adjacent segments that one controller explains as well, by the
//! Bayesian information criterion, are merged; each switch is moved to where the two
//! controllers on either side fit best; and segments are grouped into controllers that
//! share a goal (with a gain of their own per visit) by the same criterion. No threshold
//! here is a fraction of N or a constant in radians: the noise scale comes from the
//! residuals of the log's own fits, and the penalty from the number of observations.

use super::near::Ordered;
use crate::log::Demo;
use nalgebra::{DMatrix, DVector};

/// Running sums of one stretch of samples, per joint: n, Σθ, Σu, Σθ², Σuθ, Σu². θ is
/// taken relative to the joint's mean over the demo, for precision.
#[derive(Debug, Clone)]
pub struct Sums {
    pub n: f64,
    t: Vec<f64>,
    u: Vec<f64>,
    tt: Vec<f64>,
    ut: Vec<f64>,
    uu: Vec<f64>,
}

impl Sums {
    fn zero(d: usize) -> Self {
        Sums {
            n: 0.0,
            t: vec![0.0; d],
            u: vec![0.0; d],
            tt: vec![0.0; d],
            ut: vec![0.0; d],
            uu: vec![0.0; d],
        }
    }
    /// The velocity's noise-weighted sum of squares about its mean: what no controller
    /// explains is measured against it.
    pub fn weighted_tss(&self, w: &[f64]) -> f64 {
        let n = self.n.max(1.0);
        (0..w.len())
            .map(|j| w[j] * (self.uu[j] - self.u[j] * self.u[j] / n))
            .sum()
    }
    /// The same samples with joint `j`'s angle shifted by `c` (a turn of a continuous joint).
    fn shifted(&self, j: usize, c: f64) -> Sums {
        let mut s = self.clone();
        s.tt[j] += 2.0 * c * self.t[j] + self.n * c * c;
        s.ut[j] += c * self.u[j];
        s.t[j] += self.n * c;
        s
    }
}

/// Prefix sums over the demo, so any range's sums cost O(d). Samples whose estimated
/// velocity spans a gap in the messages (a dropped burst, a stall) are left out: a finite
/// difference across a gap averages the motion over it, which no one controller explains.
pub struct Prefix {
    d: usize,
    /// Per joint mean angle, subtracted from θ.
    pub offset: Vec<f64>,
    /// Per sample: 5 sums per joint, then the count of samples kept.
    rows: Vec<f64>,
}

/// Samples whose velocity (a finite difference over ±`demo.velocity_half_window`) spans
/// an interval longer than 1.5 sample intervals.
pub fn across_gaps(demo: &Demo) -> Vec<bool> {
    let n = demo.len();
    let h = demo.velocity_half_window;
    if h == 0 || n < 2 {
        return vec![false; n];
    }
    let dt = demo.sample_interval();
    // gaps[i]: number of long intervals among the first i.
    let mut gaps = vec![0usize; n];
    for i in 1..n {
        gaps[i] = gaps[i - 1] + usize::from(demo.times[i] - demo.times[i - 1] > 1.5 * dt);
    }
    (0..n)
        .map(|t| {
            let (a, b) = (t.saturating_sub(h), (t + h).min(n - 1));
            gaps[b] > gaps[a]
        })
        .collect()
}

impl Prefix {
    pub fn new(demo: &Demo) -> Self {
        let (n, d) = (demo.len(), demo.dof());
        let offset: Vec<f64> = (0..d)
            .map(|j| (0..n).map(|t| demo.position(t)[j]).sum::<f64>() / n.max(1) as f64)
            .collect();
        let skip = across_gaps(demo);
        let w = 5 * d + 1;
        let mut rows = vec![0.0; (n + 1) * w];
        for t in 0..n {
            let (th, u) = (demo.position(t), demo.velocity(t));
            let (prev, cur) = rows.split_at_mut((t + 1) * w);
            let p = &prev[t * w..];
            let c = &mut cur[..w];
            c.copy_from_slice(&p[..w]);
            if skip[t] {
                continue;
            }
            for j in 0..d {
                let x = th[j] - offset[j];
                c[5 * j] += x;
                c[5 * j + 1] += u[j];
                c[5 * j + 2] += x * x;
                c[5 * j + 3] += u[j] * x;
                c[5 * j + 4] += u[j] * u[j];
            }
            c[5 * d] += 1.0;
        }
        Prefix { d, offset, rows }
    }

    /// Sums over samples `a..b`.
    pub fn range(&self, a: usize, b: usize) -> Sums {
        let d = self.d;
        let w = 5 * d + 1;
        let (pa, pb) = (
            &self.rows[a * w..(a + 1) * w],
            &self.rows[b * w..(b + 1) * w],
        );
        let mut s = Sums::zero(d);
        s.n = pb[5 * d] - pa[5 * d];
        for j in 0..d {
            s.t[j] = pb[5 * j] - pa[5 * j];
            s.u[j] = pb[5 * j + 1] - pa[5 * j + 1];
            s.tt[j] = pb[5 * j + 2] - pa[5 * j + 2];
            s.ut[j] = pb[5 * j + 3] - pa[5 * j + 3];
            s.uu[j] = pb[5 * j + 4] - pa[5 * j + 4];
        }
        s
    }

    /// `fit_single(&self.range(a, b), w, k_min).rss` without building the sums: the
    /// segment cost that merging, splitting and moving switches evaluate millions of times.
    pub fn single_rss(&self, a: usize, b: usize, w: &[f64], k_min: f64) -> f64 {
        let d = self.d;
        let stride = 5 * d + 1;
        let (pa, pb) = (
            &self.rows[a * stride..(a + 1) * stride],
            &self.rows[b * stride..(b + 1) * stride],
        );
        let n = (pb[5 * d] - pa[5 * d]).max(1.0);
        let (mut cuu, mut cut, mut ctt) = (0.0, 0.0, 0.0);
        for j in 0..d {
            let t = pb[5 * j] - pa[5 * j];
            let u = pb[5 * j + 1] - pa[5 * j + 1];
            let tt = pb[5 * j + 2] - pa[5 * j + 2];
            let ut = pb[5 * j + 3] - pa[5 * j + 3];
            let uu = pb[5 * j + 4] - pa[5 * j + 4];
            cuu += w[j] * (uu - u * u / n);
            cut += w[j] * (ut - u * t / n);
            ctt += w[j] * (tt - t * t / n);
        }
        single_rss_of(cuu, cut, ctt, k_min)
    }
}

/// The residual of the best single controller from the centred sums (see [`fit_single`]).
fn single_rss_of(cuu: f64, cut: f64, ctt: f64, k_min: f64) -> f64 {
    let k_free = if ctt > 0.0 { -cut / ctt } else { k_min };
    let k = k_free.max(k_min);
    (cuu + 2.0 * k * cut + k * k * ctt).max(0.0)
}

/// One segment's best controller: weighted residual sum of squares, gain and goal
/// (relative to the prefix offsets).
#[derive(Debug, Clone)]
pub struct Fit {
    pub rss: f64,
    pub gain: f64,
    pub goal: Vec<f64>,
}

/// Least squares of u_j = k (g_j − θ_j) with one gain k >= `k_min` for all joints and a
/// goal per joint, residuals weighted by `w` (1 / noise variance per joint).
pub fn fit_single(s: &Sums, w: &[f64], k_min: f64) -> Fit {
    let d = w.len();
    let n = s.n.max(1.0);
    let (mut cuu, mut cut, mut ctt) = (0.0, 0.0, 0.0);
    for j in 0..d {
        cuu += w[j] * (s.uu[j] - s.u[j] * s.u[j] / n);
        cut += w[j] * (s.ut[j] - s.u[j] * s.t[j] / n);
        ctt += w[j] * (s.tt[j] - s.t[j] * s.t[j] / n);
    }
    let k_free = if ctt > 0.0 { -cut / ctt } else { k_min };
    let k = k_free.max(k_min);
    let rss = (cuu + 2.0 * k * cut + k * k * ctt).max(0.0);
    let goal = (0..d).map(|j| s.t[j] / n + s.u[j] / n / k).collect();
    Fit { rss, gain: k, goal }
}

/// The best gain and residual of one segment for a given goal.
pub fn rss_at_goal(s: &Sums, goal: &[f64], w: &[f64], k_min: f64) -> (f64, f64) {
    let (mut num, mut den, mut uu) = (0.0, 0.0, 0.0);
    for j in 0..w.len() {
        let g = goal[j];
        num += w[j] * (g * s.u[j] - s.ut[j]);
        den += w[j] * (s.n * g * g - 2.0 * g * s.t[j] + s.tt[j]);
        uu += w[j] * s.uu[j];
    }
    let k = if den > 0.0 {
        (num / den).max(k_min)
    } else {
        k_min
    };
    ((uu + k * k * den - 2.0 * k * num).max(0.0), k)
}

/// The shared-goal fit of several segments: one goal, a gain per segment, by
/// alternating least squares from `start` (a warm start converges in a few rounds).
/// Returns the residual sum, the gains and the goal.
pub fn fit_shared(
    segs: &[&Sums],
    w: &[f64],
    k_min: f64,
    start: &[f64],
) -> (f64, Vec<f64>, Vec<f64>) {
    let d = w.len();
    // The sums side by side (t, u, tt, ut per joint), and each segment's Σ w uu, which no
    // round changes: the same arithmetic as `rss_at_goal`, in the same order.
    let mut rows = Vec::with_capacity(segs.len() * 4 * d);
    let mut uu_w = Vec::with_capacity(segs.len());
    for s in segs {
        let mut uu = 0.0;
        for j in 0..d {
            rows.extend_from_slice(&[s.t[j], s.u[j], s.tt[j], s.ut[j]]);
            uu += w[j] * s.uu[j];
        }
        uu_w.push(uu);
    }
    let at_goal = |i: usize, goal: &[f64]| -> (f64, f64) {
        let (row, n) = (&rows[i * 4 * d..(i + 1) * 4 * d], segs[i].n);
        let (mut num, mut den) = (0.0, 0.0);
        for j in 0..d {
            let (g, t, u, tt, ut) = (
                goal[j],
                row[4 * j],
                row[4 * j + 1],
                row[4 * j + 2],
                row[4 * j + 3],
            );
            num += w[j] * (g * u - ut);
            den += w[j] * (n * g * g - 2.0 * g * t + tt);
        }
        let k = if den > 0.0 {
            (num / den).max(k_min)
        } else {
            k_min
        };
        ((uu_w[i] + k * k * den - 2.0 * k * num).max(0.0), k)
    };
    let mut goal = start.to_vec();
    let mut gains: Vec<f64> = (0..segs.len()).map(|i| at_goal(i, &goal).1).collect();
    let mut rss = f64::INFINITY;
    let mut num = vec![0.0; d];
    for _ in 0..50 {
        // Goal given gains.
        num.iter_mut().for_each(|x| *x = 0.0);
        let mut den = 0.0;
        for (i, &k) in gains.iter().enumerate() {
            let (row, kk) = (&rows[i * 4 * d..(i + 1) * 4 * d], k * k);
            for j in 0..d {
                num[j] += k * row[4 * j + 1] + kk * row[4 * j];
            }
            den += kk * segs[i].n;
        }
        for j in 0..d {
            goal[j] = num[j] / den;
        }
        // Gains given the goal, and the residual they leave.
        let mut total = 0.0;
        for (i, k) in gains.iter_mut().enumerate() {
            let (r, best) = at_goal(i, &goal);
            *k = best;
            total += r;
        }
        let done = total >= rss * (1.0 - 1e-9) - 1e-6;
        rss = rss.min(total);
        if done {
            break;
        }
    }
    (rss, gains, goal)
}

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

/// Samples `a..b` without `halo` at each end, when the segment is long enough to spare them.
fn inner(a: usize, b: usize, halo: usize) -> (usize, usize) {
    if b - a > 2 * halo + 2 {
        (a + halo, b - halo)
    } else {
        (a, b)
    }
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

#[derive(Clone)]
struct Model<'a> {
    prefix: &'a Prefix,
    w: Vec<f64>,
    k_min: f64,
    /// Evidence per unit of weighted squared residual (autocorrelation correction).
    evidence: f64,
    /// BIC penalty per parameter.
    penalty: f64,
    halo: usize,
}

impl Model<'_> {
    fn rss(&self, a: usize, b: usize) -> f64 {
        let (a, b) = inner(a, b, self.halo);
        self.prefix.single_rss(a, b, &self.w, self.k_min)
    }
    /// BIC change when segments a..m and m..b become one controller (negative: merge).
    fn merge_gain(&self, a: usize, m: usize, b: usize) -> f64 {
        let d = self.w.len() as f64;
        self.evidence * 0.5 * (self.rss(a, b) - self.rss(a, m) - self.rss(m, b))
            - 0.5 * (d + 1.0) * self.penalty
    }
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

struct Group {
    /// The merges that made the group (see [`Merged`]); a single segment's is its index.
    tree: u32,
    members: Vec<usize>,
    rss: f64,
    goal: Vec<f64>,
    /// Fisher information of the goal (d x d), the gains profiled out: the curvature of
    /// the group's residual sum around its goal.
    info: DMatrix<f64>,
}

/// The information a segment's fit carries about its goal: JᵀWJ for (goal, gain) with
/// the gain profiled out (Schur complement), plus a ridge so that a segment that says
/// nothing about a direction still gives an invertible matrix.
fn segment_info(s: &Sums, fit: &Fit, w: &[f64]) -> DMatrix<f64> {
    let d = w.len();
    let k = fit.gain;
    let mut info = DMatrix::zeros(d, d);
    let mut cross = vec![0.0; d];
    let mut kk = 0.0;
    for j in 0..d {
        let g = fit.goal[j];
        info[(j, j)] = w[j] * k * k * s.n;
        cross[j] = w[j] * k * (s.n * g - s.t[j]);
        kk += w[j] * (s.n * g * g - 2.0 * g * s.t[j] + s.tt[j]);
    }
    if kk > 0.0 {
        for a in 0..d {
            for b in 0..d {
                info[(a, b)] -= cross[a] * cross[b] / kk;
            }
        }
    }
    for j in 0..d {
        info[(j, j)] += 1e-9 * w[j] * k * k * s.n.max(1.0);
    }
    info
}

/// A segment's sums moved by whole turns on continuous joints so that its goal sits by
/// `anchor` (borrowed when no move is needed).
fn aligned_to<'s>(
    s: &'s Sums,
    own_goal: &[f64],
    anchor: &[f64],
    continuous: &[bool],
) -> std::borrow::Cow<'s, Sums> {
    let tau = std::f64::consts::TAU;
    let mut out = std::borrow::Cow::Borrowed(s);
    for (j, &c) in continuous.iter().enumerate() {
        if c {
            let turns = ((anchor[j] - own_goal[j]) / tau).round();
            if turns != 0.0 {
                out = std::borrow::Cow::Owned(out.shifted(j, turns * tau));
            }
        }
    }
    out
}

/// The exact shared-goal fit of these segments, from `anchor`: (rss, goal).
fn shared_rss(
    members: &[usize],
    sums: &[Sums],
    fits: &[Fit],
    model: &Model,
    continuous: &[bool],
    anchor: &[f64],
) -> (f64, Vec<f64>) {
    let all: Vec<std::borrow::Cow<Sums>> = members
        .iter()
        .map(|&m| aligned_to(&sums[m], &fits[m].goal, anchor, continuous))
        .collect();
    let refs: Vec<&Sums> = all.iter().map(|c| c.as_ref()).collect();
    let (rss, _, goal) = fit_shared(&refs, &model.w, model.k_min, anchor);
    (rss, goal)
}

/// `b`'s goal moved by whole turns onto `a`'s on continuous joints.
fn turned_onto(a: &[f64], b: &[f64], continuous: &[bool]) -> Vec<f64> {
    let tau = std::f64::consts::TAU;
    (0..a.len())
        .map(|j| {
            if continuous.get(j) == Some(&true) {
                b[j] + ((a[j] - b[j]) / tau).round() * tau
            } else {
                b[j]
            }
        })
        .collect()
}

/// Groups up to this many are all weighed for every segment when reassigning.
const REASSIGN_ALL_UP_TO: usize = 64;
/// Only near pairs are tried (by goal distance in noise units), which keeps long demos
/// with thousands of segments tractable.
const NEAREST: usize = 12;

/// Greedy merging can put a segment in the wrong group early on: move each segment to
/// the group whose goal explains it best (with its own best gain), as K-means
/// reassigns points, then refit the groups that changed; until none moves.
fn reassign(
    groups: &mut Vec<Group>,
    sums: &[Sums],
    fits: &[Fit],
    infos: &[DMatrix<f64>],
    model: &Model,
    continuous: &[bool],
) {
    let any_continuous = continuous.iter().any(|&c| c);
    for _ in 0..5 {
        // With many groups (a log the proportional model cuts into thousands of pieces),
        // each segment is weighed against the nearest groups to its own goal only, as the
        // merging above was: the far ones never fit it better.
        let index = (groups.len() > REASSIGN_ALL_UP_TO).then(|| {
            super::near::NearIndex::new(
                groups.iter().map(|g| g.goal.clone()).collect(),
                &model.w,
                continuous,
            )
        });
        let visits: Vec<(usize, usize)> = groups
            .iter()
            .enumerate()
            .flat_map(|(gi, g)| g.members.iter().map(move |&seg| (gi, seg)))
            .collect();
        let groups_ref = &*groups;
        let destination = |&(gi, seg): &(usize, usize)| -> usize {
            // On continuous joints the segment's own angle decides the turn.
            let own: Vec<f64> = sums[seg]
                .t
                .iter()
                .map(|t| t / sums[seg].n.max(1.0))
                .collect();
            let mut turned = vec![0.0; own.len()];
            let mut cost = |h: &Group| {
                let goal: &[f64] = if any_continuous {
                    turned = turned_onto(&own, &h.goal, continuous);
                    &turned
                } else {
                    &h.goal
                };
                rss_at_goal(&sums[seg], goal, &model.w, model.k_min).0
            };
            let here = cost(&groups_ref[gi]);
            let candidates: Vec<usize> = match &index {
                None => (0..groups_ref.len()).collect(),
                Some(index) => {
                    let mut c = index.nearest(&fits[seg].goal, NEAREST, None);
                    c.push(gi);
                    c.sort_unstable();
                    c.dedup();
                    c
                }
            };
            let best = candidates
                .into_iter()
                .map(|hi| {
                    (
                        hi,
                        if hi == gi {
                            here
                        } else {
                            cost(&groups_ref[hi])
                        },
                    )
                })
                .min_by(|x, y| x.1.total_cmp(&y.1).then(x.0.cmp(&y.0)))
                .expect("a group");
            // Only a clear improvement moves a segment, so ties never oscillate.
            if best.1 < here - 1e-9 * (1.0 + here.abs()) {
                best.0
            } else {
                gi
            }
        };
        use rayon::prelude::*;
        let to: Vec<usize> = visits
            .par_iter()
            .with_min_len(64)
            .map(destination)
            .collect();
        let mut moved = false;
        let mut members: Vec<Vec<usize>> = vec![Vec::new(); groups.len()];
        for (&(gi, seg), &to) in visits.iter().zip(&to) {
            moved |= to != gi;
            members[to].push(seg);
        }
        if !moved {
            break;
        }
        let mut next = Vec::new();
        for (g, m) in groups.iter().zip(members) {
            if m.is_empty() {
                continue;
            }
            let (rss, goal) = shared_rss(&m, sums, fits, model, continuous, &g.goal);
            let info = m
                .iter()
                .fold(DMatrix::zeros(goal.len(), goal.len()), |acc, &i| {
                    acc + &infos[i]
                });
            next.push(Group {
                tree: NO_TREE,
                members: m,
                rss,
                goal,
                info,
            });
        }
        *groups = next;
    }
}

/// What a merge of two groups into one goal may cost (in log-likelihood units) and still
/// be taken: the BIC penalty of a goal's d parameters, or, for groups of many visits,
/// one unit per goal coordinate per visit, whichever is larger. With hard assignments
/// the best split of one goal's many visits always looks better by a margin that grows
/// with the number of visits (the classification likelihood's known bias towards more
/// clusters); two goals that a single visit cannot tell apart are one controller.
fn merge_allowance(d: f64, visits: usize, penalty: f64) -> f64 {
    (0.5 * d * penalty).max(0.5 * d * visits as f64)
}

/// The candidate merges of the grouping: each pair's BIC change, the best first (ties:
/// the lower pair), and each group's partners, so that a merge finds its pairs at once.
struct Pairs {
    gain: std::collections::BTreeMap<(usize, usize), f64>,
    by_gain: std::collections::BTreeSet<(Ordered, (usize, usize))>,
    partners: Vec<Vec<usize>>,
}

impl Pairs {
    fn new(groups: usize) -> Self {
        Pairs {
            gain: Default::default(),
            by_gain: Default::default(),
            partners: vec![Vec::new(); groups],
        }
    }
    fn insert(&mut self, key: (usize, usize), g: f64) {
        if let Some(old) = self.gain.insert(key, g) {
            self.by_gain.remove(&(Ordered(old), key));
        } else {
            self.partners[key.0].push(key.1);
            self.partners[key.1].push(key.0);
        }
        self.by_gain.insert((Ordered(g), key));
    }
    fn best(&self) -> Option<((usize, usize), f64)> {
        self.by_gain.first().map(|&(g, key)| (key, g.0))
    }
    /// Remove every pair with `a` or `b` in it; the other groups of those pairs, but for
    /// `a` and `b` themselves.
    fn take_involving(&mut self, a: usize, b: usize) -> Vec<usize> {
        let mut out = Vec::new();
        for x in [a, b] {
            for y in std::mem::take(&mut self.partners[x]) {
                let key = (x.min(y), x.max(y));
                if let Some(g) = self.gain.remove(&key) {
                    self.by_gain.remove(&(Ordered(g), key));
                    if y != a && y != b {
                        out.push(y);
                    }
                }
            }
        }
        out
    }
}

/// Merges of small groups are fitted exactly; beyond this many visits, by the quadratic
/// (information) approximation of each group's residual around its goal, which costs
/// O(d³) whatever the groups' sizes, so long demos stay linear in length.
const EXACT_UP_TO: usize = 24;

/// What fitting a merge of two groups needs: the segments' sums and fits, the model and
/// which joints are continuous.
struct Merging<'a> {
    sums: &'a [Sums],
    fits: &'a [Fit],
    model: &'a Model<'a>,
    continuous: &'a [bool],
    merged: &'a Merged,
}

/// A group made by reassignment, not by merges: never merged again.
const NO_TREE: u32 = u32::MAX;
/// Merged fits kept at most: beyond, fits are made again. About a hundred bytes each, so
/// tens of megabytes at worst; the slowest tuning demo (065-z1-mixed-469hz) keeps 37,644.
const MERGED_KEPT: usize = 1 << 19;

/// The fits of merges already made, kept across the groupings of one segmentation. A
/// group's goal and residual depend only on the merges that made it (its tree: which
/// two groups, in which order), not on the evidence scale a grouping weighs them by, so
/// each grouping after the first finds most of its merges' fits here.
#[derive(Default)]
struct Merged {
    inner: std::sync::Mutex<MergedInner>,
    /// The pairs of single segments the groupings start from.
    first_keys: std::sync::OnceLock<Vec<(usize, usize)>>,
}

#[derive(Default)]
struct MergedInner {
    /// The tree made by merging tree b into tree a.
    trees: std::collections::HashMap<(u32, u32), u32>,
    /// That merge's residual and goal.
    fits: std::collections::HashMap<(u32, u32), (f64, Vec<f64>)>,
}

impl Merged {
    fn fit(&self, a: u32, b: u32) -> Option<(f64, Vec<f64>)> {
        if a == NO_TREE || b == NO_TREE {
            return None;
        }
        self.inner.lock().ok()?.fits.get(&(a, b)).cloned()
    }
    fn keep(&self, a: u32, b: u32, fit: (f64, &[f64])) {
        if a == NO_TREE || b == NO_TREE {
            return;
        }
        if let Ok(mut inner) = self.inner.lock() {
            if inner.fits.len() < MERGED_KEPT {
                inner.fits.insert((a, b), (fit.0, fit.1.to_vec()));
            }
        }
    }
    /// The tree of b merged into a; new trees are numbered after `first_free`.
    fn tree(&self, a: u32, b: u32, first_free: u32) -> u32 {
        if a == NO_TREE || b == NO_TREE {
            return NO_TREE;
        }
        let Ok(mut inner) = self.inner.lock() else {
            return NO_TREE;
        };
        let next = first_free + inner.trees.len() as u32;
        *inner.trees.entry((a, b)).or_insert(next)
    }
}

impl Merging<'_> {
    /// The merged group's residual, goal and information.
    fn merged_fit(&self, a: &Group, b: &Group) -> (f64, Vec<f64>, DMatrix<f64>) {
        let info = &a.info + &b.info;
        if let Some((rss, goal)) = self.merged.fit(a.tree, b.tree) {
            return (rss, goal, info);
        }
        let (rss, goal) = self.fresh_fit(a, b, &info);
        self.merged.keep(a.tree, b.tree, (rss, &goal));
        (rss, goal, info)
    }

    fn fresh_fit(&self, a: &Group, b: &Group, info: &DMatrix<f64>) -> (f64, Vec<f64>) {
        let gb = turned_onto(&a.goal, &b.goal, self.continuous);
        let rhs = &a.info * DVector::from_column_slice(&a.goal)
            + &b.info * DVector::from_column_slice(&gb);
        let goal: Vec<f64> = match info.clone().lu().solve(&rhs) {
            Some(g) => g.iter().copied().collect(),
            None => a.goal.clone(),
        };
        if a.members.len() + b.members.len() <= EXACT_UP_TO {
            let members: Vec<usize> = a.members.iter().chain(&b.members).copied().collect();
            let (rss, goal) = shared_rss(
                &members,
                self.sums,
                self.fits,
                self.model,
                self.continuous,
                &goal,
            );
            return (rss, goal);
        }
        let diff = DVector::from_iterator(a.goal.len(), a.goal.iter().zip(&gb).map(|(x, y)| x - y));
        // (I_a⁻¹ + I_b⁻¹)⁻¹ = I_a (I_a + I_b)⁻¹ I_b
        let cost = match info.clone().lu().solve(&(&b.info * &diff)) {
            Some(x) => (diff.transpose() * &a.info * x)[(0, 0)].max(0.0),
            None => f64::INFINITY,
        };
        (a.rss + b.rss + cost, goal)
    }

    /// The change in BIC a merge makes (negative: the merge is worth it).
    fn gain_of(&self, x: &Group, y: &Group) -> f64 {
        let d = self.model.w.len() as f64;
        let (rss, _, _) = self.merged_fit(x, y);
        self.model.evidence * 0.5 * (rss - x.rss - y.rss)
            - merge_allowance(d, x.members.len() + y.members.len(), self.model.penalty)
    }

    fn bic(&self, alive: &[Option<Group>], count: usize) -> f64 {
        let d = self.model.w.len() as f64;
        self.model.evidence * 0.5 * alive.iter().flatten().map(|g| g.rss).sum::<f64>()
            + 0.5 * d * count as f64 * self.model.penalty
    }

    /// Each group's pairs with its nearest groups, and their BIC change.
    fn first_pairs(&self, alive: &[Option<Group>], near: &super::near::NearIndex) -> Pairs {
        use rayon::prelude::*;
        let mut pairs = Pairs::new(alive.len());
        // The single segments' goals are the same in every grouping: so are their pairs.
        let keys = self.merged.first_keys.get_or_init(|| {
            let mut keys: Vec<(usize, usize)> = (0..alive.len())
                .into_par_iter()
                .with_min_len(64)
                .flat_map_iter(|a| {
                    near.nearest(near.goal(a), NEAREST, Some(a))
                        .into_iter()
                        .map(move |b| (a.min(b), a.max(b)))
                })
                .collect();
            keys.sort_unstable();
            keys.dedup();
            keys
        });
        let gains: Vec<f64> = keys
            .par_iter()
            .with_min_len(16)
            .map(|key| {
                self.gain_of(
                    alive[key.0].as_ref().unwrap(),
                    alive[key.1].as_ref().unwrap(),
                )
            })
            .collect();
        for (&key, g) in keys.iter().zip(gains) {
            pairs.insert(key, g);
        }
        pairs
    }

    /// Merge b into a, then refit every pair that involved a or b against the merged
    /// group, and give it its own nearest neighbours.
    fn merge(
        &self,
        alive: &mut [Option<Group>],
        near: &mut super::near::NearIndex,
        pairs: &mut Pairs,
        (a, b): (usize, usize),
    ) {
        let gb = alive[b].take().expect("alive");
        let (rss, goal, info) = self.merged_fit(alive[a].as_ref().unwrap(), &gb);
        let ga = alive[a].as_mut().unwrap();
        ga.tree = self.merged.tree(ga.tree, gb.tree, self.sums.len() as u32);
        ga.members.extend(gb.members);
        ga.rss = rss;
        ga.goal = goal.clone();
        ga.info = info;
        near.remove(b);
        near.set(a, goal);
        let mut partners = pairs.take_involving(a, b);
        // Those, and the merged group's own nearest, but only the nearest of them all:
        // far groups were never going to merge with it, and refitting them all would make
        // the cost grow with the square of the number of visits.
        partners.extend(near.nearest(near.goal(a), NEAREST, Some(a)));
        partners.sort_unstable();
        partners.dedup();
        let merged = alive[a].as_ref().unwrap();
        partners.sort_by(|&x, &y| {
            near.distance(&merged.goal, &alive[x].as_ref().unwrap().goal)
                .total_cmp(&near.distance(&merged.goal, &alive[y].as_ref().unwrap().goal))
                .then(x.cmp(&y))
        });
        partners.truncate(NEAREST);
        for x in partners {
            let key = (a.min(x), a.max(x));
            let g = self.gain_of(
                alive[key.0].as_ref().unwrap(),
                alive[key.1].as_ref().unwrap(),
            );
            pairs.insert(key, g);
        }
    }
}

/// Agglomerative grouping of segments into shared-goal controllers: merge the pair that
/// lowers BIC most until no merge lowers it.
fn group(
    sums: &[Sums],
    fits: &[Fit],
    model: &Model,
    continuous: &[bool],
    merged: &Merged,
    tell: super::Tell,
) -> (Vec<usize>, Vec<Vec<f64>>, Vec<Option<f64>>) {
    let s = sums.len();
    let merging = Merging {
        sums,
        fits,
        model,
        continuous,
        merged,
    };
    let infos: Vec<DMatrix<f64>> = sums
        .iter()
        .zip(fits)
        .map(|(s, f)| segment_info(s, f, &model.w))
        .collect();
    // Groups keep their index; merged-away ones become None.
    let mut alive: Vec<Option<Group>> = (0..s)
        .map(|i| {
            Some(Group {
                tree: i as u32,
                members: vec![i],
                rss: fits[i].rss,
                goal: fits[i].goal.clone(),
                info: infos[i].clone(),
            })
        })
        .collect();
    let mut bic = vec![None; s];
    if s > 0 {
        bic[s - 1] = Some(merging.bic(&alive, s));
    }
    let mut near = super::near::NearIndex::new(
        alive.iter().flatten().map(|g| g.goal.clone()).collect(),
        &model.w,
        continuous,
    );
    // Candidate pairs and their BIC change, kept between merges: a merge only changes the
    // pairs of the group it makes.
    let mut pairs = merging.first_pairs(&alive, &near);
    let mut count = alive.len();
    while count > 1 {
        let Some((pair, gain)) = pairs.best() else {
            break;
        };
        if gain >= 0.0 {
            break;
        }
        merging.merge(&mut alive, &mut near, &mut pairs, pair);
        count -= 1;
        if count.is_multiple_of(64) {
            // Most merges are done before the reassignment, whose cost is a fraction.
            tell.done(0.9 * (s - count) as f64 / s.max(1) as f64);
        }
        bic[count - 1] = Some(merging.bic(&alive, count));
    }
    // Exact fits of the groups found, then single segments moved where they fit best.
    let mut groups: Vec<Group> = alive
        .into_iter()
        .flatten()
        .map(|mut g| {
            if g.members.len() > EXACT_UP_TO {
                (g.rss, g.goal) = shared_rss(&g.members, sums, fits, model, continuous, &g.goal);
            }
            g
        })
        .collect();
    reassign(&mut groups, sums, fits, &infos, model, continuous);
    let (labels, goals) = labels_by_first_appearance(&groups, s);
    (labels, goals, bic)
}

fn labels_by_first_appearance(groups: &[Group], segments: usize) -> (Vec<usize>, Vec<Vec<f64>>) {
    let mut of_segment = vec![0usize; segments];
    for (gi, g) in groups.iter().enumerate() {
        for &m in &g.members {
            of_segment[m] = gi;
        }
    }
    let mut order: Vec<usize> = Vec::new();
    for &g in &of_segment {
        if !order.contains(&g) {
            order.push(g);
        }
    }
    let labels = of_segment
        .iter()
        .map(|g| order.iter().position(|o| o == g).unwrap())
        .collect();
    let goals = order.iter().map(|&g| groups[g].goal.clone()).collect();
    (labels, goals)
}
