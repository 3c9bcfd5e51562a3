//! Writing a simulated demonstration as rosbag2 would: ROS 2 profile, CDR payloads,
//! ros2msg schemas, zstd chunks, plus Funnel's JSON ground-truth channels.

use super::{Recording, Scene};
use crate::log::ros::{self, *};
use crate::robot::RobotModel;
use crate::truth::{
    GROUND_TRUTH_JSON_SCHEMA, GROUND_TRUTH_SCHEMA, GROUND_TRUTH_TOPIC, SCENE_JSON_SCHEMA,
    SCENE_SCHEMA, SCENE_TOPIC,
};
use anyhow::{Context, Result};
use mcap::records::MessageHeader;
use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::Path;

/// Log time of the first sample: a fixed epoch so that output is byte-identical.
pub const START_NS: u64 = 1_700_000_000_000_000_000;

const QOS_VOLATILE: &str = "- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n  deadline:\n    sec: 2147483647\n    nsec: 4294967295\n  lifespan:\n    sec: 2147483647\n    nsec: 4294967295\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 2147483647\n    nsec: 4294967295\n  avoid_ros_namespace_conventions: false\n";

fn qos(latched: bool) -> BTreeMap<String, String> {
    let text = if latched {
        QOS_VOLATILE.replace("durability: 2", "durability: 1")
    } else {
        QOS_VOLATILE.to_string()
    };
    BTreeMap::from([("offered_qos_profiles".to_string(), text)])
}

/// Write the recording; camera frames are rendered one at a time as they are written.
pub fn write_mcap(
    path: &Path,
    robot: &RobotModel,
    urdf_text: &str,
    scene: &Scene,
    rec: &Recording,
    params: Option<&super::InspectionOptions>,
) -> Result<()> {
    let params = params.map(serde_json::to_value).transpose()?;
    write_mcap_with(path, robot, Some(urdf_text), scene, rec, params)
}

/// [`write_mcap`] with the description optional (a log without /robot_description) and
/// any generation parameters, recorded in the scene for evaluation breakdowns.
pub fn write_mcap_with(
    path: &Path,
    robot: &RobotModel,
    urdf_text: Option<&str>,
    scene: &Scene,
    rec: &Recording,
    params: Option<serde_json::Value>,
) -> Result<()> {
    write_mcap_paced(path, robot, urdf_text, scene, rec, params, None)
}

/// Writing a log at the pace it was recorded, as a recorder on a robot would: each
/// sample once its time has come (at `speed` times real time), and a chunk finished and
/// flushed every `chunk_seconds` of recording, so a reader sees the file grow.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pace {
    pub speed: f64,
    pub chunk_seconds: f64,
}

impl Pace {
    pub fn check(&self) -> Result<()> {
        if !(self.speed.is_finite() && self.speed > 0.0) {
            anyhow::bail!("the speed is a factor above 0, got {}", self.speed);
        }
        if !(self.chunk_seconds.is_finite() && self.chunk_seconds > 0.0) {
            anyhow::bail!(
                "chunk_seconds is a number of seconds above 0, got {}",
                self.chunk_seconds
            );
        }
        Ok(())
    }
}

