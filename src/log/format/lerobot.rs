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
use crate::mend::{LoadOption, Mend};
use crate::robot::RobotModel;
use anyhow::{anyhow, bail, Context, Result};
use polars::prelude::*;
use std::path::{Path, PathBuf};

/// A LeRobot dataset, v2.x or v3.0.
pub struct LeRobot;

impl Format for LeRobot {
    fn name(&self) -> &'static str {
        "LeRobot dataset"
    }
    fn detect(&self, path: &Path) -> bool {
        path.is_dir() && path.join("meta").join("info.json").is_file()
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

/// Bounds on what a dataset may declare.
const MAX_META_BYTES: u64 = 64 << 20;
const MAX_DATA_BYTES: u64 = 8 << 30;
const MAX_STATE_WIDTH: usize = 4096;
/// Most episodes listed from info.json's count alone (a v2.0 copy without episodes.jsonl).
const MAX_EPISODES: usize = 1 << 20;

use super::super::AngleUnits as Units;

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
    #[serde(default)]
    total_episodes: Option<usize>,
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
    /// Where the names came from (info.json, a published layout, indices).
    pub names_from: NamesFrom,
    pub episodes: Vec<Episode>,
    /// Features Funnel does not read (videos and images).
    pub images: Vec<String>,
    /// info.json as read: part of every episode's content hash.
    info_text: String,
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

/// Layouts of `observation.state` for robots whose datasets are published without
/// `names`, by `robot_type` and width, named as LeRobot's own robot classes name them.
/// Reachy 2: Pollen's recorder writes the left arm and gripper, the right arm and gripper,
/// (the mobile base's vx, vy, vtheta in its 22-value form) and the head; LeRobot's
/// `lerobot/robots/reachy2/robot_reachy2.py` names the joints `l_shoulder_pitch`... and
/// `neck_yaw`.... ALOHA: `left_waist`... then `right_waist`..., each arm's gripper last
/// (ACT's `aloha_scripted` and LeRobot's `aloha` env).
fn published_layout(robot_type: &str, width: usize) -> Option<Vec<String>> {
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
    fn describe(self) -> &'static str {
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
fn state_names(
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
fn template_values(index: usize, chunk: usize, file: usize) -> [(&'static str, usize); 4] {
    [
        ("episode_chunk", chunk),
        ("chunk_index", chunk),
        ("episode_index", index),
        ("file_index", file),
    ]
}

fn episodes_v2(root: &Path, info: &Info) -> Result<Vec<Episode>> {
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

fn episodes_v3(root: &Path, info: &Info) -> Result<Vec<Episode>> {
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

fn read_columns(path: &Path, columns: &[&str]) -> Result<DataFrame> {
    columns_in(path, &read_data(path)?, columns)
}

/// A Parquet file's bytes, its size bounded and its frame and footer checked first.
fn read_data(path: &Path) -> Result<Vec<u8>> {
    let len = std::fs::metadata(path)
        .with_context(|| format!("cannot read {}", path.display()))?
        .len();
    if len > MAX_DATA_BYTES {
        bail!(
            "{} is {len} bytes; at most {MAX_DATA_BYTES} are read",
            path.display()
        );
    }
    super::super::parquet_footer::check_file(path)?;
    std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))
}

/// `columns` of the Parquet file `path` whose bytes are `bytes`.
fn columns_in(path: &Path, bytes: &[u8], columns: &[&str]) -> Result<DataFrame> {
    let read = |columns: &[&str]| {
        quietly(|| {
            ParquetReader::new(std::io::Cursor::new(bytes))
                .with_columns(Some(columns.iter().map(|c| c.to_string()).collect()))
                // On this thread, so a failure inside the reader is caught here.
                .read_parallel(ParallelStrategy::None)
                .finish()
        })
    };
    let why = match read(columns) {
        Ok(Ok(df)) => return Ok(df),
        Ok(Err(e)) => e.to_string(),
        Err(panic) => format!("damaged: {panic}"),
    };
    // Which column the damage is in, read one at a time.
    let column = columns.iter().find(|c| !matches!(read(&[**c]), Ok(Ok(_))));
    Err(anyhow!(
        "{}: not a readable Parquet file with columns {columns:?}{} ({why})",
        path.display(),
        column.map_or(String::new(), |c| format!(": column {c} cannot be read"))
    ))
}

/// Run `read`, turning a panic inside it into an error that says what failed, with no
/// message of its own on stderr: polars' Parquet reader trusts the offsets in a file and
/// slices past the end of a damaged one. Only this thread's panics are kept quiet.
fn quietly<T>(read: impl FnOnce() -> T) -> std::result::Result<T, String> {
    use std::cell::Cell;
    thread_local! {
        static QUIET: Cell<bool> = const { Cell::new(false) };
    }
    static HOOK: std::sync::Once = std::sync::Once::new();
    HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !QUIET.with(Cell::get) {
                previous(info);
            }
        }));
    });
    let was = QUIET.with(|q| q.replace(true));
    let out = std::panic::catch_unwind(std::panic::AssertUnwindSafe(read));
    QUIET.with(|q| q.set(was));
    out.map_err(|payload| {
        payload
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "the reader stopped".into())
    })
}

