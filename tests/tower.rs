//! The tower task: the simulator moves blocks with the gripper, the gripper joint is in the
//! log and in the model's state, and the pipeline recovers the rubric's stages.

mod common;

use funnel::log::{load_demo, LoadOptions};
use funnel::pipeline::PriorSpec;
use funnel::robot::RobotModel;
use funnel::sim::{self, InspectionOptions, Shape};
use std::path::Path;

fn tower_options(blocks: usize) -> InspectionOptions {
    InspectionOptions {
        shape: Shape::Tower,
        goals: blocks,
        moves: 0,
        joint_rate_hz: 60.0,
        image_every: 4,
        image_width: 80,
        image_height: 60,
        ..Default::default()
    }
}

fn write(path: &Path, opts: &InspectionOptions) -> (sim::Scene, sim::Recording) {
    common::write_inspection(path, opts)
}

#[test]
fn the_stages_reach_their_targets_and_carry_the_blocks() {
    let robot = RobotModel::bundled_pr2_arm();
    let (scene, rec) = sim::simulate_inspection(&robot, &tower_options(3));
    assert_eq!(scene.stages.len(), 3 * sim::RUBRIC.len());
    assert_eq!(
        rec.joint_names.last().map(String::as_str),
        Some("r_gripper_l_finger_joint")
    );
    let arm = robot.dof();
    for s in &scene.stages {
        assert_eq!(
            s.goal.len(),
            arm + 1,
            "{}: goal over arm and gripper",
            s.name
        );
        assert_eq!(s.rubric, sim::RUBRIC[s.step]);
    }
    // Top block first; "lower" over a block puts the tool at its centre (IK within 1 mm).
    let first_lower = &scene.stages[1];
    assert_eq!(first_lower.block, 2);
    let tool = robot.chain.tool_position(&first_lower.goal);
    let centre = nalgebra::Vector3::from(scene.objects[2].position);
    assert!(
        (tool - centre).norm() < 1e-3,
        "tool {tool:?} vs block {centre:?}"
    );
    // The gripper closes on the block and opens to let it go.
    let grip = |step: usize| scene.stages[step].goal[arm];
    assert!(grip(1) > grip(2) + 0.3 && grip(6) > grip(5) + 0.3);
    // Each block ends on the other tower, in reverse order: the last frame shows block 0
    // on top, above block 2 at the bottom.
    let last = rec.frame_objects.last().unwrap();
    assert!(
        last[0][2] > last[1][2] && last[1][2] > last[2][2],
        "stacked in reverse: {last:?}"
    );
    let first = &rec.frame_objects[0];
    assert!(
        ((last[2][0] - first[2][0]).powi(2) + (last[2][1] - first[2][1]).powi(2)).sqrt() > 0.2,
        "block 2 moved to the other tower"
    );
    // While it is lifted the block moves with the tool.
    let lift_sample = rec.truth.iter().find(|t| t.segment == 3).unwrap().sample + 8;
    let i = rec
        .frames
        .iter()
        .position(|(s, _)| *s >= lift_sample)
        .unwrap();
    let tool = robot.chain.tool_position(&rec.frames[i].1);
    assert!((tool - nalgebra::Vector3::from(rec.frame_objects[i][2])).norm() < 1e-9);
}

#[test]
fn the_gripper_is_modelled_and_the_pipeline_finds_every_stage() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("tower.mcap");
    write(&path, &tower_options(2));
    let demo = load_demo(&path, &LoadOptions::default()).unwrap();
    assert_eq!(demo.dof(), 9);
    assert_eq!(demo.arm_dof(), 8);
    assert_eq!(demo.joint_names[8], "r_gripper_l_finger_joint");
    assert!(
        demo.notes
            .iter()
            .any(|n| n.contains("r_gripper_l_finger_joint")
                && n.contains("modelled beside the chain")),
        "{:?}",
        demo.notes
    );
    let gripper: Vec<f64> = (0..demo.len()).map(|t| demo.position(t)[8]).collect();
    let (lo, hi) = gripper
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
    assert!(
        lo < 0.15 && hi > 0.42,
        "gripper spans closed to open: {lo}..{hi}"
    );

    let cfg = funnel::inference::Config {
        particles: 300,
        ..Default::default()
    };
    let demo = std::sync::Arc::new(demo);
    let res = common::explain_with(demo.clone(), &PriorSpec::Baseline, &cfg, 0, 5).unwrap();
    let score = res.score.as_ref().expect("the log has ground truth");
    assert!(score.f1 >= 0.95, "boundary F1 {}", score.f1);
    assert_eq!(score.true_controllers, 16);
    assert_eq!(score.found_controllers, 16);
    assert!(score.program_matches);

    let starts: Vec<usize> = std::iter::once(0)
        .chain(res.symbols.boundaries.iter().copied())
        .collect();
    let rep = funnel::scoring::stages::stage_report(&demo, &starts, &res.symbols.trace)
        .expect("the scene names its stages");
    assert_eq!(rep.stage_names.len(), 16);
    assert_eq!(rep.moves.len(), 2);
    assert_eq!(rep.patterns, vec![(sim::RUBRIC.join(" | "), 2)]);
    assert_eq!(rep.unique_symbols, 16);
}

