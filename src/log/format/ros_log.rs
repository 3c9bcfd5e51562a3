//! ROS 2 logs: an MCAP file, a rosbag2 folder in MCAP or sqlite3, or a single `.db3`
//! file. Joint states, camera images and calibration, `/tf_static` and a
//! `robot_description` are read from their topics (roles chosen by [`assign_roles`]).

use super::super::{
    assign_roles, catalogue, choose_robot, describe, describe_log, given_robot, joint_topics,
    joints, load_demo, mcap_scan, ros, sample_interval_of, velocity, Demo, LoadOptions, LogInfo,
    Role, VelocitySource,
};
use super::Format;
use crate::mend::{LoadOption, Mend};
use crate::robot::RobotModel;
use anyhow::{anyhow, bail, Context, Result};
use joints::RawJoints;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

mod scan;
use scan::{camera_of, scan_messages, truth_of, Scanned};

/// A ROS 2 log (MCAP, rosbag2 in MCAP or sqlite3).
pub struct RosLog;

impl Format for RosLog {
    fn name(&self) -> &'static str {
        "ROS 2 log"
    }
    fn detect(&self, path: &Path) -> bool {
        // Last in the list: whatever no other format claims is read as a log, whose
        // reader says what a file that is no log lacks.
        let _ = path;
        true
    }
    fn load(&self, path: &Path, opts: &LoadOptions) -> Result<Demo> {
        mcap_scan::LogData::open(path)
            .and_then(|log| load_inner(std::sync::Arc::new(log), path, opts))
    }
    /// The file is mapped once, and the hash runs over the same pages on a second
    /// thread while the loader decodes them.
    fn load_hashed(&self, path: &Path, opts: &LoadOptions) -> Result<(Demo, String)> {
        let log = std::sync::Arc::new(mcap_scan::LogData::open(path)?);
        let hashing = {
            let log = log.clone();
            std::thread::spawn(move || log.content_hash())
        };
        let demo = load_inner(log, path, opts);
        let hash = hashing
            .join()
            .map_err(|_| anyhow!("hashing {} failed", path.display()))?;
        Ok((demo?, hash))
    }
    fn content_hash(&self, path: &Path, _: &LoadOptions) -> Result<String> {
        mcap_scan::content_hash(path)
    }
    fn describe(&self, path: &Path, opts: &LoadOptions) -> Result<LogInfo> {
        describe_log(&mcap_scan::LogData::open(path)?, path, opts)
    }
}

pub(super) fn stamp_or_log(h: &ros::Header, log_time: u64) -> u64 {
    let ns = h.stamp.as_nanos();
    if ns > 0 {
        ns as u64
    } else {
        log_time
    }
}

/// The chain's joints, then every end joint (a gripper) the messages list and that moves:
/// a joint that never moves says nothing about the controllers.
fn modelled_joints(
    robot: &RobotModel,
    raw: &[RawJoints],
    topic: &str,
    notes: &mut Vec<String>,
) -> Vec<String> {
    let mut names = robot.joint_names();
    for j in &robot.end_joints {
        let mut range = (f64::INFINITY, f64::NEG_INFINITY);
        let mut listed = false;
        // Messages share their list of names: find the joint once per list.
        let mut index: Option<(&std::sync::Arc<Vec<String>>, Option<usize>)> = None;
        for r in raw {
            let i = match index {
                Some((names, i)) if std::sync::Arc::ptr_eq(names, &r.names) => i,
                _ => {
                    let i = r.names.iter().position(|n| n == &j.name);
                    index = Some((&r.names, i));
                    i
                }
            };
            if let Some(i) = i {
                if let Some(&p) = r.position.get(i) {
                    listed = true;
                    if p.is_finite() {
                        range = (range.0.min(p), range.1.max(p));
                    }
                }
            }
        }
        if !listed {
            continue;
        }
        let span = range.1 - range.0;
        if span > 1e-6 {
            notes.push(format!("end joint {} (gripper) is modelled beside the chain: it moves over {span:.3} on {topic}", j.name));
            names.push(j.name.clone());
        } else {
            notes.push(format!(
                "end joint {} is listed on {topic} but never moves: not modelled",
                j.name
            ));
        }
    }
    names
}

