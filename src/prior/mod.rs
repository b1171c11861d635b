//! The learned prior (spec §9): the CPP network, its dataset, training, checkpoints, and the
//! GP prior-mean hook.
//!
//! At decision time the image is encoded once per mechanism (tch); the small head is then
//! evaluated in plain Rust ([`network::HeadWeights`]) for thousands of candidate actions,
//! with exact gradients, so the GP search never waits on libtorch.

pub mod augment;
pub mod dataset;
pub mod encoder;
pub mod ensemble;
pub mod features;
pub mod image_jitter;
pub mod manifest;
pub mod network;
pub mod store;
pub mod train;

use crate::action::PolicyType;
use crate::config::{ActionBounds, ActionFeatures, Conditioning, Config};
use crate::gp::PriorMean;
use crate::mechanism::MechanismKind;
use crate::raster::RgbImage;
pub use ensemble::{EncodedPrior, PriorModel, write_ensemble};
use network::{ImageHead, PriorNet};
use std::collections::HashMap;
use std::path::Path;
use store::{Loaded, StoreError};
use tch::{Device, Kind, Tensor};

/// Version of the checkpoint layout; loading another one is an error.
pub const CHECKPOINT_VERSION: &str = "1";

#[derive(Debug, thiserror::Error)]
pub enum PriorError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("{path}: checkpoint format version {got}, this build reads version {expected}")]
    Version { path: String, got: String, expected: String },
    #[error("{path}: checkpoint is for {got} mechanisms, not {expected}")]
    Domain { path: String, got: String, expected: String },
    #[error("{path}: parameter `{name}` has shape {got:?}, the network (hidden {hidden}) expects {expected:?}")]
    Shape { path: String, name: String, got: Vec<usize>, expected: Vec<i64>, hidden: i64 },
    #[error("{path}: the checkpoint lacks parameter `{name}`")]
    MissingParameter { path: String, name: String },
    #[error("dataset {path}: {detail}")]
    Dataset { path: String, detail: String },
    #[error("training diverged: the loss became non-finite at epoch {epoch} (try a lower training.learning_rate)")]
    Diverged { epoch: usize },
    #[error("training.device = \"cuda\" but libtorch sees no CUDA device (use \"auto\" or \"cpu\")")]
    NoCuda,
    #[error("{path} holds an ensemble of {members} networks; this command reads one network (pass one member's checkpoint)")]
    Ensemble { path: String, members: usize },
    #[error("cannot make an ensemble: {0}")]
    EnsembleInput(String),
    #[error("cannot warm-start the training: {0}")]
    WarmStart(String),
    #[error("context image is {got:?} pixels (rows, columns); the network reads at least {expected:?}")]
    ImageSize { got: (usize, usize), expected: (usize, usize) },
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
}

/// Metadata stored in every checkpoint.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckpointInfo {
    pub domain: MechanismKind,
    pub hidden: i64,
    pub image_rows: i64,
    pub image_cols: i64,
    pub provenance: Provenance,
}

/// How a checkpoint was made, as its metadata records it. Every field is optional: unit-test
/// networks and hand-made checkpoints record none, and a reader must say "unknown", not guess.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Provenance {
    /// The dataset it was trained on (a path or a protocol tag).
    pub dataset: Option<String>,
    /// The training section and network section as they ran.
    pub training: Option<crate::config::TrainingConfig>,
    pub network: Option<crate::config::NetworkConfig>,
    /// L, and the number of interactions (L × M).
    pub mechanisms: Option<usize>,
    pub interactions: Option<usize>,
    pub best_validation_mse: Option<f64>,
    pub git_hash: Option<String>,
    /// The checkpoint whose weights the training started from (a warm start); none: from scratch.
    pub initialised_from: Option<String>,
    /// How its training images were drawn (`[render]`); none: before #28, the reference style.
    pub render: Option<crate::config::RenderConfig>,
    /// The machine it was trained on ([`crate::host::describe`]): libtorch's training kernels
    /// still differ by instruction set, so two hosts' checkpoints differ in their last bits.
    pub host: Option<serde_json::Value>,
}

impl Provenance {
    const DATASET: &str = "dataset";
    const TRAINING: &str = "training";
    const NETWORK: &str = "network";
    const MECHANISMS: &str = "mechanisms";
    const INTERACTIONS: &str = "interactions";
    const BEST_MSE: &str = "best_validation_mse";
    const GIT_HASH: &str = "git_hash";
    const INITIALISED_FROM: &str = "initialised_from";
    const RENDER: &str = "render";
    const HOST: &str = "host";

    fn write(&self, meta: &mut HashMap<String, String>, path: &Path) -> Result<(), PriorError> {
        let mut put = |k: &str, v: Option<String>| {
            if let Some(v) = v {
                meta.insert(k.into(), v);
            }
        };
        put(Self::DATASET, self.dataset.clone());
        put(Self::MECHANISMS, self.mechanisms.map(|v| v.to_string()));
        put(Self::INTERACTIONS, self.interactions.map(|v| v.to_string()));
        put(Self::BEST_MSE, self.best_validation_mse.map(|v| format!("{v:.4e}")));
        put(Self::GIT_HASH, self.git_hash.clone());
        put(Self::INITIALISED_FROM, self.initialised_from.clone());
        put(Self::TRAINING, self.training.as_ref().map(|t| meta_json(t, path)).transpose()?);
        put(Self::NETWORK, self.network.as_ref().map(|n| meta_json(n, path)).transpose()?);
        put(Self::RENDER, self.render.as_ref().map(|r| meta_json(r, path)).transpose()?);
        put(Self::HOST, self.host.as_ref().map(|h| meta_json(h, path)).transpose()?);
        Ok(())
    }

