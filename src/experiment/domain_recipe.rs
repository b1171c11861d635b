//! A domain's departures from an experiment's shared recipe (`[slider]` / `[door]` in an
//! experiment file): its own training-data strategies and training keys. One file can then run a
//! recipe whose halves differ — doors learning from GP-UCB + Random data with the optimum loss,
//! which hurts sliders (docs/results/studies/paper-plus.md) — under one protocol, one evaluation and one table.

use super::Strategy;
use crate::config::{Config, TrainingConfig};
use crate::mechanism::MechanismKind;
use serde::{Deserialize, Serialize};

/// `[door]`: what this domain does differently; every key left out is the experiment's.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DomainRecipe {
    /// Replaces the experiment's `strategies` for this domain.
    #[serde(default)]
    pub strategies: Option<Vec<Strategy>>,
    /// Keys of `[config.training]` set for this domain only (`[door.training]`).
    #[serde(default)]
    pub training: toml::Table,
    /// Named option (a curriculum; unset: the chain's first link trains from scratch): the
    /// warm-start chain's first link starts from this checkpoint — e.g. a prior trained on flat
    /// images, carried on to realistic ones. Its network section must be this config's. The
    /// chain's L then counts only this run's mechanisms; the checkpoint's own are in its
    /// provenance (`initialised_from`). Needs `warm_start`; the no-image twin ignores it (an
    /// image network cannot start a blind one).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub warm_start_from: Option<std::path::PathBuf>,
}

impl DomainRecipe {
    /// The experiment's training section with this domain's keys on top. An unknown key or a
    /// value of the wrong type is an error naming the domain, never ignored.
    pub fn training(&self, base: &TrainingConfig, domain: MechanismKind) -> Result<TrainingConfig, String> {
        if self.training.is_empty() {
            return Ok(base.clone());
        }
        crate::config::with_keys(base, &self.training).map_err(|e| format!("[{domain}.training]: {e}"))
    }

    /// `config` with this domain's training section, validated as a whole.
    pub fn config(&self, config: &Config, domain: MechanismKind) -> Result<Config, String> {
        let mut c = config.clone();
        c.training = self.training(&config.training, domain)?;
        c.validate().map_err(|e| format!("[{domain}.training]: {e}"))?;
        Ok(c)
    }
}

/// `[slider]` or `[door]` of a file (experiment and continual files both carry the pair).
pub fn pick<'a>(slider: &'a Option<DomainRecipe>, door: &'a Option<DomainRecipe>, domain: MechanismKind) -> Option<&'a DomainRecipe> {
    match domain {
        MechanismKind::Slider => slider.as_ref(),
        MechanismKind::Door => door.as_ref(),
    }
}

/// The config `domain` trains with: `config` with its recipe's training keys on top (`file`
/// names the file in the error).
pub fn domain_config(
    config: &Config,
    recipe: Option<&DomainRecipe>,
    domain: MechanismKind,
    file: &str,
) -> Result<Config, super::ExperimentError> {
    match recipe {
        None => Ok(config.clone()),
        Some(r) => r.config(config, domain).map_err(|why| super::ExperimentError::Recipe { path: file.to_string(), why }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn recipe(text: &str) -> DomainRecipe {
        toml::from_str(text).unwrap()
    }

    /// A domain's keys replace the experiment's; the rest stay the experiment's, not the defaults.
    #[test]
    fn domain_keys_override_only_what_they_name() {
        let mut base = TrainingConfig { epochs: 40, ..Default::default() };
        base.interactions_per_mechanism = 100;
        let door = recipe("strategies = [\"gp-ucb-random\"]\n[training]\noptimum_weight = 0.1\ninteractions_per_mechanism = 200\n");
        let t = door.training(&base, MechanismKind::Door).unwrap();
        assert_eq!((t.epochs, t.optimum_weight, t.interactions_per_mechanism), (40, 0.1, 200));
        assert_eq!(door.strategies, Some(vec![Strategy::GpUcbRandom]));
        assert_eq!(DomainRecipe::default().training(&base, MechanismKind::Slider).unwrap(), base);
    }

    /// A misspelt key, a wrong type or an invalid combination is refused with the domain named.
    #[test]
    fn bad_domain_keys_are_refused_by_name() {
        let base = Config::default();
        let e = recipe("[training]\noptimum_wieght = 0.1\n").config(&base, MechanismKind::Door).unwrap_err();
        assert!(e.contains("[door.training]") && e.contains("optimum_wieght"), "{e}");
        let e = recipe("[training]\nepochs = \"many\"\n").config(&base, MechanismKind::Slider).unwrap_err();
        assert!(e.contains("[slider.training]"), "{e}");
        let both = "[training]\noptimum_weight = 0.1\ndisplacement_weight = 0.1\n";
        assert!(recipe(both).config(&base, MechanismKind::Door).unwrap_err().contains("auxiliary"));
        assert!(toml::from_str::<DomainRecipe>("strategy = [\"random\"]\n").is_err(), "unknown recipe key");
    }
}
