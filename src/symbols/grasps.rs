//! Gripper events and corrections, after any reading. A person reads a manipulation
//! demo by what the hand does: every open and close of the gripper starts a step, and
//! the arm's small corrections between two steps are part of the step they correct. A
//! reading made from the arm's speed alone cuts wherever a teleoperator paused, so
//! near-identical episodes of one task come out with 4 or 36 controllers.
//!
//! So, for a log with a moving end joint (a gripper): its events are found on its own
//! signal (turns of at least [`EVENT_SHARE`] of its travel in this log); the reading's
//! other boundaries are kept only where the arm's move out of a place is not a mere
//! correction of the move into it (the rule the visits reading uses, on the arm's joints
//! alone); each event's start is a boundary; each segment's goal is where the arm and
//! gripper were as it ended. Every scale is the log's: the gripper's travel, the joints'
//! ranges, the tremor window.

use super::motions::{self, MotionProfile, SegmentEnd};
use super::segments::{Prefix, Segmentation};
use super::visits::{self, CORRECTION_SHARE, DEPART_SHARE, TREMOR_HALF_WINDOW_S};
use crate::log::Demo;

/// A gripper event turns the gripper by at least this share of its travel in the log:
/// a grasp that closes on an object stops short of the closed end, and the jitter of a
/// held gripper is a few percent.
pub const EVENT_SHARE: f64 = 0.25;

/// One open or close of an end joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Event {
    pub joint: usize,
    /// Where the joint sets off, and where it arrives.
    pub start: usize,
    pub end: usize,
    /// Towards the high end of its travel (opening, for the grippers we know).
    pub opens: bool,
}

/// A reading anchored on gripper events.
pub struct Anchored {
    pub segmentation: Segmentation,
    pub ends: Vec<SegmentEnd>,
    pub end_only: Vec<bool>,
    pub events: Vec<Event>,
    /// The reading's boundaries dropped as corrections, and event starts added.
    pub corrections: usize,
    pub added: usize,
    /// The reading's boundaries dropped because the arm neither slowed nor switched there.
    pub mid_move: usize,
}

