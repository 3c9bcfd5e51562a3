//! LeRobot datasets as input: v2.1 (a Parquet file per episode) and v3.0 (episodes packed
//! into files), written here after the format's documentation, and the two pyarrow-written
//! samples in ../shared when it is there.

mod common;

use common::{frames, write_parquet};
use funnel::log::{describe, load_demo, velocity, AngleUnits, Demo, LoadOptions};
use polars::prelude::*;
use std::path::Path;
use std::sync::Arc;

fn info_json(
    version: &str,
    robot_type: &str,
    names: &[String],
    data_path: &str,
    episodes: usize,
    frames: usize,
) -> String {
    let names: Vec<String> = names.iter().map(|n| format!("{n}.pos")).collect();
    serde_json::json!({
        "codebase_version": version,
        "robot_type": robot_type,
        "total_episodes": episodes,
        "total_frames": frames,
        "chunks_size": 1000,
        "fps": 100,
        "features": {
            "observation.state": {"dtype": "float32", "shape": [names.len()], "names": names},
            "action": {"dtype": "float32", "shape": [names.len()], "names": names},
            "observation.images.front": {"dtype": "video", "shape": [480, 640, 3], "names": ["height", "width", "channels"]},
            "timestamp": {"dtype": "float32", "shape": [1], "names": null},
            "frame_index": {"dtype": "int64", "shape": [1], "names": null},
            "episode_index": {"dtype": "int64", "shape": [1], "names": null},
            "index": {"dtype": "int64", "shape": [1], "names": null},
            "task_index": {"dtype": "int64", "shape": [1], "names": null}
        },
        "data_path": data_path,
        "video_path": "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4"
    })
    .to_string()
}

/// The demo's samples as a v2.1 dataset (episode 0) and a v3.0 dataset (episode 0 the
/// demo, episode 1 its first 500 samples, packed in one file).
fn write_datasets(
    demo: &Demo,
    root: &Path,
    state_type: DataType,
) -> (std::path::PathBuf, std::path::PathBuf) {
    let d = demo.dof();
    let rows: Vec<(usize, &[f64], f64)> = (0..demo.len())
        .map(|t| (0, demo.position(t), demo.times[t]))
        .collect();
    let v21 = root.join("v21");
    std::fs::create_dir_all(v21.join("meta")).unwrap();
    std::fs::write(
        v21.join("meta/info.json"),
        info_json(
            "v2.1",
            "pr2",
            &demo.joint_names,
            "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet",
            1,
            rows.len(),
        ),
    )
    .unwrap();
    std::fs::write(
        v21.join("meta/episodes.jsonl"),
        format!(
            "{{\"episode_index\": 0, \"tasks\": [\"inspect\"], \"length\": {}}}\n",
            rows.len()
        ),
    )
    .unwrap();
    write_parquet(
        &v21.join("data/chunk-000/episode_000000.parquet"),
        &mut frames(&rows, d, state_type.clone(), 0),
    );

    let v30 = root.join("v30");
    std::fs::create_dir_all(v30.join("meta")).unwrap();
    let mut packed = rows.clone();
    packed.extend(rows[..500].iter().map(|(_, p, t)| (1, *p, *t)));
    std::fs::write(
        v30.join("meta/info.json"),
        info_json(
            "v3.0",
            "pr2",
            &demo.joint_names,
            "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
            2,
            packed.len(),
        ),
    )
    .unwrap();
    write_parquet(
        &v30.join("data/chunk-000/file-000.parquet"),
        &mut frames(&packed, d, state_type, 0),
    );
    let n = rows.len() as i64;
    let mut episodes = DataFrame::new_infer_height(vec![
        Series::new("episode_index".into(), vec![0i64, 1]).into(),
        Series::new("length".into(), vec![n, 500]).into(),
        Series::new("data/chunk_index".into(), vec![0i64, 0]).into(),
        Series::new("data/file_index".into(), vec![0i64, 0]).into(),
        Series::new("dataset_from_index".into(), vec![0i64, n]).into(),
        Series::new("dataset_to_index".into(), vec![n, n + 500]).into(),
    ])
    .unwrap();
    write_parquet(
        &v30.join("meta/episodes/chunk-000/file-000.parquet"),
        &mut episodes,
    );
    (v21, v30)
}

