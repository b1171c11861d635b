//! Image-only augmentation of training batches (named options, off by default): a random shift
//! of a few pixels (DrQ, Kostrikov et al. 2021) and colour jitter (RAD, Laskin et al. 2020),
//! drawn per image and batch after the board symmetry, the actions unchanged. Unlike the exact
//! symmetries these are approximations the network is asked to ignore: the realistic style's
//! camera jitter and lighting already vary the image that much between mechanisms.

use crate::config::TrainingConfig;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use tch::Tensor;

/// `training.shift_px` and `training.colour_jitter`, when either is on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImageJitter {
    shift_px: i64,
    colour: f64,
}

impl ImageJitter {
    pub fn of(t: &TrainingConfig) -> Option<Self> {
        (t.shift_px > 0 || t.colour_jitter > 0.0).then_some(ImageJitter { shift_px: t.shift_px as i64, colour: t.colour_jitter })
    }

    /// `images` (B × 3 × H × W, normalised) with each image shifted and jittered on its own.
    pub fn apply(&self, images: &Tensor, rng: &mut ChaCha8Rng) -> Tensor {
        self.apply_with_shifts(images, rng).0
    }

    /// [`Self::apply`] and how far each image's content moved, (Δcol, Δrow) pixels (what the
    /// keypoint targets must follow).
    pub fn apply_with_shifts(&self, images: &Tensor, rng: &mut ChaCha8Rng) -> (Tensor, Vec<(i64, i64)>) {
        let (b, _, h, w) = images.size4().expect("a batch of images");
        let k = self.shift_px;
        let padded = if k > 0 { images.replication_pad2d([k, k, k, k]) } else { images.shallow_clone() };
        let mut shifts = Vec::with_capacity(b as usize);
        let out: Vec<Tensor> = (0..b)
            .map(|i| {
                let (dy, dx) = (rng.random_range(0..=2 * k), rng.random_range(0..=2 * k));
                // Output pixel (r, c) is input pixel (r + dy − k, c + dx − k).
                shifts.push((k - dx, k - dy));
                let img = padded.get(i).narrow(1, dy, h).narrow(2, dx, w);
                if self.colour == 0.0 {
                    return img;
                }
                let draw = |rng: &mut ChaCha8Rng, centre: f64| -> Vec<f32> {
                    (0..3).map(|_| (centre + rng.random_range(-self.colour..=self.colour)) as f32).collect()
                };
                let (gain, offset) = (draw(rng, 1.0), draw(rng, 0.0));
                let column = |v: Vec<f32>| Tensor::from_slice(&v).reshape([3, 1, 1]).to_device(images.device());
                img * column(gain) + column(offset)
            })
            .collect();
        (Tensor::stack(&out, 0), shifts)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use tch::{Device, Kind};

    fn jitter(shift_px: u32, colour_jitter: f64) -> Option<ImageJitter> {
        ImageJitter::of(&TrainingConfig { shift_px, colour_jitter, ..Default::default() })
    }

    /// The reported shift is where the content went: a lone bright pixel moves by it.
    #[test]
    fn the_reported_shift_is_the_contents_motion() {
        let images = Tensor::zeros([3, 3, 12, 10], (Kind::Float, Device::Cpu));
        let _ = images.narrow(2, 6, 1).narrow(3, 5, 1).fill_(1.0);
        let (shifted, shifts) = jitter(2, 0.0).unwrap().apply_with_shifts(&images, &mut ChaCha8Rng::seed_from_u64(3));
        assert_eq!(shifts.len(), 3);
        assert!(shifts.iter().any(|&s| s != (0, 0)), "some image moved: {shifts:?}");
        for (i, &(dc, dr)) in shifts.iter().enumerate() {
            let at = shifted.get(i as i64).get(0).argmax(None, false).int64_value(&[]);
            assert_eq!((at / 10, at % 10), (6 + dr, 5 + dc), "image {i}, shift {:?}", (dc, dr));
        }
    }

    /// Off by default; a shift moves the content by at most k pixels (a shifted interior pixel
    /// is some pixel of the original within k), colour jitter is a per-channel affine map.
    #[test]
    fn shifts_and_colour_jitter_do_what_they_say() {
        assert_eq!(jitter(0, 0.0), None);
        let images = Tensor::rand([2, 3, 12, 10], (Kind::Float, Device::Cpu));
        let shifted = jitter(2, 0.0).unwrap().apply(&images, &mut ChaCha8Rng::seed_from_u64(1));
        assert_eq!(shifted.size(), images.size());
        let (a, s) = (images.get(0), shifted.get(0));
        let found = |r: i64, c: i64| {
            let v = s.double_value(&[0, r, c]);
            (-2..=2).any(|dr| (-2..=2).any(|dc| (a.double_value(&[0, r + dr, c + dc]) - v).abs() < 1e-7))
        };
        assert!((2..10).all(|r| (2..8).all(|c| found(r, c))), "every interior pixel comes from within 2 px");
        let jittered = jitter(0, 0.3).unwrap().apply(&images, &mut ChaCha8Rng::seed_from_u64(1));
        for ch in 0..3 {
            // x' = g x + o on every pixel of a channel: two pixels fix g and o, the rest follow.
            let (x, y) = (images.get(0).get(ch).flatten(0, -1), jittered.get(0).get(ch).flatten(0, -1));
            let (x0, x1, y0, y1) = (x.double_value(&[0]), x.double_value(&[1]), y.double_value(&[0]), y.double_value(&[1]));
            let g = (y1 - y0) / (x1 - x0);
            assert!((0.7..=1.3).contains(&g), "gain {g}");
            let predicted = &x * g + (y0 - g * x0);
            assert!((predicted - &y).abs().max().double_value(&[]) < 1e-4, "channel {ch}: an affine map");
        }
        let again = jitter(0, 0.3).unwrap().apply(&images, &mut ChaCha8Rng::seed_from_u64(1));
        assert_eq!(again, jittered, "the same stream, the same jitter");
    }
}