/// Anchor `seg` (whose segments end as `ends` say, or unknown when empty) on the log's
/// gripper events; `None` when the log has no moving end joint or no event.
pub fn anchor(
    demo: &Demo,
    prof: &MotionProfile,
    seg: &Segmentation,
    ends: &[SegmentEnd],
    noise: &[f64],
) -> Option<Anchored> {
    let (n, d) = (demo.len(), demo.dof());
    let arm = demo.arm_dof().min(d);
    let h = ((TREMOR_HALF_WINDOW_S / prof.sample_interval).round() as usize).max(1);
    let events: Vec<Event> = (arm..d)
        .filter(|&j| prof.moving[j])
        .flat_map(|j| events_of(demo, j, h))
        .collect();
    if events.is_empty() || n < 4 * h {
        return None;
    }
    let arm_joints: Vec<usize> = (0..arm).filter(|&j| prof.moving[j]).collect();
    fn distance(p: &[f64], q: &[f64]) -> f64 {
        p.iter()
            .zip(q)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            .sqrt()
    }
    let place = |t: usize| -> Vec<f64> {
        let (a, b) = (t.saturating_sub(h), (t + h + 1).min(n));
        arm_joints
            .iter()
            .map(|&j| {
                let mean = (a..b).map(|s| demo.position(s)[j]).sum::<f64>() / (b - a) as f64;
                mean / prof.range[j].max(1e-12)
            })
            .collect()
    };
    // How far a place is from the straight way between the places before and after it:
    // a correction ends near where the next move ends, a false start near where the move
    // began, and a pause on the way near the way itself.
    let off_the_way = |a: &[f64], p: &[f64], c: &[f64]| -> f64 {
        let ac: Vec<f64> = c.iter().zip(a).map(|(c, a)| c - a).collect();
        let ap: Vec<f64> = p.iter().zip(a).map(|(p, a)| p - a).collect();
        let len2: f64 = ac.iter().map(|x| x * x).sum();
        let along = if len2 > 0.0 {
            (ap.iter().zip(&ac).map(|(x, y)| x * y).sum::<f64>() / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        distance(
            p,
            &a.iter()
                .zip(&ac)
                .map(|(a, d)| a + along * d)
                .collect::<Vec<_>>(),
        )
    };
    // The reading's boundaries where the arm slows down or its velocity jumps (a switch
    // on the fly), kept unless the move out of a place only corrects the move into it.
    let window = 2 * h + 1;
    let speed = visits::speed_of(demo, prof, h, &arm_joints).unwrap_or_else(|| vec![0.0; n]);
    let candidates: Vec<usize> = seg.starts.iter().skip(1).copied().collect();
    // Where the arm moves: a peak on either side of the cut of at least the share of its
    // fast speed that the visits reading takes for a move (slower is creep or tremor).
    let fast = motions::quantile(speed.clone(), 0.95);
    // Mid-move: the arm's slowest speed about the cut is most of the faster peak beside it
    // (between the cuts on either side), and its velocity does not jump there; or the arm
    // creeps on both sides.
    let mid_move = |i: usize| {
        let b = candidates[i];
        let before = if i == 0 { 0 } else { candidates[i - 1] };
        let after = candidates.get(i + 1).copied().unwrap_or(n);
        let peak = speed[before..after].iter().copied().fold(0.0, f64::max);
        let slowest = speed[b.saturating_sub(window)..(b + window + 1).min(n)]
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
        peak < visits::MOVE_FLOOR_SHARE * fast
            || (slowest >= visits::SLOW_RATIO * peak && !motions::velocity_jumps(demo, prof, b))
    };
    // The proportional reading's cuts stand where its goals are places the arm could be
    // (within half the log's range of it on every joint): there it explains the moves.
    // Goals far outside (a fit of a person's uneven speed) say its cuts are not moves;
    // a segment shorter than two tremor windows is too short to fit a goal at all.
    let person = !ends.is_empty() || {
        let (lo, hi): (Vec<f64>, Vec<f64>) = arm_joints
            .iter()
            .map(|&j| {
                (0..n)
                    .map(|t| demo.position(t)[j])
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                        (a.min(x), b.max(x))
                    })
            })
            .unzip();
        let long = |k: usize| {
            let end = seg.starts.get(k + 1).copied().unwrap_or(n);
            end - seg.starts[k] >= 2 * window
        };
        seg.goals
            .iter()
            .enumerate()
            .filter(|(k, _)| long(*k))
            .any(|(_, g)| {
                arm_joints.iter().enumerate().any(|(k, &j)| {
                    let margin = 0.5 * (hi[k] - lo[k]);
                    g[j] < lo[k] - margin || g[j] > hi[k] + margin
                })
            })
    };
    // Two places are one when no arm joint differs by a twentieth of its range (the share
    // by which a segment is an arm move at all).
    let same = |p: &[f64], q: &[f64]| {
        p.iter()
            .zip(q)
            .all(|(a, b)| (a - b).abs() <= motions::ARM_MOVE_SHARE)
    };
    let cut_places: Vec<Vec<f64>> = candidates.iter().map(|&c| place(c)).collect();
    let end_place = place(n - 1);
    let mut unslowed = 0;
    let mut kept: Vec<usize> = Vec::new();
    let mut corrections = 0;
    for (i, &b) in candidates.iter().enumerate() {
        if person && mid_move(i) {
            unslowed += 1;
            continue;
        }
        let prev = place(kept.last().copied().unwrap_or(0));
        let here = &cut_places[i];
        // The arm holds until the next cut: what moves is the gripper, whose events are
        // added below.
        let holds = same(here, cut_places.get(i + 1).unwrap_or(&end_place));
        // Where the arm goes next: the first later cut it moved to (past a gripper's).
        let next = cut_places[i + 1..]
            .iter()
            .find(|p| !same(here, p))
            .unwrap_or(&end_place);
        // A place where the gripper acted while the arm held is a goal of its own, on the
        // way or not.
        let from = if i == 0 { 0 } else { candidates[i - 1] };
        let gripper_acted = events
            .iter()
            .any(|e| e.start + window >= from && e.start <= b && same(&place(e.start), here));
        let corrects = person
            && !gripper_acted
            && off_the_way(&prev, here, next) < CORRECTION_SHARE * distance(&prev, next);
        if holds || corrects {
            corrections += 1;
            continue;
        }
        kept.push(b);
    }
    // A place with no arm move into it and none out (a gripper acting at a hold) stays
    // only if an event starts there, which the union below sees to.
    let mut added = 0;
    let mut starts = vec![0usize];
    let mut all: Vec<(usize, bool)> = kept.iter().map(|&b| (b, false)).collect();
    for (k, e) in events.iter().enumerate() {
        // Where the reading cut before the event's start, the arm holding from its cut
        // to the event (a gripper segment of its own), or within the event, its cut stands.
        let after = if k == 0 { 0 } else { events[k - 1].end };
        let at_start = place(e.start);
        let snapped = candidates
            .iter()
            .zip(&cut_places)
            .filter(|&(&c, p)| {
                c <= e.end.max(e.start + window)
                    && (c + window >= e.start || (c >= after && same(p, &at_start)))
            })
            .map(|(&c, _)| c)
            .min_by_key(|&c| c.abs_diff(e.start));
        all.push((snapped.unwrap_or(e.start), true));
    }
    all.sort_unstable();
    for (b, from_event) in all {
        if b == 0 || b >= n {
            continue;
        }
        let last = *starts.last().unwrap();
        if b <= last + window && last > 0 {
            continue;
        }
        if b <= window {
            continue;
        }
        if from_event && !seg.starts.contains(&b) {
            added += 1;
        }
        starts.push(b);
    }
    if starts == seg.starts {
        return None;
    }
    // Each segment's goal: where the arm and gripper were as it ended.
    let goals: Vec<Vec<f64>> = (0..starts.len())
        .map(|i| {
            let end = starts.get(i + 1).copied().unwrap_or(n);
            let a = end.saturating_sub(window).max(starts[i]);
            (0..d)
                .map(|j| (a..end).map(|t| demo.position(t)[j]).sum::<f64>() / (end - a) as f64)
                .collect()
        })
        .collect();
    let kinds: Vec<SegmentEnd> = (0..starts.len())
        .map(|i| {
            let end = starts.get(i + 1).copied().unwrap_or(n);
            // The reading's own word on the segment that ended here, where it had one.
            let own = seg
                .starts
                .iter()
                .skip(1)
                .chain(std::iter::once(&n))
                .position(|&e| e == end)
                .and_then(|k| ends.get(k).copied());
            own.unwrap_or(SegmentEnd::Stop)
        })
        .collect();
    let prefix = Prefix::new(demo);
    let (segmentation, ends, end_only) =
        motions::assemble(demo, prof, &prefix, starts, goals, kinds, noise);
    Some(Anchored {
        segmentation,
        ends,
        end_only,
        events,
        corrections,
        added,
        mid_move: unslowed,
    })
}

