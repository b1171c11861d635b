//! What the explorer shows and commands: the mechanism, the agent session, the interaction
//! being animated, and the history. The GUI only reads this and sends commands to it; the
//! simulation is [`crate::sim::Interaction`] and the agent is [`crate::agent::Session`], the
//! same code as batch work.

use super::heatmap::{DoorRadial, Slice};
use crate::action::{Action, PolicyType};
use crate::agent::{AgentKind, Session};
use crate::config::Config;
use crate::gp::{Decision, Gp, Kernel, PriorMean, ZeroPrior};
use crate::mechanism::{Mechanism, MechanismKind};
use crate::prior::NetworkPrior;
use crate::sim::{Interaction, InteractionResult};
use bevy::prelude::*;
use std::sync::Arc;

/// Playback speeds offered (× real time).
pub const SPEEDS: [f32; 7] = [0.125, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0];

/// Agents the explorer offers.
pub const AGENTS: [AgentKind; 4] = [AgentKind::Random, AgentKind::GpUcb, AgentKind::Cpp, AgentKind::NnOnly];

/// What the animated interaction is for.
#[derive(Debug, Clone)]
pub enum Pending {
    Explore(Option<Decision>),
    /// NN-only: the prior's argmax, tested once.
    Test,
    /// A past action replayed in the 3D view (not recorded).
    Replay,
}

/// One executed exploration action (or NN-only test) and the best-estimate test after it.
#[derive(Debug, Clone)]
pub struct HistoryEntry {
    pub result: InteractionResult,
    pub decision: Option<Decision>,
    /// Best estimate after this step and its executed regret.
    pub best: Option<(Action, f64)>,
}

#[derive(Resource)]
pub struct ExplorerState {
    pub config: Config,
    pub domain: MechanismKind,
    pub seed: u64,
    pub mechanism: Mechanism,
    pub agent: AgentKind,
    pub session: Option<Session>,
    /// The network prior for the current mechanism, once its context image is encoded.
    pub prior: Option<Arc<NetworkPrior>>,
    /// Path of the prior model for the current domain.
    pub prior_path: std::path::PathBuf,
    pub interaction: Option<Interaction>,
    pub pending: Option<Pending>,
    pub history: Vec<HistoryEntry>,
    /// Scrubbed back to "after k steps" (None: live).
    pub view_step: Option<usize>,
    pub speed_index: usize,
    pub paused: bool,
    pub playing: bool,
    step_budget: f32,
    pub scene_dirty: bool,
    pub heatmap_dirty: bool,
    pub slice: Slice,
    /// Door slice follows the best estimate's third parameter.
    pub slice_follows_best: bool,
    pub error: Option<String>,
    pub show_panels: bool,
    pub show_help: bool,
}

impl ExplorerState {
    pub fn new(config: Config, domain: MechanismKind, seed: u64, agent: AgentKind) -> Self {
        let mechanism = Mechanism::from_seed(domain, seed, &config);
        let slice = default_slice(domain, &config);
        ExplorerState {
            prior_path: default_prior_path(domain),
            config,
            domain,
            seed,
            mechanism,
            agent,
            session: None,
            prior: None,
            interaction: None,
            pending: None,
            history: vec![],
            view_step: None,
            speed_index: 4,
            paused: false,
            playing: false,
            step_budget: 0.0,
            scene_dirty: true,
            heatmap_dirty: true,
            slice,
            slice_follows_best: true,
            error: None,
            show_panels: true,
            show_help: false,
        }
    }

    pub fn speed(&self) -> f32 {
        SPEEDS[self.speed_index]
    }

    /// Switches to mechanism `seed` of `domain` and clears the session.
    pub fn load(&mut self, domain: MechanismKind, seed: u64) {
        if domain != self.domain {
            self.slice = default_slice(domain, &self.config);
            self.prior_path = default_prior_path(domain);
        }
        self.domain = domain;
        self.seed = seed;
        self.mechanism = Mechanism::from_seed(domain, seed, &self.config);
        self.prior = None;
        self.reset();
    }

    /// Clears the session and history, keeping the mechanism.
    pub fn reset(&mut self) {
        self.session = None;
        self.interaction = None;
        self.pending = None;
        self.history.clear();
        self.view_step = None;
        self.playing = false;
        self.scene_dirty = true;
        self.heatmap_dirty = true;
        self.error = None;
    }

    pub fn set_agent(&mut self, agent: AgentKind) {
        if agent != self.agent {
            self.agent = agent;
            self.reset();
        }
    }

    pub fn prior_mean(&self) -> Arc<dyn PriorMean> {
        match (&self.prior, self.agent.uses_prior()) {
            (Some(p), true) => p.clone(),
            _ => Arc::new(ZeroPrior),
        }
    }

    fn ensure_session(&mut self) -> Result<&mut Session, String> {
        if self.session.is_none() {
            let prior: Option<Arc<dyn PriorMean>> = if self.agent.uses_prior() {
                match &self.prior {
                    Some(p) => Some(p.clone() as Arc<dyn PriorMean>),
                    None => return Err(format!("the {} agent waits for its prior ({})", self.agent.name(), self.prior_path.display())),
                }
            } else {
                None
            };
            let s = Session::new(self.agent, self.mechanism, &self.config, prior, self.config.search.candidates_evaluate)
                .map_err(|e| e.to_string())?;
            self.session = Some(s);
        }
        Ok(self.session.as_mut().expect("just created"))
    }

    pub fn is_animating(&self) -> bool {
        self.interaction.as_ref().is_some_and(|i| !i.is_done())
    }