/// Load the demonstration in the whole records of a log still being recorded
/// ([`growing::GrowingLog::data`]); `path` names it in messages.
pub fn load_growing(path: &Path, log: mcap_scan::LogData, opts: &LoadOptions) -> Result<Demo> {
    load_inner(std::sync::Arc::new(log), path, opts)
        .with_context(|| format!("cannot load demonstration {}", path.display()))
}

/// Load a demonstration from one MCAP file's bytes (`name` is used in messages).
pub fn load_demo_bytes(name: &Path, bytes: Vec<u8>, opts: &LoadOptions) -> Result<Demo> {
    mcap_scan::LogData::from_bytes(name, bytes)
        .and_then(|log| load_inner(std::sync::Arc::new(log), name, opts))
        .with_context(|| format!("cannot load demonstration {}", name.display()))
}

/// Everything Funnel does with an untrusted file's bytes: describe it, load it, and
/// decode every message as each ROS 2 type it knows. For fuzzing and damage tests:
/// whatever the bytes, this returns (errors are expected) and never panics.
pub fn exercise(bytes: &[u8]) {
    let name = Path::new("input.mcap");
    if let Ok(log) = mcap_scan::LogData::from_bytes(name, bytes.to_vec()) {
        let _ = describe_log(&log, name, &LoadOptions::default());
        let _ = mcap_scan::scan(
            &log,
            |_| true,
            |_, _, data, _| {
                let _ = ros::decode::<ros::JointState>(data, ros::JOINT_STATE);
                let _ = ros::decode::<ros::Image>(data, ros::IMAGE);
                let _ = ros::decode::<ros::CompressedImage>(data, ros::COMPRESSED_IMAGE);
                let _ = ros::decode::<ros::CameraInfo>(data, ros::CAMERA_INFO);
                let _ = ros::decode::<ros::TFMessage>(data, ros::TF_MESSAGE);
                let _ = ros::decode::<ros::RosString>(data, ros::STRING);
                Ok(())
            },
        );
    }
    let _ = load_demo_bytes(name, bytes.to_vec(), &LoadOptions::default());
    // CDR payloads on their own, as a message's data would arrive.
    let _ = ros::decode::<ros::JointState>(bytes, ros::JOINT_STATE);
    let _ = ros::decode::<ros::Image>(bytes, ros::IMAGE);
    let _ = ros::decode::<ros::CameraInfo>(bytes, ros::CAMERA_INFO);
    let _ = ros::decode::<ros::TFMessage>(bytes, ros::TF_MESSAGE);
}

/// The distinct lists of names the messages use, each once (messages share them).
fn distinct_lists(raw: &[RawJoints]) -> Vec<&std::sync::Arc<Vec<String>>> {
    let mut lists: Vec<&std::sync::Arc<Vec<String>>> = Vec::new();
    for r in raw {
        if !lists.iter().any(|l| std::sync::Arc::ptr_eq(l, &r.names)) {
            lists.push(&r.names);
        }
    }
    lists
}

/// The joint-space model of a robot with no description: the joints `chosen` names, else
/// every joint that moves (a gripper's by its name, beside the others).
fn joint_space_model(
    raw: &[RawJoints],
    named: &[String],
    chosen: Option<&[String]>,
    topics: &str,
    notes: &mut Vec<String>,
) -> Result<RobotModel> {
    let spans = spans_of(raw, named);
    super::super::choice::joint_space_of(named, &spans, chosen, topics, notes)
}

/// Each named joint's travel over the messages.
fn spans_of(raw: &[RawJoints], named: &[String]) -> Vec<f64> {
    let mut range: HashMap<&str, (f64, f64)> = named
        .iter()
        .map(|n| (n.as_str(), (f64::INFINITY, f64::NEG_INFINITY)))
        .collect();
    for r in raw {
        for (n, p) in r.names.iter().zip(&r.position) {
            if let (Some(e), true) = (range.get_mut(n.as_str()), p.is_finite()) {
                *e = (e.0.min(*p), e.1.max(*p));
            }
        }
    }
    named
        .iter()
        .map(|n| (range[n.as_str()].1 - range[n.as_str()].0).max(0.0))
        .collect()
}