    /// Reads what is there; a key that is present but does not parse is an error naming it.
    fn read(all: &HashMap<String, String>, p: &str) -> Result<Self, PriorError> {
        let bad = |key: &str| -> PriorError { StoreError::Metadata { path: p.into(), key: key.into() }.into() };
        let number = |key: &str| all.get(key).map(|t| t.parse::<usize>().map_err(|_| bad(key))).transpose();
        let (training, network) = match optional::<crate::config::TrainingConfig>(all, p, Self::TRAINING) {
            Ok(t) => (t, optional(all, p, Self::NETWORK)?),
            Err(e) => Self::read_legacy_training(all, p)?.map(|(t, n)| (Some(t), Some(n))).ok_or(e)?,
        };
        Ok(Provenance {
            dataset: all.get(Self::DATASET).cloned(),
            training,
            network,
            mechanisms: number(Self::MECHANISMS)?,
            interactions: number(Self::INTERACTIONS)?,
            best_validation_mse: all.get(Self::BEST_MSE).map(|t| t.parse::<f64>().map_err(|_| bad(Self::BEST_MSE))).transpose()?,
            git_hash: all.get(Self::GIT_HASH).cloned(),
            initialised_from: all.get(Self::INITIALISED_FROM).cloned(),
            render: Self::read_render(all, p)?,
            host: optional(all, p, Self::HOST)?,
        })
    }

    /// The render section; a randomised one written before #34 has no `min_delta_e` and was
    /// drawn without a contrast floor (not the floor today's default would read into it).
    fn read_render(all: &HashMap<String, String>, p: &str) -> Result<Option<crate::config::RenderConfig>, PriorError> {
        let Some(mut v) = optional::<serde_json::Value>(all, p, Self::RENDER)? else { return Ok(None) };
        if let Some(r) = v.get_mut("randomise").and_then(|r| r.as_object_mut()) {
            r.entry("min_delta_e").or_insert(serde_json::json!(0.0));
        }
        let bad = || -> PriorError { StoreError::Metadata { path: p.into(), key: Self::RENDER.into() }.into() };
        serde_json::from_value(v).map(Some).map_err(|_| bad())
    }

    /// Checkpoints written before `TrainOptions` was folded into the config (the shipped priors
    /// among them) record the network's `hidden` and `normalise_actions` inside `training`:
    /// those two become the network record, the rest is today's training section. The other
    /// network fields were the reference's then (kernel, temperature), and features and
    /// conditioning have their own keys. `None`: not that layout either (the caller reports the
    /// `training` key as invalid).
    fn read_legacy_training(
        all: &HashMap<String, String>,
        p: &str,
    ) -> Result<Option<(crate::config::TrainingConfig, crate::config::NetworkConfig)>, PriorError> {
        let legacy = || -> Option<(serde_json::Value, i64, bool)> {
            let mut v: serde_json::Value = serde_json::from_str(all.get(Self::TRAINING)?).ok()?;
            let obj = v.as_object_mut()?;
            let hidden = obj.remove("hidden")?.as_i64()?;
            let normalise_actions = obj.remove("normalise_actions")?.as_bool()?;
            Some((v, hidden, normalise_actions))
        };
        let Some((rest, hidden, normalise_actions)) = legacy() else { return Ok(None) };
        let Ok(training) = serde_json::from_value(rest) else { return Ok(None) };
        let network = crate::config::NetworkConfig {
            hidden,
            normalise_actions,
            action_features: optional(all, p, "action_features")?.unwrap_or_default(),
            conditioning: optional(all, p, "conditioning")?.unwrap_or_default(),
            ..Default::default()
        };
        Ok(Some((training, network)))
    }

    /// The images to show this prior by default: those it was trained on when `config` leaves
    /// `[render]` at the reference style, else what `config` names (a deliberate cross-style
    /// evaluation). Checkpoints from before #28 record no render section: the reference's.
    pub fn render_for(&self, config: &crate::config::RenderConfig) -> crate::config::RenderConfig {
        match (&self.render, config.style) {
            (Some(trained), crate::config::RenderStyle::Reference) => trained.clone(),
            _ => config.clone(),
        }
    }

    /// The render section its training images were drawn with.
    pub fn trained_render(&self) -> crate::config::RenderConfig {
        self.render.clone().unwrap_or_default()
    }

    /// One line for people: "L = 100 · symmetry augmentation · 200 epochs · val MSE 1.7e-4".
    pub fn summary(&self) -> String {
        let mut parts = vec![];
        if let Some(l) = self.mechanisms {
            parts.push(format!("L = {l}"));
        }
        if let Some(t) = &self.training {
            parts.push(match t.augment {
                crate::config::Augment::None => "no augmentation".into(),
                crate::config::Augment::Symmetry => "symmetry augmentation".into(),
            });
            parts.push(format!("{} epochs", t.epochs));
        }
        if let Some(r) = self.render.as_ref().filter(|r| r.style != crate::config::RenderStyle::Reference) {
            parts.push(if r.randomise.is_some() { "realistic randomised images".into() } else { format!("{} images", r.style.name()) });
        }
        if let Some(v) = self.best_validation_mse {
            parts.push(format!("val MSE {v:.1e}"));
        }
        if parts.is_empty() { "provenance not recorded".into() } else { parts.join(" · ") }
    }
}

/// The metadata key of the pre-trained GP's kernel (`pretrain-kernel`).
const PRETRAINED_KERNEL: &str = "pretrained_kernel";

/// Keys written only when they apply (named improvements, provenance); absent means none.
fn optional<T: serde::de::DeserializeOwned>(all: &HashMap<String, String>, p: &str, key: &str) -> Result<Option<T>, PriorError> {
    all.get(key).map(|t| serde_json::from_str(t).map_err(|_| StoreError::Metadata { path: p.into(), key: key.into() }.into())).transpose()
}

