//! The one place where every number of the reference system lives.
//!
//! Defaults reproduce `cpp-reference-spec.md` (section numbers in the doc comments). A TOML file
//! may override any subset; unknown keys are rejected so that a typo never silently falls back to
//! a default. Deviations from the reference are named options, never changed defaults.

pub mod render;

pub use render::{Randomise, RenderConfig, RenderStyle};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Why a configuration could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    // The cause is part of the message and deliberately not a `source`: anyhow's chain would
    // print it a second time.
    #[error("cannot read config file {path}: {cause}")]
    Read { path: String, cause: std::io::Error },
    #[error("config file {path} is not valid TOML for this version: {cause}")]
    Parse { path: String, cause: toml::de::Error },
    #[error("config value `{field}` = {value} is invalid: {why}")]
    Invalid { field: &'static str, value: String, why: &'static str },
}

/// Everything the simulation, the GP and the learner read.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    pub busybox: BusyboxConfig,
    pub slider: SliderDistribution,
    pub door: DoorDistribution,
    pub physics: PhysicsConfig,
    pub controller: ControllerConfig,
    pub actions: ActionBounds,
    pub camera: CameraConfig,
    pub gp: GpConfig,
    pub search: SearchConfig,
    pub network: NetworkConfig,
    pub training: TrainingConfig,
    pub protocol: ProtocolConfig,
    /// How images are drawn (the reference's flat palette unless named otherwise).
    pub render: RenderConfig,
}

/// §2.1, §2.4: the board every mechanism sits on.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct BusyboxConfig {
    /// Board width and height (W = H = 0.6 in every experiment).
    pub width: f64,
    pub height: f64,
    pub thickness: f64,
    /// World position of the backboard centre.
    pub board_centre: [f64; 3],
    /// Depth of the base box along y.
    pub base_depth: f64,
    pub base_height: f64,
    /// Keeps mechanisms away from the base (bottom wall at −H/2 + gap).
    pub gripper_gap: f64,
    /// Brown, RGB in [0, 1].
    pub colour: [f64; 3],
}

impl Default for BusyboxConfig {
    fn default() -> Self {
        Self {
            width: 0.6,
            height: 0.6,
            thickness: 0.05,
            board_centre: [0.0, -0.3, 0.35],
            base_depth: 0.3,
            base_height: 0.1,
            gripper_gap: 0.035,
            colour: [0.82, 0.71, 0.55],
        }
    }
}

/// §2.2: slider geometry and sampling distribution.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct SliderDistribution {
    pub range_min: f64,
    pub range_max: f64,
    pub handle_radius: f64,
    pub handle_length: f64,
    pub handle_mass: f64,
    /// Viscous joint damping c (N·s/m), the measured PyBullet behaviour.
    pub damping: f64,
    /// Distance of the handle centre in front of the backboard centre plane.
    pub handle_offset_y: f64,
    pub track_thickness: f64,
    pub track_width: f64,
    pub colour: [f64; 3],
    pub track_colour: [f64; 3],
    /// The reference tilts the handle joint by rpy 1.57 instead of π/2 (§12). Off by default:
    /// the 8e-4 rad tilt is a known bug, and π/2 is used.
    pub reference_tilt_157: bool,
}

impl Default for SliderDistribution {
    fn default() -> Self {
        Self {
            range_min: 0.1,
            range_max: 0.5,
            handle_radius: 0.02,
            handle_length: 0.05,
            handle_mass: 0.1,
            damping: 1.0,
            handle_offset_y: 0.05,
            track_thickness: 0.005,
            track_width: 0.02,
            colour: [1.0, 0.0, 0.0],
            track_colour: [0.6, 0.6, 0.6],
            reference_tilt_157: false,
        }
    }
}

/// §2.3: door geometry and sampling distribution.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct DoorDistribution {
    pub width_min: f64,
    pub width_max: f64,
    pub height_min: f64,
    pub height_max: f64,
    /// Handle z is drawn in ±(h/2 − margin).
    pub handle_z_margin: f64,
    pub plate_thickness: f64,
    pub plate_mass: f64,
    pub handle_radius: f64,
    pub handle_length: f64,
    pub handle_mass: f64,
    /// The handle sits `handle_radius + handle_margin` in from the free edge.
    pub handle_margin: f64,
    /// |joint limit| (rad); not flipped [−limit, 0], flipped [0, limit].
    pub limit: f64,
    pub colour: [f64; 3],
    pub handle_colour: [f64; 3],
}

impl Default for DoorDistribution {
    fn default() -> Self {
        Self {
            width_min: 0.08,
            width_max: 0.15,
            height_min: 0.05,
            height_max: 0.15,
            handle_z_margin: 0.015,
            plate_thickness: 0.01,
            plate_mass: 0.1,
            handle_radius: 0.015,
            handle_length: 0.05,
            handle_mass: 0.1,
            handle_margin: 0.005,
            limit: 2.355,
            colour: [1.0, 0.0, 0.0],
            handle_colour: [0.5, 0.0, 0.0],
        }
    }
}

/// §6.3: simulation settings.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct PhysicsConfig {
    pub dt: f64,
    /// Rapier solver iterations (PyBullet used 50; rapier's joints converge with far fewer).
    pub solver_iterations: usize,
}

impl Default for PhysicsConfig {
    fn default() -> Self {
        Self { dt: 1.0 / 240.0, solver_iterations: 8 }
    }
}

/// §6.3–§6.4: the force controller and the waypoint / stall rules.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct ControllerConfig {
    pub prismatic_k: f64,
    pub prismatic_d: f64,
    pub revolute_k: f64,
    /// The reference writes −15: f = k·e + d·v, so this is damping +15 N·s/m.
    pub revolute_d: f64,
    /// Intermediate waypoint acceptance radius (m).
    pub waypoint_tolerance: f64,
    /// Last-waypoint "done" tolerance (effectively never reached).
    pub goal_tolerance: f64,
    /// Samples the stall test needs, and the path length they must stay under.
    pub stall_window: usize,
    pub stall_distance: f64,
    /// Stall counts only after this many steps on one waypoint.
    pub stable_timeout: usize,
    /// Hard cap on steps per waypoint.
    pub unstable_timeout: usize,
    /// Configuration-space step of the trajectory (m or rad).
    pub trajectory_step: f64,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            prismatic_k: 30.0,
            prismatic_d: 0.0,
            revolute_k: 500.0,
            revolute_d: -15.0,
            waypoint_tolerance: 0.01,
            goal_tolerance: 1e-6,
            stall_window: 10,
            stall_distance: 0.005,
            stable_timeout: 100,
            unstable_timeout: 1000,
            trajectory_step: 0.01,
        }
    }
}

