//! The end-to-end visuomotor network of the paper's attribution prior, g(I, θ) → u, and
//! its saliency: where in the image the network looks when it chooses the arm's
//! velocity. Trained on the CPU with candle. The prior itself (Algorithm 2) lives with
//! the other priors in `inference` and reads only saliency values, never the network.

pub mod cache;
pub(crate) mod net;
mod saliency;

pub use net::{train, Model, ModelMeta, TrainConfig, TrainReport, INPUT_SIZE};
pub use saliency::{
    read_saliency, read_saliency_each, write_saliency, SaliencyMaps, SaliencyMethod,
    SaliencyParams, SaliencyWriter, SALIENCY_TOPIC,
};

use crate::log::{Demo, Frame};
use crate::mend::{Knob, LoadOption, Mend};

/// One training example: the network's input image, the joint state and the velocity.
pub type Pair = (Vec<f32>, Vec<f32>, Vec<f32>);

/// Image/velocity pairs from several logs, which must model the same joints, with each
/// log's path and content hash for the model's metadata.
pub struct TrainingSet {
    pub pairs: Vec<Pair>,
    pub joints: Vec<String>,
    pub logs: Vec<(String, String)>,
    /// The images have the arm painted out.
    pub arm_erased: bool,
}

impl TrainingSet {
    /// Read `logs` (each once, hashing it in the same pass); `each(path, pairs)` is told
    /// how many pairs each gave.
    /// With `erase_arm`, each image shows the scene with the arm painted out (see
    /// [`erase_arm`]).
    pub fn collect(
        logs: &[std::path::PathBuf],
        opts: &crate::log::LoadOptions,
        erase_arm: bool,
        mut each: impl FnMut(&std::path::Path, usize),
    ) -> anyhow::Result<Self> {
        let mut set = TrainingSet {
            pairs: Vec::new(),
            joints: Vec::new(),
            logs: Vec::new(),
            arm_erased: erase_arm,
        };
        for path in logs {
            let read = crate::log::load_hashed(path, opts)?;
            let demo = &read.demo;
            if demo.images.is_empty() {
                anyhow::bail!("{}: no camera images to train on", path.display());
            }
            if set.logs.is_empty() {
                set.joints = demo.joint_names.clone();
            } else if set.joints != demo.joint_names {
                anyhow::bail!(
                    "{}: models joints {:?}, the first log {:?}",
                    path.display(),
                    demo.joint_names,
                    set.joints
                );
            }
            let p = training_pairs(demo, erase_arm)?;
            each(path, p.len());
            set.pairs.extend(p);
            set.logs.push((path.display().to_string(), read.hash));
        }
        Ok(set)
    }

    /// Train the end-to-end network on the set; `progress(epoch, epochs, loss)`.
    pub fn train(
        self,
        cfg: &TrainConfig,
        progress: impl FnMut(usize, usize, f64),
    ) -> anyhow::Result<(Model, TrainReport)> {
        if !(cfg.learning_rate > 0.0 && cfg.learning_rate.is_finite()) || cfg.epochs == 0 {
            anyhow::bail!(
                "training needs a positive learning rate and at least 1 epoch (learning_rate {}, epochs {})",
                cfg.learning_rate,
                cfg.epochs
            );
        }
        let (mut model, report) = train(&self.pairs, self.joints, self.logs, cfg, progress)?;
        model.meta.arm_erased = self.arm_erased;
        Ok((model, report))
    }
}

/// Image/velocity pairs of a demo: each camera frame with the joint state and velocity
/// of the nearest joint sample in time; with `erase_arm`, the arm painted out of each
/// image.
pub fn training_pairs(demo: &Demo, erase: bool) -> anyhow::Result<Vec<Pair>> {
    if erase && arm_pixels(demo, demo.position(0), INPUT_SIZE, INPUT_SIZE).is_none() {
        anyhow::bail!(
            "painting the arm out of the images needs a robot model (URDF) and a camera model"
        );
    }
    let mut out = Vec::with_capacity(demo.images.len());
    for i in 0..demo.images.len() {
        let frame = demo.images.frame(i)?;
        let s = nearest_sample(demo, frame.time);
        let mut image = image_input(&frame);
        if erase {
            erase_arm(demo, demo.position(s), &mut image);
        }
        out.push((
            image,
            demo.position(s).iter().map(|&x| x as f32).collect(),
            demo.velocity(s).iter().map(|&x| x as f32).collect(),
        ));
    }
    Ok(out)
}

