//! The stepping engine: stepped, seeked and finished, it gives the batch run's result bit
//! for bit; symbols so far follow the stated rule; the program cursor names the symbol in
//! force; the particle view is the weighted cloud; a run can be cancelled.

mod common;

use funnel::inference::Config;
use funnel::log::{load_demo, LoadOptions};
use funnel::pipeline::stepper::{RunInputs, Stepper};
use funnel::pipeline::PriorSpec;
use funnel::sim::InspectionOptions;
use std::sync::Arc;

fn demo(moves: usize) -> (tempfile::TempDir, Arc<funnel::log::Demo>) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("d.mcap");
    let opts = InspectionOptions {
        moves,
        ..Default::default()
    };
    common::write_inspection(&path, &opts);
    let d = Arc::new(load_demo(&path, &LoadOptions::default()).unwrap());
    (dir, d)
}

fn inputs(particles: usize, seed: u64) -> RunInputs {
    let config = Config {
        particles,
        ..Default::default()
    };
    RunInputs::new(PriorSpec::Baseline, config, seed, 5).unwrap()
}

#[test]
fn stepping_and_seeking_give_the_batch_result() {
    let (_dir, demo) = demo(8);
    let batch = common::explain_with(
        demo.clone(),
        &PriorSpec::Baseline,
        &inputs(150, 4).config,
        4,
        5,
    )
    .unwrap();
    let mut s = Stepper::new(demo.clone(), inputs(150, 4)).unwrap();
    s.step(333);
    s.seek(100);
    s.step(1);
    s.seek(demo.len() - 7);
    s.seek(17);
    while s.step(97) > 0 {}
    assert!(s.is_done());
    let so_far = s.so_far().unwrap().clone();
    assert!(so_far.is_final);
    assert_eq!(so_far.symbols.trace, batch.symbols.trace);
    assert_eq!(so_far.program, batch.program);
    assert_eq!(so_far.score, batch.score);
    let r = s.result().unwrap();
    assert_eq!(r.reports, batch.reports, "every step's report, bit for bit");
    assert_eq!(r.symbols.boundaries, batch.symbols.boundaries);
    // The final result stays in view when going back, with the cursor moving through it.
    s.seek(10);
    assert!(s.so_far().unwrap().is_final);
}

#[test]
fn symbols_so_far_are_read_only_before_the_last_confirmed_dip() {
    let (_dir, demo) = demo(10);
    let cfg = inputs(150, 1).config;
    let dt = demo.sample_interval();
    let settle = ((cfg.peaks.min_separation_seconds / dt).round() as usize).max(1)
        + ((cfg.peaks.smoothing_seconds / dt).round() as usize).max(1);
    let mut s = Stepper::new(demo.clone(), inputs(150, 1)).unwrap();
    let mut readings = 0;
    let mut last_upto = 0;
    let mut grew = 0;
    while !s.is_done() {
        s.step(25);
        if s.is_done() {
            break;
        }
        if let Some(f) = s.so_far() {
            assert!(!f.is_final);
            assert!(
                f.upto + settle < s.t(),
                "upto {} settle {settle} t {}",
                f.upto,
                s.t()
            );
            if f.upto != last_upto {
                readings += 1;
                if f.symbols.trace.len() >= 2 {
                    grew += 1;
                }
                last_upto = f.upto;
            }
            // Earlier trace symbols start before the frontier.
            assert!(f.symbols.boundaries.iter().all(|&b| b < f.upto));
        }
    }
    assert!(
        readings >= 5,
        "the program formed as steps arrived ({readings} readings)"
    );
    assert!(grew >= 3);
}

