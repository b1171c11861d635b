//! The paper's protocol (spec §10): for each domain, data strategy and independently trained
//! model, collect L_max × M interactions, train from scratch on the nested prefixes L, and
//! evaluate on N novel mechanisms; plus the Random and GP-UCB baselines.
//!
//! Every unit of work (a dataset, a model, an evaluation) is written to its own file under the
//! output folder as soon as it is done, and skipped when it already exists: a killed run
//! restarts where it stopped, with nothing lost or duplicated.

use super::{CollectSpec, EvaluateSpec, Strategy, Summary, evaluate};
use crate::agent::AgentKind;
use crate::config::Config;
use crate::episode::{CppFamilyOutcome, EvalOutcome};
use crate::fsutil::write_atomic;
use crate::mechanism::{Mechanism, MechanismKind};
use crate::prior::dataset::Dataset;
use crate::prior::{PriorModel, load_checkpoint};
use crate::render::{ContextRenderer, RgbImage};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

use super::ExperimentError;
use super::domain_recipe::DomainRecipe;
pub use super::run_folder::Shard;
use super::run_folder::{EvaluationSet, write_resolved};

fn d_agents() -> Vec<AgentKind> {
    vec![AgentKind::Cpp, AgentKind::NnOnly, AgentKind::CppT]
}
fn d_baselines() -> Vec<AgentKind> {
    vec![AgentKind::Random, AgentKind::GpUcb]
}
fn d_eval_seed() -> u64 {
    crate::mechanism::EVAL_SEED_START
}
fn d_workers() -> usize {
    1
}

/// An experiment file (`experiments/NAME.toml`).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentConfig {
    pub name: String,
    pub domains: Vec<MechanismKind>,
    pub strategies: Vec<Strategy>,
    /// Training-set sizes L (nested prefixes of one collected sequence per model).
    pub ls: Vec<usize>,
    /// Interactions per training mechanism.
    pub m: usize,
    /// Evaluation mechanisms (the same for every L, model and method).
    pub n: usize,
    /// Independently trained models (own data and seed each).
    pub models: usize,
    #[serde(default = "d_agents")]
    pub agents: Vec<AgentKind>,
    #[serde(default = "d_baselines")]
    pub baselines: Vec<AgentKind>,
    #[serde(default = "d_eval_seed")]
    pub eval_seed_start: u64,
    /// Trainings run side by side, one libtorch thread each (same results as one at a time).
    /// On this 2-core machine one training with 2 threads is as fast as two with 1 (27.5 s
    /// vs 29.3 s each at L = 100), so the default is 1; machines with many cores gain.
    #[serde(default = "d_workers")]
    pub training_workers: usize,
    /// Named improvement (the paper trains every L from scratch): each L's model starts from the
    /// model of the next smaller L of the same data, trained in order of L. The data never
    /// leaks — the smaller L's data are a prefix of this L's, and its validation mechanisms (the
    /// prefix's last ones) are new to the chain — so a model of L has still seen only L
    /// mechanisms, but the chain pays for one long training instead of one per L. A chain is
    /// sequential: `training_workers` does not apply to it.
    #[serde(default)]
    pub warm_start: bool,
    /// Named option (unset: every link of the chain trains `training.epochs`, the recipe as
    /// measured): a warm-started link trains `training.epochs` × its new mechanisms / its
    /// mechanisms epochs, and at least this many — the chain's later links mostly revisit data
    /// the model has already fitted (docs/results/studies/training-profile.md). The first link
    /// trains `training.epochs`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub warm_start_min_epochs: Option<usize>,
    /// Output folder (default runs/experiments/NAME).
    #[serde(default)]
    pub out: Option<PathBuf>,
    /// Overrides of the reference defaults, as in `--config`.
    #[serde(default)]
    pub config: Config,
    /// `[slider]`: the sliders' own strategies and training keys (see `DomainRecipe`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slider: Option<DomainRecipe>,
    /// `[door]`: the doors' own strategies and training keys.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub door: Option<DomainRecipe>,
}

impl ExperimentConfig {
    pub fn load(path: &Path) -> Result<Self, ExperimentError> {
        let shown = path.display().to_string();
        let c: ExperimentConfig = super::read_toml(path)?;
        c.config.validate()?;
        if c.ls.is_empty() || c.models == 0 || c.n == 0 || c.m == 0 {
            return Err(ExperimentError::Invalid { path: shown, why: "ls, models, n and m must be non-empty / positive" });
        }
        if c.warm_start_min_epochs.is_some_and(|e| e == 0 || !c.warm_start) {
            return Err(ExperimentError::Invalid {
                path: shown,
                why: "warm_start_min_epochs needs warm_start = true and at least 1 epoch",
            });
        }
        if c.baselines.contains(&AgentKind::PretrainedGp) {
            return Err(ExperimentError::Invalid {
                path: shown,
                why: "pretrained-gp learns its mean and kernel from each model's training data: list it in `agents`, not `baselines`",
            });
        }
        for &domain in &c.domains {
            if let Some(r) = c.recipe(domain) {
                r.config(&c.config, domain).map_err(|why| ExperimentError::Recipe { path: shown.clone(), why })?;
                if r.warm_start_from.is_some() && !c.warm_start {
                    return Err(ExperimentError::Invalid {
                        path: shown,
                        why: "warm_start_from starts the warm-start chain: it needs warm_start = true",
                    });
                }
            }
            if c.strategies_for(domain).is_empty() {
                return Err(ExperimentError::Invalid { path: shown, why: "every domain needs at least one data strategy" });
            }
        }
        Ok(c)
    }

    fn recipe(&self, domain: MechanismKind) -> Option<&DomainRecipe> {
        super::domain_recipe::pick(&self.slider, &self.door, domain)
    }

    /// The checkpoint `domain`'s warm-start chain starts from (`[domain] warm_start_from`).
    fn warm_start_from(&self, domain: MechanismKind) -> Option<&Path> {
        self.recipe(domain).and_then(|r| r.warm_start_from.as_deref())
    }

    /// The data strategies of `domain`: its `[domain]` list, else the experiment's.
    pub fn strategies_for(&self, domain: MechanismKind) -> &[Strategy] {
        self.recipe(domain).and_then(|r| r.strategies.as_deref()).unwrap_or(&self.strategies)
    }

