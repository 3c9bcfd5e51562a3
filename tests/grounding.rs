//! Grounding and synthesis: training images carry exact labels, networks save and load
//! bit-identically, executions are loadable logs with ground truth, and the figures'
//! arithmetic (box-plot statistics, DTW) is right.

use funnel::grounding::{self, execute as ex, BoxStats, NetTraining, Recipe, Workspace};
use funnel::inference::Config;
use funnel::log::{load_demo, LoadOptions};
use funnel::pipeline::record::{RunRecord, RunSpec};
use funnel::pipeline::{run_with, PriorSpec};
use funnel::robot::RobotModel;
use std::path::Path;
use std::sync::Arc;

fn fixture_run() -> (Arc<funnel::log::Demo>, RunRecord) {
    let log = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/inspection.mcap");
    let demo = Arc::new(load_demo(&log, &LoadOptions::default()).unwrap());
    let cfg = Config { particles: 200, ..Default::default() };
    let res = run_with(demo.clone(), &PriorSpec::Baseline, &cfg, 0, 5, |_, _| {}).unwrap();
    let spec = RunSpec::new(&log.display().to_string(), "test", &PriorSpec::Baseline, &cfg, 0, 5);
    (demo.clone(), RunRecord::new(spec, &demo, res, 0.0))
}

#[test]
fn training_labels_are_workspace_goals_and_models_round_trip() {
    let (demo, run) = fixture_run();
    let goals = grounding::symbol_goals(&run);
    assert_eq!(goals.len(), 5);
    let recipe = Recipe { per_symbol: 24, ..Default::default() };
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
            assert!(p.x >= ws.lo[0] - 0.05 && p.x <= ws.hi[0] + 0.05 && p.y >= ws.lo[1] - 0.05 && p.y <= ws.hi[1] + 0.05);
        }
        // Most labels are on the goal plane; the rest are the IK's nearest answers.
        let on_plane = examples.iter().filter(|e| (demo.robot.chain.tool_position(&e.1).z - ws.z).abs() < 1e-3).count();
        assert!(on_plane * 3 >= examples.len(), "symbol {s}: {on_plane}/{} labels on the goal plane", examples.len());
        // Labels vary: the patch moves.
        let xs: Vec<f64> = examples.iter().map(|e| demo.robot.chain.tool_position(&e.1).x).collect();
        assert!(xs.iter().cloned().fold(f64::NEG_INFINITY, f64::max) - xs.iter().cloned().fold(f64::INFINITY, f64::min) > 0.1);
    }
    // Same seed, same images.
    let again = grounding::training_images(&demo, &run, &recipe, |_, _| {}).unwrap();
    assert_eq!(again[2][5], data[2][5]);
    // Train briefly, save, load: the same predictions.
    let dir = tempfile::tempdir().unwrap();
    let nets = grounding::ground(&demo, &run, &Recipe { per_symbol: 16, ..Default::default() }, &NetTraining { epochs: 1, ..grounding::training_defaults() }, dir.path(), |_| {}).unwrap();
    let loaded = grounding::load_all(dir.path()).unwrap();
    assert_eq!(loaded.len(), 5);
    let img = &data[0][0].0;
    assert_eq!(nets[3].predict(img).unwrap(), loaded[3].predict(img).unwrap());
    assert_eq!(loaded[3].meta.epoch_losses.len(), 1);
    // The workbench marks the grounded goal of the symbol in force.
    let mut stepper = funnel::pipeline::stepper::Stepper::new(demo.clone(), funnel::pipeline::stepper::RunInputs { prior: PriorSpec::Baseline, config: Config { particles: 200, ..Default::default() }, seed: 0, tolerance: 5 }).unwrap();
    stepper.set_grounding(loaded);
    stepper.seek(demo.len());
    stepper.seek(1200);
    let snap = stepper.snapshot();
    let (symbol, _) = snap.grounded.expect("a grounded goal at step 1200");
    let so_far = snap.so_far.as_ref().unwrap();
    assert_eq!(symbol, so_far.symbols.trace[so_far.position_at(1199).unwrap()]);
    let mut st = funnel::tui::state::State::new("inspection.mcap".into(), funnel::pipeline::stepper::RunInputs { prior: PriorSpec::Baseline, config: Config::default(), seed: 0, tolerance: 5 }, "s".into(), false);
    st.a.snap = Some(snap);
    let mut term = ratatui::Terminal::new(ratatui::backend::TestBackend::new(200, 60)).unwrap();
    let theme = funnel::tui::theme::Theme::new(funnel::tui::theme::ColorMode::Indexed256);
    term.draw(|f| funnel::tui::panes::render(f, &st, &theme)).unwrap();
    let text: String = term.backend().buffer().content().iter().map(|c| c.symbol().to_string()).collect();
    assert!(text.contains(&format!("G grounded goal of symbol {symbol}")), "camera title");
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
                assert!(((o.position[0] - p.position[0]).powi(2) + (o.position[1] - p.position[1]).powi(2)).sqrt() >= 0.12 - 1e-9);
            }
        }
    }
    // The end-to-end network acting alone writes a loadable log too.
    let model = funnel::attribution::Model::load(&funnel::attribution::bundled_model_path()).unwrap();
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
    let a: Vec<Vec<f64>> = (0..50).map(|i| vec![(i as f64 / 10.0).sin(), 0.0]).collect();
    assert_eq!(ex::dtw(&a, &a), (0.0, 0.0));
    // The same path at half speed: DTW aligns it; an offset in another joint remains.
    let slow: Vec<Vec<f64>> = (0..100).map(|i| vec![(i as f64 / 20.0).sin(), 0.0]).collect();
    let (d, _) = ex::dtw(&a, &slow);
    assert!(d < 0.03, "{d}");
    let offset: Vec<Vec<f64>> = (0..100).map(|i| vec![(i as f64 / 20.0).sin(), 0.1]).collect();
    let (d, rmse) = ex::dtw(&a, &offset);
    assert!((d - 0.1).abs() < 0.02 && (rmse - 0.1 / 2f64.sqrt()).abs() < 0.02, "{d} {rmse}");
    let svg = grounding::box_plot_svg("t", &["a".into()], &[s], "px");
    assert!(svg.starts_with("<svg") && svg.contains("n=5"));
}
