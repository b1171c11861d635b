//! How the session went: the convergence plot (with GP-UCB and Random on request) and the
//! history of exploration actions to scrub and replay.

use crate::explorer::convergence::{self, Comparison};
use crate::explorer::requests::{Request, Requests};
use crate::explorer::state::ExplorerState;
use bevy_egui::egui;

/// The convergence plot, and the button that runs GP-UCB and Random on the same mechanism.
pub fn convergence(ui: &mut egui::Ui, state: &ExplorerState, requests: &mut Requests, comparison: &Comparison) {
    ui.horizontal(|ui| {
        ui.strong("Convergence");
        if comparison.task.is_some() {
            ui.small("running the comparison…");
        } else if comparison.curves.is_empty() && ui.small_button("compare with GP-UCB and Random").clicked() {
            requests.push(Request::Compare);
        }
        for c in &comparison.curves {
            let ends = c.points.last().map(|p| p.0).unwrap_or(0);
            ui.small(egui::RichText::new(format!("{} ({ends})", c.label)).color(convergence::colour(Some(c.agent))));
        }
    });
    convergence::plot(ui, state, comparison);
}

/// Every exploration action, newest first: click to scrub to it, replay to see it again.
pub fn history(ui: &mut egui::Ui, state: &ExplorerState, requests: &mut Requests) {
    let n = state.steps().len();
    ui.horizontal(|ui| {
        ui.strong("History");
        let mut k = state.shown_steps();
        if n > 0 && ui.add(egui::Slider::new(&mut k, 0..=n).text("after step")).changed() {
            requests.push(Request::Scrub(Some(k)));
        }
        if state.view().step.is_some() && ui.button("live").clicked() {
            requests.push(Request::Scrub(None));
        }
    });
    let r_star = state.mechanism().max_net_motion(state.config());
    let test_after = |k: usize| state.test_after(k).map(|t| t.result.regret);
    // Newest first; only the rows in view are laid out (a capped door session has 100).
    let zero_shot = test_after(0);
    let rows = n + usize::from(zero_shot.is_some());
    let row_height = ui.spacing().interact_size.y;
    egui::ScrollArea::vertical().max_height(ui.available_height() - 8.0).show_rows(ui, row_height, rows, |ui, range| {
        for row in range {
            let Some(i) = n.checked_sub(row + 1) else {
                if let Some(r) = zero_shot {
                    ui.monospace(egui::RichText::new(format!("  0 zero-shot test · best e {r:.2}")).size(11.0));
                }
                continue;
            };
            let h = &state.steps()[i];
            ui.horizontal(|ui| {
                if ui.small_button("replay").on_hover_text("replay this action in the 3D view").clicked() {
                    requests.push(Request::Replay(i));
                }
                let params: Vec<String> = h.result.action.params.iter().map(|v| format!("{v:+.2}")).collect();
                let best = test_after(i + 1).map(|r| format!(" · best e {r:.2}")).unwrap_or_default();
                let text = format!("{:>3} [{}] {:.0}%{best}", i + 1, params.join(","), 100.0 * h.result.net_motion / r_star);
                let selected = state.view().step == Some(i + 1);
                if ui.selectable_label(selected, egui::RichText::new(text).monospace().size(11.0)).clicked() {
                    requests.push(Request::Scrub(Some(i + 1)));
                }
            });
        }
    });
}
