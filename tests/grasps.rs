//! A person's pick and place, read as a person reads it: every open and close of the
//! gripper starts a controller, and the arm's pauses and small corrections on the way are
//! part of the move they belong to. The episode is written here as an SO-101 teleoperator
//! records one with LeRobot (30 fps, degrees, the gripper 0..100, quantised servos), the
//! way the four SO-101 episodes in ../shared/real-samples move: home, a reach that stops
//! twice on the way, the gripper opening as the arm descends, a grasp, a carry with a
//! correction at the end, a release, and home as the gripper closes.

mod common;

use common::{frames, write_parquet};
use polars::prelude::DataType;
use std::path::Path;

/// Minimum-jerk blend from 0 to 1.
fn blend(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
}

/// Key poses (arm joints in degrees, gripper 0..100) and the seconds to reach each.
fn plan() -> Vec<(f64, [f64; 6])> {
    let home = [-10.0, -98.0, 99.0, 74.0, -56.0, 4.0];
    let mid = [-20.0, -60.0, 60.0, 66.0, -58.0, 4.0];
    let above = [-30.0, -25.0, 38.0, 50.0, -66.0, 20.0];
    let at_cube = [-34.0, 5.0, 30.0, 34.0, -75.0, 38.0];
    let grasped = [-34.0, 5.0, 30.0, 34.0, -75.0, 11.0];
    let lifted = [-20.0, -15.0, 40.0, 45.0, -66.0, 11.0];
    let at_plate = [-7.0, -21.0, 47.0, 38.0, -61.0, 11.0];
    let nudged = [-8.0, -22.0, 45.0, 38.5, -60.5, 11.0];
    let released = [-8.0, -22.0, 45.0, 38.5, -60.5, 30.0];
    let back = [-13.0, -88.0, 97.0, 73.0, -44.0, 2.0];
    vec![
        (0.0, home),
        (1.5, home),
        (2.4, mid),
        (2.7, mid),
        (3.5, above),
        (3.7, above),
        (4.6, at_cube),
        (5.2, at_cube),
        (6.0, grasped),
        (6.6, grasped),
        (7.5, lifted),
        (8.4, at_plate),
        (8.8, nudged),
        (9.2, nudged),
        (9.9, released),
        (10.3, released),
        (11.6, back),
        (12.4, back),
    ]
}

/// The episode sampled at `fps`, with a hand's tremor (seeded) and servo steps of 0.1.
fn sample(fps: f64, tremor: f64, drop_every: Option<usize>) -> Vec<(f64, [f64; 6])> {
    sample_keys(&plan(), fps, tremor, drop_every)
}

fn sample_keys(
    keys: &[(f64, [f64; 6])],
    fps: f64,
    tremor: f64,
    drop_every: Option<usize>,
) -> Vec<(f64, [f64; 6])> {
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};
    let end = keys.last().unwrap().0;
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(11);
    let noise = Normal::new(0.0, tremor.max(1e-12)).unwrap();
    let mut out = Vec::new();
    let mut i = 0usize;
    loop {
        let t = i as f64 / fps;
        if t > end {
            break;
        }
        i += 1;
        if drop_every.is_some_and(|k| i.is_multiple_of(k)) {
            continue;
        }
        let k = keys.iter().rposition(|(s, _)| *s <= t).unwrap();
        let (t0, a) = keys[k];
        let (t1, b) = keys.get(k + 1).copied().unwrap_or(keys[k]);
        let s = if t1 > t0 {
            blend((t - t0) / (t1 - t0))
        } else {
            1.0
        };
        let mut p = [0.0; 6];
        for j in 0..6 {
            let v = a[j] + s * (b[j] - a[j]) + noise.sample(&mut rng);
            p[j] = (v * 10.0).round() / 10.0;
        }
        out.push((t, p));
    }
    out
}

fn write_episode(root: &Path, fps: f64, rows: &[(f64, [f64; 6])]) {
    let names = serde_json::json!([
        "shoulder_pan.pos",
        "shoulder_lift.pos",
        "elbow_flex.pos",
        "wrist_flex.pos",
        "wrist_roll.pos",
        "gripper.pos"
    ]);
    common::write_info_v2(root, "v2.1", "so101_follower", fps, 1, names, None);
    std::fs::write(
        root.join("meta/episodes.jsonl"),
        format!("{{\"episode_index\": 0, \"length\": {}}}\n", rows.len()),
    )
    .unwrap();
    let table: Vec<(usize, &[f64], f64)> = rows.iter().map(|(t, p)| (0, &p[..], *t)).collect();
    let mut df = frames(&table, 6, DataType::Float32, 0);
    write_parquet(&root.join("data/chunk-000/episode_000000.parquet"), &mut df);
}

