//! Gradient saliency: how strongly each pixel moves the network's output
//! û (½ Σ_j û_j², û the normalised predicted velocity), at the network's 64x64 input
//! resolution, scaled to sum to 1. Two ways ([`SaliencyMethod`]): the paper's gradient
//! times input, Σ_c |I_c ∂/∂I_c|; and, by default, integrated gradients from the image
//! through a median filter with the arm's own pixels left out, which puts about three
//! quarters of the mass on the objects of scenes the network never saw, against 6% for
//! the paper's (docs/reproduction.md). Maps are written as a sidecar MCAP channel
//! (sensor_msgs/msg/Image, 32FC1, the frames' stamps) and read back from any log that
//! carries such a channel.

use super::{image_input, nearest_sample, Model, INPUT_SIZE};
use crate::log::mcap_scan::{self, LogData};
use crate::log::{ros, Demo};
use anyhow::{anyhow, bail, Context, Result};
use candle_core::{Tensor, Var};
use std::path::Path;

pub const SALIENCY_TOPIC: &str = "/funnel/saliency";

/// One map per camera frame, by the frame's stamp.
#[derive(Debug, Clone, Default)]
pub struct SaliencyMaps {
    pub width: usize,
    pub height: usize,
    /// (stamp in ns, row-major map) in time order.
    pub maps: Vec<(u64, Vec<f32>)>,
}

/// Frames go through the network one at a time, one per core: candle's backward pass
/// of a convolution also computes the kernel's gradient, by a convolution over the
/// batch, and measured here a batch of 16 cost 2.5x more per frame than frames one at a
/// time on one core (21 ms against 8.5 ms).
const FRAMES_PER_ROUND_PER_CORE: usize = 8;

/// How a frame's map is made from the network's input gradients.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SaliencyMethod {
    /// Gradient times input, |I ∂f/∂I| summed over colours: the map before issue 34.
    GradientTimesInput,
    /// Integrated gradients from the image through a median filter (a square window of
    /// this radius in input pixels), the path sampled at `steps` midpoints. The filtered
    /// image is the scene without its small things: a flat region (table, floor) and the
    /// edge of a large one equal their median, so they get no mass however the network
    /// weighs them, while small things (objects, the arm) keep theirs. Measured on the
    /// bundled demo, a median baseline put 3x the mass on the objects that a box blur
    /// did (40% against 13%, objects as discs): a blur smears every object and the arm
    /// into a halo.
    IntegratedGradients { steps: usize, median_radius: usize },
}

/// What makes a map: the method, and whether the robot's own pixels are left out (the
/// network is told the joint state, so the arm in the image carries no news of the goal).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SaliencyParams {
    pub method: SaliencyMethod,
    pub leave_out_arm: bool,
}

impl Default for SaliencyParams {
    fn default() -> Self {
        SaliencyParams {
            method: SaliencyMethod::IntegratedGradients {
                steps: 1,
                median_radius: 2,
            },
            leave_out_arm: true,
        }
    }
}

impl SaliencyParams {
    /// The paper's map: gradient times input over the whole image.
    pub fn paper() -> Self {
        SaliencyParams {
            method: SaliencyMethod::GradientTimesInput,
            leave_out_arm: false,
        }
    }

    /// A short name for cache keys and reports; maps made another way never share a key.
    pub fn tag(&self) -> String {
        let m = match self.method {
            SaliencyMethod::GradientTimesInput => "gxi".to_string(),
            SaliencyMethod::IntegratedGradients {
                steps,
                median_radius,
            } => {
                format!("ig{steps}m{median_radius}")
            }
        };
        format!("{m}{}", if self.leave_out_arm { "-noarm" } else { "" })
    }

    pub fn check(self) -> Result<Self> {
        if let SaliencyMethod::IntegratedGradients {
            steps,
            median_radius,
        } = self.method
        {
            if !(1..=64).contains(&steps) || !(1..=16).contains(&median_radius) {
                bail!("integrated gradients need 1 to 64 steps and a median window radius of 1 to 16 pixels (steps {steps}, radius {median_radius})");
            }
        }
        Ok(self)
    }
}

impl std::fmt::Display for SaliencyParams {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.method {
            SaliencyMethod::GradientTimesInput => write!(f, "gradient times input")?,
            SaliencyMethod::IntegratedGradients { steps, median_radius } => write!(
                f,
                "integrated gradients from a median-filtered image ({steps} step{}, window radius {median_radius} px)",
                if steps == 1 { "" } else { "s" }
            )?,
        }
        if self.leave_out_arm {
            write!(f, ", the arm's own pixels left out")?;
        }
        Ok(())
    }
}

