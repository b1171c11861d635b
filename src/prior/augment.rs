//! Exact symmetry augmentation of training data (named option `training.augment = "symmetry"`).
//!
//! The physics has no gravity (spec §6) and rewards depend only on the action relative to the
//! mechanism, so rotating a whole mechanism about the camera's optical axis (which is
//! perpendicular to the board) or mirroring it in the vertical plane through that axis, and
//! transforming each action the same way, leaves every reward unchanged. Both transformations
//! commute with the pinhole projection (§3.1), so the context image of the transformed
//! mechanism is the original image rotated / mirrored about the principal point: exact for
//! every depth, parallax included. One interaction thus labels a whole family of images.
//!
//! Sliders use every rotation and the mirror (the group O(2)); doors use the rotation by π and
//! the mirror (hinges stay vertical, as in the test distribution). A transformation that would
//! move the mechanism out of the crop is redrawn.

use super::network::NormTable;
use crate::action::PolicyType;
pub use crate::config::Augment;
use crate::config::Config;
use crate::mechanism::{Mechanism, MechanismKind, MechanismParams};
use crate::raster::RgbImage;
use bevy::math::DVec3;
use rand::Rng;
use std::f64::consts::{PI, TAU};

/// A board symmetry: rotation by `rotation` (world angle, from +x towards +z) about the optical
/// axis, then, if `mirror`, the reflection x → −x.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoardSymmetry {
    pub rotation: f64,
    pub mirror: bool,
}

/// Redraws before falling back to the identity when a mechanism sits near the crop's edge.
const MAX_DRAWS: usize = 16;
/// Pixels of margin the transformed mechanism keeps from the crop's edge.
const MARGIN_PX: f64 = 2.0;

impl BoardSymmetry {
    pub const IDENTITY: BoardSymmetry = BoardSymmetry { rotation: 0.0, mirror: false };

    /// A random symmetry of the domain's group that keeps `m` inside the crop.
    pub fn draw(rng: &mut impl Rng, m: &Mechanism, config: &Config) -> BoardSymmetry {
        let frame = CropFrame::new(config);
        for _ in 0..MAX_DRAWS {
            let rotation = match m.kind() {
                MechanismKind::Slider => rng.random_range(0.0..TAU),
                MechanismKind::Door => {
                    if rng.random_bool(0.5) {
                        PI
                    } else {
                        0.0
                    }
                }
            };
            let g = BoardSymmetry { rotation, mirror: rng.random_bool(0.5) };
            if frame.keeps_inside(&g, m, config) {
                return g;
            }
        }
        BoardSymmetry::IDENTITY
    }

    /// The image offset (Δcol, Δrow) from the principal point maps to this under the symmetry.
    /// World +x is image-left and +z image-up (§3.1), so a world rotation by β is the image
    /// rotation by β in (col, row) coordinates and the mirror negates the column offset.
    fn image_forward(&self, d: (f64, f64)) -> (f64, f64) {
        let (s, c) = self.rotation.sin_cos();
        let (x, y) = (c * d.0 - s * d.1, s * d.0 + c * d.1);
        if self.mirror { (-x, y) } else { (x, y) }
    }

    #[cfg(test)]
    fn image_inverse(&self, d: (f64, f64)) -> (f64, f64) {
        self.image_inverse_with(self.rotation.sin_cos(), d)
    }

    /// [`Self::image_inverse`] with the rotation's (sin, cos) computed once by the caller.
    #[inline(always)]
    fn image_inverse_with(&self, (s, c): (f64, f64), d: (f64, f64)) -> (f64, f64) {
        let d = if self.mirror { (-d.0, d.1) } else { d };
        (c * d.0 + s * d.1, -s * d.0 + c * d.1)
    }

    /// The context image of the transformed mechanism: nearest-pixel resampling about the
    /// principal point; pixels from outside the crop are board, as the crop shows only board.
    pub fn apply_image(&self, img: &RgbImage, config: &Config) -> RgbImage {
        if *self == BoardSymmetry::IDENTITY {
            return img.clone();
        }
        let mut data = Vec::with_capacity(img.data.len());
        self.for_each_source_pixel(img, config, &mut vec![], |_, px| data.extend_from_slice(&px));
        RgbImage { width: img.width, height: img.height, data }
    }