/// Saves the network, its metadata and provenance as safetensors.
pub fn save_checkpoint(net: &PriorNet, path: &Path, domain: MechanismKind, provenance: &Provenance) -> Result<(), PriorError> {
    let vars = net.vs.variables();
    let mut names: Vec<&String> = vars.keys().collect();
    names.sort();
    let data: Vec<(String, Vec<f32>, Vec<usize>)> = names
        .iter()
        .map(|n| {
            let t = &vars[*n];
            let shape = t.size().iter().map(|&s| s as usize).collect();
            let v = network::to_f32_vec(t)?;
            Ok(((*n).clone(), v, shape))
        })
        .collect::<Result<_, tch::TchError>>()?;
    let arrays = data.iter().map(|(n, v, s)| (n.clone(), store::Array::F32(v, s.clone()))).collect();
    let mut meta = HashMap::new();
    Provenance { git_hash: Some(crate::GIT_HASH.into()), host: Some(crate::host::describe()), ..provenance.clone() }
        .write(&mut meta, path)?;
    meta.insert("format_version".into(), CHECKPOINT_VERSION.into());
    meta.insert("domain".into(), domain.name().into());
    meta.insert("hidden".into(), net.hidden.to_string());
    meta.insert("image_rows".into(), network::IMAGE_ROWS.to_string());
    meta.insert("image_cols".into(), network::IMAGE_COLS.to_string());
    if let Some(a) = net.action_affine() {
        meta.insert("action_affine".into(), meta_json(a, path)?);
    }
    // Written only when they differ from the reference, so faithful checkpoints stay as they were.
    if net.features != ActionFeatures::Raw {
        meta.insert("action_features".into(), meta_json(&net.features, path)?);
        meta.insert("feature_bounds".into(), meta_json(&net.feature_bounds, path)?);
    }
    if net.conditioning() != Conditioning::Concat {
        meta.insert("conditioning".into(), meta_json(&net.conditioning(), path)?);
    }
    if net.image_pool != 1 {
        meta.insert("image_pool".into(), net.image_pool.to_string());
    }
    if net.blind {
        meta.insert("blind".into(), "true".into());
    }
    if let Some(k) = &net.pretrained_kernel {
        meta.insert(PRETRAINED_KERNEL.into(), meta_json(k, path)?);
    }
    store::write(path, arrays, meta)?;
    Ok(())
}

/// A metadata value as JSON text.
fn meta_json(v: &impl serde::Serialize, path: &Path) -> Result<String, PriorError> {
    serde_json::to_string(v).map_err(|e| StoreError::Corrupt { path: path.display().to_string(), detail: e.to_string() }.into())
}

/// Loads a one-network checkpoint, checking version, domain (when given) and every parameter's
/// shape. An ensemble file is refused with [`PriorError::Ensemble`]: load it as a
/// [`PriorModel`].
pub fn load_checkpoint(
    path: &Path,
    expect_domain: Option<MechanismKind>,
    config: &Config,
    device: Device,
) -> Result<(PriorNet, CheckpointInfo), PriorError> {
    let file = Loaded::open(path)?;
    let all = file.metadata()?;
    if let Some(members) = ensemble::member_count(&all, file.path())? {
        return Err(PriorError::Ensemble { path: file.path().into(), members });
    }
    load_network(&file, &all, "", expect_domain, config, device)
}

/// The network whose metadata is `all` and whose tensors are named `prefix` + parameter name.
fn load_network(
    file: &Loaded,
    all: &HashMap<String, String>,
    prefix: &str,
    expect_domain: Option<MechanismKind>,
    config: &Config,
    device: Device,
) -> Result<(PriorNet, CheckpointInfo), PriorError> {
    let p = file.path().to_string();
    let meta = |k: &str| -> Result<&String, PriorError> {
        all.get(k).ok_or_else(|| StoreError::Metadata { path: p.clone(), key: format!("{prefix}{k}") }.into())
    };
    let version = meta("format_version")?;
    if version != CHECKPOINT_VERSION {
        return Err(PriorError::Version { path: p, got: version.clone(), expected: CHECKPOINT_VERSION.into() });
    }
    let domain: MechanismKind = meta("domain")?.parse().map_err(|_| StoreError::Metadata { path: p.clone(), key: "domain".into() })?;
    if let Some(d) = expect_domain
        && d != domain
    {
        return Err(PriorError::Domain { path: p, got: domain.name().into(), expected: d.name().into() });
    }
    let parse = |k: &str| -> Result<i64, PriorError> {
        meta(k)?.parse().map_err(|_| StoreError::Metadata { path: p.clone(), key: format!("{prefix}{k}") }.into())
    };
    let hidden = parse("hidden")?;
    let (rows, cols) = (parse("image_rows")?, parse("image_cols")?);
    if !(1..=4096).contains(&hidden) || rows != network::IMAGE_ROWS || cols != network::IMAGE_COLS {
        return Err(StoreError::Metadata { path: p, key: format!("{prefix}hidden/image_rows/image_cols") }.into());
    }
    let features: ActionFeatures = optional(all, &p, "action_features")?.unwrap_or_default();
    let conditioning: Conditioning = optional(all, &p, "conditioning")?.unwrap_or_default();
    let bounds: ActionBounds = optional(all, &p, "feature_bounds")?.unwrap_or_else(|| config.actions.clone());
    let image_pool: i64 = optional(all, &p, "image_pool")?.unwrap_or(1);
    let blind: bool = optional(all, &p, "blind")?.unwrap_or(false);
    if !crate::config::IMAGE_POOL_RANGE.contains(&image_pool) {
        return Err(StoreError::Metadata { path: p, key: format!("{prefix}image_pool") }.into());
    }
    let arch = network::Architecture {
        hidden,
        kernel: config.network.kernel_size,
        initial_temperature: config.network.initial_temperature,
        features,
        conditioning,
        image_pool,
        blind,
    };
    let mut net = PriorNet::build(device, &arch, &bounds);
    let mut vars = net.vs.variables();
    tch::no_grad(|| -> Result<(), PriorError> {
        for (name, var) in vars.iter_mut() {
            let stored = format!("{prefix}{name}");
            let (data, shape) = file.f32(&stored).map_err(|e| match e {
                StoreError::Missing { .. } => PriorError::MissingParameter { path: p.clone(), name: stored.clone() },
                other => other.into(),
            })?;
            let want = var.size();
            if shape.iter().map(|&s| s as i64).collect::<Vec<_>>() != want {
                return Err(PriorError::Shape { path: p.clone(), name: stored, got: shape, expected: want, hidden });
            }
            var.copy_(&Tensor::from_slice(&data).reshape(&want).to_device(device));
        }
        Ok(())
    })?;
    net.vs.set_kind(Kind::Float);
    net.set_action_affine(optional(all, &p, "action_affine")?);
    net.pretrained_kernel = optional(all, &p, PRETRAINED_KERNEL)?;
    let info = CheckpointInfo { domain, hidden, image_rows: rows, image_cols: cols, provenance: Provenance::read(all, &p)? };
    Ok((net, info))
}

