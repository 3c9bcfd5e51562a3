mod common;

use funnel::inference::{BaselinePrior, Config, Filter};
use funnel::log::{load_demo, LoadOptions};
use funnel::sim::InspectionOptions;
use funnel::symbols::{elbow, find_dips, peaks_between};
use std::sync::Arc;

fn small_demo(moves: usize) -> Arc<funnel::log::Demo> {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("demo.mcap");
    let opts = InspectionOptions {
        moves,
        image_every: 50,
        ..Default::default()
    };
    common::simulate_to(&path, &opts);
    Arc::new(
        load_demo(
            &path,
            &LoadOptions {
                skip_images: true,
                ..Default::default()
            },
        )
        .unwrap(),
    )
}

fn filter(demo: &Arc<funnel::log::Demo>, n: usize, seed: u64) -> Filter {
    let cfg = Config {
        particles: n,
        checkpoint_every: 37,
        ..Default::default()
    }
    .check()
    .unwrap();
    let horizon = funnel::inference::DerivedScales::derive(demo, &cfg)
        .unwrap()
        .horizon;
    Filter::new(
        demo.clone(),
        Box::new(BaselinePrior { horizon }),
        &cfg,
        seed,
    )
    .unwrap()
}

#[test]
fn same_seed_same_reports_and_different_seed_different_reports() {
    let demo = small_demo(4);
    let mut a = filter(&demo, 64, 11);
    let mut b = filter(&demo, 64, 11);
    let mut c = filter(&demo, 64, 12);
    a.run(|_, _| {});
    b.run(|_, _| {});
    c.run(|_, _| {});
    assert_eq!(a.reports(), b.reports());
    assert_ne!(a.reports(), c.reports());
    // Each particle switches with probability p = 0.05 at each step.
    let switched: usize = a.reports().iter().map(|r| r.switched).sum();
    let rate = switched as f64 / (64 * a.reports().len()) as f64;
    assert!((rate - 0.05).abs() < 0.006, "switch rate {rate}");
    assert_eq!(a.reports().len(), demo.len());
    for r in a.reports() {
        assert!(
            r.n_eff >= 1.0 - 1e-9 && r.n_eff <= 64.0 + 1e-9,
            "{}",
            r.n_eff
        );
        assert!(r.log_likelihood.is_finite());
        assert!(r.map.gain > 0.0);
        assert!(r.switched <= 64);
    }
}

#[test]
fn vector_and_portable_code_give_identical_reports() {
    let demo = small_demo(4);
    let mut a = filter(&demo, 101, 3);
    let mut b = filter(&demo, 101, 3);
    b.set_simd(false);
    a.run(|_, _| {});
    b.run(|_, _| {});
    assert_eq!(a.reports(), b.reports());
}

/// Large particle sets are split in blocks over threads: the reports must not depend on
/// how many threads there are, nor on the vector code, and seeking back replays them.
#[test]
fn reports_are_the_same_on_one_thread_and_on_several() {
    let demo = small_demo(3);
    let run = |threads: usize, simd: bool| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut f = filter(&demo, 5000, 9);
            f.set_simd(simd);
            f.run(|_, _| {});
            // Replay from the start on this pool too.
            f.seek(40);
            assert_eq!(f.step().unwrap().t, 40);
            f.reports().to_vec()
        })
    };
    let one = run(1, true);
    assert_eq!(one.len(), 41);
    assert_eq!(one, run(2, true), "one thread against two");
    assert_eq!(
        one,
        run(3, false),
        "one thread against three, portable code"
    );
    let mut whole = filter(&demo, 5000, 9);
    whole.run(|_, _| {});
    assert_eq!(&whole.reports()[..41], &one[..]);
    // And the block structure still gives a sensible filter.
    assert!(whole
        .reports()
        .iter()
        .all(|r| r.n_eff > 1.0 && r.n_eff <= 5000.0));
}

#[test]
fn seeking_back_replays_bit_identically() {
    let demo = small_demo(3);
    let mut f = filter(&demo, 32, 5);
    f.run(|_, _| {});
    let full = f.reports().to_vec();
    assert!(demo.len() > 171);
    for &t in &[150usize, 37, 0, 74, 170] {
        f.seek(t);
        assert_eq!(f.t(), t);
        assert_eq!(f.reports(), &full[..t]);
        let r = f.step().unwrap().clone();
        assert_eq!(r, full[t], "step {t} after seeking");
    }
    f.seek(demo.len());
    assert_eq!(f.reports(), &full[..]);
    assert!(f.step().is_none());
}

#[test]
fn derived_scales_recover_the_simulators_noise() {
    let demo = small_demo(10);
    let cfg = Config {
        control_noise_scale: 1.0,
        ..Default::default()
    };
    let s = funnel::inference::DerivedScales::derive(&demo, &cfg).unwrap();
    // Measured velocity noise is 0.02 rad/s plus 0.01 of actuation noise: sd ~0.022.
    for r in &s.control_noise {
        assert!(*r > 0.015 && *r < 0.03, "{r}");
    }
    assert_eq!(s.horizon, 200, "2 s at 100 Hz");
    assert!((s.sample_interval - 0.01).abs() < 1e-9);
}

#[test]
fn the_pipeline_finds_switches_on_the_simulated_task() {
    let demo = small_demo(12);
    let cfg = Config {
        particles: 200,
        ..Default::default()
    };
    let res = common::explain(demo.clone(), "baseline", &cfg, 0, 5).unwrap();
    let score = res.score.unwrap();
    assert_eq!(score.true_boundaries, 11);
    // Switches show as N_eff dips: most found boundaries are real ones.
    assert!(score.precision >= 0.8, "{score:?}");
    assert!(!res.symbols.trace.is_empty());
    assert_eq!(funnel::program::expand(&res.program), res.symbols.trace);
    let e = common::explain(demo.clone(), "nonsense", &cfg, 0, 5)
        .unwrap_err()
        .to_string();
    assert!(e.contains("nonsense") && e.contains("baseline"), "{e}");
}

