//! Agents on one step API (spec §8.5, §10.4): Random, GP-UCB, CPP (network prior + GP-UCB),
//! NN-only and CPP-T. The explorer and the batch evaluation drive the same [`Session`].
//!
//! Counting convention (one for every method): *interactions-to-success* is the number of
//! executed exploration actions before the best-estimate test first reaches regret < 0.05.
//! The test executions are recorded separately and never become GP data. For Random the
//! best estimate is the best action observed so far, so its count equals the number of random
//! actions up to and including the first successful one (the reference's Random count).

use crate::action::{Action, PolicyType};
use crate::config::Config;
use crate::gp::{Acquisition, CandidateSet, Decision, Gp, GpError, Kernel, PriorMean, SearchOptions, ZeroPrior, decide};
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

#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    #[error(transparent)]
    Sim(#[from] SimError),
    #[error(transparent)]
    Gp(#[from] GpError),
    #[error("the {0} agent needs a prior network (--prior FILE)")]
    NeedsPrior(&'static str),
}

/// One executed exploration action and what the agent believed when it chose it.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StepRecord {
    pub result: InteractionResult,
    /// UCB decision behind the action (None for random actions).
    pub prior: Option<f64>,
    pub mean: Option<f64>,
    pub std: Option<f64>,
}

/// A best-estimate test execution (not GP data, not counted as an interaction).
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
    prior: Arc<dyn PriorMean>,
    gp: Gp,
    candidates: CandidateSet,
    rng: ChaCha8Rng,
    pub steps: Vec<StepRecord>,
    pub tests: Vec<TestRecord>,
    opts: SearchOptions,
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
            gp: Gp::new(Kernel::for_policy(policy, &config.gp)),
            candidates,
            rng: rng_for(mechanism.seed, streams::AGENT),
            steps: vec![],
            tests: vec![],
            opts: SearchOptions::from_config(config),
            config: config.clone(),
            prior,
        })
    }

    pub fn gp(&self) -> &Gp {
        &self.gp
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
        let d = decide(&self.gp, self.prior.as_ref(), &mut self.candidates, Acquisition::ucb(&self.config), &self.opts);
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
        let d = decide(&self.gp, self.prior.as_ref(), &mut self.candidates, Acquisition::best_estimate(&self.config), &self.opts);
        (Action::clamped(self.policy, d.x.clone(), &self.config.actions), Some(d))
    }

    /// Records an executed exploration action and updates the GP on y − prior(x).
    pub fn observe(&mut self, result: InteractionResult, decision: Option<&Decision>) -> Result<(), AgentError> {
        if result.action.policy == self.policy && self.kind != AgentKind::Random {
            let p = self.prior.mean(&result.action.params);
            self.gp.add(&result.action.params, result.net_motion - p)?;
            if self.config.gp.fit_noise {
                self.gp.fit_noise(self.config.gp.noise_bounds)?;
            }
        }
        self.steps.push(StepRecord {
            prior: decision.map(|d| d.prior),
            mean: decision.map(|d| d.mean),
            std: decision.map(|d| d.std),
            result,
        });
        Ok(())
    }

    /// Proposes, executes and observes one exploration action.
    pub fn explore_step(&mut self) -> Result<&StepRecord, AgentError> {
        let (action, decision) = self.propose();
        let result = sim::execute(&self.mechanism, &action, &self.config)?;
        self.observe(result, decision.as_ref())?;
        Ok(self.steps.last().expect("just pushed"))
    }

    /// Executes the best estimate as a test (recorded, not observed).
    pub fn test(&mut self) -> Result<&TestRecord, AgentError> {
        let (action, _) = self.best_estimate();
        let result = if self.kind == AgentKind::Random && self.steps.is_empty() {
            // Nothing tried yet: a test would be a random action that is never counted.
            InteractionResult { action, net_motion: 0.0, regret: 1.0, steps: 0, end: sim::EndReason::Stalled, final_joint_position: 0.0 }
        } else {
            sim::execute(&self.mechanism, &action, &self.config)?
        };
        self.tests.push(TestRecord { after: self.steps.len(), result });
        Ok(self.tests.last().expect("just pushed"))
    }
}

/// Outcome of one evaluated mechanism.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct EvalOutcome {
    pub seed: u64,
    /// Interactions-to-success (the cap when it never succeeded).
    pub interactions: usize,
    pub success: bool,
    /// Regret of the last test.
    pub final_regret: f64,
    pub tests: usize,
    /// Parameters of the last test's action (for diagnosing the prior and the search).
    #[serde(default)]
    pub final_action: Vec<f64>,
}

impl EvalOutcome {
    /// The outcome read off a test after `interactions` exploration actions.
    fn after_test(seed: u64, interactions: usize, regret: f64, final_action: Vec<f64>, tests: usize, success_regret: f64) -> Self {
        EvalOutcome { seed, interactions, success: regret < success_regret, final_regret: regret, tests, final_action }
    }
}

