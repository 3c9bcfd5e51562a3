//! Camera videos as LeRobot writes them (fixtures/video, made by
//! scripts/make-video-fixtures.py with PyAV): Funnel's decode of a frame matches PyAV's
//! decode of the same frame, whichever order frames are asked for in; damaged files are
//! refused with a note, never a panic.

mod common;

use funnel::log::video::{Codec, VideoStream};
use std::path::{Path, PathBuf};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures/video")
        .join(name)
}

struct Reference {
    picked: Vec<usize>,
    times: Vec<f64>,
    rgb: Vec<u8>,
    frame_bytes: usize,
}

fn reference(name: &str) -> Reference {
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(fixture(&format!("{name}-pyav.json"))).unwrap())
            .unwrap();
    let (w, h) = (
        meta["width"].as_u64().unwrap() as usize,
        meta["height"].as_u64().unwrap() as usize,
    );
    Reference {
        picked: meta["picked"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap() as usize)
            .collect(),
        times: meta["times"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect(),
        rgb: std::fs::read(fixture(&format!("{name}-pyav.rgb"))).unwrap(),
        frame_bytes: w * h * 3,
    }
}

/// Mean and largest absolute difference, in grey levels.
fn difference(a: &[u8], b: &[u8]) -> (f64, u8) {
    assert_eq!(a.len(), b.len());
    let mut sum = 0u64;
    let mut max = 0u8;
    for (x, y) in a.iter().zip(b) {
        let d = x.abs_diff(*y);
        sum += d as u64;
        max = max.max(d);
    }
    (sum as f64 / a.len() as f64, max)
}

fn matches_pyav(name: &str, codec: Codec) {
    let v = VideoStream::open(&fixture(&format!("{name}.mp4"))).unwrap();
    assert_eq!(v.codec, codec);
    assert_eq!((v.width, v.height, v.len()), (64, 48, 40));
    assert!((v.fps() - 30.0).abs() < 1e-6, "{}", v.fps());
    let r = reference(name);
    // Backwards, then forwards, then one frame twice: seeks and steps alike.
    let mut order: Vec<usize> = (0..r.picked.len()).rev().collect();
    order.extend(0..r.picked.len());
    order.push(3);
    let mut decoded: Vec<Option<Vec<u8>>> = vec![None; r.picked.len()];
    for k in order {
        let i = r.picked[k];
        let f = v.frame(i).unwrap();
        assert!(
            (f.time - r.times[k]).abs() < 1e-9,
            "{name} frame {i}: {} s",
            f.time
        );
        assert_eq!((f.width, f.height), (64, 48));
        let want = &r.rgb[k * r.frame_bytes..(k + 1) * r.frame_bytes];
        let (mean, max) = difference(&f.rgb, want);
        eprintln!("{name} frame {i}: mean |difference| {mean:.3}, largest {max}");
        assert!(
            mean < 1.0,
            "{name} frame {i}: mean difference {mean} from PyAV"
        );
        if let Some(before) = &decoded[k] {
            assert_eq!(before, &f.rgb, "{name} frame {i} differs between decodes");
        }
        decoded[k] = Some(f.rgb);
    }
    // Neighbouring frames differ (the decoder did move on).
    assert_ne!(decoded[0], decoded[1]);
}

#[test]
fn av1_frames_match_pyav() {
    matches_pyav("av1", Codec::Av1);
}

#[test]
fn h264_frames_with_b_frames_match_pyav() {
    matches_pyav("h264", Codec::H264);
}

#[test]
fn damaged_videos_are_refused_with_a_note() {
    let dir = tempfile::tempdir().unwrap();
    let good = std::fs::read(fixture("av1.mp4")).unwrap();
    let cases: Vec<(&str, Vec<u8>)> = vec![
        ("empty", vec![]),
        ("truncated", good[..good.len() / 2].to_vec()),
        (
            "not an mp4",
            b"this is not a video at all, just some text".repeat(10),
        ),
        ("zeroed index", {
            let mut g = good.clone();
            let n = g.len();
            g[n - 600..].fill(0);
            g
        }),
    ];
    for (what, bytes) in cases {
        let p = dir.path().join(format!("{what}.mp4"));
        std::fs::write(&p, &bytes).unwrap();
        match VideoStream::open(&p) {
            Err(e) => {
                let msg = format!("{e:#}");
                assert!(msg.contains(&p.display().to_string()), "{what}: {msg}");
            }
            Ok(v) => {
                // Opened: decoding may fail, but says so.
                for i in 0..v.len() {
                    if let Err(e) = v.frame(i) {
                        assert!(format!("{e:#}").contains(".mp4"), "{what}: {e:#}");
                    }
                }
            }
        }
    }
}

