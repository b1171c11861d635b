//! Parameterised actions (spec §4) and their trajectories (§5).
//!
//! An action is a policy type plus its varied parameters: Prismatic [pitch, q] and Revolute
//! [pitch, radius, q]. The vector order is the one the GP and the network see.

use crate::config::{ActionBounds, Config};
use crate::mechanism::{Mechanism, MechanismKind, MechanismParams};
use bevy::math::{DQuat, DVec3};
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Policy type; index 0 is Prismatic and 1 Revolute, as the reference's `name_lookup`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum PolicyType {
    Prismatic,
    Revolute,
}

impl PolicyType {
    pub fn dim(self) -> usize {
        match self {
            PolicyType::Prismatic => 2,
            PolicyType::Revolute => 3,
        }
    }

    pub fn index(self) -> usize {
        match self {
            PolicyType::Prismatic => 0,
            PolicyType::Revolute => 1,
        }
    }

    /// The type that matches a mechanism (Slider → Prismatic, Door → Revolute).
    pub fn matched(kind: MechanismKind) -> Self {
        match kind {
            MechanismKind::Slider => PolicyType::Prismatic,
            MechanismKind::Door => PolicyType::Revolute,
        }
    }

    /// Bounds of each varied parameter, in vector order.
    pub fn bounds(self, b: &ActionBounds) -> Vec<[f64; 2]> {
        match self {
            PolicyType::Prismatic => vec![b.prismatic_pitch, b.prismatic_q],
            PolicyType::Revolute => vec![b.revolute_pitch, b.revolute_radius, b.revolute_q],
        }
    }

    pub fn param_names(self) -> &'static [&'static str] {
        match self {
            PolicyType::Prismatic => &["pitch", "q"],
            PolicyType::Revolute => &["pitch", "radius", "q"],
        }
    }
}

/// Why an action cannot be built.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ActionError {
    #[error("a {policy:?} action has {expected} parameters ({names}), got {got}")]
    WrongLength { policy: PolicyType, expected: usize, got: usize, names: String },
    #[error("action parameter `{name}` = {value} is outside its bounds [{lo}, {hi}]")]
    OutOfBounds { name: &'static str, value: f64, lo: f64, hi: f64 },
    #[error("action parameter `{name}` is not a finite number ({value})")]
    NotFinite { name: &'static str, value: f64 },
}

/// An action's parameters by name. The vector in [`Action::params`] is what the GP and the
/// network see; code that means "the pitch" or "the radius" reads it through this.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Motion {
    /// Prismatic: move the handle by `q` (m, signed) along e = Ry(pitch)·x̂.
    Slide { pitch: f64, q: f64 },
    /// Revolute: turn the handle by `q` (rad) on a circle of `radius` (m) about a hinge axis
    /// set by `pitch`.
    Turn { pitch: f64, radius: f64, q: f64 },
}

impl Motion {
    pub fn pitch(self) -> f64 {
        match self {
            Motion::Slide { pitch, .. } | Motion::Turn { pitch, .. } => pitch,
        }
    }
}

/// A concrete action: policy type and parameter vector, checked against the bounds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Action {
    pub policy: PolicyType,
    pub params: Vec<f64>,
}

impl Action {
    /// Builds an action, rejecting a wrong length, NaN or an out-of-bounds value.
    pub fn new(policy: PolicyType, params: Vec<f64>, bounds: &ActionBounds) -> Result<Self, ActionError> {
        let names = policy.param_names();
        if params.len() != policy.dim() {
            return Err(ActionError::WrongLength { policy, expected: policy.dim(), got: params.len(), names: names.join(", ") });
        }
        for ((&v, b), &name) in params.iter().zip(policy.bounds(bounds)).zip(names) {
            if !v.is_finite() {
                return Err(ActionError::NotFinite { name, value: v });
            }
            // A hair of slack so values printed and parsed back at the bound stay valid.
            let tol = 1e-9 * (b[1] - b[0]);
            if v < b[0] - tol || v > b[1] + tol {
                return Err(ActionError::OutOfBounds { name, value: v, lo: b[0], hi: b[1] });
            }
        }
        Ok(Action { policy, params })
    }

    /// Clamps into the bounds (for optimiser output that may sit a rounding error outside).
    pub fn clamped(policy: PolicyType, mut params: Vec<f64>, bounds: &ActionBounds) -> Self {
        for (v, b) in params.iter_mut().zip(policy.bounds(bounds)) {
            *v = v.clamp(b[0], b[1]);
        }
        Action { policy, params }
    }

    /// A uniformly random action of the given type (§4.1 "Random action").
    pub fn random(policy: PolicyType, rng: &mut impl Rng, bounds: &ActionBounds) -> Self {
        let params = policy.bounds(bounds).iter().map(|b| rng.random_range(b[0]..=b[1])).collect();
        Action { policy, params }
    }

