//! Demonstration logs: ROS 2 MCAP files (or rosbag2 folders) in, a checked [`Demo`] out.
//! Everything after this module reads only `Demo`.

pub mod bag_writer;
pub mod camera_info;
pub mod catalogue;
mod choice;
mod decimate;
mod error;
pub mod format;
pub mod growing;
mod image;
mod info;
mod joints;
pub mod mcap_records;
pub mod mcap_scan;
pub mod parquet_footer;
mod quiet;
pub mod ros;
pub mod sqlite_bag;
mod table;
pub mod velocity;
#[cfg(feature = "video")]
pub mod video;

pub use choice::{choose_robot, given_robot, GivenRobot, JOINT_SPACE_NOTE};
pub use error::LogError;
pub use format::describe;
#[cfg(feature = "lerobot")]
pub use format::lerobot;
pub use format::ros_log::{exercise, exercise_sqlite, load_demo_bytes, load_growing};
pub use format::{content_hash, format_of, load_demo, load_hashed, Format};
pub use image::{Frame, ImageStore, FRAME_CACHE_BYTES};
pub use info::{describe_log, LogInfo};

use crate::mend::{LoadOption, Mend};
use crate::robot::{CameraModel, ChainSpec, RobotModel};
use crate::truth::TruthSample;
pub use crate::truth::{GROUND_TRUTH_SCHEMA, GROUND_TRUTH_TOPIC, SCENE_SCHEMA, SCENE_TOPIC};
use anyhow::Result;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

pub fn camera_parent_frame() -> String {
    crate::robot::DEFAULT_BASE.to_string()
}

/// What a channel is used for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    Joints,
    Image,
    CameraInfo,
    TfStatic,
    RobotDescription,
    GroundTruth,
    Scene,
}

impl Role {
    pub const ALL: [Role; 7] = [
        Role::Joints,
        Role::Image,
        Role::CameraInfo,
        Role::TfStatic,
        Role::RobotDescription,
        Role::GroundTruth,
        Role::Scene,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Role::Joints => "joints",
            Role::Image => "image",
            Role::CameraInfo => "camera_info",
            Role::TfStatic => "tf_static",
            Role::RobotDescription => "robot_description",
            Role::GroundTruth => "ground_truth",
            Role::Scene => "scene",
        }
    }

    fn parse(s: &str) -> Option<Role> {
        Role::ALL.into_iter().find(|r| r.name() == s)
    }

    /// The role a channel takes by its schema (and, for ambiguous types, its topic).
    pub fn of_channel(topic: &str, schema: &str, message_encoding: &str) -> Option<Role> {
        let ty = ros::normalise_type_name(schema);
        if message_encoding == "json" {
            return match schema {
                GROUND_TRUTH_SCHEMA => Some(Role::GroundTruth),
                SCENE_SCHEMA => Some(Role::Scene),
                _ => None,
            };
        }
        if message_encoding != "cdr" {
            return None;
        }
        match ty.as_str() {
            ros::JOINT_STATE => Some(Role::Joints),
            ros::IMAGE | ros::COMPRESSED_IMAGE => Some(Role::Image),
            ros::CAMERA_INFO => Some(Role::CameraInfo),
            ros::TF_MESSAGE if topic.ends_with("tf_static") => Some(Role::TfStatic),
            ros::STRING if topic.ends_with("robot_description") => Some(Role::RobotDescription),
            _ => None,
        }
    }
}

/// Units of joint positions in a dataset that does not say.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AngleUnits {
    Radians,
    Degrees,
    /// LeRobot's calibrated range: -100..100 for the body, 0..100 for a gripper.
    Normalised,
}

impl std::str::FromStr for AngleUnits {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "radians" | "rad" => Ok(AngleUnits::Radians),
            "degrees" | "deg" => Ok(AngleUnits::Degrees),
            "normalised" | "normalized" | "range" => Ok(AngleUnits::Normalised),
            _ => Err(format!(
                "units are radians, degrees or normalised, got '{s}'"
            )),
        }
    }
}

