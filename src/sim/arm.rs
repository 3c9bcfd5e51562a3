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

use super::{shape_visits, Recording, Scene, SceneObject, Shape};
use crate::robot::RobotModel;
use crate::truth::TruthSample;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use rand_xoshiro::Xoshiro256PlusPlus;

/// Speed profiles of one move.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Profile {
    /// Minimum jerk: s(τ) = 10τ³ − 15τ⁴ + 6τ⁵.
    MinJerk,
    /// Trapezoidal velocity: ramp, cruise, ramp.
    Trapezoid,
    /// A first-order servo lagging behind a trapezoidal reference.
    Lag,
    /// A curved path through a via point (a quadratic Bézier in joint space), minimum-jerk
    /// timed.
    Via,
    /// Each move draws one of the above (not teleop).
    Mixed,
    /// A person teleoperating (a leader arm, a 6-D mouse): a primary sub-movement that
    /// overshoots or undershoots the goal with a direction error, one or two corrective
    /// sub-movements overlapping it, a jerky speed, and tremor and drift while holding,
    /// so the arm never quite stops.
    Teleop,
    /// A 6-D mouse or joystick driving the arm through a teleoperation node: the same
    /// sub-movements along curved joint paths, no tremor, and a slow creep while holding.
    Mouse,
    /// Kinesthetic teaching replayed: a smooth spline through the taught waypoints, the
    /// arm slowing at each (to 5-40% of its cruise speed) without always stopping, pausing
    /// at some.
    Kinesthetic,
    /// The paper's demonstrator: proportional control u = k (g - θ) towards each goal,
    /// switching early, once the error is down to 12-40% of where it started.
    Proportional,
}

impl Profile {
    /// The people's profiles last: the arm suite draws among the first five.
    pub const ALL: [Profile; 9] = [
        Profile::MinJerk,
        Profile::Trapezoid,
        Profile::Lag,
        Profile::Via,
        Profile::Mixed,
        Profile::Teleop,
        Profile::Mouse,
        Profile::Kinesthetic,
        Profile::Proportional,
    ];
    pub fn name(self) -> &'static str {
        match self {
            Profile::MinJerk => "minjerk",
            Profile::Trapezoid => "trapezoid",
            Profile::Lag => "lag",
            Profile::Via => "via",
            Profile::Mixed => "mixed",
            Profile::Teleop => "teleop",
            Profile::Mouse => "mouse",
            Profile::Kinesthetic => "kinesthetic",
            Profile::Proportional => "proportional",
        }
    }
}

impl std::str::FromStr for Profile {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Profile::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| {
                format!(
                    "unknown profile '{s}' (profiles: {})",
                    Profile::ALL.map(|p| p.name()).join(", ")
                )
            })
    }
}

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ArmOptions {
    pub seed: u64,
    /// Bundled robot (`robot::select::BUNDLED_SHORT`): pr2, ur5, panda, z1, so101, so100, xarm7, jaco2, baxter, ur3, ur10.
    pub robot: String,
    pub profile: Profile,
    pub shape: Shape,
    pub goals: usize,
    /// Visits; 0 takes the shape's default.
    pub moves: usize,
    pub rate_hz: f64,
    /// Stamp jitter, standard deviation as a share of the sample interval.
    pub stamp_jitter: f64,
    /// Share of messages dropped at random, and whether one burst of drops (0.1-0.3 s)
    /// happens too.
    pub drop_rate: f64,
    pub drop_burst: bool,
    /// Encoder noise, standard deviation in radians (metres for prismatic joints / 10).
    pub encoder_noise: f64,
    pub velocities: bool,
    /// Seconds of each move, drawn uniformly.
    pub move_seconds: (f64, f64),
    /// Seconds of rest at each goal, drawn uniformly (0 sets off again at once).
    pub rest_seconds: (f64, f64),
    /// Rest at the park pose first (else set off from it at once).
    pub park: bool,
    /// Close and open the gripper while the arm rests at a goal (robots with a gripper
    /// joint).
    pub gripper: bool,
    /// Write the URDF on /robot_description.
    pub description: bool,
    /// Joint order in the messages: the driver's (alphabetical, as the UR driver does)
    /// rather than the chain's.
    pub alphabetical: bool,
    /// Least joint-space distance between goals (radians, Euclidean over the arm).
    pub goal_separation: f64,
    /// Positions quantised to multiples of this (radians; 0: not), as a servo's encoder
    /// counts are (2π/4096 on SO-100/101 servos).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub quantum: f64,
    /// Share of messages that repeat the previous message's positions under a new stamp
    /// (a driver publishing before the servo answered).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub stale_rate: f64,
    /// Stalls of the link (a USB hiccup): this many gaps of 50-250 ms with no message.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub stalls: usize,
    /// Each visit's goal scattered by this much (radians, standard deviation per joint):
    /// a person places a revisited goal by hand, a few milliradians off the last time.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub scatter: f64,
}