/// §4.1: bounds of the varied action parameters.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct ActionBounds {
    pub prismatic_pitch: [f64; 2],
    pub prismatic_q: [f64; 2],
    pub revolute_pitch: [f64; 2],
    pub revolute_radius: [f64; 2],
    pub revolute_q: [f64; 2],
}

impl Default for ActionBounds {
    fn default() -> Self {
        use std::f64::consts::PI;
        Self {
            prismatic_pitch: [-PI, 0.0],
            prismatic_q: [-0.25, 0.25],
            revolute_pitch: [0.0, 2.0 * PI],
            revolute_radius: [0.055, 0.15],
            revolute_q: [-PI / 2.0, 0.0],
        }
    }
}

/// §3: the fixed context camera and the crop.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct CameraConfig {
    pub eye: [f64; 3],
    pub target: [f64; 3],
    pub vertical_fov_deg: f64,
    pub width: u32,
    pub height: u32,
    /// Crop rows [start, end) and columns [start, end) of the full frame.
    pub crop_rows: [u32; 2],
    pub crop_cols: [u32; 2],
    /// Flat shading: pixel = floor(ambient · 255 · material RGB).
    pub ambient: f64,
    /// Where pixel (c, r) samples the pinhole model, relative to its centre (c + ½, r + ½).
    /// The reference's TinyRenderer samples at (c, r + 1): its full renders show the board on
    /// rows 7–148 and columns 44–161, which (−0.5, +0.5) reproduces. (0, 0) is plain
    /// pixel-centre sampling.
    pub sample_offset_px: [f64; 2],
    /// ImageNet normalisation applied before the network (§3.3).
    pub norm_mean: [f64; 3],
    pub norm_std: [f64; 3],
}

impl CameraConfig {
    /// §3.1 pinhole model: full-frame continuous (u, v) of a world point, in the reference's
    /// convention (pixel (c, r) of our frame samples (c + ½ + offset_x, r + ½ + offset_y)).
    /// The camera looks along −y from `eye`, world +x to the image's left, +z up.
    pub fn project(&self, p: [f64; 3]) -> (f64, f64) {
        let f = (self.height as f64 / 2.0) / (self.vertical_fov_deg.to_radians() / 2.0).tan();
        let d = self.eye[1] - p[1];
        let u = self.width as f64 / 2.0 - f * (p[0] - self.eye[0]) / d;
        let v = self.height as f64 / 2.0 - f * (p[2] - self.eye[2]) / d;
        (u, v)
    }

    /// The crop pixel index (col, row) whose sample point is full-image position (u, v): pixel
    /// (c, r) samples (c + ½ + offset_x, r + ½ + offset_y) of the frame, the crop starts at
    /// `crop_cols[0]`, `crop_rows[0]`.
    pub fn crop_index(&self, (u, v): (f64, f64)) -> [f64; 2] {
        [u - 0.5 - self.sample_offset_px[0] - self.crop_cols[0] as f64, v - 0.5 - self.sample_offset_px[1] - self.crop_rows[0] as f64]
    }

    /// The flat context-image colour of a material: floor(ambient · 255 · RGB) (§3.1).
    pub fn flat_rgb(&self, colour: [f64; 3]) -> [u8; 3] {
        colour.map(|c| (self.ambient * 255.0 * c).floor() as u8)
    }
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            eye: [0.0, 0.4, 0.3],
            target: [0.0, 0.0, 0.3],
            vertical_fov_deg: 60.0,
            width: 205,
            height: 154,
            crop_rows: [7, 125],
            crop_cols: [44, 160],
            ambient: 0.6,
            sample_offset_px: [-0.5, 0.5],
            norm_mean: [0.485, 0.456, 0.406],
            norm_std: [0.229, 0.224, 0.225],
        }
    }
}

/// §8.1–§8.2: the GP model and the acquisition.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct GpConfig {
    pub signal_variance: f64,
    pub prismatic_length_scales: Vec<f64>,
    pub revolute_length_scales: Vec<f64>,
    pub noise_variance: f64,
    /// Fit the white noise by marginal likelihood within these bounds, as the original does on
    /// every fit. Off by default: it stays at its lower bound 1e-5 in practice (§8.1).
    pub fit_noise: bool,
    pub noise_bounds: [f64; 2],
    pub jitter: f64,
    /// σ includes the white-noise variance (sklearn's behaviour, the reference).
    pub std_includes_noise: bool,
    pub beta: f64,
    /// Named improvement (off: the reference): the kernels see across the seams of the action
    /// parameterisation: a prismatic (p, q) is the motion (p ± π, −q), a revolute pitch is an
    /// angle (p ≡ p ± 2π) (see `gp::Seam`).
    pub seam_symmetric: bool,
    /// Named improvement (off, 0: the reference trusts the prior as it is): the GP's prior
    /// mean is w·prior(x), with the weight w ∈ [0, 1] fitted after every observation on the
    /// mechanism's own data — the generalised-least-squares estimate under a Gaussian prior
    /// w ~ N(1, prior_weight_sd²). A prior contradicted by its first tries is turned down
    /// towards GP-UCB's zero prior; one that agrees keeps w ≈ 1 (see `gp::PriorWeight`).
    pub prior_weight_sd: f64,
    /// How `gp-ucb-fitted` and `cpp-fitted` fit their kernels (unused by the reference agents).
    pub fit: HyperFitConfig,
    /// The πBO agents' acquisition (`pibo`, `pibo-fixed`; unused by the others).
    pub pibo: PiboConfig,
}

