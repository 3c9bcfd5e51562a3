//! Funnel's default grounding: a keypoint network finds each symbol's object in the full
//! camera image, and geometry turns that pixel into a joint-angle goal: the camera ray
//! through it meets the object's height, the demo's offset from object to goal is added,
//! and inverse kinematics, started from the demo's goal, solves for the joints. The
//! network only has to say where the object is; the camera model and the arm say where
//! the goal is, so a pixel of error is millimetres on the demo's table rather than a
//! joint-space regression's centimetres.
//!
//! The network labels every pixel of the full-resolution image with the symbol whose
//! object it shows (or none), from the pixel's colour and the mean colours around it at
//! three scales; an object's keypoint is the centre of its largest blob of pixels. Being
//! applied per pixel it finds an object anywhere in the image, not only where the demo's
//! goals were. It is trained with cross-entropy on sampled pixels of augmented images
//! (every object's pixels and as many others), which costs a small fraction of a
//! spatial soft-argmax over every pixel (measured: 0.14 s per image against about 5 ms;
//! candle's convolutions on the CPU are slow to differentiate).

use super::{Cutouts, Recipe};
use crate::mend::{Knob, Mend};
use crate::robot::{CameraModel, RobotModel};
use anyhow::{bail, Result};
use candle_core::{DType, Device, Tensor};
use candle_nn::{Linear, Module, VarBuilder, VarMap};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

const LEAK: f64 = 0.01;
/// Half-widths of the box filters whose means, with the pixel itself, describe each pixel:
/// its colour, its neighbourhood's and its surroundings' (a duck's orange beak is told
/// from an orange block by the yellow around it).
const BOX_RADII: [usize; 3] = [1, 3, 7];
const FEATURES: usize = 3 * (1 + BOX_RADII.len());
const HIDDEN: usize = 24;
const ARCHITECTURE: &str = "per pixel: rgb and box-filter means of rgb over 3x3, 7x7 and 15x15 (fixed); \
    dense(12->24) lrelu, dense(24->24) lrelu, dense(24->symbols+1) softmax (1x1 convolutions over the full-resolution \
    image); keypoint: centre of the largest blob of pixels at probability >= 0.5";
/// A pixel belongs to a symbol's object when the network gives it at least this probability.
const PIXEL_THRESHOLD: f32 = 0.5;
/// A symbol whose largest blob has fewer pixels than this share of its object's pixels
/// in the demo has not been found.
pub const NOT_FOUND_SHARE: f64 = 0.3;
/// Training images under other light, and the range of its gain on every pixel.
const LIGHT_CHANGED_SHARE: f64 = 1.0 / 3.0;
const LIGHT_GAINS: (f64, f64) = (0.6, 1.45);
/// Background pixels sampled per training image, beside every object pixel.
const BACKGROUND_SAMPLES: usize = 1200;
/// An object's pixels in a patch: those differing from the patch border's median colour
/// by more than this (sum over channels, 8-bit levels).
const OBJECT_CONTRAST: i32 = 60;

/// Where a symbol's goal is relative to its object, read off the demo.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct SymbolGeometry {
    /// The symbol's goal in the demo (joint angles): inverse kinematics starts here.
    pub goal: Vec<f64>,
    /// The object's centre in the demo's image (continuous pixel coordinates).
    pub object_pixel: [f64; 2],
    /// The object's point in the base frame: on the camera ray through `object_pixel`,
    /// where it passes closest under the goal's tool position.
    pub object_point: [f64; 3],
    /// From `object_point` to the goal's tool position, metres (base frame).
    pub goal_offset: [f64; 3],
}

impl SymbolGeometry {
    pub fn of(
        robot: &RobotModel,
        cam: &CameraModel,
        goal: &[f64],
        object_pixel: (f64, f64),
    ) -> Result<Self> {
        let g = robot.chain.tool_position(goal);
        let (o, d) = cam
            .ray(object_pixel.0, object_pixel.1)
            .ok_or_else(|| anyhow::anyhow!("the camera's projection matrix cannot be inverted"))?;
        // The object's depth along its ray is unknown from one image; take the point
        // nearest the vertical through the goal (goals sit above what they are for). For
        // a camera looking straight down that is ill-posed, and the goal's height is used.
        let dxy = (d.x * d.x + d.y * d.y).sqrt();
        let t = if dxy > 0.05 {
            ((g.x - o.x) * d.x + (g.y - o.y) * d.y) / (dxy * dxy)
        } else {
            (g.z - o.z) / d.z
        };
        if !(t.is_finite() && t > 0.0) {
            bail!(
                "the object at pixel ({:.1}, {:.1}) lies behind the camera",
                object_pixel.0,
                object_pixel.1
            );
        }
        let p = o + d * t;
        let off = g - p;
        Ok(SymbolGeometry {
            goal: goal.to_vec(),
            object_pixel: [object_pixel.0, object_pixel.1],
            object_point: [p.x, p.y, p.z],
            goal_offset: [off.x, off.y, off.z],
        })
    }

