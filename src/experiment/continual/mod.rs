//! The closed loop the paper describes (§I–III) and never ran: a robot meets a stream of
//! training mechanisms, opens each with its **current** agent (GP-UCB until it has a prior,
//! then CPP), adds every executed interaction to its dataset, and every K mechanisms retrains
//! its prior, warm-started from the current weights; after each retrain it is evaluated on N
//! novel mechanisms exactly as in the protocol.
//!
//! The loop is a sequence of blocks of K stream mechanisms; a block's mechanisms share one prior
//! (the last retrain's), so they run side by side and the result does not depend on the order.
//! Every finished piece is on disk as soon as it is done (a stream mechanism as a line of
//! `stream/DOMAIN.jsonl`, a retrain as a checkpoint, an evaluation as a unit), and a killed
//! run resumes at the first missing piece with the same bytes. The explorer's `--continual`
//! drives the same [`Loop`] one stream mechanism at a time.

use super::domain_recipe::DomainRecipe;
use super::run_folder::{EvaluationSet, Mode, Renders, RunFolder};
use super::{ExperimentError, Summary};
use crate::action::{Action, PolicyType};
use crate::agent::{AgentKind, Session};
use crate::config::Config;
use crate::episode::{CppFamilyOutcome, EvalOutcome, Plan};
use crate::fsutil::write_atomic;
use crate::gp::PriorMean;
use crate::mechanism::{Mechanism, MechanismKind, rng_for, streams};
use crate::prior::dataset::Dataset;
use crate::prior::train::EpochLog;
use crate::prior::{PriorModel, load_checkpoint};
use crate::render::{ContextRenderer, RgbImage};
use crate::sim::InteractionResult;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;

mod jobs;
mod report;

pub use jobs::{EvaluationJob, RetrainJob, Rules};
use report::{DomainReport, write_results};

fn d_agent() -> AgentKind {
    AgentKind::Cpp
}
fn d_first_agent() -> AgentKind {
    AgentKind::GpUcb
}
fn d_eval_seed() -> u64 {
    crate::mechanism::EVAL_SEED_START
}

/// A continual-learning file (`experiments/continual.toml`).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContinualConfig {
    pub name: String,
    pub domains: Vec<MechanismKind>,
    /// Stream mechanisms met, seeds `seed_start`, `seed_start + 1`, … (training seeds).
    pub mechanisms: usize,
    #[serde(default)]
    pub seed_start: u64,
    /// Exploration budget on each stream mechanism: its episode's cap.
    pub m: usize,
    /// The agent once a prior exists.
    #[serde(default = "d_agent")]
    pub agent: AgentKind,
    /// The agent before the first retrain (no prior yet): the reference's GP-UCB, or e.g.
    /// `gp-ucb-fitted`.
    #[serde(default = "d_first_agent")]
    pub first_agent: AgentKind,
    /// K: the prior is retrained after every K stream mechanisms, then evaluated.
    pub retrain_every: usize,
    /// Evaluation mechanisms (the same after every retrain).
    pub n: usize,
    #[serde(default = "d_eval_seed")]
    pub eval_seed_start: u64,
    /// Named option (0: stop at success): k more exploration actions of the same session once
    /// the mechanism opened.
    #[serde(default)]
    pub extra_after_success: usize,
    /// Named remedy (0: none): r uniformly random matched actions on every stream mechanism
    /// after its episode, for coverage of the action space.
    #[serde(default)]
    pub random_per_mechanism: usize,
    /// Output folder (default runs/continual/NAME).
    #[serde(default)]
    pub out: Option<PathBuf>,
    /// Overrides of the reference defaults: the training recipe, the GP, the protocol.
    #[serde(default)]
    pub config: Config,
    /// `[slider.training]` / `[door.training]`: a domain's own training keys.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slider: Option<DomainRecipe>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub door: Option<DomainRecipe>,
}