/// Every row of the state column, `width` numbers a row: fixed-size lists (LeRobot's own
/// writer) or variable-length lists (as some publishers write them, e.g. Reachy 2), each
/// row checked against info.json's shape.
fn state_values(state: &Column, width: usize, f: &Path) -> Result<Vec<f64>> {
    let err = |e: PolarsError| anyhow!("{}: observation.state: {e}", f.display());
    let numbers = |s: &Series| -> Result<Vec<Option<f64>>> {
        Ok(s.cast(&DataType::Float64)
            .map_err(err)?
            .f64()
            .map_err(err)?
            .iter()
            .collect())
    };
    let values: Vec<Option<f64>> = match state.dtype() {
        DataType::Array(_, w) if *w == width => {
            if state.null_count() > 0 {
                bail!("{}: observation.state has missing rows", f.display());
            }
            numbers(&state.array().map_err(err)?.get_inner())?
        }
        DataType::List(inner) if inner.is_primitive_numeric() => {
            let lists = state.list().map_err(err)?;
            let mut out = Vec::with_capacity(lists.len() * width);
            for (row, list) in lists.amortized_iter().enumerate() {
                let list = list.ok_or_else(|| {
                    anyhow!("{}: observation.state row {row} is missing", f.display())
                })?;
                let row_values = numbers(list.as_ref())?;
                if row_values.len() != width {
                    bail!(
                        "{}: observation.state row {row} has {} numbers; info.json's shape says {width}",
                        f.display(),
                        row_values.len()
                    );
                }
                out.extend(row_values);
            }
            out
        }
        other => bail!(
            "{}: observation.state is {other}; expected lists of {width} numbers (info.json's shape)",
            f.display()
        ),
    };
    values
        .into_iter()
        .enumerate()
        .map(|(i, v)| {
            v.ok_or_else(|| {
                anyhow!(
                    "{}: observation.state row {} has a missing value",
                    f.display(),
                    i / width
                )
            })
        })
        .collect()
}

/// Inside [`remembering_files`]: read each data file once.
static REMEMBERING: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// Run `work` with each dataset file read (and hashed) once while it is unchanged: a v3.0
/// data file packs many episodes, and `funnel dataset` reads every one. Outside it, every
/// load reads its file afresh (a file rewritten within the clock's resolution at the same
/// length would otherwise look unchanged).
pub fn remembering_files<T>(work: impl FnOnce() -> T) -> T {
    use std::sync::atomic::Ordering;
    REMEMBERING.fetch_add(1, Ordering::SeqCst);
    let out = work();
    if REMEMBERING.fetch_sub(1, Ordering::SeqCst) == 1 {
        DATA_FILES.clear();
        DATA_HASHES.clear();
    }
    out
}

