//! Arms other than the PR2 and motion other than proportional control: the chain is found
//! from the URDF and the joint names without flags, a description from a log is bounded
//! before it is parsed, and trajectory-controller demos with rests and a gripper give
//! their programs.

use funnel::log::{load_demo, LoadOptions};
use funnel::pipeline::PriorSpec;
use funnel::robot::{select, RobotModel};
use funnel::sim::{self, ArmOptions, Profile, Shape};
use std::collections::HashSet;
use std::path::Path;
use std::process::Command;

mod common;
use common::write_arm as write;

fn explain(path: &Path, seed: u64) -> funnel::pipeline::RunResult {
    let demo = std::sync::Arc::new(load_demo(path, &LoadOptions::default()).unwrap());
    let cfg = funnel::inference::Config {
        particles: 200,
        ..Default::default()
    };
    common::explain_with(demo, &PriorSpec::parse("baseline").unwrap(), &cfg, seed, 5).unwrap()
}

#[test]
fn the_chain_of_each_bundled_arm_is_found_from_its_urdf() {
    let expect = [
        ("ur5", "base_link", "tool0", 6, vec![]),
        (
            "panda",
            "panda_link0",
            "panda_hand_tcp",
            7,
            vec!["panda_finger_joint1"],
        ),
        ("z1", "link00", "link06", 6, vec!["jointGripper"]),
        (
            "pr2",
            "base_link",
            "r_gripper_tool_frame",
            8,
            vec!["r_gripper_l_finger_joint"],
        ),
    ];
    for (name, base, tip, dof, ends) in expect {
        let r = RobotModel::bundled(name).unwrap();
        assert_eq!(
            (r.chain.base.as_str(), r.chain.tip.as_str(), r.dof()),
            (base, tip, dof),
            "{name}"
        );
        let e: Vec<&str> = r.end_joints.iter().map(|j| j.name.as_str()).collect();
        assert_eq!(e, ends, "{name}");
    }
    // With the joint names of a log, the chain is the longest serial run they name.
    let text = select::bundled("panda").unwrap().text;
    let named: HashSet<String> = (1..=7)
        .map(|i| format!("panda_joint{i}"))
        .chain([
            "panda_finger_joint1".to_string(),
            "panda_finger_joint2".to_string(),
        ])
        .collect();
    let (r, why) = RobotModel::for_joints(text, None, &named).unwrap();
    assert_eq!(r.dof(), 7);
    assert!(why.contains("panda_link0 -> panda_hand_tcp"), "{why}");
    let err = RobotModel::for_joints(text, None, &["a".to_string()].into_iter().collect())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("none of the URDF's") && err.contains("panda_joint1"),
        "{err}"
    );
}

#[test]
#[cfg_attr(
    not(funnel_shared),
    ignore = "needs ../shared (optional: third-party samples and references)"
)]
fn the_full_pr2_description_still_gives_the_right_arm() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/reference/pr2.urdf");
    let Ok(text) = std::fs::read_to_string(&path) else {
        eprintln!(
            "skipped: {} is absent (the shared reference folder is optional)",
            path.display()
        );
        return;
    };
    let named: HashSet<String> = RobotModel::bundled_pr2_arm()
        .joint_names()
        .into_iter()
        .collect();
    let (r, _) = RobotModel::for_joints(&text, None, &named).unwrap();
    assert_eq!(
        (r.chain.base.as_str(), r.chain.tip.as_str()),
        ("base_link", "r_gripper_tool_frame")
    );
}

#[test]
fn descriptions_are_bounded_before_they_are_parsed() {
    let deep = format!(
        "<robot name=\"x\">{}{}</robot>",
        "<a>".repeat(20_000),
        "</a>".repeat(20_000)
    );
    let err = RobotModel::from_urdf_str(&deep, None)
        .unwrap_err()
        .to_string();
    assert!(err.contains("nests elements more than 64 deep"), "{err}");
    let busy = format!("<robot name=\"x\">{}</robot>", "<a/>".repeat(300_000));
    let err = RobotModel::from_urdf_str(&busy, None)
        .unwrap_err()
        .to_string();
    assert!(err.contains("more than 200000 elements"), "{err}");
    let entities = "<!DOCTYPE r [<!ENTITY a \"aaaa\">]><robot name=\"x\"/>";
    assert!(RobotModel::from_urdf_str(entities, None)
        .unwrap_err()
        .to_string()
        .contains("DOCTYPE"));
    for bad in [
        "<robot name=\"x\"><link name=\"a\"",
        "<!-- open",
        "<robot name='x'><link name='a>'/></robot>",
    ] {
        assert!(RobotModel::from_urdf_str(bad, None).is_err(), "{bad}");
    }
    // Every bundled description passes.
    for b in &select::BUNDLED {
        select::check_urdf_text(b.text).unwrap();
    }
}

