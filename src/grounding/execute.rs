//! Synthesis: the induced program run in the simulator on a scene, each instruction's
//! goal read off the current image by its symbol's grounding network and reached with
//! the proportional law and the symbol's inferred gain; and, for comparison, the
//! end-to-end network driving the arm alone. Also the projection-error test of the
//! grounding networks on rearranged scenes.

use super::{goal_pixel, input_of, GroundingNet};
use crate::robot::RobotModel;
use crate::sim::{self, Recording, Scene, TruthSample};
use anyhow::{bail, Result};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// Sample rate of executions, and a camera frame every this many samples.
pub const RATE_HZ: f64 = 100.0;
pub const IMAGE_EVERY: usize = 3;
/// A move ends when the arm is this close to its goal (joint-space norm) or after this long.
const ARRIVED: f64 = sim::SWITCH_RADIUS;
const MOVE_LIMIT_S: f64 = 8.0;
/// A visit: the tool within this distance of an object's hover point (objects are at
/// least 12 cm apart, so the nearest object within it is unambiguous).
const VISIT_RADIUS_M: f64 = 0.06;

/// The paper's scene with its objects placed anew: uniformly over the table, at least 12
/// cm apart (seeded), goals solved again by inverse kinematics.
pub fn rearranged_scene(robot: &RobotModel, seed: u64) -> Scene {
    let mut scene = sim::build_scene(robot, &sim::InspectionOptions::default());
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ 0x5eed_5ce2e);
    let mut xy: Vec<[f64; 2]> = Vec::new();
    while xy.len() < scene.objects.len() {
        let p = [rng.gen_range(0.52..0.80), rng.gen_range(-0.60..0.20)];
        if xy.iter().all(|q| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt() >= 0.12) {
            xy.push(p);
        }
    }
    let home = scene.home.clone();
    for (o, p) in scene.objects.iter_mut().zip(&xy) {
        let hover = o.goal_height();
        o.position[0] = p[0];
        o.position[1] = p[1];
        o.goal = sim::position_ik(robot, &Vector3::new(p[0], p[1], hover), &home);
    }
    scene
}

/// The object each symbol stands for: the one whose goal in the demo's scene is nearest
/// the symbol's goal.
pub fn symbol_objects(demo_scene: &Scene, goals: &[Vec<f64>]) -> Vec<usize> {
    goals
        .iter()
        .map(|g| {
            (0..demo_scene.objects.len())
                .min_by(|&a, &b| dist(&demo_scene.objects[a].goal, g).total_cmp(&dist(&demo_scene.objects[b].goal, g)))
                .unwrap_or(0)
        })
        .collect()
}

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>().sqrt()
}

/// Projection error of each symbol's predicted goal on one scene (arm at home), pixels.
pub fn projection_errors(robot: &RobotModel, scene: &Scene, nets: &[GroundingNet], objects: &[usize]) -> Result<Vec<f64>> {
    let cam = &scene.camera;
    let img = input_of(sim::render_scene(robot, scene, &scene.home), cam.width, cam.height);
    nets.iter()
        .zip(objects)
        .map(|(net, &o)| {
            let q = net.predict(&img)?;
            let p = goal_pixel(robot, cam, &q).ok_or_else(|| anyhow::anyhow!("predicted goal behind the camera"))?;
            let t = goal_pixel(robot, cam, &scene.objects[o].goal).ok_or_else(|| anyhow::anyhow!("true goal behind the camera"))?;
            Ok(((p.0 - t.0).powi(2) + (p.1 - t.1).powi(2)).sqrt())
        })
        .collect()
}

/// How an execution went.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Outcome {
    pub method: String,
    /// Objects the program means to visit, in order.
    pub intended: Vec<usize>,
    /// Objects the arm visited, in order (consecutive repeats merged).
    pub visited: Vec<usize>,
    pub success: bool,
    /// Mean distance from where each move ended to its intended object's goal (tool frame).
    pub reach_error_m: f64,
    pub samples: usize,
    pub seconds: f64,
}

/// A recording under construction. Sensors are noisy as in the simulator's demos (seeded),
/// so the log reads like a recorded one and the filter's noise scales are derived from it.
struct Recorder {
    rec: Recording,
    t: usize,
    rng: Xoshiro256PlusPlus,
}

