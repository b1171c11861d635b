//! The CPP reward network f_NN(image, action) of spec §9, in tch.
//!
//! Image encoder: replication pad 3 + 7×7 conv (3→h), ReLU, pad 3 + 7×7 conv (h→h), spatial
//! softmax with a learnable temperature, a shared Linear(2→2) on the keypoints, Linear(2h→2h).
//! Action encoder per policy type: Linear(n→2h), ReLU, Linear(2h→2h). Head on [z_a, z_im]:
//! Linear(4h→4h), ReLU, Linear(4h→2h), ReLU, Linear(2h→1). The reference's unused fc3 / fc4
//! layers are left out (24,600 parameters at h = 16 instead of 25,928).

use super::features;
use crate::action::PolicyType;
use crate::config::{ActionBounds, ActionFeatures, CameraConfig, Conditioning, NetworkConfig};
use crate::raster::RgbImage;
use tch::nn::{self, Module};
use tch::{Device, Kind, Tensor};

/// libtorch's one global generator, which every parameter initialisation draws from: a
/// training holds it from seeding to its last initial draw, and a checkpoint's load around the
/// build whose draws it overwrites, so that work side by side (the protocol's `model_workers`,
/// `training_workers`) draws exactly as alone.
pub(crate) fn torch_generator() -> std::sync::MutexGuard<'static, ()> {
    static GENERATOR: std::sync::Mutex<()> = std::sync::Mutex::new(());
    GENERATOR.lock().unwrap_or_else(|e| e.into_inner())
}

pub struct PriorNet {
    pub vs: nn::VarStore,
    pub hidden: i64,
    conv1: nn::Conv2D,
    conv2: nn::Conv2D,
    temperature: Tensor,
    scale: nn::Linear,
    image_fc: nn::Linear,
    encoders: [(nn::Linear, nn::Linear); 2],
    fc1: nn::Linear,
    fc2: nn::Linear,
    fc5: nn::Linear,
    /// Per policy type (mid, half-width) of the action normalisation, when on.
    action_affine: Option<[(Vec<f64>, Vec<f64>); 2]>,
    /// FiLM conditioning (`network.conditioning = film`): z_im → (γ, β), 2h each.
    film: Option<nn::Linear>,
    pub features: ActionFeatures,
    /// The bounds the seam-free features scale by.
    pub feature_bounds: ActionBounds,
    /// Average-pooling factor of the image before conv1 (1: none, the reference).
    pub image_pool: i64,
    /// `network.blind`: the no-image control.
    pub blind: bool,
    /// The kernel `pretrain-kernel` fitted with this network as the mean (the pre-trained GP).
    pub pretrained_kernel: Option<crate::gp::PretrainedKernel>,
    /// `network.residual_blocks` > 0: the first convolution's normalisation and the blocks.
    trunk: Option<ResidualTrunk>,
    /// `network.keypoint_presence`: each keypoint map's peak (h) → a term of z_im (2h).
    presence_fc: Option<nn::Linear>,
}

/// The deeper encoder's middle (`network.residual_blocks`): group-normalise conv1's output,
/// then blocks of x + GN(conv(ReLU(GN(conv(x))))), each followed by a ReLU.
struct ResidualTrunk {
    stem_norm: nn::GroupNorm,
    blocks: Vec<[(nn::Conv2D, nn::GroupNorm); 2]>,
}

impl ResidualTrunk {
    fn new(img: &nn::Path, width: i64, blocks: usize) -> Self {
        // Groups of 4 channels where the width allows (GroupNorm needs a divisor).
        let groups = if width % 4 == 0 { width / 4 } else { 1 };
        let norm = |p: nn::Path| nn::group_norm(p, groups, width, Default::default());
        let conv = nn::ConvConfig { padding: 0, ..Default::default() };
        let blocks = (0..blocks)
            .map(|b| {
                let p = img / format!("block{b}");
                [0, 1].map(|k| (nn::conv2d(&p / format!("conv{k}"), width, width, 3, conv), norm(&p / format!("norm{k}"))))
            })
            .collect();
        ResidualTrunk { stem_norm: norm(img / "norm1"), blocks }
    }

