//! Robots and datasets as people publish them: LeRobot states as variable-length lists
//! with no names (Reachy 2 as Pollen published it), every data path template, v2.0
//! without an episode list, damaged Parquet files, another tool's truth sidecar, an end
//! effector's pose in task space, a bundled robot matched by evidence rather than one
//! name, and both arms of a two-armed robot explained on one time axis.

mod common;

use funnel::log::{load_demo, LoadOptions};
use funnel::pipeline::arms;
use funnel::robot::arms::Side;
use polars::prelude::*;
use std::path::Path;

const FPS: f64 = 30.0;

/// A first-order reach from `from` to `to` with gain `k`, `n` samples at [`FPS`].
fn reach(from: &[f64], to: &[f64], k: f64, n: usize) -> Vec<Vec<f64>> {
    let mut out = Vec::new();
    let mut x = from.to_vec();
    for _ in 0..n {
        out.push(x.clone());
        for (xi, ti) in x.iter_mut().zip(to) {
            *xi += k * (ti - *xi) / FPS;
        }
    }
    out
}

/// A small deterministic wobble, as sensor noise.
fn wobble(t: usize, j: usize) -> f64 {
    let h = (t as u64 * 2654435761 + j as u64 * 40503) % 1000;
    (h as f64 / 1000.0 - 0.5) * 2e-4
}

/// Rows of 19 numbers in Reachy 2's published layout: the left arm (7 joints, gripper),
/// the right arm (7, gripper), the head (3). The right arm visits `goals` in turn; the
/// left arm and head stay still but for noise.
fn reachy_rows(goals: &[[f64; 7]]) -> Vec<Vec<f64>> {
    let mut right: Vec<Vec<f64>> = Vec::new();
    let mut at = vec![0.0; 7];
    for g in goals {
        right.extend(reach(&at, g, 3.0, 60));
        at = right.last().unwrap().clone();
    }
    right
        .iter()
        .enumerate()
        .map(|(t, r)| {
            let mut row: Vec<f64> = (0..7).map(|j| 0.1 + wobble(t, j)).collect();
            row.push(2.27);
            row.extend(r);
            row.push(if t > 60 && t < 120 { 1.4 } else { 2.27 });
            row.extend((0..3).map(|j| wobble(t, 20 + j)));
            row
        })
        .collect()
}

fn write_parquet(path: &Path, df: &mut DataFrame) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    ParquetWriter::new(std::fs::File::create(path).unwrap())
        .finish(df)
        .unwrap();
}

/// A frame table with `observation.state` as variable-length lists of float32, as
/// Reachy 2's dataset was published.
fn list_frames(rows: &[Vec<f64>], episode: i64) -> DataFrame {
    let state: Vec<Series> = rows
        .iter()
        .map(|r| Series::new("".into(), r.iter().map(|&x| x as f32).collect::<Vec<f32>>()))
        .collect();
    let n = rows.len();
    DataFrame::new_infer_height(vec![
        Series::new("observation.state".into(), state).into(),
        Series::new(
            "timestamp".into(),
            (0..n).map(|i| i as f32 / FPS as f32).collect::<Vec<f32>>(),
        )
        .into(),
        Series::new("frame_index".into(), (0..n as i64).collect::<Vec<_>>()).into(),
        Series::new("episode_index".into(), vec![episode; n]).into(),
    ])
    .unwrap()
}

/// A v3.0 dataset of one episode with a 19-value state and `names: null`.
fn write_reachy(root: &Path, rows: &[Vec<f64>]) {
    std::fs::create_dir_all(root.join("meta")).unwrap();
    let info = serde_json::json!({
        "codebase_version": "v3.0", "robot_type": "reachy2", "fps": 30,
        "total_episodes": 50, "total_frames": 14983, "splits": {"train": "0:50"},
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "features": {
            "observation.state": {"dtype": "float32", "shape": [19], "names": null},
            "observation.image": {"dtype": "video", "shape": [3, 720, 960], "names": ["channel", "height", "width"]},
            "timestamp": {"dtype": "float32", "shape": [1], "names": null},
            "episode_index": {"dtype": "int64", "shape": [1], "names": null}
        }
    });
    std::fs::write(root.join("meta/info.json"), info.to_string()).unwrap();
    write_parquet(
        &root.join("data/chunk-000/file-000.parquet"),
        &mut list_frames(rows, 0),
    );
    let n = rows.len() as i64;
    let mut episodes = DataFrame::new_infer_height(vec![
        Series::new("episode_index".into(), vec![0i64]).into(),
        Series::new("length".into(), vec![n]).into(),
        Series::new("data/chunk_index".into(), vec![0i64]).into(),
        Series::new("data/file_index".into(), vec![0i64]).into(),
    ])
    .unwrap();
    write_parquet(
        &root.join("meta/episodes/chunk-000/file-000.parquet"),
        &mut episodes,
    );
}

