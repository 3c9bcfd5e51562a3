//! The paper's running example, simulated: a PR2 inspecting four blocks and a duck on a
//! table, driven by the hand-written program of the paper's Listing 2 through switching
//! proportional controllers, recorded as a ROS 2 MCAP log.

pub mod arm;
mod checks;
mod record;
mod render;
pub mod suite;
pub mod tower;

pub use arm::{simulate_arm, ArmOptions, Profile};
pub use checks::{
    write_arm, write_arm_paced, write_arm_urdf, write_inspection, write_inspection_paced,
    write_png, write_suite, SuiteCounts,
};
pub use record::{write_mcap, write_mcap_paced, write_mcap_with, Pace};
pub use render::render_scene;
pub use tower::{simulate_tower, Stage, RUBRIC};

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

/// Program shapes the demonstrator can follow (over `goals` distinct goals).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Shape {
    /// Listing 2 of the paper: four blocks and a duck, reversing at the duck.
    Inspection,
    /// 0 1 .. G-1, repeated.
    Loop,
    /// 0 1 .. G-1 .. 1 0 1 ..: up and back down (palindromes).
    Patrol,
    /// Every goal once: a plain sequence of one-off visits.
    Sequence,
    /// An inner loop over the first two goals inside an outer loop over the rest.
    Nested,
    /// A random walk over the goals, never the same goal twice in a row.
    Random,
    /// The paper's tower task: blocks moved one by one from one tower to another with
    /// the gripper (`goals` blocks), eight rubric stages per block; `funnel simulate tower`.
    Tower,
}

impl std::str::FromStr for Shape {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s == "tower" {
            return Err("the tower task is its own simulation: funnel simulate tower".into());
        }
        Shape::ALL
            .into_iter()
            .find(|x| x.name() == s)
            .ok_or_else(|| {
                format!(
                    "unknown shape '{s}' (shapes: {})",
                    Shape::ALL.map(|x| x.name()).join(", ")
                )
            })
    }
}

impl Shape {
    /// The shapes of the inspection task (the tower task is simulated on its own).
    pub const ALL: [Shape; 6] = [
        Shape::Inspection,
        Shape::Loop,
        Shape::Patrol,
        Shape::Sequence,
        Shape::Nested,
        Shape::Random,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Shape::Inspection => "inspection",
            Shape::Loop => "loop",
            Shape::Patrol => "patrol",
            Shape::Sequence => "sequence",
            Shape::Nested => "nested",
            Shape::Random => "random",
            Shape::Tower => "tower",
        }
    }
}

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct InspectionOptions {
    pub seed: u64,
    /// Jitter object positions (metres, uniform in x and y) for training scenes.
    pub randomize_objects: f64,
    /// Objects on the table that the demonstrator never visits (inspection and generated
    /// shapes): what an attribution prior has to see past.
    #[serde(default)]
    pub distractors: usize,
    /// Multiplies the default measurement and actuation noise.
    pub noise_scale: f64,
    /// Multiplies the velocity measurement noise on top of `noise_scale`.
    pub velocity_noise_scale: f64,
    /// Multiplies every controller gain.
    pub gain_scale: f64,
    /// Each visit's gain is its goal's gain times a log-uniform factor in
    /// [1/(1+s), 1+s]: s = 0 keeps one gain per goal.
    pub gain_spread: f64,
    pub joint_rate_hz: f64,
    /// One image per this many joint samples.
    pub image_every: usize,
    pub images: bool,
    pub image_width: u32,
    pub image_height: u32,
    /// Number of visits; 0 takes the shape's default.
    pub moves: usize,
    pub shape: Shape,
    /// Distinct goals (objects) for shapes other than `inspection` (2 to 10).
    pub goals: usize,
    /// Least distance between objects on the table (metres) for generated scenes.
    pub goal_separation: f64,
    /// The demonstrator switches once it has covered this fraction of the way to the
    /// goal (1 = only once it is within the switch radius, as in the paper).
    pub switch_at: f64,
    /// Joints the log lists that never move and are not in the modelled chain.
    pub extra_joints: usize,
    /// List joints in a shuffled order in every JointState message.
    pub shuffle_joints: bool,
    /// Camera sensor noise, standard deviation in 8-bit levels (real cameras have some;
    /// it also makes frames compress as real ones do).
    pub image_noise: f64,
    /// Write joint velocities in each JointState (many recorders leave them out).
    pub velocities: bool,
}

