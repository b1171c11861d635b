//! The image encoder of [`PriorNet`] for inference, in plain Rust: the same bytes on every
//! x86-64 host (issue #33).
//!
//! libtorch picks its CPU kernels by instruction set (AVX2, AVX-512) and oneDNN its
//! convolution blocking by the host's caches, so the last bits of z_im differed between hosts,
//! a candidate's argmax flipped and a long session diverged. Here every output element is its
//! bias plus one fused multiply-add per tap in one fixed order (input channel, kernel row,
//! kernel column); vectors run across output pixels only, which leaves each element's
//! arithmetic alone; IEEE-754 fma is exactly rounded, so AVX2 + FMA lanes and the portable
//! `mul_add` give the same bits; the rest is f64 in fixed order with the `libm` crate's exp and
//! ln, not the host's libm (glibc picks FMA variants by CPU). Training stays on libtorch.

use super::network::{IMAGE_COLS, IMAGE_ROWS, PriorNet, to_f32_vec, to_f64_vec};
use rayon::prelude::*;
use tch::nn::{Conv2D, Linear};

/// One convolution's weights (out × in × k × k, row-major) and biases.
#[derive(Debug, Clone)]
struct Conv {
    w: Vec<f32>,
    b: Vec<f32>,
    inputs: usize,
    outputs: usize,
    k: usize,
}

impl Conv {
    fn from_tch(c: &Conv2D) -> Result<Self, tch::TchError> {
        let size = c.ws.size();
        let w = to_f32_vec(&c.ws)?;
        let b = match &c.bs {
            Some(b) => to_f32_vec(b)?,
            None => vec![0.0; size[0] as usize],
        };
        Ok(Conv { w, b, outputs: size[0] as usize, inputs: size[1] as usize, k: size[2] as usize })
    }

    /// A "valid" convolution of replication-padded planes (inputs × (h + k − 1) rows of
    /// `stride` ≥ w + k − 1 + [`TILE`] columns) into outputs × h × w, [`BLOCK`] output channels
    /// per task. Every output element is its bias, then its taps in (input, row, column) order,
    /// whatever the CPU, vector width or thread count.
    fn apply(&self, padded: &[f32], h: usize, w: usize, stride: usize) -> Vec<f32> {
        let mut out = vec![0f32; self.outputs * h * w];
        out.par_chunks_mut(BLOCK * h * w).enumerate().for_each(|(b, dst)| {
            let weights = self.block_weights(b * BLOCK);
            #[cfg(target_arch = "x86_64")]
            if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
                // SAFETY: the CPU supports AVX2 and FMA (checked above).
                return unsafe { block_avx2(&weights, padded, (h, w, stride, self.k, self.inputs), dst) };
            }
            block(&weights, padded, (h, w, stride, self.k, self.inputs), dst)
        });
        out
    }

    /// Output channels o0 … o0 + BLOCK − 1's weights and biases as [`block`] reads them:
    /// (input, row, column, channel), then the biases; channels past the last are zero.
    fn block_weights(&self, o0: usize) -> Vec<f32> {
        let n = self.inputs * self.k * self.k;
        let mut out = vec![0f32; (n + 1) * BLOCK];
        for c in 0..BLOCK.min(self.outputs - o0) {
            for t in 0..n {
                out[t * BLOCK + c] = self.w[(o0 + c) * n + t];
            }
            out[n * BLOCK + c] = self.b[o0 + c];
        }
        out
    }
}

/// (h, w, row stride, kernel size, input channels) of one convolution.
type Shape = (usize, usize, usize, usize, usize);

