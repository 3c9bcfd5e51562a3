//! Logs as users record them beyond one MCAP file: rosbag2 sqlite3 bags (Humble's default
//! storage), joint states split over messages and topics, and robots with no description.

mod common;

use funnel::log::mcap_scan::{self, LogData};
use funnel::log::{describe, load_demo, Demo, LoadOptions, TopicOverrides};
use std::path::{Path, PathBuf};
use std::sync::Arc;

fn write_bag(mcap: &Path, dir: &Path, files: usize, compress: bool) {
    let log = LogData::open(mcap).unwrap();
    funnel::log::bag_writer::write_bag(&log, dir, files, compress).unwrap();
}

fn assert_same_demo(a: &Demo, b: &Demo) {
    assert_eq!(a.joint_names, b.joint_names);
    assert_eq!(a.times, b.times);
    assert_eq!(a.positions, b.positions);
    assert_eq!(a.velocities, b.velocities);
    assert_eq!(a.images.len(), b.images.len());
    assert_eq!(
        a.truth.as_ref().map(|t| t.len()),
        b.truth.as_ref().map(|t| t.len())
    );
    assert_eq!(a.camera.is_some(), b.camera.is_some());
}

fn baseline(demo: Demo) -> funnel::pipeline::RunResult {
    let cfg = funnel::inference::Config {
        particles: 50,
        ..Default::default()
    };
    common::explain(Arc::new(demo), "baseline", &cfg, 3, 5).unwrap()
}

#[test]
fn a_sqlite3_bag_of_the_fixture_gives_the_same_demo_program_and_neff_as_its_mcap() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("bag");
    write_bag(&common::fixture_log(), &bag, 3, false);
    let from_mcap = load_demo(&common::fixture_log(), &LoadOptions::default()).unwrap();
    let from_bag = load_demo(&bag, &LoadOptions::default()).unwrap();
    assert_same_demo(&from_mcap, &from_bag);
    // Frames are read again from the databases on demand.
    let (fa, fb) = (
        from_mcap.images.frame(7).unwrap(),
        from_bag.images.frame(7).unwrap(),
    );
    assert_eq!(
        (fa.width, fa.height, &fa.rgb),
        (fb.width, fb.height, &fb.rgb)
    );
    let (ra, rb) = (baseline(from_mcap), baseline(from_bag));
    assert_eq!(
        serde_json::to_string(&ra.program).unwrap(),
        serde_json::to_string(&rb.program).unwrap()
    );
    let trace =
        |r: &funnel::pipeline::RunResult| r.reports.iter().map(|s| s.n_eff).collect::<Vec<f64>>();
    assert_eq!(trace(&ra), trace(&rb), "the same N_eff at every step");
    assert!(
        rb.score.as_ref().is_some_and(|s| s.program_matches),
        "the bag carries the truth too"
    );

    let info = describe(&bag, &LoadOptions::default()).unwrap();
    assert_eq!(info.storage, "sqlite3");
    assert_eq!(info.files.len(), 3);
    assert!(
        info.demonstration_problem.is_none(),
        "{:?}",
        info.demonstration_problem
    );
    let joints = info
        .channels
        .iter()
        .find(|c| c.topic == "/joint_states")
        .unwrap();
    assert_eq!(joints.count, from_bag_joint_messages(&bag));
}

fn from_bag_joint_messages(bag: &Path) -> u64 {
    let mut n = 0;
    for f in std::fs::read_dir(bag).unwrap() {
        let p = f.unwrap().path();
        if p.extension().is_some_and(|e| e == "db3") {
            let c = rusqlite::Connection::open(&p).unwrap();
            n += c
                .query_row(
                    "SELECT count(*) FROM messages JOIN topics ON topics.id = messages.topic_id WHERE topics.name = '/joint_states'",
                    [],
                    |r| r.get::<_, i64>(0),
                )
                .unwrap() as u64;
        }
    }
    n
}

#[test]
fn a_bag_compressed_per_message_reads_like_one_that_is_not_and_one_compressed_per_file_is_refused()
{
    let dir = tempfile::tempdir().unwrap();
    let packed = dir.path().join("packed");
    write_bag(&common::fixture_log(), &packed, 1, true);
    let a = load_demo(&common::fixture_log(), &LoadOptions::default()).unwrap();
    let b = load_demo(&packed, &LoadOptions::default()).unwrap();
    assert_same_demo(&a, &b);
    assert_eq!(
        b.images.frame(3).unwrap().rgb,
        a.images.frame(3).unwrap().rgb
    );

    let yaml = packed.join("metadata.yaml");
    let text = std::fs::read_to_string(&yaml)
        .unwrap()
        .replace("compression_mode: 'MESSAGE'", "compression_mode: 'FILE'");
    std::fs::write(&yaml, text).unwrap();
    let e = format!(
        "{:#}",
        load_demo(&packed, &LoadOptions::default()).unwrap_err()
    );
    assert!(
        e.contains("metadata.yaml") && e.contains("compressed") && e.contains("decompress"),
        "{e}"
    );
}

