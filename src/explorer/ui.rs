//! The egui control panel and the keyboard shortcuts.

use super::camera::PointerOverUi;
use super::state::{ActionSource, ExplorerState, SPEEDS};
use crate::mechanism::MechanismKind;
use bevy::prelude::*;
use bevy::render::view::screenshot::{Screenshot, save_to_disk};
use bevy_egui::{EguiContexts, egui};

pub fn panel_system(mut contexts: EguiContexts, mut state: ResMut<ExplorerState>, mut over_ui: ResMut<PointerOverUi>, context_view: Res<super::view::ContextView>) -> Result {
    let context_tex = contexts.add_image(bevy_egui::EguiTextureHandle::Strong(context_view.target.clone()));
    let ctx = contexts.ctx_mut()?.clone();
    let mut root = egui::Ui::new(ctx.clone(), "viewport".into(), egui::UiBuilder::new().layer_id(egui::LayerId::background()).max_rect(ctx.viewport_rect()));
    egui::Panel::left("controls").resizable(false).exact_size(300.0).show(&mut root, |ui| {
        ui.heading("articulate");
        ui.label("Contextual Prior Prediction explorer");
        ui.separator();

        ui.horizontal(|ui| {
            ui.label("Domain");
            let mut domain = state.domain;
            ui.selectable_value(&mut domain, MechanismKind::Slider, "Slider");
            ui.selectable_value(&mut domain, MechanismKind::Door, "Door");
            if domain != state.domain {
                let seed = state.seed;
                state.load(domain, seed);
            }
        });
        ui.horizontal(|ui| {
            ui.label("Seed");
            let mut seed = state.seed;
            if ui.add(egui::DragValue::new(&mut seed)).changed() {
                let domain = state.domain;
                state.load(domain, seed);
            }
            if ui.button("Next").clicked() {
                let (domain, seed) = (state.domain, state.seed.wrapping_add(1));
                state.load(domain, seed);
            }
            if ui.button("Random").clicked() {
                let seed = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.subsec_nanos() as u64 % 100_000).unwrap_or(0);
                let domain = state.domain;
                state.load(domain, seed);
            }
        });
        mechanism_summary(ui, &state);
        ui.label("What the network sees (118 × 116, ×2)");
        let cam = &state.config.camera;
        let (w, h) = (cam.width as f32, cam.height as f32);
        let uv = egui::Rect::from_min_max(
            egui::pos2(cam.crop_cols[0] as f32 / w, cam.crop_rows[0] as f32 / h),
            egui::pos2(cam.crop_cols[1] as f32 / w, cam.crop_rows[1] as f32 / h),
        );
        let size = egui::vec2(2.0 * (cam.crop_cols[1] - cam.crop_cols[0]) as f32, 2.0 * (cam.crop_rows[1] - cam.crop_rows[0]) as f32);
        ui.add(egui::Image::new(egui::load::SizedTexture::new(context_tex, size)).uv(uv));
        ui.separator();

        ui.horizontal(|ui| {
            ui.label("Actions");
            for source in [ActionSource::Random, ActionSource::GroundTruth] {
                ui.selectable_value(&mut state.source, source, source.label());
            }
        });
        ui.horizontal(|ui| {
            if ui.button("Step").clicked() {
                state.paused = false;
                state.start_interaction();
            }
            let label = if state.playing && !state.paused { "Pause" } else { "Play" };
            if ui.button(label).clicked() {
                toggle_play(&mut state);
            }
            if ui.button("Reset").clicked() {
                state.reset();
            }
        });
        ui.horizontal(|ui| {
            ui.label("Speed");
            let mut idx = state.speed_index;
            ui.add(egui::Slider::new(&mut idx, 0..=SPEEDS.len() - 1).show_value(false));
            state.speed_index = idx;
            ui.label(format!("{}×", SPEEDS[idx]));
        });
        ui.separator();
        status_line(ui, &state);
        if let Some(err) = &state.error {
            ui.colored_label(egui::Color32::from_rgb(255, 110, 110), err);
        }
        ui.separator();
        ui.label("History");
        egui::ScrollArea::vertical().max_height(220.0).show(ui, |ui| {
            let r_star = state.mechanism.max_net_motion(&state.config);
            for (i, r) in state.history.iter().enumerate().rev() {
                let params: Vec<String> = r.action.params.iter().map(|v| format!("{v:+.3}")).collect();
                ui.monospace(format!("{:>3}  [{}]  {:.3} m  ({:.0}% of r*)", i + 1, params.join(", "), r.net_motion, 100.0 * r.net_motion / r_star));
            }
        });
    });
    over_ui.0 = ctx.is_pointer_over_egui() || ctx.egui_wants_pointer_input();
    Ok(())
}

