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

use super::{velocity, Demo, ImageStore, LoadOptions, VelocitySource};
use crate::mend::{LoadOption, Mend};
use crate::robot::RobotModel;
use anyhow::{anyhow, bail, Context, Result};
use polars::prelude::*;
use std::path::{Path, PathBuf};

/// Bounds on what a dataset may declare.
const MAX_META_BYTES: u64 = 64 << 20;
const MAX_DATA_BYTES: u64 = 8 << 30;
const MAX_STATE_WIDTH: usize = 4096;

use super::AngleUnits as Units;

#[derive(Debug, Clone, serde::Deserialize)]
struct Feature {
    dtype: String,
    #[serde(default)]
    shape: Vec<usize>,
    #[serde(default)]
    names: Option<serde_json::Value>,
}

#[derive(Debug, Clone, serde::Deserialize)]
struct Info {
    codebase_version: String,
    #[serde(default)]
    robot_type: Option<String>,
    fps: f64,
    #[serde(default)]
    chunks_size: Option<usize>,
    data_path: String,
    features: std::collections::BTreeMap<String, Feature>,
}

/// One episode: where its rows are.
#[derive(Debug, Clone)]
pub struct Episode {
    pub index: usize,
    pub length: usize,
    pub file: PathBuf,
}

/// A dataset's metadata and episodes.
#[derive(Debug, Clone)]
pub struct Dataset {
    pub root: PathBuf,
    pub version: String,
    pub robot_type: Option<String>,
    pub fps: f64,
    /// Joint names of `observation.state`, `.pos` suffixes taken off.
    pub joint_names: Vec<String>,
    pub episodes: Vec<Episode>,
    /// Features Funnel does not read (videos and images).
    pub images: Vec<String>,
}

fn read_bounded(path: &Path) -> Result<String> {
    let len = std::fs::metadata(path)
        .with_context(|| format!("cannot read {}", path.display()))?
        .len();
    if len > MAX_META_BYTES {
        bail!(
            "{} is {len} bytes; at most {MAX_META_BYTES} are read",
            path.display()
        );
    }
    std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))
}

/// `data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet` with the values.
fn fill(template: &str, values: &[(&str, usize)]) -> Result<String> {
    let mut out = String::new();
    let mut rest = template;
    while let Some(open) = rest.find('{') {
        out.push_str(&rest[..open]);
        let close = rest[open..]
            .find('}')
            .ok_or_else(|| anyhow!("data_path '{template}' has an unclosed '{{'"))?
            + open;
        let field = &rest[open + 1..close];
        let (name, spec) = field.split_once(':').unwrap_or((field, ""));
        let value = values
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, v)| *v)
            .ok_or_else(|| {
                anyhow!("data_path '{template}' names '{name}', which Funnel does not know")
            })?;
        let width: usize = spec
            .trim_start_matches('0')
            .trim_end_matches('d')
            .parse()
            .unwrap_or(0);
        out.push_str(&format!("{value:0width$}"));
        rest = &rest[close + 1..];
    }
    out.push_str(rest);
    Ok(out)
}

fn state_names(f: &Feature, path: &Path) -> Result<Vec<String>> {
    let width = f.shape.first().copied().unwrap_or(0);
    if width == 0 || width > MAX_STATE_WIDTH || f.shape.len() != 1 {
        bail!(
            "{}: observation.state has shape {:?}; expected one dimension of 1..{MAX_STATE_WIDTH} joints",
            path.display(),
            f.shape
        );
    }
    let list = match &f.names {
        Some(serde_json::Value::Array(v)) => Some(v.clone()),
        // Older datasets: {"motors": [...]}.
        Some(serde_json::Value::Object(m)) => m.values().next().and_then(|v| v.as_array().cloned()),
        _ => None,
    };
    let names: Vec<String> = match list {
        Some(v) if v.len() == width => v
            .iter()
            .map(|n| {
                n.as_str()
                    .map(|s| s.strip_suffix(".pos").unwrap_or(s).to_string())
                    .ok_or_else(|| {
                        anyhow!("{}: observation.state names a non-string", path.display())
                    })
            })
            .collect::<Result<_>>()?,
        _ => (0..width).map(|i| format!("state_{i}")).collect(),
    };
    Ok(names)
}

