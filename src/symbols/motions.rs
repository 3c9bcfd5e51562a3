//! Motions between rests. Trajectory controllers and planners (minimum-jerk,
//! trapezoidal, lagging servos, via-point paths) do not follow the proportional law:
//! fitted to u = k (g − θ), one such move becomes many controllers whose goals lie far
//! beyond where it ends. What they share with proportional control is that a move ends
//! where the arm comes to rest. So when a demonstration comes to rest between its moves,
//! each move and the rest after it is one controller whose goal is where it rested, a
//! rest is never a controller of its own, and a switch inside a move is kept only where
//! the velocity jumps (a proportional controller switching on the fly does that; a
//! planner's smooth profile never does). Goals are then grouped by where they are.
//! Demonstrations that never rest keep the proportional segmentation unchanged.
//!
//! Every scale here is read off the log: speeds relative to the joint's own fast speeds,
//! noise from the positions, goal repeatability relative to the joint's range.

mod places;
mod stats;

use super::segments::{fit_single, rss_at_goal, Prefix, Segmentation};
use crate::log::{velocity, Demo};
pub use places::{by_first_appearance, group_goals, group_with_anchors, GAP_RATIO};
pub(super) use stats::{peaks_beside, quantile};

/// Below this share of a joint's fast speed (95th percentile) the arm counts as still...
pub const STILL_SHARE: f64 = 0.05;
/// ...and it is moving again above this share (hysteresis, so noise does not chatter).
pub const MOVING_SHARE: f64 = 0.10;
/// A speed minimum below this share of the peaks on either side is a stop, rest or not.
pub const STOP_RATIO: f64 = 0.15;
/// The velocity noise aimed for when reading rests, as a share of fast speeds, and the
/// widest half-window allowed for it.
pub const REST_NOISE_SHARE: f64 = 0.005;
pub const REST_MAX_HALF_WINDOW_S: f64 = 0.1;
/// A velocity change at a candidate switch of at least this share of the velocity on
/// either side (in units of each joint's fast speed), beyond what the acceleration on
/// either side explains, is a switch.
pub const JUMP_SHARE: f64 = 0.5;
/// Visits to one goal are taken to scatter by at least this share of each joint's range
/// of motion (more when the visits themselves say so).
pub const REPEATABILITY_SHARE: f64 = 0.01;
/// A segment moves a joint when its goal is this share of the joint's range in the log
/// from where the segment began.
pub const ARM_MOVE_SHARE: f64 = 0.05;

/// Where the arm is at rest: samples `start..end`; `end` is where it sets off again.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Rest {
    pub start: usize,
    pub end: usize,
}

/// What the motion of a demo looks like.
#[derive(Debug, Clone, serde::Serialize)]
pub struct MotionProfile {
    /// Per joint, the fast speed (95th percentile of |velocity|) its shares refer to.
    pub fast_speed: Vec<f64>,
    /// The fast speed of the velocity vector (95th percentile of its norm).
    pub fast_norm: f64,
    /// Per joint, whether it moves beyond its noise at all.
    pub moving: Vec<bool>,
    /// Per joint, its range of motion in the demo.
    pub range: Vec<f64>,
    /// Per joint, the position noise read off the log.
    pub position_noise: Vec<f64>,
    /// Where every modelled joint is still.
    pub rests: Vec<Rest>,
    /// Joints that rest apart (the arm's, then any end joints'), and each group's rests.
    pub groups: Vec<Vec<usize>>,
    pub group_rests: Vec<Vec<Rest>>,
    /// Stops without a rest: speed minima far below the moves on either side.
    pub stops: Vec<usize>,
    /// The speed share at the log's last sample.
    pub end_share: f64,
    /// Samples either side in the velocity estimate used here.
    pub half_window: usize,
    /// The demo's median sample interval, found once (it sorts every interval).
    pub sample_interval: f64,
}

