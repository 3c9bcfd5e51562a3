//! The paper's tower task: the PR2 takes blocks one by one off the top of one tower and
//! stacks them on another with its gripper, following the paper's rubric (move above
//! the block, lower, close the gripper, lift, move above the goal, lower, open, raise).
//! Each stage is a proportional controller towards a goal over the arm's joints and the
//! gripper's, so the gripper joint is in the log and in the model's state.

use super::{
    position_ik_within_limits, InspectionOptions, Recording, Scene, SceneObject, TruthSample,
};
use super::{ACTUATION_NOISE, POSITION_NOISE, SWITCH_RADIUS, VELOCITY_NOISE};
use crate::robot::RobotModel;
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use rand_xoshiro::Xoshiro256PlusPlus;

/// The stages of one block move, in order.
pub const RUBRIC: [&str; 8] = [
    "above block",
    "lower",
    "close gripper",
    "lift",
    "above goal",
    "lower",
    "open gripper",
    "raise",
];
/// Gripper finger angle (rad) when open, and when closed on a block.
pub const GRIPPER_OPEN: f64 = 0.45;
pub const GRIPPER_CLOSED: f64 = 0.12;
/// Edge of a block, and the tool's height above a block's centre when above it (metres).
const BLOCK: f64 = 0.05;
const ABOVE: f64 = 0.25;
const TOWER_FROM: [f64; 2] = [0.70, -0.36];
const TOWER_TO: [f64; 2] = [0.62, 0.02];
const GRIPPER_JOINT: &str = "r_gripper_l_finger_joint";

/// One rubric stage: a controller goal over the arm and gripper joints.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Stage {
    /// e.g. "block 2: close gripper".
    pub name: String,
    pub block: usize,
    /// Index into [`RUBRIC`], and its name.
    pub step: usize,
    pub rubric: String,
    pub goal: Vec<f64>,
    pub gain: f64,
}

/// Centre of the block at `level` (0 = on the table) of a tower at `xy`.
fn block_centre(xy: [f64; 2], level: usize, table: f64) -> Vector3<f64> {
    Vector3::new(xy[0], xy[1], table + BLOCK / 2.0 + level as f64 * BLOCK)
}

/// The scene: `opts.goals` blocks (2 to 6) stacked on the first tower, and the stages
/// that move them, top block first, onto the second.
pub fn tower_scene(robot: &RobotModel, opts: &InspectionOptions) -> Scene {
    let mut scene = super::build_scene(robot, opts);
    let blocks = opts.goals.clamp(2, 6);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(opts.seed ^ 0x70e4);
    let jitter = |rng: &mut Xoshiro256PlusPlus, xy: [f64; 2]| -> [f64; 2] {
        if opts.randomize_objects > 0.0 {
            let r = opts.randomize_objects;
            [xy[0] + rng.gen_range(-r..r), xy[1] + rng.gen_range(-r..r)]
        } else {
            xy
        }
    };
    let (from, to) = (jitter(&mut rng, TOWER_FROM), jitter(&mut rng, TOWER_TO));
    let table = scene.table_height;
    let with_gripper = |arm: Vec<f64>, g: f64| -> Vec<f64> { arm.into_iter().chain([g]).collect() };
    let ik = |p: Vector3<f64>| position_ik_within_limits(robot, &p, &scene.home);
    let lift = Vector3::new(0.0, 0.0, ABOVE);
    scene.objects = (0..blocks)
        .map(|b| {
            let c = block_centre(from, b, table);
            SceneObject {
                name: format!("block {b}"),
                rgb: super::PALETTE[b % super::PALETTE.len()],
                position: c.into(),
                size: BLOCK,
                goal: with_gripper(ik(c + lift), GRIPPER_OPEN),
                gain: 0.0,
                round: false,
            }
        })
        .collect();
    let mut stages = Vec::new();
    for (level_to, block) in (0..blocks).rev().enumerate() {
        let (pick, place) = (
            block_centre(from, block, table),
            block_centre(to, level_to, table),
        );
        let goals = [
            (pick + lift, GRIPPER_OPEN),
            (pick, GRIPPER_OPEN),
            (pick, GRIPPER_CLOSED),
            (pick + lift, GRIPPER_CLOSED),
            (place + lift, GRIPPER_CLOSED),
            (place, GRIPPER_CLOSED),
            (place, GRIPPER_OPEN),
            (place + lift, GRIPPER_OPEN),
        ];
        for (step, (p, g)) in goals.into_iter().enumerate() {
            stages.push(Stage {
                name: format!("block {block}: {}", RUBRIC[step]),
                block,
                step,
                rubric: RUBRIC[step].into(),
                goal: with_gripper(ik(p), g),
                gain: rng.gen_range(1.5..3.5) * opts.gain_scale,
            });
        }
    }
    scene.stages = stages;
    scene
}

