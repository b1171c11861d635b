//! The three native stacks in one test binary: libtorch (tch), rapier and bevy's renderer.

use articulate::render::{finish_app, guard_adapter, headless_plugins, new_target_image, request_capture, wait_for_capture, wait_for_gpu};
use bevy::camera::RenderTarget;
use bevy::core_pipeline::tonemapping::Tonemapping;
use bevy::prelude::*;
use bevy_rapier3d::rapier::prelude::*;
use tch::nn::{Module, OptimizerConfig};

#[test]
fn tch_tensor_op_and_one_adam_step() {
    let t = tch::Tensor::from_slice(&[1.0f32, 2.0, 3.0]);
    let s = (&t * &t).sum(tch::Kind::Float).double_value(&[]);
    assert_eq!(s, 14.0);
    let vs = tch::nn::VarStore::new(tch::Device::Cpu);
    let root = vs.root();
    let lin = tch::nn::linear(&root, 2, 1, Default::default());
    let mut opt = tch::nn::Adam::default().build(&vs, 1e-2).unwrap();
    let x = tch::Tensor::from_slice(&[1.0f32, -1.0]).reshape([1, 2]);
    let before = lin.forward(&x).double_value(&[0, 0]);
    let loss = (lin.forward(&x) - 10.0).square().mean(tch::Kind::Float);
    opt.backward_step(&loss);
    let after = lin.forward(&x).double_value(&[0, 0]);
    assert!(after > before, "one Adam step towards the target: {before} -> {after}");
}

#[test]
fn rapier_prismatic_joint_reaches_its_limit() {
    let mut world = PhysicsWorld::new();
    world.gravity = Vec3::ZERO;
    let base = world.insert_body(RigidBodyBuilder::fixed());
    let body = world.insert_body(
        RigidBodyBuilder::dynamic().additional_mass_properties(MassProperties::new(Vec3::ZERO, 0.1, Vec3::splat(1e-4))).can_sleep(false),
    );
    let joint = PrismaticJointBuilder::new(Vec3::X).limits([-0.1, 0.1]);
    world.impulse_joints.insert(base, body, joint, true);
    for _ in 0..480 {
        world.bodies[body].reset_forces(false);
        world.bodies[body].add_force(Vec3::new(1.0, 0.0, 0.3), true);
        world.step();
    }
    let p = world.bodies[body].translation();
    assert!((p.x - 0.1).abs() < 2e-3, "stopped at the upper limit: {p:?}");
    assert!(p.y.abs() < 1e-4 && p.z.abs() < 1e-4, "stayed on the axis: {p:?}");
}

#[test]
fn bevy_renders_a_red_cube_offscreen() {
    let mut app = guard_adapter(|| {
        let mut app = App::new();
        app.add_plugins(headless_plugins());
        app
    })
    .expect("a GPU adapter (install mesa-vulkan-drivers for lavapipe)");
    finish_app(&mut app).unwrap();
    let world = app.world_mut();
    let target = new_target_image(&mut world.resource_mut::<Assets<Image>>(), 64, 64);
    let cube = world.resource_mut::<Assets<Mesh>>().add(bevy::prelude::Cuboid::new(1.0, 1.0, 1.0));
    let red = world.resource_mut::<Assets<StandardMaterial>>().add(StandardMaterial {
        base_color: Color::srgb(1.0, 0.0, 0.0),
        unlit: true,
        ..default()
    });
    world.spawn((Mesh3d(cube), MeshMaterial3d(red), Transform::default()));
    world.spawn((
        Camera3d::default(),
        Camera { clear_color: ClearColorConfig::Custom(Color::srgb_u8(128, 128, 128)), ..default() },
        RenderTarget::Image(target.clone().into()),
        Transform::from_xyz(0.0, 0.0, 3.0).looking_at(Vec3::ZERO, Vec3::Y),
        Tonemapping::None,
        bevy::render::view::Msaa::Off,
    ));
    for _ in 0..3 {
        app.update();
        wait_for_gpu(app.world());
    }
    let slot = request_capture(app.world_mut(), target);
    let img = wait_for_capture(&mut app, &slot, 16).unwrap();
    assert_eq!((img.width, img.height), (64, 64));
    assert_eq!(img.pixel(32, 32), [255, 0, 0], "centre is red");
    assert_eq!(img.pixel(0, 0), [128, 128, 128], "corner is grey");
}
