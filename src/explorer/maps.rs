//! Keeps the four polar maps current: a grid job on the async pool whenever the state changed,
//! its values uploaded to the shader's texture when done.

use super::fault::Fault;
use super::heatmap::{self, HeatmapTask, HeatmapValues};
use super::on_demand::request_render;
use super::state::ExplorerState;
use crate::mechanism::MechanismKind;
use bevy::prelude::*;
use std::sync::Arc;

/// Heatmap values currently uploaded (for the colour bars).
#[derive(Resource, Default)]
pub struct ShownHeatmaps(pub Option<HeatmapValues>);

/// Starts a grid computation when the state changed, uploads finished ones.
pub fn heatmap_system(world: &mut World) {
    let done = world.resource_mut::<HeatmapTask>().0.as_mut().and_then(bevy::tasks::futures::check_ready);
    if let Some(values) = done {
        world.resource_mut::<HeatmapTask>().0 = None;
        if let Some(t0) = world.resource_mut::<HeatmapTask>().1.take() {
            world.resource_mut::<heatmap::HeatmapLatency>().0.push(t0.elapsed().as_secs_f64() * 1e3);
        }
        let door = world.resource::<ExplorerState>().domain() == MechanismKind::Door;
        heatmap::upload(world, &values, door);
        let cam = world.resource::<heatmap::HeatmapView>().camera;
        request_render(world, cam);
        world.resource_mut::<ShownHeatmaps>().0 = Some(values);
    }
    // The maps wait for the prior the agent believes in (`set_prior` marks them dirty again):
    // before it, the pre-trained GP has no kernel and CPP's maps would be GP-UCB's.
    let state = world.resource::<ExplorerState>();
    if world.resource::<HeatmapTask>().0.is_some() || !state.view().heatmap_dirty || state.waiting_for_prior() {
        return;
    }
    let job = {
        let mut s = world.resource_mut::<ExplorerState>();
        s.maps_started();
        let view = match s.shown_view() {
            Ok(view) => view,
            Err(e) => return s.report(Fault::Maps(Arc::new(e))),
        };
        heatmap::HeatmapJob {
            gp: view.gp,
            network: s.prior_mean(),
            prior: view.prior,
            slice: s.view().slice,
            bounds: s.config().actions.clone(),
            acq: view.acquisition,
            r_star: s.mechanism().max_net_motion(s.config()),
            redundant_correlation: s.config().search.redundant_correlation,
        }
    };
    let t0 = std::time::Instant::now();
    let task = heatmap::spawn_job(job);
    *world.resource_mut::<HeatmapTask>() = HeatmapTask(Some(task), Some(t0));
}
