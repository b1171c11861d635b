//! Privileged keypoint supervision (`training.keypoint_weight`, a named option, off): the
//! simulator knows where each training image shows the handle and the mechanism's axis, so the
//! spatial softmax's first three keypoints can be told — keypoint 0 the handle's centre,
//! keypoints 1 and 2 the axis's two ends in either order (which end is "first" is a convention
//! the image does not show). The targets follow each image through its board symmetry and its
//! shift, as the pixels do. Training-only: the checkpoint holds the prior alone.

use super::augment::BoardSymmetry;
use super::network::{IMAGE_COLS, IMAGE_ROWS};
use crate::config::Config;
use tch::nn::{Module, OptimizerConfig};
use tch::{Device, Kind, Tensor};

/// How many keypoints are supervised: the handle and the axis's two ends.
pub const SUPERVISED: i64 = 3;

/// Per image of a dataset (mechanism m under look draw k at k·L + m), the crop pixel index
/// (col, row) of the handle's centre and the axis's ends (`render::look::supervised_pixels`: the
/// camera that drew the image).
#[derive(Debug, Clone, PartialEq)]
pub struct KeypointTargets {
    pub crop_px: Vec<[[f64; 2]; 3]>,
}

impl KeypointTargets {
    /// The targets of a batch's distinct images (U × 3 × 2, keypoint units): each image's
    /// pixels (`rows`: k·L + m, mechanism m under look draw k) moved by its symmetry, then by its
    /// shift (Δcol, Δrow), then mapped into the spatial softmax's coordinates for the network's pooling.
    pub fn batch(
        &self,
        rows: &[usize],
        symmetries: &[BoardSymmetry],
        shifts: Option<&[(i64, i64)]>,
        config: &Config,
        device: Device,
    ) -> Tensor {
        let pool = config.network.image_pool;
        let flat: Vec<f32> = rows
            .iter()
            .enumerate()
            .flat_map(|(k, &m)| {
                let shift = shifts.map_or((0, 0), |s| s[k]);
                self.crop_px[m].iter().flat_map(move |&px| {
                    let [c, r] = symmetries[k].apply_pixel(px, config);
                    let p = [c + shift.0 as f64, r + shift.1 as f64];
                    keypoint_units(p, pool).map(|v| v as f32)
                })
            })
            .collect();
        Tensor::from_slice(&flat).reshape([-1, SUPERVISED, 2]).to_device(device)
    }
}

/// A crop pixel index (col, row) in the spatial softmax's coordinates: the encoder reads the crop
/// without its first row and column, average-pools by `pool` (ceil mode) and spans [−1, 1] from
/// the first pooled cell's centre to the last one's.
pub fn keypoint_units([c, r]: [f64; 2], pool: i64) -> [f64; 2] {
    let k = pool.max(1) as f64;
    let axis = |index: f64, pixels: i64| {
        let cells = (pixels - 1 + pool.max(1) - 1) / pool.max(1);
        let cell = (index - 1.0 - (k - 1.0) / 2.0) / k;
        cell / (cells - 1).max(1) as f64 * 2.0 - 1.0
    };
    [axis(c, IMAGE_COLS), axis(r, IMAGE_ROWS)]
}

/// Keypoint units per crop pixel along x and y (the map of [`keypoint_units`] is affine).
fn units_per_px(pool: i64) -> [f64; 2] {
    let (a, b) = (keypoint_units([0.0, 0.0], pool), keypoint_units([1.0, 1.0], pool));
    [b[0] - a[0], b[1] - a[1]]
}

/// The keypoint loss of a batch: the mean over its images of the squared distance (keypoint
/// units) of keypoint 0 to the handle plus the smaller of the two assignments of keypoints 1, 2
/// to the axis's ends, over the three points. `keypoints` is U × h × 2, `targets` U × 3 × 2.
pub fn keypoint_loss(keypoints: &Tensor, targets: &Tensor) -> Tensor {
    let d2 =
        |k: i64, t: i64| (keypoints.select(1, k) - targets.select(1, t)).square().sum_dim_intlist([-1i64].as_slice(), false, Kind::Float);
    let handle = d2(0, 0);
    let axis = (d2(1, 1) + d2(2, 2)).minimum(&(d2(1, 2) + d2(2, 1)));
    ((handle + axis) / SUPERVISED as f64).mean(Kind::Float)
}

