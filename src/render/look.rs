//! What a realistic image of one mechanism looks like — camera pose, key light, ambient fill,
//! every surface's colour and finish, background and distractors — as plain data drawn from the
//! mechanism's seed. The bevy side (`realistic`) only spawns it, so the explorer's 3D view and
//! the context renderer agree, and the same seed always gives the same look.

use super::scene::{Role, Shape};
use crate::config::{Config, Randomise};
use crate::mechanism::{BoardBox, Mechanism, MechanismKind, geometry, rng_for};
use bevy::math::{DQuat, DVec3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// RNG stream of the look (beside `mechanism::streams`; far from them so none ever collides).
const LOOK_STREAM: u64 = 0x4c4f_4f4b;

/// How a surface scatters light; each has its own procedural texture (`texture`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Finish {
    /// Matte paint with faint mottling.
    Paint,
    /// Wood grain along the surface's u axis.
    Wood,
    /// Brushed metal: streaks along u, low roughness, metallic.
    Metal,
    /// Smooth plastic with fine speckle.
    Plastic,
}

impl Finish {
    /// (perceptual roughness, metallic) of bevy's standard material.
    pub fn pbr(self) -> (f32, f32) {
        match self {
            Finish::Paint => (0.8, 0.0),
            Finish::Wood => (0.7, 0.0),
            Finish::Metal => (0.35, 0.85),
            Finish::Plastic => (0.45, 0.0),
        }
    }
}

/// One surface: base colour (sRGB in [0, 1]), finish and the seed of its texture.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Surface {
    pub colour: [f64; 3],
    pub finish: Finish,
    pub texture_seed: u64,
}

/// A static object on the board that is not part of the mechanism (it never moves).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Distractor {
    pub shape: Shape,
    pub translation: DVec3,
    pub rotation: DQuat,
    pub surface: Surface,
}

impl Distractor {
    /// As a primitive of the busybox's scene (static, in the world).
    pub fn primitive(&self) -> super::scene::Primitive {
        super::scene::Primitive {
            shape: self.shape,
            role: Role::Board,
            moving: false,
            translation: self.translation,
            rotation: self.rotation,
        }
    }
}

/// The key light: the direction towards it (unit, world), illuminance and colour (linear-ish RGB).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeyLight {
    pub toward: DVec3,
    pub lux: f64,
    pub colour: [f64; 3],
}

/// Everything a realistic render of one mechanism needs beyond its geometry.
#[derive(Debug, Clone, PartialEq)]
pub struct Look {
    pub eye: DVec3,
    /// The camera's orientation (it looks along its −z, bevy's convention).
    pub rotation: DQuat,
    pub light: KeyLight,
    pub ambient: f64,
    pub background: [f64; 3],
    pub floor: Surface,
    surfaces: [(Role, Surface); 6],
    pub distractors: Vec<Distractor>,
}

impl Look {
    /// The look of `m` under `config.render`: randomised if `randomise` is set, else fixed.
    pub fn of(m: &Mechanism, config: &Config) -> Look {
        match &config.render.randomise {
            None => Look::fixed(m, config),
            Some(r) => Look::randomised(m, config, r),
        }
    }

    /// Where world point `p` lands in the full image (u right, v down, pixels), through this
    /// look's camera: the reference's pinhole (`camera.project`) posed at `eye`, `rotation`.
    pub fn project(&self, config: &Config, p: DVec3) -> (f64, f64) {
        let cam = &config.camera;
        let q = self.rotation.inverse() * (p - self.eye);
        let f = (cam.height as f64 / 2.0) / (cam.vertical_fov_deg.to_radians() / 2.0).tan();
        (cam.width as f64 / 2.0 + f * q.x / -q.z, cam.height as f64 / 2.0 - f * q.y / -q.z)
    }

    /// The surface of a role.
    pub fn surface(&self, role: Role) -> Surface {
        self.surfaces.iter().find(|(r, _)| *r == role).map(|(_, s)| *s).unwrap_or(self.surfaces[0].1)
    }

