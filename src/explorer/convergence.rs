//! The convergence plot: regret of each executed exploration action and of the best-estimate
//! test against the step, with the success line, and on request the same mechanism under
//! GP-UCB and Random (run in the background through the same [`Episode`]).

use super::fault::Fault;
use super::state::ExplorerState;
use crate::agent::{AgentKind, Session};
use crate::config::Config;
use crate::episode::{Episode, Plan};
use crate::gp::PriorMean;
use crate::mechanism::Mechanism;
use bevy::prelude::*;
use bevy::tasks::{AsyncComputeTaskPool, Task};
use bevy_egui::egui;
use std::sync::Arc;

/// Best-estimate regret after k exploration actions, for one agent on one mechanism.
#[derive(Debug, Clone)]
pub struct Curve {
    pub agent: AgentKind,
    pub label: String,
    pub points: Vec<(usize, f64)>,
}

/// Reference curves for the shown mechanism, or the job computing them.
#[derive(Resource, Default)]
pub struct Comparison {
    pub mechanism: Option<Mechanism>,
    pub task: Option<Task<Result<Vec<Curve>, Fault>>>,
    pub curves: Vec<Curve>,
}

impl Comparison {
    /// Starts GP-UCB (fixed and fitted kernel) and Random episodes on `mechanism` in the
    /// background, and CPP with the comparison prior B when one is given.
    pub fn start(&mut self, mechanism: Mechanism, config: &Config, prior_b: Option<Arc<dyn PriorMean>>) {
        let config = config.clone();
        self.mechanism = Some(mechanism);
        self.curves.clear();
        self.task = Some(AsyncComputeTaskPool::get().spawn(async move {
            let mut runs: Vec<(AgentKind, Option<Arc<dyn PriorMean>>)> =
                vec![(AgentKind::GpUcb, None), (AgentKind::GpUcbFitted, None), (AgentKind::Random, None)];
            if let Some(b) = prior_b {
                runs.push((AgentKind::Cpp, Some(b)));
            }
            runs.into_iter().map(|(agent, prior)| reference(agent, prior, mechanism, &config)).collect()
        }));
    }

    /// Picks up finished curves; forgets them when the mechanism changed.
    pub fn poll(&mut self, shown: Mechanism) -> Option<Fault> {
        if self.mechanism.is_some_and(|m| m != shown) {
            *self = Comparison::default();
        }
        let done = self.task.as_mut().and_then(bevy::tasks::futures::check_ready)?;
        self.task = None;
        match done {
            Ok(curves) => {
                self.curves = curves;
                None
            }
            Err(e) => Some(e),
        }
    }
}

fn reference(agent: AgentKind, prior: Option<Arc<dyn PriorMean>>, mechanism: Mechanism, config: &Config) -> Result<Curve, Fault> {
    let label = if prior.is_some() { format!("{} (prior B)", agent.name()) } else { agent.name().to_string() };
    let fault = |e| Fault::Comparison { agent: agent.name(), cause: Arc::new(e) };
    let session = Session::new(agent, mechanism, config, prior, config.search.candidates_evaluate).map_err(fault)?;
    let mut episode = Episode::new(session, Plan::UntilSuccess { cap: config.protocol.max_interactions });
    episode.run().map_err(fault)?;
    Ok(Curve { agent, label, points: test_points(&episode.session().tests) })
}

fn test_points(tests: &[crate::agent::TestRecord]) -> Vec<(usize, f64)> {
    tests.iter().map(|t| (t.after, t.result.regret)).collect()
}

/// A colour-blind-safe colour per series (Okabe–Ito): the shown agent (None), GP-UCB,
/// Random, the fitted GP-UCB, and CPP with prior B.
pub fn colour(agent: Option<AgentKind>) -> egui::Color32 {
    match agent {
        None => egui::Color32::from_rgb(230, 159, 0),
        Some(AgentKind::GpUcb) => egui::Color32::from_rgb(86, 180, 233),
        Some(AgentKind::Random) => egui::Color32::from_rgb(204, 121, 167),
        Some(AgentKind::GpUcbFitted) => egui::Color32::from_rgb(0, 158, 115),
        Some(_) => egui::Color32::from_rgb(0, 114, 178),
    }
}

/// Draws the plot (regret on [0, 1] against exploration actions) into `ui`.
pub fn plot(ui: &mut egui::Ui, state: &ExplorerState, comparison: &Comparison) {
    ui.small(format!("regret against exploration actions · line: {}'s best estimate · dots: executed actions", state.agent().name()));
    let size = egui::vec2(ui.available_width().min(400.0), 110.0);
    let (rect, _) = ui.allocate_exact_size(size, egui::Sense::hover());
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, 2.0, egui::Color32::from_gray(24));
    let plot = rect.shrink2(egui::vec2(24.0, 10.0));
    let tests = test_points(state.tests());
    let longest = comparison.curves.iter().flat_map(|c| c.points.last().map(|p| p.0)).max().unwrap_or(0);
    let x_max = state.steps().len().max(longest).max(5) as f32;
    let to_screen = |k: f32, r: f64| {
        let y = r.clamp(0.0, 1.0) as f32;
        egui::pos2(plot.left() + plot.width() * k / x_max, plot.bottom() - plot.height() * y)
    };
    let faint = egui::Color32::from_gray(90);
    let font = egui::FontId::proportional(10.0);
    for r in [0.0, 0.5, 1.0] {
        painter.text(to_screen(0.0, r) - egui::vec2(4.0, 0.0), egui::Align2::RIGHT_CENTER, format!("{r}"), font.clone(), faint);
    }
    let success = state.config().protocol.success_regret;
    painter
        .line_segment([to_screen(0.0, success), to_screen(x_max, success)], egui::Stroke::new(1.0, egui::Color32::from_rgb(0, 158, 115)));
    painter.text(to_screen(x_max, success), egui::Align2::RIGHT_BOTTOM, "success", font.clone(), egui::Color32::from_rgb(0, 158, 115));
    for c in &comparison.curves {
        polyline(&painter, &c.points, &to_screen, colour(Some(c.agent)), 1.0);
    }
    polyline(&painter, &tests, &to_screen, colour(None), 2.0);
    for (i, s) in state.steps().iter().enumerate() {
        painter.circle_filled(to_screen((i + 1) as f32, s.result.regret), 2.0, egui::Color32::from_gray(200));
    }
    painter.text(to_screen(x_max, 0.0) + egui::vec2(0.0, 2.0), egui::Align2::RIGHT_TOP, format!("{}", x_max as usize), font, faint);
}

fn polyline(painter: &egui::Painter, points: &[(usize, f64)], to_screen: &dyn Fn(f32, f64) -> egui::Pos2, c: egui::Color32, w: f32) {
    let pts: Vec<egui::Pos2> = points.iter().map(|&(k, r)| to_screen(k as f32, r)).collect();
    if pts.len() == 1 {
        painter.circle_filled(pts[0], 2.5, c);
    }
    painter.add(egui::Shape::line(pts, egui::Stroke::new(w, c)));
}
