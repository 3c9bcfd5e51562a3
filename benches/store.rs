//! The session store: saving and loading one run of the bundled demo (4,597 steps), and
//! listing a store of many runs.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use funnel::inference::Config;
use funnel::log::LoadOptions;
use funnel::pipeline::record::{new_run_id, RunRecord};
use funnel::pipeline::{Job, PriorSpec, RunInputs};
use funnel::session::Store;
use std::path::Path;

fn record() -> RunRecord {
    let log = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/inspection.mcap");
    let config = Config {
        particles: 50,
        ..Default::default()
    };
    let inputs = RunInputs::new(PriorSpec::Baseline, config, 0, 5).unwrap();
    let opts = LoadOptions {
        skip_images: true,
        ..Default::default()
    };
    let job = Job::load(&log, &opts, inputs).unwrap();
    job.explain(|_| {}).unwrap()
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
    // The index's worth: listing 10,000 runs, read from the index (warm), and with the
    // index gone (every run table read, then the index written again).
    // A store of 10,000 runs, made by copying one saved session under 10,000 folder
    // names (saving each would take minutes; listing reads the same files either way).
    let big = Store::new(dir.path().join("big"));
    let mut one = rec.clone();
    one.id = new_run_id();
    one.steps.clear();
    let src = big.save(&one).unwrap();
    for i in 1..10_000 {
        let dst = big.session_dir(&format!("{}-{i:05}", one.id));
        std::fs::create_dir_all(&dst).unwrap();
        for f in std::fs::read_dir(&src).unwrap() {
            let f = f.unwrap().path();
            std::fs::copy(&f, dst.join(f.file_name().unwrap())).unwrap();
        }
    }
    big.list().unwrap();
    g.throughput(Throughput::Elements(10_000));
    g.bench_function("list_10000_runs_indexed", |b| {
        b.iter(|| big.list().unwrap().runs.len())
    });
    g.bench_function("compare_all_10000_runs_indexed", |b| {
        b.iter(|| {
            let runs = big.list().unwrap().runs;
            funnel::session::compare::compare(&runs, &[funnel::session::compare::By::Prior])
                .unwrap()
        })
    });
    g.finish();
    // Once, not sampled: without the index every run table is read (seconds).
    std::fs::remove_file(big.root().join(funnel::session::index::INDEX_FILE)).unwrap();
    let t = std::time::Instant::now();
    let n = big.list().unwrap().runs.len();
    println!(
        "store_list/list_10000_runs_without_index: {n} runs in {:.2} s (once; writes the index)",
        t.elapsed().as_secs_f64()
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
