//! What the network sees: the context image with its keypoints and the prior's top actions,
//! and beside it prior B's map or the simulated true reward map.

use crate::explorer::heatmap::viridis;
use crate::explorer::state::ExplorerState;
use crate::explorer::truth::TruthMap;
use bevy::prelude::*;
use bevy_egui::egui;
use std::sync::Arc;

/// The left panel's map textures, kept between frames.
#[derive(Resource, Default)]
pub struct PanelMaps {
    prior_b: PriorBMap,
    /// The true map's texture and the values it was drawn from.
    truth: Option<(std::sync::Arc<Vec<f64>>, egui::TextureHandle)>,
}

/// The cached polar map of prior B on the current slice (recomputed when either changes).
#[derive(Default)]
pub struct PriorBMap {
    /// (mechanism, slice value, radial parameter, prior B): what the texture shows.
    key: Option<(crate::mechanism::Mechanism, u64, crate::explorer::heatmap::DoorRadial, usize)>,
    texture: Option<egui::TextureHandle>,
}

/// The context image, with prior B's map or the true reward map beside it when shown.
pub fn what_the_network_sees(
    ui: &mut egui::Ui,
    state: &ExplorerState,
    context_tex: egui::TextureId,
    maps: &mut PanelMaps,
    truth: &TruthMap,
) {
    // A second prior's map, or else the true reward map, sits beside the context image.
    let (with_b, with_truth) = (state.prior_b().is_some() && state.agent().uses_prior(), state.view().show_true_map);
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
            true_reward_map(ui, state, truth, &mut maps.truth);
        }
    });
    if with_b {
        true_reward_map(ui, state, truth, &mut maps.truth);
    }
    if let Some(p) = &state.prior() {
        // An ensemble's keypoints are its first member's; the caption stays one line either way.
        let what = match p.members {
            1 => "spatial-softmax keypoints".to_string(),
            m => format!("keypoints of member 1 of {m}"),
        };
        ui.small(format!("{} {what} · orange: the prior's top {} actions", p.keypoints.len(), p.top.len()));
    }
    let render = &state.config().render;
    if render.style != crate::config::RenderStyle::Reference {
        let how = if render.randomise.is_some() { "randomised per mechanism" } else { "one fixed look" };
        ui.small(format!("{} images, {how} ([render])", render.style.name()));
    }
}

/// The context image the network encodes, with its keypoints and the prior's top actions.
fn context_image(ui: &mut egui::Ui, state: &ExplorerState, context_tex: egui::TextureId, scale: f32) {
    let cam = state.config().camera.clone();
    // The texture is the crop itself (`render::Framing::Crop`).
    let size = egui::vec2(scale * (cam.crop_cols[1] - cam.crop_cols[0]) as f32, scale * (cam.crop_rows[1] - cam.crop_rows[0]) as f32);
    let resp = ui.add(egui::Image::new(egui::load::SizedTexture::new(context_tex, size)));
    // Spatial-softmax keypoints: (x, y) in [−1, 1] over the encoder's input, which drops the
    // crop's first row and column.
    if let Some(p) = &state.prior() {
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
        let origin = crate::mechanism::geometry::handle_base_at_rest(state.config(), &state.mechanism());
        let to_image = |w: bevy::math::DVec3| {
            let (u, v) = state.config().camera.project(w.to_array());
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

/// The true reward on the maps' slice, simulated in the background when asked for.
fn true_reward_map(ui: &mut egui::Ui, state: &ExplorerState, truth: &TruthMap, cache: &mut Option<(Arc<Vec<f64>>, egui::TextureHandle)>) {
    if !state.view().show_true_map {
        return;
    }
    let texture = truth.values().map(|(values, m, slice)| match cache {
        Some((drawn, t)) if Arc::ptr_eq(drawn, values) => t.id(),
        _ => {
            let image = crate::explorer::truth::image(values, &m, &slice, state.config());
            let t = ui.ctx().load_texture("true-reward", image, egui::TextureOptions::LINEAR);
            let id = t.id();
            *cache = Some((values.clone(), t));
            id
        }
    });
    match texture {
        Some(t) => {
            ui.image((t, egui::vec2(126.0, 126.0)))
                .on_hover_text("the true reward on the maps' slice: every grid point simulated (0 … r*)");
        }
        None if truth.computing() => {
            ui.small("simulating 800 interactions…");
            ui.ctx().request_repaint();
        }
        None => {}
    }
}

/// Prior B's NN-prior map on the current slice and on the same scale (0 … r*) as the first.
fn prior_b_map(ui: &mut egui::Ui, state: &ExplorerState, cache: &mut PriorBMap, size: f32) {
    let Some(b) = state.prior_b().filter(|_| state.agent().uses_prior()) else { return };
    let slice = state.view().slice;
    let key = (state.mechanism(), slice.fixed.to_bits(), slice.radial, std::sync::Arc::as_ptr(&b.mean) as *const () as usize);
    if cache.key.as_ref() != Some(&key) || cache.texture.is_none() {
        let image =
            crate::explorer::heatmap::polar_disc(&slice, &state.config().actions, state.mechanism().max_net_motion(state.config()), |a| {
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
