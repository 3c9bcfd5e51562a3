mod common;

use funnel::log::{describe, load_demo, LoadOptions, Role, TopicOverrides, VelocitySource};
use funnel::robot::RobotModel;
use funnel::sim::{self, InspectionOptions};

fn small_opts(seed: u64) -> InspectionOptions {
    InspectionOptions {
        seed,
        moves: 6,
        ..Default::default()
    }
}

#[test]
fn visit_order_is_the_papers_listing() {
    let v = sim::visit_order(65);
    assert_eq!(&v[..10], &[2, 1, 4, 0, 3, 0, 4, 1, 2, 3]);
    assert_eq!(&v[60..], &[2, 1, 4, 0, 3]);
    assert_eq!(v.len(), 65);
}

#[test]
fn simulate_then_load_gives_back_the_same_samples_and_truth() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("demo.mcap");
    let rec = common::simulate_to(&path, &small_opts(7));
    let demo = load_demo(&path, &LoadOptions::default()).unwrap();
    assert_eq!(demo.len(), rec.positions.len());
    assert_eq!(demo.dof(), 8);
    assert_eq!(demo.velocity_source, VelocitySource::Message);
    for t in 0..demo.len() {
        assert_eq!(demo.position(t), rec.positions[t].as_slice(), "sample {t}");
        assert_eq!(demo.velocity(t), rec.velocities[t].as_slice(), "sample {t}");
        assert!((demo.times[t] - rec.stamps_ns[t] as f64 * 1e-9).abs() < 1e-12);
    }
    assert_eq!(demo.truth.as_ref().unwrap(), &rec.truth);
    assert_eq!(demo.images.len(), rec.frames.len());
    assert_eq!(
        demo.images.frame(1).unwrap().rgb,
        rec.render_frame(
            &funnel::robot::RobotModel::bundled_pr2_arm(),
            &sim::build_scene(
                &funnel::robot::RobotModel::bundled_pr2_arm(),
                &small_opts(7)
            ),
            1
        )
    );
    // The camera comes back from CameraInfo and /tf_static.
    let robot = RobotModel::bundled_pr2_arm();
    let scene = sim::build_scene(&robot, &small_opts(7));
    let cam = demo.camera.as_ref().unwrap();
    assert_eq!(cam.width, scene.camera.width);
    assert!((cam.p - scene.camera.p).norm() < 1e-12);
    let goal_tip = robot.chain.tool_position(&scene.objects[2].goal);
    let (a, b) = (
        cam.project(&goal_tip).pixel().unwrap(),
        scene.camera.project(&goal_tip).pixel().unwrap(),
    );
    assert!((a.0 - b.0).abs() < 1e-6 && (a.1 - b.1).abs() < 1e-6);
    // The robot model came from the log's /robot_description.
    assert!(
        demo.notes.iter().any(|n| n.contains("/robot_description")),
        "{:?}",
        demo.notes
    );
    // Images are found by time.
    let f = demo.image_at(demo.times[10]).unwrap().unwrap();
    assert!(f.time <= demo.times[10] + 1e-12);
}

#[test]
fn the_simulator_is_deterministic_and_seeds_differ() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b, c) = (
        dir.path().join("a.mcap"),
        dir.path().join("b.mcap"),
        dir.path().join("c.mcap"),
    );
    common::simulate_to(&a, &small_opts(3));
    common::simulate_to(&b, &small_opts(3));
    common::simulate_to(&c, &small_opts(4));
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    assert_ne!(std::fs::read(&a).unwrap(), std::fs::read(&c).unwrap());
}

#[test]
fn objects_goals_put_the_tool_above_each_object() {
    let robot = RobotModel::bundled_pr2_arm();
    let scene = sim::build_scene(&robot, &InspectionOptions::default());
    for o in &scene.objects {
        let p = robot.chain.tool_position(&o.goal);
        assert!(
            (p.x - o.position[0]).abs() < 1e-4 && (p.y - o.position[1]).abs() < 1e-4,
            "{}",
            o.name
        );
        assert!(
            p.z > o.position[2] + o.size / 2.0,
            "{} tool above the object",
            o.name
        );
        assert!(
            scene
                .camera
                .project(&nalgebra::Vector3::from(o.position))
                .pixel()
                .is_some(),
            "{} visible",
            o.name
        );
    }
}

#[test]
fn info_describes_roles_and_joints() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("demo.mcap");
    let rec = common::simulate_to(&path, &small_opts(1));
    let info = describe(&path, &LoadOptions::default()).unwrap();
    let joints = info
        .channels
        .iter()
        .find(|c| c.topic == "/joint_states")
        .unwrap();
    assert_eq!(joints.count as usize, rec.positions.len());
    assert_eq!(joints.role, Some(Role::Joints));
    assert!((joints.rate_hz.unwrap() - 100.0).abs() < 1e-6);
    assert_eq!(
        info.channels
            .iter()
            .find(|c| c.topic == "/camera/image_raw")
            .unwrap()
            .role,
        Some(Role::Image)
    );
    assert_eq!(info.modelled_joints.len(), 8);
    assert!(info.demonstration_problem.is_none());
    assert_eq!(info.profile, "ros2");
}