fn baseline(demo: Arc<Demo>) -> funnel::pipeline::RunResult {
    let cfg = funnel::inference::Config {
        particles: 50,
        ..Default::default()
    };
    common::explain(demo, "baseline", &cfg, 3, 5).unwrap()
}

#[test]
fn both_dataset_versions_give_the_demo_its_log_gives_and_the_same_run() {
    let dir = tempfile::tempdir().unwrap();
    let fixture = common::fixture_demo();
    // Stored as float64 so that the comparison can be exact (LeRobot writes float32).
    let (v21, v30) = write_datasets(&fixture, dir.path(), DataType::Float64);
    // The log's demo with its velocities estimated as a dataset's must be (it carries none).
    let mut expected = (*fixture).clone();
    let e = velocity::estimate(&expected.times, &expected.positions, expected.dof());
    expected.velocities = e.velocities;
    expected.velocity_half_window = e.half_window;
    expected.velocity_source = funnel::log::VelocitySource::FiniteDifference;
    let expected = Arc::new(expected);
    let want = baseline(expected.clone());
    for (path, episode) in [(&v21, None), (&v30, Some(0))] {
        let opts = LoadOptions {
            episode,
            ..Default::default()
        };
        let demo = load_demo(path, &opts).unwrap();
        assert_eq!(demo.joint_names, fixture.joint_names, "{}", path.display());
        assert_eq!(demo.times, fixture.times);
        assert_eq!(demo.positions, fixture.positions);
        assert_eq!(demo.velocities, expected.velocities);
        assert!(
            !demo.robot.joint_space,
            "radians and a bundled robot type: forward kinematics"
        );
        assert!(
            demo.notes.iter().any(|n| n.contains("radians")),
            "{:?}",
            demo.notes
        );
        assert!(
            demo.notes
                .iter()
                .any(|n| n.contains("observation.images.front")),
            "{:?}",
            demo.notes
        );
        let got = baseline(Arc::new(demo));
        assert_eq!(
            serde_json::to_string(&got.program).unwrap(),
            serde_json::to_string(&want.program).unwrap()
        );
        let trace = |r: &funnel::pipeline::RunResult| {
            r.reports.iter().map(|s| s.n_eff).collect::<Vec<f64>>()
        };
        assert_eq!(trace(&got), trace(&want), "the same N_eff at every step");
    }
    // Episode 1 of the packed file is its own rows; an episode the dataset lacks names the range.
    let one = load_demo(
        &v30,
        &LoadOptions {
            episode: Some(1),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(one.len(), 500);
    assert_eq!(one.positions[..], fixture.positions[..500 * fixture.dof()]);
    let e = format!(
        "{:#}",
        load_demo(
            &v30,
            &LoadOptions {
                episode: Some(7),
                ..Default::default()
            }
        )
        .unwrap_err()
    );
    assert!(
        e.contains("no episode 7") && e.contains("0..1") && e.contains("load option `episode`"),
        "{e}"
    );
    let info = describe(&v30, &LoadOptions::default()).unwrap();
    assert_eq!(info.storage, "lerobot");
    assert!(
        info.notes.iter().any(|n| n.contains("2 episode(s)")),
        "{:?}",
        info.notes
    );

    // As LeRobot stores it (float32), the program is the same.
    let dir32 = tempfile::tempdir().unwrap();
    let (v21_32, _) = write_datasets(&fixture, dir32.path(), DataType::Float32);
    let got = baseline(Arc::new(
        load_demo(&v21_32, &LoadOptions::default()).unwrap(),
    ));
    assert_eq!(
        serde_json::to_string(&got.program).unwrap(),
        serde_json::to_string(&want.program).unwrap()
    );
}

#[test]
fn degrees_are_converted_and_ambiguous_units_stay_in_joint_space_unless_given() {
    let dir = tempfile::tempdir().unwrap();
    let fixture = common::fixture_demo();
    // The fixture in degrees: the arm's largest angle is beyond 100, so degrees are certain.
    let mut deg = (*fixture).clone();
    for p in deg.positions.iter_mut() {
        *p = p.to_degrees() * 1.5;
    }
    let (v21, _) = write_datasets(&deg, dir.path(), DataType::Float64);
    let demo = load_demo(&v21, &LoadOptions::default()).unwrap();
    assert!(
        demo.notes.iter().any(|n| n.contains("read as degrees")),
        "{:?}",
        demo.notes
    );
    assert!((demo.positions[1] - fixture.positions[1] * 1.5).abs() < 1e-9);

    // Values that fit degrees and LeRobot's normalised range: joint space, said so.
    let dir2 = tempfile::tempdir().unwrap();
    let mut small = (*fixture).clone();
    for p in small.positions.iter_mut() {
        *p *= 20.0;
    }
    let (v21, _) = write_datasets(&small, dir2.path(), DataType::Float64);
    let demo = load_demo(&v21, &LoadOptions::default()).unwrap();
    assert!(demo.robot.joint_space);
    assert!(
        demo.notes.iter().any(|n| n.contains("load option `units`")),
        "{:?}",
        demo.notes
    );
    let given = LoadOptions {
        units: Some(AngleUnits::Degrees),
        ..Default::default()
    };
    let demo = load_demo(&v21, &given).unwrap();
    assert!(!demo.robot.joint_space);
    assert!((demo.positions[1] - (fixture.positions[1] * 20.0).to_radians()).abs() < 1e-9);
}

#[test]
fn damaged_datasets_are_errors_that_name_the_file() {
    let fixture = common::fixture_demo();
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        (
            "v21/meta/info.json",
            b"{\"codebase_version\": \"v2.1\"".to_vec(),
            "info.json",
        ),
        (
            "v21/data/chunk-000/episode_000000.parquet",
            b"PAR1 not really".to_vec(),
            "episode_000000.parquet",
        ),
        (
            "v30/meta/episodes/chunk-000/file-000.parquet",
            vec![0u8; 64],
            "file-000.parquet",
        ),
        (
            "v30/data/chunk-000/file-000.parquet",
            vec![],
            "file-000.parquet",
        ),
    ];
    for (file, bytes, name) in cases {
        let dir = tempfile::tempdir().unwrap();
        write_datasets(&fixture, dir.path(), DataType::Float32);
        std::fs::write(dir.path().join(file), &bytes).unwrap();
        let root = dir.path().join(&file[..3]);
        let e = format!(
            "{:#}",
            load_demo(&root, &LoadOptions::default()).unwrap_err()
        );
        assert!(e.contains(name), "{file}: {e}");
        // `info` describes the failure instead of stopping at it, or names the file.
        match describe(&root, &LoadOptions::default()) {
            Ok(info) => assert!(info.demonstration_problem.is_some_and(|p| p.contains(name))),
            Err(e) => assert!(format!("{e:#}").contains(name), "{file}: {e:#}"),
        }
    }
}

#[test]
#[cfg_attr(
    not(funnel_shared),
    ignore = "needs ../shared (optional: third-party samples and references)"
)]
fn the_pyarrow_written_samples_load_in_both_versions() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/lerobot-samples");
    if !root.is_dir() {
        eprintln!("skipped: {} is absent", root.display());
        return;
    }
    for version in ["so101_v21", "so101_v30"] {
        for episode in [0, 1] {
            let path = root.join(version);
            let demo = load_demo(
                &path,
                &LoadOptions {
                    episode: Some(episode),
                    ..Default::default()
                },
            )
            .unwrap();
            assert_eq!(demo.len(), 90, "{version} episode {episode}");
            assert!(demo.joint_names.iter().all(|j| !j.ends_with(".pos")));
            assert!(demo.joint_names.contains(&"shoulder_pan".to_string()));
            assert!(
                demo.notes.iter().any(|n| n.contains("so101_follower")),
                "{:?}",
                demo.notes
            );
            assert!((demo.times[1] - 1.0 / 30.0).abs() < 1e-6);
        }
        // Said as degrees, the bundled SO-101 models it with forward kinematics.
        let demo = load_demo(
            &root.join(version),
            &LoadOptions {
                units: Some(AngleUnits::Degrees),
                ..Default::default()
            },
        )
        .unwrap();
        assert!(!demo.robot.joint_space, "{:?}", demo.notes);
        assert_eq!(demo.arm_dof(), 5);
    }
}