#[test]
fn bad_config_values_are_rejected_with_their_name() {
    for (toml, field) in [
        ("particles = 1", "particles"),
        ("switch_probability = 1.5", "switch_probability"),
        ("horizon_seconds = -1.0", "horizon_seconds"),
        ("[peaks]\ndip_fraction = 2.0", "dip_fraction"),
        ("not_a_field = 3", "not_a_field"),
        ("particles = \"many\"", "particles"),
    ] {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.toml");
        std::fs::write(&p, toml).unwrap();
        // A file that does not parse is an error naming the file; values out of range
        // are found by the one check of a run's settings, naming the setting.
        let e = match Config::from_toml_file(&p) {
            Err(e) => {
                let e = format!("{e:#}");
                assert!(e.contains("c.toml"), "{toml}: {e}");
                e
            }
            Ok(cfg) => cfg.check().unwrap_err().to_string(),
        };
        assert!(e.contains(field), "{toml}: {e}");
    }
    let demo = small_demo(2);
    let cfg = Config {
        control_noise: vec![0.1; 3],
        ..Default::default()
    };
    let e = funnel::inference::DerivedScales::derive(&demo, &cfg)
        .unwrap_err()
        .to_string();
    assert!(e.contains("control_noise") && e.contains("8 joints"), "{e}");
}

#[test]
fn dips_mark_switches_and_one_peak_sits_between_each_pair() {
    //        0    1    2    3    4    5    6    7    8    9   10   11   12
    let x = [
        50.0, 9.0, 2.0, 30.0, 45.0, 40.0, 8.0, 6.0, 7.0, 44.0, 48.0, 3.0, 20.0,
    ];
    let dips = find_dips(&x, 10.0, 2);
    assert_eq!(dips, vec![2, 7, 11]);
    assert_eq!(peaks_between(&x, &x, &dips, 1, 0.0), vec![0, 4, 10, 12]);
    assert_eq!(
        peaks_between(&x, &x, &dips, 2, 0.0),
        vec![0, 4, 10],
        "short intervals are skipped"
    );
    // Prominence over the higher bounding dip: sample 12 stands 17 above dip 11, sample 4
    // stands 39 above the higher of dips 2 and 7 (values 2 and 6), sample 10 stands 42.
    assert_eq!(peaks_between(&x, &x, &dips, 1, 20.0), vec![0, 4, 10]);
    assert_eq!(peaks_between(&x, &x, &dips, 1, 40.0), vec![0, 10]);
    // Dips closer than the separation merge into the lower one.
    assert_eq!(find_dips(&x, 10.0, 6), vec![2, 11]);
    assert_eq!(find_dips(&x, 1.0, 1), Vec::<usize>::new());
}

#[test]
fn the_elbow_finds_the_bend() {
    assert_eq!(elbow(&[100.0, 60.0, 25.0, 3.0, 2.5, 2.0, 1.8]), 4);
    assert_eq!(
        elbow(&[10.0, 9.0, 8.0, 7.0, 6.0]),
        1,
        "a straight line has no elbow"
    );
    assert_eq!(elbow(&[5.0]), 1);
}

#[test]
fn set_overrides_any_setting_and_rejects_unknown_ones() {
    let cfg = Config::default()
        .with_overrides(&[
            "switch_probability=0.2".into(),
            "peaks.dip_fraction=0.3".into(),
            "clustering.k=5".into(),
            "resampling=multinomial".into(),
        ])
        .unwrap();
    assert_eq!(cfg.switch_probability, 0.2);
    assert_eq!(cfg.peaks.dip_fraction, 0.3);
    assert_eq!(cfg.clustering.k, Some(5));
    assert_eq!(cfg.resampling, funnel::inference::Resampling::Multinomial);
    for (bad, needle) in [
        ("nonsense=1", "nonsense"),
        ("peaks.bogus=1", "peaks.bogus"),
        ("switch_probability=2.0", "switch_probability"),
        ("particles", "KEY=VALUE"),
        ("particles=lots", "particles"),
    ] {
        let e = match Config::default().with_overrides(&[bad.into()]) {
            Err(e) => format!("{e:#}"),
            Ok(cfg) => cfg.check().unwrap_err().to_string(),
        };
        assert!(e.contains(needle), "{bad}: {e}");
    }
}

#[test]
fn fewest_repeats_picks_the_smallest_k_that_keeps_neighbours_apart() {
    use funnel::symbols::fewest_repeats;
    assert_eq!(fewest_repeats(&[64, 40, 19, 8, 0, 0, 0], 0.0), 5);
    assert_eq!(fewest_repeats(&[64, 40, 19, 3, 1, 0, 1], 3.0), 4);
    assert_eq!(fewest_repeats(&[], 1.0), 1);
}

/// The figure: the bundled demo with the default configuration gives the
/// paper's program and boundary F1 >= 0.95.
#[test]
fn the_bundled_demo_gives_the_papers_program_with_defaults() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/inspection.mcap");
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
    let res = common::explain(demo, "baseline", &Config::default(), 0, 5).unwrap();
    let score = res.score.unwrap();
    assert!(score.f1 >= 0.95, "{score:?}");
    assert_eq!(res.symbols.clustering.k, 5);
    assert!(score.program_matches, "{:?}", res.program);
    use funnel::program::Node;
    let Node::Loop { count: 6, body } = &res.program[0] else {
        panic!("{:?}", res.program)
    };
    assert!(matches!(body[0], Node::Palindrome { ref list } if list.len() == 5));
}
