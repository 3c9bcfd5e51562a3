//! The evaluation suite and `funnel eval`: simulator knobs, sidecar ground truth, and
//! the figures the method must reach on held-out demos.

mod common;

use funnel::inference::Config;
use funnel::log::{load_demo, LoadOptions};
use funnel::pipeline::suite::{collect_logs, evaluate, EvalSpec};
use funnel::robot::RobotModel;
use funnel::sim::{self, suite, InspectionOptions, Shape};
use std::path::Path;

fn write(path: &Path, opts: &InspectionOptions) -> sim::Recording {
    common::write_inspection(path, opts).1
}

#[test]
fn shapes_visit_goals_as_named() {
    assert_eq!(
        sim::shape_visits(Shape::Loop, 3, 0, 0),
        vec![0, 1, 2, 0, 1, 2, 0, 1, 2]
    );
    assert_eq!(
        sim::shape_visits(Shape::Patrol, 3, 7, 0),
        vec![0, 1, 2, 1, 0, 1, 2]
    );
    assert_eq!(
        sim::shape_visits(Shape::Sequence, 4, 0, 0),
        vec![0, 1, 2, 3]
    );
    assert_eq!(
        &sim::shape_visits(Shape::Nested, 4, 0, 0)[..8],
        &[0, 1, 0, 1, 0, 1, 2, 3]
    );
    let r = sim::shape_visits(Shape::Random, 5, 40, 9);
    assert!(r.windows(2).all(|w| w[0] != w[1]) && r.iter().all(|&g| g < 5));
}

#[test]
fn knobs_reach_the_log_extra_and_shuffled_joints_load_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("knobs.mcap");
    let opts = InspectionOptions {
        shape: Shape::Loop,
        goals: 3,
        moves: 0,
        joint_rate_hz: 50.0,
        extra_joints: 22,
        shuffle_joints: true,
        images: false,
        switch_at: 0.7,
        gain_spread: 0.3,
        ..Default::default()
    };
    let rec = write(&path, &opts);
    let info = funnel::log::describe(&path, &LoadOptions::default()).unwrap();
    assert_eq!(info.joints_found.len(), 30);
    assert_ne!(
        &info.joints_found[..8],
        &RobotModel::bundled_pr2_arm().joint_names()[..],
        "shuffled"
    );
    assert!(
        info.channels.iter().all(|c| c.topic != "/camera/image_raw"),
        "no camera channel"
    );
    let demo = load_demo(&path, &LoadOptions::default()).unwrap();
    assert_eq!(demo.dof(), 8);
    assert!((demo.sample_interval() - 0.02).abs() < 1e-9);
    for t in [0, demo.len() / 2, demo.len() - 1] {
        assert_eq!(demo.position(t), rec.positions[t].as_slice());
    }
    // Early switches: no visit gets within the switch radius of its goal.
    let truth = demo.truth.as_ref().unwrap();
    assert_eq!(truth.iter().map(|t| t.segment).max(), Some(8));
    let gains: std::collections::BTreeSet<u64> = truth.iter().map(|t| t.gain.to_bits()).collect();
    assert_eq!(gains.len(), 9, "a gain per visit");
    let params = &demo.scene.as_ref().unwrap()["params"];
    assert_eq!(params["shape"], "loop");
}

#[test]
fn suites_differ_between_splits_and_are_reproducible() {
    let a = suite::draw(suite::Split::Tuning, 3);
    assert_eq!(a, suite::draw(suite::Split::Tuning, 3));
    assert_ne!(a, suite::draw(suite::Split::HeldOut, 3));
    let shapes: std::collections::BTreeSet<&str> = (0..42)
        .map(|i| suite::draw(suite::Split::HeldOut, i).shape.name())
        .collect();
    assert_eq!(shapes.len(), 6, "every shape");
    let rates: Vec<f64> = (0..42)
        .map(|i| suite::draw(suite::Split::HeldOut, i).joint_rate_hz)
        .collect();
    assert!(rates.iter().any(|&r| r < 40.0) && rates.iter().any(|&r| r > 120.0));
}