    /// The trunk on conv1's output (before its ReLU).
    fn forward(&self, x: &Tensor) -> Tensor {
        let mut x = self.stem_norm.forward(x).relu();
        for [(c0, n0), (c1, n1)] in &self.blocks {
            let y = n0.forward(&c0.forward(&x.replication_pad2d([1, 1, 1, 1]))).relu();
            let y = n1.forward(&c1.forward(&y.replication_pad2d([1, 1, 1, 1])));
            x = (x + y).relu();
        }
        x
    }
}

/// Borrowed layers of the image encoder (§9.1).
pub(super) struct ImageModule<'a> {
    pub conv1: &'a nn::Conv2D,
    pub conv2: &'a nn::Conv2D,
    pub scale: &'a nn::Linear,
    pub image_fc: &'a nn::Linear,
    /// `network.keypoint_presence`'s layer.
    pub presence: Option<&'a nn::Linear>,
}

/// The network's shape: the reference's, or with the named improvements.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Architecture {
    pub hidden: i64,
    pub kernel: i64,
    pub initial_temperature: f64,
    pub features: ActionFeatures,
    pub conditioning: Conditioning,
    /// `network.image_pool` (1: the reference).
    pub image_pool: i64,
    /// `network.blind`: every image replaced by a constant one.
    pub blind: bool,
    /// `network.residual_blocks` (0: the reference).
    pub residual_blocks: usize,
    /// The trunk's channels (`network.encoder_width`; the reference: `hidden`).
    pub width: i64,
    /// `network.keypoint_presence` (off: the reference).
    pub presence: bool,
}

impl Architecture {
    pub fn from_config(n: &NetworkConfig) -> Self {
        Architecture {
            hidden: n.hidden,
            kernel: n.kernel_size,
            initial_temperature: n.initial_temperature,
            features: n.action_features,
            conditioning: n.conditioning,
            image_pool: n.image_pool,
            blind: n.blind,
            residual_blocks: n.residual_blocks,
            width: n.encoder_width.unwrap_or(n.hidden),
            presence: n.keypoint_presence,
        }
    }
}

impl Architecture {
    /// The encoder's convolution multiply-adds per (pooled) pixel: conv1 (3 → width, k × k),
    /// the residual blocks (two 3 × 3, width → width, each) and conv2 (width → hidden, k × k).
    pub fn encoder_macs_per_pixel(&self) -> i64 {
        let k2 = self.kernel * self.kernel;
        3 * self.width * k2 + 2 * 9 * self.width * self.width * self.residual_blocks as i64 + self.width * self.hidden * k2
    }
}

/// Image size the network expects (rows, columns), before its first-row/column crop.
pub const IMAGE_ROWS: i64 = 118;
pub const IMAGE_COLS: i64 = 116;

impl std::fmt::Debug for PriorNet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "PriorNet {{ hidden: {}, parameters: {} }}", self.hidden, self.parameter_count())
    }
}

impl PriorNet {
    /// The reference network (§9).
    pub fn new(device: Device, hidden: i64, kernel: i64, initial_temperature: f64) -> Self {
        let arch = Architecture {
            hidden,
            kernel,
            initial_temperature,
            features: ActionFeatures::Raw,
            conditioning: Conditioning::Concat,
            image_pool: 1,
            blind: false,
            residual_blocks: 0,
            width: hidden,
            presence: false,
        };
        Self::build(device, &arch, &ActionBounds::default())
    }

