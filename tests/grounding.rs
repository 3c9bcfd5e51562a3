//! Grounding and synthesis: training images carry exact labels, networks save and load
//! bit-identically, the keypoint grounding finds objects to a pixel and its programs
//! reach every object, executions are loadable logs with ground truth, and the figures'
//! arithmetic (box-plot statistics, DTW) is right.

mod common;

use funnel::grounding::{self, executor as ex, BoxStats, NetTraining, Recipe, Workspace};
use funnel::inference::Config;
use funnel::log::{load_demo, LoadOptions};
use funnel::pipeline::record::RunRecord;
use funnel::pipeline::{Job, LoadedLog, PriorSpec, RunInputs};
use funnel::robot::RobotModel;
use std::sync::Arc;

fn fixture_run() -> (Arc<funnel::log::Demo>, RunRecord) {
    let config = Config {
        particles: 200,
        ..Default::default()
    };
    let inputs = RunInputs::new(PriorSpec::Baseline, config, 0, 5).unwrap();
    let job = Job::load(&common::fixture_log(), &LoadOptions::default(), inputs).unwrap();
    (job.demo().clone(), job.explain(|_| {}).unwrap())
}

#[test]
fn training_labels_are_workspace_goals_and_models_round_trip() {
    let (demo, record) = fixture_run();
    let run = record.symbols_to_ground();
    let goals = run.goals.clone();
    assert_eq!(goals.len(), 5);
    let recipe = Recipe {
        per_symbol: 24,
        ..Default::default()
    };
    let data = grounding::training_images(&demo, &run, &recipe, |_, _| {}).unwrap();
    assert_eq!(data.len(), 5);
    let ws = Workspace::of(&demo.robot, &goals, recipe.margin);
    for (s, examples) in data.iter().enumerate() {
        assert_eq!(examples.len(), 24);
        for (img, q) in examples {
            assert_eq!(img.len(), 3 * 64 * 64);
            // Every label is a goal near the goal plane, inside the workspace (where the
            // IK cannot reach a sampled point its answer is the label, and the patch is
            // pasted at that answer's projection).
            let p = demo.robot.chain.tool_position(q);
            assert!(
                p.x >= ws.lo[0] - 0.05
                    && p.x <= ws.hi[0] + 0.05
                    && p.y >= ws.lo[1] - 0.05
                    && p.y <= ws.hi[1] + 0.05
            );
        }
        // Most labels are on the goal plane; the rest are the IK's nearest answers.
        let on_plane = examples
            .iter()
            .filter(|e| (demo.robot.chain.tool_position(&e.1).z - ws.z).abs() < 1e-3)
            .count();
        assert!(
            on_plane * 3 >= examples.len(),
            "symbol {s}: {on_plane}/{} labels on the goal plane",
            examples.len()
        );
        // Labels vary: the patch moves.
        let xs: Vec<f64> = examples
            .iter()
            .map(|e| demo.robot.chain.tool_position(&e.1).x)
            .collect();
        assert!(
            xs.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
                - xs.iter().cloned().fold(f64::INFINITY, f64::min)
                > 0.1
        );
    }
    // Same seed, same images.
    let again = grounding::training_images(&demo, &run, &recipe, |_, _| {}).unwrap();
    assert_eq!(again[2][5], data[2][5]);
    // Train briefly, save, load: the same predictions.
    let dir = tempfile::tempdir().unwrap();
    let nets = grounding::ground(
        &demo,
        &run,
        &Recipe {
            per_symbol: 16,
            ..Default::default()
        },
        &NetTraining {
            epochs: 1,
            ..grounding::training_defaults()
        },
        dir.path(),
        |_| {},
    )
    .unwrap();
    let loaded = grounding::load_all(dir.path()).unwrap();
    assert_eq!(loaded.len(), 5);
    let img = &data[0][0].0;
    assert_eq!(
        nets[3].predict(img).unwrap(),
        loaded[3].predict(img).unwrap()
    );
    assert_eq!(loaded[3].meta.training.epoch_losses.len(), 1);
    // The workbench marks the grounded goal of the symbol in force.
    let mut stepper = funnel::pipeline::stepper::Stepper::new(
        demo.clone(),
        funnel::pipeline::stepper::RunInputs::new(
            PriorSpec::Baseline,
            Config {
                particles: 200,
                ..Default::default()
            },
            0,
            5,
        )
        .unwrap(),
    )
    .unwrap();
    let (mut overlays, _) = funnel::tui::view::Overlays::new(
        demo.clone(),
        &PriorSpec::Baseline,
        Some(grounding::Grounding::Paper(loaded)),
    );
    stepper.seek(demo.len());
    stepper.seek(1200);
    let snap = stepper.snapshot();
    let overlay = overlays.of(&snap);
    let (symbol, _) = overlay.grounded.expect("a grounded goal at step 1200");
    let so_far = snap.so_far.as_ref().unwrap();
    assert_eq!(
        symbol,
        so_far.symbols.trace[so_far.position_at(1199).unwrap()]
    );
    let mut st = funnel::tui::state::State::new(
        "inspection.mcap".into(),
        funnel::pipeline::stepper::RunInputs::new(PriorSpec::Baseline, Config::default(), 0, 5)
            .unwrap(),
        "s".into(),
        false,
    );
    st.a.snap = Some(funnel::tui::view::ShownRun::update(None, snap, overlay));
    let mut term = ratatui::Terminal::new(ratatui::backend::TestBackend::new(200, 60)).unwrap();
    let theme = funnel::tui::theme::Theme::new(funnel::tui::theme::ColorMode::Indexed256);
    term.draw(|f| funnel::tui::panes::render(f, &st, &theme))
        .unwrap();
    let text: String = term
        .backend()
        .buffer()
        .content()
        .iter()
        .map(|c| c.symbol().to_string())
        .collect();
    assert!(
        text.contains(&format!("G grounded goal of symbol {symbol}")),
        "camera title"
    );
    // A missing folder is named.
    let err = grounding::load_all(&dir.path().join("nope")).err().unwrap();
    assert!(format!("{err:#}").contains("nope"));
}

