//! Demonstrations made by people, read as visits to goals. A person teleoperating an arm
//! (a leader arm, a 6-D mouse) or teaching it by hand does not follow the proportional
//! law, and rarely comes to rest: the hand trembles and drifts while holding, a move is a
//! primary sub-movement that misses and one or two corrections that overlap it, the speed
//! is uneven within a move, and a replay of taught waypoints slows at each without always
//! stopping. What stays is that the arm slows down at each goal it visits.
//!
//! So the speed is read over a tremor cycle; the moves are cut where the speed dips far
//! below the peaks on either side; a move that ends close to where the one before it
//! ended, compared with how far that one went, is a correction and joins its visit; each
//! visit's goal is where the arm dwelt at its end, and visits are grouped by goal on every
//! joint (a gripper open or closed at the same arm pose is two goals). Every scale is the
//! log's own: speeds relative to the demo's fast speeds, distances relative to each
//! joint's range of motion.

use super::motions::{self, quantile, MotionProfile, SegmentEnd};
use super::segments::{Prefix, Segmentation};
use crate::log::Demo;

/// Speeds are read over this many seconds either side of a sample: a hand's tremor
/// (6-12 Hz) averages out over its cycle, and a person's moves last far longer.
pub const TREMOR_HALF_WINDOW_S: f64 = 0.08;
/// A speed minimum below this share of the peaks on either side ends a move (a person
/// slowing at a goal, a replay slowing at a waypoint); a person's uneven speed within one
/// move dips less.
pub const SLOW_RATIO: f64 = 0.5;
/// Peaks below this share of the demo's fast speed are drift, creep or tremor, not moves.
pub const MOVE_FLOOR_SHARE: f64 = 0.1;
/// A move that ends within this share of the previous move's length of where that one
/// ended is a correction of it.
pub const CORRECTION_SHARE: f64 = 0.35;
/// Where the arm dwells around a minimum: speeds within this share of the way from the
/// minimum up to the lower peak beside it.
pub const DWELL_SHARE: f64 = 0.15;
/// The departure from a dwell: where the speed has risen this share of the way to the
/// next move's peak.
pub const DEPART_SHARE: f64 = 0.05;
/// Moves that take at least this share of their time to reach 80% of their peak speed
/// gather speed smoothly (a person's bell-shaped moves take about 30%, a replayed spline's
/// too); a proportional controller's reach it at once (within the velocity estimate's
/// window, under 15% on every suite demo).
pub const RISE_SHARE: f64 = 0.2;
/// A dwell this long (seconds) is a hold; shorter, the arm passed through.
pub const HOLD_S: f64 = 0.1;

/// The visits reading of a demo.
#[derive(Debug, Clone)]
pub struct Visits {
    pub segmentation: Segmentation,
    pub ends: Vec<SegmentEnd>,
    pub end_only: Vec<bool>,
    /// Where the arm dwelt at the end of each visit (samples `start..end`).
    pub dwells: Vec<(usize, usize)>,
    /// Slow-downs taken as corrections within a visit.
    pub corrections: usize,
    /// Boundaries where an arm move sets off, and of those, where the velocity jumps (a
    /// proportional controller's switch does).
    pub arm_boundaries: usize,
    pub jumps: usize,
    /// Samples either side in the speed estimate.
    pub half_window: usize,
    /// How soon after setting off a move reaches 80% of its peak speed, as a share of the
    /// time to its dwell (the median over visits).
    pub rise: f64,
}

