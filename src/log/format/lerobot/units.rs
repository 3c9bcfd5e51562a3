//! Datasets whose state is an end effector's pose (UMI and other hand-held grippers):
//! told from the names, rotations kept continuous, and the declared rate checked
//! against how fast a hand moves; and the units of joint positions that do not say.

use super::super::super::{AngleUnits as Units, LoadOptions};
use super::meta::Dataset;
use crate::robot::RobotModel;

/// How an end effector's orientation is kept in a task-space state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Rotation {
    /// A rotation vector (axis times angle): x, y, z.
    AxisAngle([usize; 3]),
    /// Roll, pitch, yaw.
    Euler([usize; 3]),
    /// x, y, z, w.
    Quaternion([usize; 4]),
}

/// An end effector's pose in task space (hand-held grippers such as UMI, end-effector
/// datasets): the state's columns of its position and its rotation.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(super) struct TaskSpace {
    pub(super) position: [usize; 3],
    pub(super) rotation: Option<Rotation>,
}

/// Words of a state name, lower case: `eef_rot_axis_angle_x` -> eef, rot, axis, angle, x.
pub(super) fn name_words(name: &str) -> Vec<String> {
    name.to_ascii_lowercase()
        .split(|c: char| !c.is_ascii_alphanumeric())
        .filter(|w| !w.is_empty())
        .map(str::to_string)
        .collect()
}

/// The task-space layout the names describe: three position channels (`x`, `y`, `z` as
/// the last word of a position's name, or alone), and a rotation as an axis-angle vector,
/// roll-pitch-yaw or a quaternion, where the names say so. None for joint states.
pub(super) fn task_space(names: &[String]) -> Option<TaskSpace> {
    const ROTATION_WORDS: [&str; 6] = ["rot", "rotation", "axis", "angle", "rotvec", "orientation"];
    const POSITION_WORDS: [&str; 9] = [
        "pos",
        "position",
        "xyz",
        "eef",
        "ee",
        "tcp",
        "cartesian",
        "translation",
        "trans",
    ];
    let words: &Vec<Vec<String>> = &names.iter().map(|n| name_words(n)).collect();
    let last = |i: usize| words[i].last().map(String::as_str).unwrap_or("");
    let has = |i: usize, set: &[&str]| words[i].iter().any(|w| set.contains(&w.as_str()));
    let find = |pred: &dyn Fn(usize) -> bool| (0..names.len()).find(|&i| pred(i));
    let axis = |a: &'static str| {
        find(&move |i| {
            last(i) == a
                && !has(i, &ROTATION_WORDS)
                && !has(i, &["quat", "quaternion"])
                && (words[i].len() == 1 || has(i, &POSITION_WORDS))
        })
    };
    let position = [axis("x")?, axis("y")?, axis("z")?];
    let rot = |a: &'static str| find(&move |i| last(i) == a && has(i, &ROTATION_WORDS));
    let word = |w: &'static str| find(&move |i| words[i].iter().any(|x| x == w));
    let quat = |a: &'static str| {
        find(&move |i| {
            last(i) == format!("q{a}") || (last(i) == a && has(i, &["quat", "quaternion"]))
        })
    };
    let rotation = if let (Some(x), Some(y), Some(z)) = (rot("x"), rot("y"), rot("z")) {
        Some(Rotation::AxisAngle([x, y, z]))
    } else if let (Some(r), Some(p), Some(y)) = (word("roll"), word("pitch"), word("yaw")) {
        Some(Rotation::Euler([r, p, y]))
    } else if let (Some(x), Some(y), Some(z), Some(w)) =
        (quat("x"), quat("y"), quat("z"), quat("w"))
    {
        Some(Rotation::Quaternion([x, y, z, w]))
    } else {
        None
    };
    Some(TaskSpace { position, rotation })
}

