//! Busyboxes as URDF, for other simulators (PyBullet, MuJoCo): the reference's link tree
//! (spec §2) — `base_link`, the backboard `back_link`, and the mechanism: a slider's `track`
//! and its `handle` on a prismatic joint, or a door's plate `door` on a revolute hinge with its
//! `handle` welded on — in primitive geometry, in articulate's world frame (load it at the
//! origin, fixed base). The `handle` link's origin is the handle-base point, the point whose
//! displacement articulate reports as `net_motion`, so setting the joint to an interaction's
//! final configuration moves it by that interaction's net motion.
//!
//! [`Robot`] is the model (its forward kinematics is tested against the simulator);
//! [`Robot::to_xml`] writes it.

use crate::config::Config;
use crate::mechanism::{DoorParams, Mechanism, MechanismParams, SliderParams, geometry};
use bevy::math::{DQuat, DVec3};
use std::fmt::Write as _;

/// A URDF robot: links and the joints between them, the first link the root.
#[derive(Debug, Clone, PartialEq)]
pub struct Robot {
    pub name: String,
    pub links: Vec<Link>,
    pub joints: Vec<Joint>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Link {
    pub name: String,
    /// Visual and collision shapes (the same geometry).
    pub shapes: Vec<Shape>,
    /// Mass (kg) at the link origin plus `com`; none: a static link (written as mass 0, which
    /// PyBullet reads as static and MuJoCo accepts for bodies welded to the world).
    pub inertial: Option<Inertial>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Shape {
    pub geometry: Geometry,
    pub origin: Pose,
    pub rgb: [f64; 3],
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Geometry {
    /// Full sizes along x, y, z.
    Box([f64; 3]),
    /// Along the shape frame's z.
    Cylinder { radius: f64, length: f64 },
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inertial {
    pub mass: f64,
    pub com: DVec3,
    /// Diagonal of the inertia tensor about `com` (kg·m²).
    pub inertia: [f64; 3],
}

/// A frame: translation, then URDF's fixed-axis roll-pitch-yaw (R = Rz(yaw)·Ry(pitch)·Rx(roll)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub xyz: DVec3,
    pub rpy: [f64; 3],
}

impl Pose {
    pub fn at(xyz: DVec3) -> Self {
        Pose { xyz, rpy: [0.0; 3] }
    }

    pub fn rotation(&self) -> DQuat {
        let [r, p, y] = self.rpy;
        DQuat::from_rotation_z(y) * DQuat::from_rotation_y(p) * DQuat::from_rotation_x(r)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    Fixed,
    Prismatic,
    Revolute,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    pub name: String,
    pub kind: JointKind,
    pub parent: String,
    pub child: String,
    /// The child's frame in the parent's at q = 0.
    pub origin: Pose,
    /// Unit axis in the joint frame (prismatic: translation; revolute: rotation).
    pub axis: DVec3,
    /// [lower, upper] in m or rad (movable joints).
    pub limits: [f64; 2],
    /// Viscous damping (N·s/m or N·m·s/rad).
    pub damping: f64,
}

impl Joint {
    /// A weld: `child` fixed to `parent` at `origin`.
    fn fixed(name: &str, parent: &str, child: &str, origin: Pose) -> Self {
        Joint {
            name: name.into(),
            kind: JointKind::Fixed,
            parent: parent.into(),
            child: child.into(),
            origin,
            axis: DVec3::X,
            limits: [0.0, 0.0],
            damping: 0.0,
        }
    }
}

impl Robot {
    /// The busybox of mechanism `m`, in articulate's world frame.
    pub fn busybox(m: &Mechanism, config: &Config) -> Self {
        let b = &config.busybox;
        let [base_box, board_box] = [1, 0].map(|i| geometry::busybox_boxes(config)[i]);
        let size = |h: DVec3| [2.0 * h.x, 2.0 * h.y, 2.0 * h.z];
        let shape = |geometry, origin, rgb| Shape { geometry, origin, rgb };
        let base = Link {
            name: "base_link".into(),
            shapes: vec![shape(Geometry::Box(size(base_box.half_extents)), Pose::at(base_box.centre), b.colour)],
            inertial: None,
        };
        let back = Link {
            name: "back_link".into(),
            shapes: vec![shape(Geometry::Box(size(board_box.half_extents)), Pose::at(DVec3::ZERO), b.colour)],
            inertial: None,
        };
        let weld = Joint::fixed("back_joint", "base_link", "back_link", Pose::at(board_box.centre));
        let (links, joints) = match &m.params {
            MechanismParams::Slider(s) => slider(config, s),
            MechanismParams::Door(d) => door(config, d),
        };
        Robot {
            name: format!("busybox_{}_{}", m.kind(), m.seed),
            links: [vec![base, back], links].concat(),
            joints: [vec![weld], joints].concat(),
        }
    }

    /// World pose of `link` with every movable joint at `q` (a busybox has one).
    pub fn link_pose(&self, link: &str, q: f64) -> Option<(DVec3, DQuat)> {
        if self.links.first().is_some_and(|l| l.name == link) {
            return Some((DVec3::ZERO, DQuat::IDENTITY));
        }
        let j = self.joints.iter().find(|j| j.child == link)?;
        let (t, r) = self.link_pose(&j.parent, q)?;
        let (mut jt, mut jr) = (j.origin.xyz, j.origin.rotation());
        match j.kind {
            JointKind::Fixed => {}
            JointKind::Prismatic => jt += jr * (j.axis * q),
            JointKind::Revolute => jr *= DQuat::from_axis_angle(j.axis, q),
        }
        Some((t + r * jt, r * jr))
    }

    /// The URDF document (with a `<mujoco>` element that keeps the welded `handle` link a body
    /// of its own: MuJoCo would otherwise fuse it into the door).
    pub fn to_xml(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "<?xml version=\"1.0\"?>\n<robot name=\"{}\">", self.name);
        s.push_str("  <mujoco>\n    <compiler fusestatic=\"false\" discardvisual=\"false\" strippath=\"false\"/>\n  </mujoco>\n");
        for link in &self.links {
            write_link(&mut s, link);
        }
        for joint in &self.joints {
            write_joint(&mut s, joint);
        }
        s.push_str("</robot>\n");
        s
    }
}

/// A slider's track (welded to the board) and its handle on the prismatic joint.
fn slider(config: &Config, s: &SliderParams) -> (Vec<Link>, Vec<Joint>) {
    let sc = &config.slider;
    let board = DVec3::from_array(config.busybox.board_centre);
    let track_box = geometry::slider_track(config, s);
    let track = Link {
        name: "track".into(),
        shapes: vec![Shape {
            geometry: Geometry::Box([2.0 * track_box.half_extents.x, 2.0 * track_box.half_extents.y, 2.0 * track_box.half_extents.z]),
            origin: Pose::at(DVec3::ZERO),
            rgb: sc.track_colour,
        }],
        inertial: None,
    };
    let tilt = if sc.reference_tilt_157 { 1.57 } else { std::f64::consts::FRAC_PI_2 };
    // The joint frame is rotated about x by the tilt: its z is the world's −y (the handle's
    // axis, out of the board), so the cylinder sits l/2 along −z from the handle base.
    let (r, l) = (sc.handle_radius, sc.handle_length);
    let handle = handle_link(r, l, sc.handle_mass, sc.colour, Pose::at(DVec3::new(0.0, 0.0, -l / 2.0)));
    let base = geometry::slider_handle_centre(config, s) - DVec3::new(0.0, l / 2.0, 0.0);
    let joints = vec![
        Joint::fixed("track_joint", "back_link", "track", Pose { xyz: track_box.centre - board, rpy: [0.0, -s.angle, 0.0] }),
        Joint {
            name: "handle_joint".into(),
            kind: JointKind::Prismatic,
            parent: "back_link".into(),
            child: "handle".into(),
            origin: Pose { xyz: base - board, rpy: [tilt, 0.0, 0.0] },
            axis: DVec3::new(s.angle.cos(), s.angle.sin(), 0.0),
            limits: [-s.range / 2.0, s.range / 2.0],
            damping: sc.damping,
        },
    ];
    (vec![track, handle], joints)
}

/// A door's plate on the revolute hinge (inertia at the hinge, as the reference's) and its
/// handle welded on.
fn door(config: &Config, d: &DoorParams) -> (Vec<Link>, Vec<Joint>) {
    let dc = &config.door;
    let board = DVec3::from_array(config.busybox.board_centre);
    let (w, t) = (d.width, dc.plate_thickness);
    let plate = Link {
        name: "door".into(),
        shapes: vec![Shape {
            geometry: Geometry::Box([w, t, d.height]),
            origin: Pose::at(geometry::door_plate_offset(config, d)),
            rgb: dc.colour,
        }],
        inertial: Some(Inertial { mass: dc.plate_mass, com: DVec3::ZERO, inertia: [dc.plate_mass * (w * w + t * t) / 12.0; 3] }),
    };
    // Welded with the handle's axis (z) along the world's +y, out of the door: the cylinder
    // sits l/2 along +z from the handle base.
    let (r, l) = (dc.handle_radius, dc.handle_length);
    let handle = handle_link(r, l, dc.handle_mass, dc.handle_colour, Pose::at(DVec3::new(0.0, 0.0, l / 2.0)));
    let base_in_door = geometry::door_handle_offset(config, d) - DVec3::new(0.0, l / 2.0, 0.0);
    let joints = vec![
        Joint {
            name: "door_joint".into(),
            kind: JointKind::Revolute,
            parent: "back_link".into(),
            child: "door".into(),
            origin: Pose::at(geometry::door_hinge(config, d) - board),
            axis: DVec3::Z,
            limits: d.limits(config),
            damping: 0.0,
        },
        Joint::fixed("handle_joint", "door", "handle", Pose { xyz: base_in_door, rpy: [-std::f64::consts::FRAC_PI_2, 0.0, 0.0] }),
    ];
    (vec![plate, handle], joints)
}

/// The `handle` link: its origin is the handle base; the cylinder at `cylinder` in its frame.
fn handle_link(radius: f64, length: f64, mass: f64, rgb: [f64; 3], cylinder: Pose) -> Link {
    let transverse = mass * (3.0 * radius * radius + length * length) / 12.0;
    Link {
        name: "handle".into(),
        shapes: vec![Shape { geometry: Geometry::Cylinder { radius, length }, origin: cylinder, rgb }],
        inertial: Some(Inertial { mass, com: cylinder.xyz, inertia: [transverse, transverse, mass * radius * radius / 2.0] }),
    }
}

fn xyz(v: DVec3) -> String {
    format!("{} {} {}", v.x, v.y, v.z)
}

fn origin(p: &Pose) -> String {
    format!("<origin xyz=\"{}\" rpy=\"{} {} {}\"/>", xyz(p.xyz), p.rpy[0], p.rpy[1], p.rpy[2])
}

fn write_link(s: &mut String, link: &Link) {
    let _ = writeln!(s, "  <link name=\"{}\">", link.name);
    let none = Inertial { mass: 0.0, com: DVec3::ZERO, inertia: [0.0; 3] };
    {
        let i = link.inertial.as_ref().unwrap_or(&none);
        let [ixx, iyy, izz] = i.inertia;
        let _ = writeln!(
            s,
            "    <inertial>{}<mass value=\"{}\"/><inertia ixx=\"{ixx}\" ixy=\"0\" ixz=\"0\" iyy=\"{iyy}\" iyz=\"0\" izz=\"{izz}\"/></inertial>",
            origin(&Pose::at(i.com)),
            i.mass
        );
    }
    for (k, shape) in link.shapes.iter().enumerate() {
        let geometry = match shape.geometry {
            Geometry::Box([x, y, z]) => format!("<box size=\"{x} {y} {z}\"/>"),
            Geometry::Cylinder { radius, length } => format!("<cylinder radius=\"{radius}\" length=\"{length}\"/>"),
        };
        let [r, g, b] = shape.rgb;
        let material = format!("<material name=\"{}_{k}\"><color rgba=\"{r} {g} {b} 1\"/></material>", link.name);
        let _ = writeln!(s, "    <visual>{}<geometry>{geometry}</geometry>{material}</visual>", origin(&shape.origin));
        let _ = writeln!(s, "    <collision>{}<geometry>{geometry}</geometry></collision>", origin(&shape.origin));
    }
    s.push_str("  </link>\n");
}

fn write_joint(s: &mut String, j: &Joint) {
    let kind = match j.kind {
        JointKind::Fixed => "fixed",
        JointKind::Prismatic => "prismatic",
        JointKind::Revolute => "revolute",
    };
    let _ = writeln!(s, "  <joint name=\"{}\" type=\"{kind}\">", j.name);
    let _ = writeln!(s, "    <parent link=\"{}\"/><child link=\"{}\"/>{}", j.parent, j.child, origin(&j.origin));
    if j.kind != JointKind::Fixed {
        let [lo, hi] = j.limits;
        let _ = writeln!(s, "    <axis xyz=\"{}\"/><limit lower=\"{lo}\" upper=\"{hi}\" effort=\"100\" velocity=\"10\"/>", xyz(j.axis));
        let _ = writeln!(s, "    <dynamics damping=\"{}\" friction=\"0\"/>", j.damping);
    }
    s.push_str("  </joint>\n");
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::action::Action;
    use crate::mechanism::MechanismKind;

    /// The handle link rests on the handle base the simulator measures from, and setting the
    /// joint to the ground-truth interaction's final configuration moves it by that
    /// interaction's net motion (within 2 mm; exactly the joint's own kinematics).
    #[test]
    fn the_handle_link_moves_by_the_simulated_net_motion() {
        let c = Config::default();
        for kind in [MechanismKind::Slider, MechanismKind::Door] {
            for seed in 0..20 {
                let m = Mechanism::from_seed(kind, 1_000_000 + seed, &c);
                let robot = Robot::busybox(&m, &c);
                let (rest, _) = robot.link_pose("handle", 0.0).unwrap();
                let want = geometry::handle_base_at_rest(&c, &m);
                assert!((rest - want).length() < 1e-12, "{kind} {seed}: handle at rest {rest} vs {want}");
                let result = crate::sim::execute(&m, &Action::ground_truth(&m, &c), &c).unwrap();
                let (moved, _) = robot.link_pose("handle", result.final_joint_position).unwrap();
                let motion = (moved - rest).length();
                assert!((motion - result.net_motion).abs() < 2e-3, "{kind} {seed}: {motion} vs net motion {}", result.net_motion);
                let movable: Vec<&Joint> = robot.joints.iter().filter(|j| j.kind != JointKind::Fixed).collect();
                assert_eq!(movable.len(), 1);
                let limits = match &m.params {
                    MechanismParams::Slider(s) => [-s.range / 2.0, s.range / 2.0],
                    MechanismParams::Door(d) => d.limits(&c),
                };
                assert_eq!(movable[0].limits, limits);
            }
        }
    }

    /// The shapes sit where the renderer draws them: the slider's handle cylinder centre and
    /// the door plate's centre, in the world.
    #[test]
    fn shapes_sit_where_the_scene_has_them() {
        let c = Config::default();
        let shape_centre = |robot: &Robot, link: &str| {
            let (t, r) = robot.link_pose(link, 0.0).unwrap();
            let shape = &robot.links.iter().find(|l| l.name == link).unwrap().shapes[0];
            t + r * shape.origin.xyz
        };
        let slider = Mechanism::from_seed(MechanismKind::Slider, 3, &c);
        let MechanismParams::Slider(s) = slider.params else { unreachable!("a slider seed") };
        let robot = Robot::busybox(&slider, &c);
        assert!((shape_centre(&robot, "handle") - geometry::slider_handle_centre(&c, &s)).length() < 1e-12);
        assert!((shape_centre(&robot, "track") - geometry::slider_track(&c, &s).centre).length() < 1e-12);
        let door = Mechanism::from_seed(MechanismKind::Door, 3, &c);
        let MechanismParams::Door(d) = door.params else { unreachable!("a door seed") };
        let robot = Robot::busybox(&door, &c);
        let plate = geometry::door_hinge(&c, &d) + geometry::door_plate_offset(&c, &d);
        assert!((shape_centre(&robot, "door") - plate).length() < 1e-12);
        let handle = geometry::door_hinge(&c, &d) + geometry::door_handle_offset(&c, &d);
        assert!((shape_centre(&robot, "handle") - handle).length() < 1e-12);
        let xml = robot.to_xml();
        assert!(xml.contains("<link name=\"handle\">") && xml.contains("type=\"revolute\"") && xml.ends_with("</robot>\n"));
    }
}
