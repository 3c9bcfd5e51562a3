//! The perception network of one controller symbol (paper, Symbol grounding): four strided
//! convolutions and two dense layers from a 64x64 image to that controller's goal θd,
//! trained on mean squared error of the normalised goal.

use crate::attribution::INPUT_SIZE;
use anyhow::{bail, Result};
use candle_core::{DType, Device, Tensor};
use candle_nn::{Conv2d, Conv2dConfig, Linear, Module, VarBuilder, VarMap};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

const LEAK: f64 = 0.01;
const ARCHITECTURE: &str = "coordinate channels (x, y), conv5x5/2(5->16) lrelu, conv3x3/2(16->32) lrelu, conv3x3/2(32->32) lrelu, \
    conv3x3/2(32->64) lrelu, dense(1024->64) lrelu, dense(64->d); input 64x64 rgb; output (goal - mean) / sd";

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct GroundingMeta {
    pub architecture: String,
    pub input_size: usize,
    pub symbol: usize,
    pub joints: Vec<String>,
    pub goal_mean: Vec<f32>,
    pub goal_sd: Vec<f32>,
    /// The run the symbol came from, and how the network was trained.
    #[serde(flatten)]
    pub training: crate::nets::TrainingMeta,
}

pub struct GroundingNet {
    pub meta: GroundingMeta,
    varmap: VarMap,
    conv: [Conv2d; 4],
    dense: [Linear; 2],
    device: Device,
}

/// Training settings: the attribution network's, with defaults of its own.
pub type NetTraining = crate::attribution::TrainConfig;

/// 12 epochs of Adam at 2e-3: with coordinate channels the loss is down to ~0.005 by
/// then, and more epochs only fit the training images closer (25 epochs: 39 px on test
/// scenes against 10).
pub fn training_defaults() -> NetTraining {
    NetTraining {
        epochs: 12,
        learning_rate: 2e-3,
        batch: 32,
        seed: 0,
    }
}

impl GroundingNet {
    fn build(meta: GroundingMeta) -> Result<Self> {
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
            candle_nn::conv2d(5, 16, 5, cfg(2, 2), vb.pp("conv1"))?,
            candle_nn::conv2d(16, 32, 3, cfg(2, 1), vb.pp("conv2"))?,
            candle_nn::conv2d(32, 32, 3, cfg(2, 1), vb.pp("conv3"))?,
            candle_nn::conv2d(32, 64, 3, cfg(2, 1), vb.pp("conv4"))?,
        ];
        let flat = 64 * (INPUT_SIZE / 16) * (INPUT_SIZE / 16);
        let dense = [
            candle_nn::linear(flat, 64, vb.pp("dense1"))?,
            candle_nn::linear(64, d, vb.pp("dense2"))?,
        ];
        Ok(GroundingNet {
            meta,
            varmap,
            conv,
            dense,
            device,
        })
    }

    fn initialise(&self, seed: u64) -> Result<()> {
        crate::nets::he_initialise(&self.varmap, &self.device, seed ^ 0x6a0d)
    }

    fn forward(&self, images: &Tensor) -> Result<Tensor> {
        // Two channels holding each pixel's x and y (CoordConv): regressing a position
        // from convolutions alone is slow to learn, since they cannot see where they are.
        let (b, s) = (images.dims()[0], INPUT_SIZE);
        let ramp: Vec<f32> = (0..s).map(|i| (i as f32 + 0.5) / s as f32 - 0.5).collect();
        let xs: Vec<f32> = (0..s * s).map(|i| ramp[i % s]).collect();
        let ys: Vec<f32> = (0..s * s).map(|i| ramp[i / s]).collect();
        let coords = Tensor::from_vec([xs, ys].concat(), (1, 2, s, s), &self.device)?
            .repeat((b, 1, 1, 1))?;
        let mut h = Tensor::cat(&[images, &coords], 1)?;
        for c in &self.conv {
            h = candle_nn::ops::leaky_relu(&c.forward(&h)?, LEAK)?;
        }
        let h = candle_nn::ops::leaky_relu(&self.dense[0].forward(&h.flatten_from(1)?)?, LEAK)?;
        Ok(self.dense[1].forward(&h)?)
    }

    /// The goal θd the network reads off one image (as [`crate::attribution::image_input`]).
    pub fn predict(&self, image: &[f32]) -> Result<Vec<f64>> {
        let s = INPUT_SIZE;
        let x = Tensor::from_vec(image.to_vec(), (1, 3, s, s), &self.device)?;
        let out: Vec<f32> = self.forward(&x)?.flatten_all()?.to_vec1()?;
        Ok(out
            .iter()
            .zip(&self.meta.goal_mean)
            .zip(&self.meta.goal_sd)
            .map(|((y, m), sd)| (y * sd + m) as f64)
            .collect())
    }

    pub fn files(dir: &Path, symbol: usize) -> (PathBuf, PathBuf) {
        (
            dir.join(format!("symbol{symbol}.safetensors")),
            dir.join(format!("symbol{symbol}.json")),
        )
    }

    pub fn save(&self, dir: &Path) -> Result<()> {
        let (w, m) = Self::files(dir, self.meta.symbol);
        crate::nets::save(&self.varmap, &w, &m, &self.meta)
    }

    pub fn load(dir: &Path, symbol: usize) -> Result<Self> {
        let (w, m) = Self::files(dir, symbol);
        let meta: GroundingMeta = crate::nets::load_meta(&m, "a Funnel grounding model's")?;
        if meta.input_size != INPUT_SIZE || meta.symbol != symbol {
            bail!(
                "{}: input size {} symbol {} (expected {INPUT_SIZE}, {symbol})",
                m.display(),
                meta.input_size,
                meta.symbol
            );
        }
        let mut net = Self::build(meta)?;
        crate::nets::load_weights(&mut net.varmap, &w)?;
        Ok(net)
    }
}

