//! Polar heatmaps of the action space (spec §10.6): NN prior, GP mean, GP σ and UCB.
//!
//! The grid values live in small float textures (angle × radius); `shaders/heatmap.wgsl` maps
//! them to polar coordinates and colours them. All four maps are quads in a 2 × 2 layout seen
//! by one orthographic camera (one view: views are what cost on a software renderer), rendered
//! into an image that the panel shows with egui markers on top. Grid values are computed on
//! the async compute pool, never on the frame.

use crate::action::{Action, Motion, PolicyType};
use crate::config::ActionBounds;
use crate::gp::{Acquisition, Gp, GridValues, PriorMean, passed_over};
use bevy::asset::{RenderAssetUsages, uuid_handle};
use bevy::camera::visibility::RenderLayers;
use bevy::camera::{RenderTarget, ScalingMode};
use bevy::core_pipeline::tonemapping::Tonemapping;
use bevy::prelude::*;
use bevy::render::render_resource::{AsBindGroup, Extent3d, TextureDimension, TextureFormat};
use bevy::shader::ShaderRef;
use std::f64::consts::PI;
use std::sync::Arc;

pub const HEATMAP_SHADER: Handle<Shader> = uuid_handle!("7b0b1c52-0f4e-4e3c-9a55-3f7e8d2a6c11");

/// Angles × radii of the grid (§10.6: 40 × 20).
pub const ANGLES: usize = 40;
pub const RADII: usize = 20;
/// The acquisition map's value where the agent's exploration passes over a redundant try
/// (`search.redundant_correlation`): the shader draws it grey. Far below any real value, so a
/// bilinear mix with it stays below `PASSED_OVER / 2` (the shader's test).
pub const PASSED_OVER: f32 = -1e30;
/// Pixel size of one heatmap in the shared image.
pub const TILE: u32 = 256;
const LAYER: usize = 20;

#[derive(Asset, TypePath, AsBindGroup, Debug, Clone)]
pub struct HeatmapMaterial {
    #[texture(0, sample_type = "float", filterable = false)]
    pub data: Handle<Image>,
    /// (vmin, vmax, mapping, colour map).
    #[uniform(1)]
    pub params: Vec4,
}

impl Material for HeatmapMaterial {
    fn fragment_shader() -> ShaderRef {
        ShaderRef::Handle(HEATMAP_SHADER)
    }
}

/// Which quantity a tile shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Map {
    Prior,
    Mean,
    Std,
    Ucb,
}

impl Map {
    pub const ALL: [Map; 4] = [Map::Prior, Map::Mean, Map::Std, Map::Ucb];
    pub fn title(self) -> &'static str {
        match self {
            Map::Prior => "NN prior",
            Map::Mean => "GP mean",
            Map::Std => "GP σ",
            Map::Ucb => "UCB",
        }
    }

    /// The title for an agent: πBO's fourth map is its own acquisition, ln EI + β·π/n.
    pub fn title_for(self, guided: bool) -> &'static str {
        match (self, guided) {
            (Map::Ucb, true) => "πBO: ln EI + β·NN/(nT)",
            _ => self.title(),
        }
    }
}

/// For doors: which parameter the radius shows (the third is fixed by the slice).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DoorRadial {
    Radius,
    Q,
}

/// The slice of the action space the heatmaps show.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Slice {
    pub policy: PolicyType,
    pub radial: DoorRadial,
    /// Door: the value of the parameter not on the axes.
    pub fixed: f64,
}