impl Recorder {
    fn new(robot: &RobotModel) -> Self {
        Recorder {
            rec: Recording::empty(robot.joint_names(), vec![], vec![], (0..robot.dof()).collect()),
            t: 0,
            rng: Xoshiro256PlusPlus::seed_from_u64(0xe8ec),
        }
    }
    fn push(&mut self, q: &[f64], u: &[f64], segment: usize, object: usize, gain: f64) {
        use rand_distr::{Distribution, Normal};
        let (pn, vn) = (Normal::new(0.0, sim::POSITION_NOISE).unwrap(), Normal::new(0.0, sim::VELOCITY_NOISE).unwrap());
        self.rec.stamps_ns.push((self.t as f64 * 1e9 / RATE_HZ).round() as u64);
        let noisy_q: Vec<f64> = q.iter().map(|x| x + pn.sample(&mut self.rng)).collect();
        let noisy_u: Vec<f64> = u.iter().map(|x| x + vn.sample(&mut self.rng)).collect();
        self.rec.positions.push(noisy_q);
        self.rec.velocities.push(noisy_u);
        self.rec.truth.push(TruthSample { sample: self.t, segment, object, gain });
        if self.t.is_multiple_of(IMAGE_EVERY) {
            self.rec.frames.push((self.t, q.to_vec()));
        }
        self.t += 1;
    }
}

/// The object whose hover point the tool is within reach of, if any.
fn near_object(robot: &RobotModel, scene: &Scene, q: &[f64]) -> Option<usize> {
    let p = robot.chain.tool_position(q);
    scene
        .objects
        .iter()
        .enumerate()
        .map(|(i, o)| (i, (robot.chain.tool_position(&o.goal) - p).norm()))
        .filter(|(_, d)| *d < VISIT_RADIUS_M)
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(i, _)| i)
}

fn merged(v: impl IntoIterator<Item = usize>) -> Vec<usize> {
    let mut out: Vec<usize> = Vec::new();
    for x in v {
        if out.last() != Some(&x) {
            out.push(x);
        }
    }
    out
}

/// Run the program's trace on `scene` with grounded goals and inferred gains.
pub fn run_grounded(robot: &RobotModel, scene: &Scene, trace: &[usize], gains: &[f64], nets: &[GroundingNet], objects: &[usize]) -> Result<(Recording, Outcome)> {
    let t0 = std::time::Instant::now();
    let cam = &scene.camera;
    let dt = 1.0 / RATE_HZ;
    let mut q = scene.home.clone();
    let mut rec = Recorder::new(robot);
    let mut visited = Vec::new();
    let mut reach = Vec::new();
    for (segment, &s) in trace.iter().enumerate() {
        let net = nets.get(s).ok_or_else(|| anyhow::anyhow!("no grounding network for symbol {s}"))?;
        let img = input_of(sim::render_scene(robot, scene, &q), cam.width, cam.height);
        let goal = net.predict(&img)?;
        let k = gains.get(s).copied().unwrap_or(2.0);
        let steps = (MOVE_LIMIT_S * RATE_HZ) as usize;
        for _ in 0..steps {
            let u: Vec<f64> = goal.iter().zip(&q).map(|(g, x)| k * (g - x)).collect();
            rec.push(&q, &u, segment, objects.get(s).copied().unwrap_or(0), k);
            for (x, v) in q.iter_mut().zip(&u) {
                *x += v * dt;
            }
            robot.chain.clamp(&mut q);
            if dist(&goal, &q) < ARRIVED {
                break;
            }
        }
        visited.push(near_object(robot, scene, &q).unwrap_or(usize::MAX));
        if let Some(o) = objects.get(s).and_then(|&o| scene.objects.get(o)) {
            reach.push((robot.chain.tool_position(&o.goal) - robot.chain.tool_position(&q)).norm());
        }
    }
    let intended: Vec<usize> = trace.iter().map(|&s| objects.get(s).copied().unwrap_or(usize::MAX)).collect();
    rec.rec.visits = visited.clone();
    let outcome = Outcome {
        method: "grounded".into(),
        success: visited == intended,
        reach_error_m: reach.iter().sum::<f64>() / reach.len().max(1) as f64,
        intended,
        visited,
        samples: rec.t,
        seconds: t0.elapsed().as_secs_f64(),
    };
    Ok((rec.rec, outcome))
}

