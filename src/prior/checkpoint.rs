//! The checkpoint format: one network's tensors and metadata in a safetensors file
//! (`store`), its provenance, and the one table of the metadata's keys. Checkpoints written
//! before a key existed read back as what they were then (the legacy training layout, a
//! randomised render section without the contrast floor); an ensemble file holds members in
//! the same format under a prefix (`ensemble`).

use super::network::{self, PriorNet};
use super::store::{self, Loaded, StoreError};
use super::{PriorError, ensemble};
use crate::config::{ActionBounds, ActionFeatures, Conditioning, Config};
use crate::mechanism::MechanismKind;
use std::collections::HashMap;
use std::path::Path;
use tch::{Device, Kind, Tensor};

/// Every metadata key of a checkpoint (an ensemble's member k carries the same keys under its
/// prefix). Keys of named improvements are written only when they differ from the reference.
pub mod key {
    pub const FORMAT_VERSION: &str = "format_version";
    pub const DOMAIN: &str = "domain";
    pub const HIDDEN: &str = "hidden";
    pub const IMAGE_ROWS: &str = "image_rows";
    pub const IMAGE_COLS: &str = "image_cols";
    pub const ACTION_AFFINE: &str = "action_affine";
    pub const ACTION_FEATURES: &str = "action_features";
    pub const FEATURE_BOUNDS: &str = "feature_bounds";
    pub const CONDITIONING: &str = "conditioning";
    pub const IMAGE_POOL: &str = "image_pool";
    pub const BLIND: &str = "blind";
    /// The deeper encoder (`network.residual_blocks`, `network.encoder_width`).
    pub const RESIDUAL_BLOCKS: &str = "residual_blocks";
    pub const ENCODER_WIDTH: &str = "encoder_width";
    /// `network.keypoint_presence`.
    pub const KEYPOINT_PRESENCE: &str = "keypoint_presence";
    /// The pre-trained GP's kernel (`pretrain-kernel`).
    pub const PRETRAINED_KERNEL: &str = "pretrained_kernel";
    // Provenance.
    pub const DATASET: &str = "dataset";
    pub const TRAINING: &str = "training";
    pub const NETWORK: &str = "network";
    pub const MECHANISMS: &str = "mechanisms";
    pub const INTERACTIONS: &str = "interactions";
    pub const BEST_MSE: &str = "best_validation_mse";
    pub const GIT_HASH: &str = "git_hash";
    pub const INITIALISED_FROM: &str = "initialised_from";
    pub const RENDER: &str = "render";
    pub const HOST: &str = "host";
    /// An ensemble file's member count (`prior::ensemble`).
    pub const ENSEMBLE_MEMBERS: &str = "ensemble_members";
}

