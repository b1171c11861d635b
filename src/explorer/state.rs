//! What the explorer shows and commands: the current mechanism, the interaction being
//! animated, and the history. The GUI only reads this and sends commands to it; the
//! simulation itself is [`crate::sim::Interaction`], the same core as batch work.

use crate::action::{Action, PolicyType};
use crate::config::Config;
use crate::mechanism::{Mechanism, MechanismKind, rng_for, streams};
use crate::sim::{Interaction, InteractionResult};
use bevy::prelude::*;
use rand_chacha::ChaCha8Rng;

/// Where the next action comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ActionSource {
    GroundTruth,
    Random,
}

impl ActionSource {
    pub fn label(self) -> &'static str {
        match self {
            ActionSource::GroundTruth => "Ground truth",
            ActionSource::Random => "Random",
        }
    }
}

/// Playback speeds offered (× real time).
pub const SPEEDS: [f32; 7] = [0.125, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0];

#[derive(Resource)]
pub struct ExplorerState {
    pub config: Config,
    pub domain: MechanismKind,
    pub seed: u64,
    pub mechanism: Mechanism,
    pub source: ActionSource,
    pub interaction: Option<Interaction>,
    pub history: Vec<InteractionResult>,
    pub speed_index: usize,
    pub paused: bool,
    /// Keep starting new interactions when one ends.
    pub playing: bool,
    step_budget: f32,
    rng: ChaCha8Rng,
    /// Set when the mechanism changed and the 3D scene must be rebuilt.
    pub scene_dirty: bool,
    pub error: Option<String>,
}

impl ExplorerState {
    pub fn new(config: Config, domain: MechanismKind, seed: u64) -> Self {
        let mechanism = Mechanism::from_seed(domain, seed, &config);
        ExplorerState {
            rng: rng_for(seed, streams::RANDOM_ACTIONS),
            config,
            domain,
            seed,
            mechanism,
            source: ActionSource::Random,
            interaction: None,
            history: vec![],
            speed_index: 3,
            paused: false,
            playing: false,
            step_budget: 0.0,
            scene_dirty: true,
            error: None,
        }
    }

    pub fn speed(&self) -> f32 {
        SPEEDS[self.speed_index]
    }

    /// Switches to mechanism `seed` of `domain` and clears the history.
    pub fn load(&mut self, domain: MechanismKind, seed: u64) {
        self.domain = domain;
        self.seed = seed;
        self.mechanism = Mechanism::from_seed(domain, seed, &self.config);
        self.rng = rng_for(seed, streams::RANDOM_ACTIONS);
        self.reset();
    }

    pub fn reset(&mut self) {
        self.interaction = None;
        self.history.clear();
        self.playing = false;
        self.scene_dirty = true;
        self.error = None;
    }

    pub fn next_action(&mut self) -> Action {
        match self.source {
            ActionSource::GroundTruth => Action::ground_truth(&self.mechanism, &self.config),
            ActionSource::Random => {
                Action::random(PolicyType::matched(self.mechanism.kind()), &mut self.rng, &self.config.actions)
            }
        }
    }

    /// Starts the next interaction (if none is running).
    pub fn start_interaction(&mut self) {
        if self.interaction.as_ref().is_some_and(|i| !i.is_done()) {
            return;
        }
        let action = self.next_action();
        match Interaction::new(&self.mechanism, &action, &self.config) {
            Ok(i) => self.interaction = Some(i),
            Err(e) => self.error = Some(e.to_string()),
        }
    }

    /// Advances the running interaction by the physics steps that `dt` seconds of real time
    /// at the current speed cover (240 Hz physics).
    pub fn advance(&mut self, dt: f32) {
        if self.paused {
            return;
        }
        let running = self.interaction.as_ref().is_some_and(|i| !i.is_done());
        if !running {
            if self.playing {
                self.start_interaction();
            }
            return;
        }
        let hz = (1.0 / self.config.physics.dt) as f32;
        // Never more than a tenth of a second of real time per frame, so a stall never snowballs.
        self.step_budget += dt.min(0.1) * hz * self.speed();
        let Some(interaction) = self.interaction.as_mut() else { return };
        while self.step_budget >= 1.0 {
            self.step_budget -= 1.0;
            match interaction.step() {
                Ok(true) => {}
                Ok(false) => break,
                Err(e) => {
                    self.error = Some(e.to_string());
                    self.interaction = None;
                    return;
                }
            }
        }
        if interaction.is_done() {
            self.step_budget = 0.0;
            if let Some(r) = interaction.result() {
                self.history.push(r);
            }
        }
    }

    pub fn last_result(&self) -> Option<&InteractionResult> {
        self.history.last()
    }

    pub fn successes(&self) -> usize {
        self.history.iter().filter(|r| r.regret < self.config.protocol.success_regret).count()
    }
}