#[test]
fn a_single_db3_file_loads_and_a_damaged_one_is_an_error_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("bag");
    write_bag(&common::fixture_log(), &bag, 1, false);
    let db = bag.join("bag_0.db3");
    let whole = load_demo(&db, &LoadOptions::default()).unwrap();
    assert_eq!(whole.len(), common::fixture_demo().len());

    let bytes = std::fs::read(&db).unwrap();
    let mut cases: Vec<(&str, Vec<u8>)> = vec![
        ("truncated", bytes[..bytes.len() / 3].to_vec()),
        ("header only", bytes[..100].to_vec()),
    ];
    // Pages overwritten in the middle of the file (the b-tree of the messages table).
    let mut scribbled = bytes.clone();
    for b in scribbled[bytes.len() / 2..bytes.len() / 2 + 8192].iter_mut() {
        *b ^= 0x5a;
    }
    cases.push(("scribbled", scribbled));
    for (what, data) in cases {
        let path = dir.path().join(format!("{}.db3", what.replace(' ', "_")));
        std::fs::write(&path, &data).unwrap();
        match load_demo(&path, &LoadOptions::default()) {
            Ok(d) => assert!(
                d.len() < whole.len(),
                "{what}: a damaged bag cannot hold the whole demo"
            ),
            Err(e) => {
                let e = format!("{e:#}");
                assert!(e.contains(&path.display().to_string()), "{what}: {e}");
            }
        }
        // Described or refused, never a panic; what is saved beside it is untouched.
        let _ = describe(&path, &LoadOptions::default());
        assert_eq!(std::fs::read(&path).unwrap(), data);
    }
}

#[test]
#[cfg_attr(
    not(funnel_shared),
    ignore = "needs ../shared (optional: third-party samples and references)"
)]
fn the_bag_rosbags_wrote_loads_in_joint_space_without_a_description() {
    let bag = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/ros2-samples/sqlite3_bag");
    if !bag.is_dir() {
        eprintln!("skipped: {} is absent", bag.display());
        return;
    }
    let info = describe(&bag, &LoadOptions::default()).unwrap();
    assert_eq!(info.storage, "sqlite3");
    assert_eq!(info.joints_found, ["j1", "j2", "j3"]);
    let counts: Vec<(String, u64)> = info
        .channels
        .iter()
        .map(|c| (c.topic.clone(), c.count))
        .collect();
    assert!(counts.contains(&("/joint_states".into(), 10)), "{counts:?}");
    let demo = load_demo(&bag, &LoadOptions::default()).unwrap();
    assert!(demo.robot.joint_space);
    assert_eq!(demo.len(), 10);
    assert!(!demo.joint_names.is_empty());
    assert!(
        demo.notes.iter().any(|n| n.contains("joint space")),
        "{:?}",
        demo.notes
    );
    // The same messages as the MCAP file they were copied from.
    let mcap = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/ros2-samples/mcap_ros2.mcap");
    let from_mcap = load_demo(&mcap, &LoadOptions::default()).unwrap();
    assert_eq!(from_mcap.positions, demo.positions);
    assert_eq!(from_mcap.times, demo.times);
}