    /// The reference's colours and camera, lit from the upper left, no distractors.
    fn fixed(m: &Mechanism, config: &Config) -> Look {
        let seed = m.seed;
        let surface = |role: Role, finish, k: u64| Surface { colour: role.colour(config), finish, texture_seed: seed ^ k };
        let surfaces = [
            (Role::Board, surface(Role::Board, Finish::Wood, 1)),
            (Role::Base, surface(Role::Base, Finish::Wood, 2)),
            (Role::Track, surface(Role::Track, Finish::Metal, 3)),
            (Role::SliderHandle, surface(Role::SliderHandle, Finish::Plastic, 4)),
            (Role::DoorPlate, surface(Role::DoorPlate, Finish::Paint, 5)),
            (Role::DoorHandle, surface(Role::DoorHandle, Finish::Metal, 6)),
        ];
        let (eye, rotation) = reference_pose(config);
        Look {
            eye,
            rotation,
            light: KeyLight { toward: light_direction(25.0, 40.0), lux: 4500.0, colour: kelvin_rgb(5500.0) },
            ambient: 350.0,
            background: super::SKY.map(|c| c as f64 / 255.0),
            floor: Surface { colour: [0.38, 0.43, 0.52], finish: Finish::Paint, texture_seed: seed ^ 7 },
            surfaces,
            distractors: vec![],
        }
    }

    /// Every range of `r` drawn in a fixed order from the mechanism's own look stream.
    fn randomised(m: &Mechanism, config: &Config, r: &Randomise) -> Look {
        let fixed = Look::fixed(m, config);
        let mut rng = rng_for(m.seed ^ r.seed.rotate_left(32), LOOK_STREAM + m.kind() as u64);
        let range = |rng: &mut ChaCha8Rng, b: [f64; 2]| if b[0] < b[1] { rng.random_range(b[0]..b[1]) } else { b[0] };
        let (az, el) = (range(&mut rng, r.light_azimuth_deg), range(&mut rng, r.light_elevation_deg));
        let light = KeyLight {
            toward: light_direction(az, el),
            lux: range(&mut rng, r.light_lux),
            colour: kelvin_rgb(range(&mut rng, r.colour_temperature_k)),
        };
        let ambient = range(&mut rng, r.ambient);
        let (eye, rotation) = jittered_pose(config, r, &mut rng);
        let mut look = Look { eye, rotation, light, ambient, ..fixed };
        if r.colours {
            for k in 0..look.surfaces.len() {
                look.surfaces[k].1 = visible_surface(&mut rng, look.surfaces[k].0, &look.surfaces[..k], r.min_delta_e);
            }
        }
        if r.background {
            look.background = hsv(rng.random_range(0.0..1.0), rng.random_range(0.0..0.5), rng.random_range(0.3..0.95));
            look.floor = Surface {
                colour: hsv(rng.random_range(0.0..1.0), rng.random_range(0.0..0.6), rng.random_range(0.15..0.7)),
                finish: [Finish::Paint, Finish::Wood][rng.random_range(0..2)],
                texture_seed: rng.random(),
            };
        }
        let count = rng.random_range(r.distractors[0]..=r.distractors[1]);
        look.distractors = distractors(m, config, count, &mut rng);
        look
    }
}

/// The crop pixel index (col, row) of each of `geometry::supervised_points` in `m`'s context
/// image under `config.render` (the look's own camera in the realistic style), on the pixel
/// convention of the symmetry augmentation: pixel (c, r) samples (c + ½ + offset_x, r + ½ + offset_y).
pub fn supervised_pixels(m: &Mechanism, config: &Config) -> [[f64; 2]; 3] {
    let cam = &config.camera;
    let look = (config.render.style == crate::config::RenderStyle::Realistic).then(|| Look::of(m, config));
    geometry::supervised_points(config, m).map(|p| {
        cam.crop_index(match &look {
            Some(look) => look.project(config, p),
            None => cam.project(p.to_array()),
        })
    })
}

