//! The four polar maps (NN prior, GP mean, σ, UCB) drawn from the shader's texture, with what
//! every map marks, their colour bars, the door slice controls and the probe under the pointer.

use crate::explorer::heatmap::{DoorRadial, HeatmapValues, Map, Slice, viridis};
use crate::explorer::requests::{Request, Requests};
use crate::explorer::state::ExplorerState;
use crate::mechanism::MechanismKind;
use bevy_egui::egui;

/// The four maps in a 2 × 2 grid, with their header, markers, colour bars and the probe.
pub fn heatmaps(ui: &mut egui::Ui, state: &ExplorerState, requests: &mut Requests, tex: egui::TextureId, values: Option<&HeatmapValues>) {
    heatmap_header(ui, state, requests);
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
            map.title_for(state.agent().guided()),
            egui::FontId::proportional(11.0),
            egui::Color32::WHITE,
        );
        markers.draw(&painter, disc);
        if let Some(vals) = values {
            let unit = if *map == Map::Ucb && state.agent().guided() { "" } else { " m" };
            colour_bar(&painter, layout.bar(m), vals.ranges[m], vals.clipped[m], unit);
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
    let limit = state.config().search.redundant_correlation;
    if limit < 1.0 {
        ui.small(format!(
            "{} grey: what exploration passes over (correlation with a try > {limit})",
            Map::Ucb.title_for(state.agent().guided())
        ));
    }
    ui.small("GP mean = prior + GP residual · hover a map to read it, click to execute that action");
    probe(ui, state, requests, &resp, &layout);
}

/// The header over the maps: truth toggles and, for doors, the slice through the third parameter.
fn heatmap_header(ui: &mut egui::Ui, state: &ExplorerState, requests: &mut Requests) {
    let door = state.domain() == MechanismKind::Door;
    ui.horizontal(|ui| {
        ui.strong("Action space");
        let (mut truth, mut true_map) = (state.view().show_truth, state.view().show_true_map);
        if ui.checkbox(&mut truth, "truth").on_hover_text("the ground-truth action (green), which no agent sees").changed() {
            requests.push(Request::ShowTruth(truth));
        }
        let hint = "simulate the true reward on this slice in the background (left panel)";
        if ui.checkbox(&mut true_map, "true map").on_hover_text(hint).changed() {
            requests.push(Request::ShowTrueMap(true_map));
        }
        if door {
            ui.label("radius:");
            let mut r = state.view().slice.radial;
            ui.selectable_value(&mut r, DoorRadial::Radius, "r");
            ui.selectable_value(&mut r, DoorRadial::Q, "q");
            if r != state.view().slice.radial {
                // The slice starts at the best estimate's value (or mid-range): never the truth.
                let b = &state.config().actions;
                let best = state.shown_test().map(|t| t.result.action.params.clone());
                let fixed = match r {
                    DoorRadial::Radius => best.map_or(b.revolute_q[0], |p| p[2]),
                    DoorRadial::Q => best.map_or(0.5 * (b.revolute_radius[0] + b.revolute_radius[1]), |p| p[1]),
                };
                let slice = Slice { radial: r, fixed, ..state.view().slice };
                requests.push(Request::SetSlice { slice, follows_best: state.view().slice_follows_best });
            }
        }
    });
    if door {
        ui.horizontal(|ui| {
            let b = &state.config().actions;
            let (label, range) = match state.view().slice.radial {
                DoorRadial::Radius => ("q", b.revolute_q),
                DoorRadial::Q => ("radius", b.revolute_radius),
            };
            ui.label(format!("slice {label} ="));
            let mut v = state.view().slice.fixed;
            let resp = ui.add(egui::Slider::new(&mut v, range[0]..=range[1]).fixed_decimals(3));
            if resp.changed() && (resp.dragged() || resp.clicked() || resp.has_focus()) {
                requests.push(Request::SetSlice { slice: Slice { fixed: v, ..state.view().slice }, follows_best: false });
            }
            let mut follows = state.view().slice_follows_best;
            if ui.checkbox(&mut follows, "best").changed() {
                requests.push(Request::SetSlice { slice: state.view().slice, follows_best: follows });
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
        let (slice, bounds) = (&state.view().slice, &state.config().actions);
        let at = |a: &crate::action::Action| slice.uv(a, bounds);
        let r_star = state.mechanism().max_net_motion(state.config()) as f32;
        let k = state.shown_steps();
        let next = if k == state.steps().len() {
            state.animation().filter(|a| !a.interaction.is_done()).and_then(|a| at(a.interaction.action()))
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
            truth: state
                .view()
                .show_truth
                .then(|| crate::action::Action::ground_truth(&state.mechanism(), state.config()))
                .and_then(|a| at(&a)),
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

/// A viridis bar with its range at both ends (`unit`: metres, or none for πBO's log
/// acquisition); ≤ / ≥ when values were clipped to it.
fn colour_bar(painter: &egui::Painter, bar: egui::Rect, (lo, hi): (f32, f32), (below, above): (bool, bool), unit: &str) {
    let n = 32;
    for i in 0..n {
        let c = viridis(i as f32 / (n - 1) as f32);
        let x0 = bar.left() + bar.width() * i as f32 / n as f32;
        let cell = egui::Rect::from_min_max(egui::pos2(x0, bar.top()), egui::pos2(x0 + bar.width() / n as f32 + 0.5, bar.bottom()));
        painter.rect_filled(cell, 0.0, egui::Color32::from_rgb(c[0], c[1], c[2]));
    }
    let font = egui::FontId::proportional(10.0);
    let label = |v: f32, clipped: bool, sign: &str| format!("{}{v:.3}{unit}", if clipped { sign } else { "" });
    let grey = egui::Color32::LIGHT_GRAY;
    painter.text(bar.left_bottom() + egui::vec2(0.0, 1.0), egui::Align2::LEFT_TOP, label(lo, below, "≤"), font.clone(), grey);
    painter.text(bar.right_bottom() + egui::vec2(0.0, 1.0), egui::Align2::RIGHT_TOP, label(hi, above, "≥"), font, grey);
}

/// Hovering a map reads the action under the pointer and the four values there; a click
/// executes that action on the mechanism (it becomes data, marked as the user's).
fn probe(ui: &mut egui::Ui, state: &ExplorerState, requests: &mut Requests, resp: &egui::Response, layout: &MapLayout) {
    let Some((u, v)) = resp.hover_pos().and_then(|pos| layout.hit(pos)) else { return };
    let Some(action) = state.view().slice.action_at(u, v, &state.config().actions) else { return };
    let text = match state.shown_view() {
        Ok(view) => {
            let network = state.prior_mean();
            let g =
                crate::gp::GridValues::evaluate_guided(&view.gp, view.prior.as_ref(), network.as_ref(), &action.params, view.acquisition);
            let network = network.mean(&action.params);
            let params: Vec<String> = action.params.iter().map(|p| format!("{p:+.3}")).collect();
            let acq = if view.acquisition.guided.is_some() { "πBO" } else { "UCB" };
            format!("[{}] prior {network:.3} · mean {:.3} · σ {:.3} · {acq} {:.3}", params.join(", "), g.mean[0], g.std[0], g.ucb[0])
        }
        Err(e) => format!("cannot read the GP: {e}"),
    };
    ui.small(egui::RichText::new(text).monospace());
    if resp.clicked() {
        requests.push(Request::Execute(action));
    }
}