/// The run's controller starts (seconds), its trace and its notes.
fn explain(root: &Path) -> (Vec<f64>, Vec<usize>, Vec<String>) {
    let out = common::funnel_ok(&["run", root.to_str().unwrap(), "--no-save", "--json"]);
    let run: serde_json::Value = serde_json::from_str(&out).unwrap();
    let times: Vec<f64> = run["steps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["stamp_ns"].as_f64().unwrap() * 1e-9)
        .collect();
    let starts = run["controllers"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| times[c["start"].as_u64().unwrap() as usize] - times[0])
        .collect();
    let trace = run["trace"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["symbol"].as_u64().unwrap() as usize)
        .collect();
    let notes = run["notes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n.as_str().unwrap().to_string())
        .collect();
    (starts, trace, notes)
}

#[test]
fn a_pick_and_place_is_cut_at_its_gripper_events_and_not_at_its_pauses() {
    let dir = tempfile::tempdir().unwrap();
    let rows = sample(30.0, 0.15, None);
    write_episode(dir.path(), 30.0, &rows);
    let (starts, trace, notes) = explain(dir.path());
    let said = notes.iter().find(|n| n.starts_with("gripper:")).cloned();
    let said = said.unwrap_or_else(|| panic!("no gripper note in {notes:#?}"));
    assert!(said.contains("4 event(s) (2 open, 2 close"), "{said}");
    // Each gripper event (open from 2.7 s as the arm reaches on, close from 5.2 s, open
    // from 9.2 s, close from 10.3 s as the arm goes home) starts a controller, within a
    // fifth of a second.
    for event in [2.7, 5.2, 9.2, 10.3] {
        assert!(
            starts.iter().any(|s| (s - event).abs() <= 0.2),
            "no controller starts near {event} s: {starts:?}\n{said}"
        );
    }
    // The pauses on the way (at 2.4 s and at 8.4 s) and the nudge are not controllers of
    // their own: at most the four gripper events, the reach, the carry and the way home.
    assert!(
        (5..=8).contains(&starts.len()),
        "{} controllers: {starts:?}\n{said}",
        starts.len()
    );
    assert!(trace.len() >= 5, "{trace:?}");
}

#[test]
fn the_reading_holds_when_the_episode_is_resampled_jittered_or_thinned() {
    let read = |fps: f64, tremor: f64, drop_every: Option<usize>| {
        let dir = tempfile::tempdir().unwrap();
        let rows = sample(fps, tremor, drop_every);
        write_episode(dir.path(), fps, &rows);
        explain(dir.path()).1
    };
    let base = read(30.0, 0.15, None);
    assert_eq!(read(29.0, 0.15, None), base, "resampled at 29 fps");
    assert_eq!(
        read(30.0, 0.15 * 1.01 + 0.01, None),
        base,
        "a little more tremor"
    );
    assert_eq!(read(30.0, 0.15, Some(100)), base, "1% of frames lost");
}

/// A release in two movements (the gripper opens part way, holds 0.7 s, opens on) is two
/// events, each the start of a controller, though the gripper never turns between them.
#[test]
fn a_gripper_that_opens_holds_and_opens_on_acts_twice() {
    let mut keys = plan();
    let at = keys.iter().position(|(t, _)| *t == 9.9).unwrap();
    let nudged = keys[at - 1].1;
    let mut half = nudged;
    half[5] = 21.0;
    for k in &mut keys[at..] {
        k.0 += 1.1;
    }
    keys[at].1[5] = 32.0;
    keys.insert(at, (10.3, half));
    keys.insert(at, (9.6, half));
    let dir = tempfile::tempdir().unwrap();
    let rows = sample_keys(&keys, 30.0, 0.15, None);
    write_episode(dir.path(), 30.0, &rows);
    let (starts, _, notes) = explain(dir.path());
    let said = notes
        .iter()
        .find(|n| n.starts_with("gripper:"))
        .cloned()
        .unwrap_or_else(|| panic!("no gripper note in {notes:#?}"));
    assert!(said.contains("5 event(s) (3 open, 2 close"), "{said}");
    for event in [9.2, 10.3] {
        assert!(
            starts.iter().any(|s| (s - event).abs() <= 0.2),
            "no controller starts near {event} s: {starts:?}\n{said}"
        );
    }
}
