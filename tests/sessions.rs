//! The session store: typed records round-trip through Parquet; saves are whole or absent
//! under kill -9; damaged and foreign files are reported by name; concurrent sweeps into
//! one store lose nothing; sweeps resume and shard; compare and export give figures that
//! agree with the stored runs.

mod common;

use funnel::inference::Config;
use funnel::log::LoadOptions;
use funnel::pipeline::record::RunRecord;
use funnel::pipeline::{Job, PriorSpec, RunInputs};
use funnel::session::{compare, export, Store};
use funnel::sim::InspectionOptions;
use std::path::{Path, PathBuf};
use std::process::Command;

fn funnel(store: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_funnel"));
    c.env("NO_COLOR", "1").env("FUNNEL_SESSIONS", store);
    c
}

fn small_log(dir: &Path, moves: usize, images: bool) -> PathBuf {
    let path = dir.join(format!("demo-{moves}-{images}.mcap"));
    let opts = InspectionOptions {
        moves,
        images,
        ..Default::default()
    };
    common::write_inspection(&path, &opts);
    path
}

fn record_of(log: &Path, particles: usize, seed: u64) -> RunRecord {
    let config = Config {
        particles,
        ..Default::default()
    };
    let inputs = RunInputs::new(PriorSpec::Baseline, config, seed, 5).unwrap();
    let opts = LoadOptions {
        skip_images: true,
        ..Default::default()
    };
    Job::load(log, &opts, inputs)
        .unwrap()
        .explain(|_| {})
        .unwrap()
}

#[test]
fn a_record_round_trips_through_the_store() {
    let dir = tempfile::tempdir().unwrap();
    let log = small_log(dir.path(), 6, false);
    let mut rec = record_of(&log, 60, 3);
    rec.tags = vec!["a".into(), "b,c".into()];
    assert!(
        !rec.steps.is_empty()
            && !rec.controllers.is_empty()
            && !rec.clusters.is_empty()
            && !rec.elbow.is_empty()
    );
    assert!(rec.score.is_some());
    let store = Store::new(dir.path().join("store"));
    store.save(&rec).unwrap();
    let back = store.load(&rec.id).unwrap();
    assert_eq!(back, rec, "every field survives Parquet");
    let listing = store.list().unwrap();
    assert_eq!(listing.runs.len(), 1);
    assert!(listing.problems.is_empty());
    assert_eq!(store.resolve("last").unwrap(), rec.id);
    assert_eq!(store.resolve(&rec.id[rec.id.len() - 6..]).unwrap(), rec.id);
    store.remove(&rec.id).unwrap();
    assert!(store.list().unwrap().runs.is_empty());
}