/// The joints the messages list but hardly move (under 1% of the widest travel): the
/// idle arm, head or torso of a robot whose one arm demonstrates.
fn still_joints(raw: &[RawJoints], named: &[String]) -> std::collections::HashSet<String> {
    let spans = spans_of(raw, named);
    let widest = spans.iter().copied().fold(0.0, f64::max);
    named
        .iter()
        .zip(&spans)
        .filter(|(_, &s)| widest > 0.0 && s < 0.01 * widest)
        .map(|(n, _)| n.clone())
        .collect()
}

/// Messages of joint topics after the first keep only the joints the first never names;
/// those left with none are dropped. Says which topics added joints.
fn joints_of_other_topics(
    mut raw: Vec<RawJoints>,
    primary: &str,
    notes: &mut Vec<String>,
) -> Vec<RawJoints> {
    use std::collections::{BTreeSet, HashSet};
    use std::sync::Arc;
    if raw.iter().all(|r| &*r.topic == primary) {
        return raw;
    }
    let mut primary_names: HashSet<String> = HashSet::new();
    let mut seen: Vec<*const Vec<String>> = Vec::new();
    for r in raw.iter().filter(|r| &*r.topic == primary) {
        let p = Arc::as_ptr(&r.names);
        if !seen.contains(&p) {
            seen.push(p);
            primary_names.extend(r.names.iter().cloned());
        }
    }
    // Per list of names: the indices kept and the list they make, found once.
    type Trimmed = (Arc<Vec<String>>, Vec<usize>, Arc<Vec<String>>);
    let mut trimmed: Vec<Trimmed> = Vec::new();
    let mut added: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let mut dropped: BTreeMap<String, usize> = BTreeMap::new();
    raw.retain_mut(|r| {
        if &*r.topic == primary {
            return true;
        }
        let k = match trimmed.iter().position(|t| Arc::ptr_eq(&t.0, &r.names)) {
            Some(k) => k,
            None => {
                let keep: Vec<usize> = (0..r.names.len())
                    .filter(|&i| !primary_names.contains(&r.names[i]))
                    .collect();
                let list = Arc::new(keep.iter().map(|&i| r.names[i].clone()).collect());
                trimmed.push((r.names.clone(), keep, list));
                trimmed.len() - 1
            }
        };
        let (_, keep, list) = &trimmed[k];
        if keep.is_empty() {
            *dropped.entry(r.topic.to_string()).or_default() += 1;
            return false;
        }
        added
            .entry(r.topic.to_string())
            .or_default()
            .extend(list.iter().cloned());
        if keep.len() < r.names.len() {
            r.velocity = if r.velocity.len() == r.names.len() {
                keep.iter().map(|&i| r.velocity[i]).collect()
            } else {
                Vec::new()
            };
            r.position = keep.iter().map(|&i| r.position[i]).collect();
            r.names = list.clone();
        }
        true
    });
    for (topic, joints) in &added {
        notes.push(format!(
            "joint states also from {topic}: {} (joints {primary} does not name)",
            joints.iter().cloned().collect::<Vec<_>>().join(", ")
        ));
    }
    for (topic, n) in &dropped {
        if !added.contains_key(topic) {
            notes.push(format!(
                "{topic} ({n} messages) names only joints {primary} has: not used"
            ));
        }
    }
    raw
}

/// Messages in time order (stamp, then arrival); of messages with the same stamp, topic and
/// names, the first is kept. Says what that changed.
fn in_time_order(mut raw: Vec<RawJoints>, topics: &str, notes: &mut Vec<String>) -> Vec<RawJoints> {
    let mut latest = 0u64;
    let mut backwards = 0usize;
    for r in &raw {
        if r.stamp_ns < latest {
            backwards += 1;
        }
        latest = latest.max(r.stamp_ns);
    }
    raw.sort_by_key(|r| (r.stamp_ns, r.log_ns));
    let before = raw.len();
    // Parts of one tick share a stamp: a repeat is the same part again.
    raw.dedup_by(|b, a| {
        a.stamp_ns == b.stamp_ns
            && std::sync::Arc::ptr_eq(&a.topic, &b.topic)
            && (std::sync::Arc::ptr_eq(&a.names, &b.names) || a.names == b.names)
    });
    let duplicates = before - raw.len();
    if backwards > 0 {
        notes.push(format!(
            "{backwards} of {before} joint messages on {topics} had a stamp earlier than one before them; samples were put in time order"
        ));
    }
    if duplicates > 0 {
        notes.push(format!(
            "{duplicates} of {before} joint messages on {topics} repeated an earlier stamp and were dropped (the first of each stamp is kept)"
        ));
    }
    raw
}