/// Settings left at zero stay out of a log's parameters, so logs written before they
/// existed are written byte for byte as before.
fn is_zero<T: Default + PartialEq>(v: &T) -> bool {
    *v == T::default()
}

impl Default for ArmOptions {
    fn default() -> Self {
        ArmOptions {
            seed: 0,
            robot: "ur5".into(),
            profile: Profile::Mixed,
            shape: Shape::Loop,
            goals: 4,
            moves: 0,
            rate_hz: 250.0,
            stamp_jitter: 0.02,
            drop_rate: 0.01,
            drop_burst: true,
            encoder_noise: 3e-4,
            velocities: true,
            move_seconds: (0.8, 4.0),
            rest_seconds: (0.0, 1.5),
            park: true,
            gripper: false,
            description: true,
            alphabetical: false,
            goal_separation: 0.6,
            quantum: 0.0,
            stale_rate: 0.0,
            stalls: 0,
            scatter: 0.0,
        }
    }
}

/// Label of a visit to arm goal `v` with the gripper closed: the same arm pose with the
/// gripper open and closed are two goals (labels after the close and open).
pub fn closed_label(goals: usize, v: usize) -> usize {
    goals + 2 + v
}

/// Label of the gripper's close and open after `goals` arm goals.
pub fn gripper_labels(goals: usize) -> (usize, usize) {
    (goals, goals + 1)
}

/// A joint's usable span for goals: inside its limits, at most ±2 rad around the middle.
fn span(robot: &RobotModel, j: usize) -> (f64, f64) {
    let joints: Vec<&crate::robot::ChainJoint> =
        robot.chain.joints.iter().chain(&robot.end_joints).collect();
    match joints[j].limits {
        Some((lo, hi)) => {
            let mid = 0.5 * (lo + hi);
            let half = (0.4 * (hi - lo)).min(2.0);
            (mid - half, mid + half)
        }
        None => (-2.0, 2.0),
    }
}

/// Where a move is at time `t` since it began (clamped at its end), for the reference
/// profiles; the lagging servo filters the trapezoid afterwards.
fn reference(
    profile: Profile,
    from: &[f64],
    to: &[f64],
    via: &[f64],
    accel_share: f64,
    duration: f64,
    t: f64,
) -> Vec<f64> {
    let tau = (t / duration).clamp(0.0, 1.0);
    let minjerk = 10.0 * tau.powi(3) - 15.0 * tau.powi(4) + 6.0 * tau.powi(5);
    match profile {
        Profile::MinJerk
        | Profile::Mixed
        | Profile::Teleop
        | Profile::Mouse
        | Profile::Kinesthetic
        | Profile::Proportional => from
            .iter()
            .zip(to)
            .map(|(a, b)| a + (b - a) * minjerk)
            .collect(),
        Profile::Trapezoid | Profile::Lag => {
            // Ramps of `accel_share` of the time each way; cruise speed so that the area is 1.
            let f = accel_share;
            let v = 1.0 / (1.0 - f);
            let s = if tau < f {
                0.5 * v / f * tau * tau
            } else if tau <= 1.0 - f {
                0.5 * v * f + v * (tau - f)
            } else {
                let r = 1.0 - tau;
                1.0 - 0.5 * v / f * r * r
            };
            from.iter().zip(to).map(|(a, b)| a + (b - a) * s).collect()
        }
        Profile::Via => (0..from.len())
            .map(|j| {
                let s = minjerk;
                (1.0 - s) * (1.0 - s) * from[j] + 2.0 * (1.0 - s) * s * via[j] + s * s * to[j]
            })
            .collect(),
    }
}

