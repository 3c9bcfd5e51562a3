//! UR RTDE recordings (CSV as `ur_rtde`'s file recording and UR's `record.py` write
//! them): read as demonstrations, with the UR model given or in joint space.

mod common;

use funnel::log::{load_demo, Demo, LoadOptions};
use funnel::sim::ArmOptions;
use std::fmt::Write as _;
use std::path::Path;

/// A UR5 demonstration simulated and written as a ROS 2 log, and loaded.
fn ur5_demo(dir: &Path) -> (std::path::PathBuf, Demo) {
    let log = dir.join("ur5.mcap");
    let opts = ArmOptions {
        robot: "ur5".into(),
        seed: 11,
        goals: 3,
        velocities: true,
        description: false,
        gripper: false,
        ..ArmOptions::default()
    };
    common::write_arm(&log, &opts);
    let demo = load_demo(
        &log,
        &LoadOptions {
            robot: Some("ur5".into()),
            ..Default::default()
        },
    )
    .unwrap();
    (log, demo)
}

/// The demonstration as RTDE records it: `timestamp`, then other variables around
/// `actual_q_*` and `actual_qd_*`, every number in its shortest exact form.
fn write_rtde(path: &Path, demo: &Demo, delimiter: &str, start_s: f64) {
    let dof = demo.dof();
    assert_eq!(dof, 6);
    let mut header = vec!["timestamp".to_string()];
    header.extend((0..6).map(|i| format!("target_q_{i}")));
    header.extend((0..6).map(|i| format!("actual_q_{i}")));
    header.extend((0..6).map(|i| format!("actual_qd_{i}")));
    header.push("runtime_state".into());
    let mut out = header.join(delimiter) + "\n";
    for t in 0..demo.len() {
        let row = &demo.positions[t * dof..(t + 1) * dof];
        let vel = &demo.velocities[t * dof..(t + 1) * dof];
        let mut fields = vec![format!("{}", start_s + demo.times[t])];
        fields.extend(row.iter().map(|v| format!("{}", v + 0.01)));
        fields.extend(row.iter().map(|v| format!("{v}")));
        fields.extend(vel.iter().map(|v| format!("{v}")));
        fields.push("2".into());
        writeln!(out, "{}", fields.join(delimiter)).unwrap();
    }
    std::fs::write(path, out).unwrap();
}

fn run_json(path: &Path, extra: &[&str]) -> serde_json::Value {
    let mut args = vec![
        "run",
        path.to_str().unwrap(),
        "--no-save",
        "--json",
        "--particles",
        "300",
    ];
    args.extend_from_slice(extra);
    serde_json::from_str(&common::funnel_ok(&args)).unwrap()
}

#[test]
fn a_ur_rtde_recording_with_the_ur5_given_is_explained_as_its_ros_2_log_is() {
    let dir = tempfile::tempdir().unwrap();
    let (log, demo) = ur5_demo(dir.path());
    let csv = dir.path().join("robot_data.csv");
    write_rtde(&csv, &demo, ",", 0.0);

    let read = load_demo(
        &csv,
        &LoadOptions {
            robot: Some("ur5".into()),
            ..Default::default()
        },
    )
    .unwrap();
    assert!(!read.robot.joint_space, "{:?}", read.notes);
    assert_eq!(read.joint_names, demo.joint_names);
    assert_eq!(read.times, demo.times);
    assert_eq!(read.positions, demo.positions);
    assert_eq!(
        read.velocities, demo.velocities,
        "actual_qd is the velocity"
    );
    assert!(read.notes[0].contains("UR RTDE recording") && read.notes[0].contains("comma"));
    assert!(
        read.notes.iter().any(|n| n.contains("the bundled ur5")),
        "{:?}",
        read.notes
    );

    // The same samples give the same run, bit for bit, whichever file holds them.
    let from_log = run_json(&log, &["--robot", "ur5"]);
    let from_csv = run_json(&csv, &["--robot", "ur5"]);
    assert_eq!(from_csv["summary"], from_log["summary"]);
    // The same steps at the same samples (a log's clock starts at its first stamp's
    // epoch time; an RTDE recording's at 0).
    let steps = |run: &serde_json::Value| -> Vec<(u64, u64)> {
        let trace = run["trace"].as_array().unwrap().iter();
        trace
            .map(|s| (s["start"].as_u64().unwrap(), s["symbol"].as_u64().unwrap()))
            .collect()
    };
    assert_eq!(steps(&from_csv), steps(&from_log));
    assert_eq!(from_csv["program_text"], from_log["program_text"]);
    assert!(from_csv["summary"]["controllers"].as_u64().unwrap() >= 3);

    // `funnel info` names the format and the joints it would model.
    let info: serde_json::Value = serde_json::from_str(&common::funnel_ok(&[
        "info",
        csv.to_str().unwrap(),
        "--robot",
        "ur5",
        "--json",
    ]))
    .unwrap();
    assert_eq!(info["storage"], "rtde-csv");
    assert_eq!(info["modelled_joints"].as_array().unwrap().len(), 6);
    assert!(info["demonstration_problem"].is_null());
}

#[test]
fn record_py_s_space_separated_file_without_a_robot_is_explained_in_joint_space() {
    let dir = tempfile::tempdir().unwrap();
    let (_, demo) = ur5_demo(dir.path());
    let csv = dir.path().join("robot_data.csv");
    // Controller time since boot, as RTDE stamps it.
    write_rtde(&csv, &demo, " ", 5123.25);
    let read = load_demo(&csv, &LoadOptions::default()).unwrap();
    assert!(read.robot.joint_space);
    assert_eq!(read.joint_names[0], "shoulder_pan_joint");
    assert!(read.times[0] == 0.0 && (read.times[1] - demo.times[1]).abs() < 1e-9);
    assert!(
        read.notes[0].contains("space-separated"),
        "{:?}",
        read.notes
    );
    assert!(
        read.notes.iter().any(|n| n.contains("load option `robot`")),
        "says how to give the model: {:?}",
        read.notes
    );
    let run = run_json(&csv, &[]);
    assert!(run["summary"]["controllers"].as_u64().unwrap() >= 3);
}

#[test]
fn a_damaged_recording_is_refused_by_line_and_column() {
    let dir = tempfile::tempdir().unwrap();
    let (_, demo) = ur5_demo(dir.path());
    let csv = dir.path().join("robot_data.csv");
    write_rtde(&csv, &demo, ",", 0.0);
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let err = |lines: &[String]| {
        std::fs::write(&csv, lines.join("\n")).unwrap();
        format!(
            "{:#}",
            load_demo(&csv, &LoadOptions::default()).unwrap_err()
        )
    };

    let mut bad = lines.clone();
    let mut fields: Vec<&str> = bad[5].split(',').collect();
    fields[8] = "abc";
    bad[5] = fields.join(",");
    let e = err(&bad);
    assert!(
        e.contains("line 6") && e.contains("actual_q_1") && e.contains("'abc'"),
        "{e}"
    );

    let mut short = lines.clone();
    short[9] = short[9].rsplit_once(',').unwrap().0.to_string();
    let e = err(&short);
    assert!(e.contains("line 10") && e.contains("values"), "{e}");

    lines.truncate(3);
    let e = err(&lines);
    assert!(e.contains("at least 3"), "{e}");

    // A CSV of other variables is not taken for a recording, and says what it lacks.
    std::fs::write(&csv, "timestamp,actual_TCP_pose_0\n0,1\n").unwrap();
    let e = format!(
        "{:#}",
        load_demo(&csv, &LoadOptions::default()).unwrap_err()
    );
    assert!(e.contains("robot_data.csv"), "{e}");
}
