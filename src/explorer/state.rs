//! What the explorer shows and commands: the mechanism, the agent's [`Episode`], the move
//! being animated, playback and what the user looks at. The GUI reads this and sends
//! [`Request`]s, applied by [`ExplorerState::apply`] in one system; the simulation is
//! [`crate::sim::Interaction`] and the episode is [`crate::episode::Episode`], the same code
//! as `evaluate`, so the explorer counts interactions exactly as `evaluate` does (tested).

use super::fault::Fault;
use super::heatmap::Slice;
use super::requests::Request;
use crate::action::{Action, PolicyType};
use crate::agent::{AgentError, AgentKind, BeliefView, Session, StepRecord, TestRecord};
use crate::config::Config;
use crate::episode::{Episode, EvalOutcome, Move, Plan};
use crate::gp::{Gp, PriorMean, ZeroPrior};
use crate::mechanism::{Mechanism, MechanismKind};
use crate::prior::manifest::default_prior_path;
use crate::sim::{Interaction, InteractionResult};
use bevy::prelude::*;
use std::path::PathBuf;
use std::sync::Arc;

/// Playback speeds offered (× real time).
pub const SPEEDS: [f32; 7] = [0.125, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0];

/// Agents the explorer offers.
pub const AGENTS: [AgentKind; 10] = [
    AgentKind::Random,
    AgentKind::GpUcb,
    AgentKind::GpUcbFitted,
    AgentKind::Cpp,
    AgentKind::CppFitted,
    AgentKind::NnOnly,
    AgentKind::CppT,
    AgentKind::Pibo,
    AgentKind::PiboFixed,
    AgentKind::PretrainedGp,
];

/// How the animation advances (rapier testbed style: one enum, no competing flags).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Playback {
    /// Animate, and start the episode's next move when one ends.
    Running,
    /// Frozen: the animation holds where it is.
    Paused,
    /// Animate the current (or next) move to its end, then pause.
    Step,
}

/// The network prior of the current mechanism, once its context image is encoded.
#[derive(Clone)]
pub struct LoadedPrior {
    pub mean: Arc<dyn PriorMean>,
    /// Spatial-softmax keypoints in [−1, 1] (x, y), for the context image.
    pub keypoints: Vec<[f64; 2]>,
    /// The prior's best few distinct actions on a dense grid, best first, with their values.
    pub top: Vec<(Action, f64)>,
    /// How its checkpoint was made, one line (`PriorModel::summary`).
    pub provenance: String,
    /// Networks in the prior file (an ensemble's keypoints are its first member's).
    pub members: usize,
}

impl LoadedPrior {
    pub fn new(encoded: crate::prior::EncodedPrior, provenance: String, policy: PolicyType, config: &Config) -> Self {
        let crate::prior::EncodedPrior { mean, first, members } = encoded;
        let top = top_actions(mean.as_ref(), policy, config, 3);
        LoadedPrior { mean, keypoints: first.keypoints.clone(), top, provenance, members }
    }
}

/// The `k` best actions of `prior` on a dense grid of the action space, each far enough from
/// the better ones (another motion direction, hinge side or radius) to be a distinct guess.
pub fn top_actions(prior: &dyn PriorMean, policy: PolicyType, config: &Config, k: usize) -> Vec<(Action, f64)> {
    let b = &config.actions;
    let counts: &[usize] = match policy {
        PolicyType::Prismatic => &[180, 25],
        PolicyType::Revolute => &[72, 12, 4],
    };
    let xs = crate::action::dense_grid(policy, b, counts);
    let mut values = vec![0.0; xs.len() / counts.len()];
    prior.mean_batch(&xs, counts.len(), &mut values);
    let mut scored: Vec<(Vec<f64>, f64)> = xs.chunks(counts.len()).map(<[f64]>::to_vec).zip(values).collect();
    scored.sort_by(|a, b| b.1.total_cmp(&a.1));
    let direction = |x: &[f64]| match policy {
        // The motion direction: (p, q) and (p ± π, −q) are the same motion.
        PolicyType::Prismatic => {
            if x[1] >= 0.0 {
                x[0]
            } else {
                x[0] + std::f64::consts::PI
            }
        }
        PolicyType::Revolute => x[0],
    };
    let distinct = |x: &[f64], y: &[f64]| {
        let d = direction(x) - direction(y);
        let angle = d.sin().atan2(d.cos()).abs();
        angle > 0.35 || (policy == PolicyType::Revolute && (x[1] - y[1]).abs() > 0.03)
    };
    let mut top: Vec<(Action, f64)> = vec![];
    for (x, v) in scored {
        if top.len() == k {
            break;
        }
        if top.iter().all(|(a, _)| distinct(&a.params, &x)) {
            top.push((Action::clamped(policy, x, b), v));
        }
    }
    top
}

