//! The paper's running example, simulated: a PR2 inspecting four blocks and a duck on a
//! table, driven by the hand-written program of the paper's Listing 2 through switching
//! proportional controllers, recorded as a ROS 2 MCAP log.

mod record;
mod render;

pub use record::write_mcap;
pub use render::render_scene;

use crate::robot::{CameraModel, RobotModel};
use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use rand_xoshiro::Xoshiro256PlusPlus;

/// Listing 2 of the paper: the counter runs over this list up and back down.
pub const STATE_EXPLANATION: [usize; 6] = [3, 2, 1, 4, 0, 3];
/// Object 3 is the duck: reaching it reverses the inspection direction.
pub const DUCK: usize = 3;
pub const MOVES: usize = 65;

#[derive(Debug, Clone)]
pub struct InspectionOptions {
    pub seed: u64,
    /// Jitter object positions (metres, uniform in x and y) for training scenes.
    pub randomize_objects: f64,
    /// Multiplies the default measurement and actuation noise.
    pub noise_scale: f64,
    /// Multiplies every controller gain.
    pub gain_scale: f64,
    pub joint_rate_hz: f64,
    /// One image per this many joint samples.
    pub image_every: usize,
    pub image_width: u32,
    pub image_height: u32,
    pub moves: usize,
}

impl Default for InspectionOptions {
    fn default() -> Self {
        InspectionOptions {
            seed: 0,
            randomize_objects: 0.0,
            noise_scale: 1.0,
            gain_scale: 1.0,
            joint_rate_hz: 100.0,
            image_every: 3,
            image_width: 160,
            image_height: 120,
            moves: MOVES,
        }
    }
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct SceneObject {
    pub name: String,
    pub rgb: [u8; 3],
    pub position: [f64; 3],
    /// Edge length of a block, or diameter of the duck.
    pub size: f64,
    /// Joint-space goal whose tool frame sits just above the object.
    pub goal: Vec<f64>,
    pub gain: f64,
}

#[derive(Debug, Clone)]
pub struct Scene {
    pub objects: Vec<SceneObject>,
    pub camera: CameraModel,
    pub home: Vec<f64>,
    pub table_height: f64,
}

/// Per-sample ground truth: which controller drives the arm.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TruthSample {
    pub sample: usize,
    pub segment: usize,
    pub object: usize,
    pub gain: f64,
}

#[derive(Debug, Clone)]
pub struct Recording {
    pub joint_names: Vec<String>,
    /// Nanoseconds since the log's start.
    pub stamps_ns: Vec<u64>,
    pub positions: Vec<Vec<f64>>,
    pub velocities: Vec<Vec<f64>>,
    pub truth: Vec<TruthSample>,
    /// (joint sample index, rgb8 pixels)
    pub images: Vec<(usize, Vec<u8>)>,
    pub visits: Vec<usize>,
}

/// The objects the demonstrator visits, in order: Listing 2's counter.
pub fn visit_order(moves: usize) -> Vec<usize> {
    let (mut state, mut step) = (0i64, 1i64);
    (0..moves)
        .map(|_| {
            state += step;
            if state == 5 {
                step = -1;
            }
            if state == 0 {
                step = 1;
            }
            STATE_EXPLANATION[state as usize]
        })
        .collect()
}

const OBJECT_NAMES: [&str; 5] = ["red block", "green block", "blue block", "duck", "orange block"];
const OBJECT_RGB: [[u8; 3]; 5] = [[200, 30, 30], [30, 170, 50], [40, 70, 210], [240, 210, 20], [240, 130, 20]];
const OBJECT_XY: [[f64; 2]; 5] = [[0.72, -0.02], [0.62, -0.38], [0.56, -0.58], [0.60, 0.16], [0.76, -0.22]];
const OBJECT_GAIN: [f64; 5] = [2.4, 3.4, 2.9, 2.2, 3.7];
const TABLE_HEIGHT: f64 = 0.55;
const HOVER: f64 = 0.10;

/// Nominal arm posture; IK starts here and is pulled towards it in the null space.
pub fn home_posture() -> Vec<f64> {
    vec![0.05, -0.45, 0.35, -0.6, -1.3, 0.2, -0.9, 0.1]
}

pub fn build_scene(robot: &RobotModel, opts: &InspectionOptions) -> Scene {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(opts.seed ^ 0x5ce9e);
    let home = home_posture();
    let objects = (0..5)
        .map(|i| {
            let mut xy = OBJECT_XY[i];
            if opts.randomize_objects > 0.0 {
                xy[0] += rng.gen_range(-opts.randomize_objects..opts.randomize_objects);
                xy[1] += rng.gen_range(-opts.randomize_objects..opts.randomize_objects);
            }
            let size = if i == DUCK { 0.07 } else { 0.05 };
            let position = [xy[0], xy[1], TABLE_HEIGHT + size / 2.0];
            let target = Vector3::new(xy[0], xy[1], TABLE_HEIGHT + size + HOVER);
            let goal = position_ik(robot, &target, &home);
            SceneObject {
                name: OBJECT_NAMES[i].into(),
                rgb: OBJECT_RGB[i],
                position,
                size,
                goal,
                gain: OBJECT_GAIN[i] * opts.gain_scale,
            }
        })
        .collect();
    let eye = Point3::new(0.05, -0.20, 1.45);
    let target = Point3::new(0.66, -0.22, TABLE_HEIGHT);
    let camera = CameraModel::ideal(
        opts.image_width,
        opts.image_height,
        opts.image_width as f64 * 0.95,
        CameraModel::look_at(eye, target),
    );
    Scene {
        objects,
        camera,
        home,
        table_height: TABLE_HEIGHT,
    }
}

