//! The 3D view in the realistic style: the mechanism's [`Look`] as bevy standard materials,
//! its key light with shadows, floor and distractors — the scene the context image was drawn
//! from (`render::look`), seen through the orbit camera.

use crate::config::Config;
use crate::render::look::{Look, Surface};
use crate::render::scene::Shape;
use crate::render::texture::texture_rgba;
use bevy::asset::RenderAssetUsages;
use bevy::light::CascadeShadowConfigBuilder;
use bevy::prelude::*;
use bevy::render::render_resource::{Extent3d, TextureDimension, TextureFormat};

/// A lit material with the surface's procedural texture.
pub fn material(
    s: &Surface,
    config: &Config,
    materials: &mut Assets<StandardMaterial>,
    images: &mut Assets<Image>,
) -> Handle<StandardMaterial> {
    let n = config.render.texture_size.max(64);
    let size = Extent3d { width: n, height: n, depth_or_array_layers: 1 };
    let image = Image::new(size, TextureDimension::D2, texture_rgba(s, n), TextureFormat::Rgba8UnormSrgb, RenderAssetUsages::RENDER_WORLD);
    let (roughness, metallic) = s.finish.pbr();
    materials.add(StandardMaterial { base_color_texture: Some(images.add(image)), perceptual_roughness: roughness, metallic, ..default() })
}

/// The key light (shadows over the whole busybox), the floor and the distractors, each with
/// `marker` (what the view despawns when the mechanism changes).
pub fn spawn_surroundings(
    commands: &mut Commands,
    look: &Look,
    [cube, cylinder]: [&Handle<Mesh>; 2],
    marker: impl Component + Clone,
    material: &mut dyn FnMut(&Surface) -> Handle<StandardMaterial>,
) {
    let [r, g, b] = look.light.colour.map(|c| c as f32);
    let cascades = CascadeShadowConfigBuilder {
        num_cascades: 1,
        minimum_distance: 0.05,
        maximum_distance: 4.0,
        first_cascade_far_bound: 4.0,
        overlap_proportion: 0.0,
    }
    .build();
    commands.spawn((
        DirectionalLight { color: Color::srgb(r, g, b), illuminance: look.light.lux as f32, shadow_maps_enabled: true, ..default() },
        cascades,
        Transform::from_translation(look.light.toward.as_vec3()).looking_at(Vec3::ZERO, Vec3::Z),
        marker.clone(),
    ));
    commands.spawn((
        Mesh3d(cube.clone()),
        MeshMaterial3d(material(&look.floor)),
        Transform::from_xyz(0.0, 0.0, -0.005).with_scale(Vec3::new(3.0, 3.0, 0.01)),
        marker.clone(),
    ));
    for d in &look.distractors {
        let (mesh, scale) = match d.shape {
            Shape::Box { size } => (cube.clone(), size.as_vec3()),
            Shape::Cylinder { radius, length } => (cylinder.clone(), Vec3::new(radius as f32, length as f32, radius as f32)),
        };
        let t = Transform { translation: d.translation.as_vec3(), rotation: d.rotation.as_quat(), scale };
        commands.spawn((Mesh3d(mesh), MeshMaterial3d(material(&d.surface)), t, marker.clone()));
    }
}
