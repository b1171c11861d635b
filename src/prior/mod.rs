//! The learned prior (spec §9): the CPP network, its dataset, training, checkpoints, and the
//! GP prior-mean hook.
//!
//! At decision time the image is encoded once per mechanism (tch); the small head is then
//! evaluated in plain Rust ([`network::HeadWeights`]) for thousands of candidate actions,
//! with exact gradients, so the GP search never waits on libtorch.

pub mod augment;
pub mod checkpoint;
pub mod dataset;
pub mod encoder;
pub mod ensemble;
pub mod features;
pub mod image_jitter;
pub mod keypoint_targets;
pub mod manifest;
pub mod network;
pub mod store;
pub mod train;

use crate::action::PolicyType;
use crate::config::Config;
use crate::gp::PriorMean;
use crate::raster::RgbImage;
pub use checkpoint::{CHECKPOINT_VERSION, CheckpointInfo, Provenance, load_checkpoint, save_checkpoint};
pub use ensemble::{EncodedPrior, PriorModel, write_ensemble};
use network::{ImageHead, PriorNet};
use store::StoreError;

#[derive(Debug, thiserror::Error)]
pub enum PriorError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("{path}: checkpoint format version {got}, this build reads version {expected}")]
    Version { path: String, got: String, expected: String },
    #[error("{path}: checkpoint is for {got} mechanisms, not {expected}")]
    Domain { path: String, got: String, expected: String },
    #[error("{path}: parameter `{name}` has shape {got:?}, the network (hidden {hidden}) expects {expected:?}")]
    Shape { path: String, name: String, got: Vec<usize>, expected: Vec<i64>, hidden: i64 },
    #[error("{path}: the checkpoint lacks parameter `{name}`")]
    MissingParameter { path: String, name: String },
    #[error("dataset {path}: {detail}")]
    Dataset { path: String, detail: String },
    #[error("training diverged: the loss became non-finite at epoch {epoch} (try a lower training.learning_rate)")]
    Diverged { epoch: usize },
    #[error("training.device = \"cuda\" but libtorch sees no CUDA device (use \"auto\" or \"cpu\")")]
    NoCuda,
    #[error("{path} holds an ensemble of {members} networks; this command reads one network (pass one member's checkpoint)")]
    Ensemble { path: String, members: usize },
    #[error("cannot make an ensemble: {0}")]
    EnsembleInput(String),
    #[error("cannot warm-start the training: {0}")]
    WarmStart(String),
    #[error("context image is {got:?} pixels (rows, columns); the network reads at least {expected:?}")]
    ImageSize { got: (usize, usize), expected: (usize, usize) },
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
}

/// The network as the GP's prior mean for one mechanism: its image encoded once.
#[derive(Debug, Clone)]
pub struct NetworkPrior {
    pub policy: PolicyType,
    pub z_im: Vec<f64>,
    /// Spatial-softmax keypoints in [−1, 1] (x, y), for drawing on the context image.
    pub keypoints: Vec<[f64; 2]>,
    /// Each keypoint's attention entropy, normalised (1 = uniform over the image).
    pub keypoint_entropy: Vec<f64>,
    head: ImageHead,
    pretrained_kernel: Option<crate::gp::PretrainedKernel>,
}

impl NetworkPrior {
    /// Encodes the image with [`encoder::ImageEncoder`] (plain Rust, the same bytes on every
    /// host; libtorch for the deeper encoder of `network.residual_blocks`, which it does not
    /// implement) and specialises the head to it.
    pub fn new(net: &PriorNet, policy: PolicyType, image: &RgbImage, config: &Config) -> Result<Self, PriorError> {
        let input = network::normalised_image(image, &config.camera);
        let (rows, cols) = (image.height as usize, image.width as usize);
        let too_small = PriorError::ImageSize { got: (rows, cols), expected: (network::IMAGE_ROWS as usize, network::IMAGE_COLS as usize) };
        let encoded = if net.residual_blocks() > 0 {
            if rows < network::IMAGE_ROWS as usize || cols < network::IMAGE_COLS as usize {
                return Err(too_small);
            }
            libtorch_encoding(net, &input, rows, cols)?
        } else {
            encoder::ImageEncoder::new(net)?.encode(&input, rows, cols).ok_or(too_small)?
        };
        let head = net.head_weights()?.for_image(policy, &encoded.z);
        Ok(NetworkPrior {
            policy,
            z_im: encoded.z,
            keypoints: encoded.keypoints,
            keypoint_entropy: encoded.entropy,
            head,
            pretrained_kernel: net.pretrained_kernel.clone(),
        })
    }
}

/// One normalised image (3 × rows × cols) through the network's own (libtorch) encoder.
fn libtorch_encoding(net: &PriorNet, input: &[f32], rows: usize, cols: usize) -> Result<encoder::Encoding, PriorError> {
    let image = tch::Tensor::from_slice(input).reshape([1, 3, rows as i64, cols as i64]).to_device(net.vs.device());
    let (z, keypoints, entropy) = tch::no_grad(|| net.encode_images_with_entropy(&image));
    let keypoints = network::to_f64_vec(&keypoints)?;
    Ok(encoder::Encoding {
        z: network::to_f64_vec(&z)?,
        keypoints: keypoints.chunks_exact(2).map(|k| [k[0], k[1]]).collect(),
        entropy: network::to_f64_vec(&entropy)?,
    })
}

impl PriorMean for NetworkPrior {
    fn mean_batch(&self, xs: &[f64], dim: usize, out: &mut [f64]) {
        for (i, o) in out.iter_mut().enumerate() {
            *o = self.head.eval(&xs[i * dim..(i + 1) * dim], None);
        }
    }

    fn mean_and_gradient(&self, x: &[f64], grad: &mut [f64]) -> Option<f64> {
        Some(self.head.eval(x, Some(grad)))
    }