/// The fixture's joint messages rewritten: each split into an arm part and a part
/// with the last `tail` joints, the second on `tail_topic`, stamped `lag_ns` later and
/// sent at every `every`-th tick; optionally without the description and with renamed joints.
fn rewrite_fixture(
    out: &Path,
    tail: usize,
    tail_topic: &str,
    lag_ns: u64,
    every: usize,
    describe_robot: bool,
    rename: bool,
) {
    use funnel::log::ros::{self, JointState};
    use mcap::records::MessageHeader;
    type Writer = mcap::Writer<std::io::BufWriter<std::fs::File>>;
    let log = LogData::open(&common::fixture_log()).unwrap();
    let f = std::io::BufWriter::new(std::fs::File::create(out).unwrap());
    let mut w = mcap::WriteOptions::new().profile("ros2").create(f).unwrap();
    let mut channels: std::collections::HashMap<String, u16> = Default::default();
    let mut channel = |w: &mut Writer, topic: &str, schema: &str, enc: &str| -> u16 {
        if let Some(c) = channels.get(topic) {
            return *c;
        }
        let text = ros::schema_text(schema).unwrap_or_default();
        let sid = w.add_schema(schema, "ros2msg", text.as_bytes()).unwrap();
        let c = w.add_channel(sid, topic, enc, &Default::default()).unwrap();
        channels.insert(topic.to_string(), c);
        c
    };
    let mut tick = 0usize;
    let mut seq = 0u32;
    let rename_all = |names: Vec<String>| -> Vec<String> {
        if rename {
            names.into_iter().map(|n| format!("{n}_renamed")).collect()
        } else {
            names
        }
    };
    let mut write = |w: &mut Writer, c: u16, t: u64, data: &[u8]| {
        seq += 1;
        w.write_to_known_channel(
            &MessageHeader {
                channel_id: c,
                sequence: seq,
                log_time: t,
                publish_time: t,
            },
            data,
        )
        .unwrap();
    };
    let mut plan: Vec<(String, String, String, u64, Vec<u8>)> = Vec::new();
    mcap_scan::scan(
        &log,
        |_| true,
        |m, h, data, _| {
            plan.push((
                m.topic.clone(),
                m.schema_name.clone(),
                m.message_encoding.clone(),
                h.log_time,
                data.to_vec(),
            ));
            Ok(())
        },
    )
    .unwrap();
    for (topic, schema, enc, t, data) in plan {
        if topic == "/robot_description" && !describe_robot {
            continue;
        }
        if topic != "/joint_states" {
            let c = channel(&mut w, &topic, &schema, &enc);
            write(&mut w, c, t, &data);
            continue;
        }
        let js: JointState = ros::decode(&data, ros::JOINT_STATE).unwrap();
        let n = js.name.len();
        let split = n - tail;
        let head = JointState {
            header: js.header.clone(),
            name: rename_all(js.name[..split].to_vec()),
            position: js.position[..split].to_vec(),
            velocity: js
                .velocity
                .get(..split)
                .map(<[f64]>::to_vec)
                .unwrap_or_default(),
            effort: vec![],
        };
        let c = channel(&mut w, "/joint_states", &schema, &enc);
        write(&mut w, c, t, &ros::encode(&head));
        if tail > 0 && tick.is_multiple_of(every) {
            let mut rest = JointState {
                header: js.header.clone(),
                name: rename_all(js.name[split..].to_vec()),
                position: js.position[split..].to_vec(),
                velocity: js
                    .velocity
                    .get(split..)
                    .map(<[f64]>::to_vec)
                    .unwrap_or_default(),
                effort: vec![],
            };
            rest.header.stamp = ros::Time::from_nanos(rest.header.stamp.as_nanos() as u64 + lag_ns);
            let c = channel(&mut w, tail_topic, &schema, &enc);
            write(&mut w, c, t + lag_ns, &ros::encode(&rest));
        }
        tick += 1;
    }
    w.finish().unwrap();
}

#[test]
fn joint_states_split_over_two_topics_are_assembled_by_stamp() {
    let dir = tempfile::tempdir().unwrap();
    let whole = common::fixture_demo();
    // The fixture's last three joints published by another node 2 ms after the rest.
    let split = dir.path().join("split.mcap");
    rewrite_fixture(&split, 3, "/wrist/joint_states", 2_000_000, 1, true, false);
    let demo = load_demo(&split, &LoadOptions::default()).unwrap();
    assert_eq!(demo.joint_names, whole.joint_names);
    assert_eq!(demo.times, whole.times);
    assert_eq!(demo.positions, whole.positions);
    assert!(
        demo.notes
            .iter()
            .any(|n| n.contains("assembled from 2 parts")),
        "{:?}",
        demo.notes
    );
    let info = describe(&split, &LoadOptions::default()).unwrap();
    assert_eq!(info.joint_topics, ["/joint_states", "/wrist/joint_states"]);
    assert!(
        info.demonstration_problem.is_none(),
        "{:?}",
        info.demonstration_problem
    );

    // Named by hand, in either order of the override; a topic the log lacks is an error.
    let opts = |spec: &str| LoadOptions {
        topics: TopicOverrides::parse(&[spec.to_string()]).unwrap(),
        ..Default::default()
    };
    let named = load_demo(&split, &opts("joints=/joint_states,/wrist/joint_states")).unwrap();
    assert_eq!(named.positions, whole.positions);
    let e = format!(
        "{:#}",
        load_demo(&split, &opts("joints=/joint_states,/nope")).unwrap_err()
    );
    assert!(e.contains("/nope"), "{e}");

    // At a quarter of the rate, the wrist is held at its latest message, never read ahead.
    let slow = dir.path().join("slow.mcap");
    rewrite_fixture(&slow, 3, "/wrist/joint_states", 2_000_000, 4, true, false);
    let held = load_demo(&slow, &LoadOptions::default()).unwrap();
    assert_eq!(held.len(), whole.len());
    let d = whole.dof();
    for t in 0..whole.len() {
        let source = t / 4 * 4;
        assert_eq!(held.position(t)[..d - 3], whole.position(t)[..d - 3]);
        assert_eq!(
            held.position(t)[d - 3..],
            whole.position(source)[d - 3..],
            "sample {t}"
        );
    }
}