/// Per sample, the least-squares slope of each joint over `±h` samples, on the actual
/// stamps (running sums: one pass). A message that repeats the one before it exactly (a
/// driver publishing before its servos answered) says nothing new, so repeats are left
/// out while the window has two other samples; otherwise a repeat mid-move would read as
/// the arm pausing.
fn windowed_slope(demo: &Demo, h: usize) -> Vec<f64> {
    let (n, d) = (demo.len(), demo.dof());
    let t0 = demo.times.first().copied().unwrap_or(0.0);
    let fresh: Vec<bool> = (0..n)
        .map(|i| i == 0 || demo.position(i) != demo.position(i - 1))
        .collect();
    // Running sums of every sample, and of the fresh ones: count, t, t², x, t x.
    let sums = |keep: &dyn Fn(usize) -> bool| {
        let mut c = vec![0.0; n + 1];
        let mut st = vec![0.0; n + 1];
        let mut stt = vec![0.0; n + 1];
        let mut sx = vec![0.0; (n + 1) * d];
        let mut stx = vec![0.0; (n + 1) * d];
        for i in 0..n {
            let (k, t) = (if keep(i) { 1.0 } else { 0.0 }, demo.times[i] - t0);
            c[i + 1] = c[i] + k;
            st[i + 1] = st[i] + k * t;
            stt[i + 1] = stt[i] + k * t * t;
            let p = demo.position(i);
            for j in 0..d {
                sx[(i + 1) * d + j] = sx[i * d + j] + k * p[j];
                stx[(i + 1) * d + j] = stx[i * d + j] + k * t * p[j];
            }
        }
        (c, st, stt, sx, stx)
    };
    let all = sums(&|_| true);
    let new = sums(&|i| fresh[i]);
    let mut slope = vec![0.0; n * d];
    for i in 0..n {
        let (a, b) = (i.saturating_sub(h), (i + h + 1).min(n));
        let (c, st, stt, sx, stx) = if new.0[b] - new.0[a] >= 3.0 {
            &new
        } else {
            &all
        };
        let m = c[b] - c[a];
        let (s1, s2) = (st[b] - st[a], stt[b] - stt[a]);
        let den = m * s2 - s1 * s1;
        for j in 0..d {
            let x = sx[b * d + j] - sx[a * d + j];
            let tx = stx[b * d + j] - stx[a * d + j];
            slope[i * d + j] = if den > 1e-300 {
                (m * tx - s1 * x) / den
            } else {
                0.0
            };
        }
    }
    slope
}

/// Speed minima that end moves, deepest first within the parts they leave: below
/// [`SLOW_RATIO`] of the peaks on either side, both peaks moves (above `floor`). Returns
/// (sample, lower peak beside it) in time order.
fn slowdowns(speed: &[f64], floor: f64) -> Vec<(usize, f64)> {
    let n = speed.len();
    let mut parts = vec![(0usize, n)];
    let mut out = Vec::new();
    while let Some((lo, hi)) = parts.pop() {
        if hi < lo + 3 {
            continue;
        }
        let (left, right) = motions::peaks_beside(speed, lo, hi);
        let best = (lo + 1..hi - 1)
            .filter(|&t| speed[t] <= speed[t - 1] && speed[t] <= speed[t + 1])
            .map(|t| {
                let peak = left[t - lo].min(right[t - lo]);
                (t, speed[t] / peak.max(1e-300), peak)
            })
            .filter(|&(_, _, peak)| peak > floor)
            .min_by(|x, y| x.1.total_cmp(&y.1).then(x.0.cmp(&y.0)));
        if let Some((t, ratio, peak)) = best {
            if ratio < SLOW_RATIO {
                out.push((t, peak));
                parts.push((lo, t));
                parts.push((t + 1, hi));
            }
        }
    }
    out.sort_unstable_by_key(|x| x.0);
    out
}

/// Read `demo` as visits to goals (see the module's text). `None` when it never slows
/// between moves (one visit, or no motion).
pub fn read(demo: &Demo, prof: &MotionProfile, noise: &[f64]) -> Option<Visits> {
    let n = demo.len();
    if n < 8 {
        return None;
    }
    let dt = prof.sample_interval;
    let h = ((TREMOR_HALF_WINDOW_S / dt).round() as usize).max(1);
    let speed = Speed::read(demo, prof, h)?;
    let mins = slowdowns(&speed.speed, MOVE_FLOOR_SHARE * speed.fast_speed);
    if mins.is_empty() {
        return None;
    }
    let places = Places::new(demo, prof);
    let (kept, corrections) = keep_visits(&speed.speed, &mins, &places);
    // The end is kept as the last visit's dwell; the start's dwell belongs to the first.
    let visits = kept.len() - 1;
    if visits < 2 {
        return None;
    }
    let starts = departures(demo, prof, &speed.speed, &kept);
    let dwells: Vec<(usize, usize)> = kept.iter().skip(1).map(|k| k.dwell).collect();
    let kinds: Vec<SegmentEnd> = dwells
        .iter()
        .map(|&(a, b)| {
            if demo.times[b - 1] - demo.times[a] >= HOLD_S {
                SegmentEnd::Rest
            } else {
                SegmentEnd::Stop
            }
        })
        .collect();
    // A held goal is where the arm was as it set off again (after its corrections, which
    // the dwell's slow samples still hold); a waypoint passed through, the dwell's middle.
    let goals: Vec<Vec<f64>> = (0..visits)
        .map(|i| {
            let (a, b) = dwells[i];
            if kinds[i] != SegmentEnd::Rest {
                return kept[i + 1].place.clone();
            }
            let leave = starts.get(i + 1).copied().unwrap_or(n).clamp(a + 1, n);
            places.mean((
                leave.saturating_sub(2 * h + 1).max(a).min(leave - 1),
                leave.min(b.max(leave)),
            ))
        })
        .collect();
    let prefix = Prefix::new(demo);
    let (segmentation, ends, end_only) =
        motions::assemble(demo, prof, &prefix, starts, goals, kinds, noise);
    let starts = &segmentation.starts;
    // The arm's moves only: a gripper acting while the arm holds moves as it likes.
    let arm_moves: Vec<usize> = (0..visits).filter(|&i| !end_only[i]).collect();
    let arm_boundaries = arm_moves.iter().filter(|&&i| i > 0).count();
    let jumps = arm_moves
        .iter()
        .filter(|&&i| i > 0 && motions::velocity_jumps(demo, prof, starts[i]))
        .count();
    let rise = median_rise(demo, &speed, &arm_moves, starts, &dwells);
    Some(Visits {
        segmentation,
        ends,
        end_only,
        dwells,
        corrections,
        jumps,
        arm_boundaries,
        half_window: h,
        rise,
    })
}