/// Why an interaction is being animated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Purpose {
    /// The episode's next move: its result goes back to the episode.
    Move,
    /// A past action replayed in the 3D view (not recorded).
    Replay,
    /// An action the user chose on a map: recorded as an exploration action marked as theirs.
    User,
}

/// An interaction being animated and what it is.
pub struct Animation {
    pub interaction: Interaction,
    pub purpose: Purpose,
    /// The result has been handed on (the finished interaction stays for the 3D view).
    reported: bool,
}

/// What the user looks at (none of it changes the episode).
#[derive(Debug, Clone)]
pub struct ViewState {
    /// Scrubbed back to "after k exploration actions" (None: live).
    pub step: Option<usize>,
    pub speed_index: usize,
    pub slice: Slice,
    /// Door slice follows the best estimate's third parameter.
    pub slice_follows_best: bool,
    pub show_panels: bool,
    pub show_help: bool,
    /// Animate best-estimate tests too (off: they run at once).
    pub animate_tests: bool,
    pub scene_dirty: bool,
    pub heatmap_dirty: bool,
    /// Show the mechanism's ground-truth action (off by default: the agent never sees it).
    pub show_truth: bool,
    /// Scrubbed to this physics step of the animated (or last) interaction (None: live).
    pub physics_step: Option<usize>,
    /// Also simulate the true reward on the maps' slice (40 × 20 interactions, background).
    pub show_true_map: bool,
    /// Closed loop (`--continual`): stream episodes run at once instead of animated.
    pub fast_forward: bool,
    /// The 3D view in the realistic style (lit, shadowed, textured; the reference style's flat
    /// Lambert shading is far cheaper on a software renderer).
    pub realistic: bool,
}

#[derive(Resource)]
pub struct ExplorerState {
    config: Config,
    domain: MechanismKind,
    seed: u64,
    mechanism: Mechanism,
    agent: AgentKind,
    episode: Option<Episode>,
    prior: Option<LoadedPrior>,
    /// Why the prior could not be loaded (not retried until [`Request::RetryPrior`]).
    prior_error: Option<Fault>,
    /// A second prior to compare with on the same mechanism (its map and its CPP curve).
    prior_b_path: Option<PathBuf>,
    prior_b: Option<LoadedPrior>,
    /// Path of the prior model for the current domain.
    prior_path: PathBuf,
    animation: Option<Animation>,
    playback: Playback,
    view: ViewState,
    error: Option<Fault>,
    step_budget: f32,
}

impl ExplorerState {
    pub fn new(config: Config, domain: MechanismKind, seed: u64, agent: AgentKind) -> Self {
        let mechanism = Mechanism::from_seed(domain, seed, &config);
        let view = ViewState {
            step: None,
            speed_index: 4,
            slice: Slice::default_for(domain, &config),
            slice_follows_best: true,
            show_panels: true,
            show_help: false,
            animate_tests: true,
            scene_dirty: true,
            heatmap_dirty: true,
            show_truth: false,
            physics_step: None,
            show_true_map: false,
            fast_forward: false,
            realistic: false,
        };
        ExplorerState {
            prior_path: default_prior_path(domain),
            config,
            domain,
            seed,
            mechanism,
            agent,
            episode: None,
            prior: None,
            prior_error: None,
            prior_b_path: None,
            prior_b: None,
            animation: None,
            playback: Playback::Paused,
            view,
            error: None,
            step_budget: 0.0,
        }
    }

    pub fn config(&self) -> &Config {
        &self.config
    }

    pub fn domain(&self) -> MechanismKind {
        self.domain
    }

    pub fn seed(&self) -> u64 {
        self.seed
    }

    pub fn mechanism(&self) -> Mechanism {
        self.mechanism
    }

    pub fn agent(&self) -> AgentKind {
        self.agent
    }

    pub fn episode(&self) -> Option<&Episode> {
        self.episode.as_ref()
    }

    pub fn prior(&self) -> Option<&LoadedPrior> {
        self.prior.as_ref()
    }

    /// Why the prior could not be loaded (not retried until [`Request::RetryPrior`]).
    pub fn prior_error(&self) -> Option<&Fault> {
        self.prior_error.as_ref()
    }

    /// The second prior's file, if one is compared.
    pub fn prior_b_path(&self) -> Option<&std::path::Path> {
        self.prior_b_path.as_deref()
    }

