//! Helpers the integration tests share: the bundled demo, and a simulated inspection
//! demo written as a log. (Each test binary uses some of them.)
#![allow(dead_code)]

use funnel::log::{load_demo, Demo, LoadOptions};
use funnel::robot::RobotModel;
use funnel::sim::{self, InspectionOptions};
use polars::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The bundled demonstration log.
pub fn fixture_log() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/inspection.mcap")
}

/// The bundled demonstration, loaded with the default options.
pub fn fixture_demo() -> Arc<Demo> {
    Arc::new(load_demo(&fixture_log(), &LoadOptions::default()).unwrap())
}

/// Simulate an inspection (or tower) demo on the bundled PR2 arm and write it to `path`
/// with its generation parameters; the scene and recording for the test to compare.
pub fn write_inspection(path: &Path, opts: &InspectionOptions) -> (sim::Scene, sim::Recording) {
    let robot = RobotModel::bundled_pr2_arm();
    let (scene, rec) = sim::simulate_inspection(&robot, opts);
    sim::write_mcap(
        path,
        &robot,
        funnel::robot::PR2_ARM_URDF,
        &scene,
        &rec,
        Some(opts),
    )
    .unwrap();
    (scene, rec)
}

/// Simulate an inspection demo and write it to `path` without its generation parameters
/// (as a log from elsewhere would be); the recording for the test to compare.
pub fn simulate_to(path: &Path, opts: &InspectionOptions) -> sim::Recording {
    let robot = RobotModel::bundled_pr2_arm();
    let (scene, rec) = sim::simulate_inspection(&robot, opts);
    sim::write_mcap(
        path,
        &robot,
        funnel::robot::PR2_ARM_URDF,
        &scene,
        &rec,
        None,
    )
    .unwrap();
    rec
}

/// Run the `funnel` binary with `args` (colours off), assert it succeeded, and give its
/// standard output.
pub fn funnel_ok(args: &[&str]) -> String {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_funnel"))
        .args(args)
        .env("NO_COLOR", "1")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// Simulate an arm demo on its bundled robot and write it to `path`, the description on
/// its topic when the options say so and the settings as the scene's parameters; the
/// recording for the test to compare.
pub fn write_arm(path: &Path, opts: &sim::ArmOptions) -> sim::Recording {
    let robot = RobotModel::bundled(&opts.robot).unwrap();
    let (scene, rec) = sim::simulate_arm(&robot, opts);
    let text = funnel::robot::select::bundled(&opts.robot).unwrap().text;
    let mut params = serde_json::to_value(opts).unwrap();
    params["shape"] = serde_json::Value::String(format!("arm-{}", opts.profile.name()));
    sim::write_mcap_with(
        path,
        &robot,
        opts.description.then_some(text),
        &scene,
        &rec,
        Some(params),
    )
    .unwrap();
    rec
}

/// A LeRobot v2.x `meta/info.json` with `observation.state` of float32 named by `names`
/// (a list, or `{"motors": [...]}`: its length is the state's), a timestamp and an episode
/// index; the data path is v2.x's own unless `data_path` is given. Written under
/// `root/meta`.
pub fn write_info_v2(
    root: &Path,
    version: &str,
    robot_type: &str,
    fps: f64,
    episodes: usize,
    names: serde_json::Value,
    data_path: Option<&str>,
) {
    let width = names
        .as_array()
        .or_else(|| {
            names
                .as_object()
                .and_then(|m| m.values().next()?.as_array())
        })
        .map_or(0, |a| a.len());
    let info = serde_json::json!({
        "codebase_version": version, "robot_type": robot_type, "fps": fps,
        "total_episodes": episodes, "chunks_size": 1000,
        "data_path": data_path.unwrap_or("data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet"),
        "features": {
            "observation.state": {"dtype": "float32", "shape": [width], "names": names},
            "timestamp": {"dtype": "float32", "shape": [1], "names": null},
            "episode_index": {"dtype": "int64", "shape": [1], "names": null}
        }
    });
    std::fs::create_dir_all(root.join("meta")).unwrap();
    std::fs::write(root.join("meta/info.json"), info.to_string()).unwrap();
}

/// A frame table: `observation.state` as fixed-size lists of `state_type`, the rest as
/// LeRobot writes them.
pub fn frames(
    rows: &[(usize, &[f64], f64)],
    width: usize,
    state_type: DataType,
    first_index: usize,
) -> DataFrame {
    let state: Vec<Series> = rows
        .iter()
        .map(|(_, p, _)| Series::new("".into(), p.to_vec()))
        .collect();
    let state = Series::new("observation.state".into(), state)
        .cast(&DataType::Array(Box::new(state_type), width))
        .unwrap();
    let n = rows.len();
    DataFrame::new_infer_height(vec![
        state.into(),
        Series::new(
            "timestamp".into(),
            rows.iter().map(|r| r.2).collect::<Vec<f64>>(),
        )
        .into(),
        Series::new("frame_index".into(), (0..n as i64).collect::<Vec<_>>()).into(),
        Series::new(
            "episode_index".into(),
            rows.iter().map(|r| r.0 as i64).collect::<Vec<_>>(),
        )
        .into(),
        Series::new(
            "index".into(),
            (first_index as i64..(first_index + n) as i64).collect::<Vec<_>>(),
        )
        .into(),
        Series::new("task_index".into(), vec![0i64; n]).into(),
    ])
    .unwrap()
}

pub fn write_parquet(path: &Path, df: &mut DataFrame) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    let f = std::fs::File::create(path).unwrap();
    ParquetWriter::new(f).finish(df).unwrap();
}