/// [`write_mcap_with`], at the pace of the recording when `pace` is given. Chunks end at
/// the same samples whatever the speed, so the file's bytes do not depend on it.
pub fn write_mcap_paced(
    path: &Path,
    robot: &RobotModel,
    urdf_text: Option<&str>,
    scene: &Scene,
    rec: &Recording,
    params: Option<serde_json::Value>,
    pace: Option<Pace>,
) -> Result<()> {
    if let Some(p) = &pace {
        p.check()?;
    }
    let file =
        std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let writer = mcap::WriteOptions::new()
        .profile("ros2")
        .library(format!("funnel {}", env!("CARGO_PKG_VERSION")))
        .compression(Some(mcap::Compression::Zstd))
        .compression_threads(0)
        .chunk_size(Some(4 * 1024 * 1024))
        .create(BufWriter::new(file))
        .with_context(|| format!("cannot start MCAP file {}", path.display()))?;
    let mut sink = Sink {
        writer,
        sequence: BTreeMap::new(),
    };
    let channels = Channels::add(
        &mut sink.writer,
        !rec.frames.is_empty(),
        urdf_text.is_some(),
    )?;
    write_latched(&mut sink, &channels, urdf_text, scene, rec, params)?;

    let cam = &scene.camera;
    let camera_info = camera_info_of(cam);
    let mut next_image = 0;
    let started = std::time::Instant::now();
    let mut chunk_from = 0u64;
    for i in 0..rec.stamps_ns.len() {
        let t = START_NS + rec.stamps_ns[i];
        if let Some(p) = &pace {
            let at = rec.stamps_ns[i];
            if at.saturating_sub(chunk_from) as f64 * 1e-9 >= p.chunk_seconds {
                sink.writer
                    .flush()
                    .with_context(|| format!("cannot write {}", path.display()))?;
                chunk_from = at;
            }
            let due = std::time::Duration::from_secs_f64(at as f64 * 1e-9 / p.speed);
            if let Some(wait) = due.checked_sub(started.elapsed()) {
                std::thread::sleep(wait);
            }
        }
        sink.put(channels.joints, t, &encode(&joint_state_at(rec, i, t)))?;
        sink.put(
            channels.truth,
            t,
            serde_json::to_string(&rec.truth[i])?.as_bytes(),
        )?;
        while next_image < rec.frames.len() && rec.frames[next_image].0 == i {
            let img = Image {
                header: header(t, &cam.frame_id),
                height: cam.height,
                width: cam.width,
                encoding: "rgb8".into(),
                is_bigendian: 0,
                step: cam.width * 3,
                data: rec.render_frame(robot, scene, next_image),
            };
            let mut info = camera_info.clone();
            info.header = header(t, &cam.frame_id);
            sink.put(channels.image, t, &encode(&img))?;
            sink.put(channels.info, t, &encode(&info))?;
            next_image += 1;
        }
    }
    sink.writer
        .finish()
        .with_context(|| format!("cannot finish MCAP file {}", path.display()))?;
    Ok(())
}

/// The writer, with each channel's message count (its next sequence number).
struct Sink<W: std::io::Write + std::io::Seek> {
    writer: mcap::Writer<W>,
    sequence: BTreeMap<u16, u32>,
}

impl<W: std::io::Write + std::io::Seek> Sink<W> {
    fn put(&mut self, channel: u16, t: u64, data: &[u8]) -> Result<()> {
        let s = self.sequence.entry(channel).or_insert(0);
        *s += 1;
        self.writer.write_to_known_channel(
            &MessageHeader {
                channel_id: channel,
                sequence: *s,
                log_time: t,
                publish_time: t,
            },
            data,
        )?;
        Ok(())
    }
}

/// The channels a simulated log has. A recording without a camera has no camera channels
/// (their ids are 0), one without a description no /robot_description.
struct Channels {
    joints: u16,
    image: u16,
    info: u16,
    tf_static: u16,
    description: Option<u16>,
    truth: u16,
    scene: u16,
}

impl Channels {
    fn add<W: std::io::Write + std::io::Seek>(
        w: &mut mcap::Writer<W>,
        camera: bool,
        description: bool,
    ) -> Result<Channels> {
        let mut channel = |topic: &str, schema: &str, latched: bool| -> Result<u16> {
            let text = ros::schema_text(schema).expect("known schema");
            let sid = w.add_schema(schema, "ros2msg", text.as_bytes())?;
            Ok(w.add_channel(sid, topic, "cdr", &qos(latched))?)
        };
        let joints = channel("/joint_states", JOINT_STATE, false)?;
        let (image, info) = if camera {
            (
                channel("/camera/image_raw", IMAGE, false)?,
                channel("/camera/camera_info", CAMERA_INFO, false)?,
            )
        } else {
            (0, 0)
        };
        let tf_static = channel("/tf_static", TF_MESSAGE, true)?;
        let description = description
            .then(|| channel("/robot_description", STRING, true))
            .transpose()?;
        let gt_schema = w.add_schema(
            GROUND_TRUTH_SCHEMA,
            "jsonschema",
            GROUND_TRUTH_JSON_SCHEMA.as_bytes(),
        )?;
        let truth = w.add_channel(gt_schema, GROUND_TRUTH_TOPIC, "json", &BTreeMap::new())?;
        let scene_schema =
            w.add_schema(SCENE_SCHEMA, "jsonschema", SCENE_JSON_SCHEMA.as_bytes())?;
        let scene = w.add_channel(scene_schema, SCENE_TOPIC, "json", &BTreeMap::new())?;
        Ok(Channels {
            joints,
            image,
            info,
            tf_static,
            description,
            truth,
            scene,
        })
    }
}

fn header(t: u64, frame: &str) -> Header {
    Header {
        stamp: Time::from_nanos(t),
        frame_id: frame.into(),
    }
}