/// Whether `path` is a dataset of episodes (a LeRobot dataset), not one demonstration.
pub fn is_dataset(path: &Path) -> bool {
    format_of(path).holds_episodes()
}

/// One demonstration to read: a log, or one episode of a LeRobot dataset.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogSource {
    pub path: PathBuf,
    pub episode: Option<usize>,
}

impl LogSource {
    pub fn log(path: &Path) -> Self {
        LogSource {
            path: path.to_path_buf(),
            episode: None,
        }
    }
    /// `base` with this source's episode.
    pub fn options(&self, base: &LoadOptions) -> LoadOptions {
        LoadOptions {
            episode: self.episode.or(base.episode),
            ..base.clone()
        }
    }
    /// The path, and the episode where there is one, as tables and messages name it.
    pub fn label(&self) -> String {
        match self.episode {
            Some(e) => format!("{} (episode {e})", self.path.display()),
            None => self.path.display().to_string(),
        }
    }
    /// What `path` holds to read: the log itself, or every episode of a dataset (only
    /// `episode` when given).
    pub fn of(path: &Path, episode: Option<usize>) -> Result<Vec<LogSource>> {
        let format = format_of(path);
        if !format.holds_episodes() {
            return Ok(vec![LogSource::log(path)]);
        }
        let episodes = match episode {
            Some(e) => vec![e],
            None => format.episodes(path)?,
        };
        Ok(episodes
            .into_iter()
            .map(|e| LogSource {
                path: path.to_path_buf(),
                episode: Some(e),
            })
            .collect())
    }
}

/// `role=topic` overrides from `--topic`.
#[derive(Debug, Clone, Default)]
pub struct TopicOverrides(pub BTreeMap<Role, String>);

impl TopicOverrides {
    pub fn parse(items: &[String]) -> Result<Self> {
        let mut map = BTreeMap::new();
        for item in items {
            let (role, topic) = item.split_once('=').ok_or_else(|| LogError::BadOverride {
                item: item.clone(),
                roles: role_names(),
            })?;
            let role = Role::parse(role).ok_or_else(|| LogError::UnknownRole {
                role: role.to_string(),
                roles: role_names(),
            })?;
            map.insert(role, topic.to_string());
        }
        Ok(TopicOverrides(map))
    }
}

fn role_names() -> String {
    Role::ALL
        .iter()
        .map(|r| r.name())
        .collect::<Vec<_>>()
        .join(", ")
}

/// Which topic serves each role, after overrides; checks overrides name real topics.
pub fn assign_roles(
    cat: &mcap_scan::Catalogue,
    overrides: &TopicOverrides,
) -> Result<BTreeMap<Role, String>> {
    let mut roles = BTreeMap::new();
    for (role, value) in &overrides.0 {
        // Joints may come from several topics: the first is the one samples are stamped by.
        let topics: Vec<&str> = if *role == Role::Joints {
            value.split(',').map(str::trim).collect()
        } else {
            vec![value.as_str()]
        };
        for topic in &topics {
            if !cat.channels.contains_key(*topic) {
                return Err(LogError::NoSuchTopic {
                    role: role.name(),
                    topic: topic.to_string(),
                    available: cat.channels.keys().cloned().collect::<Vec<_>>().join(", "),
                }
                .into());
            }
        }
        roles.insert(*role, topics[0].to_string());
    }
    let overridden: Vec<&str> = overrides
        .0
        .values()
        .flat_map(|v| v.split(',').map(str::trim))
        .collect();
    for (topic, st) in &cat.channels {
        // A topic given a role by --topic keeps only that role.
        if overridden.contains(&topic.as_str()) {
            continue;
        }
        if let Some(role) = Role::of_channel(topic, &st.schema, &st.message_encoding) {
            if overrides.0.contains_key(&role) {
                continue;
            }
            // The busiest channel wins a role, so /camera/image_raw beats a thumbnail; of
            // joint topics, the robot's own beats a teleoperation leader's or a command's.
            let rank = |t: &str, count: u64| (role != Role::Joints || !is_command_like(t), count);
            if roles
                .get(&role)
                .is_none_or(|t: &String| rank(t, cat.channels[t].count) < rank(topic, st.count))
            {
                roles.insert(role, topic.clone());
            }
        }
    }
    Ok(roles)
}