    /// The config `domain`'s models train with: the experiment's, with `[domain.training]` on top.
    pub fn config_for(&self, domain: MechanismKind) -> Result<Config, ExperimentError> {
        super::domain_recipe::domain_config(&self.config, self.recipe(domain), domain, &self.name)
    }

    pub fn out_dir(&self) -> PathBuf {
        self.out.clone().unwrap_or_else(|| PathBuf::from("runs/experiments").join(&self.name))
    }

    fn l_max(&self) -> usize {
        self.ls.iter().copied().max().unwrap_or(0)
    }
}

/// One evaluated (agent, model, L) combination, or a baseline.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Unit {
    pub domain: MechanismKind,
    pub agent: AgentKind,
    pub strategy: Option<Strategy>,
    pub model: Option<usize>,
    pub l: Option<usize>,
    pub outcomes: Vec<EvalOutcome>,
    /// Wall time of the evaluation; for a shared session, of the one pass behind all prior agents.
    pub seconds: f64,
    /// CPP, NN-only and CPP-T read from one CPP session per mechanism.
    #[serde(default)]
    pub shared_session: bool,
}

/// Training data seeds: model k uses seeds k·100,000 onwards (never the evaluation seeds).
pub fn data_seed(model: usize) -> u64 {
    model as u64 * 100_000
}

fn strategy_name(s: Strategy) -> &'static str {
    match s {
        Strategy::Random => "random",
        Strategy::GpUcb => "gp-ucb",
        Strategy::GpUcbRandom => "gp-ucb-random",
    }
}

/// One independent piece of the protocol: a baseline on one domain, or one model (its data,
/// its trainings at every L, and their evaluations). Jobs share nothing but the output folder.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Job {
    Baseline { domain: MechanismKind, agent: AgentKind },
    Model { domain: MechanismKind, strategy: Strategy, model: usize },
}

/// What a run does with the jobs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Every job, then the results (one process; resumes from the output folder).
    All,
    /// This shard's jobs only, no results (run the shards, then `Merge`).
    Shard(Shard),
    /// No computing: read every job's units from the output folder and write the results.
    Merge,
}

fn jobs(exp: &ExperimentConfig) -> Vec<Job> {
    let mut jobs = vec![];
    for &domain in &exp.domains {
        jobs.extend(exp.baselines.iter().map(|&agent| Job::Baseline { domain, agent }));
        for &strategy in exp.strategies_for(domain) {
            jobs.extend((0..exp.models).map(|model| Job::Model { domain, strategy, model }));
        }
    }
    jobs
}

/// Every file name of a run's output folder, in one place.
#[derive(Debug, Clone)]
pub struct Layout {
    pub out: PathBuf,
}

impl Layout {
    /// The name of one model's data, checkpoints and units.
    pub fn tag(domain: MechanismKind, strategy: Strategy, model: usize) -> String {
        format!("{domain}-{}-model{model}", strategy_name(strategy))
    }
    pub fn data(&self, tag: &str) -> PathBuf {
        self.out.join("data").join(tag)
    }
    pub fn checkpoint(&self, tag: &str, l: usize) -> PathBuf {
        self.out.join("models").join(format!("{tag}-L{l}.safetensors"))
    }
    /// The no-image twin of [`Layout::checkpoint`] (`pretrained-gp`'s mean, trained alike).
    pub fn blind_checkpoint(&self, tag: &str, l: usize) -> PathBuf {
        self.out.join("models").join(format!("{tag}-blind-L{l}.safetensors"))
    }
    /// The blind checkpoint with the kernel fitted across its L training mechanisms.
    pub fn pretrained_prior(&self, tag: &str, l: usize) -> PathBuf {
        self.out.join("models").join(format!("{tag}-pretrained-gp-L{l}.safetensors"))
    }
    pub fn units(&self) -> PathBuf {
        self.out.join("units")
    }
    pub fn prior_unit(&self, tag: &str, l: usize, agent: AgentKind) -> PathBuf {
        self.units().join(format!("{tag}-L{l}-{}.json", agent.name()))
    }
    pub fn baseline_unit(&self, domain: MechanismKind, agent: AgentKind) -> PathBuf {
        self.units().join(format!("{domain}-baseline-{}.json", agent.name()))
    }
    pub fn plot(&self, name: &str, domain: MechanismKind) -> PathBuf {
        self.out.join("plots").join(format!("{name}-{domain}.png"))
    }
}

/// State shared by the jobs of one process: the renderer and each domain's evaluation images.
struct Runner<'a> {
    exp: &'a ExperimentConfig,
    layout: Layout,
    renderer: Option<ContextRenderer>,
    eval_images: HashMap<MechanismKind, Vec<RgbImage>>,
    /// Merge mode: a missing unit is an error instead of work.
    read_only: bool,
}

/// Runs (or resumes) the protocol in `mode`; returns the units it holds.
pub fn run(exp: &ExperimentConfig, mode: Mode, log: &mut dyn FnMut(&str)) -> Result<Vec<Unit>, ExperimentError> {
    let session = std::time::Instant::now();
    let out = exp.out_dir();
    std::fs::create_dir_all(Layout { out: out.clone() }.units())?;
    if mode != Mode::Merge {
        let seeds =
            serde_json::json!({"training_data": "model k: k*100000 + i", "training": "model k: seed k", "evaluation": exp.eval_seed_start});
        write_resolved(&out, serde_json::json!({"experiment": exp, "seeds": seeds}))?;
    }
    let mut runner =
        Runner { exp, layout: Layout { out: out.clone() }, renderer: None, eval_images: HashMap::new(), read_only: mode == Mode::Merge };
    let mut units = vec![];
    for (k, job) in jobs(exp).into_iter().enumerate() {
        if let Mode::Shard(s) = mode
            && !s.runs(k)
        {
            continue;
        }
        match job {
            Job::Baseline { domain, agent } => units.push(runner.baseline(domain, agent, log)?),
            Job::Model { domain, strategy, model } => units.extend(runner.model(domain, strategy, model, log)?),
        }
    }
    if mode != Mode::Merge {
        note_time(&out, "wall-clock (this run)", &exp.name, None, session.elapsed().as_secs_f64())?;
    }
    if !matches!(mode, Mode::Shard(_)) {
        write_results(exp, &units, &out)?;
    }
    Ok(units)
}

