//! The interactive explorer: a bevy + egui app over the same simulation core as batch work.
//!
//! The GUI observes [`state::ExplorerState`] and sends it commands; physics advances through
//! [`crate::sim::Interaction::step`] at the chosen speed.

pub mod camera;
pub mod state;
mod ui;
pub mod view;

use crate::config::Config;
use crate::mechanism::MechanismKind;
use bevy::prelude::*;
use bevy::window::{PresentMode, WindowResolution};
use bevy_egui::{EguiPlugin, EguiPrimaryContextPass};
use camera::{OrbitCamera, PointerOverUi, orbit_camera_system};
use state::ExplorerState;

/// Why the explorer could not start.
#[derive(Debug, thiserror::Error)]
pub enum ExplorerError {
    #[error(
        "no display found (DISPLAY and WAYLAND_DISPLAY are unset). Run it under a virtual display \
         (`xvfb-run -s \"-screen 0 1280x720x24\" articulate explore`) or headless \
         (`articulate explore --headless --steps 5 --screenshots screenshots/`)"
    )]
    NoDisplay,
    #[error("the headless explorer is not implemented yet (issue 8); use a display or xvfb-run")]
    HeadlessNotImplemented,
}

/// What to open.
#[derive(Debug, Clone)]
pub struct ExplorerOptions {
    pub config: Config,
    pub domain: MechanismKind,
    pub seed: u64,
    pub width: u32,
    pub height: u32,
}

/// Whether a window can be opened at all.
pub fn display_available() -> bool {
    std::env::var_os("DISPLAY").is_some_and(|v| !v.is_empty()) || std::env::var_os("WAYLAND_DISPLAY").is_some_and(|v| !v.is_empty())
}

/// Adds the explorer's resources and systems (shared by the windowed and headless apps).
pub struct ExplorerPlugin {
    pub options: ExplorerOptions,
}

impl Plugin for ExplorerPlugin {
    fn build(&self, app: &mut App) {
        let o = &self.options;
        app.insert_resource(ExplorerState::new(o.config.clone(), o.domain, o.seed))
            .insert_resource(ClearColor(Color::srgb(0.16, 0.17, 0.2)))
            .init_resource::<PointerOverUi>()
            .add_systems(Startup, (view::setup_view, spawn_camera, view::setup_context_view).chain())
            .add_systems(
                Update,
                (
                    advance_simulation,
                    view::sync_context_view,
                    view::rebuild_scene,
                    view::sync_moving_part,
                    view::draw_paths,
                    orbit_camera_system,
                    ui::keyboard_system,
                )
                    .chain(),
            )
            .add_systems(EguiPrimaryContextPass, ui::panel_system);
    }
}

fn spawn_camera(mut commands: Commands) {
    let orbit = OrbitCamera::default();
    commands.spawn((Camera3d::default(), orbit.transform(), orbit, bevy::render::view::Msaa::Off));
}

fn advance_simulation(time: Res<Time>, mut state: ResMut<ExplorerState>) {
    state.advance(time.delta_secs());
}

/// Opens the explorer window and runs until it is closed.
pub fn run_windowed(options: ExplorerOptions) -> Result<(), ExplorerError> {
    if !display_available() {
        return Err(ExplorerError::NoDisplay);
    }
    let window = Window {
        title: "articulate — CPP explorer".into(),
        resolution: WindowResolution::new(options.width, options.height),
        present_mode: PresentMode::AutoVsync,
        ..default()
    };
    App::new()
        .add_plugins(DefaultPlugins.set(WindowPlugin { primary_window: Some(window), ..default() }).disable::<bevy::log::LogPlugin>())
        .add_plugins(EguiPlugin::default())
        .add_plugins(ExplorerPlugin { options })
        .run();
    Ok(())
}