/// `training.keypoint_heatmap_px`: the KL divergence of each supervised attention map from a
/// Gaussian of σ `sigma_px` (crop pixels) at its target, over the pooled grid — keypoint 0 to the
/// handle, keypoints 1–2 to the axis's ends in their better assignment — averaged over the three
/// points and the images. `attention` is U × h × H' × W' (each map sums to 1), `targets` U × 3 × 2.
pub fn heatmap_loss(attention: &Tensor, targets: &Tensor, sigma_px: f64, pool: i64) -> Tensor {
    let (u, _, h, w) = attention.size4().expect("U × h × H × W attention maps");
    let dev = attention.device();
    let xs = Tensor::linspace(-1.0, 1.0, w, (Kind::Float, dev)).reshape([1, 1, w]);
    let ys = Tensor::linspace(-1.0, 1.0, h, (Kind::Float, dev)).reshape([1, h, 1]);
    let [ux, uy] = units_per_px(pool);
    let (sx, sy) = (sigma_px * ux, sigma_px * uy);
    let gaussian = |t: &Tensor| {
        let dx = (&xs - t.select(1, 0).reshape([-1, 1, 1])) / sx;
        let dy = (&ys - t.select(1, 1).reshape([-1, 1, 1])) / sy;
        (-(dx.square() + dy.square()) / 2.0).reshape([u, h * w]).softmax(-1, Kind::Float)
    };
    let kl = |k: i64, t: i64| {
        let g = gaussian(&targets.select(1, t));
        let p = attention.select(1, k).reshape([u, h * w]);
        (&g * ((&g + 1e-12).log() - (p + 1e-12).log())).sum_dim_intlist([1i64].as_slice(), false, Kind::Float)
    };
    let axis = (kl(1, 1) + kl(2, 2)).minimum(&(kl(1, 2) + kl(2, 1)));
    ((kl(0, 0) + axis) / SUPERVISED as f64).mean(Kind::Float)
}

/// The image-plane geometry `training.geometry_weight` asks the embedding for, from the
/// supervised points (U × 3 × 2, keypoint units): the handle's offset from the axis's middle (2),
/// the axis's orientation as (cos 2φ, sin 2φ) (2; the same for either order of the ends) and
/// its length (1). U × 5.
pub fn geometry(targets: &Tensor) -> Tensor {
    let (h, a, b) = (targets.select(1, 0), targets.select(1, 1), targets.select(1, 2));
    let offset = &h - (&a + &b) / 2.0;
    let u = &b - &a;
    let (ux, uy) = (u.select(1, 0), u.select(1, 1));
    let length2 = &ux * &ux + &uy * &uy + 1e-12;
    // cos 2φ = (x² − y²) / |u|², sin 2φ = 2xy / |u|².
    let cos2 = (&ux * &ux - &uy * &uy) / &length2;
    let sin2 = (&ux * &uy * 2.0) / &length2;
    Tensor::cat(&[offset, Tensor::stack(&[cos2, sin2, length2.sqrt()], 1)], 1)
}

/// The readout of z_im that `training.geometry_weight` trains with the network — one hidden
/// layer, as the head reads z_im (the orientation is not linear in keypoint coordinates) — in
/// its own variable store so that the checkpoint holds only the prior.
pub struct GeometryReadout {
    layers: (tch::nn::Linear, tch::nn::Linear),
    pub opt: tch::nn::Optimizer,
    pub weight: f64,
    /// Keeps the layer's variables alive (the optimiser refers to them).
    _vs: tch::nn::VarStore,
}

impl GeometryReadout {
    pub fn new(hidden: i64, weight: f64, learning_rate: f64, device: Device) -> Result<Self, tch::TchError> {
        let vs = tch::nn::VarStore::new(device);
        let root = vs.root() / "geometry";
        let layers = (
            tch::nn::linear(&root / "0", 2 * hidden, 2 * hidden, Default::default()),
            tch::nn::linear(&root / "2", 2 * hidden, 5, Default::default()),
        );
        let opt = tch::nn::Adam::default().build(&vs, learning_rate)?;
        Ok(GeometryReadout { layers, opt, weight, _vs: vs })
    }

    /// The mean squared error of the readout of `z` (one row per image) against `targets`'
    /// geometry (the same rows).
    pub fn loss(&self, z: &Tensor, targets: &Tensor) -> Tensor {
        let predicted = self.layers.1.forward(&self.layers.0.forward(z).relu());
        (predicted - geometry(targets)).square().mean(Kind::Float)
    }
}

