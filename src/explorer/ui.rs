//! The egui panels (controls, heatmaps, context image, history), the help overlay and the
//! keyboard shortcuts.

use super::camera::PointerOverUi;
use super::heatmap::{DoorRadial, HeatmapView, Map, viridis};
use super::state::{AGENTS, ExplorerState, Playback, Request, SPEEDS};
use super::{FrameTime, ShownHeatmaps};
use crate::mechanism::MechanismKind;
use bevy::prelude::*;
use bevy::render::view::screenshot::{Screenshot, save_to_disk};
use bevy_egui::{EguiContexts, EguiTextureHandle, egui};

/// Every key the explorer understands (the F1 overlay lists them).
pub const KEYS: [(&str, &str); 13] = [
    ("Space", "play / pause the agent"),
    ("Right arrow", "one move (test or exploration), then pause"),
    ("Left arrow", "back one step in history (heatmaps as they were)"),
    ("- / =", "slower / faster playback"),
    ("Backspace", "reset the session"),
    ("Tab", "hide / show the panels"),
    ("G", "show / hide the ground-truth action (green)"),
    ("F1", "this help"),
    ("Ctrl+P", "screenshot into screenshots/"),
    ("R", "start / stop recording the window as a GIF (screenshots/)"),
    ("Mouse", "left drag orbits, right drag pans, wheel zooms"),
    ("History", "click a step to scrub to it; replay re-runs its action"),
    ("Maps", "hover to read prior, mean, σ, UCB; click to execute that action"),
];

#[derive(bevy::ecs::system::SystemParam)]
pub struct Views<'w> {
    context: Res<'w, super::view::ContextView>,
    heatmaps: Res<'w, HeatmapView>,
    shown: Res<'w, ShownHeatmaps>,
    frame: Option<Res<'w, FrameTime>>,
}

pub fn panel_system(
    mut contexts: EguiContexts,
    mut state: ResMut<ExplorerState>,
    mut over_ui: ResMut<PointerOverUi>,
    views: Views,
    mut comparison: ResMut<super::convergence::Comparison>,
    mut maps: ResMut<PanelMaps>,
    mut main_camera: Query<&mut Camera, With<super::MainCamera>>,
) -> Result {
    let context_tex = contexts.add_image(EguiTextureHandle::Strong(views.context.target.clone()));
    let heat_tex = contexts.add_image(EguiTextureHandle::Strong(views.heatmaps.image.clone()));
    let ctx = contexts.ctx_mut()?.clone();
    let mut root = egui::Ui::new(
        ctx.clone(),
        "viewport".into(),
        egui::UiBuilder::new().layer_id(egui::LayerId::background()).max_rect(ctx.viewport_rect()),
    );
    let (mut left, mut right) = (0.0, 0.0);
    if state.view.show_panels {
        left = egui::Panel::left("controls")
            .frame(panel_frame(&ctx))
            .resizable(false)
            .exact_size(290.0)
            .show(&mut root, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| {
                    controls(ui, &mut state, context_tex, views.frame.as_ref().map(|f| f.0), &mut maps);
                    prior_b_field(ui, &mut state);
                });
            })
            .response
            .rect
            .width();
        right = egui::Panel::right("heatmaps")
            .frame(panel_frame(&ctx))
            .resizable(false)
            .exact_size(2.0 * 200.0 + 24.0)
            .show(&mut root, |ui| {
                heatmaps(ui, &mut state, heat_tex, views.shown.0.as_ref());
                ui.separator();
                convergence(ui, &mut state, &mut comparison);
                ui.separator();
                history(ui, &mut state);
            })
            .response
            .rect
            .width();
    }
    // The 3D view fills the space between the panels (egui has its own camera, UiCamera).
    if let Ok(mut camera) = main_camera.single_mut()
        && let (Some(size), Some(scale)) = (camera.physical_target_size(), camera.target_scaling_factor())
    {
        let viewport = scene_viewport(size, left * scale, right * scale);
        let key = |v: &Option<bevy::camera::Viewport>| v.as_ref().map(|v| (v.physical_position, v.physical_size));
        if key(&camera.viewport) != key(&viewport) {
            camera.viewport = viewport;
        }
    }
    if state.view.show_help {
        egui::Window::new("Keys").collapsible(false).resizable(false).anchor(egui::Align2::CENTER_CENTER, [0.0, 0.0]).show(&ctx, |ui| {
            egui::Grid::new("keys").num_columns(2).spacing([24.0, 6.0]).show(ui, |ui| {
                for (k, what) in KEYS {
                    ui.strong(k);
                    ui.label(what);
                    ui.end_row();
                }
            });
        });
    }
    if let Some(err) = state.error.clone() {
        egui::Window::new("Error").anchor(egui::Align2::CENTER_BOTTOM, [0.0, -12.0]).collapsible(false).show(&ctx, |ui| {
            ui.colored_label(egui::Color32::from_rgb(255, 120, 120), err.to_string());
            ui.horizontal(|ui| {
                if ui.button("Dismiss").clicked() {
                    state.error = None;
                }
                if state.prior_error.is_some() && ui.button("Retry loading the prior").clicked() {
                    state.requests.push(Request::RetryPrior);
                }
            });
        });
    }
    over_ui.0 = ctx.is_pointer_over_egui() || ctx.egui_wants_pointer_input();
    Ok(())
}

