//! What the workbench adds to the engine's snapshots: the step history kept whole from
//! the rows each snapshot brings, beside the overlays the engine made for it
//! ([`crate::pipeline::overlay`], on the worker's thread).

use crate::log::Frame;
pub use crate::pipeline::overlay::{Overlay, Overlays, ProjectedGoal};
use crate::pipeline::stepper::{History, Snapshot};
use std::sync::Arc;

/// What the camera pane draws (in half blocks, or as an image through a terminal
/// graphics protocol).
pub struct CameraView<'a> {
    pub frame: &'a Frame,
    pub saliency: Option<&'a [f32]>,
    pub side: usize,
    pub projected: &'a [ProjectedGoal],
    /// In A/B mode, run B's heaviest goals, beside A's in `projected`.
    pub other_projected: &'a [ProjectedGoal],
    pub grounded: Option<(usize, ProjectedGoal)>,
}

/// A run as the workbench shows it: the latest snapshot, the whole history, overlays.
#[derive(Debug, Clone)]
pub struct ShownRun {
    pub run: Snapshot,
    pub n_eff: Vec<f64>,
    pub map_goal: Vec<f64>,
    pub map_gain: Vec<f64>,
    pub frame: Option<Arc<Frame>>,
    pub saliency: Option<Arc<Vec<f32>>>,
    pub saliency_side: usize,
    pub projected: Vec<ProjectedGoal>,
    pub grounded: Option<(usize, ProjectedGoal)>,
    /// The camera in view, which of how many.
    pub camera: String,
    pub camera_index: usize,
    pub cameras: usize,
}

impl std::ops::Deref for ShownRun {
    type Target = Snapshot;
    fn deref(&self) -> &Snapshot {
        &self.run
    }
}

impl ShownRun {
    /// Take in a snapshot and its overlay, keeping the history from before.
    pub fn update(previous: Option<ShownRun>, run: Snapshot, overlay: Overlay) -> ShownRun {
        let mut history = previous.map_or_else(History::default, |p| History {
            n_eff: p.n_eff,
            map_goal: p.map_goal,
            map_gain: p.map_gain,
        });
        history.apply(&run.rows, run.joints.len());
        ShownRun {
            run,
            n_eff: history.n_eff,
            map_goal: history.map_goal,
            map_gain: history.map_gain,
            frame: overlay.frame,
            saliency: overlay.saliency,
            saliency_side: overlay.saliency_side,
            projected: overlay.projected,
            grounded: overlay.grounded,
            camera: overlay.camera,
            camera_index: overlay.camera_index,
            cameras: overlay.cameras,
        }
    }

    pub fn dof(&self) -> usize {
        self.run.joints.len()
    }
}
