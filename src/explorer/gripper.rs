//! A parallel-jaw gripper in the 3D view: it holds the handle where the controller's force acts
//! (the handle base, pulled towards the commanded waypoint), so it moves as the robot's hand
//! does during an interaction; between interactions it waits open, just off the handle.

use super::state::{Animation, ExplorerState};
use super::view::{ShadedMaterial, ViewAssets, shaded};
use crate::mechanism::MechanismKind;
use bevy::math::{DQuat, DVec3};
use bevy::prelude::*;

/// The gripper's root; its local +y is the handle's outward axis, its jaws close along x.
#[derive(Component)]
pub struct Gripper;

/// A jaw: −1 or +1 along the gripper's x.
#[derive(Component)]
pub struct Jaw(f32);

const JAW: Vec3 = Vec3::new(0.006, 0.045, 0.022);
const PALM: Vec3 = Vec3::new(0.085, 0.012, 0.03);
const WRIST_RADIUS: f32 = 0.013;
const WRIST_LENGTH: f32 = 0.09;
/// How far the jaws open beyond the handle's surface while waiting (m).
const OPEN: f32 = 0.016;

/// Spawns the gripper (a startup system, after `view::setup_view`).
pub fn setup_gripper(mut commands: Commands, assets: Res<ViewAssets>, mut materials: ResMut<Assets<ShadedMaterial>>) {
    let material = materials.add(shaded([0.22, 0.23, 0.26]));
    let (cube, cylinder) = (&assets.cube, &assets.cylinder);
    let root = commands.spawn((Gripper, Transform::default(), Visibility::default())).id();
    let part = |mesh: &Handle<Mesh>, t: Transform| (Mesh3d(mesh.clone()), MeshMaterial3d(material.clone()), t, ChildOf(root));
    // Palm just beyond the handle's tip, the wrist behind it (towards the viewer).
    let palm_y = JAW.y / 2.0 + PALM.y / 2.0;
    commands.spawn(part(cube, Transform::from_xyz(0.0, palm_y, 0.0).with_scale(PALM)));
    let wrist = Transform::from_xyz(0.0, palm_y + WRIST_LENGTH / 2.0, 0.0).with_scale(Vec3::new(WRIST_RADIUS, WRIST_LENGTH, WRIST_RADIUS));
    commands.spawn(part(cylinder, wrist));
    for side in [-1.0, 1.0] {
        commands.spawn((part(cube, Transform::from_scale(JAW)), Jaw(side)));
    }
}

/// Where the gripper is: the handle-base point, the handle's outward axis, and whether it holds.
fn grasp(state: &ExplorerState) -> (DVec3, DVec3, bool) {
    let axis_of = |r: DQuat| r * DVec3::Y;
    match &state.animation() {
        Some(Animation { interaction: i, .. }) => {
            let k = state.view().physics_step.map_or(i.path().len() - 1, |k| k.min(i.path().len() - 1));
            let frame = i.frames()[k.min(i.frames().len() - 1)];
            (i.path()[k], axis_of(frame.rotation), true)
        }
        None => {
            let (_, r) = crate::sim::rest_pose(&state.mechanism(), state.config());
            let base = crate::mechanism::geometry::handle_base_at_rest(state.config(), &state.mechanism());
            (base, axis_of(r.as_dquat()), false)
        }
    }
}

/// Poses the gripper on the handle (or just off it, open) every frame.
pub fn sync_gripper(
    state: Res<ExplorerState>,
    mut root: Query<&mut Transform, (With<Gripper>, Without<Jaw>)>,
    mut jaws: Query<(&mut Transform, &Jaw)>,
) {
    let (length, radius) = match state.domain() {
        MechanismKind::Slider => (state.config().slider.handle_length, state.config().slider.handle_radius),
        MechanismKind::Door => (state.config().door.handle_length, state.config().door.handle_radius),
    };
    let (base, axis, holding) = grasp(&state);
    let back = if holding { 0.0 } else { 0.05 };
    let centre = base + axis * (length - JAW.y as f64 / 2.0 + back);
    // Jaws close along the horizontal direction across the handle (x when the axis is vertical).
    let across = axis.cross(DVec3::Z).try_normalize().unwrap_or(DVec3::X);
    let rotation = DQuat::from_mat3(&bevy::math::DMat3::from_cols(across, axis, across.cross(axis)));
    for mut t in &mut root {
        *t = Transform { translation: centre.as_vec3(), rotation: rotation.as_quat(), scale: Vec3::ONE };
    }
    let gap = radius as f32 + JAW.x / 2.0 + if holding { 0.0 } else { OPEN };
    for (mut t, jaw) in &mut jaws {
        t.translation = Vec3::new(jaw.0 * gap, 0.0, 0.0);
    }
}
