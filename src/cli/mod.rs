//! The command line: one `Args` struct and one `run` per subcommand, grouped by what they do.
//! `main.rs` only sets up the process and dispatches here.

mod act;
mod continual;
mod evaluate;
mod explore;
mod prior_map;
mod priors;
mod train;

use act::{ActArgs, ExportUrdfArgs, RenderArgs};
use anyhow::{Context, Result};
use articulate::config::Config;
use articulate::gp::PriorMean;
use articulate::mechanism::MechanismKind;
use articulate::prior::PriorModel;
use articulate::render::{ContextRenderer, RgbImage};
use clap::{Args, Parser, Subcommand};
use evaluate::{DiagnoseArgs, EvaluateArgs};
use explore::ExploreArgs;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use train::{CollectArgs, EnsembleArgs, TrainArgs};

#[derive(Parser)]
#[command(name = "articulate", version, about = "Contextual Prior Prediction: learn visual priors for opening sliders and doors")]
pub struct Cli {
    /// TOML file overriding any of the reference defaults (see src/config.rs).
    #[arg(long, global = true)]
    config: Option<PathBuf>,
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Open the interactive 3D explorer (the default).
    Explore(ExploreArgs),
    /// Execute actions on one mechanism and report the reward.
    Act(ActArgs),
    /// Render a mechanism's context image through the reference camera (in `[render]`'s style).
    Render(RenderArgs),
    /// Write a mechanism's busybox as URDF (PyBullet, MuJoCo), in articulate's world frame.
    ExportUrdf(ExportUrdfArgs),
    /// Collect training data: L mechanisms × M interactions with rendered context images.
    Collect(CollectArgs),
    /// Train the prior network on collected data.
    Train(TrainArgs),
    /// Several priors as one file (an ensemble: its prior is the members' mean).
    Ensemble(EnsembleArgs),
    /// Evaluate an agent on novel mechanisms with seeds S..S+N−1.
    Evaluate(EvaluateArgs),
    /// The shipped priors: tier, provenance read from each checkpoint, test scores, the command
    /// that reproduces each; checked against assets/priors/manifest.toml (`--evaluate` measures).
    Priors(priors::PriorsArgs),
    /// A prior's polar map of one mechanism as JSON numbers (for figures).
    PriorMap(prior_map::PriorMapArgs),
    /// Diagnose a prior on novel mechanisms: search argmax against a dense grid, keypoint
    /// entropy and spread, a linear probe from the keypoints (docs/results/).
    Diagnose(DiagnoseArgs),
    /// Run (or resume) a whole protocol: `articulate experiment --config experiments/NAME.toml`.
    Experiment(ExperimentArgs),
    /// The closed loop: a robot that retrains its prior on its own interactions every K
    /// mechanisms (`articulate continual --config experiments/continual.toml`).
    Continual(continual::ContinualArgs),
    /// Benchmarks; `--json` prints one object of timings.
    Bench(BenchArgs),
    /// The pre-trained GP's kernel: one kernel fitted across the training mechanisms by the
    /// summed marginal likelihood of their residuals under a prior (a `[gp]` config file).
    PretrainKernel(train::PretrainKernelArgs),
}

#[derive(Args)]
pub struct ExperimentArgs {
    /// Output folder (overrides the experiment's `out`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Run only shard INDEX/COUNT of the independent jobs (baselines, models) into the output
    /// folder; then `--merge` writes the results (e.g. a Slurm array: scripts/slurm-experiment.sh).
    #[arg(long, conflicts_with = "merge")]
    pub shard: Option<articulate::experiment::protocol::Shard>,
    /// Compute nothing: read every shard's units from the output folder and write the results.
    #[arg(long)]
    pub merge: bool,
}

#[derive(Args)]
pub struct BenchArgs {
    #[arg(long)]
    pub json: bool,
    /// Also write the JSON to this file.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Skip groups by name (physics, physics_ecs, gp, agents, gp_linalg, render, prior, training).
    #[arg(long, value_delimiter = ',')]
    pub skip: Vec<String>,
}

