//! Two-armed demonstrations (ALOHA, Reachy 2, two SO-101 arms, Baxter, TIAGo++): each arm
//! is explained on its own, on the log's one time axis, so an arm at rest while the other
//! works is a hold of that arm, not a switch of the whole robot. The two are then read
//! together: what each arm does when, and where one waits for the other.

use super::record::RunRecord;
use crate::log::Demo;
use crate::robot::arms::{two_arms, Side};
use crate::robot::RobotModel;

/// An arm whose fast speed is under this share of the other's takes no part in the task:
/// it is held throughout (Reachy 2's left arm while the right stores the apple). The same
/// share below which the motions reading counts a joint as still.
pub const IDLE_SHARE: f64 = crate::symbols::motions::STILL_SHARE;

/// One arm of the demo: its columns (arm joints, then its gripper's) and how fast it moves.
#[derive(Debug, Clone)]
pub struct ArmPart {
    pub side: Side,
    pub columns: Vec<usize>,
    pub joints: Vec<String>,
    /// 95th percentile of the norm of its arm joints' velocity.
    pub fast_speed: f64,
    /// Under [`IDLE_SHARE`] of the other arm's fast speed, or its gripper idle and its
    /// joints travelling under a quarter of the other arm's.
    pub idle: bool,
    /// Why it is idle, for the output.
    pub idle_why: Option<String>,
}

/// The demo's two arms, left then right, when its modelled joints are two arms that both
/// move; None for a one-armed demo.
pub fn parts(demo: &Demo) -> Option<[ArmPart; 2]> {
    let (n, d) = (demo.len(), demo.dof());
    // Each joint's range over the demo: whether it moves, and how far an arm travels.
    let range: Vec<f64> = (0..d)
        .map(|j| {
            let (lo, hi) = (0..n)
                .map(|t| demo.positions[t * d + j])
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                    (a.min(p), b.max(p))
                });
            hi - lo
        })
        .collect();
    let moving: Vec<bool> = range.iter().map(|r| *r > 1e-6).collect();
    let arms = two_arms(&demo.joint_names, &moving, RobotModel::is_gripper_name)?;
    let fast = |joints: &[usize]| {
        let mut speeds: Vec<f64> = (0..n)
            .map(|t| {
                joints
                    .iter()
                    .map(|&j| demo.velocities[t * d + j].powi(2))
                    .sum::<f64>()
                    .sqrt()
            })
            .filter(|s| s.is_finite())
            .collect();
        speeds.sort_by(f64::total_cmp);
        crate::scoring::quantile(&speeds, 0.95)
    };
    let speeds = [fast(&arms[0].joints), fast(&arms[1].joints)];
    // How far each arm's joints travel (the largest joint's range), and whether its
    // gripper acts at all.
    let travel = |joints: &[usize]| joints.iter().map(|&j| range[j]).fold(0.0, f64::max);
    let travels = [travel(&arms[0].joints), travel(&arms[1].joints)];
    let h = ((crate::symbols::visits::TREMOR_HALF_WINDOW_S / demo.sample_interval()).round()
        as usize)
        .max(1);
    // A gripper acts when it turns (a quarter of its own travel) and travels a quarter
    // as far as the other arm's gripper at least (a held gripper's jitter turns too).
    let grip_travel = [travel(&arms[0].grippers), travel(&arms[1].grippers)];
    let grips = |i: usize| {
        let far = arms[1 - i].grippers.is_empty()
            || grip_travel[i] >= crate::symbols::grasps::EVENT_SHARE * grip_travel[1 - i];
        far && arms[i]
            .grippers
            .iter()
            .any(|&j| !crate::symbols::grasps::events_of(demo, j, h).is_empty())
    };
    // Slow beside the other, or (its gripper never acting) drifting over under a quarter
    // of the other's travel, as a gripper event is a quarter of its own.
    let idle_why = |i: usize| -> Option<String> {
        let share = crate::symbols::grasps::EVENT_SHARE;
        if !(speeds[i] >= IDLE_SHARE * speeds[1 - i]) {
            Some(format!(
                "its fast speed {:.3} is under {:.0}% of the other arm's",
                speeds[i],
                100.0 * IDLE_SHARE
            ))
        } else if !grips(i) && travels[i] < share * travels[1 - i] {
            Some(format!(
                "its gripper never acts and its joints travel {:.3}, under {:.0}% of the other arm's {:.3}",
                travels[i],
                100.0 * share,
                travels[1 - i]
            ))
        } else {
            None
        }
    };
    let part = |i: usize| {
        let columns = arms[i].all();
        let idle_why = idle_why(i);
        ArmPart {
            side: arms[i].side,
            joints: columns
                .iter()
                .map(|&j| demo.joint_names[j].clone())
                .collect(),
            columns,
            fast_speed: speeds[i],
            idle: idle_why.is_some(),
            idle_why,
        }
    };
    Some([part(0), part(1)])
}