/// egui's side-panel frame without its fill: the panels lie outside the 3D camera's
/// viewport, where its clear colour already is, so egui need not shade those pixels again
/// (on a software rasteriser egui's per-pixel colour conversions are a large part of a frame).
fn panel_frame(ctx: &egui::Context) -> egui::Frame {
    egui::Frame::side_top_panel(&ctx.global_style()).fill(egui::Color32::TRANSPARENT)
}

/// The window's part between panels `left` and `right` px wide (physical); none when the
/// panels are hidden or leave no room.
fn scene_viewport(size: UVec2, left: f32, right: f32) -> Option<bevy::camera::Viewport> {
    let (l, r) = (left.round().max(0.0) as u32, right.round().max(0.0) as u32);
    let width = size.x.checked_sub(l + r).filter(|w| *w > 0)?;
    ((l, r) != (0, 0)).then(|| bevy::camera::Viewport {
        physical_position: UVec2::new(l, 0),
        physical_size: UVec2::new(width, size.y),
        ..default()
    })
}

fn controls(ui: &mut egui::Ui, state: &mut ExplorerState, context_tex: egui::TextureId, frame: Option<f32>, maps: &mut PanelMaps) {
    ui.heading("articulate");
    ui.label("Contextual Prior Prediction explorer");
    ui.separator();
    mechanism_picker(ui, state);
    mechanism_summary(ui, state);
    ui.separator();
    agent_picker(ui, state);
    playback_controls(ui, state);
    status_line(ui, state, frame);
    timeline(ui, state);
    ui.separator();
    what_the_network_sees(ui, state, context_tex, maps);
}

/// Domain and mechanism seed (typed, next, or a fresh novel one).
fn mechanism_picker(ui: &mut egui::Ui, state: &mut ExplorerState) {
    ui.horizontal(|ui| {
        ui.label("Domain");
        let mut domain = state.domain;
        ui.selectable_value(&mut domain, MechanismKind::Slider, "Slider");
        ui.selectable_value(&mut domain, MechanismKind::Door, "Door");
        if domain != state.domain {
            state.requests.push(Request::Load(domain, state.seed));
        }
    });
    ui.horizontal(|ui| {
        ui.label("Mechanism");
        let mut seed = state.seed;
        if ui.add(egui::DragValue::new(&mut seed)).changed() {
            state.requests.push(Request::Load(state.domain, seed));
        }
        if ui.button("Next").clicked() {
            state.requests.push(Request::Load(state.domain, state.seed.wrapping_add(1)));
        }
        if ui.button("New random").clicked() {
            let s = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| crate::mechanism::EVAL_SEED_START + d.subsec_nanos() as u64 % 1_000_000)
                .unwrap_or(0);
            state.requests.push(Request::Load(state.domain, s));
        }
    });
}

/// The agent, and for the prior's agents the prior's path, status and provenance.
fn agent_picker(ui: &mut egui::Ui, state: &mut ExplorerState) {
    ui.horizontal(|ui| {
        // Five agents on one line of the 290-px panel: tighter spacing than egui's default.
        ui.spacing_mut().item_spacing.x = 3.0;
        ui.spacing_mut().button_padding.x = 3.0;
        ui.label("Agent");
        for a in AGENTS {
            if ui.selectable_label(state.agent == a, a.name()).clicked() {
                state.requests.push(Request::SetAgent(a));
            }
        }
    });
    if state.agent.uses_prior() {
        let status = match (&state.prior, &state.prior_error) {
            (Some(_), _) => "encoded",
            (None, Some(_)) => "failed",
            (None, None) => "loading…",
        };
        ui.horizontal(|ui| {
            ui.label("prior");
            let shown = state.prior_path.display().to_string();
            let mut text = state.view.prior_text.clone().unwrap_or_else(|| shown.clone());
            let resp = ui.add(egui::TextEdit::singleline(&mut text).desired_width(150.0));
            if resp.changed() {
                state.view.prior_text = Some(text.clone());
            }
            if resp.lost_focus() {
                state.view.prior_text = None;
                if text != shown {
                    state.requests.push(Request::SetPriorPath(text.into()));
                }
            }
            ui.small(status);
        });
        if let Some(p) = &state.prior {
            ui.small(&p.provenance);
        }
    }
}