/// πBO (Hvarfner et al., ICLR 2022): x_n = argmax EI(x)·π(x)^(β/n), with π(x) ∝
/// exp(prior(x)/T) the softmax of the network's predicted reward over the action space. In
/// log space the acquisition is ln EI(x) + β·prior(x)/(n·T): only β/T matters, so β follows
/// the paper (a tenth of the budget, `protocol.max_interactions` = 100) and T is the knob.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct PiboConfig {
    /// The prior's exponent numerator β (the paper's N/10).
    pub beta: f64,
    /// The softmax temperature T of π, in metres of predicted motion: chosen on validation
    /// seeds from 0.003–1 (fitted-gp.md; lower T trusts the network more and lost on every
    /// tier where the prior is poor).
    pub temperature: f64,
}

impl Default for PiboConfig {
    fn default() -> Self {
        Self { beta: 10.0, temperature: 1.0 }
    }
}

impl PiboConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        if !(self.beta >= 0.0 && self.beta.is_finite()) {
            return Err(invalid("gp.pibo.beta", self.beta, "must be finite and ≥ 0"));
        }
        check_positive("gp.pibo.temperature", self.temperature)
    }
}

/// Type-II maximum likelihood of the kernel for the fitted agents (`gp::hyper`). The defaults
/// are BoTorch 0.18.1's `SingleTaskGP`: inputs scaled to the unit cube by the action bounds,
/// targets standardised, unit signal variance, a length-scale prior LogNormal(√2 + ½ ln d, √3)
/// with ℓ ≥ 0.025 and a noise prior LogNormal(−4, 1) with σₙ² ≥ 1e-4 (Hvarfner et al. 2024).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct HyperFitConfig {
    /// [loc offset, scale] of the LogNormal prior on each unit-cube length scale; the location
    /// is loc offset + ½ ln d.
    pub length_scale_prior: [f64; 2],
    pub length_scale_min: f64,
    /// [loc, scale] of the LogNormal prior on the standardised noise variance.
    pub noise_prior: [f64; 2],
    pub noise_min: f64,
    /// Matched observations before the first fit; with fewer the reference's kernel holds (a
    /// sample standard deviation needs two).
    pub min_points: usize,
    /// L-BFGS iterations of each start (warm start, the priors' modes, the reference's values).
    pub max_iterations: usize,
    /// Every start at each fit up to this many points; after it the previous optimum alone,
    /// except at every `restart_every`-th point (one new point moves the optimum little, and a
    /// warm start keeps the decision within its time budget at n = 100).
    pub restarts_until: usize,
    pub restart_every: usize,
    /// Past `restarts_until`, refit only at every this-many-th point (1: every point, as
    /// BoTorch); between fits the kernel and mean stay and a point is appended in O(n²).
    /// 5 left every validation median of fitted-gp.md unchanged at a third of the time.
    pub refit_every: usize,
    /// Stop when the projected gradient of the per-point objective falls below this (scipy's gtol).
    pub gradient_tolerance: f64,
    /// `cpp-fitted`'s mean is c + w·prior(x) with w ~ N(1, sd²) fitted with the kernel (a prior
    /// the mechanism's data contradict is turned down); 0 pins w = 1 and c = 0 (the network as
    /// the GP's fixed mean, as the reference's CPP). Chosen on validation seeds (fitted-gp.md).
    /// The fitted agents take this in place of `gp.prior_weight_sd`.
    pub prior_weight_sd: f64,
    /// Under a prior mean (`cpp-fitted`), the GP's amplitude σ_f after the fit is at least
    /// this, in metres (0: BoTorch's, the sample standard deviation of the rewards; the fit
    /// itself is BoTorch's either way). A wrong prior's tries all fail alike, and their
    /// millimetre spread otherwise shrinks σ below the prior's own errors: UCB retries the
    /// prior's peak to the cap. The GP without a prior keeps BoTorch's amplitude (a floor
    /// there cost doors 11 interactions on validation). Chosen on validation seeds
    /// (fitted-gp.md); the reference's σ_f is √0.005 = 0.0707.
    pub min_signal_sd: f64,
    /// Scale that floor by the prior's fitted weight w (a named improvement, off by default):
    /// the floor answers the prior's own scale, so a prior the data turn down (w → 0) takes it
    /// with it and `cpp-fitted` becomes `gp-ucb-fitted`, BoTorch's amplitude and all (faithful
    /// doors +11.5 → +4 against `gp-ucb-fitted` on test seeds; faithful-fitted.md, "The floor follows
    /// the prior's weight"; `experiments/recipes/floor-follows-weight.toml`).
    pub floor_follows_weight: bool,
    /// Keep the fitted constant of c + w·prior(x) at or above zero metres (a named improvement,
    /// off by default). Rewards are distances moved, never negative; a free constant lets a
    /// prior that fails alike wherever it is tried be shifted down (c ≈ −0.36 m at w ≈ 0.98
    /// after two tries on a door) instead of turned down, and then every untried action looks
    /// worse than the failures: the session retries them to the cap. With the bound such data
    /// turn w down instead (faithful-fitted.md, "A prior shifted down";
    /// `experiments/recipes/nonnegative-offset.toml`).
    pub nonnegative_offset: bool,
}

impl HyperFitConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        let [loc, scale] = self.length_scale_prior;
        if !loc.is_finite() {
            return Err(invalid("gp.fit.length_scale_prior", loc, "needs a finite location"));
        }
        check_positive("gp.fit.length_scale_prior (scale)", scale)?;
        if !self.noise_prior[0].is_finite() {
            return Err(invalid("gp.fit.noise_prior", self.noise_prior[0], "needs a finite location"));
        }
        check_positive("gp.fit.noise_prior (scale)", self.noise_prior[1])?;
        check_positive("gp.fit.length_scale_min", self.length_scale_min)?;
        check_positive("gp.fit.noise_min", self.noise_min)?;
        check_positive("gp.fit.gradient_tolerance", self.gradient_tolerance)?;
        if !(self.min_signal_sd >= 0.0 && self.min_signal_sd.is_finite()) {
            return Err(invalid("gp.fit.min_signal_sd", self.min_signal_sd, "must be finite and ≥ 0 (0: BoTorch's standardisation)"));
        }
        if !(self.prior_weight_sd >= 0.0 && self.prior_weight_sd.is_finite()) {
            return Err(invalid("gp.fit.prior_weight_sd", self.prior_weight_sd, "must be finite and ≥ 0 (0: the prior's weight stays 1)"));
        }
        if self.restart_every == 0 {
            return Err(invalid("gp.fit.restart_every", 0, "must be at least 1"));
        }
        if self.refit_every == 0 {
            return Err(invalid("gp.fit.refit_every", 0, "must be at least 1"));
        }
        if self.min_points < 2 {
            return Err(invalid("gp.fit.min_points", self.min_points, "must be at least 2 (a standard deviation needs two points)"));
        }
        Ok(())
    }
}