/// Version of the checkpoint layout; loading another one is an error.
pub const CHECKPOINT_VERSION: &str = "1";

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
    fn write(&self, meta: &mut HashMap<String, String>, path: &Path) -> Result<(), PriorError> {
        let mut put = |k: &str, v: Option<String>| {
            if let Some(v) = v {
                meta.insert(k.into(), v);
            }
        };
        put(key::DATASET, self.dataset.clone());
        put(key::MECHANISMS, self.mechanisms.map(|v| v.to_string()));
        put(key::INTERACTIONS, self.interactions.map(|v| v.to_string()));
        put(key::BEST_MSE, self.best_validation_mse.map(|v| format!("{v:.4e}")));
        put(key::GIT_HASH, self.git_hash.clone());
        put(key::INITIALISED_FROM, self.initialised_from.clone());
        put(key::TRAINING, self.training.as_ref().map(|t| meta_json(t, path)).transpose()?);
        put(key::NETWORK, self.network.as_ref().map(|n| meta_json(n, path)).transpose()?);
        put(key::RENDER, self.render.as_ref().map(|r| meta_json(r, path)).transpose()?);
        put(key::HOST, self.host.as_ref().map(|h| meta_json(h, path)).transpose()?);
        Ok(())
    }

    /// Reads what is there; a key that is present but does not parse is an error naming it.
    fn read(all: &HashMap<String, String>, p: &str) -> Result<Self, PriorError> {
        let bad = |key: &str| -> PriorError { StoreError::Metadata { path: p.into(), key: key.into() }.into() };
        let number = |key: &str| all.get(key).map(|t| t.parse::<usize>().map_err(|_| bad(key))).transpose();
        let (training, network) = match optional::<crate::config::TrainingConfig>(all, p, key::TRAINING) {
            Ok(t) => (t, optional(all, p, key::NETWORK)?),
            Err(e) => Self::read_legacy_training(all, p)?.map(|(t, n)| (Some(t), Some(n))).ok_or(e)?,
        };
        Ok(Provenance {
            dataset: all.get(key::DATASET).cloned(),
            training,
            network,
            mechanisms: number(key::MECHANISMS)?,
            interactions: number(key::INTERACTIONS)?,
            best_validation_mse: all.get(key::BEST_MSE).map(|t| t.parse::<f64>().map_err(|_| bad(key::BEST_MSE))).transpose()?,
            git_hash: all.get(key::GIT_HASH).cloned(),
            initialised_from: all.get(key::INITIALISED_FROM).cloned(),
            render: Self::read_render(all, p)?,
            host: optional(all, p, key::HOST)?,
        })
    }

    /// The render section; a randomised one written before #34 has no `min_delta_e` and was
    /// drawn without a contrast floor (not the floor today's default would read into it).
    fn read_render(all: &HashMap<String, String>, p: &str) -> Result<Option<crate::config::RenderConfig>, PriorError> {
        let Some(mut v) = optional::<serde_json::Value>(all, p, key::RENDER)? else { return Ok(None) };
        if let Some(r) = v.get_mut("randomise").and_then(|r| r.as_object_mut()) {
            r.entry("min_delta_e").or_insert(serde_json::json!(0.0));
        }
        let bad = || -> PriorError { StoreError::Metadata { path: p.into(), key: key::RENDER.into() }.into() };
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
            let mut v: serde_json::Value = serde_json::from_str(all.get(key::TRAINING)?).ok()?;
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
            action_features: optional(all, p, key::ACTION_FEATURES)?.unwrap_or_default(),
            conditioning: optional(all, p, key::CONDITIONING)?.unwrap_or_default(),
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
    meta.insert(key::FORMAT_VERSION.into(), CHECKPOINT_VERSION.into());
    meta.insert(key::DOMAIN.into(), domain.name().into());
    meta.insert(key::HIDDEN.into(), net.hidden.to_string());
    meta.insert(key::IMAGE_ROWS.into(), network::IMAGE_ROWS.to_string());
    meta.insert(key::IMAGE_COLS.into(), network::IMAGE_COLS.to_string());
    if let Some(a) = net.action_affine() {
        meta.insert(key::ACTION_AFFINE.into(), meta_json(a, path)?);
    }
    // Written only when they differ from the reference, so faithful checkpoints stay as they were.
    if net.features != ActionFeatures::Raw {
        meta.insert(key::ACTION_FEATURES.into(), meta_json(&net.features, path)?);
        meta.insert(key::FEATURE_BOUNDS.into(), meta_json(&net.feature_bounds, path)?);
    }
    if net.conditioning() != Conditioning::Concat {
        meta.insert(key::CONDITIONING.into(), meta_json(&net.conditioning(), path)?);
    }
    if net.image_pool != 1 {
        meta.insert(key::IMAGE_POOL.into(), net.image_pool.to_string());
    }
    if net.blind {
        meta.insert(key::BLIND.into(), "true".into());
    }
    if net.residual_blocks() > 0 {
        meta.insert(key::RESIDUAL_BLOCKS.into(), net.residual_blocks().to_string());
    }
    if net.encoder_width() != net.hidden {
        meta.insert(key::ENCODER_WIDTH.into(), net.encoder_width().to_string());
    }
    if net.keypoint_presence() {
        meta.insert(key::KEYPOINT_PRESENCE.into(), "true".into());
    }
    if let Some(k) = &net.pretrained_kernel {
        meta.insert(key::PRETRAINED_KERNEL.into(), meta_json(k, path)?);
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
pub(super) fn load_network(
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
    let version = meta(key::FORMAT_VERSION)?;
    if version != CHECKPOINT_VERSION {
        return Err(PriorError::Version { path: p, got: version.clone(), expected: CHECKPOINT_VERSION.into() });
    }
    let domain: MechanismKind =
        meta(key::DOMAIN)?.parse().map_err(|_| StoreError::Metadata { path: p.clone(), key: key::DOMAIN.into() })?;
    if let Some(d) = expect_domain
        && d != domain
    {
        return Err(PriorError::Domain { path: p, got: domain.name().into(), expected: d.name().into() });
    }
    let parse = |k: &str| -> Result<i64, PriorError> {
        meta(k)?.parse().map_err(|_| StoreError::Metadata { path: p.clone(), key: format!("{prefix}{k}") }.into())
    };
    let hidden = parse(key::HIDDEN)?;
    let (rows, cols) = (parse(key::IMAGE_ROWS)?, parse(key::IMAGE_COLS)?);
    if !(1..=4096).contains(&hidden) || rows != network::IMAGE_ROWS || cols != network::IMAGE_COLS {
        return Err(StoreError::Metadata { path: p, key: format!("{prefix}hidden/image_rows/image_cols") }.into());
    }
    let features: ActionFeatures = optional(all, &p, key::ACTION_FEATURES)?.unwrap_or_default();
    let conditioning: Conditioning = optional(all, &p, key::CONDITIONING)?.unwrap_or_default();
    let bounds: ActionBounds = optional(all, &p, key::FEATURE_BOUNDS)?.unwrap_or_else(|| config.actions.clone());
    let image_pool: i64 = optional(all, &p, key::IMAGE_POOL)?.unwrap_or(1);
    let blind: bool = optional(all, &p, key::BLIND)?.unwrap_or(false);
    if !crate::config::IMAGE_POOL_RANGE.contains(&image_pool) {
        return Err(StoreError::Metadata { path: p, key: format!("{prefix}image_pool") }.into());
    }
    let residual_blocks: usize = optional(all, &p, key::RESIDUAL_BLOCKS)?.unwrap_or(0);
    let width: i64 = optional(all, &p, key::ENCODER_WIDTH)?.unwrap_or(hidden);
    if residual_blocks > crate::config::RESIDUAL_BLOCKS_MAX || !crate::config::ENCODER_WIDTH_RANGE.contains(&width) {
        return Err(StoreError::Metadata { path: p, key: format!("{prefix}residual_blocks/encoder_width") }.into());
    }
    let arch = network::Architecture {
        hidden,
        kernel: config.network.kernel_size,
        initial_temperature: config.network.initial_temperature,
        features,
        conditioning,
        image_pool,
        blind,
        residual_blocks,
        width,
        presence: optional(all, &p, key::KEYPOINT_PRESENCE)?.unwrap_or(false),
    };
    let mut net = {
        let _generator = super::network::torch_generator();
        PriorNet::build(device, &arch, &bounds)
    };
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
    net.set_action_affine(optional(all, &p, key::ACTION_AFFINE)?);
    net.pretrained_kernel = optional(all, &p, key::PRETRAINED_KERNEL)?;
    let info = CheckpointInfo { domain, hidden, image_rows: rows, image_cols: cols, provenance: Provenance::read(all, &p)? };
    Ok((net, info))
}

#[cfg(test)]
mod tests {
    use super::*;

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

    /// The shipped realistic door prior was drawn before the contrast floor (#34), the slider
    /// prior since 2026-12-25 with it: each checkpoint reads back as it was drawn, so each is shown
    /// and evaluated on the images it was trained on.
    #[test]
    fn randomised_checkpoints_read_back_as_they_were_drawn() {
        let trained = |file: &str| {
            let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/priors/realistic-L100").join(file);
            load_checkpoint(&path, None, &Config::default(), Device::Cpu).unwrap().1.provenance.trained_render()
        };
        let door = trained("door.safetensors");
        assert_eq!(door.randomise, Some(crate::config::Randomise::without_contrast_floor()));
        assert_eq!(door.label(), "realistic-randomised-no-contrast-floor");
        let slider = trained("slider.safetensors");
        assert_eq!(slider.randomise, Some(crate::config::Randomise::default()));
        assert_eq!(slider.label(), "realistic-randomised");
    }
}
