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
use crate::render::RgbImage;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

use super::ExperimentError;
use super::agent_recipe::{self, AgentRecipes};
use super::domain_recipe::DomainRecipe;
pub use super::run_folder::Shard;
use super::run_folder::{EvaluationSet, Mode, Renders, RunFolder, phase_summary, timing_totals, write_unit};

mod report;
mod training;
mod workers;

pub use report::write_results;
use training::{TrainingData, pretrain_kernels, train_models};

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
    /// Trainings of one model's L run side by side, one libtorch thread each (results equal
    /// one-thread trainings', which differ from two threads' in the last bits). On a 2-core
    /// machine one training with 2 threads was as fast as two with 1 (27.5 s vs 29.3 s each at
    /// L = 100, unpooled), so the default is 1; machines with many cores gain.
    #[serde(default = "d_workers")]
    pub training_workers: usize,
    /// Named option (1: the jobs one at a time, as measured before it): the jobs run in three
    /// phases — every model's data, then the models' trainings this many at a time with one
    /// libtorch thread each (`training.threads` is then 1, as their checkpoints record), then
    /// the baselines and evaluations this many at a time. Two one-thread trainings outrun one
    /// two-thread training on a 2-core host (1.6× against 1.5× one thread's pace), and one
    /// evaluation's longest sessions leave a core idle that another's fill
    /// (docs/results/studies/training-profile.md, "Jobs side by side"). Results equal
    /// one-thread runs one at a time: the last bits differ from two threads'.
    #[serde(default = "d_workers")]
    pub model_workers: usize,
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
    /// Named option (unset: every agent runs `config`): `[agent.KIND.gp]` / `[agent.KIND.search]`,
    /// an agent's own keys on top of `config` — each method at the setting chosen for it on
    /// validation seeds (see `agent_recipe`).
    #[serde(default, skip_serializing_if = "AgentRecipes::is_empty")]
    pub agent: AgentRecipes,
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
        agent_recipe::validate(&c.config, &c.agent).map_err(|why| ExperimentError::Recipe { path: shown.clone(), why })?;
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

    /// The config `agent` is evaluated under: the experiment's, with `[agent.KIND]` on top.
    pub fn agent_config(&self, agent: AgentKind) -> Result<Config, ExperimentError> {
        agent_recipe::agent_config(&self.config, &self.agent, agent).map_err(|why| ExperimentError::Recipe { path: self.name.clone(), why })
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
    Model(ModelId),
}

/// One independently trained model: its domain, its data strategy and its index.
#[derive(Debug, Clone, Copy, PartialEq)]
struct ModelId {
    domain: MechanismKind,
    strategy: Strategy,
    model: usize,
}

impl ModelId {
    fn tag(self) -> String {
        ProtocolFolder::tag(self.domain, self.strategy, self.model)
    }
}

fn jobs(exp: &ExperimentConfig) -> Vec<Job> {
    let mut jobs = vec![];
    for &domain in &exp.domains {
        jobs.extend(exp.baselines.iter().map(|&agent| Job::Baseline { domain, agent }));
        for &strategy in exp.strategies_for(domain) {
            jobs.extend((0..exp.models).map(|model| Job::Model(ModelId { domain, strategy, model })));
        }
    }
    jobs
}

/// Whether a resumed run's data were collected as `spec` collects (all but the number of
/// mechanisms, which may grow): a changed strategy, M or seed would train on other data silently.
/// `had` is the dataset's own record of its collection (`info["collect"]`): a data folder
/// copied into another run is checked too, which the run folder's `resolved.json` cannot do.
fn same_collection(had: &serde_json::Value, spec: &CollectSpec) -> Result<(), String> {
    let want = serde_json::to_value(spec).map_err(|e| e.to_string())?;
    for key in ["domain", "strategy", "interactions", "seed_start"] {
        if had[key] != want[key] {
            return Err(format!("{key} {} there, {} here", had[key], want[key]));
        }
    }
    Ok(())
}

/// The protocol's file names in its [`RunFolder`], in one place.
#[derive(Debug, Clone)]
pub struct ProtocolFolder {
    pub run: RunFolder,
}

