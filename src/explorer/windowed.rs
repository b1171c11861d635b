//! The explorer in a window (winit), until it is closed.

use super::launch::{ExplorerError, ExplorerOptions, display_available};
use super::plugin::ExplorerPlugin;
use super::record;
use bevy::prelude::*;
use bevy::window::{PresentMode, WindowResolution};
use bevy_egui::EguiPlugin;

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
    let mut app = crate::render::guard_adapter(|| {
        let mut app = App::new();
        let plugins = crate::render::cpu_mesh_preprocessing(DefaultPlugins.build());
        app.add_plugins(plugins.set(WindowPlugin { primary_window: Some(window), ..default() }).disable::<bevy::log::LogPlugin>());
        app
    })?;
    let record = options.record.clone();
    app.add_plugins(EguiPlugin::default()).add_plugins(ExplorerPlugin { options });
    if let Some(path) = record {
        app.insert_resource(record::WindowRecorder::until_episode_end(path));
    }
    app.run();
    Ok(())
}