impl Dataset {
    pub fn open(root: &Path) -> Result<Self> {
        let info_path = root.join("meta").join("info.json");
        let info: Info = serde_json::from_str(&read_bounded(&info_path)?).with_context(|| {
            format!(
                "{}: not a LeRobot info.json (codebase_version, fps, data_path and features)",
                info_path.display()
            )
        })?;
        if !(info.fps.is_finite() && info.fps > 0.0) {
            bail!(
                "{}: fps is {}, expected a positive rate",
                info_path.display(),
                info.fps
            );
        }
        let state = info.features.get("observation.state").ok_or_else(|| {
            anyhow!(
                "{}: no observation.state feature (it has {})",
                info_path.display(),
                info.features.keys().cloned().collect::<Vec<_>>().join(", ")
            )
        })?;
        let joint_names = state_names(state, &info_path)?;
        let images = info
            .features
            .iter()
            .filter(|(_, f)| f.dtype == "video" || f.dtype == "image")
            .map(|(k, _)| k.clone())
            .collect();
        let major = info.codebase_version.trim_start_matches('v');
        let episodes = if major.starts_with('3') {
            episodes_v3(root, &info)?
        } else if major.starts_with('2') {
            episodes_v2(root, &info)?
        } else {
            bail!(
                "{}: codebase_version {} (Funnel reads v2.x and v3.0)",
                info_path.display(),
                info.codebase_version
            );
        };
        if episodes.is_empty() {
            bail!("{}: the dataset lists no episodes", root.display());
        }
        Ok(Dataset {
            root: root.to_path_buf(),
            version: info.codebase_version,
            robot_type: info.robot_type,
            fps: info.fps,
            joint_names,
            episodes,
            images,
        })
    }

    pub fn episode(&self, index: usize) -> Result<&Episode> {
        self.episodes
            .iter()
            .find(|e| e.index == index)
            .ok_or_else(|| {
                anyhow::Error::from(Mend::load(&[LoadOption::Episode], format!("{}: no episode {index} (episodes {}..{}; choose with load option `episode`)",
                    self.root.display(),
                    self.episodes.first().map_or(0, |e| e.index),
                    self.episodes.last().map_or(0, |e| e.index))))
            })
    }
}

fn episodes_v2(root: &Path, info: &Info) -> Result<Vec<Episode>> {
    let path = root.join("meta").join("episodes.jsonl");
    let text = read_bounded(&path)?;
    let chunks = info.chunks_size.unwrap_or(1000).max(1);
    let mut out = Vec::new();
    for (n, line) in text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
    {
        let v: serde_json::Value = serde_json::from_str(line)
            .with_context(|| format!("{} line {}: not JSON", path.display(), n + 1))?;
        let index = v["episode_index"]
            .as_u64()
            .ok_or_else(|| anyhow!("{} line {}: no episode_index", path.display(), n + 1))?
            as usize;
        let length = v["length"].as_u64().unwrap_or(0) as usize;
        let file = root.join(fill(
            &info.data_path,
            &[("episode_chunk", index / chunks), ("episode_index", index)],
        )?);
        out.push(Episode {
            index,
            length,
            file,
        });
    }
    out.sort_by_key(|e| e.index);
    Ok(out)
}

fn episodes_v3(root: &Path, info: &Info) -> Result<Vec<Episode>> {
    let dir = root.join("meta").join("episodes");
    let mut files: Vec<PathBuf> = Vec::new();
    for chunk in
        std::fs::read_dir(&dir).with_context(|| format!("cannot list {}", dir.display()))?
    {
        let chunk = chunk?.path();
        if chunk.is_dir() {
            for f in std::fs::read_dir(&chunk)? {
                let f = f?.path();
                if f.extension().is_some_and(|e| e == "parquet") {
                    files.push(f);
                }
            }
        }
    }
    files.sort();
    let mut out = Vec::new();
    for f in files {
        let df = read_columns(
            &f,
            &[
                "episode_index",
                "length",
                "data/chunk_index",
                "data/file_index",
            ],
        )?;
        let col = |name: &str| -> Result<Vec<usize>> {
            let c = df
                .column(name)
                .map_err(|e| anyhow!("{}: {e}", f.display()))?
                .cast(&DataType::Int64)
                .map_err(|e| anyhow!("{}: column {name}: {e}", f.display()))?;
            c.i64()
                .map_err(|e| anyhow!("{}: column {name}: {e}", f.display()))?
                .iter()
                .map(|v| {
                    v.filter(|v| *v >= 0).map(|v| v as usize).ok_or_else(|| {
                        anyhow!(
                            "{}: column {name} has a missing or negative value",
                            f.display()
                        )
                    })
                })
                .collect()
        };
        let (index, length, chunk, file) = (
            col("episode_index")?,
            col("length")?,
            col("data/chunk_index")?,
            col("data/file_index")?,
        );
        for i in 0..index.len() {
            out.push(Episode {
                index: index[i],
                length: length[i],
                file: root.join(fill(
                    &info.data_path,
                    &[("chunk_index", chunk[i]), ("file_index", file[i])],
                )?),
            });
        }
    }
    out.sort_by_key(|e| e.index);
    Ok(out)
}