impl Default for HyperFitConfig {
    fn default() -> Self {
        Self {
            length_scale_prior: [std::f64::consts::SQRT_2, 3f64.sqrt()],
            length_scale_min: 0.025,
            noise_prior: [-4.0, 1.0],
            noise_min: 1e-4,
            min_points: 2,
            max_iterations: 50,
            restarts_until: 30,
            restart_every: 10,
            refit_every: 5,
            gradient_tolerance: 1e-5,
            prior_weight_sd: 0.5,
            min_signal_sd: 0.0707,
            floor_follows_weight: false,
            nonnegative_offset: false,
        }
    }
}

impl Default for GpConfig {
    fn default() -> Self {
        Self {
            signal_variance: 0.005,
            prismatic_length_scales: vec![0.1, 0.1],
            revolute_length_scales: vec![0.628, 0.009, 0.157],
            noise_variance: 1e-5,
            fit_noise: false,
            noise_bounds: [1e-5, 1e2],
            jitter: 1e-10,
            std_includes_noise: true,
            beta: 2.0,
            seam_symmetric: false,
            prior_weight_sd: 0.0,
            fit: HyperFitConfig::default(),
            pibo: PiboConfig::default(),
        }
    }
}

/// §8.4: coarse candidates + local refinement.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct SearchConfig {
    pub candidates_collect: usize,
    pub candidates_evaluate: usize,
    pub refine_top: usize,
    pub max_iterations: usize,
    pub gradient_tolerance: f64,
    /// L-BFGS history length.
    pub memory: usize,
    /// An exploration step (UCB, πBO) passes over actions whose kernel correlation with an
    /// action already tried exceeds this, for the best refined or coarse candidate that is not
    /// (a named improvement; 1: never, the reference). The simulator is deterministic, so such
    /// a try returns nearly what the GP already knows; fitted GP-UCB can spend 80 tries within
    /// 0.02 rad of a local maximum's pitch. 0.97 chosen on validation seeds (0.5 and 0.8 stop
    /// the fitted GP from refining; faithful-fitted.md, "Redundant tries";
    /// `experiments/recipes/no-redundant-tries.toml`). Tests (the best estimate) are exempt.
    pub redundant_correlation: f64,
}

impl Default for SearchConfig {
    fn default() -> Self {
        Self {
            candidates_collect: 500,
            candidates_evaluate: 1000,
            refine_top: 10,
            max_iterations: 100,
            gradient_tolerance: 1e-8,
            memory: 10,
            redundant_correlation: 1.0,
        }
    }
}

/// §9.1–§9.2: the prior network.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct NetworkConfig {
    pub hidden: i64,
    pub kernel_size: i64,
    pub initial_temperature: f64,
    /// Map each action parameter to [−1, 1] by its bounds before the action encoder. The
    /// reference feeds raw parameters (off by default), where the door radius spans only 0.095.
    pub normalise_actions: bool,
    /// Named improvement: the action encoder's input (raw: the reference).
    pub action_features: ActionFeatures,
    /// Named improvement: how image and action embeddings combine (concat: the reference).
    pub conditioning: Conditioning,
    /// Named improvement (1 = the reference): average-pool the image by this factor before the
    /// first convolution. The two 7 × 7 convolutions are nearly all of a training step's cost,
    /// so 2 makes training about 3× cheaper; the spatial softmax still reads keypoints to a
    /// fraction of a (now coarser) pixel.
    pub image_pool: i64,
    /// The no-image control (issue #33, off): the image encoder sees one constant blank image
    /// for every mechanism, so the network learns the reward over actions averaged over its
    /// training mechanisms — the same data, recipe and budget as the image prior, the image
    /// removed (`train --no-image`). Recorded in the checkpoint.
    pub blind: bool,
    /// Named improvement (0 = the reference's two convolutions): residual blocks between the
    /// encoder's first and last convolution — each two 3 × 3 convolutions with group
    /// normalisation and a skip — with the first convolution normalised too: a deeper encoder for
    /// images the reference's cannot fit (randomised ones). Recorded in the checkpoint; such a
    /// network is encoded by libtorch at inference, not the plain-Rust encoder.
    #[serde(skip_serializing_if = "is_zero")]
    pub residual_blocks: usize,
    /// Named improvement (unset = `hidden`, the reference): channels of the encoder's trunk
    /// (the first convolution's outputs and the residual blocks'); the last convolution still
    /// gives `hidden` keypoint maps. Recorded in the checkpoint.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub encoder_width: Option<i64>,
    /// Named improvement (off = the reference's keypoints alone): the image embedding also
    /// reads each keypoint map's peak activation (its spatial maximum, through a linear layer
    /// added to z_im's), so that what a map detects — not only where — reaches the head. The
    /// spatial softmax keeps a map's position and drops its strength; a randomised slider's
    /// track orientation is carried by which orientation-tuned maps fire, and an orientation
    /// probe reads it from the peaks, not from the positions (docs/results/studies/realistic-4.md).
    /// Recorded in the checkpoint; the plain-Rust inference encoder implements it.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub keypoint_presence: bool,
}

fn is_zero(v: &usize) -> bool {
    *v == 0
}

fn is_one(v: &usize) -> bool {
    *v == 1
}

/// `network.encoder_width` a config and a checkpoint may hold.
pub const ENCODER_WIDTH_RANGE: std::ops::RangeInclusive<i64> = 1..=512;

