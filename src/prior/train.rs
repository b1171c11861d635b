//! Training per §9.3: MSE, Adam, validation on the last mechanisms, single-policy-type batches,
//! best-validation checkpoint.
//!
//! Two batching modes: `Reference` draws random batches of `batch_size` interactions and runs
//! the encoder on each interaction's image (the original), `Grouped` builds each batch from a
//! few mechanisms with all their interactions and encodes each image once per batch. Both give
//! the same loss for the same batch; Grouped is far cheaper per sample.

use super::PriorError;
use super::augment::{Augment, BoardSymmetry};
use super::dataset::Dataset;
use super::image_jitter::ImageJitter;
use super::keypoint_targets::{GeometryReadout, KeypointTargets, heatmap_loss, keypoint_loss};
use super::network::{NormTable, PriorNet, image_tensor};
use crate::action::PolicyType;
use crate::config::{ComputeDevice, Config, Schedule, TrainingConfig};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tch::nn::{Module, OptimizerConfig};
use tch::{Device, Kind, Tensor};

pub use crate::config::Batching;

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EpochLog {
    pub epoch: usize,
    pub train_loss: f64,
    pub validation_loss: f64,
    pub seconds: f64,
    pub samples: usize,
    /// Mean batch MSE of the auxiliary loss (displacement: m²; optimum: standardised units;
    /// NaN when neither `training.displacement_weight` nor `training.optimum_weight` is set).
    /// Named `displacement_loss` in the CSV of older runs.
    #[serde(alias = "displacement_loss")]
    pub auxiliary_loss: f64,
    /// Mean batch keypoint loss (`training.keypoint_weight`; keypoint units², NaN when off).
    #[serde(default = "not_measured")]
    pub keypoint_loss: f64,
    /// Mean batch geometry loss (`training.geometry_weight`; NaN when off).
    #[serde(default = "not_measured")]
    pub geometry_loss: f64,
    /// Where the epoch's seconds went and how many images the encoder ran on (not in the CSV).
    #[serde(default)]
    pub profile: EpochProfile,
}

fn not_measured() -> f64 {
    f64::NAN
}

/// One epoch by phase: `seconds` of [`EpochLog`] is their sum plus the batch draw.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct EpochProfile {
    /// Building the batches' tensors: symmetries drawn and applied, images and actions stacked.
    pub data_s: f64,
    /// The image encoder's forward pass.
    pub encoder_s: f64,
    /// The action head's forward pass and the losses.
    pub head_s: f64,
    /// Backward pass and optimiser step (the encoder's share is in `articulate bench`).
    pub backward_s: f64,
    /// The validation loss (forward only), when due.
    pub validation_s: f64,
    /// Images through the encoder in training batches, and in the validation pass.
    pub train_encodes: usize,
    pub validation_encodes: usize,
}

impl EpochProfile {
    /// The sum over epochs.
    pub fn total(logs: &[EpochLog]) -> EpochProfile {
        logs.iter().fold(EpochProfile::default(), |a, l| {
            let p = l.profile;
            EpochProfile {
                data_s: a.data_s + p.data_s,
                encoder_s: a.encoder_s + p.encoder_s,
                head_s: a.head_s + p.head_s,
                backward_s: a.backward_s + p.backward_s,
                validation_s: a.validation_s + p.validation_s,
                train_encodes: a.train_encodes + p.train_encodes,
                validation_encodes: a.validation_encodes + p.validation_encodes,
            }
        })
    }
}

/// Everything training needs, as tensors.
struct Tensors {
    images: Tensor,
    /// Per policy type: the samples' indices into the dataset.
    index: [Vec<usize>; 2],
}

/// The images as the network reads them: row k·L + m is mechanism m under look draw k. The
/// further draws only where batches read them from here (`training.looks` without symmetry
/// augmentation; augmented batches transform each drawn image themselves, and validation reads
/// draw 0).
fn tensors(ds: &Dataset, config: &Config, device: Device) -> Tensors {
    let read_here = config.training.looks > 1 && config.training.augment == Augment::None;
    let draws = if read_here { ds.look_count() } else { 1 };
    let l = ds.mechanisms.len();
    let imgs: Vec<Tensor> = (0..draws * l).map(|row| image_tensor(ds.image(row % l.max(1), row / l.max(1)), &config.camera)).collect();
    let images = if imgs.is_empty() {
        Tensor::zeros([0, 3, super::network::IMAGE_ROWS, super::network::IMAGE_COLS], (Kind::Float, device))
    } else {
        Tensor::stack(&imgs, 0).to_device(device)
    };
    let mut index = [vec![], vec![]];
    for (i, s) in ds.samples.iter().enumerate() {
        index[s.policy.index()].push(i);
    }
    Tensors { images, index }
}

/// Loss of one batch: samples (indices into the dataset, one policy type).
#[cfg(test)]
pub(crate) fn batch_loss_for_test(
    net: &PriorNet,
    ds: &Dataset,
    config: &Config,
    policy: PolicyType,
    batch: &[usize],
    grouped: bool,
) -> Tensor {
    let t = tensors(ds, config, Device::Cpu);
    BatchInputs::new(ds, &t, policy, batch, Device::Cpu, None, None).loss(net, ds, batch, grouped, None, None, None).reward
}

/// One batch's symmetry per mechanism (`training.augment`).
type BatchSymmetries = std::collections::HashMap<usize, BoardSymmetry>;

