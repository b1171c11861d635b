//! The CPP reward network f_NN(image, action) of spec §9, in tch.
//!
//! Image encoder: replication pad 3 + 7×7 conv (3→h), ReLU, pad 3 + 7×7 conv (h→h), spatial
//! softmax with a learnable temperature, a shared Linear(2→2) on the keypoints, Linear(2h→2h).
//! Action encoder per policy type: Linear(n→2h), ReLU, Linear(2h→2h). Head on [z_a, z_im]:
//! Linear(4h→4h), ReLU, Linear(4h→2h), ReLU, Linear(2h→1). The reference's unused fc3 / fc4
//! layers are left out (24,600 parameters at h = 16 instead of 25,928).

use crate::action::PolicyType;
use crate::config::CameraConfig;
use crate::render::RgbImage;
use tch::nn::{self, Module};
use tch::{Device, Kind, Tensor};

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
    pub fn new(device: Device, hidden: i64, kernel: i64, initial_temperature: f64) -> Self {
        let vs = nn::VarStore::new(device);
        let root = vs.root();
        let img = &root / "image_module";
        let conv = nn::ConvConfig { padding: 0, ..Default::default() };
        let conv1 = nn::conv2d(&img / "conv1", 3, hidden, kernel, conv);
        let conv2 = nn::conv2d(&img / "conv2", hidden, hidden, kernel, conv);
        let temperature = (&img).var("temp", &[1], nn::Init::Const(initial_temperature));
        let scale = nn::linear(&img / "scale", 2, 2, Default::default());
        let image_fc = nn::linear(&img / "fc2", 2 * hidden, 2 * hidden, Default::default());
        let pol = &root / "policy_modules";
        let enc = |name: &str, n: i64| {
            let p = &pol / name / "model";
            (nn::linear(&p / "0", n, 2 * hidden, Default::default()), nn::linear(&p / "2", 2 * hidden, 2 * hidden, Default::default()))
        };
        let encoders = [enc("Prismatic", 2), enc("Revolute", 3)];
        let fc1 = nn::linear(&root / "fc1", 4 * hidden, 4 * hidden, Default::default());
        let fc2 = nn::linear(&root / "fc2", 4 * hidden, 2 * hidden, Default::default());
        let fc5 = nn::linear(&root / "fc5", 2 * hidden, 1, Default::default());
        PriorNet { vs, hidden, conv1, conv2, temperature, scale, image_fc, encoders, fc1, fc2, fc5, action_affine: None }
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

    /// §9.1: z_im (B × 2h) and the keypoints (B × h × 2, in [−1, 1], (x, y) order).
    pub fn encode_images(&self, images: &Tensor) -> (Tensor, Tensor) {
        let x = images.narrow(2, 1, IMAGE_ROWS - 1).narrow(3, 1, IMAGE_COLS - 1);
        let pad = (self.conv1.ws.size()[2] - 1) / 2;
        let x = self.conv1.forward(&x.replication_pad2d([pad, pad, pad, pad])).relu();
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
        let z = self.scale.forward(&keypoints).reshape([b, 2 * c]);
        (self.image_fc.forward(&z), keypoints)
    }

    /// Prediction for actions (N × n) with their image embeddings (N × 2h).
    pub fn head(&self, policy: PolicyType, actions: &Tensor, z_im: &Tensor) -> Tensor {
        let (l0, l2) = &self.encoders[policy.index()];
        let normalised;
        let actions = match &self.action_affine {
            Some(a) => {
                let (mid, half) = &a[policy.index()];
                let f = |v: &Vec<f64>| Tensor::from_slice(&v.iter().map(|&x| x as f32).collect::<Vec<_>>()).to_device(actions.device());
                normalised = (actions - f(mid)) / f(half);
                &normalised
            }
            None => actions,
        };
        let z_a = l2.forward(&l0.forward(actions).relu());
        let x = Tensor::cat(&[z_a, z_im.shallow_clone()], 1);
        let x = self.fc1.forward(&x).relu();
        let x = self.fc2.forward(&x).relu();
        self.fc5.forward(&x).squeeze_dim(1)
    }

    /// Full forward pass, one image per action.
    pub fn forward(&self, policy: PolicyType, actions: &Tensor, images: &Tensor) -> Tensor {
        let (z, _) = self.encode_images(images);
        self.head(policy, actions, &z)
    }

    /// Weights of the action encoders and head as plain arrays, for evaluation without tch.
    pub fn head_weights(&self) -> HeadWeights {
        let lin = |l: &nn::Linear| Dense::from_tensors(&l.ws, l.bs.as_ref());
        // The normalisation x' = (x − mid)/half folds into the first encoder layer.
        let first = |k: usize| {
            let mut d = lin(&self.encoders[k].0);
            if let Some(a) = &self.action_affine {
                let (mid, half) = &a[k];
                for o in 0..d.outputs {
                    for i in 0..d.inputs {
                        let w = d.w[o * d.inputs + i] / half[i];
                        d.w[o * d.inputs + i] = w;
                        d.b[o] -= w * mid[i];
                    }
                }
            }
            d
        };
        HeadWeights {
            encoders: [(first(0), lin(&self.encoders[0].1)), (first(1), lin(&self.encoders[1].1))],
            fc1: lin(&self.fc1),
            fc2: lin(&self.fc2),
            fc5: lin(&self.fc5),
        }
    }
}

