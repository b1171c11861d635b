//! The 3D view in the realistic style: the mechanism's [`Look`] — its textures, key light with
//! shadows, floor and distractors, the scene the context image was drawn from (`render::look`) —
//! seen through the orbit camera, shaded by a cheaper lit material than the context images'.

use crate::config::Config;
use crate::render::look::{Look, Surface};
use crate::render::scene::Shape;
use bevy::prelude::*;

pub const LIT_SHADER: Handle<Shader> = bevy::asset::uuid_handle!("b6a2d7c4-1e9f-4b38-a5d0-7f3c2e8b9a61");

/// A look's surface lit cheaply (`shaders/lit.wgsl`: its texture, the key light with one
/// shadow sample and the ambient fill, Lambert and Blinn-Phong). bevy's `StandardMaterial`,
/// which the context images use, held this view at 4 fps on lavapipe; this one plays at 11–14
/// (docs/results/studies/render-cost.md).
#[derive(Asset, TypePath, bevy::render::render_resource::AsBindGroup, Debug, Clone)]
pub struct LitMaterial {
    /// x: perceptual roughness, y: metallic (the finish's, as the standard material gets them).
    #[uniform(0)]
    pub finish: Vec4,
    #[texture(1)]
    #[sampler(2)]
    pub texture: Handle<Image>,
}

impl Material for LitMaterial {
    fn fragment_shader() -> bevy::shader::ShaderRef {
        bevy::shader::ShaderRef::Handle(LIT_SHADER)
    }
}

/// A lit material with the surface's procedural texture (at least 64² in the big view).
pub fn material(s: &Surface, config: &Config, materials: &mut Assets<LitMaterial>, images: &mut Assets<Image>) -> Handle<LitMaterial> {
    let (roughness, metallic) = s.finish.pbr();
    let texture = crate::render::realistic::surface_texture(s, config.render.texture_size.max(64), images);
    materials.add(LitMaterial { finish: Vec4::new(roughness, metallic, 0.0, 0.0), texture })
}

/// The key light (shadows over the whole busybox), the floor and the distractors, each with
/// `marker` (what the view despawns when the mechanism changes).
pub fn spawn_surroundings(
    commands: &mut Commands,
    look: &Look,
    [cube, cylinder]: [&Handle<Mesh>; 2],
    marker: impl Component + Clone,
    material: &mut dyn FnMut(&Surface) -> Handle<LitMaterial>,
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
