//! The explorer's episode as data (`session.json`): the mechanism, the agent, every
//! exploration action with the best-estimate test after it, and the outcome in the schema of
//! one `evaluate --json` `per_mechanism` entry, so a script can compare the two.

use super::state::ExplorerState;
use crate::agent::AgentKind;
use crate::episode::EvalOutcome;
use crate::mechanism::Mechanism;
use serde::Serialize;

/// One exploration action and what followed it.
#[derive(Debug, Clone, Serialize)]
pub struct StepEntry {
    /// 1-based: the number of exploration actions executed after this one.
    pub step: usize,
    pub action: Vec<f64>,
    pub policy: crate::action::PolicyType,
    pub reward: f64,
    pub regret: f64,
    /// What the prior predicted for this action when the agent chose it (None: random or
    /// the user's), and the GP's full mean and σ there: reward − prior is the GP's residual.
    pub prior: Option<f64>,
    pub mean: Option<f64>,
    pub std: Option<f64>,
    /// Regret of the best-estimate test after this step (None when none ran, e.g. CPP-T
    /// before T).
    pub best_estimate_regret: Option<f64>,
    /// Picked by the user on a map (the explorer's probe), not by the agent.
    pub by_user: bool,
}

#[derive(Debug, Clone, Serialize)]
pub struct SessionRecord {
    pub mechanism: Mechanism,
    pub agent: AgentKind,
    pub prior: Option<String>,
    /// Regret of the zero-shot test (before any exploration), when one ran.
    pub zero_shot_regret: Option<f64>,
    pub steps: Vec<StepEntry>,
    /// The same as `evaluate`'s entry for this mechanism; None while the episode runs.
    pub outcome: Option<EvalOutcome>,
    pub git_hash: &'static str,
}

impl SessionRecord {
    pub fn of(state: &ExplorerState) -> Self {
        let test_after = |k: usize| state.test_after(k).map(|t| t.result.regret);
        let steps = state
            .steps()
            .iter()
            .enumerate()
            .map(|(i, s)| StepEntry {
                step: i + 1,
                action: s.result.action.params.clone(),
                policy: s.result.action.policy,
                reward: s.result.net_motion,
                regret: s.result.regret,
                prior: s.prior,
                mean: s.prior.zip(s.mean).map(|(p, m)| p + m),
                std: s.std,
                best_estimate_regret: test_after(i + 1),
                by_user: s.by_user,
            })
            .collect();
        SessionRecord {
            mechanism: state.mechanism(),
            agent: state.agent(),
            prior: state.agent().uses_prior().then(|| state.prior_path().display().to_string()),
            zero_shot_regret: test_after(0),
            steps,
            outcome: state.outcome().cloned(),
            git_hash: crate::GIT_HASH,
        }
    }
}
