//! A LeRobot dataset's metadata: meta/info.json (version, fps, robot type, features and
//! their names, path templates) and its episode list (v2.x episodes.jsonl, v3.0
//! episode tables), every size bounded before it is trusted.

use super::parquet::read_columns;
use crate::mend::{LoadOption, Mend};
use anyhow::{anyhow, bail, Context, Result};
use polars::prelude::DataType;
use std::path::{Path, PathBuf};

/// Bounds on what a dataset may declare.
pub(super) const MAX_META_BYTES: u64 = 64 << 20;

pub(super) const MAX_STATE_WIDTH: usize = 4096;

/// Most episodes listed from info.json's count alone (a v2.0 copy without episodes.jsonl).
pub(super) const MAX_EPISODES: usize = 1 << 20;

#[derive(Debug, Clone, serde::Deserialize)]
pub(super) struct Feature {
    dtype: String,
    #[serde(default)]
    shape: Vec<usize>,
    #[serde(default)]
    names: Option<serde_json::Value>,
}

#[derive(Debug, Clone, serde::Deserialize)]
pub(super) struct Info {
    codebase_version: String,
    #[serde(default)]
    robot_type: Option<String>,
    fps: f64,
    #[serde(default)]
    chunks_size: Option<usize>,
    #[serde(default)]
    total_episodes: Option<usize>,
    data_path: String,
    #[serde(default)]
    video_path: Option<String>,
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
    /// Where the names came from (info.json, a published layout, indices).
    pub names_from: NamesFrom,
    pub episodes: Vec<Episode>,
    /// Camera features: videos (decoded, see `videos`) and images kept in the Parquet
    /// rows (not read).
    pub images: Vec<String>,
    /// Of `images`, the cameras kept as MP4 video.
    pub videos: Vec<String>,
    /// Where a camera's video is (`videos/{video_key}/chunk-{chunk_index:03d}/...`).
    pub video_path: Option<String>,
    /// Episodes per chunk (v2.x paths).
    pub chunks_size: usize,
    /// info.json as read: part of every episode's content hash.
    pub(super) info_text: String,
}

pub(super) fn read_bounded(path: &Path) -> Result<String> {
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
pub(super) fn fill(template: &str, values: &[(&str, usize)]) -> Result<String> {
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

/// Layouts of `observation.state` for robots whose datasets are published without
/// `names`, by `robot_type` and width, named as LeRobot's own robot classes name them.
/// Reachy 2: Pollen's recorder writes the left arm and gripper, the right arm and gripper,
/// (the mobile base's vx, vy, vtheta in its 22-value form) and the head; LeRobot's
/// `lerobot/robots/reachy2/robot_reachy2.py` names the joints `l_shoulder_pitch`... and
/// `neck_yaw`.... ALOHA: `left_waist`... then `right_waist`..., each arm's gripper last
/// (ACT's `aloha_scripted` and LeRobot's `aloha` env).
pub(super) fn published_layout(robot_type: &str, width: usize) -> Option<Vec<String>> {
    let r = robot_type.to_ascii_lowercase();
    let arm = |side: &str, joints: &[&str]| -> Vec<String> {
        joints.iter().map(|j| format!("{side}{j}")).collect()
    };
    if r.contains("reachy2") || r.contains("reachy_2") {
        const ARM: [&str; 8] = [
            "shoulder_pitch",
            "shoulder_roll",
            "elbow_yaw",
            "elbow_pitch",
            "wrist_roll",
            "wrist_pitch",
            "wrist_yaw",
            "gripper",
        ];
        let mut names = arm("l_", &ARM);
        names.extend(arm("r_", &ARM));
        match width {
            19 => {}
            22 => names.extend(
                ["mobile_base.vx", "mobile_base.vy", "mobile_base.vtheta"].map(String::from),
            ),
            _ => return None,
        }
        names.extend(["neck_roll", "neck_pitch", "neck_yaw"].map(String::from));
        return Some(names);
    }
    if r.contains("aloha") && width == 14 {
        const ARM: [&str; 7] = [
            "waist",
            "shoulder",
            "elbow",
            "forearm_roll",
            "wrist_angle",
            "wrist_rotate",
            "gripper",
        ];
        let mut names = arm("left_", &ARM);
        names.extend(arm("right_", &ARM));
        return Some(names);
    }
    None
}

/// Where a dataset's joint names came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NamesFrom {
    Info,
    PublishedLayout,
    Indexed,
}

impl NamesFrom {
    pub(super) fn describe(self) -> &'static str {
        match self {
            NamesFrom::Info => "as info.json names them",
            NamesFrom::PublishedLayout => {
                "info.json names none: the layout its robot_type is published in"
            }
            NamesFrom::Indexed => {
                "info.json names none and its robot_type has no layout Funnel knows: indexed"
            }
        }
    }
}