impl MotionProfile {
    /// A rest the demo starts in (a park pose): it belongs to the first move. The velocity
    /// estimate's window blurs the first samples, so "starts" allows for it.
    pub fn is_initial(&self, r: &Rest) -> bool {
        r.start <= self.half_window + 1
    }
    /// A rest the demo ends in.
    pub fn is_final(&self, r: &Rest, n: usize) -> bool {
        r.end + self.half_window + 1 >= n
    }
    /// Rests between moves: not the one the demo starts in, nor one it ends in.
    pub fn inner_rests(&self, n: usize) -> impl Iterator<Item = &Rest> {
        self.rests
            .iter()
            .filter(move |r| !self.is_initial(r) && !self.is_final(r, n))
    }
    /// Where a move sets off: from an inner rest of any joint group, or from a stop.
    pub fn departures(&self, n: usize) -> Vec<usize> {
        let mut out: Vec<usize> = self
            .group_rests
            .iter()
            .flatten()
            .filter(|r| !self.is_final(r, n))
            // A group's rest from the start ends the park rest only when nothing moved
            // during it; a gripper that waits while the arm moves sets off a move of its own.
            .filter(|r| {
                !self.is_initial(r)
                    || !self
                        .rests
                        .iter()
                        .any(|p| self.is_initial(p) && p.end + self.half_window + 1 >= r.end)
            })
            .map(|r| r.end)
            .chain(self.stops.iter().copied())
            .collect();
        out.sort_unstable();
        // One departure where groups set off together.
        let margin = self.half_window + 1;
        let mut kept: Vec<usize> = Vec::new();
        for d in out {
            if kept.last().is_none_or(|&k| d > k + margin) {
                kept.push(d);
            }
        }
        kept
    }
}

/// Read the demo's rests. Velocities come from the positions (whatever the messages say),
/// so that rests are found the same way with and without velocity fields.
pub fn profile(demo: &Demo) -> MotionProfile {
    let (n, d) = (demo.len(), demo.dof());
    // Rests are read off a smoother estimate than the one the filter uses: a switch's
    // exact sample matters less here than telling a rest from a slow move.
    let est = velocity::estimate_with(
        &demo.times,
        &demo.positions,
        d,
        REST_NOISE_SHARE,
        REST_MAX_HALF_WINDOW_S,
        0.0,
    );
    let v = &est.velocities;
    let dt = demo.sample_interval();
    let h = est.half_window as f64;
    let fast_speed: Vec<f64> = (0..d)
        .map(|j| quantile((0..n).map(|t| v[t * d + j].abs()).collect(), 0.95))
        .collect();
    let range: Vec<f64> = (0..d)
        .map(|j| {
            let (lo, hi) = (0..n)
                .map(|t| demo.position(t)[j])
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                    (a.min(x), b.max(x))
                });
            if n == 0 {
                0.0
            } else {
                hi - lo
            }
        })
        .collect();
    let moving: Vec<bool> = (0..d)
        .map(|j| {
            let slope_sd =
                est.position_noise[j] / (dt * (h * (h + 1.0) * (2.0 * h + 1.0) / 3.0).sqrt());
            fast_speed[j] > 10.0 * slope_sd
                && range[j] > 20.0 * est.position_noise[j]
                && fast_speed[j] > 0.0
        })
        .collect();
    let share_of = |joints: &[usize], t: usize| -> f64 {
        joints
            .iter()
            .filter(|&&j| moving[j])
            .map(|&j| v[t * d + j].abs() / fast_speed[j])
            .fold(0.0, f64::max)
    };
    let all: Vec<usize> = (0..d).collect();
    let shares: Vec<f64> = (0..n).map(|t| share_of(&all, t)).collect();
    let fast_norm = quantile(
        (0..n)
            .map(|t| {
                (0..d)
                    .filter(|&j| moving[j])
                    .map(|j| v[t * d + j].powi(2))
                    .sum::<f64>()
                    .sqrt()
            })
            .collect(),
        0.95,
    );
    let rests = rests_of(&demo.times, &shares);
    // The arm's joints and the end joints (a gripper) rest apart: a gripper closes while
    // the arm holds still.
    let arm = demo.arm_dof().min(d);
    let groups: Vec<Vec<usize>> = if arm < d && (arm..d).any(|j| moving[j]) {
        vec![(0..arm).collect(), (arm..d).collect()]
    } else {
        vec![all.clone()]
    };
    let group_rests: Vec<Vec<Rest>> = if groups.len() == 1 {
        vec![rests.clone()]
    } else {
        groups
            .iter()
            .map(|g| {
                rests_of(
                    &demo.times,
                    &(0..n).map(|t| share_of(g, t)).collect::<Vec<_>>(),
                )
            })
            .collect()
    };
    let stops = stops_between(&shares, &rests);
    let mut prof = MotionProfile {
        fast_speed,
        fast_norm,
        moving,
        range,
        position_noise: est.position_noise,
        rests,
        groups,
        group_rests,
        stops,
        end_share: shares.last().copied().unwrap_or(0.0),
        half_window: est.half_window,
        sample_interval: dt,
    };
    // A proportional controller switching on the fly also slows to a minimum, but its
    // velocity jumps there: that is a switch for the proportional reading, not a stop.
    // A stop beside a group's rest is that rest's arrival or departure, seen in the other
    // group's speed (an arm arriving as the gripper sets off): not a stop of its own.
    let near = (2 * (prof.half_window + 1)).max((0.05 / dt).round() as usize);
    let stops = std::mem::take(&mut prof.stops);
    prof.stops = stops
        .into_iter()
        .filter(|&s| {
            !prof
                .group_rests
                .iter()
                .flatten()
                .any(|r| s.abs_diff(r.start) <= near || s.abs_diff(r.end) <= near)
        })
        .filter(|&s| !velocity_jumps(demo, &prof, s))
        .collect();
    prof
}

