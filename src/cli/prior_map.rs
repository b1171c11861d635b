//! `articulate prior-map`: a prior's polar map of one mechanism as numbers, for figures.
//!
//! The disc uses the explorer's mapping (`explorer::heatmap::Slice`): angle = the direction seen
//! in the 3D view and the context image (sliders: the handle's motion; doors: towards the
//! hinge), radius = |q| for sliders and the radius for doors (q at its full opening).

use anyhow::{Context, Result};
use articulate::action::Action;
use articulate::config::Config;
use articulate::explorer::heatmap::Slice;
use articulate::mechanism::{Mechanism, MechanismKind};
use clap::Args;
use std::path::PathBuf;

#[derive(Args)]
pub struct PriorMapArgs {
    #[arg(long, value_enum)]
    pub domain: MechanismKind,
    #[arg(long)]
    pub seed: u64,
    /// Prior network checkpoint (default assets/priors/DOMAIN.safetensors).
    #[arg(long)]
    pub prior: Option<PathBuf>,
    /// Pixels across the disc.
    #[arg(long, default_value_t = 161)]
    pub size: usize,
    #[arg(long)]
    pub json: PathBuf,
}

impl PriorMapArgs {
    pub fn run(self, config: &Config) -> Result<()> {
        anyhow::ensure!((8..=2048).contains(&self.size), "--size {} must be within 8..=2048", self.size);
        let path = super::prior_or_default(self.prior, self.domain);
        let model = super::load_model(config, self.domain, &path)?;
        let image = super::context_images(config, self.domain, self.seed, 1)?.remove(0);
        let policy = articulate::action::PolicyType::matched(self.domain);
        let prior = model.encode(policy, &image, config).context("encoding the context image")?.mean;
        let m = Mechanism::from_seed(self.domain, self.seed, config);
        let slice = Slice::default_for(self.domain, config);
        let b = &config.actions;
        let n = self.size;
        // Row-major, v (row) down as on screen; null outside the disc.
        let values: Vec<Option<f64>> = (0..n * n)
            .map(|k| {
                let (u, v) = (((k % n) as f64 + 0.5) / n as f64, ((k / n) as f64 + 0.5) / n as f64);
                slice.action_at(u, v, b).map(|a| prior.mean(&a.params))
            })
            .collect();
        let truth = slice.uv(&Action::ground_truth(&m, config), b);
        let out = serde_json::json!({
            "mechanism": {"kind": m.kind(), "seed": self.seed, "params": m.params_json()},
            "prior": path.display().to_string(),
            "provenance": model.summary(),
            "mechanisms": model.members()[0].1.provenance.mechanisms,
            "r_star": m.max_net_motion(config),
            "size": n,
            "values": values,
            "ground_truth_uv": truth,
            "git_hash": articulate::GIT_HASH,
        });
        articulate::fsutil::write_atomic(&self.json, serde_json::to_string(&out)?)?;
        tracing::info!("wrote {}", self.json.display());
        Ok(())
    }
}