    /// How much of the object a detection shows: its pixels against the object's in the
    /// demo, scaled by distance (an object twice as far from the camera covers a quarter
    /// of the pixels), so a whole object reads about 1 wherever it stands.
    pub fn visible_share(&self, cam: &CameraModel, d: &Detection) -> f64 {
        let eye = cam.optical_in_base.translation.vector;
        let then = (Vector3::from(self.object_point) - eye).norm();
        match cam.pixel_on_plane(d.u, d.v, self.object_point[2]) {
            Some(now) if then > 0.0 => d.share * ((now - eye).norm() / then).powi(2),
            _ => d.share,
        }
    }

    /// The joint-angle goal for this symbol's object seen at pixel (u, v): on the object's
    /// height, plus the demo's offset, solved by inverse kinematics.
    pub fn goal_at(
        &self,
        robot: &RobotModel,
        cam: &CameraModel,
        u: f64,
        v: f64,
    ) -> Option<Vec<f64>> {
        let p = cam.pixel_on_plane(u, v, self.object_point[2])?;
        let target = p + Vector3::from(self.goal_offset);
        Some(crate::sim::position_ik_within_limits(
            robot, &target, &self.goal,
        ))
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct KeypointMeta {
    pub architecture: String,
    pub symbols: usize,
    pub width: u32,
    pub height: u32,
    pub joints: Vec<String>,
    pub geometry: Vec<SymbolGeometry>,
    /// Each symbol's object's pixels in the demo image (its patch's mask).
    pub object_pixels: Vec<usize>,
    /// The demo images' median level per channel (mostly table and floor): an image whose
    /// medians differ is scaled back to these before detection, so a change of light does
    /// not change the colours the network knows. Absent in models from before it was kept.
    #[serde(default)]
    pub scene_level: Option<[u8; 3]>,
    /// The run whose symbols were grounded, and how the network was trained.
    #[serde(flatten)]
    pub training: crate::nets::TrainingMeta,
}

/// Where the network sees one symbol's object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection {
    /// Centre of the object's largest blob (continuous pixels); NaN when it has none.
    pub u: f64,
    pub v: f64,
    /// Pixels in that blob.
    pub pixels: usize,
    /// The blob's pixels as a share of the object's pixels in the demo.
    pub share: f64,
    /// Another blob big enough to be the object, away from the first (centre, pixels):
    /// a second object that looks the same.
    pub rival: Option<(f64, f64, usize)>,
}

impl Detection {
    pub fn found(&self) -> bool {
        self.share >= NOT_FOUND_SHARE && self.u.is_finite()
    }
}

/// The per-channel median level of an rgb8 image.
pub fn median_level(rgb: &[u8]) -> [u8; 3] {
    let mut hist = [[0usize; 256]; 3];
    for p in rgb.chunks_exact(3) {
        for c in 0..3 {
            hist[c][p[c] as usize] += 1;
        }
    }
    let half = rgb.len() / 3 / 2;
    hist.map(|h| {
        let mut seen = 0;
        h.iter()
            .position(|&n| {
                seen += n;
                seen > half
            })
            .unwrap_or(0) as u8
    })
}

/// `rgb` scaled per channel so that its medians are `level`'s, when they differ by more
/// than 5% (a change of light); else None.
fn relit(rgb: &[u8], level: [u8; 3]) -> Option<Vec<u8>> {
    let now = median_level(rgb);
    let gains: [f64; 3] = std::array::from_fn(|c| level[c].max(1) as f64 / now[c].max(1) as f64);
    if gains.iter().all(|g| (g - 1.0).abs() <= 0.05) {
        return None;
    }
    Some(
        rgb.chunks_exact(3)
            .flat_map(|p| {
                (0..3).map(move |c| (p[c] as f64 * gains[c]).round().clamp(0.0, 255.0) as u8)
            })
            .collect(),
    )
}

pub struct KeypointNet {
    pub meta: KeypointMeta,
    varmap: VarMap,
    dense: [Linear; 3],
    device: Device,
}

/// Training settings (the attribution network's type, with defaults of its own).
pub fn training_defaults() -> super::NetTraining {
    super::NetTraining {
        epochs: 10,
        learning_rate: 3e-3,
        batch: 8,
        seed: 0,
    }
}

impl KeypointNet {
    fn build(meta: KeypointMeta) -> Result<Self> {
        let device = Device::Cpu;
        let varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, &device);
        let dense = [
            candle_nn::linear(FEATURES, HIDDEN, vb.pp("dense1"))?,
            candle_nn::linear(HIDDEN, HIDDEN, vb.pp("dense2"))?,
            candle_nn::linear(HIDDEN, meta.symbols + 1, vb.pp("classes"))?,
        ];
        Ok(KeypointNet {
            meta,
            varmap,
            dense,
            device,
        })
    }