    pub fn prior_b(&self) -> Option<&LoadedPrior> {
        self.prior_b.as_ref()
    }

    /// The prior model's file for the current domain.
    pub fn prior_path(&self) -> &std::path::Path {
        &self.prior_path
    }

    pub fn animation(&self) -> Option<&Animation> {
        self.animation.as_ref()
    }

    pub fn playback(&self) -> Playback {
        self.playback
    }

    pub fn view(&self) -> &ViewState {
        &self.view
    }

    /// The fault shown until dismissed.
    pub fn error(&self) -> Option<&Fault> {
        self.error.as_ref()
    }

    /// Shows a fault; playback goes on.
    pub fn report(&mut self, fault: Fault) {
        self.error = Some(fault);
    }

    /// The prior could not be loaded or encoded: shown, and not retried until the user asks.
    pub fn prior_failed(&mut self, fault: Fault) {
        self.error = Some(fault.clone());
        self.prior_error = Some(fault);
    }

    /// Prior B, encoded from the same capture as the first.
    pub fn set_prior_b(&mut self, prior: LoadedPrior) {
        self.prior_b = Some(prior);
    }

    /// Prior B could not be loaded or encoded: shown, and the comparison dropped.
    pub fn prior_b_failed(&mut self, fault: Fault) {
        self.error = Some(fault);
        self.prior_b_path = None;
    }

    /// The scene entities now show the mechanism and style.
    pub fn scene_rebuilt(&mut self) {
        self.view.scene_dirty = false;
    }

    /// The maps' job for the current state is starting: a door slice that follows the best
    /// estimate moves to the shown test's radius (or angle) first.
    pub fn maps_started(&mut self) {
        self.view.heatmap_dirty = false;
        if self.view.slice_follows_best && self.domain == MechanismKind::Door {
            let best = self.shown_test().map(|t| t.result.action.params.clone());
            if let Some(p) = best {
                self.view.slice.fixed = match self.view.slice.radial {
                    super::heatmap::DoorRadial::Radius => p[2],
                    super::heatmap::DoorRadial::Q => p[1],
                };
            }
        }
    }

    /// The closed loop hands its finished stream episode on (the panel shows none meanwhile).
    pub fn take_episode(&mut self) -> Option<Episode> {
        self.episode.take()
    }

    pub fn speed(&self) -> f32 {
        SPEEDS[self.view.speed_index]
    }

    /// Applies one of the GUI's requests (the simulate system applies the queue in order).
    pub fn apply(&mut self, request: Request) {
        match request {
            Request::Load(domain, seed) => self.load(domain, seed),
            Request::SetAgent(a) if a != self.agent => {
                self.agent = a;
                self.reset();
            }
            Request::SetAgent(_) => {}
            Request::SetPriorPath(p) => {
                self.prior_path = p;
                self.prior = None;
                self.prior_error = None;
                self.reset();
            }
            Request::RetryPrior => {
                self.prior_error = None;
                self.error = None;
            }
            Request::TogglePlay => {
                self.playback = if self.playback == Playback::Running { Playback::Paused } else { Playback::Running };
            }
            Request::Step => {
                self.playback = Playback::Step;
                self.view.step = None;
            }
            Request::NextStep => self.run_exploration_step(),
            Request::FinishMove => self.complete_animation(),
            Request::PlayPhysics(n) => self.play_physics(n),
            Request::Reset => self.reset(),
            Request::Replay(k) => self.replay(k),
            Request::Scrub(k) => self.scrub(k),
            Request::ScrubBack => self.scrub(Some(self.shown_steps().saturating_sub(1))),
            Request::Faster => self.view.speed_index = (self.view.speed_index + 1).min(SPEEDS.len() - 1),
            Request::Slower => self.view.speed_index = self.view.speed_index.saturating_sub(1),
            Request::SetBeta(b) => {
                self.config.gp.beta = b;
                self.reset();
            }
            Request::Execute(a) => self.execute_user(a),
            Request::SetPriorB(p) => {
                // Both are encoded from the same capture: start over.
                self.prior_b_path = p;
                self.prior_b = None;
                self.prior = None;
                self.prior_error = None;
                self.reset();
            }
            Request::SetCandidates(n) => {
                self.config.search.candidates_evaluate = n;
                self.reset();
            }
            Request::ScrubPhysics(k) => self.view.physics_step = k,
            Request::SetSpeed(i) => self.view.speed_index = i.min(SPEEDS.len() - 1),
            Request::SetSlice { slice, follows_best } => {
                self.view.slice = slice;
                self.view.slice_follows_best = follows_best;
                self.view.heatmap_dirty = true;
            }
            Request::SetAnimateTests(on) => self.view.animate_tests = on,
            Request::SetFastForward(on) => self.view.fast_forward = on,
            Request::ShowTruth(on) => self.view.show_truth = on,
            Request::ShowTrueMap(on) => self.view.show_true_map = on,
            Request::SetRealistic(on) => {
                self.view.realistic = on;
                self.view.scene_dirty = true;
            }
            Request::TogglePanels => self.view.show_panels = !self.view.show_panels,
            Request::ToggleHelp => self.view.show_help = !self.view.show_help,
            // A background job, not a state change: the simulate system starts it.
            Request::Compare => {}
            Request::DismissError => self.error = None,
            // Shown like the episode's own errors; playback goes on (a failed screenshot is no reason to stop).
            Request::Report(fault) => self.error = Some(fault),
        }
    }