/// Rests of a speed-share series: below [`STILL_SHARE`] until above [`MOVING_SHARE`].
fn rests_of(times: &[f64], shares: &[f64]) -> Vec<Rest> {
    let mut rests = Vec::new();
    if shares.iter().all(|s| *s == 0.0) {
        return rests;
    }
    let mut still_from: Option<usize> = None;
    for t in 0..shares.len() {
        match still_from {
            None if shares[t] < STILL_SHARE => still_from = Some(t),
            Some(a) if shares[t] > MOVING_SHARE => {
                rests.push(Rest {
                    start: a,
                    end: departure(times, shares, a, t),
                });
                still_from = None;
            }
            _ => {}
        }
    }
    if let Some(a) = still_from {
        rests.push(Rest {
            start: a,
            end: shares.len(),
        });
    }
    rests
}

/// Where the arm stops without resting: a speed minimum far below the peaks of the moves
/// on either side (a move that ends as the next begins; a lagging servo that never quite
/// settles). The deepest first, then within the parts it leaves.
fn stops_between(shares: &[f64], rests: &[Rest]) -> Vec<usize> {
    let n = shares.len();
    let mut moving: Vec<(usize, usize)> = Vec::new();
    let mut from = 0;
    for r in rests {
        if r.start > from {
            moving.push((from, r.start));
        }
        from = r.end;
    }
    if from < n {
        moving.push((from, n));
    }
    let mut stops = Vec::new();
    while let Some((lo, hi)) = moving.pop() {
        if hi < lo + 3 {
            continue;
        }
        // Peak before and after every interior point, in two passes.
        let (left, right) = peaks_beside(shares, lo, hi);
        let best = (lo + 1..hi - 1)
            .filter(|&t| shares[t] <= shares[t - 1] && shares[t] <= shares[t + 1])
            .map(|t| (t, shares[t] / left[t - lo].min(right[t - lo]).max(1e-300)))
            .filter(|&(t, _)| left[t - lo].min(right[t - lo]) > 2.0 * MOVING_SHARE)
            .min_by(|x, y| x.1.total_cmp(&y.1).then(x.0.cmp(&y.0)));
        if let Some((t, ratio)) = best {
            if ratio < STOP_RATIO {
                stops.push(t);
                moving.push((lo, t));
                moving.push((t, hi));
            }
        }
    }
    stops.sort_unstable();
    stops
}