    /// Class logits (background, then each symbol) of rows of pixel features.
    fn forward(&self, features: &Tensor) -> Result<Tensor> {
        let mut h = features.clone();
        for d in &self.dense[..2] {
            h = candle_nn::ops::leaky_relu(&d.forward(&h)?, LEAK)?;
        }
        Ok(self.dense[2].forward(&h)?)
    }

    /// Every symbol's object in one rgb8 image of the camera's size.
    pub fn detect(&self, rgb: &[u8], width: u32, height: u32) -> Result<Vec<Detection>> {
        if (width, height) != (self.meta.width, self.meta.height)
            || rgb.len() != width as usize * height as usize * 3
        {
            bail!(
                "the keypoint network was trained on {}x{} images, this one is {width}x{height}",
                self.meta.width,
                self.meta.height
            );
        }
        let (w, h) = (width as usize, height as usize);
        let relit = self.meta.scene_level.and_then(|level| relit(rgb, level));
        let rgb = relit.as_deref().unwrap_or(rgb);
        let x = Tensor::from_vec(pixel_features(rgb, w, h), (w * h, FEATURES), &self.device)?;
        let p = candle_nn::ops::softmax_last_dim(&self.forward(&x)?)?;
        let p: Vec<f32> = p.flatten_all()?.to_vec1()?;
        let classes = self.meta.symbols + 1;
        Ok((0..self.meta.symbols)
            .map(|s| {
                let on: Vec<bool> = (0..w * h)
                    .map(|i| p[i * classes + s + 1] >= PIXEL_THRESHOLD)
                    .collect();
                let object = self.meta.object_pixels.get(s).copied().unwrap_or(1).max(1) as f64;
                let blobs = blob_centres(&on, w);
                let (u, v, pixels) = blobs.first().copied().unwrap_or((f64::NAN, f64::NAN, 0));
                // The centres of parts of one object (the arm cutting it in two) lie within
                // its footprint, less than its diameter apart; another object's farther.
                let apart = 1.25 * 2.0 * (object / std::f64::consts::PI).sqrt();
                let rival = blobs.iter().skip(1).copied().find(|&(x, y, n)| {
                    n as f64 >= NOT_FOUND_SHARE * object
                        && ((x - u).powi(2) + (y - v).powi(2)).sqrt() > apart
                });
                Detection {
                    u,
                    v,
                    pixels,
                    share: pixels as f64 / object,
                    rival,
                }
            })
            .collect())
    }

    pub fn files(dir: &Path) -> (PathBuf, PathBuf) {
        (dir.join("keypoint.safetensors"), dir.join("keypoint.json"))
    }

    pub fn save(&self, dir: &Path) -> Result<()> {
        let (w, m) = Self::files(dir);
        crate::nets::save(&self.varmap, &w, &m, &self.meta)
    }

    pub fn load(dir: &Path) -> Result<Self> {
        let (w, m) = Self::files(dir);
        let meta: KeypointMeta = crate::nets::load_meta(&m, "a Funnel keypoint model's")?;
        if meta.symbols == 0
            || meta.symbols > 250
            || meta.geometry.len() != meta.symbols
            || meta.object_pixels.len() != meta.symbols
            || meta.width < 2
            || meta.height < 2
            || meta.width > 8192
            || meta.height > 8192
        {
            bail!(
                "{}: {} symbols with {} geometries at {}x{}: not a usable keypoint model",
                m.display(),
                meta.symbols,
                meta.geometry.len(),
                meta.width,
                meta.height
            );
        }
        let mut net = Self::build(meta)?;
        crate::nets::load_weights(&mut net.varmap, &w)?;
        Ok(net)
    }
}