/// Make a task-space rotation continuous in place (rows of `width`): a rotation vector
/// whose angle crosses pi flips to the other side, roll-pitch-yaw jump by 2 pi, a
/// quaternion may change sign; each is the same rotation, so the one nearest the previous
/// row is kept. Returns how many rows were changed.
pub(super) fn unwrap_rotation(positions: &mut [f64], width: usize, rotation: Rotation) -> usize {
    use std::f64::consts::TAU;
    let rows = positions.len() / width;
    let mut changed = 0;
    for t in 1..rows {
        let (before, now) = positions.split_at_mut(t * width);
        let prev = &before[(t - 1) * width..];
        let row = &mut now[..width];
        let dist = |a: &[f64], idx: &[usize], cand: &[f64]| -> f64 {
            idx.iter().zip(cand).map(|(&i, c)| (a[i] - c).powi(2)).sum()
        };
        match rotation {
            Rotation::AxisAngle(idx) => {
                let v: Vec<f64> = idx.iter().map(|&i| row[i]).collect();
                let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
                if norm < 1e-9 {
                    continue;
                }
                let best = [-2.0, -1.0, 1.0, 2.0]
                    .iter()
                    .map(|k| {
                        v.iter()
                            .map(|x| x + k * TAU * x / norm)
                            .collect::<Vec<f64>>()
                    })
                    .min_by(|a, b| dist(prev, &idx, a).total_cmp(&dist(prev, &idx, b)))
                    .filter(|c| dist(prev, &idx, c) < dist(prev, &idx, &v));
                if let Some(c) = best {
                    for (&i, x) in idx.iter().zip(c) {
                        row[i] = x;
                    }
                    changed += 1;
                }
            }
            Rotation::Euler(idx) => {
                let mut any = false;
                for &i in &idx {
                    let k = ((prev[i] - row[i]) / TAU).round();
                    if k != 0.0 {
                        row[i] += k * TAU;
                        any = true;
                    }
                }
                changed += usize::from(any);
            }
            Rotation::Quaternion(idx) => {
                let dot: f64 = idx.iter().map(|&i| prev[i] * row[i]).sum();
                if dot < 0.0 {
                    for &i in &idx {
                        row[i] = -row[i];
                    }
                    changed += 1;
                }
            }
        }
    }
    changed
}

/// A task-space state: its rotation made continuous, and what was read, in `notes`.
pub(super) fn read_task_space(
    ds: &Dataset,
    ts: &TaskSpace,
    positions: &mut [f64],
    notes: &mut Vec<String>,
) {
    let width = ds.joint_names.len();
    let name = |i: usize| ds.joint_names[i].as_str();
    let rotation = match ts.rotation {
        None => "no rotation named".to_string(),
        Some(r) => {
            let (kind, idx): (&str, Vec<usize>) = match r {
                Rotation::AxisAngle(i) => ("an axis-angle vector", i.to_vec()),
                Rotation::Euler(i) => ("roll, pitch and yaw", i.to_vec()),
                Rotation::Quaternion(i) => ("a quaternion", i.to_vec()),
            };
            let changed = unwrap_rotation(positions, width, r);
            format!(
                "rotation as {kind} ({}), kept continuous as a rotation ({changed} row(s) turned to the equivalent nearest the row before)",
                idx.iter().map(|&i| name(i)).collect::<Vec<_>>().join(", ")
            )
        }
    };
    let grippers: Vec<&str> = ds
        .joint_names
        .iter()
        .filter(|n| RobotModel::is_gripper_name(n))
        .map(String::as_str)
        .collect();
    notes.push(format!(
        "an end effector's pose in task space, not joints: position ({}, {}, {}; taken as metres), {rotation}; {}; explained with the same switching-controller model in these coordinates",
        name(ts.position[0]),
        name(ts.position[1]),
        name(ts.position[2]),
        if grippers.is_empty() {
            "no gripper named".to_string()
        } else {
            format!("{} as the gripper", grippers.join(", "))
        }
    ));
}