    /// Any architecture; parameters are created in the reference's order, then the additions.
    /// Their initial values are drawn from libtorch's global generator: see [`torch_generator`].
    pub fn build(device: Device, arch: &Architecture, bounds: &ActionBounds) -> Self {
        let Architecture { hidden, kernel, initial_temperature, .. } = *arch;
        let vs = nn::VarStore::new(device);
        let root = vs.root();
        let img = &root / "image_module";
        let conv = nn::ConvConfig { padding: 0, ..Default::default() };
        let width = arch.width;
        let conv1 = nn::conv2d(&img / "conv1", 3, width, kernel, conv);
        let conv2 = nn::conv2d(&img / "conv2", width, hidden, kernel, conv);
        let temperature = img.var("temp", &[1], nn::Init::Const(initial_temperature));
        let scale = nn::linear(&img / "scale", 2, 2, Default::default());
        let image_fc = nn::linear(&img / "fc2", 2 * hidden, 2 * hidden, Default::default());
        let pol = &root / "policy_modules";
        let enc = |name: &str, n: i64| {
            let p = &pol / name / "model";
            (nn::linear(&p / "0", n, 2 * hidden, Default::default()), nn::linear(&p / "2", 2 * hidden, 2 * hidden, Default::default()))
        };
        let encoders = [
            enc("Prismatic", features::dim(arch.features, PolicyType::Prismatic) as i64),
            enc("Revolute", features::dim(arch.features, PolicyType::Revolute) as i64),
        ];
        let fc1 = nn::linear(&root / "fc1", 4 * hidden, 4 * hidden, Default::default());
        let fc2 = nn::linear(&root / "fc2", 4 * hidden, 2 * hidden, Default::default());
        let fc5 = nn::linear(&root / "fc5", 2 * hidden, 1, Default::default());
        let film =
            (arch.conditioning == Conditioning::Film).then(|| nn::linear(&root / "film", 2 * hidden, 4 * hidden, Default::default()));
        // Created last, so that the reference's parameters draw their initial values as before.
        let trunk = (arch.residual_blocks > 0).then(|| ResidualTrunk::new(&img, width, arch.residual_blocks));
        let presence_fc = arch.presence.then(|| nn::linear(&img / "presence", hidden, 2 * hidden, Default::default()));
        PriorNet {
            vs,
            hidden,
            conv1,
            conv2,
            temperature,
            scale,
            image_fc,
            encoders,
            fc1,
            fc2,
            fc5,
            action_affine: None,
            film,
            features: arch.features,
            feature_bounds: bounds.clone(),
            image_pool: arch.image_pool.max(1),
            blind: arch.blind,
            pretrained_kernel: None,
            trunk,
            presence_fc,
        }
    }

    /// `network.keypoint_presence` of this network.
    pub fn keypoint_presence(&self) -> bool {
        self.presence_fc.is_some()
    }

    /// `network.residual_blocks` of this network (0: the reference's encoder).
    pub fn residual_blocks(&self) -> usize {
        self.trunk.as_ref().map_or(0, |t| t.blocks.len())
    }

    /// The encoder trunk's channels (conv1's outputs).
    pub fn encoder_width(&self) -> i64 {
        self.conv1.ws.size()[0]
    }

    pub fn conditioning(&self) -> Conditioning {
        if self.film.is_some() { Conditioning::Film } else { Conditioning::Concat }
    }

    /// The encoder's input for raw actions (N × n): normalised, or the seam-free features
    /// (the same formulas as [`features::apply`], as tensor operations; a test holds them equal).
    fn encoder_input(&self, policy: PolicyType, actions: &Tensor) -> Tensor {
        let col = |i: i64| actions.select(1, i);
        match (self.features, policy) {
            (ActionFeatures::Raw, _) => match &self.action_affine {
                Some(a) => {
                    let (mid, half) = &a[policy.index()];
                    let f = |v: &Vec<f64>| Tensor::from_slice(&v.iter().map(|&x| x as f32).collect::<Vec<_>>()).to_device(actions.device());
                    (actions - f(mid)) / f(half)
                }
                None => actions.shallow_clone(),
            },
            (ActionFeatures::SeamFree, PolicyType::Prismatic) => {
                let b = &self.feature_bounds.prismatic_q;
                let s = b[0].abs().max(b[1].abs());
                let (p, q) = (col(0), col(1));
                Tensor::stack(&[&q * p.cos() / s, -(&q * p.sin()) / s], 1)
            }
            (ActionFeatures::SeamFree, PolicyType::Revolute) => {
                let (r, q) = (self.feature_bounds.revolute_radius, self.feature_bounds.revolute_q);
                let p = col(0);
                let rn = (col(1) - 0.5 * (r[0] + r[1])) / (0.5 * (r[1] - r[0]));
                let qn = (col(2) - 0.5 * (q[0] + q[1])) / (0.5 * (q[1] - q[0]));
                Tensor::stack(&[p.cos(), p.sin(), rn, qn], 1)
            }
        }
    }

