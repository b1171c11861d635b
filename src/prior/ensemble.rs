//! A prior file that holds one network or several (an ensemble, whose prior is the members'
//! mean: [`crate::gp::EnsemblePrior`]), so that `--prior FILE` takes either.
//!
//! Layout: an ensemble file has the top-level metadata `format_version`, `domain` and
//! `ensemble_members = K`; member k's tensors and metadata are those of its own checkpoint
//! with the prefix `member{k}.`. A one-network checkpoint is unchanged.

use super::checkpoint::{key, load_network};
use super::network::PriorNet;
use super::store::{self, Loaded, StoreError};
use super::{CHECKPOINT_VERSION, CheckpointInfo, NetworkPrior, PriorError};
use crate::action::PolicyType;
use crate::config::Config;
use crate::gp::{EnsemblePrior, PriorMean};
use crate::mechanism::MechanismKind;
use crate::raster::RgbImage;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use tch::Device;

fn prefix(k: usize) -> String {
    format!("member{k}.")
}

/// How many members the file's metadata says it holds (None: a one-network checkpoint).
pub(super) fn member_count(all: &HashMap<String, String>, path: &str) -> Result<Option<usize>, PriorError> {
    let Some(text) = all.get(key::ENSEMBLE_MEMBERS) else { return Ok(None) };
    match text.parse::<usize>() {
        Ok(k) if k > 0 => Ok(Some(k)),
        _ => Err(StoreError::Metadata { path: path.into(), key: key::ENSEMBLE_MEMBERS.into() }.into()),
    }
}

/// Member k's metadata: the keys with its prefix, the prefix removed.
fn member_metadata(all: &HashMap<String, String>, k: usize) -> HashMap<String, String> {
    let p = prefix(k);
    all.iter().filter_map(|(key, v)| key.strip_prefix(&p).map(|rest| (rest.to_string(), v.clone()))).collect()
}

/// One member of a prior file: its metadata (prefix removed) and its tensors' name prefix.
type MemberSource = (HashMap<String, String>, String);

/// Each member's metadata and tensor-name prefix: the file itself, or an ensemble's members.
fn member_sources(all: &HashMap<String, String>, path: &str) -> Result<Vec<MemberSource>, PriorError> {
    Ok(match member_count(all, path)? {
        None => vec![(all.clone(), String::new())],
        Some(n) => (0..n).map(|i| (member_metadata(all, i), prefix(i))).collect(),
    })
}

/// Every member of an opened prior file, loaded and checked.
fn load_members(
    file: &Loaded,
    sources: &[MemberSource],
    expect_domain: Option<MechanismKind>,
    config: &Config,
    device: Device,
) -> Result<Vec<(PriorNet, CheckpointInfo)>, PriorError> {
    sources.iter().map(|(meta, p)| load_network(file, meta, p, expect_domain, config, device)).collect()
}

/// The networks of one prior file (one, or an ensemble's members).
pub struct PriorModel {
    members: Vec<(PriorNet, CheckpointInfo)>,
}

/// One mechanism's prior from a [`PriorModel`], and what the explorer draws of it.
pub struct EncodedPrior {
    pub mean: Arc<dyn PriorMean>,
    /// The first member's own prior, whose encoder is the one read (keypoints and their
    /// attention entropy); for one network it is `mean` itself.
    pub first: Arc<NetworkPrior>,
    /// How many networks the mean is over.
    pub members: usize,
}

impl PriorModel {
    /// Loads a checkpoint or an ensemble file, checking every member as `load_checkpoint` does.
    pub fn load(path: &Path, expect_domain: Option<MechanismKind>, config: &Config, device: Device) -> Result<Self, PriorError> {
        let file = Loaded::open(path)?;
        let sources = member_sources(&file.metadata()?, file.path())?;
        Ok(PriorModel { members: load_members(&file, &sources, expect_domain, config, device)? })
    }

    /// Several files' networks as one model (their prior is the mean over all of them).
    pub fn pooled(models: impl IntoIterator<Item = PriorModel>) -> Result<Self, PriorError> {
        let members: Vec<_> = models.into_iter().flat_map(|m| m.members).collect();
        if members.is_empty() {
            return Err(PriorError::EnsembleInput("no networks".into()));
        }
        Ok(PriorModel { members })
    }

    pub fn members(&self) -> &[(PriorNet, CheckpointInfo)] {
        &self.members
    }