#[test]
fn sidecar_ground_truth_scores_a_users_log() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("mine.mcap");
    let opts = InspectionOptions {
        shape: Shape::Patrol,
        goals: 3,
        moves: 5,
        images: false,
        ..Default::default()
    };
    let rec = write(&path, &opts);
    // Rewrite without the truth channel: simulate to a log, then give the truth by file.
    let demo = load_demo(&path, &LoadOptions::default()).unwrap();
    let seg = funnel::truth::TrueSegmentation::of_samples(demo.truth.as_ref().unwrap());
    let sidecar = dir.path().join("labels.json");
    std::fs::write(
        &sidecar,
        serde_json::json!({"switch_samples": seg.switches, "labels": seg.labels}).to_string(),
    )
    .unwrap();
    let from_file = load_demo(
        &path,
        &LoadOptions {
            truth: Some(sidecar.clone()),
            ..Default::default()
        },
    )
    .unwrap();
    let a: Vec<usize> = from_file
        .truth
        .as_ref()
        .unwrap()
        .iter()
        .map(|t| t.object)
        .collect();
    let b: Vec<usize> = rec.truth.iter().map(|t| t.object).collect();
    assert_eq!(a, b);
    // Bad sidecars name the file and the field.
    std::fs::write(
        &sidecar,
        r#"{"switch_samples": [5, 3], "labels": [0, 1, 0]}"#,
    )
    .unwrap();
    let e = format!(
        "{:#}",
        load_demo(
            &path,
            &LoadOptions {
                truth: Some(sidecar.clone()),
                ..Default::default()
            }
        )
        .unwrap_err()
    );
    assert!(e.contains("labels.json") && e.contains("increase"), "{e}");
    std::fs::write(&sidecar, r#"{"switch_samples": [5], "labels": [0]}"#).unwrap();
    let e = format!(
        "{:#}",
        load_demo(
            &path,
            &LoadOptions {
                truth: Some(sidecar),
                ..Default::default()
            }
        )
        .unwrap_err()
    );
    assert!(e.contains("2 labels"), "{e}");
}

#[test]
fn held_out_demos_are_explained_exactly() {
    // The first 12 demos of the held-out suite (settings were chosen on the tuning
    // suite): the program is exact on at least 11 and mean boundary F1 is >= 0.97, at the
    // default N and at the paper's N = 50.
    let dir = tempfile::tempdir().unwrap();
    for i in 0..12 {
        let o = suite::draw(suite::Split::HeldOut, i);
        write(&dir.path().join(suite::file_name(i, &o)), &o);
    }
    let logs = collect_logs(&[dir.path().to_path_buf()], None).unwrap();
    assert_eq!(logs.len(), 12);
    for particles in [1000, 50] {
        let config = Config {
            particles,
            ..Default::default()
        };
        let inputs =
            funnel::pipeline::RunInputs::new(funnel::pipeline::PriorSpec::Baseline, config, 0, 5);
        let spec = EvalSpec {
            inputs: inputs.unwrap(),
            load: LoadOptions {
                skip_images: true,
                ..Default::default()
            },
            tags: vec![],
        };
        let report = evaluate(&logs, &spec, 2, |_, _, _| {}, |_| Ok(None)).unwrap();
        assert!(report.skipped.is_empty(), "{:?}", report.skipped);
        assert!(
            report.total.exact >= 11,
            "N = {particles}: {:#?}",
            report.rows
        );
        assert!(
            report.total.f1_mean >= 0.97,
            "N = {particles}: F1 {}",
            report.total.f1_mean
        );
        assert_eq!(report.by_shape.iter().map(|g| g.demos).sum::<usize>(), 12);
    }
}