/// The network as the GP's prior mean for one mechanism: its image encoded once.
#[derive(Debug, Clone)]
pub struct NetworkPrior {
    pub policy: PolicyType,
    pub z_im: Vec<f64>,
    /// Spatial-softmax keypoints in [−1, 1] (x, y), for drawing on the context image.
    pub keypoints: Vec<[f64; 2]>,
    /// Each keypoint's attention entropy, normalised (1 = uniform over the image).
    pub keypoint_entropy: Vec<f64>,
    head: ImageHead,
    pretrained_kernel: Option<crate::gp::PretrainedKernel>,
}

impl NetworkPrior {
    /// Encodes the image with [`encoder::ImageEncoder`] (plain Rust, the same bytes on every
    /// host) and specialises the head to it.
    pub fn new(net: &PriorNet, policy: PolicyType, image: &RgbImage, config: &Config) -> Result<Self, PriorError> {
        let input = network::normalised_image(image, &config.camera);
        let (rows, cols) = (image.height as usize, image.width as usize);
        let encoded = encoder::ImageEncoder::new(net)?
            .encode(&input, rows, cols)
            .ok_or(PriorError::ImageSize { got: (rows, cols), expected: (network::IMAGE_ROWS as usize, network::IMAGE_COLS as usize) })?;
        let head = net.head_weights()?.for_image(policy, &encoded.z);
        Ok(NetworkPrior {
            policy,
            z_im: encoded.z,
            keypoints: encoded.keypoints,
            keypoint_entropy: encoded.entropy,
            head,
            pretrained_kernel: net.pretrained_kernel.clone(),
        })
    }
}

impl PriorMean for NetworkPrior {
    fn mean_batch(&self, xs: &[f64], dim: usize, out: &mut [f64]) {
        for (i, o) in out.iter_mut().enumerate() {
            *o = self.head.eval(&xs[i * dim..(i + 1) * dim], None);
        }
    }

    fn mean_and_gradient(&self, x: &[f64], grad: &mut [f64]) -> Option<f64> {
        Some(self.head.eval(x, Some(grad)))
    }

    fn pretrained_kernel(&self) -> Option<&crate::gp::PretrainedKernel> {
        self.pretrained_kernel.as_ref()
    }
}

#[cfg(test)]
mod tests {
    use super::dataset::{Dataset, Sample};
    use super::network::image_tensor;
    use super::train::{Batching, batch_loss_for_test, train};
    use super::*;
    use crate::mechanism::{Mechanism, MechanismParams, SliderParams};
    use rand::Rng;

    /// Mechanisms whose image is a board with a red square at a position that sets the reward.
    fn synthetic(l: usize, m: usize) -> Dataset {
        let mut ds = Dataset::new(MechanismKind::Slider, serde_json::json!({"synthetic": true}));
        let mut rng = crate::mechanism::rng_for(11, 0);
        for k in 0..l {
            let (cx, cy) = (rng.random_range(10..100u32), rng.random_range(10..100u32));
            let mut img = RgbImage { width: 116, height: 118, data: [125u8, 108, 84].repeat(116 * 118) };
            for r in cy..cy + 8 {
                for c in cx..cx + 8 {
                    let i = ((r * 116 + c) * 3) as usize;
                    img.data[i..i + 3].copy_from_slice(&[153, 0, 0]);
                }
            }
            ds.images.push(img);
            ds.mechanisms.push(Mechanism {
                seed: k as u64,
                params: MechanismParams::Slider(SliderParams { x_offset: 0.0, z_offset: 0.0, range: 0.2, angle: cx as f64 / 116.0 * 3.0 }),
            });
            for _ in 0..m {
                let pitch: f64 = rng.random_range(-3.1..0.0);
                let q: f64 = rng.random_range(-0.25..0.25);
                let y = 0.1 * (-(pitch + cx as f64 / 116.0 * 3.0).powi(2)).exp() * q.abs() * 4.0;
                ds.samples.push(Sample {
                    mechanism: k,
                    policy: PolicyType::Prismatic,
                    params: vec![pitch, q],
                    net_motion: y,
                    steps: 100,
                    displacement: None,
                });
            }
        }
        ds
    }

    /// The image normalisation's lookup table gives every byte value of every channel the bits
    /// of the formula it replaced.
    #[test]
    fn normalised_image_matches_the_formula_for_every_byte() {
        let cam = Config::default().camera;
        let data: Vec<u8> = (0..256u32).flat_map(|v| [v as u8, (255 - v) as u8, (v * 7 % 256) as u8]).collect();
        let img = RgbImage { width: 16, height: 16, data };
        let got = super::network::normalised_image(&img, &cam);
        for i in 0..256 {
            let px = img.pixel((i % 16) as u32, (i / 16) as u32);
            for ch in 0..3 {
                let want = ((px[ch] as f64 / 255.0 - cam.norm_mean[ch]) / cam.norm_std[ch]) as f32;
                assert_eq!(got[ch * 256 + i].to_bits(), want.to_bits(), "channel {ch}, value {}", px[ch]);
            }
        }
    }

    #[test]
    fn parameter_count_at_h16() {
        let c = Config::default();
        let net = PriorNet::new(Device::Cpu, 16, c.network.kernel_size, 1.0);
        // The reference's 25,928 includes its unused fc3 (1,056) and fc4 (272).
        assert_eq!(net.parameter_count(), 25_928 - 1_328);
    }

