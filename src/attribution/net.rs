//! The network: three strided convolutions over a 64x64 image, the joint state joined
//! after them, two dense layers out to one velocity per joint. Leaky ReLUs, because with
//! plain ReLUs and a large learning rate units died and input gradients (the saliency)
//! went to zero.

use anyhow::{bail, Result};
use candle_core::{DType, Device, Tensor};
use candle_nn::{Conv2d, Conv2dConfig, Linear, Module, VarBuilder, VarMap};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Side of the square input image, pixels.
pub const INPUT_SIZE: usize = 64;
const LEAK: f64 = 0.01;

/// What a model file needs besides its weights.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ModelMeta {
    pub architecture: String,
    pub input_size: usize,
    pub joints: Vec<String>,
    /// θ is fed as (θ − mean) / sd; the network predicts u / sd.
    pub theta_mean: Vec<f32>,
    pub theta_sd: Vec<f32>,
    pub velocity_sd: Vec<f32>,
    /// Training logs and their SHA-256 digests.
    pub training_logs: Vec<(String, String)>,
    pub pairs: usize,
    pub epochs: usize,
    pub learning_rate: f64,
    pub seed: u64,
    pub final_loss: f64,
    pub funnel_version: String,
    /// Trained on images with the arm painted out (`attribution::erase_arm`), so its
    /// inputs are painted the same way; models from before it have none.
    #[serde(default)]
    pub arm_erased: bool,
}

pub struct Model {
    pub meta: ModelMeta,
    varmap: VarMap,
    conv: [Conv2d; 3],
    dense: [Linear; 2],
    device: Device,
}