    fn pretrained_kernel(&self) -> Option<&crate::gp::PretrainedKernel> {
        self.pretrained_kernel.as_ref()
    }
}

#[cfg(test)]
mod tests {
    use super::dataset::{Dataset, Sample};
    use super::network::image_tensor;
    use super::train::{Batching, batch_loss_for_test, train};
    use super::*;
    use crate::mechanism::{Mechanism, MechanismKind, MechanismParams, SliderParams};
    use rand::Rng;
    use store::Loaded;
    use tch::{Device, Tensor};

    /// Mechanisms whose image is a board with a red square at a position that sets the reward.
    fn synthetic(l: usize, m: usize) -> Dataset {
        let mut ds = Dataset::new(MechanismKind::Slider, serde_json::json!({"synthetic": true}));
        let mut rng = crate::mechanism::rng_for(11, 0);
        for k in 0..l {
            let (cx, cy) = (rng.random_range(10..100u32), rng.random_range(10..100u32));
            let mut img = RgbImage { width: 116, height: 118, data: [125u8, 108, 84].repeat(116 * 118) };
            for r in cy..cy + 8 {
                for c in cx..cx + 8 {
                    let i = ((r * 116 + c) * 3) as usize;
                    img.data[i..i + 3].copy_from_slice(&[153, 0, 0]);
                }
            }
            ds.images.push(img);
            ds.mechanisms.push(Mechanism {
                seed: k as u64,
                params: MechanismParams::Slider(SliderParams { x_offset: 0.0, z_offset: 0.0, range: 0.2, angle: cx as f64 / 116.0 * 3.0 }),
            });
            for _ in 0..m {
                let pitch: f64 = rng.random_range(-3.1..0.0);
                let q: f64 = rng.random_range(-0.25..0.25);
                let y = 0.1 * (-(pitch + cx as f64 / 116.0 * 3.0).powi(2)).exp() * q.abs() * 4.0;
                ds.samples.push(Sample {
                    mechanism: k,
                    policy: PolicyType::Prismatic,
                    params: vec![pitch, q],
                    net_motion: y,
                    steps: 100,
                    displacement: None,
                });
            }
        }
        ds
    }

    /// The image normalisation's lookup table gives every byte value of every channel the bits
    /// of the formula it replaced.
    #[test]
    fn normalised_image_matches_the_formula_for_every_byte() {
        let cam = Config::default().camera;
        let data: Vec<u8> = (0..256u32).flat_map(|v| [v as u8, (255 - v) as u8, (v * 7 % 256) as u8]).collect();
        let img = RgbImage { width: 16, height: 16, data };
        let got = super::network::normalised_image(&img, &cam);
        for i in 0..256 {
            let px = img.pixel((i % 16) as u32, (i / 16) as u32);
            for ch in 0..3 {
                let want = ((px[ch] as f64 / 255.0 - cam.norm_mean[ch]) / cam.norm_std[ch]) as f32;
                assert_eq!(got[ch * 256 + i].to_bits(), want.to_bits(), "channel {ch}, value {}", px[ch]);
            }
        }
    }

    #[test]
    fn parameter_count_at_h16() {
        let c = Config::default();
        let net = PriorNet::new(Device::Cpu, 16, c.network.kernel_size, 1.0);
        // The reference's 25,928 includes its unused fc3 (1,056) and fc4 (272).
        assert_eq!(net.parameter_count(), 25_928 - 1_328);
    }

    #[test]
    fn overfits_a_tiny_dataset() {
        let c = Config::default();
        let ds = synthetic(3, 16);
        let mut c = c;
        let t = &mut c.training;
        (t.epochs, t.validation_fraction, t.batching, t.mechanisms_per_batch, t.validate_every) = (120, 0.0, Batching::Grouped, 3, 1);
        t.device = crate::config::ComputeDevice::Cpu;
        let (_, logs) = train(&ds, &c, &mut |_| {}).unwrap();
        let (first, last) = (logs[0].train_loss, logs.last().unwrap().train_loss);
        assert!(last * 10.0 < first, "loss {first} -> {last}");
    }

    /// The validation pass reuses a batch's embedding for the next batch of the same images:
    /// the same loss, to the bit, as encoding every batch (13 interactions per mechanism in
    /// batches of 16: single-mechanism batches reuse, batches spanning two encode both).
    #[test]
    fn validation_reuses_embeddings_to_the_bit() {
        let c = Config::default();
        let ds = synthetic(6, 40);
        let mut c = c;
        (c.training.epochs, c.training.device) = (1, crate::config::ComputeDevice::Cpu);
        let (net, _) = train(&ds, &c, &mut |_| {}).unwrap();
        let (reused, per_batch, encodes) = super::train::validation_losses_for_test(&net, &ds, &c, 2);
        assert_eq!(reused.to_bits(), per_batch.to_bits(), "{reused} vs {per_batch}");
        // Mechanisms 2-5's 160 interactions in 10 batches of 16 hold {2} {2} {2,3} {3} {3} {4} {4}
        // {4,5} {5} {5}: 12 images encoded batch by batch, 8 with the reuse.
        assert_eq!(encodes, 8);
    }

    #[test]
    fn symmetry_augmentation_changes_training_and_repeats_exactly() {
        use crate::config::Augment;
        let c = Config::default();
        let ds = synthetic(3, 8);
        let run = |augment| {
            let mut c = c.clone();
            let t = &mut c.training;
            (t.epochs, t.validation_fraction, t.threads, t.augment, t.device) = (2, 0.0, 1, augment, crate::config::ComputeDevice::Cpu);
            train(&ds, &c, &mut |_| {}).unwrap().1.iter().map(|e| e.train_loss).collect::<Vec<_>>()
        };
        let (a, b, none) = (run(Augment::Symmetry), run(Augment::Symmetry), run(Augment::None));
        assert_eq!(a, b, "same seed, same augmented training");
        assert_ne!(a, none, "the augmentation must change what the network sees");
        assert!(a.iter().all(|l| l.is_finite()));
    }