/// Where a move sets off from a rest that the speed threshold left at `moving_at`: the
/// speed's rise, extrapolated back to zero (a planner's ramp starts well before the speed
/// crosses a threshold). A trapezoid's speed rises linearly, a jerk-limited one's as the
/// square of time: both are tried, and the straighter line wins.
pub(super) fn departure(
    times: &[f64],
    shares: &[f64],
    rest_start: usize,
    moving_at: usize,
) -> usize {
    let n = shares.len();
    // The rise up to half the move's own peak speed (a short move never gets fast).
    let mut peak = 0.0f64;
    let mut t = moving_at;
    while t < n && shares[t] >= 0.8 * peak {
        peak = peak.max(shares[t]);
        t += 1;
    }
    // And back down the rise into the still samples, as far as it keeps falling.
    let mut from = moving_at;
    while from > rest_start + 1
        && shares[from - 1] < shares[from]
        && shares[from - 1] >= 0.5 * STILL_SHARE
    {
        from -= 1;
    }
    let pts: Vec<(f64, f64)> = (from..t)
        .filter(|&k| shares[k] >= 0.5 * STILL_SHARE && shares[k] <= 0.5 * peak)
        .map(|k| (times[k], shares[k]))
        .collect();
    if pts.len() < 3 {
        return moving_at;
    }
    // A straight line through (t, y): its zero and its residual relative to its rise.
    let line = |ys: &[(f64, f64)]| -> Option<(f64, f64)> {
        let m = ys.len() as f64;
        let (sx, sy) = ys.iter().fold((0.0, 0.0), |(a, b), p| (a + p.0, b + p.1));
        let (mx, my) = (sx / m, sy / m);
        let (sxy, sxx) = ys.iter().fold((0.0, 0.0), |(a, b), p| {
            (a + (p.0 - mx) * (p.1 - my), b + (p.0 - mx).powi(2))
        });
        if sxx <= 0.0 || sxy <= 0.0 {
            return None;
        }
        let slope = sxy / sxx;
        let rss: f64 = ys
            .iter()
            .map(|p| (p.1 - my - slope * (p.0 - mx)).powi(2))
            .sum();
        let spread: f64 = ys.iter().map(|p| (p.1 - my).powi(2)).sum();
        Some((mx - my / slope, rss / spread.max(1e-300)))
    };
    let linear = line(&pts);
    let root: Vec<(f64, f64)> = pts.iter().map(|&(t, y)| (t, y.sqrt())).collect();
    let square = line(&root);
    let t0 = match (linear, square) {
        (Some(a), Some(b)) => {
            if b.1 < a.1 {
                b.0
            } else {
                a.0
            }
        }
        (Some(a), None) | (None, Some(a)) => a.0,
        (None, None) => return moving_at,
    };
    let first = times.partition_point(|&x| x < t0);
    first.clamp(rest_start + 1, moving_at)
}