/// What one arm did: its run, or none for an idle arm.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ArmRun {
    pub side: Side,
    pub joints: Vec<String>,
    pub idle: bool,
    pub idle_why: Option<String>,
    pub fast_speed: f64,
    /// Samples `start..end` where the arm is at rest (the motions reading's rests).
    pub rests: Vec<(usize, usize)>,
    pub record: Option<RunRecord>,
}

/// One entry of the two arms' timeline, in seconds since the first sample.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Step {
    pub side: Side,
    pub start_s: f64,
    pub end_s: f64,
    #[serde(flatten)]
    pub what: StepKind,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum StepKind {
    /// The arm's controller of this symbol drives it.
    Controller { symbol: usize },
    /// The arm rests while the other moves, and moves again after.
    Wait { for_arm: Side },
    /// An idle arm, held throughout.
    Hold,
}

/// Both arms read together.
#[derive(Debug, Clone, serde::Serialize)]
pub struct TwoArms {
    pub arms: Vec<ArmRun>,
    /// Every arm's controllers and waits, in time order.
    pub timeline: Vec<Step>,
    /// Each arm's program and the timeline, as commented Python.
    pub program_text: String,
}

/// A rest is a wait when the other arm moves for at least this share of it.
const WAIT_SHARE: f64 = 0.5;

