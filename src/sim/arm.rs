//! Demonstrations as arms with trajectory controllers record them: a UR5, Franka Panda,
//! Unitree Z1 or the PR2 arm moves between joint-space goals with the speed profiles of
//! planners and trajectory controllers (minimum-jerk, trapezoidal velocity, a servo that
//! lags behind a trapezoid, curved via-point paths), rests at each goal, starts from a
//! park pose, may close and open its gripper while the arm holds still, and is recorded
//! at 100-500 Hz with stamp jitter, dropped messages, encoder noise, velocities or none,
//! the driver's joint order, and a robot description on its topic or not.
//!
//! Ground truth: each move, with the rest after it, is one controller (the park rest
//! belongs to the first move); a goal's label is its index (another label when the
//! gripper is closed there), and the gripper's close and open are labels of their own.

use motion::span;
use motion::Motion;
use motion::Move;
use motion::Sample;
mod motion;
mod options;

use super::{shape_visits, Recording, Scene, SceneObject};
use crate::robot::RobotModel;
use crate::truth::TruthSample;
pub use options::{closed_label, gripper_labels, ArmOptions, Profile};
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use rand_xoshiro::Xoshiro256PlusPlus;

/// Simulate an arm demonstration. The robot's modelled joints are the chain's, plus its
/// gripper joint when `gripper` is set and it has one.
pub fn simulate_arm(robot: &RobotModel, opts: &ArmOptions) -> (Scene, Recording) {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(opts.seed ^ 0xa4a4);
    let arm = robot.dof();
    let gripper = if opts.gripper {
        robot.end_joints.first()
    } else {
        None
    };
    let dof = arm + usize::from(gripper.is_some());
    let mut names = robot.joint_names();
    if let Some(g) = gripper {
        names.push(g.name.clone());
    }
    let (goals, separation) = draw_goals(robot, opts, &mut rng);
    let grip = gripper.map(|g| match g.limits {
        Some((lo, hi)) => (lo + 0.1 * (hi - lo), lo + 0.9 * (hi - lo)),
        None => (0.0, 0.0),
    });
    let park = park_pose(robot, &goals, separation, &mut rng);
    // Without a park pose the demo starts moving at once, from a pose away from the goals
    // (starting at a goal would make the first move one that never moves).
    let mut start: Vec<f64> = park.clone();
    if let Some((_, open)) = grip {
        start.push(open);
    }
    let visits = shape_visits(opts.shape, opts.goals, opts.moves, opts.seed);
    let plan = plan_moves(opts, &goals, &visits, &start, grip, &mut rng);
    let burst = if opts.drop_burst {
        Some(rng.gen_range(0.2..0.8))
    } else {
        None
    };
    let motion = Motion {
        dt: 1.0 / opts.rate_hz,
        arm,
        dof,
        gripper_labels: gripper_labels(opts.goals),
    };
    let samples = motion.play(&plan, &start, opts.park, &mut rng);
    let prismatic: Vec<bool> = robot
        .chain
        .joints
        .iter()
        .chain(gripper)
        .map(|j| j.kind == crate::robot::JointKind::Prismatic)
        .collect();
    let mut rec = Recording::empty(names.clone(), visits, vec![], (0..dof).collect());
    record_samples(&mut rec, samples, opts, burst, &prismatic, &mut rng);
    list_joints(&mut rec, robot, &names, opts, gripper.is_some());
    (scene_of(robot, &goals, park, opts.seed), rec)
}

/// Random postures far enough apart, with the separation reached (relaxed while goals are
/// hard to place).
fn draw_goals(
    robot: &RobotModel,
    opts: &ArmOptions,
    rng: &mut Xoshiro256PlusPlus,
) -> (Vec<Vec<f64>>, f64) {
    let mut goals: Vec<Vec<f64>> = Vec::new();
    let mut separation = opts.goal_separation;
    let mut tries = 0;
    while goals.len() < opts.goals.max(1) {
        let g = random_posture(robot, rng);
        if goals
            .iter()
            .all(|h| super::joint_distance(&g, h) >= separation)
        {
            goals.push(g);
        }
        tries += 1;
        if tries % 2000 == 0 {
            separation *= 0.9;
        }
    }
    (goals, separation)
}

fn random_posture(robot: &RobotModel, rng: &mut Xoshiro256PlusPlus) -> Vec<f64> {
    (0..robot.dof())
        .map(|j| {
            let (lo, hi) = span(robot, j);
            rng.gen_range(lo..hi)
        })
        .collect()
}