    /// Normalises action inputs to [−1, 1] by these bounds (`network.normalise_actions`).
    pub fn set_action_normalisation(&mut self, bounds: &crate::config::ActionBounds) {
        let affine = [PolicyType::Prismatic, PolicyType::Revolute].map(|p| {
            let b = p.bounds(bounds);
            (b.iter().map(|v| 0.5 * (v[0] + v[1])).collect(), b.iter().map(|v| 0.5 * (v[1] - v[0])).collect())
        });
        self.action_affine = Some(affine);
    }

    pub fn action_affine(&self) -> Option<&[(Vec<f64>, Vec<f64>); 2]> {
        self.action_affine.as_ref()
    }

    pub fn set_action_affine(&mut self, affine: Option<[(Vec<f64>, Vec<f64>); 2]>) {
        self.action_affine = affine;
    }

    pub fn parameter_count(&self) -> i64 {
        self.vs.trainable_variables().iter().map(|t| t.numel() as i64).sum()
    }

    /// The spatial softmax's learned temperature (features are divided by it).
    pub fn temperature(&self) -> Result<f64, tch::TchError> {
        Ok(to_f64_vec(&self.temperature)?.first().copied().unwrap_or(f64::NAN))
    }

    /// §9.1: z_im (B × 2h) and the keypoints (B × h × 2, in [−1, 1], (x, y) order).
    pub fn encode_images(&self, images: &Tensor) -> (Tensor, Tensor) {
        let (z, keypoints, _) = self.encode_images_with_entropy(images);
        (z, keypoints)
    }

    /// [`PriorNet::encode_images`] plus each keypoint's spatial-softmax entropy (B × h),
    /// normalised by log(H·W): 1 is a uniform attention map, 0 a single pixel.
    pub fn encode_images_with_entropy(&self, images: &Tensor) -> (Tensor, Tensor, Tensor) {
        let x = images.narrow(2, 1, IMAGE_ROWS - 1).narrow(3, 1, IMAGE_COLS - 1);
        // The no-image control: the same encoder on a blank (normalised-zero) image. Every
        // row's embedding is the same function of the weights, so one blank image is encoded
        // and shared by the batch (the gradient is the same sum, up to rounding order).
        let rows = x.size()[0];
        if self.blind && rows > 1 {
            let (z, keypoints, entropy, _) = self.encode_pixels(x.narrow(0, 0, 1).zeros_like());
            let widen = |t: Tensor| {
                let mut shape = t.size();
                shape[0] = rows;
                t.expand(&shape, false)
            };
            return (widen(z), widen(keypoints), widen(entropy));
        }
        let x = if self.blind { x.zeros_like() } else { x };
        let (z, keypoints, entropy, _) = self.encode_pixels(x);
        (z, keypoints, entropy)
    }

    /// [`PriorNet::encode_images`] plus the spatial softmax's attention maps (B × h × H' × W',
    /// each summing to 1 over the pooled grid), which `training.keypoint_heatmap_px` supervises.
    /// Not for the blind control (its maps are of a blank image).
    pub fn encode_images_with_attention(&self, images: &Tensor) -> (Tensor, Tensor, Tensor) {
        let x = images.narrow(2, 1, IMAGE_ROWS - 1).narrow(3, 1, IMAGE_COLS - 1);
        let (z, keypoints, _, attention) = self.encode_pixels(if self.blind { x.zeros_like() } else { x });
        (z, keypoints, attention)
    }

