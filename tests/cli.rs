mod common;

use common::fixture_log as fixture;
use std::process::{Command, Stdio};

fn funnel() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_funnel"));
    c.env("NO_COLOR", "1");
    // Runs save sessions: into a scratch store, never the repository's sessions/.
    c.env(
        "FUNNEL_SESSIONS",
        std::env::temp_dir().join(format!("funnel-cli-test-{}", std::process::id())),
    );
    c
}

#[test]
fn every_command_has_help() {
    for args in [
        vec![],
        vec!["simulate"],
        vec!["simulate", "inspection"],
        vec!["simulate", "tower"],
        vec!["simulate", "suite"],
        vec!["info"],
        vec!["run"],
        vec!["eval"],
        vec!["dataset"],
        vec!["train"],
        vec!["saliency"],
        vec!["baseline", "lgs"],
        vec!["induce"],
        vec!["config"],
        vec!["sessions"],
        vec!["sessions", "list"],
        vec!["sessions", "show"],
        vec!["sessions", "rm"],
        vec!["sessions", "clean"],
        vec!["compare"],
        vec!["sweep"],
        vec!["export"],
        vec!["tui"],
        vec!["ground"],
        vec!["execute"],
        vec!["completions"],
    ] {
        let mut a = args.clone();
        a.push("--help");
        let out = funnel().args(&a).output().unwrap();
        assert!(out.status.success(), "{a:?}");
        assert!(
            String::from_utf8_lossy(&out.stdout).contains("Usage"),
            "{a:?}"
        );
    }
}

#[test]
fn errors_go_to_stderr_with_a_nonzero_exit() {
    let out = funnel()
        .args(["info", "/definitely/not/here.mcap"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(out.stdout.is_empty());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.starts_with("error:") && err.contains("/definitely/not/here.mcap"),
        "{err}"
    );

    let mut child = funnel()
        .args(["induce", "-"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    use std::io::Write;
    child.stdin.take().unwrap().write_all(b"1, 2, x").unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("item 3 ('x')"));
}

#[test]
fn simulate_info_run_and_induce_end_to_end() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("d.mcap");
    let out = funnel()
        .args([
            "simulate",
            "inspection",
            "--moves",
            "5",
            "--seed",
            "1",
            "--out",
        ])
        .arg(&log)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );

    let out = funnel()
        .args(["info", "--json"])
        .arg(&log)
        .output()
        .unwrap();
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["modelled_joints"].as_array().unwrap().len(), 8);
    assert!(v["demonstration_problem"].is_null());

    let out = funnel()
        .args(["run", "--no-save", "--particles", "100", "--json"])
        .arg(&log)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["spec"]["particles"], 100);
    assert_eq!(v["schema_version"], 1);
    assert!(v["program_text"]
        .as_str()
        .unwrap()
        .contains("def execute(c):"));
    assert_eq!(v["score"]["true_boundaries"], 4);
    assert!(v["summary"]["n_eff"]["mean"].as_f64().unwrap() > 1.0);
    assert_eq!(
        v["steps"].as_array().unwrap().len(),
        v["summary"]["samples"].as_u64().unwrap() as usize
    );
    let again = funnel()
        .args(["run", "--no-save", "--particles", "100", "--json"])
        .arg(&log)
        .output()
        .unwrap();
    let w: serde_json::Value = serde_json::from_slice(&again.stdout).unwrap();
    assert_eq!(v["steps"], w["steps"], "same seed, same run");
    assert_eq!(v["trace"], w["trace"]);
    assert_eq!(v["controllers"], w["controllers"]);
    // Whatever the thread count (linfa's K-means runs on rayon).
    let mut outputs = Vec::new();
    for threads in ["1", "4"] {
        let out = funnel()
            .env("RAYON_NUM_THREADS", threads)
            .args(["run", "--no-save", "--particles", "100", "--json"])
            .arg(&log)
            .output()
            .unwrap();
        let mut v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        for volatile in ["timings", "id", "created_ms"] {
            v.as_object_mut().unwrap().remove(volatile);
        }
        outputs.push(v);
    }
    assert_eq!(outputs[0], outputs[1]);

    let mut child = funnel()
        .args(["induce", "--format", "json"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    use std::io::Write;
    child
        .stdin
        .take()
        .unwrap()
        .write_all(b"1 2 1 2 1 2")
        .unwrap();
    let out = child.wait_with_output().unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v[0]["type"], "loop");
    assert_eq!(v[0]["count"], 3);

    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "particles = 0").unwrap();
    let out = funnel()
        .args(["run", "--config"])
        .arg(&bad)
        .arg(&log)
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("particles"));
}