fn read_columns(path: &Path, columns: &[&str]) -> Result<DataFrame> {
    let len = std::fs::metadata(path)
        .with_context(|| format!("cannot read {}", path.display()))?
        .len();
    if len > MAX_DATA_BYTES {
        bail!(
            "{} is {len} bytes; at most {MAX_DATA_BYTES} are read",
            path.display()
        );
    }
    let file =
        std::fs::File::open(path).with_context(|| format!("cannot open {}", path.display()))?;
    ParquetReader::new(file)
        .with_columns(Some(columns.iter().map(|c| c.to_string()).collect()))
        .finish()
        .map_err(|e| {
            anyhow!(
                "{}: not a readable Parquet file with columns {columns:?} ({e})",
                path.display()
            )
        })
}

/// The rows of one episode: positions (row-major, `width` a row) and stamps (seconds).
fn episode_rows(ep: &Episode, width: usize) -> Result<(Vec<f64>, Vec<f64>)> {
    let df = read_columns(
        &ep.file,
        &["observation.state", "timestamp", "episode_index"],
    )?;
    let f = &ep.file;
    let episodes = df
        .column("episode_index")
        .and_then(|c| c.cast(&DataType::Int64))
        .map_err(|e| anyhow!("{}: episode_index: {e}", f.display()))?;
    let mine: Vec<bool> = episodes
        .i64()
        .map_err(|e| anyhow!("{}: episode_index: {e}", f.display()))?
        .iter()
        .map(|v| v == Some(ep.index as i64))
        .collect();
    let state = df
        .column("observation.state")
        .map_err(|e| anyhow!("{}: {e}", f.display()))?;
    let values: Vec<f64> = match state.dtype() {
        DataType::Array(_, w) if *w == width => {
            let inner = state
                .array()
                .map_err(|e| anyhow!("{}: observation.state: {e}", f.display()))?
                .get_inner()
                .cast(&DataType::Float64)
                .map_err(|e| anyhow!("{}: observation.state: {e}", f.display()))?;
            inner
                .f64()
                .map_err(|e| anyhow!("{}: observation.state: {e}", f.display()))?
                .iter()
                .map(|v| v.unwrap_or(f64::NAN))
                .collect()
        }
        other => bail!(
            "{}: observation.state is {other}; expected fixed-size lists of {width} numbers (info.json's shape)",
            f.display()
        ),
    };
    if state.null_count() > 0 || values.len() != mine.len() * width {
        bail!(
            "{}: observation.state has missing rows or values",
            f.display()
        );
    }
    let stamps = df
        .column("timestamp")
        .and_then(|c| c.cast(&DataType::Float64))
        .map_err(|e| anyhow!("{}: timestamp: {e}", f.display()))?;
    let stamps: Vec<Option<f64>> = stamps
        .f64()
        .map_err(|e| anyhow!("{}: timestamp: {e}", f.display()))?
        .iter()
        .collect();
    let mut positions = Vec::new();
    let mut times = Vec::new();
    for (row, keep) in mine.iter().enumerate() {
        if *keep {
            positions.extend_from_slice(&values[row * width..(row + 1) * width]);
            times.push(stamps[row].unwrap_or(f64::NAN));
        }
    }
    Ok((positions, times))
}