    /// Consumes the model into its members (for callers that pool several files).
    pub fn into_members(self) -> Vec<(PriorNet, CheckpointInfo)> {
        self.members
    }

    /// One line for people: the member's provenance, or "ensemble of K · <each distinct recipe
    /// once> · val MSE lo–hi".
    pub fn summary(&self) -> String {
        if let [(_, only)] = self.members.as_slice() {
            return only.provenance.summary();
        }
        let mut recipes: Vec<String> = vec![];
        for (_, info) in &self.members {
            let s = super::Provenance { best_validation_mse: None, ..info.provenance.clone() }.summary();
            if !recipes.contains(&s) {
                recipes.push(s);
            }
        }
        let mses: Vec<f64> = self.members.iter().filter_map(|(_, i)| i.provenance.best_validation_mse).collect();
        let range = match mses.iter().copied().reduce(f64::min).zip(mses.iter().copied().reduce(f64::max)) {
            Some((lo, hi)) => format!(" · val MSE {lo:.1e}–{hi:.1e}"),
            None => String::new(),
        };
        format!("ensemble of {} · {}{range}", self.members.len(), recipes.join("; "))
    }

    /// The prior of the mechanism whose context image is `image`: the mean over members.
    pub fn encode(&self, policy: PolicyType, image: &RgbImage, config: &Config) -> Result<EncodedPrior, PriorError> {
        encode_with(self.members.iter().map(|(n, _)| n), policy, image, config)
    }
}

/// The mean prior of `nets` for one image (one net: its own prior, unwrapped).
fn encode_with<'a>(
    nets: impl IntoIterator<Item = &'a PriorNet>,
    policy: PolicyType,
    image: &RgbImage,
    config: &Config,
) -> Result<EncodedPrior, PriorError> {
    let priors = nets.into_iter().map(|n| NetworkPrior::new(n, policy, image, config).map(Arc::new)).collect::<Result<Vec<_>, _>>()?;
    let first = priors.first().cloned().ok_or_else(|| PriorError::EnsembleInput("no networks".into()))?;
    let members = priors.len();
    let mean: Arc<dyn PriorMean> = match members {
        1 => first.clone(),
        _ => Arc::new(
            EnsemblePrior::new(priors.into_iter().map(|p| p as Arc<dyn PriorMean>).collect())
                .ok_or_else(|| PriorError::EnsembleInput("no networks".into()))?,
        ),
    };
    Ok(EncodedPrior { mean, first, members })
}

