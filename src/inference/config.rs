use crate::log::Demo;
use crate::mend::{Knob, Mend};
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Resampling {
    Systematic,
    Multinomial,
}

/// Every tunable of a run. Scales left as `None` are derived from the log (see
/// [`DerivedScales`]); the run's output says what was derived.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// N: number of particles.
    pub particles: usize,
    /// p: probability that a particle switches controller at a step.
    pub switch_probability: f64,
    /// A switching particle draws a new gain as well as a new goal (the paper's model);
    /// false keeps its gain.
    pub switch_redraws_gain: bool,
    /// Q_θ: goal jitter standard deviation per step, as a fraction of each joint's range
    /// of motion in the demonstration.
    pub goal_jitter: f64,
    /// Q_kp: gain jitter standard deviation per step, as a fraction of the derived gain
    /// scale.
    pub gain_jitter: f64,
    /// R: control noise standard deviation per joint (rad/s or m/s). Empty: derived from
    /// the log's velocity noise, times `control_noise_scale`.
    pub control_noise: Vec<f64>,
    pub control_noise_scale: f64,
    /// M: the baseline prior draws goals from the next M demonstration states, given in
    /// seconds and converted with the log's sample rate. It should cover the longest
    /// single motion, or the prior cannot propose that motion's goal.
    pub horizon_seconds: f64,
    pub resampling: Resampling,
    /// Steps between checkpoints kept for replay.
    pub checkpoint_every: usize,
    /// The filter steps at least this often per time constant of the fastest controller
    /// it considers (1 / the top of the derived gain range). A log recorded far faster
    /// is filtered on block means of consecutive samples (see `log::decimate`), and its
    /// switches are placed on the recording's own samples afterwards. 0: every sample.
    pub steps_per_time_constant: f64,
    pub peaks: PeakConfig,
    pub clustering: ClusterConfig,
    pub segments: SegmentConfig,
}

/// How switches and controllers are read off the filter (see `symbols`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SymbolMethod {
    /// The paper's: the MAP controller at each N_eff peak between switch dips, K-means
    /// with K by `clustering.criterion`.
    Paper,
    /// N_eff dips as candidate switches, checked against the controller model: segments
    /// that one controller explains are merged by BIC, switches moved to where the
    /// controllers fit best, and segments grouped into shared-goal controllers by BIC.
    Segments,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SegmentConfig {
    pub method: SymbolMethod,
    /// Where candidate switches come from: the particle filter's N_eff dips (`filter`,
    /// the paper's model), or exact change-point detection on the controller model alone
    /// (`changepoint`, PELT; the filter is not run).
    pub segmenter: Segmenter,
    /// For `segments`: a candidate switch is where N_eff falls below this fraction of N.
    /// Generous on purpose: the model check removes candidates that are not switches.
    pub candidate_fraction: f64,
    /// For `segments`: multiplies the BIC penalty per parameter (1 = textbook BIC).
    pub penalty_scale: f64,
    /// When the filter steps on a thinned stream (see `steps_per_time_constant`), a log of
    /// up to this many samples still has its segments fitted on every sample, with the
    /// filter's switch candidates placed on them; a longer one has them fitted on the
    /// thinned stream too, and its switches placed on the recording's samples after.
    pub full_rate_samples: usize,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Segmenter {
    Filter,
    Changepoint,
    /// Zero-velocity crossings: the moves between rests, goals where the arm rests,
    /// grouped by place (a classic baseline; the filter is not run).
    Rests,
}

impl Segmenter {
    /// Every segmenter by the name settings and flags give it.
    pub const NAMES: [&'static str; 3] = ["filter", "changepoint", "rests"];
}

impl std::str::FromStr for Segmenter {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "filter" => Ok(Segmenter::Filter),
            "changepoint" => Ok(Segmenter::Changepoint),
            "rests" => Ok(Segmenter::Rests),
            other => Err(format!(
                "'{other}' is not a segmenter ({})",
                Segmenter::NAMES.join(", ")
            )),
        }
    }
}

