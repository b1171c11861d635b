//! What the GUI and the keys ask of the explorer: [`Request`]s in a queue of their own
//! ([`Requests`]), applied once per frame by the simulate system before physics advances. The
//! panels and the input systems read [`super::state::ExplorerState`] only (`Res`), so the rule
//! "the GUI never mutates the state" holds by construction (rapier testbed style).

use super::fault::Fault;
use super::heatmap::Slice;
use crate::action::Action;
use crate::agent::AgentKind;
use crate::mechanism::MechanismKind;
use bevy::prelude::*;
use std::path::PathBuf;

/// One thing the user asked for.
#[derive(Debug, Clone)]
pub enum Request {
    /// Closed loop: run each stream mechanism's episode at once (true) or animated.
    SetFastForward(bool),
    Load(MechanismKind, u64),
    SetAgent(AgentKind),
    SetPriorPath(PathBuf),
    /// The prior failed to load or encode: retry.
    RetryPrior,
    TogglePlay,
    Step,
    /// Runs moves at once (no animation) until one more exploration action is done or the
    /// episode ends: the N key, and headless mode's step.
    NextStep,
    /// Runs the animated move to its end at once (the End key; headless closed loop).
    FinishMove,
    /// `n` more physics steps of the animated move, or the next move when none animates (the
    /// headless recorder's frame: a fixed stretch of simulated time).
    PlayPhysics(usize),
    Reset,
    /// Replays the k-th exploration action (0-based) in the 3D view.
    Replay(usize),
    /// Shows the state after k exploration actions (None: live).
    Scrub(Option<usize>),
    ScrubBack,
    /// Scrubs the animated (or last) interaction to this physics step (None: its end).
    ScrubPhysics(Option<usize>),
    Faster,
    Slower,
    SetSpeed(usize),
    SetBeta(f64),
    SetCandidates(usize),
    /// Executes an action the user picked on a map; it becomes GP data, marked as the user's.
    Execute(Action),
    /// A second prior to show beside the first (None: none).
    SetPriorB(Option<PathBuf>),
    /// The maps' slice; `follows_best`: a door slice keeps following the best estimate.
    SetSlice {
        slice: Slice,
        follows_best: bool,
    },
    SetAnimateTests(bool),
    ShowTruth(bool),
    ShowTrueMap(bool),
    /// The 3D view's style: realistic (true) or the reference's flat shading.
    SetRealistic(bool),
    TogglePanels,
    ToggleHelp,
    /// Closes the error window.
    DismissError,
    /// Runs GP-UCB (fixed and fitted), Random and, with prior B, CPP on the shown mechanism in
    /// the background, for the convergence plot.
    Compare,
    /// Something the panels or the input ran into (a recording, a screenshot, a comparison run).
    Report(Fault),
}

/// The queue the panels and keys push to (a resource of its own, apart from the state).
#[derive(Resource, Default, Debug)]
pub struct Requests(Vec<Request>);

impl Requests {
    pub fn push(&mut self, request: Request) {
        self.0.push(request);
    }

    /// The requests in the order they were made, leaving the queue empty.
    pub fn take(&mut self) -> Vec<Request> {
        std::mem::take(&mut self.0)
    }
}
