//! The smoothed frame time the status line shows (and `ARTICULATE_FPS_LOG=1`'s measurements).

use bevy::prelude::*;

/// Smoothed frame time for the status line.
#[derive(Resource, Default)]
pub struct FrameTime(pub f32);

pub fn frame_time_system(time: Res<Time>, mut ft: Local<f32>, mut log: Local<(f32, u32)>, mut commands: Commands) {
    let dt = time.delta_secs();
    *ft = if *ft == 0.0 { dt } else { 0.9 * *ft + 0.1 * dt };
    commands.insert_resource(FrameTime(*ft));
    // ARTICULATE_FPS_LOG=1 prints the mean frame rate every 5 s (for measurements).
    if std::env::var_os("ARTICULATE_FPS_LOG").is_some() {
        log.0 += dt;
        log.1 += 1;
        if log.0 >= 5.0 {
            bevy::log::info!("fps {:.1} ({} frames in {:.1} s)", log.1 as f32 / log.0, log.1, log.0);
            *log = (0.0, 0);
        }
    }
}
