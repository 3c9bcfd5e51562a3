//! LeRobot datasets (the format the LeRobot community records SO-100/SO-101, Koch, ALOHA
//! and other arms in): `meta/info.json` (codebase version, fps, robot type, features with
//! their names, the data path template), one Parquet file per episode (v2.x, with
//! `meta/episodes.jsonl`) or episodes packed into files (v3.0, with `meta/episodes/`
//! tables). Joint positions are the `observation.state` column; stamps the `timestamp`
//! column. Videos are not decoded: the joint-only path works, and the notes say which
//! image features were left out.
//!
//! Parquet is read with polars, the crate the session store already builds; this is the
//! one place outside the store that uses it, because a dataset is an input like a log.
//! Everything the dataset declares is bounded before it is used: the sizes of
//! `info.json` and the episode list, the width of a state, the rows of an episode.

use super::super::table::JointTable;
use super::super::{Demo, LoadOptions, LogInfo};
use super::Format;
use anyhow::{bail, Result};
use std::path::{Path, PathBuf};

mod frames;
mod meta;
mod parquet;
mod units;
mod videos;

use frames::episode_rows;
pub use frames::{content_hash, remembering_files};
pub use meta::{episode_tables, Dataset, Episode, NamesFrom};
use units::{rate_against_the_motion, read_task_space, read_units, task_space};

/// A LeRobot dataset, v2.x or v3.0.
pub struct LeRobot;

impl Format for LeRobot {
    fn name(&self) -> &'static str {
        "LeRobot dataset"
    }
    fn detect(&self, path: &Path) -> bool {
        super::looks_like_lerobot(path)
    }
    fn holds_episodes(&self) -> bool {
        true
    }
    fn episodes(&self, path: &Path) -> Result<Vec<usize>> {
        Ok(Dataset::open(path)?
            .episodes
            .iter()
            .map(|e| e.index)
            .collect())
    }
    fn load_hashed(&self, path: &Path, opts: &LoadOptions) -> Result<(Demo, String)> {
        load_hashed(path, opts)
    }
    fn content_hash(&self, path: &Path, opts: &LoadOptions) -> Result<String> {
        content_hash(path, opts)
    }
    /// Its episodes, and what loading the chosen one makes of it.
    fn describe(&self, path: &Path, opts: &LoadOptions) -> Result<LogInfo> {
        let ds = Dataset::open(path)?;
        let loaded = self.load(path, opts);
        let frames: usize = ds.episodes.iter().map(|e| e.length).sum();
        let mut notes = vec![format!(
        "LeRobot dataset {}: {} episode(s) (indices {}..{}), {frames} frames at {} fps, robot type {}",
        ds.version,
        ds.episodes.len(),
        ds.episodes[0].index,
        ds.episodes[ds.episodes.len() - 1].index,
        ds.fps,
        ds.robot_type.as_deref().unwrap_or("not given")
    )];
        let (modelled, end, problem) = match &loaded {
            Ok(d) => {
                notes.extend(d.notes.iter().cloned());
                let arm = d.arm_dof();
                (
                    d.joint_names[..arm].to_vec(),
                    d.joint_names[arm..].to_vec(),
                    None,
                )
            }
            Err(e) => (vec![], vec![], Some(format!("{e:#}"))),
        };
        let ep = opts.episode.unwrap_or(ds.episodes[0].index);
        Ok(LogInfo {
            files: ds
                .episode(ep)
                .map(|e| vec![e.file.display().to_string()])
                .unwrap_or_default(),
            profile: String::new(),
            library: String::new(),
            messages: frames as u64,
            schemas: 0,
            attachments: 0,
            metadata: 0,
            start_ns: None,
            end_ns: None,
            duration_s: loaded.as_ref().ok().and_then(|d| d.times.last().copied()),
            storage: "lerobot",
            headline: format!("LeRobot dataset, {frames} frames"),
            channels: vec![],
            joint_topics: vec![],
            joints_found: ds.joint_names.clone(),
            modelled_joints: modelled,
            end_joints: end,
            missing_joints: vec![],
            demonstration_problem: problem,
            notes,
        })
    }
}

use super::super::AngleUnits as Units;