    /// [`Self::apply_image`] then the network's normalisation, fused: the transformed image's
    /// input planes (3 × H × W, channel-major) written into `out`, bit for bit what
    /// `normalised_image(&self.apply_image(img))` gives, without the image between. Training
    /// builds one per image and batch, on one thread while libtorch's other waits
    /// (docs/results/studies/training-profile.md); `map` is scratch for the source pixels.
    pub fn normalised_into(&self, img: &RgbImage, config: &Config, table: &NormTable, map: &mut Vec<u32>, out: &mut [f32]) {
        let (w, h) = (img.width as usize, img.height as usize);
        let n = w * h;
        assert_eq!(out.len(), 3 * n, "normalised_into: output of {} values for a {w} × {h} image", out.len());
        if *self == BoardSymmetry::IDENTITY {
            return table.planes_into(img, out);
        }
        self.for_each_source_pixel(img, config, map, |p, px| (0..3).for_each(|ch| out[ch * n + p] = table.value(ch, px[ch])));
    }

    /// Calls `f(p, rgb)` for each output pixel p (row-major) of the transformed image with the
    /// pixel it takes: the source pixel of [`Self::source_map`], or the board's flat colour.
    fn for_each_source_pixel(&self, img: &RgbImage, config: &Config, map: &mut Vec<u32>, mut f: impl FnMut(usize, [u8; 3])) {
        self.source_map(&CropFrame::new(config), img.width as usize, img.height as usize, map);
        let board = config.camera.flat_rgb(config.busybox.colour);
        for (p, &i) in map.iter().enumerate() {
            let k = 3 * i as usize;
            f(p, if i == OUTSIDE { board } else { [img.data[k], img.data[k + 1], img.data[k + 2]] });
        }
    }

    /// Each output pixel's source pixel (row-major index), or [`OUTSIDE`]: nearest-pixel
    /// resampling through [`Self::image_inverse_with`] about the principal point.
    fn source_map(&self, frame: &CropFrame, w: usize, h: usize, map: &mut Vec<u32>) {
        map.clear();
        map.resize(w * h, OUTSIDE);
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked above).
            return unsafe { source_map_avx2(self, frame, w, h, map) };
        }
        source_map_rows(self, frame, w, h, map);
    }

    /// Where crop pixel (col, row) of the original image lands in [`Self::apply_image`]'s.
    pub fn apply_pixel(&self, [c, r]: [f64; 2], config: &Config) -> [f64; 2] {
        let centre = CropFrame::new(config).centre;
        let (dc, dr) = self.image_forward((c - centre.0, r - centre.1));
        [centre.0 + dc, centre.1 + dr]
    }

    /// The action that does to the transformed mechanism what `params` did to the original.
    /// Prismatic pitch p has motion direction at world angle −p, revolute pitch p a hinge axis
    /// at π/2 − p: the rotation subtracts β from both; the mirror maps a prismatic p to −π − p
    /// and a revolute p to π − p (the hinge axis is an axial vector). Prismatic actions are
    /// brought back into [−π, 0] with (p ± π, −q) ≡ (p, q); revolute pitch into [0, 2π).
    pub fn apply_action(&self, policy: PolicyType, params: &mut [f64]) {
        let mut p = params[0] - self.rotation;
        if self.mirror {
            p = match policy {
                PolicyType::Prismatic => -PI - p,
                PolicyType::Revolute => PI - p,
            };
        }
        match policy {
            PolicyType::Prismatic => {
                let q = params.len() - 1;
                while p < -PI {
                    p += PI;
                    params[q] = -params[q];
                }
                while p > 0.0 {
                    p -= PI;
                    params[q] = -params[q];
                }
            }
            PolicyType::Revolute => p = p.rem_euclid(TAU),
        }
        params[0] = p;
    }

    /// A world vector (a handle displacement) under the symmetry: the rotation acts in the
    /// board's x–z plane as on the mechanism, the mirror negates x, y (depth) is unchanged.
    pub fn apply_vector(&self, v: [f64; 3]) -> [f64; 3] {
        let (s, c) = self.rotation.sin_cos();
        let (x, z) = (c * v[0] - s * v[2], s * v[0] + c * v[2]);
        [if self.mirror { -x } else { x }, v[1], z]
    }

    /// The transformed mechanism itself (for tests against a real render and a real rollout).
    pub fn apply_mechanism(&self, m: &Mechanism, config: &Config) -> Mechanism {
        let axis = CropFrame::axis_board(config);
        let (s, c) = self.rotation.sin_cos();
        let map = |x: f64, z: f64| {
            let (dx, dz) = (x - axis.0, z - axis.1);
            let (rx, rz) = (c * dx - s * dz, s * dx + c * dz);
            (if self.mirror { -rx } else { rx } + axis.0, rz + axis.1)
        };
        let params = match &m.params {
            MechanismParams::Slider(sp) => {
                let mut out = *sp;
                (out.x_offset, out.z_offset) = map(sp.x_offset, sp.z_offset);
                let a = sp.angle + self.rotation;
                out.angle = (if self.mirror { PI - a } else { a }).rem_euclid(PI);
                MechanismParams::Slider(out)
            }
            MechanismParams::Door(d) => {
                // Only the rotation by π and the mirror keep a door's hinge vertical.
                let half_turn = (self.rotation - PI).abs() < 1e-9;
                assert!(half_turn || self.rotation.abs() < 1e-9, "a door has no symmetry rotating by {}", self.rotation);
                let mut out = *d;
                (out.x_offset, out.z_offset) = map(d.x_offset, d.z_offset);
                out.flipped = d.flipped ^ self.mirror ^ half_turn;
                if half_turn {
                    out.handle_offset_z = -d.handle_offset_z;
                }
                MechanismParams::Door(out)
            }
        };
        Mechanism { seed: m.seed, params }
    }
}