impl ProtocolFolder {
    /// The name of one model's data, checkpoints and units.
    pub fn tag(domain: MechanismKind, strategy: Strategy, model: usize) -> String {
        format!("{domain}-{}-model{model}", strategy_name(strategy))
    }
    pub fn data(&self, tag: &str) -> PathBuf {
        self.run.out().join("data").join(tag)
    }
    pub fn checkpoint(&self, tag: &str, l: usize) -> PathBuf {
        self.run.model(&format!("{tag}-L{l}"))
    }
    /// The no-image twin of [`ProtocolFolder::checkpoint`] (`pretrained-gp`'s mean, trained alike).
    pub fn blind_checkpoint(&self, tag: &str, l: usize) -> PathBuf {
        self.run.model(&format!("{tag}-blind-L{l}"))
    }
    /// The blind checkpoint with the kernel fitted across its L training mechanisms.
    pub fn pretrained_prior(&self, tag: &str, l: usize) -> PathBuf {
        self.run.model(&format!("{tag}-pretrained-gp-L{l}"))
    }
    pub fn prior_unit(&self, tag: &str, l: usize, agent: AgentKind) -> PathBuf {
        self.run.unit(&format!("{tag}-L{l}-{}", agent.name()))
    }
    pub fn baseline_unit(&self, domain: MechanismKind, agent: AgentKind) -> PathBuf {
        self.run.unit(&format!("{domain}-baseline-{}", agent.name()))
    }
    pub fn plot(&self, name: &str, domain: MechanismKind) -> PathBuf {
        self.run.plot(&format!("{name}-{domain}"))
    }
}

/// State shared by the jobs of one process: the renderer and each domain's evaluation images.
struct Runner<'a> {
    exp: &'a ExperimentConfig,
    layout: ProtocolFolder,
    renders: Renders,
    /// libtorch threads of the model jobs' trainings, when `model_workers` sets them.
    training_threads: Option<usize>,
}

/// What a resumed protocol run may change: more L (the protocol collects the mechanisms it
/// lacks), agents, baselines, domains or models add units; the name, the folder and the
/// training threads change none.
const GROWS: &[&str] = &["ls", "agents", "baselines", "domains", "models", "name", "out", "training_workers"];

/// Runs (or resumes) the protocol in `mode`; returns the units it holds.
pub fn run(exp: &ExperimentConfig, mode: Mode, log: &mut dyn FnMut(&str)) -> Result<Vec<Unit>, ExperimentError> {
    let session = std::time::Instant::now();
    let seeds =
        serde_json::json!({"training_data": "model k: k*100000 + i", "training": "model k: seed k", "evaluation": exp.eval_seed_start});
    let run = RunFolder::open(exp.out_dir(), mode, serde_json::json!({"experiment": exp, "seeds": seeds}), GROWS)?;
    let layout = ProtocolFolder { run: run.clone() };
    let todo: Vec<(usize, Job)> = jobs(exp).into_iter().enumerate().filter(|(k, _)| mode.runs(*k)).collect();
    let units = if exp.model_workers > 1 {
        workers::side_by_side(exp, &layout, todo, log)?
    } else {
        let mut runner = Runner::new(exp, layout, None);
        let mut units = vec![];
        for (_, job) in todo {
            units.extend(runner.job(job, log)?);
        }
        units
    };
    if mode != Mode::Merge {
        run.note_time("wall-clock (this run)", &exp.name, None, session.elapsed().as_secs_f64(), None)?;
    }
    if mode.writes_results() {
        write_results(exp, &units, run.out())?;
    }
    Ok(units)
}

impl<'a> Runner<'a> {
    fn new(exp: &'a ExperimentConfig, layout: ProtocolFolder, training_threads: Option<usize>) -> Self {
        Runner { exp, layout, renders: Renders::default(), training_threads }
    }

    /// One job's units.
    fn job(&mut self, job: Job, log: &mut dyn FnMut(&str)) -> Result<Vec<Unit>, ExperimentError> {
        match job {
            Job::Baseline { domain, agent } => Ok(vec![self.baseline(domain, agent, log)?]),
            Job::Model(id) => self.model(id, log),
        }
    }

