//! `articulate collect` and `articulate train`: the prior's data and its training.

use anyhow::{Context, Result};
use articulate::config::Config;
use articulate::config::{Batching, ComputeDevice};
use articulate::experiment::{CollectSpec, Strategy};
use articulate::mechanism::{Mechanism, MechanismKind};
use articulate::prior::dataset::Dataset;
use articulate::render::ContextRenderer;
use clap::Args;
use std::path::PathBuf;

#[derive(Args)]
pub struct CollectArgs {
    #[arg(long, value_enum)]
    pub domain: MechanismKind,
    #[arg(long, value_enum, default_value_t = Strategy::GpUcb)]
    pub strategy: Strategy,
    /// L, the number of training mechanisms.
    #[arg(long, default_value_t = 100)]
    pub mechanisms: usize,
    /// M, interactions per mechanism.
    #[arg(long, default_value_t = 100)]
    pub interactions: usize,
    #[arg(long, default_value_t = 0)]
    pub seed_start: u64,
    /// Output folder (resumable: a killed run continues from its log).
    #[arg(long)]
    pub out: PathBuf,
}

#[derive(Args)]
pub struct TrainArgs {
    /// Training data (`collect`'s folder). Repeat it to train on several datasets of the same
    /// mechanisms together (e.g. GP-UCB and Random data of the same seeds).
    #[arg(long, required = true)]
    pub data: Vec<PathBuf>,
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long)]
    pub epochs: Option<usize>,
    #[arg(long)]
    pub batch_size: Option<usize>,
    #[arg(long)]
    pub hidden: Option<i64>,
    #[arg(long)]
    pub seed: Option<u64>,
    /// Batching (default `training.batching`, grouped).
    #[arg(long, value_enum)]
    pub batching: Option<Batching>,
    /// Where to train (default `training.device`, auto: CUDA when available).
    #[arg(long, value_enum)]
    pub device: Option<ComputeDevice>,
    /// Grouped batching: mechanisms per batch (default `training.mechanisms_per_batch`).
    #[arg(long)]
    pub mechanisms_per_batch: Option<usize>,
    /// Grouped batching: interactions of each mechanism per batch (default `training.interactions_per_mechanism`).
    #[arg(long)]
    pub interactions_per_mechanism: Option<usize>,
    /// libtorch threads (default `training.threads`).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Normalise action inputs to [−1, 1] (`network.normalise_actions`; the reference feeds them raw).
    #[arg(long)]
    pub normalise_actions: bool,
    /// Training-data augmentation (default `training.augment`, none as the reference).
    #[arg(long, value_enum)]
    pub augment: Option<articulate::config::Augment>,
    /// Learning-rate schedule (default `training.schedule`, constant as the reference).
    #[arg(long, value_enum)]
    pub schedule: Option<articulate::config::Schedule>,
    /// Action encoder input (default `network.action_features`, raw as the reference).
    #[arg(long, value_enum)]
    pub action_features: Option<articulate::config::ActionFeatures>,
    /// Image-action conditioning (default `network.conditioning`, concat as the reference).
    #[arg(long, value_enum)]
    pub conditioning: Option<articulate::config::Conditioning>,
    /// Initial spatial-softmax temperature (default `network.initial_temperature`, 1.0).
    #[arg(long)]
    pub temperature: Option<f64>,
    /// Weight of the auxiliary handle-displacement loss (default `training.displacement_weight`, 0: off).
    #[arg(long)]
    pub displacement_weight: Option<f64>,
    /// Weight of the auxiliary best-observed-action loss on the image embedding (default
    /// `training.optimum_weight`, 0: off).
    #[arg(long)]
    pub optimum_weight: Option<f64>,
    /// Average-pool the image by this factor before the encoder (default `network.image_pool`, 1: none).
    #[arg(long)]
    pub image_pool: Option<i64>,
    /// The no-image control (`network.blind`): the same network, data and recipe with every
    /// image replaced by a blank one — the prior over actions alone.
    #[arg(long)]
    pub no_image: bool,
    /// Start from this checkpoint's weights (a warm start) instead of a fresh initialisation; it
    /// must have the network this command trains.
    #[arg(long)]
    pub init: Option<std::path::PathBuf>,
    /// Use only the first L mechanisms and M interactions of each.
    #[arg(long)]
    pub l: Option<usize>,
    #[arg(long)]
    pub m: Option<usize>,
}

