//! One run, end to end through the job: its settings are checked once, and its log is
//! read once (mapped, with the hash taken from the same pages). The only test in this
//! binary, so that no other test's checks or reads are counted.

mod common;

use funnel::inference::{checks_so_far, Config};
use funnel::log::LoadOptions;
use funnel::pipeline::{Job, PriorSpec, RunInputs};

/// Bytes this process has read through read(2) and friends (not through memory maps).
fn bytes_read_by_syscalls() -> Option<u64> {
    let io = std::fs::read_to_string("/proc/self/io").ok()?;
    io.lines()
        .find_map(|l| l.strip_prefix("rchar: "))
        .and_then(|n| n.trim().parse().ok())
}

#[test]
fn a_run_checks_its_settings_once_and_reads_its_log_once() {
    let log = common::fixture_log();
    let size = std::fs::metadata(&log).unwrap().len();
    let checks = checks_so_far();
    let read = bytes_read_by_syscalls();
    let config = Config {
        particles: 200,
        ..Default::default()
    };
    let inputs = RunInputs::new(PriorSpec::Baseline, config, 0, 5).unwrap();
    let job = Job::load(&log, &LoadOptions::default(), inputs).unwrap();
    let record = job.explain(|_| {}).unwrap();
    assert_eq!(checks_so_far() - checks, 1, "settings checked once per run");
    if let (Some(before), Some(after)) = (read, bytes_read_by_syscalls()) {
        // The log is mapped once; hashing it with read(2) as well would add its size.
        assert!(
            after - before < size / 4,
            "{} bytes read beside the map of a {size}-byte log",
            after - before
        );
    }
    assert_eq!(
        record.spec.log_hash,
        funnel::log::mcap_scan::content_hash(&log).unwrap(),
        "the hash taken during the load is the log's content hash"
    );
    assert_eq!(record.summary.k, 5);
    // Bad settings are refused by the same check, naming the setting.
    let bad = Config {
        switch_probability: 2.0,
        ..Default::default()
    };
    let e = RunInputs::new(PriorSpec::Baseline, bad, 0, 5).unwrap_err();
    assert!(e.to_string().contains("switch_probability"), "{e}");
}