    /// A warm start begins where `init` ended: its first epoch's loss is the trained network's,
    /// not a fresh one's; a network of another architecture is refused by name.
    #[test]
    fn warm_start_continues_from_the_initial_network_and_refuses_a_mismatch() {
        let mut c = cpu_config(30);
        let ds = synthetic(3, 16);
        let (trained, logs) = train(&ds, &c, &mut |_| {}).unwrap();
        c.training.epochs = 1;
        let (_, fresh) = train(&ds, &c, &mut |_| {}).unwrap();
        let (_, warm) = train::train_from(&ds, &c, Some(&trained), &mut |_| {}).unwrap();
        let ended = logs.last().unwrap().train_loss;
        assert!(warm[0].train_loss < 0.5 * fresh[0].train_loss, "warm {} vs fresh {}", warm[0].train_loss, fresh[0].train_loss);
        assert!(warm[0].train_loss < 3.0 * ended, "warm {} vs where it ended {ended}", warm[0].train_loss);
        let other = PriorNet::new(Device::Cpu, 8, c.network.kernel_size, 1.0);
        let e = train::train_from(&ds, &c, Some(&other), &mut |_| {}).unwrap_err();
        assert!(e.to_string().contains("warm-start"), "{e}");
        c.network.normalise_actions = true;
        let e = train::train_from(&ds, &c, Some(&trained), &mut |_| {}).unwrap_err();
        assert!(e.to_string().contains("action inputs"), "{e}");
    }

    /// The default config training on the CPU with one thread, validating every epoch on the
    /// training data (no split): what the loss-behaviour tests below compare.
    fn cpu_config(epochs: usize) -> Config {
        let mut c = Config::default();
        let t = &mut c.training;
        (t.epochs, t.validation_fraction, t.threads, t.validate_every, t.device) = (epochs, 0.0, 1, 1, crate::config::ComputeDevice::Cpu);
        c
    }

    /// The network's variable names, sorted (what a checkpoint holds).
    fn variable_names(n: &PriorNet) -> Vec<String> {
        let mut v: Vec<String> = n.vs.variables().into_keys().collect();
        v.sort();
        v
    }

    /// The displacement loss (`training.displacement_weight`): refused on data without
    /// displacements, trains the same variables as without (the checkpoint is the prior only),
    /// changes the training, and lowers its own loss; the dataset keeps the displacements.
    #[test]
    fn displacement_loss_needs_its_data_and_leaves_the_checkpoint_a_prior() {
        let mut c = cpu_config(40);
        let mut ds = synthetic(3, 16);
        c.training.displacement_weight = 1.0;
        let e = train(&ds, &c, &mut |_| {}).unwrap_err();
        assert!(e.to_string().contains("displacement"), "{e}");
        for s in &mut ds.samples {
            // A displacement along the commanded direction, as far as the reward says.
            let (p, q) = (s.params[0], s.params[1]);
            s.displacement = Some([s.net_motion * q.signum() * p.cos(), 0.0, -s.net_motion * q.signum() * p.sin()]);
        }
        let dir = std::env::temp_dir().join(format!("articulate-displacement-{}", std::process::id()));
        ds.save(&dir).unwrap();
        let back = Dataset::load(&dir).unwrap();
        for (a, b) in back.samples.iter().zip(&ds.samples) {
            assert_eq!(a.displacement, b.displacement.map(|d| d.map(|v| v as f32 as f64)), "stored as f32");
        }
        let _ = std::fs::remove_dir_all(&dir);
        let (with, logs) = train(&ds, &c, &mut |_| {}).unwrap();
        c.training.displacement_weight = 0.0;
        let (without, plain) = train(&ds, &c, &mut |_| {}).unwrap();
        assert_eq!(variable_names(&with), variable_names(&without));
        assert_ne!(logs.iter().map(|e| e.train_loss).collect::<Vec<_>>(), plain.iter().map(|e| e.train_loss).collect::<Vec<_>>());
        assert!(plain.iter().all(|e| e.auxiliary_loss.is_nan()));
        let (first, last) = (logs[0].auxiliary_loss, logs.last().unwrap().auxiliary_loss);
        assert!(last < 0.5 * first, "displacement loss {first} -> {last}");
        // The two auxiliary losses are exclusive, refused by the config before any training.
        c.training.displacement_weight = 1.0;
        c.training.optimum_weight = 1.0;
        assert!(c.validate().unwrap_err().to_string().contains("choose one auxiliary loss"));
        assert!(train(&ds, &c, &mut |_| {}).is_err());
    }

    /// The best-observed-action loss (`training.optimum_weight`): the same variables in the
    /// checkpoint, a different training, and its own loss falls (the synthetic image's square
    /// sets where the reward peaks, so the embedding can learn it).
    #[test]
    fn optimum_loss_trains_the_embedding_and_leaves_the_checkpoint_a_prior() {
        let mut c = cpu_config(40);
        let ds = synthetic(4, 16);
        c.training.optimum_weight = 1.0;
        let (with, logs) = train(&ds, &c, &mut |_| {}).unwrap();
        c.training.optimum_weight = 0.0;
        let (without, plain) = train(&ds, &c, &mut |_| {}).unwrap();
        assert_eq!(variable_names(&with), variable_names(&without));
        assert_ne!(logs.iter().map(|e| e.train_loss).collect::<Vec<_>>(), plain.iter().map(|e| e.train_loss).collect::<Vec<_>>());
        let (first, last) = (logs[0].auxiliary_loss, logs.last().unwrap().auxiliary_loss);
        assert!(last < 0.5 * first, "optimum loss {first} -> {last}");
    }