#[test]
fn eval_prints_rows_and_breakdowns_and_json() {
    let dir = tempfile::tempdir().unwrap();
    let suite = dir.path().join("suite");
    let out = funnel()
        .args([
            "simulate", "suite", "--split", "heldout", "--count", "3", "--towers", "1", "--arms",
            "2", "--humans", "2", "--out",
        ])
        .arg(&suite)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = funnel()
        .args(["eval", "--particles", "100"])
        .arg(&suite)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        text.lines().filter(|l| l.contains(".mcap")).count(),
        8,
        "{text}"
    );
    for group in [
        "all ",
        "rate ",
        "noise ",
        "tower ",
        "arm-lag ",
        "arm-minjerk ",
        "arm-teleop ",
        "arm-mouse ",
    ] {
        assert!(
            text.lines().any(|l| l.starts_with(group)),
            "{group}: {text}"
        );
    }
    let out = funnel()
        .args(["eval", "--json", "--particles", "100", "--jobs", "1"])
        .arg(&suite)
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["rows"].as_array().unwrap().len(), 8);
    assert_eq!(v["total"]["demos"], 8);
    // Each row says how many controllers were found against the true visits.
    for row in v["rows"].as_array().unwrap() {
        assert!(row["controllers"].as_u64().unwrap() >= 1, "{row}");
        assert!(row["true_controllers"].as_u64().unwrap() >= 1, "{row}");
    }
    assert!(v["total"]["controllers_close"].as_u64().is_some());
    // A log without ground truth is skipped with the reason; with nothing left, exit 1.
    let bare = dir.path().join("bare.mcap");
    std::fs::write(&bare, b"not an mcap").unwrap();
    let out = funnel().arg("eval").arg(&bare).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("bare.mcap"));
    // Bad simulator settings name the flag.
    let out = funnel()
        .args(["simulate", "inspection", "--goals", "12", "--out"])
        .arg(dir.path().join("x.mcap"))
        .output()
        .unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("--goals"));
}

#[test]
fn baseline_segmentations_plot_on_one_time_axis() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("demo.mcap");
    let out = funnel()
        .args([
            "simulate",
            "inspection",
            "--moves",
            "6",
            "--no-images",
            "--out",
        ])
        .arg(&log)
        .output()
        .unwrap();
    assert!(out.status.success());
    let svg = dir.path().join("seg.svg");
    let out = funnel()
        .args(["baseline", "lgs", "--form", "velocity", "--plot"])
        .arg(&svg)
        .arg(&log)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&svg).unwrap();
    for row in ["ground truth", "Funnel (K = ", "LGS Velocity (K = "] {
        assert!(text.contains(row), "{row}");
    }
    // Ground truth has the simulator's 6 moves.
    assert!(text.contains(">6 segments,"), "{text}");
}

#[test]
fn shell_completions_cover_the_commands() {
    for shell in ["bash", "zsh", "fish"] {
        let out = funnel().args(["completions", shell]).output().unwrap();
        assert!(
            out.status.success(),
            "{shell}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = String::from_utf8(out.stdout).unwrap();
        for command in ["simulate", "execute", "ground", "sessions"] {
            assert!(text.contains(command), "{shell} completion lacks {command}");
        }
    }
    let out = funnel().args(["completions", "tcsh"]).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("possible values"));
}