#[test]
fn damaged_and_foreign_sessions_are_reported_by_name_and_the_rest_load() {
    let dir = tempfile::tempdir().unwrap();
    let log = small_log(dir.path(), 4, false);
    let store = Store::new(dir.path().join("store"));
    let recs: Vec<RunRecord> = (0..4).map(|s| record_of(&log, 40, s)).collect();
    for r in &recs {
        store.save(r).unwrap();
    }
    // A truncated run table, and garbage in another session's step table.
    let run0 = store.session_dir(&recs[0].id).join("run.parquet");
    let bytes = std::fs::read(&run0).unwrap();
    std::fs::write(&run0, &bytes[..bytes.len() / 2]).unwrap();
    let steps1 = store.session_dir(&recs[1].id).join("steps.parquet");
    std::fs::write(&steps1, b"PAR1 this is not parquet").unwrap();
    // Sessions written by another store schema, newer and older.
    let mut newer = record_of(&log, 40, 9);
    newer.schema_version = 2;
    store.save(&newer).unwrap();
    let mut older = record_of(&log, 40, 10);
    older.schema_version = 0;
    store.save(&older).unwrap();

    let listing = store.list().unwrap();
    let ids: Vec<&str> = listing.runs.iter().map(|r| r.id.as_str()).collect();
    assert_eq!(
        ids,
        vec![recs[1].id.as_str(), &recs[2].id, &recs[3].id],
        "the readable run rows, in time order"
    );
    assert_eq!(listing.problems.len(), 3, "{:?}", listing.problems);
    let problem = |id: &str| {
        listing
            .problems
            .iter()
            .find(|p| p.path.contains(id))
            .unwrap_or_else(|| panic!("{id} not reported"))
    };
    assert!(problem(&recs[0].id).path.ends_with("run.parquet"));
    assert!(
        problem(&newer.id).error.contains("schema 2") && problem(&newer.id).error.contains("newer"),
        "{:?}",
        problem(&newer.id)
    );
    assert!(
        problem(&older.id).error.contains("schema 0") && problem(&older.id).error.contains("older")
    );
    // The damaged step table names itself when the run is opened; the others open whole.
    let err = format!("{:#}", store.load(&recs[1].id).unwrap_err());
    assert!(err.contains("steps.parquet"), "{err}");
    assert_eq!(store.load(&recs[2].id).unwrap(), recs[2]);
    // The CLI lists the good ones, warns about the rest by name, and exits 0.
    let out = funnel(store.root())
        .args(["sessions", "list"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains(&recs[0].id) && stderr.contains(&newer.id),
        "{stderr}"
    );
    assert_eq!(
        String::from_utf8_lossy(&out.stdout)
            .lines()
            .filter(|l| l.starts_with("20"))
            .count(),
        3
    );
}

/// SIGKILL a `funnel run` at many moments, the save included: the store never holds a
/// partial session, and everything it lists opens whole.
#[test]
fn kill_9_while_saving_leaves_a_whole_session_or_none() {
    let dir = tempfile::tempdir().unwrap();
    let log = small_log(dir.path(), 8, false);
    let store_dir = dir.path().join("store");
    // How long one run takes here, to spread the kills over all of it.
    let t = std::time::Instant::now();
    let out = funnel(&store_dir)
        .args(["run", "--particles", "200"])
        .arg(&log)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let whole = t.elapsed().as_micros() as u64;
    let mut state = 0x2545F4914F6CDD1Du64;
    let mut finished = 1;
    for i in 0..40u64 {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        // The second half of the run's time, where the save is, gets most of the kills.
        let at = if i % 4 == 0 {
            state % whole
        } else {
            whole / 2 + state % (whole / 2 + whole / 4)
        };
        let mut child = funnel(&store_dir)
            .args(["run", "--particles", "200", "--seed"])
            .arg(i.to_string())
            .arg(&log)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(std::time::Duration::from_micros(at));
        let _ = child.kill();
        if child.wait().unwrap().success() {
            finished += 1;
        }
    }
    let store = Store::new(&store_dir);
    let listing = store.list().unwrap();
    assert!(listing.problems.is_empty(), "{:?}", listing.problems);
    assert!(
        listing.runs.len() >= finished,
        "every run that exited 0 is stored"
    );
    for r in &listing.runs {
        let full = store.load(&r.id).unwrap();
        assert_eq!(full.steps.len(), full.summary.samples);
    }
    eprintln!(
        "{} whole sessions, {} unfinished saves left by kills",
        listing.runs.len(),
        listing.unfinished
    );
    assert!(
        listing.unfinished > 0,
        "no kill landed while saving: the test did not test the save"
    );
    // `sessions clean` with age 0 clears the leftovers; the listing is unchanged.
    let n = store.clean(std::time::Duration::ZERO).unwrap();
    assert_eq!(n, listing.unfinished);
    assert_eq!(store.list().unwrap().runs.len(), listing.runs.len());
}

#[test]
fn concurrent_sweeps_into_one_store_lose_nothing_and_a_rerun_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let log = small_log(dir.path(), 5, false);
    let store_dir = dir.path().join("store");
    let sweep = |seeds: &str| {
        funnel(&store_dir)
            .args([
                "sweep",
                "--particles",
                "40",
                "--jobs",
                "2",
                "--seeds",
                seeds,
            ])
            .arg(&log)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap()
    };
    let (a, b) = (sweep("1..8"), sweep("5..12"));
    for c in [a, b] {
        let out = c.wait_with_output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let store = Store::new(&store_dir);
    let listing = store.list().unwrap();
    assert!(listing.problems.is_empty() && listing.unfinished == 0);
    let mut seeds: Vec<u64> = listing.runs.iter().map(|r| r.spec.seed).collect();
    seeds.sort();
    seeds.dedup();
    assert_eq!(
        seeds,
        (1..=12).collect::<Vec<_>>(),
        "every seed of both sweeps is stored"
    );
    for r in &listing.runs {
        assert!(r.tags.contains(&"sweep".to_string()));
        store.load(&r.id).unwrap();
    }
    // Run again: nothing is redone.
    let before = listing.runs.len();
    let out = funnel(&store_dir)
        .args(["sweep", "--particles", "40", "--seeds", "1..12", "--json"])
        .arg(&log)
        .output()
        .unwrap();
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["ran"], 0);
    assert_eq!(v["already_done"], 12);
    assert_eq!(store.list().unwrap().runs.len(), before);
}