impl Default for SegmentConfig {
    fn default() -> Self {
        SegmentConfig {
            method: SymbolMethod::Segments,
            segmenter: Segmenter::Filter,
            candidate_fraction: 0.3,
            penalty_scale: 0.5,
            full_rate_samples: 100_000,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PeakConfig {
    /// Moving-average window over N_eff when looking for peaks, seconds. Dips are found
    /// on the raw series.
    pub smoothing_seconds: f64,
    /// Switch dips closer than this (seconds) count as one.
    pub min_separation_seconds: f64,
    /// A switch dip is where N_eff falls below this fraction of N.
    pub dip_fraction: f64,
    /// A peak must stand this fraction of N above the higher of the dips around it.
    pub min_prominence: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ClusterConfig {
    /// Largest K tried.
    pub max_k: usize,
    /// Fix K instead of choosing it.
    pub k: Option<usize>,
    /// How K is chosen; see [`KCriterion`].
    pub criterion: KCriterion,
    /// For `switches`: how many consecutive repeats beyond the fewest any K reaches are
    /// tolerated, as a fraction of the number of peaks.
    pub repeat_slack: f64,
    /// K-means restarts per K (the best inertia is kept).
    pub restarts: usize,
}

/// How the number of controllers K is chosen from K-means fits for K = 1..max_k.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum KCriterion {
    /// The elbow of the inertia curve (largest bend of log inertia).
    Elbow,
    /// The elbow of the curve of consecutive repeats: consecutive peaks are separated by
    /// a switch dip, so they belong to different controllers; too small a K merges
    /// controllers and labels neighbours alike. K is the smallest K whose repeats are
    /// within `repeat_slack` of the fewest any K reaches.
    Switches,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            particles: 1000,
            switch_probability: 0.05,
            switch_redraws_gain: true,
            goal_jitter: 0.002,
            gain_jitter: 0.01,
            control_noise: vec![],
            control_noise_scale: 3.0,
            horizon_seconds: 2.0,
            resampling: Resampling::Systematic,
            checkpoint_every: 100,
            steps_per_time_constant: 40.0,
            peaks: PeakConfig::default(),
            clustering: ClusterConfig::default(),
            segments: SegmentConfig::default(),
        }
    }
}

impl Default for PeakConfig {
    fn default() -> Self {
        PeakConfig {
            smoothing_seconds: 0.2,
            min_separation_seconds: 0.2,
            dip_fraction: 0.05,
            min_prominence: 0.1,
        }
    }
}

impl Default for ClusterConfig {
    fn default() -> Self {
        ClusterConfig {
            max_k: 10,
            k: None,
            criterion: KCriterion::Switches,
            repeat_slack: 0.05,
            restarts: 10,
        }
    }
}

impl Config {
    pub fn from_toml_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read config {}", path.display()))?;
        let cfg: Config =
            toml::from_str(&text).map_err(|e| anyhow::anyhow!("config {}: {e}", path.display()))?;
        Ok(cfg)
    }

    /// A config from TOML text (as a stored run keeps it).
    pub fn from_toml_str(text: &str) -> Result<Self> {
        let cfg: Config = toml::from_str(text).map_err(|e| anyhow::anyhow!("config: {e}"))?;
        Ok(cfg)
    }

    /// Apply `key=value` overrides, with dotted keys for sections
    /// (`peaks.dip_fraction=0.3`) and values in TOML syntax.
    pub fn with_overrides(&self, items: &[String]) -> Result<Self> {
        let mut doc = toml::Value::try_from(self).context("config to TOML")?;
        for item in items {
            let (key, value) = item.split_once('=').ok_or_else(|| {
                anyhow::Error::from(Mend::new(
                    [Knob::Setting(None)],
                    format!("a setting override is KEY=VALUE, got '{item}'"),
                ))
            })?;
            let value: toml::Value = toml::from_str::<toml::Table>(&format!("v = {value}"))
                .map(|mut t| t.remove("v").expect("parsed"))
                .or_else(|_| Ok::<_, anyhow::Error>(toml::Value::String(value.to_string())))?;
            let mut at = &mut doc;
            let parts: Vec<&str> = key.trim().split('.').collect();
            for (i, part) in parts.iter().enumerate() {
                let table = at.as_table_mut().ok_or_else(|| {
                    anyhow::anyhow!("setting {key}: '{}' is not a section", parts[..i].join("."))
                })?;
                if i + 1 == parts.len() {
                    if !table.contains_key(*part)
                        && (parts.len() != 2 || parts[0] != "clustering" || *part != "k")
                    {
                        return Err(Mend::new(
                            [Knob::Setting(None)],
                            format!("setting {key}: no such setting (see `funnel config`)"),
                        )
                        .into());
                    }
                    table.insert(part.to_string(), value.clone());
                    break;
                }
                at = table.get_mut(*part).ok_or_else(|| {
                    anyhow::Error::from(Mend::new(
                        [Knob::Setting(None)],
                        format!("setting {key}: no section '{part}' (see `funnel config`)"),
                    ))
                })?;
            }
        }
        let cfg: Config = doc
            .try_into()
            .map_err(|e| anyhow::anyhow!("settings: {e}"))?;
        Ok(cfg)
    }

