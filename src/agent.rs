//! Agents on one step API (spec §8.5, §10.4): Random, GP-UCB, CPP (network prior + GP-UCB),
//! NN-only and CPP-T; the fitted-kernel GP-UCB and CPP (`gp::hyper`); πBO, the network as a
//! weight on EI instead of the GP's mean. The explorer and the batch evaluation drive the same
//! [`Session`].
//! When to test and when to stop is [`crate::episode`]'s job.

use crate::action::{Action, PolicyType};
use crate::config::Config;
use crate::gp::hyper::{self, FitData, MeanModel};
use crate::gp::{
    Acquisition, CandidateSet, Decision, Gp, GpError, Kernel, PriorMean, ScaledPrior, SearchOptions, ZeroPrior, decide_guided,
    fit_prior_weight,
};
use crate::mechanism::{Mechanism, rng_for, streams};
use crate::sim::{self, InteractionResult, SimError};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum AgentKind {
    /// Uniformly random matched actions.
    Random,
    /// GP-UCB with a zero prior.
    GpUcb,
    /// The network as the GP's prior mean, then GP-UCB.
    Cpp,
    /// The network's argmax only (no exploration).
    NnOnly,
    /// T GP-UCB steps with the network prior, then the best estimate.
    CppT,
    /// GP-UCB whose kernel and constant mean are fitted to the mechanism's data after each
    /// observation (type-II maximum likelihood with BoTorch's priors, `gp.fit`).
    GpUcbFitted,
    /// CPP whose residual GP's kernel is fitted the same way (the network stays the mean).
    CppFitted,
    /// πBO: EI on `gp-ucb-fitted`'s GP (no prior in its mean) times π(x)^(β/n), π the softmax
    /// of the network's predicted reward (`gp.pibo`).
    Pibo,
    /// πBO on the reference's fixed kernel (GP-UCB's GP).
    PiboFixed,
    /// The pre-trained GP (Wang, Kim and Kaelbling 2018): GP-UCB whose prior mean is the
    /// no-image network (`train --no-image`) and whose kernel was fitted across the same L
    /// training mechanisms (`pretrain-kernel`, carried in that prior's file).
    PretrainedGp,
}

impl AgentKind {
    pub fn name(self) -> &'static str {
        match self {
            AgentKind::Random => "random",
            AgentKind::GpUcb => "gp-ucb",
            AgentKind::Cpp => "cpp",
            AgentKind::NnOnly => "nn-only",
            AgentKind::CppT => "cpp-t",
            AgentKind::GpUcbFitted => "gp-ucb-fitted",
            AgentKind::CppFitted => "cpp-fitted",
            AgentKind::Pibo => "pibo",
            AgentKind::PiboFixed => "pibo-fixed",
            AgentKind::PretrainedGp => "pretrained-gp",
        }
    }

    /// Whether the agent needs a network prior (in the GP's mean, or as πBO's guide).
    pub fn uses_prior(self) -> bool {
        matches!(self, AgentKind::Cpp | AgentKind::NnOnly | AgentKind::CppT | AgentKind::CppFitted | AgentKind::PretrainedGp)
            || self.guided()
    }

    /// Whether the network is the GP's prior mean (CPP and its variants).
    pub fn prior_in_mean(self) -> bool {
        self.uses_prior() && !self.guided()
    }

    /// Whether the network guides the acquisition (πBO) instead of being the GP's mean.
    pub fn guided(self) -> bool {
        matches!(self, AgentKind::Pibo | AgentKind::PiboFixed)
    }

    /// Whether the GP's kernel is fitted to the mechanism's data (else the reference's, fixed).
    pub fn fits_kernel(self) -> bool {
        matches!(self, AgentKind::GpUcbFitted | AgentKind::CppFitted | AgentKind::Pibo)
    }

    pub fn all() -> &'static [AgentKind] {
        <AgentKind as clap::ValueEnum>::value_variants()
    }
}

impl std::str::FromStr for AgentKind {
    type Err = String;