/// Whether the velocity jumps at sample `c` by more than the motion on either side
/// explains: straight lines through the velocities before and after (outside the
/// estimate's window) are extrapolated to `c` and compared. The jump must be a fair share
/// of the joint's fast speed and well beyond what the velocities' own scatter allows;
/// across a gap in the messages nothing can be told, so nothing jumps there.
pub fn velocity_jumps(demo: &Demo, prof: &MotionProfile, c: usize) -> bool {
    let (n, d) = (demo.len(), demo.dof());
    let dt = prof.sample_interval;
    let halo = demo.velocity_half_window.max(1);
    let w = 5usize.max(halo).max((0.02 / dt).round() as usize);
    if c < halo + w || c + halo + w > n {
        return false;
    }
    if demo.times[c + halo + w - 1] - demo.times[c - halo - w]
        > (2 * (halo + w) + 2) as f64 * dt * 1.5
    {
        return false;
    }
    let at = demo.times[c];
    // The line's value at `c` and its standard error.
    let line_at = |a: usize, b: usize, j: usize| -> (f64, f64) {
        let m = (b - a) as f64;
        let (mut sx, mut sy) = (0.0, 0.0);
        for t in a..b {
            sx += demo.times[t] - at;
            sy += demo.velocity(t)[j];
        }
        let (mx, my) = (sx / m, sy / m);
        let (mut sxy, mut sxx) = (0.0, 0.0);
        for t in a..b {
            let x = demo.times[t] - at - mx;
            sxy += x * (demo.velocity(t)[j] - my);
            sxx += x * x;
        }
        let slope = if sxx > 0.0 { sxy / sxx } else { 0.0 };
        let rss: f64 = (a..b)
            .map(|t| (demo.velocity(t)[j] - my - slope * (demo.times[t] - at - mx)).powi(2))
            .sum();
        let var = rss / (m - 2.0).max(1.0);
        let se = (var * (1.0 / m + if sxx > 0.0 { mx * mx / sxx } else { 0.0 })).sqrt();
        (my - mx * slope, se)
    };
    // The velocity vector before and after (joints in their own units: slow joints are
    // not blown up to the size of fast ones, nor their noise with them).
    let (mut db, mut da, mut dd, mut chi2, mut k) = (0.0, 0.0, 0.0, 0.0, 0usize);
    for j in (0..d).filter(|&j| prof.moving[j]) {
        let (before, se_b) = line_at(c - halo - w, c - halo, j);
        let (after, se_a) = line_at(c + halo, c + halo + w, j);
        db += before * before;
        da += after * after;
        dd += (after - before).powi(2);
        chi2 += (after - before).powi(2) / (se_a * se_a + se_b * se_b).max(1e-300);
        k += 1;
    }
    if k == 0 {
        return false;
    }
    let k = k as f64;
    // A switch changes the velocity by a good part of itself at once (of the demo's fast
    // speed, at least, when it is slow on both sides), and by far more than its scatter.
    let scale = db.sqrt().max(da.sqrt()).max(JUMP_SHARE * prof.fast_norm);
    dd.sqrt() > JUMP_SHARE * scale && chi2 > k + 6.0 * (2.0 * k).sqrt()
}

/// A goal beyond the demo's range of motion by more than half that range on a moving joint.
fn outside_reach(demo: &Demo, prof: &MotionProfile, goal: &[f64]) -> bool {
    (0..demo.dof()).filter(|&j| prof.moving[j]).any(|j| {
        let (lo, hi) = (0..demo.len())
            .map(|t| demo.position(t)[j])
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                (a.min(x), b.max(x))
            });
        let margin = 0.5 * (hi - lo);
        goal[j] < lo - margin || goal[j] > hi + margin
    })
}