/// [`block`] with AVX2 + FMA intrinsics: each lane is the same fused multiply-add, in the same
/// order, as the portable loop's `mul_add` (IEEE-754 fma is exactly rounded), so the bits are
/// the same.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn block_avx2(weights: &[f32], padded: &[f32], (h, w, stride, k, inputs): Shape, dst: &mut [f32]) {
    use std::arch::x86_64::*;
    const _: () = assert!(TILE == 16 && BLOCK == 4);
    let n_out = dst.len() / (h * w);
    let plane = (h + k - 1) * stride;
    let bias = &weights[inputs * k * k * BLOCK..][..BLOCK];
    for y in 0..h {
        for x0 in (0..w).step_by(TILE) {
            let mut acc = [_mm256_setzero_ps(); 2 * BLOCK];
            for (c, b) in bias.iter().enumerate() {
                (acc[2 * c], acc[2 * c + 1]) = (_mm256_set1_ps(*b), _mm256_set1_ps(*b));
            }
            for i in 0..inputs {
                for ky in 0..k {
                    let row = &padded[i * plane + (y + ky) * stride + x0..][..k - 1 + TILE];
                    let taps = &weights[(i * k + ky) * k * BLOCK..][..k * BLOCK];
                    for (kx, wt) in taps.chunks_exact(BLOCK).enumerate() {
                        let src = &row[kx..kx + TILE];
                        // SAFETY: `src` holds 16 floats (sliced above); unaligned loads.
                        let (s0, s1) = unsafe { (_mm256_loadu_ps(src.as_ptr()), _mm256_loadu_ps(src.as_ptr().add(8))) };
                        for c in 0..BLOCK {
                            let wc = _mm256_set1_ps(wt[c]);
                            acc[2 * c] = _mm256_fmadd_ps(wc, s0, acc[2 * c]);
                            acc[2 * c + 1] = _mm256_fmadd_ps(wc, s1, acc[2 * c + 1]);
                        }
                    }
                }
            }
            let n = TILE.min(w - x0);
            for c in 0..n_out.min(BLOCK) {
                let mut lanes = [0f32; TILE];
                // SAFETY: `lanes` holds 16 floats.
                unsafe {
                    _mm256_storeu_ps(lanes.as_mut_ptr(), acc[2 * c]);
                    _mm256_storeu_ps(lanes.as_mut_ptr().add(8), acc[2 * c + 1]);
                }
                dst[c * h * w + y * w + x0..][..n].copy_from_slice(&lanes[..n]);
            }
        }
    }
}

/// [`BLOCK`] output channels on tiles of [`TILE`] pixels of one row, each accumulator its bias
/// then one fused multiply-add per tap; lanes past the row's end read the zero slack and are
/// dropped, and so are the channels `dst` has no room for. (Portable and exact on any CPU:
/// `mul_add` is the libm fma where the CPU has none, slow but the same bits.)
fn block(weights: &[f32], padded: &[f32], (h, w, stride, k, inputs): Shape, dst: &mut [f32]) {
    let n_out = dst.len() / (h * w);
    let plane = (h + k - 1) * stride;
    let bias: &[f32; BLOCK] = weights[inputs * k * k * BLOCK..].try_into().expect("biases");
    for y in 0..h {
        for x0 in (0..w).step_by(TILE) {
            let mut acc = bias.map(|b| [b; TILE]);
            for i in 0..inputs {
                for ky in 0..k {
                    let row = &padded[i * plane + (y + ky) * stride + x0..][..k - 1 + TILE];
                    let taps = &weights[(i * k + ky) * k * BLOCK..][..k * BLOCK];
                    for (kx, wt) in taps.chunks_exact(BLOCK).enumerate() {
                        let src: &[f32; TILE] = row[kx..kx + TILE].try_into().expect("tile");
                        let wt: &[f32; BLOCK] = wt.try_into().expect("taps");
                        for c in 0..BLOCK {
                            for j in 0..TILE {
                                acc[c][j] = wt[c].mul_add(src[j], acc[c][j]);
                            }
                        }
                    }
                }
            }
            let n = TILE.min(w - x0);
            for (c, a) in acc.iter().enumerate().take(n_out) {
                dst[c * h * w + y * w + x0..][..n].copy_from_slice(&a[..n]);
            }
        }
    }
}

/// Output pixels per register tile, and output channels per task.
const TILE: usize = 16;
const BLOCK: usize = 4;

/// A linear layer y = W x + b in f64 (row-major W, out × in).
#[derive(Debug, Clone)]
struct Affine {
    w: Vec<f64>,
    b: Vec<f64>,
    inputs: usize,
}

impl Affine {
    fn from_tch(l: &Linear) -> Result<Self, tch::TchError> {
        let inputs = l.ws.size()[1] as usize;
        let w = to_f64_vec(&l.ws)?;
        let b = match &l.bs {
            Some(b) => to_f64_vec(b)?,
            None => vec![0.0; w.len() / inputs],
        };
        Ok(Affine { w, b, inputs })
    }