/// Each channel of a square image of side `s` through a median filter of a
/// (2r+1)-pixel square window (clipped at the border): things smaller than about half
/// the window (objects, the arm) are gone, edges of large regions (the table) stay, and
/// nothing is smeared into its neighbours.
pub(crate) fn median_filtered(image: &[f32], s: usize, r: usize) -> Vec<f32> {
    let mut out = vec![0f32; image.len()];
    let mut window = Vec::with_capacity((2 * r + 1).pow(2));
    for (c, o) in image.chunks(s * s).zip(out.chunks_mut(s * s)) {
        for y in 0..s {
            for x in 0..s {
                window.clear();
                for yy in y.saturating_sub(r)..=(y + r).min(s - 1) {
                    window.extend_from_slice(
                        &c[yy * s + x.saturating_sub(r)..=yy * s + (x + r).min(s - 1)],
                    );
                }
                let mid = window.len() / 2;
                window.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
                o[y * s + x] = window[mid];
            }
        }
    }
    out
}

impl Model {
    /// The saliency map of one frame with the arm at `theta`, gradient times input.
    pub fn saliency(&self, image: &[f32], theta: &[f32]) -> Result<Vec<f32>> {
        self.saliency_with(image, theta, &SaliencyParams::paper())
    }

    /// The map of one input image by `params`' method, before any pixels are left out,
    /// scaled to sum to 1.
    pub fn saliency_with(
        &self,
        image: &[f32],
        theta: &[f32],
        params: &SaliencyParams,
    ) -> Result<Vec<f32>> {
        let s = INPUT_SIZE;
        let per_pixel = match params.method {
            SaliencyMethod::GradientTimesInput => {
                let g = self.input_gradient(image, theta)?;
                (0..s * s)
                    .map(|i| {
                        (0..3)
                            .map(|c| (g[c * s * s + i] * image[c * s * s + i]).abs())
                            .sum()
                    })
                    .collect::<Vec<f32>>()
            }
            SaliencyMethod::IntegratedGradients {
                steps,
                median_radius,
            } => {
                let base = median_filtered(image, s, median_radius);
                let mut mean = vec![0f32; image.len()];
                for k in 0..steps {
                    let a = (k as f32 + 0.5) / steps as f32;
                    let x: Vec<f32> = image
                        .iter()
                        .zip(&base)
                        .map(|(&x, &b)| b + a * (x - b))
                        .collect();
                    for (m, g) in mean.iter_mut().zip(self.input_gradient(&x, theta)?) {
                        *m += g / steps as f32;
                    }
                }
                (0..s * s)
                    .map(|i| {
                        (0..3)
                            .map(|c| {
                                let j = c * s * s + i;
                                (mean[j] * (image[j] - base[j])).abs()
                            })
                            .sum()
                    })
                    .collect()
            }
        };
        Ok(normalised(per_pixel))
    }

    /// ∂(½ Σ_j û_j²)/∂I of one input image (û the normalised predicted velocity).
    fn input_gradient(&self, image: &[f32], theta: &[f32]) -> Result<Vec<f32>> {
        let s = INPUT_SIZE;
        let x = Var::from_tensor(&Tensor::from_vec(
            image.to_vec(),
            (1, 3, s, s),
            self.device(),
        )?)?;
        let th = Tensor::from_vec(self.theta_input(theta), (1, theta.len()), self.device())?;
        let out = self.forward(x.as_tensor(), &th)?;
        let objective = (out.sqr()?.sum_all()? * 0.5)?;
        let grads = objective.backward()?;
        let g = grads
            .get(&x)
            .ok_or_else(|| anyhow!("no gradient reached the image"))?;
        Ok(g.flatten_all()?.to_vec1()?)
    }

    /// The map of frame `frame` of `demo`, the arm at the joint sample nearest it, by
    /// `params`: with the arm's own pixels (forward kinematics through the camera) left
    /// out when asked and the demo has a robot model and camera.
    pub fn frame_saliency(
        &self,
        demo: &Demo,
        frame: &crate::log::Frame,
        params: &SaliencyParams,
    ) -> Result<Vec<f32>> {
        let q = demo.position(nearest_sample(demo, frame.time));
        let theta: Vec<f32> = q.iter().map(|&x| x as f32).collect();
        let arm = if self.meta.arm_erased || params.leave_out_arm {
            super::arm_mask(demo, q)
        } else {
            None
        };
        let mut image = image_input(frame);
        if let (true, Some(arm)) = (self.meta.arm_erased, &arm) {
            super::paint_out(arm, &mut image);
        }
        let mut map = self.saliency_with(&image, &theta, params)?;
        if let (true, Some(arm)) = (params.leave_out_arm, &arm) {
            map.iter_mut()
                .zip(arm)
                .filter(|(_, a)| **a)
                .for_each(|(m, _)| *m = 0.0);
            map = normalised(map);
        }
        Ok(map)
    }

