//! Grounding: reading every symbol's goal off one 160x120 image with the keypoint
//! grounding (per-pixel network over the full image, blobs, camera geometry, inverse
//! kinematics), and one epoch of its training per image. The network is trained briefly
//! on the bundled demo first; its accuracy does not change the cost.
use criterion::{criterion_group, criterion_main, Criterion};
use funnel::grounding::{self, keypoint, Method, Recipe};
use funnel::inference::Config;
use funnel::log::LoadOptions;
use funnel::pipeline::{Job, PriorSpec, RunInputs};
use funnel::robot::RobotModel;

fn grounding(c: &mut Criterion) {
    let log = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/inspection.mcap");
    let config = Config {
        particles: 200,
        ..Default::default()
    };
    let inputs = RunInputs::new(PriorSpec::Baseline, config, 0, 5).unwrap();
    let job = Job::load(&log, &LoadOptions::default(), inputs).unwrap();
    let demo = job.demo().clone();
    let run = job.explain(|_| {}).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let training = [(
        "keypoint",
        grounding::NetTraining {
            epochs: 1,
            ..keypoint::training_defaults()
        },
    )]
    .into_iter()
    .collect();
    let t0 = std::time::Instant::now();
    let g = grounding::ground_methods(
        &demo,
        &run.symbols_to_ground(),
        &[Method::Keypoint],
        &Recipe {
            per_symbol: 64,
            ..Default::default()
        },
        &training,
        dir.path(),
        |_| {},
    )
    .unwrap()
    .remove(0);
    eprintln!(
        "keypoint training: {:.1} ms per image per epoch (64 images, 1 epoch)",
        1e3 * g.training_seconds() / 64.0
    );
    eprintln!(
        "(setup with the images and the explanation: {:.1} s)",
        t0.elapsed().as_secs_f64()
    );
    let robot = RobotModel::bundled_pr2_arm();
    let scene = grounding::executor::rearranged_scene(&robot, 7);
    let img = funnel::sim::render_scene(&robot, &scene, &scene.home);
    c.bench_function("keypoint readings of one 160x120 image (5 symbols)", |b| {
        b.iter(|| g.readings(&robot, &scene.camera, &img).unwrap())
    });
}

criterion_group! { name = benches; config = Criterion::default().sample_size(20); targets = grounding }
criterion_main!(benches);
