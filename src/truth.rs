//! Ground truth of a demonstration: which controller drives each joint sample. One place
//! for its types, its MCAP topic and schema, and the sidecar file format, used by the
//! simulator's writer, the log reader and the evaluation.

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

pub const GROUND_TRUTH_TOPIC: &str = "/funnel/ground_truth";
pub const GROUND_TRUTH_SCHEMA: &str = "funnel/GroundTruth";
pub const SCENE_TOPIC: &str = "/funnel/scene";
pub const SCENE_SCHEMA: &str = "funnel/Scene";

/// JSON Schema of one ground-truth message.
pub const GROUND_TRUTH_JSON_SCHEMA: &str = r#"{"$schema":"https://json-schema.org/draft/2020-12/schema","title":"funnel/GroundTruth","description":"Which controller drives joint sample `sample`","type":"object","properties":{"sample":{"type":"integer"},"segment":{"type":"integer"},"object":{"type":"integer"},"gain":{"type":"number"}},"required":["sample","segment","object","gain"]}"#;
pub const SCENE_JSON_SCHEMA: &str = r#"{"$schema":"https://json-schema.org/draft/2020-12/schema","title":"funnel/Scene","description":"Objects of a simulated scene with their joint-space goals","type":"object","properties":{"objects":{"type":"array"},"visits":{"type":"array"},"joint_names":{"type":"array"}}}"#;

/// Per-sample ground truth: which controller drives the arm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TruthSample {
    pub sample: usize,
    /// Index of the motion (a new one at every switch).
    pub segment: usize,
    /// Controller label (the goal object) of the motion.
    pub object: usize,
    pub gain: f64,
}

/// Switch samples and the label of every segment between them.
#[derive(Debug, Clone, PartialEq)]
pub struct TrueSegmentation {
    /// Samples where a new motion starts (first sample of each segment but the first).
    pub switches: Vec<usize>,
    /// Label of each segment: `switches.len() + 1` of them.
    pub labels: Vec<usize>,
}

impl TrueSegmentation {
    pub fn of_samples(truth: &[TruthSample]) -> Self {
        let mut switches = Vec::new();
        let mut labels = Vec::new();
        for (i, t) in truth.iter().enumerate() {
            if i == 0 || t.segment != truth[i - 1].segment {
                if i > 0 {
                    switches.push(i);
                }
                labels.push(t.object);
            }
        }
        TrueSegmentation { switches, labels }
    }
}

/// A user's labels for their own recording, in a JSON file beside the log
/// (`LOG.truth.json`, or given with `--truth`):
///
/// ```json
/// { "switch_samples": [412, 980], "labels": [0, 1, 0] }
/// ```
///
/// `switch_samples` are indices of joint samples in time order, as `funnel info` counts
/// them (or `switch_times`: seconds since the first joint sample); `labels` gives the
/// controller of each segment, one more than there are switches. Equal labels mean the
/// same controller (the same goal).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SidecarTruth {
    #[serde(default)]
    pub switch_samples: Option<Vec<usize>>,
    #[serde(default)]
    pub switch_times: Option<Vec<f64>>,
    pub labels: Vec<usize>,
}

/// Where a log's sidecar ground truth lives by default.
pub fn sidecar_path(log: &Path) -> PathBuf {
    let mut name = log.as_os_str().to_owned();
    name.push(".truth.json");
    PathBuf::from(name)
}

/// Largest sidecar read (a label a sample of a million-sample log is about 10 MB).
const MAX_SIDECAR_BYTES: u64 = 64 << 20;

/// Ground truth from a sidecar file as per-sample truth. A file the user named (`given`)
/// must read; one found beside the log in a form Funnel cannot read (another tool's
/// `LOG.truth.json`) is a warning in `notes`, and the run goes on without truth.
pub fn read_sidecar(
    path: &Path,
    given: bool,
    times: &[f64],
    notes: &mut Vec<String>,
) -> Result<Option<Vec<TruthSample>>> {
    match SidecarTruth::read(path).and_then(|t| t.to_samples(times, path)) {
        Ok(t) => {
            notes.push(format!("ground truth from {}", path.display()));
            Ok(Some(t))
        }
        Err(e) if !given => {
            notes.push(format!(
                "warning: ignored {} beside the log: {:#} (give a file in that form with --truth to score against it)",
                path.display(),
                e
            ));
            Ok(None)
        }
        Err(e) => Err(e),
    }
}

impl SidecarTruth {
    pub fn read(path: &Path) -> Result<Self> {
        let len = std::fs::metadata(path)
            .with_context(|| format!("cannot read ground truth {}", path.display()))?
            .len();
        if len > MAX_SIDECAR_BYTES {
            bail!(
                "ground truth {} is {len} bytes; at most {MAX_SIDECAR_BYTES} are read",
                path.display()
            );
        }
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read ground truth {}", path.display()))?;
        serde_json::from_str(&text).with_context(|| {
            format!(
                "ground truth {}: expected {{\"switch_samples\": [..], \"labels\": [..]}}",
                path.display()
            )
        })
    }

    /// Per-sample truth for a demo with these sample times (seconds since the first).
    pub fn to_samples(&self, times: &[f64], path: &Path) -> Result<Vec<TruthSample>> {
        let n = times.len();
        let switches: Vec<usize> = match (&self.switch_samples, &self.switch_times) {
            (Some(s), None) => s.clone(),
            (None, Some(ts)) => ts
                .iter()
                .map(|&t| times.partition_point(|&x| x < t))
                .collect(),
            _ => bail!(
                "ground truth {}: give exactly one of switch_samples and switch_times",
                path.display()
            ),
        };
        if self.labels.len() != switches.len() + 1 {
            bail!(
                "ground truth {}: {} switches need {} labels, found {}",
                path.display(),
                switches.len(),
                switches.len() + 1,
                self.labels.len()
            );
        }
        if let Some(w) = switches.windows(2).find(|w| w[0] >= w[1]) {
            bail!(
                "ground truth {}: switches must increase, found {} then {}",
                path.display(),
                w[0],
                w[1]
            );
        }
        if let Some(&s) = switches.iter().find(|&&s| s == 0 || s >= n) {
            bail!(
                "ground truth {}: switch at sample {s} is outside 1..{} (the demo has {n} samples)",
                path.display(),
                n
            );
        }
        let mut out = Vec::with_capacity(n);
        let mut seg = 0;
        for i in 0..n {
            while seg < switches.len() && switches[seg] <= i {
                seg += 1;
            }
            out.push(TruthSample {
                sample: i,
                segment: seg,
                object: self.labels[seg],
                gain: 0.0,
            });
        }
        Ok(out)
    }
}