    /// Maps for every frame of a demo; `progress(done, total)` as they are made.
    pub fn saliency_of(
        &self,
        demo: &Demo,
        params: &SaliencyParams,
        progress: impl FnMut(usize, usize),
    ) -> Result<SaliencyMaps> {
        let mut maps = Vec::with_capacity(demo.images.len());
        self.saliency_each(demo, params, progress, |stamp, map| {
            maps.push((stamp, map));
            Ok(())
        })?;
        Ok(SaliencyMaps {
            width: INPUT_SIZE,
            height: INPUT_SIZE,
            maps,
        })
    }

    /// The map of every frame in time order, handed to `each` as it is made. Frames go
    /// through the network in batches, batches on every core; a
    /// frame's map is the same whatever the number of cores.
    pub fn saliency_each(
        &self,
        demo: &Demo,
        params: &SaliencyParams,
        progress: impl FnMut(usize, usize),
        each: impl FnMut(u64, Vec<f32>) -> Result<()>,
    ) -> Result<()> {
        if demo.images.is_empty() {
            bail!("the log has no camera images, so there is nothing to take saliency of");
        }
        if demo.joint_names != self.meta.joints {
            bail!(
                "the model was trained on joints {:?}, the log models {:?}",
                self.meta.joints,
                demo.joint_names
            );
        }
        let frames: Vec<usize> = (0..demo.images.len()).collect();
        self.saliency_frames(demo, &frames, params, progress, each)
    }

    /// [`Model::saliency_each`] over the frames listed (indices into the demo's images,
    /// in time order): the maps of a log still being recorded are made as its frames
    /// land. A frame's map depends only on its image and the joint state nearest it.
    pub fn saliency_frames(
        &self,
        demo: &Demo,
        frames: &[usize],
        params: &SaliencyParams,
        mut progress: impl FnMut(usize, usize),
        mut each: impl FnMut(u64, Vec<f32>) -> Result<()>,
    ) -> Result<()> {
        use rayon::prelude::*;
        if demo.joint_names != self.meta.joints {
            bail!(
                "the model was trained on joints {:?}, the log models {:?}",
                self.meta.joints,
                demo.joint_names
            );
        }
        let total = frames.len();
        // Rounds of a few frames per core, so decoded frames in flight stay bounded.
        let round = FRAMES_PER_ROUND_PER_CORE * rayon::current_num_threads().max(1);
        for first in (0..total).step_by(round) {
            let last = (first + round).min(total);
            let done: Vec<Result<(u64, Vec<f32>)>> = frames[first..last]
                .par_iter()
                .map(|&i| {
                    let f = demo.images.frame(i)?;
                    Ok((f.stamp_ns, self.frame_saliency(demo, &f, params)?))
                })
                .collect();
            for map in done {
                let (stamp, map) = map?;
                each(stamp, map)?;
            }
            progress(last, total);
        }
        Ok(())
    }
}

/// Write maps as an MCAP file with one 32FC1 Image channel.
pub fn write_saliency(path: &Path, maps: &SaliencyMaps, frame_id: &str) -> Result<()> {
    let mut w = SaliencyWriter::create(path, frame_id)?;
    for (stamp, map) in &maps.maps {
        w.push(*stamp, maps.width, maps.height, map)?;
    }
    w.finish()
}

/// A saliency sidecar written one map at a time.
pub struct SaliencyWriter {
    w: mcap::Writer<std::io::BufWriter<std::fs::File>>,
    channel: u16,
    sequence: u32,
    frame_id: String,
}