/// Each pixel's features, row-major: its rgb and the mean rgb of the boxes of
/// [`BOX_RADII`] around it (clipped at the border), scaled to -0.5..0.5.
fn pixel_features(rgb: &[u8], w: usize, h: usize) -> Vec<f32> {
    // Integral images per channel, so each box mean is four lookups.
    let (iw, ih) = (w + 1, h + 1);
    let mut integral = vec![0u32; iw * ih * 3];
    for y in 0..h {
        let mut row = [0u32; 3];
        for x in 0..w {
            for c in 0..3 {
                row[c] += rgb[(y * w + x) * 3 + c] as u32;
                integral[((y + 1) * iw + x + 1) * 3 + c] =
                    integral[(y * iw + x + 1) * 3 + c] + row[c];
            }
        }
    }
    let mut out = Vec::with_capacity(w * h * FEATURES);
    for y in 0..h {
        for x in 0..w {
            for c in 0..3 {
                out.push(rgb[(y * w + x) * 3 + c] as f32 / 255.0 - 0.5);
            }
            for r in BOX_RADII {
                let (x0, x1, y0, y1) = (
                    x.saturating_sub(r),
                    (x + r + 1).min(w),
                    y.saturating_sub(r),
                    (y + r + 1).min(h),
                );
                let n = ((x1 - x0) * (y1 - y0)) as f32;
                for c in 0..3 {
                    let at = |xx: usize, yy: usize| integral[(yy * iw + xx) * 3 + c] as i64;
                    let sum = at(x1, y1) - at(x0, y1) - at(x1, y0) + at(x0, y0);
                    out.push(sum as f32 / n / 255.0 - 0.5);
                }
            }
        }
    }
    out
}

/// The 4-connected blob of `on` pixels containing `seed`, marking each in `seen`.
fn flood(on: &[bool], w: usize, seed: usize, seen: &mut [bool]) -> Vec<usize> {
    let h = on.len() / w;
    let mut blob = Vec::new();
    let mut stack = vec![seed];
    seen[seed] = true;
    while let Some(i) = stack.pop() {
        blob.push(i);
        let (x, y) = (i % w, i / w);
        let near = [
            (x > 0).then(|| i - 1),
            (x + 1 < w).then(|| i + 1),
            (y > 0).then(|| i - w),
            (y + 1 < h).then(|| i + w),
        ];
        for j in near.into_iter().flatten() {
            if on[j] && !seen[j] {
                seen[j] = true;
                stack.push(j);
            }
        }
    }
    blob
}

/// The centre (continuous pixels) and size of the largest 4-connected blob of `on`
/// pixels; NaN and 0 when there is none.
fn blob_centres(on: &[bool], w: usize) -> Vec<(f64, f64, usize)> {
    let mut seen = vec![false; on.len()];
    let mut blobs: Vec<(f64, f64, usize)> = Vec::new();
    for start in 0..on.len() {
        if on[start] && !seen[start] {
            let blob = flood(on, w, start, &mut seen);
            let n = blob.len() as f64;
            let (sx, sy) = blob.iter().fold((0.0, 0.0), |(sx, sy), &i| {
                (sx + (i % w) as f64, sy + (i / w) as f64)
            });
            blobs.push((sx / n + 0.5, sy / n + 0.5, blob.len()));
        }
    }
    // Largest first; of equal ones, the first found (as before: the first largest).
    blobs.sort_by_key(|b| std::cmp::Reverse(b.2));
    blobs
}

/// The object's pixels in a patch: those differing from the border's median colour, in
/// the blob at (or nearest) the patch's centre.
fn object_mask(patch: &[u8], side: usize) -> Vec<bool> {
    let median = super::border_median(patch, side, 0, 0, side).map(i32::from);
    let differs: Vec<bool> = (0..side * side)
        .map(|i| {
            (0..3)
                .map(|c| (patch[i * 3 + c] as i32 - median[c]).abs())
                .sum::<i32>()
                > OBJECT_CONTRAST
        })
        .collect();
    // Keep the blob nearest the centre (a neighbour's corner may show at the edge).
    let c = side as f64 / 2.0;
    let Some(seed) = (0..side * side).filter(|&i| differs[i]).min_by(|&a, &b| {
        let d = |i: usize| {
            ((i % side) as f64 + 0.5 - c).powi(2) + ((i / side) as f64 + 0.5 - c).powi(2)
        };
        d(a).total_cmp(&d(b))
    }) else {
        return differs;
    };
    let mut keep = vec![false; side * side];
    flood(&differs, side, seed, &mut keep);
    keep
}