/// One batch's look draw per mechanism (`training.looks`; absent: draw 0).
type BatchLooks = std::collections::HashMap<usize, usize>;

/// An auxiliary loss's layer and its optimiser, in its own variable store so that the
/// checkpoint holds only the prior (`training.displacement_weight`, `training.optimum_weight`).
struct Auxiliary {
    target: AuxTarget,
    layer: tch::nn::Linear,
    opt: tch::nn::Optimizer,
    weight: f64,
    /// Keeps the layer's variables alive (the optimiser refers to them).
    _vs: tch::nn::VarStore,
}

/// What an auxiliary loss asks for, and from which layer.
enum AuxTarget {
    /// Each interaction's handle displacement (m), from the head's last hidden layer.
    Displacement,
    /// Each mechanism's best observed action in the training data, from the image embedding
    /// alone: seam-free features (`prior::features`), standardised over the mechanisms.
    Optimum(OptimumTarget),
}

/// Each mechanism's best observed action (raw parameters) and the standardisation of its
/// seam-free features.
struct OptimumTarget {
    best: Vec<Vec<f64>>,
    policy: PolicyType,
    mean: Vec<f64>,
    sd: Vec<f64>,
}

impl Auxiliary {
    fn new(net: &PriorNet, target: AuxTarget, weight: f64, learning_rate: f64, device: Device) -> Result<Self, tch::TchError> {
        let vs = tch::nn::VarStore::new(device);
        let outputs = match &target {
            AuxTarget::Displacement => 3,
            AuxTarget::Optimum(o) => o.mean.len() as i64,
        };
        let layer = tch::nn::linear(vs.root() / "auxiliary", 2 * net.hidden, outputs, Default::default());
        let opt = tch::nn::Adam::default().build(&vs, learning_rate)?;
        Ok(Auxiliary { target, layer, opt, weight, _vs: vs })
    }

    /// The auxiliary loss of a batch, from the head's last hidden layer or the embedding `z`
    /// (one row per interaction).
    fn loss(
        &self,
        ds: &Dataset,
        batch: &[usize],
        symmetries: Option<&BatchSymmetries>,
        hidden: &Tensor,
        z: &Tensor,
        device: Device,
    ) -> Tensor {
        let (input, target) = match &self.target {
            AuxTarget::Displacement => (hidden, displacement_targets(ds, batch, symmetries, device)),
            AuxTarget::Optimum(o) => (z, o.targets(ds, batch, symmetries, device)),
        };
        (self.layer.forward(input) - target).square().mean(Kind::Float)
    }
}

impl OptimumTarget {
    /// The batch's best-observed-action targets (N × features), each transformed with its
    /// mechanism's symmetry as the image is.
    fn targets(&self, ds: &Dataset, batch: &[usize], symmetries: Option<&BatchSymmetries>, device: Device) -> Tensor {
        let OptimumTarget { best, policy, mean, sd } = self;
        let policy = *policy;
        let bounds = crate::config::ActionBounds::default();
        let mut f = vec![0.0; mean.len()];
        let flat: Vec<f32> = batch
            .iter()
            .flat_map(|&i| {
                let m = ds.samples[i].mechanism;
                let mut a = best[m].clone();
                if let Some(g) = symmetries.and_then(|g| g.get(&m)) {
                    g.apply_action(policy, &mut a);
                }
                super::features::apply(crate::config::ActionFeatures::SeamFree, policy, &bounds, &a, &mut f, None);
                f.iter().zip(mean).zip(sd).map(|((v, m), s)| ((v - m) / s) as f32).collect::<Vec<_>>()
            })
            .collect();
        Tensor::from_slice(&flat).reshape([-1, mean.len() as i64]).to_device(device)
    }
}

/// The target of `training.optimum_weight`: each mechanism's highest-reward interaction of its
/// own policy type, and the features' mean and sd over all the dataset's mechanisms (the
/// validation split's included: two constants per feature; its targets never reach a gradient,
/// as validation mechanisms are in no training batch). The bounds only scale the features,
/// which the standardisation undoes.
fn optimum_target(ds: &Dataset) -> Result<AuxTarget, PriorError> {
    let policy = PolicyType::matched(ds.domain);
    let mut best: Vec<Option<(f64, Vec<f64>)>> = vec![None; ds.mechanisms.len()];
    for s in ds.samples.iter().filter(|s| s.policy == policy) {
        let slot = &mut best[s.mechanism];
        if slot.as_ref().is_none_or(|(r, _)| s.net_motion > *r) {
            *slot = Some((s.net_motion, s.params.clone()));
        }
    }
    let best: Vec<Vec<f64>> = best
        .into_iter()
        .enumerate()
        .map(|(m, b)| {
            b.map(|(_, a)| a).ok_or_else(|| PriorError::Dataset {
                path: "(training data)".into(),
                detail: format!("training.optimum_weight: mechanism {m} has no interaction of its own type"),
            })
        })
        .collect::<Result<_, _>>()?;
    let (bounds, n) = (crate::config::ActionBounds::default(), super::features::dim(crate::config::ActionFeatures::SeamFree, policy));
    let feats: Vec<Vec<f64>> = best
        .iter()
        .map(|a| {
            let mut f = vec![0.0; n];
            super::features::apply(crate::config::ActionFeatures::SeamFree, policy, &bounds, a, &mut f, None);
            f
        })
        .collect();
    let mean: Vec<f64> = (0..n).map(|j| feats.iter().map(|f| f[j]).sum::<f64>() / feats.len().max(1) as f64).collect();
    let sd: Vec<f64> = (0..n)
        .map(|j| (feats.iter().map(|f| (f[j] - mean[j]).powi(2)).sum::<f64>() / feats.len().max(1) as f64).sqrt().max(1e-6))
        .collect();
    Ok(AuxTarget::Optimum(OptimumTarget { best, policy, mean, sd }))
}

