//! `funnel dataset`: every episode of a LeRobot dataset explained and stored, read
//! together in one symbol table, the task's program, each episode's distance from it
//! with the reason, idle spans; resumable, with a table out and bad episodes as rows.

mod common;

use polars::prelude::*;
use std::path::Path;
use std::process::Command;

const FPS: f64 = 30.0;
const NAMES: [&str; 6] = [
    "shoulder_pan",
    "shoulder_lift",
    "elbow_flex",
    "wrist_flex",
    "wrist_roll",
    "gripper",
];

/// The places a task visits, in radians.
const PLACES: [[f64; 6]; 4] = [
    [0.0, -0.5, 0.8, 0.3, 0.0, 0.2],
    [0.6, 0.2, 0.3, -0.4, 0.5, 0.2],
    [0.6, 0.3, 0.4, -0.5, 0.5, 0.9],
    [-0.5, 0.1, 0.6, 0.2, -0.6, 0.9],
];

/// Proportional moves through `visits` (indices into [`PLACES`]) with a hold at each,
/// a little noise; an episode's `wobble` shifts every goal slightly.
fn episode_rows(visits: &[usize], wobble: f64) -> Vec<Vec<f64>> {
    // Each episode sets off from a parked pose to its first place.
    let mut x: Vec<f64> = PLACES[visits[0]].iter().map(|p| p - 0.3).collect();
    let mut rows = Vec::new();
    for (v, &p) in visits.iter().enumerate() {
        let goal: Vec<f64> = PLACES[p].iter().map(|g| g + wobble).collect();
        let n = if v == 0 { 50 } else { 70 };
        for t in 0..n {
            let noise = (((rows.len() * 7919 + t * 31) % 101) as f64 / 101.0 - 0.5) * 1e-4;
            rows.push(x.iter().map(|xi| xi + noise).collect());
            for (xi, gi) in x.iter_mut().zip(&goal) {
                *xi += 4.0 * (gi - *xi) / FPS;
            }
        }
    }
    rows
}

fn write_episode(root: &Path, episode: usize, rows: &[Vec<f64>]) {
    let state: Vec<Series> = rows
        .iter()
        .map(|r| Series::new("".into(), r.clone()))
        .collect();
    let n = rows.len();
    let mut df = DataFrame::new_infer_height(vec![
        Series::new("observation.state".into(), state)
            .cast(&DataType::Array(Box::new(DataType::Float32), 6))
            .unwrap()
            .into(),
        Series::new(
            "timestamp".into(),
            (0..n).map(|i| i as f32 / FPS as f32).collect::<Vec<f32>>(),
        )
        .into(),
        Series::new("episode_index".into(), vec![episode as i64; n]).into(),
    ])
    .unwrap();
    let path = root.join(format!("data/chunk-000/episode_{episode:06}.parquet"));
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    ParquetWriter::new(std::fs::File::create(path).unwrap())
        .finish(&mut df)
        .unwrap();
}

/// A v2.1 dataset of one task: most episodes visit 0 1 2 3 0; episode 4 re-grasps (an
/// extra 1 2), episode 5 misses place 2.
fn write_dataset(root: &Path) -> Vec<Vec<usize>> {
    write_plans(
        root,
        vec![
            vec![0, 1, 2, 3, 0],
            vec![0, 1, 2, 3, 0],
            vec![0, 1, 2, 3, 0],
            vec![0, 1, 2, 3, 0],
            vec![0, 1, 2, 1, 2, 3, 0],
            vec![0, 1, 3, 0],
        ],
    )
}

fn write_plans(root: &Path, plans: Vec<Vec<usize>>) -> Vec<Vec<usize>> {
    std::fs::create_dir_all(root.join("meta")).unwrap();
    let mut lines = String::new();
    for (e, plan) in plans.iter().enumerate() {
        let rows = episode_rows(plan, 0.01 * e as f64);
        lines.push_str(&format!(
            "{{\"episode_index\": {e}, \"length\": {}}}\n",
            rows.len()
        ));
        write_episode(root, e, &rows);
    }
    std::fs::write(root.join("meta/episodes.jsonl"), lines).unwrap();
    common::write_info_v2(
        root,
        "v2.1",
        "arm",
        FPS,
        plans.len(),
        serde_json::json!(NAMES),
        None,
    );
    plans
}