/// Paint the arm at joint state `q` out of a network input image: its pixels (with a
/// pixel of margin) take the values of the image through the saliency's median filter,
/// which has no arm in it. A network trained on such images learns the arm only from θ,
/// so the image can tell it only where the objects are.
pub fn erase_arm(demo: &Demo, q: &[f64], image: &mut [f32]) {
    if let Some(arm) = arm_mask(demo, q) {
        paint_out(&arm, image);
    }
}

/// The network input's pixels of the arm at `q`, with the edge pixels that are part arm
/// and part table at the network's scale; `None` without a robot or camera model.
pub(crate) fn arm_mask(demo: &Demo, q: &[f64]) -> Option<Vec<bool>> {
    let arm = arm_pixels(demo, q, INPUT_SIZE, INPUT_SIZE)?;
    Some(saliency::dilated(&arm, INPUT_SIZE, saliency::ARM_EDGE_PX))
}

/// [`erase_arm`] with the arm's pixels already found.
pub(crate) fn paint_out(arm: &[bool], image: &mut [f32]) {
    let scene = saliency::median_filtered(image, INPUT_SIZE, saliency::ERASE_MEDIAN_RADIUS);
    let n = INPUT_SIZE * INPUT_SIZE;
    for (i, _) in arm.iter().enumerate().filter(|(_, a)| **a) {
        for c in 0..3 {
            image[c * n + i] = scene[c * n + i];
        }
    }
}

/// The joint sample nearest in time to `t`.
pub fn nearest_sample(demo: &Demo, t: f64) -> usize {
    let i = demo.times.partition_point(|&x| x < t).min(demo.len() - 1);
    if i > 0 && (demo.times[i - 1] - t).abs() <= (demo.times[i] - t).abs() {
        i - 1
    } else {
        i
    }
}

/// A frame as the network's input: area-averaged to INPUT_SIZE x INPUT_SIZE, channels
/// first, scaled to [-0.5, 0.5].
pub fn image_input(f: &Frame) -> Vec<f32> {
    let (w, h, s) = (f.width as usize, f.height as usize, INPUT_SIZE);
    let mut out = vec![0f32; 3 * s * s];
    for oy in 0..s {
        let (y0, y1) = (oy * h / s, ((oy + 1) * h / s).max(oy * h / s + 1).min(h));
        for ox in 0..s {
            let (x0, x1) = (ox * w / s, ((ox + 1) * w / s).max(ox * w / s + 1).min(w));
            let mut acc = [0u32; 3];
            for y in y0..y1 {
                for x in x0..x1 {
                    let p = (y * w + x) * 3;
                    for c in 0..3 {
                        acc[c] += f.rgb[p + c] as u32;
                    }
                }
            }
            let n = ((y1 - y0) * (x1 - x0)).max(1) as f32;
            for c in 0..3 {
                out[c * s * s + oy * s + ox] = acc[c] as f32 / n / 255.0 - 0.5;
            }
        }
    }
    out
}

/// Builds the attribution prior's weights from saliency maps arriving one at a time in
/// time order (from a sidecar, or as the network makes them), so no more than two maps
/// are held at once.
pub struct AttributionBuilder<'a> {
    demo: &'a Demo,
    horizon: usize,
    /// Camera pixel of each demonstration state's tool frame (None: behind the camera or
    /// outside the image).
    pixel: Vec<Option<(f64, f64)>>,
    camera_size: (f64, f64),
    pending: Option<(usize, usize, usize, Vec<f32>)>,
    out: crate::inference::Attribution,
}

