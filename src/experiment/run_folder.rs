//! What every run of the protocol and of the closed loop shares: the resolved record written
//! once per run (`resolved.json`), which jobs a shard runs, and the evaluation set (a domain
//! and a seed range → its mechanisms and their context images). `evaluate` and `priors
//! --evaluate` draw their mechanisms through the same [`EvaluationSet`].

use super::ExperimentError;
use crate::config::Config;
use crate::fsutil::write_atomic;
use crate::mechanism::{Mechanism, MechanismKind};
use crate::render::{ContextRenderer, RgbImage};
use std::path::Path;

/// Which jobs this process runs: job k belongs to shard k mod count.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Shard {
    /// Whether job `k` (in the run's fixed job order) is this shard's.
    pub fn runs(&self, k: usize) -> bool {
        k % self.count == self.index
    }
}

impl std::str::FromStr for Shard {
    type Err = String;
    /// "i/n", 0 ≤ i < n.
    fn from_str(text: &str) -> Result<Self, String> {
        let (i, n) = text.split_once('/').ok_or_else(|| format!("`{text}`: a shard is INDEX/COUNT, e.g. 0/3"))?;
        let parse = |v: &str| v.trim().parse::<usize>().map_err(|e| format!("`{text}`: {e}"));
        let (index, count) = (parse(i)?, parse(n)?);
        if count == 0 || index >= count {
            return Err(format!("`{text}`: need 0 ≤ INDEX < COUNT"));
        }
        Ok(Shard { index, count })
    }
}

/// Writes `out/resolved.json`: the run's own record (`fields`: its config under its name, its
/// seeds) with what every run records — the git hash, the counting convention and the host.
pub fn write_resolved(out: &Path, fields: serde_json::Value) -> Result<(), ExperimentError> {
    let mut resolved = serde_json::json!({"git_hash": crate::GIT_HASH, "counting": super::COUNTING, "host": crate::host::describe()});
    if let (Some(all), serde_json::Value::Object(own)) = (resolved.as_object_mut(), fields) {
        all.extend(own);
    }
    write_atomic(&out.join("resolved.json"), &serde_json::to_string_pretty(&resolved)?)?;
    Ok(())
}

/// The mechanisms of one domain a run evaluates on: `count` from `seed_start`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EvaluationSet {
    pub domain: MechanismKind,
    pub seed_start: u64,
    pub count: usize,
}

impl EvaluationSet {
    pub fn mechanisms(&self, config: &Config) -> Vec<Mechanism> {
        (0..self.count as u64).map(|i| Mechanism::from_seed(self.domain, self.seed_start + i, config)).collect()
    }

    /// Their context images, rendered in one pipelined batch.
    pub fn images(&self, renderer: &mut ContextRenderer, config: &Config) -> Result<Vec<RgbImage>, ExperimentError> {
        Ok(renderer.render_context_batch(&self.mechanisms(config))?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_split_the_jobs_and_bad_ones_are_refused() {
        let shards: Vec<Shard> = ["0/3", "1/3", "2/3"].iter().map(|s| s.parse().unwrap()).collect();
        for k in 0..10 {
            assert_eq!(shards.iter().filter(|s| s.runs(k)).count(), 1, "job {k} runs exactly once");
        }
        for bad in ["3/3", "1", "0/0", "a/2"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
        let set = EvaluationSet { domain: MechanismKind::Door, seed_start: 1_000_000, count: 3 };
        let c = Config::default();
        assert_eq!(set.mechanisms(&c)[2], Mechanism::from_seed(MechanismKind::Door, 1_000_002, &c));
    }
}
