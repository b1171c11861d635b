//! The one simulation core (spec §6–§7): a rapier world per interaction, the force controller,
//! the waypoint / stall rules, and the reward.
//!
//! [`Interaction`] advances exactly one physics step per [`Interaction::step`] call, so the
//! explorer can animate it; [`Interaction::run`] just calls `step` until the end, so batch work
//! and the explorer get bit-identical results. rapier is stepped directly (not through
//! bevy_rapier's ECS): the measured cost per step is in `articulate bench`.

use crate::action::{Action, PolicyType};
use crate::config::Config;
use crate::mechanism::{Mechanism, MechanismParams, geometry};
use bevy::math::{DQuat, DVec3, Quat, Vec3};
use bevy_rapier3d::rapier::prelude::*;
use serde::{Deserialize, Serialize};

/// Why a simulation could not produce a reward.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SimError {
    #[error("physics became non-finite at step {step} (position {position:?}); no reward is reported")]
    NonFinite { step: usize, position: [f64; 3] },
}

fn to_f32(v: DVec3) -> Vec3 {
    v.as_vec3()
}

/// A rapier world holding one busybox: a fixed board and the moving body (slider handle, or the
/// door plate with its handle), on its joint at position 0.
pub struct MechanismWorld {
    world: PhysicsWorld,
    moving: RigidBodyHandle,
    /// Handle cylinder centre in the moving body's frame (where the force is applied).
    handle_centre_local: Vec3,
    /// Handle-base point in the moving body's frame (where errors and motion are measured).
    handle_base_local: Vec3,
    /// What the joint position is measured against.
    joint: JointReference,
}

/// The joint as the world sees it, for reading its position.
#[derive(Debug, Clone, Copy)]
enum JointReference {
    /// A slider: the handle's rest position and its unit axis (world).
    Prismatic { origin: DVec3, axis: DVec3 },
    /// A door: rotation about +z (the hinge is vertical, right-handed).
    Revolute,
}

impl MechanismWorld {
    pub fn new(m: &Mechanism, config: &Config) -> Self {
        let mut world = PhysicsWorld::new();
        world.gravity = Vec3::ZERO;
        world.integration_parameters.dt = config.physics.dt as f32;
        world.integration_parameters.num_solver_iterations = config.physics.solver_iterations;
        // No colliders: the reference disables self-collision, so nothing ever touches.
        let board_centre = DVec3::from_array(config.busybox.board_centre);
        let board = world.insert_body(RigidBodyBuilder::fixed().translation(to_f32(board_centre)));

        match &m.params {
            MechanismParams::Slider(s) => {
                let sc = &config.slider;
                let centre = geometry::slider_handle_centre(config, s);
                let r = sc.handle_radius as f32;
                let l = sc.handle_length as f32;
                let m_h = sc.handle_mass as f32;
                // Solid cylinder along y.
                let i_t = m_h * (3.0 * r * r + l * l) / 12.0;
                let i_a = m_h * r * r / 2.0;
                let props = MassProperties::new(Vec3::ZERO, m_h, Vec3::new(i_t, i_a, i_t));
                let body = RigidBodyBuilder::dynamic()
                    .translation(to_f32(centre))
                    .additional_mass_properties(props)
                    // rapier's damping is per unit mass: c/m gives a viscous c along the joint.
                    .linear_damping((sc.damping / sc.handle_mass) as f32)
                    .can_sleep(false);
                let moving = world.insert_body(body);
                let axis = s.world_axis(config);
                let joint = PrismaticJointBuilder::new(to_f32(axis).normalize())
                    .local_anchor1(to_f32(centre - board_centre))
                    .local_anchor2(Vec3::ZERO)
                    .limits([(-s.range / 2.0) as f32, (s.range / 2.0) as f32]);
                world.impulse_joints.insert(board, moving, joint, true);
                MechanismWorld {
                    world,
                    moving,
                    handle_centre_local: Vec3::ZERO,
                    handle_base_local: Vec3::new(0.0, -l / 2.0, 0.0),
                    joint: JointReference::Prismatic { origin: centre, axis },
                }
            }
            MechanismParams::Door(d) => {
                let dc = &config.door;
                let hinge = geometry::door_hinge(config, d);
                let handle = geometry::door_handle_offset(config, d);
                // PyBullet puts the plate's inertial origin at the hinge: mass there with the
                // plate's own inertia m(w² + t²)/12 about z; the handle adds m·d² + its own.
                let (mp, mh) = (dc.plate_mass, dc.handle_mass);
                let (w, t) = (d.width, dc.plate_thickness);
                let (r, l) = (dc.handle_radius, dc.handle_length);
                let i_plate = mp * (w * w + t * t) / 12.0;
                let i_handle_own = mh * (3.0 * r * r + l * l) / 12.0;
                let d2 = handle.x * handle.x + handle.y * handle.y;
                let i_hinge = i_plate + i_handle_own + mh * d2;
                let mass = mp + mh;
                let com = handle * (mh / mass);
                let com_d2 = com.x * com.x + com.y * com.y;
                let i_com_z = i_hinge - mass * com_d2;
                // The joint removes the other rotations; give them the same magnitude.
                let props = MassProperties::new(to_f32(com), mass as f32, Vec3::splat(i_com_z as f32));
                let body = RigidBodyBuilder::dynamic().translation(to_f32(hinge)).additional_mass_properties(props).can_sleep(false);
                let moving = world.insert_body(body);
                let [lo, hi] = d.limits(config);
                let joint = RevoluteJointBuilder::new(Vec3::Z)
                    .local_anchor1(to_f32(hinge - board_centre))
                    .local_anchor2(Vec3::ZERO)
                    .limits([lo as f32, hi as f32]);
                world.impulse_joints.insert(board, moving, joint, true);
                let centre = to_f32(handle);
                MechanismWorld {
                    world,
                    moving,
                    handle_centre_local: centre,
                    handle_base_local: centre - Vec3::new(0.0, (l / 2.0) as f32, 0.0),
                    joint: JointReference::Revolute,
                }
            }
        }
    }