const GOALS: [[f64; 7]; 3] = [
    [0.8, -0.3, 0.2, -1.0, 0.1, 0.4, 0.0],
    [0.2, 0.4, -0.3, -0.4, 0.5, -0.2, 0.3],
    [0.9, 0.0, 0.4, -1.2, -0.2, 0.1, -0.3],
];

#[test]
fn reachy_2_as_published_loads_its_layout_and_its_right_arm_does_the_task() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("reachy");
    write_reachy(&root, &reachy_rows(&GOALS));
    let demo = load_demo(&root, &LoadOptions::default()).unwrap();
    assert!(demo.joint_names.contains(&"r_shoulder_pitch".to_string()));
    assert!(
        demo.joint_names.contains(&"l_gripper".to_string())
            || demo.notes.iter().any(|n| n.contains("never move"))
    );
    assert!(
        demo.notes
            .iter()
            .any(|n| n.contains("layout its robot_type")),
        "{:?}",
        demo.notes
    );
    let parts = arms::parts(&demo).expect("two arms");
    assert_eq!(parts[0].side, Side::Left);
    assert!(parts[0].idle, "the still left arm is idle");
    assert!(!parts[1].idle);
    assert!(
        parts[1].joints.contains(&"r_gripper".to_string()),
        "{:?}",
        parts[1].joints
    );

    // `funnel run` explains the right arm, holds the left, and says so.
    let out = common::funnel_ok(&[
        "run",
        root.to_str().unwrap(),
        "--no-save",
        "--particles",
        "200",
        "--json",
    ]);
    let both: serde_json::Value = serde_json::from_str(&out).unwrap();
    let arms = both["arms"].as_array().unwrap();
    assert_eq!(arms[0]["side"], "left");
    assert_eq!(arms[0]["idle"], true);
    assert!(arms[0]["record"].is_null());
    let right = &arms[1]["record"];
    assert_eq!(right["spec"]["arm"], "right");
    let controllers = right["summary"]["controllers"].as_u64().unwrap();
    assert!((2..=12).contains(&controllers), "{controllers}");
    assert!(both["timeline"]
        .as_array()
        .unwrap()
        .iter()
        .any(|s| s["side"] == "left" && s["kind"] == "hold"));
    assert!(both["program_text"].as_str().unwrap().contains("left arm"));

    // A row whose length disagrees with info.json's shape is refused, by row and file.
    let mut rows = reachy_rows(&GOALS);
    rows[7].pop();
    write_reachy(&root, &rows);
    let e = format!(
        "{:#}",
        load_demo(&root, &LoadOptions::default()).unwrap_err()
    );
    assert!(e.contains("row 7") && e.contains("file-000.parquet"), "{e}");
}