#[test]
fn the_cursor_names_the_symbol_in_force_and_particles_are_the_weighted_cloud() {
    let (_dir, demo) = demo(6);
    let mut s = Stepper::new(demo.clone(), inputs(120, 2)).unwrap();
    s.seek(demo.len());
    let f = s.so_far().unwrap().clone();
    for t in (0..demo.len()).step_by(37) {
        let p = f.position_at(t).unwrap();
        let c = funnel::program::cursor(&f.program, p).unwrap();
        assert_eq!(c.symbol, f.symbols.trace[p], "step {t}");
        assert!(p == 0 || f.symbols.boundaries[p - 1] <= t);
    }
    s.seek(300);
    let snap = s.snapshot();
    assert_eq!(
        (
            snap.t,
            snap.rows.from,
            snap.rows.n_eff.len(),
            snap.rows.map_goal.len()
        ),
        (300, 0, 300, 300 * demo.dof())
    );
    let p = s.particles().unwrap();
    let sum: f64 = (0..p.n).map(|k| p.weight(k)).sum();
    assert!((sum - 1.0).abs() < 1e-9);
    // N_eff of the step is that of the cloud in view.
    let n_eff = 1.0 / (0..p.n).map(|k| p.weight(k).powi(2)).sum::<f64>();
    assert!(
        (n_eff - snap.rows.n_eff[299]).abs() < 1e-6 * n_eff,
        "{n_eff} vs {}",
        snap.rows.n_eff[299]
    );
    // Goals the camera sees are drawn on the frame (the workbench's overlay).
    let (mut overlays, problem) =
        funnel::tui::view::Overlays::new(demo.clone(), &PriorSpec::Baseline, None);
    assert!(problem.is_empty());
    let overlay = overlays.of(&snap);
    assert!(overlay.frame.is_some());
    assert!(!overlay.projected.is_empty());
    // Later snapshots bring only the rows the viewer has not had; a seek back restarts
    // them there, and the history kept from the rows is the filter's whole history.
    let mut history = funnel::pipeline::stepper::History::default();
    history.apply(&snap.rows, demo.dof());
    s.step(40);
    let more = s.snapshot();
    assert_eq!((more.rows.from, more.rows.n_eff.len()), (300, 40));
    history.apply(&more.rows, demo.dof());
    s.seek(120);
    let back = s.snapshot();
    assert_eq!((back.rows.from, back.rows.n_eff.len()), (120, 0));
    history.apply(&back.rows, demo.dof());
    s.step(500);
    history.apply(&s.snapshot().rows, demo.dof());
    let all: Vec<f64> = s.reports().iter().map(|r| r.n_eff).collect();
    assert_eq!(history.n_eff, all);
    assert_eq!(history.map_goal.len(), all.len() * demo.dof());
}

#[test]
fn a_run_can_be_paused_and_cancelled_from_another_thread() {
    let (_dir, demo) = demo(8);
    let mut s = Stepper::new(demo.clone(), inputs(2000, 0)).unwrap();
    let control = s.pause_cancel();
    control.pause(true);
    assert_eq!(s.step(10), 0, "paused: no steps");
    control.pause(false);
    assert_eq!(s.step(10), 10);
    // finish() waits while paused; a cancel from another thread ends it.
    control.pause(true);
    let c = control.clone();
    let h = std::thread::spawn(move || {
        std::thread::sleep(std::time::Duration::from_millis(30));
        c.cancel();
    });
    let err = s.finish().unwrap_err();
    h.join().unwrap();
    assert!(format!("{err}").contains("cancelled"), "{err}");
}

