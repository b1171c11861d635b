//! Orbit / pan / zoom camera for the 3D view (left drag orbits, right or middle drag pans,
//! the wheel zooms), z-up like the simulation.

use bevy::input::mouse::{AccumulatedMouseMotion, AccumulatedMouseScroll};
use bevy::prelude::*;

/// Spherical camera state around a focus point.
#[derive(Component, Debug, Clone)]
pub struct OrbitCamera {
    pub focus: Vec3,
    pub radius: f32,
    /// Angle around +z from +y (0 looks at the board front from +y).
    pub yaw: f32,
    /// Elevation above the horizontal.
    pub pitch: f32,
}

impl Default for OrbitCamera {
    fn default() -> Self {
        OrbitCamera { focus: Vec3::new(0.0, -0.3, 0.33), radius: 1.25, yaw: 0.5, pitch: 0.35 }
    }
}

impl OrbitCamera {
    pub fn transform(&self) -> Transform {
        let dir = Vec3::new(self.yaw.sin() * self.pitch.cos(), self.yaw.cos() * self.pitch.cos(), self.pitch.sin());
        Transform::from_translation(self.focus + dir * self.radius).looking_at(self.focus, Vec3::Z)
    }
}

/// Whether the pointer is over the egui panels (then the camera ignores the mouse).
#[derive(Resource, Default)]
pub struct PointerOverUi(pub bool);

pub fn orbit_camera_system(
    buttons: Res<ButtonInput<MouseButton>>,
    motion: Res<AccumulatedMouseMotion>,
    scroll: Res<AccumulatedMouseScroll>,
    over_ui: Res<PointerOverUi>,
    mut cameras: Query<(&mut OrbitCamera, &mut Transform)>,
) {
    for (mut orbit, mut transform) in &mut cameras {
        if !over_ui.0 {
            let delta = motion.delta;
            if buttons.pressed(MouseButton::Left) {
                orbit.yaw -= delta.x * 0.006;
                orbit.pitch = (orbit.pitch + delta.y * 0.006).clamp(-1.5, 1.5);
            } else if buttons.pressed(MouseButton::Right) || buttons.pressed(MouseButton::Middle) {
                let t = orbit.transform();
                let right = t.right().as_vec3();
                let up = t.up().as_vec3();
                let s = orbit.radius * 0.0015;
                orbit.focus += (-right * delta.x + up * delta.y) * s;
            }
            if scroll.delta.y != 0.0 {
                orbit.radius = (orbit.radius * (1.0 - scroll.delta.y * 0.1)).clamp(0.2, 5.0);
            }
        }
        *transform = orbit.transform();
    }
}

/// Frames each new mechanism: the focus moves halfway from the board's centre to the handle
/// and the view closes in, so a small door in a corner fills the view; orbiting and zooming
/// are the user's until the mechanism changes.
pub fn frame_mechanism_system(
    state: Res<super::state::ExplorerState>,
    mut framed: Local<Option<crate::mechanism::Mechanism>>,
    mut cameras: Query<&mut OrbitCamera>,
) {
    if *framed == Some(state.mechanism) {
        return;
    }
    *framed = Some(state.mechanism);
    let handle = crate::mechanism::geometry::handle_base_at_rest(&state.config, &state.mechanism).as_vec3();
    let c = state.config.busybox.board_centre;
    let board = Vec3::new(c[0] as f32, handle.y, c[2] as f32);
    for mut orbit in &mut cameras {
        orbit.focus = board.lerp(handle, 0.5);
        orbit.radius = 0.95;
    }
}