    /// Scrubs the history to "after k exploration actions" (None or the latest: live). The 3D
    /// view and the physics-step timeline follow: they show action k's own interaction.
    fn scrub(&mut self, k: Option<usize>) {
        let n = self.steps().len();
        self.view.step = k.filter(|&k| k < n);
        self.view.heatmap_dirty = true;
        if let Some(k) = self.view.step.filter(|&k| k > 0)
            && !self.is_animating()
        {
            self.show_interaction(k - 1);
        }
    }

    /// Exploration action i's interaction, simulated again at once for the 3D view and the
    /// timeline (the simulator is deterministic: the same frames as when it ran; not recorded).
    fn show_interaction(&mut self, i: usize) {
        let Some(action) = self.steps().get(i).map(|s| s.result.action.clone()) else { return };
        let shown = Interaction::new(&self.mechanism, &action, &self.config).and_then(|mut it| it.finish().map(|()| it));
        match shown {
            Ok(interaction) => {
                self.view.physics_step = None;
                self.animation = Some(Animation { interaction, purpose: Purpose::Replay, reported: true });
            }
            Err(e) => self.fail(e.into()),
        }
    }

    /// Switches to mechanism `seed` of `domain` and clears the episode.
    pub fn load(&mut self, domain: MechanismKind, seed: u64) {
        let domain_changed = domain != self.domain;
        if domain_changed {
            self.view.slice = Slice::default_for(domain, &self.config);
            self.prior_path = default_prior_path(domain);
        }
        self.domain = domain;
        self.seed = seed;
        self.mechanism = Mechanism::from_seed(domain, seed, &self.config);
        self.prior = None;
        self.prior_b = None;
        if domain_changed {
            self.prior_b_path = None;
        }
        self.prior_error = None;
        self.reset();
    }

    /// Clears the episode, keeping the mechanism and its prior.
    pub fn reset(&mut self) {
        self.episode = None;
        self.animation = None;
        self.view.step = None;
        self.playback = Playback::Paused;
        self.view.scene_dirty = true;
        self.view.heatmap_dirty = true;
        self.error = None;
    }

    /// Shows an episode someone else built (the closed loop's stream mechanism): its mechanism,
    /// agent and prior, playing.
    /// `prior` comes with the file it was read from (the panel shows it; nothing reloads it).
    pub fn install_episode(&mut self, seed: u64, episode: Episode, prior: Option<(LoadedPrior, PathBuf)>) {
        let (domain, agent) = (episode.session().mechanism.kind(), episode.session().kind);
        self.load(domain, seed);
        self.agent = agent;
        if let Some((_, path)) = &prior {
            self.prior_path = path.clone();
        }
        self.prior = prior.map(|(p, _)| p);
        self.episode = Some(episode);
        self.playback = Playback::Running;
    }

    /// Installs the encoded prior of the current mechanism (the episode restarts with it).
    pub fn set_prior(&mut self, prior: LoadedPrior) {
        self.prior = Some(prior);
        self.episode = None;
        self.view.heatmap_dirty = true;
    }

    /// The prior the agent uses (zero for agents without one).
    pub fn prior_mean(&self) -> Arc<dyn PriorMean> {
        match (&self.prior, self.agent.uses_prior()) {
            (Some(p), true) => p.mean.clone(),
            _ => Arc::new(ZeroPrior),
        }
    }

    pub fn waiting_for_prior(&self) -> bool {
        self.agent.uses_prior() && self.prior.is_none()
    }