    /// The encoder on the interior pixels (B × 3 × (H−1) × (W−1)): z, keypoints, entropies and
    /// the attention maps.
    fn encode_pixels(&self, x: Tensor) -> (Tensor, Tensor, Tensor, Tensor) {
        let x = match self.image_pool {
            1 => x,
            k => x.avg_pool2d([k, k], [k, k], [0, 0], true, true, None::<i64>),
        };
        let pad = (self.conv1.ws.size()[2] - 1) / 2;
        let x = self.conv1.forward(&x.replication_pad2d([pad, pad, pad, pad]));
        let x = match &self.trunk {
            Some(trunk) => trunk.forward(&x),
            None => x.relu(),
        };
        let x = self.conv2.forward(&x.replication_pad2d([pad, pad, pad, pad]));
        let (b, c, h, w) = x.size4().expect("4-d features");
        let p = (x.reshape([b, c, h * w]) / &self.temperature).softmax(-1, Kind::Float);
        let dev = x.device();
        let xs = Tensor::linspace(-1.0, 1.0, w, (Kind::Float, dev));
        let ys = Tensor::linspace(-1.0, 1.0, h, (Kind::Float, dev));
        let grid = Tensor::meshgrid_indexing(&[&ys, &xs], "ij");
        let (gy, gx) = (grid[0].reshape([1, 1, h * w]), grid[1].reshape([1, 1, h * w]));
        let kx = (&p * gx).sum_dim_intlist([-1i64].as_slice(), false, Kind::Float);
        let ky = (&p * gy).sum_dim_intlist([-1i64].as_slice(), false, Kind::Float);
        let keypoints = Tensor::stack(&[kx, ky], -1); // B × h × 2
        let z = self.image_fc.forward(&self.scale.forward(&keypoints).reshape([b, 2 * c]));
        let z = match &self.presence_fc {
            Some(fc) => z + fc.forward(&x.amax([2i64, 3].as_slice(), false)),
            None => z,
        };
        let entropy = -(&p * (&p + 1e-12).log()).sum_dim_intlist([-1i64].as_slice(), false, Kind::Float) / ((h * w) as f64).ln();
        (z, keypoints, entropy, p.reshape([b, c, h, w]))
    }

    /// The image module's layers, for the plain-Rust inference encoder.
    pub(super) fn image_module(&self) -> ImageModule<'_> {
        ImageModule {
            conv1: &self.conv1,
            conv2: &self.conv2,
            scale: &self.scale,
            image_fc: &self.image_fc,
            presence: self.presence_fc.as_ref(),
        }
    }

    /// Prediction for actions (N × n) with their image embeddings (N × 2h).
    pub fn head(&self, policy: PolicyType, actions: &Tensor, z_im: &Tensor) -> Tensor {
        self.reward_layer(&self.head_hidden(policy, actions, z_im))
    }

    /// The reward from the head's last hidden layer.
    pub fn reward_layer(&self, hidden: &Tensor) -> Tensor {
        self.fc5.forward(hidden).squeeze_dim(1)
    }

    /// The head's last hidden layer (N × 2h), which the reward layer reads (and, in training,
    /// the displacement loss's layer).
    pub fn head_hidden(&self, policy: PolicyType, actions: &Tensor, z_im: &Tensor) -> Tensor {
        let (l0, l2) = &self.encoders[policy.index()];
        let mut z_a = l2.forward(&l0.forward(&self.encoder_input(policy, actions)).relu());
        if let Some(film) = &self.film {
            let gb = film.forward(z_im);
            let h2 = 2 * self.hidden;
            z_a = z_a * (gb.narrow(1, 0, h2) + 1.0) + gb.narrow(1, h2, h2);
        }
        let x = Tensor::cat(&[z_a, z_im.shallow_clone()], 1);
        let x = self.fc1.forward(&x).relu();
        self.fc2.forward(&x).relu()
    }

    /// Full forward pass, one image per action.
    pub fn forward(&self, policy: PolicyType, actions: &Tensor, images: &Tensor) -> Tensor {
        let (z, _) = self.encode_images(images);
        self.head(policy, actions, &z)
    }

    /// Weights of the action encoders and head as plain arrays, for evaluation without tch.
    pub fn head_weights(&self) -> Result<HeadWeights, tch::TchError> {
        let lin = |l: &nn::Linear| Dense::from_tensors(&l.ws, l.bs.as_ref());
        // The normalisation x' = (x − mid)/half folds into the first encoder layer.
        let first = |k: usize| -> Result<Dense, tch::TchError> {
            let mut d = lin(&self.encoders[k].0)?;
            if let Some(a) = self.action_affine.as_ref().filter(|_| self.features == ActionFeatures::Raw) {
                let (mid, half) = &a[k];
                for o in 0..d.outputs {
                    for i in 0..d.inputs {
                        let w = d.w[o * d.inputs + i] / half[i];
                        d.w[o * d.inputs + i] = w;
                        d.b[o] -= w * mid[i];
                    }
                }
            }
            Ok(d)
        };
        Ok(HeadWeights {
            encoders: [(first(0)?, lin(&self.encoders[0].1)?), (first(1)?, lin(&self.encoders[1].1)?)],
            fc1: lin(&self.fc1)?,
            fc2: lin(&self.fc2)?,
            fc5: lin(&self.fc5)?,
            film: self.film.as_ref().map(lin).transpose()?,
            features: self.features,
            feature_bounds: self.feature_bounds.clone(),
        })
    }
}