impl CollectArgs {
    pub fn run(self, config: &Config) -> Result<()> {
        let CollectArgs { domain, strategy, mechanisms, interactions, seed_start, out } = self;
        let spec = CollectSpec { domain, strategy, mechanisms, interactions, seed_start };
        let t0 = std::time::Instant::now();
        let bar = super::progress_bar(mechanisms as u64, &format!("collect {domain} ({strategy:?})"));
        let collected = articulate::experiment::collect(&spec, config, &out.join("collect-log.jsonl"), &|n| bar.set_position(n as u64))
            .context("collecting")?;
        bar.finish_and_clear();
        let t_sim = t0.elapsed().as_secs_f64();
        let mechs: Vec<Mechanism> = collected.iter().map(|c| c.mechanism).collect();
        let images = ContextRenderer::new(config)?.render_context_batch(&mechs)?;
        let info = serde_json::json!({"collect": spec, "resolved": config, "git_hash": articulate::GIT_HASH, "simulation_seconds": t_sim});
        let ds = articulate::experiment::dataset_from(domain, info, &collected, images, &config.render);
        ds.save(&out)?;
        let (m, n, s) = (ds.mechanisms.len(), ds.samples.len(), t0.elapsed().as_secs_f64());
        tracing::info!("wrote {} ({m} mechanisms, {n} interactions) in {s:.1} s", out.display());
        Ok(())
    }
}

impl TrainArgs {
    /// The config with this command's flags applied (validated): one source of truth for
    /// the training that runs and for what its checkpoint records.
    fn apply(&self, mut config: Config) -> Result<Config> {
        let n = &mut config.network;
        n.hidden = self.hidden.unwrap_or(n.hidden);
        n.normalise_actions |= self.normalise_actions;
        n.action_features = self.action_features.unwrap_or(n.action_features);
        n.conditioning = self.conditioning.unwrap_or(n.conditioning);
        n.initial_temperature = self.temperature.unwrap_or(n.initial_temperature);
        n.image_pool = self.image_pool.unwrap_or(n.image_pool);
        n.blind |= self.no_image;
        let t = &mut config.training;
        t.epochs = self.epochs.unwrap_or(t.epochs);
        t.batch_size = self.batch_size.unwrap_or(t.batch_size);
        t.seed = self.seed.unwrap_or(t.seed);
        t.batching = self.batching.unwrap_or(t.batching);
        t.device = self.device.unwrap_or(t.device);
        t.mechanisms_per_batch = self.mechanisms_per_batch.unwrap_or(t.mechanisms_per_batch);
        t.interactions_per_mechanism = self.interactions_per_mechanism.unwrap_or(t.interactions_per_mechanism);
        t.threads = self.threads.unwrap_or(t.threads);
        t.augment = self.augment.unwrap_or(t.augment);
        t.schedule = self.schedule.unwrap_or(t.schedule);
        t.displacement_weight = self.displacement_weight.unwrap_or(t.displacement_weight);
        t.optimum_weight = self.optimum_weight.unwrap_or(t.optimum_weight);
        config.validate().context("the train flags give an invalid configuration")?;
        Ok(config)
    }

    pub fn run(self, config: Config) -> Result<()> {
        let (l, m) = (self.l.unwrap_or(usize::MAX), self.m.unwrap_or(usize::MAX));
        let mut merged: Option<Dataset> = None;
        for path in &self.data {
            let ds = Dataset::load(path).with_context(|| format!("loading {}", path.display()))?.prefix(l, m);
            merged = Some(match merged {
                None => ds,
                Some(all) => all.merged(ds).with_context(|| format!("merging {}", path.display()))?,
            });
        }
        let ds = merged.context("no --data given")?;
        let config = self.apply(config)?;
        let bar = super::progress_bar(config.training.epochs as u64, &format!("train on {} interactions", ds.samples.len()));
        let dataset = self.data.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(" + ");
        let device = articulate::prior::train::tch_device(config.training.device)?;
        let init = match &self.init {
            Some(p) => Some(
                articulate::prior::load_checkpoint(p, Some(ds.domain), &config, device)
                    .with_context(|| format!("loading the initial network {}", p.display()))?
                    .0,
            ),
            None => None,
        };
        let from = self.init.as_ref().map(|p| p.display().to_string());
        let logs = articulate::experiment::train_to_checkpoint_from(&ds, &config, init.as_ref(), from, &self.out, &dataset, &mut |e| {
            bar.inc(1);
            let mut line =
                format!("epoch {:>3}: train {:.3e}  validation {:.3e}  {:.1} s", e.epoch, e.train_loss, e.validation_loss, e.seconds);
            if e.auxiliary_loss.is_finite() {
                line += &format!("  auxiliary {:.3e}", e.auxiliary_loss);
            }
            if bar.is_hidden() { tracing::info!("{line}") } else { bar.println(line) }
        })
        .context("training")?;
        bar.finish_and_clear();
        let best = logs.iter().filter(|e| e.validation_loss.is_finite()).map(|e| e.validation_loss).fold(f64::INFINITY, f64::min);
        tracing::info!("wrote {} (best validation loss {best:.3e}) and {}", self.out.display(), self.out.with_extension("csv").display());
        Ok(())
    }
}

