//! Cameras that render only for a few frames after their content changed (the context image,
//! the maps): on a software renderer every active view costs a full pass.

use bevy::prelude::*;

/// A camera that renders only for a few frames after its content changed (its image keeps
/// the last frame): on a software renderer every active view costs a full pass.
#[derive(Component)]
pub struct RenderOnDemand(pub u32);

pub fn render_on_demand_system(mut q: Query<(&mut Camera, &mut RenderOnDemand)>) {
    for (mut cam, mut frames) in &mut q {
        let active = frames.0 > 0;
        if cam.is_active != active {
            cam.is_active = active;
        }
        frames.0 = frames.0.saturating_sub(1);
    }
}

/// Frames a camera keeps rendering after its content changed: the new data texture reaches
/// the GPU in the frame after the upload, so a few frames suffice (30 re-rendered the maps on
/// most frames of play: mean 21 → 23 fps on lavapipe when cut to 4).
const RENDER_FRAMES: u32 = 4;

/// Marks the context and heatmap cameras for a few frames of rendering.
pub fn request_render(world: &mut World, camera: Entity) {
    if let Some(mut r) = world.get_mut::<RenderOnDemand>(camera) {
        r.0 = r.0.max(RENDER_FRAMES);
    }
}
