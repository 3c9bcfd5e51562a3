//! A log recorded far faster than its motion needs: the filter steps on block means of
//! consecutive samples, and the run's switches still land on the recording's samples.

mod common;

use funnel::inference::Config;
use funnel::log::{load_demo, Demo, LoadOptions};
use funnel::pipeline::stepper::{RunInputs, Stepper};
use funnel::pipeline::{PriorSpec, RunResult};
use funnel::sim::InspectionOptions;
use std::sync::Arc;

fn demo_at(rate: f64, moves: usize) -> (tempfile::TempDir, Arc<Demo>) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("d.mcap");
    let opts = InspectionOptions {
        moves,
        joint_rate_hz: rate,
        ..Default::default()
    };
    common::write_inspection(&path, &opts);
    let d = Arc::new(load_demo(&path, &LoadOptions::default()).unwrap());
    (dir, d)
}

fn config(settings: &[&str]) -> Config {
    let base = Config {
        particles: 200,
        ..Default::default()
    };
    let items: Vec<String> = settings.iter().map(|s| s.to_string()).collect();
    base.with_overrides(&items).unwrap()
}

fn run(demo: &Arc<Demo>, cfg: &Config) -> RunResult {
    common::explain_with(demo.clone(), &PriorSpec::Baseline, cfg, 3, 5).unwrap()
}

#[test]
fn thinned_samples_are_the_means_of_whole_blocks() {
    let (_dir, demo) = demo_at(400.0, 3);
    let every = 4;
    let thin = demo.decimated(every);
    let d = demo.dof();
    assert_eq!(thin.len(), demo.len() / every);
    for i in [0, 1, thin.len() / 2, thin.len() - 1] {
        let block = i * every..(i + 1) * every;
        let mean = |f: &dyn Fn(usize) -> f64| block.clone().map(f).sum::<f64>() / every as f64;
        assert!((thin.times[i] - mean(&|t| demo.times[t])).abs() < 1e-12);
        for j in 0..d {
            assert!((thin.position(i)[j] - mean(&|t| demo.position(t)[j])).abs() < 1e-12);
            assert!((thin.velocity(i)[j] - mean(&|t| demo.velocity(t)[j])).abs() < 1e-12);
        }
    }
    // A block straddling a switch mixes the two controls: one more sample of reach.
    assert_eq!(
        thin.velocity_half_window,
        demo.velocity_half_window.div_ceil(every) + 1
    );
    let truth = thin.truth.as_ref().unwrap();
    assert_eq!(truth.len(), thin.len());
    let full = demo.truth.as_ref().unwrap();
    assert_eq!(truth[7].segment, full[7 * every].segment);
    // Thinning a longer log keeps the samples a shorter one had.
    let longer = demo.prefix(demo.len() - 3 * every - 1).decimated(every);
    assert_eq!(
        &thin.positions[..longer.positions.len()],
        &longer.positions[..]
    );
}

#[test]
fn a_fast_log_is_filtered_thinned_and_its_switches_land_on_its_own_samples() {
    let (_dir, demo) = demo_at(1000.0, 10);
    let thinned = run(&demo, &config(&[]));
    let every = thinned.derived.filter_every;
    assert!(
        every >= 3,
        "a 1 kHz log of 1-2 s moves is thinned, got {every}"
    );
    assert_eq!(thinned.reports.len(), demo.len(), "a report per sample");
    assert_eq!(thinned.samples, demo.len());
    let full = run(&demo, &config(&["steps_per_time_constant=0"]));
    assert_eq!(full.derived.filter_every, 1);
    let (a, b) = (thinned.score.unwrap(), full.score.unwrap());
    assert_eq!(a.edit_distance, 0);
    assert_eq!(b.edit_distance, 0);
    assert_eq!(a.f1, 1.0, "every switch within 5 samples (5 ms)");
    assert_eq!(thinned.symbols.trace, full.symbols.trace);

    // Segments fitted on the thinned stream too (a long log's way): the switches are
    // placed on the recording's samples, not on block edges.
    let on_stream = run(&demo, &config(&["segments.full_rate_samples=0"]));
    assert_eq!(on_stream.derived.filter_every, every);
    let off_edge = on_stream
        .symbols
        .boundaries
        .iter()
        .filter(|b| *b % every != 0)
        .count();
    assert!(
        off_edge * 2 > on_stream.symbols.boundaries.len(),
        "most switches between block edges: {off_edge} of {}",
        on_stream.symbols.boundaries.len()
    );
    let s = on_stream.score.unwrap();
    assert!(s.f1 >= 0.95, "switches within 5 samples: F1 {}", s.f1);
    assert!(s.edit_distance <= 1, "edit distance {}", s.edit_distance);
}

#[test]
fn a_thinned_run_stepped_and_seeked_is_the_batch_run() {
    let (_dir, demo) = demo_at(800.0, 6);
    let cfg = config(&[]);
    let batch = run(&demo, &cfg);
    let every = batch.derived.filter_every;
    assert!(every >= 2);
    let inputs = RunInputs::new(PriorSpec::Baseline, cfg, 3, 5).unwrap();
    let mut s = Stepper::new(demo.clone(), inputs).unwrap();
    assert_eq!(s.filter_every(), every);
    // A step of one sample is one step of the filter: `every` samples.
    assert_eq!(s.step(1), every);
    assert_eq!(s.t(), every);
    s.seek(1001);
    assert_eq!(s.t(), 1001 / every * every);
    let snap = s.snapshot();
    assert_eq!(snap.len, demo.len());
    assert_eq!(
        snap.rows.from + snap.rows.n_eff.len(),
        s.t(),
        "a row per sample"
    );
    while s.step(997) > 0 {}
    assert!(s.is_done());
    assert_eq!(s.t(), demo.len());
    let r = s.result().unwrap();
    assert_eq!(r.reports, batch.reports);
    assert_eq!(r.symbols.boundaries, batch.symbols.boundaries);
    assert_eq!(r.score, batch.score);
    let so_far = s.so_far().unwrap();
    assert!(so_far.is_final);
    assert_eq!(so_far.symbols.boundaries, batch.symbols.boundaries);
}

#[test]
fn a_slow_short_log_is_not_thinned_however_slow_its_gains() {
    // A log of small, slow moves (a LeRobot episode at 30 fps) derives gains whose time
    // constant alone would allow steps of a third of a second.
    let scales = funnel::inference::DerivedScales {
        control_noise: vec![0.01],
        control_noise_derived: true,
        goal_jitter: vec![1e-3],
        gain_scale: 0.02,
        gain_range: (0.005, 0.08),
        gain_jitter: 2e-4,
        horizon: 60,
        sample_interval: 1.0 / 30.0,
        filter_every: 1,
    };
    let cfg = Config::default();
    assert_eq!(
        scales.thinning(&cfg, 900),
        1,
        "steps stay within the switch rule's windows"
    );
    // At 500 Hz the same gains allow blocks of up to 50 ms: 25 samples.
    let fast = funnel::inference::DerivedScales {
        sample_interval: 0.002,
        ..scales
    };
    assert_eq!(fast.thinning(&cfg, 100_000), 25);
}