    fn ensure_episode(&mut self) -> Result<&mut Episode, AgentError> {
        if self.episode.is_none() {
            let prior = self.agent.uses_prior().then(|| self.prior_mean());
            let session = Session::new(self.agent, self.mechanism, &self.config, prior, self.config.search.candidates_evaluate)?;
            let plan = Plan::for_agent(self.agent, self.config.protocol.max_interactions, self.config.protocol.cpp_t_steps);
            self.episode = Some(Episode::new(session, plan));
        }
        Ok(self.episode.as_mut().expect("just created"))
    }

    pub fn is_animating(&self) -> bool {
        self.animation.as_ref().is_some_and(|a| !a.interaction.is_done())
    }

    /// Starts animating the episode's next move; moves that are not animated (tests, unless
    /// `animate_tests`) run at once. Pauses when the episode has ended.
    pub fn start_move(&mut self) {
        if self.is_animating() || self.waiting_for_prior() {
            // Still encoding the context image (or the model failed to load, which the error
            // panel shows): keep the request pending.
            return;
        }
        self.view.step = None;
        loop {
            let animate_tests = self.view.animate_tests;
            let next = match self.ensure_episode() {
                Ok(e) => match e.next_move() {
                    Ok(m) => m.cloned(),
                    Err(e) => return self.fail(e.into()),
                },
                Err(e) => return self.fail(e.into()),
            };
            match next {
                None => {
                    self.playback = Playback::Paused;
                    return;
                }
                Some(Move::Test(a)) if !animate_tests => {
                    if let Err(e) = self.run_at_once(&a) {
                        return self.fail(e);
                    }
                }
                Some(m) => return self.animate(m.action(), Purpose::Move),
            }
        }
    }

    fn run_at_once(&mut self, action: &Action) -> Result<(), Fault> {
        let result = crate::sim::execute(&self.mechanism, action, &self.config)?;
        self.complete_move(result);
        Ok(())
    }

    fn fail(&mut self, e: Fault) {
        self.error = Some(e);
        self.playback = Playback::Paused;
    }

    /// Replays exploration action `k` in the 3D view (not recorded). Ignored while a move
    /// animates, so no step is ever dropped.
    pub fn replay(&mut self, k: usize) {
        if self.is_animating() {
            return;
        }
        if let Some(a) = self.steps().get(k).map(|s| s.result.action.clone()) {
            self.animate(&a, Purpose::Replay);
        }
    }

    /// Starts the user's action (ignored while a move animates or before the prior is ready).
    fn execute_user(&mut self, action: Action) {
        if self.is_animating() || self.waiting_for_prior() {
            return;
        }
        if let Err(e) = self.ensure_episode() {
            return self.fail(e.into());
        }
        if self.episode.as_ref().is_some_and(|e| e.pending().is_some()) {
            // A move was handed out but not animated yet: the user's action waits its turn.
            return;
        }
        self.view.step = None;
        self.animate(&action, Purpose::User);
    }

    fn animate(&mut self, action: &Action, purpose: Purpose) {
        match Interaction::new(&self.mechanism, action, &self.config) {
            Ok(interaction) => {
                self.view.physics_step = None;
                self.animation = Some(Animation { interaction, purpose, reported: false });
                self.error = None;
            }
            Err(e) => self.fail(e.into()),
        }
    }

    fn complete_move(&mut self, result: InteractionResult) {
        if let Some(e) = self.episode.as_mut()
            && let Err(err) = e.complete(result)
        {
            self.fail(err.into());
        }
        self.view.heatmap_dirty = true;
    }

    fn finish_animation(&mut self, result: InteractionResult) {
        match self.animation.as_ref().map(|a| a.purpose) {
            Some(Purpose::Move) => self.complete_move(result),
            Some(Purpose::User) => {
                if let Some(e) = self.episode.as_mut()
                    && let Err(err) = e.observe_user(result)
                {
                    self.fail(err.into());
                }
                self.view.heatmap_dirty = true;
            }
            Some(Purpose::Replay) | None => {}
        }
        if self.playback == Playback::Step {
            self.playback = Playback::Paused;
        }
    }

    /// Advances the animation by the physics steps that `dt` seconds of real time cover at
    /// the current speed, and starts the next move when playback asks for one.
    pub fn advance(&mut self, dt: f32) {
        if self.playback == Playback::Paused {
            return;
        }
        if !self.is_animating() {
            self.start_move();
            return;
        }
        let hz = (1.0 / self.config.physics.dt) as f32;
        // At most a tenth of a second of real time per frame, so a slow frame never snowballs.
        self.step_budget += dt.min(0.1) * hz * self.speed();
        let budget = self.step_budget.floor() as usize;
        self.step_budget -= budget as f32;
        self.run_physics(Some(budget));
    }

