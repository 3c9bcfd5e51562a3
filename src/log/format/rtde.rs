//! UR RTDE recordings: the CSV files `ur_rtde`'s file recording (comma-separated) and
//! UR's `record.py` (space-separated) write. A header names the variables, one value a
//! column (`timestamp`, `actual_q_0`..`actual_q_5`, `actual_qd_0`..), then a row per
//! controller cycle. Positions are in radians; the file names no robot model, so the
//! model is the one given (load option `robot`, e.g. `ur5`, or `urdf`), else joint space.

use super::super::table::JointTable;
use super::super::{sample_interval_of, Demo, LoadOptions, LogInfo};
use super::Format;
use anyhow::{anyhow, bail, Context, Result};
use std::path::Path;

/// Bounds on what a recording may hold.
const MAX_FILE_BYTES: u64 = 4 << 30;
const MAX_COLUMNS: usize = 4096;
/// Bytes read to tell a recording by its header.
const HEAD_BYTES: usize = 64 << 10;

/// What a UR arm's six `actual_q` values are, in order, as UR's descriptions name them.
const UR_JOINTS: [&str; 6] = [
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
];

/// A UR RTDE CSV recording.
pub struct Rtde;

impl Format for Rtde {
    fn name(&self) -> &'static str {
        "UR RTDE recording"
    }

    fn detect(&self, path: &Path) -> bool {
        use std::io::Read;
        if !path.is_file() {
            return false;
        }
        let Ok(file) = std::fs::File::open(path) else {
            return false;
        };
        let mut head = Vec::new();
        if file.take(HEAD_BYTES as u64).read_to_end(&mut head).is_err() {
            return false;
        }
        let text = String::from_utf8_lossy(&head);
        let header = text.lines().find(|l| !l.trim().is_empty()).unwrap_or("");
        let names = split(header, delimiter_of(header));
        names.contains(&"timestamp") && names.contains(&"actual_q_0")
    }

    fn load_hashed(&self, path: &Path, opts: &LoadOptions) -> Result<(Demo, String)> {
        let bytes = read_bounded(path)?;
        let hash = digest(&bytes);
        let recording = Recording::parse(path, &bytes)?;
        drop(bytes);
        Ok((recording.into_demo(path, opts)?, hash))
    }

    fn content_hash(&self, path: &Path, _: &LoadOptions) -> Result<String> {
        Ok(digest(&read_bounded(path)?))
    }

    fn describe(&self, path: &Path, opts: &LoadOptions) -> Result<LogInfo> {
        let bytes = read_bounded(path)?;
        let recording = Recording::parse(path, &bytes)?;
        let (rows, duration) = (recording.times.len(), recording.times.last().copied());
        let found = recording.names.clone();
        let mut notes = vec![recording.summary(path)];
        let (modelled, end, problem) = match recording.into_demo(path, opts) {
            Ok(d) => {
                notes.extend(d.notes.iter().skip(1).cloned());
                let arm = d.arm_dof();
                (
                    d.joint_names[..arm].to_vec(),
                    d.joint_names[arm..].to_vec(),
                    None,
                )
            }
            Err(e) => (vec![], vec![], Some(format!("{e:#}"))),
        };
        Ok(LogInfo {
            files: vec![path.display().to_string()],
            profile: String::new(),
            library: String::new(),
            messages: rows as u64,
            schemas: 0,
            attachments: 0,
            metadata: 0,
            start_ns: None,
            end_ns: None,
            duration_s: duration,
            storage: "rtde-csv",
            headline: format!("UR RTDE recording, {rows} rows"),
            channels: vec![],
            joint_topics: vec![],
            joints_found: found,
            modelled_joints: modelled,
            end_joints: end,
            missing_joints: vec![],
            demonstration_problem: problem,
            notes,
        })
    }
}

fn read_bounded(path: &Path) -> Result<Vec<u8>> {
    let len = std::fs::metadata(path)
        .with_context(|| format!("cannot read {}", path.display()))?
        .len();
    if len > MAX_FILE_BYTES {
        bail!(
            "{} is {len} bytes; at most {MAX_FILE_BYTES} are read",
            path.display()
        );
    }
    std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))
}

fn digest(bytes: &[u8]) -> String {
    use sha2::Digest;
    format!("{:x}", sha2::Sha256::digest(bytes))
}

/// `None`: runs of spaces or tabs.
fn delimiter_of(header: &str) -> Option<char> {
    [',', ';'].into_iter().find(|d| header.contains(*d))
}

fn split(line: &str, delimiter: Option<char>) -> Vec<&str> {
    match delimiter {
        Some(d) => line.split(d).map(str::trim).collect(),
        None => line.split_whitespace().collect(),
    }
}

/// A recording's header: how it is separated, its columns, and where the stamp, the
/// positions and (where every joint has one) the velocities are.
struct Header<'a> {
    delimiter: Option<char>,
    columns: Vec<&'a str>,
    stamp: usize,
    q: Vec<usize>,
    qd: Option<Vec<usize>>,
}

