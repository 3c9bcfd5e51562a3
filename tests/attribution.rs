//! The attribution prior: training, saliency, its sidecar, Algorithm 2 and its errors.

mod common;

use funnel::attribution::{self as attr, Model, TrainConfig};
use funnel::inference::{Attribution, AttributionPrior, Config, DerivedScales, Filter, GoalPrior};
use funnel::log::{load_demo, LoadOptions};
use funnel::sim::InspectionOptions;
use rand::SeedableRng;
use std::sync::Arc;

fn small_log(dir: &std::path::Path, images: bool) -> std::path::PathBuf {
    let path = dir.join(if images { "cam.mcap" } else { "nocam.mcap" });
    let opts = InspectionOptions {
        moves: 3,
        image_every: 10,
        images,
        ..Default::default()
    };
    common::simulate_to(&path, &opts);
    path
}

#[test]
fn training_is_repeatable_and_a_saved_model_gives_the_same_saliency() {
    let dir = tempfile::tempdir().unwrap();
    let demo = load_demo(&small_log(dir.path(), true), &LoadOptions::default()).unwrap();
    let pairs = attr::training_pairs(&demo, false).unwrap();
    assert_eq!(pairs.len(), demo.images.len());
    assert_eq!(pairs[0].0.len(), 3 * attr::INPUT_SIZE * attr::INPUT_SIZE);
    let cfg = TrainConfig {
        epochs: 2,
        ..Default::default()
    };
    let train = || {
        attr::train(
            &pairs,
            demo.joint_names.clone(),
            vec![("cam.mcap".into(), "0".into())],
            &cfg,
            |_, _, _| {},
        )
        .unwrap()
    };
    let (a, ra) = train();
    let (b, _) = train();
    assert_eq!(ra.epoch_losses.len(), 2);
    assert!(ra.epoch_losses.iter().all(|l| l.is_finite()));
    let (img, th) = (&pairs[5].0, &pairs[5].1);
    let sa = a.saliency(img, th).unwrap();
    assert_eq!(sa, b.saliency(img, th).unwrap(), "same seed, same model");
    assert_eq!(sa.len(), attr::INPUT_SIZE * attr::INPUT_SIZE);
    assert!((sa.iter().sum::<f32>() - 1.0).abs() < 1e-3 && sa.iter().all(|v| *v >= 0.0));
    assert!(
        sa.iter().filter(|v| **v > 0.0).count() > 100,
        "the saliency is alive"
    );
    let path = dir.path().join("m");
    a.save(&path).unwrap();
    let back = Model::load(&path).unwrap();
    assert_eq!(back.meta, a.meta);
    assert_eq!(back.saliency(img, th).unwrap(), sa);
    // Saliency of every frame, through the sidecar and back.
    let maps = back
        .saliency_of(&demo, &attr::SaliencyParams::default(), |_, _| {})
        .unwrap();
    let side = dir.path().join("sal.mcap");
    attr::write_saliency(&side, &maps, "cam").unwrap();
    let read = attr::read_saliency(&side, attr::SALIENCY_TOPIC).unwrap();
    assert_eq!(read.maps, maps.maps);
    let e = format!("{:#}", attr::read_saliency(&side, "/other").unwrap_err());
    assert!(
        e.contains("/other") && e.contains(attr::SALIENCY_TOPIC),
        "{e}"
    );
    // A bad model file is an error that names it.
    std::fs::write(path.with_extension("json"), "{}").unwrap();
    let e = format!("{:#}", Model::load(&path).err().unwrap());
    assert!(e.contains("m.json"), "{e}");
}