impl ContinualConfig {
    pub fn load(path: &Path) -> Result<Self, ExperimentError> {
        let shown = path.display().to_string();
        let c: ContinualConfig = super::read_toml(path)?;
        c.config.validate()?;
        if c.mechanisms == 0 || c.m == 0 || c.n == 0 || c.retrain_every == 0 || c.domains.is_empty() {
            return Err(ExperimentError::Invalid {
                path: shown,
                why: "domains, mechanisms, m, n and retrain_every must be non-empty / positive",
            });
        }
        if c.first_agent.uses_prior() || !c.agent.uses_prior() {
            return Err(ExperimentError::Invalid {
                path: shown,
                why: "`first_agent` runs before any prior (random, gp-ucb or gp-ucb-fitted) and `agent` after (a prior agent)",
            });
        }
        if c.agent == AgentKind::PretrainedGp {
            return Err(ExperimentError::Invalid {
                path: shown,
                why: "the closed loop retrains image priors, which carry no pre-trained kernel: `agent` cannot be pretrained-gp",
            });
        }
        if c.eval_seed_start < c.seed_start + c.mechanisms as u64 && c.seed_start < c.eval_seed_start + c.n as u64 {
            return Err(ExperimentError::Invalid { path: shown, why: "the stream's seeds overlap the evaluation seeds" });
        }
        for &domain in &c.domains {
            if c.recipe(domain).is_some_and(|r| r.strategies.is_some()) {
                return Err(ExperimentError::Invalid { path: shown, why: "a continual run collects with its own agent: no `strategies`" });
            }
            if c.recipe(domain).is_some_and(|r| r.warm_start_from.is_some()) {
                return Err(ExperimentError::Invalid {
                    path: shown,
                    why: "warm_start_from starts a protocol's warm-start chain; the closed loop has none",
                });
            }
            c.config_for(domain)?;
        }
        Ok(c)
    }

    fn recipe(&self, domain: MechanismKind) -> Option<&DomainRecipe> {
        super::domain_recipe::pick(&self.slider, &self.door, domain)
    }

    /// The config `domain` runs and trains with: the file's, with `[domain.training]` on top.
    pub fn config_for(&self, domain: MechanismKind) -> Result<Config, ExperimentError> {
        super::domain_recipe::domain_config(&self.config, self.recipe(domain), domain, &self.name)
    }

    pub fn out_dir(&self) -> PathBuf {
        self.out.clone().unwrap_or_else(|| PathBuf::from("runs/continual").join(&self.name))
    }

    /// The retrain whose prior stream mechanism `index` meets: its block's start (0: none).
    pub fn prior_from(&self, index: usize) -> usize {
        (index / self.retrain_every) * self.retrain_every
    }

    /// Stream mechanism `index` of `domain`.
    pub fn mechanism(&self, domain: MechanismKind, index: usize, config: &Config) -> Mechanism {
        Mechanism::from_seed(domain, self.seed_start + index as u64, config)
    }

    /// The mechanism counts after which the prior is retrained and evaluated: K, 2K, … and the
    /// stream's end.
    pub fn retrain_points(&self) -> Vec<usize> {
        (1..=self.mechanisms).filter(|&c| self.retrains_after(c)).collect()
    }

    /// Whether the loop retrains once `count` stream mechanisms are done (the one rule the batch
    /// loop and the explorer's driver follow).
    pub fn retrains_after(&self, count: usize) -> bool {
        count > 0 && (count.is_multiple_of(self.retrain_every) || count == self.mechanisms)
    }

    /// The retrain that `done` finished mechanisms call for next: the prior the next mechanism
    /// meets, or the end's once the stream is done (0: none, the first block has no prior).
    pub fn prior_needed(&self, done: usize) -> usize {
        if done >= self.mechanisms { self.mechanisms } else { self.prior_from(done) }
    }
}

/// One stream mechanism: what the robot did on it and with which prior.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct StreamMechanism {
    pub index: usize,
    pub mechanism: Mechanism,
    pub agent: AgentKind,
    /// Stream mechanisms the prior had been trained on (0: no prior yet).
    pub prior_from: usize,
    /// The episode's outcome (interactions-to-success, as `evaluate` counts).
    pub outcome: EvalOutcome,
    /// Every executed interaction in the order it happened: tests, explorations, the extras.
    pub results: Vec<InteractionResult>,
}

/// One retrain and the evaluation after it.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Evaluation {
    pub domain: MechanismKind,
    /// Stream mechanisms the prior was trained on.
    pub mechanisms: usize,
    /// Executed interactions on those mechanisms.
    pub interactions_spent: usize,
    pub outcomes: Vec<CppFamilyOutcome>,
    pub train_seconds: f64,
    pub evaluate_seconds: f64,
    pub best_validation_mse: Option<f64>,
}