/// A two-armed robot (ALOHA's joint names) whose left arm holds while the right makes
/// two reaches, then moves while the right holds.
/// Reachy 2's left arm in the shared episode 1: it sways a little (0.14 rad, about a
/// sixth of the right arm's travel) about as fast as a slow reach, and its gripper never
/// acts: it takes no part in the task.
#[test]
fn an_arm_that_only_sways_with_its_gripper_still_is_idle() {
    let mut rows = reachy_rows(&GOALS);
    for (t, row) in rows.iter_mut().enumerate() {
        let phase = 2.0 * std::f64::consts::PI * t as f64 / FPS;
        for (j, v) in row.iter_mut().take(7).enumerate() {
            *v = 0.1 + 0.07 * (phase + j as f64).sin();
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("reachy");
    write_reachy(&root, &rows);
    let demo = load_demo(&root, &LoadOptions::default()).unwrap();
    let parts = arms::parts(&demo).expect("two arms");
    let left = &parts[0];
    assert!(
        left.fast_speed >= funnel::pipeline::arms::IDLE_SHARE * parts[1].fast_speed,
        "the sway is not slow: {} against {}",
        left.fast_speed,
        parts[1].fast_speed
    );
    assert!(left.idle, "{left:?}");
    let why = left.idle_why.as_deref().unwrap();
    assert!(
        why.contains("gripper never acts") && why.contains("under 25%"),
        "{why}"
    );
    assert!(!parts[1].idle);
}

/// An arm's run names its own chain of the two-armed URDF; its side.
fn assert_own_chain(arm: &serde_json::Value) -> &str {
    let side = arm["side"].as_str().unwrap();
    let notes: Vec<String> = serde_json::from_value(arm["record"]["notes"].clone()).unwrap();
    assert!(
        notes.iter().any(|n| n.contains(&format!(
            "chain from the description: base_link -> {side}_link6 (6 joints)"
        ))),
        "{side}: {notes:#?}"
    );
    side
}

/// A URDF of two six-joint arms on one base (ALOHA's joint names, `left_`/`right_`), each
/// with a prismatic gripper joint below its last link.
fn two_armed_urdf(joints: &[&str]) -> String {
    let axes = ["0 0 1", "0 1 0", "0 1 0", "1 0 0", "0 1 0", "1 0 0"];
    let mut out = String::from("<robot name=\"two_arms\">\n  <link name=\"base_link\"/>\n");
    for (side, y) in [("left", 0.3), ("right", -0.3)] {
        let mut parent = "base_link".to_string();
        for (k, (j, axis)) in joints.iter().zip(axes).enumerate() {
            let child = format!("{side}_link{}", k + 1);
            let origin = if k == 0 {
                format!("0 {y} 0.1")
            } else {
                "0.1 0 0".to_string()
            };
            out.push_str(&format!(
                "  <link name=\"{child}\"/>\n  <joint name=\"{side}_{j}\" type=\"revolute\">\n    <parent link=\"{parent}\"/><child link=\"{child}\"/>\n    <origin xyz=\"{origin}\" rpy=\"0 0 0\"/><axis xyz=\"{axis}\"/>\n    <limit lower=\"-3.1\" upper=\"3.1\" effort=\"1\" velocity=\"1\"/>\n  </joint>\n"
            ));
            parent = child;
        }
        out.push_str(&format!(
            "  <link name=\"{side}_finger\"/>\n  <joint name=\"{side}_gripper\" type=\"prismatic\">\n    <parent link=\"{parent}\"/><child link=\"{side}_finger\"/>\n    <origin xyz=\"0.05 0 0\" rpy=\"0 0 0\"/><axis xyz=\"0 1 0\"/>\n    <limit lower=\"0\" upper=\"1\" effort=\"1\" velocity=\"1\"/>\n  </joint>\n"
        ));
    }
    out.push_str("</robot>\n");
    out
}

#[test]
fn both_arms_are_explained_and_the_arm_that_waits_is_said() {
    let joints = [
        "waist",
        "shoulder",
        "elbow",
        "forearm_roll",
        "wrist_angle",
        "wrist_rotate",
        "gripper",
    ];
    let names: Vec<String> = ["left_", "right_"]
        .iter()
        .flat_map(|s| joints.iter().map(move |j| format!("{s}{j}")))
        .collect();
    let home = [0.0, -0.96, 1.16, 0.0, -0.3, 0.0];
    let a = [0.5, -0.2, 0.6, 0.3, 0.2, 0.4];
    let b = [-0.4, 0.1, 0.9, -0.2, -0.5, 0.1];
    let mut right = reach(&home, &a, 4.0, 45);
    right.extend(reach(right.last().unwrap(), &b, 4.0, 45));
    let hold_right = right.last().unwrap().clone();
    right.extend((0..90).map(|_| hold_right.clone()));
    let mut left: Vec<Vec<f64>> = (0..90).map(|_| home.to_vec()).collect();
    left.extend(reach(&home, &a, 4.0, 90));
    let rows: Vec<Vec<f64>> = (0..180)
        .map(|t| {
            let mut r: Vec<f64> = left[t]
                .iter()
                .enumerate()
                .map(|(j, x)| x + wobble(t, j))
                .collect();
            r.push(if t < 100 { 0.2 } else { 0.9 });
            r.extend(
                right[t]
                    .iter()
                    .enumerate()
                    .map(|(j, x)| x + wobble(t, 10 + j)),
            );
            r.push(if t < 40 { 0.2 } else { 0.9 });
            r
        })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("aloha");
    // As some v2.1 converters write it: the chunk named chunk_index.
    common::write_info_v2(
        &root,
        "v2.1",
        "aloha",
        30.0,
        1,
        serde_json::json!({ "motors": names }),
        Some("data/chunk-{chunk_index:03d}/episode_{episode_index:06d}.parquet"),
    );
    // No episodes_stats.jsonl, no stats.json.
    std::fs::write(
        root.join("meta/episodes.jsonl"),
        "{\"episode_index\": 0, \"length\": 180}\n",
    )
    .unwrap();
    write_parquet(
        &root.join("data/chunk-000/episode_000000.parquet"),
        &mut list_frames(&rows, 0),
    );
    let out = common::funnel_ok(&["run", root.to_str().unwrap(), "--no-save", "--json"]);
    let both: serde_json::Value = serde_json::from_str(&out).unwrap();
    for arm in both["arms"].as_array().unwrap() {
        assert_eq!(arm["idle"], false, "{}", arm["side"]);
        let c = arm["record"]["summary"]["controllers"].as_u64().unwrap();
        assert!(c >= 2, "{}: {c} controllers", arm["side"]);
        let joints: Vec<String> = serde_json::from_value(arm["record"]["joints"].clone()).unwrap();
        let side = arm["side"].as_str().unwrap();
        assert!(joints.iter().all(|j| j.starts_with(side)), "{joints:?}");
    }
    let timeline = both["timeline"].as_array().unwrap();
    let wait = timeline
        .iter()
        .find(|s| s["kind"] == "wait")
        .unwrap_or_else(|| panic!("no wait in {timeline:?}"));
    assert_eq!(wait["side"], "left");
    assert_eq!(wait["for_arm"], "right");
    let (start, end) = (
        wait["start_s"].as_f64().unwrap(),
        wait["end_s"].as_f64().unwrap(),
    );
    assert!(start < 0.5 && (2.5..=3.5).contains(&end), "{start}..{end}");
    // With a description of both arms, each arm explained on its own takes its chain
    // (and its kinematics); the two arms are still both modelled.
    let urdf = dir.path().join("two.urdf");
    std::fs::write(&urdf, two_armed_urdf(&joints[..6])).unwrap();
    let out = common::funnel_ok(&[
        "run",
        root.to_str().unwrap(),
        "--urdf",
        urdf.to_str().unwrap(),
        "--no-save",
        "--json",
    ]);
    let with_urdf: serde_json::Value = serde_json::from_str(&out).unwrap();
    for (arm, plain) in with_urdf["arms"]
        .as_array()
        .unwrap()
        .iter()
        .zip(both["arms"].as_array().unwrap())
    {
        let side = assert_own_chain(arm);
        let joints: Vec<String> = serde_json::from_value(arm["record"]["joints"].clone()).unwrap();
        assert_eq!(joints.len(), 7, "{joints:?}");
        assert_eq!(joints[6], format!("{side}_gripper"));
        assert_eq!(
            arm["record"]["summary"]["controllers"], plain["record"]["summary"]["controllers"],
            "{side}: the same controllers with or without the description"
        );
    }
    // The same motion as a ROS 2 log whose description is the two-armed URDF (the MCAP
    // loader's path): both arms modelled, each with its own chain.
    let log = dir.path().join("aloha.mcap");
    let stamps: Vec<u64> = (0..rows.len() as u64)
        .map(|i| 1_000_000_000 + i * 1_000_000_000 / 30)
        .collect();
    common::write_joint_states(&log, &names, &stamps, &rows, None);
    let out = common::funnel_ok(&[
        "run",
        log.to_str().unwrap(),
        "--urdf",
        urdf.to_str().unwrap(),
        "--no-save",
        "--json",
    ]);
    let from_log: serde_json::Value = serde_json::from_str(&out).unwrap();
    let sides = from_log["arms"]
        .as_array()
        .unwrap_or_else(|| panic!("both arms from the log: {out}"));
    for arm in sides {
        assert_own_chain(arm);
    }
    // The whole robot as one stream stays available.
    let together = common::funnel_ok(&[
        "run",
        root.to_str().unwrap(),
        "--no-save",
        "--json",
        "--arms",
        "together",
    ]);
    let record: serde_json::Value = serde_json::from_str(&together).unwrap();
    assert_eq!(record["summary"]["dof"], 14);
    assert!(record["spec"]["arm"].is_null());
}

#[test]
fn a_v2_0_copy_without_an_episode_list_loads_from_info_json() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("v20");
    let rows = reach(&[0.0; 6], &[0.5, -0.4, 0.3, 0.2, -0.1, 0.6], 3.0, 90);
    let names = ["a", "b", "c", "d", "e", "f"];
    common::write_info_v2(
        &root,
        "v2.0",
        "koch",
        30.0,
        1,
        serde_json::json!(names),
        None,
    );
    write_parquet(
        &root.join("data/chunk-000/episode_000000.parquet"),
        &mut list_frames(&rows, 0),
    );
    let demo = load_demo(&root, &LoadOptions::default()).unwrap();
    assert_eq!(demo.len(), 90);
    assert_eq!(demo.joint_names, names.map(String::from).to_vec());
}

/// A UMI-style hand-held gripper: position, an axis-angle rotation that passes through
/// pi (where the vector flips sign), and a gripper width.
#[test]
fn an_end_effector_pose_is_read_in_task_space_with_rotations_kept_continuous() {
    let n = 120;
    let rows: Vec<Vec<f64>> = (0..n)
        .map(|t| {
            let s = t as f64 / n as f64;
            // The angle about z sweeps from 2.9 to 3.4 rad; stored wrapped, as SLAM writes it.
            let angle = 2.9 + 0.5 * s;
            let stored = if angle > std::f64::consts::PI {
                angle - std::f64::consts::TAU
            } else {
                angle
            };
            vec![0.1 * s, -0.2 + 0.1 * s, 0.3, 0.0, 0.0, stored, 0.08]
        })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("umi");
    std::fs::create_dir_all(root.join("meta")).unwrap();
    let names = [
        "eef_pos_x",
        "eef_pos_y",
        "eef_pos_z",
        "eef_rot_axis_angle_x",
        "eef_rot_axis_angle_y",
        "eef_rot_axis_angle_z",
        "gripper_width",
    ];
    common::write_info_v2(
        &root,
        "v2.1",
        "umi",
        10.0,
        1,
        serde_json::json!({ "motors": names }),
        None,
    );
    std::fs::write(
        root.join("meta/episodes.jsonl"),
        format!("{{\"episode_index\": 0, \"length\": {n}}}\n"),
    )
    .unwrap();
    write_parquet(
        &root.join("data/chunk-000/episode_000000.parquet"),
        &mut list_frames(&rows, 0),
    );
    let demo = load_demo(&root, &LoadOptions::default()).unwrap();
    assert!(
        demo.notes.iter().any(|n| n.contains("task space")),
        "{:?}",
        demo.notes
    );
    assert!(!demo.notes.iter().any(|n| n.contains("read as radians")));
    let z = demo
        .joint_names
        .iter()
        .position(|j| j == "eef_rot_axis_angle_z")
        .unwrap();
    let d = demo.dof();
    for t in 1..demo.len() {
        let step = (demo.positions[t * d + z] - demo.positions[(t - 1) * d + z]).abs();
        assert!(step < 0.05, "a wrap at sample {t}: {step}");
    }
}

#[test]
fn a_truth_sidecar_in_another_form_is_a_warning_and_the_run_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("demo.mcap");
    std::fs::copy(common::fixture_log(), &log).unwrap();
    let sidecar = dir.path().join("demo.mcap.truth.json");
    std::fs::write(
        &sidecar,
        r#"{"segments": [{"start": 0.0, "label": "reach"}]}"#,
    )
    .unwrap();
    let demo = load_demo(&log, &LoadOptions::default()).unwrap();
    assert!(demo.truth.is_some(), "the log's own truth channel stands");
    // Without a truth channel of its own, a log's foreign sidecar is a warning.
    let mut notes = Vec::new();
    let got = funnel::truth::read_sidecar(&sidecar, false, &demo.times, &mut notes).unwrap();
    assert!(got.is_none());
    assert!(
        notes.iter().any(|n| n.starts_with("warning:")
            && n.contains("demo.mcap.truth.json")
            && n.contains("switch_samples")),
        "{notes:?}"
    );
    // Named with --truth, it must read.
    let e = funnel::truth::read_sidecar(&sidecar, true, &demo.times, &mut Vec::new()).unwrap_err();
    assert!(format!("{e:#}").contains("demo.mcap.truth.json"));
}