/// A ROS 2 log of `/joint_states` alone: at `stamps_ns[i]`, `names` at `positions[i]` (and
/// `velocities[i]` when given); each message logged in order.
pub fn write_joint_states(
    path: &Path,
    names: &[String],
    stamps_ns: &[u64],
    positions: &[Vec<f64>],
    velocities: Option<&[Vec<f64>]>,
) {
    use funnel::log::ros::{self, Header, JointState, Time};
    let f = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = mcap::WriteOptions::new().profile("ros2").create(f).unwrap();
    let sid = w
        .add_schema(
            ros::JOINT_STATE,
            "ros2msg",
            ros::schema_text(ros::JOINT_STATE).unwrap().as_bytes(),
        )
        .unwrap();
    let ch = w
        .add_channel(sid, "/joint_states", "cdr", &Default::default())
        .unwrap();
    for (i, &t) in stamps_ns.iter().enumerate() {
        let js = JointState {
            header: Header {
                stamp: Time::from_nanos(t),
                frame_id: String::new(),
            },
            name: names.to_vec(),
            position: positions[i].clone(),
            velocity: velocities.map_or(vec![], |v| v[i].clone()),
            effort: vec![],
        };
        let h = mcap::records::MessageHeader {
            channel_id: ch,
            sequence: i as u32,
            log_time: 1_000_000_000 + i as u64,
            publish_time: t,
        };
        w.write_to_known_channel(&h, &ros::encode(&js)).unwrap();
    }
    w.finish().unwrap();
}

/// Every stage on a demonstration in memory, through the route every run takes
/// ([`funnel::pipeline::Job`]): the result, without a record.
pub fn explain_with(
    demo: Arc<Demo>,
    prior: &funnel::pipeline::PriorSpec,
    cfg: &funnel::inference::Config,
    seed: u64,
    tolerance: usize,
) -> anyhow::Result<funnel::pipeline::RunResult> {
    let inputs = funnel::pipeline::RunInputs::new(prior.clone(), cfg.clone(), seed, tolerance)?;
    funnel::pipeline::Job::new(funnel::pipeline::LoadedLog::in_memory(demo), inputs).result(|_| {})
}

/// [`explain_with`] for a prior by name (`baseline`, `attribution`).
pub fn explain(
    demo: Arc<Demo>,
    prior: &str,
    cfg: &funnel::inference::Config,
    seed: u64,
    tolerance: usize,
) -> anyhow::Result<funnel::pipeline::RunResult> {
    explain_with(
        demo,
        &funnel::pipeline::PriorSpec::parse(prior)?,
        cfg,
        seed,
        tolerance,
    )
}