fn mechanism_summary(ui: &mut egui::Ui, state: &ExplorerState) {
    use crate::mechanism::MechanismParams;
    let c = &state.config;
    match &state.mechanism.params {
        MechanismParams::Slider(s) => {
            ui.monospace(format!("slider  x {:+.3}  z {:+.3}\nrange {:.3}  angle {:.3} rad", s.x_offset, s.z_offset, s.range, s.angle));
        }
        MechanismParams::Door(d) => {
            ui.monospace(format!(
                "door  x {:+.3}  z {:+.3}  {}\nw {:.3}  h {:.3}  handle z {:+.3}",
                d.x_offset,
                d.z_offset,
                if d.flipped { "flipped" } else { "not flipped" },
                d.width,
                d.height,
                d.handle_offset_z
            ));
        }
    }
    ui.monospace(format!("r* = {:.3} m", state.mechanism.max_net_motion(c)));
}

fn status_line(ui: &mut egui::Ui, state: &ExplorerState) {
    let n = state.history.len();
    let running = state.interaction.as_ref().filter(|i| !i.is_done());
    if let Some(i) = running {
        ui.monospace(format!("executing: step {} · waypoint {}/{}", i.steps(), i.current_waypoint() + 1, i.waypoints().len()));
    }
    match state.last_result() {
        Some(r) => {
            let success = r.regret < state.config.protocol.success_regret;
            ui.monospace(format!(
                "interactions {n} · last reward {:.3} m\nregret {:.3} · {}",
                r.net_motion,
                r.regret,
                if success { "success" } else { "not yet" }
            ));
        }
        None => {
            ui.monospace(format!("interactions {n}"));
        }
    }
}

fn toggle_play(state: &mut ExplorerState) {
    if state.playing && !state.paused {
        state.paused = true;
    } else {
        state.paused = false;
        state.playing = true;
    }
}

/// Keys in the MuJoCo tradition.
pub fn keyboard_system(keys: Res<ButtonInput<KeyCode>>, mut state: ResMut<ExplorerState>, mut commands: Commands) {
    if keys.just_pressed(KeyCode::Space) {
        toggle_play(&mut state);
    }
    if keys.just_pressed(KeyCode::ArrowRight) {
        state.paused = false;
        state.start_interaction();
    }
    if keys.just_pressed(KeyCode::Minus) && state.speed_index > 0 {
        state.speed_index -= 1;
    }
    if keys.just_pressed(KeyCode::Equal) && state.speed_index + 1 < SPEEDS.len() {
        state.speed_index += 1;
    }
    if keys.just_pressed(KeyCode::Backspace) {
        state.reset();
    }
    let ctrl = keys.pressed(KeyCode::ControlLeft) || keys.pressed(KeyCode::ControlRight);
    if ctrl && keys.just_pressed(KeyCode::KeyP) {
        let _ = std::fs::create_dir_all("screenshots");
        let name = format!("screenshots/explorer-{}-{}-{}.png", state.domain, state.seed, state.history.len());
        commands.spawn(Screenshot::primary_window()).observe(save_to_disk(name));
    }
}