    fn body(&self) -> &RigidBody {
        &self.world.bodies[self.moving]
    }

    /// World pose of the moving body (world_from_handle for sliders, world_from_door for doors).
    pub fn world_from_moving(&self) -> (DVec3, DQuat) {
        let pose = self.body().position();
        (pose.translation.as_dvec3(), pose.rotation.as_dquat())
    }

    /// The handle-base point in the world.
    pub fn handle_base(&self) -> DVec3 {
        (*self.body().position() * self.handle_base_local).as_dvec3()
    }

    pub fn handle_centre(&self) -> DVec3 {
        (*self.body().position() * self.handle_centre_local).as_dvec3()
    }

    /// Linear velocity of the handle centre (the reference reads the handle link's CoM velocity).
    pub fn handle_velocity(&self) -> DVec3 {
        let p = *self.body().position() * self.handle_centre_local;
        self.body().velocity_at_point(p).as_dvec3()
    }

    /// Joint position: displacement along the axis (m) or hinge angle (rad, right-handed about +z).
    pub fn joint_position(&self) -> f64 {
        match self.joint {
            JointReference::Revolute => {
                let (_, rot) = self.world_from_moving();
                let v = rot * DVec3::X;
                v.y.atan2(v.x)
            }
            JointReference::Prismatic { origin, axis } => (self.world_from_moving().0 - origin).dot(axis),
        }
    }

    /// Applies the world force `f` at the handle centre for one step, then steps.
    pub fn step_with_force(&mut self, f: DVec3) {
        let point = self.handle_centre();
        let body = &mut self.world.bodies[self.moving];
        body.reset_forces(false);
        body.reset_torques(false);
        body.add_force_at_point(to_f32(f), to_f32(point), true);
        self.world.step();
    }

    /// False once any state is non-finite, or rapier quarantined the body for it.
    pub fn is_finite(&self) -> bool {
        let b = self.body();
        b.translation().is_finite()
            && b.linvel().is_finite()
            && b.angvel().is_finite()
            && b.rotation().is_finite()
            && self.world.quarantine().is_empty()
    }
}

fn frame_of(world: &MechanismWorld, waypoint: usize) -> Frame {
    let (translation, rotation) = world.world_from_moving();
    Frame { translation, rotation, joint_position: world.joint_position(), waypoint }
}

/// How an interaction ended (§6.4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EndReason {
    /// Exit (b): at the goal and stable. Effectively never happens.
    ReachedGoal,
    /// Exit (c): stalled for more than `stable_timeout` steps on one waypoint.
    Stalled,
    /// Exit (d): more than `unstable_timeout` steps on one waypoint.
    Timeout,
}

/// What one executed action produced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InteractionResult {
    pub action: Action,
    /// ‖p_base(end) − p_base(start)‖ (m): the reward.
    pub net_motion: f64,
    /// (r* − net_motion)/r*.
    pub regret: f64,
    /// Physics steps taken.
    pub steps: usize,
    pub end: EndReason,
    /// Final joint position (m or rad).
    pub final_joint_position: f64,
    /// p_base(end) − p_base(start) in the world (m): what the robot sees its hand do, the
    /// target of the prior's optional displacement loss (`training.displacement_weight`).
    pub displacement: [f64; 3],
}