/// The park pose: the middle of the joints' spans, moved away from every goal (a park
/// pose is out of the task's way).
fn park_pose(
    robot: &RobotModel,
    goals: &[Vec<f64>],
    separation: f64,
    rng: &mut Xoshiro256PlusPlus,
) -> Vec<f64> {
    let mut park: Vec<f64> = (0..robot.dof())
        .map(|j| {
            let (lo, hi) = span(robot, j);
            0.5 * (lo + hi)
        })
        .collect();
    for _ in 0..2000 {
        if goals
            .iter()
            .all(|g| super::joint_distance(g, &park) >= 0.5 * separation)
        {
            break;
        }
        park = random_posture(robot, rng);
    }
    park
}

/// The plan: arm moves to each visit's goal, each followed (with a gripper, whose closed
/// and open positions `grip` gives) by a close or an open, alternating, while the arm rests.
fn plan_moves(
    opts: &ArmOptions,
    goals: &[Vec<f64>],
    visits: &[usize],
    start: &[f64],
    grip: Option<(f64, f64)>,
    rng: &mut Xoshiro256PlusPlus,
) -> Vec<Move> {
    let arm = goals[0].len();
    let pick_profile = |rng: &mut Xoshiro256PlusPlus| match opts.profile {
        Profile::Mixed => [
            Profile::MinJerk,
            Profile::Trapezoid,
            Profile::Lag,
            Profile::Via,
        ][rng.gen_range(0..4)],
        p => p,
    };
    let mut plan: Vec<Move> = Vec::new();
    let mut grip_closed = false;
    let mut state = start.to_vec();
    let (close_label, open_label) = gripper_labels(opts.goals);
    for (i, &v) in visits.iter().enumerate() {
        let mut target = goals[v].clone();
        if opts.scatter > 0.0 {
            let scatter = Normal::new(0.0, opts.scatter).unwrap();
            for x in target.iter_mut() {
                *x += scatter.sample(rng);
            }
        }
        if grip.is_some() {
            target.push(state[arm]);
        }
        let profile = pick_profile(rng);
        let mut duration = rng.gen_range(opts.move_seconds.0..=opts.move_seconds.1);
        let mut rest = rng.gen_range(opts.rest_seconds.0..=opts.rest_seconds.1);
        let mut shape_parameter = 0.0;
        let last = i + 1 == visits.len();
        match profile {
            Profile::Proportional => {
                // Switch once the error is down to 12-40% of its start: ln(1/e)/k seconds.
                let k = rng.gen_range(0.6..2.0);
                let e: f64 = rng.gen_range(0.12..0.40);
                shape_parameter = k;
                duration = (1.0 / e).ln() / k;
                rest = if last || grip.is_some() { 1.5 } else { 0.0 };
            }
            Profile::Kinesthetic => {
                shape_parameter = rng.gen_range(0.05..0.40);
                rest = if last || grip.is_some() || rng.gen_bool(0.3) {
                    rng.gen_range(0.3..1.2)
                } else {
                    0.0
                };
            }
            _ => {}
        }
        plan.push(Move {
            target: target.clone(),
            label: if grip_closed {
                closed_label(opts.goals, v)
            } else {
                v
            },
            profile,
            duration,
            rest,
            shape_parameter,
        });
        state = target;
        if let Some((closed, open)) = grip {
            grip_closed = !grip_closed;
            let mut t = state.clone();
            t[arm] = if grip_closed { closed } else { open };
            plan.push(Move {
                target: t.clone(),
                label: if grip_closed { close_label } else { open_label },
                profile: Profile::MinJerk,
                duration: rng.gen_range(0.4..1.0),
                rest: rng.gen_range(opts.rest_seconds.0.max(0.2)..=opts.rest_seconds.1.max(0.3)),
                shape_parameter: 0.0,
            });
            state = t;
        }
    }
    plan
}