/// A joint-state topic that carries what the robot was told or what drove it (a leader
/// arm, a command, a target), not what it did.
fn is_command_like(topic: &str) -> bool {
    let t = topic.to_ascii_lowercase();
    [
        "leader",
        "command",
        "cmd",
        "target",
        "desired",
        "goal",
        "teleop",
        "reference",
    ]
    .iter()
    .any(|w| t.contains(w))
}

/// Every topic joint states are read from: the joints role's topic first (samples are
/// stamped by it), then the rest of `--topic joints=A,B,...`, or without that every other
/// JointState topic, which adds only joints the first does not name (a gripper published
/// by its own node; a leader arm naming the same joints adds nothing).
pub fn joint_topics(
    cat: &mcap_scan::Catalogue,
    overrides: &TopicOverrides,
    roles: &BTreeMap<Role, String>,
) -> Vec<String> {
    let Some(primary) = roles.get(&Role::Joints) else {
        return Vec::new();
    };
    if let Some(list) = overrides.0.get(&Role::Joints) {
        return list.split(',').map(|t| t.trim().to_string()).collect();
    }
    let taken: Vec<&String> = roles.values().collect();
    let mut topics = vec![primary.clone()];
    topics.extend(
        cat.channels
            .values()
            .filter(|c| {
                Role::of_channel(&c.topic, &c.schema, &c.message_encoding) == Some(Role::Joints)
                    && !taken.contains(&&c.topic)
                    && !is_command_like(&c.topic)
                    && !overrides
                        .0
                        .values()
                        .any(|v| v.split(',').any(|t| t.trim() == c.topic))
            })
            .map(|c| c.topic.clone()),
    );
    topics
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum VelocitySource {
    Message,
    FiniteDifference,
}

#[derive(Debug, Clone, Default)]
pub struct LoadOptions {
    pub urdf: Option<PathBuf>,
    /// A bundled robot by short name ([`crate::robot::select::BUNDLED_SHORT`]), for a
    /// log or format that names none (UR RTDE recordings).
    pub robot: Option<String>,
    pub chain: Option<ChainSpec>,
    pub topics: TopicOverrides,
    /// A LeRobot dataset's episode to load (default: its first).
    pub episode: Option<usize>,
    /// A LeRobot dataset's position units (default: read off the values where they tell).
    pub units: Option<AngleUnits>,
    /// The joints to model when the robot has no description (default: every joint that
    /// moves); ignored when a description or a bundled robot gives the chain.
    pub joints: Option<Vec<String>>,
    /// Bytes of decoded frames kept in memory (default [`FRAME_CACHE_BYTES`]); frames
    /// are decoded from the log when asked.
    pub frame_cache_bytes: Option<usize>,
    pub skip_images: bool,
    /// Camera optical frame pose in the chain's base frame, overriding `/tf_static`.
    pub camera_pose: Option<Isometry3<f64>>,
    /// The camera's calibration, a ROS camera_info YAML, for a format that keeps none
    /// (a LeRobot dataset's videos); with `camera_pose` it makes the camera model.
    pub camera_info: Option<PathBuf>,
    /// Told how far the read of a long log has come.
    pub progress: mcap_scan::Progress,
    /// Ground truth from this sidecar file (default: `LOG.truth.json` when the log has no
    /// ground-truth channel and that file exists).
    pub truth: Option<PathBuf>,
    /// Explain only the samples from this many seconds into the log (default: its start,
    /// or where a Funnel execution's look move ended) up to `to_s` (default: its end).
    pub from_s: Option<f64>,
    pub to_s: Option<f64>,
}

/// Parse `x,y,z,qx,qy,qz,qw` (metres; a unit quaternion, normalised here).
pub fn parse_pose(s: &str) -> Result<Isometry3<f64>> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| anyhow::Error::from(Mend::load(&[LoadOption::CameraPose], format!("a camera pose (load option `camera_pose`) is x,y,z,qx,qy,qz,qw as numbers, got '{s}'"))))?;
    if v.len() != 7 || v.iter().any(|x| !x.is_finite()) {
        return Err(Mend::load(&[LoadOption::CameraPose], format!("a camera pose (load option `camera_pose`) is 7 finite numbers x,y,z,qx,qy,qz,qw, got '{s}'")).into());
    }
    let q = Quaternion::new(v[6], v[3], v[4], v[5]);
    if q.norm() < 1e-9 {
        return Err(Mend::load(
            &[LoadOption::CameraPose],
            "camera pose (load option `camera_pose`): the quaternion is zero",
        )
        .into());
    }
    Ok(Isometry3::from_parts(
        Translation3::new(v[0], v[1], v[2]),
        UnitQuaternion::from_quaternion(q),
    ))
}

