//! Which part of the reference camera's frame a context camera draws. The network reads only
//! the 116 × 118 crop of the 205 × 154 frame (§3.2), so batch rendering draws the crop alone: the
//! same frustum narrowed by a sub-camera view, 2.3× fewer pixels to shade (what the realistic
//! style's lit, textured, multisampled pixels cost on a software rasteriser).

use crate::config::CameraConfig;
use bevy::camera::{CameraUpdateSystems, SubCameraView};
use bevy::light::SimulationLightSystems;
use bevy::prelude::*;

/// The part of the frame a context camera renders.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Framing {
    /// The whole frame (`render --full`, the spec's pinhole tests).
    Full,
    /// The network's crop only: its pixels are the full frame's cropped.
    Crop,
}

impl Framing {
    /// The rendered image's width and height.
    pub fn size(self, cam: &CameraConfig) -> UVec2 {
        match self {
            Framing::Full => UVec2::new(cam.width, cam.height),
            Framing::Crop => UVec2::new(cam.crop_cols[1] - cam.crop_cols[0], cam.crop_rows[1] - cam.crop_rows[0]),
        }
    }

    /// The sub-view of the full frame (shifted by the reference's sub-pixel sampling offset).
    pub fn sub_view(self, cam: &CameraConfig) -> SubCameraView {
        let origin = match self {
            Framing::Full => Vec2::ZERO,
            Framing::Crop => Vec2::new(cam.crop_cols[0] as f32, cam.crop_rows[0] as f32),
        };
        let offset = Vec2::new(cam.sample_offset_px[0] as f32, cam.sample_offset_px[1] as f32);
        SubCameraView { full_size: UVec2::new(cam.width, cam.height), offset: origin + offset, size: self.size(cam) }
    }
}

/// Registers [`keep_full_frame_aspect`] between bevy's camera update and its cascade fit.
pub struct FramingPlugin;

impl Plugin for FramingPlugin {
    fn build(&self, app: &mut App) {
        app.add_systems(
            PostUpdate,
            keep_full_frame_aspect
                .after(CameraUpdateSystems)
                .before(SimulationLightSystems::UpdateDirectionalLightCascades)
                .before(bevy::camera::visibility::VisibilitySystems::UpdateFrusta),
        );
    }
}

/// Gives a camera with a sub-view its full view's aspect ratio back. bevy sets a projection's
/// aspect from the rendered image's size; with a cropped image that would change the
/// directional light's shadow cascade (fitted to the projection's frustum) and so the shadows'
/// texels. The sub-view's pixels do not depend on it.
fn keep_full_frame_aspect(mut cameras: Query<(&Camera, &mut Projection)>) {
    for (camera, mut projection) in &mut cameras {
        let Some(sub) = &camera.sub_camera_view else { continue };
        let aspect = sub.full_size.x as f32 / sub.full_size.y as f32;
        if let Projection::Perspective(p) = projection.as_ref()
            && p.aspect_ratio != aspect
            && let Projection::Perspective(p) = projection.as_mut()
        {
            p.aspect_ratio = aspect;
        }
    }
}