/// The moving part after one physics step, kept so an interaction can be scrubbed afterwards.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// world_from_moving.
    pub translation: DVec3,
    pub rotation: DQuat,
    /// Joint position (m or rad).
    pub joint_position: f64,
    /// The waypoint the controller was driving to.
    pub waypoint: usize,
}

/// One action being executed on one mechanism, one physics step at a time.
pub struct Interaction {
    world: MechanismWorld,
    action: Action,
    max_net_motion: f64,
    waypoints: Vec<DVec3>,
    waypoint: usize,
    /// Loop counter on the current waypoint (the reference's j).
    loop_count: usize,
    /// Base positions sampled on the current waypoint (reset per waypoint).
    samples: Vec<DVec3>,
    start: DVec3,
    steps: usize,
    /// Handle-base positions: the start, then one per physics step.
    path: Vec<DVec3>,
    /// The moving part at the start, then after each physics step (read only by viewers).
    frames: Vec<Frame>,
    end: Option<EndReason>,
    gains: (f64, f64),
    rules: crate::config::ControllerConfig,
}

impl Interaction {
    pub fn new(m: &Mechanism, action: &Action, config: &Config) -> Result<Self, SimError> {
        // A mismatched action (a revolute motion on a slider, say) is executed too, as the
        // reference does: the handle simply stalls.
        let world = MechanismWorld::new(m, config);
        let start = world.handle_base();
        let c = &config.controller;
        let gains = match action.policy {
            PolicyType::Prismatic => (c.prismatic_k, c.prismatic_d),
            PolicyType::Revolute => (c.revolute_k, c.revolute_d),
        };
        let first = frame_of(&world, 0);
        Ok(Interaction {
            waypoints: action.trajectory(start, c.trajectory_step),
            frames: vec![first],
            world,
            action: action.clone(),
            max_net_motion: m.max_net_motion(config),
            waypoint: 0,
            loop_count: 0,
            samples: Vec::with_capacity(64),
            start,
            steps: 0,
            path: vec![start],
            end: None,
            gains,
            rules: c.clone(),
        })
    }

    fn stable(&self) -> bool {
        let n = self.rules.stall_window;
        if self.samples.len() < n {
            return false;
        }
        let tail = &self.samples[self.samples.len() - n..];
        let path: f64 = tail.windows(2).map(|w| (w[1] - w[0]).length()).sum();
        path < self.rules.stall_distance
    }

    /// Runs the §6.4 checks and, unless the interaction ends, exactly one physics step.
    /// Returns `Ok(true)` if a step was taken, `Ok(false)` once the interaction has ended.
    pub fn step(&mut self) -> Result<bool, SimError> {
        loop {
            if self.end.is_some() {
                return Ok(false);
            }
            let p = self.world.handle_base();
            self.samples.push(p);
            let last = self.waypoint + 1 == self.waypoints.len();
            let target = self.waypoints[self.waypoint];
            let err = (target - p).length();
            if !last && err < self.rules.waypoint_tolerance {
                self.waypoint += 1;
                self.loop_count = 0;
                self.samples.clear();
                continue;
            }
            let stable = self.stable();
            if last && err < self.rules.goal_tolerance && stable {
                self.end = Some(EndReason::ReachedGoal);
                continue;
            }
            if stable && self.loop_count > self.rules.stable_timeout {
                self.end = Some(EndReason::Stalled);
                continue;
            }
            if self.loop_count > self.rules.unstable_timeout {
                self.end = Some(EndReason::Timeout);
                continue;
            }
            let (k, d) = self.gains;
            let force = k * (target - p) + d * self.world.handle_velocity();
            self.world.step_with_force(force);
            self.steps += 1;
            self.loop_count += 1;
            if !self.world.is_finite() || !force.as_vec3().is_finite() {
                let b = self.world.handle_base();
                return Err(SimError::NonFinite { step: self.steps, position: b.to_array() });
            }
            self.path.push(self.world.handle_base());
            self.frames.push(frame_of(&self.world, self.waypoint));
            return Ok(true);
        }
    }

    /// Steps until the end, keeping the interaction (its frames, path and pose) for a view.
    pub fn finish(&mut self) -> Result<(), SimError> {
        while self.step()? {}
        Ok(())
    }

    /// Steps until the end (the batch path; identical to calling `step` repeatedly).
    pub fn run(mut self) -> Result<InteractionResult, SimError> {
        self.finish()?;
        Ok(self.result().expect("ended"))
    }

    pub fn is_done(&self) -> bool {
        self.end.is_some()
    }

