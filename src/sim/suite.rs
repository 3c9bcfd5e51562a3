//! Evaluation suites: many simulated demonstrations whose settings are drawn over the
//! ranges real demonstrations vary in. The tuning suite is for choosing method settings;
//! the held-out suite, with other seeds and other draws, is only for reporting.

use super::{ArmOptions, InspectionOptions, Profile, Shape};
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Split {
    Tuning,
    HeldOut,
}

impl std::str::FromStr for Split {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "tuning" => Ok(Split::Tuning),
            "heldout" | "held-out" => Ok(Split::HeldOut),
            _ => Err(format!("unknown split '{s}' (splits: tuning, heldout)")),
        }
    }
}

impl Split {
    pub fn name(self) -> &'static str {
        match self {
            Split::Tuning => "tuning",
            Split::HeldOut => "heldout",
        }
    }
    fn base(self) -> u64 {
        match self {
            Split::Tuning => 1_000_000,
            Split::HeldOut => 2_000_000,
        }
    }
}

fn log_uniform(rng: &mut Xoshiro256PlusPlus, lo: f64, hi: f64) -> f64 {
    rng.gen_range(lo.ln()..=hi.ln()).exp()
}

/// The settings of demo `index` of a suite: sample rate 20-200 Hz, switching at 60-100%
/// of the way, velocity noise x0.5-x5, per-visit gain spread up to 40%, gains x0.6-1.5,
/// 2-10 goals 6-20 cm apart, every program shape, up to 22 extra joints, shuffled joint
/// order, images in about one demo in six, and no velocities in the messages in one
/// in three (the loader then takes finite differences of positions).
pub fn draw(split: Split, index: usize) -> InspectionOptions {
    let seed = split.base() + index as u64;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15));
    // Shapes in turn, so every shape is covered evenly in any 6 consecutive demos.
    let shape = Shape::ALL[(index + rng.gen_range(0..6)) % 6];
    let goals = match shape {
        Shape::Inspection => 5,
        Shape::Nested => rng.gen_range(3..=8),
        _ => rng.gen_range(2..=10),
    };
    let rate = log_uniform(&mut rng, 20.0, 200.0).round();
    let switch_at = if rng.gen_bool(0.5) {
        1.0
    } else {
        rng.gen_range(0.6..0.95)
    };
    let images = rng.gen_bool(1.0 / 6.0);
    let velocities = rng.gen_bool(2.0 / 3.0);
    InspectionOptions {
        seed,
        randomize_objects: if shape == Shape::Inspection {
            rng.gen_range(0.0..0.06)
        } else {
            0.0
        },
        noise_scale: 1.0,
        velocity_noise_scale: log_uniform(&mut rng, 0.5, 5.0),
        gain_scale: log_uniform(&mut rng, 0.6, 1.5),
        gain_spread: if rng.gen_bool(0.5) {
            0.0
        } else {
            rng.gen_range(0.0..0.4)
        },
        joint_rate_hz: rate,
        image_every: ((rate / 15.0).round() as usize).max(1),
        images,
        moves: if shape == Shape::Inspection {
            rng.gen_range(20..=40)
        } else {
            0
        },
        shape,
        goals,
        goal_separation: rng.gen_range(0.06..0.20),
        switch_at,
        extra_joints: [0, 0, 5, 22][rng.gen_range(0..4)],
        shuffle_joints: rng.gen_bool(0.5),
        velocities,
        ..Default::default()
    }
}

/// Tower demos in each suite, after the inspection-task demos.
pub const TOWERS: usize = 6;