impl Slice {
    /// Grid points in texture order (row-major: row = radial index, column = angle index).
    pub fn points(&self, b: &ActionBounds) -> Vec<f64> {
        let mut xs = Vec::with_capacity(ANGLES * RADII * 3);
        for j in 0..RADII {
            for i in 0..ANGLES {
                let fi = i as f64 / (ANGLES - 1) as f64;
                let fj = j as f64 / (RADII - 1) as f64;
                match self.policy {
                    PolicyType::Prismatic => {
                        xs.push(b.prismatic_pitch[0] + fi * (b.prismatic_pitch[1] - b.prismatic_pitch[0]));
                        xs.push(b.prismatic_q[0] + fj * (b.prismatic_q[1] - b.prismatic_q[0]));
                    }
                    PolicyType::Revolute => {
                        // Angles cover [0, 2π) without repeating the seam.
                        xs.push(b.revolute_pitch[0] + i as f64 / ANGLES as f64 * (b.revolute_pitch[1] - b.revolute_pitch[0]));
                        let radial = |r: [f64; 2]| r[0] + fj * (r[1] - r[0]);
                        match self.radial {
                            DoorRadial::Radius => {
                                xs.push(radial(b.revolute_radius));
                                xs.push(self.fixed);
                            }
                            DoorRadial::Q => {
                                xs.push(self.fixed);
                                // Radius 0 at q = 0 (closed), the rim at q = −π/2 (open).
                                xs.push(b.revolute_q[1] + fj * (b.revolute_q[0] - b.revolute_q[1]));
                            }
                        }
                    }
                }
            }
        }
        xs
    }

    /// Where an action lands in a tile: (u, v) in [0, 1]², v down, matching the shader.
    pub fn uv(&self, a: &Action, b: &ActionBounds) -> Option<(f64, f64)> {
        if a.policy != self.policy {
            return None;
        }
        let (theta, r) = match a.motion() {
            Motion::Slide { pitch, q } => {
                let r = q.abs() / b.prismatic_q[1].max(1e-9);
                // The motion direction on screen: e = (cos p, 0, −sin p) seen from +y with
                // world +x on screen-left points at θ = p + π (q > 0), or at p (q < 0).
                let theta = if q >= 0.0 { pitch + PI } else { pitch + 2.0 * PI };
                (theta, r)
            }
            Motion::Turn { pitch, radius, q } => {
                let r = match self.radial {
                    DoorRadial::Radius => (radius - b.revolute_radius[0]) / (b.revolute_radius[1] - b.revolute_radius[0]),
                    DoorRadial::Q => (q - b.revolute_q[1]) / (b.revolute_q[0] - b.revolute_q[1]),
                };
                (pitch, r)
            }
        };
        let (x, y) = (r * theta.cos(), r * theta.sin());
        Some((0.5 + 0.5 * x, 0.5 - 0.5 * y))
    }
}

impl Slice {
    /// The slice the explorer opens with: sliders whole, doors through the full opening angle.
    pub fn default_for(domain: crate::mechanism::MechanismKind, config: &crate::config::Config) -> Slice {
        match domain {
            crate::mechanism::MechanismKind::Slider => Slice { policy: PolicyType::Prismatic, radial: DoorRadial::Radius, fixed: 0.0 },
            crate::mechanism::MechanismKind::Door => {
                Slice { policy: PolicyType::Revolute, radial: DoorRadial::Radius, fixed: config.actions.revolute_q[0] }
            }
        }
    }

    /// The action under (u, v) of a tile (the inverse of [`Slice::uv`]); None outside the disc.
    pub fn action_at(&self, u: f64, v: f64, b: &ActionBounds) -> Option<Action> {
        let (x, y) = (2.0 * u - 1.0, 1.0 - 2.0 * v);
        let r = x.hypot(y);
        if r > 1.0 {
            return None;
        }
        let theta = y.atan2(x).rem_euclid(2.0 * PI);
        let params = match self.policy {
            PolicyType::Prismatic => {
                let q = r * b.prismatic_q[1];
                // θ = pitch + π for q ≥ 0, pitch + 2π for q < 0 (see `uv`).
                if theta < PI { vec![theta - PI, q] } else { vec![theta - 2.0 * PI, -q] }
            }
            PolicyType::Revolute => match self.radial {
                DoorRadial::Radius => vec![theta, b.revolute_radius[0] + r * (b.revolute_radius[1] - b.revolute_radius[0]), self.fixed],
                DoorRadial::Q => vec![theta, self.fixed, b.revolute_q[1] + r * (b.revolute_q[0] - b.revolute_q[1])],
            },
        };
        Some(Action::clamped(self.policy, params, b))
    }
}