/// [`exercise`] for a rosbag2 sqlite3 database: SQLite reads a file, so the bytes go to
/// `scratch` first (then describe, load, and read back every image found). For fuzzing:
/// whatever the bytes, this returns and never panics.
pub fn exercise_sqlite(bytes: &[u8], scratch: &Path) {
    if std::fs::write(scratch, bytes).is_err() {
        return;
    }
    let _ = describe(scratch, &LoadOptions::default());
    if let Ok(demo) = load_demo(scratch, &LoadOptions::default()) {
        for i in 0..demo.images.len().min(4) {
            let _ = demo.images.frame(i);
        }
    }
    let _ = std::fs::remove_file(scratch);
}

fn load_inner(
    log_data: std::sync::Arc<mcap_scan::LogData>,
    path: &Path,
    opts: &LoadOptions,
) -> Result<Demo> {
    let log = &*log_data;
    // What is in the log: from the summaries when every file has one, else a first pass
    // that decodes no payload.
    let cat = match mcap_scan::catalogue_from_summaries(log)? {
        Some(cat) => cat,
        None => mcap_scan::scan(log, |_| false, |_, _, _, _| Ok(()))?,
    };
    let roles = assign_roles(&cat, &opts.topics)?;
    let joints_topic = roles
        .get(&Role::Joints)
        .cloned()
        .ok_or_else(|| no_joint_channel(&cat))?;
    let mut topic_role: HashMap<String, Role> =
        roles.iter().map(|(r, t)| (t.clone(), *r)).collect();
    let joint_topics = joint_topics(&cat, &opts.topics, &roles);
    for t in &joint_topics {
        topic_role.insert(t.clone(), Role::Joints);
    }
    let Scanned {
        raw,
        mut images,
        first_frame,
        camera_info,
        tfs,
        description,
        truth_by_time,
        scene,
    } = scan_messages(&log_data, &topic_role, &joint_topics, opts)?;

    let mut notes: Vec<String> = Vec::new();
    let joints_label = joint_topics.join(", ");
    let raw = joints_of_other_topics(raw, &joints_topic, &mut notes);
    if raw.is_empty() {
        bail!("the joint channel {joints_topic} has no messages");
    }
    let named = names_in_order(&raw);
    let description_topic = roles.get(&Role::RobotDescription).cloned();
    let given = given_robot(opts)?;
    let mut robot = choose_robot(
        given.as_ref(),
        description.as_deref(),
        description_topic.as_deref(),
        opts.chain.as_ref(),
        &named,
        &still_joints(&raw, &named),
        &mut notes,
    )?;
    if robot.joint_space {
        // Each arm's own chain, where the description gave two, stays with the model.
        let arms = std::mem::take(&mut robot.arms);
        robot = joint_space_model(
            &raw,
            &named,
            opts.joints.as_deref(),
            &joints_label,
            &mut notes,
        )?;
        robot.arms = arms;
    }
    let joint_names = modelled_joints(&robot, &raw, &joints_label, &mut notes);
    let dof = joint_names.len();
    let raw = in_time_order(raw, &joints_label, &mut notes);
    let samples = joints::assemble(&raw, &joint_names, &joints_label, &mut notes)?;
    drop(raw);
    let (samples, windowed) = in_window(samples, opts, scene.as_ref(), &joints_topic, &mut notes)?;
    let (mut positions, stamps, log_times) = (samples.positions, samples.stamps, samples.log_times);
    let (msg_velocities, all_velocities) = match samples.velocities {
        Some(v) => (v, true),
        None => (Vec::new(), false),
    };
    if positions.iter().any(|p| !p.is_finite()) {
        bail!("{joints_topic} has non-finite joint positions");
    }
    let start_ns = stamps[0];
    let times: Vec<f64> = stamps
        .iter()
        .map(|s| (s - start_ns) as f64 * 1e-9)
        .collect();
    let (mut velocities, velocity_source, velocity_half_window) = velocities_of(
        &times,
        &positions,
        msg_velocities,
        all_velocities,
        dof,
        &mut notes,
    );
    repair_glitches(
        &mut positions,
        &mut velocities,
        &times,
        &joint_names,
        &joints_topic,
        &mut notes,
    );

    // Images on the joint clock.
    if windowed {
        images.keep_between(start_ns, *stamps.last().expect("samples"));
    }
    images.set_clock(start_ns);
    if let Some(Err(e)) = first_frame {
        return Err(e.context(format!("the first image on {}", roles[&Role::Image])));
    }

    let camera = camera_of(
        &robot,
        camera_info.as_ref(),
        images.is_empty(),
        &tfs,
        opts,
        &mut notes,
    );
    let truth = truth_of(path, opts, &truth_by_time, &times, &log_times, &mut notes)?;

    Ok(Demo {
        source: path.to_path_buf(),
        robot,
        joint_names,
        times,
        start_ns,
        positions,
        velocities,
        velocity_source,
        velocity_half_window,
        images: std::sync::Arc::new(images),
        other_cameras: Vec::new(),
        topics: cat.channels.keys().cloned().collect(),
        camera,
        truth,
        scene,
        notes,
        episode: None,
    })
}