/// One training image: rgb8 and each pixel's class (0 background, s + 1 symbol s).
pub type KeypointExample = (Vec<u8>, Vec<u8>);

/// Training images: demo frames with the objects painted out and every symbol's object
/// pasted anywhere in the frame (apart from the others), brightness jittered per object;
/// a pixel's label is the object pasted over it. A third of the images are under other
/// light, scaled back to `level` (the demo's median level) as detection scales an image.
pub fn training_images(
    cut: &Cutouts,
    masks: &[Vec<bool>],
    count: usize,
    level: [u8; 3],
    seed: u64,
) -> Vec<KeypointExample> {
    let (w, h, side) = (cut.width, cut.height, cut.side);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ 0x6b9e_7015);
    // The light, from a stream of its own so that placements stay as they were.
    let mut light = Xoshiro256PlusPlus::seed_from_u64(seed ^ 0x0001_19b7);
    let mut out = Vec::with_capacity(count);
    for _ in 0..count {
        let mut img = cut.backgrounds[rng.gen_range(0..cut.backgrounds.len())].clone();
        let mut labels = vec![0u8; w * h];
        let mut placed: Vec<(usize, usize)> = Vec::new();
        for (s, patch) in cut.patches.iter().enumerate() {
            let mut corner = (0, 0);
            for _ in 0..200 {
                corner = (rng.gen_range(0..=w - side), rng.gen_range(0..=h - side));
                if placed
                    .iter()
                    .all(|p| p.0.abs_diff(corner.0) > side || p.1.abs_diff(corner.1) > side)
                {
                    break;
                }
            }
            placed.push(corner);
            let gain: f32 = rng.gen_range(0.85..1.15);
            // Only the object's pixels: the patch's table around it would carry the demo's
            // lighting and its inpainting to wherever the object goes.
            for y in 0..side {
                for x in 0..side {
                    if !masks[s][y * side + x] {
                        continue;
                    }
                    let at = (corner.1 + y) * w + corner.0 + x;
                    for c in 0..3 {
                        img[at * 3 + c] = (patch[(y * side + x) * 3 + c] as f32 * gain)
                            .round()
                            .clamp(0.0, 255.0) as u8;
                    }
                    labels[at] = s as u8 + 1;
                }
            }
        }
        // A third of the images under other light, scaled back as detection scales an
        // image: what a bright scene clipped stays clipped, and the network learns it.
        if light.gen_bool(LIGHT_CHANGED_SHARE) {
            let gain: f64 = light.gen_range(LIGHT_GAINS.0..=LIGHT_GAINS.1);
            for p in img.iter_mut() {
                *p = (*p as f64 * gain).round().clamp(0.0, 255.0) as u8;
            }
            if let Some(back) = relit(&img, level) {
                img = back;
            }
        }
        out.push((img, labels));
    }
    out
}

