//! `funnel info` against the MCAP conformance suite and real ROS 2 samples in
//! ../shared. Where ../shared is absent, as in a user's fresh clone, the tests are
//! reported as ignored with the reason (see build.rs).

use funnel::log::{describe, load_demo, LoadOptions};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn shared() -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared");
    p.is_dir().then_some(p)
}

#[derive(Default, Debug, PartialEq)]
struct Expected {
    topics: BTreeMap<String, (String, String, u64)>, // topic -> (encoding, schema, count)
    messages: u64,
    attachments: u64,
    metadata: u64,
    start: Option<u64>,
    end: Option<u64>,
}

fn field<'a>(rec: &'a serde_json::Value, name: &str) -> &'a serde_json::Value {
    rec["fields"]
        .as_array()
        .unwrap()
        .iter()
        .find(|f| f[0] == name)
        .map(|f| &f[1])
        .unwrap()
}

fn expected(json: &Path) -> Expected {
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(json).unwrap()).unwrap();
    let mut schemas = BTreeMap::new();
    let mut channels = BTreeMap::new();
    let mut e = Expected::default();
    let num = |v: &serde_json::Value| v.as_str().unwrap().parse::<u64>().unwrap();
    for r in v["records"].as_array().unwrap() {
        match r["type"].as_str().unwrap() {
            "Schema" => {
                schemas.insert(
                    num(field(r, "id")),
                    field(r, "name").as_str().unwrap().to_string(),
                );
            }
            "Channel" => {
                channels.insert(
                    num(field(r, "id")),
                    (
                        field(r, "topic").as_str().unwrap().to_string(),
                        field(r, "message_encoding").as_str().unwrap().to_string(),
                        num(field(r, "schema_id")),
                    ),
                );
            }
            "Message" => {
                let (topic, enc, sid) = channels[&num(field(r, "channel_id"))].clone();
                let schema = schemas.get(&sid).cloned().unwrap_or_default();
                e.topics.entry(topic).or_insert((enc, schema, 0)).2 += 1;
                e.messages += 1;
                let t = num(field(r, "log_time"));
                e.start = Some(e.start.map_or(t, |s| s.min(t)));
                e.end = Some(e.end.map_or(t, |s| s.max(t)));
            }
            "Attachment" => e.attachments += 1,
            "Metadata" => e.metadata += 1,
            _ => {}
        }
    }
    for (topic, enc, sid) in channels.values() {
        let schema = schemas.get(sid).cloned().unwrap_or_default();
        e.topics
            .entry(topic.clone())
            .or_insert((enc.clone(), schema, 0));
    }
    e
}

#[test]
#[cfg_attr(
    not(funnel_shared),
    ignore = "needs ../shared (optional: third-party samples and references)"
)]
fn info_agrees_with_every_conformance_file() {
    let Some(shared) = shared() else {
        eprintln!("skipped: ../shared is absent");
        return;
    };
    let mut files: Vec<PathBuf> = Vec::new();
    for dir in std::fs::read_dir(shared.join("mcap-conformance")).unwrap() {
        let dir = dir.unwrap().path();
        if dir.is_dir() {
            for f in std::fs::read_dir(&dir).unwrap() {
                let f = f.unwrap().path();
                if f.extension().is_some_and(|e| e == "mcap") {
                    files.push(f);
                }
            }
        }
    }
    files.sort();
    assert_eq!(files.len(), 416);
    let mut disagreements = Vec::new();
    for f in &files {
        let want = expected(&f.with_extension("json"));
        let info = match describe(f, &LoadOptions::default()) {
            Ok(i) => i,
            Err(e) => {
                disagreements.push(format!("{}: {e:#}", f.display()));
                continue;
            }
        };
        let got = Expected {
            topics: info
                .channels
                .iter()
                .map(|c| {
                    (
                        c.topic.clone(),
                        (c.message_encoding.clone(), c.schema.clone(), c.count),
                    )
                })
                .collect(),
            messages: info.messages,
            attachments: info.attachments,
            metadata: info.metadata,
            start: info.start_ns,
            end: info.end_ns,
        };
        if got != want {
            disagreements.push(format!("{}: got {got:?}, want {want:?}", f.display()));
        }
        // None of them is a demonstration, and loading says so plainly.
        assert!(info
            .demonstration_problem
            .as_deref()
            .unwrap()
            .contains("holds no demonstration"));
        let e = format!("{:#}", load_demo(f, &LoadOptions::default()).unwrap_err());
        assert!(e.contains("holds no demonstration"), "{e}");
    }
    assert!(
        disagreements.is_empty(),
        "{} of 416 disagree:\n{}",
        disagreements.len(),
        disagreements.join("\n")
    );
}

const THREE_JOINTS: &str = r#"<robot name="three"><link name="base"/><link name="a"/><link name="b"/><link name="tip"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="a"/><child link="b"/><origin xyz="0.3 0 0"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="j3" type="prismatic"><parent link="b"/><child link="tip"/><origin xyz="0.3 0 0"/><axis xyz="1 0 0"/><limit lower="0" upper="1" effort="1" velocity="1"/></joint>
</robot>"#;