    /// Privileged keypoint supervision: refused without targets, its loss falls when the targets
    /// follow each image through its board symmetry (the square's centre and two points beside
    /// it), keypoint 0 ends near the square, and the checkpoint holds the same variables.
    #[test]
    fn keypoint_supervision_pulls_the_keypoints_onto_their_targets() {
        use super::keypoint_targets::{KeypointTargets, landing_px};
        let mut c = cpu_config(60);
        c.training.learning_rate = 3e-3;
        c.training.augment = crate::config::Augment::Symmetry;
        let ds = synthetic(4, 16);
        let square = |img: &RgbImage| -> [f64; 2] {
            let red: Vec<(f64, f64)> = (0..img.height)
                .flat_map(|r| (0..img.width).map(move |c| (c, r)))
                .filter(|&(c, r)| img.pixel(c, r)[1] == 0)
                .map(|(c, r)| (c as f64, r as f64))
                .collect();
            let n = red.len() as f64;
            [red.iter().map(|p| p.0).sum::<f64>() / n, red.iter().map(|p| p.1).sum::<f64>() / n]
        };
        // The axis's slope follows the square's column, so its geometry is a function of the image.
        let axis = |[x, y]: [f64; 2]| [[x, y], [x - 6.0, y - (x - 58.0) / 8.0], [x + 6.0, y + (x - 58.0) / 8.0]];
        let crop_px = ds.images.iter().map(square).map(axis).collect();
        let targets = KeypointTargets { crop_px };
        c.training.keypoint_weight = 1.0;
        let refused = train(&ds, &c, &mut |_| {}).unwrap_err().to_string();
        assert!(refused.contains("keypoint targets"), "{refused}");
        let (with, logs) = train::train_supervised(&ds, &c, None, Some(&targets), &mut |_| {}).unwrap();
        let (first, last) = (logs[0].keypoint_loss, logs.last().unwrap().keypoint_loss);
        assert!(last < 0.3 * first, "keypoint loss {first} -> {last}");
        let keypoints = with.encode_images(&image_tensor(&ds.images[0], &c.camera).unsqueeze(0)).1;
        let keypoints: Vec<[f64; 2]> = (0..3).map(|k| [keypoints.double_value(&[0, k, 0]), keypoints.double_value(&[0, k, 1])]).collect();
        let (handle, _) = landing_px(&keypoints, &targets.crop_px[0], 1).unwrap();
        assert!(handle < 8.0, "keypoint 0 lands {handle:.1} px from the square");
        c.training.keypoint_weight = 0.0;
        let (without, plain) = train(&ds, &c, &mut |_| {}).unwrap();
        assert_eq!(variable_names(&with), variable_names(&without));
        assert!(plain.iter().all(|e| e.keypoint_loss.is_nan()));
        // With the attention maps supervised too (DSNT's regulariser): the loss, now with the
        // maps' KL divergence, falls; the option alone (no keypoint weight) is refused.
        (c.training.keypoint_weight, c.training.keypoint_heatmap_px) = (1.0, 2.0);
        let (_, hlogs) = train::train_supervised(&ds, &c, None, Some(&targets), &mut |_| {}).unwrap();
        let (first, last) = (hlogs[0].keypoint_loss, hlogs.last().unwrap().keypoint_loss);
        assert!(first > logs[0].keypoint_loss && last < 0.7 * first, "keypoint + heatmap loss {first} -> {last}");
        c.training.keypoint_weight = 0.0;
        assert!(c.validate().unwrap_err().to_string().contains("set training.keypoint_weight too"));
        c.training.keypoint_heatmap_px = 0.0;
        // The geometry readout alone: its own loss falls, the keypoint loss is not measured.
        c.training.geometry_weight = 1.0;
        let (geo, glogs) = train::train_supervised(&ds, &c, None, Some(&targets), &mut |_| {}).unwrap();
        let (first, last) = (glogs[0].geometry_loss, glogs.last().unwrap().geometry_loss);
        assert!(last < 0.7 * first && glogs.iter().all(|e| e.keypoint_loss.is_nan()), "geometry loss {first} -> {last}");
        assert_eq!(variable_names(&geo), variable_names(&without), "the readout is not in the checkpoint");
        c.training.geometry_weight = 0.0;
        let wrong = KeypointTargets { crop_px: targets.crop_px[..2].to_vec() };
        c.training.keypoint_weight = 1.0;
        let e = train::train_supervised(&ds, &c, None, Some(&wrong), &mut |_| {}).unwrap_err().to_string();
        assert!(e.contains("2 keypoint targets for 4 mechanisms"), "{e}");
    }