/// The batch's displacement targets (N × 3, m), transformed with each mechanism's symmetry.
fn displacement_targets(ds: &Dataset, batch: &[usize], symmetries: Option<&BatchSymmetries>, device: Device) -> Tensor {
    let flat: Vec<f32> = batch
        .iter()
        .flat_map(|&i| {
            let s = &ds.samples[i];
            let d = s.displacement.unwrap_or_default();
            let d = match symmetries.and_then(|g| g.get(&s.mechanism)) {
                Some(g) => g.apply_vector(d),
                None => d,
            };
            d.map(|v| v as f32)
        })
        .collect();
    Tensor::from_slice(&flat).reshape([-1, 3]).to_device(device)
}

/// One batch as tensors: its actions (augmented), rewards, distinct images and each sample's
/// row among them. Built apart from the forward pass so that training can time data loading.
struct BatchInputs {
    policy: PolicyType,
    actions: Tensor,
    y: Tensor,
    /// The batch's distinct mechanisms (ascending), the rows of `imgs`.
    mechanisms: Vec<usize>,
    /// Their images' rows in [`Tensors::images`] (k·L + m under look draw k).
    rows: Vec<usize>,
    local: Tensor,
    imgs: Tensor,
}

impl BatchInputs {
    fn new(
        ds: &Dataset,
        t: &Tensors,
        policy: PolicyType,
        batch: &[usize],
        device: Device,
        augment: Option<(&BatchSymmetries, &Config)>,
        looks: Option<&BatchLooks>,
    ) -> Self {
        let dim = policy.dim() as i64;
        let flat: Vec<f32> = batch
            .iter()
            .flat_map(|&i| {
                let s = &ds.samples[i];
                let mut params = s.params.clone();
                if let Some(g) = augment.and_then(|(m, _)| m.get(&s.mechanism)) {
                    g.apply_action(policy, &mut params);
                }
                params.into_iter().map(|v| v as f32)
            })
            .collect();
        let actions = Tensor::from_slice(&flat).reshape([-1, dim]).to_device(device);
        let y: Vec<f32> = batch.iter().map(|&i| ds.samples[i].net_motion as f32).collect();
        let y = Tensor::from_slice(&y).to_device(device);
        let mechs: Vec<i64> = batch.iter().map(|&i| ds.samples[i].mechanism as i64).collect();
        let mut unique = mechs.clone();
        unique.sort_unstable();
        unique.dedup();
        let local: Vec<i64> = mechs.iter().map(|m| unique.binary_search(m).unwrap_or(0) as i64).collect();
        let local = Tensor::from_slice(&local).to_device(device);
        let mechanisms: Vec<usize> = unique.iter().map(|&m| m as usize).collect();
        let draw = |m: usize| looks.and_then(|d| d.get(&m)).copied().unwrap_or(0);
        let rows: Vec<usize> = mechanisms.iter().map(|&m| draw(m) * ds.mechanisms.len() + m).collect();
        let imgs = match augment {
            Some((g, config)) => {
                augmented_images(ds, &mechanisms, |m| (g.get(&m).copied().unwrap_or(BoardSymmetry::IDENTITY), draw(m)), config)
                    .to_device(device)
            }
            None => {
                let rows: Vec<i64> = rows.iter().map(|&r| r as i64).collect();
                t.images.index_select(0, &Tensor::from_slice(&rows).to_device(device))
            }
        };
        BatchInputs { policy, actions, y, mechanisms, rows, local, imgs }
    }

    /// Images the encoder runs on for this batch: each distinct one once when grouped, one per
    /// sample otherwise (the reference).
    fn encodes(&self, grouped: bool) -> usize {
        if grouped { self.imgs.size()[0] as usize } else { self.y.size()[0] as usize }
    }

