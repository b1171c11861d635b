//! The 3D view: the busybox built from the same primitives as the context renderer, but lit
//! and shaded, with the moving part posed from the running interaction every frame, and the
//! commanded (ghost) and actual handle paths drawn as gizmos.

use super::state::ExplorerState;
use crate::render::primitive_transform;
use crate::render::scene::{Shape, busybox_scene};
use bevy::prelude::*;

/// Everything spawned for the current mechanism.
#[derive(Component, Clone)]
pub struct MechanismEntity;

/// The parent of the moving primitives: its transform is world_from_moving.
#[derive(Component)]
pub struct MovingPart;

pub const SHADED_SHADER: Handle<Shader> = bevy::asset::uuid_handle!("3c1f9a4e-6d2b-4f0a-8e7c-2b5d9f1e4a37");

/// Flat colour with cheap Lambert lighting (`shaders/shaded.wgsl`).
#[derive(Asset, TypePath, bevy::render::render_resource::AsBindGroup, Debug, Clone)]
pub struct ShadedMaterial {
    #[uniform(0)]
    pub color: LinearRgba,
}

impl Material for ShadedMaterial {
    fn fragment_shader() -> bevy::shader::ShaderRef {
        bevy::shader::ShaderRef::Handle(SHADED_SHADER)
    }
}

pub fn shaded(rgb: [f64; 3]) -> ShadedMaterial {
    ShadedMaterial { color: Color::srgb(rgb[0] as f32, rgb[1] as f32, rgb[2] as f32).to_linear() }
}

#[derive(Resource)]
pub struct ViewAssets {
    pub cube: Handle<Mesh>,
    pub cylinder: Handle<Mesh>,
}

pub fn setup_view(
    mut commands: Commands,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<ShadedMaterial>>,
    mut shaders: ResMut<Assets<Shader>>,
) {
    crate::render::insert_shader(&mut shaders, &SHADED_SHADER, include_str!("../../shaders/shaded.wgsl"), "shaders/shaded.wgsl");
    let lit = &super::realistic_view::LIT_SHADER;
    crate::render::insert_shader(&mut shaders, lit, include_str!("../../shaders/lit.wgsl"), "shaders/lit.wgsl");
    let cube = meshes.add(Cuboid::new(1.0, 1.0, 1.0));
    let cylinder = meshes.add(Cylinder::new(1.0, 1.0));
    // Floor (the reference style's; the realistic style brings its own).
    commands.spawn((
        Mesh3d(cube.clone()),
        MeshMaterial3d(materials.add(shaded([0.36, 0.40, 0.47]))),
        Transform::from_xyz(0.0, 0.0, -0.005).with_scale(Vec3::new(3.0, 3.0, 0.01)),
        ReferenceFloor,
    ));
    commands.insert_resource(ViewAssets { cube, cylinder });
}

/// The reference style's floor, hidden under the realistic style's.
#[derive(Component)]
pub struct ReferenceFloor;

/// Rebuilds the mechanism entities when the state says the mechanism (or the style) changed.
pub fn rebuild_scene(
    mut commands: Commands,
    mut state: ResMut<ExplorerState>,
    assets: Res<ViewAssets>,
    mut materials: ResMut<Assets<ShadedMaterial>>,
    (mut lit, mut images): (ResMut<Assets<super::realistic_view::LitMaterial>>, ResMut<Assets<Image>>),
    old: Query<Entity, With<MechanismEntity>>,
    mut floor: Query<&mut Visibility, With<ReferenceFloor>>,
) {
    if !state.view().scene_dirty {
        return;
    }
    state.scene_rebuilt();
    for e in &old {
        commands.entity(e).despawn();
    }
    let config = state.config();
    let (t, r) = crate::sim::rest_pose(&state.mechanism(), config);
    let moving = commands
        .spawn((MovingPart, MechanismEntity, Transform::from_translation(t.as_vec3()).with_rotation(r), Visibility::default()))
        .id();
    let look = state.view().realistic.then(|| crate::render::look::Look::of(&state.mechanism(), config));
    for mut v in &mut floor {
        *v = if look.is_some() { Visibility::Hidden } else { Visibility::Inherited };
    }
    let mut lit_material = |surface: &crate::render::look::Surface| super::realistic_view::material(surface, config, &mut lit, &mut images);
    for p in busybox_scene(&state.mechanism(), config) {
        let mesh = match p.shape {
            Shape::Box { .. } => assets.cube.clone(),
            Shape::Cylinder { .. } => assets.cylinder.clone(),
        };
        let mut e = commands.spawn((Mesh3d(mesh), primitive_transform(&p)));
        match &look {
            Some(look) => e.insert(MeshMaterial3d(lit_material(&look.surface(p.role)))),
            None => e.insert(MeshMaterial3d(materials.add(shaded(p.role.colour(config))))),
        };
        if p.moving {
            e.insert(ChildOf(moving));
        } else {
            e.insert(MechanismEntity);
        }
    }
    if let Some(look) = &look {
        super::realistic_view::spawn_surroundings(
            &mut commands,
            look,
            [&assets.cube, &assets.cylinder],
            MechanismEntity,
            &mut lit_material,
        );
    }
}