/// Train the keypoint network; `progress(epoch, epochs, loss)`.
pub fn train(
    examples: &[KeypointExample],
    meta: KeypointMeta,
    cfg: &super::NetTraining,
    mut progress: impl FnMut(usize, usize, f64),
) -> Result<KeypointNet> {
    if examples.len() < 2 {
        bail!(
            "the keypoint network needs at least 2 training images, found {}",
            examples.len()
        );
    }
    let t0 = std::time::Instant::now();
    let training = crate::nets::TrainingMeta {
        images: examples.len(),
        epochs: cfg.epochs,
        learning_rate: cfg.learning_rate,
        seed: cfg.seed,
        ..meta.training.clone()
    };
    let mut net = KeypointNet::build(KeypointMeta { training, ..meta })?;
    crate::nets::he_initialise(&net.varmap, &net.device, cfg.seed ^ 0x6b9e)?;
    let (w, h) = (net.meta.width as usize, net.meta.height as usize);
    let schedule = crate::nets::Schedule {
        epochs: cfg.epochs,
        learning_rate: cfg.learning_rate,
        batch: cfg.batch,
        seed: cfg.seed ^ 0x6b9e_0001,
    };
    // Every object pixel of the batch's images and a sample of the background.
    let losses = crate::nets::fit(
        "keypoint network",
        &net.varmap,
        examples.len(),
        schedule,
        |batch, rng| {
            let mut rows: Vec<f32> = Vec::new();
            let mut classes: Vec<u32> = Vec::new();
            for &i in batch {
                let (img, labels) = &examples[i];
                let f = pixel_features(img, w, h);
                let mut take = |p: usize, rows: &mut Vec<f32>| {
                    rows.extend_from_slice(&f[p * FEATURES..(p + 1) * FEATURES]);
                    classes.push(labels[p] as u32);
                };
                for p in (0..w * h).filter(|&p| labels[p] != 0) {
                    take(p, &mut rows);
                }
                for _ in 0..BACKGROUND_SAMPLES {
                    let p = rng.gen_range(0..w * h);
                    if labels[p] == 0 {
                        take(p, &mut rows);
                    }
                }
            }
            let n = classes.len();
            let x = Tensor::from_vec(rows, (n, FEATURES), &net.device)?;
            let y = Tensor::from_vec(classes, n, &net.device)?;
            Ok(candle_nn::loss::cross_entropy(&net.forward(&x)?, &y)?)
        },
        &mut progress,
    )?;
    net.meta.training.epoch_losses = losses;
    net.meta.training.seconds = t0.elapsed().as_secs_f64();
    Ok(net)
}

/// Train on a demo's cutouts and the geometry of its goals; `progress` gets a line per epoch.
pub fn ground(
    demo: &crate::log::Demo,
    run: &super::RunSymbols,
    recipe: &Recipe,
    cfg: &super::NetTraining,
    mut progress: impl FnMut(&str),
) -> Result<KeypointNet> {
    let cut = super::cutouts(demo, run, recipe)?;
    let cam = demo.camera.as_ref().expect("cutouts checked the camera");
    let masks: Vec<Vec<bool>> = cut
        .patches
        .iter()
        .map(|p| object_mask(p, cut.side))
        .collect();
    // Each object's keypoint in the demo: its mask's centre, where the patch was cut.
    let mut geometry = Vec::new();
    for (s, (g, mask)) in cut.goals.iter().zip(&masks).enumerate() {
        let (x0, y0) = super::patch_box(
            cut.centres[s].0,
            cut.centres[s].1,
            cut.side,
            cut.width,
            cut.height,
        );
        let (n, sx, sy) = mask.iter().enumerate().filter(|(_, &m)| m).fold(
            (0usize, 0.0, 0.0),
            |(n, sx, sy), (i, _)| {
                (
                    n + 1,
                    sx + (i % cut.side) as f64,
                    sy + (i / cut.side) as f64,
                )
            },
        );
        if n < 4 {
            return Err(Mend::new([Knob::GroundingMethod], format!("symbol {s}: no object stands out from the table near its goal's projection in the demo's images, so it cannot be grounded by keypoints (the paper's grounding method regresses the goal instead)")).into());
        }
        geometry.push(SymbolGeometry::of(
            &demo.robot,
            cam,
            g,
            (
                x0 as f64 + sx / n as f64 + 0.5,
                y0 as f64 + sy / n as f64 + 0.5,
            ),
        )?);
    }
    progress(&format!(
        "training images: {} of {}x{}",
        recipe.per_symbol, cut.width, cut.height
    ));
    let level = median_level(&cut.backgrounds.concat());
    let examples = training_images(&cut, &masks, recipe.per_symbol, level, recipe.seed);
    let meta = KeypointMeta {
        architecture: ARCHITECTURE.into(),
        symbols: cut.goals.len(),
        width: cut.width as u32,
        height: cut.height as u32,
        joints: run.joints.clone(),
        geometry,
        object_pixels: masks
            .iter()
            .map(|m| m.iter().filter(|&&x| x).count())
            .collect(),
        scene_level: Some(level),
        training: crate::nets::TrainingMeta {
            run_id: run.run_id.clone(),
            images: 0,
            epochs: 0,
            learning_rate: 0.0,
            seed: 0,
            epoch_losses: vec![],
            seconds: 0.0,
            funnel_version: env!("CARGO_PKG_VERSION").into(),
        },
    };
    train(&examples, meta, cfg, |e, n, loss| {
        progress(&format!("keypoint network: epoch {e}/{n}: loss {loss:.4}"))
    })
}