    /// The reward loss, the auxiliary loss when one is set, the keypoint loss when targets
    /// (one row per distinct image, [`KeypointTargets::batch`]) are given, and the encoder's seconds.
    #[allow(clippy::too_many_arguments)]
    fn loss(
        &self,
        net: &PriorNet,
        ds: &Dataset,
        batch: &[usize],
        grouped: bool,
        symmetries: Option<&BatchSymmetries>,
        auxiliary: Option<&Auxiliary>,
        privileged: Option<Privileged<'_>>,
    ) -> BatchLoss {
        let t0 = std::time::Instant::now();
        // The encoded rows: one per distinct image when grouped, one per sample otherwise.
        let heatmap_px = privileged.filter(|p| p.keypoints).map_or(0.0, |p| p.heatmap_px);
        let imgs = if grouped { self.imgs.shallow_clone() } else { self.imgs.index_select(0, &self.local) };
        let (z_rows, keypoints, attention) = match heatmap_px > 0.0 {
            true => {
                let (z, keypoints, attention) = net.encode_images_with_attention(&imgs);
                (z, keypoints, Some(attention))
            }
            false => {
                let (z, keypoints) = net.encode_images(&imgs);
                (z, keypoints, None)
            }
        };
        let z = if grouped { z_rows.index_select(0, &self.local) } else { z_rows.shallow_clone() };
        let encoder_s = t0.elapsed().as_secs_f64();
        let (reward, hidden) = self.reward_loss(net, &z);
        let auxiliary = auxiliary.map(|a| a.loss(ds, batch, symmetries, &hidden, &z, self.y.device()));
        let (mut keypoint, mut geometry) = (None, None);
        if let Some(p) = privileged {
            let rows = if grouped { p.targets.shallow_clone() } else { p.targets.index_select(0, &self.local) };
            keypoint = p.keypoints.then(|| match &attention {
                Some(maps) => keypoint_loss(&keypoints, &rows) + heatmap_loss(maps, &rows, heatmap_px, net.image_pool),
                None => keypoint_loss(&keypoints, &rows),
            });
            geometry = p.geometry.map(|g| g.loss(&z_rows, &rows));
        }
        BatchLoss { reward, auxiliary, keypoint, geometry, encoder_s }
    }

    /// The reward loss given each sample's embedding `z`, and the head's last hidden layer.
    fn reward_loss(&self, net: &PriorNet, z: &Tensor) -> (Tensor, Tensor) {
        let hidden = net.head_hidden(self.policy, &self.actions, z);
        let pred = net.reward_layer(&hidden);
        ((pred - &self.y).square().mean(Kind::Float), hidden)
    }
}

/// One batch's losses (reward, and the optional auxiliary, keypoint and geometry losses) and
/// the seconds its encoder pass took.
struct BatchLoss {
    reward: Tensor,
    auxiliary: Option<Tensor>,
    keypoint: Option<Tensor>,
    geometry: Option<Tensor>,
    encoder_s: f64,
}

/// The privileged losses of a batch: its images' supervised points (one row per distinct image,
/// [`KeypointTargets::batch`]), whether the keypoints are pulled onto them, and the geometry
/// readout when `training.geometry_weight` is on.
#[derive(Clone, Copy)]
struct Privileged<'a> {
    targets: &'a Tensor,
    keypoints: bool,
    /// `training.keypoint_heatmap_px` (0: the coordinates alone).
    heatmap_px: f64,
    geometry: Option<&'a GeometryReadout>,
}

/// The batch's images, each under its symmetry and look, as one N × 3 × H × W tensor: the
/// values and layout of stacking `image_tensor(&sym.apply_image(image))` per image, built in
/// one buffer ([`BoardSymmetry::normalised_into`]).
fn augmented_images(ds: &Dataset, mechanisms: &[usize], of: impl Fn(usize) -> (BoardSymmetry, usize), config: &Config) -> Tensor {
    let Some(&m0) = mechanisms.first() else {
        return Tensor::zeros([0, 3, super::network::IMAGE_ROWS, super::network::IMAGE_COLS], (Kind::Float, Device::Cpu));
    };
    let first = ds.image(m0, of(m0).1);
    let (h, w) = (first.height as usize, first.width as usize);
    let (table, mut map) = (NormTable::new(&config.camera), vec![]);
    let mut flat = vec![0f32; mechanisms.len() * 3 * h * w];
    for (&m, out) in mechanisms.iter().zip(flat.chunks_exact_mut(3 * h * w)) {
        let (sym, look) = of(m);
        sym.normalised_into(ds.image(m, look), config, &table, &mut map, out);
    }
    Tensor::from_slice(&flat).reshape([mechanisms.len() as i64, 3, h as i64, w as i64])
}

/// A random symmetry for each mechanism of the batch, from the augmentation's own stream.
fn draw_symmetries(ds: &Dataset, batch: &[usize], config: &Config, rng: &mut ChaCha8Rng) -> BatchSymmetries {
    let mut out = std::collections::HashMap::new();
    for &i in batch {
        let m = ds.samples[i].mechanism;
        out.entry(m).or_insert_with(|| BoardSymmetry::draw(rng, &ds.mechanisms[m], config));
    }
    out
}

/// A random look draw for each mechanism of the batch, from the looks' own stream.
fn draw_looks(ds: &Dataset, batch: &[usize], draws: usize, rng: &mut ChaCha8Rng) -> BatchLooks {
    let mut out = BatchLooks::new();
    for &i in batch {
        out.entry(ds.samples[i].mechanism).or_insert_with(|| rng.random_range(0..draws));
    }
    out
}