#[test]
fn damaged_frame_data_gives_an_error_not_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["av1", "h264"] {
        let mut bytes = std::fs::read(fixture(&format!("{name}.mp4"))).unwrap();
        // Scramble the frame data (the index stays readable).
        let v = VideoStream::open(&fixture(&format!("{name}.mp4"))).unwrap();
        drop(v);
        let mut state = 12345u32;
        for b in bytes.iter_mut().skip(64).take(3000) {
            state = state.wrapping_mul(1103515245).wrapping_add(12345);
            *b ^= (state >> 24) as u8;
        }
        let p = dir.path().join(format!("{name}-scrambled.mp4"));
        std::fs::write(&p, &bytes).unwrap();
        if let Ok(v) = VideoStream::open(&p) {
            for i in 0..v.len() {
                let _ = v.frame(i);
            }
        }
    }
}

mod dataset {
    use funnel::log::{load_demo, parse_pose, LoadOptions};
    use funnel::pipeline::{Job, PriorSpec, RunInputs};
    use std::path::{Path, PathBuf};

    /// The bundled demo converted by scripts/mcap-to-lerobot.py: a LeRobot v3.0 dataset
    /// whose camera is one AV1 video, its calibration and pose beside it.
    fn root() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/inspection-lerobot")
    }

    fn options() -> LoadOptions {
        let pose = std::fs::read_to_string(root().join("camera_pose.txt")).unwrap();
        LoadOptions {
            urdf: Some(Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/pr2_arm.urdf")),
            camera_info: Some(root().join("camera_info.yaml")),
            camera_pose: Some(parse_pose(pose.trim()).unwrap()),
            ..Default::default()
        }
    }

    #[test]
    fn frames_are_the_logs_frames_at_the_same_step() {
        let from_video = load_demo(&root(), &options()).unwrap();
        let from_log = load_demo(&super::common::fixture_log(), &LoadOptions::default()).unwrap();
        assert_eq!(from_video.len(), from_log.len());
        assert_eq!(from_video.images.len(), from_log.len(), "a frame per row");
        assert_eq!(from_video.images.camera(), "observation.images.camera");
        let cam = from_video
            .camera
            .as_ref()
            .expect("camera from the calibration given");
        assert_eq!((cam.width, cam.height), (160, 120));
        assert_eq!(cam, from_log.camera.as_ref().unwrap());
        // At steps across the demo, the frame shown is the log's frame at that time, up
        // to AV1's loss (crf 30): far nearer than the frames either side of it.
        for step in [0usize, 777, 2301, 4000, 4596] {
            let t = from_log.times[step];
            let v = from_video.images.at(t).unwrap().unwrap();
            let i = from_log.images.index_at(t).unwrap();
            let l = from_log.images.frame(i).unwrap();
            let mad = |a: &[u8], b: &[u8]| {
                a.iter()
                    .zip(b)
                    .map(|(x, y)| x.abs_diff(*y) as f64)
                    .sum::<f64>()
                    / a.len() as f64
            };
            let here = mad(&v.rgb, &l.rgb);
            assert!(
                here < 4.0,
                "step {step}: {here} grey levels from the log's frame"
            );
            eprintln!("step {step} (t {t:.2} s): {here:.2} grey levels from the log's frame");
        }
    }

    #[test]
    fn the_attribution_prior_gives_the_logs_program() {
        let golden: serde_json::Value = serde_json::from_slice(
            &std::fs::read(
                Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden/fixture-runs.json"),
            )
            .unwrap(),
        )
        .unwrap();
        let inputs = RunInputs::new(
            PriorSpec::parse("attribution").unwrap(),
            Default::default(),
            0,
            5,
        )
        .unwrap();
        let job = Job::load(&root(), &options(), inputs).unwrap();
        let record = serde_json::to_value(job.explain(|_| {}).unwrap()).unwrap();
        assert_eq!(
            record["program_text"], golden["attribution-0"]["summary"]["program"],
            "the dataset's program with the attribution prior is the MCAP log's"
        );
        assert_eq!(
            record["summary"]["k"],
            golden["attribution-0"]["summary"]["k"]
        );
    }

    #[test]
    fn a_pose_without_a_calibration_is_refused_and_the_camera_named() {
        let e = load_demo(
            &root(),
            &LoadOptions {
                camera_info: None,
                ..options()
            },
        )
        .unwrap_err();
        assert!(format!("{e:#}").contains("camera-info"), "{e:#}");
        let opts = LoadOptions {
            topics: funnel::log::TopicOverrides::parse(&["image=observation.images.wrist".into()])
                .unwrap(),
            ..Default::default()
        };
        let e = load_demo(&root(), &opts).unwrap_err();
        let msg = format!("{e:#}");
        assert!(
            msg.contains("observation.images.wrist") && msg.contains("observation.images.camera"),
            "{msg}"
        );
        // Without a calibration the frames still show, and the notes say what is missing.
        let d = load_demo(&root(), &LoadOptions::default()).unwrap();
        assert_eq!(d.images.len(), 4597);
        assert!(d.camera.is_none());
        assert!(
            d.notes.iter().any(|n| n.contains("--camera-info")),
            "{:?}",
            d.notes
        );
    }
}