/// What a file holds, read once while it is unchanged (the same length and modification
/// time), inside [`remembering_files`]. A few files are held; the oldest goes first.
struct Memo<T> {
    held: std::sync::Mutex<Vec<(FileKey, std::sync::Arc<T>)>>,
}

type FileKey = (PathBuf, u64, Option<std::time::SystemTime>);

const MEMO_FILES: usize = 4;

fn file_key(path: &Path) -> Result<FileKey> {
    let m = std::fs::metadata(path).with_context(|| format!("cannot read {}", path.display()))?;
    Ok((path.to_path_buf(), m.len(), m.modified().ok()))
}

impl<T> Memo<T> {
    const fn new() -> Self {
        Memo {
            held: std::sync::Mutex::new(Vec::new()),
        }
    }

    /// The file's value, made by `make` unless held. Made outside the lock, so files are
    /// read side by side (two threads may both make one the first time).
    fn clear(&self) {
        self.held.lock().unwrap_or_else(|e| e.into_inner()).clear();
    }

    fn get(&self, path: &Path, make: impl FnOnce() -> Result<T>) -> Result<std::sync::Arc<T>> {
        if REMEMBERING.load(std::sync::atomic::Ordering::SeqCst) == 0 {
            return Ok(std::sync::Arc::new(make()?));
        }
        let key = file_key(path)?;
        let held = |h: &Vec<(FileKey, std::sync::Arc<T>)>| {
            h.iter().find(|(k, _)| *k == key).map(|(_, v)| v.clone())
        };
        if let Some(v) = held(&self.held.lock().unwrap_or_else(|e| e.into_inner())) {
            return Ok(v);
        }
        let value = std::sync::Arc::new(make()?);
        let mut h = self.held.lock().unwrap_or_else(|e| e.into_inner());
        if held(&h).is_none() {
            h.push((key, value.clone()));
            if h.len() > MEMO_FILES {
                h.remove(0);
            }
        }
        Ok(value)
    }
}

/// A data file's rows: each row's episode, `width` positions and stamp; and the digest
/// of the info.json it was read under and its bytes, read once for both.
struct Rows {
    width: usize,
    episodes: Vec<Option<i64>>,
    values: Vec<f64>,
    stamps: Vec<Option<f64>>,
    info: String,
    digest: sha2::Sha256,
}

static DATA_FILES: Memo<Rows> = Memo::new();

fn read_rows(f: &Path, width: usize, info: &str) -> Result<Rows> {
    use sha2::Digest;
    let bytes = read_data(f)?;
    let mut digest = sha2::Sha256::new();
    digest.update(info.as_bytes());
    digest.update(&bytes);
    let df = columns_in(
        f,
        &bytes,
        &["observation.state", "timestamp", "episode_index"],
    )?;
    drop(bytes);
    let episodes: Vec<Option<i64>> = df
        .column("episode_index")
        .and_then(|c| c.cast(&DataType::Int64))
        .map_err(|e| anyhow!("{}: episode_index: {e}", f.display()))?
        .i64()
        .map_err(|e| anyhow!("{}: episode_index: {e}", f.display()))?
        .iter()
        .collect();
    let state = df
        .column("observation.state")
        .map_err(|e| anyhow!("{}: {e}", f.display()))?;
    let values = state_values(state, width, f)?;
    if values.len() != episodes.len() * width {
        bail!(
            "{}: observation.state has {} values for {} rows of {width}",
            f.display(),
            values.len(),
            episodes.len()
        );
    }
    let stamps: Vec<Option<f64>> = df
        .column("timestamp")
        .and_then(|c| c.cast(&DataType::Float64))
        .map_err(|e| anyhow!("{}: timestamp: {e}", f.display()))?
        .f64()
        .map_err(|e| anyhow!("{}: timestamp: {e}", f.display()))?
        .iter()
        .collect();
    Ok(Rows {
        width,
        episodes,
        values,
        stamps,
        info: info.to_string(),
        digest,
    })
}

