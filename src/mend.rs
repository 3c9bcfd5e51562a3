//! What a user changes to mend an error, carried with the error as data: a setting of
//! the run, a load option, a simulator option, the prior or the grounding method. The
//! library's messages name them in its own terms (`load option `chain``, `particles`);
//! a frontend finds the [`Mend`] in an error's chain and names them in its own (the CLI's
//! flags), with a `match`, never by reading the message.

/// The options a log is loaded with, as `log::LoadOptions` names them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LoadOption {
    Chain,
    Urdf,
    /// A bundled robot by name (`robot`).
    Robot,
    Joints,
    Episode,
    Units,
    CameraPose,
    /// A camera's calibration file (`camera_info`).
    CameraInfo,
    Topics,
    /// The joints' topic (`topics`, role `joints`).
    JointTopics,
    /// The stretch of the log to explain (`from`, `to`).
    Window,
}

/// One thing a user can change.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Knob {
    /// A setting of the run's configuration, by its dotted key (`particles`,
    /// `peaks.dip_fraction`); `None`: settings in general (a malformed override).
    Setting(Option<String>),
    Load(LoadOption),
    /// A simulator option, by its field name (`rate_hz`, `goals`).
    Sim(&'static str),
    /// The choice of prior.
    Prior,
    /// The grounding method.
    GroundingMethod,
}

/// An error with what mends it.
#[derive(Debug, thiserror::Error)]
#[error("{message}")]
pub struct Mend {
    pub knobs: Vec<Knob>,
    pub message: String,
}

impl Mend {
    pub fn new(knobs: impl IntoIterator<Item = Knob>, message: impl Into<String>) -> Self {
        Mend {
            knobs: knobs.into_iter().collect(),
            message: message.into(),
        }
    }

    /// Mended by load options.
    pub fn load(options: &[LoadOption], message: impl Into<String>) -> Self {
        Mend::new(options.iter().map(|o| Knob::Load(*o)), message)
    }

    /// Mended by a simulator option.
    pub fn sim(option: &'static str, message: impl Into<String>) -> Self {
        Mend::new([Knob::Sim(option)], message)
    }
}

/// Every knob the errors in `e`'s chain name, first cause last, without repeats.
pub fn knobs_of(e: &anyhow::Error) -> Vec<Knob> {
    let mut knobs: Vec<Knob> = Vec::new();
    for cause in e.chain() {
        if let Some(m) = cause.downcast_ref::<Mend>() {
            for k in &m.knobs {
                if !knobs.contains(k) {
                    knobs.push(k.clone());
                }
            }
        }
    }
    knobs
}
