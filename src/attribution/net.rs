//! The network: three strided convolutions over a 64x64 image, the joint state joined
//! after them, two dense layers out to one velocity per joint. Leaky ReLUs, because with
//! plain ReLUs and a large learning rate units died and input gradients (the saliency)
//! went to zero.

use anyhow::{bail, Context, Result};
use candle_core::{DType, Device, Tensor, Var};
use candle_nn::{Conv2d, Conv2dConfig, Linear, Module, Optimizer, VarBuilder, VarMap};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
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
        he_initialise(&self.varmap, &self.device, seed ^ 0x1417)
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
        self.varmap
            .save(&weights)
            .with_context(|| format!("cannot write {}", weights.display()))?;
        std::fs::write(&meta, serde_json::to_string_pretty(&self.meta)?)
            .with_context(|| format!("cannot write {}", meta.display()))?;
        Ok(())
    }

    pub fn load(path: &Path) -> Result<Self> {
        let (weights, meta_path) = Model::files(path);
        let text = std::fs::read_to_string(&meta_path)
            .with_context(|| format!("cannot read model metadata {}", meta_path.display()))?;
        let meta: ModelMeta = serde_json::from_str(&text)
            .with_context(|| format!("{}: not Funnel model metadata", meta_path.display()))?;
        if meta.input_size != INPUT_SIZE {
            bail!(
                "{}: input size {} (this Funnel builds {INPUT_SIZE})",
                meta_path.display(),
                meta.input_size
            );
        }
        let mut model = Model::build(meta)?;
        model
            .varmap
            .load(&weights)
            .with_context(|| format!("cannot load weights {}", weights.display()))?;
        Ok(model)
    }
}

/// He-normal weights and zero biases from a seeded RNG, variables in name order.
pub(crate) fn he_initialise(varmap: &VarMap, device: &Device, seed: u64) -> Result<()> {
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(seed);
    let data = varmap.data().lock().unwrap();
    let mut names: Vec<&String> = data.keys().collect();
    names.sort();
    for name in names {
        let var = &data[name];
        let dims = var.dims().to_vec();
        let count: usize = dims.iter().product();
        let values: Vec<f32> = if name.ends_with("bias") {
            vec![0.0; count]
        } else {
            let fan_in: usize = dims[1..].iter().product();
            let normal = Normal::new(0.0, (2.0 / fan_in.max(1) as f64).sqrt()).unwrap();
            (0..count).map(|_| normal.sample(&mut rng) as f32).collect()
        };
        var.set(&Tensor::from_vec(values, dims, device)?)?;
    }
    Ok(())
}

/// The mean loss of an epoch's batches, or an error naming `what` when it diverged.
pub(crate) fn epoch_loss(what: &str, total: f64, batches: usize, epoch: usize) -> Result<f64> {
    let mean = total / batches.max(1) as f64;
    if !mean.is_finite() {
        bail!(
            "{what}: training diverged at epoch {} (loss {mean}); try a lower learning rate",
            epoch + 1
        );
    }
    Ok(mean)
}

/// Adam without weight decay over every variable, in name order.
pub(crate) fn adam(varmap: &VarMap, learning_rate: f64) -> Result<candle_nn::AdamW> {
    let mut vars: Vec<(String, Var)> = varmap
        .data()
        .lock()
        .unwrap()
        .iter()
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect();
    vars.sort_by(|a, b| a.0.cmp(&b.0));
    Ok(candle_nn::AdamW::new(
        vars.into_iter().map(|v| v.1).collect(),
        candle_nn::ParamsAdamW {
            lr: learning_rate,
            weight_decay: 0.0,
            ..Default::default()
        },
    )?)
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
    };
    let mut model = Model::build(meta)?;
    model.initialise(cfg.seed)?;
    let mut opt = adam(&model.varmap, cfg.learning_rate)?;
    let s = INPUT_SIZE;
    let mut order: Vec<usize> = (0..pairs.len()).collect();
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(cfg.seed);
    let mut losses = Vec::new();
    for epoch in 0..cfg.epochs {
        order.shuffle(&mut rng);
        let (mut total, mut batches) = (0.0, 0);
        for batch in order.chunks(cfg.batch) {
            let b = batch.len();
            let img: Vec<f32> = batch
                .iter()
                .flat_map(|&i| pairs[i].0.iter().copied())
                .collect();
            let th: Vec<f32> = batch
                .iter()
                .flat_map(|&i| model.theta_input(&pairs[i].1))
                .collect();
            let u: Vec<f32> = batch
                .iter()
                .flat_map(|&i| {
                    pairs[i]
                        .2
                        .iter()
                        .zip(&model.meta.velocity_sd)
                        .map(|(u, s)| u / s)
                        .collect::<Vec<_>>()
                })
                .collect();
            let img = Tensor::from_vec(img, (b, 3, s, s), &model.device)?;
            let th = Tensor::from_vec(th, (b, d), &model.device)?;
            let u = Tensor::from_vec(u, (b, d), &model.device)?;
            let loss = (model.forward(&img, &th)? - u)?.sqr()?.mean_all()?;
            opt.backward_step(&loss)?;
            total += loss.to_scalar::<f32>()? as f64;
            batches += 1;
        }
        let mean = epoch_loss("the end-to-end network", total, batches, epoch)?;
        losses.push(mean);
        progress(epoch + 1, cfg.epochs, mean);
    }
    model.meta.final_loss = losses.last().copied().unwrap_or(f64::NAN);
    Ok((
        model,
        TrainReport {
            epoch_losses: losses,
            seconds: t0.elapsed().as_secs_f64(),
        },
    ))
}