/// The rows of one episode: positions (row-major, `width` a row) and stamps (seconds).
/// And the episode's content hash ([`content_hash`]), from the same read of its file.
fn episode_rows(ds: &Dataset, ep: &Episode) -> Result<(Vec<f64>, Vec<f64>, String)> {
    use sha2::Digest;
    let (width, info) = (ds.joint_names.len(), ds.info_text.as_str());
    let mut rows = DATA_FILES.get(&ep.file, || read_rows(&ep.file, width, info))?;
    if rows.width != width || rows.info != info {
        rows = std::sync::Arc::new(read_rows(&ep.file, width, info)?);
    }
    let mut digest = rows.digest.clone();
    digest.update(format!("episode {}", ep.index).as_bytes());
    let hash = format!("{:x}", digest.finalize());
    let mut positions = Vec::new();
    let mut times = Vec::new();
    for (row, e) in rows.episodes.iter().enumerate() {
        if *e == Some(ep.index as i64) {
            positions.extend_from_slice(&rows.values[row * width..(row + 1) * width]);
            times.push(rows.stamps[row].unwrap_or(f64::NAN));
        }
    }
    Ok((positions, times, hash))
}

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
    let task = task_space(&ds.joint_names).filter(|_| opts.units.is_none());
    let angles = match &task {
        Some(ts) => {
            read_task_space(&ds, ts, &mut positions, &mut notes);
            notes.extend(rate_against_the_motion(
                ds.fps,
                ds.joint_names.len(),
                ts,
                &positions,
                &times,
            ));
            false
        }
        None => {
            let units = read_units(&ds, &mut positions, opts, &mut notes);
            matches!(units, Some(Units::Radians | Units::Degrees))
        }
    };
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
    }
    .into_demo(opts)?;
    Ok((demo, hash))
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

/// How an end effector's orientation is kept in a task-space state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Rotation {
    /// A rotation vector (axis times angle): x, y, z.
    AxisAngle([usize; 3]),
    /// Roll, pitch, yaw.
    Euler([usize; 3]),
    /// x, y, z, w.
    Quaternion([usize; 4]),
}

/// An end effector's pose in task space (hand-held grippers such as UMI, end-effector
/// datasets): the state's columns of its position and its rotation.
#[derive(Debug, Clone, PartialEq, Eq)]
struct TaskSpace {
    position: [usize; 3],
    rotation: Option<Rotation>,
}

/// Words of a state name, lower case: `eef_rot_axis_angle_x` -> eef, rot, axis, angle, x.
fn name_words(name: &str) -> Vec<String> {
    name.to_ascii_lowercase()
        .split(|c: char| !c.is_ascii_alphanumeric())
        .filter(|w| !w.is_empty())
        .map(str::to_string)
        .collect()
}

/// The task-space layout the names describe: three position channels (`x`, `y`, `z` as
/// the last word of a position's name, or alone), and a rotation as an axis-angle vector,
/// roll-pitch-yaw or a quaternion, where the names say so. None for joint states.
fn task_space(names: &[String]) -> Option<TaskSpace> {
    const ROTATION_WORDS: [&str; 6] = ["rot", "rotation", "axis", "angle", "rotvec", "orientation"];
    const POSITION_WORDS: [&str; 9] = [
        "pos",
        "position",
        "xyz",
        "eef",
        "ee",
        "tcp",
        "cartesian",
        "translation",
        "trans",
    ];
    let words: &Vec<Vec<String>> = &names.iter().map(|n| name_words(n)).collect();
    let last = |i: usize| words[i].last().map(String::as_str).unwrap_or("");
    let has = |i: usize, set: &[&str]| words[i].iter().any(|w| set.contains(&w.as_str()));
    let find = |pred: &dyn Fn(usize) -> bool| (0..names.len()).find(|&i| pred(i));
    let axis = |a: &'static str| {
        find(&move |i| {
            last(i) == a
                && !has(i, &ROTATION_WORDS)
                && !has(i, &["quat", "quaternion"])
                && (words[i].len() == 1 || has(i, &POSITION_WORDS))
        })
    };
    let position = [axis("x")?, axis("y")?, axis("z")?];
    let rot = |a: &'static str| find(&move |i| last(i) == a && has(i, &ROTATION_WORDS));
    let word = |w: &'static str| find(&move |i| words[i].iter().any(|x| x == w));
    let quat = |a: &'static str| {
        find(&move |i| {
            last(i) == format!("q{a}") || (last(i) == a && has(i, &["quat", "quaternion"]))
        })
    };
    let rotation = if let (Some(x), Some(y), Some(z)) = (rot("x"), rot("y"), rot("z")) {
        Some(Rotation::AxisAngle([x, y, z]))
    } else if let (Some(r), Some(p), Some(y)) = (word("roll"), word("pitch"), word("yaw")) {
        Some(Rotation::Euler([r, p, y]))
    } else if let (Some(x), Some(y), Some(z), Some(w)) =
        (quat("x"), quat("y"), quat("z"), quat("w"))
    {
        Some(Rotation::Quaternion([x, y, z, w]))
    } else {
        None
    };
    Some(TaskSpace { position, rotation })
}

