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
use super::run_folder::{EvaluationSet, Shard, write_resolved};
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

/// Every file name of a continual run's output folder.
#[derive(Debug, Clone)]
pub struct Layout {
    pub out: PathBuf,
}

impl Layout {
    pub fn stream(&self, domain: MechanismKind) -> PathBuf {
        self.out.join("stream").join(format!("{domain}.jsonl"))
    }
    pub fn checkpoint(&self, domain: MechanismKind, mechanisms: usize) -> PathBuf {
        self.out.join("models").join(format!("{domain}-after{mechanisms}.safetensors"))
    }
    /// Keyed by the evaluation seeds too: one run's stream and priors can be judged on validation
    /// seeds, then on test seeds, without mixing the two.
    pub fn evaluation(&self, domain: MechanismKind, mechanisms: usize, eval_seed_start: u64) -> PathBuf {
        self.out.join("units").join(format!("{domain}-after{mechanisms}-eval{eval_seed_start}.json"))
    }
    pub fn baseline(&self, domain: MechanismKind, eval_seed_start: u64) -> PathBuf {
        self.out.join("units").join(format!("{domain}-baseline-gp-ucb-eval{eval_seed_start}.json"))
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
    pub layout: Layout,
    renderer: Option<ContextRenderer>,
    pub stream: Vec<StreamMechanism>,
    eval_images: Option<Vec<RgbImage>>,
}

impl Loop {
    /// The loop of `domain`, with the stream mechanisms already on disk loaded.
    pub fn open(exp: &ContinualConfig, domain: MechanismKind) -> Result<Self, ExperimentError> {
        let layout = Layout { out: exp.out_dir() };
        let config = exp.config_for(domain)?;
        let path = layout.stream(domain);
        let stream = read_stream(&path, exp.mechanisms)?;
        let clean: String = stream.iter().map(|r| serde_json::to_string(r).map(|l| l + "\n")).collect::<Result<_, _>>()?;
        if std::fs::read_to_string(&path).is_ok_and(|text| text != clean) {
            // A torn or stray line (a kill mid-write): the file is rewritten to what was read.
            write_atomic(&path, &clean)?;
        }
        Ok(Loop { exp: exp.clone(), domain, config, layout, renderer: None, stream, eval_images: None })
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
        if self.renderer.is_none() {
            self.renderer = Some(ContextRenderer::new(&self.config)?);
        }
        Ok(self.renderer.as_mut().expect("just set"))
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
        super::read_json(&self.evaluation_path(mechanisms))
    }

    /// GP-UCB on this run's evaluation seeds, if it was written.
    pub fn baseline_on_disk(&self) -> Option<Vec<EvalOutcome>> {
        super::read_json(&self.layout.baseline(self.domain, self.exp.eval_seed_start))
    }

    /// GP-UCB on the evaluation mechanisms: the curve's "no prior" line.
    pub fn baseline(&self) -> Result<Vec<EvalOutcome>, ExperimentError> {
        if let Some(o) = self.baseline_on_disk() {
            return Ok(o);
        }
        let path = self.layout.baseline(self.domain, self.exp.eval_seed_start);
        let spec = super::EvaluateSpec {
            domain: self.domain,
            agent: AgentKind::GpUcb,
            seed_start: self.exp.eval_seed_start,
            count: self.exp.n,
            t: None,
            prior: None,
        };
        let o = super::evaluate(&spec, &self.config, None, &|_| {})?;
        write_atomic(&path, &serde_json::to_string(&o)?)?;
        Ok(o)
    }