/// ImageNet normalisation of an RGB image into a 3 × H × W float tensor (§3.3).
pub fn image_tensor(img: &RgbImage, cam: &CameraConfig) -> Tensor {
    Tensor::from_slice(&normalised_image(img, cam)).reshape([3, img.height as i64, img.width as i64])
}

/// The values of [`image_tensor`], channel-major (3 × H × W).
pub fn normalised_image(img: &RgbImage, cam: &CameraConfig) -> Vec<f32> {
    let mut data = vec![0f32; 3 * img.height as usize * img.width as usize];
    NormTable::new(cam).planes_into(img, &mut data);
    data
}

/// Each channel's 256 normalised values, from the formula's own expression (so the same bits):
/// training converts an image per batch and looks each byte up instead.
pub struct NormTable([[f32; 256]; 3]);

impl NormTable {
    pub fn new(cam: &CameraConfig) -> Self {
        NormTable(std::array::from_fn(|ch| std::array::from_fn(|v| ((v as f64 / 255.0 - cam.norm_mean[ch]) / cam.norm_std[ch]) as f32)))
    }

    #[inline]
    pub fn value(&self, channel: usize, byte: u8) -> f32 {
        self.0[channel][byte as usize]
    }

    /// The image's normalised planes (3 × H × W, channel-major) into `out`, which holds 3·H·W.
    pub fn planes_into(&self, img: &RgbImage, out: &mut [f32]) {
        let n = img.height as usize * img.width as usize;
        for (p, px) in img.data.chunks_exact(3).enumerate() {
            (0..3).for_each(|ch| out[ch * n + p] = self.value(ch, px[ch]));
        }
    }
}

/// A tensor's values as f64, on the CPU (an error, never an empty vector, if libtorch fails).
pub fn to_f64_vec(t: &Tensor) -> Result<Vec<f64>, tch::TchError> {
    Ok(to_f32_vec(t)?.into_iter().map(f64::from).collect())
}

/// A tensor's values as f32, flattened, on the CPU.
pub fn to_f32_vec(t: &Tensor) -> Result<Vec<f32>, tch::TchError> {
    Vec::<f32>::try_from(t.to_kind(Kind::Float).to_device(tch::Device::Cpu).flatten(0, -1))
}

/// A dense layer y = W x + b, row-major W (out × in), as read from the network.
#[derive(Debug, Clone)]
pub struct Dense {
    pub w: Vec<f64>,
    pub b: Vec<f64>,
    pub inputs: usize,
    pub outputs: usize,
}

impl Dense {
    fn from_tensors(w: &Tensor, b: Option<&Tensor>) -> Result<Self, tch::TchError> {
        let size = w.size();
        let (outputs, inputs) = (size[0] as usize, size[1] as usize);
        let w = to_f64_vec(w)?;
        let b = match b {
            Some(b) => to_f64_vec(b)?,
            None => vec![0.0; outputs],
        };
        Ok(Dense { w, b, inputs, outputs })
    }

    fn weight(&self, o: usize, i: usize) -> f64 {
        self.w[o * self.inputs + i]
    }
}

/// The head's weights in plain Rust; [`HeadWeights::for_image`] specialises them to one image.
#[derive(Debug, Clone)]
pub struct HeadWeights {
    pub encoders: [(Dense, Dense); 2],
    pub fc1: Dense,
    pub fc2: Dense,
    pub fc5: Dense,
    pub film: Option<Dense>,
    pub features: ActionFeatures,
    pub feature_bounds: ActionBounds,
}