#[test]
fn linear_gaussian_baseline_picks_k_by_bic() {
    use funnel::baselines::lgs::{fit, Form};
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("lgs.mcap");
    let opts = InspectionOptions {
        shape: Shape::Loop,
        goals: 3,
        moves: 6,
        images: false,
        ..Default::default()
    };
    write(&path, &opts);
    let demo = load_demo(&path, &LoadOptions::default()).unwrap();
    // The simulated arm integrates its velocity exactly: one linear model of the next
    // state explains every sample, and BIC says so.
    let next = fit(&demo, Form::NextState, 6).unwrap();
    assert_eq!(next.k, 1);
    assert_eq!(next.bic.len(), 6);
    assert!(next.bic[0] < next.bic[1]);
    // Velocity as an affine function of the state: at least one model per goal.
    let vel = fit(&demo, Form::Velocity, 6).unwrap();
    assert!(vel.k >= 3, "K = {}", vel.k);
    let truth = demo.truth.as_ref().unwrap();
    let switches = funnel::truth::TrueSegmentation::of_samples(truth).switches;
    let found = switches
        .iter()
        .filter(|s| vel.boundaries.iter().any(|b| b.abs_diff(**s) <= 5))
        .count();
    assert!(
        found * 10 >= switches.len() * 8,
        "{found} of {} switches found",
        switches.len()
    );
}

/// The paper's form: a Gaussian mixture over (θ(t−1), u(t−1), θ(t)) with BIC over K,
/// each component conditioned into a linear model of the next state.
#[test]
fn conditional_gaussian_mixture_finds_linear_models_of_the_motion_by_bic() {
    use funnel::baselines::cgmm::{fit, CgmmParams};
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cgmm.mcap");
    let opts = InspectionOptions {
        shape: Shape::Loop,
        goals: 3,
        moves: 6,
        images: false,
        ..Default::default()
    };
    write(&path, &opts);
    let demo = load_demo(&path, &LoadOptions::default()).unwrap();
    let params = CgmmParams {
        max_k: 8,
        ..Default::default()
    };
    let (lgs, models) = fit(&demo, &params).unwrap();
    assert!(lgs.bic.len() >= 4, "{:?}", lgs.bic);
    // BIC falls from one component: one Gaussian cannot hold the moves' states.
    assert!(lgs.bic[1] < lgs.bic[0], "{:?}", lgs.bic);
    let best = lgs
        .bic
        .iter()
        .copied()
        .filter(|b| b.is_finite())
        .fold(f64::INFINITY, f64::min);
    assert_eq!(lgs.bic[lgs.k - 1], best);
    // At least a model per controller (on the fixture it finds 11 against 5).
    assert!(lgs.k >= 3, "K = {}", lgs.k);
    assert_eq!(lgs.labels.len(), demo.len() - 1);
    // Each conditioned model predicts its own samples' next state to within a few of
    // its noise standard deviations (they are linear models of the motion, not labels).
    let d = demo.dof();
    for (m, model) in models.iter().enumerate() {
        let members: Vec<usize> = (0..lgs.labels.len())
            .filter(|&i| lgs.labels[i] == m)
            .collect();
        assert!(!members.is_empty());
        let mut worst: f64 = 0.0;
        for &i in &members {
            let t = i + 1;
            let x: Vec<f64> = [demo.position(t - 1), demo.velocity(t - 1)].concat();
            for j in 0..d {
                let predicted = model.c[j] + (0..2 * d).map(|c| model.a[j][c] * x[c]).sum::<f64>();
                let r = (demo.position(t)[j] - predicted).abs() / model.noise_sd[j].max(1e-12);
                worst = worst.max(r);
            }
        }
        assert!(worst < 8.0, "model {m}: a residual of {worst:.1} sd");
    }
    // Seeded: the same fit again.
    let (again, _) = fit(&demo, &params).unwrap();
    assert_eq!(again.labels, lgs.labels);
    assert_eq!(
        again.bic.iter().map(|b| b.to_bits()).collect::<Vec<_>>(),
        lgs.bic.iter().map(|b| b.to_bits()).collect::<Vec<_>>()
    );
}