#[test]
fn a_log_without_a_description_loads_the_bundled_arm_its_joints_name() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ur5.mcap");
    let opts = ArmOptions {
        robot: "ur5".into(),
        description: false,
        alphabetical: true,
        goals: 3,
        rate_hz: 125.0,
        ..Default::default()
    };
    write(&path, &opts);
    let demo = load_demo(&path, &LoadOptions::default()).unwrap();
    assert_eq!(demo.dof(), 6);
    assert_eq!(demo.joint_names[0], "shoulder_pan_joint");
    assert!(
        demo.notes.iter().any(|n| n.contains("bundled UR5")),
        "{:?}",
        demo.notes
    );
    assert!(
        demo.notes.iter().any(|n| n.contains("base_link -> tool0")),
        "{:?}",
        demo.notes
    );

    // Joints no bundled robot has, and no description: explained in joint space, with a
    // note that says what needs the robot's URDF.
    let robot = RobotModel::bundled("ur5").unwrap();
    let (scene, mut rec) = sim::simulate_arm(&robot, &opts);
    rec.joint_names = (0..6).map(|i| format!("my_joint_{i}")).collect();
    let odd = dir.path().join("odd.mcap");
    sim::write_mcap_with(&odd, &robot, None, &scene, &rec, None).unwrap();
    let demo = load_demo(&odd, &LoadOptions::default()).unwrap();
    assert!(demo.robot.joint_space);
    let mut names = demo.joint_names.clone();
    names.sort();
    assert_eq!(names, rec.joint_names);
    assert!(
        demo.notes
            .iter()
            .any(|n| n.contains("joint space") && n.contains("load option `urdf`")),
        "{:?}",
        demo.notes
    );
    // `funnel info` describes it as loadable in joint space.
    let out = Command::new(env!("CARGO_BIN_EXE_funnel"))
        .arg("info")
        .arg(&odd)
        .env("NO_COLOR", "1")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("joint space") && stdout.contains("demonstration: loadable"),
        "{stdout}"
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("joints found (6)"));
}

#[test]
fn velocities_from_noisy_fast_positions_keep_their_noise_low() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("fast.mcap");
    // 2 mrad of encoder noise at 500 Hz: central differences would be mostly noise.
    let opts = ArmOptions {
        rate_hz: 500.0,
        encoder_noise: 2e-3,
        velocities: false,
        goals: 3,
        ..Default::default()
    };
    write(&path, &opts);
    let demo = load_demo(&path, &LoadOptions::default()).unwrap();
    assert!(
        demo.velocity_half_window > 3,
        "{}",
        demo.velocity_half_window
    );
    assert!(
        demo.notes
            .iter()
            .any(|n| n.contains("local quadratic fits")),
        "{:?}",
        demo.notes
    );
    // At rest the estimated velocity is small: central differences would give ~0.7 rad/s.
    let still: Vec<f64> = (0..demo.len())
        .filter(|&t| demo.times[t] < 0.4)
        .map(|t| demo.velocity(t)[0])
        .collect();
    let rms = (still.iter().map(|v| v * v).sum::<f64>() / still.len() as f64).sqrt();
    assert!(rms < 0.05, "velocity noise at rest {rms}");
}