impl Default for InspectionOptions {
    fn default() -> Self {
        InspectionOptions {
            seed: 0,
            randomize_objects: 0.0,
            distractors: 0,
            noise_scale: 1.0,
            velocity_noise_scale: 1.0,
            gain_scale: 1.0,
            gain_spread: 0.0,
            joint_rate_hz: 100.0,
            image_every: 3,
            images: true,
            image_width: 160,
            image_height: 120,
            moves: MOVES,
            shape: Shape::Inspection,
            goals: 5,
            goal_separation: 0.12,
            switch_at: 1.0,
            extra_joints: 0,
            shuffle_joints: false,
            image_noise: 0.0,
            velocities: true,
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
    /// Drawn as a duck (round) rather than a block.
    #[serde(skip)]
    pub round: bool,
}

#[derive(Debug, Clone)]
pub struct Scene {
    pub objects: Vec<SceneObject>,
    pub camera: CameraModel,
    pub home: Vec<f64>,
    pub table_height: f64,
    /// Sensor noise of the camera (standard deviation in 8-bit levels), and its seed.
    pub image_noise: f64,
    pub noise_seed: u64,
    /// The light on the scene: every pixel's level is scaled by this (1: as the demo's).
    pub brightness: f64,
    /// The tower task's rubric stages, each a controller goal (empty for inspection).
    pub stages: Vec<Stage>,
}

pub use crate::truth::TruthSample;

#[derive(Debug, Clone)]
pub struct Recording {
    pub joint_names: Vec<String>,
    /// Nanoseconds since the log's start.
    pub stamps_ns: Vec<u64>,
    pub positions: Vec<Vec<f64>>,
    pub velocities: Vec<Vec<f64>>,
    pub truth: Vec<TruthSample>,
    /// (joint sample index, true joint angles) of every camera frame; frames are
    /// rendered while writing, so a long recording never holds its images.
    pub frames: Vec<(usize, Vec<f64>)>,
    pub visits: Vec<usize>,
    /// Names and constant positions of listed joints outside the modelled chain.
    pub extra_joints: Vec<(String, f64)>,
    /// Position in each message of every joint (modelled first, then extras).
    pub message_order: Vec<usize>,
    /// Where every scene object is in each camera frame, when objects move (the tower
    /// task's carried blocks); empty when they stay put.
    pub frame_objects: Vec<Vec<[f64; 3]>>,
    /// How an execution of a program went (`funnel execute`), kept in the log's scene
    /// record so a viewer of the log can show it.
    pub execution: Option<serde_json::Value>,
}

impl Recording {
    /// A recording with no samples yet.
    pub fn empty(
        joint_names: Vec<String>,
        visits: Vec<usize>,
        extra_joints: Vec<(String, f64)>,
        message_order: Vec<usize>,
    ) -> Self {
        Recording {
            joint_names,
            stamps_ns: vec![],
            positions: vec![],
            velocities: vec![],
            truth: vec![],
            frames: vec![],
            visits,
            extra_joints,
            message_order,
            frame_objects: vec![],
            execution: None,
        }
    }

    /// The camera image of frame `i`.
    pub fn render_frame(&self, robot: &RobotModel, scene: &Scene, i: usize) -> Vec<u8> {
        let mut px = match self.frame_objects.get(i) {
            Some(places) => {
                let mut moved = scene.clone();
                for (o, p) in moved.objects.iter_mut().zip(places) {
                    o.position = *p;
                }
                render_scene(robot, &moved, &self.frames[i].1)
            }
            None => render_scene(robot, scene, &self.frames[i].1),
        };
        if scene.image_noise > 0.0 {
            // Seeded per frame, so frames can be rendered in any order.
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(
                scene.noise_seed ^ (i as u64).wrapping_mul(0x9e37_79b9),
            );
            let noise = Normal::new(0.0, scene.image_noise).unwrap();
            for p in px.iter_mut() {
                *p = (*p as f64 + noise.sample(&mut rng))
                    .round()
                    .clamp(0.0, 255.0) as u8;
            }
        }
        px
    }
}

/// Euclidean distance between two joint configurations.
pub fn joint_distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt()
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

const OBJECT_NAMES: [&str; 5] = [
    "red block",
    "green block",
    "blue block",
    "duck",
    "orange block",
];
const OBJECT_RGB: [[u8; 3]; 5] = [
    [200, 30, 30],
    [30, 170, 50],
    [40, 70, 210],
    [240, 210, 20],
    [240, 130, 20],
];
const OBJECT_XY: [[f64; 2]; 5] = [
    [0.72, -0.02],
    [0.62, -0.38],
    [0.56, -0.58],
    [0.60, 0.16],
    [0.76, -0.22],
];
const OBJECT_GAIN: [f64; 5] = [2.4, 3.4, 2.9, 2.2, 3.7];
const TABLE_HEIGHT: f64 = 0.55;
const HOVER: f64 = 0.10;

/// Nominal arm posture; IK starts here and is pulled towards it in the null space.
pub fn home_posture() -> Vec<f64> {
    vec![0.05, -0.45, 0.35, -0.6, -1.3, 0.2, -0.9, 0.1]
}

/// Colours for generated scenes: distinct under the half-block terminal renderer too.
const PALETTE: [[u8; 3]; 10] = [
    [200, 30, 30],
    [30, 170, 50],
    [40, 70, 210],
    [240, 210, 20],
    [240, 130, 20],
    [160, 40, 200],
    [20, 190, 190],
    [240, 240, 240],
    [120, 60, 20],
    [250, 100, 170],
];

/// Objects on the table at random places at least `goal_separation` apart.
fn generated_objects(
    robot: &RobotModel,
    opts: &InspectionOptions,
    home: &[f64],
) -> Vec<SceneObject> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(opts.seed ^ 0x9e7a);
    let mut xy: Vec<[f64; 2]> = Vec::new();
    let mut sep = opts.goal_separation;
    let mut tries = 0;
    while xy.len() < opts.goals {
        let p = [rng.gen_range(0.50..0.82), rng.gen_range(-0.62..0.22)];
        if xy
            .iter()
            .all(|q| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt() >= sep)
        {
            xy.push(p);
        }
        tries += 1;
        // The table is finite: relax the separation rather than loop for ever.
        if tries % 5000 == 0 {
            sep *= 0.9;
        }
    }
    xy.iter()
        .enumerate()
        .map(|(i, p)| {
            let size = 0.05;
            let target = Vector3::new(p[0], p[1], TABLE_HEIGHT + size + HOVER);
            SceneObject {
                name: format!("object {i}"),
                rgb: PALETTE[i % PALETTE.len()],
                position: [p[0], p[1], TABLE_HEIGHT + size / 2.0],
                size,
                goal: position_ik(robot, &target, home),
                gain: rng.gen_range(1.5..3.5) * opts.gain_scale,
                round: false,
            }
        })
        .collect()
}

/// Colours of distractors: unlike any visited object's (they come after them).
const DISTRACTOR_RGB: [[u8; 3]; 5] = [
    [160, 40, 200],
    [20, 190, 190],
    [240, 240, 240],
    [120, 60, 20],
    [250, 100, 170],
];

/// Blocks placed where no visited object is (at least 0.1 m from every object), after
/// the visited ones so that their indices, and the visits, stay as they were.
fn add_distractors(objects: &mut Vec<SceneObject>, opts: &InspectionOptions) {
    if opts.distractors == 0 {
        return;
    }
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(opts.seed ^ 0xd157_2ac7);
    let mut sep = 0.10;
    let mut placed = 0;
    let mut tries = 0;
    while placed < opts.distractors {
        let p = [rng.gen_range(0.50..0.82), rng.gen_range(-0.62..0.22)];
        tries += 1;
        if tries % 5000 == 0 {
            sep *= 0.9;
        }
        if objects
            .iter()
            .any(|o| ((p[0] - o.position[0]).powi(2) + (p[1] - o.position[1]).powi(2)).sqrt() < sep)
        {
            continue;
        }
        let size = 0.05;
        objects.push(SceneObject {
            name: format!("distractor {placed}"),
            rgb: DISTRACTOR_RGB[placed % DISTRACTOR_RGB.len()],
            position: [p[0], p[1], TABLE_HEIGHT + size / 2.0],
            size,
            // Never a goal: the home posture stands in.
            goal: home_posture(),
            gain: 0.0,
            round: false,
        });
        placed += 1;
    }
}

pub fn build_scene(robot: &RobotModel, opts: &InspectionOptions) -> Scene {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(opts.seed ^ 0x5ce9e);
    let home = home_posture();
    let mut objects = match opts.shape {
        Shape::Inspection => inspection_objects(robot, opts, &home, &mut rng),
        // The tower task places its blocks itself (`tower::simulate_tower`).
        Shape::Tower => vec![],
        _ => generated_objects(robot, opts, &home),
    };
    add_distractors(&mut objects, opts);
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
        image_noise: opts.image_noise,
        noise_seed: opts.seed,
        brightness: 1.0,
        stages: vec![],
    }
}