mod two_cameras {
    use funnel::log::{load_demo, LoadOptions};
    use std::path::Path;

    use super::common;

    /// A LeRobot v2.1 episode of 40 rows at 30 fps with two cameras, one file per episode
    /// and camera as v2.1 lays them out: the AV1 and H.264 fixtures.
    fn dataset(root: &Path) {
        common::write_info_v2(
            root,
            "v2.1",
            "so101_follower",
            30.0,
            1,
            serde_json::json!(["a", "b", "c"]),
            None,
        );
        let info_path = root.join("meta/info.json");
        let mut info: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&info_path).unwrap()).unwrap();
        info["video_path"] =
            "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4".into();
        for key in ["observation.images.front", "observation.images.wrist"] {
            info["features"][key] = serde_json::json!({"dtype": "video", "shape": [48, 64, 3],
                "names": ["height", "width", "channels"], "info": {"video.codec": "av1"}});
        }
        std::fs::write(&info_path, info.to_string()).unwrap();
        std::fs::write(
            root.join("meta/episodes.jsonl"),
            "{\"episode_index\": 0, \"length\": 40}\n",
        )
        .unwrap();
        let rows: Vec<(usize, Vec<f64>, f64)> = (0..40)
            .map(|i| {
                let t = i as f64 / 30.0;
                (0, vec![t.sin(), (2.0 * t).cos(), 0.1 * t], t)
            })
            .collect();
        let borrowed: Vec<(usize, &[f64], f64)> = rows
            .iter()
            .map(|(e, p, t)| (*e, p.as_slice(), *t))
            .collect();
        let mut df = common::frames(&borrowed, 3, polars::prelude::DataType::Float32, 0);
        common::write_parquet(&root.join("data/chunk-000/episode_000000.parquet"), &mut df);
        for (key, file) in [
            ("observation.images.front", "av1.mp4"),
            ("observation.images.wrist", "h264.mp4"),
        ] {
            let dir = root.join("videos/chunk-000").join(key);
            std::fs::create_dir_all(&dir).unwrap();
            std::fs::copy(super::fixture(file), dir.join("episode_000000.mp4")).unwrap();
        }
    }

    #[test]
    fn both_cameras_are_read_and_either_can_be_the_one_modelled() {
        let dir = tempfile::tempdir().unwrap();
        dataset(dir.path());
        let d = load_demo(dir.path(), &LoadOptions::default()).unwrap();
        assert_eq!(d.images.camera(), "observation.images.front");
        assert_eq!(d.images.len(), 40);
        assert_eq!(d.other_cameras.len(), 1);
        assert_eq!(d.other_cameras[0].camera(), "observation.images.wrist");
        // Frame i shows at row i's time, from either camera.
        let f = d.images.at(d.times[20]).unwrap().unwrap();
        assert!(
            (f.time - d.times[20]).abs() < 1e-6,
            "{} vs {}",
            f.time,
            d.times[20]
        );
        let w = d.other_cameras[0].at(d.times[33]).unwrap().unwrap();
        assert!((w.time - d.times[33]).abs() < 1e-6);
        // The workbench's overlays switch between them; saliency and goals stay with the
        // camera modelled.
        let (mut overlays, _) = funnel::pipeline::overlay::Overlays::new(
            std::sync::Arc::new(d),
            &funnel::pipeline::PriorSpec::parse("baseline").unwrap(),
            None,
        );
        let inputs = funnel::pipeline::RunInputs::new(
            funnel::pipeline::PriorSpec::parse("baseline").unwrap(),
            Default::default(),
            0,
            5,
        )
        .unwrap();
        let job = funnel::pipeline::Job::load(dir.path(), &LoadOptions::default(), inputs).unwrap();
        let prepared = job.prepare(&|_, _| {}).unwrap();
        let mut stepper = job.stepper(prepared).started();
        stepper.step(10);
        let snap = stepper.snapshot();
        let first = overlays.of(&snap);
        assert_eq!(
            (first.camera.as_str(), first.camera_index, first.cameras),
            ("observation.images.front", 0, 2)
        );
        overlays.show_camera(1);
        let second = overlays.of(&snap);
        assert_eq!(second.camera, "observation.images.wrist");
        assert!(second.frame.is_some() && second.projected.is_empty());
        assert_ne!(first.frame.unwrap().rgb, second.frame.unwrap().rgb);
        overlays.show_camera(2);
        assert_eq!(
            overlays.of(&snap).camera_index,
            0,
            "past the last: back to the first"
        );
        // Named on the command line, the wrist camera is the one shown and modelled.
        let opts = LoadOptions {
            topics: funnel::log::TopicOverrides::parse(&["image=observation.images.wrist".into()])
                .unwrap(),
            ..Default::default()
        };
        let d = load_demo(dir.path(), &opts).unwrap();
        assert_eq!(d.images.camera(), "observation.images.wrist");
        assert_eq!(d.other_cameras[0].camera(), "observation.images.front");
    }

    #[test]
    fn info_lists_each_video_and_a_missing_one_leaves_the_joints() {
        let dir = tempfile::tempdir().unwrap();
        dataset(dir.path());
        let text = common::funnel_ok(&["info", dir.path().to_str().unwrap()]);
        assert!(text.contains("AV1 64x48, 30.000 fps, 40 frames"), "{text}");
        assert!(
            text.contains("H.264 64x48, 30.000 fps, 40 frames"),
            "{text}"
        );
        assert!(
            !text.contains("frames are placed by their own times"),
            "{text}"
        );
        // An episode list that disagrees with the video's frames: a note, frames placed
        // by their own times.
        std::fs::write(
            dir.path().join("meta/episodes.jsonl"),
            "{\"episode_index\": 0, \"length\": 50}\n",
        )
        .unwrap();
        let d = load_demo(dir.path(), &LoadOptions::default()).unwrap();
        assert_eq!(d.images.len(), 40);
        let notes = d.notes.join("\n");
        assert!(
            notes.contains(
                "40 frames in the episode's stretch of the video, but the episode has 50 rows"
            ),
            "{notes}"
        );
        std::fs::remove_file(
            dir.path()
                .join("videos/chunk-000/observation.images.wrist/episode_000000.mp4"),
        )
        .unwrap();
        std::fs::write(
            dir.path()
                .join("videos/chunk-000/observation.images.front/episode_000000.mp4"),
            b"not a video",
        )
        .unwrap();
        let d = load_demo(dir.path(), &LoadOptions::default()).unwrap();
        assert!(d.images.is_empty() && d.other_cameras.is_empty());
        assert_eq!(d.len(), 40);
        let notes = d.notes.join("\n");
        assert!(
            notes.contains("observation.images.front") && notes.contains("not a readable MP4"),
            "{notes}"
        );
        assert!(
            notes.contains("observation.images.wrist") && notes.contains("cannot read"),
            "{notes}"
        );
    }
}