    /// The mechanism's ground-truth action (§4.2, §4.3).
    pub fn ground_truth(m: &Mechanism, config: &Config) -> Self {
        match &m.params {
            MechanismParams::Slider(s) => {
                Action { policy: PolicyType::Prismatic, params: vec![-s.angle, (s.range / 2.0).min(config.actions.prismatic_q[1])] }
            }
            MechanismParams::Door(d) => Action {
                policy: PolicyType::Revolute,
                params: vec![if d.flipped { 0.0 } else { PI }, d.radius(config), config.actions.revolute_q[0]],
            },
        }
    }

    /// The parameters by name (the vector's length is the policy's, by construction).
    pub fn motion(&self) -> Motion {
        let p = |i: usize| self.params.get(i).copied().unwrap_or(0.0);
        match self.policy {
            PolicyType::Prismatic => Motion::Slide { pitch: p(0), q: p(1) },
            PolicyType::Revolute => Motion::Turn { pitch: p(0), radius: p(1), q: p(2) },
        }
    }

    /// Goal configuration q (last parameter for both types).
    pub fn q(&self) -> f64 {
        match self.motion() {
            Motion::Slide { q, .. } | Motion::Turn { q, .. } => q,
        }
    }

    /// Forward kinematics: the commanded handle-base position at configuration `s`, for an
    /// action whose origin is the handle base `origin`.
    pub fn forward_kinematics(&self, origin: DVec3, s: f64) -> DVec3 {
        match self.motion() {
            Motion::Slide { pitch, .. } => {
                // e = Ry(pitch)·x̂ = (cos p, 0, −sin p).
                origin + s * DVec3::new(pitch.cos(), 0.0, -pitch.sin())
            }
            Motion::Turn { pitch, radius: r, .. } => {
                let world_from_action = DQuat::from_rotation_y(pitch);
                let centre = origin + world_from_action * DVec3::new(-r, 0.0, 0.0);
                centre + world_from_action * (DQuat::from_rotation_z(-s) * DVec3::new(r, 0.0, 0.0))
            }
        }
    }

    /// World centre of rotation of a revolute action (None for prismatic).
    pub fn rotation_centre(&self, origin: DVec3) -> Option<DVec3> {
        match self.motion() {
            Motion::Turn { pitch, radius, .. } => Some(origin + DQuat::from_rotation_y(pitch) * DVec3::new(-radius, 0.0, 0.0)),
            Motion::Slide { .. } => None,
        }
    }

    /// §5: waypoints every `step` in configuration space from 0 towards q, start included,
    /// then the goal itself.
    pub fn trajectory(&self, origin: DVec3, step: f64) -> Vec<DVec3> {
        let q = self.q();
        let sign = if q >= 0.0 { 1.0 } else { -1.0 };
        let mut waypoints = Vec::new();
        let mut k = 0usize;
        loop {
            let s = sign * step * k as f64;
            if s.abs() >= q.abs() || k >= MAX_WAYPOINTS {
                break;
            }
            waypoints.push(self.forward_kinematics(origin, s));
            k += 1;
        }
        waypoints.push(self.forward_kinematics(origin, q));
        waypoints
    }
}

/// A dense grid over the whole action space of `policy`, row-major (`counts.len()` numbers per
/// point, the first parameter slowest): `counts[k]` values of parameter k, bounds included —
/// except the revolute hinge pitch, whose [0, 2π) does not repeat its seam.
pub fn dense_grid(policy: PolicyType, bounds: &ActionBounds, counts: &[usize]) -> Vec<f64> {
    let ranges = policy.bounds(bounds);
    let value = |k: usize, i: usize| {
        let (r, n) = (ranges[k], counts[k]);
        let denominator = if policy == PolicyType::Revolute && k == 0 { n } else { n - 1 };
        r[0] + (r[1] - r[0]) * i as f64 / denominator as f64
    };
    let total: usize = counts.iter().product();
    let mut xs = Vec::with_capacity(total * counts.len());
    for flat in 0..total {
        let mut rest = flat;
        let mut index = vec![0; counts.len()];
        for k in (0..counts.len()).rev() {
            index[k] = rest % counts[k];
            rest /= counts[k];
        }
        xs.extend(index.iter().enumerate().map(|(k, &i)| value(k, i)));
    }
    xs
}

/// The reference's cap on intermediate waypoints per trajectory (§5; the default bounds and
/// step give at most 158, so it never binds there).
pub const MAX_WAYPOINTS: usize = 400;