    /// The outcome once the interaction has ended.
    pub fn result(&self) -> Option<InteractionResult> {
        let end = self.end?;
        let displacement = self.world.handle_base() - self.start;
        let net_motion = displacement.length();
        Some(InteractionResult {
            action: self.action.clone(),
            net_motion,
            regret: (self.max_net_motion - net_motion) / self.max_net_motion,
            steps: self.steps,
            end,
            final_joint_position: self.world.joint_position(),
            displacement: displacement.to_array(),
        })
    }

    pub fn world(&self) -> &MechanismWorld {
        &self.world
    }

    /// Commanded waypoints (the ghost path).
    pub fn waypoints(&self) -> &[DVec3] {
        &self.waypoints
    }

    /// Actual handle-base path so far.
    pub fn path(&self) -> &[DVec3] {
        &self.path
    }

    /// The moving part at the start and after each physics step.
    pub fn frames(&self) -> &[Frame] {
        &self.frames
    }

    /// Why the interaction ended (None while it runs).
    pub fn end_reason(&self) -> Option<EndReason> {
        self.end
    }

    pub fn steps(&self) -> usize {
        self.steps
    }

    pub fn action(&self) -> &Action {
        &self.action
    }

    pub fn current_waypoint(&self) -> usize {
        self.waypoint
    }
}

/// Executes one action to the end on a fresh world.
pub fn execute(m: &Mechanism, action: &Action, config: &Config) -> Result<InteractionResult, SimError> {
    Interaction::new(m, action, config)?.run()
}

/// Handle-body pose at rest, for renderers that draw the mechanism without a world.
pub fn rest_pose(m: &Mechanism, config: &Config) -> (DVec3, Quat) {
    let w = MechanismWorld::new(m, config);
    let (t, r) = w.world_from_moving();
    (t, r.as_quat())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mechanism::{MechanismKind, SliderParams};

    fn slider(range: f64, angle: f64) -> Mechanism {
        Mechanism { seed: 0, params: MechanismParams::Slider(SliderParams { x_offset: 0.0, z_offset: 0.0, range, angle }) }
    }

    #[test]
    fn stepping_and_running_agree_exactly() {
        let c = Config::default();
        for kind in [MechanismKind::Slider, MechanismKind::Door] {
            let m = Mechanism::from_seed(kind, 7, &c);
            let a = Action::ground_truth(&m, &c);
            let batch = execute(&m, &a, &c).unwrap();
            let mut it = Interaction::new(&m, &a, &c).unwrap();
            let mut n = 0;
            while it.step().unwrap() {
                n += 1;
            }
            let stepped = it.result().unwrap();
            assert_eq!(n, stepped.steps);
            assert_eq!(batch, stepped);
            assert_eq!(batch.net_motion.to_bits(), stepped.net_motion.to_bits());
            // The timeline: the start and one frame per physics step, ending where the result does.
            let frames = it.frames();
            assert_eq!(frames.len(), stepped.steps + 1);
            assert_eq!(frames.last().unwrap().joint_position, stepped.final_joint_position);
            assert!(frames.windows(2).all(|w| w[1].waypoint >= w[0].waypoint), "waypoints only advance");
            assert_eq!(it.end_reason(), Some(stepped.end));
        }
    }

    #[test]
    fn non_finite_physics_is_an_error_not_a_reward() {
        let mut c = Config::default();
        c.controller.prismatic_k = f64::MAX;
        let m = slider(0.3, 0.5);
        let a = Action::new(PolicyType::Prismatic, vec![-0.5, 0.2], &c.actions).unwrap();
        assert!(matches!(execute(&m, &a, &c), Err(SimError::NonFinite { .. })));
    }

    #[test]
    fn constant_force_terminal_velocity_is_f_over_c() {
        // §2.2: pure viscous damping c = 1.0 N·s/m.
        let c = Config::default();
        let m = slider(0.5, 0.0);
        let mut w = MechanismWorld::new(&m, &c);
        for _ in 0..120 {
            w.step_with_force(DVec3::new(0.2, 0.0, 0.0));
        }
        let v = w.handle_velocity().x;
        assert!((v - 0.2).abs() < 0.01, "terminal velocity {v}");
    }

    #[test]
    fn slider_ground_truth_moves_range_over_two() {
        let c = Config::default();
        let m = slider(0.3, 1.0);
        let r = execute(&m, &Action::ground_truth(&m, &c), &c).unwrap();
        assert!(r.regret < 0.05, "{r:?}");
        assert!(r.steps > 100, "at least 101 steps on the last waypoint: {r:?}");
    }
}