/// Pixels across the small egui-drawn maps (prior B, the true reward).
pub const DISC_PX: usize = 120;

/// A polar map drawn on the CPU for egui: `value` of the action under each pixel of the disc,
/// viridis on 0 … `top`, with the tiles' mapping ([`Slice::action_at`]).
pub fn polar_disc(slice: &Slice, bounds: &ActionBounds, top: f64, value: impl Fn(&Action) -> f64) -> bevy_egui::egui::ColorImage {
    use bevy_egui::egui;
    let n = DISC_PX;
    let mut pixels = vec![egui::Color32::from_rgb(3, 3, 4); n * n];
    for (i, px) in pixels.iter_mut().enumerate() {
        let (u, v) = (((i % n) as f64 + 0.5) / n as f64, ((i / n) as f64 + 0.5) / n as f64);
        if let Some(a) = slice.action_at(u, v, bounds) {
            let c = viridis((value(&a) / top.max(1e-9)) as f32);
            *px = egui::Color32::from_rgb(c[0], c[1], c[2]);
        }
    }
    egui::ColorImage { size: [n, n], pixels, source_size: egui::vec2(n as f32, n as f32) }
}

/// Values of the four maps on a slice, and the colour range of each.
#[derive(Debug, Clone, Default)]
pub struct HeatmapValues {
    pub maps: [Vec<f32>; 4],
    pub ranges: [(f32, f32); 4],
    /// Whether some values lie below / above each range (clipped to its ends when drawn; the
    /// prior often exceeds r*), for the colour bars' ≤ / ≥ marks.
    pub clipped: [(bool, bool); 4],
}

/// Computes the grids (call off the render thread): the network, the agent's posterior mean
/// (its own prior mean + residual), σ and the acquisition it maximises.
pub fn compute(job: &HeatmapJob) -> HeatmapValues {
    let HeatmapJob { gp, network, prior, slice, bounds, acq, r_star, redundant_correlation } = job;
    let xs = slice.points(bounds);
    // πBO's guide is the network (read only when `acq.guided`).
    let g = GridValues::evaluate_guided(gp, prior.as_ref(), network.as_ref(), &xs, *acq);
    let mut net = vec![0.0; xs.len() / gp.dim()];
    network.mean_batch(&xs, gp.dim(), &mut net);
    let to32 = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<_>>();
    let mut maps = [to32(&net), to32(&g.mean), to32(&g.std), to32(&g.ucb)];
    let skipped = passed_over(gp, *acq, *redundant_correlation, &xs);
    for (v, _) in maps[3].iter_mut().zip(&skipped).filter(|(_, s)| **s) {
        *v = PASSED_OVER;
    }
    let real = |v: &&f32| **v > PASSED_OVER;
    let span = |v: &[f32]| v.iter().filter(real).fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
    // Motion maps share the reference's scale 0..r*; σ and UCB use their own range.
    let motion = (0.0, *r_star as f32);
    let (s, u) = (span(&maps[2]), span(&maps[3]));
    // A flat σ map (no data yet) would stretch rounding noise over the whole colour scale.
    let s = if s.1 - s.0 > 1e-6 * s.1.abs().max(1e-9) { s } else { (0.0, s.1.max(1e-6)) };
    // πBO's acquisition is a log: its top 20 nats (e^−20 of the best EI·π^(β/n)) get the colours.
    let u = if acq.guided.is_some() { (u.0.max(u.1 - 20.0), u.1) } else { (u.0.min(0.0), u.1.max(1e-6)) };
    let ranges = [motion, motion, s, u];
    let clipped = std::array::from_fn(|m| {
        let (lo, hi) = ranges[m];
        maps[m].iter().filter(real).fold((false, false), |(b, a), &v| (b || v < lo - 1e-6, a || v > hi + 1e-6))
    });
    HeatmapValues { ranges, clipped, maps }
}

