//! Agents on one step API (spec §8.5, §10.4): Random, GP-UCB, CPP (network prior + GP-UCB),
//! NN-only and CPP-T. The explorer and the batch evaluation drive the same [`Session`].
//! When to test and when to stop is [`crate::episode`]'s job.

use crate::action::{Action, PolicyType};
use crate::config::Config;
use crate::gp::{
    Acquisition, CandidateSet, Decision, Gp, GpError, Kernel, PriorMean, ScaledPrior, SearchOptions, ZeroPrior, decide, fit_prior_weight,
};
use crate::mechanism::{Mechanism, rng_for, streams};
use crate::sim::{self, InteractionResult, SimError};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, clap::ValueEnum)]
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
}

impl AgentKind {
    pub fn name(self) -> &'static str {
        match self {
            AgentKind::Random => "random",
            AgentKind::GpUcb => "gp-ucb",
            AgentKind::Cpp => "cpp",
            AgentKind::NnOnly => "nn-only",
            AgentKind::CppT => "cpp-t",
        }
    }

    pub fn uses_prior(self) -> bool {
        matches!(self, AgentKind::Cpp | AgentKind::NnOnly | AgentKind::CppT)
    }
}

impl std::str::FromStr for AgentKind {
    type Err = String;

    /// The kebab-case name the CLI and results files use.
    fn from_str(s: &str) -> Result<Self, String> {
        <AgentKind as clap::ValueEnum>::value_variants()
            .iter()
            .copied()
            .find(|a| a.name() == s)
            .ok_or_else(|| format!("`{s}` is not an agent: random, gp-ucb, cpp, nn-only or cpp-t"))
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

/// One agent on one mechanism.
pub struct Session {
    pub kind: AgentKind,
    pub mechanism: Mechanism,
    config: Config,
    policy: PolicyType,
    /// The prior as given, and the one the GP uses (the given one times `belief.weight`).
    base_prior: Arc<dyn PriorMean>,
    prior: Arc<dyn PriorMean>,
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
        let mut cand_rng = rng_for(mechanism.seed, streams::CANDIDATES);
        let candidates = CandidateSet::draw(policy, candidates, &mut cand_rng, &config.actions, prior.as_ref());
        Ok(Session {
            kind,
            mechanism,
            policy,
            belief: Belief::new(policy, config),
            candidates,
            rng: rng_for(mechanism.seed, streams::AGENT),
            steps: vec![],
            tests: vec![],
            opts: SearchOptions::from_config(config),
            config: config.clone(),
            base_prior: prior.clone(),
            prior,
            candidate_count,
        })
    }

    /// The same agent on the same mechanism from the start (same prior, candidates, streams).
    pub fn restarted(&self) -> Result<Session, AgentError> {
        Session::new(self.kind, self.mechanism, &self.config, Some(self.base_prior.clone()), self.candidate_count)
    }

    pub fn gp(&self) -> &Gp {
        &self.belief.gp
    }

    /// The weight the GP gives the prior: 1 unless `gp.prior_weight_sd` fits it.
    pub fn prior_weight(&self) -> f64 {
        self.belief.weight
    }

    pub fn prior(&self) -> &dyn PriorMean {
        self.prior.as_ref()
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
        let d = decide(&self.belief.gp, self.prior.as_ref(), &mut self.candidates, Acquisition::ucb(&self.config), &self.opts);
        (Action::clamped(self.policy, d.x.clone(), &self.config.actions), Some(d))
    }

    /// The best estimate: β = 0 on prior + GP mean; for Random, the best action seen so far.
    pub fn best_estimate(&mut self) -> (Action, Option<Decision>) {
        if self.kind == AgentKind::Random {
            let best = self.steps.iter().max_by(|a, b| a.result.net_motion.total_cmp(&b.result.net_motion));
            return match best {
                Some(s) => (s.result.action.clone(), None),
                None => (Action::random(self.policy, &mut self.rng.clone(), &self.config.actions), None),
            };
        }
        let d = decide(&self.belief.gp, self.prior.as_ref(), &mut self.candidates, Acquisition::best_estimate(&self.config), &self.opts);
        (Action::clamped(self.policy, d.x.clone(), &self.config.actions), Some(d))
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
        let mut belief = Belief::new(self.policy, &self.config);
        if !self.learns() {
            return Ok(belief.gp);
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
        Ok(belief.gp)
    }

    /// One GP update; when the prior's weight moved, the candidates and the GP's prior follow.
    fn absorb(&mut self, result: &InteractionResult) -> Result<(), AgentError> {
        if self.belief.absorb(self.base_prior.as_ref(), result, self.policy, &self.config)? {
            let weight = self.belief.weight;
            self.candidates.set_prior_weight(weight);
            self.prior = Arc::new(ScaledPrior { inner: self.base_prior.clone(), weight });
        }
        Ok(())
    }

    fn learns(&self) -> bool {
        self.kind != AgentKind::Random
    }
}

/// The GP over residuals y − w·prior(x), and what refitting the prior's weight w needs.
#[derive(Clone)]
struct Belief {
    gp: Gp,
    /// (y, prior(x)) at each of the GP's points, in order (kept when the weight is fitted).
    observed: Vec<(f64, f64)>,
    weight: f64,
}

impl Belief {
    fn new(policy: PolicyType, config: &Config) -> Self {
        Belief { gp: Gp::new(Kernel::for_policy(policy, &config.gp)), observed: vec![], weight: 1.0 }
    }

    /// One GP update: the residual of a matched action, then the noise fit and the prior's
    /// weight if asked. Returns whether the weight changed.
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
        let p = base.mean(x);
        let sd = config.gp.prior_weight_sd;
        // The reference's residual, untouched (bit for bit) when the weight is not fitted.
        self.gp.add(x, if sd > 0.0 { y - self.weight * p } else { y - p })?;
        if config.gp.fit_noise {
            self.gp.fit_noise(config.gp.noise_bounds)?;
        }
        if sd <= 0.0 {
            return Ok(false);
        }
        self.observed.push((y, p));
        let (ys, ps): (Vec<f64>, Vec<f64>) = self.observed.iter().copied().unzip();
        let weight = fit_prior_weight(&self.gp, &ys, &ps, sd);
        if weight == self.weight {
            return Ok(false);
        }
        self.weight = weight;
        self.gp.set_residuals(self.observed.iter().map(|(y, p)| y - weight * p).collect())?;
        Ok(true)
    }
}
