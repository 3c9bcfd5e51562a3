//! `funnel info`: what a log holds and what Funnel would make of it.

use super::{assign_roles, mcap_scan, ros, LoadOptions, Role};
use anyhow::{anyhow, Result};
use std::path::Path;

#[derive(Debug, Clone, serde::Serialize)]
pub struct ChannelInfo {
    pub topic: String,
    pub schema: String,
    pub schema_encoding: String,
    pub message_encoding: String,
    pub count: u64,
    pub rate_hz: Option<f64>,
    pub role: Option<Role>,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct LogInfo {
    pub files: Vec<String>,
    pub profile: String,
    pub library: String,
    pub messages: u64,
    pub schemas: usize,
    pub attachments: u64,
    pub metadata: u64,
    pub start_ns: Option<u64>,
    pub end_ns: Option<u64>,
    pub duration_s: Option<f64>,
    /// How the messages are stored: "mcap" or "sqlite3" (a rosbag2 sqlite3 bag).
    pub storage: &'static str,
    /// What it is, in a line: the container and its counts.
    pub headline: String,
    pub channels: Vec<ChannelInfo>,
    /// The topics joint states are read from (the first stamps the samples).
    pub joint_topics: Vec<String>,
    /// Every joint name the joint messages use, in the order they first appear.
    pub joints_found: Vec<String>,
    /// The modelled chain's joints, when a robot model could be had.
    pub modelled_joints: Vec<String>,
    /// A gripper's joints below the chain that the messages list: modelled if they move.
    pub end_joints: Vec<String>,
    pub missing_joints: Vec<String>,
    /// `None` when the log holds a demonstration Funnel can load, else why not.
    pub demonstration_problem: Option<String>,
    /// Where the robot model came from and how its chain was chosen.
    pub notes: Vec<String>,
}

/// Describe a log whose files are already open (or in memory).
pub fn describe_log(log: &mcap_scan::LogData, path: &Path, opts: &LoadOptions) -> Result<LogInfo> {
    let cat = mcap_scan::scan_with_progress(log, |_| false, |_, _, _, _| Ok(()), &opts.progress)
        .map_err(|e| anyhow!("{}: {e:#}", path.display()))?;
    let roles = assign_roles(&cat, &opts.topics)?;
    let joint_topics = super::joint_topics(&cat, &opts.topics, &roles);
    let role_of = |topic: &str| {
        if joint_topics.iter().any(|t| t == topic) {
            return Some(Role::Joints);
        }
        roles
            .iter()
            .find(|(_, t)| t.as_str() == topic)
            .map(|(r, _)| *r)
    };
    let channels: Vec<ChannelInfo> = cat
        .channels
        .values()
        .map(|c| ChannelInfo {
            topic: c.topic.clone(),
            schema: c.schema.clone(),
            schema_encoding: c.schema_encoding.clone(),
            message_encoding: c.message_encoding.clone(),
            count: c.count,
            rate_hz: c.rate_hz(),
            role: role_of(&c.topic),
        })
        .collect();

    let (joints_found, description, mut problem) =
        joints_and_description(log, &joint_topics, &roles);

    let mut notes = Vec::new();
    let (modelled, missing, end) = if problem.is_none() && joints_found.is_empty() {
        problem = Some(format!(
            "the joint messages on {} name no joints",
            joint_topics.join(", ")
        ));
        Default::default()
    } else if problem.is_none() {
        let description = (description.as_deref(), roles.get(&Role::RobotDescription));
        modelled_joints(opts, description, &joints_found, &mut problem, &mut notes)
    } else {
        Default::default()
    };

    let headline = if log.is_sqlite() {
        format!(
            "rosbag2 sqlite3 bag, {} messages, {} topics",
            cat.messages,
            channels.len()
        )
    } else {
        format!(
            "profile '{}', library '{}', {} messages, {} schemas, {} attachments, {} metadata",
            cat.profile, cat.library, cat.messages, cat.schemas, cat.attachments, cat.metadata
        )
    };
    Ok(LogInfo {
        headline,
        files: cat.files.iter().map(|f| f.display().to_string()).collect(),
        profile: cat.profile,
        library: cat.library,
        messages: cat.messages,
        schemas: cat.schemas,
        attachments: cat.attachments,
        metadata: cat.metadata,
        start_ns: cat.start_ns,
        end_ns: cat.end_ns,
        duration_s: match (cat.start_ns, cat.end_ns) {
            (Some(a), Some(b)) => Some((b - a) as f64 * 1e-9),
            _ => None,
        },
        storage: if log.is_sqlite() { "sqlite3" } else { "mcap" },
        channels,
        joint_topics,
        joints_found,
        modelled_joints: modelled,
        end_joints: end,
        missing_joints: missing,
        demonstration_problem: problem,
        notes,
    })
}

/// The joint names the joint messages give, in the order first seen, the robot
/// description the log carries, and why the log holds no demonstration, if it does not.
fn joints_and_description(
    log: &mcap_scan::LogData,
    joint_topics: &[String],
    roles: &std::collections::BTreeMap<Role, String>,
) -> (Vec<String>, Option<String>, Option<String>) {
    let mut joints_found: Vec<String> = Vec::new();
    let mut description = None;
    let mut problem = None;
    if roles.contains_key(&Role::Joints) {
        let mut wanted: Vec<String> = joint_topics.to_vec();
        wanted.extend(roles.get(&Role::RobotDescription).cloned());
        let mut last_names: Vec<String> = Vec::new();
        let res = mcap_scan::scan(
            log,
            |m| wanted.contains(&m.topic),
            |m, _, data, _| {
                if joint_topics.contains(&m.topic) {
                    let js: ros::JointState =
                        ros::decode(data, ros::JOINT_STATE).map_err(|e| anyhow!(e))?;
                    if js.name != last_names {
                        for n in &js.name {
                            if !joints_found.contains(n) {
                                joints_found.push(n.clone());
                            }
                        }
                        last_names = js.name;
                    }
                } else if Some(&m.topic) == roles.get(&Role::RobotDescription)
                    && description.is_none()
                {
                    let s: ros::RosString =
                        ros::decode(data, ros::STRING).map_err(|e| anyhow!(e))?;
                    description = Some(s.data);
                }
                Ok(())
            },
        );
        if let Err(e) = res {
            problem = Some(format!("{e:#}"));
        }
    } else {
        problem = Some(format!(
            "holds no demonstration: no channel has schema {} with cdr encoding",
            ros::JOINT_STATE
        ));
    }
    (joints_found, description, problem)
}

/// The joints the robot model chosen explains, those it models that the messages lack,
/// and its end joints the messages give; a model that cannot be chosen, or joints it
/// lacks, are the log's `problem`.
fn modelled_joints(
    opts: &LoadOptions,
    (description, topic): (Option<&str>, Option<&String>),
    joints_found: &[String],
    problem: &mut Option<String>,
    notes: &mut Vec<String>,
) -> (Vec<String>, Vec<String>, Vec<String>) {
    let (mut modelled, mut missing) = (Vec::new(), Vec::new());
    let robot = super::choice::given_robot(opts).and_then(|given| {
        super::choose_robot(
            given.as_ref(),
            description,
            topic.map(String::as_str),
            opts.chain.as_ref(),
            joints_found,
            &Default::default(),
            notes,
        )
    });
    let r = match robot {
        Ok(r) => r,
        Err(e) => {
            *problem = Some(format!("{e:#}"));
            return Default::default();
        }
    };
    for n in r.joint_names() {
        if joints_found.contains(&n) {
            modelled.push(n);
        } else {
            missing.push(n);
        }
    }
    let end = r
        .end_joints
        .iter()
        .filter(|j| joints_found.contains(&j.name))
        .map(|j| j.name.clone())
        .collect();
    if !missing.is_empty() {
        *problem = Some(format!(
            "the joint messages lack modelled joint(s) {}; choose another chain (load option `chain`, BASE:TIP) or give the robot's URDF (load option `urdf`)",
            missing.join(", ")
        ));
    }
    (modelled, missing, end)
}