/// The opens and closes of end joint `j`: turns of its signal (averaged over ±`h`
/// samples) by at least [`EVENT_SHARE`] of its travel, each from where it sets off to
/// where it arrives.
pub fn events_of(demo: &Demo, j: usize, h: usize) -> Vec<Event> {
    let n = demo.len();
    if n < 3 {
        return vec![];
    }
    let mut sums = vec![0.0; n + 1];
    for t in 0..n {
        sums[t + 1] = sums[t] + demo.position(t)[j];
    }
    let s: Vec<f64> = (0..n)
        .map(|t| {
            let (a, b) = (t.saturating_sub(h), (t + h + 1).min(n));
            (sums[b] - sums[a]) / (b - a) as f64
        })
        .collect();
    let (lo, hi) = s
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    let step = EVENT_SHARE * (hi - lo);
    if !(step > 0.0) {
        return vec![];
    }
    // Turning points at least `step` apart (a zigzag): the signal's extremes between turns.
    let mut pivots = Vec::new();
    let (mut low, mut high) = (0usize, 0usize);
    let mut rising: Option<bool> = None;
    for t in 1..n {
        match rising {
            None => {
                if s[t] < s[low] {
                    low = t;
                }
                if s[t] > s[high] {
                    high = t;
                }
                if s[t] - s[low] >= step {
                    pivots.push(low);
                    rising = Some(true);
                    high = t;
                } else if s[high] - s[t] >= step {
                    pivots.push(high);
                    rising = Some(false);
                    low = t;
                }
            }
            Some(true) => {
                if s[t] > s[high] {
                    high = t;
                } else if s[high] - s[t] >= step {
                    pivots.push(high);
                    rising = Some(false);
                    low = t;
                }
            }
            Some(false) => {
                if s[t] < s[low] {
                    low = t;
                } else if s[t] - s[low] >= step {
                    pivots.push(low);
                    rising = Some(true);
                    high = t;
                }
            }
        }
    }
    match rising {
        Some(true) => pivots.push(high),
        Some(false) => pivots.push(low),
        None => {}
    }
    // A gripper that moves, holds and moves on the same way acts twice: each turn's
    // stretch is split where it holds (slower than the still share of its fastest for two
    // tremor windows), and a part that moves it less than the step is no event.
    let hold = 2 * (2 * h + 1);
    let mut stretches: Vec<(usize, usize)> = Vec::new();
    for w in pivots.windows(2) {
        let (from, to) = (w[0], w[1]);
        let speed = |t: usize| (s[t + 1] - s[t]).abs();
        let fastest = (from..to).map(speed).fold(0.0, f64::max);
        let still = crate::symbols::motions::STILL_SHARE * fastest;
        let mut part_from = from;
        let mut t = from;
        while t < to {
            if speed(t) < still {
                let run_end = (t..to).find(|&u| speed(u) >= still).unwrap_or(to);
                if run_end - t >= hold && t > part_from && run_end < to {
                    stretches.push((part_from, t));
                    part_from = run_end;
                }
                t = run_end.max(t + 1);
            } else {
                t += 1;
            }
        }
        stretches.push((part_from, to));
    }
    stretches
        .into_iter()
        .filter(|&(from, to)| (s[to] - s[from]).abs() >= step)
        .map(|(from, to)| {
            let change = s[to] - s[from];
            let near = DEPART_SHARE * change.abs();
            // Sets off at the last sample still near the turn it leaves; arrives at the
            // first near the turn it reaches.
            let start = (from..to)
                .find(|&t| (s[t + 1] - s[from]).abs() > near)
                .unwrap_or(from);
            let end = (start..=to)
                .find(|&t| (s[to] - s[t]).abs() <= near)
                .unwrap_or(to);
            Event {
                joint: j,
                start,
                end,
                opens: change > 0.0,
            }
        })
        .collect()
}