/// `network.residual_blocks` a config and a checkpoint may hold.
pub const RESIDUAL_BLOCKS_MAX: usize = 8;

/// The `network.image_pool` factors this build accepts, in a config and in a checkpoint alike.
pub const IMAGE_POOL_RANGE: std::ops::RangeInclusive<i64> = 1..=8;

impl Default for NetworkConfig {
    fn default() -> Self {
        Self {
            hidden: 16,
            kernel_size: 7,
            initial_temperature: 1.0,
            normalise_actions: false,
            action_features: ActionFeatures::Raw,
            conditioning: Conditioning::Concat,
            image_pool: 1,
            blind: false,
            residual_blocks: 0,
            encoder_width: None,
            keypoint_presence: false,
        }
    }
}

/// The most draws of the look per training mechanism (`training.looks`).
pub const MAX_LOOKS: usize = 32;

/// §9.3: training.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct TrainingConfig {
    pub learning_rate: f64,
    pub batch_size: usize,
    pub epochs: usize,
    pub validation_fraction: f64,
    /// Validate (and keep the best model) every this many epochs, and always at the last one
    /// (the reference validates every 5 and saves nothing when epochs < 5).
    pub validate_every: usize,
    pub seed: u64,
    /// Grouped batching (not the reference's per-interaction batches): each batch holds this
    /// many mechanisms with `interactions_per_mechanism` of their interactions, and each image
    /// is encoded once per batch. The image encoder dominates the cost, so the cost per epoch
    /// is proportional to samples / interactions_per_mechanism.
    pub mechanisms_per_batch: usize,
    pub interactions_per_mechanism: usize,
    /// libtorch intra-op threads for one training (the protocol trains several at once with 1).
    pub threads: usize,
    /// Training-data augmentation (named improvement; the reference has none, §3.3):
    /// `"symmetry"` shows each mechanism's interactions under random exact board symmetries
    /// (see `prior::augment`).
    pub augment: Augment,
    /// Learning-rate schedule over the epochs (named improvement; the reference: constant).
    pub schedule: Schedule,
    /// How interactions are batched (`grouped`, this project's default, or `reference`).
    pub batching: Batching,
    /// Where to train: `auto` (CUDA when libtorch sees a GPU, else the CPU), `cpu` or `cuda`.
    pub device: ComputeDevice,
    /// Named improvement (0 = off, the reference): weight of an auxiliary loss that asks the
    /// head's last hidden layer to predict the handle's world displacement (m) of each
    /// interaction — observed by the robot, and unlike the distance it reveals which way the
    /// mechanism moves (a door's hinge side). Training-only: the checkpoint is unchanged.
    pub displacement_weight: f64,
    /// Named improvement (0 = off, the reference): weight of an auxiliary loss that asks the
    /// image embedding alone to predict the best action the robot observed on that mechanism in
    /// the training data (its own data: no simulator ground truth), so that the embedding must
    /// carry where the reward peaks — a door's radius — in a form the head can read.
    /// Training-only: the checkpoint is unchanged. Exclusive with `displacement_weight`.
    /// A door option: a slider opens either way along its track, so its best observed action's
    /// sign is arbitrary and the loss only disturbs the embedding (docs/results/studies/slider-scaling.md).
    pub optimum_weight: f64,
    /// Named improvement (0 = off, the reference): each training image is shifted by up to this
    /// many pixels in x and y (edges replicated; DrQ's random shift), after its board symmetry,
    /// its actions unchanged (`prior::image_jitter`).
    pub shift_px: u32,
    /// Named improvement (0 = off, the reference): colour jitter (RAD's) of each training image,
    /// per channel a gain in [1 − j, 1 + j] and an offset in [−j, j] (in units of the
    /// normalised image's channel spread).
    pub colour_jitter: f64,
    /// Named improvement (0 = off, the reference): privileged supervision of the spatial
    /// softmax. Keypoint 0 is pulled onto the handle's projected centre and keypoints 1 and 2
    /// onto the ends of the mechanism's axis (a slider's track, a door's hinge line; either
    /// order), with this weight against the reward loss — the simulator knows where they are,
    /// the robot at test time does not (`prior::keypoint_targets`). Training-only.
    pub keypoint_weight: f64,
    /// Named improvement (0 = off: the coordinates alone): with `keypoint_weight`, also pull the
    /// supervised keypoints' attention maps onto a Gaussian of this σ (crop pixels) at each
    /// target — the KL divergence, DSNT's regulariser (Nibali et al. 2018) — so that a map must
    /// peak at its point rather than only average to it.
    pub keypoint_heatmap_px: f64,
    /// Named improvement (0 = off, the reference): privileged supervision of the image
    /// embedding. A readout of z_im (one hidden layer, as the head's) is asked for the mechanism's image-plane geometry —
    /// the handle's offset from the axis's middle, the axis's orientation as (cos 2φ, sin 2φ)
    /// (sign-free: a track has no first end) and its length — from the same simulator points as
    /// `keypoint_weight`, so the embedding must carry what the reward depends on (a slider's
    /// direction, a door's hinge side and radius) in a form the head can read. Training-only.
    pub geometry_weight: f64,
    /// Named improvement (1 = off, the reference: one image per mechanism): domain
    /// randomisation's other draws. Each training mechanism is also rendered under
    /// `looks − 1` further draws of `[render.randomise]` (`Randomise::draw`), and each batch
    /// shows it under one of its `looks` drawn at random — the same mechanism, the same rewards,
    /// another light, camera, colours and distractors — so that the encoder is told what does
    /// not matter. Validation reads the first draw only. Needs `[render.randomise]`.
    #[serde(skip_serializing_if = "is_one")]
    pub looks: usize,
}

impl TrainingConfig {
    /// Whether a privileged loss (`keypoint_weight`, `geometry_weight`) needs the simulator's
    /// keypoint targets of the training images.
    pub fn privileged(&self) -> bool {
        self.keypoint_weight > 0.0 || self.geometry_weight > 0.0
    }
}

/// `training.batching`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Batching {
    /// Random single-type batches of `batch_size`, image encoded per interaction.
    Reference,
    /// Batches of `mechanisms_per_batch` mechanisms with all their interactions.
    Grouped,
}

