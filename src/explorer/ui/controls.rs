//! The left panel: the mechanism, the agent and its prior, playback, the status line and the
//! physics-step timeline of the last interaction.

use super::Drafts;
use crate::explorer::requests::{Request, Requests};
use crate::explorer::state::{AGENTS, ExplorerState, Playback, SPEEDS};
use crate::mechanism::MechanismKind;
use bevy_egui::egui;

/// The left panel.
pub fn controls(ui: &mut egui::Ui, state: &ExplorerState, requests: &mut Requests, drafts: &mut Drafts, frame: Option<f32>) {
    ui.heading("articulate");
    ui.label("Contextual Prior Prediction explorer");
    ui.separator();
    mechanism_picker(ui, state, requests);
    mechanism_summary(ui, state);
    ui.separator();
    agent_picker(ui, state, requests, drafts);
    playback_controls(ui, state, requests);
    status_line(ui, state, frame);
    timeline(ui, state, requests);
    ui.separator();
}

/// Domain and mechanism seed (typed, next, or a fresh novel one).
fn mechanism_picker(ui: &mut egui::Ui, state: &ExplorerState, requests: &mut Requests) {
    ui.horizontal(|ui| {
        ui.label("Domain");
        let mut domain = state.domain();
        ui.selectable_value(&mut domain, MechanismKind::Slider, "Slider");
        ui.selectable_value(&mut domain, MechanismKind::Door, "Door");
        if domain != state.domain() {
            requests.push(Request::Load(domain, state.seed()));
        }
    });
    ui.horizontal(|ui| {
        ui.label("Mechanism");
        let mut seed = state.seed();
        if ui.add(egui::DragValue::new(&mut seed)).changed() {
            requests.push(Request::Load(state.domain(), seed));
        }
        if ui.button("Next").clicked() {
            requests.push(Request::Load(state.domain(), state.seed().wrapping_add(1)));
        }
        if ui.button("New random").clicked() {
            let s = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| crate::mechanism::EVAL_SEED_START + d.subsec_nanos() as u64 % 1_000_000)
                .unwrap_or(0);
            requests.push(Request::Load(state.domain(), s));
        }
    });
}

/// The agent, and for the prior's agents the prior's path, status and provenance.
fn agent_picker(ui: &mut egui::Ui, state: &ExplorerState, requests: &mut Requests, drafts: &mut Drafts) {
    ui.horizontal_wrapped(|ui| {
        // Ten agents on a few lines of the 290-px panel: tighter spacing than egui's default.
        ui.spacing_mut().item_spacing.x = 3.0;
        ui.spacing_mut().button_padding.x = 3.0;
        ui.label("Agent");
        for a in AGENTS {
            if ui.selectable_label(state.agent() == a, a.name()).clicked() {
                requests.push(Request::SetAgent(a));
            }
        }
    });
    if state.agent().uses_prior() {
        let status = match (&state.prior(), &state.prior_error()) {
            (Some(_), _) => "encoded",
            (None, Some(_)) => "failed",
            (None, None) => "loading…",
        };
        ui.horizontal(|ui| {
            ui.label("prior");
            let shown = state.prior_path().display().to_string();
            let mut text = drafts.prior.clone().unwrap_or_else(|| shown.clone());
            let resp = ui.add(egui::TextEdit::singleline(&mut text).desired_width(150.0));
            if resp.changed() {
                drafts.prior = Some(text.clone());
            }
            if resp.lost_focus() {
                drafts.prior = None;
                if text != shown {
                    requests.push(Request::SetPriorPath(text.into()));
                }
            }
            ui.small(status);
        });
        if let Some(p) = &state.prior() {
            ui.small(&p.provenance);
        }
    }
}

/// β, candidates, step / play / reset and the playback speed.
fn playback_controls(ui: &mut egui::Ui, state: &ExplorerState, requests: &mut Requests) {
    ui.horizontal(|ui| {
        ui.label("β");
        let mut beta = state.config().gp.beta;
        if ui.add(egui::DragValue::new(&mut beta).speed(0.05).range(0.0..=50.0)).changed() {
            requests.push(Request::SetBeta(beta));
        }
        ui.label("candidates");
        let mut n = state.config().search.candidates_evaluate;
        if ui.add(egui::DragValue::new(&mut n).speed(10).range(10..=20_000)).changed() {
            requests.push(Request::SetCandidates(n));
        }
    });
    ui.horizontal(|ui| {
        if ui.button("Step").clicked() {
            requests.push(Request::Step);
        }
        let label = if state.playback() == Playback::Running { "Pause" } else { "Play" };
        if ui.button(label).clicked() {
            requests.push(Request::TogglePlay);
        }
        if ui.button("Reset").clicked() {
            requests.push(Request::Reset);
        }
        let mut animate = state.view().animate_tests;
        if ui.checkbox(&mut animate, "animate tests").changed() {
            requests.push(Request::SetAnimateTests(animate));
        }
    });
    ui.horizontal(|ui| {
        ui.label("Speed");
        let mut idx = state.view().speed_index;
        if ui.add(egui::Slider::new(&mut idx, 0..=SPEEDS.len() - 1).show_value(false)).changed() {
            requests.push(Request::SetSpeed(idx));
        }
        ui.label(format!("{}×", SPEEDS[idx]));
        let mut realistic = state.view().realistic;
        let hint = "the 3D view lit, shadowed and textured (V); the reference style is cheaper on software rendering";
        if ui.checkbox(&mut realistic, "realistic").on_hover_text(hint).changed() {
            requests.push(Request::SetRealistic(realistic));
        }
    });
}

