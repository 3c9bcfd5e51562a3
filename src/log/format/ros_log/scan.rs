//! One pass over a ROS 2 log's messages: joint states, camera frames and calibration,
//! `/tf_static`, the robot description and ground truth, each on the topic its role
//! names; and the camera and ground truth made of them.

use super::super::super::{
    mcap_scan, ros, Frame, ImageStore, LoadOptions, Role, FRAME_CACHE_BYTES,
};
use super::{stamp_or_log, RawJoints};
use crate::mend::{LoadOption, Mend};
use crate::robot::{CameraModel, RobotModel};
use crate::truth::TruthSample;
use anyhow::{anyhow, bail, Result};
use mcap_scan::ChannelMeta;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use std::collections::HashMap;
use std::path::Path;

/// What one pass over a log's messages gathers, each by its role.
pub(super) struct Scanned {
    pub(super) raw: Vec<RawJoints>,
    pub(super) images: ImageStore,
    /// The first camera frame decoded in full (a format Funnel cannot read shows at load).
    pub(super) first_frame: Option<Result<()>>,
    pub(super) camera_info: Option<ros::CameraInfo>,
    pub(super) tfs: Vec<ros::TransformStamped>,
    pub(super) description: Option<String>,
    pub(super) truth_by_time: HashMap<u64, TruthSample>,
    pub(super) scene: Option<serde_json::Value>,
}

/// One pass over the messages of the topics with a role: joint states as they came,
/// images indexed (decoded on demand), and the rest of what a demonstration needs.
pub(super) fn scan_messages(
    log_data: &std::sync::Arc<mcap_scan::LogData>,
    topic_role: &HashMap<String, Role>,
    joint_topics: &[String],
    opts: &LoadOptions,
) -> Result<Scanned> {
    let log = &**log_data;
    let joint_topic_names: HashMap<String, std::sync::Arc<str>> = joint_topics
        .iter()
        .map(|t| (t.clone(), std::sync::Arc::from(t.as_str())))
        .collect();
    // The distinct lists of joint names seen: messages share them (a driver repeats one
    // list, or alternates a few when it splits a tick).
    let mut name_lists: Vec<std::sync::Arc<Vec<String>>> = Vec::new();

    let mut raw: Vec<RawJoints> = Vec::new();
    let mut images = ImageStore::new(
        log_data.clone(),
        opts.frame_cache_bytes.unwrap_or(FRAME_CACHE_BYTES),
    );
    let mut first_frame: Option<Result<()>> = None;
    let mut camera_info: Option<ros::CameraInfo> = None;
    let mut tfs: Vec<ros::TransformStamped> = Vec::new();
    let mut description: Option<String> = None;
    let mut truth_by_time: HashMap<u64, TruthSample> = HashMap::new();
    let mut scene: Option<serde_json::Value> = None;

    let want = |m: &ChannelMeta| match topic_role.get(&m.topic) {
        Some(Role::Image) => !opts.skip_images,
        Some(_) => true,
        None => false,
    };
    mcap_scan::scan_with_progress(
        log,
        want,
        |meta, header, data, at| {
            let role = topic_role[&meta.topic];
            let ty = ros::normalise_type_name(&meta.schema_name);
            match role {
                Role::Joints => {
                    let m: ros::JointState =
                        ros::decode(data, ros::JOINT_STATE).map_err(|e| anyhow!(e))?;
                    if m.position.len() != m.name.len() {
                        bail!(
                            "JointState has {} names but {} positions",
                            m.name.len(),
                            m.position.len()
                        );
                    }
                    let names = match name_lists.iter().rev().find(|l| ***l == m.name) {
                        Some(l) => l.clone(),
                        None => {
                            let l = std::sync::Arc::new(m.name);
                            if name_lists.len() < 64 {
                                name_lists.push(l.clone());
                            }
                            l
                        }
                    };
                    raw.push(RawJoints {
                        stamp_ns: stamp_or_log(&m.header, header.log_time),
                        log_ns: header.log_time,
                        topic: joint_topic_names[&meta.topic].clone(),
                        names,
                        position: m.position,
                        velocity: m.velocity,
                    });
                }
                Role::Image => {
                    // Only the stamp now; pixels are decoded when a frame is asked for. The
                    // first frame is decoded in full, so that a format Funnel cannot read is
                    // reported at load.
                    let compressed = ty == ros::COMPRESSED_IMAGE;
                    let h: ros::HeaderOnly = ros::decode(
                        data,
                        if compressed {
                            ros::COMPRESSED_IMAGE
                        } else {
                            ros::IMAGE
                        },
                    )
                    .map_err(|e| anyhow!(e))?;
                    let stamp = stamp_or_log(&h.header, header.log_time);
                    if first_frame.is_none() {
                        first_frame = Some(if compressed {
                            ros::decode::<ros::CompressedImage>(data, ros::COMPRESSED_IMAGE)
                                .map_err(|e| anyhow!(e))
                                .and_then(|m| Frame::from_compressed(&m, stamp).map(|_| ()))
                        } else {
                            ros::decode::<ros::Image>(data, ros::IMAGE)
                                .map_err(|e| anyhow!(e))
                                .and_then(|m| Frame::from_raw(&m, stamp).map(|_| ()))
                        });
                    }
                    images.push(stamp, at, compressed);
                }
                Role::CameraInfo => {
                    if camera_info.is_none() {
                        camera_info =
                            Some(ros::decode(data, ros::CAMERA_INFO).map_err(|e| anyhow!(e))?);
                    }
                }
                Role::TfStatic => {
                    let m: ros::TFMessage =
                        ros::decode(data, ros::TF_MESSAGE).map_err(|e| anyhow!(e))?;
                    tfs.extend(m.transforms);
                }
                Role::RobotDescription => {
                    if description.is_none() {
                        let m: ros::RosString =
                            ros::decode(data, ros::STRING).map_err(|e| anyhow!(e))?;
                        description = Some(m.data);
                    }
                }
                Role::GroundTruth => {
                    let t: TruthSample = serde_json::from_slice(data)
                        .map_err(|e| anyhow!("ground truth is not the expected JSON: {e}"))?;
                    truth_by_time.insert(header.log_time, t);
                }
                Role::Scene => {
                    scene = Some(
                        serde_json::from_slice(data)
                            .map_err(|e| anyhow!("scene is not JSON: {e}"))?,
                    );
                }
            }
            Ok(())
        },
        &opts.progress,
    )?;

    Ok(Scanned {
        raw,
        images,
        first_frame,
        camera_info,
        tfs,
        description,
        truth_by_time,
        scene,
    })
}