    #[test]
    fn overfits_a_tiny_dataset() {
        let c = Config::default();
        let ds = synthetic(3, 16);
        let mut c = c;
        let t = &mut c.training;
        (t.epochs, t.validation_fraction, t.batching, t.mechanisms_per_batch, t.validate_every) = (120, 0.0, Batching::Grouped, 3, 1);
        t.device = crate::config::ComputeDevice::Cpu;
        let (_, logs) = train(&ds, &c, &mut |_| {}).unwrap();
        let (first, last) = (logs[0].train_loss, logs.last().unwrap().train_loss);
        assert!(last * 10.0 < first, "loss {first} -> {last}");
    }

    /// The validation pass reuses a batch's embedding for the next batch of the same images:
    /// the same loss, to the bit, as encoding every batch (13 interactions per mechanism in
    /// batches of 16: single-mechanism batches reuse, batches spanning two encode both).
    #[test]
    fn validation_reuses_embeddings_to_the_bit() {
        let c = Config::default();
        let ds = synthetic(6, 40);
        let mut c = c;
        (c.training.epochs, c.training.device) = (1, crate::config::ComputeDevice::Cpu);
        let (net, _) = train(&ds, &c, &mut |_| {}).unwrap();
        let (reused, per_batch, encodes) = super::train::validation_losses_for_test(&net, &ds, &c, 2);
        assert_eq!(reused.to_bits(), per_batch.to_bits(), "{reused} vs {per_batch}");
        // Mechanisms 2-5's 160 interactions in 10 batches of 16 hold {2} {2} {2,3} {3} {3} {4} {4}
        // {4,5} {5} {5}: 12 images encoded batch by batch, 8 with the reuse.
        assert_eq!(encodes, 8);
    }

    #[test]
    fn symmetry_augmentation_changes_training_and_repeats_exactly() {
        use crate::config::Augment;
        let c = Config::default();
        let ds = synthetic(3, 8);
        let run = |augment| {
            let mut c = c.clone();
            let t = &mut c.training;
            (t.epochs, t.validation_fraction, t.threads, t.augment, t.device) = (2, 0.0, 1, augment, crate::config::ComputeDevice::Cpu);
            train(&ds, &c, &mut |_| {}).unwrap().1.iter().map(|e| e.train_loss).collect::<Vec<_>>()
        };
        let (a, b, none) = (run(Augment::Symmetry), run(Augment::Symmetry), run(Augment::None));
        assert_eq!(a, b, "same seed, same augmented training");
        assert_ne!(a, none, "the augmentation must change what the network sees");
        assert!(a.iter().all(|l| l.is_finite()));
    }

    /// A warm start begins where `init` ended: its first epoch's loss is the trained network's,
    /// not a fresh one's; a network of another architecture is refused by name.
    #[test]
    fn warm_start_continues_from_the_initial_network_and_refuses_a_mismatch() {
        let mut c = cpu_config(30);
        let ds = synthetic(3, 16);
        let (trained, logs) = train(&ds, &c, &mut |_| {}).unwrap();
        c.training.epochs = 1;
        let (_, fresh) = train(&ds, &c, &mut |_| {}).unwrap();
        let (_, warm) = train::train_from(&ds, &c, Some(&trained), &mut |_| {}).unwrap();
        let ended = logs.last().unwrap().train_loss;
        assert!(warm[0].train_loss < 0.5 * fresh[0].train_loss, "warm {} vs fresh {}", warm[0].train_loss, fresh[0].train_loss);
        assert!(warm[0].train_loss < 3.0 * ended, "warm {} vs where it ended {ended}", warm[0].train_loss);
        let other = PriorNet::new(Device::Cpu, 8, c.network.kernel_size, 1.0);
        let e = train::train_from(&ds, &c, Some(&other), &mut |_| {}).unwrap_err();
        assert!(e.to_string().contains("warm-start"), "{e}");
        c.network.normalise_actions = true;
        let e = train::train_from(&ds, &c, Some(&trained), &mut |_| {}).unwrap_err();
        assert!(e.to_string().contains("action inputs"), "{e}");
    }

    /// The default config training on the CPU with one thread, validating every epoch on the
    /// training data (no split): what the loss-behaviour tests below compare.
    fn cpu_config(epochs: usize) -> Config {
        let mut c = Config::default();
        let t = &mut c.training;
        (t.epochs, t.validation_fraction, t.threads, t.validate_every, t.device) = (epochs, 0.0, 1, 1, crate::config::ComputeDevice::Cpu);
        c
    }

    /// The network's variable names, sorted (what a checkpoint holds).
    fn variable_names(n: &PriorNet) -> Vec<String> {
        let mut v: Vec<String> = n.vs.variables().into_keys().collect();
        v.sort();
        v
    }

    /// The displacement loss (`training.displacement_weight`): refused on data without
    /// displacements, trains the same variables as without (the checkpoint is the prior only),
    /// changes the training, and lowers its own loss; the dataset keeps the displacements.
    #[test]
    fn displacement_loss_needs_its_data_and_leaves_the_checkpoint_a_prior() {
        let mut c = cpu_config(40);
        let mut ds = synthetic(3, 16);
        c.training.displacement_weight = 1.0;
        let e = train(&ds, &c, &mut |_| {}).unwrap_err();
        assert!(e.to_string().contains("displacement"), "{e}");
        for s in &mut ds.samples {
            // A displacement along the commanded direction, as far as the reward says.
            let (p, q) = (s.params[0], s.params[1]);
            s.displacement = Some([s.net_motion * q.signum() * p.cos(), 0.0, -s.net_motion * q.signum() * p.sin()]);
        }
        let dir = std::env::temp_dir().join(format!("articulate-displacement-{}", std::process::id()));
        ds.save(&dir).unwrap();
        let back = Dataset::load(&dir).unwrap();
        for (a, b) in back.samples.iter().zip(&ds.samples) {
            assert_eq!(a.displacement, b.displacement.map(|d| d.map(|v| v as f32 as f64)), "stored as f32");
        }
        let _ = std::fs::remove_dir_all(&dir);
        let (with, logs) = train(&ds, &c, &mut |_| {}).unwrap();
        c.training.displacement_weight = 0.0;
        let (without, plain) = train(&ds, &c, &mut |_| {}).unwrap();
        assert_eq!(variable_names(&with), variable_names(&without));
        assert_ne!(logs.iter().map(|e| e.train_loss).collect::<Vec<_>>(), plain.iter().map(|e| e.train_loss).collect::<Vec<_>>());
        assert!(plain.iter().all(|e| e.auxiliary_loss.is_nan()));
        let (first, last) = (logs[0].auxiliary_loss, logs.last().unwrap().auxiliary_loss);
        assert!(last < 0.5 * first, "displacement loss {first} -> {last}");
        // The two auxiliary losses are exclusive, refused by the config before any training.
        c.training.displacement_weight = 1.0;
        c.training.optimum_weight = 1.0;
        assert!(c.validate().unwrap_err().to_string().contains("choose one auxiliary loss"));
        assert!(train(&ds, &c, &mut |_| {}).is_err());
    }