    /// Check every value once, into the config the engine takes. The one place a
    /// configuration is validated: parsing and overriding only read it.
    pub fn check(self) -> Result<CheckedConfig, ConfigError> {
        CHECKS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        self.problem()?;
        Ok(CheckedConfig(self))
    }

    fn problem(&self) -> Result<(), ConfigError> {
        self.filter_problem()?;
        self.symbols_problem()
    }

    /// The filter's settings (Algorithm 1's N, p, Q, R, M and how often it steps).
    fn filter_problem(&self) -> Result<(), ConfigError> {
        if self.particles < 2 {
            return Err(ConfigError::new(
                "particles",
                format!("particles must be at least 2, got {}", self.particles),
            ));
        }
        if !(0.0..=1.0).contains(&self.switch_probability) {
            return Err(ConfigError::new(
                "switch_probability",
                format!(
                    "switch_probability must be in [0, 1], got {}",
                    self.switch_probability
                ),
            ));
        }
        if !(self.goal_jitter.is_finite() && self.goal_jitter >= 0.0) {
            return Err(ConfigError::new(
                "goal_jitter",
                format!("goal_jitter must be >= 0, got {}", self.goal_jitter),
            ));
        }
        if !(self.gain_jitter.is_finite() && self.gain_jitter >= 0.0) {
            return Err(ConfigError::new(
                "gain_jitter",
                format!("gain_jitter must be >= 0, got {}", self.gain_jitter),
            ));
        }
        for (i, r) in self.control_noise.iter().enumerate() {
            positive(&format!("control_noise[{i}]"), *r)?;
        }
        positive("control_noise_scale", self.control_noise_scale)?;
        positive("horizon_seconds", self.horizon_seconds)?;
        if self.checkpoint_every == 0 {
            return Err(ConfigError::new(
                "checkpoint_every",
                "checkpoint_every must be at least 1".into(),
            ));
        }
        if !(self.steps_per_time_constant.is_finite() && self.steps_per_time_constant >= 0.0) {
            return Err(ConfigError::new(
                "steps_per_time_constant",
                format!(
                    "steps_per_time_constant must be >= 0 (0: filter every sample), got {}",
                    self.steps_per_time_constant
                ),
            ));
        }
        Ok(())
    }

