//! Sufficient statistics of the controller model over a stretch of samples, and the
//! least-squares fits of one controller (goal and gain) or of several stretches sharing
//! one goal, with their residuals.

use crate::log::Demo;

/// Running sums of one stretch of samples, per joint: n, Σθ, Σu, Σθ², Σuθ, Σu². θ is
/// taken relative to the joint's mean over the demo, for precision.
#[derive(Debug, Clone)]
pub struct Sums {
    pub n: f64,
    pub(super) t: Vec<f64>,
    u: Vec<f64>,
    pub(super) tt: Vec<f64>,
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
    pub(super) fn shifted(&self, j: usize, c: f64) -> Sums {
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
pub(super) fn single_rss_of(cuu: f64, cut: f64, ctt: f64, k_min: f64) -> f64 {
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

/// Samples `a..b` without `halo` at each end, when the segment is long enough to spare them.
pub(super) fn inner(a: usize, b: usize, halo: usize) -> (usize, usize) {
    if b - a > 2 * halo + 2 {
        (a + halo, b - halo)
    } else {
        (a, b)
    }
}

#[derive(Clone)]
pub(super) struct Model<'a> {
    pub(super) prefix: &'a Prefix,
    pub(super) w: Vec<f64>,
    pub(super) k_min: f64,
    /// Evidence per unit of weighted squared residual (autocorrelation correction).
    pub(super) evidence: f64,
    /// BIC penalty per parameter.
    pub(super) penalty: f64,
    pub(super) halo: usize,
}

impl Model<'_> {
    pub(super) fn rss(&self, a: usize, b: usize) -> f64 {
        let (a, b) = inner(a, b, self.halo);
        self.prefix.single_rss(a, b, &self.w, self.k_min)
    }
    /// BIC change when segments a..m and m..b become one controller (negative: merge).
    pub(super) fn merge_gain(&self, a: usize, m: usize, b: usize) -> f64 {
        let d = self.w.len() as f64;
        self.evidence * 0.5 * (self.rss(a, b) - self.rss(a, m) - self.rss(m, b))
            - 0.5 * (d + 1.0) * self.penalty
    }
}
