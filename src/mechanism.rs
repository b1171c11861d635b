//! Mechanism parameters (spec §2): plain serde data, drawn from a `u64` seed with the reference
//! distributions and the placement rejection of §2.4.
//!
//! Geometry helpers here are the single source of truth for both the physics (`sim`) and the
//! renderers (`render`, `explorer`): every pose is derived from these parameters and the config.

use crate::config::Config;
use bevy::math::{DQuat, DVec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Evaluation (novel) mechanisms have seeds from here on; training data uses seeds below it.
pub const EVAL_SEED_START: u64 = 1_000_000;

/// Which kind of mechanism a busybox holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum MechanismKind {
    Slider,
    Door,
}

impl MechanismKind {
    pub fn name(self) -> &'static str {
        match self {
            MechanismKind::Slider => "slider",
            MechanismKind::Door => "door",
        }
    }
}

impl std::str::FromStr for MechanismKind {
    type Err = String;
    /// The inverse of [`MechanismKind::name`].
    fn from_str(s: &str) -> Result<Self, String> {
        [MechanismKind::Slider, MechanismKind::Door]
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| format!("`{s}` is not slider or door"))
    }
}

impl std::fmt::Display for MechanismKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// §2.2: a prismatic handle on a track. Offsets are board coordinates (from the board centre).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SliderParams {
    pub x_offset: f64,
    pub z_offset: f64,
    /// Full track length; the handle starts mid-track and moves ±range/2.
    pub range: f64,
    /// Axis angle a ∈ [0, π] from world +x towards +z.
    pub angle: f64,
}

/// §2.3: a door on a vertical hinge. Offsets are board coordinates of the hinge.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DoorParams {
    pub x_offset: f64,
    pub z_offset: f64,
    pub width: f64,
    pub height: f64,
    pub handle_offset_z: f64,
    /// Not flipped: the plate extends towards −x and opens with θ < 0; flipped: +x, θ > 0.
    pub flipped: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", content = "params", rename_all = "lowercase")]
pub enum MechanismParams {
    Slider(SliderParams),
    Door(DoorParams),
}

/// One busybox with its single mechanism, and the seed it was drawn from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Mechanism {
    pub seed: u64,
    pub params: MechanismParams,
}

/// Axis-aligned box in board coordinates (x, z).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoardBox {
    pub x: [f64; 2],
    pub z: [f64; 2],
}

impl BoardBox {
    /// Open overlap test (touching is allowed), as aabbtree's `overlaps(closed=False)`.
    pub fn overlaps(&self, other: &BoardBox) -> bool {
        self.x[0] < other.x[1] && other.x[0] < self.x[1] && self.z[0] < other.z[1] && other.z[0] < self.z[1]
    }
}

/// Stable per-purpose RNG streams derived from one seed, so that adding a new consumer never
/// shifts the numbers another one sees.
pub fn rng_for(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream);
    rng
}

/// RNG streams (the second argument of [`rng_for`]).
pub mod streams {
    pub const MECHANISM: u64 = 1;
    pub const CANDIDATES: u64 = 2;
    pub const RANDOM_ACTIONS: u64 = 3;
    pub const AGENT: u64 = 4;
    /// The closed loop's random actions on a stream mechanism (`random_per_mechanism`).
    pub const CONTINUAL_RANDOM: u64 = 5;
}

/// The four walls of §2.4, in board coordinates.
fn walls(config: &Config) -> [BoardBox; 4] {
    let w = config.busybox.width / 2.0;
    let h = config.busybox.height / 2.0;
    let big = 10.0;
    [
        BoardBox { x: [-big, big], z: [h, big] },
        BoardBox { x: [-big, big], z: [-big, -h + config.busybox.gripper_gap] },
        BoardBox { x: [-big, -w], z: [-big, big] },
        BoardBox { x: [w, big], z: [-big, big] },
    ]
}

impl SliderParams {
    /// Draws one candidate from the §2.2 distribution (before rejection).
    pub fn draw(rng: &mut impl Rng, config: &Config) -> Self {
        let (w, h) = (config.busybox.width, config.busybox.height);
        let s = &config.slider;
        SliderParams {
            x_offset: rng.random_range(-w / 2.0..w / 2.0),
            z_offset: rng.random_range(-h / 2.0..h / 2.0),
            range: rng.random_range(s.range_min..s.range_max),
            angle: rng.random_range(0.0..PI),
        }
    }