/// The render-side state: data textures, materials and the output image.
#[derive(Resource)]
pub struct HeatmapView {
    pub camera: Entity,
    pub image: Handle<Image>,
    pub data: [Handle<Image>; 4],
    pub materials: [Handle<HeatmapMaterial>; 4],
}

fn data_image() -> Image {
    let mut img = Image::new_fill(
        Extent3d { width: ANGLES as u32, height: RADII as u32, depth_or_array_layers: 1 },
        TextureDimension::D2,
        &0f32.to_le_bytes(),
        TextureFormat::R32Float,
        RenderAssetUsages::RENDER_WORLD | RenderAssetUsages::MAIN_WORLD,
    );
    img.sampler = bevy::image::ImageSampler::nearest();
    img
}

pub fn setup_heatmaps(world: &mut World) {
    let mut shaders = world.resource_mut::<Assets<Shader>>();
    crate::render::insert_shader(&mut shaders, &HEATMAP_SHADER, include_str!("../../shaders/heatmap.wgsl"), "shaders/heatmap.wgsl");
    let image = crate::render::new_target_image(&mut world.resource_mut::<Assets<Image>>(), 2 * TILE, 2 * TILE);
    let data = [(); 4].map(|_| world.resource_mut::<Assets<Image>>().add(data_image()));
    let materials = data
        .clone()
        .map(|d| world.resource_mut::<Assets<HeatmapMaterial>>().add(HeatmapMaterial { data: d, params: Vec4::new(0.0, 1.0, 0.0, 0.0) }));
    let quad = world.resource_mut::<Assets<Mesh>>().add(Rectangle::new(1.0, 1.0));
    let layer = RenderLayers::layer(LAYER);
    for (k, m) in materials.iter().enumerate() {
        let (col, row) = ((k % 2) as f32, (k / 2) as f32);
        world.spawn((
            Mesh3d(quad.clone()),
            MeshMaterial3d(m.clone()),
            Transform::from_xyz(100.0 + col - 0.5, 0.5 - row, 0.0),
            layer.clone(),
        ));
    }
    let camera = world
        .spawn((
            super::on_demand::RenderOnDemand(60),
            Camera3d::default(),
            Camera { order: -2, clear_color: ClearColorConfig::Custom(Color::BLACK), ..default() },
            RenderTarget::Image(image.clone().into()),
            Projection::Orthographic(OrthographicProjection {
                scaling_mode: ScalingMode::Fixed { width: 2.0, height: 2.0 },
                ..OrthographicProjection::default_3d()
            }),
            Transform::from_xyz(100.0, 0.0, 5.0).looking_at(Vec3::new(100.0, 0.0, 0.0), Vec3::Y),
            Tonemapping::None,
            bevy::render::view::Msaa::Off,
            bevy::render::view::NoIndirectDrawing,
            layer,
        ))
        .id();
    world.insert_resource(HeatmapView { camera, image, data, materials });
}

/// Uploads new grid values and colour ranges.
pub fn upload(world: &mut World, values: &HeatmapValues, door: bool) {
    let view = world.resource::<HeatmapView>();
    let (data, mats) = (view.data.clone(), view.materials.clone());
    for k in 0..4 {
        if let Some(mut img) = world.resource_mut::<Assets<Image>>().get_mut(&data[k]) {
            img.data = Some(values.maps[k].iter().flat_map(|v| v.to_le_bytes()).collect());
        }
        if let Some(mut m) = world.resource_mut::<Assets<HeatmapMaterial>>().get_mut(&mats[k]) {
            let (lo, hi) = values.ranges[k];
            m.params = Vec4::new(lo, hi, if door { 1.0 } else { 0.0 }, 0.0);
        }
    }
}