/// Damped least-squares position IK, pulled towards `rest` in the null space so that
/// the answer is unique and repeatable.
pub fn position_ik(robot: &RobotModel, target: &Vector3<f64>, rest: &[f64]) -> Vec<f64> {
    let chain = &robot.chain;
    let n = chain.dof();
    let mut q = rest.to_vec();
    for _ in 0..400 {
        let p = chain.tool_position(&q);
        let err = target - p;
        let mut jac = nalgebra::DMatrix::<f64>::zeros(3, n);
        for j in 0..n {
            let mut qd = q.clone();
            qd[j] += 1e-6;
            let d = (chain.tool_position(&qd) - p) / 1e-6;
            jac.set_column(j, &d);
        }
        let lambda = 1e-3;
        let jjt = &jac * jac.transpose() + nalgebra::DMatrix::identity(3, 3) * lambda;
        let inv = jjt.try_inverse().expect("damped matrix is invertible");
        let pinv = jac.transpose() * inv;
        let dq_task = &pinv * nalgebra::DVector::from_column_slice(err.as_slice());
        let to_rest = nalgebra::DVector::from_iterator(n, rest.iter().zip(&q).map(|(r, x)| r - x));
        let null = nalgebra::DMatrix::identity(n, n) - &pinv * &jac;
        let dq = dq_task + null * to_rest * 0.1;
        for j in 0..n {
            q[j] += dq[j].clamp(-0.2, 0.2);
        }
        chain.clamp(&mut q);
        if err.norm() < 1e-7 {
            break;
        }
    }
    q
}

/// Distance to the goal (joint-space norm) at which the demonstrator switches on.
pub const SWITCH_RADIUS: f64 = 0.05;
/// Standard deviations (rad/s, rad) before `noise_scale`.
pub const VELOCITY_NOISE: f64 = 0.02;
pub const POSITION_NOISE: f64 = 0.0005;
pub const ACTUATION_NOISE: f64 = 0.01;

pub fn simulate_inspection(robot: &RobotModel, opts: &InspectionOptions) -> (Scene, Recording) {
    let scene = build_scene(robot, opts);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(opts.seed);
    let dof = robot.dof();
    let dt = 1.0 / opts.joint_rate_hz;
    let vel_noise = Normal::new(0.0, VELOCITY_NOISE * opts.noise_scale).unwrap();
    let pos_noise = Normal::new(0.0, POSITION_NOISE * opts.noise_scale).unwrap();
    let act_noise = Normal::new(0.0, ACTUATION_NOISE * opts.noise_scale).unwrap();
    let visits = visit_order(opts.moves);

    let mut q = scene.home.clone();
    let mut rec = Recording {
        joint_names: robot.joint_names(),
        stamps_ns: vec![],
        positions: vec![],
        velocities: vec![],
        truth: vec![],
        images: vec![],
        visits: visits.clone(),
    };
    let mut sample = 0usize;
    for (segment, &object) in visits.iter().enumerate() {
        let goal = &scene.objects[object].goal;
        let gain = scene.objects[object].gain;
        loop {
            let dist: f64 = goal.iter().zip(&q).map(|(g, x)| (g - x).powi(2)).sum::<f64>().sqrt();
            if dist < SWITCH_RADIUS {
                break;
            }
            let u: Vec<f64> = goal
                .iter()
                .zip(&q)
                .map(|(g, x)| gain * (g - x) + act_noise.sample(&mut rng))
                .collect();
            rec.stamps_ns.push((sample as f64 * dt * 1e9).round() as u64);
            rec.positions.push(q.iter().map(|x| x + pos_noise.sample(&mut rng)).collect());
            rec.velocities.push(u.iter().map(|v| v + vel_noise.sample(&mut rng)).collect());
            rec.truth.push(TruthSample { sample, segment, object, gain });
            if sample.is_multiple_of(opts.image_every) {
                rec.images.push((sample, render_scene(robot, &scene, &q)));
            }
            for j in 0..dof {
                q[j] += u[j] * dt;
            }
            sample += 1;
            assert!(sample < 1_000_000, "demonstrator failed to converge");
        }
    }
    debug_assert_eq!(rec.positions.len(), rec.truth.len());
    (scene, rec)
}