    /// The kebab-case name the CLI and results files use.
    fn from_str(s: &str) -> Result<Self, String> {
        AgentKind::all().iter().copied().find(|a| a.name() == s).ok_or_else(|| {
            let names: Vec<&str> = AgentKind::all().iter().map(|a| a.name()).collect();
            format!("`{s}` is not an agent: one of {}", names.join(", "))
        })
    }
}

#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    #[error(transparent)]
    Sim(#[from] SimError),
    #[error(transparent)]
    Gp(#[from] GpError),
    #[error("the {0} agent needs a prior network (--prior FILE)")]
    NeedsPrior(&'static str),
    #[error(
        "the pretrained-gp agent needs a prior file that carries a pre-trained kernel of the domain's dimension: \
         `articulate train --no-image`, then `articulate pretrain-kernel --prior THAT --out FILE.safetensors`"
    )]
    NoPretrainedKernel,
    #[error("an interaction result arrived while the episode had no move pending")]
    NoPendingMove,
    #[error("the episode is waiting for its own move's result")]
    MovePending,
}

/// One executed exploration action and what the agent believed when it chose it.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StepRecord {
    pub result: InteractionResult,
    /// UCB decision behind the action (None for random actions).
    pub prior: Option<f64>,
    pub mean: Option<f64>,
    pub std: Option<f64>,
    /// Chosen by the user in the explorer, not by the agent.
    #[serde(default)]
    pub by_user: bool,
}

/// A best-estimate test execution (not counted as an interaction; GP data only with
/// `protocol.tests_become_data`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TestRecord {
    /// Exploration actions executed before this test.
    pub after: usize,
    pub result: InteractionResult,
}

/// An agent's belief at one point of its session ([`Session::view_after`]).
pub struct BeliefView {
    pub gp: Gp,
    /// The GP's prior mean (the full posterior mean is prior + the GP's residual mean).
    pub prior: Arc<dyn PriorMean>,
    /// The acquisition its next decision maximises (UCB, or πBO's with [`Session::guide`]).
    pub acquisition: Acquisition,
}

impl BeliefView {
    /// What `kind` believes before its session (no data), `network` the prior it was given.
    pub fn at_start(kind: AgentKind, policy: PolicyType, config: &Config, network: Arc<dyn PriorMean>) -> Result<Self, AgentError> {
        let config = &agent_config(kind, policy, config, network.as_ref())?;
        let belief = Belief::new(kind, policy, config);
        let prior = if kind.prior_in_mean() { network } else { Arc::new(ZeroPrior) };
        Ok(BeliefView { acquisition: belief.acquisition(kind, config), gp: belief.gp, prior })
    }
}

/// The config `kind` runs under: for the pre-trained GP, the kernel its prior file carries in
/// place of the reference's (an error if it carries none); for every other agent, `config`.
fn agent_config(kind: AgentKind, policy: PolicyType, config: &Config, prior: &dyn PriorMean) -> Result<Config, AgentError> {
    if kind != AgentKind::PretrainedGp {
        return Ok(config.clone());
    }
    let gp = prior.pretrained_kernel().and_then(|k| k.apply(policy, &config.gp)).ok_or(AgentError::NoPretrainedKernel)?;
    Ok(Config { gp, ..config.clone() })
}

/// One agent on one mechanism.
pub struct Session {
    pub kind: AgentKind,
    pub mechanism: Mechanism,
    config: Config,
    policy: PolicyType,
    /// The prior as given, and the one the GP uses (the given one times `belief.weight`).
    base_prior: Arc<dyn PriorMean>,
    prior: Arc<dyn PriorMean>,
    /// πBO's guide: the network, outside the GP (whose `base_prior` is then zero).
    guide: Option<Arc<dyn PriorMean>>,
    belief: Belief,
    candidates: CandidateSet,
    rng: ChaCha8Rng,
    pub steps: Vec<StepRecord>,
    pub tests: Vec<TestRecord>,
    opts: SearchOptions,
    /// Coarse candidates drawn (kept for [`Session::restarted`]).
    candidate_count: usize,
}