/// A cubic Hermite move in time from `a` (velocity `va`) to `b` (velocity `vb`) over
/// `duration` seconds, held at `b` after.
fn hermite(a: &[f64], va: &[f64], b: &[f64], vb: &[f64], duration: f64, t: f64) -> Vec<f64> {
    let tau = (t / duration).clamp(0.0, 1.0);
    let (t2, t3) = (tau * tau, tau * tau * tau);
    let h00 = 2.0 * t3 - 3.0 * t2 + 1.0;
    let h10 = t3 - 2.0 * t2 + tau;
    let h01 = -2.0 * t3 + 3.0 * t2;
    let h11 = t3 - t2;
    (0..a.len())
        .map(|j| h00 * a[j] + h10 * duration * va[j] + h01 * b[j] + h11 * duration * vb[j])
        .collect()
}

/// One teleoperated move as a sum of overlapping minimum-jerk sub-movements (the model of
/// human aiming movements: a primary move that misses, corrections launched before it
/// ends), with a jerky time course and tremor and drift on top.
struct Teleop {
    /// (start, duration, displacement) of each sub-movement.
    subs: Vec<(f64, f64, Vec<f64>)>,
    /// Speed wobble: time runs as t + a sin(2π f t) / (2π f).
    wobble: (f64, f64),
    /// Per joint: tremor amplitude (rad), its frequency (Hz) and phase.
    tremor: Vec<(f64, f64, f64)>,
    /// Per joint: drift rate (rad/s) while holding, bounded by the move's end.
    drift: Vec<f64>,
    /// The primary sub-movement's bow off the straight joint path (a 6-D mouse moves the
    /// tool in Cartesian space, so the joints follow curves): added as bow · sin(πτ).
    bow: Vec<f64>,
    arm: usize,
}

impl Teleop {
    fn draw(
        rng: &mut Xoshiro256PlusPlus,
        from: &[f64],
        to: &[f64],
        arm: usize,
        duration: f64,
        mouse: bool,
    ) -> Self {
        let dof = from.len();
        let dist: f64 = (0..arm)
            .map(|j| (to[j] - from[j]).powi(2))
            .sum::<f64>()
            .sqrt();
        // The primary move's end: off the goal by 5-15% of the distance along the way
        // (over or under) and by a direction error across it.
        let along = rng.gen_range(-0.15..0.15);
        let miss = |rng: &mut Xoshiro256PlusPlus, scale: f64| -> Vec<f64> {
            (0..dof)
                .map(|j| {
                    if j < arm {
                        to[j]
                            + along * scale * (to[j] - from[j])
                            + rng.gen_range(-1.0..1.0) * 0.04 * scale * dist / (arm as f64).sqrt()
                    } else {
                        to[j]
                    }
                })
                .collect()
        };
        let first = miss(rng, 1.0);
        let corrections = rng.gen_range(1..=2);
        let mut ends = vec![first];
        if corrections == 2 {
            ends.push(miss(rng, 0.3));
        }
        ends.push(to.to_vec());
        let mut subs = Vec::new();
        let (mut start, mut d) = (0.0, 0.75 * duration);
        let mut prev = from.to_vec();
        for end in ends {
            let disp: Vec<f64> = end.iter().zip(&prev).map(|(a, b)| a - b).collect();
            subs.push((start, d, disp));
            start += rng.gen_range(0.6..0.85) * d;
            d *= rng.gen_range(0.35..0.6);
            prev = end;
        }
        let tremor = (0..dof)
            .map(|j| {
                let a = if j < arm && !mouse {
                    rng.gen_range(0.5e-3..2e-3)
                } else {
                    0.0
                };
                (
                    a,
                    rng.gen_range(6.0..10.0),
                    rng.gen_range(0.0..std::f64::consts::TAU),
                )
            })
            .collect();
        // A mouse creeps at 0.5-2% of the move's mean speed; a hand drifts by a few mrad/s.
        let creep = rng.gen_range(0.005..0.02) * dist / duration / (arm as f64).sqrt();
        let drift = (0..dof)
            .map(|j| match (j < arm, mouse) {
                (false, _) => 0.0,
                (true, false) => rng.gen_range(-4e-3..4e-3),
                (true, true) => creep * rng.gen_range(-1.0..1.0),
            })
            .collect();
        let bow_size = if mouse {
            rng.gen_range(0.15..0.35) * dist
        } else {
            0.0
        };
        let dir: Vec<f64> = (0..dof)
            .map(|j| {
                if j < arm {
                    rng.gen_range(-1.0..1.0)
                } else {
                    0.0
                }
            })
            .collect();
        let norm = dir.iter().map(|x| x * x).sum::<f64>().sqrt().max(1e-9);
        let bow = dir.iter().map(|d| bow_size * d / norm).collect();
        Teleop {
            subs,
            wobble: (rng.gen_range(0.1..0.3), rng.gen_range(0.8..2.5)),
            tremor,
            drift,
            bow,
            arm,
        }
    }