#[test]
fn algorithm_2_draws_goals_where_the_network_looks() {
    let dir = tempfile::tempdir().unwrap();
    let demo = Arc::new(load_demo(&small_log(dir.path(), true), &LoadOptions::default()).unwrap());
    let n = demo.len();
    // One frame whose only salient state is 40.
    let mut weights = vec![0.0f32; n];
    weights[40] = 1.0;
    let a = Attribution {
        frame_sample: vec![0],
        window_start: vec![0],
        weights: vec![weights],
    };
    let mut prior = AttributionPrior {
        horizon: 50,
        candidates: 400,
        attribution: Arc::new(a),
    };
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(1);
    let d = demo.dof();
    let mut goals = vec![0.0; 30 * d];
    prior.sample(&demo, 0, &mut rng, &mut goals);
    for g in goals.chunks(d) {
        assert_eq!(g, demo.position(40));
    }
    // Nothing salient among the candidates: the baseline's draw, from the next M states.
    prior.sample(&demo, 100, &mut rng, &mut goals);
    for g in goals.chunks(d) {
        assert!((100..=150).any(|s| demo.position(s) == g));
    }
}

#[test]
fn attribution_runs_replay_exactly_and_need_images() {
    let dir = tempfile::tempdir().unwrap();
    let demo = Arc::new(load_demo(&small_log(dir.path(), true), &LoadOptions::default()).unwrap());
    let cfg = Config {
        particles: 40,
        checkpoint_every: 30,
        ..Default::default()
    }
    .check()
    .unwrap();
    let scales = DerivedScales::derive(&demo, &cfg).unwrap();
    let spec = funnel::pipeline::PriorSpec::parse("attribution").unwrap();
    let make = || funnel::pipeline::make_prior_for(&spec, &demo, &scales, &cfg).unwrap();
    let mut f = Filter::with_scales(demo.clone(), make(), &cfg, scales.clone(), 3);
    f.run(|_, _| {});
    let all = f.reports().to_vec();
    f.seek(47);
    f.run(|_, _| {});
    assert_eq!(
        f.reports(),
        &all[..],
        "seek replays the attribution prior bit-identically"
    );
    let res = common::explain(demo.clone(), "attribution", &cfg, 3, 5).unwrap();
    assert_eq!(res.prior, "attribution");
    // Weights from a sidecar equal those the network makes on the fly.
    let model = Model::load(&attr::bundled_model_path()).unwrap();
    let maps = model
        .saliency_of(&demo, &attr::SaliencyParams::default(), |_, _| {})
        .unwrap();
    let side = dir.path().join("side.mcap");
    attr::write_saliency(&side, &maps, "cam").unwrap();
    let spec_file = funnel::pipeline::PriorSpec::Attribution {
        saliency: Some(side),
        saliency_topic: attr::SALIENCY_TOPIC.into(),
        model: None,
        maps: Default::default(),
    };
    let mut g = Filter::with_scales(
        demo.clone(),
        funnel::pipeline::make_prior_for(&spec_file, &demo, &scales, &cfg).unwrap(),
        &cfg,
        scales.clone(),
        3,
    );
    g.run(|_, _| {});
    assert_eq!(g.reports(), &all[..]);
    // The workbench shows the saliency the prior used: the sidecar's own maps, not the
    // model's (here the sidecar's maps are made odd so that the two differ).
    let mut odd = maps.clone();
    for (_, m) in &mut odd.maps {
        m.iter_mut().for_each(|v| *v = 0.5 - *v);
    }
    let odd_side = dir.path().join("odd.mcap");
    attr::write_saliency(&odd_side, &odd, "cam").unwrap();
    let spec_odd = funnel::pipeline::PriorSpec::Attribution {
        saliency: Some(odd_side),
        saliency_topic: attr::SALIENCY_TOPIC.into(),
        model: None,
        maps: Default::default(),
    };
    let inputs = funnel::pipeline::RunInputs::new(spec_odd.clone(), cfg.config().clone(), 3, 5);
    let mut stepper =
        funnel::pipeline::stepper::Stepper::new(demo.clone(), inputs.unwrap()).unwrap();
    stepper.seek(demo.len() / 2);
    let snap = stepper.snapshot();
    let (mut overlays, problem) = funnel::tui::view::Overlays::new(demo.clone(), &spec_odd, None);
    assert!(problem.is_empty(), "{problem:?}");
    let shown = overlays.of(&snap).saliency.expect("a saliency map in view");
    let frame_time = demo.times[snap.t - 1];
    let k = demo.images.index_at(frame_time).unwrap();
    let stamp = demo.images.frame(k).unwrap().stamp_ns;
    let want = &odd.maps.iter().rfind(|(s, _)| *s <= stamp).unwrap().1;
    assert_eq!(shown.as_slice(), want.as_slice());
    let direct = attr::attribution_for(&demo, &maps, scales.horizon).unwrap();
    assert_eq!(direct.frame_sample.len(), demo.images.len());
    assert!(res.score.unwrap().f1 > 0.9);
    let no_cam =
        Arc::new(load_demo(&small_log(dir.path(), false), &LoadOptions::default()).unwrap());
    let e = format!(
        "{:#}",
        common::explain(no_cam, "attribution", &cfg, 0, 5).unwrap_err()
    );
    assert!(
        e.contains("has none")
            && e.contains("the baseline prior needs no images")
            && !e.contains("--"),
        "{e}"
    );
}

