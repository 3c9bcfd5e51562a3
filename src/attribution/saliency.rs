//! Gradient saliency: how strongly each pixel moves the network's output. The map of a
//! frame is Σ_c |I_c ∂(½ Σ_j û_j²)/∂I_c| (û the normalised predicted velocity; gradient
//! times input, summed over the three colour channels), scaled to sum to 1, at the
//! network's 64x64 input resolution, unsmoothed. Measured on held-out scenes, gradient
//! times input put 2-3x more of the mass on the objects than the plain gradient's
//! largest channel, and a 3x3 box smoothing spread objects of 3-4 pixels into the table. Maps are written as a sidecar MCAP channel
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

/// Frames per forward and backward pass. One: candle's backward pass of a convolution
/// also computes the kernel's gradient, by a convolution over the batch, and measured
/// here a batch of 16 cost 2.5x more per frame than frames one at a time on one core
/// (21 ms against 8.5 ms). Frames still run on every core, one per core at a time.
pub const SALIENCY_BATCH: usize = 1;

/// Maps with their frames' stamps.
type StampedMaps = Vec<(u64, Vec<f32>)>;

impl Model {
    /// The saliency map of one frame with the arm at `theta`.
    pub fn saliency(&self, image: &[f32], theta: &[f32]) -> Result<Vec<f32>> {
        Ok(self
            .saliency_batch(image, theta, 1)?
            .pop()
            .expect("one frame in, one map out"))
    }

    /// The maps of `count` frames at once: `images` holds their inputs one after
    /// another, `thetas` their arm angles. The objective sums over frames, and no frame's
    /// output depends on another's input, so each frame's gradient is its own.
    pub fn saliency_batch(
        &self,
        images: &[f32],
        thetas: &[f32],
        count: usize,
    ) -> Result<Vec<Vec<f32>>> {
        let s = INPUT_SIZE;
        let x = Var::from_tensor(&Tensor::from_vec(
            images.to_vec(),
            (count, 3, s, s),
            self.device(),
        )?)?;
        let d = thetas.len() / count.max(1);
        let th: Vec<f32> = thetas
            .chunks(d.max(1))
            .flat_map(|t| self.theta_input(t))
            .collect();
        let th = Tensor::from_vec(th, (count, d), self.device())?;
        let out = self.forward(x.as_tensor(), &th)?;
        let objective = (out.sqr()?.sum_all()? * 0.5)?;
        let grads = objective.backward()?;
        let g = grads
            .get(&x)
            .ok_or_else(|| anyhow!("no gradient reached the image"))?;
        let all: Vec<f32> = (g * x.as_tensor())?
            .abs()?
            .sum_keepdim(1)?
            .flatten_all()?
            .to_vec1()?;
        Ok(all
            .chunks(s * s)
            .map(|m| {
                let mut sm = m.to_vec();
                let total: f32 = sm.iter().sum();
                if total > 0.0 && total.is_finite() {
                    sm.iter_mut().for_each(|v| *v /= total);
                }
                sm
            })
            .collect())
    }

    /// Maps for every frame of a demo; `progress(done, total)` as they are made.
    pub fn saliency_of(
        &self,
        demo: &Demo,
        progress: impl FnMut(usize, usize),
    ) -> Result<SaliencyMaps> {
        let mut maps = Vec::with_capacity(demo.images.len());
        self.saliency_each(demo, progress, |stamp, map| {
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
    /// through the network [`SALIENCY_BATCH`] at a time, batches on every core; a
    /// frame's map is the same whatever the number of cores.
    pub fn saliency_each(
        &self,
        demo: &Demo,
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
        self.saliency_frames(demo, &frames, progress, each)
    }

    /// [`Model::saliency_each`] over the frames listed (indices into the demo's images,
    /// in time order): the maps of a log still being recorded are made as its frames
    /// land. A frame's map depends only on its image and the joint state nearest it.
    pub fn saliency_frames(
        &self,
        demo: &Demo,
        frames: &[usize],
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
        // Rounds of a few batches per core, so decoded frames in flight stay bounded.
        let round = SALIENCY_BATCH * 8 * rayon::current_num_threads().max(1);
        for first in (0..total).step_by(round) {
            let last = (first + round).min(total);
            let batches: Vec<&[usize]> = frames[first..last].chunks(SALIENCY_BATCH).collect();
            let done: Vec<Result<StampedMaps>> = batches
                .par_iter()
                .map(|frames| {
                    let (mut images, mut thetas, mut stamps) = (vec![], vec![], vec![]);
                    for &i in frames.iter() {
                        let f = demo.images.frame(i)?;
                        thetas.extend(
                            demo.position(nearest_sample(demo, f.time))
                                .iter()
                                .map(|&x| x as f32),
                        );
                        images.extend(image_input(&f));
                        stamps.push(f.stamp_ns);
                    }
                    let maps = self.saliency_batch(&images, &thetas, frames.len())?;
                    Ok(stamps.into_iter().zip(maps).collect())
                })
                .collect();
            for batch in done {
                for (stamp, map) in batch? {
                    each(stamp, map)?;
                }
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