#[test]
fn a_long_logs_symbols_so_far_are_read_on_another_thread_and_are_the_same_reading() {
    // 60 moves at 1 kHz: prefixes expected to take over 20 ms are read off the stepping
    // thread.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("long.mcap");
    let opts = InspectionOptions {
        moves: 60,
        joint_rate_hz: 1000.0,
        images: false,
        ..Default::default()
    };
    common::write_inspection(&path, &opts);
    let demo = Arc::new(
        load_demo(
            &path,
            &LoadOptions {
                skip_images: true,
                ..Default::default()
            },
        )
        .unwrap(),
    );
    assert!(demo.len() > 40_000, "{} samples", demo.len());
    // Filtered on every sample, so the reading can be checked against the segments of
    // the prefix itself (tests/thinning.rs steps a thinned run).
    let config = Config {
        particles: 60,
        steps_per_time_constant: 0.0,
        ..Default::default()
    };
    let inputs = RunInputs::new(PriorSpec::Baseline, config, 3, 5).unwrap();
    let mut s = Stepper::new(demo.clone(), inputs).unwrap();
    let mut background = 0;
    while !s.is_done() {
        s.step(500);
        if !s.is_reading() {
            continue;
        }
        background += 1;
        // The reading lands without further steps; it is the one the batch rule makes.
        while s.is_reading() {
            std::thread::sleep(std::time::Duration::from_millis(5));
            s.refresh_symbols();
        }
        let f = s.so_far().expect("a reading").clone();
        assert!(f.upto > 0 && f.upto <= s.t());
        let again = funnel::symbols::extract(
            &s.reports()[..f.upto],
            &demo.prefix(f.upto),
            &s.prepared().scales,
            &s.inputs().config,
            3,
        )
        .unwrap();
        assert_eq!(f.symbols.trace, again.trace);
        assert_eq!(f.symbols.boundaries, again.boundaries);
        if background >= 2 {
            break;
        }
    }
    assert!(
        background >= 1,
        "no reading was made off the stepping thread"
    );
}

#[test]
fn a_batch_run_tells_the_filters_steps_then_the_symbols_share_done() {
    use funnel::pipeline::Progress;
    let (_dir, demo) = demo(8);
    let mut told = Vec::new();
    let res = Stepper::new(demo.clone(), inputs(150, 4))
        .unwrap()
        .finish_with_progress(|p| told.push(p))
        .unwrap();
    let first_symbols = told
        .iter()
        .position(|p| matches!(p, Progress::Symbols { .. }))
        .expect("the symbols stage tells its progress");
    assert!(first_symbols > 0, "the filter tells first");
    assert!(told[..first_symbols]
        .iter()
        .all(|p| matches!(p, Progress::Filter { .. })));
    assert_eq!(
        told[first_symbols - 1],
        Progress::Filter {
            done: demo.len(),
            total: demo.len()
        },
        "the filter's last report is its end"
    );
    let shares: Vec<f64> = told[first_symbols..]
        .iter()
        .map(|p| match p {
            Progress::Symbols { share } => *share,
            other => panic!("a filter report after the symbols began: {other:?}"),
        })
        .collect();
    assert!(
        shares.len() >= 4,
        "the reading tells more than its end: {shares:?}"
    );
    assert!(
        shares.windows(2).all(|w| w[0] <= w[1]),
        "shares only grow: {shares:?}"
    );
    assert_eq!(shares.last(), Some(&1.0));
    assert!(shares[0] < 0.5, "the first share comes early: {shares:?}");
    // Telling changes nothing.
    let quiet = Stepper::new(demo.clone(), inputs(150, 4))
        .unwrap()
        .finish()
        .unwrap();
    assert_eq!(res.symbols.trace, quiet.symbols.trace);
    assert_eq!(res.symbols.boundaries, quiet.symbols.boundaries);
}

#[test]
fn stepping_to_the_end_tells_how_far_the_final_reading_is() {
    let (_dir, demo) = demo(8);
    let told = Arc::new(std::sync::Mutex::new(Vec::new()));
    let mut s = Stepper::new(demo.clone(), inputs(150, 4)).unwrap();
    let sink = told.clone();
    s.tell_final_reading(Arc::new(move |share| sink.lock().unwrap().push(share)));
    s.step(demo.len() / 2);
    assert!(
        told.lock().unwrap().is_empty(),
        "readings before the end are not the final one"
    );
    while s.step(500) > 0 {}
    assert!(s.so_far().unwrap().is_final);
    let shares = told.lock().unwrap().clone();
    assert!(shares.len() >= 2, "{shares:?}");
    assert!(shares.windows(2).all(|w| w[0] <= w[1]), "{shares:?}");
    assert_eq!(shares.last(), Some(&1.0));
}