impl Session {
    /// `candidates`: coarse candidates drawn once for this mechanism (500 for data collection,
    /// 1000 for evaluation).
    pub fn new(
        kind: AgentKind,
        mechanism: Mechanism,
        config: &Config,
        prior: Option<Arc<dyn PriorMean>>,
        candidates: usize,
    ) -> Result<Self, AgentError> {
        let candidate_count = candidates;
        let prior: Arc<dyn PriorMean> = match (kind.uses_prior(), prior) {
            (true, Some(p)) => p,
            (true, None) => return Err(AgentError::NeedsPrior(kind.name())),
            (false, _) => Arc::new(ZeroPrior),
        };
        let policy = PolicyType::matched(mechanism.kind());
        let config = &agent_config(kind, policy, config, prior.as_ref())?;
        let (prior, guide) = if kind.guided() { (Arc::new(ZeroPrior) as Arc<dyn PriorMean>, Some(prior)) } else { (prior, None) };
        let mut cand_rng = rng_for(mechanism.seed, streams::CANDIDATES);
        let mut candidates = CandidateSet::draw(policy, candidates, &mut cand_rng, &config.actions, prior.as_ref());
        if let Some(g) = &guide {
            candidates.set_guide(g.as_ref());
        }
        Ok(Session {
            kind,
            mechanism,
            policy,
            belief: Belief::new(kind, policy, config),
            candidates,
            rng: rng_for(mechanism.seed, streams::AGENT),
            steps: vec![],
            tests: vec![],
            opts: SearchOptions::from_config(config),
            config: config.clone(),
            base_prior: prior.clone(),
            prior,
            guide,
            candidate_count,
        })
    }

    /// The same agent on the same mechanism from the start (same prior, candidates, streams).
    pub fn restarted(&self) -> Result<Session, AgentError> {
        let given = self.guide.clone().unwrap_or_else(|| self.base_prior.clone());
        Session::new(self.kind, self.mechanism, &self.config, Some(given), self.candidate_count)
    }

    pub fn gp(&self) -> &Gp {
        &self.belief.gp
    }

    /// The weight the GP gives the prior: 1 unless `gp.prior_weight_sd` fits it.
    pub fn prior_weight(&self) -> f64 {
        self.belief.weight
    }

    /// The GP's prior mean (zero for the agents without a network in it).
    pub fn prior(&self) -> &dyn PriorMean {
        self.prior.as_ref()
    }

    /// πBO's guide (the network), for the guided agents.
    pub fn guide(&self) -> Option<&dyn PriorMean> {
        self.guide.as_deref()
    }

    pub fn policy(&self) -> PolicyType {
        self.policy
    }

    pub fn config(&self) -> &Config {
        &self.config
    }

    /// The next exploration action and the decision behind it.
    pub fn propose(&mut self) -> (Action, Option<Decision>) {
        let random_first = self.kind == AgentKind::GpUcb && self.config.protocol.mismatched_first_action && self.steps.len() < 2;
        if self.kind == AgentKind::Random || random_first {
            // The reference's HEAD GP-UCB starts with one random Prismatic, then one random
            // Revolute action: one of them is the wrong type for the mechanism.
            let policy = match (random_first, self.steps.len()) {
                (true, 0) => PolicyType::Prismatic,
                (true, _) => PolicyType::Revolute,
                (false, _) => self.policy,
            };
            return (Action::random(policy, &mut self.rng, &self.config.actions), None);
        }
        self.decide(self.belief.acquisition(self.kind, &self.config))
    }

    fn decide(&mut self, acq: Acquisition) -> (Action, Option<Decision>) {
        let guide = self.guide.as_deref().unwrap_or(&ZeroPrior);
        let d = decide_guided(&self.belief.gp, self.prior.as_ref(), guide, &mut self.candidates, acq, &self.opts);
        (Action::clamped(self.policy, d.x.clone(), &self.config.actions), Some(d))
    }

