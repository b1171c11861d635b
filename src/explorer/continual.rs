//! `explore --continual`: the closed loop of [`crate::experiment::continual`] live. The same
//! [`Loop`] as `articulate continual` chooses each stream mechanism's agent and prior, finishes
//! its episode and records it; the explorer only animates the episode (or runs it at once in
//! fast-forward), runs each retrain and evaluation on a thread of its own, and swaps the new
//! prior in between mechanisms, never during one. Its output folder is the batch run's: the
//! same files, byte for byte, and either can resume the other.

use super::fault::Fault;
use super::requests::Requests;
use super::state::{ExplorerState, LoadedPrior};
use crate::experiment::ExperimentError;
use crate::experiment::continual::{CurvePoint, Evaluation, Loop};
use crate::prior::PriorModel;
use bevy::prelude::*;
use bevy_egui::egui;
use std::sync::mpsc::{Receiver, TryRecvError, channel};

/// What the loop is doing.
enum Phase {
    /// A resumed folder whose last block has no retrain yet: retrain after this many first.
    Retrain(usize),
    /// Stream mechanism i's episode is shown (installed when `installed` is false).
    Stream {
        index: usize,
        installed: bool,
    },
    Training {
        mechanisms: usize,
        rx: Receiver<Message>,
    },
    Evaluating {
        mechanisms: usize,
        rx: Receiver<Message>,
    },
    Done,
}

enum Message {
    Epoch(usize),
    Trained(Result<f64, ExperimentError>),
    Evaluated(Result<Evaluation, ExperimentError>),
}

/// The loop and its current phase (not `Send`: the loop holds its own context renderer).
pub struct ContinualDriver {
    lp: Loop,
    phase: Phase,
    net: Option<PriorModel>,
}

/// What the panel shows (the driver writes it every frame).
#[derive(Resource, Default, Clone)]
pub struct ContinualView {
    pub line: String,
    /// Of the current retrain (0 … 1), when one runs.
    pub progress: Option<f32>,
    pub curve: Vec<CurvePoint>,
    pub gp_ucb_median: Option<f64>,
    pub error: Option<Fault>,
}

