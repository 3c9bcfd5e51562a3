//! Whole runs (load, filter, symbols, program) on logs of the kinds users record, per
//! second of recording and per sample: the bundled demo, a trajectory-controller arm at
//! 250 Hz, a 6-D mouse at 100 and 500 Hz for 10 s and 60 s, and (with
//! `FUNNEL_BENCH_LONG=1`) the 10-minute, 500 Hz teleoperation of issue 31. Each log is
//! simulated once into a temporary folder; the figures are criterion's, per run.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use funnel::inference::Config;
use funnel::pipeline::{Job, LoadedLog, PriorSpec, RunInputs};
use funnel::robot::RobotModel;
use funnel::sim::{self, ArmOptions, Profile};
use std::path::{Path, PathBuf};

fn write(dir: &Path, name: &str, opts: &ArmOptions) -> PathBuf {
    let path = dir.join(format!("{name}.mcap"));
    let robot = RobotModel::bundled(&opts.robot).unwrap();
    let (scene, rec) = sim::simulate_arm(&robot, opts);
    sim::write_mcap_with(&path, &robot, None, &scene, &rec, None).unwrap();
    path
}

fn mouse(rate_hz: f64, moves: usize) -> ArmOptions {
    ArmOptions {
        robot: "panda".into(),
        profile: Profile::Mouse,
        shape: sim::Shape::Random,
        goals: 6,
        moves,
        rate_hz,
        ..Default::default()
    }
}

fn runs(c: &mut Criterion) {
    let dir = std::env::temp_dir().join(format!("funnel-bench-runs-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut logs: Vec<(String, PathBuf)> = vec![(
        "bundled_demo".into(),
        Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/inspection.mcap"),
    )];
    let arm = ArmOptions::default();
    logs.push(("ur5_trajectory_250hz".into(), write(&dir, "ur5", &arm)));
    // About 3.2 s a visit: 3 visits ~ 10 s, 19 ~ 60 s, 190 ~ 10 minutes.
    for (rate, moves) in [(100.0, 3), (500.0, 3), (100.0, 19), (500.0, 19)] {
        let name = format!("mouse_{rate}hz_{moves}visits");
        logs.push((name.clone(), write(&dir, &name, &mouse(rate, moves))));
    }
    if std::env::var_os("FUNNEL_BENCH_LONG").is_some() {
        logs.push((
            "mouse_500hz_10min".into(),
            write(&dir, "long", &mouse(500.0, 190)),
        ));
    }
    let mut g = c.benchmark_group("runs");
    g.sample_size(10);
    for (name, path) in &logs {
        let opts = funnel::log::LoadOptions {
            skip_images: true,
            ..Default::default()
        };
        let log = LoadedLog::read(path, &opts).unwrap();
        let demo = log.demo.clone();
        let seconds = demo.times.last().unwrap() - demo.times[0];
        eprintln!(
            "{name}: {} samples, {seconds:.1} s of recording",
            demo.len()
        );
        let inputs = RunInputs::new(PriorSpec::Baseline, Config::default(), 0, 3).unwrap();
        let job = Job::new(log, inputs);
        // Elements are samples: criterion reports samples per second.
        g.throughput(Throughput::Elements(demo.len() as u64));
        g.bench_function(name.as_str(), |b| {
            b.iter(|| job.explain(|_| {}).unwrap().summary.trace_len)
        });
    }
    g.finish();
    workbench(c, &logs);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The workbench's moves on the 500 Hz logs: to the end from the start, the way the
/// worker goes (slices of 250 samples, the symbols so far following), and a seek to a
/// point in the middle then one step, on a run already at its end.
fn workbench(c: &mut Criterion, logs: &[(String, PathBuf)]) {
    let mut g = c.benchmark_group("workbench");
    g.sample_size(10);
    for (name, path) in logs.iter().filter(|(n, _)| n.starts_with("mouse_500hz")) {
        let opts = funnel::log::LoadOptions {
            skip_images: true,
            ..Default::default()
        };
        let log = LoadedLog::read(path, &opts).unwrap();
        let n = log.demo.len();
        let inputs = RunInputs::new(PriorSpec::Baseline, Config::default(), 0, 3).unwrap();
        let job = Job::new(log, inputs);
        let prepared = job.prepare(&|_, _| {}).unwrap();
        g.throughput(Throughput::Elements(n as u64));
        g.bench_function(format!("to_the_end_{name}"), |b| {
            b.iter(|| {
                let mut s = job.stepper(prepared.clone());
                while s.step(250) > 0 {}
                s.so_far().map(|f| f.symbols.trace.len())
            })
        });
        let mut s = job.stepper(prepared.clone());
        while s.step(250) > 0 {}
        let mut at = 0;
        g.throughput(Throughput::Elements(1));
        g.bench_function(format!("seek_and_step_{name}"), |b| {
            b.iter(|| {
                // Somewhere new each time: a seek replays from the nearest checkpoint.
                at = (at + n / 7 + 13) % (n - 1);
                s.seek(at);
                s.step(1)
            })
        });
    }
    g.finish();
}

criterion_group!(benches, runs);
criterion_main!(benches);