/// Where an arm holds still: the norm of its arm joints' velocity below the motions
/// reading's still share of the arm's own fast speed, until it passes the moving share
/// (hysteresis, so noise does not chatter). A gripper that works while its arm holds
/// does not end the hold. Samples `start..end`.
fn holds(demo: &Demo, part: &ArmPart) -> Vec<(usize, usize)> {
    use crate::symbols::motions::{MOVING_SHARE, STILL_SHARE};
    let (n, d) = (demo.len(), demo.dof());
    let arm: Vec<usize> = part
        .columns
        .iter()
        .copied()
        .filter(|&j| !RobotModel::is_gripper_name(&demo.joint_names[j]))
        .collect();
    let speed = |t: usize| {
        arm.iter()
            .map(|&j| demo.velocities[t * d + j].powi(2))
            .sum::<f64>()
            .sqrt()
    };
    let (still, moving) = (
        STILL_SHARE * part.fast_speed,
        MOVING_SHARE * part.fast_speed,
    );
    let mut out = Vec::new();
    let mut start: Option<usize> = None;
    for t in 0..n {
        let v = speed(t);
        match start {
            None if v < still => start = Some(t),
            Some(a) if !(v <= moving) => {
                out.push((a, t));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(a) = start {
        out.push((a, n));
    }
    out
}

/// Each arm of a two-armed job explained on its own by `explain` (an idle arm held, not
/// explained), then the two read together; None for a one-armed demo. The command line
/// and the workbench both take this path, each with its own way to explain a job.
pub fn explain_each(
    job: &super::Job,
    mut explain: impl FnMut(&super::Job, &ArmPart) -> anyhow::Result<RunRecord>,
) -> Option<anyhow::Result<TwoArms>> {
    let parts = parts(job.demo())?;
    let mut runs = Vec::new();
    for part in parts {
        if part.idle {
            runs.push((part, None));
            continue;
        }
        match explain(&job.for_arm(&part), &part) {
            Ok(record) => runs.push((part, Some(record))),
            Err(e) => return Some(Err(e)),
        }
    }
    Some(Ok(combine(job.demo(), runs)))
}

/// Read the two arms together: `runs` holds each arm's part and, unless it is idle, its
/// run's record; `demo` is the whole robot's (for its time axis).
pub fn combine(demo: &Demo, runs: Vec<(ArmPart, Option<RunRecord>)>) -> TwoArms {
    let n = demo.len();
    let time = |t: usize| demo.times[t.min(n.saturating_sub(1))];
    let end_time = demo.times.last().copied().unwrap_or(0.0);
    let arms: Vec<ArmRun> = runs
        .into_iter()
        .map(|(part, record)| {
            let rests = if part.idle {
                vec![(0, n)]
            } else {
                holds(demo, &part)
            };
            ArmRun {
                side: part.side,
                joints: part.joints,
                idle: part.idle,
                idle_why: part.idle_why,
                fast_speed: part.fast_speed,
                rests,
                record,
            }
        })
        .collect();
    let at_rest = |arm: &ArmRun, t: usize| arm.rests.iter().any(|&(a, b)| a <= t && t < b);
    let mut timeline = Vec::new();
    for (i, arm) in arms.iter().enumerate() {
        let other = &arms[1 - i];
        let Some(record) = &arm.record else {
            timeline.push(Step {
                side: arm.side,
                start_s: 0.0,
                end_s: end_time,
                what: StepKind::Hold,
            });
            continue;
        };
        for (k, row) in record.trace.iter().enumerate() {
            let end = record.trace.get(k + 1).map_or(n, |r| r.start);
            timeline.push(Step {
                side: arm.side,
                start_s: time(row.start),
                end_s: if end >= n { end_time } else { time(end) },
                what: StepKind::Controller { symbol: row.symbol },
            });
        }
        // Rests the arm moves on from while the other arm moves and switches controller.
        let other_switches: Vec<usize> = other
            .record
            .iter()
            .flat_map(|r| r.trace.iter().skip(1).map(|row| row.start))
            .collect();
        for &(a, b) in arm.rests.iter().filter(|&&(_, b)| b < n) {
            let other_moving = (a..b).filter(|&t| !at_rest(other, t)).count();
            let other_switched = other_switches.iter().any(|&s| a < s && s < b);
            if b > a && other_switched && other_moving as f64 >= WAIT_SHARE * (b - a) as f64 {
                timeline.push(Step {
                    side: arm.side,
                    start_s: time(a),
                    end_s: time(b),
                    what: StepKind::Wait {
                        for_arm: other.side,
                    },
                });
            }
        }
    }
    timeline.sort_by(|x, y| {
        x.start_s
            .total_cmp(&y.start_s)
            .then(x.side.cmp(&y.side))
            .then(x.end_s.total_cmp(&y.end_s))
    });
    let program_text = program_text(&arms, &timeline);
    TwoArms {
        arms,
        timeline,
        program_text,
    }
}

fn program_text(arms: &[ArmRun], timeline: &[Step]) -> String {
    use std::fmt::Write;
    let mut out = String::from(
        "# Two arms on one time axis (Funnel): each arm's program, then both in time order.\n",
    );
    for arm in arms {
        let side = arm.side.name();
        match &arm.record {
            None => {
                let _ = writeln!(
                    out,
                    "\n# {side} arm ({}): idle, held throughout",
                    arm.joints.join(", ")
                );
            }
            Some(r) => {
                let _ = writeln!(
                    out,
                    "\n# {side} arm ({}): {} controllers, K = {}",
                    arm.joints.join(", "),
                    r.summary.controllers,
                    r.summary.k
                );
                out.push_str(&r.program_text);
                if !r.program_text.ends_with('\n') {
                    out.push('\n');
                }
            }
        }
    }
    out.push_str("\n# In time order (seconds since the first sample):\n");
    for s in timeline {
        let what = match &s.what {
            StepKind::Controller { symbol } => format!("execute({symbol})"),
            StepKind::Wait { for_arm } => format!("wait for the {} arm", for_arm.name()),
            StepKind::Hold => "hold".to_string(),
        };
        let _ = writeln!(
            out,
            "#   {:7.2} {:7.2}  {:5}  {what}",
            s.start_s,
            s.end_s,
            s.side.name()
        );
    }
    out
}