/// Writes the members of `inputs` (checkpoints or ensembles, flattened) as one ensemble file,
/// after loading each to check it (all in the first one's domain). Returns the number of members.
pub fn write_ensemble(inputs: &[PathBuf], out: &Path, config: &Config) -> Result<usize, PriorError> {
    let mut domain = None;
    let mut arrays: Vec<(String, Vec<f32>, Vec<usize>)> = vec![];
    let mut meta = HashMap::new();
    let mut k = 0;
    for path in inputs {
        let file = Loaded::open(path)?;
        let sources = member_sources(&file.metadata()?, file.path())?;
        let members = load_members(&file, &sources, domain, config, Device::Cpu)?;
        domain = domain.or(members.first().map(|(_, info)| info.domain));
        for (member_meta, from) in sources {
            let to = prefix(k);
            meta.extend(member_meta.into_iter().map(|(key, v)| (format!("{to}{key}"), v)));
            for name in file.names()?.into_iter().filter(|n| n.starts_with(&from)) {
                let (data, shape) = file.f32(&name)?;
                arrays.push((format!("{to}{}", &name[from.len()..]), data, shape));
            }
            k += 1;
        }
    }
    let domain = domain.ok_or_else(|| PriorError::EnsembleInput("give at least one prior".into()))?;
    meta.insert(key::FORMAT_VERSION.into(), CHECKPOINT_VERSION.into());
    meta.insert(key::DOMAIN.into(), domain.name().into());
    meta.insert(key::ENSEMBLE_MEMBERS.into(), k.to_string());
    let views = arrays.iter().map(|(n, v, s)| (n.clone(), store::Array::F32(v, s.clone()))).collect();
    store::write(out, views, meta)?;
    Ok(k)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::prior::{Provenance, load_checkpoint, save_checkpoint};

    fn image() -> RgbImage {
        let (rows, cols) = (super::super::network::IMAGE_ROWS as usize, super::super::network::IMAGE_COLS as usize);
        let data = (0..rows * cols * 3).map(|i| (i * 37 % 251) as u8).collect();
        RgbImage { width: cols as u32, height: rows as u32, data }
    }

    #[test]
    fn an_ensemble_file_is_the_mean_of_its_members_and_refuses_what_it_should() {
        let c = Config::default();
        let dir = std::env::temp_dir().join(format!("articulate-ensemble-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let paths: Vec<PathBuf> = (0..3).map(|i| dir.join(format!("m{i}.safetensors"))).collect();
        let nets: Vec<PriorNet> = (0..3).map(|i| PriorNet::new(Device::Cpu, 8 + 4 * i, c.network.kernel_size, 1.0)).collect();
        let provenance = Provenance { mechanisms: Some(100), ..Default::default() };
        for (n, p) in nets.iter().zip(&paths) {
            save_checkpoint(n, p, MechanismKind::Door, &provenance).unwrap();
        }
        // Two files, then that ensemble with a third checkpoint: nested ensembles flatten.
        let pair = dir.join("pair.safetensors");
        assert_eq!(write_ensemble(&paths[..2], &pair, &c).unwrap(), 2);
        let all = dir.join("all.safetensors");
        assert_eq!(write_ensemble(&[pair.clone(), paths[2].clone()], &all, &c).unwrap(), 3);
        let model = PriorModel::load(&all, Some(MechanismKind::Door), &c, Device::Cpu).unwrap();
        assert_eq!(model.members().len(), 3);
        assert_eq!(model.members().iter().map(|(_, i)| i.hidden).collect::<Vec<_>>(), vec![8, 12, 16]);
        assert!(model.summary().starts_with("ensemble of 3 · L = 100"), "{}", model.summary());
        let img = image();
        let encoded = model.encode(PolicyType::Revolute, &img, &c).unwrap();
        let singles: Vec<NetworkPrior> = nets.iter().map(|n| NetworkPrior::new(n, PolicyType::Revolute, &img, &c).unwrap()).collect();
        for x in [[0.3, 0.07, -0.4], [4.0, 0.12, -1.2]] {
            let want = singles.iter().map(|p| p.mean(&x)).sum::<f64>() / 3.0;
            assert!((encoded.mean.mean(&x) - want).abs() < 1e-6, "{} vs {want}", encoded.mean.mean(&x));
        }
        assert_eq!(encoded.first.keypoints, singles[0].keypoints);
        // A one-network file loads as a model of one, equal to that network.
        let one = PriorModel::load(&paths[1], None, &c, Device::Cpu).unwrap().encode(PolicyType::Revolute, &img, &c).unwrap();
        assert_eq!(one.mean.mean(&[1.0, 0.1, -0.5]), singles[1].mean(&[1.0, 0.1, -0.5]));
        // Refused: one-network readers, the wrong domain, mixed domains, a missing member, no input.
        assert!(matches!(load_checkpoint(&all, None, &c, Device::Cpu), Err(PriorError::Ensemble { members: 3, .. })));
        assert!(matches!(PriorModel::load(&all, Some(MechanismKind::Slider), &c, Device::Cpu), Err(PriorError::Domain { .. })));
        let slider = dir.join("slider.safetensors");
        save_checkpoint(&nets[0], &slider, MechanismKind::Slider, &provenance).unwrap();
        let mixed = write_ensemble(&[paths[0].clone(), slider], &dir.join("mixed.safetensors"), &c);
        assert!(matches!(mixed, Err(PriorError::Domain { .. })));
        assert!(!dir.join("mixed.safetensors").exists(), "a refused ensemble writes nothing");
        let file = Loaded::open(&pair).unwrap();
        let mut meta = file.metadata().unwrap();
        meta.insert(key::ENSEMBLE_MEMBERS.into(), "3".into());
        let data: Vec<(String, Vec<f32>, Vec<usize>)> = file
            .names()
            .unwrap()
            .into_iter()
            .map(|n| {
                let (v, s) = file.f32(&n).unwrap();
                (n, v, s)
            })
            .collect();
        let broken = dir.join("broken.safetensors");
        store::write(&broken, data.iter().map(|(n, v, s)| (n.clone(), store::Array::F32(v, s.clone()))).collect(), meta).unwrap();
        let e = PriorModel::load(&broken, None, &c, Device::Cpu).err().expect("a member the file lacks");
        assert!(e.to_string().contains("member2."), "{e}");
        assert!(matches!(write_ensemble(&[], &dir.join("none.safetensors"), &c), Err(PriorError::EnsembleInput(_))));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