impl<'a> Header<'a> {
    fn parse(path: &Path, header: &'a str) -> Result<Header<'a>> {
        let delimiter = delimiter_of(header);
        let columns = split(header, delimiter);
        if columns.len() > MAX_COLUMNS {
            bail!(
                "{}: the header has {} columns; at most {MAX_COLUMNS} are read",
                path.display(),
                columns.len()
            );
        }
        let column = |name: &str| columns.iter().position(|c| *c == name);
        let stamp = column("timestamp").ok_or_else(|| {
            anyhow!(
                "{}: the header has no `timestamp` column (it has {})",
                path.display(),
                columns.join(", ")
            )
        })?;
        let q: Vec<usize> = (0..)
            .map_while(|i| column(&format!("actual_q_{i}")))
            .collect();
        if q.is_empty() {
            bail!(
            "{}: the header has no `actual_q_0` column: the joint positions RTDE records (it has {})",
            path.display(),
            columns.join(", ")
        );
        }
        let qd: Vec<usize> = (0..q.len())
            .map_while(|i| column(&format!("actual_qd_{i}")))
            .collect();
        let qd = (qd.len() == q.len()).then_some(qd);
        Ok(Header {
            delimiter,
            columns,
            stamp,
            q,
            qd,
        })
    }
}

/// The recording's joint columns, stamps and values.
struct Recording {
    /// The joints' names (UR's, for six).
    names: Vec<String>,
    times: Vec<f64>,
    positions: Vec<f64>,
    velocities: Option<Vec<f64>>,
    /// Rows left out because their stamp did not advance.
    repeated: usize,
    delimiter: Option<char>,
}

impl Recording {
    fn parse(path: &Path, bytes: &[u8]) -> Result<Recording> {
        let text = std::str::from_utf8(bytes)
            .map_err(|e| anyhow!("{}: not a text file ({e})", path.display()))?;
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty());
        let (_, header) = lines.next().ok_or_else(|| {
            anyhow!(
                "{}: empty; expected a header of RTDE variable names",
                path.display()
            )
        })?;
        let Header {
            delimiter,
            columns,
            stamp,
            q,
            qd,
        } = Header::parse(path, header)?;
        let dof = q.len();
        let (mut times, mut positions, mut velocities) = (Vec::new(), Vec::new(), Vec::new());
        let mut repeated = 0;
        for (line_no, line) in lines {
            let fields = split(line, delimiter);
            if fields.len() != columns.len() {
                bail!(
                    "{} line {}: {} values; the header names {}",
                    path.display(),
                    line_no + 1,
                    fields.len(),
                    columns.len()
                );
            }
            let value = |i: usize| -> Result<f64> {
                let v: f64 = fields[i].parse().map_err(|_| {
                    anyhow!(
                        "{} line {}: {} is '{}', expected a number",
                        path.display(),
                        line_no + 1,
                        columns[i],
                        fields[i]
                    )
                })?;
                if !v.is_finite() {
                    bail!(
                        "{} line {}: {} is {v}, expected a finite number",
                        path.display(),
                        line_no + 1,
                        columns[i]
                    );
                }
                Ok(v)
            };
            let t = value(stamp)?;
            if times.last().is_some_and(|&last| t <= last) {
                repeated += 1;
                continue;
            }
            times.push(t);
            for &c in &q {
                positions.push(value(c)?);
            }
            if let Some(qd) = &qd {
                for &c in qd {
                    velocities.push(value(c)?);
                }
            }
        }
        if times.len() < 3 {
            bail!(
                "{}: {} rows with advancing stamps; a demonstration needs at least 3",
                path.display(),
                times.len()
            );
        }
        let t0 = times[0];
        times.iter_mut().for_each(|t| *t -= t0);
        let names = if dof == UR_JOINTS.len() {
            UR_JOINTS.iter().map(|s| s.to_string()).collect()
        } else {
            (0..dof).map(|i| format!("actual_q_{i}")).collect()
        };
        Ok(Recording {
            names,
            times,
            positions,
            velocities: qd.map(|_| velocities),
            repeated,
            delimiter,
        })
    }

    fn summary(&self, path: &Path) -> String {
        let dof = self.names.len();
        format!(
            "UR RTDE recording {} ({}-separated): {} rows at {:.0} Hz, {dof} joints (actual_q_0..{}{}){}",
            path.display(),
            match self.delimiter {
                Some(',') => "comma",
                Some(_) => "semicolon",
                None => "space",
            },
            self.times.len(),
            1.0 / sample_interval_of(&self.times),
            dof - 1,
            if dof == UR_JOINTS.len() { ", as a UR arm's joints" } else { "" },
            if self.velocities.is_some() { ", velocities from actual_qd" } else { "" },
        )
    }

    fn into_demo(self, path: &Path, opts: &LoadOptions) -> Result<Demo> {
        let mut notes = vec![self.summary(path)];
        if self.repeated > 0 {
            notes.push(format!(
                "{} row(s) whose timestamp did not advance were left out",
                self.repeated
            ));
        }
        // Ground truth: the file given, else `FILE.truth.json` beside the recording.
        let beside = path.with_extension("truth.json");
        let truth = match &opts.truth {
            Some(p) => Some((p.clone(), true)),
            None => beside.exists().then_some((beside, false)),
        };
        JointTable {
            source: path.to_path_buf(),
            label: path.display().to_string(),
            names: self.names,
            times: self.times,
            positions: self.positions,
            velocities: self.velocities,
            angles: true,
            named_robot: None,
            unnamed_robot: "an RTDE recording names no robot model",
            units_mend: false,
            truth,
            episode: None,
            notes,
            images: None,
            other_cameras: Vec::new(),
            camera: None,
        }
        .into_demo(opts)
    }
}