/// One point of the learning curve (`results.json`'s `curve`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct CurvePoint {
    pub mechanisms: usize,
    pub interactions_spent: usize,
    pub cpp_median: f64,
    pub cpp_q25: f64,
    pub cpp_q75: f64,
    pub nn_only_success_rate: f64,
    pub cpp_t_success_rate: f64,
    /// Median interactions-to-success on the stream mechanisms of the block before this retrain.
    pub stream_median: f64,
    pub train_seconds: f64,
}

impl Evaluation {
    /// The curve's point; `k` is the retrain interval (the block before this retrain).
    pub fn point(&self, stream: &[StreamMechanism], k: usize, cap: usize) -> CurvePoint {
        let cpp: Vec<EvalOutcome> = self.outcomes.iter().map(|f| f.cpp.clone()).collect();
        let s = Summary::of(&cpp, cap);
        let rate = |pick: fn(&CppFamilyOutcome) -> bool| {
            self.outcomes.iter().filter(|f| pick(f)).count() as f64 / self.outcomes.len().max(1) as f64
        };
        let first = (self.mechanisms.saturating_sub(1) / k.max(1)) * k.max(1);
        let block: Vec<EvalOutcome> =
            stream.iter().filter(|s| (first..self.mechanisms).contains(&s.index)).map(|s| s.outcome.clone()).collect();
        CurvePoint {
            mechanisms: self.mechanisms,
            interactions_spent: self.interactions_spent,
            cpp_median: s.median,
            cpp_q25: s.q25,
            cpp_q75: s.q75,
            nn_only_success_rate: rate(|f| f.nn_only.success),
            cpp_t_success_rate: rate(|f| f.cpp_t.success),
            stream_median: Summary::of(&block, cap).median,
            train_seconds: self.train_seconds,
        }
    }
}

/// The closed loop's file names in its [`RunFolder`].
#[derive(Debug, Clone)]
pub struct LoopFolder {
    pub run: RunFolder,
}

impl LoopFolder {
    pub fn stream(&self, domain: MechanismKind) -> PathBuf {
        self.run.out().join("stream").join(format!("{domain}.jsonl"))
    }
    pub fn checkpoint(&self, domain: MechanismKind, mechanisms: usize) -> PathBuf {
        self.run.model(&format!("{domain}-after{mechanisms}"))
    }
    /// Keyed by the evaluation seeds too: one run's stream and priors can be judged on validation
    /// seeds, then on test seeds, without mixing the two.
    pub fn evaluation(&self, domain: MechanismKind, mechanisms: usize, eval_seed_start: u64) -> PathBuf {
        self.run.unit(&format!("{domain}-after{mechanisms}-eval{eval_seed_start}"))
    }
    pub fn baseline(&self, domain: MechanismKind, eval_seed_start: u64) -> PathBuf {
        self.run.unit(&format!("{domain}-baseline-gp-ucb-eval{eval_seed_start}"))
    }
}

/// What the loop reports while it runs.
#[derive(Debug, Clone)]
pub enum Progress {
    Stream { done: usize, of: usize },
    Epoch { mechanisms: usize, epoch: usize, of: usize },
    Evaluated(CurvePoint),
}

/// One domain's loop: its config, files, the renderer and what is already done.
pub struct Loop {
    pub exp: ContinualConfig,
    pub domain: MechanismKind,
    pub config: Config,
    pub layout: LoopFolder,
    renders: Renders,
    pub stream: Vec<StreamMechanism>,
}

impl Loop {
    /// The loop of `domain` in its run's folder (the explorer's: computing, writing no record),
    /// with the stream mechanisms already on disk loaded.
    pub fn open(exp: &ContinualConfig, domain: MechanismKind) -> Result<Self, ExperimentError> {
        Self::open_in(exp, domain, RunFolder::attach(exp.out_dir(), Mode::All)?)
    }

    /// [`Loop::open`] in a run folder opened for a mode (`continual::run`).
    pub fn open_in(exp: &ContinualConfig, domain: MechanismKind, run: RunFolder) -> Result<Self, ExperimentError> {
        let layout = LoopFolder { run };
        let config = exp.config_for(domain)?;
        let path = layout.stream(domain);
        let stream = read_stream(&path, exp.mechanisms)?;
        let clean: String = stream.iter().map(|r| serde_json::to_string(r).map(|l| l + "\n")).collect::<Result<_, _>>()?;
        if std::fs::read_to_string(&path).is_ok_and(|text| text != clean) {
            // A torn or stray line (a kill mid-write): the file is rewritten to what was read.
            write_atomic(&path, &clean)?;
        }
        Ok(Loop { exp: exp.clone(), domain, config, layout, renders: Renders::default(), stream })
    }