/// The reference camera: at `camera.eye`, looking at `camera.target`, +z up.
pub fn reference_pose(config: &Config) -> (DVec3, DQuat) {
    let eye = DVec3::from_array(config.camera.eye);
    let target = DVec3::from_array(config.camera.target);
    (eye, look_rotation(target - eye, DVec3::Z))
}

/// The rotation whose −z is `forward` and whose y is as close to `up` as it can be.
fn look_rotation(forward: DVec3, up: DVec3) -> DQuat {
    let back = -forward.normalize();
    let right = up.cross(back).normalize();
    let up = back.cross(right);
    DQuat::from_mat3(&bevy::math::DMat3::from_cols(right, up, back))
}

fn jittered_pose(config: &Config, r: &Randomise, rng: &mut ChaCha8Rng) -> (DVec3, DQuat) {
    let (eye, rotation) = reference_pose(config);
    let mut sym = |a: f64| if a > 0.0 { rng.random_range(-a..a) } else { 0.0 };
    let shift = DVec3::new(sym(r.camera_shift_m), sym(r.camera_shift_m), sym(r.camera_shift_m));
    let t = r.camera_turn_deg.to_radians();
    let turn = DQuat::from_euler(bevy::math::EulerRot::YXZ, sym(t), sym(t), sym(t));
    (eye + shift, rotation * turn)
}

/// Unit vector towards a light at azimuth `az` (0: the camera's side, +y; positive towards +x)
/// and elevation `el` above the horizontal, degrees.
pub fn light_direction(az: f64, el: f64) -> DVec3 {
    let (az, el) = (az.to_radians(), el.to_radians());
    DVec3::new(az.sin() * el.cos(), az.cos() * el.cos(), el.sin())
}

/// A blackbody's colour at `kelvin`, normalised so its largest channel is 1 (Tanner Helland's
/// fit, good to a few per cent from 1,000 to 40,000 K).
pub fn kelvin_rgb(kelvin: f64) -> [f64; 3] {
    let t = kelvin / 100.0;
    let r = if t <= 66.0 { 255.0 } else { 329.698_727_446 * (t - 60.0).powf(-0.133_204_759_2) };
    let g = if t <= 66.0 { 99.470_802_586_1 * t.ln() - 161.119_568_166_1 } else { 288.122_169_528_3 * (t - 60.0).powf(-0.075_514_849_2) };
    let b = if t >= 66.0 {
        255.0
    } else if t <= 19.0 {
        0.0
    } else {
        138.517_731_223_1 * (t - 10.0).ln() - 305.044_792_730_7
    };
    let c = [r, g, b].map(|v: f64| v.clamp(0.0, 255.0));
    let max = c.iter().cloned().fold(1.0, f64::max);
    c.map(|v| v / max)
}

/// HSV (each in [0, 1]) to RGB.
pub fn hsv(h: f64, s: f64, v: f64) -> [f64; 3] {
    let h6 = (h.rem_euclid(1.0)) * 6.0;
    let f = h6 - h6.floor();
    let (p, q, t) = (v * (1.0 - s), v * (1.0 - s * f), v * (1.0 - s * (1.0 - f)));
    match h6 as u32 {
        0 => [v, t, p],
        1 => [q, v, p],
        2 => [p, v, t],
        3 => [p, q, v],
        4 => [t, p, v],
        _ => [v, p, q],
    }
}

/// The colour pairs a person needs to tell apart to see the mechanism and its handle: the
/// slider's track (its axis) and handle against the board, the handle against the track; the
/// door's plate against the board, its handle against the plate and the board. Every look
/// keeps every pair (whatever its kind), so the floor gives the kind away no more than the
/// colours do. Each role's partners come before it in the look's order of roles.
pub const VISIBLE_PAIRS: [(Role, Role); 6] = [
    (Role::Track, Role::Board),
    (Role::SliderHandle, Role::Track),
    (Role::SliderHandle, Role::Board),
    (Role::DoorPlate, Role::Board),
    (Role::DoorHandle, Role::DoorPlate),
    (Role::DoorHandle, Role::Board),
];