/// Frames go through the network on every core; each frame's map is the one it gets
/// alone, and a second run reads the maps from the cache instead of the network,
/// with the same record.
#[test]
fn saliency_on_every_core_matches_one_frame_at_a_time_and_the_cache_gives_the_same_run() {
    let dir = tempfile::tempdir().unwrap();
    let log = small_log(dir.path(), true);
    let demo = Arc::new(load_demo(&log, &LoadOptions::default()).unwrap());
    assert!(demo.images.len() > 10, "{}", demo.images.len());
    let model = Model::load(&attr::bundled_model_path()).unwrap();
    let maps = model
        .saliency_of(&demo, &attr::SaliencyParams::default(), |_, _| {})
        .unwrap();
    assert_eq!(maps.maps.len(), demo.images.len());
    for i in [0, 1, 9, demo.images.len() - 1] {
        let f = demo.images.frame(i).unwrap();
        let alone = model
            .frame_saliency(&demo, &f, &Default::default())
            .unwrap();
        let batched = &maps.maps[i].1;
        assert!(
            &alone == batched,
            "frame {i}: the map made on a thread differs"
        );
        assert_eq!(maps.maps[i].0, f.stamp_ns);
    }

    let cache = attr::cache::SaliencyCache::new(dir.path().join("cache"));
    let inputs = || {
        funnel::pipeline::RunInputs::new(
            funnel::pipeline::PriorSpec::parse("attribution").unwrap(),
            Config {
                particles: 40,
                ..Default::default()
            },
            3,
            5,
        )
        .unwrap()
        .with_saliency_cache(Some(cache.clone()))
    };
    let job = funnel::pipeline::Job::load(&log, &LoadOptions::default(), inputs()).unwrap();
    let first = job.prepare(&|_, _| {}).unwrap();
    let stored = match &first.saliency_cache {
        Some(attr::cache::CacheUse::Stored(p)) => p.clone(),
        other => panic!("expected the maps stored, got {other:?}"),
    };
    assert_eq!(
        attr::read_saliency(&stored, attr::SALIENCY_TOPIC)
            .unwrap()
            .maps,
        maps.maps
    );
    let second = job.prepare(&|_, _| {}).unwrap();
    assert_eq!(
        second.saliency_cache,
        Some(attr::cache::CacheUse::Hit(stored.clone()))
    );
    let a = job.explain_prepared(&first, |_| {}).unwrap();
    let b = job.explain_prepared(&second, |_| {}).unwrap();
    assert_eq!(a.steps, b.steps);
    assert_eq!(a.trace, b.trace);
    // A damaged cache file is made again, not trusted.
    std::fs::write(&stored, b"not an mcap").unwrap();
    let third = job.prepare(&|_, _| {}).unwrap();
    assert_eq!(
        third.saliency_cache,
        Some(attr::cache::CacheUse::Stored(stored.clone()))
    );
    assert_eq!(job.explain_prepared(&third, |_| {}).unwrap().steps, a.steps);
}

