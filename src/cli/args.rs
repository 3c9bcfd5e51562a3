use super::progress::Progress;
use crate::log::{self, LoadOptions, TopicOverrides};
use crate::robot::ChainSpec;
use anyhow::Result;
use clap::Args;
use std::path::PathBuf;

/// The method settings shared by `run`, `eval` and `sweep`.
#[derive(Args, Default)]
pub(crate) struct SettingsArgs {
    /// Number of particles (overrides the config).
    #[arg(long)]
    pub(crate) particles: Option<usize>,
    /// Where switches come from: filter (N_eff dips of the particle filter, checked
    /// against the controller model), changepoint (PELT on the controller model alone) or
    /// rests (zero-velocity crossings: moves between rests, a classic baseline).
    #[arg(long, value_name = "NAME",
          value_parser = clap::builder::TypedValueParser::try_map(
              clap::builder::PossibleValuesParser::new(crate::inference::Segmenter::NAMES),
              |s| s.parse::<crate::inference::Segmenter>()))]
    pub(crate) segmenter: Option<crate::inference::Segmenter>,
    /// TOML config; flags override it.
    #[arg(long)]
    pub(crate) config: Option<PathBuf>,
    /// Override one config setting, KEY=VALUE with dotted keys for sections
    /// (e.g. --set switch_probability=0.1 --set peaks.dip_fraction=0.3); repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub(crate) set: Vec<String>,
    /// Boundary tolerance in samples when scoring against ground truth.
    #[arg(long, default_value_t = 5)]
    pub(crate) tolerance: usize,
    /// Refuse a run whose estimated memory exceeds SIZE (e.g. 512M, 4G); default: the
    /// memory this machine has available.
    #[arg(long, value_name = "SIZE", value_parser = crate::pipeline::memory::parse_bytes)]
    pub(crate) memory_limit: Option<u64>,
}

/// Where the attribution prior's saliency comes from.
#[derive(Args, Default)]
pub(crate) struct SaliencySourceArgs {
    /// Attribution prior: saliency maps from this MCAP file (a sidecar from `funnel
    /// saliency`, or any log with a 32FC1 saliency channel).
    #[arg(long)]
    pub(crate) saliency: Option<PathBuf>,
    /// The saliency channel's topic.
    #[arg(long, default_value = "/funnel/saliency")]
    pub(crate) saliency_topic: String,
    /// Attribution prior: make saliency with this model (default: the bundled one).
    #[arg(long)]
    pub(crate) model: Option<PathBuf>,
    /// Keep the model's saliency maps here between runs, by log and model hash
    /// (default: $FUNNEL_CACHE, else $XDG_CACHE_HOME/funnel, else ~/.cache/funnel).
    #[arg(long, value_name = "DIR")]
    pub(crate) saliency_cache: Option<PathBuf>,
    /// Make the saliency maps afresh and keep none.
    #[arg(long, conflicts_with = "saliency_cache")]
    pub(crate) no_saliency_cache: bool,
    /// Attribution prior: how the model's maps are made: robust (integrated gradients
    /// from a median-filtered image, the arm's own pixels left out) or paper (gradient times
    /// input over the whole image).
    #[arg(long, value_enum, default_value_t = SaliencyMethodArg::Robust)]
    pub(crate) saliency_method: SaliencyMethodArg,
}

/// How saliency maps are made, as a flag.
#[derive(clap::ValueEnum, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) enum SaliencyMethodArg {
    #[default]
    Robust,
    Paper,
}

impl SaliencyMethodArg {
    pub(crate) fn params(self) -> crate::attribution::SaliencyParams {
        match self {
            SaliencyMethodArg::Robust => Default::default(),
            SaliencyMethodArg::Paper => crate::attribution::SaliencyParams::paper(),
        }
    }
}

impl SaliencySourceArgs {
    /// The saliency cache these flags ask for.
    pub(crate) fn cache(&self) -> Option<crate::attribution::cache::SaliencyCache> {
        if self.no_saliency_cache {
            return None;
        }
        let env = |k: &str| {
            std::env::var_os(k)
                .filter(|v| !v.is_empty())
                .map(PathBuf::from)
        };
        self.saliency_cache
            .clone()
            .or_else(|| env("FUNNEL_CACHE"))
            .or_else(|| env("XDG_CACHE_HOME").map(|d| d.join("funnel")))
            .or_else(|| env("HOME").map(|d| d.join(".cache/funnel")))
            .map(crate::attribution::cache::SaliencyCache::new)
    }
}