/// The end-to-end network g(I, θ) → u driving the arm alone for `duration_s`.
pub fn run_end_to_end(robot: &RobotModel, scene: &Scene, model: &crate::attribution::Model, intended: &[usize], duration_s: f64) -> Result<(Recording, Outcome)> {
    let t0 = std::time::Instant::now();
    let cam = &scene.camera;
    if model.meta.joints.len() != robot.dof() {
        bail!("the end-to-end network models {} joints, the robot {}", model.meta.joints.len(), robot.dof());
    }
    let dt = 1.0 / RATE_HZ;
    let mut q = scene.home.clone();
    let mut rec = Recorder::new(robot);
    let mut u = vec![0.0; robot.dof()];
    let mut at: Vec<usize> = Vec::new();
    let steps = (duration_s * RATE_HZ) as usize;
    for t in 0..steps {
        if t % IMAGE_EVERY == 0 {
            let img = input_of(sim::render_scene(robot, scene, &q), cam.width, cam.height);
            let s = crate::attribution::INPUT_SIZE;
            let x = candle_core::Tensor::from_vec(img, (1, 3, s, s), model.device())?;
            let th: Vec<f32> = q.iter().map(|&v| v as f32).collect();
            let th = candle_core::Tensor::from_vec(model.theta_input(&th), (1, q.len()), model.device())?;
            let out: Vec<f32> = model.forward(&x, &th)?.flatten_all()?.to_vec1()?;
            u = out.iter().zip(&model.meta.velocity_sd).map(|(y, sd)| (y * sd) as f64).collect();
        }
        let near = near_object(robot, scene, &q);
        // What happened, as ground truth: one segment per visit (an object reached and
        // nearly still at), labelled by the object.
        let segment = merged(at.iter().copied()).len();
        rec.push(&q, &u, segment, at.last().copied().unwrap_or(scene.objects.len()), 0.0);
        let speed = u.iter().map(|v| v * v).sum::<f64>().sqrt();
        if let (Some(o), true) = (near, speed < 0.15) {
            at.push(o);
        }
        for (x, v) in q.iter_mut().zip(&u) {
            *x += v * dt;
        }
        robot.chain.clamp(&mut q);
    }
    let visited = merged(at);
    let intended = merged(intended.iter().copied());
    rec.rec.visits = visited.clone();
    let outcome = Outcome {
        method: "end-to-end".into(),
        success: visited == intended,
        reach_error_m: f64::NAN,
        intended,
        visited,
        samples: rec.t,
        seconds: t0.elapsed().as_secs_f64(),
    };
    Ok((rec.rec, outcome))
}

/// Dynamic time warping of two joint trajectories: (mean distance along the path, joint
/// RMSE along it).
pub fn dtw(a: &[Vec<f64>], b: &[Vec<f64>]) -> (f64, f64) {
    let (n, m) = (a.len(), b.len());
    if n == 0 || m == 0 {
        return (f64::NAN, f64::NAN);
    }
    let mut cost = vec![f64::INFINITY; (n + 1) * (m + 1)];
    let mut len = vec![0usize; (n + 1) * (m + 1)];
    let mut sq = vec![0.0f64; (n + 1) * (m + 1)];
    cost[0] = 0.0;
    let at = |i: usize, j: usize| i * (m + 1) + j;
    for i in 1..=n {
        for j in 1..=m {
            let d2: f64 = a[i - 1].iter().zip(&b[j - 1]).map(|(x, y)| (x - y).powi(2)).sum();
            let d = d2.sqrt();
            let best = [at(i - 1, j - 1), at(i - 1, j), at(i, j - 1)].into_iter().min_by(|&x, &y| cost[x].total_cmp(&cost[y])).expect("three");
            cost[at(i, j)] = cost[best] + d;
            len[at(i, j)] = len[best] + 1;
            sq[at(i, j)] = sq[best] + d2;
        }
    }
    let k = at(n, m);
    let dof = a[0].len().max(1) as f64;
    (cost[k] / len[k] as f64, (sq[k] / (len[k] as f64 * dof)).sqrt())
}