/// `training.device`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum ComputeDevice {
    #[default]
    Auto,
    Cpu,
    Cuda,
}

impl Default for TrainingConfig {
    fn default() -> Self {
        Self {
            learning_rate: 1e-3,
            batch_size: 16,
            epochs: 10,
            validation_fraction: 0.2,
            validate_every: 5,
            seed: 0,
            mechanisms_per_batch: 4,
            interactions_per_mechanism: 25,
            threads: 2,
            augment: Augment::None,
            schedule: Schedule::Constant,
            batching: Batching::Grouped,
            device: ComputeDevice::Auto,
            displacement_weight: 0.0,
            optimum_weight: 0.0,
            shift_px: 0,
            colour_jitter: 0.0,
            keypoint_weight: 0.0,
            keypoint_heatmap_px: 0.0,
            geometry_weight: 0.0,
            looks: 1,
        }
    }
}

/// `training.augment`: which training-data augmentation to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Augment {
    /// The reference: every interaction seen with its own image only.
    #[default]
    None,
    /// Random board symmetries per mechanism and batch (this module).
    Symmetry,
}

/// `network.action_features`: what the action encoder sees (see `prior::features`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum ActionFeatures {
    /// The action vector as it is (the reference).
    #[default]
    Raw,
    /// Prismatic: the displacement q·(cos p, −sin p)/q_max; revolute: (cos p, sin p, r, q).
    SeamFree,
}

/// `network.conditioning`: how the image embedding meets the action embedding.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Conditioning {
    /// [z_a, z_im] into the head (the reference).
    #[default]
    Concat,
    /// FiLM: z_a ← (1 + γ(z_im)) ⊙ z_a + β(z_im) before the concatenation, so that the head
    /// can form products of action and image features ("the angle between the commanded
    /// direction and the track seen") instead of approximating them with ReLUs.
    Film,
}

/// `training.schedule`: the learning rate of each epoch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Schedule {
    /// Adam at `learning_rate` throughout (the reference).
    #[default]
    Constant,
    /// Cosine decay from `learning_rate` to 0 over the epochs: late epochs average out the
    /// batch noise, which a constant rate leaves in the final validation error.
    Cosine,
}

impl Schedule {
    /// The rate of `epoch` (1-based) of `epochs`.
    pub fn rate(self, base: f64, epoch: usize, epochs: usize) -> f64 {
        match self {
            Schedule::Constant => base,
            Schedule::Cosine => base * 0.5 * (1.0 + (std::f64::consts::PI * (epoch - 1) as f64 / epochs.max(1) as f64).cos()),
        }
    }
}

/// §7, §10: success, caps and the evaluation protocol.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct ProtocolConfig {
    pub success_regret: f64,
    pub max_interactions: usize,
    /// Reproduce HEAD's wasted random wrong-type first action in GP-UCB (§12). Off by default.
    pub mismatched_first_action: bool,
    /// CPP-T's T: GP-UCB steps before its one best-estimate test (§10.4: 10).
    pub cpp_t_steps: usize,
    /// Named option (off = the reference): an *executed exploration action* that reaches
    /// regret < success_regret also ends the episode — the robot did open the mechanism. The
    /// count is then the exploration actions before the first successful execution, test or
    /// not (see `episode`).
    pub stop_when_opened: bool,
    /// Named option (off = the reference): each best-estimate test's result also becomes GP
    /// data, as a real robot sees what its test did. Tests still do not count as interactions;
    /// a test that fails thus informs the next one instead of being repeated.
    pub tests_become_data: bool,
}

impl Default for ProtocolConfig {
    fn default() -> Self {
        Self {
            success_regret: 0.05,
            max_interactions: 100,
            mismatched_first_action: false,
            cpp_t_steps: 10,
            stop_when_opened: false,
            tests_become_data: false,
        }
    }
}

/// `base` with `keys` on top, key by key (a nested table sets only its own keys): how an
/// experiment file's per-domain and per-agent tables refine its config. An unknown key or a
/// value of the wrong type is an error (its message), never ignored.
pub fn with_keys<T: Serialize + serde::de::DeserializeOwned>(base: &T, keys: &toml::Table) -> Result<T, String> {
    let mut merged = toml::Table::try_from(base).map_err(|e| e.to_string())?;
    deep_merge(&mut merged, keys);
    merged.try_into().map_err(|e: toml::de::Error| e.message().to_string())
}