/// The state's joint names: as info.json names them, else the published layout of the
/// robot type, else indexed (`state_0`...).
pub(super) fn state_names(
    f: &Feature,
    robot_type: Option<&str>,
    path: &Path,
) -> Result<(Vec<String>, NamesFrom)> {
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
    Ok(match list {
        Some(v) if v.len() == width => (
            v.iter()
                .map(|n| {
                    n.as_str()
                        .map(|s| s.strip_suffix(".pos").unwrap_or(s).to_string())
                        .ok_or_else(|| {
                            anyhow!("{}: observation.state names a non-string", path.display())
                        })
                })
                .collect::<Result<_>>()?,
            NamesFrom::Info,
        ),
        _ => match robot_type.and_then(|r| published_layout(r, width)) {
            Some(names) => (names, NamesFrom::PublishedLayout),
            None => (
                (0..width).map(|i| format!("state_{i}")).collect(),
                NamesFrom::Indexed,
            ),
        },
    })
}

impl Dataset {
    pub fn open(root: &Path) -> Result<Self> {
        let info_path = root.join("meta").join("info.json");
        let info_text = read_bounded(&info_path)?;
        let info: Info = serde_json::from_str(&info_text).with_context(|| {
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
        let (joint_names, names_from) = state_names(state, info.robot_type.as_deref(), &info_path)?;
        let images = info
            .features
            .iter()
            .filter(|(_, f)| f.dtype == "video" || f.dtype == "image")
            .map(|(k, _)| k.clone())
            .collect();
        let videos = info
            .features
            .iter()
            .filter(|(_, f)| f.dtype == "video")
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
            names_from,
            episodes,
            images,
            videos,
            video_path: info.video_path,
            chunks_size: info.chunks_size.unwrap_or(1000).max(1),
            info_text,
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

/// The values a data path template may name for one episode. LeRobot's v2.x templates
/// name `episode_chunk` and `episode_index`; converters and forks of v2.1 write
/// `chunk_index` for the chunk (and `file_index` for the per-episode file); v3.0 names
/// `chunk_index` and `file_index` from the episodes table.
pub(super) fn template_values(
    index: usize,
    chunk: usize,
    file: usize,
) -> [(&'static str, usize); 4] {
    [
        ("episode_chunk", chunk),
        ("chunk_index", chunk),
        ("episode_index", index),
        ("file_index", file),
    ]
}

pub(super) fn episodes_v2(root: &Path, info: &Info) -> Result<Vec<Episode>> {
    let path = root.join("meta").join("episodes.jsonl");
    let chunks = info.chunks_size.unwrap_or(1000).max(1);
    let episode = |index: usize, length: usize| -> Result<Episode> {
        Ok(Episode {
            index,
            length,
            file: root.join(fill(
                &info.data_path,
                &template_values(index, index / chunks, index),
            )?),
        })
    };
    if !path.exists() {
        // Some v2.0 copies keep only info.json: its episode count and the data path.
        let total = info.total_episodes.ok_or_else(|| {
            anyhow!(
                "{}: no meta/episodes.jsonl, and info.json gives no total_episodes",
                root.display()
            )
        })?;
        if total > MAX_EPISODES {
            bail!(
                "{}: info.json declares {total} episodes; at most {MAX_EPISODES} are listed",
                root.display()
            );
        }
        let mut out = Vec::new();
        for index in 0..total {
            let e = episode(index, 0)?;
            if e.file.is_file() {
                out.push(e);
            }
        }
        return Ok(out);
    }
    let text = read_bounded(&path)?;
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
        out.push(episode(index, length)?);
    }
    out.sort_by_key(|e| e.index);
    Ok(out)
}

/// A v3.0 dataset's episode tables, `meta/episodes/*/*.parquet`, in order.
pub fn episode_tables(root: &Path) -> Result<Vec<PathBuf>> {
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
    Ok(files)
}

pub(super) fn episodes_v3(root: &Path, info: &Info) -> Result<Vec<Episode>> {
    let files = episode_tables(root)?;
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
                    &template_values(index[i], chunk[i], file[i]),
                )?),
            });
        }
    }
    out.sort_by_key(|e| e.index);
    Ok(out)
}