    fn eval_images(&mut self) -> Result<Vec<RgbImage>, ExperimentError> {
        if self.eval_images.is_none() {
            let set = EvaluationSet { domain: self.domain, seed_start: self.exp.eval_seed_start, count: self.exp.n };
            let config = self.config.clone();
            self.eval_images = Some(set.images(self.renderer()?, &config)?);
        }
        Ok(self.eval_images.clone().expect("just set"))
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

/// One retrain, ready to run on any thread.
pub struct RetrainJob {
    ds: Dataset,
    config: Config,
    /// The previous retrain's checkpoint (None: the first retrain starts from scratch).
    init: Option<PathBuf>,
    path: PathBuf,
    tag: String,
    started: std::time::Instant,
}

impl RetrainJob {
    /// Trains and writes the checkpoint; returns the seconds since the job was prepared.
    pub fn run(self, on_epoch: &mut dyn FnMut(&EpochLog)) -> Result<f64, ExperimentError> {
        let device = crate::prior::train::tch_device(self.config.training.device)?;
        let init = self.init.as_ref().map(|p| load_checkpoint(p, Some(self.ds.domain), &self.config, device)).transpose()?;
        // The file's name, not its path: a run folder moved elsewhere keeps its checkpoints' bytes.
        let from = self.init.as_ref().map(|p| p.file_name().unwrap_or(p.as_os_str()).to_string_lossy().into_owned());
        super::train_to_checkpoint_from(&self.ds, &self.config, init.as_ref().map(|(n, _)| n), from, &self.path, &self.tag, on_epoch)?;
        Ok(self.started.elapsed().as_secs_f64())
    }
}

/// One evaluation, ready to run on any thread: the evaluation mechanisms' priors, encoded.
pub struct EvaluationJob {
    priors: Vec<Arc<dyn PriorMean>>,
    config: Config,
    domain: MechanismKind,
    seed_start: u64,
    n: usize,
    mechanisms: usize,
    interactions_spent: usize,
    train_seconds: f64,
    best_validation_mse: Option<f64>,
    path: PathBuf,
    started: std::time::Instant,
}

impl EvaluationJob {
    /// Runs the evaluation and writes its unit.
    pub fn run(self) -> Result<Evaluation, ExperimentError> {
        let c = &self.config;
        let outcomes = super::evaluate_cpp_family(self.domain, self.seed_start, self.n, c.protocol.cpp_t_steps, c, &self.priors)?;
        let e = Evaluation {
            domain: self.domain,
            mechanisms: self.mechanisms,
            interactions_spent: self.interactions_spent,
            outcomes,
            train_seconds: self.train_seconds,
            evaluate_seconds: self.started.elapsed().as_secs_f64(),
            best_validation_mse: self.best_validation_mse,
        };
        write_atomic(&self.path, &serde_json::to_string(&e)?)?;
        Ok(e)
    }
}

/// How the robot treats a stream mechanism: which agent, which plan, which extras.
#[derive(Clone, Copy)]
pub struct Rules<'a> {
    pub exp: &'a ContinualConfig,
    pub domain: MechanismKind,
    pub config: &'a Config,
}

impl Rules<'_> {
    /// Stream mechanism `index`'s episode: `first_agent` before the first retrain (no prior),
    /// `agent` with `prior` after it, on the agent's own plan capped at M.
    pub fn episode(&self, index: usize, prior: Option<Arc<dyn PriorMean>>) -> Result<crate::episode::Episode, ExperimentError> {
        let m = self.exp.mechanism(self.domain, index, self.config);
        let kind = if prior.is_some() { self.exp.agent } else { self.exp.first_agent };
        let session = Session::new(kind, m, self.config, prior, self.config.search.candidates_evaluate)?;
        let plan = Plan::for_agent(kind, self.exp.m, self.config.protocol.cpp_t_steps);
        Ok(crate::episode::Episode::new(session, plan))
    }