impl<'a> AttributionBuilder<'a> {
    pub fn new(demo: &'a Demo, horizon: usize) -> anyhow::Result<Self> {
        if demo.robot.joint_space {
            return Err(Mend::new([Knob::Load(LoadOption::Urdf), Knob::Prior], "the attribution prior projects goals into the camera image through forward kinematics, and this log has no robot description; \
                 give the robot's URDF (load option `urdf`), or use the baseline prior, which needs neither").into());
        }
        let Some(camera) = &demo.camera else {
            return Err(Mend::new([Knob::Load(LoadOption::CameraPose), Knob::Prior], "the attribution prior projects goals into the camera image, but this log has no usable camera model \
                 (CameraInfo and a /tf_static path to the base, or the load option `camera_pose`); the baseline prior needs neither").into());
        };
        let pixel = (0..demo.len())
            .map(
                |t| match camera.project(&demo.robot.chain.tool_position(demo.position(t))) {
                    crate::robot::Projection::Visible { u, v } => Some((u, v)),
                    _ => None,
                },
            )
            .collect();
        Ok(AttributionBuilder {
            demo,
            horizon,
            pixel,
            camera_size: (camera.width as f64, camera.height as f64),
            pending: None,
            out: Default::default(),
        })
    }

    /// Add the `width` x `height` map of the frame stamped `stamp_ns`.
    pub fn push(
        &mut self,
        stamp_ns: u64,
        width: usize,
        height: usize,
        map: Vec<f32>,
    ) -> anyhow::Result<()> {
        let t = (stamp_ns as i128 - self.demo.start_ns as i128) as f64 * 1e-9;
        let sample = nearest_sample(self.demo, t);
        if let Some(p) = &self.pending {
            if sample < p.0 {
                anyhow::bail!(
                    "saliency maps must come in time order (a map at {t:.3} s follows a later one)"
                );
            }
        }
        if let Some(p) = self.pending.take() {
            self.close(p, sample + self.horizon);
        }
        self.pending = Some((sample, width, height, map));
        Ok(())
    }

    fn close(&mut self, (sample, w, h, map): (usize, usize, usize, Vec<f32>), reach: usize) {
        let start = if self.out.frame_sample.is_empty() {
            0
        } else {
            sample
        };
        let end = reach.min(self.demo.len() - 1);
        let (sx, sy) = (w as f64 / self.camera_size.0, h as f64 / self.camera_size.1);
        let weights = (start..=end)
            .map(|s| match self.pixel[s] {
                Some((u, v)) => {
                    let (x, y) = ((u * sx).floor(), (v * sy).floor());
                    if x >= 0.0 && y >= 0.0 && (x as usize) < w && (y as usize) < h {
                        map[y as usize * w + x as usize]
                    } else {
                        0.0
                    }
                }
                None => 0.0,
            })
            .collect();
        self.out.frame_sample.push(sample);
        self.out.window_start.push(start);
        self.out.weights.push(weights);
    }

    pub fn finish(mut self) -> anyhow::Result<crate::inference::Attribution> {
        match self.pending.take() {
            Some(p) => self.close(p, usize::MAX),
            None => anyhow::bail!("no saliency maps to weigh goals by"),
        }
        Ok(self.out)
    }
}

/// The attribution prior's weights from maps already in memory.
pub fn attribution_for(
    demo: &Demo,
    maps: &SaliencyMaps,
    horizon: usize,
) -> anyhow::Result<crate::inference::Attribution> {
    let mut b = AttributionBuilder::new(demo, horizon)?;
    for (stamp, map) in &maps.maps {
        b.push(*stamp, maps.width, maps.height, map.clone())?;
    }
    b.finish()
}

/// The model that ships for the bundled inspection demo (`scripts/train-attribution.sh`).
pub fn bundled_model_path() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/attribution.json")
}

/// Where one frame's saliency goes: shares of its mass on the scene's objects, on the
/// arm's own pixels, and on the rest (they sum to 1), beside the shares of the image each
/// covers.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct SaliencyBudget {
    pub objects: f64,
    pub arm: f64,
    pub rest: f64,
    pub objects_area: f64,
    /// The share on the object the arm's current motion is heading to, from the ground
    /// truth at the frame's joint sample (`None` without one, or heading to no object).
    pub goal_object: Option<f64>,
    pub arm_area: f64,
}

