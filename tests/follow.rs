//! Following a log while it is written: a writer process and a follower process, and the
//! followed result against the batch run of the finished file.

use std::path::Path;
use std::process::{Command, Stdio};

fn funnel(store: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_funnel"));
    c.env("NO_COLOR", "1").env("FUNNEL_SESSIONS", store);
    c
}

/// A run's record without what differs between any two runs (its id, when it was made,
/// how long the stages took).
fn comparable(json: &[u8]) -> serde_json::Value {
    let mut v: serde_json::Value = serde_json::from_slice(json).expect("a JSON record");
    let o = v.as_object_mut().expect("an object");
    for k in ["id", "created_ms", "timings"] {
        assert!(o.remove(k).is_some(), "records have {k}");
    }
    v
}

fn run_ok(c: &mut Command) -> std::process::Output {
    let out = c.output().expect("funnel runs");
    assert!(
        out.status.success(),
        "{:?} failed: {}",
        c,
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Start `funnel run --follow` on `log`, saving into `store`, with `extra` arguments.
fn follower(store: &Path, log: &Path, extra: &[&str]) -> std::process::Child {
    funnel(store)
        .args([
            "run",
            "--follow",
            "--json",
            "--poll-ms",
            "20",
            "--quiet-after",
            "30",
        ])
        .arg(log)
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the follower starts")
}

fn saved_record(store: &Path) -> serde_json::Value {
    let out = run_ok(funnel(store).args(["sessions", "show", "last", "--json"]));
    comparable(&out.stdout)
}

#[test]
fn a_followed_recording_gives_the_batch_result_of_the_finished_file() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("live.mcap");
    let (followed_store, batch_store) = (dir.path().join("followed"), dir.path().join("batch"));
    // The follower starts first and waits for the file to appear, as it would for a
    // recorder started after it.
    let follow = follower(&followed_store, &log, &[]);
    let writer = run_ok(
        funnel(&batch_store)
            .args([
                "simulate",
                "inspection",
                "--realtime",
                "--speed",
                "15",
                "--out",
            ])
            .arg(&log),
    );
    assert!(String::from_utf8_lossy(&writer.stdout).contains("wrote"));
    let followed = follow.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&followed.stderr);
    assert!(followed.status.success(), "follower failed: {err}");
    // It explained the log while it grew, not only at the end.
    let live_controllers = err.matches("confirmed (explained to").count();
    assert!(
        live_controllers >= 10,
        "{live_controllers} controllers confirmed live:\n{err}"
    );
    let chunks: usize = err
        .split(" over ")
        .nth(1)
        .and_then(|s| s.split(' ').next())
        .and_then(|n| n.parse().ok())
        .expect("the follower reports its lag");
    assert!(chunks >= 3, "{chunks} chunks explained live:\n{err}");
    assert!(err.contains("the writer closed the log"), "{err}");

    let batch = run_ok(funnel(&batch_store).args(["run", "--json"]).arg(&log));
    let followed_record = comparable(&followed.stdout);
    assert_eq!(followed_record, comparable(&batch.stdout));
    assert_eq!(followed_record["summary"]["k"], 5);
    // The saved sessions are the same too.
    assert_eq!(saved_record(&followed_store), saved_record(&batch_store));
}

/// Copy `from` to `to` in uneven pieces with pauses, as a recorder's writes would land
/// (pieces end inside records and chunks); a separate process, like a real writer.
fn replay(from: &Path, to: &Path, pieces: usize, seconds: f64) -> std::process::Child {
    let script = r#"
import sys, time
src, dst, pieces, seconds = sys.argv[1], sys.argv[2], int(sys.argv[3]), float(sys.argv[4])
data = open(src, 'rb').read()
cuts = sorted(set([0, len(data)] + [(i * 7919 * 104729) % len(data) for i in range(1, pieces)]))
with open(dst, 'wb') as f:
    for a, b in zip(cuts, cuts[1:]):
        f.write(data[a:b]); f.flush()
        time.sleep(seconds / pieces)
"#;
    Command::new("python3")
        .args(["-c", script])
        .arg(from)
        .arg(to)
        .arg(pieces.to_string())
        .arg(seconds.to_string())
        .spawn()
        .expect("python3 runs the writer")
}