#[test]
fn a_killed_sweep_resumes_and_shards_merge_into_the_full_sweep() {
    let dir = tempfile::tempdir().unwrap();
    let log = small_log(dir.path(), 5, false);
    let full = dir.path().join("full");
    let mut child = funnel(&full)
        .args([
            "sweep",
            "--particles",
            "40",
            "--jobs",
            "1",
            "--seeds",
            "0..9",
        ])
        .arg(&log)
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Kill it once some runs are stored.
    let store = Store::new(&full);
    let t = std::time::Instant::now();
    while store.list().unwrap().runs.len() < 3 && t.elapsed().as_secs() < 60 {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let stored = store.list().unwrap().runs.len();
    assert!(stored >= 3);
    let out = funnel(&full)
        .args(["sweep", "--particles", "40", "--seeds", "0..9", "--json"])
        .arg(&log)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["already_done"].as_u64().unwrap() as usize, stored);
    assert_eq!(v["ran"].as_u64().unwrap() as usize, 10 - stored);
    let keys = |s: &Store| {
        let mut k: Vec<String> = s
            .list()
            .unwrap()
            .runs
            .iter()
            .map(|r| r.spec.key())
            .collect();
        k.sort();
        k
    };
    assert_eq!(keys(&store).len(), 10, "no run twice");
    // Three shards into three stores, gathered by copying their runs/ folders.
    let gathered = dir.path().join("gathered");
    for i in 1..=3 {
        let shard = dir.path().join(format!("shard{i}"));
        let out = funnel(&shard)
            .args(["sweep", "--particles", "40", "--seeds", "0..9", "--shard"])
            .arg(format!("{i}/3"))
            .arg(&log)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        for e in std::fs::read_dir(shard.join("runs")).unwrap() {
            let e = e.unwrap();
            let dest = gathered.join("runs").join(e.file_name());
            std::fs::create_dir_all(&dest).unwrap();
            for f in std::fs::read_dir(e.path()).unwrap() {
                let f = f.unwrap();
                std::fs::copy(f.path(), dest.join(f.file_name())).unwrap();
            }
        }
    }
    assert_eq!(
        keys(&Store::new(&gathered)),
        keys(&store),
        "the shards together are the sweep"
    );
    // Same job, same figures, on any machine.
    let by_key = |s: &Store| -> std::collections::BTreeMap<String, f64> {
        s.list()
            .unwrap()
            .runs
            .iter()
            .map(|r| (r.spec.key(), r.summary.n_eff.mean))
            .collect()
    };
    assert_eq!(by_key(&Store::new(&gathered)), by_key(&store));
    let out = funnel(&full)
        .args(["sweep", "--shard", "4/3", "--seeds", "0"])
        .arg(&log)
        .output()
        .unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("--shard"));
}

