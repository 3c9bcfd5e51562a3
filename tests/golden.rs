//! Behaviour pinned across refactors: runs of the bundled demo give the records that the
//! code before the job refactor (issue 19) gave, bit for bit. Each record is compared
//! without what differs between runs by design (id, creation time, timings, the log's
//! path as typed); `FUNNEL_BLESS_FROM=DIR` rewrites the digests from `funnel run --json`
//! outputs saved in DIR as `fixture-PRIOR-SEED.json` (for a change meant to alter
//! results, with the reason in its commit).

mod common;

use funnel::log::LoadOptions;
use funnel::pipeline::{Job, PriorSpec, RunInputs};
use serde_json::Value;
use sha2::Digest;

const GOLDEN: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/golden/fixture-runs.json"
);
const RUNS: [(&str, u64); 3] = [("baseline", 0), ("baseline", 1), ("attribution", 0)];

/// The record without what may differ between two runs of the same job.
fn comparable(mut v: Value) -> Value {
    let o = v.as_object_mut().expect("a record is an object");
    for k in ["id", "created_ms", "timings", "funnel_version"] {
        o.remove(k);
    }
    if let Some(spec) = o.get_mut("spec").and_then(Value::as_object_mut) {
        spec.remove("log");
        // Settings added since the records were blessed, at the defaults that leave the
        // fixture's run as it was (its 100 Hz needs no thinning).
        if let Some(Value::String(toml)) = spec.get_mut("config_toml") {
            *toml = toml
                .lines()
                .filter(|l| {
                    *l != "steps_per_time_constant = 40.0" && *l != "full_rate_samples = 100000"
                })
                .map(|l| format!("{l}\n"))
                .collect();
        }
    }
    if let Some(derived) = o.get_mut("derived").and_then(Value::as_object_mut) {
        if derived.get("filter_every") == Some(&Value::from(1)) {
            derived.remove("filter_every");
        }
    }
    v
}

/// SHA-256 of the comparable record's JSON (serde_json writes keys in order and floats
/// in their shortest exact form, so equal digests are equal bits).
fn digest(v: Value) -> String {
    format!(
        "{:x}",
        sha2::Sha256::digest(serde_json::to_vec(&comparable(v)).unwrap())
    )
}

fn summary(v: &Value) -> Value {
    serde_json::json!({
        "k": v["summary"]["k"],
        "n_eff": v["summary"]["n_eff"],
        "program": v["program_text"],
        "f1": v["score"]["f1"],
    })
}

#[test]
fn fixture_runs_match_the_records_from_before_the_refactor() {
    if let Ok(dir) = std::env::var("FUNNEL_BLESS_FROM") {
        let mut golden = serde_json::Map::new();
        for (prior, seed) in RUNS {
            let path = std::path::Path::new(&dir).join(format!("fixture-{prior}-{seed}.json"));
            let v: Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
            golden.insert(
                format!("{prior}-{seed}"),
                serde_json::json!({"digest": digest(v.clone()), "summary": summary(&v)}),
            );
        }
        std::fs::write(GOLDEN, serde_json::to_string_pretty(&golden).unwrap()).unwrap();
    }
    let golden: Value = serde_json::from_slice(&std::fs::read(GOLDEN).unwrap()).unwrap();
    for (prior, seed) in RUNS {
        let inputs = RunInputs::new(
            PriorSpec::parse(prior).unwrap(),
            Default::default(),
            seed,
            5,
        )
        .unwrap();
        let job = Job::load(&common::fixture_log(), &LoadOptions::default(), inputs).unwrap();
        // Through the text `funnel run --json` prints, as the blessed records were read.
        let text = serde_json::to_string(&job.explain(|_| {}).unwrap()).unwrap();
        let record: Value = serde_json::from_str(&text).unwrap();
        let want = &golden[format!("{prior}-{seed}")];
        assert_eq!(summary(&record), want["summary"], "{prior} seed {seed}");
        assert_eq!(
            digest(record),
            want["digest"].as_str().unwrap(),
            "{prior} seed {seed}: same figures, other bits"
        );
    }
}