    /// The best-observed-action loss (`training.optimum_weight`): the same variables in the
    /// checkpoint, a different training, and its own loss falls (the synthetic image's square
    /// sets where the reward peaks, so the embedding can learn it).
    #[test]
    fn optimum_loss_trains_the_embedding_and_leaves_the_checkpoint_a_prior() {
        let mut c = cpu_config(40);
        let ds = synthetic(4, 16);
        c.training.optimum_weight = 1.0;
        let (with, logs) = train(&ds, &c, &mut |_| {}).unwrap();
        c.training.optimum_weight = 0.0;
        let (without, plain) = train(&ds, &c, &mut |_| {}).unwrap();
        assert_eq!(variable_names(&with), variable_names(&without));
        assert_ne!(logs.iter().map(|e| e.train_loss).collect::<Vec<_>>(), plain.iter().map(|e| e.train_loss).collect::<Vec<_>>());
        let (first, last) = (logs[0].auxiliary_loss, logs.last().unwrap().auxiliary_loss);
        assert!(last < 0.5 * first, "optimum loss {first} -> {last}");
    }

    #[test]
    fn datasets_of_the_same_mechanisms_merge_and_others_are_refused() {
        let a = synthetic(3, 4);
        let mut b = a.clone();
        b.samples.truncate(6);
        let merged = a.clone().merged(b.clone()).unwrap();
        assert_eq!(merged.samples.len(), 18);
        assert_eq!(merged.samples[12..], b.samples[..]);
        let e = a.clone().merged(synthetic(2, 4)).unwrap_err();
        assert!(e.to_string().contains("different mechanisms"), "{e}");
        let mut door = b;
        door.domain = MechanismKind::Door;
        assert!(a.merged(door).is_err());
    }

    #[test]
    fn a_prior_is_shown_the_images_it_was_trained_on_unless_the_config_names_a_style() {
        use crate::config::{Randomise, RenderConfig, RenderStyle};
        let randomised = RenderConfig { style: RenderStyle::Realistic, randomise: Some(Randomise::default()), ..Default::default() };
        let fixed = RenderConfig { style: RenderStyle::Realistic, ..Default::default() };
        let trained = Provenance { render: Some(randomised.clone()), ..Default::default() };
        assert_eq!(trained.render_for(&RenderConfig::default()), randomised, "a reference config adopts the prior's images");
        assert_eq!(trained.render_for(&fixed), fixed, "a realistic config is a deliberate choice");
        let legacy = Provenance::default();
        assert_eq!(legacy.render_for(&RenderConfig::default()), RenderConfig::default(), "before #28: the reference");
        assert_eq!(legacy.trained_render().label(), "reference");
    }