/// Load one episode (load option `episode`, default the first) as a demonstration, with
/// its content hash ([`content_hash`]) from the same read.
pub fn load_hashed(root: &Path, opts: &LoadOptions) -> Result<(Demo, String)> {
    let ds = Dataset::open(root)?;
    let ep = match opts.episode {
        Some(i) => ds.episode(i)?,
        None => &ds.episodes[0],
    };
    let width = ds.joint_names.len();
    let (mut positions, times, hash) = episode_rows(&ds, ep)?;
    let n = times.len();
    if n < 3 {
        bail!(
            "{}: episode {} has {n} rows in {}; a demonstration needs at least 3",
            root.display(),
            ep.index,
            ep.file.display()
        );
    }
    let mut notes = vec![format!(
        "LeRobot dataset {} ({}), episode {} of {} ({n} frames at {} fps, from {})",
        ds.version,
        ds.robot_type.as_deref().unwrap_or("robot type not given"),
        ep.index,
        ds.episodes.len(),
        ds.fps,
        ep.file.strip_prefix(root).unwrap_or(&ep.file).display()
    )];
    if ds.names_from != NamesFrom::Info {
        notes.push(format!(
            "observation.state's {width} values: {}: {}",
            ds.names_from.describe(),
            ds.joint_names.join(", ")
        ));
    }
    let first_stamp = times
        .first()
        .copied()
        .filter(|t| t.is_finite())
        .unwrap_or(0.0);
    let times = episode_stamps(times, ds.fps, &mut notes);
    if positions.iter().any(|p| !p.is_finite()) {
        bail!(
            "{}: episode {}: observation.state has non-finite values",
            root.display(),
            ep.index
        );
    }
    let still: Vec<&str> = ds
        .images
        .iter()
        .filter(|c| !ds.videos.contains(c))
        .map(String::as_str)
        .collect();
    if !still.is_empty() {
        notes.push(format!(
            "image features kept as images in the rows are not read: {}",
            still.join(", ")
        ));
    }
    let (images, other_cameras, camera) =
        videos::camera_frames(&ds, ep, first_stamp, opts, &mut notes)?;
    let angles = read_positions(&ds, &mut positions, &times, opts, &mut notes);
    let bundled = ds.robot_type.as_deref().and_then(|r| {
        let r = r.to_ascii_lowercase();
        crate::robot::select::BUNDLED_SHORT
            .iter()
            .find(|s| r.contains(**s))
            .copied()
    });
    // Ground truth: the file given, else the episode's own beside the dataset.
    let sidecar = match &opts.truth {
        Some(p) => Some((p.clone(), true)),
        None => {
            let p = truth_path(root, ep.index);
            p.exists().then_some((p, false))
        }
    };
    let demo = JointTable {
        source: root.to_path_buf(),
        label: format!("{} episode {}", root.display(), ep.index),
        names: ds.joint_names.clone(),
        times,
        positions,
        velocities: None,
        angles,
        named_robot: bundled.map(|b| (b, "the dataset's robot_type")),
        unnamed_robot: "the robot type is not a bundled robot's",
        units_mend: true,
        truth: sidecar,
        episode: Some(ep.index),
        notes,
        images,
        other_cameras,
        camera,
    }
    .into_demo(opts)?;
    Ok((demo, hash))
}

/// Positions as the model reads them: a hand-held gripper's task space as it is, joint
/// positions in radians where their units are read or given. Whether they are angles.
fn read_positions(
    ds: &Dataset,
    positions: &mut [f64],
    times: &[f64],
    opts: &LoadOptions,
    notes: &mut Vec<String>,
) -> bool {
    match task_space(&ds.joint_names).filter(|_| opts.units.is_none()) {
        Some(ts) => {
            read_task_space(ds, &ts, positions, notes);
            notes.extend(rate_against_the_motion(
                ds.fps,
                ds.joint_names.len(),
                &ts,
                positions,
                times,
            ));
            false
        }
        None => {
            let units = read_units(ds, positions, opts, notes);
            matches!(units, Some(Units::Radians | Units::Degrees))
        }
    }
}

/// Stamps from the timestamp column, starting at 0; frame counts at fps where it does not
/// increase.
fn episode_stamps(mut times: Vec<f64>, fps: f64, notes: &mut Vec<String>) -> Vec<f64> {
    if times.iter().any(|t| !t.is_finite()) || times.windows(2).any(|w| w[1] <= w[0]) {
        times = (0..times.len()).map(|i| i as f64 / fps).collect();
        notes.push(
            "timestamps missing or not increasing: stamps are frame numbers at the dataset's fps"
                .into(),
        );
    }
    let t0 = times[0];
    for t in times.iter_mut() {
        *t -= t0;
    }
    times
}

