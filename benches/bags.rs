//! Loading the same demonstration from its MCAP file and from a rosbag2 sqlite3 bag of the
//! same messages (written by `log::bag_writer::write_bag`): the bundled demo, or
//! FUNNEL_BENCH_LOG. Prints samples per second of each and their ratio, then criterion's
//! figures.
use criterion::{criterion_group, criterion_main, Criterion};
use funnel::log::mcap_scan::LogData;
use funnel::log::{load_demo, LoadOptions};
use std::path::PathBuf;
use std::time::Instant;

fn bags(c: &mut Criterion) {
    let mcap = std::env::var("FUNNEL_BENCH_LOG")
        .map(PathBuf::from)
        .unwrap_or_else(|_| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/inspection.mcap")
        });
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("bag");
    funnel::log::bag_writer::write_bag(&LogData::open(&mcap).unwrap(), &bag, 1, false).unwrap();
    let opts = LoadOptions::default();
    let best = |path: &PathBuf| {
        (0..5)
            .map(|_| {
                let t = Instant::now();
                let d = load_demo(path, &opts).unwrap();
                (t.elapsed().as_secs_f64(), d.len())
            })
            .fold((f64::INFINITY, 0), |a, b| if b.0 < a.0 { b } else { a })
    };
    let (tm, n) = best(&mcap);
    let (ts, _) = best(&bag);
    println!(
        "load {} samples: MCAP {:.1} ms ({:.2e} samples/s), sqlite3 bag {:.1} ms ({:.2e} samples/s): the bag takes {:.2}x the MCAP's time",
        n,
        tm * 1e3,
        n as f64 / tm,
        ts * 1e3,
        n as f64 / ts,
        ts / tm
    );
    let mut g = c.benchmark_group("load");
    g.sample_size(10);
    g.bench_function("mcap", |b| {
        b.iter(|| load_demo(&mcap, &opts).unwrap().len())
    });
    g.bench_function("sqlite3", |b| {
        b.iter(|| load_demo(&bag, &opts).unwrap().len())
    });
    g.finish();
}

criterion_group!(benches, bags);
criterion_main!(benches);