#[test]
fn executions_are_logs_with_ground_truth_and_rearranged_scenes_are_new() {
    let robot = RobotModel::bundled_pr2_arm();
    let a = ex::rearranged_scene(&robot, 1);
    let b = ex::rearranged_scene(&robot, 2);
    assert_ne!(a.objects[0].position, b.objects[0].position);
    for s in [&a, &b] {
        for (i, o) in s.objects.iter().enumerate() {
            // The goal is above the object.
            let t = robot.chain.tool_position(&o.goal);
            assert!((t.x - o.position[0]).abs() < 1e-3 && (t.y - o.position[1]).abs() < 1e-3);
            for p in &s.objects[i + 1..] {
                assert!(
                    ((o.position[0] - p.position[0]).powi(2)
                        + (o.position[1] - p.position[1]).powi(2))
                    .sqrt()
                        >= 0.12 - 1e-9
                );
            }
        }
    }
    // The end-to-end network acting alone writes a loadable log too.
    let model =
        funnel::attribution::Model::load(&funnel::attribution::bundled_model_path()).unwrap();
    let (rec, out) = ex::run_end_to_end(&robot, &a, &model, &[0, 1, 2], 2.0).unwrap();
    assert_eq!(out.samples, 200);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("e2e.mcap");
    funnel::sim::write_mcap(&path, &robot, funnel::robot::PR2_ARM_URDF, &a, &rec, None).unwrap();
    let d = load_demo(&path, &LoadOptions::default()).unwrap();
    assert_eq!(d.len(), 200);
    assert!(d.truth.is_some() && !d.images.is_empty());
}