#[test]
fn saliency_budgets_split_each_map_between_objects_arm_and_the_rest() {
    let demo = load_demo(
        &std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/inspection.mcap"),
        &LoadOptions {
            skip_images: true,
            ..Default::default()
        },
    )
    .unwrap();
    let (w, h) = (64, 64);
    let at = |t: usize| demo.start_ns + (demo.times[t] * 1e9).round() as u64;
    // A uniform map puts on each part its share of the image.
    let uniform = attr::SaliencyMaps {
        width: w,
        height: h,
        maps: vec![
            (at(0), vec![1.0; w * h]),
            (at(demo.len() / 2), vec![1.0; w * h]),
        ],
    };
    let budgets = attr::saliency_budgets(&demo, &uniform).expect("the fixture has a scene");
    assert_eq!(budgets.len(), 2);
    for b in &budgets {
        assert!((b.objects + b.arm + b.rest - 1.0).abs() < 1e-9, "{b:?}");
        assert!((b.objects - b.objects_area).abs() < 0.01, "{b:?}");
        assert!((b.arm - b.arm_area).abs() < 1e-9, "{b:?}");
        assert!(b.arm_area > 0.01 && b.objects_area > 0.001, "{b:?}");
    }
    // All of a map on one pixel of the arm: all of it on the arm.
    let q = demo.position(0);
    let cam = demo.camera.as_ref().unwrap();
    let tip = demo
        .robot
        .chain
        .link_poses(q)
        .last()
        .unwrap()
        .1
        .translation
        .vector;
    let (u, v) = cam.project(&tip).pixel().expect("the tool is in view");
    let mut spot = vec![0.0f32; w * h];
    let (x, y) = (
        (u * w as f64 / cam.width as f64) as usize,
        (v * h as f64 / cam.height as f64) as usize,
    );
    spot[y * w + x] = 1.0;
    let one = attr::SaliencyMaps {
        width: w,
        height: h,
        maps: vec![(at(0), spot)],
    };
    let b = attr::saliency_budgets(&demo, &one).unwrap()[0];
    assert_eq!((b.arm, b.objects), (1.0, 0.0), "{b:?}");
}

/// On a scene the bundled network never saw (objects moved), the robust map puts most
/// of each frame's mass on the objects and none on the arm; the paper's gradient times
/// input spreads it over the arm and the table.
#[test]
fn robust_saliency_lands_on_the_objects_of_a_scene_the_network_never_saw() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("moved.mcap");
    let opts = InspectionOptions {
        seed: 4242,
        moves: 6,
        image_every: 12,
        randomize_objects: 0.08,
        ..Default::default()
    };
    common::simulate_to(&path, &opts);
    let demo = load_demo(&path, &LoadOptions::default()).unwrap();
    let model = Model::load(&attr::bundled_model_path()).unwrap();
    let median_share = |params: &attr::SaliencyParams| {
        let maps = model.saliency_of(&demo, params, |_, _| {}).unwrap();
        let budgets = attr::saliency_budgets(&demo, &maps).unwrap();
        // The object the arm heads to is one of the objects: its share is part of theirs.
        assert!(budgets.iter().filter(|b| b.goal_object.is_some()).count() > budgets.len() / 2);
        assert!(budgets
            .iter()
            .all(|b| b.goal_object.is_none_or(|g| g <= b.objects + 1e-9)));
        let mut objects: Vec<f64> = budgets.iter().map(|b| b.objects).collect();
        objects.sort_by(f64::total_cmp);
        let arm = budgets.iter().map(|b| b.arm).fold(0.0, f64::max);
        (objects[objects.len() / 2], objects[objects.len() / 10], arm)
    };
    let (median, low, arm) = median_share(&attr::SaliencyParams::default());
    assert!(
        median > 0.6 && low > 0.5,
        "robust: median {median}, 10th percentile {low}"
    );
    assert_eq!(arm, 0.0, "the arm's pixels are left out");
    let (median, _, arm) = median_share(&attr::SaliencyParams::paper());
    assert!(
        median < 0.2 && arm > 0.1,
        "paper: objects {median}, arm {arm}"
    );
}