/// Draws past this many tries keep the best so far (never reached at the floors validation allows:
/// the floor test draws 1,000 looks).
const MAX_DRAWS: usize = 256;

impl Look {
    /// The least ΔE*ab over the pairs that show `kind`'s mechanism (its track or plate against
    /// the board, its handle against what is behind it): how visible this look leaves it.
    pub fn contrast(&self, kind: MechanismKind) -> f64 {
        self.least_pair(kind).map_or(f64::INFINITY, |(_, _, e)| e)
    }

    /// The pair of `kind`'s mechanism with the least ΔE*ab, and that ΔE (what `render` reports).
    pub fn least_pair(&self, kind: MechanismKind) -> Option<(Role, Role, f64)> {
        self.pair_contrasts().filter(|(a, _, _)| a.belongs_to(kind)).min_by(|x, y| x.2.total_cmp(&y.2))
    }

    /// Every pair of [`VISIBLE_PAIRS`] with its ΔE*ab.
    pub fn pair_contrasts(&self) -> impl Iterator<Item = (Role, Role, f64)> + '_ {
        VISIBLE_PAIRS.iter().map(|&(a, b)| (a, b, delta_e(self.surface(a).colour, self.surface(b).colour)))
    }
}

/// `role`'s surface, drawn again until its colour is `min_delta_e` from each partner already
/// drawn (`drawn`); at 0 the first draw, as before the floor existed.
fn visible_surface(rng: &mut ChaCha8Rng, role: Role, drawn: &[(Role, Surface)], min_delta_e: f64) -> Surface {
    let partners: Vec<[f64; 3]> = VISIBLE_PAIRS
        .iter()
        .filter(|(a, _)| *a == role)
        .filter_map(|(_, b)| drawn.iter().find(|(r, _)| r == b).map(|(_, s)| s.colour))
        .collect();
    let least = |s: &Surface| partners.iter().map(|&p| delta_e(s.colour, p)).fold(f64::INFINITY, f64::min);
    let mut best = random_surface(rng, role);
    let mut best_contrast = least(&best);
    for _ in 1..MAX_DRAWS {
        if best_contrast >= min_delta_e {
            break;
        }
        let next = random_surface(rng, role);
        let contrast = least(&next);
        if contrast > best_contrast {
            (best, best_contrast) = (next, contrast);
        }
    }
    best
}

/// CIE76 colour difference ΔE*ab of two sRGB colours in [0, 1] (CIELAB, D65 white): about 2.3
/// is just noticeable, 25 a plainly different colour; black to white is 100.
pub fn delta_e(a: [f64; 3], b: [f64; 3]) -> f64 {
    let (p, q) = (lab(a), lab(b));
    ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
}

/// sRGB (gamma-encoded, [0, 1]) to CIELAB under D65 (the white point as the matrix's row sums,
/// so sRGB white is exactly neutral).
pub fn lab(c: [f64; 3]) -> [f64; 3] {
    let lin = c.map(|v| if v <= 0.04045 { v / 12.92 } else { ((v + 0.055) / 1.055).powf(2.4) });
    let xyz = [
        (0.4124 * lin[0] + 0.3576 * lin[1] + 0.1805 * lin[2]) / 0.9505,
        0.2126 * lin[0] + 0.7152 * lin[1] + 0.0722 * lin[2],
        (0.0193 * lin[0] + 0.1192 * lin[1] + 0.9505 * lin[2]) / 1.089,
    ];
    let f = xyz.map(|t| if t > 216.0 / 24389.0 { t.cbrt() } else { (24389.0 / 27.0 * t + 16.0) / 116.0 });
    [116.0 * f[1] - 16.0, 500.0 * (f[0] - f[1]), 200.0 * (f[1] - f[2])]
}