/// Batches for one epoch, each of a single policy type.
fn epoch_batches(
    ds: &Dataset,
    t: &Tensors,
    train_mechs: usize,
    opts: &TrainingConfig,
    rng: &mut ChaCha8Rng,
) -> Vec<(PolicyType, Vec<usize>)> {
    let mut out = vec![];
    for policy in [PolicyType::Prismatic, PolicyType::Revolute] {
        let idx: Vec<usize> = t.index[policy.index()].iter().copied().filter(|&i| ds.samples[i].mechanism < train_mechs).collect();
        if idx.is_empty() {
            continue;
        }
        match opts.batching {
            Batching::Reference => {
                let mut idx = idx;
                idx.shuffle(rng);
                for chunk in idx.chunks(opts.batch_size) {
                    out.push((policy, chunk.to_vec()));
                }
            }
            Batching::Grouped => {
                // Units of (mechanism, up to k of its interactions), shuffled, then grouped.
                let mut by_mech: Vec<Vec<usize>> = vec![vec![]; train_mechs];
                for &i in &idx {
                    by_mech[ds.samples[i].mechanism].push(i);
                }
                let mut units: Vec<Vec<usize>> = vec![];
                for mut samples in by_mech {
                    samples.shuffle(rng);
                    units.extend(samples.chunks(opts.interactions_per_mechanism.max(1)).map(|c| c.to_vec()));
                }
                units.shuffle(rng);
                for group in units.chunks(opts.mechanisms_per_batch.max(1)) {
                    let batch: Vec<usize> = group.iter().flatten().copied().collect();
                    if !batch.is_empty() {
                        out.push((policy, batch));
                    }
                }
            }
        }
    }
    // Interleave types as the reference's sampler does (uniformly among types with data left).
    out.shuffle(rng);
    out
}

/// The validation batches: per policy type, the validation mechanisms' samples in dataset
/// order, in chunks of `batch_size`.
fn validation_batches(ds: &Dataset, t: &Tensors, first_val: usize, batch_size: usize) -> Vec<(PolicyType, Vec<usize>)> {
    let mut out = vec![];
    for policy in [PolicyType::Prismatic, PolicyType::Revolute] {
        let idx: Vec<usize> = t.index[policy.index()].iter().copied().filter(|&i| ds.samples[i].mechanism >= first_val).collect();
        out.extend(idx.chunks(batch_size.max(1)).map(|c| (policy, c.to_vec())));
    }
    out
}

fn mean_or_nan(losses: &[f64]) -> f64 {
    if losses.is_empty() { f64::NAN } else { losses.iter().sum::<f64>() / losses.len() as f64 }
}

/// Mean of per-batch MSEs over the validation mechanisms ([`validation_batches`]), and the
/// images the encoder ran on. A batch whose images are the previous batch's (a mechanism's
/// interactions span several batches) reuses that batch's embedding instead of encoding them
/// again: the same input through the same network, so the same bits
/// (`validation_reuses_embeddings_to_the_bit`); a batch spanning two mechanisms encodes both.
fn validation_loss_with(net: &PriorNet, ds: &Dataset, t: &Tensors, first_val: usize, batch_size: usize, device: Device) -> (f64, usize) {
    let (mut losses, mut encodes) = (vec![], 0);
    let mut last: Option<(Vec<usize>, Tensor)> = None;
    tch::no_grad(|| {
        for (policy, batch) in validation_batches(ds, t, first_val, batch_size) {
            let inputs = BatchInputs::new(ds, t, policy, &batch, device, None, None);
            let z = match &last {
                Some((mechanisms, z)) if *mechanisms == inputs.mechanisms => z.shallow_clone(),
                _ => {
                    encodes += inputs.encodes(true);
                    let z = net.encode_images(&inputs.imgs).0;
                    last = Some((inputs.mechanisms.clone(), z.shallow_clone()));
                    z
                }
            };
            losses.push(inputs.reward_loss(net, &z.index_select(0, &inputs.local)).0.double_value(&[]));
        }
    });
    (mean_or_nan(&losses), encodes)
}

/// The validation loss as it is (embeddings reused) and as it was computed before (every batch
/// through the encoder with its own images), and the images the first encoded.
#[cfg(test)]
pub(crate) fn validation_losses_for_test(net: &PriorNet, ds: &Dataset, config: &Config, first_val: usize) -> (f64, f64, usize) {
    let t = tensors(ds, config, Device::Cpu);
    let batch_size = config.training.batch_size;
    let (reused, encodes) = validation_loss_with(net, ds, &t, first_val, batch_size, Device::Cpu);
    let per_batch: Vec<f64> = tch::no_grad(|| {
        validation_batches(ds, &t, first_val, batch_size)
            .iter()
            .map(|(policy, batch)| {
                let inputs = BatchInputs::new(ds, &t, *policy, batch, Device::Cpu, None, None);
                inputs.loss(net, ds, batch, true, None, None, None).reward.double_value(&[])
            })
            .collect()
    });
    (reused, mean_or_nan(&per_batch), encodes)
}

/// `training.device` as a libtorch device; asking for CUDA without one is an error, not a
/// silent fall-back to the CPU.
pub fn tch_device(d: ComputeDevice) -> Result<Device, PriorError> {
    match d {
        ComputeDevice::Auto => Ok(Device::cuda_if_available()),
        ComputeDevice::Cpu => Ok(Device::Cpu),
        ComputeDevice::Cuda if tch::Cuda::is_available() => Ok(Device::Cuda(0)),
        ComputeDevice::Cuda => Err(PriorError::NoCuda),
    }
}

/// Trains from scratch with `config.training` and `config.network`; returns the best-validation network (the last one without a
/// validation split) and the per-epoch log. `on_epoch` sees each epoch's log as it ends.
pub fn train(ds: &Dataset, config: &Config, on_epoch: &mut dyn FnMut(&EpochLog)) -> Result<(PriorNet, Vec<EpochLog>), PriorError> {
    train_from(ds, config, None, on_epoch)
}