    /// Runs the animated interaction to its end at once (headless mode).
    pub fn complete_animation(&mut self) {
        self.run_physics(None);
    }

    /// Up to `budget` physics steps of the animation (None: to its end); hands a finished
    /// interaction's result to the episode.
    fn run_physics(&mut self, budget: Option<usize>) {
        let Some(anim) = self.animation.as_mut().filter(|a| !a.reported) else { return };
        let mut left = budget.unwrap_or(usize::MAX);
        let mut failed = None;
        while left > 0 && !anim.interaction.is_done() {
            left -= 1;
            if let Err(e) = anim.interaction.step() {
                failed = Some(e);
                break;
            }
        }
        if let Some(e) = failed {
            self.animation = None;
            return self.fail(e.into());
        }
        if anim.interaction.is_done() {
            self.step_budget = 0.0;
            anim.reported = true;
            if let Some(r) = anim.interaction.result() {
                self.finish_animation(r);
            }
        }
    }

    /// Recording (`Request::PlayPhysics`): `physics_steps` more steps of the animation, or the
    /// next move when none is animating.
    fn play_physics(&mut self, physics_steps: usize) {
        if self.is_animating() {
            self.run_physics(Some(physics_steps));
        } else if self.goes_on() {
            self.start_move();
        }
    }

    /// `Request::NextStep`: moves until one more exploration action is done or the episode ends.
    fn run_exploration_step(&mut self) {
        let target = self.steps().len() + 1;
        while self.goes_on() && self.steps().len() < target {
            self.start_move();
            if !self.is_animating() {
                break;
            }
            self.complete_animation();
        }
    }

    /// Whether the episode can go on: no fault and no outcome yet.
    pub fn goes_on(&self) -> bool {
        self.error.is_none() && self.outcome().is_none()
    }

    /// Whether there is more to play: the episode goes on, or its last move is still animating.
    pub fn playing(&self) -> bool {
        self.error.is_none() && (self.outcome().is_none() || self.is_animating())
    }

    /// The exploration actions executed so far.
    pub fn steps(&self) -> &[StepRecord] {
        self.episode.as_ref().map(|e| e.session().steps.as_slice()).unwrap_or(&[])
    }

    /// The best-estimate tests executed so far.
    pub fn tests(&self) -> &[TestRecord] {
        self.episode.as_ref().map(|e| e.session().tests.as_slice()).unwrap_or(&[])
    }

    /// The episode's outcome once it has stopped (the same as `evaluate`'s).
    pub fn outcome(&self) -> Option<&EvalOutcome> {
        self.episode.as_ref().and_then(|e| e.outcome())
    }

    /// Exploration actions shown: all, or the first k when scrubbed.
    pub fn shown_steps(&self) -> usize {
        self.view.step.unwrap_or(usize::MAX).min(self.steps().len())
    }

    /// The best-estimate test after the shown number of exploration actions, if one ran.
    pub fn shown_test(&self) -> Option<&TestRecord> {
        self.test_after(self.shown_steps())
    }

    /// The best-estimate test after `k` exploration actions, if one ran.
    pub fn test_after(&self, k: usize) -> Option<&TestRecord> {
        self.tests().iter().rev().find(|t| t.after == k)
    }

    /// The agent's GP after the shown number of exploration actions: borrowed when that is
    /// the latest step (every hover frame of the map probe), rebuilt when scrubbed back.
    /// What the agent believed at the shown step: its GP, the GP's prior mean and its
    /// acquisition (the maps' GP mean and fourth map).
    pub fn shown_view(&self) -> Result<BeliefView, AgentError> {
        match &self.episode {
            Some(e) if self.shown_steps() == e.session().steps.len() => Ok(e.session().view()),
            Some(e) => e.session().view_after(self.shown_steps()),
            None => BeliefView::at_start(self.agent, PolicyType::matched(self.domain), &self.config, self.prior_mean()),
        }
    }