/// β, candidates, step / play / reset and the playback speed.
fn playback_controls(ui: &mut egui::Ui, state: &mut ExplorerState) {
    ui.horizontal(|ui| {
        ui.label("β");
        let mut beta = state.config.gp.beta;
        if ui.add(egui::DragValue::new(&mut beta).speed(0.05).range(0.0..=50.0)).changed() {
            state.requests.push(Request::SetBeta(beta));
        }
        ui.label("candidates");
        let mut n = state.config.search.candidates_evaluate;
        if ui.add(egui::DragValue::new(&mut n).speed(10).range(10..=20_000)).changed() {
            state.requests.push(Request::SetCandidates(n));
        }
    });
    ui.horizontal(|ui| {
        if ui.button("Step").clicked() {
            state.requests.push(Request::Step);
        }
        let label = if state.playback == Playback::Running { "Pause" } else { "Play" };
        if ui.button(label).clicked() {
            state.requests.push(Request::TogglePlay);
        }
        if ui.button("Reset").clicked() {
            state.requests.push(Request::Reset);
        }
        ui.checkbox(&mut state.view.animate_tests, "animate tests");
    });
    ui.horizontal(|ui| {
        ui.label("Speed");
        let mut idx = state.view.speed_index;
        ui.add(egui::Slider::new(&mut idx, 0..=SPEEDS.len() - 1).show_value(false));
        state.view.speed_index = idx;
        ui.label(format!("{}×", SPEEDS[idx]));
    });
}

/// The context image, with prior B's map or the true reward map beside it when shown.
fn what_the_network_sees(ui: &mut egui::Ui, state: &mut ExplorerState, context_tex: egui::TextureId, maps: &mut PanelMaps) {
    // A second prior's map, or else the true reward map, sits beside the context image.
    let (with_b, with_truth) = (state.prior_b.is_some() && state.agent.uses_prior(), state.view.show_true_map);
    let scale = if with_b || with_truth { 1.2 } else { 2.0 };
    ui.label(match (with_b, with_truth) {
        (true, _) => "What the network sees · prior B's map",
        (false, true) => "What the network sees · the true reward",
        _ => "What the network sees (×2)",
    });
    ui.horizontal_top(|ui| {
        context_image(ui, state, context_tex, scale);
        prior_b_map(ui, state, &mut maps.prior_b, 126.0);
        if !with_b {
            true_reward_map(ui, state, &mut maps.truth);
        }
    });
    if with_b {
        true_reward_map(ui, state, &mut maps.truth);
    }
    if let Some(p) = &state.prior {
        // An ensemble's keypoints are its first member's; the caption stays one line either way.
        let what = match p.members {
            1 => "spatial-softmax keypoints".to_string(),
            m => format!("keypoints of member 1 of {m}"),
        };
        ui.small(format!("{} {what} · orange: the prior's top {} actions", p.keypoints.len(), p.top.len()));
    }
}

/// The context image the network encodes, with its keypoints and the prior's top actions.
fn context_image(ui: &mut egui::Ui, state: &ExplorerState, context_tex: egui::TextureId, scale: f32) {
    let cam = state.config.camera.clone();
    let (w, h) = (cam.width as f32, cam.height as f32);
    let uv = egui::Rect::from_min_max(
        egui::pos2(cam.crop_cols[0] as f32 / w, cam.crop_rows[0] as f32 / h),
        egui::pos2(cam.crop_cols[1] as f32 / w, cam.crop_rows[1] as f32 / h),
    );
    let size = egui::vec2(scale * (cam.crop_cols[1] - cam.crop_cols[0]) as f32, scale * (cam.crop_rows[1] - cam.crop_rows[0]) as f32);
    let resp = ui.add(egui::Image::new(egui::load::SizedTexture::new(context_tex, size)).uv(uv));
    // Spatial-softmax keypoints: (x, y) in [−1, 1] over the encoder's input, which drops the
    // crop's first row and column.
    if let Some(p) = &state.prior {
        let r = resp.rect;
        let painter = ui.painter_at(r);
        for (k, kp) in p.keypoints.iter().enumerate() {
            let (w, h) = ((cam.crop_cols[1] - cam.crop_cols[0]) as f32, (cam.crop_rows[1] - cam.crop_rows[0]) as f32);
            let x = r.left() + r.width() * ((1.0 + (kp[0] as f32 + 1.0) / 2.0 * (w - 2.0)) / w);
            let y = r.top() + r.height() * ((1.0 + (kp[1] as f32 + 1.0) / 2.0 * (h - 2.0)) / h);
            let c = viridis(k as f32 / p.keypoints.len().max(1) as f32);
            painter.circle_stroke(egui::pos2(x, y), 3.5, egui::Stroke::new(1.5, egui::Color32::from_rgb(c[0], c[1], c[2])));
        }
        // The prior's top guesses as arrows from the handle, projected through the same camera.
        let origin = crate::mechanism::geometry::handle_base_at_rest(&state.config, &state.mechanism);
        let to_image = |w: bevy::math::DVec3| {
            let (u, v) = state.config.camera.project(w.to_array());
            let (c, rr) = (&cam.crop_cols, &cam.crop_rows);
            egui::pos2(
                r.left() + r.width() * ((u - c[0] as f64) / (c[1] - c[0]) as f64) as f32,
                r.top() + r.height() * ((v - rr[0] as f64) / (rr[1] - rr[0]) as f64) as f32,
            )
        };
        for (i, (a, _)) in p.top.iter().enumerate() {
            let pts: Vec<egui::Pos2> = a.trajectory(origin, 0.02).iter().map(|&w| to_image(w)).collect();
            let orange = egui::Color32::from_rgba_unmultiplied(230, 158, 0, 255 - 70 * i as u8);
            painter.add(egui::Shape::line(pts.clone(), egui::Stroke::new(2.0, orange)));
            if let [.., a, b] = pts[..] {
                let dir = (b - a).normalized() * 7.0;
                let side = egui::vec2(-dir.y, dir.x) * 0.6;
                painter.add(egui::Shape::convex_polygon(vec![b + dir * 0.3, b - dir + side, b - dir - side], orange, egui::Stroke::NONE));
            }
        }
    }
}