#[test]
fn bad_input_is_an_error_that_names_the_file_and_cause() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("demo.mcap");
    common::simulate_to(&path, &small_opts(2));
    let bytes = std::fs::read(&path).unwrap();

    let truncated = dir.path().join("truncated.mcap");
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    let e = format!(
        "{:#}",
        load_demo(&truncated, &LoadOptions::default()).unwrap_err()
    );
    assert!(
        e.contains("truncated.mcap") && (e.contains("truncated") || e.contains("damaged")),
        "{e}"
    );

    // Flip a bit in the middle of the (compressed) data: the chunk CRC catches it.
    let flipped = dir.path().join("flipped.mcap");
    let mut b = bytes.clone();
    let mid = b.len() / 3;
    b[mid] ^= 0x10;
    std::fs::write(&flipped, &b).unwrap();
    let e = format!(
        "{:#}",
        load_demo(&flipped, &LoadOptions::default()).unwrap_err()
    );
    assert!(e.contains("flipped.mcap"), "{e}");

    let not_mcap = dir.path().join("notes.mcap");
    std::fs::write(&not_mcap, b"hello, this is not a log").unwrap();
    let e = format!(
        "{:#}",
        load_demo(&not_mcap, &LoadOptions::default()).unwrap_err()
    );
    assert!(
        e.contains("notes.mcap") && e.contains("not an MCAP file"),
        "{e}"
    );

    let missing = dir.path().join("missing.mcap");
    let e = format!(
        "{:#}",
        load_demo(&missing, &LoadOptions::default()).unwrap_err()
    );
    assert!(e.contains("missing.mcap"), "{e}");

    // A topic override naming a topic that does not exist is an error, not "every topic".
    let opts = LoadOptions {
        topics: TopicOverrides::parse(&["joints=/nope".into()]).unwrap(),
        ..Default::default()
    };
    let e = format!("{:#}", load_demo(&path, &opts).unwrap_err());
    assert!(e.contains("/nope"), "{e}");
    // Mislabelled: the image topic used as joints does not decode as JointState.
    let opts = LoadOptions {
        topics: TopicOverrides::parse(&["joints=/camera/camera_info".into()]).unwrap(),
        ..Default::default()
    };
    let e = format!("{:#}", load_demo(&path, &opts).unwrap_err());
    assert!(
        e.contains("/camera/camera_info") && e.contains("JointState"),
        "{e}"
    );
    assert!(TopicOverrides::parse(&["bogus=/x".into()]).is_err());
    // The original is untouched by all of this.
    assert_eq!(std::fs::read(&path).unwrap(), bytes);
}

#[test]
fn joints_are_matched_by_name_in_any_order_and_velocities_derived_when_absent() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("shuffled.mcap");
    let robot = RobotModel::bundled_pr2_arm();
    let mut names = robot.joint_names();
    names.reverse();
    names.insert(3, "head_pan_joint".into());
    // 50 Hz, each joint moving 0.1 a message from its index in the list.
    let stamps: Vec<u64> = (0..20u64).map(|i| 1_000_000_000 + i * 20_000_000).collect();
    let positions: Vec<Vec<f64>> = (0..20)
        .map(|i| {
            (0..names.len())
                .map(|k| k as f64 + 0.1 * i as f64)
                .collect()
        })
        .collect();
    common::write_joint_states(&path, &names, &stamps, &positions, None);
    let demo = load_demo(&path, &LoadOptions::default()).unwrap();
    assert_eq!(demo.len(), 20);
    assert_eq!(demo.velocity_source, VelocitySource::FiniteDifference);
    // torso_lift_joint is last in the message (index 8 after the insert).
    assert!((demo.position(0)[0] - 8.0).abs() < 1e-12);
    assert!(
        (demo.position(2)[7] - 0.2).abs() < 1e-12,
        "r_wrist_roll_joint is first"
    );
    // 0.1 per 20 ms = 5 per second.
    assert!(
        (demo.velocity(5)[0] - 5.0).abs() < 1e-9,
        "{}",
        demo.velocity(5)[0]
    );
    assert!(
        demo.notes.iter().any(|n| n.contains("central differences")),
        "{:?}",
        demo.notes
    );
    // Joint states only (no images, no camera, no URDF in the log): the baseline runs.
    assert!(demo.camera.is_none() && demo.images.is_empty());
    let cfg = funnel::inference::Config {
        particles: 50,
        ..Default::default()
    };
    let res = common::explain(std::sync::Arc::new(demo), "baseline", &cfg, 0, 5).unwrap();
    assert_eq!(res.samples, 20);
    assert!(res.score.is_none(), "no ground truth in this log");
}