    fn apply(&self, x: &[f64]) -> Vec<f64> {
        let mut y = self.b.clone();
        for (o, yo) in y.iter_mut().enumerate() {
            for (wi, xi) in self.w[o * self.inputs..(o + 1) * self.inputs].iter().zip(x) {
                *yo += wi * xi;
            }
        }
        y
    }
}

/// What the encoder gives for one image.
#[derive(Debug, Clone, PartialEq)]
pub struct Encoding {
    /// z_im (2h).
    pub z: Vec<f64>,
    /// The spatial-softmax keypoints in [−1, 1], (x, y).
    pub keypoints: Vec<[f64; 2]>,
    /// Each keypoint's attention entropy over log(H·W): 1 uniform, 0 one pixel.
    pub entropy: Vec<f64>,
}

/// The encoder's weights, read once from a network.
#[derive(Debug, Clone)]
pub struct ImageEncoder {
    conv1: Conv,
    conv2: Conv,
    temperature: f64,
    scale: Affine,
    image_fc: Affine,
    /// `network.keypoint_presence`: each map's peak → a term of z_im.
    presence: Option<Affine>,
    pool: usize,
    blind: bool,
}

impl ImageEncoder {
    /// The reference's encoder (any pooling and width, with or without the maps' peaks);
    /// refused for `network.residual_blocks`, which [`NetworkPrior::new`](super::NetworkPrior::new)
    /// encodes with libtorch instead.
    pub fn new(net: &PriorNet) -> Result<Self, tch::TchError> {
        if net.residual_blocks() > 0 {
            return Err(tch::TchError::Kind(
                "the plain-Rust encoder implements the reference's two convolutions, not network.residual_blocks".into(),
            ));
        }
        let parts = net.image_module();
        Ok(ImageEncoder {
            conv1: Conv::from_tch(parts.conv1)?,
            conv2: Conv::from_tch(parts.conv2)?,
            temperature: net.temperature()?,
            scale: Affine::from_tch(parts.scale)?,
            image_fc: Affine::from_tch(parts.image_fc)?,
            presence: parts.presence.map(Affine::from_tch).transpose()?,
            pool: net.image_pool.max(1) as usize,
            blind: net.blind,
        })
    }

    /// Encodes one normalised image (3 × rows × cols, rows ≥ [`IMAGE_ROWS`], cols ≥
    /// [`IMAGE_COLS`]; the network reads rows 1..IMAGE_ROWS and columns 1..IMAGE_COLS, as
    /// [`PriorNet::encode_images`] does). None if the image is smaller.
    pub fn encode(&self, image: &[f32], rows: usize, cols: usize) -> Option<Encoding> {
        let (h, w) = (IMAGE_ROWS as usize - 1, IMAGE_COLS as usize - 1);
        if rows < h + 1 || cols < w + 1 || image.len() != 3 * rows * cols {
            return None;
        }
        let mut x = vec![0f32; 3 * h * w];
        if !self.blind {
            for c in 0..3 {
                for y in 0..h {
                    let src = &image[(c * rows + y + 1) * cols + 1..][..w];
                    x[(c * h + y) * w..][..w].copy_from_slice(src);
                }
            }
        }
        let (x, h, w) = average_pool(&x, 3, h, w, self.pool);
        let pad = (self.conv1.k - 1) / 2;
        let stride = w + 2 * pad + TILE;
        let x: Vec<f32> =
            self.conv1.apply(&replication_pad(&x, 3, h, w, pad, stride), h, w, stride).into_iter().map(|v| v.max(0.0)).collect();
        let x = self.conv2.apply(&replication_pad(&x, self.conv1.outputs, h, w, pad, stride), h, w, stride);
        Some(self.spatial_softmax(&x, h, w))
    }