/// `articulate ensemble`: several priors as one file whose prior is the mean of its members.
#[derive(Args)]
pub struct EnsembleArgs {
    /// A member: a checkpoint or an ensemble file (flattened); repeat for each.
    #[arg(long = "prior", required = true)]
    pub priors: Vec<PathBuf>,
    /// The ensemble file to write.
    #[arg(long)]
    pub out: PathBuf,
}

impl EnsembleArgs {
    pub fn run(self, config: &Config) -> Result<()> {
        let n = articulate::prior::write_ensemble(&self.priors, &self.out, config)
            .with_context(|| format!("writing the ensemble {}", self.out.display()))?;
        tracing::info!("wrote {} ({n} members)", self.out.display());
        Ok(())
    }
}

/// `articulate pretrain-kernel`: the pre-trained GP's kernel (Wang, Kim and Kaelbling 2018),
/// one (σ_f², ℓ, σₙ²) fitted across the training mechanisms by the summed marginal likelihood
/// of their residuals under a prior mean (normally the no-image prior, `train --no-image`).
/// Written into a copy of the prior file (`--out FILE.safetensors`): `evaluate --agent
/// pretrained-gp --prior FILE` is then the pre-trained GP (its mean and kernel from the L
/// training mechanisms, no image); or, with `--out FILE.toml`, as a `[gp]` config section.
#[derive(Args)]
pub struct PretrainKernelArgs {
    /// Training data (`collect`'s folder): the mechanisms the kernel is fitted on.
    #[arg(long)]
    pub data: PathBuf,
    /// The prior mean whose residuals the kernel models.
    #[arg(long)]
    pub prior: PathBuf,
    /// The prior file to write (the prior with its kernel), or a config file (`.toml`: a
    /// `[gp]` section).
    #[arg(long)]
    pub out: PathBuf,
}

impl PretrainKernelArgs {
    pub fn run(self, config: &Config) -> Result<()> {
        let ds = Dataset::load(&self.data).with_context(|| format!("loading {}", self.data.display()))?;
        let (mut net, info) = articulate::prior::load_checkpoint(&self.prior, Some(ds.domain), config, tch::Device::Cpu)
            .with_context(|| format!("loading the prior {}", self.prior.display()))?;
        if !net.blind {
            tracing::warn!(
                "{} sees the image: the kernel is fitted to its residuals, but it is not the no-image control",
                self.prior.display()
            );
        }
        let t0 = std::time::Instant::now();
        let fitted = articulate::experiment::pretrain::fit_shared_kernel(&ds, &net, config)?;
        let k = &fitted.kernel;
        if self.out.extension().is_none_or(|e| e != "toml") {
            net.pretrained_kernel = Some(k.clone());
            articulate::prior::save_checkpoint(&net, &self.out, ds.domain, &info.provenance)
                .with_context(|| format!("writing {}", self.out.display()))?;
            tracing::info!("wrote {} in {:.1} s: {:?}", self.out.display(), t0.elapsed().as_secs_f64(), k);
            return Ok(());
        }
        let prismatic = articulate::action::PolicyType::matched(ds.domain) == articulate::action::PolicyType::Prismatic;
        let scales = if prismatic { "prismatic_length_scales" } else { "revolute_length_scales" };
        let text = format!(
            "# The pre-trained GP's kernel: `articulate pretrain-kernel --data {} --prior {}`\n\
             # ({} mechanisms, {} interactions, summed marginal likelihood per point {:.4}).\n\
             [gp]\nsignal_variance = {:e}\n{scales} = {:?}\nnoise_variance = {:e}\n",
            self.data.display(),
            self.prior.display(),
            fitted.mechanisms,
            fitted.interactions,
            fitted.log_likelihood_per_point,
            k.signal_variance,
            k.length_scales,
            k.noise_variance,
        );
        articulate::fsutil::write_atomic(&self.out, text).with_context(|| format!("writing {}", self.out.display()))?;
        tracing::info!("wrote {} in {:.1} s: {:?}", self.out.display(), t0.elapsed().as_secs_f64(), k);
        Ok(())
    }
}
