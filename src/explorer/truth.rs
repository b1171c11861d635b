//! The true reward map on demand: every point of the maps' slice executed in the simulator in
//! the background (40 × 20 interactions), drawn like prior B's map — what the prior should
//! have predicted.

use super::heatmap::{ANGLES, RADII, Slice};
use crate::action::{Action, Motion, PolicyType};
use crate::config::{ActionBounds, Config};
use crate::mechanism::Mechanism;
use bevy::prelude::*;
use bevy::tasks::{AsyncComputeTaskPool, Task};
use bevy_egui::egui;

/// The true reward on a slice's grid (row-major as `Slice::points`), or the job computing it:
/// started and picked up by [`truth_system`] while the map is shown; the panel draws the values.
#[derive(Resource, Default)]
pub struct TruthMap {
    /// The mechanism and slice the values are (being) simulated for.
    asked: Option<(Mechanism, Slice)>,
    task: Option<Task<Result<Vec<f64>, crate::sim::SimError>>>,
    values: Option<std::sync::Arc<Vec<f64>>>,
}

/// What a map shows: the mechanism, the slice's fixed value, and whether a door's radial axis is q.
fn key((m, slice): (Mechanism, Slice)) -> (Mechanism, u64, bool) {
    (m, slice.fixed.to_bits(), slice.radial == super::heatmap::DoorRadial::Q)
}

/// The map of `values` for `slice` on `m`, as an image (0 … r*).
pub fn image(values: &[f64], m: &Mechanism, slice: &Slice, config: &Config) -> egui::ColorImage {
    let b = &config.actions;
    super::heatmap::polar_disc(slice, b, m.max_net_motion(config), |a| values[grid_index(a, slice, b)])
}

impl TruthMap {
    /// Starts the simulations when the mechanism or slice changed and picks up finished ones
    /// (or says why they failed).
    pub fn update(&mut self, m: Mechanism, slice: Slice, config: &Config) -> Result<(), super::fault::Fault> {
        if self.asked.map(key) != Some(key((m, slice))) {
            self.asked = Some((m, slice));
            self.values = None;
            let config = config.clone();
            self.task = Some(AsyncComputeTaskPool::get().spawn(async move { simulate(&m, &slice, &config) }));
        }
        if let Some(done) = self.task.as_mut().and_then(bevy::tasks::futures::check_ready) {
            self.task = None;
            self.values = Some(std::sync::Arc::new(done.map_err(|e| super::fault::Fault::TrueMap(std::sync::Arc::new(e)))?));
        }
        Ok(())
    }

    /// The values once simulated, with the mechanism and slice they were asked for.
    pub fn values(&self) -> Option<(&std::sync::Arc<Vec<f64>>, Mechanism, Slice)> {
        let (m, slice) = self.asked?;
        Some((self.values.as_ref()?, m, slice))
    }

    pub fn computing(&self) -> bool {
        self.task.is_some()
    }
}

/// Keeps the true map current while it is shown; a failed simulation is shown as a fault (as
/// `poll_comparison` shows a failed comparison).
pub fn truth_system(mut state: ResMut<super::state::ExplorerState>, mut truth: ResMut<TruthMap>) {
    if !state.view().show_true_map {
        return;
    }
    if let Err(e) = truth.update(state.mechanism(), state.view().slice, state.config()) {
        state.report(e);
    }
}

fn simulate(m: &Mechanism, slice: &Slice, config: &Config) -> Result<Vec<f64>, crate::sim::SimError> {
    use rayon::prelude::*;
    let dim = match slice.policy {
        PolicyType::Prismatic => 2,
        PolicyType::Revolute => 3,
    };
    let points = slice.points(&config.actions);
    points
        .par_chunks(dim)
        .map(|x| {
            let a = Action::clamped(slice.policy, x.to_vec(), &config.actions);
            crate::sim::execute(m, &a, config).map(|r| r.net_motion)
        })
        .collect()
}

/// The nearest point of `Slice::points` to an action on the slice.
fn grid_index(a: &Action, slice: &Slice, b: &ActionBounds) -> usize {
    let frac = |v: f64, r: [f64; 2]| (v - r[0]) / (r[1] - r[0]);
    let (i, j) = match a.motion() {
        Motion::Slide { pitch, q } => {
            let i = (frac(pitch, b.prismatic_pitch) * (ANGLES - 1) as f64).round();
            (i, (frac(q, b.prismatic_q) * (RADII - 1) as f64).round())
        }
        Motion::Turn { pitch, radius, q } => {
            let i = (frac(pitch, b.revolute_pitch) * ANGLES as f64).round() % ANGLES as f64;
            let radial = match slice.radial {
                super::heatmap::DoorRadial::Radius => frac(radius, b.revolute_radius),
                super::heatmap::DoorRadial::Q => frac(q, [b.revolute_q[1], b.revolute_q[0]]),
            };
            (i, (radial * (RADII - 1) as f64).round())
        }
    };
    let (i, j) = (i.clamp(0.0, (ANGLES - 1) as f64) as usize, j.clamp(0.0, (RADII - 1) as f64) as usize);
    j * ANGLES + i
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_index_finds_the_point_an_action_came_from() {
        let c = Config::default();
        for slice in [
            Slice { policy: PolicyType::Prismatic, radial: super::super::heatmap::DoorRadial::Radius, fixed: 0.0 },
            Slice { policy: PolicyType::Revolute, radial: super::super::heatmap::DoorRadial::Radius, fixed: -1.2 },
            Slice { policy: PolicyType::Revolute, radial: super::super::heatmap::DoorRadial::Q, fixed: 0.1 },
        ] {
            let dim = if slice.policy == PolicyType::Prismatic { 2 } else { 3 };
            let points = slice.points(&c.actions);
            for k in [0, 7, 41, 399, 799] {
                let a = Action::clamped(slice.policy, points[k * dim..(k + 1) * dim].to_vec(), &c.actions);
                assert_eq!(grid_index(&a, &slice, &c.actions), k, "{slice:?} point {k}");
            }
        }
    }
}