impl Runner<'_> {
    /// Loads a unit, or (unless merging) computes and writes it.
    fn cached(&self, path: &Path, compute: impl FnOnce() -> Result<Unit, ExperimentError>) -> Result<Unit, ExperimentError> {
        match read_unit(path) {
            Some(u) => Ok(u),
            None if self.read_only => Err(ExperimentError::MissingUnit(path.display().to_string())),
            None => cached(path, compute),
        }
    }

    fn baseline(&mut self, domain: MechanismKind, agent: AgentKind, log: &mut dyn FnMut(&str)) -> Result<Unit, ExperimentError> {
        let (exp, out) = (self.exp, self.layout.out.clone());
        let unit = self.cached(&self.layout.baseline_unit(domain, agent), || {
            let t0 = std::time::Instant::now();
            let spec = EvaluateSpec { domain, agent, seed_start: exp.eval_seed_start, count: exp.n, t: None, prior: None };
            let outcomes = evaluate(&spec, &exp.config, None, &|_| {})?;
            let seconds = t0.elapsed().as_secs_f64();
            note_time(&out, "evaluate-baselines", &format!("{domain}-{}", agent.name()), None, seconds)?;
            Ok(Unit { domain, agent, strategy: None, model: None, l: None, outcomes, seconds, shared_session: false })
        })?;
        let median = Summary::of(&unit.outcomes, exp.config.protocol.max_interactions).median;
        log(&format!("{domain} baseline {}: median {median}", agent.name()));
        Ok(unit)
    }

    /// One model: its data, its trainings at every L, and the evaluations of each.
    fn model(
        &mut self,
        domain: MechanismKind,
        strategy: Strategy,
        model: usize,
        log: &mut dyn FnMut(&str),
    ) -> Result<Vec<Unit>, ExperimentError> {
        let exp = self.exp;
        let tag = Layout::tag(domain, strategy, model);
        let layout = self.layout.clone();
        let ckpt_of = |l: usize| layout.checkpoint(&tag, l);
        let blind_of = |l: usize| layout.blind_checkpoint(&tag, l);
        let unit_paths = |l: usize| exp.agents.iter().map(|a| (*a, layout.prior_unit(&tag, l, *a))).collect::<Vec<_>>();
        let missing = |wanted: &dyn Fn(AgentKind) -> bool| {
            !self.read_only && exp.ls.iter().any(|&l| unit_paths(l).iter().any(|(a, p)| wanted(*a) && read_unit(p).is_none()))
        };
        let (seeing, blind) = (missing(&|a| a != AgentKind::PretrainedGp), missing(&|a| a == AgentKind::PretrainedGp));
        if seeing || blind {
            let dataset = self.dataset(domain, strategy, model, &tag, log)?;
            let config = exp.config_for(domain)?;
            let ds = TrainingData { dataset: &dataset, per_mechanism: exp.m * strategy.passes().len(), config: &config };
            if seeing {
                train_models(exp, ds, &tag, model, &ckpt_of, log)?;
            }
            if blind {
                let mut config = config.clone();
                config.network.blind = true;
                let ds = TrainingData { config: &config, ..ds };
                train_models(exp, ds, &format!("{tag}-blind"), model, &blind_of, log)?;
                pretrain_kernels(exp, ds, &tag, &layout, log)?;
            }
        }
        let mut units = vec![];
        for &l in &exp.ls {
            self.evaluate_prior_agents(domain, &tag, l, &ckpt_of(l), strategy, model)?;
            self.evaluate_pretrained_gp(domain, &tag, l, strategy, model)?;
            for (agent, path) in unit_paths(l) {
                let unit = self.cached(&path, || {
                    let t0 = std::time::Instant::now();
                    let spec = EvaluateSpec {
                        domain,
                        agent,
                        seed_start: exp.eval_seed_start,
                        count: exp.n,
                        t: Some(exp.config.protocol.cpp_t_steps),
                        prior: None,
                    };
                    let outcomes = evaluate(&spec, &exp.config, None, &|_| {})?;
                    let (strategy, model, l) = (Some(strategy), Some(model), Some(l));
                    Ok(Unit { domain, agent, strategy, model, l, outcomes, seconds: t0.elapsed().as_secs_f64(), shared_session: false })
                })?;
                let median = Summary::of(&unit.outcomes, exp.config.protocol.max_interactions).median;
                let shared = if unit.shared_session { ", one session shared by the prior agents" } else { "" };
                log(&format!("{tag} L={l} {}: median {median} ({:.1} s{shared})", agent.name(), unit.seconds));
                units.push(unit);
            }
        }
        Ok(units)
    }

    /// The model's collected data (loaded, or collected and saved).
    fn dataset(
        &mut self,
        domain: MechanismKind,
        strategy: Strategy,
        model: usize,
        tag: &str,
        log: &mut dyn FnMut(&str),
    ) -> Result<Dataset, ExperimentError> {
        let (exp, config) = (self.exp, &self.exp.config);
        let data_dir = self.layout.data(tag);
        if data_dir.join("dataset.json").exists() {
            return Ok(Dataset::load(&data_dir)?);
        }
        let t0 = std::time::Instant::now();
        let spec = CollectSpec { domain, strategy, mechanisms: exp.l_max(), interactions: exp.m, seed_start: data_seed(model) };
        let collected = super::collect(&spec, config, &data_dir.join("collect-log.jsonl"), &|_| {})?;
        let mechs: Vec<Mechanism> = collected.iter().map(|c| c.mechanism).collect();
        let images = renderer_in(&mut self.renderer, config)?.render_context_batch(&mechs)?;
        let ds = super::dataset_from(
            domain,
            serde_json::json!({"collect": spec, "git_hash": crate::GIT_HASH}),
            &collected,
            images,
            &config.render,
        );
        ds.save(&data_dir)?;
        note_time(&self.layout.out, "collect", tag, None, t0.elapsed().as_secs_f64())?;
        log(&format!("{tag}: collected {} × {} in {:.1} s", exp.l_max(), exp.m, t0.elapsed().as_secs_f64()));
        Ok(ds)
    }

    /// CPP, NN-only and CPP-T from one CPP session per mechanism (equal to separate runs, see
    /// `episode::evaluate_cpp_family`): computed together when any of their units is missing.
    fn evaluate_prior_agents(
        &mut self,
        domain: MechanismKind,
        tag: &str,
        l: usize,
        ckpt: &Path,
        strategy: Strategy,
        model: usize,
    ) -> Result<(), ExperimentError> {
        let (exp, config) = (self.exp, &self.exp.config);
        let family: Vec<AgentKind> = exp.agents.iter().copied().filter(|&a| a.uses_prior() && a != AgentKind::PretrainedGp).collect();
        let layout = self.layout.clone();
        let path = |agent: AgentKind| layout.prior_unit(tag, l, agent);
        if self.read_only || family.iter().all(|&a| read_unit(&path(a)).is_some()) {
            return Ok(());
        }
        let t0 = std::time::Instant::now();
        let images = self.eval_images(domain)?;
        let prior = PriorModel::load(ckpt, Some(domain), config, tch::Device::Cpu)?;
        let priors = super::image_priors(&prior, domain, &images, config)?;
        let in_family = |a: AgentKind| matches!(a, AgentKind::Cpp | AgentKind::NnOnly | AgentKind::CppT);
        let shared = if family.iter().any(|&a| in_family(a)) {
            super::evaluate_cpp_family(domain, exp.eval_seed_start, exp.n, config.protocol.cpp_t_steps, config, &priors)?
        } else {
            vec![]
        };
        let seconds = t0.elapsed().as_secs_f64();
        note_time_with(&self.layout.out, "evaluate-prior-agents", tag, Some(l), seconds, Some(images.len()))?;
        for &agent in &family {
            let pick = |f: &CppFamilyOutcome| match agent {
                AgentKind::NnOnly => f.nn_only.clone(),
                AgentKind::CppT => f.cpp_t.clone(),
                _ => f.cpp.clone(),
            };
            // The agents outside the CPP family (the fitted CPP, πBO) have sessions of their own.
            let (outcomes, seconds) = if in_family(agent) {
                (shared.iter().map(pick).collect(), seconds)
            } else {
                let t1 = std::time::Instant::now();
                let spec = EvaluateSpec { domain, agent, seed_start: exp.eval_seed_start, count: exp.n, t: None, prior: None };
                (evaluate(&spec, config, Some(&priors), &|_| {})?, t1.elapsed().as_secs_f64())
            };
            let unit = Unit {
                domain,
                agent,
                strategy: Some(strategy),
                model: Some(model),
                l: Some(l),
                outcomes,
                seconds,
                shared_session: in_family(agent),
            };
            write_atomic(&path(agent), &serde_json::to_string(&unit)?)?;
        }
        Ok(())
    }

    /// `pretrained-gp` at one L: GP-UCB on the no-image mean and the kernel its prior file carries.
    fn evaluate_pretrained_gp(
        &mut self,
        domain: MechanismKind,
        tag: &str,
        l: usize,
        strategy: Strategy,
        model: usize,
    ) -> Result<(), ExperimentError> {
        let (exp, config) = (self.exp, &self.exp.config);
        let path = self.layout.prior_unit(tag, l, AgentKind::PretrainedGp);
        if self.read_only || !exp.agents.contains(&AgentKind::PretrainedGp) || read_unit(&path).is_some() {
            return Ok(());
        }
        let t0 = std::time::Instant::now();
        let images = self.eval_images(domain)?;
        let prior = PriorModel::load(&self.layout.pretrained_prior(tag, l), Some(domain), config, tch::Device::Cpu)?;
        let priors = super::image_priors(&prior, domain, &images, config)?;
        let agent = AgentKind::PretrainedGp;
        let spec = EvaluateSpec { domain, agent, seed_start: exp.eval_seed_start, count: exp.n, t: None, prior: None };
        let outcomes = evaluate(&spec, config, Some(&priors), &|_| {})?;
        let seconds = t0.elapsed().as_secs_f64();
        note_time_with(&self.layout.out, "evaluate-prior-agents", tag, Some(l), seconds, Some(images.len()))?;
        let (strategy, model, l) = (Some(strategy), Some(model), Some(l));
        let unit = Unit { domain, agent, strategy, model, l, outcomes, seconds, shared_session: false };
        write_atomic(&path, &serde_json::to_string(&unit)?)?;
        Ok(())
    }

    /// The domain's evaluation context images, rendered once per process.
    fn eval_images(&mut self, domain: MechanismKind) -> Result<Vec<RgbImage>, ExperimentError> {
        if let Some(images) = self.eval_images.get(&domain) {
            return Ok(images.clone());
        }
        let config = &self.exp.config;
        let set = EvaluationSet { domain, seed_start: self.exp.eval_seed_start, count: self.exp.n };
        let images = set.images(renderer_in(&mut self.renderer, config)?, config)?;
        self.eval_images.insert(domain, images.clone());
        Ok(images)
    }
}