    /// A finished episode of stream mechanism `index` with its extras run: k more exploration
    /// actions after a success, r random actions; every executed interaction in order.
    pub fn finish(&self, index: usize, episode: crate::episode::Episode) -> Result<StreamMechanism, ExperimentError> {
        let why = "a stream episode was finished before it stopped";
        let outcome = episode.outcome().cloned().ok_or(ExperimentError::Invalid { path: self.exp.name.clone(), why })?;
        let mut session = episode.into_session();
        let mut results = executed_in_order(&session);
        if outcome.success {
            for _ in 0..self.exp.extra_after_success {
                results.push(session.explore_step()?.result.clone());
            }
        }
        let mut rng = rng_for(session.mechanism.seed, streams::CONTINUAL_RANDOM);
        let policy = PolicyType::matched(self.domain);
        for _ in 0..self.exp.random_per_mechanism {
            let action = Action::random(policy, &mut rng, &self.config.actions);
            results.push(crate::sim::execute(&session.mechanism, &action, self.config).map_err(crate::agent::AgentError::from)?);
        }
        let prior_from = self.exp.prior_from(index);
        Ok(StreamMechanism { index, mechanism: session.mechanism, agent: session.kind, prior_from, outcome, results })
    }
}

/// Tests and exploration actions of a session in the order they were executed.
fn executed_in_order(s: &Session) -> Vec<InteractionResult> {
    let mut out = vec![];
    for i in 0..=s.steps.len() {
        out.extend(s.tests.iter().filter(|t| t.after == i).map(|t| t.result.clone()));
        if let Some(step) = s.steps.get(i) {
            out.push(step.result.clone());
        }
    }
    out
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

/// Runs (or resumes) the loop of every domain of `exp` (this shard's only, with `shard`), then
/// writes the results unless sharded; returns each domain's curve.
pub fn run(
    exp: &ContinualConfig,
    shard: Option<Shard>,
    merge: bool,
    progress: &(dyn Fn(MechanismKind, Progress) + Sync),
) -> Result<Vec<(MechanismKind, Vec<CurvePoint>)>, ExperimentError> {
    let out = exp.out_dir();
    std::fs::create_dir_all(&out)?;
    if !merge {
        write_resolved(&out, serde_json::json!({"continual": exp}))?;
    }
    let mut report = vec![];
    for (k, &domain) in exp.domains.iter().enumerate() {
        if shard.is_some_and(|s| !s.runs(k)) {
            continue;
        }
        let mut lp = Loop::open(exp, domain)?;
        let baseline = match merge {
            true => lp.baseline_on_disk().ok_or_else(|| missing(&lp.layout.baseline(domain, exp.eval_seed_start)))?,
            false => lp.baseline()?,
        };
        let evaluations = if merge { merged(&lp)? } else { lp.run(&|p| progress(domain, p))? };
        report.push(DomainReport { domain, baseline, evaluations, stream: lp.stream.clone() });
    }
    if shard.is_none() {
        write_results(exp, &report, &out)?;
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

struct DomainReport {
    domain: MechanismKind,
    baseline: Vec<EvalOutcome>,
    evaluations: Vec<Evaluation>,
    stream: Vec<StreamMechanism>,
}

/// results.json (per domain: the curve, the GP-UCB line, the stream's summary), curve.csv,
/// stream.csv and the figures.
fn write_results(exp: &ContinualConfig, report: &[DomainReport], out: &Path) -> Result<(), ExperimentError> {
    let cap = exp.config.protocol.max_interactions;
    let mut domains = serde_json::Map::new();
    let mut curve_csv = String::from(
        "domain,mechanisms,interactions_spent,cpp_median,cpp_q25,cpp_q75,nn_only_success_rate,cpp_t_success_rate,stream_median\n",
    );
    let mut stream_csv = String::from("domain,index,seed,agent,prior_from,interactions,success,executed\n");
    for r in report {
        let curve: Vec<CurvePoint> = r.evaluations.iter().map(|e| e.point(&r.stream, exp.retrain_every, cap)).collect();
        for p in &curve {
            curve_csv.push_str(&format!(
                "{},{},{},{},{},{},{},{},{}\n",
                r.domain,
                p.mechanisms,
                p.interactions_spent,
                p.cpp_median,
                p.cpp_q25,
                p.cpp_q75,
                p.nn_only_success_rate,
                p.cpp_t_success_rate,
                p.stream_median
            ));
        }
        for s in &r.stream {
            stream_csv.push_str(&format!(
                "{},{},{},{},{},{},{},{}\n",
                r.domain,
                s.index,
                s.mechanism.seed,
                s.agent.name(),
                s.prior_from,
                s.outcome.interactions,
                s.outcome.success,
                s.results.len()
            ));
        }
        let stream_outcomes: Vec<EvalOutcome> = r.stream.iter().map(|s| s.outcome.clone()).collect();
        domains.insert(
            r.domain.to_string(),
            serde_json::json!({"curve": curve, "gp_ucb": Summary::of(&r.baseline, cap), "stream": Summary::of(&stream_outcomes, cap),
                "interactions_spent": r.stream.iter().map(|s| s.results.len()).sum::<usize>()}),
        );
        figures(exp, r, &curve, out)?;
    }
    let seeds = serde_json::json!({"stream": exp.seed_start, "evaluation": exp.eval_seed_start, "training": "training.seed of the config, every retrain"});
    let results =
        serde_json::json!({"continual": exp, "git_hash": crate::GIT_HASH, "counting": super::COUNTING, "seeds": seeds, "domains": domains});
    write_atomic(&out.join("results.json"), &serde_json::to_string_pretty(&results)?)?;
    write_atomic(&out.join("curve.csv"), &curve_csv)?;
    write_atomic(&out.join("stream.csv"), &stream_csv)?;
    Ok(())
}

/// The learning curve against mechanisms met and against interactions spent.
fn figures(exp: &ContinualConfig, r: &DomainReport, curve: &[CurvePoint], out: &Path) -> Result<(), ExperimentError> {
    use super::plots::Series;
    use plotters::style::RGBColor;
    let cap = exp.config.protocol.max_interactions;
    let gp = Summary::of(&r.baseline, cap);
    std::fs::create_dir_all(out.join("plots"))?;
    for (axis, x_label, x_of) in [
        ("mechanisms", "stream mechanisms met", (|p: &CurvePoint| p.mechanisms as f64) as fn(&CurvePoint) -> f64),
        ("interactions", "interactions spent on the stream", |p: &CurvePoint| p.interactions_spent as f64),
    ] {
        let series = vec![
            Series {
                label: "CPP (closed loop)".into(),
                colour: RGBColor(214, 39, 40),
                points: curve.iter().map(|p| (x_of(p), p.cpp_median, p.cpp_q25, p.cpp_q75)).collect(),
                constant: false,
            },
            Series {
                label: "GP-UCB (no prior)".into(),
                colour: RGBColor(44, 160, 44),
                points: vec![(0.0, gp.median, gp.q25, gp.q75)],
                constant: true,
            },
        ];
        let title = format!("{}s, closed loop: interactions to success on novel mechanisms", r.domain);
        super::plots::bands_x(
            &out.join("plots").join(format!("continual-{}-{axis}.png", r.domain)),
            &title,
            x_label,
            "interactions (median, 25-75 %)",
            (cap + 10) as f64,
            &series,
        )?;
        let rates = vec![
            Series {
                label: "NN-only success".into(),
                colour: RGBColor(148, 103, 189),
                points: curve.iter().map(|p| (x_of(p), p.nn_only_success_rate, p.nn_only_success_rate, p.nn_only_success_rate)).collect(),
                constant: false,
            },
            Series {
                label: format!("CPP-T success (T = {})", exp.config.protocol.cpp_t_steps),
                colour: RGBColor(31, 119, 180),
                points: curve.iter().map(|p| (x_of(p), p.cpp_t_success_rate, p.cpp_t_success_rate, p.cpp_t_success_rate)).collect(),
                constant: false,
            },
        ];
        let title = format!("{}s, closed loop: success rate on novel mechanisms", r.domain);
        super::plots::bands_x(
            &out.join("plots").join(format!("continual-{}-success-{axis}.png", r.domain)),
            &title,
            x_label,
            "success rate",
            1.05,
            &rates,
        )?;
    }
    Ok(())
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
            layout: Layout { out: "x".into() },
            renderer: None,
            stream: vec![],
            eval_images: None,
        };
        assert_eq!((lp.prior_from(0), lp.prior_from(9), lp.prior_from(10), lp.prior_from(24)), (0, 0, 10, 20));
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