/// Train one symbol's network on (image, goal) examples; `progress(epoch, epochs, loss)`.
pub fn train(
    examples: &[(Vec<f32>, Vec<f64>)],
    symbol: usize,
    joints: Vec<String>,
    run_id: &str,
    cfg: &NetTraining,
    mut progress: impl FnMut(usize, usize, f64),
) -> Result<GroundingNet> {
    if examples.len() < 2 {
        bail!(
            "grounding symbol {symbol} needs at least 2 training images, found {}",
            examples.len()
        );
    }
    let t0 = std::time::Instant::now();
    let d = joints.len();
    let n = examples.len() as f64;
    let mean: Vec<f64> = (0..d)
        .map(|j| examples.iter().map(|e| e.1[j]).sum::<f64>() / n)
        .collect();
    let sd: Vec<f64> = (0..d)
        .map(|j| {
            (examples
                .iter()
                .map(|e| (e.1[j] - mean[j]).powi(2))
                .sum::<f64>()
                / n)
                .sqrt()
                .max(1e-4)
        })
        .collect();
    let meta = GroundingMeta {
        architecture: ARCHITECTURE.into(),
        input_size: INPUT_SIZE,
        symbol,
        joints,
        goal_mean: mean.iter().map(|&x| x as f32).collect(),
        goal_sd: sd.iter().map(|&x| x as f32).collect(),
        training: crate::nets::TrainingMeta {
            run_id: run_id.into(),
            images: examples.len(),
            epochs: cfg.epochs,
            learning_rate: cfg.learning_rate,
            seed: cfg.seed,
            epoch_losses: vec![],
            seconds: 0.0,
            funnel_version: env!("CARGO_PKG_VERSION").into(),
        },
    };
    let mut net = GroundingNet::build(meta)?;
    net.initialise(cfg.seed ^ symbol as u64)?;
    let s = INPUT_SIZE;
    let schedule = crate::nets::Schedule {
        epochs: cfg.epochs,
        learning_rate: cfg.learning_rate,
        batch: cfg.batch,
        seed: cfg.seed ^ (symbol as u64) << 8,
    };
    let losses = crate::nets::fit(
        &format!("grounding symbol {symbol}"),
        &net.varmap,
        examples.len(),
        schedule,
        |batch, _| {
            let b = batch.len();
            let img: Vec<f32> = batch
                .iter()
                .flat_map(|&i| examples[i].0.iter().copied())
                .collect();
            let (mean, sd) = (&mean, &sd);
            let y: Vec<f32> = batch
                .iter()
                .flat_map(|&i| (0..d).map(move |j| ((examples[i].1[j] - mean[j]) / sd[j]) as f32))
                .collect();
            let img = Tensor::from_vec(img, (b, 3, s, s), &net.device)?;
            let y = Tensor::from_vec(y, (b, d), &net.device)?;
            Ok((net.forward(&img)? - y)?.sqr()?.mean_all()?)
        },
        &mut progress,
    )?;
    net.meta.training.epoch_losses = losses;
    net.meta.training.seconds = t0.elapsed().as_secs_f64();
    Ok(net)
}
