use criterion::{criterion_group, Criterion, Throughput};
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
    let maps = model
        .saliency_of(&demo, &Default::default(), |_, _| {})
        .unwrap();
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
                    let inputs = funnel::pipeline::RunInputs::new(
                        funnel::pipeline::PriorSpec::Baseline,
                        cfg.clone(),
                        0,
                        5,
                    )
                    .unwrap();
                    let log = funnel::pipeline::LoadedLog::in_memory(demo.clone());
                    funnel::pipeline::Job::new(log, inputs)
                        .result(|_| {})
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

/// The filter against the NumPy reference of the same model (`scripts/filter_numpy.py`)
/// over the whole fixture at N = 50, 1,000 and 10,000, timed in the same run: best of
/// three for each. Prints particle-steps per second and the ratio; skipped without
/// python3 and NumPy, or with FUNNEL_SKIP_NUMPY set.
fn numpy_comparison() {
    // Only under `cargo bench` (not `cargo test --benches`), unless asked not to.
    if std::env::var_os("FUNNEL_SKIP_NUMPY").is_some() || !std::env::args().any(|a| a == "--bench")
    {
        return;
    }
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let demo = Arc::new(
        load_demo(
            &root.join("fixtures/inspection.mcap"),
            &LoadOptions {
                skip_images: true,
                ..Default::default()
            },
        )
        .unwrap(),
    );
    let dir = tempfile::tempdir().unwrap();
    let raw = |name: &str, row: &dyn Fn(usize) -> Vec<f64>| {
        let path = dir.path().join(name);
        let bytes: Vec<u8> = (0..demo.len())
            .flat_map(row)
            .flat_map(f64::to_le_bytes)
            .collect();
        std::fs::write(&path, bytes).unwrap();
        path
    };
    // A Python with NumPy: $FUNNEL_PYTHON, the interop venv (scripts/interop.sh makes
    // it, with NumPy for pyarrow), or python3.
    let venv = std::env::var("FUNNEL_VENV").unwrap_or_else(|_| {
        let target = std::env::var("CARGO_TARGET_DIR").unwrap_or_else(|_| "target".into());
        format!("{target}/interop-venv")
    });
    let python = [
        std::env::var("FUNNEL_PYTHON").ok(),
        Some(format!("{venv}/bin/python")),
        Some("python3".into()),
    ]
    .into_iter()
    .flatten()
    .find(|p| {
        std::process::Command::new(p)
            .args(["-c", "import numpy"])
            .output()
            .is_ok_and(|o| o.status.success())
    });
    let Some(python) = python else {
        println!("no Python with NumPy (set FUNNEL_PYTHON): NumPy comparison skipped");
        return;
    };
    let positions = raw("positions.f64", &|t| demo.position(t).to_vec());
    let velocities = raw("velocities.f64", &|t| demo.velocity(t).to_vec());
    println!(
        "\nfilter against scripts/filter_numpy.py, {} steps, {} joints:",
        demo.len(),
        demo.dof()
    );
    println!(
        "{:>8} {:>12} {:>12} {:>16} {:>8}",
        "N", "funnel s", "numpy s", "funnel steps/s", "ratio"
    );
    for n in [50usize, 1000, 10_000] {
        let cfg = Config {
            particles: n,
            ..Default::default()
        }
        .check()
        .unwrap();
        let scales = DerivedScales::derive(&demo, &cfg).unwrap();
        let spec = serde_json::json!({
            "dof": demo.dof(),
            "positions": positions,
            "velocities": velocities,
            "switch_probability": cfg.config().switch_probability,
            "horizon": scales.horizon,
            "goal_jitter": scales.goal_jitter,
            "gain_jitter": scales.gain_jitter,
            "gain_range": [scales.gain_range.0, scales.gain_range.1],
            "control_noise": scales.control_noise,
        });
        let spec_path = dir.path().join("spec.json");
        std::fs::write(&spec_path, spec.to_string()).unwrap();
        let mut numpy = f64::INFINITY;
        for _ in 0..3 {
            let out = std::process::Command::new(&python)
                .arg(root.join("scripts/filter_numpy.py"))
                .arg(&spec_path)
                .arg(n.to_string())
                .arg(demo.len().to_string())
                .output();
            let Ok(out) = out.as_ref().map(|o| (o.status.success(), o)) else {
                println!("{python} did not start: NumPy comparison skipped");
                return;
            };
            if !out.0 {
                println!(
                    "NumPy reference failed ({}): skipped",
                    String::from_utf8_lossy(&out.1.stderr).trim()
                );
                return;
            }
            let v: serde_json::Value = serde_json::from_slice(&out.1.stdout).unwrap();
            numpy = numpy.min(v["seconds"].as_f64().unwrap());
        }
        let mut funnel = f64::INFINITY;
        for _ in 0..3 {
            let prior = Box::new(BaselinePrior {
                horizon: scales.horizon,
            });
            let mut f = Filter::with_scales(demo.clone(), prior, &cfg, scales.clone(), 0);
            let start = std::time::Instant::now();
            f.run(|_, _| {});
            funnel = funnel.min(start.elapsed().as_secs_f64());
        }
        println!(
            "{n:>8} {funnel:>12.3} {numpy:>12.3} {:>16.3e} {:>7.1}x",
            (n * demo.len()) as f64 / funnel,
            numpy / funnel
        );
    }
}

criterion_group!(benches, filter, priors, pipeline_by_task);

fn main() {
    benches();
    numpy_comparison();
    Criterion::default().configure_from_args().final_summary();
}