#[test]
fn a_bundled_robot_is_taken_on_evidence_not_on_one_matching_name() {
    let set = |names: &[&str]| {
        names
            .iter()
            .map(|s| s.to_string())
            .collect::<std::collections::HashSet<_>>()
    };
    // Reachy 2's names share `wrist_roll` with the SO-101 once `l_` is taken off.
    let reachy = set(&[
        "l_shoulder_pitch",
        "l_shoulder_roll",
        "l_elbow_yaw",
        "l_elbow_pitch",
        "l_wrist_roll",
        "l_wrist_pitch",
        "l_wrist_yaw",
        "l_gripper",
    ]);
    assert!(funnel::robot::select::match_bundled(&reachy, None).is_err());
    let so101 = set(&[
        "shoulder_pan",
        "shoulder_lift",
        "elbow_flex",
        "wrist_flex",
        "wrist_roll",
        "gripper",
    ]);
    let (model, bundled, why) = funnel::robot::select::match_bundled(&so101, None).unwrap();
    assert_eq!(bundled.name, "SO-101");
    assert_eq!(model.dof(), 5);
    assert!(why.contains("weighed"), "{why}");
    // Two SO-101 arms, `left_` and `right_`: both arms, in joint space.
    let two: Vec<String> = ["left_", "right_"]
        .iter()
        .flat_map(|s| so101.iter().map(move |j| format!("{s}{j}")))
        .collect();
    let mut notes = Vec::new();
    let robot = funnel::log::choose_robot(
        None,
        None,
        None,
        None,
        &two,
        &Default::default(),
        &mut notes,
    )
    .unwrap();
    assert!(robot.joint_space);
    assert_eq!(robot.dof(), 10);
    assert!(notes.iter().any(|n| n.contains("two arms")), "{notes:?}");
}