/// Latched topics first, as a recorder that subscribed before the run would see them:
/// the description, the camera's mount and the scene with its ground truth.
fn write_latched<W: std::io::Write + std::io::Seek>(
    sink: &mut Sink<W>,
    channels: &Channels,
    urdf_text: Option<&str>,
    scene: &Scene,
    rec: &Recording,
    params: Option<serde_json::Value>,
) -> Result<()> {
    if let (Some(ch), Some(text)) = (channels.description, urdf_text) {
        sink.put(
            ch,
            START_NS,
            &encode(&RosString {
                data: text.to_string(),
            }),
        )?;
    }
    let cam = &scene.camera;
    let pose = cam.optical_in_base;
    let tf = TFMessage {
        transforms: vec![TransformStamped {
            header: header(START_NS, &crate::log::camera_parent_frame()),
            child_frame_id: cam.frame_id.clone(),
            transform: Transform {
                translation: Vector3 {
                    x: pose.translation.x,
                    y: pose.translation.y,
                    z: pose.translation.z,
                },
                rotation: Quaternion {
                    x: pose.rotation.i,
                    y: pose.rotation.j,
                    z: pose.rotation.k,
                    w: pose.rotation.w,
                },
            },
        }],
    };
    sink.put(channels.tf_static, START_NS, &encode(&tf))?;
    let mut scene_json = serde_json::json!({
        "objects": scene.objects,
        "visits": rec.visits,
        "joint_names": rec.joint_names,
    });
    if !scene.stages.is_empty() {
        scene_json["stages"] = serde_json::to_value(&scene.stages)?;
    }
    // How the demo was generated, for evaluation breakdowns; the paper's scene has none.
    if let Some(p) = params {
        scene_json["params"] = p;
    }
    if let Some(e) = &rec.execution {
        scene_json["execution"] = e.clone();
    }
    sink.put(channels.scene, START_NS, scene_json.to_string().as_bytes())
}

/// The camera's calibration message (its header is set per frame).
fn camera_info_of(cam: &crate::robot::CameraModel) -> CameraInfo {
    let row_major = |m: &dyn Fn(usize, usize) -> f64, rows: usize, cols: usize| -> Vec<f64> {
        (0..rows)
            .flat_map(|r| (0..cols).map(move |c| m(r, c)))
            .collect()
    };
    let k: Vec<f64> = row_major(&|r, c| cam.k[(r, c)], 3, 3);
    let p: Vec<f64> = row_major(&|r, c| cam.p[(r, c)], 3, 4);
    CameraInfo {
        header: header(0, &cam.frame_id),
        height: cam.height,
        width: cam.width,
        distortion_model: "plumb_bob".into(),
        d: vec![0.0; 5],
        k: k.try_into().unwrap(),
        r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: p.try_into().unwrap(),
        binning_x: 0,
        binning_y: 0,
        roi: RegionOfInterest::default(),
    }
}

/// Sample `i` as the driver publishes it: its joints in the driver's order, with the
/// joints it lists but the demo does not move.
fn joint_state_at(rec: &Recording, i: usize, t: u64) -> JointState {
    if rec.extra_joints.is_empty() && rec.message_order.iter().enumerate().all(|(i, &o)| i == o) {
        return JointState {
            header: header(t, ""),
            name: rec.joint_names.clone(),
            position: rec.positions[i].clone(),
            velocity: rec.velocities[i].clone(),
            effort: vec![],
        };
    }
    let names: Vec<String> = rec
        .joint_names
        .iter()
        .cloned()
        .chain(rec.extra_joints.iter().map(|e| e.0.clone()))
        .collect();
    let pos: Vec<f64> = rec.positions[i]
        .iter()
        .copied()
        .chain(rec.extra_joints.iter().map(|e| e.1))
        .collect();
    let vel: Vec<f64> = if rec.velocities[i].is_empty() {
        vec![]
    } else {
        rec.velocities[i]
            .iter()
            .copied()
            .chain(rec.extra_joints.iter().map(|_| 0.0))
            .collect()
    };
    JointState {
        header: header(t, ""),
        name: rec
            .message_order
            .iter()
            .map(|&k| names[k].clone())
            .collect(),
        position: rec.message_order.iter().map(|&k| pos[k]).collect(),
        velocity: if vel.is_empty() {
            vec![]
        } else {
            rec.message_order.iter().map(|&k| vel[k]).collect()
        },
        effort: vec![],
    }
}