#[derive(Debug, Clone)]
pub struct TrainConfig {
    pub epochs: usize,
    pub learning_rate: f64,
    pub batch: usize,
    pub seed: u64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        // Adam at 1e-3 rather than the paper's 1e-2: at 1e-2 the loss diverged or units
        // died on these images (see dependency notes), and 1e-3 reaches a lower loss in
        // the same epochs.
        TrainConfig {
            epochs: 20,
            learning_rate: 1e-3,
            batch: 32,
            seed: 0,
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct TrainReport {
    pub epoch_losses: Vec<f64>,
    pub seconds: f64,
}

const ARCHITECTURE: &str =
    "conv5x5/2(3->16) lrelu, conv3x3/2(16->32) lrelu, conv3x3/2(32->32) lrelu, \
    concat theta, dense(2048+d->64) lrelu, dense(64->d); input 64x64 rgb";

impl Model {
    fn build(meta: ModelMeta) -> Result<Self> {
        let device = Device::Cpu;
        let varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, &device);
        let d = meta.joints.len();
        let cfg = |stride, padding| Conv2dConfig {
            stride,
            padding,
            ..Default::default()
        };
        let conv = [
            candle_nn::conv2d(3, 16, 5, cfg(2, 2), vb.pp("conv1"))?,
            candle_nn::conv2d(16, 32, 3, cfg(2, 1), vb.pp("conv2"))?,
            candle_nn::conv2d(32, 32, 3, cfg(2, 1), vb.pp("conv3"))?,
        ];
        let flat = 32 * (INPUT_SIZE / 8) * (INPUT_SIZE / 8);
        let dense = [
            candle_nn::linear(flat + d, 64, vb.pp("dense1"))?,
            candle_nn::linear(64, d, vb.pp("dense2"))?,
        ];
        Ok(Model {
            meta,
            varmap,
            conv,
            dense,
            device,
        })
    }

    /// Fresh weights from Funnel's own seeded RNG (He-normal), so that training is
    /// repeatable whatever candle's generator does.
    fn initialise(&self, seed: u64) -> Result<()> {
        crate::nets::he_initialise(&self.varmap, &self.device, seed ^ 0x1417)
    }

    pub fn forward(&self, images: &Tensor, theta: &Tensor) -> Result<Tensor> {
        let mut h = images.clone();
        for c in &self.conv {
            h = candle_nn::ops::leaky_relu(&c.forward(&h)?, LEAK)?;
        }
        let h = Tensor::cat(&[&h.flatten_from(1)?, theta], 1)?;
        let h = candle_nn::ops::leaky_relu(&self.dense[0].forward(&h)?, LEAK)?;
        Ok(self.dense[1].forward(&h)?)
    }

    pub fn device(&self) -> &Device {
        &self.device
    }

    /// A joint state as the network's input.
    pub fn theta_input(&self, theta: &[f32]) -> Vec<f32> {
        theta
            .iter()
            .zip(&self.meta.theta_mean)
            .zip(&self.meta.theta_sd)
            .map(|((x, m), s)| (x - m) / s)
            .collect()
    }

    /// `PATH.safetensors` and `PATH.json` for a model called PATH.
    pub fn files(path: &Path) -> (PathBuf, PathBuf) {
        let base = path.with_extension("");
        (
            base.with_extension("safetensors"),
            base.with_extension("json"),
        )
    }

    pub fn save(&self, path: &Path) -> Result<()> {
        let (weights, meta) = Model::files(path);
        crate::nets::save(&self.varmap, &weights, &meta, &self.meta)
    }

    pub fn load(path: &Path) -> Result<Self> {
        let (weights, meta_path) = Model::files(path);
        let meta: ModelMeta = crate::nets::load_meta(&meta_path, "Funnel model")?;
        if meta.input_size != INPUT_SIZE {
            bail!(
                "{}: input size {} (this Funnel builds {INPUT_SIZE})",
                meta_path.display(),
                meta.input_size
            );
        }
        let mut model = Model::build(meta)?;
        crate::nets::load_weights(&mut model.varmap, &weights)?;
        Ok(model)
    }
}

fn mean_sd(rows: &[&[f32]], d: usize) -> (Vec<f32>, Vec<f32>) {
    let n = rows.len().max(1) as f64;
    let mean: Vec<f64> = (0..d)
        .map(|j| rows.iter().map(|r| r[j] as f64).sum::<f64>() / n)
        .collect();
    let sd = (0..d)
        .map(|j| {
            ((rows
                .iter()
                .map(|r| (r[j] as f64 - mean[j]).powi(2))
                .sum::<f64>()
                / n)
                .sqrt()
                .max(1e-6)) as f32
        })
        .collect();
    (mean.iter().map(|&m| m as f32).collect(), sd)
}

/// Train on (image, θ, u) pairs with Adam (no weight decay) on mean squared error of the
/// normalised velocity; `progress(epoch, loss)` after each epoch.
pub fn train(
    pairs: &[super::Pair],
    joints: Vec<String>,
    training_logs: Vec<(String, String)>,
    cfg: &TrainConfig,
    mut progress: impl FnMut(usize, usize, f64),
) -> Result<(Model, TrainReport)> {
    if pairs.len() < 2 {
        bail!(
            "training needs at least 2 image/velocity pairs, found {}",
            pairs.len()
        );
    }
    let d = joints.len();
    let t0 = std::time::Instant::now();
    let (theta_mean, theta_sd) =
        mean_sd(&pairs.iter().map(|p| p.1.as_slice()).collect::<Vec<_>>(), d);
    let (_, velocity_sd) = mean_sd(&pairs.iter().map(|p| p.2.as_slice()).collect::<Vec<_>>(), d);
    let meta = ModelMeta {
        architecture: ARCHITECTURE.into(),
        input_size: INPUT_SIZE,
        joints,
        theta_mean,
        theta_sd,
        velocity_sd,
        training_logs,
        pairs: pairs.len(),
        epochs: cfg.epochs,
        learning_rate: cfg.learning_rate,
        seed: cfg.seed,
        final_loss: f64::NAN,
        funnel_version: env!("CARGO_PKG_VERSION").into(),
        arm_erased: false,
    };
    let mut model = Model::build(meta)?;
    model.initialise(cfg.seed)?;
    let s = INPUT_SIZE;
    let schedule = crate::nets::Schedule {
        epochs: cfg.epochs,
        learning_rate: cfg.learning_rate,
        batch: cfg.batch,
        seed: cfg.seed,
    };
    let model_ref = &model;
    let losses = crate::nets::fit_on_cores(
        "the end-to-end network",
        &model.varmap,
        pairs.len(),
        schedule,
        |part, whole| {
            let model = model_ref;
            let b = part.len();
            let img: Vec<f32> = part
                .iter()
                .flat_map(|&i| pairs[i].0.iter().copied())
                .collect();
            let th: Vec<f32> = part
                .iter()
                .flat_map(|&i| model.theta_input(&pairs[i].1))
                .collect();
            let u: Vec<f32> = part
                .iter()
                .flat_map(|&i| {
                    let sd = &model.meta.velocity_sd;
                    pairs[i]
                        .2
                        .iter()
                        .zip(sd)
                        .map(|(u, s)| u / s)
                        .collect::<Vec<_>>()
                })
                .collect();
            let img = Tensor::from_vec(img, (b, 3, s, s), &model.device)?;
            let th = Tensor::from_vec(th, (b, d), &model.device)?;
            let u = Tensor::from_vec(u, (b, d), &model.device)?;
            // This part's share of the batch's mean squared error.
            Ok(((model.forward(&img, &th)? - u)?.sqr()?.sum_all()? / (whole * d) as f64)?)
        },
        &mut progress,
    )?;
    model.meta.final_loss = losses.last().copied().unwrap_or(f64::NAN);
    Ok((
        model,
        TrainReport {
            epoch_losses: losses,
            seconds: t0.elapsed().as_secs_f64(),
        },
    ))
}
