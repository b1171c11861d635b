//! One evaluation episode as a state machine (spec §8.5): test the best estimate, stop on
//! success or at the cap, else explore once; repeat. Batch evaluation ([`Episode::run`]) and
//! the explorer (which animates each move) drive this same machine, so they count alike.
//!
//! Counting convention (one for every method): *interactions-to-success* is the number of
//! executed exploration actions before the best-estimate test first reaches regret < 0.05.
//! The test executions are recorded separately and do not become GP data (with the named
//! option `protocol.tests_become_data` they do, and still are not counted). For Random the
//! best estimate is the best action observed so far, so its count equals the number of random
//! actions up to and including the first successful one (the reference's Random count).
//!
//! With `protocol.stop_when_opened` (a named option), an exploration action that itself reaches
//! regret < 0.05 also ends an until-success episode, and the count is the exploration actions
//! before it: the successful execution is never counted, whether it was a test or not. Fixed
//! plans (NN-only, CPP-T) are judged by their one test either way.

use crate::action::Action;
use crate::agent::{AgentError, AgentKind, Session, TestRecord};
use crate::gp::Decision;
use crate::sim::{self, EndReason, InteractionResult};
use serde::{Deserialize, Serialize};

/// When an episode tests its best estimate and when it stops.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Plan {
    /// Test before every exploration action; stop at the first success or at `cap`.
    UntilSuccess { cap: usize },
    /// `t` exploration actions, then one test (NN-only: t = 0; CPP-T: t = T).
    Fixed { t: usize },
}

impl Plan {
    /// The plan `evaluate` uses for an agent: NN-only and CPP-T fixed, the others until success.
    pub fn for_agent(kind: AgentKind, cap: usize, t: usize) -> Self {
        match kind {
            AgentKind::NnOnly => Plan::Fixed { t: 0 },
            AgentKind::CppT => Plan::Fixed { t },
            AgentKind::Random
            | AgentKind::GpUcb
            | AgentKind::Cpp
            | AgentKind::GpUcbFitted
            | AgentKind::CppFitted
            | AgentKind::Pibo
            | AgentKind::PiboFixed
            | AgentKind::PretrainedGp => Plan::UntilSuccess { cap },
        }
    }
}

/// What the episode asks to execute next.
#[derive(Debug, Clone)]
pub enum Move {
    /// The best estimate, executed as a test (recorded, not GP data).
    Test(Action),
    /// An exploration action and the UCB decision behind it (None for random actions).
    Explore(Action, Option<Decision>),
}