/// The camera model, when the log has one that can be placed (saying why not in `notes`).
pub(super) fn camera_of(
    robot: &RobotModel,
    camera_info: Option<&ros::CameraInfo>,
    no_images: bool,
    tfs: &[ros::TransformStamped],
    opts: &LoadOptions,
    notes: &mut Vec<String>,
) -> Option<CameraModel> {
    match (camera_info, no_images) {
        _ if robot.joint_space => {
            if camera_info.is_some() || !no_images {
                notes.push("no camera model: without a robot description goals cannot be placed in the images (give the robot's URDF: load option `urdf`)".into());
            }
            None
        }
        (Some(ci), _) => match camera_from(ci, tfs, &robot.chain.base, opts.camera_pose) {
            Ok(c) => Some(c),
            Err(e) => {
                notes.push(format!("no camera model: {e}"));
                None
            }
        },
        (None, false) => {
            notes.push("images but no CameraInfo: goals cannot be projected".into());
            None
        }
        (None, true) => None,
    }
}

/// Ground truth per joint sample: a sidecar file (given, or beside the log when the log
/// has no truth channel), else the log's own channel when it covers every sample.
pub(super) fn truth_of(
    path: &Path,
    opts: &LoadOptions,
    truth_by_time: &HashMap<u64, TruthSample>,
    times: &[f64],
    log_times: &[u64],
    notes: &mut Vec<String>,
) -> Result<Option<Vec<TruthSample>>> {
    let sidecar = match &opts.truth {
        Some(p) => Some((p.clone(), true)),
        None => {
            let p = crate::truth::sidecar_path(path);
            (truth_by_time.is_empty() && p.exists()).then_some((p, false))
        }
    };
    Ok(if let Some((p, given)) = sidecar {
        crate::truth::read_sidecar(&p, given, times, notes)?
    } else if truth_by_time.is_empty() {
        None
    } else {
        let t: Option<Vec<TruthSample>> = log_times
            .iter()
            .map(|lt| truth_by_time.get(lt).cloned())
            .collect();
        if t.is_none() {
            notes.push("ground truth does not cover every joint sample; ignored".into());
        }
        t
    })
}

pub(super) fn iso_of(t: &ros::Transform) -> Isometry3<f64> {
    let q = &t.rotation;
    Isometry3::from_parts(
        Translation3::new(t.translation.x, t.translation.y, t.translation.z),
        UnitQuaternion::from_quaternion(Quaternion::new(q.w, q.x, q.y, q.z)),
    )
}

/// The camera of a CameraInfo, placed by walking `/tf_static` from its frame to `base`.
pub(super) fn camera_from(
    ci: &ros::CameraInfo,
    tfs: &[ros::TransformStamped],
    base: &str,
    given: Option<Isometry3<f64>>,
) -> Result<CameraModel> {
    let frame = ci.header.frame_id.trim_start_matches('/').to_string();
    let camera = |pose| {
        CameraModel::from_calibration((ci.width, ci.height), &ci.k, &ci.p, &frame, pose)
            .map_err(|e| anyhow::anyhow!("CameraInfo: {e}"))
    };
    if let Some(pose) = given {
        return camera(pose);
    }
    let by_child: HashMap<&str, &ros::TransformStamped> = tfs
        .iter()
        .map(|t| (t.child_frame_id.trim_start_matches('/'), t))
        .collect();
    let mut pose = Isometry3::identity();
    let mut at = frame.as_str();
    let mut hops = 0;
    while at != base {
        let t = by_child.get(at).ok_or_else(|| {
            anyhow::Error::from(Mend::load(
                &[LoadOption::CameraPose],
                format!(
                    "camera frame '{frame}' has no /tf_static path to '{base}' (stuck at '{at}'); \
                 give it (load option `camera_pose`, x,y,z,qx,qy,qz,qw)"
                ),
            ))
        })?;
        pose = iso_of(&t.transform) * pose;
        at = t.header.frame_id.trim_start_matches('/');
        hops += 1;
        if hops > tfs.len() {
            bail!("/tf_static has a cycle through '{at}'");
        }
    }
    camera(pose)
}