/// sRGB viridis for egui (colour bar and markers), same polynomial as the shader.
// The published polynomial's coefficients, kept digit for digit as in the shader.
#[allow(clippy::excessive_precision)]
pub fn viridis(t: f32) -> [u8; 3] {
    let t = t.clamp(0.0, 1.0);
    let c = [
        [0.277_727_3, 0.005_407_344, 0.334_099_8],
        [0.105_093_04, 1.404_613_5, 1.384_590_2],
        [-0.330_861_8, 0.214_847_56, 0.095_095_16],
        [-4.634_230_5, -5.799_101, -19.332_441],
        [6.228_27, 14.179_933, 56.690_553],
        [4.776_385, -13.745_145, -65.353_03],
        [-5.435_456, 4.645_852_6, 26.312_435],
    ];
    let mut out = [0u8; 3];
    for ch in 0..3 {
        let mut v = c[6][ch];
        for k in (0..6).rev() {
            v = c[k][ch] + t * v;
        }
        out[ch] = (v.clamp(0.0, 1.0) * 255.0).round() as u8;
    }
    out
}

/// A heatmap computation in flight on the async compute pool, and when it was started.
#[derive(Resource, Default)]
pub struct HeatmapTask(pub Option<bevy::tasks::Task<HeatmapValues>>, pub Option<std::time::Instant>);

/// Milliseconds from the state change to the new values being uploaded, per refresh.
#[derive(Resource, Default)]
pub struct HeatmapLatency(pub Vec<f64>);

/// Everything a grid computation needs, cloned so the frame never waits on it.
pub struct HeatmapJob {
    pub gp: Gp,
    /// The network as it reads this image (the first map), whatever the agent does with it;
    /// πBO's guide.
    pub network: Arc<dyn PriorMean>,
    /// The GP's prior mean (zero for the agents without a network in it).
    pub prior: Arc<dyn PriorMean>,
    pub slice: Slice,
    pub bounds: ActionBounds,
    pub acq: Acquisition,
    pub r_star: f64,
    /// `search.redundant_correlation`: the tries the agent passes over, greyed in the UCB map.
    pub redundant_correlation: f64,
}