    pub fn bounding_box(&self, config: &Config) -> BoardBox {
        let r = config.slider.handle_radius;
        let hx = self.angle.cos().abs() * self.range / 2.0 + r;
        let hz = self.angle.sin() * self.range / 2.0 + r;
        BoardBox { x: [self.x_offset - hx, self.x_offset + hx], z: [self.z_offset - hz, self.z_offset + hz] }
    }

    /// World direction the handle moves along: u = (cos a, 0, sin a).
    pub fn world_axis(&self, config: &Config) -> DVec3 {
        let tilt = if config.slider.reference_tilt_157 { 1.57 } else { PI / 2.0 };
        // Joint axis (cos a, sin a, 0) in a frame rotated about x by `tilt`.
        DQuat::from_rotation_x(tilt) * DVec3::new(self.angle.cos(), self.angle.sin(), 0.0)
    }

    pub fn max_net_motion(&self) -> f64 {
        self.range / 2.0
    }
}

impl DoorParams {
    pub fn draw(rng: &mut impl Rng, config: &Config) -> Self {
        let (w, h) = (config.busybox.width, config.busybox.height);
        let d = &config.door;
        let x_offset = rng.random_range(-w / 2.0..w / 2.0);
        let z_offset = rng.random_range(-h / 2.0..h / 2.0);
        let width = rng.random_range(d.width_min..d.width_max);
        let height = rng.random_range(d.height_min..d.height_max);
        let m = height / 2.0 - d.handle_z_margin;
        let handle_offset_z = rng.random_range(-m..m);
        let flipped = rng.random_bool(0.5);
        DoorParams { x_offset, z_offset, width, height, handle_offset_z, flipped }
    }

    pub fn bounding_box(&self) -> BoardBox {
        let x = if self.flipped { [self.x_offset, self.x_offset + self.width] } else { [self.x_offset - self.width, self.x_offset] };
        BoardBox { x, z: [self.z_offset - self.height / 2.0, self.z_offset + self.height / 2.0] }
    }

    /// +1 if not flipped, −1 if flipped (the reference's `dir`).
    pub fn dir(&self) -> f64 {
        if self.flipped { -1.0 } else { 1.0 }
    }

    /// Distance from the hinge line to the handle axis: w − 0.02 (`get_radius_x`).
    pub fn radius(&self, config: &Config) -> f64 {
        self.width - config.door.handle_radius - config.door.handle_margin
    }

    pub fn max_net_motion(&self, config: &Config) -> f64 {
        std::f64::consts::SQRT_2 * self.radius(config)
    }

    /// Joint limits [lower, upper] of the hinge angle.
    pub fn limits(&self, config: &Config) -> [f64; 2] {
        if self.flipped { [0.0, config.door.limit] } else { [-config.door.limit, 0.0] }
    }
}

impl Mechanism {
    /// Draws a mechanism of `kind` from `seed`, with rejection until it fits on the board.
    pub fn from_seed(kind: MechanismKind, seed: u64, config: &Config) -> Self {
        let mut rng = rng_for(seed, streams::MECHANISM);
        let walls = walls(config);
        let params = loop {
            let (params, bbox) = match kind {
                MechanismKind::Slider => {
                    let p = SliderParams::draw(&mut rng, config);
                    (MechanismParams::Slider(p), p.bounding_box(config))
                }
                MechanismKind::Door => {
                    let p = DoorParams::draw(&mut rng, config);
                    (MechanismParams::Door(p), p.bounding_box())
                }
            };
            if !walls.iter().any(|w| w.overlaps(&bbox)) {
                break params;
            }
        };
        Mechanism { seed, params }
    }

    /// Where it sits on the board: its parts' axis-aligned box in board coordinates.
    pub fn bounding_box(&self, config: &Config) -> BoardBox {
        match &self.params {
            MechanismParams::Slider(s) => s.bounding_box(config),
            MechanismParams::Door(d) => d.bounding_box(),
        }
    }