impl Cli {
    /// Runs the chosen subcommand (the explorer when none is given).
    pub fn run(self) -> Result<()> {
        let command = self.command.unwrap_or_else(|| Command::Explore(ExploreArgs::defaults()));
        if let Command::Experiment(args) = command {
            // Here --config names the experiment file (which carries its own [config] overrides).
            return run_experiment(self.config, args);
        }
        if let Command::Continual(args) = command {
            return args.run(self.config);
        }
        let config = load_config(&self.config)?;
        match command {
            Command::Explore(a) => a.run(config),
            Command::Act(a) => a.run(&config),
            Command::Render(a) => a.run(&config),
            Command::ExportUrdf(a) => a.run(&config),
            Command::PriorMap(a) => a.run(&config),
            Command::Priors(a) => a.run(&config),
            Command::Collect(a) => a.run(&config),
            Command::Train(a) => a.run(config),
            Command::PretrainKernel(a) => a.run(&config),
            Command::Ensemble(a) => a.run(&config),
            Command::Evaluate(a) => a.run(&config),
            Command::Diagnose(a) => a.run(&config),
            Command::Bench(a) => crate::bench::run(&config, a.json, a.out, &a.skip),
            Command::Experiment(_) | Command::Continual(_) => unreachable!("handled above"),
        }
    }
}

fn run_experiment(config: Option<PathBuf>, args: ExperimentArgs) -> Result<()> {
    use articulate::experiment::protocol;
    let path = config.context("say which experiment to run: articulate experiment --config experiments/quick.toml")?;
    let mut exp = protocol::ExperimentConfig::load(&path).context("loading the experiment")?;
    if let Some(o) = args.out {
        exp.out = Some(o);
    }
    let mode = articulate::experiment::run_folder::Mode::of(args.shard, args.merge);
    let t0 = std::time::Instant::now();
    let units = protocol::run(&exp, mode, &mut |line| tracing::info!("[{:>7.1} s] {line}", t0.elapsed().as_secs_f64()))
        .context("running the experiment")?;
    tracing::info!("{} units in {:.1} s; results in {}", units.len(), t0.elapsed().as_secs_f64(), exp.out_dir().display());
    Ok(())
}

fn load_config(path: &Option<PathBuf>) -> Result<Config> {
    match path {
        Some(p) => Config::from_toml_file(p).with_context(|| "fix the config file or drop --config to use the reference defaults"),
        None => Ok(Config::default()),
    }
}

/// `--prior`, or the shipped prior of the domain.
fn prior_or_default(prior: Option<PathBuf>, domain: MechanismKind) -> PathBuf {
    prior.unwrap_or_else(|| articulate::prior::manifest::default_prior_path(domain))
}

/// Each evaluated mechanism's prior from one prior file, or the mean of all the networks in
/// several (`EnsemblePrior`; an ensemble file counts as its members): the context images are
/// rendered once and encoded by every network.
pub(crate) fn ensemble_priors(
    config: &Config,
    domain: MechanismKind,
    paths: &[PathBuf],
    seed_start: u64,
    count: usize,
) -> Result<Vec<Arc<dyn PriorMean>>> {
    // Checkpoints first: a bad --prior is reported before any rendering starts.
    let models = paths.iter().map(|p| load_model(config, domain, p)).collect::<Result<Vec<_>>>()?;
    let model = PriorModel::pooled(models).context("pooling the prior files")?;
    articulate::experiment::mechanism_priors(&model, domain, seed_start, count, config).context("encoding the context images")
}

/// A prior file for `domain`: one network or an ensemble.
pub(crate) fn load_model(config: &Config, domain: MechanismKind, path: &Path) -> Result<PriorModel> {
    let model = PriorModel::load(path, Some(domain), config, tch::Device::Cpu)
        .with_context(|| format!("loading the prior {} (train one with `articulate train`, or pass --prior)", path.display()))?;
    // A prior shown images unlike its training ones is a deliberate experiment or a mistake: say so.
    let trained = model.members().iter().map(|(_, info)| info.provenance.trained_render()).find(|r| *r != config.render);
    if let Some(other) = trained {
        tracing::warn!(
            "{} was trained on {} images; these are {} ([render] of the config)",
            path.display(),
            other.label(),
            config.render.label()
        );
    }
    Ok(model)
}

/// The context images of mechanisms seed_start...
pub(crate) fn context_images(config: &Config, domain: MechanismKind, seed_start: u64, count: usize) -> Result<Vec<RgbImage>> {
    let set = articulate::experiment::EvaluationSet { domain, seed_start, count };
    Ok(set.images(&mut ContextRenderer::new(config)?, config)?)
}

/// A progress bar on a terminal, plain lines otherwise.
pub(crate) fn progress_bar(len: u64, what: &str) -> indicatif::ProgressBar {
    use std::io::IsTerminal;
    if std::io::stderr().is_terminal() {
        let bar = indicatif::ProgressBar::new(len);
        bar.set_style(
            indicatif::ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} {elapsed_precise} (eta {eta})")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        bar.set_message(what.to_string());
        bar
    } else {
        tracing::info!("{what}: {len} items");
        let bar = indicatif::ProgressBar::hidden();
        bar.set_length(len);
        bar
    }
}