impl HeadWeights {
    /// The head for one image and policy type. Two exact foldings make it cheap enough to be
    /// called inside every L-BFGS iteration: fc1's image half is constant, so it moves into
    /// the bias; and the action encoder's second layer is linear and feeds fc1's action half
    /// directly, so the two matrices multiply into one (W₁ₐ·W₂, 4h × 2h).
    pub fn for_image(&self, policy: PolicyType, z_im: &[f64]) -> ImageHead {
        let (e0, e2) = &self.encoders[policy.index()];
        // FiLM is constant per image: (1 + γ) ⊙ (W₂ r + b₂) + β scales W₂'s rows.
        let filmed;
        let e2 = match &self.film {
            Some(film) => {
                let gb: Vec<f64> =
                    (0..film.outputs).map(|o| film.b[o] + (0..film.inputs).map(|i| film.weight(o, i) * z_im[i]).sum::<f64>()).collect();
                let mut d = e2.clone();
                for k in 0..d.outputs {
                    let s = 1.0 + gb[k];
                    d.w[k * d.inputs..(k + 1) * d.inputs].iter_mut().for_each(|w| *w *= s);
                    d.b[k] = s * d.b[k] + gb[d.outputs + k];
                }
                filmed = d;
                &filmed
            }
            None => e2,
        };
        let (za, zi) = (e2.outputs, z_im.len());
        debug_assert_eq!(self.fc1.inputs, za + zi);
        let mut w = vec![0.0; self.fc1.outputs * e2.inputs];
        let mut b = self.fc1.b.clone();
        for o in 0..self.fc1.outputs {
            for k in 0..za {
                let w1 = self.fc1.weight(o, k);
                b[o] += w1 * e2.b[k];
                for i in 0..e2.inputs {
                    w[o * e2.inputs + i] += w1 * e2.weight(k, i);
                }
            }
            for (k, z) in z_im.iter().enumerate() {
                b[o] += self.fc1.weight(o, za + k) * z;
            }
        }
        let fc1 = Dense { w, b, inputs: e2.inputs, outputs: self.fc1.outputs };
        ImageHead {
            e0: Columns::from(e0),
            fc1: Columns::from(&fc1),
            fc2: Columns::from(&self.fc2),
            w5: self.fc5.w.clone(),
            b5: self.fc5.b.first().copied().unwrap_or(0.0),
            features: (self.features != ActionFeatures::Raw).then(|| (self.features, policy, self.feature_bounds.clone())),
        }
    }
}

/// A dense layer stored column by column (Wᵀ, in × out): the forward pass adds one column per
/// non-zero input (ReLU zeros are skipped) and the backward pass is one dot product per input.
#[derive(Debug, Clone)]
struct Columns {
    wt: Vec<f64>,
    b: Vec<f64>,
    outputs: usize,
}

impl From<&Dense> for Columns {
    fn from(d: &Dense) -> Self {
        let mut wt = vec![0.0; d.inputs * d.outputs];
        for o in 0..d.outputs {
            for i in 0..d.inputs {
                wt[i * d.outputs + o] = d.weight(o, i);
            }
        }
        Columns { wt, b: d.b.clone(), outputs: d.outputs }
    }
}

impl Columns {
    fn column(&self, i: usize) -> &[f64] {
        &self.wt[i * self.outputs..(i + 1) * self.outputs]
    }

    fn forward(&self, x: &[f64], y: &mut [f64]) {
        y.copy_from_slice(&self.b);
        for (i, &xi) in x.iter().enumerate() {
            if xi != 0.0 {
                // `axpy` subtracts: y −= α·x.
                crate::linalg::axpy(-xi, self.column(i), y);
            }
        }
    }

    /// dx = Wᵀ dy, masked to the inputs that were positive (`mask`, the ReLU'd inputs).
    fn backward_masked(&self, dy: &[f64], mask: &[f64], dx: &mut [f64]) {
        for (i, d) in dx.iter_mut().enumerate() {
            *d = if mask[i] > 0.0 { crate::linalg::dot(self.column(i), dy) } else { 0.0 };
        }
    }
}

/// The head specialised to one image (see [`HeadWeights::for_image`]): prediction and its
/// gradient with respect to the action, with one allocation per call.
#[derive(Debug, Clone)]
pub struct ImageHead {
    e0: Columns,
    fc1: Columns,
    fc2: Columns,
    w5: Vec<f64>,
    b5: f64,
    /// Seam-free features computed from the action first (none: the action is the input).
    features: Option<(ActionFeatures, PolicyType, ActionBounds)>,
}