/// Pixel distance between a network's keypoints (keypoint units) and the supervised points
/// (crop pixels) on one image, as `diagnose` reports it: the handle's, and the axis ends' mean
/// under their better assignment. Pixels are the crop's (for `pool` > 1, of the unpooled image).
pub fn landing_px(keypoints: &[[f64; 2]], crop_px: &[[f64; 2]; 3], pool: i64) -> Option<(f64, f64)> {
    if keypoints.len() < SUPERVISED as usize {
        return None;
    }
    let scale = units_per_px(pool);
    let dist = |k: usize, t: usize| {
        let target = keypoint_units(crop_px[t], pool);
        ((keypoints[k][0] - target[0]) / scale[0]).hypot((keypoints[k][1] - target[1]) / scale[1])
    };
    let axis = ((dist(1, 1) + dist(2, 2)) / 2.0).min((dist(1, 2) + dist(2, 1)) / 2.0);
    Some((dist(0, 0), axis))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Pool 1: the encoder's first pixel (crop index 1) is −1 and its last is +1; pool 2 maps
    /// a pooled cell's centre to its place on the pooled grid.
    #[test]
    fn keypoint_units_span_the_encoders_grid() {
        let last = [(IMAGE_COLS - 1) as f64, (IMAGE_ROWS - 1) as f64];
        assert_eq!(keypoint_units([1.0, 1.0], 1), [-1.0, -1.0]);
        assert_eq!(keypoint_units(last, 1), [1.0, 1.0]);
        // Pool 2 over 115 columns: 58 cells, the first covers crop columns 1–2 (centre 1.5).
        assert_eq!(keypoint_units([1.5, 1.5], 2), [-1.0, -1.0]);
        let [x, _] = keypoint_units([1.5 + 2.0 * 57.0, 1.5], 2);
        assert!((x - 1.0).abs() < 1e-12, "the last of 58 cells: {x}");
    }

    /// A symmetry moves the targets as it moves the mechanism: the pixels of the transformed
    /// mechanism are the original's pixels mapped by `apply_pixel` (the axis ends in either order).
    #[test]
    fn targets_follow_the_board_symmetry() {
        use crate::mechanism::{Mechanism, MechanismKind};
        use rand::SeedableRng;
        let config = Config::default();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let close = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).abs() < 1e-6 && (a[1] - b[1]).abs() < 1e-6;
        for seed in 0..20 {
            for kind in [MechanismKind::Slider, MechanismKind::Door] {
                let m = Mechanism::from_seed(kind, seed, &config);
                let g = BoardSymmetry::draw(&mut rng, &m, &config);
                let moved = crate::render::look::supervised_pixels(&m, &config).map(|p| g.apply_pixel(p, &config));
                let direct = crate::render::look::supervised_pixels(&g.apply_mechanism(&m, &config), &config);
                assert!(close(moved[0], direct[0]), "{kind:?} {seed} {g:?}: handle {:?} vs {:?}", moved[0], direct[0]);
                let ends = (close(moved[1], direct[1]) && close(moved[2], direct[2]))
                    || (close(moved[1], direct[2]) && close(moved[2], direct[1]));
                assert!(ends, "{kind:?} {seed} {g:?}: ends {moved:?} vs {direct:?}");
            }
        }
    }

    /// The heatmap loss is least for maps that are the targets' Gaussians (either order of the
    /// ends) and larger for a uniform map.
    #[test]
    fn the_heatmap_loss_is_least_on_the_targets_gaussians() {
        let (h, w) = (20, 18);
        let t = Tensor::from_slice(&[0.1f32, 0.2, -0.5, 0.0, 0.5, 0.3]).reshape([1, 3, 2]);
        let (a, b) = (keypoint_units([0.0, 0.0], 1), keypoint_units([1.0, 1.0], 1));
        let map = |x: f64, y: f64| -> Vec<f32> {
            let (sx, sy) = (2.0 * (b[0] - a[0]), 2.0 * (b[1] - a[1]));
            let v: Vec<f64> = (0..h)
                .flat_map(|i| (0..w).map(move |j| (i, j)))
                .map(|(i, j)| {
                    let (gx, gy) = (-1.0 + 2.0 * j as f64 / (w - 1) as f64, -1.0 + 2.0 * i as f64 / (h - 1) as f64);
                    (-((gx - x) / sx).powi(2) / 2.0 - ((gy - y) / sy).powi(2) / 2.0).exp()
                })
                .collect();
            let total: f64 = v.iter().sum();
            v.iter().map(|x| (x / total) as f32).collect()
        };
        let stack = |maps: Vec<Vec<f32>>| Tensor::from_slice(&maps.concat()).reshape([1, maps.len() as i64, h, w]);
        let on = stack(vec![map(0.1, 0.2), map(-0.5, 0.0), map(0.5, 0.3)]);
        let swapped = stack(vec![map(0.1, 0.2), map(0.5, 0.3), map(-0.5, 0.0)]);
        let uniform = Tensor::ones([1, 3, h, w], (Kind::Float, Device::Cpu)) / (h * w) as f64;
        let loss = |m: &Tensor| heatmap_loss(m, &t, 2.0, 1).double_value(&[]);
        assert!(loss(&on).abs() < 1e-4 && loss(&swapped).abs() < 1e-4, "{} {}", loss(&on), loss(&swapped));
        assert!(loss(&uniform) > 1.0, "a uniform map is far: {}", loss(&uniform));
    }

    /// The geometry of a horizontal axis with the handle above its middle, and the same with the
    /// ends swapped: the orientation is sign-free.
    #[test]
    fn the_geometry_reads_offset_orientation_and_length_whatever_the_ends_order() {
        let t = Tensor::from_slice(&[0.0f32, -0.2, -0.3, 0.0, 0.3, 0.0, 0.0, -0.2, 0.3, 0.0, -0.3, 0.0]).reshape([2, 3, 2]);
        let g = geometry(&t);
        for row in 0..2 {
            let v: Vec<f64> = (0..5).map(|j| g.double_value(&[row, j])).collect();
            let want = [0.0, -0.2, 1.0, 0.0, 0.6];
            assert!(v.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-6), "row {row}: {v:?}");
        }
        let vertical = Tensor::from_slice(&[0.1f32, 0.0, 0.0, -0.5, 0.0, 0.5]).reshape([1, 3, 2]);
        let v = geometry(&vertical);
        assert!((v.double_value(&[0, 2]) + 1.0).abs() < 1e-6 && v.double_value(&[0, 3]).abs() < 1e-6, "vertical: cos 2φ = −1");
    }

    /// The loss is zero on the targets, blind to the order of the axis ends, and counts the
    /// handle on its own; keypoints past the third are free.
    #[test]
    fn the_loss_is_zero_on_target_and_ignores_the_ends_order() {
        let t = Tensor::from_slice(&[0.1f32, 0.2, -0.5, 0.0, 0.5, 0.3]).reshape([1, 3, 2]);
        let extra = Tensor::from_slice(&[0.9f32, 0.9]).reshape([1, 1, 2]);
        let on = Tensor::cat(&[t.shallow_clone(), extra.shallow_clone()], 1);
        assert_eq!(keypoint_loss(&on, &t).double_value(&[]), 0.0);
        let swapped = Tensor::cat(&[t.narrow(1, 0, 1), t.narrow(1, 2, 1), t.narrow(1, 1, 1), extra], 1);
        assert_eq!(keypoint_loss(&swapped, &t).double_value(&[]), 0.0, "either order of the ends");
        let moved = &on + Tensor::from_slice(&[0.3f32, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]).reshape([1, 4, 2]);
        let l = keypoint_loss(&moved, &t).double_value(&[]);
        assert!((l - 0.09 / 3.0).abs() < 1e-7, "the handle off by 0.3: {l}");
        let kp: Vec<[f64; 2]> = (0..3).map(|k| [t.double_value(&[0, k, 0]), t.double_value(&[0, k, 1])]).collect();
        let px = [[10.0, 20.0], [30.0, 40.0], [50.0, 60.0]];
        let at = |p: [f64; 2]| keypoint_units(p, 1);
        let exact: Vec<[f64; 2]> = [px[0], px[2], px[1]].into_iter().map(at).collect();
        assert_eq!(landing_px(&exact, &px, 1), Some((0.0, 0.0)), "ends swapped still land");
        assert_eq!(landing_px(&kp[..2], &px, 1), None, "fewer than three keypoints");
        let off = [at([13.0, 24.0]), at(px[1]), at(px[2])];
        let (h, a) = landing_px(&off, &px, 1).unwrap();
        assert!((h - 5.0).abs() < 1e-9 && a.abs() < 1e-9, "handle 5 px off: {h}, axis {a}");
    }
}