impl SaliencySourceArgs {
    pub(crate) fn prior(&self, name: &str) -> Result<crate::pipeline::PriorSpec> {
        Ok(self.with_source(crate::pipeline::PriorSpec::parse(name)?))
    }

    /// `base` with this source of saliency, for the attribution prior.
    pub(crate) fn with_source(
        &self,
        base: crate::pipeline::PriorSpec,
    ) -> crate::pipeline::PriorSpec {
        use crate::pipeline::PriorSpec;
        match base {
            PriorSpec::Attribution { .. } => PriorSpec::Attribution {
                saliency: self.saliency.clone(),
                saliency_topic: self.saliency_topic.clone(),
                model: self.model.clone(),
                maps: self.saliency_method.params(),
            },
            PriorSpec::Baseline => PriorSpec::Baseline,
        }
    }
}

#[derive(Args, Default)]
pub(crate) struct MethodArgs {
    /// Goal prior for switching particles: baseline (the next M demonstration states) or
    /// attribution (the same draws weighed by the end-to-end network's saliency).
    #[arg(long, default_value = "baseline",
          value_parser = clap::builder::TypedValueParser::try_map(
              clap::builder::PossibleValuesParser::new(crate::pipeline::PriorSpec::NAMES),
              |s| crate::pipeline::PriorSpec::parse(&s).map_err(|e| e.to_string())))]
    pub(crate) prior: crate::pipeline::PriorSpec,
    #[command(flatten)]
    pub(crate) source: SaliencySourceArgs,
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
    #[command(flatten)]
    pub(crate) settings: SettingsArgs,
}

impl MethodArgs {
    pub(crate) fn prior(&self) -> Result<crate::pipeline::PriorSpec> {
        let spec = self.source.with_source(self.prior.clone());
        if spec == crate::pipeline::PriorSpec::Baseline
            && (self.source.saliency.is_some() || self.source.model.is_some())
        {
            anyhow::bail!("--saliency and --model are for --prior attribution");
        }
        Ok(spec)
    }
}

impl SettingsArgs {
    pub(crate) fn config(&self) -> Result<crate::inference::Config> {
        let mut cfg = match &self.config {
            Some(p) => crate::inference::Config::from_toml_file(p)?,
            None => crate::inference::Config::default(),
        };
        cfg = cfg.with_overrides(&self.set)?;
        if let Some(n) = self.particles {
            cfg.particles = n;
        }
        if let Some(s) = self.segmenter {
            cfg.segments.segmenter = s;
        }
        Ok(cfg)
    }
}

impl MethodArgs {
    /// The run's settings, checked: the one check of a run's configuration.
    pub(crate) fn inputs(&self) -> Result<crate::pipeline::RunInputs> {
        Ok(crate::pipeline::RunInputs::new(
            self.prior()?,
            self.settings.config()?,
            self.seed,
            self.settings.tolerance,
        )?
        .with_memory_limit(self.settings.memory_limit)
        .with_saliency_cache(self.source.cache()))
    }
}

/// Where sessions are stored.
#[derive(Args, Clone, Default)]
pub(crate) struct StoreArgs {
    /// Session store folder (default: $FUNNEL_SESSIONS, else ./sessions).
    #[arg(long, value_name = "DIR")]
    pub(crate) sessions: Option<PathBuf>,
}

impl StoreArgs {
    pub(crate) fn store(&self) -> crate::session::Store {
        let root = self
            .sessions
            .clone()
            .or_else(|| {
                std::env::var_os("FUNNEL_SESSIONS")
                    .filter(|v| !v.is_empty())
                    .map(PathBuf::from)
            })
            .unwrap_or_else(|| PathBuf::from(crate::session::DEFAULT_STORE));
        crate::session::Store::new(root)
    }
}

/// Which stored runs: filters shared by `sessions list` and `compare`.
#[derive(Args, Clone, Default)]
pub(crate) struct RunFilterArgs {
    /// Runs of logs whose path contains TEXT, or whose content hash starts with it.
    #[arg(long, value_name = "TEXT")]
    pub(crate) log: Option<String>,
    #[arg(long)]
    pub(crate) prior: Option<String>,
    /// Runs with this many particles.
    #[arg(long = "particles", short = 'N', value_name = "N")]
    pub(crate) particles: Option<usize>,
    #[arg(long)]
    pub(crate) seed: Option<u64>,
    /// Runs carrying this tag (`funnel eval` tags its runs suite:NAME).
    #[arg(long)]
    pub(crate) tag: Option<String>,
}

