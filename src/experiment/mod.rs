//! Evaluation of agents on novel mechanisms (spec §10.3–§10.4), with results written as JSON
//! beside the full resolved config.

use crate::agent::{AgentError, AgentKind, Session};
use crate::config::Config;
use crate::episode::{CppFamilyOutcome, EvalOutcome, evaluate_mechanism};
use crate::gp::PriorMean;
use crate::mechanism::{Mechanism, MechanismKind};
use crate::prior::PriorModel;
use crate::stats::quantile;
use rayon::prelude::*;
pub use run_folder::EvaluationSet;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::sync::Arc;

/// The counting convention, written into every results file.
pub const COUNTING: &str = "interactions-to-success = executed exploration actions before the best-estimate test first reaches regret < success_regret (0 is possible); best-estimate test executions are recorded separately and are not GP data; Random's best estimate is its best action so far, so its count includes the successful try; capped at max_interactions";

/// Why an experiment step failed (one enum for collection, training, evaluation and the
/// protocol; the binary adds context).
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    #[error(transparent)]
    Agent(#[from] AgentError),
    #[error(transparent)]
    Prior(#[from] crate::prior::PriorError),
    #[error(transparent)]
    Render(#[from] crate::render::RenderError),
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    #[error(transparent)]
    Plot(#[from] plots::PlotError),
    #[error("file system: {0}")]
    Io(#[from] std::io::Error),
    #[error("cannot read {path}: {cause}")]
    Read { path: String, cause: std::io::Error },
    #[error("JSON: {0}")]
    Json(#[from] serde_json::Error),
    #[error("{path} is not a valid experiment: {cause}")]
    Toml { path: String, cause: toml::de::Error },
    #[error("{path}: {why}")]
    Invalid { path: String, why: &'static str },
    #[error("{path}: {why}")]
    Recipe { path: String, why: String },
    #[error("the pre-trained kernel's fit: {0}")]
    KernelFit(#[from] crate::gp::GpError),
    #[error("merge: {0} is missing (run every shard first)")]
    MissingUnit(String),
    #[error("{path} holds data collected otherwise than this run collects ({why}): use a fresh --out, or remove that folder")]
    StaleData { path: String, why: String },
    #[error("{path} was made by a run with {key} = {was}, not {now}: its units are that run's. Use a fresh --out, or remove that folder")]
    StaleFolder { path: String, key: String, was: String, now: String },
}

/// Median and quartiles (linear interpolation, as numpy's quantile), mean and capped count.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Summary {
    pub median: f64,
    pub q25: f64,
    pub q75: f64,
    pub mean: f64,
    pub capped: usize,
    pub count: usize,
}

impl Summary {
    pub fn of(outcomes: &[EvalOutcome], cap: usize) -> Self {
        let mut v: Vec<f64> = outcomes.iter().map(|o| o.interactions as f64).collect();
        v.sort_by(f64::total_cmp);
        Summary {
            median: quantile(&v, 0.5),
            q25: quantile(&v, 0.25),
            q75: quantile(&v, 0.75),
            mean: v.iter().sum::<f64>() / v.len().max(1) as f64,
            capped: outcomes.iter().filter(|o| !o.success && o.interactions >= cap).count(),
            count: outcomes.len(),
        }
    }
}

/// What `articulate evaluate` ran.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EvaluateSpec {
    pub domain: MechanismKind,
    pub agent: AgentKind,
    pub seed_start: u64,
    pub count: usize,
    pub t: Option<usize>,
    pub prior: Option<String>,
}

/// Evaluates `spec.count` mechanisms, in parallel across mechanisms; results are in seed order
/// and identical for any thread count. `priors[i]` is mechanism i's prior (its image encoded).
pub fn evaluate(
    spec: &EvaluateSpec,
    config: &Config,
    priors: Option<&[Arc<dyn PriorMean>]>,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<Vec<EvalOutcome>, AgentError> {
    let done = std::sync::atomic::AtomicUsize::new(0);
    (0..spec.count as u64)
        .into_par_iter()
        .map(|i| {
            let m = Mechanism::from_seed(spec.domain, spec.seed_start + i, config);
            let prior = priors.and_then(|p| p.get(i as usize).cloned());
            let s = Session::new(spec.agent, m, config, prior, config.search.candidates_evaluate)?;
            let out = evaluate_mechanism(s, spec.t.unwrap_or(config.protocol.cpp_t_steps));
            progress(done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1);
            out
        })
        .collect()
}

/// Each evaluated mechanism's prior from `model` (one network, or the mean of an ensemble's):
/// the context images of `count` mechanisms from `seed_start` rendered in one batch, then
/// [`image_priors`].
pub fn mechanism_priors(
    model: &PriorModel,
    domain: MechanismKind,
    seed_start: u64,
    count: usize,
    config: &Config,
) -> Result<Vec<Arc<dyn PriorMean>>, ExperimentError> {
    let images = EvaluationSet { domain, seed_start, count }.images(&mut crate::render::ContextRenderer::new(config)?, config)?;
    Ok(image_priors(model, domain, &images, config)?)
}

/// Each image's prior from `model`: the one way every consumer (CLI, Python, protocol, closed
/// loop) turns a prior file into GP means. One network's prior is its own `NetworkPrior`.
pub fn image_priors(
    model: &PriorModel,
    domain: MechanismKind,
    images: &[crate::render::RgbImage],
    config: &Config,
) -> Result<Vec<Arc<dyn PriorMean>>, crate::prior::PriorError> {
    let policy = crate::action::PolicyType::matched(domain);
    images.iter().map(|img| model.encode(policy, img, config).map(|e| e.mean)).collect()
}

/// CPP, NN-only and CPP-T on the same mechanisms from one CPP session each
/// ([`crate::episode::evaluate_cpp_family`]); `priors[i]` as in [`evaluate`].
pub fn evaluate_cpp_family(
    domain: MechanismKind,
    seed_start: u64,
    count: usize,
    t: usize,
    config: &Config,
    priors: &[Arc<dyn PriorMean>],
) -> Result<Vec<CppFamilyOutcome>, AgentError> {
    (0..count as u64)
        .into_par_iter()
        .map(|i| {
            let m = Mechanism::from_seed(domain, seed_start + i, config);
            let prior = priors.get(i as usize).cloned();
            let s = Session::new(AgentKind::Cpp, m, config, prior, config.search.candidates_evaluate)?;
            crate::episode::evaluate_cpp_family(s, t)
        })
        .collect()
}

/// The results file of `articulate evaluate`.
pub fn evaluation_json(spec: &EvaluateSpec, config: &Config, outcomes: &[EvalOutcome]) -> serde_json::Value {
    serde_json::json!({
        "config": {"evaluate": spec, "resolved": config, "git_hash": crate::GIT_HASH, "counting": COUNTING, "host": crate::host::describe()},
        "per_mechanism": outcomes,
        "summary": Summary::of(outcomes, config.protocol.max_interactions),
    })
}

/// How training data is collected (§10.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Strategy {
    /// M independent uniformly random matched actions per mechanism.
    Random,
    /// M steps of no-prior GP-UCB per mechanism (500 candidates).
    GpUcb,
    /// Named data recipe: M steps of GP-UCB, then M random actions, on each mechanism (2M
    /// interactions). GP-UCB's own data hardly ever pull on a door's wrong hinge side, which
    /// leaves the prior side-blind there (docs/results/studies/door-side-blindness.md); random actions do.
    GpUcbRandom,
}

impl Strategy {
    /// The agents that collect, one after the other, M interactions each on every mechanism.
    pub fn passes(self) -> &'static [AgentKind] {
        match self {
            Strategy::Random => &[AgentKind::Random],
            Strategy::GpUcb => &[AgentKind::GpUcb],
            Strategy::GpUcbRandom => &[AgentKind::GpUcb, AgentKind::Random],
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CollectSpec {
    pub domain: MechanismKind,
    pub strategy: Strategy,
    pub mechanisms: usize,
    pub interactions: usize,
    pub seed_start: u64,
}

/// One mechanism's collected interactions (a line of the resume log).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CollectedMechanism {
    pub index: usize,
    pub mechanism: Mechanism,
    pub results: Vec<crate::sim::InteractionResult>,
}

/// Runs the interactions of one training mechanism.
pub fn collect_mechanism(spec: &CollectSpec, index: usize, config: &Config) -> Result<CollectedMechanism, AgentError> {
    let m = Mechanism::from_seed(spec.domain, spec.seed_start + index as u64, config);
    let mut results = Vec::with_capacity(spec.interactions * spec.strategy.passes().len());
    for &kind in spec.strategy.passes() {
        let mut s = Session::new(kind, m, config, None, config.search.candidates_collect)?;
        for _ in 0..spec.interactions {
            s.explore_step()?;
        }
        results.extend(s.steps.into_iter().map(|r| r.result));
    }
    Ok(CollectedMechanism { index, mechanism: m, results })
}

/// The prior's dataset from collected interactions and each mechanism's context image.
pub fn dataset_from(
    domain: MechanismKind,
    mut info: serde_json::Value,
    collected: &[CollectedMechanism],
    images: Vec<crate::render::RgbImage>,
    render: &crate::config::RenderConfig,
) -> crate::prior::dataset::Dataset {
    // How the images were drawn travels with them (a checkpoint trained on them records it).
    if let Some(obj) = info.as_object_mut() {
        obj.insert("render".into(), serde_json::to_value(render).unwrap_or_default());
    }
    let mut ds = crate::prior::dataset::Dataset::new(domain, info);
    for (c, img) in collected.iter().zip(images) {
        ds.mechanisms.push(c.mechanism);
        ds.images.push(img);
        for r in &c.results {
            ds.samples.push(crate::prior::dataset::Sample {
                mechanism: c.index,
                policy: r.action.policy,
                params: r.action.params.clone(),
                net_motion: r.net_motion,
                steps: r.steps,
                displacement: Some(r.displacement),
            });
        }
    }
    ds
}

/// Trains on `ds` with `config.training` and writes the checkpoint and its per-epoch CSV beside it.
pub fn train_to_checkpoint(
    ds: &crate::prior::dataset::Dataset,
    config: &Config,
    path: &Path,
    dataset: &str,
    on_epoch: &mut dyn FnMut(&crate::prior::train::EpochLog),
) -> Result<Vec<crate::prior::train::EpochLog>, ExperimentError> {
    train_to_checkpoint_from(ds, config, None, None, path, dataset, on_epoch)
}

/// The training log as CSV; the privileged losses' columns only when they are on (the columns
/// of every other training are those they always were).
fn epoch_csv(logs: &[crate::prior::train::EpochLog], t: &crate::config::TrainingConfig) -> String {
    let (keypoints, geometry) = (t.keypoint_weight > 0.0, t.geometry_weight > 0.0);
    let mut csv = String::from("epoch,train_loss,validation_loss,seconds,samples,auxiliary_loss");
    csv += if keypoints { ",keypoint_loss" } else { "" };
    csv += if geometry { ",geometry_loss\n" } else { "\n" };
    for e in logs {
        csv += &format!("{},{},{},{},{},{}", e.epoch, e.train_loss, e.validation_loss, e.seconds, e.samples, e.auxiliary_loss);
        if keypoints {
            csv += &format!(",{}", e.keypoint_loss);
        }
        csv += &if geometry { format!(",{}\n", e.geometry_loss) } else { "\n".into() };
    }
    csv
}

/// Where the simulator puts each mechanism's handle and axis ends in the dataset's images, drawn
/// as `render` (the dataset's own record of how its images were made) says: every mechanism
/// under look draw 0, then under each further draw the dataset holds (`training.looks`; each
/// draw has its own camera).
pub fn keypoint_targets(
    ds: &crate::prior::dataset::Dataset,
    render: &crate::config::RenderConfig,
    config: &Config,
) -> crate::prior::keypoint_targets::KeypointTargets {
    let crop_px = (0..ds.look_count())
        .flat_map(|k| {
            let drawn = Config { render: render.draw(k), ..config.clone() };
            ds.mechanisms.iter().map(move |m| crate::render::look::supervised_pixels(m, &drawn)).collect::<Vec<_>>()
        })
        .collect();
    crate::prior::keypoint_targets::KeypointTargets { crop_px }
}

/// [`train_to_checkpoint`] from `init`'s weights (a warm start; `from` names its file in the
/// checkpoint's provenance).
pub fn train_to_checkpoint_from(
    ds: &crate::prior::dataset::Dataset,
    config: &Config,
    init: Option<&crate::prior::network::PriorNet>,
    from: Option<String>,
    path: &Path,
    dataset: &str,
    on_epoch: &mut dyn FnMut(&crate::prior::train::EpochLog),
) -> Result<Vec<crate::prior::train::EpochLog>, ExperimentError> {
    // How its images were drawn, read before the training so that a bad record fails at once.
    let drawn = ds.render().map_err(|e| crate::prior::PriorError::Dataset { path: dataset.into(), detail: format!("info.render: {e}") })?;
    let drawn_with = drawn.unwrap_or_else(|| config.render.clone());
    let keypoints = config.training.privileged().then(|| keypoint_targets(ds, &drawn_with, config));
    let (net, logs) = crate::prior::train::train_supervised(ds, config, init, keypoints.as_ref(), on_epoch)?;
    // The recipe as it ran: the training section and the network's (hidden size, inputs).
    let best = logs.iter().map(|e| e.validation_loss).filter(|v| v.is_finite()).fold(f64::INFINITY, f64::min);
    let provenance = crate::prior::Provenance {
        dataset: Some(dataset.into()),
        training: Some(config.training.clone()),
        network: Some(config.network.clone()),
        mechanisms: Some(ds.mechanisms.len()),
        interactions: Some(ds.samples.len()),
        best_validation_mse: best.is_finite().then_some(best),
        git_hash: None,
        initialised_from: from,
        render: Some(drawn_with),
        host: None,
    };
    crate::prior::save_checkpoint(&net, path, ds.domain, &provenance)?;
    crate::fsutil::write_atomic(&path.with_extension("csv"), epoch_csv(&logs, &config.training))?;
    Ok(logs)
}

/// A results piece written earlier (a unit, an evaluation), or None when there is none; a file
/// that does not parse is warned about and computed again.
fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Option<T> {
    let text = std::fs::read_to_string(path).ok()?;
    match serde_json::from_str(&text) {
        Ok(v) => Some(v),
        Err(e) => {
            tracing::warn!("{} does not parse ({e}); computing it again", path.display());
            None
        }
    }
}

/// A TOML file as `T` (an experiment or continual file), its path in the error.
fn read_toml<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, ExperimentError> {
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|cause| ExperimentError::Read { path: shown.clone(), cause })?;
    toml::from_str(&text).map_err(|cause| ExperimentError::Toml { path: shown, cause })
}

/// Collects in parallel, appending each finished mechanism to `log` (JSON lines) so that a
/// killed run resumes where it stopped; mechanisms already in the log are not run again.
pub fn collect(
    spec: &CollectSpec,
    config: &Config,
    log: &Path,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<Vec<CollectedMechanism>, ExperimentError> {
    use std::io::Write;
    let mut done: Vec<CollectedMechanism> = match std::fs::read_to_string(log) {
        Ok(text) => text.lines().filter_map(|l| serde_json::from_str(l).ok()).collect(),
        Err(_) => vec![],
    };
    done.retain(|c| c.index < spec.mechanisms && c.results.len() == spec.interactions);
    done.sort_by_key(|c| c.index);
    done.dedup_by_key(|c| c.index);
    let have: std::collections::HashSet<usize> = done.iter().map(|c| c.index).collect();
    progress(have.len());
    if let Some(dir) = log.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let file = std::sync::Mutex::new(std::fs::OpenOptions::new().create(true).append(true).open(log)?);
    let counter = std::sync::atomic::AtomicUsize::new(have.len());
    let todo: Vec<usize> = (0..spec.mechanisms).filter(|i| !have.contains(i)).collect();
    let fresh: Vec<CollectedMechanism> = todo
        .into_par_iter()
        .map(|i| -> Result<CollectedMechanism, ExperimentError> {
            let c = collect_mechanism(spec, i, config)?;
            let line = serde_json::to_string(&c)?;
            let mut f = file.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
            writeln!(f, "{line}")?;
            f.flush()?;
            progress(counter.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1);
            Ok(c)
        })
        .collect::<Result<_, _>>()?;
    done.extend(fresh);
    done.sort_by_key(|c| c.index);
    Ok(done)
}

pub mod agent_recipe;
pub mod continual;
pub mod diagnose;
pub mod domain_recipe;
pub mod plots;
pub mod pretrain;
pub mod protocol;
pub mod run_folder;

#[cfg(test)]
mod tests {
    use super::*;

    /// `gp-ucb-random` is GP-UCB's M interactions followed by Random's M on the same mechanism,
    /// each exactly what its own strategy collects.
    #[test]
    fn the_mixed_strategy_is_gp_ucb_then_random_on_the_same_mechanism() {
        let config = Config::default();
        let spec = |strategy| CollectSpec { domain: MechanismKind::Door, strategy, mechanisms: 1, interactions: 6, seed_start: 40 };
        let run = |s| collect_mechanism(&spec(s), 0, &config).unwrap().results;
        let (mixed, gp, random) = (run(Strategy::GpUcbRandom), run(Strategy::GpUcb), run(Strategy::Random));
        assert_eq!(mixed.len(), 12);
        assert_eq!(mixed[..6], gp[..]);
        assert_eq!(mixed[6..], random[..]);
    }
}