    /// The shipped realistic priors were drawn before the contrast floor (#34): their checkpoints
    /// read back as such, so they are shown and evaluated on the images they were trained on.
    #[test]
    fn a_randomised_checkpoint_from_before_the_floor_reads_without_it() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/priors/realistic-L100/slider.safetensors");
        let (_, info) = load_checkpoint(&path, None, &Config::default(), Device::Cpu).unwrap();
        let render = info.provenance.trained_render();
        assert_eq!(render.randomise, Some(crate::config::Randomise::without_contrast_floor()));
        assert_eq!(render.label(), "realistic-randomised-no-contrast-floor");
    }

    #[test]
    fn checkpoints_round_trip_and_bad_files_fail_cleanly() {
        let c = Config::default();
        let net = PriorNet::new(Device::Cpu, 8, c.network.kernel_size, 1.0);
        let dir = std::env::temp_dir().join(format!("articulate-ckpt-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("prior.safetensors");
        let provenance = Provenance {
            dataset: Some("runs/data".into()),
            training: Some(c.training.clone()),
            network: Some(c.network.clone()),
            mechanisms: Some(100),
            interactions: Some(10_000),
            best_validation_mse: Some(1.234e-4),
            git_hash: None,
            host: None,
            initialised_from: Some("runs/models/L90.safetensors".into()),
            render: Some(crate::config::RenderConfig {
                style: crate::config::RenderStyle::Realistic,
                randomise: Some(Default::default()),
                ..Default::default()
            }),
        };
        save_checkpoint(&net, &path, MechanismKind::Slider, &provenance).unwrap();
        let (loaded, info) = load_checkpoint(&path, Some(MechanismKind::Slider), &c, Device::Cpu).unwrap();
        assert_eq!(info.hidden, 8);
        // Provenance round-trips (the git hash is the build's own).
        assert_eq!(
            info.provenance,
            Provenance { git_hash: Some(crate::GIT_HASH.into()), host: Some(crate::host::describe()), ..provenance }
        );
        assert_eq!(
            info.provenance.summary(),
            format!("L = 100 · no augmentation · {} epochs · realistic randomised images · val MSE 1.2e-4", c.training.epochs)
        );
        let ds = synthetic(1, 4);
        let img = &ds.images[0];
        let (a, b) = (
            NetworkPrior::new(&net, PolicyType::Prismatic, img, &c).unwrap(),
            NetworkPrior::new(&loaded, PolicyType::Prismatic, img, &c).unwrap(),
        );
        for s in &ds.samples {
            assert_eq!(a.mean(&s.params), b.mean(&s.params));
        }
        // Wrong domain.
        assert!(matches!(load_checkpoint(&path, Some(MechanismKind::Door), &c, Device::Cpu), Err(PriorError::Domain { .. })));
        // Truncated.
        let bytes = std::fs::read(&path).unwrap();
        let bad = dir.join("truncated.safetensors");
        std::fs::write(&bad, &bytes[..bytes.len() / 2]).unwrap();
        let e = load_checkpoint(&bad, None, &c, Device::Cpu).unwrap_err();
        assert!(matches!(e, PriorError::Store(StoreError::Corrupt { .. })), "{e}");
        // Garbage.
        std::fs::write(&bad, b"not a checkpoint").unwrap();
        assert!(load_checkpoint(&bad, None, &c, Device::Cpu).is_err());
        // Metadata says h = 16 but the tensors are h = 8.
        let file = Loaded::open(&path).unwrap();
        let mut meta = file.metadata().unwrap();
        meta.insert("hidden".into(), "16".into());
        let vars = net.vs.variables();
        let data: Vec<(String, Vec<f32>, Vec<usize>)> = vars
            .iter()
            .map(|(n, t)| (n.clone(), Vec::<f32>::try_from(t.flatten(0, -1)).unwrap(), t.size().iter().map(|&s| s as usize).collect()))
            .collect();
        let arrays = data.iter().map(|(n, v, s)| (n.clone(), store::Array::F32(v, s.clone()))).collect();
        let mismatched = dir.join("mismatched.safetensors");
        store::write(&mismatched, arrays, meta).unwrap();
        let e = load_checkpoint(&mismatched, None, &c, Device::Cpu).unwrap_err();
        assert!(matches!(e, PriorError::Shape { .. }), "{e}");
        assert!(e.to_string().contains("expects"), "{e}");
        // A provenance key that does not parse is named, not dropped.
        let file = Loaded::open(&path).unwrap();
        let mut meta = file.metadata().unwrap();
        meta.insert("mechanisms".into(), "a hundred".into());
        let arrays = data.iter().map(|(n, v, s)| (n.clone(), store::Array::F32(v, s.clone()))).collect();
        store::write(&mismatched, arrays, meta).unwrap();
        let e = load_checkpoint(&mismatched, None, &c, Device::Cpu).unwrap_err();
        assert!(matches!(&e, PriorError::Store(StoreError::Metadata { key, .. }) if key == "mechanisms"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn batched_rust_head_equals_tch_forward_and_its_gradient() {
        let c = Config::default();
        for normalise in [false, true] {
            let mut net = PriorNet::new(Device::Cpu, 16, c.network.kernel_size, 1.0);
            if normalise {
                net.set_action_normalisation(&c.actions);
                // Round trip through a checkpoint keeps the normalisation.
                let path = std::env::temp_dir().join(format!("articulate-norm-{}.safetensors", std::process::id()));
                save_checkpoint(&net, &path, MechanismKind::Slider, &Provenance::default()).unwrap();
                let (back, _) = load_checkpoint(&path, None, &c, Device::Cpu).unwrap();
                assert_eq!(back.action_affine(), net.action_affine());
                let _ = std::fs::remove_file(&path);
            }
            let ds = synthetic(1, 20);
            let mut kinks = 0;
            let prior = NetworkPrior::new(&net, PolicyType::Prismatic, &ds.images[0], &c).unwrap();
            let xs: Vec<f64> = ds.samples.iter().flat_map(|s| s.params.clone()).collect();
            let mut batched = vec![0.0; ds.samples.len()];
            prior.mean_batch(&xs, 2, &mut batched);
            let img = image_tensor(&ds.images[0], &c.camera).unsqueeze(0);
            for (i, s) in ds.samples.iter().enumerate() {
                let a = Tensor::from_slice(&s.params.iter().map(|&v| v as f32).collect::<Vec<_>>()).reshape([1, 2]);
                let one = tch::no_grad(|| net.forward(PolicyType::Prismatic, &a, &img)).double_value(&[0]);
                assert!((one - batched[i]).abs() < 1e-5, "sample {i}: tch {one} vs batched {}", batched[i]);
                let mut g = [0.0; 2];
                prior.mean_and_gradient(&s.params, &mut g);
                for (j, gj) in g.iter().enumerate() {
                    match central_difference(&prior, &s.params, j) {
                        Some(fd) => assert!((fd - gj).abs() < 1e-6 + 1e-4 * fd.abs(), "gradient {j}: {gj} vs {fd}"),
                        None => kinks += 1,
                    }
                }
            }
            assert!(kinks <= 4, "{kinks} of 40 gradient checks sat on a ReLU kink");
        }
    }

    /// ∂prior/∂x_j by central differences, or None when h = 1e-5 and 1e-6 disagree: a ReLU kink
    /// lies within h of x (the networks here are random), where a difference is no derivative.
    fn central_difference(prior: &NetworkPrior, x: &[f64], j: usize) -> Option<f64> {
        let fd = |h: f64| {
            let (mut p, mut m) = (x.to_vec(), x.to_vec());
            p[j] += h;
            m[j] -= h;
            (prior.mean(&p) - prior.mean(&m)) / (2.0 * h)
        };
        let (coarse, fine) = (fd(1e-5), fd(1e-6));
        ((coarse - fine).abs() <= 1e-4 * (1.0 + fine.abs())).then_some(fine)
    }

    /// Every named architecture: the plain-Rust head (FiLM folded, seam-free features chained)
    /// equals the tch forward pass, its gradient equals finite differences, and a checkpoint
    /// round trip keeps the architecture.
    #[test]
    fn named_architectures_agree_between_rust_and_tch_and_survive_a_checkpoint() {
        use crate::config::{ActionFeatures, Conditioning};
        use network::Architecture;
        let c = Config::default();
        let img = synthetic(1, 1).images.remove(0);
        let mut rng = crate::mechanism::rng_for(4, 0);
        for features in [ActionFeatures::Raw, ActionFeatures::SeamFree] {
            for conditioning in [Conditioning::Concat, Conditioning::Film] {
                let arch = Architecture { features, conditioning, ..Architecture::from_config(&c.network) };
                tch::manual_seed(3);
                let net = PriorNet::build(Device::Cpu, &arch, &c.actions);
                let path =
                    std::env::temp_dir().join(format!("articulate-arch-{}-{features:?}{conditioning:?}.safetensors", std::process::id()));
                save_checkpoint(&net, &path, MechanismKind::Door, &Provenance::default()).unwrap();
                let (back, _) = load_checkpoint(&path, None, &c, Device::Cpu).unwrap();
                let _ = std::fs::remove_file(&path);
                assert_eq!((back.features, back.conditioning()), (features, conditioning));
                for policy in [PolicyType::Prismatic, PolicyType::Revolute] {
                    let prior = NetworkPrior::new(&back, policy, &img, &c).unwrap();
                    let t = image_tensor(&img, &c.camera).unsqueeze(0);
                    for _ in 0..5 {
                        let x: Vec<f64> = policy.bounds(&c.actions).iter().map(|b| rng.random_range(b[0]..b[1])).collect();
                        let a = Tensor::from_slice(&x.iter().map(|&v| v as f32).collect::<Vec<_>>()).reshape([1, x.len() as i64]);
                        let want = tch::no_grad(|| net.forward(policy, &a, &t)).double_value(&[0]);
                        assert!((prior.mean(&x) - want).abs() < 1e-5, "{arch:?} {policy:?}: rust {} vs tch {want}", prior.mean(&x));
                        let mut g = vec![0.0; x.len()];
                        prior.mean_and_gradient(&x, &mut g);
                        for (j, gj) in g.iter().enumerate() {
                            // None: a ReLU kink within h (random network); no derivative to compare.
                            if let Some(fd) = central_difference(&prior, &x, j) {
                                assert!((fd - gj).abs() < 1e-5 + 1e-3 * fd.abs(), "{arch:?} {policy:?} ∂/∂x{j}: {gj} vs {fd}");
                            }
                        }
                    }
                }
            }
        }
    }

    /// The no-image control (`network.blind`): two different images give the same prior, the
    /// checkpoint keeps the flag, and a blind network is not a warm start for a seeing one.
    #[test]
    fn a_blind_network_ignores_its_image_and_survives_a_checkpoint() {
        use network::Architecture;
        let mut c = Config::default();
        c.network.blind = true;
        let images = synthetic(2, 1).images;
        assert_ne!(images[0], images[1]);
        tch::manual_seed(5);
        let net = PriorNet::build(Device::Cpu, &Architecture::from_config(&c.network), &c.actions);
        let path = std::env::temp_dir().join(format!("articulate-blind-{}.safetensors", std::process::id()));
        save_checkpoint(&net, &path, MechanismKind::Slider, &Provenance::default()).unwrap();
        let (back, _) = load_checkpoint(&path, None, &Config::default(), Device::Cpu).unwrap();
        let _ = std::fs::remove_file(&path);
        assert!(back.blind, "the checkpoint records the control");
        let x = [-1.0, 0.1];
        let priors: Vec<f64> =
            images.iter().map(|img| NetworkPrior::new(&back, PolicyType::Prismatic, img, &c).unwrap().mean(&x)).collect();
        assert_eq!(priors[0], priors[1], "one prior for every image");
        let e = train::train_from(&synthetic(2, 4), &cpu_config(1), Some(&back), &mut |_| {}).unwrap_err();
        assert!(e.to_string().contains("image use"), "blind into seeing is refused: {e}");
    }

    #[test]
    fn grouped_encoding_gives_the_same_loss_and_gradients() {
        let c = Config::default();
        tch::manual_seed(0);
        let net = PriorNet::new(Device::Cpu, 8, c.network.kernel_size, 1.0);
        let ds = synthetic(3, 6);
        let batch: Vec<usize> = (0..ds.samples.len()).collect();
        let grads = |grouped: bool| {
            net.vs.trainable_variables().iter_mut().for_each(|t| t.zero_grad());
            let loss = batch_loss_for_test(&net, &ds, &c, PolicyType::Prismatic, &batch, grouped);
            loss.backward();
            let g: Vec<Vec<f32>> = net
                .vs
                .trainable_variables()
                .iter()
                .filter(|t| t.grad().defined())
                .map(|t| Vec::<f32>::try_from(t.grad().flatten(0, -1)).unwrap())
                .collect();
            (loss.double_value(&[]), g)
        };
        let (la, ga) = grads(true);
        let (lb, gb) = grads(false);
        assert!((la - lb).abs() < 1e-5 * la.abs().max(1e-9), "loss {la} vs {lb}");
        // f32 sums over 13,455 softmax positions in another order: compare per tensor, relative
        // to its norm (a wrong image-to-interaction mapping gives O(1) differences).
        // (conv2's bias has an exactly-zero true gradient, softmax being shift invariant, so its
        // numerical noise is bounded against the largest gradient instead.)
        assert_eq!(ga.len(), gb.len());
        let norm = |v: &[f32]| v.iter().map(|y| y * y).sum::<f32>().sqrt();
        let scale = gb.iter().map(|g| norm(g)).fold(0.0f32, f32::max);
        for (a, b) in ga.iter().zip(&gb) {
            let diff: f32 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f32>().sqrt();
            assert!(diff <= 1e-4 * norm(b) + 1e-5 * scale, "gradient differs by {diff} (norm {}, largest {scale})", norm(b));
        }
    }

    #[test]
    fn dataset_round_trips_on_disk() {
        let ds = synthetic(2, 5);
        let dir = std::env::temp_dir().join(format!("articulate-ds-{}", std::process::id()));
        ds.save(&dir).unwrap();
        let back = Dataset::load(&dir).unwrap();
        assert_eq!(back.images, ds.images);
        assert_eq!(back.samples.len(), ds.samples.len());
        for (a, b) in back.samples.iter().zip(&ds.samples) {
            assert_eq!(a.mechanism, b.mechanism);
            assert!((a.net_motion - b.net_motion).abs() < 1e-7);
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