/// The error for a log without a joint channel, listing what it has.
fn no_joint_channel(cat: &catalogue::Catalogue) -> anyhow::Error {
    anyhow!(
        "the log holds no demonstration: no channel has schema {} with cdr encoding \
             (it has {} topic(s): {})",
        ros::JOINT_STATE,
        cat.channels.len(),
        cat.channels
            .values()
            .map(|c| format!(
                "{} [{}]",
                c.topic,
                if c.schema.is_empty() {
                    "no schema"
                } else {
                    &c.schema
                }
            ))
            .collect::<Vec<_>>()
            .join(", ")
    )
}

/// The samples of the window asked for: `from_s`..`to_s`, else from where the executor's
/// look move ended in a Funnel execution (the scene record's `execution.look`), which is
/// not the program's.
fn in_window(
    samples: joints::JointSamples,
    opts: &LoadOptions,
    scene: Option<&serde_json::Value>,
    joints_topic: &str,
    notes: &mut Vec<String>,
) -> Result<(joints::JointSamples, bool)> {
    let look_end = scene
        .and_then(|s| s.pointer("/execution/look/until_s"))
        .and_then(|v| v.as_f64());
    let from_s = match (opts.from_s, look_end) {
        (Some(f), _) => Some(f),
        (None, Some(end)) => {
            notes.push(format!(
                "explained from {end:.2} s: before it the executor moved the arm to its look pose to see every object \
                 (the scene record's execution.look), which is not one of the program's controllers (load option `from` to change)"
            ));
            Some(end)
        }
        (None, None) => None,
    };
    if from_s.is_none() && opts.to_s.is_none() {
        return Ok((samples, false));
    }
    let first = samples.stamps[0];
    let at = |s: f64| first.saturating_add((s.max(0.0) * 1e9).round() as u64);
    let (from_ns, to_ns) = (from_s.map_or(first, at), opts.to_s.map_or(u64::MAX, at));
    let total = samples.stamps.len();
    let kept = samples.window(from_ns, to_ns);
    if kept.stamps.len() < 3 {
        return Err(Mend::load(
            &[LoadOption::Window],
            format!(
                "{joints_topic}: the window {}..{} s holds {} of the log's {total} samples; a demonstration needs at least 3 \
                 (load options `from` and `to`, seconds from the log's first sample)",
                from_s.unwrap_or(0.0),
                opts.to_s.map_or("the end".to_string(), |t| t.to_string()),
                kept.stamps.len()
            ),
        )
        .into());
    }
    if opts.from_s.is_some() || opts.to_s.is_some() {
        notes.push(format!(
            "explained the window {:.2}..{} s: {} of {total} samples",
            from_s.unwrap_or(0.0),
            opts.to_s
                .map_or("the end".to_string(), |t| format!("{t:.2}")),
            kept.stamps.len()
        ));
    }
    Ok((kept, true))
}

/// Every joint name the messages use, in the order they first name them.
fn names_in_order(raw: &[RawJoints]) -> Vec<String> {
    let mut named: Vec<String> = Vec::new();
    for l in distinct_lists(raw) {
        for n in l.iter() {
            if !named.contains(n) {
                named.push(n.clone());
            }
        }
    }
    named
}

