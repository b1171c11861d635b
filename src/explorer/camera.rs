//! The explorer's cameras: the 3D view's and egui's ([`spawn_camera`]), the orbit / pan / zoom
//! control of the 3D view (left drag orbits, right or middle drag pans, the wheel zooms; z-up
//! like the simulation) and its framing of each new mechanism.

use bevy::camera::RenderTarget;
use bevy::input::mouse::{AccumulatedMouseMotion, AccumulatedMouseScroll};
use bevy::prelude::*;

/// Image the headless explorer renders the whole UI into.
#[derive(Resource, Clone)]
pub struct HeadlessTarget(pub Handle<Image>);

/// The 3D camera. Its viewport is the part of the window between the panels, so that the
/// software rasteriser shades no pixels that the panels cover.
#[derive(Component)]
pub struct MainCamera;

/// The camera that carries egui's primary context over the whole window. It shares the 3D
/// camera's main texture (same target, format and MSAA), draws nothing of its own and clears
/// nothing, so the frame costs one blit to the window, not two (the 3D camera skips its own).
#[derive(Component)]
pub struct UiCamera;

pub fn spawn_camera(mut commands: Commands, target: Option<Res<HeadlessTarget>>) {
    let orbit = OrbitCamera::default();
    let mut scene = commands.spawn((
        Camera3d::default(),
        Camera { output_mode: bevy::camera::CameraOutputMode::Skip, ..default() },
        orbit.transform(),
        orbit,
        bevy::render::view::Msaa::Off,
        bevy::core_pipeline::tonemapping::Tonemapping::None,
        bevy::render::view::NoIndirectDrawing,
        MainCamera,
    ));
    if let Some(t) = &target {
        scene.insert(RenderTarget::Image(t.0.clone().into()));
    }
    let mut ui = commands.spawn((
        Camera2d,
        Camera {
            order: 1,
            output_mode: bevy::camera::CameraOutputMode::Write { blend_state: None, clear_color: ClearColorConfig::None },
            clear_color: ClearColorConfig::None,
            ..default()
        },
        bevy::camera::visibility::RenderLayers::none(),
        bevy::render::view::Msaa::Off,
        bevy::core_pipeline::tonemapping::Tonemapping::None,
        UiCamera,
        bevy_egui::EguiContext::default(),
        bevy_egui::PrimaryEguiContext,
    ));
    if let Some(t) = target {
        ui.insert(RenderTarget::Image(t.0.clone().into()));
    }
}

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
    if *framed == Some(state.mechanism()) {
        return;
    }
    *framed = Some(state.mechanism());
    let handle = crate::mechanism::geometry::handle_base_at_rest(state.config(), &state.mechanism()).as_vec3();
    let c = state.config().busybox.board_centre;
    let board = Vec3::new(c[0] as f32, handle.y, c[2] as f32);
    for mut orbit in &mut cameras {
        orbit.focus = board.lerp(handle, 0.5);
        orbit.radius = 0.95;
    }
}