    /// The best estimate: β = 0 on prior + GP mean; for Random, the best action seen so far;
    /// for πBO before any data (a flat posterior), π's mode: the only belief there is.
    pub fn best_estimate(&mut self) -> (Action, Option<Decision>) {
        if self.kind == AgentKind::Random {
            let best = self.steps.iter().max_by(|a, b| a.result.net_motion.total_cmp(&b.result.net_motion));
            return match best {
                Some(s) => (s.result.action.clone(), None),
                None => (Action::random(self.policy, &mut self.rng.clone(), &self.config.actions), None),
            };
        }
        let acq = if self.kind.guided() && self.belief.gp.is_empty() {
            self.belief.acquisition(self.kind, &self.config)
        } else {
            Acquisition::best_estimate(&self.config)
        };
        self.decide(acq)
    }

    /// Records an executed exploration action and updates the GP on y − prior(x).
    pub fn observe(&mut self, result: InteractionResult, decision: Option<&Decision>) -> Result<(), AgentError> {
        if self.learns() {
            self.absorb(&result)?;
        }
        self.steps.push(StepRecord {
            prior: decision.map(|d| d.prior),
            mean: decision.map(|d| d.mean),
            std: decision.map(|d| d.std),
            by_user: false,
            result,
        });
        Ok(())
    }

    /// Proposes, executes and observes one exploration action (data collection, CPP-T).
    pub fn explore_step(&mut self) -> Result<&StepRecord, AgentError> {
        let (action, decision) = self.propose();
        let result = sim::execute(&self.mechanism, &action, &self.config)?;
        self.observe(result, decision.as_ref())?;
        Ok(self.steps.last().expect("just pushed"))
    }

    /// Records an executed best-estimate test: GP data only with `protocol.tests_become_data`.
    pub fn record_test(&mut self, result: InteractionResult) -> Result<&TestRecord, AgentError> {
        if self.tests_learn() {
            self.absorb(&result)?;
        }
        self.tests.push(TestRecord { after: self.steps.len(), result });
        Ok(self.tests.last().expect("just pushed"))
    }

    /// Whether tests become GP data (`protocol.tests_become_data`, for agents that learn).
    pub fn tests_learn(&self) -> bool {
        self.learns() && self.config.protocol.tests_become_data
    }

    /// The GP as it was after the first `k` exploration actions, rebuilt by the same updates
    /// (noise fits included) that built the live one: equal to it at k = steps.
    pub fn gp_after(&self, k: usize) -> Result<Gp, AgentError> {
        Ok(self.belief_after(k)?.gp)
    }

    /// What the agent believed after the first `k` exploration actions, for the explorer's
    /// maps: its GP, the GP's prior mean then (weighted and offset for the fitted agents, zero
    /// for πBO) and the acquisition it would have maximised next.
    pub fn view_after(&self, k: usize) -> Result<BeliefView, AgentError> {
        let belief = self.belief_after(k)?;
        let prior = if (belief.weight, belief.offset()) == (1.0, 0.0) { self.base_prior.clone() } else { self.gp_prior(&belief) };
        let acquisition = belief.acquisition(self.kind, &self.config);
        Ok(BeliefView { gp: belief.gp, prior, acquisition })
    }

    /// [`Session::view_after`] at the session's end, from the live belief (no rebuild).
    pub fn view(&self) -> BeliefView {
        let acquisition = self.belief.acquisition(self.kind, &self.config);
        BeliefView { gp: self.belief.gp.clone(), prior: self.prior.clone(), acquisition }
    }

    /// The GP's prior mean under `belief`: the given prior times its weight, plus its offset.
    fn gp_prior(&self, belief: &Belief) -> Arc<dyn PriorMean> {
        Arc::new(ScaledPrior { inner: self.base_prior.clone(), weight: belief.weight, offset: belief.offset() })
    }

    fn belief_after(&self, k: usize) -> Result<Belief, AgentError> {
        let mut belief = Belief::new(self.kind, self.policy, &self.config);
        if !self.learns() {
            return Ok(belief);
        }
        let base = self.base_prior.as_ref();
        // In the order they happened: the tests after i steps come before step i + 1.
        let tests_after = |i: usize| self.tests.iter().filter(move |t| self.tests_learn() && t.after == i);
        for i in 0..=k.min(self.steps.len()) {
            for t in tests_after(i) {
                belief.absorb(base, &t.result, self.policy, &self.config)?;
            }
            if let Some(s) = self.steps.get(i).filter(|_| i < k) {
                belief.absorb(base, &s.result, self.policy, &self.config)?;
            }
        }
        Ok(belief)
    }