fn deep_merge(base: &mut toml::Table, over: &toml::Table) {
    for (key, value) in over {
        match (base.get_mut(key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => deep_merge(b, o),
            _ => {
                base.insert(key.clone(), value.clone());
            }
        }
    }
}

fn invalid(field: &'static str, value: impl std::fmt::Display, why: &'static str) -> ConfigError {
    ConfigError::Invalid { field, value: value.to_string(), why }
}

fn check_interval(field: &'static str, b: [f64; 2]) -> Result<(), ConfigError> {
    if !(b[0].is_finite() && b[1].is_finite() && b[0] < b[1]) {
        return Err(invalid(field, format!("{b:?}"), "must be finite with lower < upper"));
    }
    Ok(())
}

fn check_positive(field: &'static str, v: f64) -> Result<(), ConfigError> {
    if !(v.is_finite() && v > 0.0) {
        return Err(invalid(field, v, "must be a positive finite number"));
    }
    Ok(())
}

impl Config {
    /// Reads a TOML file; keys it does not name keep their reference defaults.
    pub fn from_toml_file(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|cause| ConfigError::Read { path: path.display().to_string(), cause })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let config: Config = toml::from_str(text).map_err(|cause| ConfigError::Parse { path: origin.to_string(), cause })?;
        config.validate()?;
        Ok(config)
    }

    /// Rejects values that would make the simulation or the GP meaningless, section by section.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.render.validate()?;
        self.validate_world()?;
        self.controller.validate()?;
        self.actions.validate()?;
        self.gp.validate(&self.actions)?;
        let rc = self.search.redundant_correlation;
        if !(rc > 0.0 && rc <= 1.0) {
            return Err(invalid("search.redundant_correlation", rc, "must be in (0, 1] (1: off)"));
        }
        if self.search.candidates_collect == 0 || self.search.candidates_evaluate == 0 {
            return Err(invalid("search.candidates_*", 0, "must be at least 1"));
        }
        self.network.validate()?;
        self.camera.validate()?;
        self.training.validate()?;
        self.validate_keypoint_supervision()?;
        if self.training.looks > 1 && self.render.randomise.is_none() {
            return Err(invalid(
                "training.looks",
                self.training.looks,
                "draws other looks of each mechanism: it needs [render.randomise] (a fixed look has one)",
            ));
        }
        check_positive("protocol.success_regret", self.protocol.success_regret)
    }

    /// `training.keypoint_weight` needs an image and three keypoints to supervise.
    fn validate_keypoint_supervision(&self) -> Result<(), ConfigError> {
        let (w, g) = (self.training.keypoint_weight, self.training.geometry_weight);
        if w > 0.0 && self.network.blind {
            return Err(invalid("training.keypoint_weight", w, "needs an image: the blind network has no keypoints to supervise"));
        }
        if g > 0.0 && self.network.blind {
            return Err(invalid("training.geometry_weight", g, "needs an image: the blind network's embedding sees none"));
        }
        if w > 0.0 && self.network.hidden < 3 {
            return Err(invalid("training.keypoint_weight", w, "needs network.hidden ≥ 3 keypoints (handle and the axis's two ends)"));
        }
        Ok(())
    }

    /// The busybox, its physics and the mechanisms' ranges.
    fn validate_world(&self) -> Result<(), ConfigError> {
        check_positive("busybox.width", self.busybox.width)?;
        check_positive("busybox.height", self.busybox.height)?;
        check_positive("physics.dt", self.physics.dt)?;
        if self.physics.solver_iterations == 0 {
            return Err(invalid("physics.solver_iterations", 0, "must be at least 1"));
        }
        check_positive("slider.handle_mass", self.slider.handle_mass)?;
        check_positive("door.handle_mass", self.door.handle_mass)?;
        if !(self.slider.range_min > 0.0 && self.slider.range_min < self.slider.range_max) {
            return Err(invalid("slider.range_min", self.slider.range_min, "must be in (0, range_max)"));
        }
        if !(self.door.width_min > 0.02 && self.door.width_min < self.door.width_max) {
            return Err(invalid("door.width_min", self.door.width_min, "must be in (0.02, width_max)"));
        }
        if !(self.door.height_min > 2.0 * self.door.handle_z_margin && self.door.height_min < self.door.height_max) {
            return Err(invalid("door.height_min", self.door.height_min, "must exceed 2·handle_z_margin and be < height_max"));
        }
        Ok(())
    }
}

impl ControllerConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        check_positive("controller.trajectory_step", self.trajectory_step)?;
        check_positive("controller.waypoint_tolerance", self.waypoint_tolerance)?;
        if self.stall_window < 2 {
            return Err(invalid("controller.stall_window", self.stall_window, "must be at least 2"));
        }
        Ok(())
    }
}

impl ActionBounds {
    fn validate(&self) -> Result<(), ConfigError> {
        check_interval("actions.prismatic_pitch", self.prismatic_pitch)?;
        check_interval("actions.prismatic_q", self.prismatic_q)?;
        check_interval("actions.revolute_pitch", self.revolute_pitch)?;
        check_interval("actions.revolute_radius", self.revolute_radius)?;
        check_interval("actions.revolute_q", self.revolute_q)
    }
}

impl GpConfig {
    /// The kernel, the acquisition and the fits; `actions` for the seam-symmetric kernel's spans.
    fn validate(&self, actions: &ActionBounds) -> Result<(), ConfigError> {
        check_positive("gp.signal_variance", self.signal_variance)?;
        if !(self.noise_variance.is_finite() && self.noise_variance >= 0.0) {
            return Err(invalid("gp.noise_variance", self.noise_variance, "must be ≥ 0"));
        }
        if !(self.jitter.is_finite() && self.jitter >= 0.0) {
            return Err(invalid("gp.jitter", self.jitter, "must be ≥ 0"));
        }
        self.validate_length_scales(actions)?;
        if !(self.prior_weight_sd >= 0.0 && self.prior_weight_sd.is_finite()) {
            return Err(invalid("gp.prior_weight_sd", self.prior_weight_sd, "must be 0 (off) or a positive number"));
        }
        if !(self.beta.is_finite() && self.beta >= 0.0) {
            return Err(invalid("gp.beta", self.beta, "must be ≥ 0"));
        }
        if self.fit_noise {
            check_interval("gp.noise_bounds", self.noise_bounds)?;
        }
        self.fit.validate()?;
        self.pibo.validate()
    }

    fn validate_length_scales(&self, actions: &ActionBounds) -> Result<(), ConfigError> {
        if self.prismatic_length_scales.len() != 2 {
            return Err(invalid("gp.prismatic_length_scales", format!("{:?}", self.prismatic_length_scales), "needs 2 values (pitch, q)"));
        }
        if self.revolute_length_scales.len() != 3 {
            return Err(invalid(
                "gp.revolute_length_scales",
                format!("{:?}", self.revolute_length_scales),
                "needs 3 values (pitch, radius, q)",
            ));
        }
        if self.seam_symmetric {
            let span = |b: [f64; 2]| b[1] - b[0];
            let (pp, rp) = (span(actions.prismatic_pitch), span(actions.revolute_pitch));
            if (pp - std::f64::consts::PI).abs() > 1e-9 || (rp - 2.0 * std::f64::consts::PI).abs() > 1e-9 {
                return Err(invalid("gp.seam_symmetric", true, "needs pitch bounds spanning π (prismatic) and 2π (revolute)"));
            }
            let (lp, lr) = (self.prismatic_length_scales[0], self.revolute_length_scales[0]);
            if lp > pp / 8.0 || lr > rp / 8.0 {
                return Err(invalid("gp.seam_symmetric", true, "needs pitch length scales below 1/8 of the pitch span"));
            }
        }
        for &l in self.prismatic_length_scales.iter().chain(&self.revolute_length_scales) {
            check_positive("gp.*_length_scales", l)?;
        }
        Ok(())
    }
}