/// Load one episode (load option `episode`, default the first) as a demonstration.
pub fn load_episode(root: &Path, opts: &LoadOptions) -> Result<Demo> {
    let ds = Dataset::open(root)?;
    let ep = match opts.episode {
        Some(i) => ds.episode(i)?,
        None => &ds.episodes[0],
    };
    let width = ds.joint_names.len();
    let (mut positions, times) = episode_rows(ep, width)?;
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
    let times = episode_stamps(times, ds.fps, &mut notes);
    if positions.iter().any(|p| !p.is_finite()) {
        bail!(
            "{}: episode {}: observation.state has non-finite values",
            root.display(),
            ep.index
        );
    }
    if !ds.images.is_empty() {
        notes.push(format!(
            "image features not read (video is not decoded): {}; camera views, the attribution prior and grounding need a ROS 2 log with images",
            ds.images.join(", ")
        ));
    }
    let units = read_units(&ds, &mut positions, opts, &mut notes);
    let angles = matches!(units, Some(Units::Radians | Units::Degrees));
    let robot = robot_for(&ds, angles, opts, &mut notes)?;
    let (robot, order) = match robot {
        Some(r) => {
            let order = columns_of(&r, &ds, root)?;
            (r, order)
        }
        None => joint_space_model(&ds, ep, root, &positions, angles, opts, &mut notes)?,
    };
    let dof = order.len();
    let joint_names: Vec<String> = order.iter().map(|&j| ds.joint_names[j].clone()).collect();
    let positions: Vec<f64> = (0..n)
        .flat_map(|t| order.iter().map(move |&j| (t, j)))
        .map(|(t, j)| positions[t * width + j])
        .collect();
    let e = velocity::estimate(&times, &positions, dof);
    notes.push(format!(
        "velocities: {} of positions on their stamps (the dataset carries none)",
        if e.half_window == 1 {
            "central differences".to_string()
        } else {
            format!("local quadratic fits over ±{} samples", e.half_window)
        }
    ));
    // Ground truth: the file given, else the episode's own beside the dataset.
    let sidecar = opts.truth.clone().or_else(|| {
        let p = truth_path(root, ep.index);
        p.exists().then_some(p)
    });
    let truth = match sidecar {
        Some(p) => {
            let t = crate::truth::SidecarTruth::read(&p)?.to_samples(&times, &p)?;
            notes.push(format!("ground truth from {}", p.display()));
            Some(t)
        }
        None => None,
    };
    Ok(Demo {
        source: root.to_path_buf(),
        robot,
        joint_names,
        times,
        start_ns: 0,
        positions,
        velocities: e.velocities,
        velocity_source: VelocitySource::FiniteDifference,
        velocity_half_window: e.half_window,
        images: std::sync::Arc::new(ImageStore::empty()),
        camera: None,
        truth,
        scene: None,
        notes,
        topics: Vec::new(),
        episode: Some(ep.index),
    })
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

/// The positions' units: given, else read off the values of the arm's joints; degrees
/// are converted to radians in place (a gripper keeps its own units). None where the
/// values fit both degrees and LeRobot's normalised range.
fn read_units(
    ds: &Dataset,
    positions: &mut [f64],
    opts: &LoadOptions,
    notes: &mut Vec<String>,
) -> Option<Units> {
    let width = ds.joint_names.len();
    let grippers: Vec<bool> = ds
        .joint_names
        .iter()
        .map(|j| RobotModel::is_gripper_name(j))
        .collect();
    let arm_max = positions
        .iter()
        .enumerate()
        .filter(|(i, _)| !grippers[i % width])
        .map(|(_, p)| p.abs())
        .fold(0.0f64, f64::max);
    let units = match opts.units {
        Some(u) => {
            notes.push(format!("positions taken as {u:?} (load option `units`)"));
            Some(u)
        }
        None if arm_max <= std::f64::consts::TAU => {
            notes.push(format!(
                "positions read as radians (the arm's largest is {arm_max:.2})"
            ));
            Some(Units::Radians)
        }
        None if arm_max > 100.5 => {
            notes.push(format!(
                "positions read as degrees (the arm's largest is {arm_max:.1}, beyond LeRobot's normalised range)"
            ));
            Some(Units::Degrees)
        }
        None => {
            notes.push(format!(
                "positions are degrees or LeRobot's normalised range (-100..100, the gripper 0..100): the dataset does not say \
                 which and the values (up to {arm_max:.1}) fit both; explained in these units, in joint space (for forward \
                 kinematics give them: load option `units`)"
            ));
            None
        }
    };
    if units == Some(Units::Degrees) {
        for (i, p) in positions.iter_mut().enumerate() {
            if !grippers[i % width] {
                *p = p.to_radians();
            }
        }
        notes.push("the arm's degrees converted to radians (a gripper keeps its own units)".into());
    }
    units
}

/// The robot: from the URDF given, else bundled by robot_type, when the positions are
/// angles; None for joint space.
fn robot_for(
    ds: &Dataset,
    angles: bool,
    opts: &LoadOptions,
    notes: &mut Vec<String>,
) -> Result<Option<RobotModel>> {
    let bundled = ds.robot_type.as_deref().and_then(|r| {
        let r = r.to_ascii_lowercase();
        crate::robot::select::BUNDLED_SHORT
            .iter()
            .find(|s| r.contains(**s))
            .copied()
    });
    Ok(match (bundled, angles, &opts.urdf) {
        (_, _, Some(path)) if angles => {
            let text = crate::robot::read_urdf_file(path)?;
            let named: std::collections::HashSet<String> = ds.joint_names.iter().cloned().collect();
            let (r, why) = RobotModel::for_joints(&text, opts.chain.as_ref(), &named)
                .with_context(|| format!("in URDF file {}", path.display()))?;
            notes.push(format!("robot model from {}; {why}", path.display()));
            Some(r)
        }
        (Some(short), true, None) => {
            let r = RobotModel::bundled(short)?;
            if r.joint_names().iter().all(|j| ds.joint_names.contains(j)) {
                notes.push(format!(
                    "robot model: bundled {short}, from the dataset's robot_type"
                ));
                Some(r)
            } else {
                notes.push(format!(
                    "the bundled {short} does not name the dataset's joints ({}): joint space",
                    ds.joint_names.join(", ")
                ));
                None
            }
        }
        _ => None,
    })
}

/// The dataset's columns of the robot's joints, then of the end joints it has.
fn columns_of(r: &RobotModel, ds: &Dataset, root: &Path) -> Result<Vec<usize>> {
    if let Some(missing) = r
        .joint_names()
        .into_iter()
        .find(|j| !ds.joint_names.contains(j))
    {
        bail!(
            "{}: the robot model's joint {missing} is not in the dataset (it has {})",
            root.display(),
            ds.joint_names.join(", ")
        );
    }
    let mut names = r.joint_names();
    names.extend(
        r.end_joints
            .iter()
            .filter(|e| ds.joint_names.contains(&e.name))
            .map(|e| e.name.clone()),
    );
    Ok(names
        .iter()
        .map(|n| ds.joint_names.iter().position(|d| d == n).expect("named"))
        .collect())
}

/// A joint-space model of the dataset's joints (spans from the episode), with its columns.
fn joint_space_model(
    ds: &Dataset,
    ep: &Episode,
    root: &Path,
    positions: &[f64],
    angles: bool,
    opts: &LoadOptions,
    notes: &mut Vec<String>,
) -> Result<(RobotModel, Vec<usize>)> {
    notes.push(format!(
        "robot model: none ({}): explained in joint space; camera overlays, the attribution prior, grounding and \
         execution need forward kinematics: give the units (load option `units`) and, for a robot Funnel does not \
         bundle, its URDF (load option `urdf`)",
        if angles { "the robot type is not a bundled robot's" } else { "the positions are not known to be angles" }
    ));
    let width = ds.joint_names.len();
    let spans: Vec<f64> = (0..width)
        .map(|j| {
            let (lo, hi) = positions
                .iter()
                .skip(j)
                .step_by(width)
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &p| {
                    (a.min(p), b.max(p))
                });
            hi - lo
        })
        .collect();
    let source = format!("{} episode {}", root.display(), ep.index);
    let model = super::joint_space_of(
        &ds.joint_names,
        &spans,
        opts.joints.as_deref(),
        &source,
        notes,
    )?;
    let order: Vec<usize> = model
        .joint_names()
        .iter()
        .chain(model.end_joints.iter().map(|e| &e.name))
        .map(|j| ds.joint_names.iter().position(|d| d == j).expect("named"))
        .collect();
    Ok((model, order))
}

/// Where an episode's ground truth lives by default: `truth/episode_NNNNNN.json` in the
/// dataset, in the form of a log's sidecar (`switch_samples` or `switch_times`, `labels`).
pub fn truth_path(root: &Path, episode: usize) -> PathBuf {
    root.join("truth")
        .join(format!("episode_{episode:06}.json"))
}

/// SHA-256 naming what an episode's run explained: the dataset's info.json, the
/// episode's data file and its index.
pub fn content_hash(root: &Path, opts: &LoadOptions) -> Result<String> {
    use sha2::Digest;
    let ds = Dataset::open(root)?;
    let ep = match opts.episode {
        Some(i) => ds.episode(i)?,
        None => &ds.episodes[0],
    };
    let mut h = sha2::Sha256::new();
    h.update(read_bounded(&root.join("meta").join("info.json"))?.as_bytes());
    let data =
        std::fs::read(&ep.file).with_context(|| format!("cannot read {}", ep.file.display()))?;
    h.update(&data);
    h.update(format!("episode {}", ep.index).as_bytes());
    Ok(format!("{:x}", h.finalize()))
}

#[cfg(test)]
mod tests {
    use super::*;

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