/// Where segment `a..b` came to rest: each joint group's mean position over its rest at
/// the segment's end (a group that did not move rests throughout), or the position at a
/// stop without rest; `None` when the segment ends moving (a switch on the fly).
fn goal_at_rest(
    demo: &Demo,
    prof: &MotionProfile,
    a: usize,
    b: usize,
    next: usize,
    margin: usize,
) -> Option<(Vec<f64>, SegmentEnd)> {
    let (n, d) = (demo.len(), demo.dof());
    let mut goal = vec![0.0; d];
    let mut all_rest = true;
    for (joints, rests) in prof.groups.iter().zip(&prof.group_rests) {
        let at_end = rests
            .iter()
            .filter(|r| r.start <= b + margin && r.end + margin >= b && r.end > a)
            .filter(|r| !(prof.is_initial(r) && r.end + margin < b))
            .max_by_key(|r| r.end.min(b).saturating_sub(r.start.max(a)))
            // A group still settling as the next move sets off (a lagging servo while the
            // gripper acts) comes to rest during it: that rest ends its move.
            .or_else(|| rests.iter().find(|r| r.start >= b && r.start < next));
        let Some(r) = at_end else {
            all_rest = false;
            break;
        };
        let from = r.start.max(a).min(n - 1);
        let to = if r.start >= b {
            r.end.min(r.start + margin + 1)
        } else {
            r.end.min(b)
        }
        .max(from + 1)
        .min(n);
        for &j in joints {
            goal[j] = (from..to).map(|t| demo.position(t)[j]).sum::<f64>() / (to - from) as f64;
        }
    }
    if all_rest {
        return Some((goal, SegmentEnd::Rest));
    }
    // The log ends as the arm comes to a halt: where it stopped.
    if b == n && prof.end_share < 3.0 * STILL_SHARE {
        return Some((demo.position(n - 1).to_vec(), SegmentEnd::Stop));
    }
    // A stop without rest at the segment's end: where the arm was at the stop.
    prof.stops
        .iter()
        .find(|&&s| s.abs_diff(b) <= margin)
        .map(|&s| (demo.position(s.min(n - 1)).to_vec(), SegmentEnd::Stop))
}

/// How each segment of a motion segmentation ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SegmentEnd {
    /// At a rest: its goal is where the arm rested.
    Rest,
    /// At a stop without rest (or the log's end): its goal is where the arm stopped,
    /// which a lagging servo may not have reached.
    Stop,
    /// At a switch on the fly (or the end of the log): its goal is the proportional fit's.
    Switch,
}

/// The motion segmentation: the moves between rests, split where the velocity jumps at
/// one of `candidates` (a proportional segmentation's switches; none for the plain
/// zero-velocity segmenter), grouped by goal as [`assemble`] does.
/// Also returns how each segment ends and whether only end joints (a gripper) moved in it.
pub fn segment(
    demo: &Demo,
    prof: &MotionProfile,
    candidates: &[usize],
    noise: &[f64],
) -> (Segmentation, Vec<SegmentEnd>, Vec<bool>) {
    let n = demo.len();
    let rest_margin = demo.velocity_half_window.max(1) + prof.half_window + 2;
    let mut starts: Vec<usize> = vec![0];
    starts.extend(prof.departures(n));
    let near_rest = |c: usize| {
        prof.group_rests
            .iter()
            .flatten()
            .any(|r| c + rest_margin >= r.start && c <= r.end + rest_margin)
            || prof.stops.iter().any(|&s| c.abs_diff(s) <= rest_margin)
    };
    for &c in candidates {
        if c > 0 && c < n && !near_rest(c) && velocity_jumps(demo, prof, c) {
            starts.push(c);
        }
    }
    starts.sort_unstable();
    starts.dedup();
    let ends: Vec<usize> = starts
        .iter()
        .skip(1)
        .copied()
        .chain(std::iter::once(n))
        .collect();
    let prefix = Prefix::new(demo);
    let w: Vec<f64> = noise.iter().map(|s| 1.0 / (s * s).max(1e-300)).collect();
    let duration = (demo.times.last().copied().unwrap_or(1.0)
        - demo.times.first().copied().unwrap_or(0.0))
    .max(1e-9);
    let k_min = 1.0 / duration;
    let mut goals = Vec::with_capacity(starts.len());
    let mut kinds = Vec::with_capacity(starts.len());
    for (i, (&a, &b)) in starts.iter().zip(&ends).enumerate() {
        let sums = prefix.range(a, b);
        let next = ends.get(i + 1).copied().unwrap_or(n);
        let (goal, kind) = match goal_at_rest(demo, prof, a, b, next, rest_margin) {
            Some(g) => g,
            None => {
                let f = fit_single(&sums, &w, k_min);
                let goal: Vec<f64> = f
                    .goal
                    .iter()
                    .zip(&prefix.offset)
                    .map(|(g, o)| g + o)
                    .collect();
                // A move that was never proportional control can fit a goal far outside
                // anywhere the arm went (a servo still settling as the log ends): then
                // where it got to is the better guess.
                if outside_reach(demo, prof, &goal) {
                    (demo.position(b - 1).to_vec(), SegmentEnd::Stop)
                } else {
                    (goal, SegmentEnd::Switch)
                }
            }
        };
        goals.push(goal);
        kinds.push(kind);
    }
    assemble(demo, prof, &prefix, starts, goals, kinds, noise)
}