#[test]
fn compare_groups_runs_and_tests_the_difference_over_pairs() {
    let dir = tempfile::tempdir().unwrap();
    let log = small_log(dir.path(), 6, false);
    let store_dir = dir.path().join("store");
    for n in ["30", "200"] {
        let out = funnel(&store_dir)
            .args(["sweep", "--particles", n, "--seeds", "1..6"])
            .arg(&log)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let runs = Store::new(&store_dir).list().unwrap().runs;
    assert_eq!(runs.len(), 12);
    let c = compare::compare(&runs, &[compare::By::Particles]).unwrap();
    assert_eq!(
        c.groups
            .iter()
            .map(|g| g.group.as_str())
            .collect::<Vec<_>>(),
        vec!["30", "200"]
    );
    let small: Vec<f64> = runs
        .iter()
        .filter(|r| r.spec.particles == 30)
        .map(|r| r.summary.n_eff.mean)
        .collect();
    let mean = small.iter().sum::<f64>() / 6.0;
    let g = &c.groups[0].metrics["n_eff_mean"];
    assert!((g.mean - mean).abs() < 1e-12 && g.count == 6);
    // N_eff grows with N in every pair: 6 of 6 pairs, sign test p = 2/64.
    let d = &c.difference["n_eff_mean"];
    assert_eq!((d.pairs, d.a_higher, d.b_higher), (6, 0, 6));
    assert!((d.sign_test_p.unwrap() - 0.03125).abs() < 1e-12 && d.holds);
    // The CLI's JSON is the same comparison; csv and markdown carry the same figures.
    let out = funnel(&store_dir)
        .args(["compare", "--by", "N", "--format", "json"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(
        v["groups"][0]["metrics"]["n_eff_mean"]["mean"]
            .as_f64()
            .unwrap(),
        g.mean
    );
    assert_eq!(v["difference"]["n_eff_mean"]["holds"], true);
    let csv = String::from_utf8(
        funnel(&store_dir)
            .args(["compare", "--by", "N", "--format", "csv"])
            .output()
            .unwrap()
            .stdout,
    )
    .unwrap();
    assert!(
        csv.lines()
            .any(|l| l.starts_with(&format!("group,30,n_eff_mean,{},", g.mean))),
        "{csv}"
    );
    let md = String::from_utf8(
        funnel(&store_dir)
            .args([
                "compare", "--by", "N", "--format", "markdown", "--seed", "1",
            ])
            .output()
            .unwrap()
            .stdout,
    )
    .unwrap();
    assert!(
        md.starts_with("| metric |") && md.contains("30 (1 runs)"),
        "{md}"
    );
    let out = funnel(&store_dir)
        .args(["compare", "--by", "colour"])
        .output()
        .unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("--by"));
}

#[test]
fn exports_carry_the_stored_figures() {
    let dir = tempfile::tempdir().unwrap();
    let log = small_log(dir.path(), 5, false);
    let store_dir = dir.path().join("store");
    let out = funnel(&store_dir)
        .args(["run", "--particles", "80"])
        .arg(&log)
        .output()
        .unwrap();
    assert!(out.status.success());
    let store = Store::new(&store_dir);
    let rec = store.load(&store.resolve("last").unwrap()).unwrap();
    let ex = |what: &str, format: &str, name: &str| -> PathBuf {
        let p = dir.path().join(name);
        let out = funnel(&store_dir)
            .args([
                "export", "last", "--what", what, "--format", format, "--out",
            ])
            .arg(&p)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{what} {format}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        p
    };
    let csv = std::fs::read_to_string(ex("steps", "csv", "steps.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), rec.steps.len() + 1);
    assert_eq!(lines[0].split(',').count(), 4 + rec.joints.len() + 2);
    assert!(lines[0].contains("goal_r_elbow_flex_joint"));
    let first: Vec<&str> = lines[1].split(',').collect();
    assert_eq!(first[2].parse::<f64>().unwrap(), rec.steps[0].n_eff);
    let df = funnel::session::read_parquet(&ex("controllers", "parquet", "c.parquet")).unwrap();
    assert_eq!(df.height(), rec.controllers.len());
    let py = std::fs::read_to_string(ex("program", "python", "p.py")).unwrap();
    assert_eq!(py, rec.program_text);
    let trace: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(ex("trace", "json", "t.json")).unwrap())
            .unwrap();
    assert_eq!(trace.as_array().unwrap().len(), rec.trace.len());
    // MCAP: three channels, a message per step on the log's own stamps.
    let m = ex("trace", "mcap", "run.mcap");
    let info = funnel::log::describe(&m, &LoadOptions::default()).unwrap();
    for topic in [
        export::N_EFF_TOPIC,
        export::CONTROLLER_TOPIC,
        export::SYMBOL_TOPIC,
    ] {
        let c = info.channels.iter().find(|c| c.topic == topic).unwrap();
        assert_eq!(c.count as usize, rec.steps.len(), "{topic}");
    }
    let log_info = funnel::log::describe(&log, &LoadOptions::default()).unwrap();
    assert_eq!(info.start_ns, Some(rec.steps[0].stamp_ns));
    assert!(log_info.start_ns.unwrap() <= rec.steps[0].stamp_ns);
    // Bad requests name what was wrong and write nothing.
    let bad = dir.path().join("bad.csv");
    let out = funnel(&store_dir)
        .args([
            "export", "last", "--what", "program", "--format", "csv", "--out",
        ])
        .arg(&bad)
        .output()
        .unwrap();
    assert!(
        !out.status.success() && String::from_utf8_lossy(&out.stderr).contains("python or json")
    );
    assert!(!bad.exists());
    let out = funnel(&store_dir)
        .args(["export", "nosuchrun", "--out", "-"])
        .output()
        .unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("nosuchrun"));
    // `--out -` writes any export to standard output, the same bytes as the file.
    for (what, format) in [("trace", "csv"), ("steps", "parquet"), ("trace", "mcap")] {
        let file = dir.path().join(format!("o.{format}"));
        let to_file = funnel(&store_dir)
            .args([
                "export", "last", "--what", what, "--format", format, "--out",
            ])
            .arg(&file)
            .output()
            .unwrap();
        assert!(
            to_file.status.success(),
            "{}",
            String::from_utf8_lossy(&to_file.stderr)
        );
        let piped = funnel(&store_dir)
            .args([
                "export", "last", "--what", what, "--format", format, "--out", "-",
            ])
            .output()
            .unwrap();
        assert!(
            piped.status.success() && piped.stderr.is_empty(),
            "{format}"
        );
        assert_eq!(
            piped.stdout,
            std::fs::read(&file).unwrap(),
            "{what} as {format}"
        );
    }
}

/// Listing reads the index beside the runs, and the index never hides what the runs
/// folder holds: new, removed, rewritten and damaged sessions all show as they are, and
/// a damaged or missing index only makes the listing read the tables again.
#[test]
fn the_store_index_follows_the_sessions_and_a_bad_index_costs_nothing() {
    use funnel::session::index::{Index, INDEX_FILE};
    let dir = tempfile::tempdir().unwrap();
    let log = small_log(dir.path(), 2, false);
    let store = Store::new(dir.path().join("store"));
    let mut ids = vec![];
    for seed in 0..3 {
        let r = record_of(&log, 30, seed);
        store.save(&r).unwrap();
        ids.push(r.id);
    }
    let first = store.list().unwrap();
    assert_eq!(first.runs.len(), 3);
    let index = Index::read(&store.root().join(INDEX_FILE));
    assert_eq!(index.entries.len(), 3, "the listing wrote the index");
    assert!(index.entries.iter().all(|e| e.run.is_some()));
    // From the index: the same rows as from the tables.
    assert_eq!(store.list().unwrap().runs, first.runs);
    // Rows in the index are what listing returns: change one there and it shows,
    // proving the tables were not read...
    let mut doctored = Index::read(&store.root().join(INDEX_FILE));
    doctored.entries[0].run.as_mut().unwrap().tags = vec!["from-the-index".into()];
    assert!(doctored.write(store.root()));
    assert!(store
        .list()
        .unwrap()
        .runs
        .iter()
        .any(|r| r.tags == ["from-the-index"]));
    // ...until its table changes (size or time), when the table is read again.
    let run_table = store
        .session_dir(&doctored.entries[0].id)
        .join("run.parquet");
    let bytes = std::fs::read(&run_table).unwrap();
    std::thread::sleep(std::time::Duration::from_millis(20));
    std::fs::write(&run_table, &bytes).unwrap();
    assert_eq!(store.list().unwrap().runs, first.runs);
    // A new run, a removed run.
    let extra = record_of(&log, 30, 7);
    store.save(&extra).unwrap();
    store.remove(&ids[1]).unwrap();
    let now = store.list().unwrap();
    let listed: Vec<&str> = now.runs.iter().map(|r| r.id.as_str()).collect();
    assert_eq!(listed.len(), 3);
    assert!(listed.contains(&extra.id.as_str()) && !listed.contains(&ids[1].as_str()));
    assert_eq!(Index::read(&store.root().join(INDEX_FILE)).entries.len(), 3);
    // A damaged session is reported every time, even with an index.
    std::fs::write(store.session_dir(&ids[2]).join("run.parquet"), b"garbage").unwrap();
    for _ in 0..2 {
        let l = store.list().unwrap();
        assert_eq!(l.runs.len(), 2);
        assert_eq!(l.problems.len(), 1, "{:?}", l.problems);
    }
    // Traces come back whole from the index's columns.
    let indexed = Index::read(&store.root().join(INDEX_FILE));
    // (The damaged session's entry holds no row.)
    let held: Vec<_> = indexed
        .entries
        .iter()
        .filter_map(|e| e.run.as_ref())
        .collect();
    assert_eq!(held.len(), 2);
    for run in held {
        assert!(!run.trace.is_empty());
        assert!(now.runs.iter().any(|r| r == run));
    }
    // One damaged line: the whole index is set aside and written again.
    let text = std::fs::read_to_string(store.root().join(INDEX_FILE)).unwrap();
    let cut = text.replacen("\"symbol\":[", "\"symbol\":[99,", 1);
    assert_ne!(cut, text);
    std::fs::write(store.root().join(INDEX_FILE), cut).unwrap();
    assert!(Index::read(&store.root().join(INDEX_FILE))
        .entries
        .is_empty());
    assert_eq!(store.list().unwrap().runs, store.list().unwrap().runs);
    // A damaged index: the listing is the same, and the index is written again.
    std::fs::write(store.root().join(INDEX_FILE), b"{not json").unwrap();
    let l = store.list().unwrap();
    assert_eq!(l.runs.len(), 2);
    assert_eq!(Index::read(&store.root().join(INDEX_FILE)).entries.len(), 3);
}

#[test]
fn an_mcap_export_beside_the_log_shows_the_controllers_on_its_timeline() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("demo.mcap");
    std::fs::copy(common::fixture_log(), &log).unwrap();
    let store_dir = dir.path().join("store");
    let ok = |c: &mut Command| {
        let out = c.output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    ok(funnel(&store_dir).args(["run", log.to_str().unwrap(), "--particles", "200"]));
    let rec = Store::new(&store_dir).list().unwrap().runs.pop().unwrap();
    let rec = Store::new(&store_dir).load(&rec.id).unwrap();
    let out = dir.path().join("with-log.mcap");
    ok(funnel(&store_dir)
        .args(["export", "last", "--format", "mcap", "--with-log", "--out"])
        .arg(&out));
    let info = funnel::log::describe(&out, &LoadOptions::default()).unwrap();
    let log_info = funnel::log::describe(&log, &LoadOptions::default()).unwrap();
    for c in &log_info.channels {
        let copied = info.channels.iter().find(|x| x.topic == c.topic).unwrap();
        assert_eq!(
            (copied.count, &copied.schema),
            (c.count, &c.schema),
            "{}",
            c.topic
        );
    }
    let segments = info
        .channels
        .iter()
        .find(|c| c.topic == export::SEGMENT_TOPIC)
        .unwrap();
    assert_eq!(segments.count as usize, rec.controllers.len());
    // The copy is still the demonstration it was.
    let a = funnel::log::load_demo(&log, &LoadOptions::default()).unwrap();
    let b = funnel::log::load_demo(&out, &LoadOptions::default()).unwrap();
    assert_eq!(a.positions, b.positions);
    // A log changed since the run is refused, and nothing is written.
    let mut bytes = std::fs::read(&log).unwrap();
    let at = bytes.len() / 2;
    bytes[at] ^= 1;
    std::fs::write(&log, bytes).unwrap();
    let again = dir.path().join("again.mcap");
    let res = funnel(&store_dir)
        .args(["export", "last", "--format", "mcap", "--with-log", "--out"])
        .arg(&again)
        .output()
        .unwrap();
    assert!(!res.status.success());
    assert!(String::from_utf8_lossy(&res.stderr).contains("has changed since run"));
    assert!(!again.exists());
}
