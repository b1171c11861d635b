//! The egui panels, one file per panel in the style of egui's demo (`View::ui`): each draws
//! from the [`ExplorerState`] it reads and sends what the user asks as [`Request`]s; the
//! panels' own memory (text being typed, cached map textures) lives here, never in the state.
//!
//! | file | panel |
//! |---|---|
//! | `controls` | the left panel: mechanism, agent, prior, playback, status, timeline |
//! | `context` | what the network sees: the context image, prior B's map, the true map |
//! | `maps` | the four polar maps, their markers, colour bars and probe |
//! | `history` | the convergence plot and the step history |

mod context;
mod controls;
mod history;
mod maps;

pub use context::PanelMaps;

use super::camera::{MainCamera, PointerOverUi};
use super::convergence::Comparison;
use super::frame_time::FrameTime;
use super::heatmap::HeatmapView;
use super::maps::ShownHeatmaps;
use super::requests::{Request, Requests};
use super::state::ExplorerState;
use bevy::prelude::*;
use bevy_egui::{EguiContexts, EguiTextureHandle, egui};

#[derive(bevy::ecs::system::SystemParam)]
pub struct Views<'w> {
    context: Res<'w, super::view::ContextView>,
    heatmaps: Res<'w, HeatmapView>,
    shown: Res<'w, ShownHeatmaps>,
    frame: Option<Res<'w, FrameTime>>,
}

/// The prior-path fields while the user types in them (None: showing the state's path).
#[derive(Default)]
pub struct Drafts {
    prior: Option<String>,
    prior_b: Option<String>,
}

/// What only the panels remember between frames.
#[derive(bevy::ecs::system::SystemParam)]
pub struct Memory<'w, 's> {
    drafts: Local<'s, Drafts>,
    maps: ResMut<'w, PanelMaps>,
    truth: Res<'w, super::truth::TruthMap>,
    comparison: Res<'w, Comparison>,
}

/// The egui pass: both side panels, the help overlay and the error window; the 3D camera's
/// viewport follows the panels.
pub fn panel_system(
    mut contexts: EguiContexts,
    state: Res<ExplorerState>,
    mut requests: ResMut<Requests>,
    mut memory: Memory,
    views: Views,
    mut over_ui: ResMut<PointerOverUi>,
    mut main_camera: Query<&mut Camera, With<MainCamera>>,
) -> Result {
    let textures = [&views.context.target, &views.heatmaps.image].map(|t| contexts.add_image(EguiTextureHandle::Strong(t.clone())));
    let ctx = contexts.ctx_mut()?.clone();
    let (left, right) = match state.view().show_panels {
        true => side_panels(&ctx, &state, &mut requests, &mut memory, &views, textures),
        false => (0.0, 0.0),
    };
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
    overlays(&ctx, &state, &mut requests);
    over_ui.0 = ctx.is_pointer_over_egui() || ctx.egui_wants_pointer_input();
    Ok(())
}

/// The left (controls) and right (maps, convergence, history) panels; returns their widths.
fn side_panels(
    ctx: &egui::Context,
    state: &ExplorerState,
    requests: &mut Requests,
    memory: &mut Memory,
    views: &Views,
    [context_tex, heat_tex]: [egui::TextureId; 2],
) -> (f32, f32) {
    let mut root = egui::Ui::new(
        ctx.clone(),
        "viewport".into(),
        egui::UiBuilder::new().layer_id(egui::LayerId::background()).max_rect(ctx.viewport_rect()),
    );
    let left = egui::Panel::left("controls").frame(panel_frame(ctx)).resizable(false).exact_size(290.0).show(&mut root, |ui| {
        egui::ScrollArea::vertical().show(ui, |ui| {
            let frame = views.frame.as_ref().map(|f| f.0);
            controls::controls(ui, state, requests, &mut memory.drafts, frame);
            context::what_the_network_sees(ui, state, context_tex, &mut memory.maps, &memory.truth);
            controls::prior_b_field(ui, state, requests, &mut memory.drafts);
        });
    });
    let right =
        egui::Panel::right("heatmaps").frame(panel_frame(ctx)).resizable(false).exact_size(2.0 * 200.0 + 24.0).show(&mut root, |ui| {
            maps::heatmaps(ui, state, requests, heat_tex, views.shown.0.as_ref());
            ui.separator();
            history::convergence(ui, state, requests, &memory.comparison);
            ui.separator();
            history::history(ui, state, requests);
        });
    (left.response.rect.width(), right.response.rect.width())
}

/// The key help (F1) and the error window.
fn overlays(ctx: &egui::Context, state: &ExplorerState, requests: &mut Requests) {
    if state.view().show_help {
        egui::Window::new("Keys").collapsible(false).resizable(false).anchor(egui::Align2::CENTER_CENTER, [0.0, 0.0]).show(ctx, |ui| {
            egui::Grid::new("keys").num_columns(2).spacing([24.0, 6.0]).show(ui, |ui| {
                for (k, what) in super::keys::KEYS {
                    ui.strong(k);
                    ui.label(what);
                    ui.end_row();
                }
            });
        });
    }
    if let Some(err) = &state.error() {
        egui::Window::new("Error").anchor(egui::Align2::CENTER_BOTTOM, [0.0, -12.0]).collapsible(false).show(ctx, |ui| {
            ui.colored_label(egui::Color32::from_rgb(255, 120, 120), err.to_string());
            ui.horizontal(|ui| {
                if ui.button("Dismiss").clicked() {
                    requests.push(Request::DismissError);
                }
                if state.prior_error().is_some() && ui.button("Retry loading the prior").clicked() {
                    requests.push(Request::RetryPrior);
                }
            });
        });
    }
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