    /// Keypoints as expected pixel positions under softmax(feature / temperature), then the
    /// shared Linear(2→2) and fc2, in f64; plus, with the maps' peaks, their layer on each map's
    /// maximum (exact in any order).
    fn spatial_softmax(&self, x: &[f32], h: usize, w: usize) -> Encoding {
        let grid = |i: usize, n: usize| if n > 1 { -1.0 + 2.0 * i as f64 / (n - 1) as f64 } else { -1.0 };
        let channels = x.len() / (h * w);
        let mut keypoints = Vec::with_capacity(channels);
        let mut entropy = Vec::with_capacity(channels);
        let mut p = vec![0f64; h * w];
        for plane in x.chunks_exact(h * w) {
            let logits = plane.iter().map(|&v| v as f64 / self.temperature);
            let top = logits.clone().fold(f64::NEG_INFINITY, f64::max);
            let mut total = 0.0;
            for (pi, l) in p.iter_mut().zip(logits) {
                *pi = libm::exp(l - top);
                total += *pi;
            }
            // −Σ p ln p with ln p = (l − top) − ln Σ: one logarithm per channel.
            let (mut kx, mut ky, mut shifted) = (0.0, 0.0, 0.0);
            for (j, (pi, l)) in p.iter_mut().zip(plane).enumerate() {
                *pi /= total;
                kx += *pi * grid(j % w, w);
                ky += *pi * grid(j / w, h);
                shifted += *pi * (*l as f64 / self.temperature - top);
            }
            keypoints.push([kx, ky]);
            entropy.push((libm::log(total) - shifted) / libm::log((h * w) as f64));
        }
        let scaled: Vec<f64> = keypoints.iter().flat_map(|k| self.scale.apply(k)).collect();
        let mut z = self.image_fc.apply(&scaled);
        if let Some(presence) = &self.presence {
            let peaks: Vec<f64> = x.chunks_exact(h * w).map(|p| p.iter().copied().fold(f32::NEG_INFINITY, f32::max) as f64).collect();
            z.iter_mut().zip(presence.apply(&peaks)).for_each(|(zi, pi)| *zi += pi);
        }
        Encoding { z, keypoints, entropy }
    }
}

/// libtorch's `avg_pool2d(k, stride k, padding 0, ceil_mode, count_include_pad)`: the last
/// window may be partial and is divided by the pixels it covers.
fn average_pool(x: &[f32], channels: usize, h: usize, w: usize, k: usize) -> (Vec<f32>, usize, usize) {
    if k == 1 {
        return (x.to_vec(), h, w);
    }
    let (oh, ow) = (h.div_ceil(k), w.div_ceil(k));
    let mut out = vec![0f32; channels * oh * ow];
    for c in 0..channels {
        for oy in 0..oh {
            for ox in 0..ow {
                let (ys, xs) = (oy * k..(oy * k + k).min(h), ox * k..(ox * k + k).min(w));
                let n = (ys.len() * xs.len()) as f32;
                let mut s = 0f32;
                for y in ys {
                    for xx in xs.clone() {
                        s += x[(c * h + y) * w + xx];
                    }
                }
                out[(c * oh + oy) * ow + ox] = s / n;
            }
        }
    }
    (out, oh, ow)
}