    /// Stream mechanisms done in order from the first (a resumed run continues after them).
    pub fn done(&self) -> usize {
        self.stream.iter().enumerate().take_while(|(i, s)| s.index == *i).count()
    }

    /// The retrain whose prior stream mechanism `index` meets (0: none).
    pub fn prior_from(&self, index: usize) -> usize {
        self.exp.prior_from(index)
    }

    pub fn mechanism(&self, index: usize) -> Mechanism {
        self.exp.mechanism(self.domain, index, &self.config)
    }

    fn renderer(&mut self) -> Result<&mut ContextRenderer, ExperimentError> {
        self.renders.renderer(&self.config)
    }

    /// Stream mechanism `index`'s context image (the bytes its prior and its training see).
    pub fn context_image(&mut self, index: usize) -> Result<RgbImage, ExperimentError> {
        let m = self.mechanism(index);
        Ok(self.renderer()?.render_context_batch(&[m])?.remove(0))
    }

    /// The prior trained on the first `mechanisms` stream mechanisms (None for 0).
    pub fn prior_model(&self, mechanisms: usize) -> Result<Option<PriorModel>, ExperimentError> {
        if mechanisms == 0 {
            return Ok(None);
        }
        let path = self.layout.checkpoint(self.domain, mechanisms);
        Ok(Some(PriorModel::load(&path, Some(self.domain), &self.config, tch::Device::Cpu)?))
    }