/// One demo per profile and robot: the program is exact and there is one controller per move.
#[test]
fn trajectory_profiles_with_rests_give_one_controller_per_move() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        ("ur5", Profile::Trapezoid, Shape::Loop, (0.2, 1.0), true),
        ("panda", Profile::MinJerk, Shape::Patrol, (0.0, 0.0), false),
        ("z1", Profile::Lag, Shape::Loop, (0.3, 1.2), true),
        ("ur5", Profile::Via, Shape::Random, (0.1, 0.8), false),
    ];
    for (i, (robot, profile, shape, rests, velocities)) in cases.into_iter().enumerate() {
        let path = dir.path().join(format!("{i}.mcap"));
        let opts = ArmOptions {
            seed: 40 + i as u64,
            robot: robot.into(),
            profile,
            shape,
            goals: 3,
            rest_seconds: rests,
            velocities,
            rate_hz: 200.0,
            ..Default::default()
        };
        let rec = write(&path, &opts);
        let moves = rec.truth.last().unwrap().segment + 1;
        let res = explain(&path, 1);
        let score = res.score.unwrap();
        assert!(
            score.program_matches,
            "{robot} {profile:?}: K {} of {}, {} controllers for {moves} moves",
            score.found_controllers,
            score.true_controllers,
            res.symbols.controllers.len()
        );
        assert_eq!(res.symbols.controllers.len(), moves, "{robot} {profile:?}");
    }
}

#[test]
fn a_gripper_that_acts_while_the_arm_rests_is_a_controller_of_its_own() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("grip.mcap");
    let opts = ArmOptions {
        seed: 5,
        robot: "z1".into(),
        profile: Profile::MinJerk,
        gripper: true,
        goals: 2,
        rest_seconds: (0.3, 0.8),
        ..Default::default()
    };
    write(&path, &opts);
    let demo = load_demo(&path, &LoadOptions::default()).unwrap();
    assert_eq!(
        demo.dof(),
        7,
        "the gripper joint is modelled: {:?}",
        demo.notes
    );
    let res = explain(&path, 2);
    let score = res.score.unwrap();
    // Two goals and the gripper's close and open.
    assert_eq!(score.found_controllers, 4);
    assert!(score.program_matches, "{:?}", res.symbols.trace);
}

#[test]
fn an_arm_we_never_bundled_loads_from_its_description_and_comes_out_right() {
    // A UR5 whose driver names every joint and link its own way: no bundled robot has
    // these names, so the model must come from the log's robot_description, with no flags.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("acme.mcap");
    let opts = ArmOptions {
        seed: 7,
        robot: "ur5".into(),
        profile: Profile::Trapezoid,
        shape: Shape::Loop,
        goals: 3,
        rest_seconds: (0.2, 0.8),
        rate_hz: 125.0,
        ..Default::default()
    };
    let robot = RobotModel::bundled("ur5").unwrap();
    let (scene, mut rec) = sim::simulate_arm(&robot, &opts);
    let rename = |s: &str| {
        s.replace("_joint", "_axis_acme")
            .replace("_link", "_body_acme")
    };
    let text = rename(select::bundled("ur5").unwrap().text);
    rec.joint_names = rec.joint_names.iter().map(|n| rename(n)).collect();
    let mut params = serde_json::to_value(&opts).unwrap();
    params["shape"] = serde_json::Value::String("arm-trapezoid".into());
    sim::write_mcap_with(&path, &robot, Some(&text), &scene, &rec, Some(params)).unwrap();
    let demo = load_demo(&path, &LoadOptions::default()).unwrap();
    assert!(
        demo.notes.iter().any(|n| n.contains("robot_description")),
        "{:?}",
        demo.notes
    );
    assert!(
        demo.joint_names.iter().all(|j| j.ends_with("_axis_acme")),
        "{:?}",
        demo.joint_names
    );
    let res = explain(&path, 0);
    let score = res.score.unwrap();
    let moves = rec.truth.last().unwrap().segment + 1;
    assert!(score.program_matches && score.f1 > 0.95, "{score:?}");
    assert_eq!(res.symbols.controllers.len(), moves);
}