/// Each plane (h × w) padded by `pad` pixels that repeat its edge, in rows of `stride` ≥
/// w + 2·pad columns (the rest zeros: the slack the last tile of a row reads).
fn replication_pad(x: &[f32], channels: usize, h: usize, w: usize, pad: usize, stride: usize) -> Vec<f32> {
    let ph = h + 2 * pad;
    let mut out = vec![0f32; channels * ph * stride];
    for c in 0..channels {
        for y in 0..ph {
            let sy = y.saturating_sub(pad).min(h - 1);
            for xx in 0..w + 2 * pad {
                let sx = xx.saturating_sub(pad).min(w - 1);
                out[(c * ph + y) * stride + xx] = x[(c * h + sy) * w + sx];
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{ActionBounds, ActionFeatures, Conditioning};
    use crate::prior::network::{Architecture, image_tensor};
    use crate::raster::RgbImage;
    use tch::Device;

    fn image(seed: usize) -> RgbImage {
        let (rows, cols) = (IMAGE_ROWS as usize, IMAGE_COLS as usize);
        let data = (0..rows * cols * 3).map(|i| ((i * 37 + seed * 101) % 251) as u8).collect();
        RgbImage { width: cols as u32, height: rows as u32, data }
    }

    fn net(pool: i64, blind: bool) -> PriorNet {
        net_with(pool, blind, false)
    }

    fn net_with(pool: i64, blind: bool, presence: bool) -> PriorNet {
        tch::manual_seed(7);
        let arch = Architecture {
            hidden: 16,
            kernel: 7,
            initial_temperature: 0.37,
            features: ActionFeatures::Raw,
            conditioning: Conditioning::Concat,
            image_pool: pool,
            blind,
            residual_blocks: 0,
            width: 16,
            presence,
        };
        PriorNet::build(Device::Cpu, &arch, &ActionBounds::default())
    }

    #[test]
    fn the_rust_encoder_equals_libtorchs_within_float_rounding() {
        let cam = crate::config::CameraConfig::default();
        for (pool, blind, presence) in [(1, false, false), (2, false, false), (3, false, false), (1, true, false), (2, false, true)] {
            let n = net_with(pool, blind, presence);
            let enc = ImageEncoder::new(&n).unwrap();
            for seed in 0..2 {
                let t = image_tensor(&image(seed), &cam);
                let data = Vec::<f32>::try_from(t.flatten(0, -1)).unwrap();
                let got = enc.encode(&data, IMAGE_ROWS as usize, IMAGE_COLS as usize).unwrap();
                let (z, kp, ent) = tch::no_grad(|| n.encode_images_with_entropy(&t.unsqueeze(0)));
                let close = |a: &[f64], b: &[f64], tol: f64| a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol * (1.0 + y.abs()));
                let want_kp = to_f64_vec(&kp).unwrap();
                let got_kp: Vec<f64> = got.keypoints.iter().flatten().copied().collect();
                assert!(close(&got.z, &to_f64_vec(&z).unwrap(), 1e-5), "pool {pool} blind {blind} presence {presence}: z");
                assert!(close(&got_kp, &want_kp, 1e-5), "pool {pool}: keypoints {got_kp:?} vs {want_kp:?}");
                assert!(close(&got.entropy, &to_f64_vec(&ent).unwrap(), 1e-5), "pool {pool}: entropy");
            }
        }
    }

    /// The host without AVX2 + FMA runs the portable loop: the same bits as the vector kernel,
    /// for a full block of channels and a partial one.
    #[test]
    #[cfg(target_arch = "x86_64")]
    fn the_portable_and_the_vector_convolution_give_the_same_bits() {
        if !(std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")) {
            return;
        }
        let (h, w, k, inputs) = (9, 37, 7, 5);
        let stride = w + k - 1 + TILE;
        let mut x = 0.3f32;
        let mut next = || {
            x = (x * 3.7 + 0.11).fract();
            x - 0.5
        };
        let conv =
            Conv { w: (0..6 * inputs * k * k).map(|_| next()).collect(), b: (0..6).map(|_| next()).collect(), inputs, outputs: 6, k };
        let padded: Vec<f32> = (0..inputs * (h + k - 1) * stride).map(|_| next()).collect();
        for o0 in [0, 4] {
            let weights = conv.block_weights(o0);
            let n = BLOCK.min(conv.outputs - o0);
            let (mut a, mut b) = (vec![0f32; n * h * w], vec![0f32; n * h * w]);
            block(&weights, &padded, (h, w, stride, k, inputs), &mut a);
            // SAFETY: checked above.
            unsafe { block_avx2(&weights, &padded, (h, w, stride, k, inputs), &mut b) };
            assert_eq!(a.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), b.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
        }
    }

    #[test]
    fn the_encoding_repeats_to_the_bit_and_refuses_a_small_image() {
        let n = net(1, false);
        let enc = ImageEncoder::new(&n).unwrap();
        let t = image_tensor(&image(3), &crate::config::CameraConfig::default());
        let data = Vec::<f32>::try_from(t.flatten(0, -1)).unwrap();
        let (r, c) = (IMAGE_ROWS as usize, IMAGE_COLS as usize);
        let a = enc.encode(&data, r, c).unwrap();
        // Another thread count changes who computes each channel, not how.
        let pool = rayon::ThreadPoolBuilder::new().num_threads(5).build().unwrap();
        let b = pool.install(|| enc.encode(&data, r, c).unwrap());
        assert_eq!(a.z.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), b.z.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
        assert!(enc.encode(&data[..data.len() - 3], r, c).is_none());
        assert!(enc.encode(&data[..3 * (r - 1) * c], r - 1, c).is_none());
    }
}