/// Parses "a,b[,c]" into numbers, with an error that quotes the bad piece.
pub fn parse_action_list(text: &str) -> Result<Vec<f64>, String> {
    text.split(',').map(|t| t.trim().parse::<f64>().map_err(|e| format!("`{}` is not a number ({e})", t.trim()))).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn motion_names_the_vector_in_the_order_the_gp_sees() {
        let b = Config::default().actions;
        let slide = Action::new(PolicyType::Prismatic, vec![-1.0, 0.1], &b).unwrap();
        assert_eq!(slide.motion(), Motion::Slide { pitch: -1.0, q: 0.1 });
        let turn = Action::new(PolicyType::Revolute, vec![2.0, 0.1, -0.5], &b).unwrap();
        assert_eq!(turn.motion(), Motion::Turn { pitch: 2.0, radius: 0.1, q: -0.5 });
        assert_eq!((slide.q(), turn.q(), turn.motion().pitch()), (0.1, -0.5, 2.0));
        assert!(slide.rotation_centre(DVec3::ZERO).is_none() && turn.rotation_centre(DVec3::ZERO).is_some());
    }

    #[test]
    fn trajectory_lengths_match_the_reference() {
        let c = Config::default();
        let rev = Action::new(PolicyType::Revolute, vec![PI, 0.1, -PI / 2.0], &c.actions).unwrap();
        assert_eq!(rev.trajectory(DVec3::ZERO, 0.01).len(), 159);
        let pri = Action::new(PolicyType::Prismatic, vec![-0.3, 0.25], &c.actions).unwrap();
        assert_eq!(pri.trajectory(DVec3::ZERO, 0.01).len(), 26);
        let pri = Action::new(PolicyType::Prismatic, vec![-0.3, -0.137], &c.actions).unwrap();
        let t = pri.trajectory(DVec3::ZERO, 0.01);
        assert_eq!(t.len(), 15);
        assert_eq!(t[0], DVec3::ZERO);
        assert!((t.last().unwrap().length() - 0.137).abs() < 1e-12);
    }

    #[test]
    fn kinematics_follow_the_spec() {
        let c = Config::default();
        // Prismatic pitch −a moves along (cos a, 0, sin a).
        let a = 0.8;
        let pri = Action::new(PolicyType::Prismatic, vec![-a, 0.1], &c.actions).unwrap();
        let p = pri.forward_kinematics(DVec3::ZERO, 0.1);
        assert!((p - 0.1 * DVec3::new(a.cos(), 0.0, a.sin())).length() < 1e-12);
        // Revolute pitch π: hinge on +x, q = −π/2 swings the handle to +y with chord √2·r.
        let r = 0.1;
        let rev = Action::new(PolicyType::Revolute, vec![PI, r, -PI / 2.0], &c.actions).unwrap();
        let centre = rev.rotation_centre(DVec3::ZERO).unwrap();
        assert!((centre - DVec3::new(r, 0.0, 0.0)).length() < 1e-12);
        let end = rev.forward_kinematics(DVec3::ZERO, -PI / 2.0);
        assert!((end - DVec3::new(r, r, 0.0)).length() < 1e-12, "{end}");
        assert!((end.length() - 2f64.sqrt() * r).abs() < 1e-12);
    }

    #[test]
    fn dense_grids_cover_the_bounds_without_repeating_the_hinge_seam() {
        let c = Config::default();
        let b = &c.actions;
        let g = dense_grid(PolicyType::Prismatic, b, &[3, 2]);
        assert_eq!(
            g,
            vec![
                b.prismatic_pitch[0],
                b.prismatic_q[0],
                b.prismatic_pitch[0],
                b.prismatic_q[1],
                0.5 * (b.prismatic_pitch[0] + b.prismatic_pitch[1]),
                b.prismatic_q[0],
                0.5 * (b.prismatic_pitch[0] + b.prismatic_pitch[1]),
                b.prismatic_q[1],
                b.prismatic_pitch[1],
                b.prismatic_q[0],
                b.prismatic_pitch[1],
                b.prismatic_q[1]
            ]
        );
        let r = dense_grid(PolicyType::Revolute, b, &[4, 2, 3]);
        assert_eq!(r.len(), 4 * 2 * 3 * 3);
        let pitches: Vec<f64> = r.chunks(3).map(|x| x[0]).step_by(6).collect();
        let span = b.revolute_pitch[1] - b.revolute_pitch[0];
        assert_eq!(pitches, (0..4).map(|i| b.revolute_pitch[0] + span * i as f64 / 4.0).collect::<Vec<_>>(), "2π is not repeated");
        assert_eq!(
            (r[2], r[5], r[8]),
            (b.revolute_q[0], 0.5 * (b.revolute_q[0] + b.revolute_q[1]), b.revolute_q[1]),
            "the last parameter fastest"
        );
    }

    #[test]
    fn bad_actions_are_rejected() {
        let c = Config::default();
        assert!(matches!(
            Action::new(PolicyType::Prismatic, vec![0.5, 0.1], &c.actions),
            Err(ActionError::OutOfBounds { name: "pitch", .. })
        ));
        assert!(matches!(Action::new(PolicyType::Revolute, vec![0.5, 0.1], &c.actions), Err(ActionError::WrongLength { .. })));
        assert!(matches!(Action::new(PolicyType::Prismatic, vec![f64::NAN, 0.1], &c.actions), Err(ActionError::NotFinite { .. })));
        assert!(parse_action_list("1,x").unwrap_err().contains("`x`"));
        assert_eq!(parse_action_list("-1.5, 0.2").unwrap(), vec![-1.5, 0.2]);
    }
}