impl SaliencyWriter {
    pub fn create(path: &Path, frame_id: &str) -> Result<Self> {
        let file = std::fs::File::create(path)
            .with_context(|| format!("cannot create {}", path.display()))?;
        let mut w = mcap::WriteOptions::new()
            .profile("ros2")
            .library(format!("funnel {}", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            .create(std::io::BufWriter::new(file))?;
        let sid = w.add_schema(
            ros::IMAGE,
            "ros2msg",
            ros::schema_text(ros::IMAGE).expect("known").as_bytes(),
        )?;
        let channel = w.add_channel(sid, SALIENCY_TOPIC, "cdr", &Default::default())?;
        Ok(SaliencyWriter {
            w,
            channel,
            sequence: 0,
            frame_id: frame_id.into(),
        })
    }

    pub fn push(&mut self, stamp: u64, width: usize, height: usize, map: &[f32]) -> Result<()> {
        let img = ros::Image {
            header: ros::Header {
                stamp: ros::Time::from_nanos(stamp),
                frame_id: self.frame_id.clone(),
            },
            height: height as u32,
            width: width as u32,
            encoding: "32FC1".into(),
            is_bigendian: 0,
            step: width as u32 * 4,
            data: map.iter().flat_map(|v| v.to_le_bytes()).collect(),
        };
        self.sequence += 1;
        let h = mcap::records::MessageHeader {
            channel_id: self.channel,
            sequence: self.sequence,
            log_time: stamp,
            publish_time: stamp,
        };
        self.w.write_to_known_channel(&h, &ros::encode(&img))?;
        Ok(())
    }

    /// Write the summary and flush: without this the file is not a finished MCAP.
    pub fn finish(mut self) -> Result<()> {
        self.w.finish()?;
        Ok(())
    }
}

/// Read 32FC1 saliency maps from `topic` of an MCAP file (a sidecar, or the log itself).
pub fn read_saliency(path: &Path, topic: &str) -> Result<SaliencyMaps> {
    let mut out = SaliencyMaps::default();
    read_saliency_each(path, topic, |stamp, w, h, map| {
        if !out.maps.is_empty() && (out.width, out.height) != (w, h) {
            bail!(
                "{topic}: a {w}x{h} map among {}x{} ones",
                out.width,
                out.height
            );
        }
        (out.width, out.height) = (w, h);
        out.maps.push((stamp, map));
        Ok(())
    })?;
    out.maps.sort_by_key(|m| m.0);
    Ok(out)
}

/// Each 32FC1 map on `topic` in file order, with its stamp and size, one at a time.
pub fn read_saliency_each(
    path: &Path,
    topic: &str,
    mut each: impl FnMut(u64, usize, usize, Vec<f32>) -> Result<()>,
) -> Result<()> {
    let log = LogData::open(path)?;
    let mut found = false;
    let cat = mcap_scan::scan(
        &log,
        |m| m.topic == topic,
        |_, h, data, _| {
            found = true;
            let m: ros::Image = ros::decode(data, ros::IMAGE).map_err(|e| anyhow!(e))?;
            if m.encoding != "32FC1" {
                bail!(
                    "{topic}: saliency maps must be 32FC1 images, found '{}'",
                    m.encoding
                );
            }
            let (w, hgt) = (m.width as usize, m.height as usize);
            if m.data.len() < w * hgt * 4 || w == 0 || hgt == 0 {
                bail!(
                    "{topic}: a {w}x{hgt} map needs {} bytes, has {}",
                    w * hgt * 4,
                    m.data.len()
                );
            }
            let big = m.is_bigendian != 0;
            let map: Vec<f32> = m.data[..w * hgt * 4]
                .chunks_exact(4)
                .map(|b| {
                    let b = [b[0], b[1], b[2], b[3]];
                    let v = if big {
                        f32::from_be_bytes(b)
                    } else {
                        f32::from_le_bytes(b)
                    };
                    if v.is_finite() {
                        v.max(0.0)
                    } else {
                        0.0
                    }
                })
                .collect();
            let stamp = if m.header.stamp.as_nanos() > 0 {
                m.header.stamp.as_nanos() as u64
            } else {
                h.log_time
            };
            each(stamp, w, hgt, map)
        },
    )
    .with_context(|| format!("reading saliency from {}", path.display()))?;
    if !found {
        bail!(
            "{} has no saliency channel '{topic}' (topics: {})",
            path.display(),
            cat.channels.keys().cloned().collect::<Vec<_>>().join(", ")
        );
    }
    Ok(())
}

/// How far past the arm's drawn outline its pixels are left out, in input pixels.
pub(crate) const ARM_EDGE_PX: usize = 1;

/// The median window that paints the arm out of an image (the arm is up to 3 input
/// pixels thick, so a 7 x 7 window has more table than arm at every arm pixel).
pub(crate) const ERASE_MEDIAN_RADIUS: usize = 3;

/// A square mask of side `s` grown by `r` pixels (a square neighbourhood).
pub(crate) fn dilated(mask: &[bool], s: usize, r: usize) -> Vec<bool> {
    if r == 0 {
        return mask.to_vec();
    }
    let grow = |m: &[bool], horizontal: bool| -> Vec<bool> {
        (0..s * s)
            .map(|i| {
                let (y, x) = (i / s, i % s);
                let c = if horizontal { x } else { y };
                (c.saturating_sub(r)..=(c + r).min(s - 1)).any(|k| {
                    if horizontal {
                        m[y * s + k]
                    } else {
                        m[k * s + x]
                    }
                })
            })
            .collect()
    };
    grow(&grow(mask, true), false)
}

/// A map scaled to sum to 1 (left as it is when it sums to nothing).
fn normalised(mut map: Vec<f32>) -> Vec<f32> {
    let total: f32 = map.iter().sum();
    if total > 0.0 && total.is_finite() {
        map.iter_mut().for_each(|v| *v /= total);
    }
    map
}