impl Move {
    pub fn action(&self) -> &Action {
        match self {
            Move::Test(a) | Move::Explore(a, _) => a,
        }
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

/// One agent session driven through [`Plan`] one move at a time.
pub struct Episode {
    session: Session,
    plan: Plan,
    pending: Option<Move>,
    outcome: Option<EvalOutcome>,
}

impl Episode {
    pub fn new(session: Session, plan: Plan) -> Self {
        Episode { session, plan, pending: None, outcome: None }
    }

    pub fn session(&self) -> &Session {
        &self.session
    }

    /// The session, to go on with it after the episode (the closed loop's extra actions).
    pub fn into_session(self) -> Session {
        self.session
    }

    pub fn plan(&self) -> Plan {
        self.plan
    }

    /// The outcome, once the episode has stopped.
    pub fn outcome(&self) -> Option<&EvalOutcome> {
        self.outcome.as_ref()
    }

    /// The move waiting for its result, if one was handed out.
    pub fn pending(&self) -> Option<&Move> {
        self.pending.as_ref()
    }

    /// The next move to execute (the same one again until [`Episode::complete`] is called), or
    /// None once the episode has stopped.
    pub fn next_move(&mut self) -> Result<Option<&Move>, AgentError> {
        if self.outcome.is_some() {
            return Ok(None);
        }
        if self.pending.is_none() {
            let steps = self.session.steps.len();
            let tested_here = self.session.tests.last().is_some_and(|t| t.after == steps);
            let test_due = match self.plan {
                Plan::UntilSuccess { .. } => !tested_here,
                Plan::Fixed { t } => steps == t,
            };
            if test_due && self.session.kind == AgentKind::Random && steps == 0 {
                // Random's best estimate is its best action so far: with none, the test is a
                // failure that is never executed.
                let result = unexecuted_test(&mut self.session);
                self.record_test(result)?;
                return self.next_move();
            }
            self.pending = Some(if test_due {
                Move::Test(self.session.best_estimate().0)
            } else {
                let (action, decision) = self.session.propose();
                Move::Explore(action, decision)
            });
        }
        Ok(self.pending.as_ref())
    }

    /// Records the executed result of the pending move.
    pub fn complete(&mut self, result: InteractionResult) -> Result<(), AgentError> {
        match self.pending.take() {
            Some(Move::Test(_)) => self.record_test(result)?,
            Some(Move::Explore(_, decision)) => {
                let opened = result.regret < self.session.config().protocol.success_regret;
                self.session.observe(result, decision.as_ref())?;
                let until_success = matches!(self.plan, Plan::UntilSuccess { .. });
                if opened && until_success && self.session.config().protocol.stop_when_opened {
                    self.stop_opened();
                }
            }
            None => return Err(AgentError::NoPendingMove),
        }
        Ok(())
    }

    /// Records an action the user executed outside the plan (the explorer's map click): it
    /// becomes GP data like an exploration action, marked as the user's; the episode goes on
    /// from there (its count is no longer `evaluate`'s).
    pub fn observe_user(&mut self, result: InteractionResult) -> Result<(), AgentError> {
        if self.pending.is_some() {
            return Err(AgentError::MovePending);
        }
        self.session.observe(result, None)?;
        if let Some(last) = self.session.steps.last_mut() {
            last.by_user = true;
        }
        Ok(())
    }

    /// Runs the episode to its end, executing every move in the simulator.
    pub fn run(&mut self) -> Result<EvalOutcome, AgentError> {
        while let Some(m) = self.next_move()? {
            let action = m.action().clone();
            let result = sim::execute(&self.session.mechanism, &action, self.session.config())?;
            self.complete(result)?;
        }
        Ok(self.outcome.clone().expect("the loop ends with an outcome"))
    }

    /// Continues exploring past the stop until `steps` exploration actions, then tests once
    /// (CPP-T read off a CPP episode). The outcome is that test's.
    pub fn test_after(&mut self, steps: usize) -> Result<EvalOutcome, AgentError> {
        if let Some(t) = self.session.tests.iter().find(|t| t.after == steps) {
            return Ok(self.outcome_of(t.clone(), 1));
        }
        while self.session.steps.len() < steps {
            self.session.explore_step()?;
        }
        let (action, _) = self.session.best_estimate();
        let result = sim::execute(&self.session.mechanism, &action, self.session.config())?;
        let test = self.session.record_test(result)?.clone();
        Ok(self.outcome_of(test, 1))
    }

    fn record_test(&mut self, result: InteractionResult) -> Result<(), AgentError> {
        let test = self.session.record_test(result)?.clone();
        let success = test.result.regret < self.session.config().protocol.success_regret;
        let stop = match self.plan {
            Plan::UntilSuccess { cap } => success || test.after >= cap,
            Plan::Fixed { .. } => true,
        };
        if stop {
            let tests = match self.plan {
                Plan::UntilSuccess { .. } => self.session.tests.len(),
                Plan::Fixed { .. } => 1,
            };
            self.outcome = Some(self.outcome_of(test, tests));
        }
        Ok(())
    }

    /// The episode ends on an exploration action that opened the mechanism.
    fn stop_opened(&mut self) {
        let last = self.session.steps.last().expect("just observed");
        let (regret, action) = (last.result.regret, last.result.action.params.clone());
        self.outcome = Some(EvalOutcome {
            seed: self.session.mechanism.seed,
            interactions: self.session.steps.len() - 1,
            success: true,
            final_regret: regret,
            tests: self.session.tests.len(),
            final_action: action,
        });
    }

    fn outcome_of(&self, test: TestRecord, tests: usize) -> EvalOutcome {
        EvalOutcome {
            seed: self.session.mechanism.seed,
            interactions: test.after,
            success: test.result.regret < self.session.config().protocol.success_regret,
            final_regret: test.result.regret,
            tests,
            final_action: test.result.action.params,
        }
    }
}

fn unexecuted_test(session: &mut Session) -> InteractionResult {
    let (action, _) = session.best_estimate();
    InteractionResult {
        action,
        net_motion: 0.0,
        regret: 1.0,
        steps: 0,
        end: EndReason::Stalled,
        final_joint_position: 0.0,
        displacement: [0.0; 3],
    }
}

/// §8.5 for one agent on one mechanism: `Plan::for_agent` run to its end.
pub fn evaluate_mechanism(session: Session, t: usize) -> Result<EvalOutcome, AgentError> {
    let plan = Plan::for_agent(session.kind, session.config().protocol.max_interactions, t);
    Episode::new(session, plan).run()
}

/// CPP, NN-only and CPP-T outcomes from one CPP session. Tests do not become GP data and the
/// search is deterministic, so CPP's session after k exploration steps is the state CPP-T
/// reaches with T = k: NN-only is its test at 0, CPP-T its test at T, CPP its first success.
/// Equal to three separate runs (tested). With `protocol.tests_become_data` CPP's later steps
/// depend on its tests, so CPP-T runs in a session of its own.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct CppFamilyOutcome {
    pub cpp: EvalOutcome,
    pub nn_only: EvalOutcome,
    pub cpp_t: EvalOutcome,
}

pub fn evaluate_cpp_family(session: Session, t: usize) -> Result<CppFamilyOutcome, AgentError> {
    let cap = session.config().protocol.max_interactions;
    let fresh = session.tests_learn().then(|| session.restarted()).transpose()?;
    let mut episode = Episode::new(session, Plan::UntilSuccess { cap });
    let cpp = episode.run()?;
    let nn_only = episode.test_after(0)?;
    let cpp_t = match fresh {
        Some(s) => Episode::new(s, Plan::Fixed { t }).run()?,
        None => episode.test_after(t)?,
    };
    Ok(CppFamilyOutcome { cpp, nn_only, cpp_t })
}

/// A synthetic prior for the episode tests here and the explorer's.
#[cfg(test)]
pub(crate) mod testing {
    use crate::action::PolicyType;
    use crate::agent::AgentKind;
    use crate::gp::{PretrainedKernel, PriorMean};
    use crate::mechanism::MechanismKind;
    use std::sync::Arc;