    pub fn shown_gp(&self) -> Result<std::borrow::Cow<'_, Gp>, AgentError> {
        use std::borrow::Cow;
        match &self.episode {
            Some(e) if self.shown_steps() == e.session().steps.len() => Ok(Cow::Borrowed(e.session().gp())),
            Some(e) => e.session().gp_after(self.shown_steps()).map(Cow::Owned),
            None => self.shown_view().map(|v| Cow::Owned(v.gp)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::episode::evaluate_mechanism;
    use crate::episode::testing::{Wavy, wavy_for};

    /// Drives the explorer as a user pressing "step" until the episode ends.
    fn explore(c: &Config, domain: MechanismKind, seed: u64, agent: AgentKind, animate_tests: bool) -> EvalOutcome {
        let mut s = ExplorerState::new(c.clone(), domain, seed, agent);
        s.view.animate_tests = animate_tests;
        if agent.uses_prior() {
            s.set_prior(LoadedPrior {
                mean: wavy_for(agent, domain),
                keypoints: vec![],
                top: vec![],
                provenance: String::new(),
                members: 1,
            });
        }
        for _ in 0..10 * c.protocol.max_interactions + 10 {
            s.apply(Request::Step);
            s.start_move();
            s.complete_animation();
            assert!(s.error.is_none(), "{:?}", s.error);
            if let Some(o) = s.outcome() {
                return o.clone();
            }
        }
        panic!("the explorer's episode never ended");
    }

    #[test]
    fn the_explorer_counts_as_evaluate_does_for_every_agent() {
        let mut c = Config::default();
        c.protocol.max_interactions = 12;
        c.protocol.cpp_t_steps = 4;
        c.search.candidates_evaluate = 150;
        for domain in [MechanismKind::Slider, MechanismKind::Door] {
            for agent in AGENTS {
                for seed in 0..20 {
                    let m = Mechanism::from_seed(domain, 1_000 + seed, &c);
                    let prior = agent.uses_prior().then(|| wavy_for(agent, domain));
                    let s = Session::new(agent, m, &c, prior, c.search.candidates_evaluate).unwrap();
                    let want = evaluate_mechanism(s, c.protocol.cpp_t_steps).unwrap();
                    let got = explore(&c, domain, 1_000 + seed, agent, seed % 2 == 0);
                    assert_eq!(got, want, "{domain} {} seed {seed}", agent.name());
                }
            }
        }
    }

    #[test]
    fn a_second_prior_is_encoded_again_for_each_mechanism_and_dropped_with_its_domain() {
        let c = Config::default();
        let mut s = ExplorerState::new(c, MechanismKind::Slider, 3, AgentKind::Cpp);
        s.set_prior(LoadedPrior { mean: Arc::new(Wavy), keypoints: vec![], top: vec![], provenance: String::new(), members: 1 });
        s.apply(Request::SetPriorB(Some("b.safetensors".into())));
        assert!(s.prior.is_none() && s.prior_b.is_none(), "both are encoded again from one capture");
        s.prior_b = Some(LoadedPrior { mean: Arc::new(Wavy), keypoints: vec![], top: vec![], provenance: String::new(), members: 1 });
        s.apply(Request::Load(MechanismKind::Slider, 4));
        assert!(s.prior_b.is_none() && s.prior_b_path.is_some(), "a new mechanism needs a new encoding, same prior B");
        s.apply(Request::Load(MechanismKind::Door, 4));
        assert!(s.prior_b_path.is_none(), "a slider prior cannot compare on doors");
    }

    #[test]
    fn playback_requests_do_what_they_say() {
        let c = Config::default();
        let mut s = ExplorerState::new(c, MechanismKind::Slider, 3, AgentKind::GpUcb);
        s.apply(Request::TogglePlay);
        assert_eq!(s.playback, Playback::Running);
        s.apply(Request::TogglePlay);
        assert_eq!(s.playback, Playback::Paused);
        s.advance(0.05);
        assert!(s.animation.is_none(), "paused: nothing starts");
        s.apply(Request::Step);
        s.advance(0.05);
        assert!(s.is_animating(), "a step request starts the next move");
        s.complete_animation();
        assert_eq!(s.playback, Playback::Paused, "a step ends paused");
        assert_eq!(s.tests().len(), 1, "the first move is the zero-shot test");
        s.apply(Request::Replay(0));
        assert_eq!(s.animation.as_ref().unwrap().purpose, Purpose::Move, "nothing to replay before an exploration action");
        s.complete_animation();
        assert_eq!(s.tests().len(), 1, "a finished move is handed on once");
        // The user's own action on a map: executed, recorded as theirs, and the episode goes on.
        let mine = Action::new(PolicyType::Prismatic, vec![-1.0, 0.2], &s.config.actions).unwrap();
        s.apply(Request::Execute(mine.clone()));
        assert_eq!(s.animation.as_ref().unwrap().purpose, Purpose::User);
        s.complete_animation();
        assert!(s.steps().len() == 1 && s.steps()[0].by_user && s.steps()[0].result.action == mine);
        assert_eq!(s.shown_gp().unwrap().len(), 1, "the user's action is GP data");
        s.apply(Request::Step);
        s.start_move();
        assert!(matches!(s.episode.as_ref().unwrap().pending(), Some(Move::Test(_))), "then the best estimate is tested");
    }

    /// What the panels and keys used to write directly now arrives as requests; the queue is
    /// applied in order, and a reported fault is shown without stopping playback.
    #[test]
    fn view_requests_change_only_the_view() {
        use super::super::requests::Requests;
        let c = Config::default();
        let mut s = ExplorerState::new(c.clone(), MechanismKind::Door, 3, AgentKind::GpUcb);
        s.view.heatmap_dirty = false;
        s.playback = Playback::Running;
        let slice = Slice { fixed: 0.5, ..s.view.slice };
        let mut queue = Requests::default();
        for r in [
            Request::SetSpeed(99),
            Request::SetSlice { slice, follows_best: false },
            Request::ToggleHelp,
            Request::ShowTruth(true),
            Request::SetAnimateTests(false),
            Request::ScrubPhysics(Some(7)),
            Request::Report(Fault::Screenshots(Arc::new(std::io::Error::other("disk full")))),
        ] {
            queue.push(r);
        }
        for r in queue.take() {
            s.apply(r);
        }
        assert!(queue.take().is_empty(), "the queue is drained");
        assert_eq!(s.view.speed_index, SPEEDS.len() - 1, "an out-of-range speed is clamped");
        assert!(s.view.heatmap_dirty && s.view.slice.fixed == 0.5 && !s.view.slice_follows_best);
        assert!(s.view.show_help && s.view.show_truth && !s.view.animate_tests);
        assert_eq!(s.view.physics_step, Some(7));
        assert!(s.error.is_some() && s.playback == Playback::Running, "shown, playback goes on");
        assert!(s.episode.is_none() && s.steps().is_empty(), "no request here touches the episode");
        s.apply(Request::DismissError);
        assert!(s.error.is_none());
    }

    /// Headless mode presses N (`NextStep`) and, in the closed loop, End (`FinishMove`): the
    /// same episode as `evaluate`'s, one exploration action per press.
    #[test]
    fn the_next_step_and_finish_requests_run_the_episode_at_once() {
        let mut c = Config::default();
        c.protocol.max_interactions = 8;
        let (domain, seed) = (MechanismKind::Door, 1_000_003);
        let mut s = ExplorerState::new(c.clone(), domain, seed, AgentKind::GpUcb);
        s.apply(Request::NextStep);
        assert_eq!(s.steps().len(), 1, "one exploration action (and the zero-shot test before it)");
        assert!(!s.is_animating() && s.goes_on());
        for _ in 0..20 {
            s.apply(Request::NextStep);
        }
        assert!(!s.goes_on(), "the episode ended; further presses do nothing");
        let session =
            Session::new(AgentKind::GpUcb, Mechanism::from_seed(domain, seed, &c), &c, None, c.search.candidates_evaluate).unwrap();
        assert_eq!(s.outcome(), Some(&evaluate_mechanism(session, c.protocol.cpp_t_steps).unwrap()));
        s.apply(Request::Reset);
        s.apply(Request::Step);
        s.advance(0.01);
        assert!(s.is_animating());
        s.apply(Request::FinishMove);
        assert!(!s.is_animating() && s.tests().len() == 1, "the animated move ran to its end and was handed on");
        s.apply(Request::PlayPhysics(5));
        let frames = s.animation.as_ref().map(|a| a.interaction.frames().len());
        assert!(s.is_animating() && frames == Some(1), "the next move starts; its physics waits for the next chunk");
        s.apply(Request::PlayPhysics(5));
        assert_eq!(s.animation.as_ref().map(|a| a.interaction.frames().len()), Some(6), "five physics steps");
    }

    #[test]
    fn scrubbing_the_history_shows_that_steps_interaction() {
        let mut s = ExplorerState::new(Config::default(), MechanismKind::Slider, 3, AgentKind::GpUcb);
        while s.steps().len() < 3 {
            s.start_move();
            s.complete_animation();
        }
        s.apply(Request::Scrub(Some(2)));
        let anim = s.animation.as_ref().unwrap();
        assert_eq!(anim.purpose, Purpose::Replay);
        assert_eq!(anim.interaction.result().as_ref(), Some(&s.steps()[1].result), "action 2's own interaction, frame for frame");
        assert_eq!(anim.interaction.frames().len(), s.steps()[1].result.steps + 1);
        assert_eq!(s.steps().len(), 3, "scrubbing records nothing");
        s.start_move();
        assert!(s.is_animating(), "the episode goes on from the live state");
    }
}