#[test]
fn every_bundled_arm_is_picked_by_the_joint_names_a_log_publishes_prefixed_or_not() {
    use funnel::robot::select::match_bundled;
    let joints = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<String>>();
    // (short name, bundled name, arm joints, end joints, joints the log also lists)
    type Case = (
        &'static str,
        &'static str,
        Vec<String>,
        Vec<String>,
        Vec<String>,
    );
    let cases: [Case; 5] = [
        (
            "so101",
            "SO-101",
            joints(&[
                "shoulder_pan",
                "shoulder_lift",
                "elbow_flex",
                "wrist_flex",
                "wrist_roll",
            ]),
            joints(&["gripper"]),
            vec![],
        ),
        (
            "so100",
            "SO-101",
            joints(&[
                "shoulder_pan",
                "shoulder_lift",
                "elbow_flex",
                "wrist_flex",
                "wrist_roll",
            ]),
            joints(&["gripper"]),
            vec![],
        ),
        (
            "xarm7",
            "xArm 7",
            (1..=7).map(|i| format!("joint{i}")).collect(),
            vec![],
            vec![],
        ),
        (
            "jaco2",
            "Kinova Jaco 2 (j2s6s200)",
            (1..=6).map(|i| format!("j2s6s200_joint_{i}")).collect(),
            vec![],
            joints(&["j2s6s200_joint_finger_1", "j2s6s200_joint_finger_2"]),
        ),
        (
            "baxter",
            "Baxter",
            joints(&[
                "left_s0", "left_s1", "left_e0", "left_e1", "left_w0", "left_w1", "left_w2",
            ]),
            vec![],
            joints(&["head_pan"]),
        ),
    ];
    for (short, name, arm, end, others) in cases {
        let model = RobotModel::bundled(short).unwrap();
        if short != "baxter" {
            // Baxter has two arms: which one is chosen depends on the names a log gives.
            assert_eq!(model.joint_names(), arm, "{short}: the arm chain");
        }
        let end_names: Vec<String> = model.end_joints.iter().map(|j| j.name.clone()).collect();
        for e in &end {
            assert!(
                end_names.contains(e),
                "{short}: end joint {e} in {end_names:?}"
            );
        }
        for prefix in ["", "follower_", "robot1/"] {
            let named: HashSet<String> = arm
                .iter()
                .chain(&end)
                .chain(&others)
                .map(|j| format!("{prefix}{j}"))
                .collect();
            let (m, b, why) = match_bundled(&named, None).unwrap();
            assert_eq!(b.name, name, "{short} with prefix '{prefix}': {why}");
            let want: Vec<String> = arm.iter().map(|j| format!("{prefix}{j}")).collect();
            assert_eq!(
                m.joint_names(),
                want,
                "{short} with prefix '{prefix}': {why}"
            );
            if !prefix.is_empty() {
                assert!(why.contains(prefix), "{why}");
            }
            if short.starts_with("so10") {
                assert!(why.contains("SO-100"), "the tie is said: {why}");
            }
        }
    }
    // The UR family names its joints alike: the UR5 is taken, and the others are said.
    for short in ["ur3", "ur10"] {
        let model = RobotModel::bundled(short).unwrap();
        assert_eq!(model.dof(), 6, "{short}");
        let named: HashSet<String> = model.joint_names().into_iter().collect();
        let (_, b, why) = match_bundled(&named, None).unwrap();
        assert_eq!(b.name, "UR5");
        assert!(why.contains("UR3") && why.contains("UR10"), "{why}");
        // Its own kinematics: the UR10 reaches farther than the UR5 at the same angles.
        let ur5 = RobotModel::bundled("ur5").unwrap();
        let q = [0.0, -1.0, 1.0, 0.0, 0.0, 0.0];
        let (a, b) = (
            model.chain.tool_position(&q).norm(),
            ur5.chain.tool_position(&q).norm(),
        );
        assert!((a - b).abs() > 0.05, "{short}: {a} against the UR5's {b}");
    }
    // A Panda's own names are not read as an xArm's joint1..7 behind a prefix `panda_`.
    let panda: HashSet<String> = (1..=7).map(|i| format!("panda_joint{i}")).collect();
    let (_, b, why) = match_bundled(&panda, None).unwrap();
    assert_eq!(b.name, "Franka Panda", "{why}");
    assert!(!why.contains("xArm"), "{why}");
}