#[test]
fn a_codec_not_decoded_is_named_and_refused_by_frame() {
    let v = VideoStream::open(&fixture("hevc.mp4")).unwrap();
    assert!(
        matches!(&v.codec, Codec::Other(c) if c.starts_with("hev1") || c.starts_with("hvc1")),
        "{:?}",
        v.codec
    );
    assert!(!v.decodable());
    assert!(v.describe().contains("not decoded"), "{}", v.describe());
    let e = v.frame(0).unwrap_err();
    assert!(
        format!("{e:#}").contains("Funnel decodes AV1 and H.264"),
        "{e:#}"
    );
}

#[test]
fn a_seek_far_into_one_long_group_is_refused_and_stepping_there_is_not() {
    // 1,100 frames after one keyframe.
    let v = VideoStream::open(&fixture("h264-long-gop.mp4")).unwrap();
    assert_eq!((v.len(), v.keyframes()), (1100, 1));
    let e = v.frame(1099).unwrap_err();
    assert!(
        format!("{e:#}").contains("more than 1024 frames after its keyframe"),
        "{e:#}"
    );
    // Frame by frame, as the workbench plays, every frame comes out.
    let first = v.frame(0).unwrap();
    let mut last = first.clone();
    for i in 1..1100 {
        last = v.frame(i).unwrap();
    }
    assert!((last.time - 1099.0 / 30.0).abs() < 1e-6, "{}", last.time);
    assert_ne!(first.rgb, last.rgb);
    // A seek back within 1,024 frames of the keyframe decodes from it again; forward from
    // there carries on; back beyond 1,024 frames of the keyframe is refused again.
    assert!(v.frame(1000).is_ok());
    assert!(v.frame(1060).is_ok());
    assert!(v.frame(1055).is_err());
}