#[test]
fn a_robot_with_no_description_is_explained_in_joint_space_and_kinematic_uses_say_what_they_need() {
    let dir = tempfile::tempdir().unwrap();
    let path: PathBuf = dir.path().join("unknown.mcap");
    // The fixture's PR2 with its joints renamed and no description: no bundled robot matches
    // (a prefix would be stripped; a suffix is not).
    rewrite_fixture(&path, 0, "", 0, 1, false, true);
    let demo = load_demo(&path, &LoadOptions::default()).unwrap();
    assert!(demo.robot.joint_space);
    let whole = common::fixture_demo();
    assert_eq!(
        demo.dof(),
        whole.dof(),
        "every moving joint: {:?}",
        demo.joint_names
    );
    assert_eq!(demo.positions, whole.positions);
    assert!(demo.camera.is_none());
    assert!(
        demo.notes.iter().any(|n| n.contains("load option `urdf`")),
        "{:?}",
        demo.notes
    );
    let ra = baseline(demo);
    let rb = baseline(load_demo(&common::fixture_log(), &LoadOptions::default()).unwrap());
    assert_eq!(
        serde_json::to_string(&ra.program).unwrap(),
        serde_json::to_string(&rb.program).unwrap(),
        "inference works on joint angles alone"
    );

    // Chosen joints only; a name the log lacks is an error naming it.
    let some = LoadOptions {
        joints: Some(vec![
            "r_shoulder_pan_joint_renamed".into(),
            "r_elbow_flex_joint_renamed".into(),
        ]),
        ..Default::default()
    };
    let demo = load_demo(&path, &some).unwrap();
    assert_eq!(
        demo.joint_names,
        ["r_shoulder_pan_joint_renamed", "r_elbow_flex_joint_renamed"]
    );
    let bad = LoadOptions {
        joints: Some(vec!["elbow".into()]),
        ..Default::default()
    };
    let e = format!("{:#}", load_demo(&path, &bad).unwrap_err());
    assert!(
        e.contains("'elbow'") && e.contains("load option `joints`"),
        "{e}"
    );

    // The attribution prior needs forward kinematics: it says so and points to the URDF.
    let demo = Arc::new(load_demo(&path, &LoadOptions::default()).unwrap());
    let e = funnel::attribution::AttributionBuilder::new(&demo, 10)
        .err()
        .map(|e| e.to_string())
        .unwrap();
    assert!(
        e.contains("robot description") && e.contains("`urdf`"),
        "{e}"
    );
}

#[test]
fn funnel_simulate_writes_a_sqlite3_bag_that_runs_like_its_mcap() {
    let dir = tempfile::tempdir().unwrap();
    let run = common::funnel_ok;
    let funnel = env!("CARGO_BIN_EXE_funnel");
    let bag = dir.path().join("demo_bag");
    let mcap = dir.path().join("demo.mcap");
    let bag_s = bag.to_str().unwrap();
    let mcap_s = mcap.to_str().unwrap();
    run(&[
        "simulate",
        "arm",
        "--robot",
        "so101",
        "--seed",
        "3",
        "--out",
        bag_s,
        "--storage",
        "sqlite3",
    ]);
    run(&[
        "simulate", "arm", "--robot", "so101", "--seed", "3", "--out", mcap_s,
    ]);
    assert!(bag.join("metadata.yaml").is_file() && bag.join("demo_bag_0.db3").is_file());
    let summary = |path: &str| {
        let r: serde_json::Value = serde_json::from_str(&run(&[
            "run",
            path,
            "--no-save",
            "--json",
            "--particles",
            "50",
        ]))
        .unwrap();
        (
            r["summary"].clone(),
            r["program"].clone(),
            r["steps"].clone(),
        )
    };
    assert_eq!(summary(bag_s), summary(mcap_s));
    assert!(run(&["info", bag_s]).contains("rosbag2 sqlite3 bag"));
    // A bag goes to a new folder: an existing one is refused, and left as it was.
    let out = std::process::Command::new(funnel)
        .args(["simulate", "arm", "--out", bag_s, "--storage", "sqlite3"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("exists"));
    assert!(bag.join("demo_bag_0.db3").is_file());
}