    /// What a stream mechanism's episode is (shared with the explorer, which animates it).
    pub fn rules(&self) -> Rules<'_> {
        Rules { exp: &self.exp, domain: self.domain, config: &self.config }
    }

    /// Runs the stream mechanisms of the block that starts at `start` that are not done yet,
    /// side by side, and appends each to the stream file.
    pub fn run_block(&mut self, start: usize, progress: &(dyn Fn(Progress) + Sync)) -> Result<(), ExperimentError> {
        let end = (start + self.exp.retrain_every).min(self.exp.mechanisms);
        let todo: Vec<usize> = (start..end).filter(|&i| i >= self.done()).collect();
        if todo.is_empty() {
            return Ok(());
        }
        let model = self.prior_model(start)?;
        let mechs: Vec<Mechanism> = todo.iter().map(|&i| self.mechanism(i)).collect();
        // Before the first retrain there is no prior (GP-UCB), and nothing to render.
        let priors: Vec<Option<Arc<dyn PriorMean>>> = match &model {
            None => vec![None; todo.len()],
            Some(model) => {
                let images = self.renderer()?.render_context_batch(&mechs)?;
                super::image_priors(model, self.domain, &images, &self.config)?.into_iter().map(Some).collect()
            }
        };
        let rules = self.rules();
        let records: Vec<StreamMechanism> = todo
            .par_iter()
            .zip(priors)
            .map(|(&i, prior)| {
                let mut episode = rules.episode(i, prior)?;
                episode.run()?;
                rules.finish(i, episode)
            })
            .collect::<Result<_, ExperimentError>>()?;
        for r in records {
            self.record(r)?;
            progress(Progress::Stream { done: self.done(), of: self.exp.mechanisms });
        }
        Ok(())
    }

    /// Appends a finished stream mechanism (the next one in order) to the stream and its file.
    pub fn record(&mut self, r: StreamMechanism) -> Result<(), ExperimentError> {
        use std::io::Write;
        if r.index != self.done() {
            return Err(ExperimentError::Invalid { path: self.exp.name.clone(), why: "stream mechanisms must be recorded in order" });
        }
        let path = self.layout.stream(self.domain);
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir)?;
        }
        let mut f = std::fs::OpenOptions::new().create(true).append(true).open(&path)?;
        writeln!(f, "{}", serde_json::to_string(&r)?)?;
        f.sync_data()?;
        self.stream.truncate(r.index);
        self.stream.push(r);
        Ok(())
    }

    /// The dataset of the first `mechanisms` stream mechanisms: every executed interaction
    /// (tests included: they are real motions of the handle) with each mechanism's image.
    pub fn dataset(&mut self, mechanisms: usize) -> Result<Dataset, ExperimentError> {
        let recs: Vec<StreamMechanism> = self.stream[..mechanisms].to_vec();
        let mechs: Vec<Mechanism> = recs.iter().map(|r| r.mechanism).collect();
        let images = self.renderer()?.render_context_batch(&mechs)?;
        let info = serde_json::json!({"continual": self.exp.name, "mechanisms": mechanisms, "git_hash": crate::GIT_HASH});
        let policy = PolicyType::matched(self.domain);
        let matched: Vec<super::CollectedMechanism> = recs
            .into_iter()
            .map(|r| {
                let results = r.results.into_iter().filter(|x| x.action.policy == policy).collect();
                super::CollectedMechanism { index: r.index, mechanism: r.mechanism, results }
            })
            .collect();
        Ok(super::dataset_from(self.domain, info, &matched, images, &self.config.render))
    }

    /// Retrains after `mechanisms` stream mechanisms (warm-started from the previous retrain's
    /// checkpoint) unless its checkpoint exists; returns the seconds it took (0 when loaded).
    pub fn retrain(&mut self, mechanisms: usize, on_epoch: &mut dyn FnMut(&EpochLog)) -> Result<f64, ExperimentError> {
        match self.retrain_job(mechanisms)? {
            None => Ok(0.0),
            Some(job) => job.run(on_epoch),
        }
    }

    /// The retrain after `mechanisms` as a job that needs no renderer (the explorer runs it on a
    /// thread of its own); None when its checkpoint exists.
    pub fn retrain_job(&mut self, mechanisms: usize) -> Result<Option<RetrainJob>, ExperimentError> {
        let path = self.layout.checkpoint(self.domain, mechanisms);
        if path.exists() {
            return Ok(None);
        }
        let t0 = std::time::Instant::now();
        let ds = self.dataset(mechanisms)?;
        let previous = self.exp.retrain_points().into_iter().filter(|&p| p < mechanisms).max();
        let init = previous.map(|p| self.layout.checkpoint(self.domain, p));
        let tag = format!("{}-{}", self.exp.name, self.domain);
        Ok(Some(RetrainJob { ds, config: self.config.clone(), init, path, tag, started: t0 }))
    }

    /// Evaluates the prior of `mechanisms` on the N evaluation mechanisms (CPP, NN-only, CPP-T
    /// from one CPP session each), unless its unit exists.
    pub fn evaluate(&mut self, mechanisms: usize, train_seconds: f64) -> Result<Evaluation, ExperimentError> {
        match self.evaluation_job(mechanisms, train_seconds)? {
            Ok(e) => Ok(e),
            Err(job) => job.run(),
        }
    }

    /// The evaluation after `mechanisms`: read from its unit (`Ok`), or a job that needs no
    /// renderer (`Err`: the evaluation images are encoded here).
    pub fn evaluation_job(&mut self, mechanisms: usize, train_seconds: f64) -> Result<Result<Evaluation, EvaluationJob>, ExperimentError> {
        if let Some(e) = self.evaluation_on_disk(mechanisms) {
            return Ok(Ok(e));
        }
        let path = self.evaluation_path(mechanisms);
        let t0 = std::time::Instant::now();
        let ckpt = self.layout.checkpoint(self.domain, mechanisms);
        let model = PriorModel::load(&ckpt, Some(self.domain), &self.config, tch::Device::Cpu)?;
        let images = self.eval_images()?;
        let priors = super::image_priors(&model, self.domain, &images, &self.config)?;
        let spent = self.stream[..mechanisms].iter().map(|s| s.results.len()).sum();
        Ok(Err(EvaluationJob {
            priors,
            config: self.config.clone(),
            domain: self.domain,
            seed_start: self.exp.eval_seed_start,
            n: self.exp.n,
            mechanisms,
            interactions_spent: spent,
            train_seconds,
            best_validation_mse: model.members().first().and_then(|(_, info)| info.provenance.best_validation_mse),
            path,
            started: t0,
        }))
    }

    fn evaluation_path(&self, mechanisms: usize) -> PathBuf {
        self.layout.evaluation(self.domain, mechanisms, self.exp.eval_seed_start)
    }

    /// The evaluation after `mechanisms` on this run's evaluation seeds, if it was written.
    pub fn evaluation_on_disk(&self, mechanisms: usize) -> Option<Evaluation> {
        self.layout.run.read(&self.evaluation_path(mechanisms))
    }

    /// GP-UCB on this run's evaluation seeds, if it was written.
    pub fn baseline_on_disk(&self) -> Option<Vec<EvalOutcome>> {
        self.layout.run.read(&self.layout.baseline(self.domain, self.exp.eval_seed_start))
    }

    /// GP-UCB on the evaluation mechanisms: the curve's "no prior" line.
    pub fn baseline(&self) -> Result<Vec<EvalOutcome>, ExperimentError> {
        let path = self.layout.baseline(self.domain, self.exp.eval_seed_start);
        self.layout.run.cached(&path, || {
            let spec = super::EvaluateSpec {
                domain: self.domain,
                agent: AgentKind::GpUcb,
                seed_start: self.exp.eval_seed_start,
                count: self.exp.n,
                t: None,
                prior: None,
            };
            Ok(super::evaluate(&spec, &self.config, None, &|_| {})?)
        })
    }

    fn eval_images(&mut self) -> Result<Vec<RgbImage>, ExperimentError> {
        let set = EvaluationSet { domain: self.domain, seed_start: self.exp.eval_seed_start, count: self.exp.n };
        self.renders.evaluation_images(set, &self.config)
    }

    /// The whole loop, resuming from what is on disk: every block, its retrain, its evaluation.
    pub fn run(&mut self, progress: &(dyn Fn(Progress) + Sync)) -> Result<Vec<Evaluation>, ExperimentError> {
        let mut evaluations = vec![];
        let mut start = 0;
        for end in self.exp.retrain_points() {
            self.run_block(start, progress)?;
            let epochs = self.config.training.epochs;
            let seconds = self.retrain(end, &mut |e| progress(Progress::Epoch { mechanisms: end, epoch: e.epoch, of: epochs }))?;
            let e = self.evaluate(end, seconds)?;
            progress(Progress::Evaluated(e.point(&self.stream, self.exp.retrain_every, self.config.protocol.max_interactions)));
            evaluations.push(e);
            start = end;
        }
        Ok(evaluations)
    }
}