fn funnel(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_funnel"))
        .args(args)
        .env("NO_COLOR", "1")
        .output()
        .unwrap()
}

#[test]
fn a_dataset_is_read_in_one_symbol_table_against_its_task_program() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("task");
    write_dataset(&root);
    let store = dir.path().join("store");
    let table = dir.path().join("episodes.parquet");
    let report = dir.path().join("report.svg");
    let args = [
        "dataset",
        root.to_str().unwrap(),
        "--sessions",
        store.to_str().unwrap(),
        "--json",
        "--table",
        table.to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
        "--jobs",
        "2",
    ];
    let out = funnel(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let first: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let task: Vec<u64> = serde_json::from_value(first["task_program"]["trace"].clone()).unwrap();
    assert_eq!(task.len(), 5, "{}", first["task_program"]);
    assert_eq!(task[0], task[4], "home at both ends: {task:?}");
    assert_eq!(first["task_program"]["shared_by"], 4);
    let episodes = first["episodes"].as_array().unwrap();
    assert_eq!(episodes.len(), 6);
    let distance = |e: usize| episodes[e]["distance"].as_u64().unwrap();
    for e in 0..4 {
        assert_eq!(distance(e), 0, "{}", episodes[e]);
        assert_eq!(episodes[e]["reason"], "the task's program");
    }
    // The re-grasp adds two steps; the shortcut misses one: each says how it differs.
    assert_eq!(distance(4), 2, "{}", episodes[4]);
    assert!(episodes[4]["reason"].as_str().unwrap().contains("adds"));
    assert_eq!(distance(5), 1, "{}", episodes[5]);
    assert!(episodes[5]["reason"]
        .as_str()
        .unwrap()
        .contains("misses step 3"));
    // One symbol table: the same place is the same symbol in every episode.
    assert_eq!(first["symbols"].as_array().unwrap().len(), 4);
    let t4: Vec<u64> = serde_json::from_value(episodes[4]["trace"].clone()).unwrap();
    assert_eq!(
        t4,
        vec![task[0], task[1], task[2], task[1], task[2], task[3], task[0]]
    );
    // Every episode rests at each place and ends at rest, home again: idle spans, as
    // frames, the last to the episode's end.
    let idle = first["idle"].as_array().unwrap();
    for (e, plan_len) in [(0u64, 5u64), (4, 7), (5, 4)] {
        let spans: Vec<&serde_json::Value> = idle.iter().filter(|i| i["episode"] == e).collect();
        assert_eq!(spans.len() as u64, plan_len, "episode {e}: {spans:?}");
        let last = spans.last().unwrap();
        assert_eq!(last["kind"], "end");
        assert!(last["seconds"].as_f64().unwrap() > 1.0, "{last}");
    }
    // The report: every episode a band, the furthest from the task's program first.
    let svg = std::fs::read_to_string(&report).unwrap();
    assert!(svg.starts_with("<svg"));
    let furthest = svg.find("episode 4 (distance 2)").expect("episode 4 drawn");
    let next = svg.find("episode 5 (distance 1)").expect("episode 5 drawn");
    assert!(furthest < next && svg.matches("(distance 0)").count() == 4);
    // The table, read back.
    let df = ParquetReader::new(std::fs::File::open(&table).unwrap())
        .finish()
        .unwrap();
    assert_eq!(df.height(), 6);
    assert!(df.column("reason").is_ok() && df.column("program").is_ok());

    // A second call explains nothing again and says the same.
    let again = funnel(&args);
    assert!(again.status.success());
    let stderr = String::from_utf8_lossy(&again.stderr);
    assert!(
        stderr.contains("0 episode(s) explained") && stderr.contains("6 found there already"),
        "{stderr}"
    );
    let second: serde_json::Value = serde_json::from_slice(&again.stdout).unwrap();
    assert_eq!(first["episodes"], second["episodes"]);
    assert_eq!(first["task_program"], second["task_program"]);

    // A chosen few, and a share of them.
    let chosen = |flag: &str, value: &str| -> Vec<u64> {
        let out = funnel(&[
            "dataset",
            root.to_str().unwrap(),
            "--no-save",
            "--json",
            flag,
            value,
        ]);
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        v["episodes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| e["episode"].as_u64().unwrap())
            .collect()
    };
    assert_eq!(chosen("--episodes", "0,4..5"), vec![0, 4, 5]);
    assert_eq!(chosen("--shard", "2/2"), vec![1, 3, 5]);
}

#[test]
fn an_unreadable_episode_is_a_row_with_its_reason_and_the_exit_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("task");
    write_dataset(&root);
    std::fs::write(
        root.join("data/chunk-000/episode_000002.parquet"),
        b"PAR1 broken",
    )
    .unwrap();
    let csv = dir.path().join("episodes.csv");
    let out = funnel(&[
        "dataset",
        root.to_str().unwrap(),
        "--no-save",
        "--json",
        "--table",
        csv.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("1 of 6 episode(s) could not be explained"),
        "{stderr}"
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let bad = &report["episodes"][2];
    assert!(
        bad["error"]
            .as_str()
            .unwrap()
            .contains("episode_000002.parquet"),
        "{bad}"
    );
    assert_eq!(report["episodes"][0]["distance"], 0);
    let text = std::fs::read_to_string(&csv).unwrap();
    assert_eq!(text.lines().count(), 7);
    assert!(text
        .lines()
        .next()
        .unwrap()
        .starts_with("episode,run_id,trace,program"));
    // Not a dataset: a clear error.
    let out = funnel(&["dataset", dir.path().to_str().unwrap(), "--no-save"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("not a LeRobot dataset"));
}

/// Every file under `root` with its bytes' hash, to tell a source is untouched.
fn tree(root: &Path) -> Vec<(String, u64)> {
    use std::hash::{Hash, Hasher};
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let mut h = std::collections::hash_map::DefaultHasher::new();
                std::fs::read(&p).unwrap().hash(&mut h);
                out.push((
                    p.strip_prefix(root).unwrap().display().to_string(),
                    h.finish(),
                ));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn an_annotated_copy_carries_lerobots_columns_and_leaves_the_source_as_it_was() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("task");
    write_dataset(&root);
    let before = tree(&root);
    let out = dir.path().join("annotated");
    let run = funnel(&[
        "dataset",
        root.to_str().unwrap(),
        "--no-save",
        "--json",
        "--annotate",
        out.to_str().unwrap(),
    ]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert_eq!(tree(&root), before, "the source changed");
    let report: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    let task: Vec<i64> = serde_json::from_value(report["task_program"]["trace"].clone()).unwrap();
    // Episode 0 follows the task: its frames' subtask_index walks the task's symbols.
    let df = ParquetReader::new(
        std::fs::File::open(out.join("data/chunk-000/episode_000000.parquet")).unwrap(),
    )
    .finish()
    .unwrap();
    let original = ParquetReader::new(
        std::fs::File::open(root.join("data/chunk-000/episode_000000.parquet")).unwrap(),
    )
    .finish()
    .unwrap();
    assert_eq!(df.height(), original.height());
    assert!(df
        .column("observation.state")
        .unwrap()
        .equals(original.column("observation.state").unwrap()));
    let subtasks: Vec<i64> = df
        .column("subtask_index")
        .unwrap()
        .i64()
        .unwrap()
        .into_no_null_iter()
        .collect();
    let mut walked: Vec<i64> = subtasks.clone();
    walked.dedup();
    assert_eq!(walked, task, "{subtasks:?}");
    for (column, persistent) in [("language_persistent", true), ("language_events", false)] {
        let c = df.column(column).unwrap();
        let DataType::List(inner) = c.dtype() else {
            panic!("{column}: {}", c.dtype())
        };
        let DataType::Struct(fields) = inner.as_ref() else {
            panic!("{column}: {inner}")
        };
        let names: Vec<&str> = fields.iter().map(|f| f.name().as_str()).collect();
        let want: Vec<&str> = if persistent {
            vec![
                "role",
                "content",
                "style",
                "timestamp",
                "camera",
                "tool_calls",
            ]
        } else {
            vec!["role", "content", "style", "camera", "tool_calls"]
        };
        assert_eq!(names, want, "{column}");
    }
    // Every frame carries the episode's subtask and motion rows; events only at switches.
    let persistent = df
        .column("language_persistent")
        .unwrap()
        .list()
        .unwrap()
        .clone();
    let first = persistent.get_as_series(0).unwrap();
    let styles: Vec<String> = first
        .struct_()
        .unwrap()
        .field_by_name("style")
        .unwrap()
        .str()
        .unwrap()
        .iter()
        .map(|s| s.unwrap_or_default().to_string())
        .collect();
    assert_eq!(
        styles.iter().filter(|s| *s == "subtask").count(),
        task.len()
    );
    assert!(styles.iter().any(|s| s == "motion"));
    let events = df
        .column("language_events")
        .unwrap()
        .list()
        .unwrap()
        .clone();
    let switches = (0..df.height())
        .filter(|&i| !events.get_as_series(i).unwrap().is_empty())
        .count();
    assert_eq!(switches, task.len() - 1);
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("meta/info.json")).unwrap())
            .unwrap();
    assert_eq!(info["features"]["language_persistent"]["dtype"], "language");
    assert_eq!(info["features"]["subtask_index"]["dtype"], "int64");
    let subtask_table =
        ParquetReader::new(std::fs::File::open(out.join("meta/subtasks.parquet")).unwrap())
            .finish()
            .unwrap();
    assert_eq!(
        subtask_table.height(),
        report["symbols"].as_array().unwrap().len()
    );
    // The copy reads as a dataset, and is never written over.
    assert!(funnel(&["info", out.to_str().unwrap()]).status.success());
    let again = funnel(&[
        "dataset",
        root.to_str().unwrap(),
        "--no-save",
        "--annotate",
        out.to_str().unwrap(),
    ]);
    assert_eq!(again.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&again.stderr).contains("exists"));
}

#[test]
fn a_killed_annotation_leaves_the_source_and_no_new_root() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("task");
    write_plans(&root, (0..60).map(|_| vec![0, 1, 2, 3, 0]).collect());
    let before = tree(&root);
    let out = dir.path().join("annotated");
    let mut child = Command::new(env!("CARGO_BIN_EXE_funnel"))
        .args([
            "dataset",
            root.to_str().unwrap(),
            "--no-save",
            "--jobs",
            "1",
            "--annotate",
            out.to_str().unwrap(),
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Kill it once its copy has begun.
    let partial = format!(".annotated.partial-{}", child.id());
    let t0 = std::time::Instant::now();
    while !dir.path().join(&partial).exists() && t0.elapsed() < std::time::Duration::from_secs(60) {
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    child.kill().unwrap();
    let status = child.wait().unwrap();
    assert!(!status.success());
    assert!(!out.exists(), "a half-written root");
    assert_eq!(tree(&root), before, "the source changed");
    // A later call clears what the killed one left and writes the whole copy.
    let run = funnel(&[
        "dataset",
        root.to_str().unwrap(),
        "--no-save",
        "--annotate",
        out.to_str().unwrap(),
    ]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(out.join("meta/subtasks.parquet").is_file());
    assert!(!dir.path().join(&partial).exists());
}

/// A v3.0 dataset of the task: every episode in one data file, each parked for 40 frames
/// before it sets off and held 60 frames at its end.
fn write_dataset_v3(root: &Path, plans: &[Vec<usize>]) -> Vec<usize> {
    let (mut state, mut stamps, mut frame, mut episode, mut index) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut lengths = Vec::new();
    for (e, plan) in plans.iter().enumerate() {
        let mut rows = episode_rows(plan, 0.01 * e as f64);
        let park = rows[0].clone();
        let last = rows.last().unwrap().clone();
        rows.splice(0..0, std::iter::repeat_n(park, 40));
        rows.extend(std::iter::repeat_n(last, 60));
        for (k, r) in rows.iter().enumerate() {
            state.push(Series::new("".into(), r.clone()));
            stamps.push(k as f32 / FPS as f32);
            frame.push(k as i64);
            episode.push(e as i64);
            index.push(index.len() as i64);
        }
        lengths.push(rows.len());
    }
    let mut data = DataFrame::new_infer_height(vec![
        Series::new("observation.state".into(), state)
            .cast(&DataType::Array(Box::new(DataType::Float32), 6))
            .unwrap()
            .into(),
        Series::new("timestamp".into(), stamps).into(),
        Series::new("frame_index".into(), frame).into(),
        Series::new("episode_index".into(), episode).into(),
        Series::new("index".into(), index).into(),
    ])
    .unwrap();
    common::write_parquet(&root.join("data/chunk-000/file-000.parquet"), &mut data);
    let starts: Vec<i64> = lengths
        .iter()
        .scan(0i64, |s, &l| {
            *s += l as i64;
            Some(*s - l as i64)
        })
        .collect();
    let n = plans.len();
    let mut meta = DataFrame::new_infer_height(vec![
        Series::new("episode_index".into(), (0..n as i64).collect::<Vec<_>>()).into(),
        Series::new(
            "length".into(),
            lengths.iter().map(|&l| l as i64).collect::<Vec<_>>(),
        )
        .into(),
        Series::new("data/chunk_index".into(), vec![0i64; n]).into(),
        Series::new("data/file_index".into(), vec![0i64; n]).into(),
        Series::new("dataset_from_index".into(), starts.clone()).into(),
        Series::new(
            "dataset_to_index".into(),
            starts
                .iter()
                .zip(&lengths)
                .map(|(s, &l)| s + l as i64)
                .collect::<Vec<_>>(),
        )
        .into(),
    ])
    .unwrap();
    common::write_parquet(
        &root.join("meta/episodes/chunk-000/file-000.parquet"),
        &mut meta,
    );
    let info = serde_json::json!({
        "codebase_version": "v3.0", "robot_type": "arm", "fps": FPS,
        "total_episodes": n, "total_frames": lengths.iter().sum::<usize>(),
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "features": {
            "observation.state": {"dtype": "float32", "shape": [6], "names": NAMES},
            "timestamp": {"dtype": "float32", "shape": [1], "names": null},
            "frame_index": {"dtype": "int64", "shape": [1], "names": null},
            "episode_index": {"dtype": "int64", "shape": [1], "names": null},
            "index": {"dtype": "int64", "shape": [1], "names": null}
        }
    });
    std::fs::write(root.join("meta/info.json"), info.to_string()).unwrap();
    lengths
}

fn ints(df: &DataFrame, name: &str) -> Vec<i64> {
    df.column(name)
        .unwrap()
        .cast(&DataType::Int64)
        .unwrap()
        .i64()
        .unwrap()
        .into_no_null_iter()
        .collect()
}

/// `--trim-idle` leaves out each episode's parked start and held end, with frame_index,
/// index, the episodes' lengths and index ranges and total_frames renumbered, timestamps
/// kept; `--sarm` writes SARM's subtask columns from each episode's trace.
#[test]
fn a_trimmed_copy_drops_idle_starts_and_ends_and_carries_sarms_columns() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("task");
    let plans = vec![vec![0, 1, 2, 3, 0]; 3];
    let lengths = write_dataset_v3(&root, &plans);
    let before = tree(&root);
    let out = dir.path().join("annotated");
    let run = funnel(&[
        "dataset",
        root.to_str().unwrap(),
        "--no-save",
        "--json",
        "--annotate",
        out.to_str().unwrap(),
        "--trim-idle",
        "--sarm",
    ]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert_eq!(tree(&root), before, "the source changed");
    let report: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    let data = ParquetReader::new(
        std::fs::File::open(out.join("data/chunk-000/file-000.parquet")).unwrap(),
    )
    .finish()
    .unwrap();
    let meta = ParquetReader::new(
        std::fs::File::open(out.join("meta/episodes/chunk-000/file-000.parquet")).unwrap(),
    )
    .finish()
    .unwrap();
    let (episode, frame, index) = (
        ints(&data, "episode_index"),
        ints(&data, "frame_index"),
        ints(&data, "index"),
    );
    assert_eq!(index, (0..data.height() as i64).collect::<Vec<_>>());
    let stamps: Vec<f32> = data
        .column("timestamp")
        .unwrap()
        .f32()
        .unwrap()
        .into_no_null_iter()
        .collect();
    let (length, from, to) = (
        ints(&meta, "length"),
        ints(&meta, "dataset_from_index"),
        ints(&meta, "dataset_to_index"),
    );
    let idle = report["idle"].as_array().unwrap();
    let mut total = 0;
    for e in 0..plans.len() {
        let span = |kind: &str| {
            idle.iter()
                .find(|s| s["episode"] == e && s["kind"] == kind)
                .unwrap_or_else(|| panic!("episode {e} has no {kind} idle span: {idle:?}"))
        };
        let first = span("start")["to_frame"].as_u64().unwrap() as usize;
        let end = span("end")["from_frame"].as_u64().unwrap() as usize;
        assert!(
            (30..=45).contains(&first),
            "episode {e} parked 40 frames: {first}"
        );
        assert!(lengths[e] - end >= 50, "episode {e} held 60 frames: {end}");
        let rows: Vec<usize> = (0..episode.len())
            .filter(|&i| episode[i] == e as i64)
            .collect();
        assert_eq!(rows.len(), end - first, "episode {e}");
        assert_eq!(
            rows.iter().map(|&i| frame[i]).collect::<Vec<_>>(),
            (0..rows.len() as i64).collect::<Vec<_>>()
        );
        // Timestamps are the source's: they still locate each frame in its video.
        assert!((stamps[rows[0]] - first as f32 / FPS as f32).abs() < 1e-4);
        assert_eq!(length[e], rows.len() as i64);
        assert_eq!(
            (from[e], to[e]),
            (index[rows[0]], index[rows[0]] + rows.len() as i64)
        );
        total += rows.len();
        // SARM's stages: the episode's trace, one step's end the next one's start.
        let names = meta
            .column("sparse_subtask_names")
            .unwrap()
            .list()
            .unwrap()
            .get_as_series(e)
            .unwrap();
        let names: Vec<String> = names
            .str()
            .unwrap()
            .iter()
            .map(|s| s.unwrap_or_default().to_string())
            .collect();
        let trace: Vec<String> = report["episodes"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["episode"] == e)
            .unwrap()["trace"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| format!("S{s}"))
            .collect();
        // The trace, less a step that lies wholly in the trimmed start (the park).
        assert!(
            trace.ends_with(&names) && names.len() + 1 >= trace.len(),
            "episode {e}: {names:?} against {trace:?}"
        );
        let list = |name: &str| -> Vec<i64> {
            meta.column(name)
                .unwrap()
                .list()
                .unwrap()
                .get_as_series(e)
                .unwrap()
                .i64()
                .unwrap()
                .into_no_null_iter()
                .collect()
        };
        let (starts, ends) = (
            list("sparse_subtask_start_frames"),
            list("sparse_subtask_end_frames"),
        );
        assert_eq!(starts[0], 0);
        assert_eq!(&starts[1..], &ends[..ends.len() - 1]);
        assert_eq!(*ends.last().unwrap(), rows.len() as i64);
        assert_eq!(list("subtask_start_frames"), starts, "the older names too");
    }
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("meta/info.json")).unwrap())
            .unwrap();
    assert_eq!(info["total_frames"], total);
    assert_eq!(data.height(), total);
    let shares: serde_json::Map<String, serde_json::Value> = serde_json::from_str(
        &std::fs::read_to_string(out.join("meta/temporal_proportions_sparse.json")).unwrap(),
    )
    .unwrap();
    let sum: f64 = shares.values().map(|v| v.as_f64().unwrap()).sum();
    assert!((sum - 1.0).abs() < 1e-9, "{shares:?}");
    // The trimmed copy reads as a dataset: its episodes, the park gone, share one program.
    let again = funnel(&["dataset", out.to_str().unwrap(), "--no-save", "--json"]);
    assert!(
        again.status.success(),
        "{}",
        String::from_utf8_lossy(&again.stderr)
    );
    let again: serde_json::Value = serde_json::from_slice(&again.stdout).unwrap();
    assert_eq!(report["task_program"]["shared_by"], plans.len());
    assert_eq!(
        again["task_program"]["shared_by"],
        plans.len(),
        "{}",
        again["task_program"]
    );
}