    /// Starts the agent's next step (if nothing is animating).
    pub fn start_step(&mut self) {
        if self.is_animating() {
            return;
        }
        self.view_step = None;
        if self.agent.uses_prior() && self.prior.is_none() {
            // Still encoding the context image (or the model failed to load, which the error
            // panel shows): nothing to step yet, keep any play request pending.
            return;
        }
        if self.history.len() >= self.config.protocol.max_interactions {
            self.playing = false;
            return;
        }
        let agent = self.agent;
        let (action, pending) = match self.ensure_session() {
            Ok(s) if agent == AgentKind::NnOnly => (s.best_estimate().0, Pending::Test),
            Ok(s) => {
                let (a, d) = s.propose();
                (a, Pending::Explore(d))
            }
            Err(e) => {
                self.error = Some(e);
                self.playing = false;
                return;
            }
        };
        self.animate(action, pending);
    }

    /// Replays history entry `k` in the 3D view.
    pub fn replay(&mut self, k: usize) {
        if let Some(h) = self.history.get(k) {
            let a = h.result.action.clone();
            self.animate(a, Pending::Replay);
        }
    }

    fn animate(&mut self, action: Action, pending: Pending) {
        match Interaction::new(&self.mechanism, &action, &self.config) {
            Ok(i) => {
                self.interaction = Some(i);
                self.pending = Some(pending);
                self.error = None;
            }
            Err(e) => self.error = Some(e.to_string()),
        }
    }

    fn finish(&mut self, result: InteractionResult) {
        let pending = self.pending.take();
        let cap = self.config.protocol.max_interactions;
        match pending {
            Some(Pending::Explore(decision)) => {
                let Some(s) = self.session.as_mut() else { return };
                if let Err(e) = s.observe(result.clone(), decision.as_ref()) {
                    self.error = Some(e.to_string());
                    return;
                }
                let best = match s.test() {
                    Ok(t) => Some((t.result.action.clone(), t.result.regret)),
                    Err(e) => {
                        self.error = Some(e.to_string());
                        None
                    }
                };
                self.history.push(HistoryEntry { result, decision, best });
            }
            Some(Pending::Test) => {
                let regret = result.regret;
                self.history.push(HistoryEntry { best: Some((result.action.clone(), regret)), result, decision: None });
                self.playing = false;
            }
            Some(Pending::Replay) | None => {}
        }
        if self.succeeded() || self.history.len() >= cap {
            self.playing = false;
        }
        self.heatmap_dirty = true;
    }

    /// Advances the animated interaction by the physics steps that `dt` seconds of real time
    /// cover at the current speed (240 Hz physics).
    pub fn advance(&mut self, dt: f32) {
        if self.paused {
            return;
        }
        if !self.is_animating() {
            if self.playing {
                self.start_step();
            }
            return;
        }
        let hz = (1.0 / self.config.physics.dt) as f32;
        // At most a tenth of a second of real time per frame, so a slow frame never snowballs.
        self.step_budget += dt.min(0.1) * hz * self.speed();
        let mut finished = None;
        if let Some(interaction) = self.interaction.as_mut() {
            while self.step_budget >= 1.0 {
                self.step_budget -= 1.0;
                match interaction.step() {
                    Ok(true) => {}
                    Ok(false) => break,
                    Err(e) => {
                        self.error = Some(e.to_string());
                        self.interaction = None;
                        self.pending = None;
                        return;
                    }
                }
            }
            if interaction.is_done() {
                self.step_budget = 0.0;
                finished = interaction.result();
            }
        }
        if let Some(r) = finished {
            self.finish(r);
        }
    }

    /// Runs the current interaction to its end at once (headless mode).
    pub fn complete_step(&mut self) {
        if let Some(i) = self.interaction.as_mut() {
            while let Ok(true) = i.step() {}
            if let Some(r) = i.result() {
                self.finish(r);
            }
        }
    }

    /// The step after which the best-estimate test first succeeded (interactions-to-success).
    pub fn success_step(&self) -> Option<usize> {
        let e = self.config.protocol.success_regret;
        self.history.iter().position(|h| h.best.as_ref().is_some_and(|(_, r)| *r < e)).map(|i| i + 1)
    }

    pub fn succeeded(&self) -> bool {
        self.success_step().is_some()
    }

    /// Steps shown: all, or the first k when scrubbed.
    pub fn shown_steps(&self) -> usize {
        self.view_step.unwrap_or(self.history.len()).min(self.history.len())
    }

    /// The GP as it was after the first `k` steps (rebuilt from the recorded observations).
    pub fn gp_after(&self, k: usize) -> Gp {
        let policy = PolicyType::matched(self.domain);
        let mut gp = Gp::new(Kernel::for_policy(policy, &self.config.gp));
        if matches!(self.agent, AgentKind::Random | AgentKind::NnOnly) {
            return gp;
        }
        let prior = self.prior_mean();
        for h in self.history.iter().take(k) {
            if h.result.action.policy == policy {
                let _ = gp.add(&h.result.action.params, h.result.net_motion - prior.mean(&h.result.action.params));
            }
        }
        gp
    }

    /// The best estimate at the shown step.
    pub fn shown_best(&self) -> Option<&(Action, f64)> {
        let k = self.shown_steps();
        if k == 0 { None } else { self.history[k - 1].best.as_ref() }
    }
}

pub fn default_prior_path(domain: MechanismKind) -> std::path::PathBuf {
    std::path::PathBuf::from(format!("assets/priors/{domain}.safetensors"))
}

fn default_slice(domain: MechanismKind, config: &Config) -> Slice {
    match domain {
        MechanismKind::Slider => Slice { policy: PolicyType::Prismatic, radial: DoorRadial::Radius, fixed: 0.0 },
        MechanismKind::Door => Slice { policy: PolicyType::Revolute, radial: DoorRadial::Radius, fixed: config.actions.revolute_q[0] },
    }
}