/// A loaded demonstration: joint samples of the modelled chain, in time order.
#[derive(Debug, Clone)]
pub struct Demo {
    pub source: PathBuf,
    pub robot: RobotModel,
    pub joint_names: Vec<String>,
    /// Seconds since the first sample.
    pub times: Vec<f64>,
    pub start_ns: u64,
    /// Row-major, `len() x dof()`.
    pub positions: Vec<f64>,
    pub velocities: Vec<f64>,
    pub velocity_source: VelocitySource,
    /// Samples either side that went into each estimated velocity (0: from the messages).
    pub velocity_half_window: usize,
    /// Camera frames, decoded on demand: the camera `camera` models, which the
    /// attribution prior and grounding read.
    pub images: std::sync::Arc<ImageStore>,
    /// The recording's other cameras, to look at (a dataset's wrist and top views).
    pub other_cameras: Vec<std::sync::Arc<ImageStore>>,
    pub camera: Option<CameraModel>,
    /// Per joint sample, when the log carries Funnel's ground-truth channel.
    pub truth: Option<Vec<TruthSample>>,
    pub scene: Option<serde_json::Value>,
    /// Human-readable facts about how the log was interpreted.
    pub notes: Vec<String>,
    /// Every topic of the log.
    pub topics: Vec<String>,
    /// The episode of a LeRobot dataset this demonstration is.
    pub episode: Option<usize>,
}

impl Demo {
    /// The first `n` samples (images and notes shared), for reading a run part-way.
    pub fn prefix(&self, n: usize) -> Demo {
        let n = n.min(self.len());
        let d = self.dof();
        Demo {
            source: self.source.clone(),
            robot: self.robot.clone(),
            joint_names: self.joint_names.clone(),
            times: self.times[..n].to_vec(),
            start_ns: self.start_ns,
            positions: self.positions[..n * d].to_vec(),
            velocities: self.velocities[..n * d].to_vec(),
            velocity_source: self.velocity_source,
            velocity_half_window: self.velocity_half_window,
            images: self.images.clone(),
            other_cameras: self.other_cameras.clone(),
            camera: self.camera.clone(),
            truth: self
                .truth
                .as_ref()
                .map(|t| t.iter().filter(|s| s.sample < n).cloned().collect()),
            scene: self.scene.clone(),
            notes: self.notes.clone(),
            topics: self.topics.clone(),
            episode: self.episode,
        }
    }