    /// The symbols stage's settings: peaks, clustering and segments.
    fn symbols_problem(&self) -> Result<(), ConfigError> {
        positive("peaks.smoothing_seconds", self.peaks.smoothing_seconds)?;
        if !(self.peaks.min_separation_seconds >= 0.0) {
            return Err(ConfigError::new(
                "peaks.min_separation_seconds",
                "peaks.min_separation_seconds must be >= 0".into(),
            ));
        }
        if !(0.0..=1.0).contains(&self.peaks.min_prominence) {
            return Err(ConfigError::new(
                "peaks.min_prominence",
                format!(
                    "peaks.min_prominence must be in [0, 1], got {}",
                    self.peaks.min_prominence
                ),
            ));
        }
        if !(self.peaks.dip_fraction > 0.0 && self.peaks.dip_fraction < 1.0) {
            return Err(ConfigError::new(
                "peaks.dip_fraction",
                format!(
                    "peaks.dip_fraction must be in (0, 1), got {}",
                    self.peaks.dip_fraction
                ),
            ));
        }
        if !(0.0..=1.0).contains(&self.clustering.repeat_slack) {
            return Err(ConfigError::new(
                "clustering.repeat_slack",
                format!(
                    "clustering.repeat_slack must be in [0, 1], got {}",
                    self.clustering.repeat_slack
                ),
            ));
        }
        if self.segments.segmenter != Segmenter::Filter
            && self.segments.method == SymbolMethod::Paper
        {
            return Err(ConfigError::new(
                "segments.segmenter",
                "segments.segmenter = changepoint or rests segments the log itself; it goes with segments.method = segments".into(),
            ));
        }
        if !(self.segments.candidate_fraction > 0.0 && self.segments.candidate_fraction < 1.0) {
            return Err(ConfigError::new(
                "segments.candidate_fraction",
                format!(
                    "segments.candidate_fraction must be in (0, 1), got {}",
                    self.segments.candidate_fraction
                ),
            ));
        }
        positive("segments.penalty_scale", self.segments.penalty_scale)?;
        if self.clustering.max_k < 1
            || self.clustering.k == Some(0)
            || self.clustering.restarts == 0
        {
            return Err(ConfigError::new(
                "clustering.max_k",
                "clustering.max_k, clustering.k and clustering.restarts must be at least 1".into(),
            ));
        }
        Ok(())
    }
}

/// A setting that must be a positive, finite number.
fn positive(name: &str, v: f64) -> Result<(), ConfigError> {
    if !(v.is_finite() && v > 0.0) {
        return Err(ConfigError::new(
            name,
            format!("{name} must be a positive number, got {v}"),
        ));
    }
    Ok(())
}

/// How many configs have been checked in this process: a test counts the checks per run.
pub fn checks_so_far() -> usize {
    CHECKS.load(std::sync::atomic::Ordering::Relaxed)
}

static CHECKS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// A setting outside its range, named as in the config file.
#[derive(Debug, Clone, thiserror::Error)]
#[error("invalid configuration: {message}")]
pub struct ConfigError {
    /// The setting, by its dotted key as in the config file (`particles`,
    /// `peaks.dip_fraction`; the first of several named together).
    pub key: String,
    pub message: String,
}

impl ConfigError {
    fn new(key: &str, message: String) -> Self {
        ConfigError {
            key: key.to_string(),
            message,
        }
    }
}

/// A [`Config`] whose values have been checked: what the engine's stages take.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(transparent)]
pub struct CheckedConfig(Config);

impl CheckedConfig {
    pub fn config(&self) -> &Config {
        &self.0
    }
    pub fn into_inner(self) -> Config {
        self.0
    }
}

impl std::ops::Deref for CheckedConfig {
    type Target = Config;
    fn deref(&self) -> &Config {
        &self.0
    }
}

impl Default for CheckedConfig {
    /// The defaults, which a test checks are valid.
    fn default() -> Self {
        CheckedConfig(Config::default())
    }
}

/// Scales the filter needs that Funnel reads off the log rather than assuming.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DerivedScales {
    /// R: control noise standard deviation per joint.
    pub control_noise: Vec<f64>,
    pub control_noise_derived: bool,
    /// Q_θ per joint.
    pub goal_jitter: Vec<f64>,
    /// Typical controller gain (1/s) and the log-uniform range initial gains come from.
    pub gain_scale: f64,
    pub gain_range: (f64, f64),
    pub gain_jitter: f64,
    /// M in samples.
    pub horizon: usize,
    pub sample_interval: f64,
    /// The filter steps on block means of this many consecutive samples (1: on every
    /// sample); `horizon` and `sample_interval` are then the thinned stream's.
    #[serde(default = "one")]
    pub filter_every: usize,
}