    /// When the last sub-movement ends (in the move's own time, before the wobble).
    fn end(&self) -> f64 {
        let (a, f) = self.wobble;
        let end = self.subs.iter().map(|(s, d, _)| s + d).fold(0.0, f64::max);
        // Time runs as t + a sin(wt)/w: at most a/w ahead or behind.
        end + a / (std::f64::consts::TAU * f)
    }

    /// Where the arm is `t` seconds after the move began (`from` its start).
    fn at(&self, from: &[f64], t: f64) -> Vec<f64> {
        let (a, f) = self.wobble;
        let w = std::f64::consts::TAU * f;
        let tw = t + a * (w * t).sin() / w;
        let mut q = from.to_vec();
        for (i, (start, d, disp)) in self.subs.iter().enumerate() {
            let tau = ((tw - start) / d).clamp(0.0, 1.0);
            let s = 10.0 * tau.powi(3) - 15.0 * tau.powi(4) + 6.0 * tau.powi(5);
            for (x, dx) in q.iter_mut().zip(disp) {
                *x += dx * s;
            }
            if i == 0 {
                let bump = (std::f64::consts::PI * s).sin();
                for (x, b) in q.iter_mut().zip(&self.bow) {
                    *x += b * bump;
                }
            }
        }
        let held = (t - self.end()).clamp(0.0, 3.0);
        for j in 0..self.arm {
            let (amp, hz, phase) = self.tremor[j];
            q[j] += amp * (std::f64::consts::TAU * hz * t + phase).sin() + self.drift[j] * held;
        }
        q
    }
}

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