/// The renderer, started on first use (a bevy app: worth starting once per run).
fn renderer_in<'a>(slot: &'a mut Option<ContextRenderer>, config: &Config) -> Result<&'a mut ContextRenderer, ExperimentError> {
    if slot.is_none() {
        *slot = Some(ContextRenderer::new(config)?);
    }
    Ok(slot.as_mut().expect("just set"))
}

/// A model's collected data, how many of its interactions per mechanism a training uses
/// (M per collecting pass of the strategy), and the config its domain trains with.
#[derive(Clone, Copy)]
struct TrainingData<'a> {
    dataset: &'a Dataset,
    per_mechanism: usize,
    config: &'a Config,
}

/// The models of every L: the warm-start chain, or each L from scratch (those not written yet).
fn train_models(
    exp: &ExperimentConfig,
    data: TrainingData<'_>,
    tag: &str,
    model: usize,
    ckpt_of: &(dyn Fn(usize) -> PathBuf + Sync),
    log: &mut dyn FnMut(&str),
) -> Result<(), ExperimentError> {
    if exp.warm_start {
        return train_chain(exp, data, tag, model, ckpt_of, log);
    }
    let mut missing: Vec<usize> = exp.ls.iter().copied().filter(|&l| !ckpt_of(l).exists()).collect();
    missing.sort_unstable_by(|a, b| b.cmp(a));
    train_all(exp, data, tag, model, &missing, ckpt_of, log)
}