    /// `training.looks`: each batch shows a mechanism under one of its drawn looks, from a
    /// stream of its own — so further looks that are copies of the image train exactly as one
    /// look, other looks train otherwise — the looks survive a save, a prefix keeps them, and a
    /// count that does not match the data is refused, before training and in the config.
    #[test]
    fn further_looks_are_shown_at_random_and_copies_change_nothing() {
        let mut c = cpu_config(6);
        (c.training.augment, c.training.validation_fraction) = (crate::config::Augment::Symmetry, 0.25);
        c.render.randomise = Some(crate::config::Randomise::default());
        let ds = synthetic(4, 16);
        let losses = |logs: &[train::EpochLog]| logs.iter().map(|e| (e.train_loss, e.validation_loss)).collect::<Vec<_>>();
        let (_, one) = train(&ds, &c, &mut |_| {}).unwrap();
        let mut copies = ds.clone();
        copies.looks = vec![ds.images.clone(), ds.images.clone()];
        c.training.looks = 3;
        let (_, same) = train(&copies, &c, &mut |_| {}).unwrap();
        assert_eq!(losses(&one), losses(&same), "copies of the image as the other looks");
        c.training.augment = crate::config::Augment::None;
        let (net, plain) = train(&copies, &c, &mut |_| {}).unwrap();
        let mut other = copies.clone();
        other.looks[1].iter_mut().for_each(|img| img.data.iter_mut().for_each(|p| *p = 255 - *p));
        let (_, otherwise) = train(&other, &c, &mut |_| {}).unwrap();
        assert_ne!(losses(&plain)[0].0, losses(&otherwise)[0].0, "an inverted third look is shown in training");
        let validation = |ds: &Dataset| train::validation_losses_for_test(&net, ds, &c, 3).0;
        assert_eq!(validation(&copies), validation(&other), "validation reads the first look only");
        let dir = std::env::temp_dir().join(format!("articulate-looks-{}", std::process::id()));
        other.save(&dir).unwrap();
        let back = Dataset::load(&dir).unwrap();
        let _ = std::fs::remove_dir_all(&dir);
        assert_eq!((back.looks.len(), back.image(2, 2)), (2, other.image(2, 2)));
        assert_eq!(other.prefix(3, 16).looks.iter().map(Vec::len).collect::<Vec<_>>(), [3, 3]);
        c.training.looks = 2;
        let e = train(&other, &c, &mut |_| {}).unwrap_err().to_string();
        assert!(e.contains("training.looks = 2 needs 2 draws") && e.contains("holds 3"), "{e}");
        c.render.style = crate::config::RenderStyle::Realistic;
        c.validate().unwrap();
        c.render.randomise = None;
        assert!(c.validate().unwrap_err().to_string().contains("needs [render.randomise]"));
        c.training.looks = 0;
        assert!(c.validate().unwrap_err().to_string().contains("training.looks"));
    }

    #[test]
    fn datasets_of_the_same_mechanisms_merge_and_others_are_refused() {
        let a = synthetic(3, 4);
        let mut b = a.clone();
        b.samples.truncate(6);
        let merged = a.clone().merged(b.clone()).unwrap();
        assert_eq!(merged.samples.len(), 18);
        assert_eq!(merged.samples[12..], b.samples[..]);
        let e = a.clone().merged(synthetic(2, 4)).unwrap_err();
        assert!(e.to_string().contains("different mechanisms"), "{e}");
        let mut door = b;
        door.domain = MechanismKind::Door;
        assert!(a.merged(door).is_err());
    }