/// The path of a second prior to compare with (its map and its CPP curve).
pub fn prior_b_field(ui: &mut egui::Ui, state: &ExplorerState, requests: &mut Requests, drafts: &mut Drafts) {
    if !state.agent().uses_prior() {
        return;
    }
    ui.separator();
    ui.horizontal(|ui| {
        ui.label("compare with");
        let shown = state.prior_b_path().map(|p| p.display().to_string()).unwrap_or_default();
        let mut text = drafts.prior_b.clone().unwrap_or_else(|| shown.clone());
        let resp = ui.add(egui::TextEdit::singleline(&mut text).hint_text("prior B path").desired_width(150.0));
        if resp.changed() {
            drafts.prior_b = Some(text.clone());
        }
        if resp.lost_focus() {
            drafts.prior_b = None;
            if text != shown {
                requests.push(Request::SetPriorB((!text.trim().is_empty()).then(|| text.trim().into())));
            }
        }
    });
    if state.prior_b_path().is_some() && state.prior_b().is_none() {
        ui.small("prior B: encoding…");
    }
}

fn mechanism_summary(ui: &mut egui::Ui, state: &ExplorerState) {
    use crate::mechanism::MechanismParams;
    match &state.mechanism().params {
        MechanismParams::Slider(s) => {
            ui.monospace(format!("slider x {:+.3} z {:+.3}\nrange {:.3} angle {:.3}", s.x_offset, s.z_offset, s.range, s.angle));
        }
        MechanismParams::Door(d) => {
            ui.monospace(format!(
                "door x {:+.3} z {:+.3} {}\nw {:.3} h {:.3} handle z {:+.3}",
                d.x_offset,
                d.z_offset,
                if d.flipped { "flipped" } else { "" },
                d.width,
                d.height,
                d.handle_offset_z
            ));
        }
    }
    ui.monospace(format!("r* = {:.3} m", state.mechanism().max_net_motion(state.config())));
}

/// Within-interaction timeline: scrub the animated (or last) interaction physics step by
/// physics step; the 3D view shows the recorded pose and the path up to it.
fn timeline(ui: &mut egui::Ui, state: &ExplorerState, requests: &mut Requests) {
    let running = state.is_animating() && state.playback() != Playback::Paused;
    let Some(anim) = state.animation().filter(|_| !running) else { return };
    let frames = anim.interaction.frames();
    let n = frames.len().saturating_sub(1);
    let mut k = state.view().physics_step.unwrap_or(n).min(n);
    ui.horizontal(|ui| {
        ui.label("physics step");
        if ui.add(egui::Slider::new(&mut k, 0..=n)).changed() {
            requests.push(Request::ScrubPhysics((k < n).then_some(k)));
        }
    });
    let f = frames[k];
    let end = match (k == n, anim.interaction.end_reason()) {
        (true, Some(reason)) => format!(" · ended: {reason:?}"),
        _ => String::new(),
    };
    let waypoints = anim.interaction.waypoints().len();
    ui.small(format!("joint {:.3} · waypoint {}/{waypoints}{end}", f.joint_position, f.waypoint + 1));
}

fn status_line(ui: &mut egui::Ui, state: &ExplorerState, frame: Option<f32>) {
    let n = state.steps().len();
    if let Some(a) = state.animation().filter(|a| !a.interaction.is_done()) {
        let i = &a.interaction;
        use crate::explorer::state::Purpose;
        let what = match (a.purpose, state.episode().and_then(|e| e.pending())) {
            (Purpose::Replay, _) => "replaying",
            (Purpose::User, _) => "your action",
            (Purpose::Move, Some(crate::episode::Move::Test(_))) => "testing the best estimate",
            (Purpose::Move, _) => "exploring",
        };
        ui.monospace(format!("{what}: step {} · waypoint {}/{}", i.steps(), i.current_waypoint() + 1, i.waypoints().len()));
    }
    let reward = state.steps().last().map(|s| format!("{:.3} m", s.result.net_motion)).unwrap_or_else(|| "—".into());
    let regret = state.tests().last().map(|t| three_decimals(t.result.regret)).unwrap_or_else(|| "—".into());
    let outcome = match state.outcome() {
        Some(o) if o.success => format!("SUCCESS after {}", o.interactions),
        Some(o) => format!("stopped after {} (no success)", o.interactions),
        None => "running".to_string(),
    };
    // Short lines: the panel is 290 px wide and a wrapped phrase is hard to read.
    ui.monospace(format!("interactions {n} · reward {reward}\nbest estimate: regret {regret}\n{outcome}"));
    if let Some(dt) = frame {
        ui.small(format!("{:.0} fps", 1.0 / dt.max(1e-6)));
    }
}

/// A value to three decimals without "−0.000": a door pulled a hair past 90° has a regret of
/// −1e-5, which is zero at this precision.
fn three_decimals(v: f64) -> String {
    let s = format!("{v:.3}");
    if s == "-0.000" { "0.000".into() } else { s }
}