/// The left panel's maps, kept between frames (a resource: headless mode waits for them).
#[derive(Resource, Default)]
pub struct PanelMaps {
    prior_b: PriorBMap,
    pub truth: super::truth::TruthMap,
}

/// The cached polar map of prior B on the current slice (recomputed when either changes).
#[derive(Default)]
pub struct PriorBMap {
    /// (mechanism, slice value, radial parameter, prior B): what the texture shows.
    key: Option<(crate::mechanism::Mechanism, u64, super::heatmap::DoorRadial, usize)>,
    texture: Option<egui::TextureHandle>,
}

/// The true reward on the maps' slice, simulated in the background when asked for.
fn true_reward_map(ui: &mut egui::Ui, state: &mut ExplorerState, cache: &mut super::truth::TruthMap) {
    if !state.view.show_true_map {
        return;
    }
    let (m, slice, config) = (state.mechanism, state.view.slice, state.config.clone());
    let texture = cache.update(ui.ctx(), m, slice, &config, &mut state.error);
    match texture {
        Some(t) => {
            ui.image((t, egui::vec2(126.0, 126.0)))
                .on_hover_text("the true reward on the maps' slice: every grid point simulated (0 … r*)");
        }
        None if cache.computing() => {
            ui.small("simulating 800 interactions…");
            ui.ctx().request_repaint();
        }
        None => {}
    }
}

/// The path of a second prior to compare with (its map and its CPP curve).
fn prior_b_field(ui: &mut egui::Ui, state: &mut ExplorerState) {
    if !state.agent.uses_prior() {
        return;
    }
    ui.separator();
    ui.horizontal(|ui| {
        ui.label("compare with");
        let shown = state.prior_b_path.as_ref().map(|p| p.display().to_string()).unwrap_or_default();
        let mut text = state.view.prior_b_text.clone().unwrap_or_else(|| shown.clone());
        let resp = ui.add(egui::TextEdit::singleline(&mut text).hint_text("prior B path").desired_width(150.0));
        if resp.changed() {
            state.view.prior_b_text = Some(text.clone());
        }
        if resp.lost_focus() {
            state.view.prior_b_text = None;
            if text != shown {
                state.requests.push(Request::SetPriorB((!text.trim().is_empty()).then(|| text.trim().into())));
            }
        }
    });
    if state.prior_b_path.is_some() && state.prior_b.is_none() {
        ui.small("prior B: encoding…");
    }
}

/// Prior B's NN-prior map on the current slice and on the same scale (0 … r*) as the first.
fn prior_b_map(ui: &mut egui::Ui, state: &ExplorerState, cache: &mut PriorBMap, size: f32) {
    let Some(b) = state.prior_b.as_ref().filter(|_| state.agent.uses_prior()) else { return };
    let slice = state.view.slice;
    let key = (state.mechanism, slice.fixed.to_bits(), slice.radial, std::sync::Arc::as_ptr(&b.mean) as *const () as usize);
    if cache.key.as_ref() != Some(&key) || cache.texture.is_none() {
        let image = super::heatmap::polar_disc(&slice, &state.config.actions, state.mechanism.max_net_motion(&state.config), |a| {
            b.mean.mean(&a.params)
        });
        cache.texture = Some(ui.ctx().load_texture("prior-b", image, egui::TextureOptions::LINEAR));
        cache.key = Some(key);
    }
    if let Some(t) = &cache.texture {
        ui.image((t.id(), egui::vec2(size, size)))
            .on_hover_text("prior B's NN prior: same slice and colour scale (0 … r*) as the maps on the right");
    }
}