/// Why the closed loop stopped (shown in its panel, and headless mode's error).
#[derive(Debug, thiserror::Error)]
pub enum ContinualFault {
    #[error("cannot open the closed loop: {0}")]
    Open(ExperimentError),
    #[error("the closed loop stopped: {0}")]
    Loop(#[from] ExperimentError),
    #[error("the closed loop stopped: encoding a stream mechanism's image: {0}")]
    Encode(#[from] crate::prior::PriorError),
    #[error("the closed loop stopped: a worker thread ended without its result")]
    WorkerLost,
    #[error("the closed loop stopped: the stream episode vanished")]
    EpisodeLost,
    #[error("the closed loop did not start (its plugin recorded no reason)")]
    NotStarted,
}

impl ContinualDriver {
    /// The loop resumed from its output folder: the first missing stream mechanism is next.
    pub fn new(lp: Loop) -> Result<(Self, ContinualView), crate::experiment::ExperimentError> {
        let (done, n) = (lp.done(), lp.exp.mechanisms);
        let cap = lp.config.protocol.max_interactions;
        // What is on disk only: the curve so far and GP-UCB's line once a batch run measured it.
        let curve = lp.exp.retrain_points().into_iter().filter(|&m| m <= done).filter_map(|m| lp.evaluation_on_disk(m));
        let view = ContinualView {
            curve: curve.map(|e| e.point(&lp.stream, lp.exp.retrain_every, cap)).collect(),
            gp_ucb_median: lp.baseline_on_disk().map(|o| crate::experiment::Summary::of(&o, cap).median),
            ..default()
        };
        // The retrain the next mechanism (or the end) needs: the end's, or the next block's start.
        let needed = lp.exp.prior_needed(done);
        let missing = needed > 0 && !lp.layout.checkpoint(lp.domain, needed).exists();
        let (phase, net) = match (missing, done >= n) {
            (true, _) => (Phase::Retrain(needed), None),
            (false, true) => (Phase::Done, None),
            (false, false) => (Phase::Stream { index: done, installed: false }, lp.prior_model(needed)?),
        };
        Ok((ContinualDriver { lp, phase, net }, view))
    }

    fn install(&mut self, index: usize, state: &mut ExplorerState) -> Result<(), ContinualFault> {
        let image = self.lp.context_image(index)?;
        let policy = crate::action::PolicyType::matched(self.lp.domain);
        let loaded = match &self.net {
            None => None,
            Some(model) => {
                let encoded = model.encode(policy, &image, &self.lp.config)?;
                let provenance = format!("closed loop: trained on stream mechanisms 0-{}", self.lp.prior_from(index).saturating_sub(1));
                Some(LoadedPrior::new(encoded, provenance, policy, &self.lp.config))
            }
        };
        let episode = self.lp.rules().episode(index, loaded.as_ref().map(|l| l.mean.clone()))?;
        let path = self.lp.layout.checkpoint(self.lp.domain, self.lp.prior_from(index));
        state.install_episode(self.lp.mechanism(index).seed, episode, loaded.map(|l| (l, path)));
        Ok(())
    }

    /// One frame of the loop.
    fn tick(&mut self, state: &mut ExplorerState, view: &mut ContinualView) -> Result<(), ContinualFault> {
        let (k, n) = (self.lp.exp.retrain_every, self.lp.exp.mechanisms);
        match &mut self.phase {
            Phase::Retrain(m) => {
                let m = *m;
                self.start_training(m)?;
            }
            Phase::Stream { index, installed } => {
                let i = *index;
                if !*installed || state.episode().is_none() {
                    self.install(i, state)?;
                    self.phase = Phase::Stream { index: i, installed: true };
                }
                if state.view().fast_forward {
                    while state.error().is_none() && state.outcome().is_none() {
                        state.start_move();
                        state.complete_animation();
                    }
                }
                view.line = format!("mechanism {} of {n} · prior from {} · {}", i + 1, self.lp.prior_from(i), state.agent().name());
                view.progress = None;
                if state.outcome().is_none() || state.is_animating() {
                    return Ok(());
                }
                let episode = state.take_episode().ok_or(ContinualFault::EpisodeLost)?;
                let record = self.lp.rules().finish(i, episode)?;
                self.lp.record(record)?;
                let next = i + 1;
                if self.lp.exp.retrains_after(next) {
                    self.start_training(next)?;
                } else {
                    self.phase = Phase::Stream { index: next, installed: false };
                }
            }
            Phase::Training { mechanisms, rx } => {
                let m = *mechanisms;
                let epochs = self.lp.config.training.epochs;
                while let Some(msg) = next_message(rx)? {
                    match msg {
                        Message::Epoch(e) => {
                            view.line =
                                format!("mechanism {m} of {n} · prior from {} · retraining epoch {e}/{epochs}", self.lp.prior_from(m - 1));
                            view.progress = Some(e as f32 / epochs.max(1) as f32);
                        }
                        Message::Trained(Ok(seconds)) => return self.start_evaluation(m, seconds),
                        Message::Trained(Err(e)) | Message::Evaluated(Err(e)) => return Err(e.into()),
                        Message::Evaluated(Ok(_)) => {}
                    }
                }
            }
            Phase::Evaluating { mechanisms, rx } => {
                let m = *mechanisms;
                view.line = format!("prior of {m} mechanisms: evaluating on {} novel ones", self.lp.exp.n);
                view.progress = None;
                if let Some(msg) = next_message(rx)? {
                    match msg {
                        Message::Evaluated(Ok(e)) => {
                            let cap = self.lp.config.protocol.max_interactions;
                            view.curve.push(e.point(&self.lp.stream, k, cap));
                            self.net = self.lp.prior_model(m)?;
                            self.phase = if m >= n { Phase::Done } else { Phase::Stream { index: m, installed: false } };
                        }
                        Message::Evaluated(Err(e)) | Message::Trained(Err(e)) => return Err(e.into()),
                        _ => {}
                    }
                }
            }
            Phase::Done => view.line = format!("done: {n} mechanisms, results in {}", self.lp.layout.run.out().display()),
        }
        Ok(())
    }

    /// Prepares the retrain here (the dataset's images need the renderer) and runs it on a thread.
    fn start_training(&mut self, mechanisms: usize) -> Result<(), ContinualFault> {
        let (tx, rx) = channel();
        match self.lp.retrain_job(mechanisms)? {
            None => tx.send(Message::Trained(Ok(0.0))).map_err(|_| ContinualFault::WorkerLost)?,
            Some(job) => {
                std::thread::spawn(move || {
                    let progress = tx.clone();
                    let done = job.run(&mut |e| {
                        let _ = progress.send(Message::Epoch(e.epoch));
                    });
                    let _ = tx.send(Message::Trained(done));
                });
            }
        }
        self.phase = Phase::Training { mechanisms, rx };
        Ok(())
    }

    fn start_evaluation(&mut self, mechanisms: usize, train_seconds: f64) -> Result<(), ContinualFault> {
        let (tx, rx) = channel();
        match self.lp.evaluation_job(mechanisms, train_seconds)? {
            Ok(e) => tx.send(Message::Evaluated(Ok(e))).map_err(|_| ContinualFault::WorkerLost)?,
            Err(job) => {
                std::thread::spawn(move || {
                    let _ = tx.send(Message::Evaluated(job.run()));
                });
            }
        }
        self.phase = Phase::Evaluating { mechanisms, rx };
        Ok(())
    }

    pub fn is_done(&self) -> bool {
        matches!(self.phase, Phase::Done)
    }

    pub fn mechanisms_done(&self) -> usize {
        self.lp.done()
    }
}

/// The worker's next message, if one came; a worker gone without its result is a fault.
fn next_message(rx: &Receiver<Message>) -> Result<Option<Message>, ContinualFault> {
    match rx.try_recv() {
        Ok(msg) => Ok(Some(msg)),
        Err(TryRecvError::Empty) => Ok(None),
        Err(TryRecvError::Disconnected) => Err(ContinualFault::WorkerLost),
    }
}

/// Advances the loop after the frame's simulation; a failure stops it and is shown.
pub fn continual_system(driver: Option<NonSendMut<ContinualDriver>>, mut state: ResMut<ExplorerState>, mut view: ResMut<ContinualView>) {
    let Some(mut driver) = driver.filter(|_| view.error.is_none()) else { return };
    if let Err(e) = driver.tick(&mut state, &mut view) {
        tracing::error!("{e}");
        view.error = Some(Fault::Continual(std::sync::Arc::new(e)));
    }
}

/// The closed-loop panel: where the loop is, the retrain's progress, fast-forward, and the
/// learning curve (CPP's median interactions on the novel mechanisms, zero-shot success).
pub fn continual_panel(ctx: &egui::Context, view: &ContinualView, fast_forward: bool, requests: &mut Requests) {
    // Bottom left of the 3D view, clear of the mechanism (which the camera centres).
    let window = egui::Window::new("Closed loop").anchor(egui::Align2::LEFT_BOTTOM, [300.0, -8.0]).default_width(330.0);
    window.show(ctx, |ui| {
        ui.label(&view.line);
        if let Some(p) = view.progress {
            ui.add(egui::ProgressBar::new(p).show_percentage());
        }
        let mut ff = fast_forward;
        if ui.checkbox(&mut ff, "fast-forward (no animation)").changed() {
            requests.push(super::requests::Request::SetFastForward(ff));
        }
        if let Some(e) = &view.error {
            ui.colored_label(egui::Color32::from_rgb(230, 80, 80), e.to_string());
        }
        curve_plot(ui, view);
    });
}

/// CPP's median interactions to success (red, left axis 0–100) and NN-only's success rate
/// (purple, 0–100 %) after each retrain, against mechanisms met; GP-UCB's median dashed.
fn curve_plot(ui: &mut egui::Ui, view: &ContinualView) {
    let (rect, _) = ui.allocate_exact_size(egui::vec2(320.0, 120.0), egui::Sense::hover());
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, 2.0, egui::Color32::from_gray(30));
    let x_max = view.curve.last().map(|p| p.mechanisms as f32).unwrap_or(10.0).max(10.0);
    let at = |x: f32, y: f32| {
        egui::pos2(rect.left() + 8.0 + (rect.width() - 16.0) * x / x_max, rect.bottom() - 8.0 - (rect.height() - 24.0) * y)
    };
    if let Some(g) = view.gp_ucb_median {
        let y = (g / 100.0) as f32;
        painter.line_segment([at(0.0, y), at(x_max, y)], egui::Stroke::new(1.0, egui::Color32::from_rgb(44, 160, 44)));
    }
    let line = |values: Vec<egui::Pos2>, colour| {
        painter.add(egui::Shape::line(values.clone(), egui::Stroke::new(2.0, colour)));
        for p in values {
            painter.circle_filled(p, 3.0, colour);
        }
    };
    line(view.curve.iter().map(|p| at(p.mechanisms as f32, (p.cpp_median / 100.0) as f32)).collect(), egui::Color32::from_rgb(214, 39, 40));
    line(
        view.curve.iter().map(|p| at(p.mechanisms as f32, p.nn_only_success_rate as f32)).collect(),
        egui::Color32::from_rgb(160, 110, 220),
    );
    let legend = "red: CPP interactions (0-100) · purple: NN-only success · green: GP-UCB";
    painter.text(
        rect.left_top() + egui::vec2(6.0, 4.0),
        egui::Align2::LEFT_TOP,
        legend,
        egui::FontId::proportional(10.0),
        egui::Color32::LIGHT_GRAY,
    );
}