#[test]
fn a_followed_demo_with_images_gives_the_batch_result_with_the_attribution_prior() {
    let dir = tempfile::tempdir().unwrap();
    let suite = dir.path().join("suite");
    let store = dir.path().join("store");
    // Held-out suite demo 9 has camera images.
    run_ok(
        funnel(&store)
            .args(["simulate", "suite", "--split", "heldout", "--count", "10"])
            .args(["--towers", "0", "--arms", "0", "--out"])
            .arg(&suite),
    );
    let finished = std::fs::read_dir(&suite)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.file_name().unwrap().to_string_lossy().starts_with("009-"))
        .expect("demo 9");
    let log = dir.path().join("growing.mcap");
    let cache = dir.path().join("cache");
    let args = ["--prior", "attribution", "--particles", "200", "--no-save"];
    let follow = follower(
        &store,
        &log,
        &[&args[..], &["--saliency-cache", cache.to_str().unwrap()]].concat(),
    );
    let mut writer = replay(&finished, &log, 40, 4.0);
    assert!(writer.wait().unwrap().success());
    let followed = follow.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&followed.stderr);
    assert!(followed.status.success(), "follower failed: {err}");
    assert!(err.contains("the writer closed the log"), "{err}");
    // The maps made while following were kept and read back for the final run.
    assert!(
        err.contains("saliency maps made while following in"),
        "{err}"
    );

    // The batch run makes its maps afresh.
    let batch = run_ok(
        funnel(&store)
            .args(["run", "--json", "--no-saliency-cache"])
            .args(args)
            .arg(&log),
    );
    assert_eq!(
        std::fs::read(&log).unwrap(),
        std::fs::read(&finished).unwrap()
    );
    assert_eq!(comparable(&followed.stdout), comparable(&batch.stdout));
}

#[test]
fn a_log_that_stops_growing_without_a_footer_is_finished_with_a_note() {
    let dir = tempfile::tempdir().unwrap();
    let whole = std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/fixtures/inspection.mcap"
    ))
    .unwrap();
    let log = dir.path().join("cut.mcap");
    // Two thirds of the file, ending inside a chunk.
    std::fs::write(&log, &whole[..whole.len() * 2 / 3]).unwrap();
    let out = funnel(dir.path())
        .args([
            "run",
            "--follow",
            "--no-save",
            "--quiet-after",
            "1",
            "--poll-ms",
            "20",
        ])
        .arg(&log)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("without a footer"), "{text}");
    assert!(text.contains("unfinished record"), "{text}");
    assert!(text.contains("program:"), "{text}");
    // A batch run on the same bytes refuses them: the file is truncated.
    let batch = funnel(dir.path())
        .args(["run", "--no-save"])
        .arg(&log)
        .output()
        .unwrap();
    assert!(!batch.status.success());
    assert!(String::from_utf8_lossy(&batch.stderr).contains("truncated"));
}

#[test]
fn a_rosbag2_folder_is_followed_until_the_recorder_writes_its_metadata() {
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("store");
    let bag = dir.path().join("bag");
    let follow = follower(&store, &bag, &["--no-save"]);
    std::thread::sleep(std::time::Duration::from_millis(200));
    std::fs::create_dir(&bag).unwrap();
    let fixture = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/inspection.mcap");
    let mut writer = replay(&fixture, &bag.join("bag_0.mcap"), 20, 2.0);
    assert!(writer.wait().unwrap().success());
    // The file has its footer, but rosbag2 may split the bag into another file: the
    // follower waits for the metadata that ends a recording.
    std::thread::sleep(std::time::Duration::from_millis(2000));
    let mut follow = follow;
    assert!(
        follow.try_wait().unwrap().is_none(),
        "the follower stopped before the metadata was written"
    );
    std::fs::write(
        bag.join("metadata.yaml"),
        "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: mcap\n  relative_file_paths:\n    - bag_0.mcap\n",
    )
    .unwrap();
    let followed = follow.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&followed.stderr);
    assert!(followed.status.success(), "follower failed: {err}");
    assert!(err.contains("the writer closed the log"), "{err}");
    let batch = run_ok(
        funnel(&store)
            .args(["run", "--json", "--no-save"])
            .arg(&bag),
    );
    assert_eq!(comparable(&followed.stdout), comparable(&batch.stdout));
}
