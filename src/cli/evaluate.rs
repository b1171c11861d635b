//! `articulate evaluate` and `articulate diagnose`: agents and priors on novel mechanisms.

use anyhow::{Context, Result};
use articulate::action::PolicyType;
use articulate::agent::AgentKind;
use articulate::config::Config;
use articulate::experiment::EvaluateSpec;
use articulate::mechanism::{Mechanism, MechanismKind};
use articulate::render::ContextRenderer;
use clap::Args;
use std::path::{Path, PathBuf};

#[derive(Args)]
pub struct EvaluateArgs {
    #[arg(long, value_enum)]
    pub domain: MechanismKind,
    #[arg(long, value_enum)]
    pub agent: AgentKind,
    /// Prior network checkpoint (cpp, nn-only, cpp-t). Repeat it for an ensemble prior: the
    /// mean of the checkpoints' priors (e.g. the protocol's five models of one L).
    #[arg(long)]
    pub prior: Vec<PathBuf>,
    /// CPP-T: GP-UCB steps before the best estimate.
    #[arg(long)]
    pub t: Option<usize>,
    #[arg(long, default_value_t = articulate::mechanism::EVAL_SEED_START)]
    pub seed_start: u64,
    #[arg(long, default_value_t = 20)]
    pub count: usize,
    /// Write the results JSON here (atomically).
    #[arg(long)]
    pub json: Option<PathBuf>,
}

#[derive(Args)]
pub struct DiagnoseArgs {
    #[arg(long, value_enum)]
    pub domain: MechanismKind,
    /// Prior file: a checkpoint or an ensemble (judged by its mean; keypoints of its first
    /// member). Default assets/priors/DOMAIN.safetensors.
    #[arg(long)]
    pub prior: Option<PathBuf>,
    #[arg(long, default_value_t = articulate::mechanism::EVAL_SEED_START)]
    pub seed_start: u64,
    #[arg(long, default_value_t = 50)]
    pub count: usize,
    /// Mechanisms the probe is fitted on (training seeds: the probe never sees the evaluated ones).
    #[arg(long, default_value_t = 0)]
    pub probe_seed_start: u64,
    #[arg(long, default_value_t = 100)]
    pub probe_count: usize,
    /// Write the JSON (summary and per mechanism) here.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

impl EvaluateArgs {
    pub fn run(self, config: &Config) -> Result<()> {
        let EvaluateArgs { domain, agent, prior, t, seed_start, count, json } = self;
        anyhow::ensure!(count > 0, "--count 0 evaluates no mechanism: give at least 1");
        let t0 = std::time::Instant::now();
        let paths = if prior.is_empty() { vec![super::prior_or_default(None, domain)] } else { prior };
        let priors = if agent.uses_prior() { Some(super::ensemble_priors(config, domain, &paths, seed_start, count)?) } else { None };
        let names = paths.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(" + ");
        let spec = EvaluateSpec { domain, agent, seed_start, count, t, prior: agent.uses_prior().then_some(names) };
        let bar = super::progress_bar(count as u64, &format!("{} on {}", agent.name(), domain));
        let outcomes = articulate::experiment::evaluate(&spec, config, priors.as_deref(), &|_| bar.inc(1))?;
        bar.finish_and_clear();
        let s = articulate::experiment::Summary::of(&outcomes, config.protocol.max_interactions);
        tracing::info!(
            "{} on {count} {domain}: median {} (q25 {}, q75 {}), mean {:.2}, capped {} — {:.1} s",
            agent.name(),
            s.median,
            s.q25,
            s.q75,
            s.mean,
            s.capped,
            t0.elapsed().as_secs_f64()
        );
        let text = serde_json::to_string_pretty(&articulate::experiment::evaluation_json(&spec, config, &outcomes))?;
        match json {
            Some(path) => articulate::fsutil::write_atomic(&path, &text).with_context(|| format!("writing {}", path.display()))?,
            None => println!("{text}"),
        }
        Ok(())
    }
}

impl DiagnoseArgs {
    pub fn run(self, config: &Config) -> Result<()> {
        anyhow::ensure!(self.count > 0 && self.probe_count > 0, "--count and --probe-count must be at least 1");
        let path = super::prior_or_default(self.prior, self.domain);
        diagnose(config, self.domain, &path, (self.seed_start, self.count), (self.probe_seed_start, self.probe_count), self.json)
    }
}

/// `articulate diagnose`: the diagnostics of `experiment::diagnose` on seeds `eval`, the probe
/// fitted on seeds `fit`.
fn diagnose(
    config: &Config,
    domain: MechanismKind,
    path: &Path,
    eval: (u64, usize),
    fit: (u64, usize),
    json: Option<PathBuf>,
) -> Result<()> {
    use articulate::experiment::diagnose as d;
    let model = super::load_model(config, domain, path)?;
    let (encoder, _) = model.members().first().context("the prior file holds no network")?;
    // An ensemble is judged by its mean; the keypoints and their statistics are its first member's.
    let keypoints_of = match model.members().len() {
        1 => "the network".to_string(),
        k => format!("member 1 of {k}"),
    };
    let mut renderer = ContextRenderer::new(config)?;
    let policy = PolicyType::matched(domain);
    // The keypoints' landing is measured on the grid of the network's own pooling.
    let mut pooled = config.clone();
    pooled.network.image_pool = encoder.image_pool;
    let config = &pooled;
    let mut run = |(start, count): (u64, usize)| -> Result<(Vec<Mechanism>, Vec<d::MechanismDiagnosis>)> {
        let mechs = articulate::experiment::EvaluationSet { domain, seed_start: start, count }.mechanisms(config);
        let images = renderer.render_context_batch(&mechs)?;
        let priors = images.iter().map(|img| model.encode(policy, img, config)).collect::<Result<Vec<_>, _>>()?;
        let diagnoses = d::diagnose(&mechs, &priors, config).context("executing the diagnosed actions")?;
        Ok((mechs, diagnoses))
    };
    let (mechs, diagnoses) = run(eval)?;
    let (fit_mechs, fit_diagnoses) = run(fit)?;
    let summary = d::summarise(&diagnoses, &fit_diagnoses, &mechs, &fit_mechs, config);
    let temperature = encoder.temperature().context("reading the spatial softmax's temperature")?;
    tracing::info!(
        "{}\nprior: {}; keypoints of {keypoints_of}, learned spatial-softmax temperature {temperature:.4}",
        serde_json::to_string_pretty(&summary)?,
        model.summary()
    );
    let out = serde_json::json!({
        "temperature": temperature,
        "config": {"prior": path.display().to_string(), "prior_summary": model.summary(), "keypoints_of": keypoints_of, "seed_start": eval.0, "count": eval.1, "probe_seed_start": fit.0, "probe_count": fit.1, "resolved": config, "git_hash": articulate::GIT_HASH},
        "summary": summary,
        "per_mechanism": diagnoses,
    });
    if let Some(path) = json {
        articulate::fsutil::write_atomic(&path, serde_json::to_string_pretty(&out)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}