/// [`BoardSymmetry::source_map`]'s mark of an output pixel whose source lies outside the image
/// (it gets the board's flat colour, as in [`BoardSymmetry::apply_image`]).
const OUTSIDE: u32 = u32::MAX;

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn source_map_avx2(g: &BoardSymmetry, frame: &CropFrame, w: usize, h: usize, map: &mut [u32]) {
    source_map_rows(g, frame, w, h, map)
}

/// The body of [`BoardSymmetry::source_map`], with `f64::round` as [`round_half_away`]: the same
/// values, and under AVX2 (with SSE4.1's rounding instruction) no libm call per coordinate.
#[inline(always)]
fn source_map_rows(g: &BoardSymmetry, frame: &CropFrame, w: usize, h: usize, map: &mut [u32]) {
    // Once per image, not per pixel: training draws a symmetry per image and batch.
    let sin_cos = g.rotation.sin_cos();
    let (wf, hf) = (w as f64, h as f64);
    for (r, row) in map.chunks_exact_mut(w).enumerate().take(h) {
        let d1 = r as f64 - frame.centre.1;
        for (col, out) in row.iter_mut().enumerate() {
            let (dc, dr) = g.image_inverse_with(sin_cos, (col as f64 - frame.centre.0, d1));
            let (sc, sr) = (round_half_away(frame.centre.0 + dc), round_half_away(frame.centre.1 + dr));
            let inside = sc >= 0.0 && sr >= 0.0 && sc < wf && sr < hf;
            *out = if inside { sr as u32 * w as u32 + sc as u32 } else { OUTSIDE };
        }
    }
}

/// `f64::round` (half-way cases away from zero) from `trunc`, exactly: x − trunc(x) is exact.
#[inline(always)]
fn round_half_away(x: f64) -> f64 {
    let t = x.trunc();
    if (x - t).abs() >= 0.5 { t + 1f64.copysign(x) } else { t }
}

/// Where the optical axis meets the crop, and the scale at the board face.
struct CropFrame {
    /// Crop pixel index (col, row) of the principal point.
    centre: (f64, f64),
    cols: f64,
    rows: f64,
}

impl CropFrame {
    fn new(config: &Config) -> Self {
        let cam = &config.camera;
        let axis = DVec3::new(cam.eye[0], cam.eye[1] - 1.0, cam.eye[2]);
        let (u, v) = config.camera.project(axis.to_array());
        // Pixel (c, r) samples (c + ½ + offset_x, r + ½ + offset_y).
        let [col, row] = cam.crop_index((u, v));
        CropFrame {
            centre: (col, row),
            cols: (cam.crop_cols[1] - cam.crop_cols[0]) as f64,
            rows: (cam.crop_rows[1] - cam.crop_rows[0]) as f64,
        }
    }

