//! The shipped priors' manifest (`assets/priors/manifest.toml`): each file's tier, recipe,
//! data, the command that reproduces it and its test scores. The checkpoints record how they
//! were made ([`super::Provenance`]); [`Manifest::check`] compares the two so that the manifest
//! cannot drift from the files it describes.

use super::ensemble::PriorModel;
use crate::config::{Augment, Config};
use crate::mechanism::MechanismKind;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The manifest's file name inside the priors folder.
pub const MANIFEST: &str = "manifest.toml";

/// Where the shipped priors live, relative to the repository root.
pub const PRIORS_DIR: &str = "assets/priors";

/// The explorer's and every `--prior`'s default for `domain`, relative to [`PRIORS_DIR`].
pub fn default_file(domain: MechanismKind) -> PathBuf {
    PathBuf::from(format!("{domain}.safetensors"))
}

/// [`default_file`] under [`PRIORS_DIR`].
pub fn default_prior_path(domain: MechanismKind) -> PathBuf {
    Path::new(PRIORS_DIR).join(default_file(domain))
}

#[derive(Debug, thiserror::Error)]
pub enum ManifestError {
    #[error("reading {path}: {cause}")]
    Read { path: String, cause: std::io::Error },
    #[error("{path}: {cause}")]
    Toml { path: String, cause: toml::de::Error },
    #[error("{path}: {why}")]
    Invalid { path: String, why: String },
}

/// `assets/priors/manifest.toml`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    #[serde(rename = "prior")]
    pub priors: Vec<Entry>,
}

/// One shipped prior file.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Entry {
    /// Path relative to the priors folder.
    pub file: PathBuf,
    /// `best` (the explorer's default), `paper-plus-L100`, `faithful-L100` or `realistic-L100`.
    pub tier: String,
    pub domain: MechanismKind,
    /// The recipe in words.
    pub recipe: String,
    /// What it was trained on.
    pub data: String,
    /// Training mechanisms L.
    pub mechanisms: usize,
    /// Epochs of its own training (a chain link's, not the chain's total).
    pub epochs: usize,
    pub augment: Augment,
    #[serde(default)]
    pub optimum_weight: f64,
    pub image_pool: usize,
    /// The images it was trained on (`RenderConfig::label`): `reference` unless named.
    #[serde(default = "reference_images")]
    pub images: String,
    /// Best validation MSE, as the checkpoint records it (two significant digits).
    pub best_validation_mse: f64,
    /// The command that reproduces it, and where the file lands.
    pub reproduce: String,
    /// Its scores on the test seeds.
    pub test: TestScores,
}

/// Interactions to success of CPP (median, q25, q75) and the successes of NN-only (zero-shot)
/// and CPP-T (T = 10) on `count` novel mechanisms from `seed_start`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TestScores {
    pub seed_start: u64,
    pub count: usize,
    pub cpp: [f64; 3],
    pub nn_only: usize,
    pub cpp_t: usize,
}

/// One way a file and its manifest entry disagree.
#[derive(Debug, Clone, PartialEq)]
pub struct Disagreement {
    pub file: PathBuf,
    pub what: String,
}

impl std::fmt::Display for Disagreement {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.file.display(), self.what)
    }
}

impl Manifest {
    /// Reads `dir/manifest.toml`.
    pub fn load(dir: &Path) -> Result<Self, ManifestError> {
        let path = dir.join(MANIFEST);
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(&path).map_err(|cause| ManifestError::Read { path: shown.clone(), cause })?;
        let m: Manifest = toml::from_str(&text).map_err(|cause| ManifestError::Toml { path: shown.clone(), cause })?;
        for domain in [MechanismKind::Slider, MechanismKind::Door] {
            let default = default_file(domain);
            if !m.priors.iter().any(|e| e.file == default && e.domain == domain) {
                return Err(ManifestError::Invalid {
                    path: shown,
                    why: format!("no entry for the explorer's default {}", default.display()),
                });
            }
        }
        Ok(m)
    }

    /// Loads every listed file and compares what its checkpoint records with its entry; also
    /// reports `.safetensors` files in `dir` that the manifest does not list.
    pub fn check(&self, dir: &Path, config: &Config) -> Vec<Disagreement> {
        let mut found = self.unlisted(dir);
        for e in &self.priors {
            match e.load(dir, config) {
                Ok(model) => found.extend(e.agrees_with(&model)),
                Err(d) => found.push(d),
            }
        }
        found
    }

    /// `.safetensors` files in `dir` that no entry lists.
    pub fn unlisted(&self, dir: &Path) -> Vec<Disagreement> {
        match safetensors_under(dir) {
            Ok(files) => files
                .into_iter()
                .filter(|f| !self.priors.iter().any(|e| &e.file == f))
                .map(|file| Disagreement { file, what: "not in the manifest".into() })
                .collect(),
            Err(e) => vec![Disagreement { file: dir.to_path_buf(), what: format!("cannot be listed: {e}") }],
        }
    }
}

impl Entry {
    /// The listed file, loaded for its domain (a failure is a disagreement like any other).
    pub fn load(&self, dir: &Path, config: &Config) -> Result<PriorModel, Disagreement> {
        PriorModel::load(&dir.join(&self.file), Some(self.domain), config, tch::Device::Cpu)
            .map_err(|e| self.disagree(format!("does not load: {e}")))
    }

    /// What the loaded checkpoint records against what the entry says (empty: they agree).
    pub fn agrees_with(&self, model: &PriorModel) -> Vec<Disagreement> {
        let [(_, info)] = model.members() else {
            return vec![self.disagree(format!("holds {} networks; the manifest lists single networks", model.members().len()))];
        };
        let p = &info.provenance;
        let mut out = vec![];
        let mut differ = |field: &str, recorded: String, listed: String| {
            if recorded != listed {
                out.push(self.disagree(format!("{field}: the checkpoint records {recorded}, the manifest says {listed}")));
            }
        };
        let opt = |v: Option<String>| v.unwrap_or_else(|| "nothing".into());
        differ("L", opt(p.mechanisms.map(|v| v.to_string())), self.mechanisms.to_string());
        differ("epochs", opt(p.training.as_ref().map(|t| t.epochs.to_string())), self.epochs.to_string());
        differ("augment", opt(p.training.as_ref().map(|t| format!("{:?}", t.augment))), format!("{:?}", self.augment));
        differ("optimum_weight", opt(p.training.as_ref().map(|t| t.optimum_weight.to_string())), self.optimum_weight.to_string());
        differ("image_pool", opt(p.network.as_ref().map(|n| n.image_pool.to_string())), self.image_pool.to_string());
        differ("images", p.trained_render().label(), self.images.clone());
        let mse = |v: f64| format!("{v:.1e}");
        differ("best_validation_mse", opt(p.best_validation_mse.map(mse)), mse(self.best_validation_mse));
        out
    }

    fn disagree(&self, what: String) -> Disagreement {
        Disagreement { file: self.file.clone(), what }
    }
}

fn reference_images() -> String {
    "reference".into()
}

/// `.safetensors` files under `dir`, relative to it, sorted.
fn safetensors_under(dir: &Path) -> std::io::Result<Vec<PathBuf>> {
    let mut out = vec![];
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d)? {
            let path = e?.path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|x| x == "safetensors")
                && let Ok(rel) = path.strip_prefix(dir)
            {
                out.push(rel.to_path_buf());
            }
        }
    }
    out.sort();
    Ok(out)
}