/// Where an episode's ground truth lives by default: `truth/episode_NNNNNN.json` in the
/// dataset, in the form of a log's sidecar (`switch_samples` or `switch_times`, `labels`).
pub fn truth_path(root: &Path, episode: usize) -> PathBuf {
    root.join("truth")
        .join(format!("episode_{episode:06}.json"))
}

/// Everything Funnel does with a dataset, for fuzzing: `bytes` as the Parquet file of a
/// small dataset laid out in `scratch` (the first byte picks which: a v2.1 episode's
/// frames, or a v3.0 dataset's episodes table beside well-formed frames from `frames`),
/// then listed, described, loaded and hashed. Whatever the bytes, this returns (errors
/// are expected) and never panics.
pub fn exercise(bytes: &[u8], frames: &[u8], scratch: &Path) {
    let Some((&pick, bytes)) = bytes.split_first() else {
        return;
    };
    let _ = std::fs::remove_dir_all(scratch);
    let v3 = pick & 1 == 1;
    let names = serde_json::json!([
        "shoulder_pan.pos",
        "shoulder_lift.pos",
        "elbow_flex.pos",
        "wrist_flex.pos",
        "wrist_roll.pos",
        "gripper.pos"
    ]);
    let info = serde_json::json!({
        "codebase_version": if v3 { "v3.0" } else { "v2.1" },
        "robot_type": "so101_follower",
        "total_episodes": 1,
        "chunks_size": 1000,
        "fps": 30,
        "data_path": if v3 { "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet" }
            else { "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet" },
        "features": {
            "observation.state": {"dtype": "float32", "shape": [6], "names": names},
            "timestamp": {"dtype": "float32", "shape": [1], "names": null},
            "episode_index": {"dtype": "int64", "shape": [1], "names": null}
        }
    });
    let write = |rel: &str, data: &[u8]| -> Option<()> {
        let p = scratch.join(rel);
        std::fs::create_dir_all(p.parent()?).ok()?;
        std::fs::write(p, data).ok()
    };
    let laid = if v3 {
        write("meta/info.json", info.to_string().as_bytes())
            .and_then(|_| write("meta/episodes/chunk-000/file-000.parquet", bytes))
            .and_then(|_| write("data/chunk-000/file-000.parquet", frames))
    } else {
        write("meta/info.json", info.to_string().as_bytes())
            .and_then(|_| {
                write(
                    "meta/episodes.jsonl",
                    b"{\"episode_index\": 0, \"length\": 90}\n",
                )
            })
            .and_then(|_| write("data/chunk-000/episode_000000.parquet", bytes))
    };
    if laid.is_some() {
        let opts = LoadOptions::default();
        if let Ok(ds) = Dataset::open(scratch) {
            let _ = ds.episode(0);
        }
        let _ = load_hashed(scratch, &opts);
        let _ = content_hash(scratch, &opts);
    }
    let _ = std::fs::remove_dir_all(scratch);
}

#[cfg(test)]
mod tests {
    use super::meta::*;
    use super::units::*;