impl NetworkConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        if !IMAGE_POOL_RANGE.contains(&self.image_pool) {
            return Err(invalid("network.image_pool", self.image_pool, "must be 1 (none) … 8"));
        }
        check_positive("network.initial_temperature", self.initial_temperature)?;
        if self.hidden < 1 {
            return Err(invalid("network.hidden", self.hidden, "must be at least 1"));
        }
        if self.residual_blocks > RESIDUAL_BLOCKS_MAX {
            return Err(invalid("network.residual_blocks", self.residual_blocks, "must be 0 (the reference) … 8"));
        }
        if let Some(w) = self.encoder_width
            && !ENCODER_WIDTH_RANGE.contains(&w)
        {
            return Err(invalid("network.encoder_width", w, "must be 1 … 512 channels (unset: network.hidden)"));
        }
        Ok(())
    }
}

impl CameraConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        if self.width == 0 || self.height == 0 {
            return Err(invalid("camera.width/height", 0, "must be positive"));
        }
        if self.crop_rows[1] > self.height
            || self.crop_cols[1] > self.width
            || self.crop_rows[0] >= self.crop_rows[1]
            || self.crop_cols[0] >= self.crop_cols[1]
        {
            return Err(invalid(
                "camera.crop_rows/crop_cols",
                format!("{:?} {:?}", self.crop_rows, self.crop_cols),
                "must be non-empty and inside the frame",
            ));
        }
        Ok(())
    }
}

impl TrainingConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        check_positive("training.learning_rate", self.learning_rate)?;
        for (field, v) in [
            ("training.batch_size", self.batch_size),
            ("training.mechanisms_per_batch", self.mechanisms_per_batch),
            ("training.interactions_per_mechanism", self.interactions_per_mechanism),
            ("training.threads", self.threads),
        ] {
            if v == 0 {
                return Err(invalid(field, 0, "must be at least 1"));
            }
        }
        if !(self.validation_fraction >= 0.0 && self.validation_fraction < 1.0) {
            return Err(invalid("training.validation_fraction", self.validation_fraction, "must be in [0, 1)"));
        }
        for (field, w) in [
            ("training.displacement_weight", self.displacement_weight),
            ("training.optimum_weight", self.optimum_weight),
            ("training.keypoint_weight", self.keypoint_weight),
            ("training.geometry_weight", self.geometry_weight),
        ] {
            if !(w.is_finite() && w >= 0.0) {
                return Err(invalid(field, w, "must be a finite number ≥ 0 (0: off)"));
            }
        }
        if !(1..=MAX_LOOKS).contains(&self.looks) {
            return Err(invalid("training.looks", self.looks, "must be 1 (off) … 32 draws of the look per mechanism"));
        }
        if self.shift_px > 8 {
            return Err(invalid("training.shift_px", self.shift_px, "must be 0 … 8 pixels (0: off)"));
        }
        if !(self.keypoint_heatmap_px.is_finite() && (0.0..=20.0).contains(&self.keypoint_heatmap_px)) {
            return Err(invalid("training.keypoint_heatmap_px", self.keypoint_heatmap_px, "must be 0 (off) … 20 pixels"));
        }
        if self.keypoint_heatmap_px > 0.0 && self.keypoint_weight == 0.0 {
            return Err(invalid(
                "training.keypoint_heatmap_px",
                self.keypoint_heatmap_px,
                "supervises keypoints: set training.keypoint_weight too",
            ));
        }
        if !(self.colour_jitter.is_finite() && (0.0..=0.5).contains(&self.colour_jitter)) {
            return Err(invalid("training.colour_jitter", self.colour_jitter, "must be 0 … 0.5 (0: off)"));
        }
        if self.displacement_weight > 0.0 && self.optimum_weight > 0.0 {
            return Err(invalid(
                "training.optimum_weight",
                self.optimum_weight,
                "cannot be combined with training.displacement_weight: choose one auxiliary loss",
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_reference_numbers() {
        let c = Config::default();
        c.validate().unwrap();
        assert_eq!(c.gp.signal_variance, 0.005);
        assert_eq!(c.gp.revolute_length_scales, vec![0.628, 0.009, 0.157]);
        assert_eq!(c.controller.prismatic_k, 30.0);
        assert_eq!(c.controller.revolute_d, -15.0);
        assert_eq!(c.camera.crop_rows, [7, 125]);
        assert_eq!(c.search.candidates_evaluate, 1000);
    }

    #[test]
    fn partial_toml_overrides_and_unknown_keys_fail() {
        let c = Config::from_toml_str("[gp]\nbeta = 5.0\n", "test").unwrap();
        assert_eq!(c.gp.beta, 5.0);
        assert_eq!(c.gp.noise_variance, 1e-5);
        let err = Config::from_toml_str("[gp]\nbeat = 5.0\n", "test").unwrap_err();
        assert!(err.to_string().contains("beat"), "{err}");
        let err = Config::from_toml_str("[physics]\ndt = -1.0\n", "test").unwrap_err();
        assert!(err.to_string().contains("physics.dt"), "{err}");
        let err = Config::from_toml_str("[gp]\nrevolute_length_scales = [0.1]\n", "test").unwrap_err();
        assert!(err.to_string().contains("revolute_length_scales"), "{err}");
        let err = Config::from_toml_str("[network]\ninitial_temperature = 0.0\n", "test").unwrap_err();
        assert!(err.to_string().contains("network.initial_temperature"), "{err}");
        let err = Config::from_toml_str("[gp]\nseam_symmetric = true\nprismatic_length_scales = [1.0, 0.1]\n", "test").unwrap_err();
        assert!(err.to_string().contains("gp.seam_symmetric"), "{err}");
        let err = Config::from_toml_str("[training]\naugment = \"rotate\"\n", "test").unwrap_err();
        assert!(err.to_string().contains("rotate"), "{err}");
        for bad in ["0.0", "1.5", "nan"] {
            let err = Config::from_toml_str(&format!("[search]\nredundant_correlation = {bad}\n"), "test").unwrap_err();
            assert!(err.to_string().contains("search.redundant_correlation"), "{bad}: {err}");
        }
    }
}