#[test]
fn the_simulator_records_a_teleoperated_so101_as_its_servos_and_link_would() {
    // A leader arm driving an SO-101 at 30 Hz: quantised servo counts, stale repeats and
    // link stalls; the operator's moves miss and correct, and the holds tremble.
    let dir = tempfile::tempdir().unwrap();
    let quantum = std::f64::consts::TAU / 4096.0;
    let opts = ArmOptions {
        robot: "so101".into(),
        profile: Profile::Teleop,
        shape: Shape::Patrol,
        goals: 3,
        rate_hz: 30.0,
        quantum,
        stale_rate: 0.05,
        stalls: 3,
        encoder_noise: 0.0,
        drop_rate: 0.0,
        drop_burst: false,
        velocities: false,
        rest_seconds: (0.5, 1.5),
        ..Default::default()
    };
    let path = dir.path().join("teleop.mcap");
    let rec = write(&path, &opts);
    let demo = load_demo(&path, &LoadOptions::default()).unwrap();
    assert_eq!(demo.len(), rec.positions.len());
    // Every position a whole number of servo counts.
    assert!(demo
        .positions
        .iter()
        .all(|p| ((p / quantum) - (p / quantum).round()).abs() < 1e-6));
    // Stale repeats: some messages repeat the previous positions exactly, mid-motion too.
    let repeats = (1..demo.len())
        .filter(|&t| demo.position(t) == demo.position(t - 1))
        .count();
    assert!(
        repeats > demo.len() / 50,
        "{repeats} repeats of {}",
        demo.len()
    );
    // Stalls: gaps of at least 50 ms at 30 Hz (33 ms a sample).
    let gaps = demo.times.windows(2).filter(|w| w[1] - w[0] > 0.08).count();
    assert!(gaps >= 1, "no stall in the stamps");
    // Holding, the arm never quite stops: within each rest the true positions move.
    let truth = rec.truth.clone();
    let last_of_first_visit = truth.iter().rposition(|s| s.segment == 0).unwrap();
    let hold: Vec<&Vec<f64>> = rec.positions[last_of_first_visit - 10..=last_of_first_visit]
        .iter()
        .collect();
    assert!(
        hold.windows(2).any(|w| w[0] != w[1]),
        "the hold trembles: {:?}",
        &hold[..2]
    );
    // The settings travel with the log, so an evaluation can group by them.
    let scene = demo.scene.as_ref().unwrap();
    assert_eq!(scene["params"]["profile"], "teleop", "{scene}");
    assert_eq!(scene["params"]["stalls"], 3);
}

#[test]
fn the_arm_that_moves_is_chosen_when_the_log_lists_the_whole_two_armed_robot() {
    // Baxter's joint states list both arms and the head; one arm demonstrates and the
    // others hold still. Both arms are named in full, so the names alone tie: the chain
    // whose joints move is the one modelled, and the notes say why.
    let dir = tempfile::tempdir().unwrap();
    let text = select::bundled("baxter").unwrap().text;
    let side_joints = |side: &str| -> Vec<String> {
        ["s0", "s1", "e0", "e1", "w0", "w1", "w2"]
            .iter()
            .map(|j| format!("{side}_{j}"))
            .collect()
    };
    for (side, other) in [("left", "right"), ("right", "left")] {
        let named: HashSet<String> = side_joints(side).into_iter().collect();
        let (robot, _) = RobotModel::for_joints(text, None, &named).unwrap();
        assert_eq!(robot.joint_names(), side_joints(side));
        let opts = ArmOptions {
            seed: 8,
            robot: "baxter".into(),
            profile: Profile::MinJerk,
            goals: 3,
            ..Default::default()
        };
        let (scene, mut rec) = sim::simulate_arm(&robot, &opts);
        for n in side_joints(other)
            .into_iter()
            .chain(["head_pan".to_string()])
        {
            rec.extra_joints.push((n, 0.1));
        }
        rec.message_order = (0..rec.joint_names.len() + rec.extra_joints.len()).collect();
        let path = dir.path().join(format!("baxter-{side}.mcap"));
        sim::write_mcap_with(&path, &robot, Some(text), &scene, &rec, None).unwrap();
        let demo = load_demo(&path, &LoadOptions::default()).unwrap();
        assert_eq!(
            demo.joint_names[..7],
            side_joints(side)[..],
            "{side} arm: {:?}",
            demo.notes
        );
        assert!(
            demo.notes
                .iter()
                .any(|n| n.contains("whose 7 joint(s) move")),
            "{:?}",
            demo.notes
        );
    }
}