impl RunFilterArgs {
    pub(crate) fn filter(&self) -> crate::session::Filter {
        crate::session::Filter {
            log: self.log.clone(),
            prior: self.prior.clone(),
            particles: self.particles,
            seed: self.seed,
            tag: self.tag.clone(),
        }
    }
}

#[derive(Args, Clone, Default)]
pub(crate) struct LoadArgs {
    /// URDF file (default: the log's robot_description topic, else the bundled robot
    /// whose arm the joint messages name: PR2 arm, UR5, Franka Panda, Unitree Z1).
    #[arg(long, conflicts_with = "robot")]
    pub(crate) urdf: Option<PathBuf>,
    /// A bundled robot's model by name, for a recording that names no description (a
    /// UR RTDE CSV file names none).
    #[arg(long, value_name = "NAME",
          value_parser = clap::builder::PossibleValuesParser::new(crate::robot::select::BUNDLED_SHORT))]
    pub(crate) robot: Option<String>,
    /// Serial chain to model, BASE:TIP (default: the chain with the most arm joints the
    /// messages name, to its tool link; base_link:r_gripper_tool_frame on a PR2).
    #[arg(long)]
    pub(crate) chain: Option<ChainSpec>,
    /// Use TOPIC for ROLE (joints, image, camera_info, tf_static, robot_description,
    /// ground_truth, scene); repeatable. Joints may come from several topics:
    /// joints=/arm/joint_states,/gripper/joint_states (samples are stamped by the first).
    #[arg(long = "topic", value_name = "ROLE=TOPIC")]
    pub(crate) topics: Vec<String>,
    /// For a robot with no description: model these joints (comma-separated; default:
    /// every joint that moves).
    #[arg(long, value_name = "NAMES", value_delimiter = ',')]
    pub(crate) joints: Vec<String>,
    /// A LeRobot dataset's episode (default: its first).
    #[arg(long, value_name = "N")]
    pub(crate) episode: Option<usize>,
    /// A LeRobot dataset's position units, radians, degrees or normalised (LeRobot's
    /// -100..100 range; default: read off the values where they tell).
    #[arg(long, value_name = "UNITS")]
    pub(crate) units: Option<crate::log::AngleUnits>,
    /// Camera optical-frame pose in the chain's base frame, x,y,z,qx,qy,qz,qw
    /// (default: from /tf_static).
    #[arg(long, value_name = "POSE")]
    pub(crate) camera_pose: Option<String>,
    /// The camera's calibration as a ROS camera_info YAML (what cameracalibrator saves),
    /// for a LeRobot dataset's video, which keeps none; goes with --camera-pose.
    #[arg(long, value_name = "FILE.yaml", requires = "camera_pose")]
    pub(crate) camera_info: Option<PathBuf>,
    /// Ground truth from this JSON file (default: LOG.truth.json beside the log, when the
    /// log has no ground-truth channel).
    #[arg(long, value_name = "FILE")]
    pub(crate) truth: Option<PathBuf>,
    /// Explain the log from this many seconds after its first joint sample (default: its
    /// start; for a Funnel execution, where its look move ended).
    #[arg(long, value_name = "SECONDS")]
    pub(crate) from: Option<f64>,
    /// Explain the log up to this many seconds after its first joint sample (default: its end).
    #[arg(long, value_name = "SECONDS")]
    pub(crate) to: Option<f64>,
}

impl LoadArgs {
    pub(crate) fn options(&self) -> Result<LoadOptions> {
        Ok(LoadOptions {
            progress: Progress::reading(),
            urdf: self.urdf.clone(),
            robot: self.robot.clone(),
            chain: self.chain.clone(),
            topics: TopicOverrides::parse(&self.topics)?,
            joints: (!self.joints.is_empty()).then(|| self.joints.clone()),
            episode: self.episode,
            units: self.units,
            camera_pose: self
                .camera_pose
                .as_deref()
                .map(log::parse_pose)
                .transpose()?,
            camera_info: self.camera_info.clone(),
            truth: self.truth.clone(),
            from_s: self.from,
            to_s: self.to,
            ..Default::default()
        })
    }
}

/// The demo the repository ships.
pub(crate) fn bundled_demo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/inspection.mcap")
}

/// A grounding method, as `--method` names it.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum GroundingMethod {
    Keypoint,
    Paper,
}

impl From<GroundingMethod> for crate::grounding::Method {
    fn from(m: GroundingMethod) -> Self {
        match m {
            GroundingMethod::Keypoint => crate::grounding::Method::Keypoint,
            GroundingMethod::Paper => crate::grounding::Method::Paper,
        }
    }
}