    /// The fitted agents' kernel fit, when one has happened.
    pub fn kernel_fit(&self) -> Option<&hyper::Fitted> {
        self.belief.fit.as_ref().and_then(|f| f.last.as_ref())
    }

    /// One GP update; when the prior's weight or offset moved, the candidates and the GP's
    /// prior follow.
    fn absorb(&mut self, result: &InteractionResult) -> Result<(), AgentError> {
        if self.belief.absorb(self.base_prior.as_ref(), result, self.policy, &self.config)? {
            self.candidates.set_prior_affine(self.belief.weight, self.belief.offset());
            self.prior = self.gp_prior(&self.belief);
        }
        Ok(())
    }

    fn learns(&self) -> bool {
        self.kind != AgentKind::Random
    }
}

/// The GP over residuals y − w·prior(x) − c, and what refitting the prior's weight w and
/// (for the fitted agents) the kernel and constant c needs.
#[derive(Clone)]
struct Belief {
    gp: Gp,
    /// (y, prior(x)) at each of the GP's points, in order (kept when anything is fitted).
    observed: Vec<(f64, f64)>,
    weight: f64,
    fit: Option<KernelFit>,
    /// The largest motion observed (πBO's EI incumbent).
    best: f64,
}

/// The state of a fitted agent's kernel fit.
#[derive(Clone)]
struct KernelFit {
    mean: MeanModel,
    reference: Kernel,
    ranges: Vec<f64>,
    /// The last optimum (its `u` warm-starts the next fit); `None` before `gp.fit.min_points`.
    last: Option<hyper::Fitted>,
}

impl Belief {
    fn new(kind: AgentKind, policy: PolicyType, config: &Config) -> Self {
        let reference = Kernel::for_policy(policy, &config.gp);
        let fit = kind.fits_kernel().then(|| KernelFit {
            mean: match (kind.prior_in_mean(), config.gp.fit.prior_weight_sd > 0.0) {
                (true, true) => MeanModel::PriorAffine,
                (true, false) => MeanModel::Zero,
                (false, _) => MeanModel::Constant,
            },
            reference: reference.clone(),
            ranges: policy.bounds(&config.actions).iter().map(|b| b[1] - b[0]).collect(),
            last: None,
        });
        Belief { gp: Gp::new(reference), observed: vec![], weight: 1.0, fit, best: f64::NEG_INFINITY }
    }

    /// The acquisition `kind` maximises on this belief: UCB, or πBO's with EI against the best
    /// motion observed (0 before any) and π^(β/n).
    fn acquisition(&self, kind: AgentKind, config: &Config) -> Acquisition {
        if !kind.guided() {
            return Acquisition::ucb(config);
        }
        let n = self.gp.len();
        Acquisition::pibo(config, n, if n == 0 { 0.0 } else { self.best })
    }

    /// The fitted constant mean (0 for the reference's agents and before the first fit).
    fn offset(&self) -> f64 {
        self.fit.as_ref().and_then(|f| f.last.as_ref()).map_or(0.0, |l| l.mean)
    }

    /// One GP update: the residual of a matched action, then the noise fit, the kernel fit and
    /// the prior's weight if asked. Returns whether the prior's weight or offset changed.
    fn absorb(
        &mut self,
        base: &dyn PriorMean,
        result: &InteractionResult,
        policy: PolicyType,
        config: &Config,
    ) -> Result<bool, AgentError> {
        if result.action.policy != policy {
            return Ok(false);
        }
        let (x, y) = (&result.action.params, result.net_motion);
        self.best = self.best.max(y);
        let p = base.mean(x);
        tracing::debug!(n = self.gp.len(), ?x, y, p, "observation");
        let fitted = self.fit.is_some();
        // The fitted agents fit the prior's weight with their kernel (`gp.fit.prior_weight_sd`).
        let sd = if fitted { 0.0 } else { config.gp.prior_weight_sd };
        // The reference's residual, untouched (bit for bit) when nothing is fitted.
        let residual = if sd > 0.0 || fitted { y - self.weight * p - self.offset() } else { y - p };
        self.gp.add(x, residual)?;
        if config.gp.fit_noise && !fitted {
            self.gp.fit_noise(config.gp.noise_bounds)?;
        }
        if sd <= 0.0 && !fitted {
            return Ok(false);
        }
        self.observed.push((y, p));
        let before = (self.weight, self.offset());
        if fitted {
            self.fit_kernel(config)?;
        }
        if sd > 0.0 {
            let (ys, ps): (Vec<f64>, Vec<f64>) = self.observed.iter().copied().unzip();
            self.weight = fit_prior_weight(&self.gp, &ys, &ps, sd);
        }
        if (self.weight, self.offset()) == before {
            return Ok(false);
        }
        self.set_residuals()?;
        Ok(true)
    }