/// The pre-trained GP of each L: the blind checkpoint with one kernel fitted across its L
/// training mechanisms (`pretrain::fit_shared_kernel`), written beside it.
fn pretrain_kernels(
    exp: &ExperimentConfig,
    data: TrainingData<'_>,
    tag: &str,
    layout: &Layout,
    log: &mut dyn FnMut(&str),
) -> Result<(), ExperimentError> {
    let domain = data.dataset.domain;
    for &l in &exp.ls {
        let out = layout.pretrained_prior(tag, l);
        if out.exists() {
            continue;
        }
        let t0 = std::time::Instant::now();
        let (mut net, info) = load_checkpoint(&layout.blind_checkpoint(tag, l), Some(domain), data.config, tch::Device::Cpu)?;
        let fitted = super::pretrain::fit_shared_kernel(&data.dataset.prefix(l, data.per_mechanism), &net, data.config)?;
        net.pretrained_kernel = Some(fitted.kernel.clone());
        crate::prior::save_checkpoint(&net, &out, domain, &info.provenance)?;
        let seconds = t0.elapsed().as_secs_f64();
        note_time(&exp.out_dir(), "pretrain-kernel", tag, Some(l), seconds)?;
        let k = &fitted.kernel;
        log(&format!(
            "{tag} L={l}: pre-trained kernel σ_f² {:.3e}, ℓ {:.3?}, σₙ² {:.1e} in {seconds:.1} s",
            k.signal_variance, k.length_scales, k.noise_variance
        ));
    }
    Ok(())
}

/// The warm-start chain (`warm_start`): the model of each L in increasing order, each starting
/// from the previous L's checkpoint (the smallest from scratch). Checkpoints already written are
/// kept and start the next, so a killed chain resumes at its first missing L.
fn train_chain(
    exp: &ExperimentConfig,
    data: TrainingData<'_>,
    tag: &str,
    model: usize,
    ckpt_of: &dyn Fn(usize) -> PathBuf,
    log: &mut dyn FnMut(&str),
) -> Result<(), ExperimentError> {
    let mut ls = exp.ls.clone();
    ls.sort_unstable();
    ls.dedup();
    let mut config = data.config.clone();
    config.training.seed = model as u64;
    let device = crate::prior::train::tch_device(config.training.device)?;
    // A curriculum's starting checkpoint; the no-image twin starts from scratch.
    let start = exp.warm_start_from(data.dataset.domain).filter(|_| !config.network.blind);
    let mut previous: Option<PathBuf> = start.map(Path::to_path_buf);
    let mut previous_l = 0;
    let epochs = config.training.epochs;
    for l in ls {
        let path = ckpt_of(l);
        config.training.epochs = link_epochs(epochs, exp.warm_start_min_epochs, previous_l, l);
        previous_l = l;
        if !path.exists() {
            let t0 = std::time::Instant::now();
            let init = previous.as_ref().map(|p| load_checkpoint(p, Some(data.dataset.domain), &config, device)).transpose()?;
            let from = previous.as_ref().map(|p| p.display().to_string());
            let ds = data.dataset.prefix(l, data.per_mechanism);
            let logs = super::train_to_checkpoint_from(&ds, &config, init.as_ref().map(|(net, _)| net), from, &path, tag, &mut |_| {})?;
            let seconds = t0.elapsed().as_secs_f64();
            note_training(&exp.out_dir(), tag, l, seconds, &logs)?;
            log(&format!("{tag} L={l}: trained in {seconds:.1} s (warm start)"));
        }
        previous = Some(path);
    }
    Ok(())
}

/// The epochs of the chain's link from `previous_l` to `l` mechanisms (`warm_start_min_epochs`).
fn link_epochs(epochs: usize, min_epochs: Option<usize>, previous_l: usize, l: usize) -> usize {
    match min_epochs {
        Some(min) if previous_l > 0 => (epochs * (l - previous_l)).div_ceil(l).max(min).min(epochs),
        _ => epochs,
    }
}

/// Trains a model for each L in `ls` (largest first), `exp.training_workers` at a time.
fn train_all(
    exp: &ExperimentConfig,
    data: TrainingData<'_>,
    tag: &str,
    model: usize,
    ls: &[usize],
    ckpt_of: &(dyn Fn(usize) -> PathBuf + Sync),
    log: &mut dyn FnMut(&str),
) -> Result<(), ExperimentError> {
    let workers = exp.training_workers.clamp(1, ls.len().max(1));
    let threads = if workers > 1 { 1 } else { data.config.training.threads };
    let queue = std::sync::Mutex::new(ls.to_vec());
    let (tx, rx) = std::sync::mpsc::channel::<Result<String, ExperimentError>>();
    std::thread::scope(|scope| {
        for _ in 0..workers {
            let (tx, queue) = (tx.clone(), &queue);
            scope.spawn(move || {
                while let Some(l) = queue.lock().ok().and_then(|mut q| if q.is_empty() { None } else { Some(q.remove(0)) }) {
                    let t0 = std::time::Instant::now();
                    let ds = data.dataset.prefix(l, data.per_mechanism);
                    // Model k trains with seed k (resolved.json says so; each checkpoint records it).
                    let mut config = data.config.clone();
                    config.training.seed = model as u64;
                    config.training.threads = threads;
                    let done = super::train_to_checkpoint(&ds, &config, &ckpt_of(l), tag, &mut |_| {}).and_then(|logs| {
                        let seconds = t0.elapsed().as_secs_f64();
                        note_training(&exp.out_dir(), tag, l, seconds, &logs)?;
                        Ok(format!("{tag} L={l}: trained in {seconds:.1} s"))
                    });
                    let failed = done.is_err();
                    if tx.send(done).is_err() || failed {
                        break;
                    }
                }
            });
        }
        drop(tx);
        for message in rx {
            log(&message?);
        }
        Ok(())
    })
}

/// Appends one timed piece of work to `timings.jsonl` (work loaded from disk is not timed again).
fn note_time(out: &Path, phase: &str, tag: &str, l: Option<usize>, seconds: f64) -> Result<(), ExperimentError> {
    note_time_with(out, phase, tag, l, seconds, None)
}

/// [`note_time`] with the number of images the encoder ran on, when known.
fn note_time_with(
    out: &Path,
    phase: &str,
    tag: &str,
    l: Option<usize>,
    seconds: f64,
    encodes: Option<usize>,
) -> Result<(), ExperimentError> {
    use std::io::Write;
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _guard = LOCK.lock().unwrap_or_else(|e| e.into_inner());
    let mut line = serde_json::json!({"phase": phase, "tag": tag, "L": l, "seconds": seconds});
    if let Some(n) = encodes {
        line["encodes"] = serde_json::json!(n);
    }
    let mut f = std::fs::OpenOptions::new().create(true).append(true).open(out.join("timings.jsonl"))?;
    writeln!(f, "{line}")?;
    Ok(())
}