/// [`train`], starting from `init`'s weights instead of a fresh initialisation when given (a
/// warm start: the protocol's `warm_start` trains each L from the previous L's model). `init`
/// must have this config's architecture and action normalisation; the optimiser, the schedule
/// and any auxiliary layer start afresh.
pub fn train_from(
    ds: &Dataset,
    config: &Config,
    init: Option<&PriorNet>,
    on_epoch: &mut dyn FnMut(&EpochLog),
) -> Result<(PriorNet, Vec<EpochLog>), PriorError> {
    train_supervised(ds, config, init, None, on_epoch)
}

/// [`train_from`] with the simulator's keypoint targets of the dataset's images, which
/// `training.keypoint_weight` needs (`experiment::train_to_checkpoint_from` computes them from
/// the camera that drew the images).
pub fn train_supervised(
    ds: &Dataset,
    config: &Config,
    init: Option<&PriorNet>,
    keypoints: Option<&KeypointTargets>,
    on_epoch: &mut dyn FnMut(&EpochLog),
) -> Result<(PriorNet, Vec<EpochLog>), PriorError> {
    let mut run = Run::set_up(ds, config, init, keypoints)?;
    let mut logs = vec![];
    for epoch in 1..=config.training.epochs {
        let log = run.epoch(epoch)?;
        run.keep_if_best(&log)?;
        on_epoch(&log);
        logs.push(log);
    }
    Ok((run.best, logs))
}

/// One training in progress: the network, the best one so far (by validation loss), the
/// optimisers, the two random streams and the data split.
struct Run<'a> {
    ds: &'a Dataset,
    config: &'a Config,
    device: Device,
    net: PriorNet,
    best: PriorNet,
    best_loss: f64,
    opt: tch::nn::Optimizer,
    auxiliary: Option<Auxiliary>,
    rng: ChaCha8Rng,
    augment_rng: ChaCha8Rng,
    /// `training.shift_px` / `colour_jitter`, with a stream of its own (off: never drawn).
    jitter: Option<(ImageJitter, ChaCha8Rng)>,
    /// `training.looks` and its own stream (off: never drawn).
    looks: Option<(usize, ChaCha8Rng)>,
    /// The privileged losses' targets, when `training.keypoint_weight` or `geometry_weight` is on.
    keypoints: Option<&'a KeypointTargets>,
    /// `training.geometry_weight`'s readout of z_im, when it is on.
    geometry: Option<GeometryReadout>,
    t: Tensors,
    /// Mechanisms `first_val..` are the validation split (none when it would be all of them).
    first_val: usize,
}

impl<'a> Run<'a> {
    fn set_up(
        ds: &'a Dataset,
        config: &'a Config,
        init: Option<&PriorNet>,
        keypoints: Option<&'a KeypointTargets>,
    ) -> Result<Self, PriorError> {
        if ds.samples.is_empty() {
            return Err(PriorError::Dataset { path: "(in memory)".into(), detail: "no interactions to train on".into() });
        }
        let keypoints = supervised_keypoints(ds, config, keypoints)?;
        let opts = &config.training;
        let device = tch_device(opts.device)?;
        // libtorch's intra-op thread count is per calling thread (OpenMP), so set it here.
        tch::set_num_threads(opts.threads.max(1) as i32);
        let rng = ChaCha8Rng::seed_from_u64(opts.seed);
        // Its own stream, so that `augment = none` draws exactly the batches it always drew.
        let augment_rng = ChaCha8Rng::seed_from_u64(opts.seed ^ 0xA06_0E47);
        let jitter = ImageJitter::of(opts).map(|j| (j, ChaCha8Rng::seed_from_u64(opts.seed ^ 0x5817_F7ED)));
        let looks = training_looks(ds, opts)?.map(|k| (k, ChaCha8Rng::seed_from_u64(opts.seed ^ 0x100C_5D2A)));
        // Initialisation draws from libtorch's one global generator: hold it from seeding to
        // the last draw (the networks, then the auxiliary and geometry layers) so that
        // trainings running side by side initialise exactly as alone.
        let generator = super::network::torch_generator();
        let (mut net, mut best) = initial_networks(config, device);
        if config.network.normalise_actions {
            net.set_action_normalisation(&config.actions);
            best.set_action_normalisation(&config.actions);
        }
        if let Some(init) = init {
            warm_start(&mut net, init)?;
        }
        let opt = tch::nn::Adam::default().build(&net.vs, opts.learning_rate)?;
        let auxiliary = auxiliary_loss(ds, config, &net, device)?;
        let geometry = (opts.geometry_weight > 0.0)
            .then(|| GeometryReadout::new(net.hidden, opts.geometry_weight, opts.learning_rate, device))
            .transpose()?;
        drop(generator);
        let l = ds.mechanisms.len();
        let n_val = ((l as f64) * opts.validation_fraction).round() as usize;
        let first_val = l - n_val.min(l.saturating_sub(1));
        let t = tensors(ds, config, device);
        Ok(Run {
            ds,
            config,
            device,
            net,
            best,
            best_loss: f64::INFINITY,
            opt,
            auxiliary,
            rng,
            augment_rng,
            jitter,
            looks,
            keypoints,
            geometry,
            t,
            first_val,
        })
    }