fn one() -> usize {
    1
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

impl DerivedScales {
    pub fn derive(demo: &Demo, cfg: &Config) -> Result<Self> {
        let (n, d) = (demo.len(), demo.dof());
        if n < 4 {
            bail!("the demonstration has {n} joint samples; at least 4 are needed");
        }
        if !cfg.control_noise.is_empty() && cfg.control_noise.len() != d {
            bail!(
                "control_noise lists {} values but {d} joints are modelled ({})",
                cfg.control_noise.len(),
                demo.joint_names.join(", ")
            );
        }
        let dt = demo.sample_interval();
        let horizon = ((cfg.horizon_seconds / dt).round() as usize).max(1);

        // Velocity noise: second differences cancel a smooth controller's signal and leave
        // sqrt(6) sigma of white noise; the median absolute deviation ignores switches.
        let mut scale_max = 0.0f64;
        let mut noise = Vec::with_capacity(d);
        for j in 0..d {
            let mut dd: Vec<f64> = (1..n - 1)
                .map(|t| {
                    (demo.velocity(t + 1)[j] - 2.0 * demo.velocity(t)[j] + demo.velocity(t - 1)[j])
                        .abs()
                })
                .collect();
            let sigma = median(&mut dd) / 0.6745 / 6f64.sqrt();
            let mut speeds: Vec<f64> = (0..n).map(|t| demo.velocity(t)[j].abs()).collect();
            scale_max = scale_max.max(median(&mut speeds));
            noise.push(sigma);
        }
        // A joint that never moves and has no noise would make the likelihood singular.
        let floor = (scale_max * 1e-3).max(1e-9);
        let (control_noise, derived) = if cfg.control_noise.is_empty() {
            (
                noise
                    .iter()
                    .map(|s| s.max(floor) * cfg.control_noise_scale)
                    .collect(),
                true,
            )
        } else {
            (cfg.control_noise.clone(), false)
        };

        let goal_jitter = (0..d)
            .map(|j| {
                let (lo, hi) = (0..n).fold((f64::MAX, f64::MIN), |(lo, hi), t| {
                    let x = demo.position(t)[j];
                    (lo.min(x), hi.max(x))
                });
                ((hi - lo) * cfg.goal_jitter).max(1e-9)
            })
            .collect();

        // Gain scale: speed over the distance still to travel within the horizon.
        let mut ratios: Vec<f64> = (0..n.saturating_sub(horizon))
            .filter_map(|t| {
                let v: f64 = demo.velocity(t).iter().map(|x| x * x).sum::<f64>().sqrt();
                let a = demo.position(t);
                let b = demo.position(t + horizon);
                let dist: f64 = a
                    .iter()
                    .zip(b)
                    .map(|(x, y)| (x - y).powi(2))
                    .sum::<f64>()
                    .sqrt();
                (dist > 1e-9).then(|| v / dist)
            })
            .collect();
        let mut gain_scale = median(&mut ratios);
        if !(gain_scale.is_finite() && gain_scale > 0.0) {
            gain_scale = 1.0 / (horizon as f64 * dt);
        }
        Ok(DerivedScales {
            control_noise,
            control_noise_derived: derived,
            goal_jitter,
            gain_scale,
            gain_range: (gain_scale / 4.0, gain_scale * 4.0),
            gain_jitter: gain_scale * cfg.gain_jitter,
            horizon,
            sample_interval: dt,
            filter_every: 1,
        })
    }

    /// How many consecutive samples the filter may take as one, by the setting
    /// `steps_per_time_constant`: these are the recording's own scales (`filter_every`
    /// 1), and the log must keep at least 4 thinned samples.
    pub fn thinning(&self, cfg: &Config, samples: usize) -> usize {
        if cfg.steps_per_time_constant <= 0.0 || self.filter_every != 1 {
            return 1;
        }
        let fastest = 1.0 / self.gain_range.1;
        // A thinned step must also resolve the switch rule's own windows (four steps to
        // the shorter of the dips' separation and the smoothing): a short, slow log's
        // derived gains alone would allow steps of seconds.
        let windows = cfg
            .peaks
            .min_separation_seconds
            .min(cfg.peaks.smoothing_seconds);
        let step = (fastest / cfg.steps_per_time_constant).min(windows / 4.0);
        let every = (step / self.sample_interval).floor();
        if !every.is_finite() || every < 2.0 {
            return 1;
        }
        (every as usize).min(samples / 4).max(1)
    }
}