/// The stream file's mechanisms in order; a torn last line (a kill mid-write) is dropped and
/// warned about, anything else unreadable is an error.
fn read_stream(path: &Path, max: usize) -> Result<Vec<StreamMechanism>, ExperimentError> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(vec![]),
        Err(cause) => return Err(ExperimentError::Read { path: path.display().to_string(), cause }),
    };
    let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    let mut out: Vec<StreamMechanism> = vec![];
    for (k, line) in lines.iter().enumerate() {
        match serde_json::from_str::<StreamMechanism>(line) {
            Ok(r) if r.index == out.len() && r.index < max => out.push(r),
            Ok(_) => {}
            Err(e) if k + 1 == lines.len() => tracing::warn!("{}: the last line is torn ({e}); that mechanism runs again", path.display()),
            Err(e) => return Err(ExperimentError::Json(e)),
        }
    }
    Ok(out)
}

/// The keys a resumed loop may change: where it goes, more domains or stream mechanisms, and
/// the evaluation seeds — the stream and the retrains never read them, and every evaluation
/// unit is named by its first seed — so one loop chosen on validation seeds is then judged on
/// the test seeds from the same checkpoints.
const GROWS: &[&str] = &["name", "out", "domains", "mechanisms", "eval_seed_start"];

/// Runs (or resumes) the loop of every domain of `exp` (in a shard, its own domains only), then
/// writes the results unless sharded; returns each domain's curve.
pub fn run(
    exp: &ContinualConfig,
    mode: Mode,
    progress: &(dyn Fn(MechanismKind, Progress) + Sync),
) -> Result<Vec<(MechanismKind, Vec<CurvePoint>)>, ExperimentError> {
    let run = RunFolder::open(exp.out_dir(), mode, serde_json::json!({"continual": exp}), GROWS)?;
    let mut report = vec![];
    for (k, &domain) in exp.domains.iter().enumerate() {
        if !mode.runs(k) {
            continue;
        }
        let mut lp = Loop::open_in(exp, domain, run.clone())?;
        let baseline = lp.baseline()?;
        let evaluations = if mode == Mode::Merge { merged(&lp)? } else { lp.run(&|p| progress(domain, p))? };
        report.push(DomainReport { domain, baseline, evaluations, stream: lp.stream.clone() });
    }
    if mode.writes_results() {
        write_results(exp, &report, run.out())?;
    }
    let cap = exp.config.protocol.max_interactions;
    Ok(report.iter().map(|r| (r.domain, r.evaluations.iter().map(|e| e.point(&r.stream, exp.retrain_every, cap)).collect())).collect())
}

