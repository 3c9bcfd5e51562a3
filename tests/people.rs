//! Demonstrations made by people (leader-arm and 6-D mouse teleoperation, kinesthetic
//! replay) and the paper's early-switching proportional demonstrator at 30 Hz and 1 kHz:
//! each explained right with no flags, by the reading its motion calls for.

use funnel::log::{load_demo, LoadOptions};
use funnel::pipeline::PriorSpec;
use funnel::sim::{suite, ArmOptions, Profile, Shape};
use funnel::symbols::Reading;
use std::path::Path;

mod common;
use common::write_arm as write;

fn explain(path: &Path) -> funnel::pipeline::RunResult {
    let demo = std::sync::Arc::new(load_demo(path, &LoadOptions::default()).unwrap());
    common::explain_with(
        demo,
        &PriorSpec::parse("baseline").unwrap(),
        &funnel::inference::Config::default(),
        0,
        5,
    )
    .unwrap()
}

/// Every style of the tuning suite's human-driven demos, twice each: the program exact,
/// one controller per visit, by the reading the style calls for.
#[test]
fn each_way_people_demonstrate_is_explained_with_no_flags() {
    let dir = tempfile::tempdir().unwrap();
    for index in 0..8 {
        let opts = suite::draw_human(suite::Split::Tuning, index);
        let path = dir.path().join(suite::arm_file_name(index, &opts));
        let rec = write(&path, &opts);
        let res = explain(&path);
        let score = res.score.clone().unwrap();
        let visits = rec.truth.last().unwrap().segment + 1;
        // The proportional demonstrator's moves are its controllers; a person's motion is
        // read as visits.
        let expected = match opts.profile {
            Profile::Proportional => Reading::Proportional,
            _ => Reading::Visits,
        };
        assert_eq!(
            res.symbols.reading,
            expected,
            "{}: {:?}",
            path.display(),
            res.symbols.remarks
        );
        assert!(
            score.program_matches,
            "{}: trace {:?}, {} of {visits} visits",
            path.display(),
            res.symbols.trace,
            score.trace_len
        );
        assert_eq!(score.trace_len, score.true_trace_len, "{}", path.display());
        if expected == Reading::Visits {
            let note = res
                .symbols
                .remarks
                .iter()
                .find(|r| r.starts_with("motion:"))
                .expect("the reading is said in the notes");
            assert!(note.contains("visits to goals"), "{note}");
            assert!(!res.symbols.holds.is_empty());
        }
    }
}

/// A leader arm's operator misses and corrects: the corrections are part of their visit,
/// not controllers of their own, through servo counts, stale repeats and stalls.
#[test]
fn corrections_near_a_goal_belong_to_its_visit() {
    let dir = tempfile::tempdir().unwrap();
    let opts = ArmOptions {
        seed: 11,
        robot: "so101".into(),
        profile: Profile::Teleop,
        shape: Shape::Random,
        goals: 4,
        moves: 14,
        rate_hz: 40.0,
        quantum: std::f64::consts::TAU / 4096.0,
        stale_rate: 0.05,
        stalls: 2,
        velocities: false,
        rest_seconds: (0.0, 0.8),
        scatter: 3e-3,
        ..Default::default()
    };
    let path = dir.path().join("leader.mcap");
    write(&path, &opts);
    let res = explain(&path);
    let score = res.score.clone().unwrap();
    assert_eq!(res.symbols.reading, Reading::Visits);
    assert!(score.program_matches, "{:?}", res.symbols.trace);
    assert_eq!(score.found_controllers, score.true_controllers);
    let note = res
        .symbols
        .remarks
        .iter()
        .find(|r| r.starts_with("motion:"))
        .unwrap();
    // The operator's sub-movements show as slow-downs taken as corrections.
    let corrections: usize = note
        .split("slow-down(s) taken as corrections")
        .next()
        .and_then(|s| s.rsplit(' ').nth(1))
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{note}"));
    assert!(corrections >= 1, "{note}");
}