    fn baseline(&mut self, domain: MechanismKind, agent: AgentKind, log: &mut dyn FnMut(&str)) -> Result<Unit, ExperimentError> {
        let (exp, run) = (self.exp, &self.layout.run);
        let unit = run.cached(&self.layout.baseline_unit(domain, agent), || {
            let t0 = std::time::Instant::now();
            let spec = EvaluateSpec { domain, agent, seed_start: exp.eval_seed_start, count: exp.n, t: None, prior: None };
            let outcomes = evaluate(&spec, &exp.agent_config(agent)?, None, &|_| {})?;
            let seconds = t0.elapsed().as_secs_f64();
            run.note_time("evaluate-baselines", &format!("{domain}-{}", agent.name()), None, seconds, None)?;
            Ok(Unit { domain, agent, strategy: None, model: None, l: None, outcomes, seconds, shared_session: false })
        })?;
        let median = Summary::of(&unit.outcomes, exp.config.protocol.max_interactions).median;
        log(&format!("{domain} baseline {}: median {median}", agent.name()));
        Ok(unit)
    }

    /// One model: its data, its trainings at every L, and the evaluations of each.
    fn model(&mut self, id: ModelId, log: &mut dyn FnMut(&str)) -> Result<Vec<Unit>, ExperimentError> {
        if let Some(dataset) = self.model_data(id, log)? {
            self.train_model(id, &dataset, log)?;
        }
        self.evaluate_model(id, log)
    }

    /// The units of one model, each with its path.
    fn unit_paths(&self, tag: &str, l: usize) -> Vec<(AgentKind, PathBuf)> {
        self.exp.agents.iter().map(|a| (*a, self.layout.prior_unit(tag, l, *a))).collect()
    }

    /// Whether the model's seeing chain, and its blind one, still have units to evaluate.
    fn missing_chains(&self, tag: &str) -> (bool, bool) {
        let missing = |wanted: &dyn Fn(AgentKind) -> bool| {
            let run = &self.layout.run;
            self.exp.ls.iter().any(|&l| self.unit_paths(tag, l).iter().any(|(a, p)| wanted(*a) && run.needs::<Unit>(p)))
        };
        (missing(&|a| a != AgentKind::PretrainedGp), missing(&|a| a == AgentKind::PretrainedGp))
    }

    /// The model's data with its further looks, if any of its units is missing.
    fn model_data(&mut self, id: ModelId, log: &mut dyn FnMut(&str)) -> Result<Option<Dataset>, ExperimentError> {
        let tag = id.tag();
        let (seeing, blind) = self.missing_chains(&tag);
        if !(seeing || blind) {
            return Ok(None);
        }
        let looks = self.exp.config_for(id.domain)?.training.looks;
        let dataset = self.dataset(id.domain, id.strategy, id.model, &tag, log)?;
        Ok(Some(self.with_looks(dataset, looks, &tag, log)?))
    }

    /// The model's trainings at every L (those its missing units need; done ones are kept).
    fn train_model(&mut self, id: ModelId, dataset: &Dataset, log: &mut dyn FnMut(&str)) -> Result<(), ExperimentError> {
        let (exp, ModelId { domain, strategy, model }) = (self.exp, id);
        let tag = id.tag();
        let (seeing, blind) = self.missing_chains(&tag);
        let layout = self.layout.clone();
        let mut config = exp.config_for(domain)?;
        if let Some(threads) = self.training_threads {
            config.training.threads = threads;
        }
        let ds = TrainingData { dataset, per_mechanism: exp.m * strategy.passes().len(), config: &config, run: &layout.run };
        if seeing {
            train_models(exp, ds, &tag, model, &|l| layout.checkpoint(&tag, l), log)?;
        }
        if blind {
            let mut config = config.clone();
            config.network.blind = true;
            let ds = TrainingData { config: &config, ..ds };
            train_models(exp, ds, &format!("{tag}-blind"), model, &|l| layout.blind_checkpoint(&tag, l), log)?;
            pretrain_kernels(exp, ds, &tag, &layout, log)?;
        }
        Ok(())
    }