#[test]
fn eval_and_sweep_go_through_a_datasets_episodes_and_the_store_records_each() {
    let dir = tempfile::tempdir().unwrap();
    let fixture = common::fixture_demo();
    let (v21, v30) = write_datasets(&fixture, dir.path(), DataType::Float32);
    // The fixture's truth as a sidecar: its switches and each segment's object.
    let truth = fixture.truth.as_ref().unwrap();
    let sidecar = |upto: usize| {
        let mut switches = Vec::new();
        let mut labels = vec![truth[0].object];
        for w in truth[..upto].windows(2) {
            if w[1].segment != w[0].segment {
                switches.push(w[1].sample);
                labels.push(w[1].object);
            }
        }
        serde_json::json!({"switch_samples": switches, "labels": labels}).to_string()
    };
    let given = dir.path().join("truth.json");
    std::fs::write(&given, sidecar(truth.len())).unwrap();
    let run = common::funnel_ok;
    // One episode with the truth given.
    let eval = run(&[
        "eval",
        v21.to_str().unwrap(),
        "--truth",
        given.to_str().unwrap(),
        "--no-save",
        "--json",
    ]);
    let report: serde_json::Value = serde_json::from_str(&eval).unwrap();
    assert_eq!(report["rows"][0]["exact"], true, "{eval}");
    // Every episode of the packed dataset, each with its own truth beside the dataset.
    std::fs::create_dir_all(v30.join("truth")).unwrap();
    std::fs::write(v30.join("truth/episode_000000.json"), sidecar(truth.len())).unwrap();
    std::fs::write(v30.join("truth/episode_000001.json"), sidecar(500)).unwrap();
    let sessions = dir.path().join("sessions");
    let s = sessions.to_str().unwrap();
    let eval = run(&["eval", v30.to_str().unwrap(), "--sessions", s, "--json"]);
    let report: serde_json::Value = serde_json::from_str(&eval).unwrap();
    let rows = report["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 2, "{eval}");
    assert!(
        rows[0]["log"].as_str().unwrap().ends_with("(episode 0)"),
        "{eval}"
    );
    assert!(
        rows[1]["log"].as_str().unwrap().ends_with("(episode 1)"),
        "{eval}"
    );
    assert_eq!(rows[0]["exact"], true, "{eval}");
    // A sweep of one episode; the store keeps each run's episode and a hash per episode.
    run(&[
        "sweep",
        v30.to_str().unwrap(),
        "--episode",
        "1",
        "--priors",
        "baseline",
        "--seeds",
        "1..2",
        "--particles",
        "50",
        "--sessions",
        s,
    ]);
    let listed: serde_json::Value =
        serde_json::from_str(&run(&["sessions", "list", "--sessions", s, "--json"])).unwrap();
    let runs = listed.as_array().unwrap();
    assert_eq!(runs.len(), 4, "{listed}");
    let episodes: Vec<u64> = runs
        .iter()
        .map(|r| {
            r["spec"]["episode"]
                .as_u64()
                .expect("each run names its episode")
        })
        .collect();
    assert_eq!(
        episodes.iter().filter(|e| **e == 1).count(),
        3,
        "{episodes:?}"
    );
    let hashes: std::collections::HashSet<&str> = runs
        .iter()
        .map(|r| r["spec"]["log_hash"].as_str().unwrap())
        .collect();
    assert_eq!(hashes.len(), 2, "one hash per episode");
}
