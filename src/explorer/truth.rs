//! The true reward map on demand: every point of the maps' slice executed in the simulator in
//! the background (40 × 20 interactions), drawn like prior B's map — what the prior should
//! have predicted.

use super::heatmap::{ANGLES, RADII, Slice};
use crate::action::{Action, Motion, PolicyType};
use crate::config::{ActionBounds, Config};
use crate::mechanism::Mechanism;
use bevy::tasks::{AsyncComputeTaskPool, Task};
use bevy_egui::egui;

/// The true reward on a slice's grid (row-major as `Slice::points`), or the job computing it.
#[derive(Default)]
pub struct TruthMap {
    key: Option<(Mechanism, u64, bool)>,
    task: Option<Task<Result<Vec<f64>, crate::sim::SimError>>>,
    texture: Option<egui::TextureHandle>,
}

impl TruthMap {
    /// Starts the simulations when the mechanism or slice changed, picks up finished ones, and
    /// returns the map's texture once it exists (or why the simulations failed).
    pub fn update(
        &mut self,
        ctx: &egui::Context,
        m: Mechanism,
        slice: Slice,
        config: &Config,
    ) -> Result<Option<egui::TextureId>, super::fault::Fault> {
        let key = (m, slice.fixed.to_bits(), slice.radial == super::heatmap::DoorRadial::Q);
        if self.key != Some(key) {
            self.key = Some(key);
            self.texture = None;
            let config = config.clone();
            self.task = Some(AsyncComputeTaskPool::get().spawn(async move { simulate(&m, &slice, &config) }));
        }
        if let Some(done) = self.task.as_mut().and_then(bevy::tasks::futures::check_ready) {
            self.task = None;
            match done {
                Ok(values) => {
                    let b = &config.actions;
                    let image = super::heatmap::polar_disc(&slice, b, m.max_net_motion(config), |a| values[grid_index(a, &slice, b)]);
                    self.texture = Some(ctx.load_texture("true-reward", image, egui::TextureOptions::LINEAR));
                }
                Err(e) => return Err(super::fault::Fault::TrueMap(std::sync::Arc::new(e))),
            }
        }
        Ok(self.texture.as_ref().map(|t| t.id()))
    }

    pub fn computing(&self) -> bool {
        self.task.is_some()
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