    /// [`Wavy`] carrying a pre-trained kernel, as a `pretrain-kernel` prior file does.
    pub struct Carrying(pub PretrainedKernel);
    impl PriorMean for Carrying {
        fn mean_batch(&self, xs: &[f64], dim: usize, out: &mut [f64]) {
            Wavy.mean_batch(xs, dim, out)
        }
        fn pretrained_kernel(&self) -> Option<&PretrainedKernel> {
            Some(&self.0)
        }
    }

    /// The prior a test gives `kind` on `domain`: [`Wavy`], with a kernel for the pre-trained GP.
    pub fn wavy_for(kind: AgentKind, domain: MechanismKind) -> Arc<dyn PriorMean> {
        if kind != AgentKind::PretrainedGp {
            return Arc::new(Wavy);
        }
        let length_scales = match PolicyType::matched(domain) {
            PolicyType::Prismatic => vec![0.12, 0.04],
            PolicyType::Revolute => vec![0.4, 0.01, 0.2],
        };
        Arc::new(Carrying(PretrainedKernel { signal_variance: 0.004, length_scales, noise_variance: 1e-4 }))
    }

    /// A smooth prior that is informative but wrong in places, so sessions take several steps.
    pub struct Wavy;
    impl PriorMean for Wavy {
        fn mean_batch(&self, xs: &[f64], dim: usize, out: &mut [f64]) {
            for (i, o) in out.iter_mut().enumerate() {
                let x = &xs[i * dim..(i + 1) * dim];
                *o = 0.08 * (2.0 * x[0]).sin().abs() * (1.0 + x[dim - 1]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::testing::Wavy;
    use super::*;
    use crate::config::Config;
    use crate::mechanism::{Mechanism, MechanismKind};
    use std::sync::Arc;

    fn session(kind: AgentKind, m: Mechanism, c: &Config) -> Session {
        Session::new(kind, m, c, Some(Arc::new(Wavy)), 200).unwrap()
    }

    #[test]
    fn one_cpp_session_gives_the_same_outcomes_as_three_separate_runs() {
        let mut c = Config::default();
        c.protocol.max_interactions = 15;
        for (domain, seed) in [(MechanismKind::Slider, 11), (MechanismKind::Slider, 12), (MechanismKind::Door, 13)] {
            for t in [3, 20] {
                let m = Mechanism::from_seed(domain, seed, &c);
                let family = evaluate_cpp_family(session(AgentKind::Cpp, m, &c), t).unwrap();
                let alone = |kind| evaluate_mechanism(session(kind, m, &c), t).unwrap();
                assert_eq!(family.cpp, alone(AgentKind::Cpp), "{domain} {seed} T={t}");
                assert_eq!(family.nn_only, alone(AgentKind::NnOnly), "{domain} {seed} T={t}");
                assert_eq!(family.cpp_t, alone(AgentKind::CppT), "{domain} {seed} T={t}");
            }
        }
    }

    /// `protocol.tests_become_data`: the GP holds every executed test too, the rebuilt GP
    /// (the explorer's scrub) equals the live one, the count still excludes tests, and the
    /// family's CPP-T is a session of its own; off, nothing of this happens.
    #[test]
    fn tests_become_data_when_asked_and_the_family_still_equals_separate_runs() {
        let mut c = Config::default();
        c.protocol.max_interactions = 12;
        c.protocol.tests_become_data = true;
        for (domain, seed) in [(MechanismKind::Slider, 11), (MechanismKind::Door, 13)] {
            let m = Mechanism::from_seed(domain, seed, &c);
            let mut e = Episode::new(session(AgentKind::Cpp, m, &c), Plan::UntilSuccess { cap: 12 });
            let out = e.run().unwrap();
            let s = e.session();
            assert_eq!(s.gp().len(), s.steps.len() + s.tests.len(), "{domain} {seed}");
            assert_eq!(out.interactions, s.steps.len().min(12));
            let rebuilt = s.gp_after(s.steps.len()).unwrap();
            for t in &s.tests {
                let (a, b) = (rebuilt.predict(&t.result.action.params), s.gp().predict(&t.result.action.params));
                assert_eq!((a.mean, a.var_latent), (b.mean, b.var_latent), "{domain} {seed}");
            }
            for t in [0, 4] {
                let family = evaluate_cpp_family(session(AgentKind::Cpp, m, &c), t).unwrap();
                let alone = |kind| evaluate_mechanism(session(kind, m, &c), t).unwrap();
                assert_eq!(family.cpp, alone(AgentKind::Cpp), "{domain} {seed} T={t}");
                assert_eq!(family.nn_only, alone(AgentKind::NnOnly), "{domain} {seed} T={t}");
                assert_eq!(family.cpp_t, alone(AgentKind::CppT), "{domain} {seed} T={t}");
            }
        }
        c.protocol.tests_become_data = false;
        let m = Mechanism::from_seed(MechanismKind::Door, 13, &c);
        let mut e = Episode::new(session(AgentKind::Cpp, m, &c), Plan::UntilSuccess { cap: 12 });
        e.run().unwrap();
        assert_eq!(e.session().gp().len(), e.session().steps.len());
    }

    /// `gp.prior_weight_sd`: failures where the prior promised motion turn the prior down (the
    /// weight falls below 1, and the GP's prior is the scaled one), the scrubbed GP equals the live
    /// one, and off the session is the reference's exactly (weight 1, same decisions).
    #[test]
    fn the_fitted_prior_weight_falls_on_failures_and_is_off_by_default() {
        let mut c = Config::default();
        c.protocol.max_interactions = 8;
        let m = Mechanism::from_seed(MechanismKind::Door, 13, &c);
        let reference = Episode::new(session(AgentKind::Cpp, m, &c), Plan::UntilSuccess { cap: 8 });
        let mut fitted = c.clone();
        fitted.gp.prior_weight_sd = 0.5;
        let mut e = Episode::new(session(AgentKind::Cpp, m, &fitted), Plan::UntilSuccess { cap: 8 });
        e.run().unwrap();
        let s = e.session();
        assert!(s.prior_weight() < 1.0 && s.prior_weight() >= 0.0, "weight {}", s.prior_weight());
        let x = [1.0, 0.1, -0.5];
        assert!(
            (s.prior().mean(&x) - s.prior_weight() * crate::gp::PriorMean::mean(&Wavy, &x)).abs() < 1e-12,
            "the GP's prior is w times the given one"
        );
        let rebuilt = s.gp_after(s.steps.len()).unwrap();
        let (a, b) = (rebuilt.predict(&x), s.gp().predict(&x));
        assert_eq!((a.mean, a.var_latent), (b.mean, b.var_latent));
        let mut reference = reference;
        let out = reference.run().unwrap();
        assert_eq!(reference.session().prior_weight(), 1.0);
        let again = evaluate_mechanism(session(AgentKind::Cpp, m, &c), 0).unwrap();
        assert_eq!(out, again, "off, the reference session");
    }

    /// `gp-ucb-fitted` and `cpp-fitted`: from `gp.fit.min_points` on, the GP's kernel is the
    /// fitted one, not the reference's; the rebuilt GP (the explorer's scrub) equals the live one;
    /// and a fit whose likelihood is never finite falls back to the reference's kernel while the
    /// session goes on with finite actions.
    #[test]
    fn fitted_agents_fit_their_kernel_and_fall_back_to_the_reference() {
        use crate::action::PolicyType;
        use crate::gp::Kernel;
        let c = Config::default();
        let run = |kind, m: Mechanism, c: &Config| {
            let mut e = Episode::new(session(kind, m, c), Plan::Fixed { t: 6 });
            e.run().unwrap();
            e
        };
        for kind in [AgentKind::GpUcbFitted, AgentKind::CppFitted] {
            for (domain, seed) in [(MechanismKind::Slider, 11), (MechanismKind::Door, 13)] {
                let m = Mechanism::from_seed(domain, seed, &c);
                let reference = Kernel::for_policy(PolicyType::matched(domain), &c.gp);
                let e = run(kind, m, &c);
                let s = e.session();
                assert_eq!(s.steps.len(), 6, "{kind:?} {domain}");
                let fit = s.kernel_fit().expect("fitted from two points on");
                assert_eq!(s.gp().kernel(), &fit.kernel, "{kind:?} {domain}");
                assert_ne!(fit.kernel.length_scales, reference.length_scales, "{kind:?} {domain}");
                let rebuilt = s.gp_after(6).unwrap();
                for step in &s.steps {
                    let x = &step.result.action.params;
                    let (a, b) = (rebuilt.predict(x), s.gp().predict(x));
                    assert_eq!((a.mean, a.var_latent), (b.mean, b.var_latent), "{kind:?} {domain}");
                }
            }
        }
        // A noise prior at +∞ (past `Config::validate`): every start's objective is infinite.
        let mut broken = c.clone();
        broken.gp.fit.noise_prior = [f64::INFINITY, 1.0];
        let m = Mechanism::from_seed(MechanismKind::Door, 13, &c);
        let e = run(AgentKind::GpUcbFitted, m, &broken);
        let s = e.session();
        assert!(s.kernel_fit().is_none());
        assert_eq!(s.gp().kernel(), &Kernel::for_policy(PolicyType::Revolute, &c.gp));
        assert!(s.steps.iter().all(|st| st.result.action.params.iter().all(|v| v.is_finite())));
    }

    /// The pre-trained GP: CPP on the kernel its prior carries (the GP's, the explorer's view
    /// at the start and the rebuilt belief alike), the same sessions as CPP under a config with
    /// that kernel; refused, with the command that makes one, without a valid kernel.
    #[test]
    fn pretrained_gp_runs_cpp_on_the_kernel_its_prior_carries() {
        use super::testing::Carrying;
        use crate::action::PolicyType;
        use crate::agent::{AgentError, BeliefView};
        use crate::gp::{Kernel, PretrainedKernel, PriorMean};
        let c = Config::default();
        let k = PretrainedKernel { signal_variance: 0.004, length_scales: vec![0.3, 0.02, 0.4], noise_variance: 1e-4 };
        let m = Mechanism::from_seed(MechanismKind::Door, 13, &c);
        let prior: Arc<dyn PriorMean> = Arc::new(Carrying(k.clone()));
        let mut e = Episode::new(Session::new(AgentKind::PretrainedGp, m, &c, Some(prior.clone()), 200).unwrap(), Plan::Fixed { t: 6 });
        e.run().unwrap();
        let tuned = Config { gp: k.apply(PolicyType::Revolute, &c.gp).unwrap(), ..c.clone() };
        let want = Kernel::for_policy(PolicyType::Revolute, &tuned.gp);
        assert_eq!(e.session().gp().kernel(), &want);
        assert_eq!(BeliefView::at_start(AgentKind::PretrainedGp, PolicyType::Revolute, &c, prior).unwrap().gp.kernel(), &want);
        assert_eq!(e.session().gp_after(3).unwrap().kernel(), &want);
        let mut cpp = Episode::new(session(AgentKind::Cpp, m, &tuned), Plan::Fixed { t: 6 });
        cpp.run().unwrap();
        let actions = |e: &Episode| e.session().steps.iter().map(|s| s.result.action.params.clone()).collect::<Vec<_>>();
        assert_eq!(actions(&e), actions(&cpp));
        // No kernel, a slider's kernel on a door, a non-positive value: refused.
        let refused = |p: Arc<dyn PriorMean>| {
            matches!(Session::new(AgentKind::PretrainedGp, m, &c, Some(p), 50), Err(AgentError::NoPretrainedKernel))
        };
        assert!(refused(Arc::new(Wavy)));
        assert!(refused(Arc::new(Carrying(PretrainedKernel { length_scales: vec![0.3, 0.02], ..k.clone() }))));
        assert!(refused(Arc::new(Carrying(PretrainedKernel { noise_variance: 0.0, ..k }))));
    }

    /// πBO (`pibo`, `pibo-fixed`): the network is the acquisition's guide, never the GP's mean
    /// (whose prior is zero, or `pibo`'s fitted constant); the first test and the first
    /// exploration action are the guide's mode (EI is flat before any data); `pibo` fits its
    /// kernel, `pibo-fixed` keeps the reference's; the rebuilt GP equals the live one.
    #[test]
    fn pibo_guides_the_acquisition_and_leaves_the_mean_alone() {
        use crate::action::PolicyType;
        use crate::gp::{Kernel, PriorMean};
        let c = Config::default();
        for (domain, seed, sup) in [(MechanismKind::Slider, 11, 0.1), (MechanismKind::Door, 13, 0.08)] {
            let m = Mechanism::from_seed(domain, seed, &c);
            let reference = Kernel::for_policy(PolicyType::matched(domain), &c.gp);
            for kind in [AgentKind::Pibo, AgentKind::PiboFixed] {
                let mut s = session(kind, m, &c);
                assert!(s.guide().is_some(), "{kind:?}");
                let (test, _) = s.best_estimate();
                let (first, _) = s.propose();
                for a in [&test, &first] {
                    assert!(Wavy.mean(&a.params) > 0.999 * sup, "{kind:?} {domain}: {:?} gives {}", a.params, Wavy.mean(&a.params));
                }
                let mut e = Episode::new(s, Plan::Fixed { t: 8 });
                e.run().unwrap();
                let s = e.session();
                let x0 = &s.steps[0].result.action.params;
                match kind {
                    AgentKind::PiboFixed => {
                        assert!(s.kernel_fit().is_none());
                        assert_eq!(s.gp().kernel(), &reference);
                        assert_eq!(s.prior().mean(x0), 0.0, "{domain}: no network in the mean");
                    }
                    _ => {
                        let fit = s.kernel_fit().expect("fitted");
                        assert_eq!(s.gp().kernel(), &fit.kernel);
                        assert_eq!(s.prior().mean(x0), fit.mean, "{domain}: the fitted constant, no network");
                    }
                }
                let rebuilt = s.gp_after(8).unwrap();
                for step in &s.steps {
                    let x = &step.result.action.params;
                    assert!(x.iter().all(|v| v.is_finite()));
                    assert_eq!(rebuilt.predict(x).mean, s.gp().predict(x).mean, "{kind:?} {domain}");
                }
                // The explorer's maps: the rebuilt view is the live one, πBO's acquisition and
                // the GP's own (network-free) prior mean.
                let (live, again) = (s.view(), s.view_after(8).unwrap());
                assert!(live.acquisition.guided.is_some() && live.acquisition == again.acquisition, "{kind:?} {domain}");
                assert_eq!(live.prior.mean(x0), again.prior.mean(x0));
                assert_eq!(live.prior.mean(x0), s.prior().mean(x0));
            }
        }
    }

    #[test]
    fn the_episode_tests_first_and_stops_on_success() {
        let c = Config::default();
        let m = Mechanism::from_seed(MechanismKind::Slider, 5, &c);
        let mut e = Episode::new(session(AgentKind::GpUcb, m, &c), Plan::UntilSuccess { cap: 100 });
        assert!(matches!(e.next_move(), Ok(Some(Move::Test(_)))), "the zero-shot test comes first");
        let again = e.next_move().unwrap().unwrap().action().clone();
        assert_eq!(&again, e.pending().unwrap().action(), "the same move until completed");
        let out = e.run().unwrap();
        let s = e.session();
        assert_eq!(out.interactions, s.steps.len());
        assert_eq!(s.tests.len(), s.steps.len() + 1, "one test before each exploration and one after the last");
        assert!(out.success && s.tests[..s.tests.len() - 1].iter().all(|t| t.result.regret >= c.protocol.success_regret));
        let first = s.tests[0].result.clone();
        assert!(e.next_move().unwrap().is_none());
        assert!(matches!(e.complete(first), Err(AgentError::NoPendingMove)));
    }

    #[test]
    fn stop_when_opened_counts_the_exploration_actions_before_the_opening_one() {
        let mut c = Config::default();
        c.protocol.max_interactions = 30;
        let mut changed = 0;
        for seed in 20..32 {
            let m = Mechanism::from_seed(MechanismKind::Slider, seed, &c);
            let faithful = evaluate_mechanism(session(AgentKind::GpUcb, m, &c), 0).unwrap();
            let mut opened = c.clone();
            opened.protocol.stop_when_opened = true;
            let mut e = Episode::new(session(AgentKind::GpUcb, m, &opened), Plan::UntilSuccess { cap: 30 });
            let out = e.run().unwrap();
            assert!(out.interactions <= faithful.interactions, "seed {seed}: {} > {}", out.interactions, faithful.interactions);
            let first_open = e.session().steps.iter().position(|s| s.result.regret < c.protocol.success_regret);
            if let Some(j) = first_open.filter(|&j| j < faithful.interactions) {
                assert_eq!(out.interactions, j, "seed {seed}");
                changed += 1;
            } else {
                assert_eq!(out, faithful, "seed {seed}: unchanged when no exploration action opened it first");
            }
        }
        assert!(changed > 0, "some GP-UCB exploration action opens a slider before its best estimate does");
    }
}