#[test]
fn box_stats_and_dtw() {
    let s = BoxStats::of(&[1.0, 2.0, 3.0, 4.0, 100.0]);
    assert_eq!((s.median, s.q1, s.q3), (3.0, 2.0, 4.0));
    assert_eq!((s.whisker_lo, s.whisker_hi, s.max), (1.0, 4.0, 100.0));
    let a: Vec<Vec<f64>> = (0..50)
        .map(|i| vec![(i as f64 / 10.0).sin(), 0.0])
        .collect();
    assert_eq!(ex::dtw(&a, &a), (0.0, 0.0));
    // The same path at half speed: DTW aligns it; an offset in another joint remains.
    let slow: Vec<Vec<f64>> = (0..100)
        .map(|i| vec![(i as f64 / 20.0).sin(), 0.0])
        .collect();
    let (d, _) = ex::dtw(&a, &slow);
    assert!(d < 0.03, "{d}");
    let offset: Vec<Vec<f64>> = (0..100)
        .map(|i| vec![(i as f64 / 20.0).sin(), 0.1])
        .collect();
    let (d, rmse) = ex::dtw(&a, &offset);
    assert!(
        (d - 0.1).abs() < 0.02 && (rmse - 0.1 / 2f64.sqrt()).abs() < 0.02,
        "{d} {rmse}"
    );
    let svg = grounding::box_plot_svg("t", &["a".into()], &[s], "px");
    assert!(svg.starts_with("<svg") && svg.contains("n=5"));
}

#[test]
fn camera_rays_invert_projection() {
    let scene = funnel::sim::build_scene(
        &RobotModel::bundled_pr2_arm(),
        &funnel::sim::InspectionOptions::default(),
    );
    let cam = &scene.camera;
    for p in [
        nalgebra::Vector3::new(0.6, -0.3, 0.57),
        nalgebra::Vector3::new(0.75, 0.1, 0.7),
    ] {
        let (u, v) = cam.project(&p).pixel().unwrap();
        let back = cam.pixel_on_plane(u, v, p.z).unwrap();
        assert!((back - p).norm() < 1e-9, "{back:?} vs {p:?}");
    }
}

#[test]
fn traces_match_up_to_relabelling() {
    assert!(ex::same_program(&[0, 1, 2, 1, 0], &[2, 0, 1, 0, 2]));
    assert!(!ex::same_program(&[0, 1, 2, 1, 0], &[2, 0, 1, 0, 1]));
    assert!(
        !ex::same_program(&[0, 1, 0], &[0, 0, 0]),
        "two symbols cannot become one"
    );
    assert!(!ex::same_program(&[0, 0, 0], &[0, 1, 0]));
    assert!(!ex::same_program(&[0, 1], &[0, 1, 0]));
}

/// The default grounding, trained briefly on the fixture: objects found to a pixel in
/// rearranged scenes, an object that is not there named, the program run on the demo's
/// scene and on rearranged ones reaching every object, and its execution explained as
/// the same program.
/// An executed log explained as `funnel execute` explains it: the baseline prior, 200
/// particles, seed 0.
/// An execution's recording written as a log (without its camera frames) and loaded.
fn write_execution(
    path: &std::path::Path,
    robot: &funnel::robot::RobotModel,
    scene: &funnel::sim::Scene,
    rec: &funnel::sim::Recording,
) -> Arc<funnel::log::Demo> {
    let mut rec = rec.clone();
    rec.frames.clear();
    funnel::sim::write_mcap(path, robot, funnel::robot::PR2_ARM_URDF, scene, &rec, None).unwrap();
    Arc::new(load_demo(path, &LoadOptions::default()).unwrap())
}

fn explain_executed(path: &std::path::Path, demo: Arc<funnel::log::Demo>) -> RunRecord {
    let cfg = Config {
        particles: 200,
        ..Default::default()
    };
    Job::new(
        LoadedLog {
            path: path.display().to_string(),
            hash: "x".into(),
            demo,
            load_s: 0.0,
        },
        RunInputs::new(PriorSpec::Baseline, cfg, 0, 5).unwrap(),
    )
    .explain(|_| {})
    .unwrap()
}

