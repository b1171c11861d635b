//! The realistic style's bevy side: a [`Look`] spawned as bevy's standard (PBR) materials with
//! procedural textures, a shadow-casting key light and the camera's ambient fill, all on one
//! render layer so that several slots render side by side without seeing each other's lights.

use super::look::{Look, Surface};
use super::scene::{Shape, busybox_scene};
use super::texture::texture_rgba;
use super::{SceneAssets, Slot, primitive_transform};
use crate::config::Config;
use crate::mechanism::Mechanism;
use bevy::asset::RenderAssetUsages;
use bevy::camera::visibility::RenderLayers;
use bevy::light::{CascadeShadowConfig, CascadeShadowConfigBuilder, DirectionalLightShadowMap};
use bevy::prelude::*;
use bevy::render::render_resource::{Extent3d, TextureDimension, TextureFormat};
use std::collections::HashMap;

/// The textures and materials each slot's current scene made (freed when the slot's next
/// scene replaces it, so batch runs do not grow). The meshes are the flat style's (`SceneAssets`).
#[derive(Resource, Default)]
pub struct RealisticAssets {
    per_slot: HashMap<usize, Made>,
}

/// The textures and materials one scene made.
type Made = (Vec<Handle<Image>>, Vec<Handle<StandardMaterial>>);

/// Inserts the per-slot bookkeeping and the shadow map size; call once per app, after
/// `insert_context_assets` (whose meshes it shares).
pub fn insert_realistic_assets(world: &mut World, config: &Config) {
    world.insert_resource(RealisticAssets::default());
    world.insert_resource(DirectionalLightShadowMap { size: config.render.shadow_map as usize });
}

/// Frees the textures and materials of `slot`'s previous scene (its entities go with `Slot`).
fn free_slot_assets(world: &mut World, slot: usize) {
    let Some((images, materials)) = world.resource_mut::<RealisticAssets>().per_slot.remove(&slot) else { return };
    for h in images {
        world.resource_mut::<Assets<Image>>().remove(&h);
    }
    for h in materials {
        world.resource_mut::<Assets<StandardMaterial>>().remove(&h);
    }
}

/// Spawns `m` in the realistic style for the camera of `slot` (render layer `slot + 1`) and
/// poses that camera.
pub fn spawn_realistic_scene(world: &mut World, m: &Mechanism, config: &Config, slot: usize, camera: Entity) {
    let look = Look::of(m, config);
    let layer = RenderLayers::layer(slot + 1);
    let (moving_t, moving_r) = crate::sim::rest_pose(m, config);
    let world_from_moving = Transform::from_translation(moving_t.as_vec3()).with_rotation(moving_r);
    let n = config.render.texture_size;
    let mut made = (vec![], vec![]);
    for p in busybox_scene(m, config) {
        let local = primitive_transform(&p);
        let transform = if p.moving { world_from_moving * local } else { local };
        let material = surface_material(world, &look.surface(p.role), n, &mut made);
        let mesh = mesh_of(world, p.shape);
        world.spawn((Mesh3d(mesh), MeshMaterial3d(material), transform, Slot(slot), layer.clone()));
    }
    for d in &look.distractors {
        let material = surface_material(world, &d.surface, n, &mut made);
        let mesh = mesh_of(world, d.shape);
        world.spawn((Mesh3d(mesh), MeshMaterial3d(material), primitive_transform(&d.primitive()), Slot(slot), layer.clone()));
    }
    let floor = surface_material(world, &look.floor, n, &mut made);
    let cube = world.resource::<SceneAssets>().cube.clone();
    world.spawn((
        Mesh3d(cube),
        MeshMaterial3d(floor),
        Transform::from_xyz(0.0, 0.0, -0.0005).with_scale(Vec3::new(6.0, 6.0, 0.001)),
        Slot(slot),
        layer.clone(),
    ));
    // One cascade covering the busybox as the context camera sees it.
    world.spawn((key_light(&look, 1.5), Slot(slot), layer));
    free_slot_assets(world, slot);
    world.resource_mut::<RealisticAssets>().per_slot.insert(slot, made);
    pose_camera(world, camera, &look);
}

/// The look's key light with shadows out to `shadow_distance` from the camera (one cascade),
/// posed towards the scene's origin: the context images' and the explorer's.
pub fn key_light(look: &Look, shadow_distance: f32) -> (DirectionalLight, CascadeShadowConfig, Transform) {
    let [r, g, b] = look.light.colour.map(|c| c as f32);
    let cascades = CascadeShadowConfigBuilder {
        num_cascades: 1,
        minimum_distance: 0.05,
        maximum_distance: shadow_distance,
        first_cascade_far_bound: shadow_distance,
        overlap_proportion: 0.0,
    }
    .build();
    let light =
        DirectionalLight { color: Color::srgb(r, g, b), illuminance: look.light.lux as f32, shadow_maps_enabled: true, ..default() };
    (light, cascades, Transform::from_translation(look.light.toward.as_vec3()).looking_at(Vec3::ZERO, Vec3::Z))
}

/// The camera's pose, background and ambient fill from the look.
pub fn pose_camera(world: &mut World, camera: Entity, look: &Look) {
    let Ok(mut e) = world.get_entity_mut(camera) else { return };
    let [r, g, b] = look.background.map(|c| c as f32);
    if let Some(mut cam) = e.get_mut::<Camera>() {
        cam.clear_color = ClearColorConfig::Custom(Color::srgb(r, g, b));
    }
    e.insert((
        Transform { translation: look.eye.as_vec3(), rotation: look.rotation.as_quat(), scale: Vec3::ONE },
        AmbientLight { color: Color::WHITE, brightness: look.ambient as f32, affects_lightmapped_meshes: true },
    ));
}

fn mesh_of(world: &World, shape: Shape) -> Handle<Mesh> {
    let assets = world.resource::<SceneAssets>();
    match shape {
        Shape::Box { .. } => assets.cube.clone(),
        Shape::Cylinder { .. } => assets.cylinder.clone(),
    }
}

/// A standard material with the surface's procedural texture; both handles are recorded in
/// `made` so the slot can free them later.
fn surface_material(world: &mut World, s: &Surface, n: u32, made: &mut Made) -> Handle<StandardMaterial> {
    let material = textured_material(s, n, &mut world.resource_mut::<Assets<Image>>());
    if let Some(texture) = &material.base_color_texture {
        made.0.push(texture.clone());
    }
    let material = world.resource_mut::<Assets<StandardMaterial>>().add(material);
    made.1.push(material.clone());
    material
}

/// The surface as bevy's standard material: its `n × n` procedural texture (added to `images`)
/// and its finish's roughness and metalness.
pub fn textured_material(s: &Surface, n: u32, images: &mut Assets<Image>) -> StandardMaterial {
    let (roughness, metallic) = s.finish.pbr();
    StandardMaterial { base_color_texture: Some(surface_texture(s, n, images)), perceptual_roughness: roughness, metallic, ..default() }
}

/// The surface's `n × n` procedural texture, added to `images`.
pub fn surface_texture(s: &Surface, n: u32, images: &mut Assets<Image>) -> Handle<Image> {
    let size = Extent3d { width: n, height: n, depth_or_array_layers: 1 };
    images.add(Image::new(size, TextureDimension::D2, texture_rgba(s, n), TextureFormat::Rgba8UnormSrgb, RenderAssetUsages::RENDER_WORLD))
}