#[test]
fn library_errors_name_settings_and_the_cli_adds_the_flag() {
    // The library speaks of load options and settings, never of flags (the workbench's
    // `:` commands have none)...
    let e = funnel::log::TopicOverrides::parse(&["bogus=/x".to_string()]).unwrap_err();
    assert!(
        e.to_string().contains("load option `topics`") && !e.to_string().contains("--"),
        "{e}"
    );
    let e = funnel::inference::Config::default()
        .with_overrides(&["particles".into()])
        .unwrap_err();
    assert!(!e.to_string().contains("--"), "{e}");
    // ...and the command line says which flag that is.
    let out = funnel()
        .args(["info", "--topic", "bogus=/x"])
        .arg(fixture())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(
        err.contains("hint: on the command line: --topic ROLE=TOPIC"),
        "{err}"
    );
    // The errors carry their setting as data: the hint is that setting's own flag.
    let e = funnel::inference::Config {
        particles: 0,
        ..Default::default()
    }
    .check()
    .unwrap_err();
    assert_eq!(e.key, "particles");
    let hint = |args: &[&str]| {
        let out = funnel().args(args).output().unwrap();
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr).to_string();
        err.lines()
            .find_map(|l| l.strip_prefix("hint: on the command line: "))
            .map(str::to_string)
            .unwrap_or_else(|| panic!("no hint in: {err}"))
    };
    let log = fixture();
    let log = log.to_str().unwrap();
    assert_eq!(
        hint(&["run", log, "--no-save", "--particles", "0"]),
        "--particles N"
    );
    assert_eq!(
        hint(&["run", log, "--no-save", "--set", "peaks.dip_fraction=2"]),
        "--set peaks.dip_fraction=VALUE (or --config FILE)"
    );
    assert_eq!(
        hint(&["run", log, "--no-save", "--camera-pose", "1,2"]),
        "--camera-pose x,y,z,qx,qy,qz,qw"
    );
    // A simulator option is named by its flag in the message itself.
    let out = funnel()
        .args(["simulate", "arm", "--rate", "5", "--out"])
        .arg(std::env::temp_dir().join("funnel-never-written.mcap"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("error: --rate: rate_hz must be"), "{err}");
}

/// A run too large for memory stops before it allocates, saying what it would take and
/// how many particles fit; a bad size names the flag.
#[test]
fn a_run_that_would_not_fit_in_memory_is_refused_with_the_estimate() {
    let log = fixture();
    let started = std::time::Instant::now();
    let out = funnel()
        .args([
            "run",
            log.to_str().unwrap(),
            "--no-save",
            "--particles",
            "100000000",
        ])
        .args(["--memory-limit", "2G"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(
        err.contains("100000000 particles") && err.contains("needs about"),
        "{err}"
    );
    assert!(err.contains("memory limit given"), "{err}");
    let fits: usize = err
        .split("at most ")
        .nth(1)
        .and_then(|t| t.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no particle count in: {err}"));
    assert!((1_000_000..20_000_000).contains(&fits), "{fits}");
    // The count that fits travels with the error, and the hint gives it as a flag.
    assert!(
        err.contains(&format!(
            "hint: on the command line: --particles {fits} (or --memory-limit SIZE)"
        )),
        "{err}"
    );
    // Not a hang on the way: the refusal comes well before any filter step would.
    assert!(started.elapsed() < std::time::Duration::from_secs(30));
    // (That the count it gives does fit is checked in pipeline::memory's own tests.)
    let out = funnel()
        .args([
            "run",
            log.to_str().unwrap(),
            "--no-save",
            "--memory-limit",
            "lots",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("--memory-limit") && err.contains("not a size"),
        "{err}"
    );
}