fn mechanism_summary(ui: &mut egui::Ui, state: &ExplorerState) {
    use crate::mechanism::MechanismParams;
    match &state.mechanism.params {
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
    ui.monospace(format!("r* = {:.3} m", state.mechanism.max_net_motion(&state.config)));
}

/// Within-interaction timeline: scrub the animated (or last) interaction physics step by
/// physics step; the 3D view shows the recorded pose and the path up to it.
fn timeline(ui: &mut egui::Ui, state: &mut ExplorerState) {
    let running = state.is_animating() && state.playback != Playback::Paused;
    let Some(anim) = state.animation.as_ref().filter(|_| !running) else { return };
    let frames = anim.interaction.frames();
    let n = frames.len().saturating_sub(1);
    let mut k = state.view.physics_step.unwrap_or(n).min(n);
    ui.horizontal(|ui| {
        ui.label("physics step");
        if ui.add(egui::Slider::new(&mut k, 0..=n)).changed() {
            state.view.physics_step = (k < n).then_some(k);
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
    if let Some(a) = state.animation.as_ref().filter(|a| !a.interaction.is_done()) {
        let i = &a.interaction;
        use super::state::Purpose;
        let what = match (a.purpose, state.episode.as_ref().and_then(|e| e.pending())) {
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

fn heatmaps(ui: &mut egui::Ui, state: &mut ExplorerState, tex: egui::TextureId, values: Option<&super::heatmap::HeatmapValues>) {
    heatmap_header(ui, state);
    let (rect, resp) = ui.allocate_exact_size(MapLayout::SIZE, egui::Sense::click());
    let layout = MapLayout { origin: rect.min };
    // The outer angle ticks may reach into the panel's margin.
    let painter = ui.painter().with_clip_rect(rect.expand(8.0));
    let markers = Markers::of(state);
    for (m, map) in Map::ALL.iter().enumerate() {
        let disc = layout.disc(m);
        painter.image(tex, disc, MapLayout::uv(m), egui::Color32::WHITE);
        painter.text(
            layout.cell(m).min + egui::vec2(2.0, 0.0),
            egui::Align2::LEFT_TOP,
            map.title(),
            egui::FontId::proportional(11.0),
            egui::Color32::WHITE,
        );
        markers.draw(&painter, disc);
        if let Some(vals) = values {
            colour_bar(&painter, layout.bar(m), vals.ranges[m], vals.clipped[m]);
        }
        // Angle ticks outside the disc: the map's angle is the direction seen on screen.
        let tick_font = egui::FontId::proportional(9.0);
        let grey = egui::Color32::from_gray(200);
        let c = disc.center();
        let r = disc.width() / 2.0;
        for (deg, dir, align) in [
            (0, egui::vec2(1.0, 0.0), egui::Align2::LEFT_CENTER),
            (90, egui::vec2(0.0, -1.0), egui::Align2::CENTER_BOTTOM),
            (180, egui::vec2(-1.0, 0.0), egui::Align2::RIGHT_CENTER),
        ] {
            painter.text(c + dir * (r + 2.0), align, format!("{deg}°"), tick_font.clone(), grey);
        }
    }
    ui.small("dots: tried actions (colour = reward; square: yours) · ring: next · cross: best estimate");
    ui.small("GP mean = prior + GP residual · hover a map to read it, click to execute that action");
    probe(ui, state, &resp, &layout);
}

/// The header over the maps: truth toggles and, for doors, the slice through the third parameter.
fn heatmap_header(ui: &mut egui::Ui, state: &mut ExplorerState) {
    let door = state.domain == MechanismKind::Door;
    ui.horizontal(|ui| {
        ui.strong("Action space");
        ui.checkbox(&mut state.view.show_truth, "truth").on_hover_text("the ground-truth action (green), which no agent sees");
        ui.checkbox(&mut state.view.show_true_map, "true map")
            .on_hover_text("simulate the true reward on this slice in the background (left panel)");
        if door {
            ui.label("radius:");
            let mut r = state.view.slice.radial;
            ui.selectable_value(&mut r, DoorRadial::Radius, "r");
            ui.selectable_value(&mut r, DoorRadial::Q, "q");
            if r != state.view.slice.radial {
                // The slice starts at the best estimate's value (or mid-range): never the truth.
                let b = &state.config.actions;
                let best = state.shown_test().map(|t| t.result.action.params.clone());
                state.view.slice.radial = r;
                state.view.slice.fixed = match r {
                    DoorRadial::Radius => best.map_or(b.revolute_q[0], |p| p[2]),
                    DoorRadial::Q => best.map_or(0.5 * (b.revolute_radius[0] + b.revolute_radius[1]), |p| p[1]),
                };
                state.view.heatmap_dirty = true;
            }
        }
    });
    if door {
        ui.horizontal(|ui| {
            let b = &state.config.actions;
            let (label, range) = match state.view.slice.radial {
                DoorRadial::Radius => ("q", b.revolute_q),
                DoorRadial::Q => ("radius", b.revolute_radius),
            };
            ui.label(format!("slice {label} ="));
            let mut v = state.view.slice.fixed;
            let resp = ui.add(egui::Slider::new(&mut v, range[0]..=range[1]).fixed_decimals(3));
            if resp.changed() && (resp.dragged() || resp.clicked() || resp.has_focus()) {
                state.view.slice.fixed = v;
                state.view.slice_follows_best = false;
                state.view.heatmap_dirty = true;
            }
            if ui.checkbox(&mut state.view.slice_follows_best, "best").changed() {
                state.view.heatmap_dirty = true;
            }
        });
    } else {
        ui.small("angle = motion direction as seen in the 3D view, radius = |q|");
    }
}

/// What every map marks, as disc positions (u, v) on the shown slice: the tried actions (with
/// reward / r*, the user's as squares), the next action, the best estimate and, on request, the
/// ground truth — as of the shown step. The four maps share one slice, so positions are
/// computed once per frame, not once per map.
struct Markers {
    tried: Vec<((f64, f64), f32, bool)>,
    next: Option<(f64, f64)>,
    best: Option<(f64, f64)>,
    truth: Option<(f64, f64)>,
}

impl Markers {
    fn of(state: &ExplorerState) -> Self {
        let (slice, bounds) = (&state.view.slice, &state.config.actions);
        let at = |a: &crate::action::Action| slice.uv(a, bounds);
        let r_star = state.mechanism.max_net_motion(&state.config) as f32;
        let k = state.shown_steps();
        let next = if k == state.steps().len() {
            state.animation.as_ref().filter(|a| !a.interaction.is_done()).and_then(|a| at(a.interaction.action()))
        } else {
            state.steps().get(k).and_then(|s| at(&s.result.action))
        };
        Markers {
            tried: state
                .steps()
                .iter()
                .take(k)
                .filter_map(|h| Some((at(&h.result.action)?, h.result.net_motion as f32 / r_star.max(1e-6), h.by_user)))
                .collect(),
            next,
            best: state.shown_test().and_then(|t| at(&t.result.action)),
            truth: state.view.show_truth.then(|| crate::action::Action::ground_truth(&state.mechanism, &state.config)).and_then(|a| at(&a)),
        }
    }

    fn draw(&self, painter: &egui::Painter, disc: egui::Rect) {
        let to_screen = |(u, v): (f64, f64)| disc.min + egui::vec2(u as f32 * disc.width(), v as f32 * disc.height());
        for &(uv, reward, by_user) in &self.tried {
            let c = viridis(reward);
            let (fill, stroke) = (egui::Color32::from_rgb(c[0], c[1], c[2]), egui::Stroke::new(1.0, egui::Color32::WHITE));
            if by_user {
                let r = egui::Rect::from_center_size(to_screen(uv), egui::vec2(7.0, 7.0));
                painter.rect(r, 0.0, fill, stroke, egui::StrokeKind::Middle);
            } else {
                painter.circle(to_screen(uv), 3.0, fill, stroke);
            }
        }
        if let Some(uv) = self.next {
            painter.circle_stroke(to_screen(uv), 6.0, egui::Stroke::new(2.0, egui::Color32::from_rgb(255, 80, 200)));
        }
        if let Some(uv) = self.best {
            let p = to_screen(uv);
            let s = 5.0;
            let st = egui::Stroke::new(2.0, egui::Color32::from_rgb(255, 60, 60));
            painter.line_segment([p - egui::vec2(s, s), p + egui::vec2(s, s)], st);
            painter.line_segment([p - egui::vec2(s, -s), p + egui::vec2(s, -s)], st);
        }
        if let Some(uv) = self.truth {
            painter.circle_stroke(to_screen(uv), 7.0, egui::Stroke::new(2.5, egui::Color32::from_rgb(0, 200, 120)));
        }
    }
}

/// Where the four maps sit: a 2 × 2 grid of cells, each a title row, the disc, and under it (outside
/// the disc) the band of its colour bar; the angle ticks sit in the margins beside the disc.
struct MapLayout {
    origin: egui::Pos2,
}

impl MapLayout {
    const DISC: f32 = 168.0;
    const TITLE: f32 = 13.0;
    const BAR: f32 = 21.0;
    const CELL: egui::Vec2 = egui::vec2(Self::DISC + 32.0, Self::TITLE + Self::DISC + Self::BAR);
    const SIZE: egui::Vec2 = egui::vec2(2.0 * Self::CELL.x, 2.0 * Self::CELL.y);

    fn cell(&self, m: usize) -> egui::Rect {
        let min = self.origin + egui::vec2((m % 2) as f32 * Self::CELL.x, (m / 2) as f32 * Self::CELL.y);
        egui::Rect::from_min_size(min, Self::CELL)
    }

    fn disc(&self, m: usize) -> egui::Rect {
        let cell = self.cell(m);
        egui::Rect::from_min_size(cell.min + egui::vec2((Self::CELL.x - Self::DISC) / 2.0, Self::TITLE), egui::vec2(Self::DISC, Self::DISC))
    }

    /// The colour bar's own strip, under the disc.
    fn bar(&self, m: usize) -> egui::Rect {
        let disc = self.disc(m);
        egui::Rect::from_min_size(disc.left_bottom() + egui::vec2(0.0, 4.0), egui::vec2(Self::DISC, 5.0))
    }

    /// Map tile m's quarter of the shader's 2 × 2 texture.
    fn uv(m: usize) -> egui::Rect {
        let min = egui::pos2((m % 2) as f32 * 0.5, (m / 2) as f32 * 0.5);
        egui::Rect::from_min_size(min, egui::vec2(0.5, 0.5))
    }

    /// The point (u, v) ∈ [0, 1]² of the disc under `pos`, if any.
    fn hit(&self, pos: egui::Pos2) -> Option<(f64, f64)> {
        (0..4).map(|m| self.disc(m)).find(|d| d.contains(pos)).map(|d| {
            let local = pos - d.min;
            ((local.x / d.width()) as f64, (local.y / d.height()) as f64)
        })
    }
}

/// A viridis bar with its range in metres at both ends; ≤ / ≥ when values were clipped to it.
fn colour_bar(painter: &egui::Painter, bar: egui::Rect, (lo, hi): (f32, f32), (below, above): (bool, bool)) {
    let n = 32;
    for i in 0..n {
        let c = viridis(i as f32 / (n - 1) as f32);
        let x0 = bar.left() + bar.width() * i as f32 / n as f32;
        let cell = egui::Rect::from_min_max(egui::pos2(x0, bar.top()), egui::pos2(x0 + bar.width() / n as f32 + 0.5, bar.bottom()));
        painter.rect_filled(cell, 0.0, egui::Color32::from_rgb(c[0], c[1], c[2]));
    }
    let font = egui::FontId::proportional(10.0);
    let label = |v: f32, clipped: bool, sign: &str| format!("{}{v:.3} m", if clipped { sign } else { "" });
    let grey = egui::Color32::LIGHT_GRAY;
    painter.text(bar.left_bottom() + egui::vec2(0.0, 1.0), egui::Align2::LEFT_TOP, label(lo, below, "≤"), font.clone(), grey);
    painter.text(bar.right_bottom() + egui::vec2(0.0, 1.0), egui::Align2::RIGHT_TOP, label(hi, above, "≥"), font, grey);
}

/// Hovering a map reads the action under the pointer and the four values there; a click
/// executes that action on the mechanism (it becomes data, marked as the user's).
fn probe(ui: &mut egui::Ui, state: &mut ExplorerState, resp: &egui::Response, layout: &MapLayout) {
    let Some((u, v)) = resp.hover_pos().and_then(|pos| layout.hit(pos)) else { return };
    let Some(action) = state.view.slice.action_at(u, v, &state.config.actions) else { return };
    let text = match state.shown_gp() {
        Ok(gp) => {
            let g = crate::gp::GridValues::evaluate(
                &gp,
                state.prior_mean().as_ref(),
                &action.params,
                crate::gp::Acquisition::ucb(&state.config),
            );
            let params: Vec<String> = action.params.iter().map(|p| format!("{p:+.3}")).collect();
            format!(
                "[{}] prior {:.3} · mean {:.3} · σ {:.3} · UCB {:.3}",
                params.join(", "),
                g.prior[0],
                g.prior[0] + g.mean[0],
                g.std[0],
                g.ucb[0]
            )
        }
        Err(e) => format!("cannot read the GP: {e}"),
    };
    ui.small(egui::RichText::new(text).monospace());
    if resp.clicked() {
        state.requests.push(Request::Execute(action));
    }
}

fn convergence(ui: &mut egui::Ui, state: &mut ExplorerState, comparison: &mut super::convergence::Comparison) {
    if let Some(e) = comparison.poll(state.mechanism) {
        state.error = Some(e);
    }
    ui.horizontal(|ui| {
        ui.strong("Convergence");
        if comparison.task.is_some() {
            ui.small("running the comparison…");
        } else if comparison.curves.is_empty() && ui.small_button("compare with GP-UCB and Random").clicked() {
            let b = state.prior_b.as_ref().map(|b| b.mean.clone());
            comparison.start(state.mechanism, &state.config, b);
        }
        for c in &comparison.curves {
            let ends = c.points.last().map(|p| p.0).unwrap_or(0);
            ui.small(egui::RichText::new(format!("{} ({ends})", c.label)).color(super::convergence::colour(Some(c.agent))));
        }
    });
    super::convergence::plot(ui, state, comparison);
}

fn history(ui: &mut egui::Ui, state: &mut ExplorerState) {
    let n = state.steps().len();
    ui.horizontal(|ui| {
        ui.strong("History");
        let mut k = state.shown_steps();
        if n > 0 && ui.add(egui::Slider::new(&mut k, 0..=n).text("after step")).changed() {
            state.requests.push(Request::Scrub(Some(k)));
        }
        if state.view.step.is_some() && ui.button("live").clicked() {
            state.requests.push(Request::Scrub(None));
        }
    });
    let r_star = state.mechanism.max_net_motion(&state.config);
    let mut requests = vec![];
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
                let selected = state.view.step == Some(i + 1);
                if ui.selectable_label(selected, egui::RichText::new(text).monospace().size(11.0)).clicked() {
                    requests.push(Request::Scrub(Some(i + 1)));
                }
            });
        }
    });
    state.requests.extend(requests);
}

/// Window recording: captures every few frames while active; R toggles it, and a recording
/// started by `--record` stops at the episode's end. The GIF goes to screenshots/ (or the path).
pub fn record_system(
    keys: Res<ButtonInput<KeyCode>>,
    wants: Option<Res<bevy_egui::input::EguiWantsInput>>,
    mut recorder: ResMut<super::record::WindowRecorder>,
    mut state: ResMut<ExplorerState>,
    mut commands: Commands,
) {
    let typing = wants.is_some_and(|w| w.wants_keyboard_input());
    let default_path = std::path::PathBuf::from(format!("screenshots/session-{}-{}.gif", state.domain, state.seed));
    let episode_over = state.outcome().is_some() && !state.is_animating();
    let stop = recorder.active && ((!typing && keys.just_pressed(KeyCode::KeyR)) || (recorder.until_episode_end && episode_over));
    if stop {
        match recorder.stop(&default_path) {
            Ok(path) => bevy::log::info!("wrote {}", path.display()),
            Err(e) => state.error = Some(super::fault::Fault::Record(std::sync::Arc::new(e))),
        }
        return;
    }
    if !recorder.active && !typing && keys.just_pressed(KeyCode::KeyR) {
        recorder.start();
    }
    if recorder.tick() {
        let sink = recorder.sink();
        commands.spawn(Screenshot::primary_window()).observe(move |ev: On<bevy::render::view::screenshot::ScreenshotCaptured>| {
            match crate::render::rgba_to_rgb(ev.image.clone()) {
                Ok(img) => {
                    if let Ok(mut r) = sink.lock() {
                        r.push(&img);
                    }
                }
                Err(e) => tracing::error!("recording: a frame is missing: {e}"),
            }
        });
    }
}

/// Keys in the MuJoCo tradition; none act while a text field has the keyboard.
pub fn keyboard_system(
    keys: Res<ButtonInput<KeyCode>>,
    wants: Option<Res<bevy_egui::input::EguiWantsInput>>,
    mut state: ResMut<ExplorerState>,
    mut commands: Commands,
) {
    if wants.is_some_and(|w| w.wants_keyboard_input()) {
        return;
    }
    let pressed = |k| keys.just_pressed(k);
    let requests = [
        (KeyCode::Space, Request::TogglePlay),
        (KeyCode::ArrowRight, Request::Step),
        (KeyCode::ArrowLeft, Request::ScrubBack),
        (KeyCode::Minus, Request::Slower),
        (KeyCode::Equal, Request::Faster),
        (KeyCode::Backspace, Request::Reset),
    ];
    for (key, request) in requests {
        if pressed(key) {
            state.requests.push(request);
        }
    }
    if pressed(KeyCode::Tab) {
        state.view.show_panels = !state.view.show_panels;
    }
    if pressed(KeyCode::KeyG) {
        state.view.show_truth = !state.view.show_truth;
    }
    if pressed(KeyCode::F1) {
        state.view.show_help = !state.view.show_help;
    }
    let ctrl = keys.pressed(KeyCode::ControlLeft) || keys.pressed(KeyCode::ControlRight);
    if ctrl && pressed(KeyCode::KeyP) {
        if let Err(e) = std::fs::create_dir_all("screenshots") {
            state.error = Some(super::fault::Fault::Screenshots(std::sync::Arc::new(e)));
            return;
        }
        let name = format!("screenshots/explorer-{}-{}-{}.png", state.domain, state.seed, state.steps().len());
        commands.spawn(Screenshot::primary_window()).observe(save_to_disk(name));
    }
}

/// A value to three decimals without "−0.000": a door pulled a hair past 90° has a regret of
/// −1e-5, which is zero at this precision.
fn three_decimals(v: f64) -> String {
    let s = format!("{v:.3}");
    if s == "-0.000" { "0.000".into() } else { s }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scene_viewport_lies_between_the_panels() {
        let size = UVec2::new(1280, 720);
        let v = scene_viewport(size, 290.0, 424.0).expect("room between the panels");
        assert_eq!((v.physical_position, v.physical_size), (UVec2::new(290, 0), UVec2::new(566, 720)));
        assert!(scene_viewport(size, 0.0, 0.0).is_none(), "no panels: the whole window");
        assert!(scene_viewport(size, 700.0, 700.0).is_none(), "panels wider than the window leave no viewport");
    }
}