#[test]
fn compressed_png_images_decode_to_rgb() {
    use funnel::log::{ros, Frame};
    let (w, h) = (5u32, 3u32);
    let rgba: Vec<u8> = (0..w * h)
        .flat_map(|i| [i as u8, 2 * i as u8, 3 * i as u8, 255])
        .collect();
    let mut png_bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut png_bytes, w, h);
        enc.set_color(png::ColorType::Rgba);
        enc.set_depth(png::BitDepth::Eight);
        enc.write_header().unwrap().write_image_data(&rgba).unwrap();
    }
    let msg = ros::CompressedImage {
        format: "png".into(),
        data: png_bytes,
        ..Default::default()
    };
    // Through CDR and back, as it travels in a log.
    let back: ros::CompressedImage =
        ros::decode(&ros::encode(&msg), ros::COMPRESSED_IMAGE).unwrap();
    let f = Frame::from_compressed(&back, 42).unwrap();
    assert_eq!((f.width, f.height, f.stamp_ns), (w, h, 42));
    assert_eq!(f.pixel(4, 2), [14, 28, 42]);
    let bad = ros::CompressedImage {
        format: "webp".into(),
        data: vec![1, 2],
        ..Default::default()
    };
    assert!(Frame::from_compressed(&bad, 0)
        .unwrap_err()
        .to_string()
        .contains("webp"));
    assert!(ros::decode::<ros::JointState>(&[0, 1], ros::JOINT_STATE)
        .unwrap_err()
        .contains("shorter"));
}

#[test]
fn a_given_camera_pose_overrides_tf_static() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("demo.mcap");
    common::simulate_to(&path, &small_opts(5));
    let pose = funnel::log::parse_pose("1,2,3,0,0,0,2").unwrap();
    let demo = load_demo(
        &path,
        &LoadOptions {
            camera_pose: Some(pose),
            skip_images: true,
            ..Default::default()
        },
    )
    .unwrap();
    let cam = demo.camera.unwrap();
    assert_eq!(
        cam.optical_in_base.translation.vector,
        nalgebra::Vector3::new(1.0, 2.0, 3.0)
    );
    assert!(
        cam.optical_in_base.rotation.angle() < 1e-12,
        "normalised identity"
    );
    for bad in ["1,2,3", "1,2,3,0,0,0,0", "a,b,c,d,e,f,g"] {
        assert!(
            funnel::log::parse_pose(bad)
                .unwrap_err()
                .to_string()
                .contains("load option `camera_pose`"),
            "{bad}"
        );
    }
}

#[test]
fn frames_decode_on_demand_in_any_order_whatever_the_cache() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("demo.mcap");
    let opts = InspectionOptions {
        seed: 4,
        moves: 5,
        image_every: 7,
        image_noise: 3.0,
        ..Default::default()
    };
    let rec = common::simulate_to(&path, &opts);
    let robot = RobotModel::bundled_pr2_arm();
    let scene = sim::build_scene(&robot, &opts);
    for cache in [1usize, 1 << 30] {
        let demo = load_demo(
            &path,
            &LoadOptions {
                frame_cache_bytes: Some(cache),
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(demo.images.len(), rec.frames.len(), "no frame dropped");
        for i in (0..demo.images.len()).rev().chain([3, 0, 3]) {
            let f = demo.images.frame(i).unwrap();
            assert_eq!(
                f.rgb,
                rec.render_frame(&robot, &scene, i),
                "frame {i}, cache {cache}"
            );
            assert!(
                (f.time - demo.times[rec.frames[i].0]).abs() < 1e-9,
                "{} vs {}",
                f.time,
                demo.times[rec.frames[i].0]
            );
        }
        assert!(demo.images.frame(demo.images.len()).is_err());
    }
}

#[test]
fn load_errors_are_typed_and_name_the_file_or_topic() {
    use funnel::log::LogError;
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.mcap");
    let e = load_demo(&missing, &LoadOptions::default()).unwrap_err();
    match e.downcast_ref::<LogError>() {
        Some(LogError::Open { path, .. }) => assert_eq!(path, &missing),
        other => panic!("{other:?}: {e:#}"),
    }
    let text = dir.path().join("notes.mcap");
    std::fs::write(&text, "not a log").unwrap();
    let e = load_demo(&text, &LoadOptions::default()).unwrap_err();
    assert!(
        matches!(e.downcast_ref::<LogError>(), Some(LogError::NotMcap { path }) if path == &text),
        "{e:#}"
    );
    let log = dir.path().join("d.mcap");
    common::simulate_to(
        &log,
        &InspectionOptions {
            moves: 2,
            images: false,
            ..Default::default()
        },
    );
    let opts = LoadOptions {
        topics: funnel::log::TopicOverrides::parse(&["joints=/nope".into()]).unwrap(),
        ..Default::default()
    };
    let e = load_demo(&log, &opts).unwrap_err();
    match e.downcast_ref::<LogError>() {
        Some(LogError::NoSuchTopic { role, topic, .. }) => {
            assert_eq!((*role, topic.as_str()), ("joints", "/nope"))
        }
        other => panic!("{other:?}: {e:#}"),
    }
}
