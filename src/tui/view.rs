//! What the workbench adds to the engine's snapshots: the step history kept whole from
//! the rows each snapshot brings, and the camera overlays (the frame in view, its
//! saliency from the prior's own source, the heaviest particles' goals and the grounded
//! goal projected into the image). Overlays are computed on the worker's thread.

use crate::log::{Demo, Frame};
use crate::pipeline::stepper::{History, Snapshot};
use crate::pipeline::PriorSpec;
use std::sync::Arc;

/// A goal through forward kinematics and the camera, in image pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProjectedGoal {
    pub u: f32,
    pub v: f32,
    pub weight: f32,
}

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

/// The camera overlays at one snapshot.
#[derive(Debug, Clone, Default)]
pub struct Overlay {
    pub frame: Option<Arc<Frame>>,
    /// Row-major, `saliency_side` a side.
    pub saliency: Option<Arc<Vec<f32>>>,
    pub saliency_side: usize,
    pub projected: Vec<ProjectedGoal>,
    /// With grounding networks loaded: the goal the symbol in force reads off this frame.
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
        }
    }

    pub fn dof(&self) -> usize {
        self.run.joints.len()
    }
}

/// Where the saliency shown comes from: the same source as the prior's.
enum SaliencySource {
    None,
    /// Maps read from a file or the log's own channel: (stamp, map), in time order.
    Maps(Vec<(u64, Arc<Vec<f32>>)>, usize),
    /// The prior's model, making each frame's map as the prior does.
    Model(
        Box<crate::attribution::Model>,
        crate::attribution::SaliencyParams,
    ),
}

/// Computes overlays for one run's snapshots, caching per frame.
pub struct Overlays {
    demo: Arc<Demo>,
    saliency: SaliencySource,
    grounding: Option<crate::grounding::Grounding>,
    saliency_cache: Option<(usize, Arc<Vec<f32>>)>,
    /// Every symbol's reading of the frame in view: a reading runs the network over the
    /// whole image and solves IK per symbol, and the frame changes far less often than
    /// snapshots are taken.
    grounding_cache: Option<(usize, Arc<Vec<crate::grounding::GoalReading>>)>,
}

impl Overlays {
    /// Overlays for a run with this prior; a saliency source that cannot be read shows
    /// no saliency, and says why.
    pub fn new(
        demo: Arc<Demo>,
        prior: &PriorSpec,
        grounding: Option<crate::grounding::Grounding>,
    ) -> (Self, Option<String>) {
        let (saliency, problem) = match saliency_source(&demo, prior) {
            Ok(s) => (s, None),
            Err(e) => (SaliencySource::None, Some(format!("saliency: {e:#}"))),
        };
        let o = Overlays {
            demo,
            saliency,
            grounding,
            saliency_cache: None,
            grounding_cache: None,
        };
        (o, problem)
    }

    /// Draw on a longer recording of the same log (one being followed).
    pub fn set_demo(&mut self, demo: Arc<Demo>) {
        self.demo = demo;
        self.saliency_cache = None;
        self.grounding_cache = None;
    }

    pub fn of(&mut self, snap: &Snapshot) -> Overlay {
        let demo = self.demo.clone();
        let sample = snap.t.saturating_sub(1).min(demo.len().saturating_sub(1));
        let time = demo.times.get(sample).copied().unwrap_or(0.0);
        let index = demo.images.index_at(time);
        let frame = index.and_then(|i| demo.images.frame(i).ok());
        let (saliency, saliency_side) = match (index, &frame) {
            (Some(i), Some(f)) => self.saliency(i, f),
            _ => (None, crate::attribution::INPUT_SIZE),
        };
        let projected = match demo.camera.as_ref() {
            Some(cam) => snap
                .heaviest
                .iter()
                .filter_map(|g| {
                    let (u, v) = cam
                        .project(&demo.robot.chain.tool_position(&g.goal))
                        .pixel()?;
                    Some(ProjectedGoal {
                        u: u as f32,
                        v: v as f32,
                        weight: g.weight as f32,
                    })
                })
                .collect(),
            None => Vec::new(),
        };
        let grounded = self.grounded(snap, sample, index, frame.as_ref());
        Overlay {
            frame,
            saliency,
            saliency_side,
            projected,
            grounded,
        }
    }

    fn saliency(&mut self, index: usize, frame: &Frame) -> (Option<Arc<Vec<f32>>>, usize) {
        let side = crate::attribution::INPUT_SIZE;
        match &self.saliency {
            SaliencySource::None => (None, side),
            SaliencySource::Maps(maps, side) => {
                // The latest map at or before the frame.
                let at = maps.partition_point(|m| m.0 <= frame.stamp_ns);
                (at.checked_sub(1).map(|k| maps[k].1.clone()), *side)
            }
            SaliencySource::Model(model, params) => {
                if let Some((i, map)) = &self.saliency_cache {
                    if *i == index {
                        return (Some(map.clone()), side);
                    }
                }
                let map = model
                    .frame_saliency(&self.demo, frame, params)
                    .ok()
                    .map(Arc::new);
                if let Some(m) = &map {
                    self.saliency_cache = Some((index, m.clone()));
                }
                (map, side)
            }
        }
    }

    fn grounded(
        &mut self,
        snap: &Snapshot,
        sample: usize,
        index: Option<usize>,
        frame: Option<&Arc<Frame>>,
    ) -> Option<(usize, ProjectedGoal)> {
        let (i, f, grounding) = (index?, frame?, self.grounding.as_ref()?);
        let cam = self.demo.camera.as_ref()?;
        let so_far = snap.so_far.as_ref()?;
        let symbol = *so_far.symbols.trace.get(so_far.position_at(sample)?)?;
        let readings = match &self.grounding_cache {
            Some((at, r)) if *at == i => r.clone(),
            _ => {
                let r = Arc::new(grounding.readings(&self.demo.robot, cam, &f.rgb).ok()?);
                self.grounding_cache = Some((i, r.clone()));
                r
            }
        };
        let reading = readings.get(symbol)?;
        // A symbol whose object this frame hides (the arm over it) has no goal to show.
        if reading.not_found.is_some() {
            return None;
        }
        let (u, v) = cam
            .project(&self.demo.robot.chain.tool_position(&reading.goal))
            .pixel()?;
        Some((
            symbol,
            ProjectedGoal {
                u: u as f32,
                v: v as f32,
                weight: 1.0,
            },
        ))
    }
}

/// The saliency the prior weighs goals by: from its file, the log's channel, or its
/// model, as [`crate::pipeline::make_prior_for`] chooses.
fn saliency_source(demo: &Demo, prior: &PriorSpec) -> anyhow::Result<SaliencySource> {
    let PriorSpec::Attribution { model, maps, .. } = prior else {
        return Ok(SaliencySource::None);
    };
    if let Some((path, saliency_topic)) = prior.saliency_file(demo) {
        let maps = crate::attribution::read_saliency(&path, saliency_topic)?;
        let side = maps.width;
        let maps = maps
            .maps
            .into_iter()
            .map(|(s, m)| (s, Arc::new(m)))
            .collect();
        return Ok(SaliencySource::Maps(maps, side));
    }
    let path = model
        .clone()
        .unwrap_or_else(crate::attribution::bundled_model_path);
    Ok(SaliencySource::Model(
        Box::new(crate::attribution::Model::load(&path)?),
        *maps,
    ))
}