/// The settings of tower demo `index` (0-based among a suite's tower demos): 2-4 blocks,
/// towers moved by up to 4 cm, and rate, noise, gains, early switches, images and
/// velocities drawn as for the other demos.
pub fn draw_tower(split: Split, index: usize) -> InspectionOptions {
    let seed = split.base() + 10_000 + index as u64;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15));
    let rate = log_uniform(&mut rng, 20.0, 200.0).round();
    InspectionOptions {
        seed,
        shape: Shape::Tower,
        goals: rng.gen_range(2..=4),
        randomize_objects: rng.gen_range(0.0..0.04),
        velocity_noise_scale: log_uniform(&mut rng, 0.5, 5.0),
        gain_scale: log_uniform(&mut rng, 0.6, 1.5),
        gain_spread: if rng.gen_bool(0.5) {
            0.0
        } else {
            rng.gen_range(0.0..0.4)
        },
        joint_rate_hz: rate,
        image_every: ((rate / 15.0).round() as usize).max(1),
        switch_at: if rng.gen_bool(0.5) {
            1.0
        } else {
            rng.gen_range(0.6..0.95)
        },
        images: rng.gen_bool(1.0 / 6.0),
        velocities: rng.gen_bool(2.0 / 3.0),
        moves: 0,
        ..Default::default()
    }
}

/// A short name for a demo's file: index, shape and rate.
pub fn file_name(index: usize, o: &InspectionOptions) -> String {
    format!(
        "{index:03}-{}-{}hz.mcap",
        o.shape.name(),
        o.joint_rate_hz as u64
    )
}

/// The program shapes an arm demo draws from.
const ARM_SHAPES: [Shape; 5] = [
    Shape::Loop,
    Shape::Patrol,
    Shape::Sequence,
    Shape::Nested,
    Shape::Random,
];

/// Arm demos in each suite, after the tower demos.
pub const ARMS: usize = 24;

/// The settings of arm demo `index` (0-based among a suite's arm demos): the UR5, Panda
/// and Z1 in turn (and the PR2 arm now and then), every profile in turn, 100-500 Hz,
/// stamp jitter 1-4%, drops and a burst of them, encoder noise 1e-4 to 1e-3 rad,
/// velocities in half, rests of 0 to 1.5 s (none at all in one in four), a park pose in
/// most, the gripper acting in half of the gripper robots' demos, the description on its
/// topic in half, and the UR driver's alphabetical joint order.
pub fn draw_arm(split: Split, index: usize) -> ArmOptions {
    let seed = split.base() + 20_000 + index as u64;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15));
    let robot = if rng.gen_bool(0.1) {
        "pr2"
    } else {
        ["ur5", "panda", "z1"][index % 3]
    };
    let profile = Profile::ALL[(index / 3 + rng.gen_range(0..5)) % 5];
    let shape = ARM_SHAPES[rng.gen_range(0..ARM_SHAPES.len())];
    let goals = match shape {
        Shape::Nested => rng.gen_range(3..=6),
        _ => rng.gen_range(2..=6),
    };
    let rest_max = if rng.gen_bool(0.25) {
        0.0
    } else {
        rng.gen_range(0.3..1.5)
    };
    let has_gripper = robot == "panda" || robot == "z1";
    ArmOptions {
        seed,
        robot: robot.into(),
        profile,
        shape,
        goals,
        moves: 0,
        rate_hz: log_uniform(&mut rng, 100.0, 500.0).round(),
        stamp_jitter: rng.gen_range(0.01..0.04),
        drop_rate: rng.gen_range(0.0..0.02),
        drop_burst: rng.gen_bool(0.5),
        encoder_noise: log_uniform(&mut rng, 1e-4, 1e-3),
        velocities: rng.gen_bool(0.5),
        move_seconds: (0.8, 4.0),
        rest_seconds: (0.0, rest_max),
        park: rng.gen_bool(0.75),
        gripper: has_gripper && rng.gen_bool(0.5),
        description: rng.gen_bool(0.5),
        alphabetical: robot == "ur5",
        goal_separation: 0.6,
        ..Default::default()
    }
}

/// A short name for an arm demo's file: index, robot, profile and rate.
pub fn arm_file_name(index: usize, o: &ArmOptions) -> String {
    format!(
        "{index:03}-{}-{}-{}hz.mcap",
        o.robot,
        o.profile.name(),
        o.rate_hz as u64
    )
}

/// Demos made by people in each suite, after the arm demos.
pub const HUMANS: usize = 24;

/// The ways people demonstrate, in turn.
pub const HUMAN_STYLES: [Profile; 4] = [
    Profile::Teleop,
    Profile::Mouse,
    Profile::Kinesthetic,
    Profile::Proportional,
];