impl ImageHead {
    /// f(x) and, if `grad` is given, ∂f/∂x.
    pub fn eval(&self, x: &[f64], grad: Option<&mut [f64]>) -> f64 {
        let Some((features, policy, bounds)) = &self.features else { return self.eval_input(x, grad) };
        let m = features::dim(*features, *policy);
        let mut f = vec![0.0; m];
        let Some(g) = grad else {
            features::apply(*features, *policy, bounds, x, &mut f, None);
            return self.eval_input(&f, None);
        };
        let mut jac = vec![0.0; m * x.len()];
        features::apply(*features, *policy, bounds, x, &mut f, Some(&mut jac));
        let mut gf = vec![0.0; m];
        let out = self.eval_input(&f, Some(&mut gf));
        for (i, gi) in g.iter_mut().enumerate() {
            *gi = (0..m).map(|k| gf[k] * jac[k * x.len() + i]).sum();
        }
        out
    }

    /// The head on the encoder's input.
    fn eval_input(&self, x: &[f64], grad: Option<&mut [f64]>) -> f64 {
        let (n0, n1, n2) = (self.e0.outputs, self.fc1.outputs, self.fc2.outputs);
        let mut buf = vec![0.0; 2 * (n0 + n1 + n2)];
        let (r0, rest) = buf.split_at_mut(n0);
        let (h1, rest) = rest.split_at_mut(n1);
        let (h2, rest) = rest.split_at_mut(n2);
        let relu = |v: &mut [f64]| v.iter_mut().for_each(|a| *a = a.max(0.0));
        self.e0.forward(x, r0);
        relu(r0);
        self.fc1.forward(r0, h1);
        relu(h1);
        self.fc2.forward(h1, h2);
        relu(h2);
        let out = self.b5 + crate::linalg::dot(&self.w5, h2);
        if let Some(g) = grad {
            let (d0, rest) = rest.split_at_mut(n0);
            let (d1, d2) = rest.split_at_mut(n1);
            for (k, d) in d2.iter_mut().enumerate() {
                *d = if h2[k] > 0.0 { self.w5[k] } else { 0.0 };
            }
            self.fc2.backward_masked(d2, h1, d1);
            self.fc1.backward_masked(d1, r0, d0);
            for (j, gj) in g.iter_mut().enumerate() {
                *gj = crate::linalg::dot(self.e0.column(j), d0);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A blind network encodes one blank image for the whole batch: the same embedding, and the
    /// same loss gradient (up to rounding order) as encoding a blank image per row.
    #[test]
    fn a_blind_batch_shares_one_blank_encoding() {
        let mut c = crate::config::Config::default();
        c.network.blind = true;
        tch::manual_seed(3);
        let net = PriorNet::build(Device::Cpu, &Architecture::from_config(&c.network), &c.actions);
        let images = Tensor::rand([3, 3, IMAGE_ROWS, IMAGE_COLS], (Kind::Float, Device::Cpu));
        let actions = Tensor::rand([3, 2], (Kind::Float, Device::Cpu));
        let per_row = |shared: bool| {
            let z = if shared {
                net.encode_images(&images).0
            } else {
                let x = images.narrow(2, 1, IMAGE_ROWS - 1).narrow(3, 1, IMAGE_COLS - 1).zeros_like();
                net.encode_pixels(x).0
            };
            let loss = net.head(PolicyType::Prismatic, &actions, &z).square().sum(Kind::Float);
            let grads = Tensor::run_backward(&[loss], &net.vs.trainable_variables(), false, false);
            let grads: Vec<f64> = grads.iter().filter(|g| g.defined()).flat_map(|g| to_f64_vec(g).unwrap()).collect();
            (to_f64_vec(&z).unwrap(), grads)
        };
        let ((z_shared, g_shared), (z_rows, g_rows)) = (per_row(true), per_row(false));
        assert_eq!(z_shared.len(), z_rows.len(), "one embedding per row");
        assert!(!g_rows.is_empty() && g_shared.len() == g_rows.len(), "the encoder has gradients");
        assert!(z_shared.iter().zip(&z_rows).all(|(a, b)| (a - b).abs() < 1e-6), "the same embedding");
        let scale = g_rows.iter().fold(0.0f64, |m, g| m.max(g.abs()));
        assert!(g_shared.iter().zip(&g_rows).all(|(a, b)| (a - b).abs() <= 1e-5 * scale), "the same gradient");
    }
}