/// Seeded damage to a well-formed Parquet file (pyarrow's, the fuzz seed): every load
/// returns, as a demonstration or an error naming the file; none panics.
#[test]
fn damaged_parquet_files_are_errors_never_crashes() {
    let seed = std::fs::read(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/seeds-dataset/frames-v21.parquet"),
    )
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let scratch = dir.path().join("ds");
    let mut rng = 0x2545_f491_4f6c_dd1du64;
    let mut next = || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        rng
    };
    let mut errors = 0;
    for round in 0..300 {
        let mut bytes = seed.clone();
        for _ in 0..1 + next() % 3 {
            let at = (next() as usize) % bytes.len();
            match next() % 3 {
                0 => bytes[at] ^= 1 << (next() % 8),
                1 => bytes.truncate(at.max(1)),
                _ => {
                    let v = (next() as u32 | 0x8000_0000).to_le_bytes();
                    for (i, b) in v.iter().enumerate() {
                        if at + i < bytes.len() {
                            bytes[at + i] = *b;
                        }
                    }
                }
            }
        }
        // The first byte picks the layout: the frames of a v2.1 episode, or a v3.0
        // episodes table.
        let mut input = vec![(round % 2) as u8];
        input.extend(&bytes);
        let frames = seed.clone();
        funnel::log::lerobot::exercise(&input, &frames, &scratch);
        // And as `load_demo` sees the v2.1 layout, the error names the file.
        let root = dir.path().join("named");
        lay_out(&root, &bytes);
        if let Err(e) = load_demo(&root, &LoadOptions::default()) {
            errors += 1;
            let e = format!("{e:#}");
            assert!(e.contains("episode_000000.parquet"), "round {round}: {e}");
        }
    }
    assert!(
        errors > 100,
        "only {errors} of 300 damaged files were refused"
    );
}

fn lay_out(root: &Path, data: &[u8]) {
    let names = [
        "shoulder_pan.pos",
        "shoulder_lift.pos",
        "elbow_flex.pos",
        "wrist_flex.pos",
        "wrist_roll.pos",
        "gripper.pos",
    ];
    common::write_info_v2(
        root,
        "v2.1",
        "so101_follower",
        30.0,
        1,
        serde_json::json!(names),
        None,
    );
    std::fs::create_dir_all(root.join("data/chunk-000")).unwrap();
    std::fs::write(
        root.join("meta/episodes.jsonl"),
        "{\"episode_index\": 0, \"length\": 90}\n",
    )
    .unwrap();
    std::fs::write(root.join("data/chunk-000/episode_000000.parquet"), data).unwrap();
}
