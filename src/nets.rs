//! What Funnel's candle networks share (the end-to-end network of the attribution prior,
//! the keypoint and the paper's grounding networks): seeded He initialisation, Adam over
//! every variable in name order, one training loop over shuffled batches (a batch's
//! halves on two cores for losses that draw nothing), and saving and
//! loading weights (safetensors) with their metadata (JSON).

use anyhow::{bail, Context, Result};
use candle_core::{Device, Tensor, Var};
use candle_nn::{Optimizer, VarMap};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{de::DeserializeOwned, Deserialize, Serialize};
use std::path::Path;

/// How a grounding network was trained: kept in its metadata.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct TrainingMeta {
    /// The run whose symbols were grounded.
    pub run_id: String,
    pub images: usize,
    pub epochs: usize,
    pub learning_rate: f64,
    pub seed: u64,
    pub epoch_losses: Vec<f64>,
    pub seconds: f64,
    pub funnel_version: String,
}

/// He-normal weights and zero biases from a seeded RNG, variables in name order.
pub fn he_initialise(varmap: &VarMap, device: &Device, seed: u64) -> Result<()> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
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

/// Adam without weight decay over every variable, in name order.
fn adam(varmap: &VarMap, learning_rate: f64) -> Result<candle_nn::AdamW> {
    let mut vars: Vec<(String, Var)> = varmap
        .data()
        .lock()
        .unwrap()
        .iter()
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect();
    vars.sort_by(|a, b| a.0.cmp(&b.0));
    let params = candle_nn::ParamsAdamW {
        lr: learning_rate,
        weight_decay: 0.0,
        ..Default::default()
    };
    Ok(candle_nn::AdamW::new(
        vars.into_iter().map(|v| v.1).collect(),
        params,
    )?)
}

/// One training run's settings.
#[derive(Debug, Clone, Copy)]
pub struct Schedule {
    pub epochs: usize,
    pub learning_rate: f64,
    pub batch: usize,
    /// Seeds the shuffling (and whatever the loss draws).
    pub seed: u64,
}

/// Train the variables of `varmap` with Adam: each epoch shuffles the `examples` indices
/// and takes them in batches; `loss(batch, rng)` is the batch's loss. Returns each
/// epoch's mean loss, and fails naming `what` when the loss diverges;
/// `progress(epoch, epochs, loss)` after each epoch.
pub fn fit(
    what: &str,
    varmap: &VarMap,
    examples: usize,
    schedule: Schedule,
    mut loss: impl FnMut(&[usize], &mut Xoshiro256PlusPlus) -> Result<Tensor>,
    progress: impl FnMut(usize, usize, f64),
) -> Result<Vec<f64>> {
    let mut opt = adam(varmap, schedule.learning_rate)?;
    epochs(what, examples, schedule, progress, |batch, rng| {
        let l = loss(batch, rng)?;
        opt.backward_step(&l)?;
        Ok(l.to_scalar::<f32>()? as f64)
    })
}

/// [`fit`] for a loss that draws nothing, with each batch's gradient computed on two
/// cores: the batch is split in halves, `loss(part, batch_len)` is a half's share of the
/// batch's mean loss (its sum divided by the whole batch's size), and the halves'
/// gradients are summed before Adam's step. Candle's backward pass of these small
/// networks keeps one core busy, so the halves run side by side.
pub fn fit_on_cores(
    what: &str,
    varmap: &VarMap,
    examples: usize,
    schedule: Schedule,
    loss: impl Fn(&[usize], usize) -> Result<Tensor> + Sync,
    progress: impl FnMut(usize, usize, f64),
) -> Result<Vec<f64>> {
    let mut opt = adam(varmap, schedule.learning_rate)?;
    let part = |part: &[usize], whole: usize| -> Result<(f64, candle_core::backprop::GradStore)> {
        let l = loss(part, whole)?;
        Ok((l.to_scalar::<f32>()? as f64, l.backward()?))
    };
    epochs(what, examples, schedule, progress, |batch, _| {
        let (first, second) = batch.split_at(batch.len().div_ceil(2));
        let (l, grads) = if second.is_empty() {
            part(first, batch.len())?
        } else {
            let (a, b) = rayon::join(|| part(first, batch.len()), || part(second, batch.len()));
            let ((la, mut grads), (lb, gb)) = (a?, b?);
            grads.extend(gb)?;
            (la + lb, grads)
        };
        opt.step(&grads)?;
        Ok(l)
    })
}

/// The epochs of a training run: each shuffles the examples' indices with the schedule's
/// seeded RNG and hands them to `step(batch, rng)` in batches, which takes an optimiser
/// step and returns the batch's loss; each epoch's mean loss, failing on divergence.
fn epochs(
    what: &str,
    examples: usize,
    schedule: Schedule,
    mut progress: impl FnMut(usize, usize, f64),
    mut step: impl FnMut(&[usize], &mut Xoshiro256PlusPlus) -> Result<f64>,
) -> Result<Vec<f64>> {
    let mut order: Vec<usize> = (0..examples).collect();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(schedule.seed);
    let mut losses = Vec::with_capacity(schedule.epochs);
    for epoch in 0..schedule.epochs {
        order.shuffle(&mut rng);
        let (mut total, mut batches) = (0.0, 0);
        for batch in order.chunks(schedule.batch.max(1)) {
            total += step(batch, &mut rng)?;
            batches += 1;
        }
        let mean = total / batches.max(1) as f64;
        if !mean.is_finite() {
            bail!(
                "{what}: training diverged at epoch {} (loss {mean}); try a lower learning rate",
                epoch + 1
            );
        }
        losses.push(mean);
        progress(epoch + 1, schedule.epochs, mean);
    }
    Ok(losses)
}

/// Write the weights and the metadata beside them.
pub fn save(
    varmap: &VarMap,
    weights: &Path,
    meta_path: &Path,
    meta: &impl Serialize,
) -> Result<()> {
    if let Some(dir) = weights.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    varmap
        .save(weights)
        .with_context(|| format!("cannot write {}", weights.display()))?;
    std::fs::write(meta_path, serde_json::to_string_pretty(meta)?)
        .with_context(|| format!("cannot write {}", meta_path.display()))?;
    Ok(())
}

/// Read a network's metadata (`what` names the kind of network in errors).
pub fn load_meta<M: DeserializeOwned>(meta_path: &Path, what: &str) -> Result<M> {
    let text = std::fs::read_to_string(meta_path)
        .with_context(|| format!("cannot read {what} metadata {}", meta_path.display()))?;
    serde_json::from_str(&text)
        .with_context(|| format!("{}: not {what} metadata", meta_path.display()))
}

/// Load weights into a network built from its metadata.
pub fn load_weights(varmap: &mut VarMap, weights: &Path) -> Result<()> {
    varmap
        .load(weights)
        .with_context(|| format!("cannot load weights {}", weights.display()))
}