/// A surface drawn with no regard to the mechanism's kind: the board and base are wood or
/// paint, every part of the mechanism paint, plastic or metal, any hue.
fn random_surface(rng: &mut ChaCha8Rng, role: Role) -> Surface {
    let finish = match role {
        Role::Board | Role::Base => [Finish::Wood, Finish::Paint][rng.random_range(0..2)],
        _ => [Finish::Paint, Finish::Plastic, Finish::Metal][rng.random_range(0..3)],
    };
    let colour = match finish {
        // Natural wood: hues from yellow to red-brown.
        Finish::Wood => hsv(rng.random_range(0.03..0.12), rng.random_range(0.3..0.7), rng.random_range(0.35..0.9)),
        Finish::Metal => hsv(rng.random_range(0.0..1.0), rng.random_range(0.0..0.25), rng.random_range(0.45..0.9)),
        _ => hsv(rng.random_range(0.0..1.0), rng.random_range(0.0..1.0), rng.random_range(0.15..0.95)),
    };
    Surface { colour, finish, texture_seed: rng.random() }
}

/// `count` boxes or cylinders on the board's face, clear of the mechanism by 2 cm and of each
/// other (rejection sampling; fewer if the board is too full).
fn distractors(m: &Mechanism, config: &Config, count: u32, rng: &mut ChaCha8Rng) -> Vec<Distractor> {
    let (w, h) = (config.busybox.width / 2.0, config.busybox.height / 2.0);
    let margin = 0.02;
    let grow = |b: BoardBox, d: f64| BoardBox { x: [b.x[0] - d, b.x[1] + d], z: [b.z[0] - d, b.z[1] + d] };
    let mut taken = vec![grow(m.bounding_box(config), margin)];
    let mut out = vec![];
    for _ in 0..count {
        for _attempt in 0..20 {
            let cylinder = rng.random_bool(0.5);
            let (hx, hz, depth) = if cylinder {
                let r = rng.random_range(0.010..0.025);
                (r, r, rng.random_range(0.015..0.05))
            } else {
                (rng.random_range(0.01..0.03), rng.random_range(0.01..0.03), rng.random_range(0.01..0.04))
            };
            let (x, z) = (rng.random_range(-w + hx..w - hx), rng.random_range(-h + hz..h - hz));
            let mine = BoardBox { x: [x - hx, x + hx], z: [z - hz, z + hz] };
            let surface = random_surface(rng, Role::DoorHandle);
            if taken.iter().any(|t| t.overlaps(&mine)) {
                continue;
            }
            taken.push(grow(mine, margin / 2.0));
            let face = geometry::board_face_y(config) - config.busybox.board_centre[1];
            let translation = geometry::world_from_board(config, x, face + depth / 2.0, z);
            let (shape, rotation) = if cylinder {
                (Shape::Cylinder { radius: hx, length: depth }, DQuat::IDENTITY)
            } else {
                (Shape::Box { size: DVec3::new(2.0 * hx, depth, 2.0 * hz) }, DQuat::from_rotation_y(rng.random_range(-0.6..0.6)))
            };
            out.push(Distractor { shape, translation, rotation, surface });
            break;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{RenderConfig, RenderStyle};
    use crate::mechanism::MechanismKind;

    fn randomised() -> Config {
        let render = RenderConfig { style: RenderStyle::Realistic, randomise: Some(Randomise::default()), ..RenderConfig::default() };
        Config { render, ..Config::default() }
    }

    /// The reference look projects as `camera.project` does; a jittered look as bevy's own
    /// camera (its transform and perspective matrix, as the realistic renderer poses it) does.
    #[test]
    fn a_look_projects_as_the_camera_that_renders_it() {
        use bevy::camera::{CameraProjection, PerspectiveProjection};
        let (flat, jittered) = (Config::default(), randomised());
        for seed in 0..20 {
            for kind in [MechanismKind::Slider, MechanismKind::Door] {
                let m = Mechanism::from_seed(kind, seed, &flat);
                for p in geometry::supervised_points(&flat, &m) {
                    let (u, v) = Look::of(&m, &flat).project(&flat, p);
                    let (u0, v0) = flat.camera.project(p.to_array());
                    assert!((u - u0).abs() < 1e-9 && (v - v0).abs() < 1e-9, "{kind:?} {seed}: ({u}, {v}) vs ({u0}, {v0})");
                }
                let m = Mechanism::from_seed(kind, seed, &jittered);
                let look = Look::of(&m, &jittered);
                let cam = &jittered.camera;
                let projection = PerspectiveProjection {
                    fov: (cam.vertical_fov_deg as f32).to_radians(),
                    aspect_ratio: cam.width as f32 / cam.height as f32,
                    near: 0.01,
                    far: 100.0,
                    ..Default::default()
                };
                let view = bevy::math::Mat4::from_rotation_translation(look.rotation.as_quat(), look.eye.as_vec3()).inverse();
                for p in geometry::supervised_points(&jittered, &m) {
                    let ndc = (projection.get_clip_from_view() * view).project_point3(p.as_vec3());
                    let (ub, vb) = ((ndc.x as f64 + 1.0) / 2.0 * cam.width as f64, (1.0 - ndc.y as f64) / 2.0 * cam.height as f64);
                    let (u, v) = look.project(&jittered, p);
                    assert!((u - ub).abs() < 0.02 && (v - vb).abs() < 0.02, "{kind:?} {seed}: ({u}, {v}) vs bevy's ({ub}, {vb})");
                }
            }
        }
    }

    #[test]
    fn a_look_is_a_function_of_the_seed_and_colours_do_not_give_the_kind_away() {
        let c = randomised();
        let m = Mechanism::from_seed(MechanismKind::Slider, 17, &c);
        assert_eq!(Look::of(&m, &c), Look::of(&m, &c), "same seed, same look");
        assert_ne!(Look::of(&m, &c), Look::of(&Mechanism::from_seed(MechanismKind::Slider, 18, &c), &c));
        // Handle colours are drawn from one distribution whatever the kind: their mean hue and
        // value agree between sliders and doors to within sampling error.
        let mean = |kind, role| {
            let v: Vec<[f64; 3]> = (0..400).map(|s| Look::of(&Mechanism::from_seed(kind, s, &c), &c).surface(role).colour).collect();
            [0, 1, 2].map(|k| v.iter().map(|x| x[k]).sum::<f64>() / v.len() as f64)
        };
        let (s, d) = (mean(MechanismKind::Slider, Role::SliderHandle), mean(MechanismKind::Door, Role::DoorHandle));
        for k in 0..3 {
            assert!((s[k] - d[k]).abs() < 0.06, "channel {k}: slider handles {s:?}, door handles {d:?}");
        }
    }

    /// A digest of the looks of 40 mechanisms, for checking that a change draws the same ones.
    fn digest_of_looks(c: &Config) -> u64 {
        let text: String = (0..20u64)
            .flat_map(|s| {
                [MechanismKind::Slider, MechanismKind::Door].map(|k| format!("{:?}", Look::of(&Mechanism::from_seed(k, s, c), c)))
            })
            .collect();
        text.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ b as u64).wrapping_mul(0x0100_0000_01b3))
    }

    /// At `min_delta_e = 0` every look is the one drawn before the floor existed (the digest
    /// of 40 looks at commit 46ea0fd), so the priors trained then keep their images.
    #[test]
    fn without_the_floor_the_looks_are_those_of_before() {
        let mut c = randomised();
        c.render.randomise = Some(Randomise::without_contrast_floor());
        assert_eq!(digest_of_looks(&c), 18_147_508_233_160_402_012);
        assert_ne!(digest_of_looks(&randomised()), 18_147_508_233_160_402_012, "the floor redraws some colours");
    }

    /// Visible by construction: 0 of 1,000 randomised looks (500 per kind) has a pair of
    /// `VISIBLE_PAIRS` below the floor; without it a third (332) have their own kind's pairs below it.
    #[test]
    fn every_randomised_look_keeps_its_mechanism_visible() {
        let c = randomised();
        let floor = c.render.randomise.as_ref().unwrap().min_delta_e;
        let mut without = randomised();
        without.render.randomise = Some(Randomise::without_contrast_floor());
        let (mut below, mut below_before) = (0, 0);
        for seed in 1_000_000..1_000_500 {
            for kind in [MechanismKind::Slider, MechanismKind::Door] {
                let m = Mechanism::from_seed(kind, seed, &c);
                below += Look::of(&m, &c).pair_contrasts().any(|(_, _, e)| e < floor) as usize;
                below_before += (Look::of(&m, &without).contrast(kind) < floor) as usize;
            }
        }
        assert_eq!(below, 0, "looks with an invisible pair");
        assert!(below_before > 250, "the floor matters: {below_before} of 1,000 below it without it");
    }

    #[test]
    fn delta_e_matches_cielab() {
        let white = lab([1.0; 3]);
        assert!((white[0] - 100.0).abs() < 1e-9 && white[1].abs() < 1e-9 && white[2].abs() < 1e-9, "{white:?}");
        assert!((delta_e([0.0; 3], [1.0; 3]) - 100.0).abs() < 1e-3);
        // sRGB red in CIELAB (D65): (53.24, 80.09, 67.20).
        let red = lab([1.0, 0.0, 0.0]);
        assert!((red[0] - 53.24).abs() < 0.05 && (red[1] - 80.09).abs() < 0.1 && (red[2] - 67.20).abs() < 0.1, "{red:?}");
    }

    #[test]
    fn distractors_stay_on_the_board_and_clear_of_the_mechanism() {
        let mut c = randomised();
        if let Some(r) = c.render.randomise.as_mut() {
            r.distractors = [2, 2];
        }
        let (w, h) = (c.busybox.width / 2.0, c.busybox.height / 2.0);
        let mut placed = 0;
        for seed in 0..100 {
            for kind in [MechanismKind::Slider, MechanismKind::Door] {
                let m = Mechanism::from_seed(kind, seed, &c);
                let own = m.bounding_box(&c);
                for d in Look::of(&m, &c).distractors {
                    placed += 1;
                    let (x, z) = (d.translation.x - c.busybox.board_centre[0], d.translation.z - c.busybox.board_centre[2]);
                    assert!(x.abs() < w && z.abs() < h, "seed {seed}: off the board at ({x}, {z})");
                    let point = BoardBox { x: [x - 1e-3, x + 1e-3], z: [z - 1e-3, z + 1e-3] };
                    assert!(!own.overlaps(&point), "seed {seed}: a distractor on the {kind:?}");
                    assert!(d.translation.y > geometry::board_face_y(&c), "in front of the face");
                }
            }
        }
        assert!(placed > 300, "the board usually has room for two ({placed} of 400 placed)");
    }

    #[test]
    fn light_and_colour_helpers_match_their_definitions() {
        assert!((light_direction(0.0, 0.0) - DVec3::Y).length() < 1e-12, "azimuth 0: from the camera's side");
        assert!((light_direction(90.0, 0.0) - DVec3::X).length() < 1e-12);
        assert!((light_direction(0.0, 90.0) - DVec3::Z).length() < 1e-12);
        let warm = kelvin_rgb(2700.0);
        let cold = kelvin_rgb(9000.0);
        assert!(warm[0] == 1.0 && warm[2] < 0.6, "tungsten is red-orange: {warm:?}");
        assert!(cold[2] == 1.0 && cold[0] < 0.9, "shade is blue: {cold:?}");
        assert_eq!(hsv(0.0, 1.0, 1.0), [1.0, 0.0, 0.0]);
        assert_eq!(hsv(1.0 / 3.0, 1.0, 0.5), [0.0, 0.5, 0.0]);
        let c = Config::default();
        let (eye, rot) = reference_pose(&c);
        let forward = rot * DVec3::NEG_Z;
        assert!((eye - DVec3::from_array(c.camera.eye)).length() < 1e-12 && (forward - DVec3::NEG_Y).length() < 1e-9);
    }
}
