//! The 3D view in the realistic style: the mechanism's [`Look`] as bevy standard materials,
//! its key light with shadows, floor and distractors — the scene the context image was drawn
//! from (`render::look`), seen through the orbit camera.

use crate::config::Config;
use crate::render::look::{Look, Surface};
use crate::render::scene::Shape;
use bevy::prelude::*;

/// A lit material with the surface's procedural texture (at least 64² in the big view).
pub fn material(
    s: &Surface,
    config: &Config,
    materials: &mut Assets<StandardMaterial>,
    images: &mut Assets<Image>,
) -> Handle<StandardMaterial> {
    materials.add(crate::render::realistic::textured_material(s, config.render.texture_size.max(64), images))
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
    commands.spawn((crate::render::realistic::key_light(look, 4.0), marker.clone()));
    commands.spawn((
        Mesh3d(cube.clone()),
        MeshMaterial3d(material(&look.floor)),
        Transform::from_xyz(0.0, 0.0, -0.005).with_scale(Vec3::new(3.0, 3.0, 0.01)),
        marker.clone(),
    ));
    for d in &look.distractors {
        let mesh = match d.shape {
            Shape::Box { .. } => cube.clone(),
            Shape::Cylinder { .. } => cylinder.clone(),
        };
        let t = crate::render::primitive_transform(&d.primitive());
        commands.spawn((Mesh3d(mesh), MeshMaterial3d(material(&d.surface)), t, marker.clone()));
    }
}