#[test]
#[cfg_attr(
    not(funnel_shared),
    ignore = "needs ../shared (optional: third-party samples and references)"
)]
fn real_ros2_samples_read_correctly() {
    let Some(shared) = shared() else {
        eprintln!("skipped: ../shared is absent");
        return;
    };
    let dir = shared.join("ros2-samples");
    let tmp = tempfile::tempdir().unwrap();
    let urdf = tmp.path().join("three.urdf");
    std::fs::write(&urdf, THREE_JOINTS).unwrap();
    let opts = LoadOptions {
        urdf: Some(urdf),
        chain: Some("base:tip".parse().unwrap()),
        ..Default::default()
    };
    for name in [
        "mcap_ros2.mcap",
        "no_repeat.mcap",
        "no_summary.mcap",
        "unchunked.mcap",
        "rosbags_bag",
    ] {
        let path = dir.join(name);
        let info = describe(&path, &opts).unwrap_or_else(|e| panic!("{name}: {e:#}"));
        if info
            .channels
            .iter()
            .all(|c| !c.schema.ends_with("JointState"))
        {
            continue;
        }
        let demo = load_demo(&path, &opts).unwrap_or_else(|e| panic!("{name}: {e:#}"));
        assert_eq!(demo.joint_names, vec!["j1", "j2", "j3"], "{name}");
        assert!(demo.len() >= 2, "{name}");
        assert!(
            demo.positions
                .iter()
                .chain(&demo.velocities)
                .all(|p| p.is_finite()),
            "{name}"
        );
        for t in 1..demo.len() {
            assert!(demo.times[t] > demo.times[t - 1], "{name}: time order");
        }
        if info.channels.iter().any(|c| c.schema.ends_with("/Image")) {
            assert!(!demo.images.is_empty(), "{name}: images");
            let f = demo.images.frame(0).unwrap();
            assert_eq!(f.rgb.len(), (f.width * f.height * 3) as usize);
        }
        if info
            .channels
            .iter()
            .any(|c| c.schema.ends_with("CameraInfo"))
        {
            // No /tf_static in these samples: the camera is reported, not guessed.
            assert!(
                demo.camera.is_some() || demo.notes.iter().any(|n| n.contains("camera")),
                "{name}: {:?}",
                demo.notes
            );
        }
    }
    // TFMessage and CompressedImage decode through the same message layer.
    use funnel::log::{mcap_scan, ros, Frame};
    let (mut frames, mut transforms) = (0, 0);
    mcap_scan::scan(
        &mcap_scan::LogData::open(&dir.join("tf_cimg.mcap")).unwrap(),
        |_| true,
        |m, h, data, _| {
            if m.schema_name.ends_with("CompressedImage") {
                let msg: ros::CompressedImage =
                    ros::decode(data, ros::COMPRESSED_IMAGE).map_err(anyhow::Error::msg)?;
                assert_eq!(msg.format, "jpeg");
                assert_eq!(&msg.data[..2], &[0xff, 0xd8]);
                // The sample's payload is a 12-byte stand-in, not a real JPEG: decoding it must
                // fail with a message, not panic.
                let e = format!(
                    "{:#}",
                    Frame::from_compressed(&msg, h.log_time).unwrap_err()
                );
                assert!(e.contains("JPEG"), "{e}");
                frames += 1;
            } else if m.schema_name.ends_with("TFMessage") {
                let msg: ros::TFMessage =
                    ros::decode(data, ros::TF_MESSAGE).map_err(anyhow::Error::msg)?;
                assert!(!msg.transforms.is_empty());
                let q = &msg.transforms[0].transform.rotation;
                assert!(((q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w) - 1.0).abs() < 1e-6);
                transforms += 1;
            }
            Ok(())
        },
    )
    .unwrap();
    assert_eq!((frames, transforms), (3, 3));
}

#[test]
#[cfg_attr(
    not(funnel_shared),
    ignore = "needs ../shared (optional: third-party samples and references)"
)]
fn the_full_pr2_description_gives_the_same_arm_fk_as_our_fixture() {
    let Some(shared) = shared() else {
        eprintln!("skipped: ../shared is absent");
        return;
    };
    use funnel::robot::RobotModel;
    use rand::{Rng, SeedableRng};
    let full = RobotModel::from_urdf_file(&shared.join("reference/pr2.urdf"), None).unwrap();
    let ours = RobotModel::bundled_pr2_arm();
    assert_eq!(full.all_joints.len(), 81);
    assert_eq!(full.joint_names(), ours.joint_names());
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(1);
    for _ in 0..1000 {
        let q: Vec<f64> = (0..8).map(|_| rng.gen_range(-2.0..2.0)).collect();
        let (a, b) = (full.chain.forward(&q), ours.chain.forward(&q));
        assert!((a.translation.vector - b.translation.vector).norm() < 1e-9);
        assert!(a.rotation.angle_to(&b.rotation) < 1e-9);
    }
}