/// The settings of human-driven demo `index` (0-based among a suite's human demos), the
/// four styles in turn:
/// - leader-arm teleoperation of an SO-101 or SO-100 (now and then an xArm 7): 30-50 Hz,
///   positions in servo counts (2π/4096), stale repeats of 1-8% of messages, up to two
///   link stalls, the jaw opening and closing at goals in half;
/// - a 6-D mouse driving an xArm 7, Jaco 2, Panda or UR5: 100-500 Hz, curved paths, creep
///   at holds;
/// - kinesthetic replay on Baxter, Panda, xArm 7 or Jaco 2: 100-1000 Hz, slowing at each
///   waypoint, pausing at some;
/// - early-switching proportional control on any of those arms at 30 Hz or 1 kHz.
///
/// Revisited goals scatter by 1-5 mrad where a person places them, rests are short or absent,
/// and the description is on its topic in two of three.
pub fn draw_human(split: Split, index: usize) -> ArmOptions {
    let seed = split.base() + 30_000 + index as u64;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15));
    let profile = HUMAN_STYLES[index % 4];
    let pick = |rng: &mut Xoshiro256PlusPlus, robots: &[&'static str]| {
        robots[rng.gen_range(0..robots.len())]
    };
    let robot = match profile {
        Profile::Teleop => pick(&mut rng, &["so101", "so100", "so101", "so100", "xarm7"]),
        Profile::Mouse => pick(&mut rng, &["xarm7", "jaco2", "panda", "ur5"]),
        Profile::Kinesthetic => pick(&mut rng, &["baxter", "panda", "xarm7", "jaco2"]),
        _ => pick(
            &mut rng,
            &["ur5", "panda", "xarm7", "jaco2", "so101", "baxter"],
        ),
    };
    let rate_hz = match profile {
        Profile::Teleop => rng.gen_range(30.0_f64..50.0).round(),
        Profile::Mouse => log_uniform(&mut rng, 100.0, 500.0).round(),
        Profile::Kinesthetic => log_uniform(&mut rng, 100.0, 1000.0).round(),
        _ => {
            if rng.gen_bool(0.5) {
                30.0
            } else {
                1000.0
            }
        }
    };
    let shape = ARM_SHAPES[rng.gen_range(0..ARM_SHAPES.len())];
    let goals = rng.gen_range(3..=5);
    let leader = profile == Profile::Teleop;
    let has_jaw = matches!(robot, "so101" | "so100");
    ArmOptions {
        seed,
        robot: robot.into(),
        profile,
        shape,
        goals,
        moves: 0,
        rate_hz,
        stamp_jitter: rng.gen_range(0.01..0.05),
        drop_rate: rng.gen_range(0.0..0.02),
        drop_burst: rng.gen_bool(0.3),
        encoder_noise: if leader {
            rng.gen_range(2e-4..6e-4)
        } else {
            log_uniform(&mut rng, 1e-4, 5e-4)
        },
        velocities: !leader && rng.gen_bool(0.5),
        move_seconds: if profile == Profile::Kinesthetic {
            (0.8, 2.5)
        } else {
            (1.0, 3.5)
        },
        rest_seconds: if rng.gen_bool(0.3) {
            (0.0, 0.0)
        } else {
            (0.0, 1.0)
        },
        park: rng.gen_bool(0.5),
        // The jaw opens and closes in half the leader-arm demos (the paper's proportional
        // demonstrator acts with its gripper in the tower task).
        gripper: has_jaw && rng.gen_bool(0.5) && leader,
        description: rng.gen_bool(2.0 / 3.0),
        alphabetical: robot == "ur5",
        goal_separation: 0.6,
        quantum: if leader && has_jaw {
            std::f64::consts::TAU / 4096.0
        } else {
            0.0
        },
        stale_rate: if leader {
            rng.gen_range(0.01..0.08)
        } else {
            0.0
        },
        stalls: if leader { rng.gen_range(0..=2) } else { 0 },
        // The paper's demonstrator revisits exact goals; people place theirs by hand.
        scatter: if profile == Profile::Proportional {
            0.0
        } else {
            rng.gen_range(1e-3..5e-3)
        },
    }
}
