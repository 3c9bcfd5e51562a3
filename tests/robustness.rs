//! Bad numbers and damaged files: a clear error or a warning, never a panic or abort.

mod common;

use funnel::inference::Config;
use funnel::log::{load_demo, LoadOptions};
use funnel::robot::RobotModel;
use std::path::Path;
use std::sync::Arc;

/// Write a JointState-only log of the bundled arm's joints: `stamps_ns[i]`, then one
/// position row and (when given) one velocity row per sample.
fn write_joint_log(
    path: &Path,
    stamps_ns: &[u64],
    positions: &[Vec<f64>],
    velocities: Option<&[Vec<f64>]>,
) {
    let names = RobotModel::bundled_pr2_arm().joint_names();
    common::write_joint_states(path, &names, stamps_ns, positions, velocities);
}

/// Two controllers in turn, 50 Hz: reach one goal, then the other, three times.
fn reaching(n_moves: usize) -> (Vec<u64>, Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let goals = [
        [0.1, -0.3, 0.2, -0.8, -1.1, 0.3, -0.7, 0.2],
        [0.2, -0.6, 0.5, -0.4, -1.5, 0.0, -1.1, 0.0],
    ];
    let mut q = goals[1].to_vec();
    let (mut t, mut p, mut v) = (vec![], vec![], vec![]);
    let mut i = 0u64;
    for m in 0..n_moves {
        let g = goals[m % 2];
        for _ in 0..100 {
            let u: Vec<f64> = g
                .iter()
                .zip(&q)
                .enumerate()
                .map(|(j, (g, x))| 2.0 * (g - x) + 0.01 * ((i * 7 + j as u64) % 11) as f64 - 0.05)
                .collect();
            t.push(1_000_000_000 + i * 20_000_000);
            p.push(q.clone());
            v.push(u.clone());
            for j in 0..8 {
                q[j] += u[j] * 0.02;
            }
            i += 1;
        }
    }
    (t, p, v)
}

fn run(path: &Path, particles: usize) -> anyhow::Result<funnel::pipeline::RunResult> {
    let demo = Arc::new(load_demo(path, &LoadOptions::default())?);
    let cfg = Config {
        particles,
        ..Default::default()
    };
    common::explain(demo, "baseline", &cfg, 0, 5)
}

#[test]
fn a_log_the_model_cannot_explain_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sine.mcap");
    let n = 1500;
    let stamps: Vec<u64> = (0..n as u64)
        .map(|i| 1_000_000_000 + i * 10_000_000)
        .collect();
    let pos: Vec<Vec<f64>> = (0..n)
        .map(|i| {
            (0..8)
                .map(|j| 0.3 * ((i as f64) * 0.01 * (1.0 + j as f64 * 0.37)).sin())
                .collect()
        })
        .collect();
    let vel: Vec<Vec<f64>> = (0..n)
        .map(|i| {
            (0..8)
                .map(|j| {
                    0.3 * (1.0 + j as f64 * 0.37)
                        * ((i as f64) * 0.01 * (1.0 + j as f64 * 0.37)).cos()
                })
                .collect()
        })
        .collect();
    write_joint_log(&path, &stamps, &pos, Some(&vel));
    let res = run(&path, 200).unwrap();
    assert!(
        res.warnings
            .iter()
            .any(|w| w.contains("explains this log poorly")),
        "{:?}",
        res.warnings
    );
}

#[test]
fn duplicate_and_backward_stamps_are_counted_in_the_notes() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("dupes.mcap");
    let (mut t, mut p, mut v) = reaching(6);
    // Four messages repeat an earlier stamp; two arrive out of order.
    for k in [50, 150, 250, 350] {
        t.insert(k, t[k - 1]);
        p.insert(k, p[k - 1].clone());
        v.insert(k, v[k - 1].clone());
    }
    t.swap(400, 401);
    t.swap(500, 501);
    write_joint_log(&path, &t, &p, Some(&v));
    let demo = load_demo(&path, &LoadOptions::default()).unwrap();
    assert_eq!(demo.len(), 600);
    assert!(
        demo.notes
            .iter()
            .any(|n| n.contains("4 of 604") && n.contains("dropped")),
        "{:?}",
        demo.notes
    );
    assert!(
        demo.notes
            .iter()
            .any(|n| n.contains("2 of 604") && n.contains("time order")),
        "{:?}",
        demo.notes
    );
}