fn inspection_objects(
    robot: &RobotModel,
    opts: &InspectionOptions,
    home: &[f64],
    rng: &mut Xoshiro256PlusPlus,
) -> Vec<SceneObject> {
    (0..5)
        .map(|i| {
            let mut xy = OBJECT_XY[i];
            if opts.randomize_objects > 0.0 {
                xy[0] += rng.gen_range(-opts.randomize_objects..opts.randomize_objects);
                xy[1] += rng.gen_range(-opts.randomize_objects..opts.randomize_objects);
            }
            let size = if i == DUCK { 0.07 } else { 0.05 };
            let position = [xy[0], xy[1], TABLE_HEIGHT + size / 2.0];
            let target = Vector3::new(xy[0], xy[1], TABLE_HEIGHT + size + HOVER);
            let goal = position_ik(robot, &target, home);
            SceneObject {
                name: OBJECT_NAMES[i].into(),
                rgb: OBJECT_RGB[i],
                position,
                size,
                goal,
                gain: OBJECT_GAIN[i] * opts.gain_scale,
                round: i == DUCK,
            }
        })
        .collect()
}

/// Damped least-squares position IK, pulled towards `rest` in the null space so that
/// the answer is unique and repeatable. Against a joint limit it can stall short of the
/// target; the inspection scenes keep its answers, so that their logs stay as recorded.
pub fn position_ik(robot: &RobotModel, target: &Vector3<f64>, rest: &[f64]) -> Vec<f64> {
    ik_steps(robot, target, rest, false)
}