/// One move of the plan: to `target`, then a rest; one controller of the ground truth.
struct Move {
    target: Vec<f64>,
    label: usize,
    profile: Profile,
    duration: f64,
    rest: f64,
    /// Proportional: the gain k (1/s). Kinesthetic: the speed at the waypoint as a
    /// share of the move's mean speed (unless it pauses there).
    shape_parameter: f64,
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

/// One true sample: time, positions, velocities, segment and goal label.
type Sample = (f64, Vec<f64>, Vec<f64>, usize, usize);

/// How the plan is played: the sample period, the arm's joints (and a gripper's), and the
/// labels that mark the gripper's moves.
struct Motion {
    dt: f64,
    arm: usize,
    dof: usize,
    gripper_labels: (usize, usize),
}

/// Where the arm is while the plan plays.
struct Played {
    q: Vec<f64>,
    v: Vec<f64>,
    samples: Vec<Sample>,
    /// A lagging servo keeps settling while the gripper acts.
    servo: bool,
    /// Kinesthetic replay: the velocity the spline passes the last waypoint with.
    waypoint_velocity: Vec<f64>,
    servo_tau: f64,
}

impl Played {
    fn emit(&mut self, dt: f64, segment: usize, label: usize) {
        let t = self.samples.len() as f64 * dt;
        self.samples
            .push((t, self.q.clone(), self.v.clone(), segment, label));
    }
}

impl Motion {
    /// The true motion of the whole plan, from `start` (resting there first when `park`).
    fn play(
        &self,
        plan: &[Move],
        start: &[f64],
        park: bool,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Vec<Sample> {
        let mut played = Played {
            q: start.to_vec(),
            v: vec![0.0; self.dof],
            samples: Vec::new(),
            servo: false,
            waypoint_velocity: vec![0.0; self.dof],
            servo_tau: rng.gen_range(0.03..0.12),
        };
        // The park rest, which belongs to the first move.
        if park {
            let rest = rng.gen_range(0.5..1.5);
            let n = (rest / self.dt).round() as usize;
            for _ in 0..n {
                played.emit(self.dt, 0, plan.first().map_or(0, |m| m.label));
            }
        }
        for (segment, m) in plan.iter().enumerate() {
            self.play_move(&mut played, segment, m, plan.get(segment + 1), rng);
        }
        played.samples
    }

    fn play_move(
        &self,
        played: &mut Played,
        segment: usize,
        m: &Move,
        next_move: Option<&Move>,
        rng: &mut Xoshiro256PlusPlus,
    ) {
        let (arm, dof, dt) = (self.arm, self.dof, self.dt);
        let gripper_move = m.label == self.gripper_labels.0 || m.label == self.gripper_labels.1;
        if !gripper_move {
            played.servo = m.profile == Profile::Lag;
        }
        let from = played.q.clone();
        let via = via_point(&from, &m.target, arm, rng);
        let accel_share = rng.gen_range(0.15..0.4);
        let teleop =
            (matches!(m.profile, Profile::Teleop | Profile::Mouse) && !gripper_move).then(|| {
                Teleop::draw(
                    rng,
                    &from,
                    &m.target,
                    arm,
                    m.duration,
                    m.profile == Profile::Mouse,
                )
            });
        // The spline's velocity at this move's waypoint: along the Catmull-Rom tangent
        // (towards the next waypoint), slowed to the drawn share, zero where it pauses.
        let start_velocity = std::mem::replace(&mut played.waypoint_velocity, vec![0.0; dof]);
        if m.profile == Profile::Kinesthetic && m.rest == 0.0 {
            if let Some(next) = next_move {
                played.waypoint_velocity = (0..dof)
                    .map(|j| {
                        m.shape_parameter * (next.target[j] - from[j])
                            / (m.duration + next.duration)
                    })
                    .collect();
            }
        }
        // A person finishes a move's corrections before setting off again.
        let total = teleop
            .as_ref()
            .map_or(m.duration, |op| op.end().max(m.duration))
            + m.rest;
        let n = (total / dt).round().max(1.0) as usize;
        for k in 0..n {
            let t = (k + 1) as f64 * dt;
            let r = match &teleop {
                Some(op) => op.at(&from, t),
                None if m.profile == Profile::Proportional && !gripper_move => from
                    .iter()
                    .zip(&m.target)
                    .map(|(a, g)| g + (a - g) * (-m.shape_parameter * t).exp())
                    .collect(),
                None if m.profile == Profile::Kinesthetic && !gripper_move => hermite(
                    &from,
                    &start_velocity,
                    &m.target,
                    &played.waypoint_velocity,
                    m.duration,
                    t,
                ),
                None => reference(
                    m.profile,
                    &from,
                    &m.target,
                    &via,
                    accel_share,
                    m.duration,
                    t,
                ),
            };
            let next = self.servo_step(played, m, gripper_move, &r);
            played.v = next
                .iter()
                .zip(&played.q)
                .map(|(a, b)| (a - b) / dt)
                .collect();
            played.q = next;
            played.emit(dt, segment, m.label);
        }
    }

    /// The joints after one sample period towards the reference `r`. A lagging servo
    /// follows its reference with a first-order lag (sub-stepped); while the gripper acts,
    /// the arm's servo keeps settling onto its goal.
    fn servo_step(&self, played: &Played, m: &Move, gripper_move: bool, r: &[f64]) -> Vec<f64> {
        let mut next = played.q.clone();
        for j in 0..self.dof {
            let lagging =
                m.profile == Profile::Lag || (gripper_move && played.servo && j < self.arm);
            let reference = if gripper_move && j < self.arm {
                m.target[j]
            } else {
                r[j]
            };
            if lagging {
                for _ in 0..4 {
                    next[j] += (reference - next[j]) * (self.dt / 4.0) / played.servo_tau;
                }
            } else {
                next[j] = r[j];
            }
        }
        next
    }
}

/// The via point: off the straight line by 30-60% of the move's length, in the arm's
/// joints only.
fn via_point(from: &[f64], target: &[f64], arm: usize, rng: &mut Xoshiro256PlusPlus) -> Vec<f64> {
    let dist = super::joint_distance(from, target);
    let dir: Vec<f64> = (0..from.len()).map(|_| rng.gen_range(-1.0..1.0)).collect();
    let norm = dir.iter().map(|x| x * x).sum::<f64>().sqrt().max(1e-9);
    let off = rng.gen_range(0.3..0.6) * dist;
    from.iter()
        .zip(target)
        .zip(&dir)
        .enumerate()
        .map(|(j, ((a, b), d))| {
            let mid = 0.5 * (a + b);
            if j < arm {
                mid + off * d / norm
            } else {
                mid
            }
        })
        .collect()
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