#[test]
fn one_absurd_velocity_is_repaired_and_named() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("huge.mcap");
    let (t, p, mut v) = reaching(6);
    v[123][4] = 1e200;
    write_joint_log(&path, &t, &p, Some(&v));
    let res = run(&path, 100).unwrap();
    let demo = load_demo(&path, &LoadOptions::default()).unwrap();
    assert!(
        demo.notes
            .iter()
            .any(|n| n.contains("sample 123 (r_elbow_flex_joint)")),
        "{:?}",
        demo.notes
    );
    assert!(res.n_eff.mean.is_finite() && res.n_eff.min >= 1.0 - 1e-9);
    // Two goals visited in turn: the trace alternates.
    assert_eq!(
        res.symbols.trace,
        vec![0, 1, 0, 1, 0, 1],
        "{:?}",
        res.symbols.trace
    );
}

#[test]
fn damaged_numbers_never_panic() {
    let dir = tempfile::tempdir().unwrap();
    let (t, p, v) = reaching(4);
    type Damage = fn(&mut Vec<Vec<f64>>, &mut Vec<Vec<f64>>);
    let cases: Vec<(&str, Damage)> = vec![
        ("huge position", |p, _| p[77][2] = 1e300),
        ("huge everywhere", |p, v| {
            for r in p.iter_mut().chain(v.iter_mut()) {
                r[0] = 1e250;
            }
        }),
        ("tiny", |p, v| {
            for r in p.iter_mut().chain(v.iter_mut()) {
                for x in r.iter_mut() {
                    *x *= 1e-300;
                }
            }
        }),
        ("repeated", |p, v| {
            for i in 1..p.len() {
                if i % 3 != 0 {
                    p[i] = p[i - 1].clone();
                    v[i] = v[i - 1].clone();
                }
            }
        }),
        ("constant", |p, v| {
            for i in 0..p.len() {
                p[i] = vec![0.25; 8];
                v[i] = vec![0.0; 8];
            }
        }),
        ("jumping", |p, _| {
            for (i, r) in p.iter_mut().enumerate() {
                if i % 17 == 0 {
                    r[3] += 50.0;
                }
            }
        }),
        ("max and min", |p, v| {
            p[10][1] = f64::MAX;
            v[11][1] = f64::MIN;
            v[12][1] = f64::MIN_POSITIVE;
        }),
    ];
    for (name, damage) in cases {
        let (mut p, mut v) = (p.clone(), v.clone());
        damage(&mut p, &mut v);
        for with_velocity in [true, false] {
            let path = dir
                .path()
                .join(format!("{}-{with_velocity}.mcap", name.replace(' ', "-")));
            write_joint_log(&path, &t, &p, with_velocity.then_some(&v[..]));
            for particles in [50, 300] {
                match run(&path, particles) {
                    Ok(res) => {
                        assert!(res.n_eff.mean.is_finite(), "{name}: N_eff {:?}", res.n_eff);
                        assert_eq!(res.reports.len(), res.samples, "{name}");
                    }
                    Err(e) => assert!(!format!("{e:#}").is_empty(), "{name}"),
                }
            }
        }
    }
}

/// Distractor objects change what the camera sees, not what the arm does: the same
/// motion, visits and truth, and objects on the table at least 0.1 m from the others.
#[test]
fn distractors_are_on_the_table_and_leave_the_motion_alone() {
    let robot = funnel::robot::RobotModel::bundled_pr2_arm();
    let plain = funnel::sim::InspectionOptions {
        moves: 12,
        ..Default::default()
    };
    let with = funnel::sim::InspectionOptions {
        distractors: 3,
        ..plain.clone()
    };
    let (s0, r0) = funnel::sim::simulate_inspection(&robot, &plain);
    let (s1, r1) = funnel::sim::simulate_inspection(&robot, &with);
    assert_eq!(s1.objects.len(), s0.objects.len() + 3);
    assert_eq!(r0.positions, r1.positions);
    assert_eq!(r0.visits, r1.visits);
    for (i, d) in s1.objects.iter().enumerate().skip(s0.objects.len()) {
        assert!(d.name.starts_with("distractor"));
        for (j, o) in s1.objects.iter().enumerate() {
            if i != j {
                let gap = ((d.position[0] - o.position[0]).powi(2)
                    + (d.position[1] - o.position[1]).powi(2))
                .sqrt();
                assert!(gap >= 0.09, "{} is {gap:.3} m from {}", d.name, o.name);
            }
        }
    }
    assert!(funnel::sim::InspectionOptions {
        distractors: 6,
        ..plain
    }
    .check()
    .is_err());
}