/// Seconds per phase summed over `timings.jsonl` (all sessions of a resumed run). Lines that
/// do not parse (a run killed mid-write) are counted (the second value) and warned about.
fn timing_totals(out: &Path) -> (serde_json::Map<String, serde_json::Value>, usize) {
    let path = out.join("timings.jsonl");
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => String::new(),
        Err(e) => {
            tracing::warn!("cannot read {}: {e}; the summary's timing totals are left out", path.display());
            String::new()
        }
    };
    let mut totals = serde_json::Map::new();
    let mut unreadable = 0;
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        let v = serde_json::from_str::<serde_json::Value>(line).unwrap_or_default();
        match (v["phase"].as_str(), v["seconds"].as_f64()) {
            (Some(phase), Some(s)) => {
                add_to(&mut totals, phase, s);
                if let Some(n) = v["encodes"].as_f64() {
                    add_to(&mut totals, &format!("{phase}:encodes"), n);
                }
            }
            _ => unreadable += 1,
        }
    }
    if unreadable > 0 {
        tracing::warn!("{}: {unreadable} unreadable lines left out of the timing totals", path.display());
    }
    (totals, unreadable)
}

fn add_to(totals: &mut serde_json::Map<String, serde_json::Value>, key: &str, x: f64) {
    let t = totals.entry(key.to_string()).or_insert(serde_json::json!(0.0));
    *t = serde_json::json!(t.as_f64().unwrap_or(0.0) + x);
}

/// Splits the totals into the phases (which sum to the run's work), the training's parts
/// (`train.*`: where its seconds went) and the images the encoder ran on per phase.
fn phase_summary(totals: serde_json::Map<String, serde_json::Value>) -> serde_json::Map<String, serde_json::Value> {
    let (mut phases, mut parts, mut encodes) = (serde_json::Map::new(), serde_json::Map::new(), serde_json::Map::new());
    for (k, v) in totals {
        if let Some(phase) = k.strip_suffix(":encodes") {
            encodes.insert(phase.to_string(), v);
        } else if let Some(part) = k.strip_prefix("train.") {
            parts.insert(part.to_string(), v);
        } else {
            phases.insert(k, v);
        }
    }
    [("seconds_per_phase", phases), ("training_seconds_by_part", parts), ("encodes_per_phase", encodes)]
        .into_iter()
        .map(|(k, v)| (k.to_string(), serde_json::Value::Object(v)))
        .collect()
}

/// The training's timing lines: its whole seconds, then its parts summed over the epochs
/// (`EpochProfile`) with the images the encoder ran on.
fn note_training(out: &Path, tag: &str, l: usize, seconds: f64, logs: &[crate::prior::train::EpochLog]) -> Result<(), ExperimentError> {
    let p = crate::prior::train::EpochProfile::total(logs);
    let epochs: f64 = logs.iter().map(|e| e.seconds).sum();
    note_time_with(out, "train", tag, Some(l), seconds, Some(p.train_encodes + p.validation_encodes))?;
    let parts = [
        ("train.data", p.data_s, None),
        ("train.encoder-forward", p.encoder_s, Some(p.train_encodes)),
        ("train.head-forward", p.head_s, None),
        ("train.backward-step", p.backward_s, None),
        ("train.validation", p.validation_s, Some(p.validation_encodes)),
        ("train.other", (seconds - p.data_s - p.encoder_s - p.head_s - p.backward_s - p.validation_s).max(0.0), None),
        ("train.epochs", epochs, None),
    ];
    for (phase, s, n) in parts {
        note_time_with(out, phase, tag, Some(l), s, n)?;
    }
    Ok(())
}

/// A cached unit, or None when there is none (see `read_json`).
fn read_unit(path: &Path) -> Option<Unit> {
    super::read_json(path)
}

/// Loads a unit from `path`, or computes and writes it.
fn cached(path: &Path, compute: impl FnOnce() -> Result<Unit, ExperimentError>) -> Result<Unit, ExperimentError> {
    if let Some(u) = read_unit(path) {
        return Ok(u);
    }
    let u = compute()?;
    write_atomic(path, &serde_json::to_string(&u)?)?;
    Ok(u)
}

fn pooled(units: &[Unit], f: impl Fn(&Unit) -> bool, value: impl Fn(&EvalOutcome) -> f64) -> Option<(f64, f64, f64)> {
    let mut v: Vec<f64> = units.iter().filter(|u| f(u)).flat_map(|u| u.outcomes.iter().map(&value)).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some((crate::stats::quantile(&v, 0.5), crate::stats::quantile(&v, 0.25), crate::stats::quantile(&v, 0.75)))
}

/// (L, median, q25, q75) of `value` pooled over models and mechanisms, for each L with data.
fn band_vs_l(
    exp: &ExperimentConfig,
    units: &[Unit],
    domain: MechanismKind,
    agent: AgentKind,
    strategy: Strategy,
    value: impl Fn(&EvalOutcome) -> f64 + Copy,
) -> Vec<(f64, f64, f64, f64)> {
    exp.ls
        .iter()
        .filter_map(|&l| {
            pooled(units, |u| u.domain == domain && u.agent == agent && u.strategy == Some(strategy) && u.l == Some(l), value)
                .map(|(m, a, b)| (l as f64, m, a, b))
        })
        .collect()
}