/// The velocities: the messages' own where every one carries them, else estimated from
/// the positions (saying how in `notes`); with their source and half window.
fn velocities_of(
    times: &[f64],
    positions: &[f64],
    msg_velocities: Vec<f64>,
    all_velocities: bool,
    dof: usize,
    notes: &mut Vec<String>,
) -> (Vec<f64>, VelocitySource, usize) {
    if all_velocities && msg_velocities.iter().all(|v| v.is_finite()) {
        (msg_velocities, VelocitySource::Message, 0)
    } else {
        let clock = velocity::regular_clock(times, positions, dof);
        let e = velocity::estimate(
            clock.as_ref().map_or(times, |(grid, _)| grid),
            positions,
            dof,
        );
        let noise = e.position_noise.iter().fold(0.0f64, |a, &b| a.max(b));
        let on = match &clock {
            Some((_, jitter)) => format!(
                "on the sensor's regular clock (the stamps jitter by {:.1}% of the interval, and the positions move far more smoothly on a regular grid)",
                100.0 * jitter
            ),
            None => "on their stamps".to_string(),
        };
        notes.push(if e.half_window == 1 {
            format!("velocities: central differences of positions {on} (messages carry none; position noise up to {noise:.1e} derived from the log)")
        } else {
            format!(
                "velocities: local quadratic fits of positions {on} over ±{} samples (±{:.0} ms), chosen from the log's position noise (up to {noise:.1e}) and speeds (messages carry none)",
                e.half_window,
                e.half_window as f64 * sample_interval_of(times) * 1e3
            )
        });
        (
            e.velocities,
            VelocitySource::FiniteDifference,
            e.half_window,
        )
    }
}

/// Replace glitched samples (positions or velocities absurdly far from the rest of the
/// joint's values) so that one bad number cannot wreck the run: a position takes the
/// previous good one, a velocity the finite difference of the positions around it. Each
/// repair is reported with the samples it touched.
fn repair_glitches(
    positions: &mut [f64],
    velocities: &mut [f64],
    times: &[f64],
    joint_names: &[String],
    topic: &str,
    notes: &mut Vec<String>,
) {
    let dof = joint_names.len();
    let n = times.len();
    if n < 3 || dof == 0 {
        return;
    }
    let spread = |data: &[f64], j: usize| -> (f64, f64) {
        let mut v: Vec<f64> = (0..n).map(|t| data[t * dof + j]).collect();
        v.sort_by(|a, b| a.total_cmp(b));
        // The range without the few most extreme samples: a glitch is a handful of
        // samples, motion is many (a joint that moves in 1% of a long log keeps its range).
        let k = 10.min(n / 20);
        let median = v[n / 2];
        (
            median,
            (v[n - 1 - k] - v[k]).max((1.0 + median.abs()) * 1e-6),
        )
    };
    let mut report = |what: &str, data: &mut [f64], fix: &dyn Fn(&[f64], usize, usize) -> f64| {
        let mut bad: Vec<(usize, usize)> = Vec::new();
        for j in 0..dof {
            let (median, s) = spread(data, j);
            for t in 0..n {
                if (data[t * dof + j] - median).abs() > GLITCH_FACTOR * s {
                    bad.push((t, j));
                }
            }
        }
        if bad.is_empty() {
            return;
        }
        for &(t, j) in &bad {
            data[t * dof + j] = fix(data, t, j);
        }
        let shown: Vec<String> = bad
            .iter()
            .take(5)
            .map(|&(t, j)| format!("sample {t} ({})", joint_names[j]))
            .collect();
        notes.push(format!(
            "warning: {} {what} value(s) on {topic} were more than {GLITCH_FACTOR:.0}x the joint's spread from its median and were replaced: {}{}",
            bad.len(),
            shown.join(", "),
            if bad.len() > 5 { ", ..." } else { "" }
        ));
    };
    report("position", positions, &|d, t, j| {
        if t > 0 {
            d[(t - 1) * dof + j]
        } else {
            d[dof + j]
        }
    });
    let pos = positions.to_vec();
    report("velocity", velocities, &|_, t, j| {
        let (a, b) = (t.saturating_sub(1), (t + 1).min(n - 1));
        let dt = times[b] - times[a];
        if dt > 0.0 {
            (pos[b * dof + j] - pos[a * dof + j]) / dt
        } else {
            0.0
        }
    });
}

/// A value this many times the joint's spread away from its median is a glitch (a bit
/// flip, an uninitialised field), not motion.
const GLITCH_FACTOR: f64 = 1e3;