/// The recorder's view of the true samples: dropped messages (at random, in a burst, in
/// stalls), jittered stamps, stale repeats, encoder noise and quantisation, noisy or
/// missing velocities.
fn record_samples(
    rec: &mut Recording,
    samples: Vec<Sample>,
    opts: &ArmOptions,
    burst: Option<f64>,
    prismatic: &[bool],
    rng: &mut Xoshiro256PlusPlus,
) {
    let dt = 1.0 / opts.rate_hz;
    let noise = Normal::new(0.0, opts.encoder_noise.max(0.0)).unwrap();
    // A driver's velocity is its own derivative estimate: a little noisier than positions.
    let velocity_noise =
        Normal::new(0.0, (0.2 * opts.encoder_noise * opts.rate_hz).max(0.0)).unwrap();
    let jitter = Normal::new(0.0, (opts.stamp_jitter * dt).max(0.0)).unwrap();
    let duration = samples.len() as f64 * dt;
    let burst_at = burst.map(|b| (b * duration, b * duration + rng.gen_range(0.1..0.3)));
    // Drawn only when asked for, so that other demos' draws stay as they were.
    let stalls: Vec<(f64, f64)> = (0..opts.stalls)
        .map(|_| {
            let a = rng.gen_range(0.05..0.95) * duration;
            (a, a + rng.gen_range(0.05..0.25))
        })
        .collect();
    let mut last_stamp: i64 = -1;
    let mut last_written: Option<Vec<f64>> = None;
    for (t, qq, vv, segment, label) in samples {
        if rng.gen_bool(opts.drop_rate.clamp(0.0, 0.5))
            || burst_at.is_some_and(|(a, b)| t >= a && t < b)
            || stalls.iter().any(|(a, b)| t >= *a && t < *b)
        {
            continue;
        }
        let stale = opts.stale_rate > 0.0 && rng.gen_bool(opts.stale_rate.clamp(0.0, 0.5));
        let stamp = ((t + jitter.sample(rng)).max(0.0) * 1e9).round() as i64;
        // Jitter never reorders messages: a recorder stamps them in order.
        let stamp = stamp.max(last_stamp + 1);
        last_stamp = stamp;
        rec.stamps_ns.push(stamp as u64);
        let measured: Vec<f64> = match (&last_written, stale) {
            (Some(prev), true) => prev.clone(),
            _ => qq
                .iter()
                .zip(prismatic)
                .map(|(x, &p)| {
                    let x = x + noise.sample(rng) * if p { 0.1 } else { 1.0 };
                    if opts.quantum > 0.0 && !p {
                        (x / opts.quantum).round() * opts.quantum
                    } else {
                        x
                    }
                })
                .collect(),
        };
        last_written = Some(measured.clone());
        rec.positions.push(measured);
        rec.velocities.push(if opts.velocities {
            vv.iter().map(|v| v + velocity_noise.sample(rng)).collect()
        } else {
            vec![]
        });
        rec.truth.push(TruthSample {
            sample: rec.truth.len(),
            segment,
            object: label,
            gain: 0.0,
        });
    }
}

/// The joints the driver lists and their order in its messages: a gripper the demo does
/// not use is listed (constant), as drivers do.
fn list_joints(
    rec: &mut Recording,
    robot: &RobotModel,
    names: &[String],
    opts: &ArmOptions,
    uses_gripper: bool,
) {
    if !uses_gripper {
        for j in &robot.end_joints {
            rec.extra_joints
                .push((j.name.clone(), j.limits.map_or(0.0, |(lo, _)| lo)));
        }
        // Panda lists its mimic finger joint too.
        if opts.robot == "panda" {
            rec.extra_joints.push(("panda_finger_joint2".into(), 0.0));
        }
    }
    let listed: Vec<String> = names
        .iter()
        .cloned()
        .chain(rec.extra_joints.iter().map(|e| e.0.clone()))
        .collect();
    let mut order: Vec<usize> = (0..listed.len()).collect();
    if opts.alphabetical {
        order.sort_by(|&a, &b| listed[a].cmp(&listed[b]));
    }
    rec.message_order = order;
}

/// The goals as the scene's objects (at the tool's position), seen by a camera over the
/// table's front.
fn scene_of(robot: &RobotModel, goals: &[Vec<f64>], park: Vec<f64>, seed: u64) -> Scene {
    let objects: Vec<SceneObject> = goals
        .iter()
        .enumerate()
        .map(|(i, g)| {
            let p = robot.chain.tool_position(g);
            SceneObject {
                name: format!("goal {i}"),
                rgb: [200, 200, 200],
                position: [p.x, p.y, p.z],
                size: 0.0,
                goal: g.clone(),
                gain: 0.0,
                round: false,
            }
        })
        .collect();
    let camera = crate::robot::CameraModel::ideal(
        160,
        120,
        152.0,
        crate::robot::CameraModel::look_at(
            nalgebra::Point3::new(1.5, 0.0, 1.2),
            nalgebra::Point3::new(0.0, 0.0, 0.4),
        ),
    );
    Scene {
        objects,
        camera,
        home: park,
        table_height: 0.0,
        image_noise: 0.0,
        noise_seed: seed,
        brightness: 1.0,
        stages: vec![],
    }
}