    #[test]
    fn checkpoints_round_trip_and_bad_files_fail_cleanly() {
        let c = Config::default();
        let net = PriorNet::new(Device::Cpu, 8, c.network.kernel_size, 1.0);
        let dir = std::env::temp_dir().join(format!("articulate-ckpt-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("prior.safetensors");
        let provenance = Provenance {
            dataset: Some("runs/data".into()),
            training: Some(c.training.clone()),
            network: Some(c.network.clone()),
            mechanisms: Some(100),
            interactions: Some(10_000),
            best_validation_mse: Some(1.234e-4),
            git_hash: None,
            host: None,
            initialised_from: Some("runs/models/L90.safetensors".into()),
            render: Some(crate::config::RenderConfig {
                style: crate::config::RenderStyle::Realistic,
                randomise: Some(Default::default()),
                ..Default::default()
            }),
        };
        save_checkpoint(&net, &path, MechanismKind::Slider, &provenance).unwrap();
        let (loaded, info) = load_checkpoint(&path, Some(MechanismKind::Slider), &c, Device::Cpu).unwrap();
        assert_eq!(info.hidden, 8);
        // Provenance round-trips (the git hash is the build's own).
        assert_eq!(
            info.provenance,
            Provenance { git_hash: Some(crate::GIT_HASH.into()), host: Some(crate::host::describe()), ..provenance }
        );
        assert_eq!(
            info.provenance.summary(),
            format!("L = 100 · no augmentation · {} epochs · realistic randomised images · val MSE 1.2e-4", c.training.epochs)
        );
        let ds = synthetic(1, 4);
        let img = &ds.images[0];
        let (a, b) = (
            NetworkPrior::new(&net, PolicyType::Prismatic, img, &c).unwrap(),
            NetworkPrior::new(&loaded, PolicyType::Prismatic, img, &c).unwrap(),
        );
        for s in &ds.samples {
            assert_eq!(a.mean(&s.params), b.mean(&s.params));
        }
        // Wrong domain.
        assert!(matches!(load_checkpoint(&path, Some(MechanismKind::Door), &c, Device::Cpu), Err(PriorError::Domain { .. })));
        // Truncated.
        let bytes = std::fs::read(&path).unwrap();
        let bad = dir.join("truncated.safetensors");
        std::fs::write(&bad, &bytes[..bytes.len() / 2]).unwrap();
        let e = load_checkpoint(&bad, None, &c, Device::Cpu).unwrap_err();
        assert!(matches!(e, PriorError::Store(StoreError::Corrupt { .. })), "{e}");
        // Garbage.
        std::fs::write(&bad, b"not a checkpoint").unwrap();
        assert!(load_checkpoint(&bad, None, &c, Device::Cpu).is_err());
        // Metadata says h = 16 but the tensors are h = 8.
        let file = Loaded::open(&path).unwrap();
        let mut meta = file.metadata().unwrap();
        meta.insert("hidden".into(), "16".into());
        let vars = net.vs.variables();
        let data: Vec<(String, Vec<f32>, Vec<usize>)> = vars
            .iter()
            .map(|(n, t)| (n.clone(), Vec::<f32>::try_from(t.flatten(0, -1)).unwrap(), t.size().iter().map(|&s| s as usize).collect()))
            .collect();
        let arrays = data.iter().map(|(n, v, s)| (n.clone(), store::Array::F32(v, s.clone()))).collect();
        let mismatched = dir.join("mismatched.safetensors");
        store::write(&mismatched, arrays, meta).unwrap();
        let e = load_checkpoint(&mismatched, None, &c, Device::Cpu).unwrap_err();
        assert!(matches!(e, PriorError::Shape { .. }), "{e}");
        assert!(e.to_string().contains("expects"), "{e}");
        // A provenance key that does not parse is named, not dropped.
        let file = Loaded::open(&path).unwrap();
        let mut meta = file.metadata().unwrap();
        meta.insert("mechanisms".into(), "a hundred".into());
        let arrays = data.iter().map(|(n, v, s)| (n.clone(), store::Array::F32(v, s.clone()))).collect();
        store::write(&mismatched, arrays, meta).unwrap();
        let e = load_checkpoint(&mismatched, None, &c, Device::Cpu).unwrap_err();
        assert!(matches!(&e, PriorError::Store(StoreError::Metadata { key, .. }) if key == "mechanisms"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn batched_rust_head_equals_tch_forward_and_its_gradient() {
        let c = Config::default();
        for normalise in [false, true] {
            let mut net = PriorNet::new(Device::Cpu, 16, c.network.kernel_size, 1.0);
            if normalise {
                net.set_action_normalisation(&c.actions);
                // Round trip through a checkpoint keeps the normalisation.
                let path = std::env::temp_dir().join(format!("articulate-norm-{}.safetensors", std::process::id()));
                save_checkpoint(&net, &path, MechanismKind::Slider, &Provenance::default()).unwrap();
                let (back, _) = load_checkpoint(&path, None, &c, Device::Cpu).unwrap();
                assert_eq!(back.action_affine(), net.action_affine());
                let _ = std::fs::remove_file(&path);
            }
            let ds = synthetic(1, 20);
            let mut kinks = 0;
            let prior = NetworkPrior::new(&net, PolicyType::Prismatic, &ds.images[0], &c).unwrap();
            let xs: Vec<f64> = ds.samples.iter().flat_map(|s| s.params.clone()).collect();
            let mut batched = vec![0.0; ds.samples.len()];
            prior.mean_batch(&xs, 2, &mut batched);
            let img = image_tensor(&ds.images[0], &c.camera).unsqueeze(0);
            for (i, s) in ds.samples.iter().enumerate() {
                let a = Tensor::from_slice(&s.params.iter().map(|&v| v as f32).collect::<Vec<_>>()).reshape([1, 2]);
                let one = tch::no_grad(|| net.forward(PolicyType::Prismatic, &a, &img)).double_value(&[0]);
                assert!((one - batched[i]).abs() < 1e-5, "sample {i}: tch {one} vs batched {}", batched[i]);
                let mut g = [0.0; 2];
                prior.mean_and_gradient(&s.params, &mut g);
                for (j, gj) in g.iter().enumerate() {
                    match central_difference(&prior, &s.params, j) {
                        Some(fd) => assert!((fd - gj).abs() < 1e-6 + 1e-4 * fd.abs(), "gradient {j}: {gj} vs {fd}"),
                        None => kinks += 1,
                    }
                }
            }
            assert!(kinks <= 4, "{kinks} of 40 gradient checks sat on a ReLU kink");
        }
    }

    /// ∂prior/∂x_j by central differences, or None when h = 1e-5 and 1e-6 disagree: a ReLU kink
    /// lies within h of x (the networks here are random), where a difference is no derivative.
    fn central_difference(prior: &NetworkPrior, x: &[f64], j: usize) -> Option<f64> {
        let fd = |h: f64| {
            let (mut p, mut m) = (x.to_vec(), x.to_vec());
            p[j] += h;
            m[j] -= h;
            (prior.mean(&p) - prior.mean(&m)) / (2.0 * h)
        };
        let (coarse, fine) = (fd(1e-5), fd(1e-6));
        ((coarse - fine).abs() <= 1e-4 * (1.0 + fine.abs())).then_some(fine)
    }

    /// Every named architecture: the plain-Rust head (FiLM folded, seam-free features chained)
    /// equals the tch forward pass, its gradient equals finite differences, and a checkpoint
    /// round trip keeps the architecture.
    #[test]
    fn named_architectures_agree_between_rust_and_tch_and_survive_a_checkpoint() {
        use crate::config::{ActionFeatures, Conditioning};
        use network::Architecture;
        let c = Config::default();
        let img = synthetic(1, 1).images.remove(0);
        let mut rng = crate::mechanism::rng_for(4, 0);
        for features in [ActionFeatures::Raw, ActionFeatures::SeamFree] {
            for conditioning in [Conditioning::Concat, Conditioning::Film] {
                let arch = Architecture { features, conditioning, ..Architecture::from_config(&c.network) };
                tch::manual_seed(3);
                let net = PriorNet::build(Device::Cpu, &arch, &c.actions);
                let path =
                    std::env::temp_dir().join(format!("articulate-arch-{}-{features:?}{conditioning:?}.safetensors", std::process::id()));
                save_checkpoint(&net, &path, MechanismKind::Door, &Provenance::default()).unwrap();
                let (back, _) = load_checkpoint(&path, None, &c, Device::Cpu).unwrap();
                let _ = std::fs::remove_file(&path);
                assert_eq!((back.features, back.conditioning()), (features, conditioning));
                for policy in [PolicyType::Prismatic, PolicyType::Revolute] {
                    let prior = NetworkPrior::new(&back, policy, &img, &c).unwrap();
                    let t = image_tensor(&img, &c.camera).unsqueeze(0);
                    for _ in 0..5 {
                        let x: Vec<f64> = policy.bounds(&c.actions).iter().map(|b| rng.random_range(b[0]..b[1])).collect();
                        let a = Tensor::from_slice(&x.iter().map(|&v| v as f32).collect::<Vec<_>>()).reshape([1, x.len() as i64]);
                        let want = tch::no_grad(|| net.forward(policy, &a, &t)).double_value(&[0]);
                        assert!((prior.mean(&x) - want).abs() < 1e-5, "{arch:?} {policy:?}: rust {} vs tch {want}", prior.mean(&x));
                        let mut g = vec![0.0; x.len()];
                        prior.mean_and_gradient(&x, &mut g);
                        for (j, gj) in g.iter().enumerate() {
                            // None: a ReLU kink within h (random network); no derivative to compare.
                            if let Some(fd) = central_difference(&prior, &x, j) {
                                assert!((fd - gj).abs() < 1e-5 + 1e-3 * fd.abs(), "{arch:?} {policy:?} ∂/∂x{j}: {gj} vs {fd}");
                            }
                        }
                    }
                }
            }
        }
    }

    /// The no-image control (`network.blind`): two different images give the same prior, the
    /// checkpoint keeps the flag, and a blind network is not a warm start for a seeing one.
    #[test]
    fn a_blind_network_ignores_its_image_and_survives_a_checkpoint() {
        use network::Architecture;
        let mut c = Config::default();
        c.network.blind = true;
        let images = synthetic(2, 1).images;
        assert_ne!(images[0], images[1]);
        tch::manual_seed(5);
        let net = PriorNet::build(Device::Cpu, &Architecture::from_config(&c.network), &c.actions);
        let path = std::env::temp_dir().join(format!("articulate-blind-{}.safetensors", std::process::id()));
        save_checkpoint(&net, &path, MechanismKind::Slider, &Provenance::default()).unwrap();
        let (back, _) = load_checkpoint(&path, None, &Config::default(), Device::Cpu).unwrap();
        let _ = std::fs::remove_file(&path);
        assert!(back.blind, "the checkpoint records the control");
        let x = [-1.0, 0.1];
        let priors: Vec<f64> =
            images.iter().map(|img| NetworkPrior::new(&back, PolicyType::Prismatic, img, &c).unwrap().mean(&x)).collect();
        assert_eq!(priors[0], priors[1], "one prior for every image");
        let e = train::train_from(&synthetic(2, 4), &cpu_config(1), Some(&back), &mut |_| {}).unwrap_err();
        assert!(e.to_string().contains("image use"), "blind into seeing is refused: {e}");
    }

    /// The deeper encoder (`network.residual_blocks`, `encoder_width`): its checkpoint records
    /// it and reads back to the same prior (encoded by libtorch: the plain-Rust encoder refuses
    /// it), a reference checkpoint carries neither key, its multiply-adds are counted, a warm
    /// start across encoders is refused, and it trains (loss falls on the synthetic boards).
    #[test]
    fn a_residual_encoder_survives_a_checkpoint_and_trains() {
        use network::Architecture;
        let mut c = cpu_config(60);
        (c.network.residual_blocks, c.network.encoder_width) = (2, Some(24));
        let arch = Architecture::from_config(&c.network);
        assert_eq!(Architecture::from_config(&Config::default().network).encoder_macs_per_pixel(), 3 * 16 * 49 + 16 * 16 * 49);
        assert_eq!(arch.encoder_macs_per_pixel(), 3 * 24 * 49 + 2 * 2 * 9 * 24 * 24 + 24 * 16 * 49);
        tch::manual_seed(3);
        let net = PriorNet::build(Device::Cpu, &arch, &c.actions);
        assert_eq!((net.residual_blocks(), net.encoder_width()), (2, 24));
        assert!(encoder::ImageEncoder::new(&net).is_err(), "the plain-Rust encoder does not implement it");
        let meta = round_trip_metadata(&net, &c, "residual");
        assert_eq!((meta[checkpoint::key::RESIDUAL_BLOCKS].as_str(), meta[checkpoint::key::ENCODER_WIDTH].as_str()), ("2", "24"));
        let images = synthetic(2, 1).images;
        let prior = |img: &RgbImage| NetworkPrior::new(&net, PolicyType::Prismatic, img, &c).unwrap().z_im;
        assert_ne!(prior(&images[0]), prior(&images[1]), "it reads the image");
        let reference = PriorNet::new(Device::Cpu, 16, 7, 1.0);
        let meta = round_trip_metadata(&reference, &c, "reference");
        assert!(!meta.contains_key(checkpoint::key::RESIDUAL_BLOCKS) && !meta.contains_key(checkpoint::key::ENCODER_WIDTH));
        assert!(!meta.contains_key(checkpoint::key::KEYPOINT_PRESENCE));
        let e = train::train_from(&synthetic(2, 4), &c, Some(&reference), &mut |_| {}).unwrap_err();
        assert!(e.to_string().contains("encoder"), "{e}");
        let (_, logs) = train(&synthetic(3, 16), &c, &mut |_| {}).unwrap();
        let (first, last) = (logs[0].train_loss, logs.last().unwrap().train_loss);
        assert!(last * 5.0 < first, "loss {first} -> {last}");
    }

    /// Saves `net` as a checkpoint, loads it back, asserts that the loaded network gives the same
    /// prior on a synthetic image, and returns the checkpoint's metadata.
    fn round_trip_metadata(net: &PriorNet, c: &Config, name: &str) -> std::collections::HashMap<String, String> {
        let path = std::env::temp_dir().join(format!("articulate-{name}-{}.safetensors", std::process::id()));
        save_checkpoint(net, &path, MechanismKind::Slider, &Provenance::default()).unwrap();
        let meta = Loaded::open(&path).unwrap().metadata().unwrap();
        let (back, _) = load_checkpoint(&path, None, &Config::default(), Device::Cpu).unwrap();
        let _ = std::fs::remove_file(&path);
        let image = &synthetic(1, 1).images[0];
        let prior = |n: &PriorNet| NetworkPrior::new(n, PolicyType::Prismatic, image, c).unwrap();
        let (a, b) = (prior(net), prior(&back));
        assert_eq!(
            (a.z_im.clone(), a.mean(&[-1.0, 0.1])),
            (b.z_im.clone(), b.mean(&[-1.0, 0.1])),
            "{name}: the same prior after the round trip"
        );
        meta
    }

    /// `network.keypoint_presence`: the reference's parameters initialise as without it (its
    /// layer is created last), so z_im differs from the reference's by the presence term alone,
    /// which reads the image; the keypoints are unchanged; the checkpoint records it (the same
    /// prior after the round trip), and a warm start across it is refused.
    #[test]
    fn keypoint_presence_reads_the_maps_peaks_and_survives_a_checkpoint() {
        use network::Architecture;
        let mut c = cpu_config(30);
        let plain = Architecture::from_config(&c.network);
        c.network.keypoint_presence = true;
        let arch = Architecture::from_config(&c.network);
        tch::manual_seed(5);
        let reference = PriorNet::build(Device::Cpu, &plain, &c.actions);
        tch::manual_seed(5);
        let net = PriorNet::build(Device::Cpu, &arch, &c.actions);
        let (rv, nv) = (reference.vs.variables(), net.vs.variables());
        assert_eq!(nv.len(), rv.len() + 2, "one more layer: its weight and bias");
        for (name, t) in &rv {
            assert!(t.equal(&nv[name]), "{name} initialises as in the reference");
        }
        assert!(net.keypoint_presence() && encoder::ImageEncoder::new(&net).is_ok(), "the plain-Rust encoder implements it");
        assert_eq!(round_trip_metadata(&net, &c, "presence")[checkpoint::key::KEYPOINT_PRESENCE], "true");
        let images = synthetic(2, 1).images;
        // The two networks share every other weight, so z_im's difference is the presence term
        // alone: non-zero, and another for another image (it reads the image).
        let term = |img: &RgbImage| {
            let x = image_tensor(img, &c.camera).unsqueeze(0);
            network::to_f64_vec(&(net.encode_images(&x).0 - reference.encode_images(&x).0)).unwrap()
        };
        let (t0, t1) = (term(&images[0]), term(&images[1]));
        assert!(t0.iter().any(|v| v.abs() > 1e-6) && t0 != t1, "{t0:?} {t1:?}");
        let x = image_tensor(&images[0], &c.camera).unsqueeze(0);
        assert!(net.encode_images(&x).1.equal(&reference.encode_images(&x).1), "the keypoints are the reference's");
        let e = train::train_from(&synthetic(2, 4), &c, Some(&reference), &mut |_| {}).unwrap_err();
        assert!(e.to_string().contains("encoder"), "{e}");
        let (_, logs) = train(&synthetic(3, 16), &c, &mut |_| {}).unwrap();
        let (first, last) = (logs[0].train_loss, logs.last().unwrap().train_loss);
        assert!(last * 3.0 < first, "loss {first} -> {last}");
    }

    #[test]
    fn grouped_encoding_gives_the_same_loss_and_gradients() {
        let c = Config::default();
        tch::manual_seed(0);
        let net = PriorNet::new(Device::Cpu, 8, c.network.kernel_size, 1.0);
        let ds = synthetic(3, 6);
        let batch: Vec<usize> = (0..ds.samples.len()).collect();
        let grads = |grouped: bool| {
            net.vs.trainable_variables().iter_mut().for_each(|t| t.zero_grad());
            let loss = batch_loss_for_test(&net, &ds, &c, PolicyType::Prismatic, &batch, grouped);
            loss.backward();
            let g: Vec<Vec<f32>> = net
                .vs
                .trainable_variables()
                .iter()
                .filter(|t| t.grad().defined())
                .map(|t| Vec::<f32>::try_from(t.grad().flatten(0, -1)).unwrap())
                .collect();
            (loss.double_value(&[]), g)
        };
        let (la, ga) = grads(true);
        let (lb, gb) = grads(false);
        assert!((la - lb).abs() < 1e-5 * la.abs().max(1e-9), "loss {la} vs {lb}");
        // f32 sums over 13,455 softmax positions in another order: compare per tensor, relative
        // to its norm (a wrong image-to-interaction mapping gives O(1) differences).
        // (conv2's bias has an exactly-zero true gradient, softmax being shift invariant, so its
        // numerical noise is bounded against the largest gradient instead.)
        assert_eq!(ga.len(), gb.len());
        let norm = |v: &[f32]| v.iter().map(|y| y * y).sum::<f32>().sqrt();
        let scale = gb.iter().map(|g| norm(g)).fold(0.0f32, f32::max);
        for (a, b) in ga.iter().zip(&gb) {
            let diff: f32 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f32>().sqrt();
            assert!(diff <= 1e-4 * norm(b) + 1e-5 * scale, "gradient differs by {diff} (norm {}, largest {scale})", norm(b));
        }
    }

    #[test]
    fn dataset_round_trips_on_disk() {
        let ds = synthetic(2, 5);
        let dir = std::env::temp_dir().join(format!("articulate-ds-{}", std::process::id()));
        ds.save(&dir).unwrap();
        let back = Dataset::load(&dir).unwrap();
        assert_eq!(back.images, ds.images);
        assert_eq!(back.samples.len(), ds.samples.len());
        for (a, b) in back.samples.iter().zip(&ds.samples) {
            assert_eq!(a.mechanism, b.mechanism);
            assert!((a.net_motion - b.net_motion).abs() < 1e-7);
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