    /// One pass over the training batches, then the validation loss when it is due.
    fn epoch(&mut self, epoch: usize) -> Result<EpochLog, PriorError> {
        let (opts, ds, device) = (&self.config.training, self.ds, self.device);
        let t0 = std::time::Instant::now();
        if opts.schedule != Schedule::Constant {
            let rate = opts.schedule.rate(opts.learning_rate, epoch, opts.epochs);
            self.opt.set_lr(rate);
            if let Some(d) = self.auxiliary.as_mut() {
                d.opt.set_lr(rate);
            }
            if let Some(g) = self.geometry.as_mut() {
                g.opt.set_lr(rate);
            }
        }
        let batches = epoch_batches(ds, &self.t, self.first_val, opts, &mut self.rng);
        let mut sums = [0.0; 4];
        let (mut samples, mut profile) = (0, EpochProfile::default());
        for (policy, batch) in &batches {
            let losses = self.step(*policy, batch, &mut profile);
            for (sum, v) in sums.iter_mut().zip(losses) {
                *sum += v.unwrap_or(0.0);
            }
            samples += batch.len();
        }
        let mean = |on: bool, sum: f64| if on { sum / batches.len().max(1) as f64 } else { f64::NAN };
        let train_loss = mean(true, sums[0]);
        let auxiliary_loss = mean(self.auxiliary.is_some(), sums[1]);
        let keypoint_loss = mean(opts.keypoint_weight > 0.0, sums[2]);
        let geometry_loss = mean(self.geometry.is_some(), sums[3]);
        if !train_loss.is_finite() {
            return Err(PriorError::Diverged { epoch });
        }
        let t4 = std::time::Instant::now();
        let validate = epoch.is_multiple_of(opts.validate_every.max(1)) || epoch == opts.epochs;
        let validation_loss = match (validate, self.first_val < ds.mechanisms.len()) {
            (false, _) => f64::NAN,
            (true, true) => {
                let (loss, encodes) = validation_loss_with(&self.net, ds, &self.t, self.first_val, opts.batch_size, device);
                profile.validation_encodes = encodes;
                loss
            }
            (true, false) => train_loss,
        };
        profile.validation_s = t4.elapsed().as_secs_f64();
        let seconds = t0.elapsed().as_secs_f64();
        Ok(EpochLog { epoch, train_loss, validation_loss, seconds, samples, auxiliary_loss, keypoint_loss, geometry_loss, profile })
    }

    /// One optimiser step on one batch: its reward loss, and its auxiliary, keypoint and
    /// geometry losses when they are on.
    fn step(&mut self, policy: PolicyType, batch: &[usize], profile: &mut EpochProfile) -> [Option<f64>; 4] {
        let (opts, ds, config, device) = (&self.config.training, self.ds, self.config, self.device);
        let grouped = opts.batching == Batching::Grouped;
        let t1 = std::time::Instant::now();
        let symmetries = match opts.augment {
            Augment::None => None,
            Augment::Symmetry => Some(draw_symmetries(ds, batch, config, &mut self.augment_rng)),
        };
        let augment = symmetries.as_ref().map(|g| (g, config));
        let looks = self.looks.as_mut().map(|(k, rng)| draw_looks(ds, batch, *k, rng));
        let mut inputs = BatchInputs::new(ds, &self.t, policy, batch, device, augment, looks.as_ref());
        let mut shifts = None;
        if let Some((j, rng)) = self.jitter.as_mut() {
            let (imgs, moved) = j.apply_with_shifts(&inputs.imgs, rng);
            (inputs.imgs, shifts) = (imgs, Some(moved));
        }
        let targets = self.keypoints.map(|k| {
            let of = |m: &usize| symmetries.as_ref().and_then(|g| g.get(m)).copied().unwrap_or(BoardSymmetry::IDENTITY);
            let each: Vec<BoardSymmetry> = inputs.mechanisms.iter().map(of).collect();
            k.batch(&inputs.rows, &each, shifts.as_deref(), config, device)
        });
        profile.data_s += t1.elapsed().as_secs_f64();
        profile.train_encodes += inputs.encodes(grouped);
        let t2 = std::time::Instant::now();
        let privileged = targets.as_ref().map(|t| Privileged {
            targets: t,
            keypoints: opts.keypoint_weight > 0.0,
            heatmap_px: opts.keypoint_heatmap_px,
            geometry: self.geometry.as_ref(),
        });
        let losses = inputs.loss(&self.net, ds, batch, grouped, symmetries.as_ref(), self.auxiliary.as_ref(), privileged);
        profile.encoder_s += losses.encoder_s;
        profile.head_s += t2.elapsed().as_secs_f64() - losses.encoder_s;
        let t3 = std::time::Instant::now();
        let values = self.backward_step(&losses);
        profile.backward_s += t3.elapsed().as_secs_f64();
        values
    }

