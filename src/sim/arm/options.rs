//! What a simulated arm demonstration is asked for: the robot, the operator's profile
//! (a trajectory controller, a teleoperating person, a hand guiding it), the task's
//! shape, rates and the imperfections of real recordings.

use super::super::Shape;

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
pub(super) fn is_zero<T: Default + PartialEq>(v: &T) -> bool {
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