/// A segment of the arm in map pixels: its ends and its radius there.
type PixelSegment = ((f64, f64), (f64, f64), f64);

/// The arm's half-thickness in the image, metres about its skeleton (segments between
/// consecutive link origins), as the simulator draws it.
const ARM_RADIUS_M: f64 = 0.035;

/// Each frame's [`SaliencyBudget`]: object pixels from the simulator's scene record (as
/// [`object_focus`] finds them), the arm's from forward kinematics at the joint sample
/// nearest the frame, through the camera. `None` without a scene record, camera or robot
/// model.
pub fn saliency_budgets(demo: &Demo, maps: &SaliencyMaps) -> Option<Vec<SaliencyBudget>> {
    if demo.camera.is_none() || demo.robot.joint_space {
        return None;
    }
    let labels = object_labels(demo, maps)?;
    let objects: Vec<bool> = labels.iter().map(Option::is_some).collect();
    let n = (maps.width * maps.height) as f64;
    let objects_area = objects.iter().filter(|&&m| m).count() as f64 / n;
    Some(
        maps.maps
            .iter()
            .map(|(stamp, m)| {
                let t = (*stamp as i128 - demo.start_ns as i128) as f64 * 1e-9;
                let sample = nearest_sample(demo, t);
                let q = demo.position(sample);
                let goal = demo
                    .truth
                    .as_ref()
                    .and_then(|truth| {
                        let at = truth.partition_point(|s| s.sample <= sample);
                        truth.get(at.checked_sub(1)?)
                    })
                    .map(|s| s.object);
                let mut on_goal = 0.0;
                let arm = arm_pixels(demo, q, maps.width, maps.height)
                    .unwrap_or_else(|| vec![false; maps.width * maps.height]);
                let (mut total, mut on_objects, mut on_the_arm, mut arm_px) =
                    (0.0, 0.0, 0.0, 0usize);
                for (i, &v) in m.iter().enumerate() {
                    let v = v.max(0.0) as f64;
                    total += v;
                    // An object the arm covers shows the arm: its pixels count as the arm's.
                    if arm[i] {
                        on_the_arm += v;
                        arm_px += 1;
                    } else if objects[i] {
                        on_objects += v;
                        if labels[i].is_some() && labels[i] == goal {
                            on_goal += v;
                        }
                    }
                }
                let share = |x: f64| if total > 0.0 { x / total } else { 0.0 };
                SaliencyBudget {
                    objects: share(on_objects),
                    arm: share(on_the_arm),
                    rest: share(total - on_objects - on_the_arm),
                    objects_area,
                    goal_object: goal
                        .filter(|g| labels.contains(&Some(*g)))
                        .map(|_| share(on_goal)),
                    arm_area: arm_px as f64 / n,
                }
            })
            .collect(),
    )
}

/// The pixels of a `width` x `height` map of the camera image that show the arm at
/// joint state `q`: within its half-thickness of a segment between consecutive link
/// origins (forward kinematics, through the camera). `None` without a camera or robot
/// model.
pub fn arm_pixels(demo: &Demo, q: &[f64], width: usize, height: usize) -> Option<Vec<bool>> {
    let camera = demo.camera.as_ref()?;
    if demo.robot.joint_space {
        return None;
    }
    let (sx, sy) = (
        width as f64 / camera.width as f64,
        height as f64 / camera.height as f64,
    );
    let eye = camera.optical_in_base.translation.vector;
    let segments: Vec<PixelSegment> = demo
        .robot
        .chain
        .link_origins(q)
        .windows(2)
        .filter_map(|w| {
            let a = camera.project(&w[0]).pixel()?;
            let b = camera.project(&w[1]).pixel()?;
            let depth = ((w[0] + w[1]) / 2.0 - eye).norm();
            let r = (ARM_RADIUS_M * camera.p[(0, 0)] / depth).max(1.0) * sx;
            Some(((a.0 * sx, a.1 * sy), (b.0 * sx, b.1 * sy), r))
        })
        .collect();
    Some(
        (0..width * height)
            .map(|i| {
                let p = ((i % width) as f64 + 0.5, (i / width) as f64 + 0.5);
                segments
                    .iter()
                    .any(|&(a, b, r)| point_segment_distance(p, a, b) <= r)
            })
            .collect(),
    )
}