/// The arm's speed over its moving joints, each joint's slope scaled by its fast speed.
struct Speed {
    joints: Vec<usize>,
    /// Each joint's 95th-percentile slope.
    fast: Vec<f64>,
    speed: Vec<f64>,
    fast_speed: f64,
}

/// The speed of `joints` at every sample, each joint scaled by its fast speed and read
/// over ±`h` samples, as [`read`] reads it.
pub fn speed_of(demo: &Demo, prof: &MotionProfile, h: usize, joints: &[usize]) -> Option<Vec<f64>> {
    Speed::read_joints(demo, prof, h, |j| joints.contains(&j)).map(|s| s.speed)
}

impl Speed {
    fn read(demo: &Demo, prof: &MotionProfile, h: usize) -> Option<Speed> {
        Speed::read_joints(demo, prof, h, |_| true)
    }

    fn read_joints(
        demo: &Demo,
        prof: &MotionProfile,
        h: usize,
        take: impl Fn(usize) -> bool,
    ) -> Option<Speed> {
        let (n, d) = (demo.len(), demo.dof());
        let slope = windowed_slope(demo, h);
        let joints: Vec<usize> = (0..d).filter(|&j| prof.moving[j] && take(j)).collect();
        if joints.is_empty() {
            return None;
        }
        let fast: Vec<f64> = (0..d)
            .map(|j| quantile((0..n).map(|t| slope[t * d + j].abs()).collect(), 0.95).max(1e-12))
            .collect();
        let speed: Vec<f64> = (0..n)
            .map(|t| scaled_norm(&slope[t * d..], &joints, &fast))
            .collect();
        let fast_speed = quantile(speed.clone(), 0.95);
        Some(Speed {
            joints,
            fast,
            speed,
            fast_speed,
        })
    }
}