/// ImageNet normalisation of an RGB image into a 3 × H × W float tensor (§3.3).
pub fn image_tensor(img: &RgbImage, cam: &CameraConfig) -> Tensor {
    let (h, w) = (img.height as usize, img.width as usize);
    let mut data = vec![0f32; 3 * h * w];
    for r in 0..h {
        for c in 0..w {
            let px = img.pixel(c as u32, r as u32);
            for ch in 0..3 {
                data[ch * h * w + r * w + c] = ((px[ch] as f64 / 255.0 - cam.norm_mean[ch]) / cam.norm_std[ch]) as f32;
            }
        }
    }
    Tensor::from_slice(&data).reshape([3, h as i64, w as i64])
}

/// A dense layer y = W x + b, row-major W (out × in).
#[derive(Debug, Clone)]
pub struct Dense {
    pub w: Vec<f64>,
    pub b: Vec<f64>,
    pub inputs: usize,
    pub outputs: usize,
}

impl Dense {
    fn from_tensors(w: &Tensor, b: Option<&Tensor>) -> Self {
        let size = w.size();
        let (outputs, inputs) = (size[0] as usize, size[1] as usize);
        let w: Vec<f64> =
            Vec::<f32>::try_from(w.to_kind(Kind::Float).flatten(0, -1)).unwrap_or_default().into_iter().map(f64::from).collect();
        let b = b
            .map(|b| Vec::<f32>::try_from(b.to_kind(Kind::Float)).unwrap_or_default().into_iter().map(f64::from).collect())
            .unwrap_or_else(|| vec![0.0; outputs]);
        Dense { w, b, inputs, outputs }
    }

    fn apply(&self, x: &[f64], out: &mut Vec<f64>) {
        out.clear();
        for o in 0..self.outputs {
            let row = &self.w[o * self.inputs..(o + 1) * self.inputs];
            out.push(self.b[o] + crate::gp::dot(row, x));
        }
    }

    /// Back-propagates dL/dy into dL/dx.
    fn backward(&self, dy: &[f64], dx: &mut Vec<f64>) {
        dx.clear();
        dx.resize(self.inputs, 0.0);
        for o in 0..self.outputs {
            let row = &self.w[o * self.inputs..(o + 1) * self.inputs];
            crate::gp::axpy(-dy[o], row, dx);
        }
    }

    /// The layer with its last inputs fixed to `tail`: their contribution moves into the bias.
    fn with_fixed_tail(&self, tail: &[f64]) -> Dense {
        let keep = self.inputs - tail.len();
        let mut w = Vec::with_capacity(self.outputs * keep);
        let mut b = self.b.clone();
        for o in 0..self.outputs {
            let row = &self.w[o * self.inputs..(o + 1) * self.inputs];
            w.extend_from_slice(&row[..keep]);
            b[o] += crate::gp::dot(&row[keep..], tail);
        }
        Dense { w, b, inputs: keep, outputs: self.outputs }
    }
}

/// The head in plain Rust: prediction and its gradient with respect to the action.
#[derive(Debug, Clone)]
pub struct HeadWeights {
    pub encoders: [(Dense, Dense); 2],
    pub fc1: Dense,
    pub fc2: Dense,
    pub fc5: Dense,
}

impl HeadWeights {
    /// The head for one image: fc1's image half folded into its bias (it is the same for every
    /// action), which halves fc1's work per evaluation.
    pub fn for_image(&self, z_im: &[f64]) -> HeadWeights {
        HeadWeights { encoders: self.encoders.clone(), fc1: self.fc1.with_fixed_tail(z_im), fc2: self.fc2.clone(), fc5: self.fc5.clone() }
    }

    /// f(x) and, if `grad` is given, ∂f/∂x. `z_im` is the image embedding, or empty for a head
    /// made by [`HeadWeights::for_image`].
    pub fn eval(&self, policy: PolicyType, x: &[f64], z_im: &[f64], grad: Option<&mut [f64]>) -> f64 {
        let (e0, e2) = &self.encoders[policy.index()];
        let (mut a0, mut a1, mut h1, mut h2, mut out) = (vec![], vec![], vec![], vec![], vec![]);
        e0.apply(x, &mut a0);
        let r0: Vec<f64> = a0.iter().map(|v| v.max(0.0)).collect();
        e2.apply(&r0, &mut a1);
        let cat: Vec<f64> = a1.iter().chain(z_im).copied().collect();
        self.fc1.apply(&cat, &mut h1);
        let r1: Vec<f64> = h1.iter().map(|v| v.max(0.0)).collect();
        self.fc2.apply(&r1, &mut h2);
        let r2: Vec<f64> = h2.iter().map(|v| v.max(0.0)).collect();
        self.fc5.apply(&r2, &mut out);
        if let Some(g) = grad {
            let mut d = vec![];
            let mut tmp = vec![];
            self.fc5.backward(&[1.0], &mut d);
            let d2: Vec<f64> = d.iter().zip(&h2).map(|(d, h)| if *h > 0.0 { *d } else { 0.0 }).collect();
            self.fc2.backward(&d2, &mut tmp);
            let d1: Vec<f64> = tmp.iter().zip(&h1).map(|(d, h)| if *h > 0.0 { *d } else { 0.0 }).collect();
            self.fc1.backward(&d1, &mut d);
            let da1 = &d[..a1.len()];
            e2.backward(da1, &mut tmp);
            let d0: Vec<f64> = tmp.iter().zip(&a0).map(|(d, a)| if *a > 0.0 { *d } else { 0.0 }).collect();
            e0.backward(&d0, &mut d);
            g.copy_from_slice(&d[..g.len()]);
        }
        out[0]
    }
}