fn point_segment_distance(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    ((p.0 - a.0 - t * dx).powi(2) + (p.1 - a.1 - t * dy).powi(2)).sqrt()
}

/// The map pixels of the scene's objects: each object's bounding cube (its edge the
/// recorded size, about its centre) projected through the camera, as the simulator draws
/// a block; `None` without a scene record or camera.
fn object_mask(demo: &Demo, maps: &SaliencyMaps) -> Option<Vec<bool>> {
    Some(
        object_labels(demo, maps)?
            .iter()
            .map(Option::is_some)
            .collect(),
    )
}

/// [`object_mask`] with the index (in the scene record) of the object at each pixel.
fn object_labels(demo: &Demo, maps: &SaliencyMaps) -> Option<Vec<Option<usize>>> {
    let camera = demo.camera.as_ref()?;
    let objects = demo.scene.as_ref()?.get("objects")?.as_array()?;
    let (sx, sy) = (
        maps.width as f64 / camera.width as f64,
        maps.height as f64 / camera.height as f64,
    );
    // One entry per object of the record, so an index is the record's.
    let hulls: Vec<Option<Vec<(f64, f64)>>> = objects
        .iter()
        .map(|o| {
            let p: Vec<f64> = o
                .get("position")?
                .as_array()?
                .iter()
                .filter_map(|x| x.as_f64())
                .collect();
            let half = o.get("size")?.as_f64()? / 2.0;
            let c = nalgebra::Vector3::new(*p.first()?, *p.get(1)?, *p.get(2)?);
            let corners: Vec<(f64, f64)> = (0..8)
                .filter_map(|k| {
                    let side = |bit: usize| if k & bit == 0 { -half } else { half };
                    let (u, v) = camera
                        .project(&(c + nalgebra::Vector3::new(side(1), side(2), side(4))))
                        .pixel()?;
                    Some((u * sx, v * sy))
                })
                .collect();
            (corners.len() == 8).then(|| crate::robot::convex_hull(&corners))
        })
        .collect();
    if hulls.iter().all(Option::is_none) {
        return None;
    }
    Some(
        (0..maps.width * maps.height)
            .map(|i| {
                let p = ((i % maps.width) as f64 + 0.5, (i / maps.width) as f64 + 0.5);
                hulls.iter().position(|h| {
                    h.as_ref()
                        .is_some_and(|h| crate::robot::inside_convex(h, p))
                })
            })
            .collect(),
    )
}

/// How much of the saliency falls on the scene's objects: the share of saliency mass on
/// object pixels divided by the share of the image those pixels cover (1 = no better than
/// uniform), averaged over frames. Objects come from the simulator's scene record (each
/// its projected bounding cube); `None` without one.
pub fn object_focus(demo: &Demo, maps: &SaliencyMaps) -> Option<f64> {
    let mask = object_mask(demo, maps)?;
    let area = mask.iter().filter(|&&m| m).count() as f64 / mask.len() as f64;
    if area == 0.0 {
        return None;
    }
    let ratios: Vec<f64> = maps
        .maps
        .iter()
        .filter_map(|(_, m)| {
            let total: f64 = m.iter().map(|&v| v as f64).sum();
            (total > 0.0).then(|| {
                m.iter()
                    .zip(&mask)
                    .filter(|(_, &k)| k)
                    .map(|(&v, _)| v as f64)
                    .sum::<f64>()
                    / total
                    / area
            })
        })
        .collect();
    (!ratios.is_empty()).then(|| ratios.iter().sum::<f64>() / ratios.len() as f64)
}
