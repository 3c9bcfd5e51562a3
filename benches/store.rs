//! The session store: saving and loading one run of the bundled demo (4,597 steps), and
//! listing a store of many runs.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use funnel::inference::Config;
use funnel::log::{load_demo, LoadOptions};
use funnel::pipeline::record::{new_run_id, RunRecord, RunSpec};
use funnel::pipeline::{run_with, PriorSpec};
use funnel::session::Store;
use std::path::Path;
use std::sync::Arc;

fn record() -> RunRecord {
    let log = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/inspection.mcap");
    let demo = Arc::new(
        load_demo(
            &log,
            &LoadOptions {
                skip_images: true,
                ..Default::default()
            },
        )
        .unwrap(),
    );
    let cfg = Config {
        particles: 50,
        ..Default::default()
    };
    let res = run_with(demo.clone(), &PriorSpec::Baseline, &cfg, 0, 5, |_, _| {}).unwrap();
    RunRecord::new(
        RunSpec::new(
            &log.display().to_string(),
            "bench",
            &PriorSpec::Baseline,
            &cfg,
            0,
            5,
        ),
        &demo,
        res,
        0.0,
    )
}

fn bench(c: &mut Criterion) {
    let rec = record();
    let dir = tempfile::tempdir().unwrap();
    let store = Store::new(dir.path().join("store"));
    let mut g = c.benchmark_group("store");
    g.sample_size(20);
    g.throughput(Throughput::Elements(rec.steps.len() as u64));
    g.bench_function("save_run_4597_steps", |b| {
        b.iter(|| {
            let mut r = rec.clone();
            r.id = new_run_id();
            store.save(&r).unwrap()
        })
    });
    let id = {
        let mut r = rec.clone();
        r.id = new_run_id();
        store.save(&r).unwrap();
        r.id
    };
    g.bench_function("load_run_4597_steps", |b| {
        b.iter(|| store.load(&id).unwrap())
    });
    g.finish();
    // Listing reads each run's one-row table: cost per run in a store of 200.
    let many = Store::new(dir.path().join("many"));
    for _ in 0..200 {
        let mut r = rec.clone();
        r.id = new_run_id();
        many.save(&r).unwrap();
    }
    let mut g = c.benchmark_group("store_list");
    g.sample_size(10);
    g.throughput(Throughput::Elements(200));
    g.bench_function("list_200_runs", |b| b.iter(|| many.list().unwrap()));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
