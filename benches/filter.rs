use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use funnel::inference::{BaselinePrior, Config, DerivedScales, Filter};
use funnel::log::{load_demo, LoadOptions};
use std::sync::Arc;

fn filter(c: &mut Criterion) {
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
    let mut g = c.benchmark_group("filter");
    g.sample_size(10);
    for n in [50usize, 1000, 10_000] {
        let cfg = Config {
            particles: n,
            checkpoint_every: 1_000_000,
            ..Default::default()
        }
        .check()
        .unwrap();
        let scales = DerivedScales::derive(&demo, &cfg).unwrap();
        // Whole fixture at small N; a fixed slice of steps at large N.
        let steps = if n <= 1000 { demo.len() } else { 200 };
        g.throughput(Throughput::Elements((n * steps) as u64));
        g.bench_function(format!("particle_steps_n{n}_{steps}steps"), |b| {
            b.iter(|| {
                let prior = Box::new(BaselinePrior {
                    horizon: scales.horizon,
                });
                let mut f = Filter::with_scales(demo.clone(), prior, &cfg, scales.clone(), 0);
                for _ in 0..steps {
                    f.step();
                }
                f.t()
            })
        });
    }
    g.finish();
}

/// A filter step with the attribution prior against one with the baseline prior, at the
/// paper's N = 50 and at N = 1000, over the whole fixture (saliency computed beforehand,
/// as a sidecar would give it).
fn priors(c: &mut Criterion) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/inspection.mcap");
    let demo = Arc::new(load_demo(&path, &LoadOptions::default()).unwrap());
    let model =
        funnel::attribution::Model::load(&funnel::attribution::bundled_model_path()).unwrap();
    let maps = model.saliency_of(&demo, |_, _| {}).unwrap();
    let attribution = Arc::new(
        funnel::attribution::attribution_for(
            &demo,
            &maps,
            DerivedScales::derive(&demo, &Config::default())
                .unwrap()
                .horizon,
        )
        .unwrap(),
    );
    let mut g = c.benchmark_group("prior_step");
    g.sample_size(10);
    for n in [50usize, 1000] {
        let cfg = Config {
            particles: n,
            checkpoint_every: 1_000_000,
            ..Default::default()
        }
        .check()
        .unwrap();
        let scales = DerivedScales::derive(&demo, &cfg).unwrap();
        g.throughput(Throughput::Elements((n * demo.len()) as u64));
        for name in ["baseline", "attribution"] {
            g.bench_function(format!("{name}_n{n}"), |b| {
                b.iter(|| {
                    let prior: Box<dyn funnel::inference::GoalPrior> = if name == "baseline" {
                        Box::new(BaselinePrior {
                            horizon: scales.horizon,
                        })
                    } else {
                        Box::new(funnel::inference::AttributionPrior {
                            horizon: scales.horizon,
                            candidates: n,
                            attribution: attribution.clone(),
                        })
                    };
                    let mut f = Filter::with_scales(demo.clone(), prior, &cfg, scales.clone(), 0);
                    f.run(|_, _| {});
                    f.t()
                })
            });
        }
    }
    g.finish();
}

/// The whole pipeline (filter, symbols, induction, score) on the tower task's 9-joint
/// demo (arm and gripper) against the 8-joint inspection fixture, in samples per second.
fn pipeline_by_task(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let tower = dir.path().join("tower.mcap");
    let robot = funnel::robot::RobotModel::bundled_pr2_arm();
    let opts = funnel::sim::InspectionOptions {
        shape: funnel::sim::Shape::Tower,
        goals: 4,
        moves: 0,
        images: false,
        ..Default::default()
    };
    let (scene, rec) = funnel::sim::simulate_inspection(&robot, &opts);
    funnel::sim::write_mcap(
        &tower,
        &robot,
        funnel::robot::PR2_ARM_URDF,
        &scene,
        &rec,
        Some(&opts),
    )
    .unwrap();
    let inspection =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/inspection.mcap");
    let mut g = c.benchmark_group("pipeline_by_task");
    g.sample_size(10);
    for (name, path) in [
        ("tower", tower.as_path()),
        ("inspection", inspection.as_path()),
    ] {
        let demo = Arc::new(
            load_demo(
                path,
                &LoadOptions {
                    skip_images: true,
                    ..Default::default()
                },
            )
            .unwrap(),
        );
        let cfg = Config::default();
        g.throughput(Throughput::Elements(demo.len() as u64));
        g.bench_function(
            format!("{name}_{}joints_n{}", demo.dof(), cfg.particles),
            |b| {
                b.iter(|| {
                    funnel::pipeline::run_with(
                        demo.clone(),
                        &funnel::pipeline::PriorSpec::Baseline,
                        &cfg,
                        0,
                        5,
                        |_, _| {},
                    )
                    .unwrap()
                    .symbols
                    .trace
                    .len()
                })
            },
        );
    }
    g.finish();
}

criterion_group!(benches, filter, priors, pipeline_by_task);
criterion_main!(benches);