    /// The model's evaluations at every L (its checkpoints trained).
    fn evaluate_model(&mut self, id: ModelId, log: &mut dyn FnMut(&str)) -> Result<Vec<Unit>, ExperimentError> {
        let (exp, ModelId { domain, strategy, model }) = (self.exp, id);
        let tag = id.tag();
        let mut units = vec![];
        for &l in &exp.ls {
            let ckpt = self.layout.checkpoint(&tag, l);
            self.evaluate_prior_agents(domain, &tag, l, &ckpt, strategy, model)?;
            self.evaluate_pretrained_gp(domain, &tag, l, strategy, model)?;
            for (agent, path) in self.unit_paths(&tag, l) {
                let unit = self.layout.run.cached(&path, || {
                    let t0 = std::time::Instant::now();
                    let spec = EvaluateSpec {
                        domain,
                        agent,
                        seed_start: exp.eval_seed_start,
                        count: exp.n,
                        t: Some(exp.config.protocol.cpp_t_steps),
                        prior: None,
                    };
                    let outcomes = evaluate(&spec, &exp.agent_config(agent)?, None, &|_| {})?;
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
        let spec = CollectSpec { domain, strategy, mechanisms: exp.l_max(), interactions: exp.m, seed_start: data_seed(model) };
        let mut kept = None;
        if data_dir.join("dataset.json").exists() {
            let ds = Dataset::load(&data_dir)?;
            same_collection(&ds.info["collect"], &spec)
                .map_err(|why| ExperimentError::StaleData { path: data_dir.display().to_string(), why })?;
            if ds.mechanisms.len() >= exp.l_max() {
                return Ok(ds);
            }
            // A resumed run whose largest L grew: collect the mechanisms it lacks (the collection
            // log keeps the others; each mechanism's interactions depend on its index alone), so
            // that L = l_max trains on l_max mechanisms, the same data a fresh run collects.
            log(&format!("{tag}: the data holds {} mechanisms, L up to {} needs more: collecting them", ds.mechanisms.len(), exp.l_max()));
            kept = Some(ds);
        }
        let t0 = std::time::Instant::now();
        let collected = super::collect(&spec, config, &data_dir.join("collect-log.jsonl"), &|_| {})?;
        let mechs: Vec<Mechanism> = collected.iter().map(|c| c.mechanism).collect();
        // The mechanisms the data had keep their images and further looks (an image depends on
        // its mechanism and draw alone, not on the batch it is drawn in); only the new ones are drawn.
        let kept = kept.filter(|old| mechs.starts_with(&old.mechanisms));
        let (mut images, looks) = kept.map_or((vec![], vec![]), |old| (old.images, old.looks));
        images.extend(self.renders.renderer(config)?.render_context_batch(&mechs[images.len()..])?);
        let mut ds = super::dataset_from(
            domain,
            serde_json::json!({"collect": spec, "git_hash": crate::GIT_HASH}),
            &collected,
            images,
            &config.render,
        );
        ds.save(&data_dir)?;
        // Saved without them (a look holds every mechanism or none); `with_looks` completes them.
        ds.looks = looks;
        self.layout.run.note_time("collect", tag, None, t0.elapsed().as_secs_f64(), None)?;
        log(&format!("{tag}: collected {} × {} in {:.1} s", exp.l_max(), exp.m, t0.elapsed().as_secs_f64()));
        Ok(ds)
    }

    /// The model's data with `looks − 1` further draws of each mechanism's look
    /// (`training.looks`), rendered once and saved with the data; as it is when off. Data that
    /// grew keeps its mechanisms' draws and has only the new mechanisms' drawn.
    fn with_looks(&mut self, mut ds: Dataset, looks: usize, tag: &str, log: &mut dyn FnMut(&str)) -> Result<Dataset, ExperimentError> {
        let n = ds.mechanisms.len();
        let complete = ds.looks.iter().all(|d| d.len() == n);
        if looks <= 1 {
            // Grown data's kept draws, which a training with one look does not read.
            if !complete {
                ds.looks.clear();
            }
            return Ok(ds);
        }
        if ds.look_count() == looks && complete {
            return Ok(ds);
        }
        if ds.look_count() != looks || ds.looks.iter().any(|d| d.len() > n) {
            ds.looks = vec![vec![]; looks - 1];
        }
        let t0 = std::time::Instant::now();
        let renderer = self.renders.renderer(&self.exp.config)?;
        let mut drawn = 0;
        for (k, draws) in (1..looks).zip(&mut ds.looks) {
            drawn += n - draws.len();
            draws.extend(renderer.render_context_draw(&ds.mechanisms[draws.len()..], k)?);
        }
        ds.save(&self.layout.data(tag))?;
        let seconds = t0.elapsed().as_secs_f64();
        self.layout.run.note_time("render-looks", tag, None, seconds, Some(drawn))?;
        log(&format!("{tag}: {drawn} further looks of {n} mechanisms rendered in {seconds:.1} s"));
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
        if !family.iter().any(|&a| layout.run.needs::<Unit>(&path(a))) {
            return Ok(());
        }
        let t0 = std::time::Instant::now();
        let images = self.eval_images(domain)?;
        let prior = PriorModel::load(ckpt, Some(domain), config, tch::Device::Cpu)?;
        let priors = super::image_priors(&prior, domain, &images, config)?;
        let in_family = |a: AgentKind| matches!(a, AgentKind::Cpp | AgentKind::NnOnly | AgentKind::CppT);
        let shared = if family.iter().any(|&a| in_family(a)) {
            let cpp = exp.agent_config(AgentKind::Cpp)?;
            super::evaluate_cpp_family(domain, exp.eval_seed_start, exp.n, config.protocol.cpp_t_steps, &cpp, &priors)?
        } else {
            vec![]
        };
        let seconds = t0.elapsed().as_secs_f64();
        self.layout.run.note_time("evaluate-prior-agents", tag, Some(l), seconds, Some(images.len()))?;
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
                (evaluate(&spec, &exp.agent_config(agent)?, Some(&priors), &|_| {})?, t1.elapsed().as_secs_f64())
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
            write_unit(&path(agent), &unit)?;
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
        if !exp.agents.contains(&AgentKind::PretrainedGp) || !self.layout.run.needs::<Unit>(&path) {
            return Ok(());
        }
        let t0 = std::time::Instant::now();
        let images = self.eval_images(domain)?;
        let prior = PriorModel::load(&self.layout.pretrained_prior(tag, l), Some(domain), config, tch::Device::Cpu)?;
        let priors = super::image_priors(&prior, domain, &images, config)?;
        let agent = AgentKind::PretrainedGp;
        let spec = EvaluateSpec { domain, agent, seed_start: exp.eval_seed_start, count: exp.n, t: None, prior: None };
        let outcomes = evaluate(&spec, &exp.agent_config(agent)?, Some(&priors), &|_| {})?;
        let seconds = t0.elapsed().as_secs_f64();
        self.layout.run.note_time("evaluate-prior-agents", tag, Some(l), seconds, Some(images.len()))?;
        let (strategy, model, l) = (Some(strategy), Some(model), Some(l));
        let unit = Unit { domain, agent, strategy, model, l, outcomes, seconds, shared_session: false };
        write_unit(&path, &unit)?;
        Ok(())
    }

    /// The domain's evaluation context images, rendered once per process.
    fn eval_images(&mut self, domain: MechanismKind) -> Result<Vec<RgbImage>, ExperimentError> {
        let set = EvaluationSet { domain, seed_start: self.exp.eval_seed_start, count: self.exp.n };
        self.renders.evaluation_images(set, &self.exp.config)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Data collected otherwise (strategy, M, seed or domain) are refused with the key; more
    /// mechanisms than asked are not a difference (the protocol uses a prefix).
    #[test]
    fn data_collected_otherwise_are_refused() {
        let spec = CollectSpec { domain: MechanismKind::Door, strategy: Strategy::GpUcb, mechanisms: 10, interactions: 100, seed_start: 0 };
        let had = |f: &dyn Fn(&mut CollectSpec)| {
            let mut s = spec.clone();
            f(&mut s);
            serde_json::to_value(&s).unwrap()
        };
        assert_eq!(same_collection(&had(&|s| s.mechanisms = 30), &spec), Ok(()));
        let refused = same_collection(&had(&|s| s.interactions = 50), &spec).unwrap_err();
        assert!(refused.starts_with("interactions 50 there, 100 here"), "{refused}");
        assert!(same_collection(&had(&|s| s.strategy = Strategy::Random), &spec).unwrap_err().starts_with("strategy"));
        assert!(same_collection(&had(&|s| s.seed_start = 100_000), &spec).unwrap_err().starts_with("seed_start"));
        assert!(same_collection(&had(&|s| s.domain = MechanismKind::Slider), &spec).unwrap_err().starts_with("domain"));
    }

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

    /// Every experiment file in the repository loads and validates (a renamed or removed key
    /// fails here, not an hour into a run).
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