/// Per (domain, agent, strategy, L): interactions and final regret pooled over models and
/// mechanisms (median, 25 %, 75 %) and the success count: the numbers behind the figures.
fn pooled_table(units: &[Unit]) -> String {
    let mut csv = String::from("domain,agent,strategy,L,count,successes,median,q25,q75,regret_median,regret_q25,regret_q75\n");
    let mut keys: Vec<(MechanismKind, AgentKind, Option<Strategy>, Option<usize>)> = vec![];
    for u in units {
        let k = (u.domain, u.agent, u.strategy, u.l);
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    for (domain, agent, strategy, l) in keys {
        let sel = |u: &Unit| u.domain == domain && u.agent == agent && u.strategy == strategy && u.l == l;
        let count: usize = units.iter().filter(|u| sel(u)).map(|u| u.outcomes.len()).sum();
        let successes: usize = units.iter().filter(|u| sel(u)).flat_map(|u| &u.outcomes).filter(|o| o.success).count();
        let (Some(i), Some(r)) = (pooled(units, sel, |o| o.interactions as f64), pooled(units, sel, |o| o.final_regret.max(0.0))) else {
            continue;
        };
        csv.push_str(&format!(
            "{domain},{},{},{},{count},{successes},{},{},{},{:.4},{:.4},{:.4}\n",
            agent.name(),
            strategy.map(strategy_name).unwrap_or("-"),
            l.map(|l| l.to_string()).unwrap_or_else(|| "-".into()),
            i.0,
            i.1,
            i.2,
            r.0,
            r.1,
            r.2
        ));
    }
    csv
}

/// results.json / results.csv / pooled.csv and the PNG figures.
pub fn write_results(exp: &ExperimentConfig, units: &[Unit], out: &Path) -> Result<(), ExperimentError> {
    let layout = Layout { out: out.to_path_buf() };
    let cap = exp.config.protocol.max_interactions;
    write_atomic(&out.join("results.csv"), results_csv(units))?;
    let summary: Vec<_> = units
        .iter()
        .map(|u| {
            serde_json::json!({"domain": u.domain, "agent": u.agent, "strategy": u.strategy, "model": u.model, "L": u.l,
                "summary": Summary::of(&u.outcomes, cap), "seconds": u.seconds})
        })
        .collect();
    let (totals, unreadable) = timing_totals(out);
    let mut results = serde_json::json!({"experiment": exp, "git_hash": crate::GIT_HASH, "counting": super::COUNTING, "units": summary});
    if let Some(fields) = results.as_object_mut() {
        fields.extend(phase_summary(totals));
    }
    if unreadable > 0 {
        results["unreadable_timing_lines"] = serde_json::json!(unreadable);
    }
    write_atomic(&out.join("results.json"), &serde_json::to_string_pretty(&results)?)?;
    write_atomic(&out.join("pooled.csv"), pooled_table(units))?;
    std::fs::create_dir_all(out.join("plots"))?;
    for &domain in &exp.domains {
        regret_figure(exp, units, domain, &layout)?;
        nn_vs_cpp_figure(exp, units, domain, &layout)?;
        training_data_figure(exp, domain, &layout)?;
    }
    Ok(())
}

/// One row per evaluated mechanism of every unit.
fn results_csv(units: &[Unit]) -> String {
    let mut csv = String::from("domain,agent,strategy,model,L,seed,interactions,success,final_regret\n");
    for u in units {
        for o in &u.outcomes {
            csv.push_str(&format!(
                "{},{},{},{},{},{},{},{},{}\n",
                u.domain,
                u.agent.name(),
                u.strategy.map(strategy_name).unwrap_or("-"),
                u.model.map(|m| m.to_string()).unwrap_or_default(),
                u.l.map(|m| m.to_string()).unwrap_or_default(),
                o.seed,
                o.interactions,
                o.success,
                o.final_regret
            ));
        }
    }
    csv
}

fn strategy_colour(s: Strategy) -> plotters::style::RGBColor {
    match s {
        Strategy::GpUcb => plotters::style::RGBColor(214, 39, 40),
        Strategy::Random => plotters::style::RGBColor(23, 190, 207),
        Strategy::GpUcbRandom => plotters::style::RGBColor(148, 103, 189),
    }
}

fn regret_figure(exp: &ExperimentConfig, units: &[Unit], domain: MechanismKind, layout: &Layout) -> Result<(), ExperimentError> {
    use plotters::style::RGBColor;
    let cap = exp.config.protocol.max_interactions;
    // Fig. "regret": interactions-to-success vs L for CPP, per data strategy, with baselines.
    let mut series = vec![];
    for &s in exp.strategies_for(domain) {
        let points = band_vs_l(exp, units, domain, AgentKind::Cpp, s, |o| o.interactions as f64);
        if !points.is_empty() {
            series.push(super::plots::Series {
                label: format!("CPP, trained on {} data", strategy_name(s)),
                colour: strategy_colour(s),
                points,
                constant: false,
            });
        }
        // The other placements of the same prior and the no-image control (issue #33), when
        // the experiment runs them.
        let others = [
            (AgentKind::CppFitted, RGBColor(230, 159, 0)),
            (AgentKind::Pibo, RGBColor(0, 158, 115)),
            (AgentKind::PretrainedGp, RGBColor(0, 0, 0)),
        ];
        for (agent, colour) in others {
            let points = band_vs_l(exp, units, domain, agent, s, |o| o.interactions as f64);
            if exp.agents.contains(&agent) && !points.is_empty() {
                let label = format!("{}, trained on {} data", agent.name(), strategy_name(s));
                series.push(super::plots::Series { label, colour, points, constant: false });
            }
        }
    }
    for &b in &exp.baselines {
        if let Some((m, a, c)) = pooled(units, |u| u.domain == domain && u.agent == b && u.strategy.is_none(), |o| o.interactions as f64) {
            let colour = match b {
                AgentKind::GpUcb => RGBColor(44, 160, 44),
                AgentKind::GpUcbFitted => RGBColor(213, 94, 0),
                _ => RGBColor(31, 119, 180),
            };
            series.push(super::plots::Series {
                label: format!("{} baseline", b.name()),
                colour,
                points: vec![(0.0, m, a, c)],
                constant: true,
            });
        }
    }
    super::plots::bands(
        &layout.plot("regret", domain),
        &format!("{domain}s: interactions to success (median, 25-75 %)"),
        "interactions",
        (cap + 10) as f64,
        &series,
    )?;
    Ok(())
}

fn nn_vs_cpp_figure(exp: &ExperimentConfig, units: &[Unit], domain: MechanismKind, layout: &Layout) -> Result<(), ExperimentError> {
    use plotters::style::RGBColor;
    // Fig. "nn-vs-cpp": regret of NN-only (T = 0) and CPP-T (T GP-UCB steps) vs L.
    let mut series = vec![];
    for (agent, label, colour) in [
        (AgentKind::NnOnly, "NN only (T = 0)".to_string(), RGBColor(148, 103, 189)),
        (AgentKind::CppT, format!("CPP, T = {}", exp.config.protocol.cpp_t_steps), RGBColor(214, 39, 40)),
    ] {
        for &s in exp.strategies_for(domain) {
            let points = band_vs_l(exp, units, domain, agent, s, |o| o.final_regret.max(0.0));
            if !points.is_empty() {
                let c = if s == Strategy::Random { RGBColor(colour.0 / 2 + 60, colour.1 / 2 + 60, colour.2 / 2 + 60) } else { colour };
                series.push(super::plots::Series {
                    label: format!("{label}, {} data", strategy_name(s)),
                    colour: c,
                    points,
                    constant: false,
                });
            }
        }
    }
    // A run without NN-only and CPP-T (e.g. the pre-trained GP alone) has nothing to draw here.
    if series.is_empty() {
        return Ok(());
    }
    super::plots::bands(
        &layout.plot("nn-vs-cpp", domain),
        &format!("{domain}s: regret after T steps (median, 25-75 %)"),
        "regret",
        1.05,
        &series,
    )?;
    Ok(())
}

fn training_data_figure(exp: &ExperimentConfig, domain: MechanismKind, layout: &Layout) -> Result<(), ExperimentError> {
    // Fig. "door-hists": motion/max of the training data per strategy — the first model's
    // data at L_max, as the paper's figure shows one collection.
    let mut panels = vec![];
    for &s in exp.strategies_for(domain) {
        let dir = layout.data(&Layout::tag(domain, s, 0));
        // A shard or a merge may not hold model 0's data: that panel is left out, and said so.
        match Dataset::load(&dir) {
            Ok(ds) => {
                let v: Vec<f64> =
                    ds.samples.iter().map(|x| x.net_motion / ds.mechanisms[x.mechanism].max_net_motion(&exp.config)).collect();
                panels.push((format!("{} data ({} interactions)", strategy_name(s), v.len()), v));
            }
            Err(e) => tracing::warn!("training-data figure: {} data left out ({e})", strategy_name(s)),
        }
    }
    if !panels.is_empty() {
        super::plots::histograms(&layout.plot("hists", domain), &format!("{domain}s: training data, net motion / max"), &panels)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The chain's epochs per link: the recipe's everywhere unless asked, then in proportion to
    /// the new mechanisms with a floor, never more than the recipe's.
    #[test]
    fn link_epochs_follow_the_new_data() {
        assert_eq!([10, 20, 100].map(|l| link_epochs(40, None, l - 10, l)), [40, 40, 40]);
        assert_eq!(link_epochs(40, Some(10), 0, 10), 40, "the first link from scratch");
        assert_eq!(link_epochs(40, Some(10), 10, 20), 20);
        assert_eq!(link_epochs(40, Some(10), 90, 100), 10, "4 by the data, the floor");
        assert_eq!(link_epochs(40, Some(50), 10, 20), 40, "never above the recipe");
    }

    /// Timing totals sum each phase over sessions and count, not drop, lines that do not parse.
    #[test]
    fn timing_totals_sum_phases_and_count_unreadable_lines() {
        let dir = std::env::temp_dir().join(format!("articulate-timings-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        assert_eq!(timing_totals(&dir), (serde_json::Map::new(), 0), "no file yet: nothing, nothing unreadable");
        let lines = "{\"phase\":\"train\",\"seconds\":1.5}\n{\"phase\":\"train\",\"seconds\":2}\n{\"phase\":\"collect\",\"seco\n\n";
        std::fs::write(dir.join("timings.jsonl"), lines).unwrap();
        let (totals, unreadable) = timing_totals(&dir);
        assert_eq!(totals["train"].as_f64(), Some(3.5));
        assert!(!totals.contains_key("collect"));
        assert_eq!(unreadable, 1);
        let parts =
            "{\"phase\":\"train.encoder-forward\",\"seconds\":0.5,\"encodes\":40}\n{\"phase\":\"train\",\"seconds\":1,\"encodes\":48}\n";
        std::fs::write(dir.join("timings.jsonl"), parts).unwrap();
        let summary = phase_summary(timing_totals(&dir).0);
        assert_eq!(summary["seconds_per_phase"], serde_json::json!({"train": 1.0}), "parts are not phases: the phases sum to the run");
        assert_eq!(summary["training_seconds_by_part"], serde_json::json!({"encoder-forward": 0.5}));
        assert_eq!(summary["encodes_per_phase"], serde_json::json!({"train": 48.0, "train.encoder-forward": 40.0}));
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// Every experiment file in the repository loads and validates (a renamed or removed key
    /// fails here, not an hour into a run).
    /// A curriculum's starting checkpoint starts the warm-start chain, so it needs one.
    #[test]
    fn a_curriculum_needs_the_warm_start_chain() {
        let dir = std::env::temp_dir().join(format!("articulate-curriculum-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("e.toml");
        let body = |chain: bool| {
            format!(
                "name = \"c\"\ndomains = [\"slider\"]\nstrategies = [\"gp-ucb\"]\nls = [10]\nm = 10\nn = 2\nmodels = 1\n\
                 eval_seed_start = 1000000\nwarm_start = {chain}\n[slider]\nwarm_start_from = \"flat.safetensors\"\n"
            )
        };
        std::fs::write(&file, body(false)).unwrap();
        let e = ExperimentConfig::load(&file).unwrap_err().to_string();
        assert!(e.contains("needs warm_start = true"), "{e}");
        std::fs::write(&file, body(true)).unwrap();
        let c = ExperimentConfig::load(&file).unwrap();
        assert_eq!(c.warm_start_from(MechanismKind::Slider), Some(Path::new("flat.safetensors")));
        assert_eq!(c.warm_start_from(MechanismKind::Door), None);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn every_shipped_experiment_file_loads() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments");
        let mut files: Vec<PathBuf> =
            std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).filter(|p| p.extension().is_some_and(|x| x == "toml")).collect();
        for sub in ["recipes", "validation", "studies", "continual", "realistic"] {
            files.extend(std::fs::read_dir(dir.join(sub)).into_iter().flatten().map(|e| e.unwrap().path()));
        }
        let files: Vec<PathBuf> = files.into_iter().filter(|p| p.extension().is_some_and(|x| x == "toml")).collect();
        assert!(files.len() >= 5, "{files:?}");
        for f in files {
            let continual = f.parent().is_some_and(|p| p.ends_with("continual"))
                || f.file_name().is_some_and(|n| n.to_string_lossy().contains("continual"));
            if continual {
                super::super::continual::ContinualConfig::load(&f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
            } else if f.parent().is_some_and(|p| p.ends_with("recipes")) {
                // Recipes are config overrides (`--config`), not experiments.
                let text = std::fs::read_to_string(&f).unwrap();
                Config::from_toml_str(&text, &f.display().to_string()).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
            } else {
                ExperimentConfig::load(&f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
            }
        }
    }
}