/// A segmentation from its segments' starts, goals and ends: each segment's gain at its
/// goal, and the goals grouped into labels. Arm moves are grouped on every joint, so the
/// same arm pose with the gripper open and with it closed are two goals; moves of the end
/// joints alone (a gripper acting while the arm holds) are grouped on those joints.
/// Also returns whether only end joints moved in each segment.
pub(super) fn assemble(
    demo: &Demo,
    prof: &MotionProfile,
    prefix: &Prefix,
    starts: Vec<usize>,
    goals: Vec<Vec<f64>>,
    kinds: Vec<SegmentEnd>,
    noise: &[f64],
) -> (Segmentation, Vec<SegmentEnd>, Vec<bool>) {
    let (n, d) = (demo.len(), demo.dof());
    let ends: Vec<usize> = starts
        .iter()
        .skip(1)
        .copied()
        .chain(std::iter::once(n))
        .collect();
    let w: Vec<f64> = noise.iter().map(|s| 1.0 / (s * s).max(1e-300)).collect();
    let duration = (demo.times.last().copied().unwrap_or(1.0)
        - demo.times.first().copied().unwrap_or(0.0))
    .max(1e-9);
    let k_min = 1.0 / duration;
    let gains: Vec<f64> = starts
        .iter()
        .zip(&ends)
        .zip(&goals)
        .map(|((&a, &b), g)| {
            let rel: Vec<f64> = g.iter().zip(&prefix.offset).map(|(g, o)| g - o).collect();
            rss_at_goal(&prefix.range(a, b), &rel, &w, k_min).1
        })
        .collect();
    // Arm moves and end-joint moves, grouped apart on their own joints.
    let arm = demo.arm_dof().min(d);
    let moved = |i: usize, joints: std::ops::Range<usize>| -> bool {
        let from = if i == 0 {
            demo.position(0).to_vec()
        } else {
            goals[i - 1].clone()
        };
        joints.into_iter().any(|j| {
            prof.moving[j] && (goals[i][j] - from[j]).abs() > ARM_MOVE_SHARE * prof.range[j]
        })
    };
    let end_only: Vec<bool> = (0..goals.len())
        .map(|i| arm < d && !moved(i, 0..arm) && moved(i, arm..d))
        .collect();
    // A joint that barely travels (a finger's idle joints, a wrist the task hardly uses)
    // scatters between visits as much as a typical joint of its kind does: its floor is
    // that of a joint travelling a quarter of the median range of the moving joints in the
    // same units (angles, or lengths for prismatic joints).
    let prismatic: Vec<bool> = demo
        .joint_kinds()
        .into_iter()
        .map(|k| k == Some(crate::robot::JointKind::Prismatic))
        .collect();
    let typical = |lengths: bool| {
        let mut ranges: Vec<f64> = (0..d)
            .filter(|&j| prof.moving[j] && prismatic[j] == lengths)
            .map(|j| prof.range[j])
            .collect();
        ranges.sort_by(|a, b| a.total_cmp(b));
        ranges.get(ranges.len() / 2).copied().unwrap_or(0.0)
    };
    let typical = [typical(false), typical(true)];
    let floor: Vec<f64> = (0..d)
        .map(|j| {
            (REPEATABILITY_SHARE * prof.range[j].max(0.25 * typical[usize::from(prismatic[j])]))
                .powi(2)
                .max(prof.position_noise[j].powi(2))
                .max(1e-18)
        })
        .collect();
    let mut labels = vec![0usize; goals.len()];
    let mut next_label = 0usize;
    for (members, joints) in [
        (
            (0..goals.len())
                .filter(|&i| !end_only[i])
                .collect::<Vec<_>>(),
            0..d,
        ),
        (
            (0..goals.len())
                .filter(|&i| end_only[i])
                .collect::<Vec<_>>(),
            arm..d,
        ),
    ] {
        if members.is_empty() {
            continue;
        }
        let pts: Vec<Vec<f64>> = members
            .iter()
            .map(|&i| goals[i][joints.clone()].to_vec())
            .collect();
        let precise: Vec<bool> = members
            .iter()
            .map(|&i| kinds[i] == SegmentEnd::Rest)
            .collect();
        let l = group_with_anchors(&pts, &precise, &floor[joints.clone()]);
        for (&i, &g) in members.iter().zip(&l) {
            labels[i] = next_label + g;
        }
        next_label += l.iter().max().map_or(0, |m| m + 1);
    }
    let (labels, order) = by_first_appearance(&labels);
    let k = order.len();
    let label_goals: Vec<Vec<f64>> = (0..k)
        .map(|c| {
            let m: Vec<usize> = (0..labels.len()).filter(|&i| labels[i] == c).collect();
            (0..d)
                .map(|j| m.iter().map(|&i| goals[i][j]).sum::<f64>() / m.len() as f64)
                .collect()
        })
        .collect();
    let all = prefix.range(0, n);
    let tss = all.weighted_tss(&w);
    let rss: f64 = starts
        .iter()
        .zip(&ends)
        .zip(&goals)
        .map(|((&a, &b), g)| {
            let rel: Vec<f64> = g.iter().zip(&prefix.offset).map(|(g, o)| g - o).collect();
            rss_at_goal(&prefix.range(a, b), &rel, &w, k_min).0
        })
        .sum();
    let seg = Segmentation {
        starts,
        gains,
        goals,
        labels,
        label_goals,
        noise: noise.to_vec(),
        autocorrelation: 0.0,
        dispersion: 1.0,
        r_squared: if tss > 0.0 {
            (1.0 - rss / tss).clamp(0.0, 1.0)
        } else {
            0.0
        },
        bic: vec![],
    };
    (seg, kinds, end_only)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ward_groups_well_separated_points_and_keeps_singletons() {
        let pts = vec![
            vec![0.0, 0.0],
            vec![1.0, 0.0],
            vec![0.001, 0.0],
            vec![5.0, 5.0],
            vec![1.0, 0.002],
            vec![0.0, 0.001],
        ];
        let labels = group_goals(&pts, &[1e-4, 1e-4]);
        assert_eq!(labels, vec![0, 1, 0, 2, 1, 0]);
        // A sequence of distinct goals stays distinct.
        let seq: Vec<Vec<f64>> = (0..6).map(|i| vec![i as f64 * 0.3, 0.0]).collect();
        assert_eq!(group_goals(&seq, &[1e-4, 1e-4]), vec![0, 1, 2, 3, 4, 5]);
    }

    #[test]
    fn visits_that_scatter_more_than_the_floor_still_group() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        // Three goals a unit apart, each visited six times with a scatter ten times the
        // floor's (a teleoperator never stops at exactly the same place).
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(7);
        let e = Normal::new(0.0, 0.01).unwrap();
        let pts: Vec<Vec<f64>> = (0..18)
            .map(|i| {
                vec![
                    (i % 3) as f64 + e.sample(&mut rng),
                    -((i % 3) as f64) + e.sample(&mut rng),
                ]
            })
            .collect();
        let labels = group_goals(&pts, &[1e-6, 1e-6]);
        assert_eq!(labels, (0..18).map(|i| i % 3).collect::<Vec<_>>());
    }
}