    /// Board coordinates (x, z) of the optical axis.
    fn axis_board(config: &Config) -> (f64, f64) {
        let (e, c) = (config.camera.eye, config.busybox.board_centre);
        (e[0] - c[0], e[2] - c[2])
    }

    /// Crop pixel index of a board-face point (board coordinates).
    fn pixel(config: &Config, x: f64, z: f64) -> (f64, f64) {
        let cam = &config.camera;
        let p = crate::mechanism::geometry::world_from_board(config, x, config.busybox.thickness / 2.0, z);
        let (u, v) = config.camera.project(p.to_array());
        let [col, row] = cam.crop_index((u, v));
        (col, row)
    }

    /// Whether the corners of the mechanism's bounding box stay inside the crop.
    fn keeps_inside(&self, g: &BoardSymmetry, m: &Mechanism, config: &Config) -> bool {
        let b = m.bounding_box(config);
        [(b.x[0], b.z[0]), (b.x[0], b.z[1]), (b.x[1], b.z[0]), (b.x[1], b.z[1])].iter().all(|&(x, z)| {
            let (c, r) = Self::pixel(config, x, z);
            let (dc, dr) = g.image_forward((c - self.centre.0, r - self.centre.1));
            let (c, r) = (self.centre.0 + dc, self.centre.1 + dr);
            // The network drops the first row and column (§9.1).
            c >= 1.0 + MARGIN_PX && r >= 1.0 + MARGIN_PX && c <= self.cols - 1.0 - MARGIN_PX && r <= self.rows - 1.0 - MARGIN_PX
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn g(rotation: f64, mirror: bool) -> BoardSymmetry {
        BoardSymmetry { rotation, mirror }
    }

    #[test]
    fn principal_point_is_where_the_camera_model_puts_it() {
        // §3.1: principal point (102.5, 77) of the full frame, sampled at (c, r + 1): crop (58.5, 69).
        let f = CropFrame::new(&Config::default());
        assert!((f.centre.0 - 58.5).abs() < 1e-9 && (f.centre.1 - 69.0).abs() < 1e-9, "{:?}", f.centre);
    }

    #[test]
    fn slider_ground_truth_maps_to_the_transformed_sliders_ground_truth() {
        let config = Config::default();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for seed in 0..50 {
            let m = Mechanism::from_seed(MechanismKind::Slider, seed, &config);
            let sym = BoardSymmetry::draw(&mut rng, &m, &config);
            let MechanismParams::Slider(s) = &m.params else { unreachable!() };
            let MechanismParams::Slider(t) = &sym.apply_mechanism(&m, &config).params else { unreachable!() };
            // Ground truth pitch is −a (mod π); the mapped action must be the new slider's.
            let mut a = [-s.angle, 0.2];
            sym.apply_action(PolicyType::Prismatic, &mut a);
            let err = (a[0] + t.angle).rem_euclid(PI);
            assert!(err.min(PI - err) < 1e-9, "seed {seed}: {sym:?} pitch {} for angle {}", a[0], t.angle);
            assert!((-PI..=0.0).contains(&a[0]) && (a[1].abs() - 0.2).abs() < 1e-12);
        }
    }

    #[test]
    fn door_ground_truth_maps_to_the_transformed_doors_ground_truth() {
        let config = Config::default();
        let m = Mechanism::from_seed(MechanismKind::Door, 7, &config);
        let MechanismParams::Door(d) = &m.params else { unreachable!() };
        for sym in [g(0.0, true), g(PI, false), g(PI, true)] {
            let MechanismParams::Door(t) = &sym.apply_mechanism(&m, &config).params else { unreachable!() };
            // Ground truth pitch: π if not flipped, 0 if flipped (§4.3).
            let truth = |flipped: bool| if flipped { 0.0 } else { PI };
            let mut a = [truth(d.flipped), 0.1, -1.0];
            sym.apply_action(PolicyType::Revolute, &mut a);
            let err = (a[0] - truth(t.flipped)).rem_euclid(TAU);
            assert!(err.min(TAU - err) < 1e-9, "{sym:?}: {} vs flipped {}", a[0], t.flipped);
        }
    }

    #[test]
    fn the_exact_round_is_f64_round_on_halves_and_their_neighbours() {
        let mut xs = vec![0.0, -0.0, 0.5, -0.5, 1.5, -1.5, 2.5, -2.5, 1e15 + 0.5, 4503599627370495.5];
        for k in -300..300 {
            let half = k as f64 + 0.5;
            xs.extend([half, f64::from_bits(half.to_bits() + 1), f64::from_bits(half.to_bits() - 1), k as f64, k as f64 * 0.37]);
        }
        for x in xs {
            assert_eq!(round_half_away(x).to_bits(), x.round().to_bits(), "{x:e}");
        }
    }

    /// The source map resamples exactly as the original per-pixel formula, and training's fused
    /// path gives the network exactly what rotating the image and then normalising it gives,
    /// for every symmetry of both groups, the identity included.
    #[test]
    fn the_fused_transform_equals_apply_image_then_normalisation_to_the_bit() {
        let config = Config::default();
        let (w, h) = (116u32, 118u32);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let img = RgbImage { width: w, height: h, data: (0..w * h * 3).map(|_| rng.random::<u8>()).collect() };
        let table = NormTable::new(&config.camera);
        let mut syms: Vec<BoardSymmetry> = (0..60).map(|_| g(rng.random_range(0.0..TAU), rng.random_bool(0.5))).collect();
        syms.extend([BoardSymmetry::IDENTITY, g(0.0, true), g(PI, false), g(PI, true), g(PI / 2.0, false), g(PI / 4.0, true)]);
        let (mut map, mut out) = (vec![], vec![0f32; (3 * w * h) as usize]);
        for sym in syms {
            let applied = sym.apply_image(&img, &config);
            assert_eq!(applied, apply_image_per_pixel(&sym, &img, &config), "{sym:?}");
            sym.normalised_into(&img, &config, &table, &mut map, &mut out);
            let want = crate::prior::network::normalised_image(&applied, &config.camera);
            assert!(out.iter().zip(&want).all(|(a, b)| a.to_bits() == b.to_bits()), "{sym:?}");
        }
    }

    /// `apply_image` as first written (per pixel, `f64::round`, a bounds check per read): what
    /// every augmented training ran on before the source map, kept as its reference.
    fn apply_image_per_pixel(g: &BoardSymmetry, img: &RgbImage, config: &Config) -> RgbImage {
        if *g == BoardSymmetry::IDENTITY {
            return img.clone();
        }
        let frame = CropFrame::new(config);
        let board = config.camera.flat_rgb(config.busybox.colour);
        let (w, h) = (img.width as usize, img.height as usize);
        let mut data = Vec::with_capacity(img.data.len());
        let sin_cos = g.rotation.sin_cos();
        for r in 0..h {
            for c in 0..w {
                let (dc, dr) = g.image_inverse_with(sin_cos, (c as f64 - frame.centre.0, r as f64 - frame.centre.1));
                let (sc, sr) = ((frame.centre.0 + dc).round(), (frame.centre.1 + dr).round());
                let inside = sc >= 0.0 && sr >= 0.0 && (sc as usize) < w && (sr as usize) < h;
                data.extend_from_slice(&if inside { img.pixel(sc as u32, sr as u32) } else { board });
            }
        }
        RgbImage { width: img.width, height: img.height, data }
    }

    #[test]
    fn inverse_undoes_forward_and_identity_changes_nothing() {
        for sym in [g(0.7, false), g(2.0, true), g(PI, true)] {
            let d = sym.image_inverse(sym.image_forward((3.0, -5.0)));
            assert!((d.0 - 3.0).abs() < 1e-12 && (d.1 + 5.0).abs() < 1e-12);
        }
        let config = Config::default();
        let img = RgbImage { width: 116, height: 118, data: (0..116 * 118 * 3).map(|i| (i % 251) as u8).collect() };
        assert_eq!(BoardSymmetry::IDENTITY.apply_image(&img, &config), img);
        let mut a = [-1.0, 0.1];
        BoardSymmetry::IDENTITY.apply_action(PolicyType::Prismatic, &mut a);
        assert_eq!(a, [-1.0, 0.1]);
    }
}