/// Poses the moving part from the running interaction (or at rest).
pub fn sync_moving_part(state: Res<ExplorerState>, mut q: Query<&mut Transform, With<MovingPart>>) {
    let (t, r) = match &state.animation() {
        // Scrubbed: the recorded pose of that physics step.
        Some(super::state::Animation { interaction: i, .. }) if state.view().physics_step.is_some() => {
            let frames = i.frames();
            let f = frames[state.view().physics_step.unwrap_or(0).min(frames.len() - 1)];
            (f.translation, f.rotation.as_quat())
        }
        Some(super::state::Animation { interaction: i, .. }) => {
            let (t, r) = i.world().world_from_moving();
            (t, r.as_quat())
        }
        None => crate::sim::rest_pose(&state.mechanism(), state.config()),
    };
    for mut tf in &mut q {
        tf.translation = t.as_vec3();
        tf.rotation = r;
    }
}

/// Ghost path (commanded waypoints), actual handle path, and the best estimate as an arrow
/// (sliders) or an arc (doors) from the handle at rest.
pub fn draw_paths(state: Res<ExplorerState>, mut gizmos: Gizmos) {
    if let Some(i) = state.animation().map(|a| &a.interaction) {
        let ghost: Vec<Vec3> = i.waypoints().iter().map(|p| p.as_vec3() + Vec3::Y * 0.002).collect();
        gizmos.linestrip(ghost, Color::srgba(0.3, 0.8, 1.0, 0.7));
        let shown = state.view().physics_step.map_or(i.path().len(), |k| (k + 1).min(i.path().len()));
        let path: Vec<Vec3> = i.path()[..shown].iter().map(|p| p.as_vec3() + Vec3::Y * 0.003).collect();
        gizmos.linestrip(path, Color::srgb(1.0, 0.85, 0.1));
    }
    // The prior's top guesses, in orange (brightest first), where the user looks.
    if let Some(p) = state.prior().filter(|_| state.agent().uses_prior()) {
        let origin = crate::mechanism::geometry::handle_base_at_rest(state.config(), &state.mechanism());
        for (i, (a, _)) in p.top.iter().enumerate() {
            let pts: Vec<Vec3> = a.trajectory(origin, 0.02).iter().map(|p| p.as_vec3() + Vec3::Y * 0.005).collect();
            let alpha = 1.0 - 0.3 * i as f32;
            let orange = Color::srgba(0.9, 0.62, 0.0, alpha);
            if pts.len() >= 2 {
                let n = pts.len();
                gizmos.linestrip(pts[..n - 1].iter().copied(), orange);
                gizmos.arrow(pts[n - 2], pts[n - 1], orange).with_tip_length(0.02);
            }
        }
    }
    if state.view().show_truth {
        let origin = crate::mechanism::geometry::handle_base_at_rest(state.config(), &state.mechanism());
        let truth = crate::action::Action::ground_truth(&state.mechanism(), state.config());
        let pts: Vec<Vec3> = truth.trajectory(origin, 0.02).iter().map(|p| p.as_vec3() + Vec3::Y * 0.006).collect();
        if let [.., a, b] = pts[..] {
            gizmos.linestrip(pts[..pts.len() - 1].iter().copied(), Color::srgb(0.0, 0.8, 0.45));
            gizmos.arrow(a, b, Color::srgb(0.0, 0.8, 0.45)).with_tip_length(0.02);
        }
    }
    if let Some(best) = state.shown_test().map(|t| &t.result.action) {
        let origin = crate::mechanism::geometry::handle_base_at_rest(state.config(), &state.mechanism());
        let pts: Vec<Vec3> = best.trajectory(origin, 0.02).iter().map(|p| p.as_vec3() + Vec3::Y * 0.004).collect();
        let red = Color::srgb(1.0, 0.25, 0.25);
        if pts.len() >= 2 {
            let n = pts.len();
            gizmos.linestrip(pts[..n - 1].iter().copied(), red);
            gizmos.arrow(pts[n - 2], pts[n - 1], red).with_tip_length(0.02);
        }
        if let Some(c) = best.rotation_centre(origin) {
            gizmos.sphere(Isometry3d::from_translation(c.as_vec3()), 0.006, red);
        }
    }
}

/// The network's view: the busybox through the reference camera in the configured style (flat
/// colours unless `[render]` says realistic), its crop rendered into an image that the panel
/// shows enlarged (render layer 1, invisible to the 3D view).
#[derive(Resource)]
pub struct ContextView {
    pub camera: Entity,
    pub target: Handle<Image>,
    shown: Option<crate::mechanism::Mechanism>,
}

pub fn setup_context_view(world: &mut World) {
    let config = world.resource::<ExplorerState>().config().clone();
    crate::render::insert_scene_assets(world, &config);
    // The crop alone, drawn as the headless renderer draws it: the same bytes for the network.
    let size = crate::render::Framing::Crop.size(&config.camera);
    let target = crate::render::new_target_image(&mut world.resource_mut::<Assets<Image>>(), size.x, size.y);
    let cam = crate::render::spawn_context_camera(world, &config, target.clone(), 0, crate::render::Framing::Crop);
    if let Some(mut c) = world.get_mut::<Camera>(cam) {
        c.order = -1;
    }
    world.entity_mut(cam).insert(super::on_demand::RenderOnDemand(60));
    world.insert_resource(ContextView { camera: cam, target, shown: None });
}

/// Rebuilds the context scene when the mechanism changes.
pub fn sync_context_view(world: &mut World) {
    let (m, config) = {
        let s = world.resource::<ExplorerState>();
        (s.mechanism(), s.config().clone())
    };
    if world.resource::<ContextView>().shown == Some(m) {
        return;
    }
    let cam = world.resource::<ContextView>().camera;
    crate::render::spawn_context_scene(world, &m, &config, 0, cam);
    world.resource_mut::<ContextView>().shown = Some(m);
    super::on_demand::request_render(world, cam);
}
