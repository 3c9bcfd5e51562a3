//! What the workbench draws over a run, made by the engine: the camera overlays at a
//! snapshot (the frame in view, its saliency from the prior's own source, the heaviest
//! particles' goals and the grounded goal projected into the image) and the
//! linear-Gaussian baseline's segments for the timeline. The workbench's worker asks for
//! them; it loads no network and fits nothing itself.

use crate::log::{Demo, Frame};
use crate::pipeline::stepper::Snapshot;
use crate::pipeline::PriorSpec;
use std::path::Path;
use std::sync::Arc;

/// A goal through forward kinematics and the camera, in image pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProjectedGoal {
    pub u: f32,
    pub v: f32,
    pub weight: f32,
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
    /// The camera in view (as the recording names it), which of how many.
    pub camera: String,
    pub camera_index: usize,
    pub cameras: usize,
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
    /// Which camera is in view: 0 the one modelled, then the recording's others.
    shown: usize,
}

impl Overlays {
    /// Overlays for a run with this prior; a saliency source that cannot be read shows
    /// no saliency, and says why.
    /// With `grounding`, its networks read each frame's goals.
    pub fn new(
        demo: Arc<Demo>,
        prior: &PriorSpec,
        grounding: Option<crate::grounding::Grounding>,
    ) -> (Self, Vec<String>) {
        let mut problems = Vec::new();
        let saliency = saliency_source(&demo, prior).unwrap_or_else(|e| {
            problems.push(format!("saliency: {e:#}"));
            SaliencySource::None
        });
        let o = Overlays {
            demo,
            saliency,
            grounding,
            saliency_cache: None,
            grounding_cache: None,
            shown: 0,
        };
        (o, problems)
    }

    /// [`Overlays::new`] with the grounding networks in `grounding_dir` (from `funnel
    /// ground`); networks that cannot be loaded read nothing, and say why.
    pub fn loading(
        demo: Arc<Demo>,
        prior: &PriorSpec,
        grounding_dir: Option<&Path>,
    ) -> (Self, Vec<String>) {
        let mut problems = Vec::new();
        let grounding = grounding_dir.and_then(|dir| {
            crate::grounding::load_grounding(dir, None)
                .map_err(|e| problems.push(format!("grounding: {e:#}")))
                .ok()
        });
        let (overlays, more) = Overlays::new(demo, prior, grounding);
        problems.extend(more);
        (overlays, problems)
    }

    /// Draw on a longer recording of the same log (one being followed).
    pub fn set_demo(&mut self, demo: Arc<Demo>) {
        self.demo = demo;
        self.saliency_cache = None;
        self.grounding_cache = None;
    }

    /// Show camera `i` (0: the one modelled; past the last, back to it).
    pub fn show_camera(&mut self, i: usize) {
        self.shown = if i <= self.demo.other_cameras.len() {
            i
        } else {
            0
        };
    }

    pub fn of(&mut self, snap: &Snapshot) -> Overlay {
        let demo = self.demo.clone();
        let sample = snap.t.saturating_sub(1).min(demo.len().saturating_sub(1));
        let time = demo.times.get(sample).copied().unwrap_or(0.0);
        let cameras = 1 + demo.other_cameras.len();
        if self.shown > 0 {
            // Another camera: its frame alone (the camera model, saliency and grounding
            // are the first camera's).
            let store = &demo.other_cameras[self.shown - 1];
            return Overlay {
                frame: store.at(time).and_then(|f| f.ok()),
                saliency_side: crate::attribution::INPUT_SIZE,
                camera: store.camera().to_string(),
                camera_index: self.shown,
                cameras,
                ..Default::default()
            };
        }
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
            camera: demo.images.camera().to_string(),
            camera_index: 0,
            cameras,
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

/// The linear-Gaussian baseline (velocity form, K by BIC up to 20) fitted to `demo`: its
/// name for the timeline ("LGS K=4") and its segments, (start sample, label).
pub fn baseline_timeline(demo: &Demo) -> anyhow::Result<(String, Vec<(usize, usize)>)> {
    let f = crate::baselines::lgs::fit(demo, crate::baselines::lgs::Form::Velocity, 20)?;
    Ok((
        format!("LGS K={}", f.k),
        crate::baselines::timeline::segments_of(&f.labels, f.first),
    ))
}