fn missing(path: &Path) -> ExperimentError {
    ExperimentError::MissingUnit(path.display().to_string())
}

/// A merge: every evaluation of the domain from the output folder, none computed.
fn merged(lp: &Loop) -> Result<Vec<Evaluation>, ExperimentError> {
    if lp.done() < lp.exp.mechanisms {
        return Err(missing(&lp.layout.stream(lp.domain)));
    }
    lp.exp.retrain_points().iter().map(|&e| lp.evaluation_on_disk(e).ok_or_else(|| missing(&lp.evaluation_path(e)))).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Retrains fall every K mechanisms and at the stream's end; a block's prior is the last one.
    #[test]
    fn retrain_points_and_priors_follow_k() {
        let text = "name = \"t\"\ndomains = [\"slider\"]\nmechanisms = 25\nm = 5\nretrain_every = 10\nn = 2\n";
        let exp: ContinualConfig = toml::from_str(text).unwrap();
        assert_eq!(exp.retrain_points(), vec![10, 20, 25]);
        assert_eq!([0, 9, 10, 24, 25].map(|c| exp.retrains_after(c)), [false, false, true, false, true]);
        assert_eq!([0, 9, 10, 19, 20, 24, 25, 30].map(|d| exp.prior_needed(d)), [0, 0, 10, 10, 20, 20, 25, 25]);
        let lp = Loop {
            exp: exp.clone(),
            domain: MechanismKind::Slider,
            config: Config::default(),
            layout: LoopFolder { run: RunFolder::finished("x".into()) },
            renders: Renders::default(),
            stream: vec![],
        };
        assert_eq!((lp.prior_from(0), lp.prior_from(9), lp.prior_from(10), lp.prior_from(24)), (0, 0, 10, 20));
    }

    /// A loop's folder takes other evaluation seeds (their units are named apart) but not another
    /// recipe, whose stream and checkpoints would not be the folder's.
    #[test]
    fn a_loop_folder_is_judged_again_on_other_seeds_but_not_retrained_otherwise() {
        let dir = std::env::temp_dir().join(format!("articulate-continual-seeds-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let text = "name = \"t\"\ndomains = [\"door\"]\nmechanisms = 20\nm = 5\nretrain_every = 10\nn = 2\n";
        let mut exp: ContinualConfig = toml::from_str(text).unwrap();
        let open = |exp: &ContinualConfig| RunFolder::open(dir.clone(), Mode::All, serde_json::json!({"continual": exp}), GROWS);
        exp.eval_seed_start = 900_000;
        open(&exp).unwrap();
        exp.eval_seed_start = 1_000_000;
        open(&exp).expect("the test seeds judge the validation loop's checkpoints");
        let layout = LoopFolder { run: RunFolder::finished(dir.clone()) };
        let (test_unit, validation_unit) =
            (layout.evaluation(MechanismKind::Door, 10, 1_000_000), layout.evaluation(MechanismKind::Door, 10, 900_000));
        assert_ne!(test_unit, validation_unit, "each seed set has its own units");
        exp.m = 6;
        match open(&exp) {
            Err(ExperimentError::StaleFolder { key, .. }) => assert_eq!(key, "continual.m"),
            other => panic!("another recipe must be refused, got {other:?}"),
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// A bad file is refused with the reason, never half-run: zero sizes, stream seeds that
    /// overlap the evaluation seeds, a data strategy (the loop collects with its own agent), a
    /// misspelt key.
    #[test]
    fn bad_continual_files_are_refused() {
        let dir = std::env::temp_dir().join(format!("articulate-continual-bad-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let base = "name = \"t\"\ndomains = [\"door\"]\nmechanisms = 5\nm = 5\nn = 2\n";
        for (text, why) in [
            (format!("{base}retrain_every = 0\n"), "positive"),
            (format!("{base}retrain_every = 2\nseed_start = 999999\n"), "overlap"),
            (format!("{base}retrain_every = 2\n[door]\nstrategies = [\"random\"]\n"), "strategies"),
            (format!("{base}retrain_every = 2\nrandom_per_mechansim = 3\n"), "random_per_mechansim"),
        ] {
            let path = dir.join("bad.toml");
            std::fs::write(&path, text).unwrap();
            let e = ContinualConfig::load(&path).unwrap_err().to_string();
            assert!(e.contains(why), "{e}");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