#[test]
fn stage_report_names_merged_stages() {
    // A report built from a segmentation that misses the switch into "close gripper"
    // says that controller covers "lower+close gripper".
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("tower.mcap");
    let (_, rec) = write(
        &path,
        &InspectionOptions {
            images: false,
            ..tower_options(2)
        },
    );
    let demo = load_demo(&path, &LoadOptions::default()).unwrap();
    let truth = funnel::truth::TrueSegmentation::of_samples(&rec.truth);
    let mut starts: Vec<usize> = std::iter::once(0)
        .chain(truth.switches.iter().copied())
        .collect();
    starts.remove(2); // the start of block 1's "close gripper"
    let symbols: Vec<usize> = (0..starts.len()).collect();
    let rep = funnel::scoring::stages::stage_report(&demo, &starts, &symbols).unwrap();
    assert_eq!(rep.moves[0].controllers[1], "lower+close gripper");
    assert_eq!(rep.moves[0].controllers.len(), 7);
    assert_eq!(rep.moves[1].controllers.len(), 8);
    assert_eq!(rep.patterns.len(), 2);
}

#[test]
fn a_gripper_joint_that_never_moves_is_not_modelled() {
    // A full robot's joint_states lists the gripper even when a demo never uses it.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("inspection.mcap");
    let opts = InspectionOptions {
        moves: 4,
        extra_joints: 22,
        images: false,
        ..Default::default()
    };
    write(&path, &opts);
    let demo = load_demo(&path, &LoadOptions::default()).unwrap();
    assert_eq!(demo.dof(), 8);
    assert!(
        demo.notes
            .iter()
            .any(|n| n.contains("r_gripper_l_finger_joint") && n.contains("never moves")),
        "{:?}",
        demo.notes
    );
}

#[test]
fn the_tower_cli_checks_its_settings() {
    let funnel = || std::process::Command::new(env!("CARGO_BIN_EXE_funnel"));
    let dir = tempfile::tempdir().unwrap();
    let out = funnel()
        .args(["simulate", "tower", "--blocks", "7", "--out"])
        .arg(dir.path().join("t.mcap"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--blocks") && err.contains("2 to 6"), "{err}");
    let out = funnel()
        .args(["simulate", "inspection", "--shape", "tower", "--out"])
        .arg(dir.path().join("t.mcap"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("funnel simulate tower"));
    let log = dir.path().join("t.mcap");
    let out = funnel()
        .args([
            "simulate",
            "tower",
            "--blocks",
            "2",
            "--rate",
            "50",
            "--no-images",
            "--out",
        ])
        .arg(&log)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = funnel()
        .args(["run", "--no-save"])
        .arg(&log)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("stages: 16 named stages"), "{text}");
    assert!(text.contains("2 move(s): above block | lower | close gripper | lift | above goal | lower | open gripper | raise"), "{text}");

    // Grounding covers reaching scenes: a tower run is refused by name, not half-done.
    let store = dir.path().join("sessions");
    let out = funnel()
        .env("FUNNEL_SESSIONS", &store)
        .args(["run", "--json"])
        .arg(&log)
        .output()
        .unwrap();
    assert!(out.status.success());
    let record: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let id = record["id"].as_str().unwrap().to_string();
    // The stage report is part of the run record: in --json, in the store, in compare.
    let rubric = sim::RUBRIC.join(" | ");
    assert_eq!(
        record["stages"]["patterns"],
        serde_json::json!([[rubric, 2]])
    );
    assert_eq!(record["stages"]["moves"].as_array().unwrap().len(), 2);
    let shown = funnel()
        .env("FUNNEL_SESSIONS", &store)
        .args(["sessions", "show", &id, "--json"])
        .output()
        .unwrap();
    let stored: serde_json::Value = serde_json::from_slice(&shown.stdout).unwrap();
    assert_eq!(stored["stages"], record["stages"]);
    let compared = funnel()
        .env("FUNNEL_SESSIONS", &store)
        .args(["compare", "--all", "--format", "csv"])
        .output()
        .unwrap();
    let csv = String::from_utf8_lossy(&compared.stdout);
    assert!(
        csv.lines()
            .any(|l| l.starts_with("group,baseline,controllers_per_move,8,")),
        "{csv}"
    );
    let out = funnel()
        .env("FUNNEL_SESSIONS", &store)
        .args(["ground", &id, "--out"])
        .arg(dir.path().join("g"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("r_gripper_l_finger_joint") && err.contains("tower task"),
        "{err}"
    );
    assert!(!dir.path().join("g").exists());
}

#[test]
fn end_joints_are_the_grippers_actuated_joints() {
    let robot = RobotModel::bundled_pr2_arm();
    let names: Vec<&str> = robot.end_joints.iter().map(|j| j.name.as_str()).collect();
    assert_eq!(names, ["r_gripper_l_finger_joint"]);
    assert_eq!(robot.end_joints[0].limits, Some((0.0, 0.548)));
    // The full public PR2 description, when it is at hand: its mimic finger joints and
    // the other arm's and head's joints are not end joints of the right arm.
    let full = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/reference/pr2.urdf");
    if full.exists() {
        let robot = RobotModel::from_urdf_file(&full, None).unwrap();
        let names: Vec<&str> = robot.end_joints.iter().map(|j| j.name.as_str()).collect();
        assert_eq!(names, ["r_gripper_l_finger_joint"]);
    }
}