/// Make a task-space rotation continuous in place (rows of `width`): a rotation vector
/// whose angle crosses pi flips to the other side, roll-pitch-yaw jump by 2 pi, a
/// quaternion may change sign; each is the same rotation, so the one nearest the previous
/// row is kept. Returns how many rows were changed.
fn unwrap_rotation(positions: &mut [f64], width: usize, rotation: Rotation) -> usize {
    use std::f64::consts::TAU;
    let rows = positions.len() / width;
    let mut changed = 0;
    for t in 1..rows {
        let (before, now) = positions.split_at_mut(t * width);
        let prev = &before[(t - 1) * width..];
        let row = &mut now[..width];
        let dist = |a: &[f64], idx: &[usize], cand: &[f64]| -> f64 {
            idx.iter().zip(cand).map(|(&i, c)| (a[i] - c).powi(2)).sum()
        };
        match rotation {
            Rotation::AxisAngle(idx) => {
                let v: Vec<f64> = idx.iter().map(|&i| row[i]).collect();
                let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
                if norm < 1e-9 {
                    continue;
                }
                let best = [-2.0, -1.0, 1.0, 2.0]
                    .iter()
                    .map(|k| {
                        v.iter()
                            .map(|x| x + k * TAU * x / norm)
                            .collect::<Vec<f64>>()
                    })
                    .min_by(|a, b| dist(prev, &idx, a).total_cmp(&dist(prev, &idx, b)))
                    .filter(|c| dist(prev, &idx, c) < dist(prev, &idx, &v));
                if let Some(c) = best {
                    for (&i, x) in idx.iter().zip(c) {
                        row[i] = x;
                    }
                    changed += 1;
                }
            }
            Rotation::Euler(idx) => {
                let mut any = false;
                for &i in &idx {
                    let k = ((prev[i] - row[i]) / TAU).round();
                    if k != 0.0 {
                        row[i] += k * TAU;
                        any = true;
                    }
                }
                changed += usize::from(any);
            }
            Rotation::Quaternion(idx) => {
                let dot: f64 = idx.iter().map(|&i| prev[i] * row[i]).sum();
                if dot < 0.0 {
                    for &i in &idx {
                        row[i] = -row[i];
                    }
                    changed += 1;
                }
            }
        }
    }
    changed
}