pub fn spawn_job(job: HeatmapJob) -> bevy::tasks::Task<HeatmapValues> {
    bevy::tasks::AsyncComputeTaskPool::get().spawn(async move { compute(&job) })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use bevy::math::DVec3;

    /// The screen direction of a world displacement seen by the explorer's default 3D camera.
    fn on_screen(d: DVec3) -> f64 {
        let t = super::super::camera::OrbitCamera::default().transform();
        let (right, up) = (t.right().as_vec3().as_dvec3(), t.up().as_vec3().as_dvec3());
        d.dot(up).atan2(d.dot(right))
    }

    fn map_angle(slice: &Slice, a: &Action, b: &ActionBounds) -> f64 {
        let (u, v) = slice.uv(a, b).unwrap();
        (0.5 - v).atan2(u - 0.5)
    }

    fn angle_between(a: f64, b: f64) -> f64 {
        (a - b).sin().atan2((a - b).cos()).abs()
    }

    #[test]
    fn action_at_inverts_uv() {
        let c = Config::default();
        let b = &c.actions;
        let slider = Slice { policy: PolicyType::Prismatic, radial: DoorRadial::Radius, fixed: 0.0 };
        let door = Slice { policy: PolicyType::Revolute, radial: DoorRadial::Q, fixed: 0.1 };
        for (slice, params) in [(slider, vec![-2.0, 0.15]), (slider, vec![-0.4, -0.2]), (door, vec![4.0, 0.1, -1.0])] {
            let a = Action::new(slice.policy, params.clone(), b).unwrap();
            let (u, v) = slice.uv(&a, b).unwrap();
            let back = slice.action_at(u, v, b).unwrap();
            assert!(back.params.iter().zip(&params).all(|(x, y)| (x - y).abs() < 1e-9), "{params:?} -> {:?}", back.params);
        }
        assert!(slider.action_at(0.0, 0.0, b).is_none(), "outside the disc");
    }

    #[test]
    fn map_angles_are_the_directions_the_user_sees() {
        let c = Config::default();
        let b = &c.actions;
        let slider = Slice { policy: PolicyType::Prismatic, radial: DoorRadial::Radius, fixed: 0.0 };
        for pitch in [-3.0, -2.2, -1.57, -0.9, -0.3, -0.05] {
            for q in [0.2, -0.15] {
                let a = Action::new(PolicyType::Prismatic, vec![pitch, q], b).unwrap();
                let motion = a.forward_kinematics(DVec3::ZERO, q);
                let err = angle_between(map_angle(&slider, &a, b), on_screen(motion));
                // The default camera looks 0.5 rad off the board's normal: a little foreshortening.
                assert!(err < 0.25, "slider pitch {pitch} q {q}: map and screen differ by {err:.2} rad");
            }
        }
        let door = Slice { policy: PolicyType::Revolute, radial: DoorRadial::Radius, fixed: b.revolute_q[0] };
        for pitch in [0.0, 0.8, 1.6, 3.1, 4.0, 5.5] {
            let a = Action::new(PolicyType::Revolute, vec![pitch, 0.1, -1.0], b).unwrap();
            let to_hinge = a.rotation_centre(DVec3::ZERO).unwrap();
            let err = angle_between(map_angle(&door, &a, b), on_screen(to_hinge));
            assert!(err < 0.25, "door pitch {pitch}: map and screen differ by {err:.2} rad");
        }
    }

    /// With `search.redundant_correlation` the UCB map greys what the agent passes over — the
    /// grid points correlated with a try beyond the limit, nothing else — and the colour range
    /// is the other points'; the option off, or the best estimate's map, greys nothing.
    #[test]
    fn the_ucb_map_greys_the_tries_the_agent_passes_over() {
        use crate::gp::{Kernel, ZeroPrior};
        let c = Config::default();
        let mut gp = Gp::new(Kernel::for_policy(PolicyType::Prismatic, &c.gp));
        gp.add(&[-2.0, 0.15], 0.01).unwrap();
        let slice = Slice::default_for(crate::mechanism::MechanismKind::Slider, &c);
        let job = |acq: Acquisition, limit: f64| HeatmapJob {
            gp: gp.clone(),
            network: Arc::new(ZeroPrior),
            prior: Arc::new(ZeroPrior),
            slice,
            bounds: c.actions.clone(),
            acq,
            r_star: 0.3,
            redundant_correlation: limit,
        };
        let xs = slice.points(&c.actions);
        let values = compute(&job(Acquisition::ucb(&c), 0.5));
        let greyed: Vec<bool> = values.maps[3].iter().map(|&v| v == PASSED_OVER).collect();
        let expected: Vec<bool> = xs.chunks(2).map(|x| gp.kernel().k(x, gp.point(0)) > 0.5 * gp.kernel().signal_variance).collect();
        assert_eq!(greyed, expected);
        assert!(greyed.iter().any(|&g| g) && !greyed.iter().all(|&g| g), "some of the grid, not all");
        let (lo, hi) = values.ranges[3];
        assert!(lo.is_finite() && hi.is_finite() && lo > -1.0, "the range ignores the greyed points: {lo} {hi}");
        assert!(values.maps[..3].iter().flatten().all(|&v| v > PASSED_OVER), "only the acquisition map");
        let off = compute(&job(Acquisition::ucb(&c), 1.0));
        let test = compute(&job(Acquisition::best_estimate(&c), 0.5));
        assert!(off.maps[3].iter().chain(&test.maps[3]).all(|&v| v > PASSED_OVER));
    }
}