/// Simulate the tower task. The log lists the gripper joint after the arm's.
pub fn simulate_tower(robot: &RobotModel, opts: &InspectionOptions) -> (Scene, Recording) {
    let scene = tower_scene(robot, opts);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(opts.seed);
    let arm = robot.dof();
    let dof = arm + 1;
    let dt = 1.0 / opts.joint_rate_hz;
    let vel_noise = Normal::new(
        0.0,
        VELOCITY_NOISE * opts.noise_scale * opts.velocity_noise_scale,
    )
    .unwrap();
    let pos_noise = Normal::new(0.0, POSITION_NOISE * opts.noise_scale).unwrap();
    let act_noise = Normal::new(0.0, ACTUATION_NOISE * opts.noise_scale).unwrap();
    let visits: Vec<usize> = (0..scene.stages.len()).collect();
    let mut names = robot.joint_names();
    names.push(
        robot
            .end_joints
            .iter()
            .map(|j| j.name.clone())
            .next()
            .unwrap_or_else(|| GRIPPER_JOINT.into()),
    );
    let mut rec = Recording::empty(names, visits.clone(), vec![], (0..dof).collect());
    let mut q: Vec<f64> = scene.home.iter().copied().chain([GRIPPER_OPEN]).collect();
    let mut places: Vec<[f64; 3]> = scene.objects.iter().map(|o| o.position).collect();
    let mut held: Option<usize> = None;
    let mut sample = 0usize;
    for (segment, stage) in scene.stages.iter().enumerate() {
        // The block leaves the tower with the lift and stays where it is let go.
        match stage.step {
            3 => held = Some(stage.block),
            6 => {
                let prev = &scene.stages[segment - 1];
                places[stage.block] = robot.chain.tool_position(&prev.goal).into();
                held = None;
            }
            _ => {}
        }
        let goal = &stage.goal;
        let mut gain = stage.gain;
        if opts.gain_spread > 0.0 {
            let s = (1.0 + opts.gain_spread).ln();
            gain *= rng.gen_range(-s..s).exp();
        }
        let distance = |q: &[f64]| -> f64 {
            goal.iter()
                .zip(q)
                .map(|(g, x)| (g - x).powi(2))
                .sum::<f64>()
                .sqrt()
        };
        let radius = SWITCH_RADIUS.max(distance(&q) * (1.0 - opts.switch_at));
        while distance(&q) >= radius {
            let u: Vec<f64> = goal
                .iter()
                .zip(&q)
                .map(|(g, x)| gain * (g - x) + act_noise.sample(&mut rng))
                .collect();
            rec.stamps_ns
                .push((sample as f64 * dt * 1e9).round() as u64);
            rec.positions
                .push(q.iter().map(|x| x + pos_noise.sample(&mut rng)).collect());
            rec.velocities
                .push(u.iter().map(|v| v + vel_noise.sample(&mut rng)).collect());
            rec.truth.push(TruthSample {
                sample,
                segment,
                object: segment,
                gain,
            });
            if opts.images && sample.is_multiple_of(opts.image_every) {
                if let Some(b) = held {
                    places[b] = robot.chain.tool_position(&q).into();
                }
                rec.frames.push((sample, q.clone()));
                rec.frame_objects.push(places.clone());
            }
            for j in 0..dof {
                q[j] += u[j] * dt;
            }
            sample += 1;
            assert!(sample < 50_000_000, "demonstrator failed to converge");
        }
    }
    if !opts.velocities {
        for v in rec.velocities.iter_mut() {
            v.clear();
        }
    }
    (scene, rec)
}