/// A task-space state: its rotation made continuous, and what was read, in `notes`.
fn read_task_space(ds: &Dataset, ts: &TaskSpace, positions: &mut [f64], notes: &mut Vec<String>) {
    let width = ds.joint_names.len();
    let name = |i: usize| ds.joint_names[i].as_str();
    let rotation = match ts.rotation {
        None => "no rotation named".to_string(),
        Some(r) => {
            let (kind, idx): (&str, Vec<usize>) = match r {
                Rotation::AxisAngle(i) => ("an axis-angle vector", i.to_vec()),
                Rotation::Euler(i) => ("roll, pitch and yaw", i.to_vec()),
                Rotation::Quaternion(i) => ("a quaternion", i.to_vec()),
            };
            let changed = unwrap_rotation(positions, width, r);
            format!(
                "rotation as {kind} ({}), kept continuous as a rotation ({changed} row(s) turned to the equivalent nearest the row before)",
                idx.iter().map(|&i| name(i)).collect::<Vec<_>>().join(", ")
            )
        }
    };
    let grippers: Vec<&str> = ds
        .joint_names
        .iter()
        .filter(|n| RobotModel::is_gripper_name(n))
        .map(String::as_str)
        .collect();
    notes.push(format!(
        "an end effector's pose in task space, not joints: position ({}, {}, {}; taken as metres), {rotation}; {}; explained with the same switching-controller model in these coordinates",
        name(ts.position[0]),
        name(ts.position[1]),
        name(ts.position[2]),
        if grippers.is_empty() {
            "no gripper named".to_string()
        } else {
            format!("{} as the gripper", grippers.join(", "))
        }
    ));
}

/// How fast a person's hand moves when it reaches: peak speeds of 0.5 to 1.5 m/s (the
/// motor-control literature on reaching; not a figure of Funnel's simulator). A hand
/// whose fast speed (95th percentile) is far below the low end at the declared rate says
/// the rate is likely wrong.
const HAND_FAST_SPEED_M_S: f64 = 0.5;

/// A note when an end effector's motion, at the dataset's declared rate, is far slower
/// than a hand moves (UMI's hand-held data declares 10 fps and moves as if at about
/// 60): its fast speed, and the rate at which it would be a hand's.
fn rate_against_the_motion(
    fps: f64,
    width: usize,
    ts: &TaskSpace,
    positions: &[f64],
    times: &[f64],
) -> Option<String> {
    let n = times.len();
    if n < 3 {
        return None;
    }
    let mut speeds: Vec<f64> = (1..n)
        .filter_map(|t| {
            let dt = times[t] - times[t - 1];
            let d2: f64 = ts
                .position
                .iter()
                .map(|&j| (positions[t * width + j] - positions[(t - 1) * width + j]).powi(2))
                .sum();
            (dt > 0.0).then(|| d2.sqrt() / dt)
        })
        .filter(|v| v.is_finite())
        .collect();
    speeds.sort_by(f64::total_cmp);
    let fast = *speeds.get(speeds.len() * 95 / 100)?;
    if !(fast > 0.0) || fast * 4.0 >= HAND_FAST_SPEED_M_S {
        return None;
    }
    let implied = fps * HAND_FAST_SPEED_M_S / fast;
    Some(format!(
        "the declared rate may not be the recording's: at {} fps the end effector's fast speed (95th percentile) is {:.3} m/s, \
         under a quarter of a hand's reach (0.5 to 1.5 m/s at the peak); at about {:.0} fps it would be 0.5 m/s. \
         Explained at the declared rate; the timing of controllers scales with it",
        fps, fast, implied
    ))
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
    let info = ds.info_text.clone();
    // The digest of the data file's bytes is taken once per file (a v3.0 file packs many
    // episodes); the info.json it follows is part of what is held.
    let data = DATA_HASHES.get(&ep.file, || {
        let bytes = std::fs::read(&ep.file)
            .with_context(|| format!("cannot read {}", ep.file.display()))?;
        let mut h = sha2::Sha256::new();
        h.update(info.as_bytes());
        h.update(&bytes);
        Ok((info.clone(), h))
    })?;
    let mut h = if data.0 == info {
        data.1.clone()
    } else {
        let mut h = sha2::Sha256::new();
        h.update(info.as_bytes());
        h.update(
            std::fs::read(&ep.file)
                .with_context(|| format!("cannot read {}", ep.file.display()))?,
        );
        h
    };
    h.update(format!("episode {}", ep.index).as_bytes());
    Ok(format!("{:x}", h.finalize()))
}

/// Each data file's digest so far (after info.json and the file), by file.
static DATA_HASHES: Memo<(String, sha2::Sha256)> = Memo::new();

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
    use super::*;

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