    /// The demonstration of some of its joints alone (`columns`, arm joints first, then
    /// any gripper's), modelled in joint space: one arm of a two-armed robot. Truth of
    /// the whole robot does not carry over; images and notes are shared.
    pub fn joints_only(&self, columns: &[usize], note: String) -> Demo {
        let d = self.dof();
        let (grippers, arm): (Vec<usize>, Vec<usize>) = columns
            .iter()
            .partition(|&&j| RobotModel::is_gripper_name(&self.joint_names[j]));
        let columns: Vec<usize> = arm.iter().chain(&grippers).copied().collect();
        let name = |j: &usize| self.joint_names[*j].clone();
        let (arm, end): (Vec<String>, Vec<String>) = (
            arm.iter().map(name).collect(),
            grippers.iter().map(name).collect(),
        );
        // The arm's own chain, where the description gave one, with its joints in the
        // chain's order and its gripper's after.
        let own = self.robot.arms.iter().find(|m| {
            let chain = m.joint_names();
            chain.len() == arm.len() && chain.iter().all(|j| arm.contains(j))
        });
        let (robot, columns) = match own {
            Some(m) => {
                let at = |n: &String| self.joint_names.iter().position(|x| x == n);
                let cols: Vec<usize> = m.joint_names().iter().chain(&end).filter_map(at).collect();
                (m.clone(), cols)
            }
            None => (RobotModel::joint_space(&arm, &end), columns),
        };
        let pick = |values: &[f64]| -> Vec<f64> {
            (0..self.len())
                .flat_map(|t| columns.iter().map(move |&j| values[t * d + j]))
                .collect()
        };
        let names: Vec<String> = columns.iter().map(name).collect();
        let mut notes = self.notes.clone();
        notes.push(note);
        if !robot.joint_space {
            notes.push(format!(
                "its chain from the description: {} -> {} ({} joints), with forward kinematics",
                robot.chain.base,
                robot.chain.tip,
                robot.dof()
            ));
        }
        Demo {
            source: self.source.clone(),
            robot,
            joint_names: names,
            times: self.times.clone(),
            start_ns: self.start_ns,
            positions: pick(&self.positions),
            velocities: pick(&self.velocities),
            velocity_source: self.velocity_source,
            velocity_half_window: self.velocity_half_window,
            images: self.images.clone(),
            other_cameras: self.other_cameras.clone(),
            camera: None,
            truth: None,
            scene: None,
            notes,
            topics: self.topics.clone(),
            episode: self.episode,
        }
    }

    pub fn len(&self) -> usize {
        self.times.len()
    }
    pub fn is_empty(&self) -> bool {
        self.times.is_empty()
    }
    pub fn dof(&self) -> usize {
        self.joint_names.len()
    }
    /// Joints of the kinematic chain: the first entries of every state; any after them
    /// are end joints (a gripper).
    pub fn arm_dof(&self) -> usize {
        self.robot.dof()
    }
    /// Per modelled joint, its kind in the robot model (none in joint space).
    pub fn joint_kinds(&self) -> Vec<Option<crate::robot::JointKind>> {
        let kinds = self.robot.chain.joints.iter().chain(&self.robot.end_joints);
        let kind = |name: &str| kinds.clone().find(|j| j.name == name).map(|j| j.kind);
        self.joint_names.iter().map(|n| kind(n)).collect()
    }
    /// Per modelled joint, whether it is continuous (its angle wraps).
    pub fn continuous_joints(&self) -> Vec<bool> {
        self.joint_kinds()
            .into_iter()
            .map(|k| k == Some(crate::robot::JointKind::Continuous))
            .collect()
    }
    pub fn position(&self, t: usize) -> &[f64] {
        let d = self.dof();
        &self.positions[t * d..(t + 1) * d]
    }
    pub fn velocity(&self, t: usize) -> &[f64] {
        let d = self.dof();
        &self.velocities[t * d..(t + 1) * d]
    }
    /// The latest image at or before time `t` (seconds since the first sample), decoded.
    pub fn image_at(&self, t: f64) -> Option<Result<std::sync::Arc<Frame>>> {
        self.images.at(t)
    }
    /// Median sample interval in seconds.
    pub fn sample_interval(&self) -> f64 {
        sample_interval_of(&self.times)
    }
}

/// Median interval between increasing stamps (1 s when there are none).
pub fn sample_interval_of(times: &[f64]) -> f64 {
    let mut d: Vec<f64> = times
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|d| *d > 0.0)
        .collect();
    if d.is_empty() {
        return 1.0;
    }
    d.sort_by(|a, b| a.total_cmp(b));
    d[d.len() / 2]
}

/// A demonstration with the SHA-256 of what it was read from ([`Format::load_hashed`]),
/// and how long the read took.
pub struct HashedDemo {
    pub demo: Demo,
    pub hash: String,
    pub seconds: f64,
}