/// CPP, NN-only and CPP-T outcomes from one CPP session. Tests never become GP data and the
/// search is deterministic, so CPP's session after k exploration steps is the state CPP-T
/// reaches with T = k: NN-only is its test at 0, CPP-T its test at T, CPP its first success.
/// The session runs to the later of CPP's stop and T; tests between are skipped once CPP
/// has stopped (they change nothing). Equal to three separate runs (tested).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct CppFamilyOutcome {
    pub cpp: EvalOutcome,
    pub nn_only: EvalOutcome,
    pub cpp_t: EvalOutcome,
}

pub fn evaluate_cpp_family(session: &mut Session, cap: usize, t: usize) -> Result<CppFamilyOutcome, AgentError> {
    let success_regret = session.config.protocol.success_regret;
    let seed = session.mechanism.seed;
    let fixed = |ix: usize, r: f64, a: &[f64]| EvalOutcome::after_test(seed, ix, r, a.to_vec(), 1, success_regret);
    let (mut cpp, mut nn_only, mut cpp_t) = (None, None, None);
    loop {
        let ix = session.steps.len();
        if cpp.is_none() || ix == t {
            let test = &session.test()?.result;
            let (regret, action) = (test.regret, test.action.params.clone());
            if ix == 0 {
                nn_only = Some(fixed(0, regret, &action));
            }
            if ix == t {
                cpp_t = Some(fixed(t, regret, &action));
            }
            if cpp.is_none() && (regret < success_regret || ix >= cap) {
                cpp = Some(EvalOutcome::after_test(seed, ix, regret, action, session.tests.len(), success_regret));
            }
        }
        if let (Some(cpp), Some(nn_only), Some(cpp_t)) = (&cpp, &nn_only, &cpp_t) {
            return Ok(CppFamilyOutcome { cpp: cpp.clone(), nn_only: nn_only.clone(), cpp_t: cpp_t.clone() });
        }
        session.explore_step()?;
    }
}

/// §8.5: test, stop on success or at the cap, else explore once; repeat. For NN-only, T = 0:
/// one test of the prior's argmax. For CPP-T, T exploration steps then one test.
pub fn evaluate_mechanism(session: &mut Session, cap: usize, t: Option<usize>) -> Result<EvalOutcome, AgentError> {
    let success_regret = session.config.protocol.success_regret;
    let fixed = match session.kind {
        AgentKind::NnOnly => Some(0),
        AgentKind::CppT => Some(t.unwrap_or(10)),
        _ => None,
    };
    if let Some(t) = fixed {
        for _ in 0..t {
            session.explore_step()?;
        }
        let test = &session.test()?.result;
        let (r, final_action) = (test.regret, test.action.params.clone());
        return Ok(EvalOutcome::after_test(session.mechanism.seed, t, r, final_action, 1, success_regret));
    }
    loop {
        let ix = session.steps.len();
        let test = &session.test()?.result;
        let (regret, final_action) = (test.regret, test.action.params.clone());
        if regret < success_regret || ix >= cap {
            return Ok(EvalOutcome::after_test(session.mechanism.seed, ix, regret, final_action, session.tests.len(), success_regret));
        }
        session.explore_step()?;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mechanism::MechanismKind;

    /// A smooth prior that is informative but wrong in places, so sessions take several steps.
    struct Wavy;
    impl PriorMean for Wavy {
        fn mean_batch(&self, xs: &[f64], dim: usize, out: &mut [f64]) {
            for (i, o) in out.iter_mut().enumerate() {
                let x = &xs[i * dim..(i + 1) * dim];
                *o = 0.08 * (2.0 * x[0]).sin().abs() * (1.0 + x[dim - 1]);
            }
        }
    }

    fn standalone(kind: AgentKind, m: Mechanism, c: &Config, t: usize) -> EvalOutcome {
        let mut s = Session::new(kind, m, c, Some(Arc::new(Wavy)), 200).unwrap();
        evaluate_mechanism(&mut s, c.protocol.max_interactions, Some(t)).unwrap()
    }

    #[test]
    fn one_cpp_session_gives_the_same_outcomes_as_three_separate_runs() {
        let mut c = Config::default();
        c.protocol.max_interactions = 15;
        for (domain, seed) in [(MechanismKind::Slider, 11), (MechanismKind::Slider, 12), (MechanismKind::Door, 13)] {
            for t in [3, 20] {
                let m = Mechanism::from_seed(domain, seed, &c);
                let mut s = Session::new(AgentKind::Cpp, m, &c, Some(Arc::new(Wavy)), 200).unwrap();
                let family = evaluate_cpp_family(&mut s, c.protocol.max_interactions, t).unwrap();
                assert_eq!(family.cpp, standalone(AgentKind::Cpp, m, &c, t), "{domain} {seed} T={t}");
                assert_eq!(family.nn_only, standalone(AgentKind::NnOnly, m, &c, t), "{domain} {seed} T={t}");
                assert_eq!(family.cpp_t, standalone(AgentKind::CppT, m, &c, t), "{domain} {seed} T={t}");
            }
        }
    }
}