    fn set_residuals(&mut self) -> Result<(), GpError> {
        let (w, c) = (self.weight, self.offset());
        self.gp.set_residuals(self.observed.iter().map(|(y, p)| y - w * p - c).collect())
    }

    /// Refits the kernel to the targets y − w·p (warm-started; every start while n ≤
    /// `gp.fit.restarts_until` and at every `gp.fit.restart_every`-th point; past
    /// `restarts_until` only at every `gp.fit.refit_every`-th point). A fit that fails falls
    /// back to the reference's kernel, with a warning.
    fn fit_kernel(&mut self, config: &Config) -> Result<(), GpError> {
        let cfg = &config.gp.fit;
        let fit = self.fit.as_mut().expect("fitted agents only");
        let n = self.observed.len();
        let skip = n > cfg.restarts_until && !n.is_multiple_of(cfg.refit_every) && fit.last.is_some();
        if n < cfg.min_points || skip {
            return Ok(());
        }
        // The rewards themselves where the prior's weight is fitted with the kernel, else the
        // residuals of the prior at weight 1 (0 for the agents without one).
        let affine = fit.mean == MeanModel::PriorAffine;
        let targets: Vec<f64> = self.observed.iter().map(|(y, p)| if affine { *y } else { y - p }).collect();
        let prior: Vec<f64> = if affine { self.observed.iter().map(|o| o.1).collect() } else { vec![] };
        let data = FitData {
            x: self.gp.inputs(),
            targets: &targets,
            ranges: &fit.ranges,
            seam: fit.reference.seam,
            mean: fit.mean,
            prior: &prior,
        };
        let restart = fit.last.is_none() || n <= cfg.restarts_until || n.is_multiple_of(cfg.restart_every);
        let warm = fit.last.as_ref().map(|l| l.u.as_slice());
        let new = match hyper::fit(&data, cfg, &fit.reference, warm, restart) {
            Ok(new) => new,
            Err(e) => {
                // The rule: a failed fit falls back to the reference's kernel (and a zero
                // constant); the next fit starts afresh from every start.
                tracing::warn!("kernel fit on {n} points failed ({e}); back to the reference's kernel");
                fit.last = None;
                self.weight = 1.0;
                if self.gp.kernel() != &fit.reference {
                    self.gp.set_kernel(fit.reference.clone(), self.observed.iter().map(|(y, p)| y - p).collect())?;
                }
                return Ok(());
            }
        };
        if fit.last.as_ref().is_some_and(|l| l.kernel == new.kernel) {
            // Same kernel (the warm start was already optimal): only the mean may move.
            self.weight = new.weight;
            fit.last = Some(new);
            return Ok(());
        }
        let residuals = self.observed.iter().map(|(y, p)| y - new.weight * p - new.mean).collect();
        match self.gp.set_kernel(new.kernel.clone(), residuals) {
            Ok(()) => {
                self.weight = new.weight;
                let k = &new.kernel;
                tracing::debug!(n, weight = new.weight, mean = new.mean, signal = k.signal_variance, noise = k.noise_variance, length_scales = ?k.length_scales, "kernel fit");
                fit.last = Some(new);
            }
            Err(e) => tracing::warn!("the fitted kernel on {n} points does not factor ({e}); the previous kernel stays"),
        }
        Ok(())
    }
}