/// [`position_ik`], solved again where it stalls against a joint limit (a low target with
/// the torso at its bottom) with the joints held at their limits left out of each step,
/// so the other joints take up the motion.
pub fn position_ik_within_limits(
    robot: &RobotModel,
    target: &Vector3<f64>,
    rest: &[f64],
) -> Vec<f64> {
    let q = ik_steps(robot, target, rest, false);
    if (robot.chain.tool_position(&q) - target).norm() < 1e-6 {
        return q;
    }
    ik_steps(robot, target, rest, true)
}

fn ik_steps(
    robot: &RobotModel,
    target: &Vector3<f64>,
    rest: &[f64],
    respect_limits: bool,
) -> Vec<f64> {
    let chain = &robot.chain;
    let n = chain.dof();
    let mut q = rest.to_vec();
    for _ in 0..if respect_limits { 2000 } else { 400 } {
        let p = chain.tool_position(&q);
        let err = target - p;
        let mut jac = nalgebra::DMatrix::<f64>::zeros(3, n);
        for j in 0..n {
            let mut qd = q.clone();
            qd[j] += 1e-6;
            let d = (chain.tool_position(&qd) - p) / 1e-6;
            jac.set_column(j, &d);
        }
        let mut dq = ik_step(&jac, &err, rest, &q);
        if respect_limits {
            // Joints at a limit that the step pushes further are held, and the step redone.
            for _ in 0..n {
                let held: Vec<usize> = (0..n)
                    .filter(|&j| {
                        chain.joints[j].limits.is_some_and(|(lo, hi)| {
                            (q[j] <= lo + 1e-9 && dq[j] < 0.0) || (q[j] >= hi - 1e-9 && dq[j] > 0.0)
                        })
                    })
                    .collect();
                if held.is_empty() {
                    break;
                }
                for &j in &held {
                    jac.column_mut(j).fill(0.0);
                }
                dq = ik_step(&jac, &err, rest, &q);
                for &j in &held {
                    dq[j] = 0.0;
                }
            }
        }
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

fn ik_step(
    jac: &nalgebra::DMatrix<f64>,
    err: &Vector3<f64>,
    rest: &[f64],
    q: &[f64],
) -> nalgebra::DVector<f64> {
    let n = q.len();
    let lambda = 1e-3;
    let jjt = jac * jac.transpose() + nalgebra::DMatrix::identity(3, 3) * lambda;
    let inv = jjt.try_inverse().expect("damped matrix is invertible");
    let pinv = jac.transpose() * inv;
    let dq_task = &pinv * nalgebra::DVector::from_column_slice(err.as_slice());
    let to_rest = nalgebra::DVector::from_iterator(n, rest.iter().zip(q).map(|(r, x)| r - x));
    let null = nalgebra::DMatrix::identity(n, n) - &pinv * jac;
    dq_task + null * to_rest * 0.1
}

/// Distance to the goal (joint-space norm) at which the demonstrator switches on.
pub const SWITCH_RADIUS: f64 = 0.05;
/// Standard deviations (rad/s, rad) before `noise_scale`.
pub const VELOCITY_NOISE: f64 = 0.02;
pub const POSITION_NOISE: f64 = 0.0005;
pub const ACTUATION_NOISE: f64 = 0.01;

/// The goals visited, in order, for a shape over `goals` goals; `moves` = 0 takes the
/// shape's natural length.
pub fn shape_visits(shape: Shape, goals: usize, moves: usize, seed: u64) -> Vec<usize> {
    let g = goals.max(2);
    let take = |cycle: Vec<usize>, default: usize| -> Vec<usize> {
        let n = if moves == 0 { default } else { moves };
        cycle.iter().copied().cycle().take(n).collect()
    };
    match shape {
        Shape::Inspection => visit_order(if moves == 0 { MOVES } else { moves }),
        Shape::Loop => take((0..g).collect(), 3 * g),
        Shape::Patrol => {
            let cycle: Vec<usize> = (0..g).chain((1..g - 1).rev()).collect();
            let len = cycle.len();
            take(cycle, 3 * len + 1)
        }
        Shape::Sequence => take((0..g).collect(), g),
        Shape::Nested => {
            // ((0 1) x 3, 2 .. G-1) x 2: an inner loop inside an outer one.
            let mut cycle = Vec::new();
            for _ in 0..3 {
                cycle.extend([0, 1]);
            }
            cycle.extend(2..g);
            let len = cycle.len();
            take(cycle, 2 * len)
        }
        // Every rubric stage of every block move is its own goal.
        Shape::Tower => (0..tower::RUBRIC.len() * g).collect(),
        Shape::Random => {
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ 0x7a11);
            let n = if moves == 0 { 4 * g } else { moves };
            let mut v: Vec<usize> = Vec::with_capacity(n);
            while v.len() < n {
                let x = rng.gen_range(0..g);
                if v.last() != Some(&x) {
                    v.push(x);
                }
            }
            v
        }
    }
}

/// Names of the joints a real PR2 lists beside the right arm, for `extra_joints`.
const OTHER_PR2_JOINTS: [&str; 22] = [
    "fl_caster_rotation_joint",
    "fl_caster_l_wheel_joint",
    "fl_caster_r_wheel_joint",
    "fr_caster_rotation_joint",
    "bl_caster_rotation_joint",
    "br_caster_rotation_joint",
    "head_pan_joint",
    "head_tilt_joint",
    "laser_tilt_mount_joint",
    "l_shoulder_pan_joint",
    "l_shoulder_lift_joint",
    "l_upper_arm_roll_joint",
    "l_elbow_flex_joint",
    "l_forearm_roll_joint",
    "l_wrist_flex_joint",
    "l_wrist_roll_joint",
    "l_gripper_joint",
    "l_gripper_motor_slider_joint",
    "r_gripper_joint",
    "r_gripper_motor_slider_joint",
    "r_gripper_l_finger_joint",
    "r_gripper_r_finger_joint",
];

/// Simulate a demonstration; the tower shape runs [`simulate_tower`].
pub fn simulate_inspection(robot: &RobotModel, opts: &InspectionOptions) -> (Scene, Recording) {
    if opts.shape == Shape::Tower {
        return simulate_tower(robot, opts);
    }
    let scene = build_scene(robot, opts);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(opts.seed);
    let dof = robot.dof();
    let dt = 1.0 / opts.joint_rate_hz;
    let vel_noise = Normal::new(
        0.0,
        VELOCITY_NOISE * opts.noise_scale * opts.velocity_noise_scale,
    )
    .unwrap();
    let pos_noise = Normal::new(0.0, POSITION_NOISE * opts.noise_scale).unwrap();
    let act_noise = Normal::new(0.0, ACTUATION_NOISE * opts.noise_scale).unwrap();
    let visits = shape_visits(opts.shape, opts.goals, opts.moves, opts.seed);
    let (extra_joints, message_order) = message_layout(dof, opts);

    let mut q = scene.home.clone();
    let mut rec = Recording::empty(
        robot.joint_names(),
        visits.clone(),
        extra_joints,
        message_order,
    );
    let mut sample = 0usize;
    for (segment, &object) in visits.iter().enumerate() {
        let goal = &scene.objects[object].goal;
        let mut gain = scene.objects[object].gain;
        if opts.gain_spread > 0.0 {
            let s = (1.0 + opts.gain_spread).ln();
            gain *= rng.gen_range(-s..s).exp();
        }
        let start: f64 = goal
            .iter()
            .zip(&q)
            .map(|(g, x)| (g - x).powi(2))
            .sum::<f64>()
            .sqrt();
        // Where the demonstrator moves on: within the switch radius, or once it has
        // covered `switch_at` of the way.
        let radius = SWITCH_RADIUS.max(start * (1.0 - opts.switch_at));
        loop {
            let dist: f64 = goal
                .iter()
                .zip(&q)
                .map(|(g, x)| (g - x).powi(2))
                .sum::<f64>()
                .sqrt();
            if dist < radius {
                break;
            }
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
                object,
                gain,
            });
            if opts.images && sample.is_multiple_of(opts.image_every) {
                rec.frames.push((sample, q.clone()));
            }
            for j in 0..dof {
                q[j] += u[j] * dt;
            }
            sample += 1;
            assert!(sample < 50_000_000, "demonstrator failed to converge");
        }
    }
    debug_assert_eq!(rec.positions.len(), rec.truth.len());
    if !opts.velocities {
        for v in rec.velocities.iter_mut() {
            v.clear();
        }
    }
    (scene, rec)
}

/// The joint messages' layout: the extra joints they carry (names and fixed angles) and
/// the order they list every joint in. Drawn from a stream of its own, so that the
/// default log stays as it was.
fn message_layout(dof: usize, opts: &InspectionOptions) -> (Vec<(String, f64)>, Vec<usize>) {
    let mut layout_rng = Xoshiro256PlusPlus::seed_from_u64(opts.seed ^ 0x1a70);
    let extra_joints: Vec<(String, f64)> = (0..opts.extra_joints)
        .map(|i| {
            let name = OTHER_PR2_JOINTS
                .get(i)
                .map_or_else(|| format!("extra_joint_{i}"), |s| s.to_string());
            (name, layout_rng.gen_range(-0.5..0.5))
        })
        .collect();
    let mut message_order: Vec<usize> = (0..dof + extra_joints.len()).collect();
    if opts.shuffle_joints {
        use rand::seq::SliceRandom;
        message_order.shuffle(&mut layout_rng);
    }
    (extra_joints, message_order)
}