/// How fast a person's hand moves when it reaches: peak speeds of 0.5 to 1.5 m/s (the
/// motor-control literature on reaching; not a figure of Funnel's simulator). A hand
/// whose fast speed (95th percentile) is far below the low end at the declared rate says
/// the rate is likely wrong.
pub(super) const HAND_FAST_SPEED_M_S: f64 = 0.5;

/// A note when an end effector's motion, at the dataset's declared rate, is far slower
/// than a hand moves (UMI's hand-held data declares 10 fps and moves as if at about
/// 60): its fast speed, and the rate at which it would be a hand's.
pub(super) fn rate_against_the_motion(
    fps: f64,
    width: usize,
    ts: &TaskSpace,
    positions: &[f64],
    times: &[f64],
) -> Option<String> {
    let n = times.len();
    if n < 3 {
        return None;
    }
    let mut speeds: Vec<f64> = (1..n)
        .filter_map(|t| {
            let dt = times[t] - times[t - 1];
            let d2: f64 = ts
                .position
                .iter()
                .map(|&j| (positions[t * width + j] - positions[(t - 1) * width + j]).powi(2))
                .sum();
            (dt > 0.0).then(|| d2.sqrt() / dt)
        })
        .filter(|v| v.is_finite())
        .collect();
    speeds.sort_by(f64::total_cmp);
    let fast = *speeds.get(speeds.len() * 95 / 100)?;
    if !(fast > 0.0) || fast * 4.0 >= HAND_FAST_SPEED_M_S {
        return None;
    }
    let implied = fps * HAND_FAST_SPEED_M_S / fast;
    Some(format!(
        "the declared rate may not be the recording's: at {} fps the end effector's fast speed (95th percentile) is {:.3} m/s, \
         under a quarter of a hand's reach (0.5 to 1.5 m/s at the peak); at about {:.0} fps it would be 0.5 m/s. \
         Explained at the declared rate; the timing of controllers scales with it",
        fps, fast, implied
    ))
}

/// The positions' units: given, else read off the values of the arm's joints; degrees
/// are converted to radians in place (a gripper keeps its own units). None where the
/// values fit both degrees and LeRobot's normalised range.
pub(super) fn read_units(
    ds: &Dataset,
    positions: &mut [f64],
    opts: &LoadOptions,
    notes: &mut Vec<String>,
) -> Option<Units> {
    let width = ds.joint_names.len();
    let grippers: Vec<bool> = ds
        .joint_names
        .iter()
        .map(|j| RobotModel::is_gripper_name(j))
        .collect();
    let arm_max = positions
        .iter()
        .enumerate()
        .filter(|(i, _)| !grippers[i % width])
        .map(|(_, p)| p.abs())
        .fold(0.0f64, f64::max);
    let units = match opts.units {
        Some(u) => {
            notes.push(format!("positions taken as {u:?} (load option `units`)"));
            Some(u)
        }
        None if arm_max <= std::f64::consts::TAU => {
            notes.push(format!(
                "positions read as radians (the arm's largest is {arm_max:.2})"
            ));
            Some(Units::Radians)
        }
        None if arm_max > 100.5 => {
            notes.push(format!(
                "positions read as degrees (the arm's largest is {arm_max:.1}, beyond LeRobot's normalised range)"
            ));
            Some(Units::Degrees)
        }
        None => {
            notes.push(format!(
                "positions are degrees or LeRobot's normalised range (-100..100, the gripper 0..100): the dataset does not say \
                 which and the values (up to {arm_max:.1}) fit both; explained in these units, in joint space (for forward \
                 kinematics give them: load option `units`)"
            ));
            None
        }
    };
    if units == Some(Units::Degrees) {
        for (i, p) in positions.iter_mut().enumerate() {
            if !grippers[i % width] {
                *p = p.to_radians();
            }
        }
        notes.push("the arm's degrees converted to radians (a gripper keeps its own units)".into());
    }
    units
}