/// The same arm pose with the gripper open and with it closed are two goals, in the truth
/// and in the reading; the gripper's own close and open stay controllers of their own.
#[test]
fn a_pose_with_the_gripper_open_and_closed_is_two_goals() {
    let dir = tempfile::tempdir().unwrap();
    let opts = ArmOptions {
        seed: 3,
        robot: "panda".into(),
        profile: Profile::MinJerk,
        shape: Shape::Loop,
        goals: 3,
        moves: 6,
        gripper: true,
        rest_seconds: (0.3, 0.8),
        ..Default::default()
    };
    let path = dir.path().join("grasp.mcap");
    let rec = write(&path, &opts);
    // Six visits over three goals, the gripper toggling after each: every goal is
    // visited once open and once closed.
    let labels: std::collections::BTreeSet<usize> = rec.truth.iter().map(|t| t.object).collect();
    assert_eq!(labels.len(), 3 * 2 + 2, "{labels:?}");
    let res = explain(&path);
    let score = res.score.clone().unwrap();
    assert_eq!(score.true_controllers, 8);
    assert_eq!(score.found_controllers, 8, "{:?}", res.symbols.trace);
    assert!(score.program_matches, "{:?}", res.symbols.trace);
}

/// The paper's demonstrator switching early (12-40% of the error left), at 30 Hz with
/// positions only (velocities from them, stamps jittered, a burst of drops) and at 1 kHz.
#[test]
fn early_switching_proportional_control_is_exact_at_30_hz_and_1_khz() {
    let dir = tempfile::tempdir().unwrap();
    for (rate, velocities) in [(30.0, false), (30.0, true), (1000.0, true)] {
        let opts = ArmOptions {
            seed: 4,
            robot: "ur5".into(),
            profile: Profile::Proportional,
            shape: Shape::Random,
            goals: 4,
            moves: 16,
            rate_hz: rate,
            velocities,
            drop_burst: true,
            rest_seconds: (0.0, 0.0),
            ..Default::default()
        };
        let path = dir.path().join(format!("p-{rate}-{velocities}.mcap"));
        write(&path, &opts);
        let res = explain(&path);
        let score = res.score.clone().unwrap();
        assert_eq!(res.symbols.reading, Reading::Proportional, "{rate} Hz");
        assert!(
            score.program_matches && score.trace_len == score.true_trace_len,
            "{rate} Hz, velocities {velocities}: {} of {} controllers, trace {:?}",
            score.trace_len,
            score.true_trace_len,
            res.symbols.trace
        );
    }
}

/// Positions sampled on a regular clock but stamped with jitter are differentiated on
/// that clock; positions sampled at their (uneven) stamps stay on them.
#[test]
fn jittered_stamps_of_a_regular_clock_are_told_from_uneven_sampling() {
    use funnel::log::velocity::regular_clock;
    use rand::{Rng, SeedableRng};
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(9);
    let dt = 1.0 / 30.0;
    let n = 600;
    let motion = |t: f64| (0.7 * t).sin() * 1.5 + 0.3 * (1.9 * t).cos();
    let grid: Vec<f64> = (0..n).map(|i| i as f64 * dt).collect();
    let stamps: Vec<f64> = grid
        .iter()
        .map(|t| t + rng.gen_range(-0.04..0.04) * dt)
        .collect();
    // Sampled on the grid, stamped off it.
    let on_grid: Vec<f64> = grid.iter().map(|&t| motion(t)).collect();
    let (clock, jitter) = regular_clock(&stamps, &on_grid, 1).expect("a regular clock");
    assert!(jitter > 0.01 && jitter < 0.05, "{jitter}");
    assert!(clock
        .iter()
        .zip(&grid)
        .all(|(c, g)| (c - g).abs() < 1e-3 * dt));
    // Sampled at the stamps themselves: nothing to correct.
    let at_stamps: Vec<f64> = stamps.iter().map(|&t| motion(t)).collect();
    assert!(regular_clock(&stamps, &at_stamps, 1).is_none());
}