fn scaled_norm(v: &[f64], joints: &[usize], scale: &[f64]) -> f64 {
    joints
        .iter()
        .map(|&j| (v[j] / scale[j]).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// Where the arm is over a stretch of samples, and how far apart two such places are in
/// the moving joints' ranges.
struct Places<'a> {
    demo: &'a Demo,
    scale: Vec<f64>,
}

impl<'a> Places<'a> {
    fn new(demo: &'a Demo, prof: &MotionProfile) -> Places<'a> {
        let scale = (0..demo.dof())
            .map(|j| {
                if prof.moving[j] {
                    prof.range[j].max(1e-12)
                } else {
                    f64::INFINITY
                }
            })
            .collect();
        Places { demo, scale }
    }

    fn mean(&self, (a, b): (usize, usize)) -> Vec<f64> {
        (0..self.demo.dof())
            .map(|j| (a..b).map(|t| self.demo.position(t)[j]).sum::<f64>() / (b - a) as f64)
            .collect()
    }

    fn distance(&self, p: &[f64], q: &[f64]) -> f64 {
        (0..p.len())
            .map(|j| ((p[j] - q[j]) / self.scale[j]).powi(2))
            .sum::<f64>()
            .sqrt()
    }
}

/// A slow-down kept as a visit: its minimum, its dwell and where the arm was over it.
#[derive(Clone)]
struct Dwell {
    at: usize,
    dwell: (usize, usize),
    place: Vec<f64>,
}

/// The visits among the slow-downs, with the start's dwell first and the end's last, and
/// how many slow-downs were corrections within one visit.
fn keep_visits(speed: &[f64], mins: &[(usize, f64)], places: &Places) -> (Vec<Dwell>, usize) {
    let n = speed.len();
    // Each slow-down's dwell: the samples about its minimum within DWELL_SHARE of the way
    // up to the lower peak beside it.
    let dwell = |t: usize, peak: f64| -> (usize, usize) {
        let level = speed[t] + DWELL_SHARE * (peak - speed[t]);
        let mut a = t;
        while a > 0 && speed[a - 1] <= level {
            a -= 1;
        }
        let mut b = t + 1;
        while b < n && speed[b] <= level {
            b += 1;
        }
        (a, b)
    };
    let at = |at: usize, dwell: (usize, usize)| Dwell {
        at,
        dwell,
        place: places.mean(dwell),
    };
    // Where the demo starts: its first dwell (a park pose) or its first sample.
    let first_peak = speed.iter().take(mins[0].0).copied().fold(0.0, f64::max);
    let start_dwell = {
        let level = speed[0] + DWELL_SHARE * (first_peak - speed[0]);
        let b = speed.iter().position(|&s| s > level).unwrap_or(1).max(1);
        (0, b)
    };
    let last_peak = speed[mins.last().unwrap().0..]
        .iter()
        .copied()
        .fold(0.0, f64::max);
    let end_dwell = {
        let level = speed[n - 1] + DWELL_SHARE * (last_peak - speed[n - 1]);
        let a = (0..n)
            .rev()
            .find(|&t| speed[t] > level)
            .map_or(n - 1, |t| t + 1);
        (a.min(n - 1), n)
    };
    let mut kept = vec![at(0, start_dwell)];
    let mut candidates: Vec<Dwell> = mins
        .iter()
        .map(|&(t, peak)| at(t, dwell(t, peak)))
        .collect();
    candidates.push(at(n - 1, end_dwell));
    let mut corrections = 0;
    for i in 0..candidates.len() {
        let here = &candidates[i];
        let last = i + 1 == candidates.len();
        if !last {
            let prev = &kept.last().unwrap().place;
            let next = &candidates[i + 1].place;
            // The move out of here only corrects the move into here: a slow-down within
            // one visit.
            if places.distance(&here.place, next)
                < CORRECTION_SHARE * places.distance(prev, &here.place)
            {
                corrections += 1;
                continue;
            }
        }
        kept.push(here.clone());
    }
    (kept, corrections)
}

/// Each visit starts where the arm sets off from the previous visit's dwell.
fn departures(demo: &Demo, prof: &MotionProfile, speed: &[f64], kept: &[Dwell]) -> Vec<usize> {
    let n = speed.len();
    let mut starts = vec![0usize];
    for pair in kept[1..].windows(2) {
        let (t, next) = (pair[0].at, pair[1].at);
        let next_peak = speed[t..=next].iter().copied().fold(0.0, f64::max);
        // Moving once the speed is a tenth of the way up; the departure is where that
        // rise started, extrapolated back (as for a rest).
        let level = speed[t] + DEPART_SHARE * (next_peak - speed[t]);
        let mut moving = t;
        while moving + 1 < next && speed[moving + 1] <= level {
            moving += 1;
        }
        // Where the arm came to rest, the rest's own departure (read on the joints'
        // shares, as the rests reading does).
        let rest = prof
            .rests
            .iter()
            .filter(|r| r.start <= t && r.end > t && r.end <= next)
            .map(|r| r.end)
            .max();
        let b = rest.unwrap_or_else(|| motions::departure(&demo.times, speed, t, moving + 1));
        starts.push(b.min(n - 1).max(starts.last().unwrap() + 1));
    }
    starts
}

/// How soon the arm's moves reach most of their speed, as a share of the move (the
/// median), on the filter's own (narrow) velocities: a proportional controller's at once,
/// a person's or a planner's halfway.
fn median_rise(
    demo: &Demo,
    speed: &Speed,
    arm_moves: &[usize],
    starts: &[usize],
    dwells: &[(usize, usize)],
) -> f64 {
    let n = demo.len();
    let raw: Vec<f64> = (0..n)
        .map(|t| scaled_norm(demo.velocity(t), &speed.joints, &speed.fast))
        .collect();
    let mut rises: Vec<f64> = arm_moves
        .iter()
        .filter_map(|&i| {
            let a = starts[i];
            let b = dwells[i].0.max(a + 2).min(n);
            let peak = raw[a..b].iter().copied().fold(0.0, f64::max);
            let first = (a..b).find(|&t| raw[t] >= 0.8 * peak)?;
            let span = demo.times[b - 1] - demo.times[a];
            (span > 0.0).then(|| (demo.times[first] - demo.times[a]) / span)
        })
        .collect();
    rises.sort_by(|x, y| x.total_cmp(y));
    rises.get(rises.len() / 2).copied().unwrap_or(0.0)
}