    pub fn kind(&self) -> MechanismKind {
        match self.params {
            MechanismParams::Slider(_) => MechanismKind::Slider,
            MechanismParams::Door(_) => MechanismKind::Door,
        }
    }

    /// The analytic oracle r* (§7.1).
    pub fn max_net_motion(&self, config: &Config) -> f64 {
        match &self.params {
            MechanismParams::Slider(s) => s.max_net_motion(),
            MechanismParams::Door(d) => d.max_net_motion(config),
        }
    }

    /// Parameters as a flat JSON object (the `act --json` schema).
    pub fn params_json(&self) -> serde_json::Value {
        match &self.params {
            MechanismParams::Slider(s) => serde_json::to_value(s).unwrap_or_default(),
            MechanismParams::Door(d) => serde_json::to_value(d).unwrap_or_default(),
        }
    }
}

/// World-frame geometry of the busybox and its mechanism at joint position 0: the poses that
/// both the physics and every renderer build from.
pub mod geometry {
    use super::*;

    /// World point of board coordinates (x, z) at the board's centre plane offset by `dy`.
    pub fn world_from_board(config: &Config, x: f64, dy: f64, z: f64) -> DVec3 {
        let c = config.busybox.board_centre;
        DVec3::new(c[0] + x, c[1] + dy, c[2] + z)
    }

    /// y of the board's front face (−0.275).
    pub fn board_face_y(config: &Config) -> f64 {
        config.busybox.board_centre[1] + config.busybox.thickness / 2.0
    }

    /// A box in the world: centre, half extents, rotation.
    #[derive(Debug, Clone, Copy)]
    pub struct WorldBox {
        pub centre: DVec3,
        pub half_extents: DVec3,
        pub rotation: DQuat,
    }

    /// The backboard and the base box.
    pub fn busybox_boxes(config: &Config) -> [WorldBox; 2] {
        let b = &config.busybox;
        let c = DVec3::from_array(b.board_centre);
        let board =
            WorldBox { centre: c, half_extents: DVec3::new(b.width / 2.0, b.thickness / 2.0, b.height / 2.0), rotation: DQuat::IDENTITY };
        // The base sits under the board: board centre is H/2 + base_height/2 above the base centre.
        let base = WorldBox {
            centre: c - DVec3::new(0.0, 0.0, b.height / 2.0 + b.base_height / 2.0),
            half_extents: DVec3::new(b.width / 2.0, b.base_depth / 2.0, b.base_height / 2.0),
            rotation: DQuat::IDENTITY,
        };
        [board, base]
    }

    /// Slider: world centre of the handle cylinder at joint position 0.
    pub fn slider_handle_centre(config: &Config, s: &SliderParams) -> DVec3 {
        world_from_board(config, s.x_offset, config.slider.handle_offset_y, s.z_offset)
    }

    /// Slider track box, centred on the board face, long axis along u.
    pub fn slider_track(config: &Config, s: &SliderParams) -> WorldBox {
        WorldBox {
            centre: world_from_board(config, s.x_offset, config.busybox.thickness / 2.0, s.z_offset),
            half_extents: DVec3::new(s.range / 2.0, config.slider.track_thickness / 2.0, config.slider.track_width / 2.0),
            // rpy (0, −atan2(sin a, cos a), 0): a rotation about y by −a maps x̂ to (cos a, 0, sin a).
            rotation: DQuat::from_rotation_y(-s.angle),
        }
    }

    /// Door hinge point (on the board face) in the world.
    pub fn door_hinge(config: &Config, d: &DoorParams) -> DVec3 {
        world_from_board(config, d.x_offset, config.busybox.thickness / 2.0, d.z_offset)
    }

    /// Door plate centre relative to the hinge (hinge frame = world axes at θ = 0).
    pub fn door_plate_offset(config: &Config, d: &DoorParams) -> DVec3 {
        DVec3::new(-d.dir() * d.width / 2.0, config.door.plate_thickness / 2.0, 0.0)
    }

    /// Door handle cylinder centre relative to the hinge.
    pub fn door_handle_offset(config: &Config, d: &DoorParams) -> DVec3 {
        DVec3::new(-d.dir() * d.radius(config), config.door.handle_length / 2.0, d.handle_offset_z)
    }