    /// The weighted sum of a batch's losses, backward, and a step of every optimiser in it; the
    /// losses' values. With every option off: the reward loss alone, as the reference.
    fn backward_step(&mut self, losses: &BatchLoss) -> [Option<f64>; 4] {
        let keypoint_weight = self.config.training.keypoint_weight;
        let BatchLoss { reward, auxiliary, keypoint, geometry, .. } = losses;
        // Summed in this order, out of place (an in-place add would change `reward` itself).
        let mut terms = vec![];
        if let (Some(a), Some(d)) = (auxiliary, &self.auxiliary) {
            terms.push(a * d.weight);
        }
        if let Some(k) = keypoint {
            terms.push(k * keypoint_weight);
        }
        if let (Some(g), Some(r)) = (geometry, &self.geometry) {
            terms.push(g * r.weight);
        }
        let total = terms.iter().fold(reward.shallow_clone(), |t, x| t + x);
        // Each layer of its own has a loss in every batch (the auxiliary one always; the
        // geometry readout's targets are on whenever it is).
        self.opt.zero_grad();
        if let Some(d) = self.auxiliary.as_mut() {
            d.opt.zero_grad();
        }
        if let Some(g) = self.geometry.as_mut() {
            g.opt.zero_grad();
        }
        total.backward();
        self.opt.step();
        if let Some(d) = self.auxiliary.as_mut() {
            d.opt.step();
        }
        if let Some(g) = self.geometry.as_mut() {
            g.opt.step();
        }
        let value = |t: &Option<Tensor>| t.as_ref().map(|t| t.double_value(&[]));
        [Some(reward.double_value(&[])), value(auxiliary), value(keypoint), value(geometry)]
    }

    /// Checkpoint selection: the weights of the epoch with the lowest validation loss so far.
    fn keep_if_best(&mut self, log: &EpochLog) -> Result<(), PriorError> {
        if log.validation_loss < self.best_loss {
            self.best_loss = log.validation_loss;
            self.best.vs.copy(&self.net.vs)?;
        }
        Ok(())
    }
}

/// The trained network and the best-so-far copy, built from `training.seed` (the caller
/// holds [`super::network::torch_generator`]).
fn initial_networks(config: &Config, device: Device) -> (PriorNet, PriorNet) {
    tch::manual_seed(config.training.seed as i64);
    let arch = super::network::Architecture::from_config(&config.network);
    let new = || PriorNet::build(device, &arch, &config.actions);
    (new(), new())
}

/// Starts `net` from `init`'s weights; the two must agree on everything but the weights.
fn warm_start(net: &mut PriorNet, init: &PriorNet) -> Result<(), PriorError> {
    if init.action_affine() != net.action_affine()
        || init.features != net.features
        || init.conditioning() != net.conditioning()
        || init.image_pool != net.image_pool
        || init.blind != net.blind
        || (init.residual_blocks(), init.encoder_width()) != (net.residual_blocks(), net.encoder_width())
        || init.keypoint_presence() != net.keypoint_presence()
    {
        return Err(PriorError::WarmStart(
            "the initial network's action inputs, image pooling, image use or encoder differ from this config's network section".into(),
        ));
    }
    net.vs.copy(&init.vs).map_err(|e| PriorError::WarmStart(format!("the initial network's architecture differs: {e}")))
}

/// `training.keypoint_weight`'s targets when it is on: one set per mechanism of the dataset.
fn supervised_keypoints<'a>(
    ds: &Dataset,
    config: &Config,
    keypoints: Option<&'a KeypointTargets>,
) -> Result<Option<&'a KeypointTargets>, PriorError> {
    let err = |detail: String| PriorError::Dataset { path: "(training data)".into(), detail };
    match (config.training.privileged(), keypoints) {
        (false, _) => Ok(None),
        (true, None) => {
            Err(err("training.keypoint_weight / geometry_weight need the simulator's keypoint targets of the training images, \
                                 which this training was not given (train through `articulate train` or an experiment)"
                .into()))
        }
        (true, Some(k)) if k.crop_px.len() != ds.mechanisms.len() * ds.look_count() => Err(err(format!(
            "{} keypoint targets for {} mechanisms under {} look draws",
            k.crop_px.len(),
            ds.mechanisms.len(),
            ds.look_count()
        ))),
        (true, Some(k)) => Ok(Some(k)),
    }
}

/// `training.looks` when it is on, checked against the dataset's draws of each look.
fn training_looks(ds: &Dataset, opts: &TrainingConfig) -> Result<Option<usize>, PriorError> {
    match (opts.looks, ds.look_count()) {
        (1, _) => Ok(None),
        (k, have) if k == have => Ok(Some(k)),
        (k, have) => Err(PriorError::Dataset {
            path: "(training data)".into(),
            detail: format!(
                "training.looks = {k} needs {k} draws of each mechanism's look and the dataset holds {have}: \
                 the protocol renders them (`articulate experiment`); a collected dataset has one"
            ),
        }),
    }
}

/// The auxiliary loss the training section names (at most one), checked against the data.
fn auxiliary_loss(ds: &Dataset, config: &Config, net: &PriorNet, device: Device) -> Result<Option<Auxiliary>, PriorError> {
    let opts = &config.training;
    match (opts.displacement_weight, opts.optimum_weight) {
        (0.0, 0.0) => Ok(None),
        (_, 0.0) if !ds.has_displacements() => Err(PriorError::Dataset {
            path: "(training data)".into(),
            detail: "training.displacement_weight needs each interaction's handle displacement, which this dataset \
                     (collected before they were recorded) lacks: collect it again"
                .into(),
        }),
        (w, 0.0) => Ok(Some(Auxiliary::new(net, AuxTarget::Displacement, w, opts.learning_rate, device)?)),
        (0.0, w) => Ok(Some(Auxiliary::new(net, optimum_target(ds)?, w, opts.learning_rate, device)?)),
        _ => Err(PriorError::Dataset {
            path: "(training config)".into(),
            detail: "training.displacement_weight and training.optimum_weight are both set: choose one auxiliary loss".into(),
        }),
    }
}
