//! The busybox as a list of primitives, built from the mechanism parameters and the same
//! geometry the physics uses. Both the context renderer and the explorer spawn from this list.

use crate::config::Config;
use crate::mechanism::{Mechanism, MechanismParams, geometry};
use bevy::math::{DQuat, DVec3};

/// Primitive shapes (full sizes, in metres). Cylinders run along their local y axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    Box { size: DVec3 },
    Cylinder { radius: f64, length: f64 },
}

/// What a primitive is, for colouring and for picking what moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Role {
    Board,
    Base,
    Track,
    SliderHandle,
    DoorPlate,
    DoorHandle,
}

impl Role {
    /// Whether a mechanism of `kind` has this part (the board and base: every one).
    pub fn belongs_to(self, kind: crate::mechanism::MechanismKind) -> bool {
        use crate::mechanism::MechanismKind;
        match self {
            Role::Board | Role::Base => true,
            Role::Track | Role::SliderHandle => kind == MechanismKind::Slider,
            Role::DoorPlate | Role::DoorHandle => kind == MechanismKind::Door,
        }
    }

    /// Material colour (RGB in [0, 1]) from the config.
    pub fn colour(self, config: &Config) -> [f64; 3] {
        match self {
            Role::Board | Role::Base => config.busybox.colour,
            Role::Track => config.slider.track_colour,
            Role::SliderHandle => config.slider.colour,
            Role::DoorPlate => config.door.colour,
            Role::DoorHandle => config.door.handle_colour,
        }
    }

    /// The flat context-image colour: floor(ambient · 255 · material RGB) (§3.1).
    pub fn flat_rgb(self, config: &Config) -> [u8; 3] {
        config.camera.flat_rgb(self.colour(config))
    }
}

/// One primitive. `moving` primitives are posed relative to the moving body's frame
/// (world_from_moving at joint position 0 is the physics rest pose); the rest are in the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Primitive {
    pub shape: Shape,
    pub role: Role,
    pub moving: bool,
    pub translation: DVec3,
    pub rotation: DQuat,
}

/// The busybox and its mechanism. Moving parts are relative to the moving body's frame: the
/// slider handle centre, or the door hinge.
pub fn busybox_scene(m: &Mechanism, config: &Config) -> Vec<Primitive> {
    let [board, base] = geometry::busybox_boxes(config);
    let mut out = vec![
        Primitive {
            shape: Shape::Box { size: board.half_extents * 2.0 },
            role: Role::Board,
            moving: false,
            translation: board.centre,
            rotation: board.rotation,
        },
        Primitive {
            shape: Shape::Box { size: base.half_extents * 2.0 },
            role: Role::Base,
            moving: false,
            translation: base.centre,
            rotation: base.rotation,
        },
    ];
    match &m.params {
        MechanismParams::Slider(s) => {
            let track = geometry::slider_track(config, s);
            out.push(Primitive {
                shape: Shape::Box { size: track.half_extents * 2.0 },
                role: Role::Track,
                moving: false,
                translation: track.centre,
                rotation: track.rotation,
            });
            out.push(Primitive {
                shape: Shape::Cylinder { radius: config.slider.handle_radius, length: config.slider.handle_length },
                role: Role::SliderHandle,
                moving: true,
                translation: DVec3::ZERO,
                rotation: DQuat::IDENTITY,
            });
        }
        MechanismParams::Door(d) => {
            out.push(Primitive {
                shape: Shape::Box { size: DVec3::new(d.width, config.door.plate_thickness, d.height) },
                role: Role::DoorPlate,
                moving: true,
                translation: geometry::door_plate_offset(config, d),
                rotation: DQuat::IDENTITY,
            });
            out.push(Primitive {
                shape: Shape::Cylinder { radius: config.door.handle_radius, length: config.door.handle_length },
                role: Role::DoorHandle,
                moving: true,
                translation: geometry::door_handle_offset(config, d),
                rotation: DQuat::IDENTITY,
            });
        }
    }
    out
}