    /// The three points privileged keypoint supervision pulls keypoints onto, at rest: the
    /// handle's centre, then the two ends of the mechanism's axis — a slider's track along its
    /// length, a door's hinge line from the plate's bottom to its top.
    pub fn supervised_points(config: &Config, m: &Mechanism) -> [DVec3; 3] {
        match &m.params {
            MechanismParams::Slider(s) => {
                let track = slider_track(config, s);
                let half = DVec3::new(s.angle.cos(), 0.0, s.angle.sin()) * (s.range / 2.0);
                [slider_handle_centre(config, s), track.centre - half, track.centre + half]
            }
            MechanismParams::Door(d) => {
                let hinge = door_hinge(config, d);
                let half = DVec3::new(0.0, 0.0, d.height / 2.0);
                [hinge + door_handle_offset(config, d), hinge - half, hinge + half]
            }
        }
    }

    /// World position of the handle-base point at rest (where the handle meets the surface).
    pub fn handle_base_at_rest(config: &Config, m: &Mechanism) -> DVec3 {
        match &m.params {
            MechanismParams::Slider(s) => slider_handle_centre(config, s) - DVec3::new(0.0, config.slider.handle_length / 2.0, 0.0),
            MechanismParams::Door(d) => {
                door_hinge(config, d) + door_handle_offset(config, d) - DVec3::new(0.0, config.door.handle_length / 2.0, 0.0)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_mechanism_and_inside_board() {
        let c = Config::default();
        for seed in 0..200 {
            for kind in [MechanismKind::Slider, MechanismKind::Door] {
                let a = Mechanism::from_seed(kind, seed, &c);
                assert_eq!(a, Mechanism::from_seed(kind, seed, &c));
                let bbox = a.bounding_box(&c);
                assert!(bbox.x[0] >= -0.3 && bbox.x[1] <= 0.3 && bbox.z[0] >= -0.265 && bbox.z[1] <= 0.3);
            }
        }
    }

    #[test]
    fn placement_statistics_match_the_reference() {
        // §2.4: slider acceptance 33 %, accepted range median 0.225; door acceptance 63 %.
        let c = Config::default();
        let walls = walls(&c);
        let mut rng = rng_for(12345, 99);
        let n = 20_000;
        let mut ranges = Vec::new();
        let mut door_ok = 0;
        for _ in 0..n {
            let s = SliderParams::draw(&mut rng, &c);
            if !walls.iter().any(|w| w.overlaps(&s.bounding_box(&c))) {
                ranges.push(s.range);
            }
            let d = DoorParams::draw(&mut rng, &c);
            if !walls.iter().any(|w| w.overlaps(&d.bounding_box())) {
                door_ok += 1;
            }
        }
        let slider_acc = ranges.len() as f64 / n as f64;
        ranges.sort_by(f64::total_cmp);
        let median = ranges[ranges.len() / 2];
        let door_acc = door_ok as f64 / n as f64;
        assert!((slider_acc - 0.33).abs() < 0.02, "slider acceptance {slider_acc}");
        assert!((median - 0.225).abs() < 0.01, "accepted range median {median}");
        assert!((door_acc - 0.63).abs() < 0.02, "door acceptance {door_acc}");
    }

    #[test]
    fn slider_axis_and_door_geometry() {
        let c = Config::default();
        let s = SliderParams { x_offset: 0.0, z_offset: 0.0, range: 0.2, angle: 0.7 };
        let u = s.world_axis(&c);
        assert!((u - DVec3::new(0.7f64.cos(), 0.0, 0.7f64.sin())).length() < 1e-12);
        let d = DoorParams { x_offset: 0.1, z_offset: 0.0, width: 0.12, height: 0.1, handle_offset_z: 0.0, flipped: false };
        assert!((d.radius(&c) - 0.10).abs() < 1e-12);
        let m = Mechanism { seed: 0, params: MechanismParams::Door(d) };
        let base = geometry::handle_base_at_rest(&c, &m);
        assert!((base - DVec3::new(0.0, -0.275, 0.35)).length() < 1e-12, "{base}");
        // Track rotation maps x̂ onto the slider axis.
        let t = geometry::slider_track(&c, &s);
        assert!((t.rotation * DVec3::X - u).length() < 1e-12);
    }
}