#[test]
fn keypoint_grounding_finds_objects_and_programs_reach_them() {
    use grounding::{Grounding, Method};
    let (demo, record) = fixture_run();
    let run = record.symbols_to_ground();
    let dir = tempfile::tempdir().unwrap();
    let training = [(
        "keypoint",
        NetTraining {
            epochs: 6,
            ..grounding::keypoint::training_defaults()
        },
    )]
    .into_iter()
    .collect();
    let trained = grounding::ground_methods(
        &demo,
        &run,
        &[Method::Keypoint],
        &Recipe {
            per_symbol: 160,
            ..Default::default()
        },
        &training,
        dir.path(),
        |_| {},
    )
    .unwrap();
    assert_eq!(trained.len(), 1);
    let g = grounding::load_grounding(dir.path(), None).unwrap();
    assert_eq!(g.method(), Method::Keypoint);
    assert!(grounding::load_grounding(dir.path(), Some(Method::Paper))
        .err()
        .unwrap()
        .to_string()
        .contains("no paper grounding"));
    let robot = RobotModel::bundled_pr2_arm();
    let goals = run.goals.clone();
    let original = funnel::sim::build_scene(&robot, &funnel::sim::InspectionOptions::default());
    let objects = ex::symbol_objects(&original, &goals);
    let errors =
        ex::projection_study(&robot, std::slice::from_ref(&g), &objects, 12, |_, _| {}).unwrap();
    let all: Vec<f64> = errors[0].concat();
    let stats = BoxStats::of(&all);
    assert_eq!(stats.n, 60, "every object found in every scene");
    assert!(
        stats.median < 1.0 && stats.q3 < 2.0,
        "projection error median {:.2} q3 {:.2} px",
        stats.median,
        stats.q3
    );
    // Loaded from disk, the same detections.
    let img = funnel::sim::render_scene(&robot, &original, &original.home);
    let (Grounding::Keypoint(a), Grounding::Keypoint(b)) = (&trained[0], &g) else {
        panic!("keypoint")
    };
    // (Debug text, as a hidden object's NaN centre never equals itself.)
    assert_eq!(
        format!("{:?}", a.detect(&img, 160, 120).unwrap()),
        format!("{:?}", b.detect(&img, 160, 120).unwrap())
    );
    // An object taken off the table is named, not guessed.
    let mut bare = original.clone();
    bare.objects.remove(objects[2]);
    let err = g
        .read_goals(
            &robot,
            &bare.camera,
            &funnel::sim::render_scene(&robot, &bare, &bare.home),
        )
        .expect_err("symbol 2 missing");
    assert!(
        format!("{err:#}").contains("symbol 2: its object is not in the image"),
        "{err:#}"
    );
    // On the demo's scene every move reaches its object, goals within a centimetre; the
    // executed log explains as the same program.
    let trace = funnel::program::expand(&record.program);
    let gains: Vec<f64> = {
        let mut c = record.clusters.clone();
        c.sort_by_key(|c| c.cluster);
        c.iter().map(|c| c.gain).collect()
    };
    let (rec, out) = ex::run_grounded(&robot, &original, &trace, &gains, &g, &objects).unwrap();
    assert!(out.success, "visited {:?}", out.visited);
    assert!(
        out.goal_errors_m.iter().all(|&e| e < 0.01),
        "{:?}",
        out.goal_errors_m
    );
    let path = dir.path().join("exec.mcap");
    let d = write_execution(&path, &robot, &original, &rec);
    let logged = ex::LoggedExecution::of(&d).expect("the log keeps the outcome");
    assert_eq!(logged.goal_errors_m.len(), out.goal_errors_m.len());
    assert!(logged
        .goal_errors_m
        .iter()
        .zip(&out.goal_errors_m)
        .all(|(a, b)| (a - b).abs() < 1e-12));
    assert!(logged
        .summary()
        .contains(&format!("{}/{} moves", trace.len(), trace.len())));
    let again = explain_executed(&path, d.clone());
    assert_eq!(again.summary.k, goals.len());
    assert!(ex::same_program(
        &trace,
        &funnel::program::expand(&again.program)
    ));
    // Rearranged scenes: every move right.
    for seed in 1..=3 {
        let scene = ex::rearranged_scene(&robot, seed);
        let (_, out) = ex::run_grounded(&robot, &scene, &trace, &gains, &g, &objects).unwrap();
        assert!(
            out.success,
            "scene {seed}: visited {:?} intended {:?}",
            out.visited, out.intended
        );
    }
    // Scene 10: the arm at home hides symbol 0's object. From home alone its goal cannot
    // be read; the executor reads it from the look pose, and every move is right.
    let hidden = ex::rearranged_scene(&robot, 10);
    let from_home = g.read_goals(
        &robot,
        &hidden.camera,
        &funnel::sim::render_scene(&robot, &hidden, &hidden.home),
    );
    assert!(
        format!("{:#}", from_home.expect_err("hidden at home")).contains("symbol 0"),
        "symbol 0 is hidden at home"
    );
    let (rec, out) = ex::run_grounded(&robot, &hidden, &trace, &gains, &g, &objects).unwrap();
    assert!(out.success, "visited {:?}", out.visited);
    let look = out.look.clone().expect("the look pose was needed");
    assert!(look.unclear_at_home.contains(&0), "{look:?}");
    assert!(
        look.pose.hidden < 0.5 * look.pose.hidden_at_home,
        "{look:?}"
    );
    assert!(
        out.goal_errors_m.iter().all(|&e| e < 0.01),
        "{:?}",
        out.goal_errors_m
    );
    // The look move (there and back home) is in the log as the executor's; the
    // explanation starts after it and finds the demo's program, while the whole log has
    // two controllers more.
    let path = dir.path().join("looked.mcap");
    let d = write_execution(&path, &robot, &hidden, &rec);
    assert_eq!(d.len(), rec.positions.len() - look.samples);
    assert!(
        d.notes.iter().any(|n| n.contains("look pose")),
        "{:?}",
        d.notes
    );
    let whole = load_demo(
        &path,
        &LoadOptions {
            from_s: Some(0.0),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(whole.len(), rec.positions.len());
    let program_part = explain_executed(&path, d);
    assert_eq!(program_part.summary.k, goals.len());
    assert!(ex::same_program(
        &trace,
        &funnel::program::expand(&program_part.program)
    ));
    assert_eq!(
        explain_executed(&path, Arc::new(whole)).summary.k,
        goals.len() + 2
    );
    // Light 30% darker, and two objects exchanged: every move right. (Under light 30%
    // brighter a bright object clips at 255; this test's short training, a quarter of
    // the default's images, does not learn it, the default's does.)
    for (condition, seed) in [
        (ex::SceneCondition::Brightness, 3),
        (ex::SceneCondition::Swapped, 1),
    ] {
        let scene = ex::scene_under(&robot, condition, seed);
        let (_, out) = ex::run_grounded(&robot, &scene, &trace, &gains, &g, &objects).unwrap();
        assert!(
            out.success,
            "{condition:?} {seed}: visited {:?}",
            out.visited
        );
    }
    // A second object like symbol 3's: the executor says it cannot tell them apart
    // rather than guess.
    let twin = ex::scene_under(&robot, ex::SceneCondition::Distractor, 2001);
    let err = ex::run_grounded(&robot, &twin, &trace, &gains, &g, &objects)
        .expect_err("two objects alike");
    assert!(format!("{err:#}").contains(ex::AMBIGUOUS), "{err:#}");
    // An object in no view: an error that names the symbol and the views tried.
    let mut gone = ex::rearranged_scene(&robot, 1);
    gone.objects.remove(objects[4]);
    let err =
        ex::run_grounded(&robot, &gone, &trace, &gains, &g, &objects).expect_err("symbol 4 gone");
    let text = format!("{err:#}");
    assert!(
        text.contains("symbol 4 was not read in any of")
            && text.contains("home:")
            && text.contains("the look pose:"),
        "{text}"
    );
}

#[test]
fn the_look_pose_clears_the_table_and_is_repeatable() {
    let robot = RobotModel::bundled_pr2_arm();
    let scene = ex::rearranged_scene(&robot, 1);
    let a = ex::look_pose_of(&robot, &scene);
    assert!(
        a.hidden_at_home > 0.05,
        "the arm at home hides the table: {a:?}"
    );
    assert!(a.hidden < 0.01, "the look pose clears it: {a:?}");
    assert_eq!(a, ex::look_pose_of(&robot, &scene));
    // Above the table, within the joint limits.
    let mut clamped = a.q.clone();
    robot.chain.clamp(&mut clamped);
    assert_eq!(clamped, a.q);
    assert!(robot.chain.tool_position(&a.q).z > scene.table_height + 0.1);
}