    fn names(list: &[&str]) -> Vec<String> {
        list.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn task_space_layouts_are_told_from_joints() {
        let umi = names(&[
            "eef_pos_x",
            "eef_pos_y",
            "eef_pos_z",
            "eef_rot_axis_angle_x",
            "eef_rot_axis_angle_y",
            "eef_rot_axis_angle_z",
            "gripper_width",
        ]);
        assert_eq!(
            task_space(&umi),
            Some(TaskSpace {
                position: [0, 1, 2],
                rotation: Some(Rotation::AxisAngle([3, 4, 5]))
            })
        );
        let rpy = names(&["x", "y", "z", "roll", "pitch", "yaw", "gripper"]);
        assert_eq!(
            task_space(&rpy).unwrap().rotation,
            Some(Rotation::Euler([3, 4, 5]))
        );
        let quat = names(&[
            "ee_pos_x", "ee_pos_y", "ee_pos_z", "ee_qx", "ee_qy", "ee_qz", "ee_qw",
        ]);
        assert_eq!(
            task_space(&quat).unwrap().rotation,
            Some(Rotation::Quaternion([3, 4, 5, 6]))
        );
        for joints in [
            names(&[
                "shoulder_pan",
                "shoulder_lift",
                "elbow_flex",
                "wrist_flex",
                "wrist_roll",
                "gripper",
            ]),
            names(&[
                "left_waist",
                "left_shoulder",
                "left_elbow",
                "left_forearm_roll",
            ]),
            names(&["state_0", "state_1", "state_2"]),
        ] {
            assert_eq!(task_space(&joints), None, "{joints:?}");
        }
    }

    #[test]
    fn a_hand_far_slower_than_people_move_says_the_declared_rate_is_suspect() {
        let ts = TaskSpace {
            position: [0, 1, 2],
            rotation: None,
        };
        // A reach of 0.3 m in 1 s, with holds either side, sampled at 60 Hz.
        let samples: Vec<f64> = (0..180)
            .map(|t| {
                let s = ((t as f64 - 60.0) / 60.0).clamp(0.0, 1.0);
                0.3 * (10.0 * s.powi(3) - 15.0 * s.powi(4) + 6.0 * s.powi(5))
            })
            .collect();
        let positions: Vec<f64> = samples.iter().flat_map(|&x| [x, 0.0, 0.2]).collect();
        let at = |fps: f64| -> Vec<f64> { (0..180).map(|t| t as f64 / fps).collect() };
        // Stamped at its own rate, a hand's speed: nothing to say.
        assert!(rate_against_the_motion(60.0, 3, &ts, &positions, &at(60.0)).is_none());
        // Declared at 10 fps, it moves six times too slowly: said, with about 60 fps.
        let note = rate_against_the_motion(10.0, 3, &ts, &positions, &at(10.0)).unwrap();
        assert!(note.contains("at 10 fps"), "{note}");
        let implied: f64 = note
            .split("at about ")
            .nth(1)
            .unwrap()
            .split(' ')
            .next()
            .unwrap()
            .parse()
            .unwrap();
        assert!((40.0..=90.0).contains(&implied), "{note}");
    }

    #[test]
    fn rotations_stay_continuous_across_pi() {
        // A rotation about z through pi: the vector flips from +pi-ish to -pi-ish.
        let angles = [3.0, 3.1, -3.1, -3.0];
        let mut rows: Vec<f64> = angles.iter().flat_map(|&a| [0.0, 0.0, a]).collect();
        let changed = unwrap_rotation(&mut rows, 3, Rotation::AxisAngle([0, 1, 2]));
        assert_eq!(changed, 2);
        let z: Vec<f64> = rows.chunks(3).map(|r| r[2]).collect();
        for w in z.windows(2) {
            assert!((w[1] - w[0]).abs() < 0.2, "{z:?}");
        }
        assert!((z[2] - (std::f64::consts::TAU - 3.1)).abs() < 1e-9);
        let mut rpy: Vec<f64> = [3.1, -3.1, -3.0]
            .iter()
            .flat_map(|&y| [0.1, 0.2, y])
            .collect();
        assert_eq!(unwrap_rotation(&mut rpy, 3, Rotation::Euler([0, 1, 2])), 2);
        assert!((rpy[5] - (std::f64::consts::TAU - 3.1)).abs() < 1e-9);
        assert_eq!((rpy[3], rpy[4]), (0.1, 0.2));
        let mut q = vec![0.0, 0.0, 0.7, 0.7, 0.0, 0.0, -0.72, -0.69];
        assert_eq!(
            unwrap_rotation(&mut q, 4, Rotation::Quaternion([0, 1, 2, 3])),
            1
        );
        assert!(q[6] > 0.0 && q[7] > 0.0);
    }

    #[test]
    fn data_paths_fill_in_both_versions() {
        assert_eq!(
            fill(
                "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet",
                &[("episode_chunk", 1), ("episode_index", 1042)]
            )
            .unwrap(),
            "data/chunk-001/episode_001042.parquet"
        );
        assert_eq!(
            fill(
                "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
                &[("chunk_index", 0), ("file_index", 7)]
            )
            .unwrap(),
            "data/chunk-000/file-007.parquet"
        );
        assert!(fill("data/{nope}.parquet", &[]).is_err());
        assert!(fill("data/{open", &[]).is_err());
    }
}
