//! Exact Gaussian-process regression over the action space (spec §8.1–§8.3).
//!
//! The GP models the residual y − prior(x) with a squared-exponential kernel plus white noise.
//! Observations are added by an O(n²) Cholesky append, never a refit; a refit (with
//! scale-relative jitter retries) happens only when the append fails or the noise is re-fitted.

mod ei;
pub mod hyper;
mod lbfgs;
mod prior_weight;
mod search;

pub use lbfgs::{Bounds, LbfgsOptions, LbfgsResult, minimize_box};
pub use prior_weight::{ScaledPrior, fit_prior_weight};
pub use search::{
    Acquisition, CandidateSet, Decision, GridValues, Guided, SearchOptions, acquisition_with_gradient, decide, decide_guided, passed_over,
};

use crate::action::PolicyType;
use crate::config::GpConfig;

/// Why the GP could not answer.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum GpError {
    #[error("kernel matrix of {n} points is not positive definite even with jitter {jitter:e}; the data may hold non-finite values")]
    NotPositiveDefinite { n: usize, jitter: f64 },
    #[error("point has {got} coordinates, the GP has {expected}")]
    Dimension { expected: usize, got: usize },
    #[error("observation is not finite (x = {x:?}, y = {y})")]
    NonFinite { x: Vec<f64>, y: f64 },
    #[error("no start of the kernel fit on {n} points reached a finite marginal likelihood")]
    HyperFit { n: usize },
}

use crate::linalg::{axpy, dot};

/// Squared-exponential kernel σ_f²·exp(−½ Σ ((a−b)/ℓ)²) plus white noise on the training
/// diagonal (the cross-covariance has none, as in scikit-learn's WhiteKernel).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Kernel {
    pub signal_variance: f64,
    pub length_scales: Vec<f64>,
    pub noise_variance: f64,
    pub jitter: f64,
    /// The seam the kernel sees across (none: the reference).
    #[serde(default)]
    pub seam: Seam,
}

/// Seams of the action parameterisation that the kernel can see across (`gp.seam_symmetric`).
/// The kernel becomes k(a, b) + k(a, g b) + k(a, g⁻¹ b). The squared exponential is invariant
/// under g (an isometry), and with pitch length scales far below the shift the further images
/// are below f64 resolution, so this is the kernel of functions that take equal values on
/// equal motions. A point's own images lie a whole shift away, so the prior variance stays σ_f².
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum Seam {
    #[default]
    None,
    /// Prismatic: g(p, q) = (p + π, −q), the same motion written from the other pitch bound.
    Prismatic,
    /// Revolute: g(p, r, q) = (p + 2π, r, q), pitch being an angle.
    Periodic,
}

impl Kernel {
    pub fn for_policy(policy: PolicyType, gp: &GpConfig) -> Self {
        let length_scales = match policy {
            PolicyType::Prismatic => gp.prismatic_length_scales.clone(),
            PolicyType::Revolute => gp.revolute_length_scales.clone(),
        };
        Kernel {
            signal_variance: gp.signal_variance,
            length_scales,
            noise_variance: gp.noise_variance,
            jitter: gp.jitter,
            seam: match (gp.seam_symmetric, policy) {
                (false, _) => Seam::None,
                (true, PolicyType::Prismatic) => Seam::Prismatic,
                (true, PolicyType::Revolute) => Seam::Periodic,
            },
        }
    }

    /// The point b and its images g b and g⁻¹ b across the seam (the first `dim` entries;
    /// action vectors have at most 3).
    fn images(&self, b: &[f64]) -> [[f64; 3]; 3] {
        use std::f64::consts::{PI, TAU};
        let mut out = [[0.0; 3]; 3];
        for v in out.iter_mut() {
            v[..b.len()].copy_from_slice(b);
        }
        let (shift, flip) = if self.seam == Seam::Prismatic { (PI, true) } else { (TAU, false) };
        out[1][0] += shift;
        out[2][0] -= shift;
        if flip {
            out[1][1] = -out[1][1];
            out[2][1] = -out[2][1];
        }
        out
    }

    /// The plain squared exponential.
    #[inline]
    fn se(&self, a: &[f64], b: &[f64]) -> f64 {
        let mut s = 0.0;
        for ((x, y), l) in a.iter().zip(b).zip(&self.length_scales) {
            let d = (x - y) / l;
            s += d * d;
        }
        self.signal_variance * (-0.5 * s).exp()
    }

    pub fn dim(&self) -> usize {
        self.length_scales.len()
    }

    #[inline]
    pub fn k(&self, a: &[f64], b: &[f64]) -> f64 {
        if self.seam == Seam::None { self.se(a, b) } else { self.images(b).iter().map(|g| self.se(a, &g[..b.len()])).sum() }
    }

    /// Adds ∂k(b, x)/∂x, scaled by `scale`, to `grad` (for the seam-symmetric kernel).
    fn add_gradient(&self, b: &[f64], x: &[f64], scale: f64, grad: &mut [f64]) {
        for g in self.images(b) {
            let k = self.se(x, &g[..b.len()]);
            for (j, gj) in grad.iter_mut().enumerate() {
                let l = self.length_scales[j];
                *gj += scale * k * -(x[j] - g[j]) / (l * l);
            }
        }
    }
}

/// A prior mean over the action space: the learned network, or nothing.
pub trait PriorMean: Send + Sync {
    /// Prior at each point of a row-major batch `xs` (len = n·dim) into `out` (len n).
    fn mean_batch(&self, xs: &[f64], dim: usize, out: &mut [f64]);

    /// Prior and its gradient at one point, when cheap; `None` means finite differences.
    fn mean_and_gradient(&self, _x: &[f64], _grad: &mut [f64]) -> Option<f64> {
        None
    }

    fn mean(&self, x: &[f64]) -> f64 {
        let mut out = [0.0];
        self.mean_batch(x, x.len(), &mut out);
        out[0]
    }

    /// The kernel this prior file was pre-trained with (the `pretrained-gp` agent's), if any.
    fn pretrained_kernel(&self) -> Option<&PretrainedKernel> {
        None
    }
}

/// A kernel fitted across the L training mechanisms (`articulate pretrain-kernel`, the
/// pre-trained GP of Wang, Kim and Kaelbling 2018), carried in the no-image prior's file so
/// that the prior mean and the kernel learned from the same data travel together.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PretrainedKernel {
    pub signal_variance: f64,
    /// One per action dimension of the domain's matched policy.
    pub length_scales: Vec<f64>,
    pub noise_variance: f64,
}

impl PretrainedKernel {
    /// `gp` with this kernel in place of the reference's for `policy`; None if the length
    /// scales do not match the policy's dimension or a value is not positive and finite.
    pub fn apply(&self, policy: PolicyType, gp: &GpConfig) -> Option<GpConfig> {
        let ok = |v: f64| v.is_finite() && v > 0.0;
        let valid = self.length_scales.len() == policy.dim()
            && self.length_scales.iter().all(|&l| ok(l))
            && ok(self.signal_variance)
            && ok(self.noise_variance);
        valid.then(|| {
            let mut out = gp.clone();
            (out.signal_variance, out.noise_variance) = (self.signal_variance, self.noise_variance);
            match policy {
                PolicyType::Prismatic => out.prismatic_length_scales = self.length_scales.clone(),
                PolicyType::Revolute => out.revolute_length_scales = self.length_scales.clone(),
            }
            out
        })
    }
}

/// The mean of several priors (e.g. the protocol's models of one L as one ensemble prior):
/// averaging models trained on different mechanisms cancels part of each one's error.
pub struct EnsemblePrior(Vec<std::sync::Arc<dyn PriorMean>>);

impl EnsemblePrior {
    /// `None` for no members: an empty ensemble has no mean.
    pub fn new(members: Vec<std::sync::Arc<dyn PriorMean>>) -> Option<Self> {
        (!members.is_empty()).then_some(EnsemblePrior(members))
    }
}

impl PriorMean for EnsemblePrior {
    /// The members' kernel when they all carry the same one (else none: no single kernel).
    fn pretrained_kernel(&self) -> Option<&PretrainedKernel> {
        let first = self.0.first()?.pretrained_kernel()?;
        self.0.iter().all(|m| m.pretrained_kernel() == Some(first)).then_some(first)
    }

    fn mean_batch(&self, xs: &[f64], dim: usize, out: &mut [f64]) {
        let mut member = vec![0.0; out.len()];
        out.fill(0.0);
        for p in &self.0 {
            p.mean_batch(xs, dim, &mut member);
            out.iter_mut().zip(&member).for_each(|(o, m)| *o += m);
        }
        let n = self.0.len() as f64;
        out.iter_mut().for_each(|o| *o /= n);
    }

    fn mean_and_gradient(&self, x: &[f64], grad: &mut [f64]) -> Option<f64> {
        let (mut sum, mut g) = (0.0, vec![0.0; grad.len()]);
        grad.fill(0.0);
        for p in &self.0 {
            sum += p.mean_and_gradient(x, &mut g)?;
            grad.iter_mut().zip(&g).for_each(|(a, b)| *a += b);
        }
        let n = self.0.len() as f64;
        grad.iter_mut().for_each(|a| *a /= n);
        Some(sum / n)
    }
}

/// No prior: zero everywhere.
#[derive(Debug, Clone, Copy, Default)]
pub struct ZeroPrior;

impl PriorMean for ZeroPrior {
    fn mean_batch(&self, _xs: &[f64], _dim: usize, out: &mut [f64]) {
        out.fill(0.0);
    }
    fn mean_and_gradient(&self, _x: &[f64], grad: &mut [f64]) -> Option<f64> {
        grad.fill(0.0);
        Some(0.0)
    }
}

/// Posterior at one point: mean of the residual, latent variance, and the same with noise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prediction {
    pub mean: f64,
    pub var_latent: f64,
    pub noise_variance: f64,
}

impl Prediction {
    pub fn std(&self, include_noise: bool) -> f64 {
        if include_noise { (self.var_latent + self.noise_variance).sqrt() } else { self.var_latent.sqrt() }
    }
}

/// Exact GP regression on residual targets.
#[derive(Debug, Clone)]
pub struct Gp {
    kernel: Kernel,
    dim: usize,
    /// Training inputs, row-major n × dim.
    x: Vec<f64>,
    /// Residual targets y − prior(x).
    r: Vec<f64>,
    /// Lower Cholesky factor of K + (σₙ² + jitter)·I, row i holds i + 1 entries.
    chol: Vec<Vec<f64>>,
    /// z = L⁻¹ r, and α = L⁻ᵀ z = K⁻¹ r.
    z: Vec<f64>,
    alpha: Vec<f64>,
    /// Diagonal jitter actually in use (grows on retries).
    jitter: f64,
    /// Bumped on every refit, so candidate caches know when to rebuild.
    generation: u64,
    /// Bumped when the targets change under the same factor (the caches' means follow).
    targets_generation: u64,
}

impl Gp {
    pub fn new(kernel: Kernel) -> Self {
        let dim = kernel.dim();
        let jitter = kernel.jitter;
        Gp { kernel, dim, x: vec![], r: vec![], chol: vec![], z: vec![], alpha: vec![], jitter, generation: 0, targets_generation: 0 }
    }

    pub fn kernel(&self) -> &Kernel {
        &self.kernel
    }

    pub fn dim(&self) -> usize {
        self.dim
    }

    pub fn len(&self) -> usize {
        self.r.len()
    }

    pub fn is_empty(&self) -> bool {
        self.r.is_empty()
    }

    pub fn generation(&self) -> u64 {
        self.generation
    }

    pub fn targets_generation(&self) -> u64 {
        self.targets_generation
    }

    /// The training inputs, row-major n × dim.
    pub fn inputs(&self) -> &[f64] {
        &self.x
    }

    pub fn point(&self, i: usize) -> &[f64] {
        &self.x[i * self.dim..(i + 1) * self.dim]
    }

    pub fn residuals(&self) -> &[f64] {
        &self.r
    }

    pub(crate) fn chol_row(&self, i: usize) -> &[f64] {
        &self.chol[i]
    }

    pub(crate) fn z(&self) -> &[f64] {
        &self.z
    }

    fn diag(&self) -> f64 {
        self.kernel.signal_variance + self.kernel.noise_variance + self.jitter
    }

    /// Forward substitution: solves L v = b in place.
    fn solve_lower(&self, b: &mut [f64]) {
        for i in 0..b.len() {
            let row = &self.chol[i];
            let s = b[i] - dot(&row[..i], &b[..i]);
            b[i] = s / row[i];
        }
    }

    /// Back substitution: solves Lᵀ w = v in place.
    fn solve_upper(&self, v: &mut [f64]) {
        for i in (0..v.len()).rev() {
            let row = &self.chol[i];
            let wi = v[i] / row[i];
            v[i] = wi;
            axpy(wi, &row[..i], &mut v[..i]);
        }
    }

    /// Adds one observation (x, residual target) with an O(n²) Cholesky append.
    pub fn add(&mut self, x: &[f64], residual: f64) -> Result<(), GpError> {
        if x.len() != self.dim {
            return Err(GpError::Dimension { expected: self.dim, got: x.len() });
        }
        if !residual.is_finite() || x.iter().any(|v| !v.is_finite()) {
            return Err(GpError::NonFinite { x: x.to_vec(), y: residual });
        }
        let n = self.len();
        let mut l: Vec<f64> = (0..n).map(|i| self.kernel.k(self.point(i), x)).collect();
        self.solve_lower(&mut l);
        let d2 = self.diag() - l.iter().map(|v| v * v).sum::<f64>();
        self.x.extend_from_slice(x);
        self.r.push(residual);
        if d2 > self.diag() * 1e-14 && d2.is_finite() {
            let lnn = d2.sqrt();
            let zn = (residual - l.iter().zip(&self.z).map(|(a, b)| a * b).sum::<f64>()) / lnn;
            l.push(lnn);
            self.chol.push(l);
            self.z.push(zn);
            self.alpha = self.z.clone();
            let mut alpha = std::mem::take(&mut self.alpha);
            self.solve_upper(&mut alpha);
            self.alpha = alpha;
            Ok(())
        } else {
            // The append lost positive definiteness (e.g. zero noise and a duplicate point).
            let result = self.refit();
            if result.is_err() {
                // Drop the point again and keep the previous, valid posterior.
                self.x.truncate(n * self.dim);
                self.r.truncate(n);
                self.refit_quiet();
            }
            result
        }
    }

    /// K⁻¹ b with the current factor (K the kernel matrix of the points, noise included).
    pub fn solve(&self, b: &[f64]) -> Vec<f64> {
        let mut v = b.to_vec();
        self.solve_lower(&mut v);
        self.solve_upper(&mut v);
        v
    }

    /// Replaces every residual target, e.g. after the prior's weight changed; the points, and
    /// so the factor, stay.
    pub fn set_residuals(&mut self, residuals: Vec<f64>) -> Result<(), GpError> {
        if residuals.len() != self.len() {
            return Err(GpError::Dimension { expected: self.len(), got: residuals.len() });
        }
        if let Some(&y) = residuals.iter().find(|r| !r.is_finite()) {
            return Err(GpError::NonFinite { x: vec![], y });
        }
        self.r = residuals;
        self.targets_generation += 1;
        self.solve_targets();
        Ok(())
    }

    /// Replaces the kernel and every residual target and refits (the fitted agents); on
    /// failure the previous kernel, targets and posterior stay.
    pub fn set_kernel(&mut self, kernel: Kernel, residuals: Vec<f64>) -> Result<(), GpError> {
        if kernel.dim() != self.dim || residuals.len() != self.len() {
            return Err(GpError::Dimension { expected: self.len(), got: residuals.len() });
        }
        if let Some(&y) = residuals.iter().find(|r| !r.is_finite()) {
            return Err(GpError::NonFinite { x: vec![], y });
        }
        let previous = (std::mem::replace(&mut self.kernel, kernel), std::mem::replace(&mut self.r, residuals), self.jitter);
        self.jitter = self.kernel.jitter;
        let result = self.refit();
        if result.is_err() {
            (self.kernel, self.r, self.jitter) = previous;
            self.refit_quiet();
        }
        result
    }

    /// Rebuilds the factorisation from scratch, retrying with scale-relative jitter.
    pub fn refit(&mut self) -> Result<(), GpError> {
        let n = self.len();
        let scale = self.kernel.signal_variance + self.kernel.noise_variance;
        let mut jitter = self.kernel.jitter;
        for attempt in 0..8 {
            if attempt > 0 {
                jitter = jitter.max(0.0) + scale * 1e-10 * 10f64.powi(attempt);
            }
            if let Some(chol) = self.factor(jitter) {
                self.install(chol, jitter);
                return Ok(());
            }
        }
        Err(GpError::NotPositiveDefinite { n, jitter })
    }

    fn refit_quiet(&mut self) {
        if let Some(chol) = self.factor(self.jitter) {
            self.install(chol, self.jitter);
        }
    }

    /// Takes a new factor and recomputes z = L⁻¹ r and α = L⁻ᵀ z from it.
    fn install(&mut self, chol: Vec<Vec<f64>>, jitter: f64) {
        self.chol = chol;
        self.jitter = jitter;
        self.generation += 1;
        self.solve_targets();
    }

    /// z = L⁻¹ r and α = L⁻ᵀ z under the current factor.
    fn solve_targets(&mut self) {
        let mut z = self.r.clone();
        self.solve_lower(&mut z);
        self.z = z.clone();
        self.solve_upper(&mut z);
        self.alpha = z;
    }

    fn factor(&self, jitter: f64) -> Option<Vec<Vec<f64>>> {
        let n = self.len();
        let diag = self.kernel.signal_variance + self.kernel.noise_variance + jitter;
        let mut chol: Vec<Vec<f64>> = Vec::with_capacity(n);
        for i in 0..n {
            let mut row = vec![0.0; i + 1];
            for j in 0..=i {
                let kij = if i == j { diag } else { self.kernel.k(self.point(i), self.point(j)) };
                let mut s = kij;
                let lj: &[f64] = if j == i { &row } else { &chol[j] };
                for k in 0..j {
                    s -= row[k] * lj[k];
                }
                if i == j {
                    if s.is_nan() || s <= 0.0 || s.is_infinite() {
                        return None;
                    }
                    row[j] = s.sqrt();
                } else {
                    row[j] = s / chol[j][j];
                }
            }
            chol.push(row);
        }
        Some(chol)
    }

    /// Replaces the white-noise variance and refits.
    pub fn set_noise_variance(&mut self, noise: f64) -> Result<(), GpError> {
        self.kernel.noise_variance = noise;
        self.jitter = self.kernel.jitter;
        self.refit()
    }

    /// Fits the noise by maximum marginal likelihood in `bounds` (golden section on log σₙ²).
    pub fn fit_noise(&mut self, bounds: [f64; 2]) -> Result<f64, GpError> {
        if self.is_empty() {
            return Ok(self.kernel.noise_variance);
        }
        let (mut a, mut b) = (bounds[0].ln(), bounds[1].ln());
        let g = (5f64.sqrt() - 1.0) / 2.0;
        let eval = |gp: &mut Gp, log_noise: f64| -> Result<f64, GpError> {
            gp.set_noise_variance(log_noise.exp())?;
            Ok(gp.log_marginal_likelihood())
        };
        let mut c = b - g * (b - a);
        let mut d = a + g * (b - a);
        let mut fc = eval(self, c)?;
        let mut fd = eval(self, d)?;
        for _ in 0..40 {
            if fc > fd {
                b = d;
                d = c;
                fd = fc;
                c = b - g * (b - a);
                fc = eval(self, c)?;
            } else {
                a = c;
                c = d;
                fc = fd;
                d = a + g * (b - a);
                fd = eval(self, d)?;
            }
        }
        // Compare with the bounds themselves (the optimum often sits on the lower bound).
        let mut best = (if fc > fd { c } else { d }, fc.max(fd));
        for edge in [bounds[0].ln(), bounds[1].ln()] {
            let f = eval(self, edge)?;
            if f > best.1 {
                best = (edge, f);
            }
        }
        let noise = best.0.exp().clamp(bounds[0], bounds[1]);
        self.set_noise_variance(noise)?;
        Ok(noise)
    }

    /// log p(r | X) = −½ rᵀα − Σ log Lᵢᵢ − n/2 log 2π; `None` without data.
    pub fn log_marginal_likelihood(&self) -> f64 {
        let n = self.len() as f64;
        let fit: f64 = self.r.iter().zip(&self.alpha).map(|(a, b)| a * b).sum();
        let logdet: f64 = self.chol.iter().enumerate().map(|(i, row)| row[i].ln()).sum();
        -0.5 * fit - logdet - 0.5 * n * (2.0 * std::f64::consts::PI).ln()
    }

    /// Posterior of the residual at one point.
    pub fn predict(&self, x: &[f64]) -> Prediction {
        let mut v: Vec<f64> = (0..self.len()).map(|i| self.kernel.k(self.point(i), x)).collect();
        let mean = v.iter().zip(&self.alpha).map(|(a, b)| a * b).sum();
        self.solve_lower(&mut v);
        let var = (self.kernel.signal_variance - v.iter().map(|a| a * a).sum::<f64>()).max(0.0);
        Prediction { mean, var_latent: var, noise_variance: self.kernel.noise_variance }
    }

    /// Posterior mean, standard deviation and their gradients with respect to x.
    pub fn predict_with_gradient(&self, x: &[f64], include_noise: bool, dmean: &mut [f64], dstd: &mut [f64]) -> (f64, f64) {
        let n = self.len();
        let d = self.dim;
        dmean.fill(0.0);
        dstd.fill(0.0);
        let kstar: Vec<f64> = (0..n).map(|i| self.kernel.k(self.point(i), x)).collect();
        let mean: f64 = kstar.iter().zip(&self.alpha).map(|(a, b)| a * b).sum();
        let mut w = kstar.clone();
        self.solve_lower(&mut w);
        let var_latent = (self.kernel.signal_variance - w.iter().map(|a| a * a).sum::<f64>()).max(0.0);
        let var = var_latent + if include_noise { self.kernel.noise_variance } else { 0.0 };
        let std = var.sqrt();
        self.solve_upper(&mut w); // w = K⁻¹ k*
        // ∂k_i/∂x_d = −k_i (x_d − x_i,d)/ℓ_d²; ∂μ = Σ α_i ∂k_i; ∂σ² = −2 Σ w_i ∂k_i.
        if self.kernel.seam != Seam::None {
            for (i, (&wi, &ai)) in w.iter().zip(&self.alpha).enumerate() {
                self.kernel.add_gradient(self.point(i), x, ai, dmean);
                self.kernel.add_gradient(self.point(i), x, -2.0 * wi, dstd);
            }
        } else {
            for i in 0..n {
                let p = self.point(i);
                let ai = self.alpha[i] * kstar[i];
                let wi = w[i] * kstar[i];
                for j in 0..d {
                    let l = self.kernel.length_scales[j];
                    let g = -(x[j] - p[j]) / (l * l);
                    dmean[j] += ai * g;
                    dstd[j] += -2.0 * wi * g;
                }
            }
        }
        if std > 1e-12 && var_latent > 0.0 {
            for g in dstd.iter_mut() {
                *g /= 2.0 * std;
            }
        } else {
            dstd.fill(0.0);
        }
        (mean, std)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// a·x0 + b·x1, with its gradient.
    struct Plane(f64, f64);

    impl PriorMean for Plane {
        fn mean_batch(&self, xs: &[f64], dim: usize, out: &mut [f64]) {
            for (o, x) in out.iter_mut().zip(xs.chunks_exact(dim)) {
                *o = self.0 * x[0] + self.1 * x[1];
            }
        }
        fn mean_and_gradient(&self, x: &[f64], grad: &mut [f64]) -> Option<f64> {
            grad.copy_from_slice(&[self.0, self.1]);
            Some(self.0 * x[0] + self.1 * x[1])
        }
    }

    #[test]
    fn an_ensemble_prior_is_the_mean_of_its_members() {
        use std::sync::Arc;
        let members: Vec<Arc<dyn PriorMean>> = vec![Arc::new(Plane(1.0, 0.0)), Arc::new(Plane(0.0, 2.0)), Arc::new(Plane(2.0, 1.0))];
        let e = EnsemblePrior::new(members).unwrap();
        let mut out = [0.0; 2];
        e.mean_batch(&[1.0, 1.0, 3.0, -1.0], 2, &mut out);
        assert_eq!(out, [2.0, 2.0], "(1 + 2 + 3) / 3 and (3 - 2 + 5) / 3");
        let mut grad = [9.0; 2];
        assert_eq!(e.mean_and_gradient(&[1.0, 1.0], &mut grad), Some(2.0));
        assert_eq!(grad, [1.0, 1.0]);
        // Without every member's gradient, none (the search falls back to finite differences).
        let partial: Vec<Arc<dyn PriorMean>> = vec![Arc::new(Plane(1.0, 0.0)), Arc::new(ZeroPrior), Arc::new(NoGradient)];
        assert_eq!(EnsemblePrior::new(partial).unwrap().mean_and_gradient(&[1.0, 1.0], &mut grad), None);
        assert!(EnsemblePrior::new(Vec::new()).is_none(), "an empty ensemble has no mean");
    }

    struct NoGradient;

    impl PriorMean for NoGradient {
        fn mean_batch(&self, _xs: &[f64], _dim: usize, out: &mut [f64]) {
            out.fill(0.0);
        }
    }

    fn kernel2() -> Kernel {
        Kernel { signal_variance: 0.005, length_scales: vec![0.1, 0.1], noise_variance: 1e-5, jitter: 1e-10, seam: Seam::None }
    }

    fn data(n: usize) -> Vec<([f64; 2], f64)> {
        let mut rng = crate::mechanism::rng_for(3, 0);
        use rand::Rng;
        (0..n)
            .map(|_| {
                let x: [f64; 2] = [rng.random_range(-3.0..0.0), rng.random_range(-0.25..0.25)];
                (x, 0.1 * (x[0] * 2.0).sin() * x[1])
            })
            .collect()
    }

    #[test]
    fn incremental_update_equals_full_refit() {
        let mut inc = Gp::new(kernel2());
        for (x, y) in data(40) {
            inc.add(&x, y).unwrap();
        }
        let mut full = inc.clone();
        full.refit().unwrap();
        for (x, _) in data(60).into_iter().skip(40) {
            let (a, b) = (inc.predict(&x), full.predict(&x));
            assert!((a.mean - b.mean).abs() < 1e-12);
            assert!((a.var_latent - b.var_latent).abs() < 1e-12);
        }
        assert!((inc.log_marginal_likelihood() - full.log_marginal_likelihood()).abs() < 1e-8);
    }

    /// The hand-written factor (kept because `articulate bench` measures it 2–5× faster than
    /// nalgebra's for refits and appends, ARCHITECTURE.md) against nalgebra's dense Cholesky:
    /// the same L, α and posterior, for appended and refitted states.
    #[test]
    fn factor_and_posterior_equal_nalgebras_dense_cholesky() {
        use nalgebra::{DMatrix, DVector};
        let mut gp = Gp::new(kernel2());
        for (x, y) in data(60) {
            gp.add(&x, y).unwrap();
        }
        let n = gp.len();
        let k = DMatrix::from_fn(n, n, |i, j| if i == j { gp.diag() } else { gp.kernel.k(gp.point(i), gp.point(j)) });
        let chol = k.cholesky().expect("positive definite");
        let l = chol.l();
        for refit in [false, true] {
            if refit {
                gp.refit().unwrap();
            }
            for i in 0..n {
                for j in 0..=i {
                    assert!((gp.chol_row(i)[j] - l[(i, j)]).abs() < 1e-10 * l[(j, j)], "L[{i},{j}] (refit {refit})");
                }
            }
            let alpha = chol.solve(&DVector::from_column_slice(gp.residuals()));
            let scale = alpha.amax();
            assert!(gp.alpha.iter().zip(alpha.iter()).all(|(a, b)| (a - b).abs() < 1e-9 * scale), "alpha (refit {refit})");
            for (x, _) in data(80).into_iter().skip(60) {
                let ks = DVector::from_fn(n, |i, _| gp.kernel.k(gp.point(i), &x));
                let v = l.solve_lower_triangular(&ks).unwrap();
                let p = gp.predict(&x);
                assert!((p.mean - ks.dot(&alpha)).abs() < 1e-12);
                assert!((p.var_latent - (gp.kernel.signal_variance - v.norm_squared()).max(0.0)).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn gradients_match_finite_differences() {
        let seam = Kernel { seam: Seam::Prismatic, ..kernel2() };
        let door = Kernel {
            signal_variance: 0.005,
            length_scales: vec![0.628, 0.009, 0.157],
            noise_variance: 1e-5,
            jitter: 1e-10,
            seam: Seam::None,
        };
        for kernel in [kernel2(), door, seam] {
            let d = kernel.dim();
            let mut gp = Gp::new(kernel);
            let mut rng = crate::mechanism::rng_for(5, 0);
            use rand::Rng;
            for _ in 0..15 {
                let x: Vec<f64> = (0..d).map(|j| rng.random_range(0.0..0.3) * if j == 1 && d == 3 { 0.1 } else { 1.0 }).collect();
                gp.add(&x, rng.random_range(-0.05..0.05)).unwrap();
            }
            let x: Vec<f64> = (0..d).map(|j| if j == 1 && d == 3 { 0.012 } else { 0.13 }).collect();
            let (mut dm, mut ds) = (vec![0.0; d], vec![0.0; d]);
            gp.predict_with_gradient(&x, true, &mut dm, &mut ds);
            for j in 0..d {
                let h = 1e-6 * gp.kernel().length_scales[j];
                let (mut xp, mut xm) = (x.clone(), x.clone());
                xp[j] += h;
                xm[j] -= h;
                let (pp, pm) = (gp.predict(&xp), gp.predict(&xm));
                let fd_m = (pp.mean - pm.mean) / (2.0 * h);
                let fd_s = (pp.std(true) - pm.std(true)) / (2.0 * h);
                assert!((fd_m - dm[j]).abs() < 1e-6 * (1.0 + fd_m.abs()), "dμ/dx{j}: fd {fd_m} vs {}", dm[j]);
                assert!((fd_s - ds[j]).abs() < 1e-6 * (1.0 + fd_s.abs()), "dσ/dx{j}: fd {fd_s} vs {}", ds[j]);
            }
        }
    }

    #[test]
    fn seam_symmetric_kernel_sees_the_same_motion_across_the_pitch_bounds() {
        use std::f64::consts::PI;
        let (mut plain, mut seam) = (Gp::new(kernel2()), Gp::new(Kernel { seam: Seam::Prismatic, ..kernel2() }));
        // Data just inside pitch −π; queries at the same motions written just inside pitch 0.
        for (p, q, y) in [(-PI + 0.02, 0.2, 0.08), (-PI + 0.05, -0.1, 0.03), (-1.5, 0.1, 0.01)] {
            plain.add(&[p, q], y).unwrap();
            seam.add(&[p, q], y).unwrap();
        }
        for (p, q) in [(-PI + 0.02, 0.2), (-PI + 0.04, -0.12), (-1.4, 0.05)] {
            let (a, b) = (seam.predict(&[p, q]), seam.predict(&[p + PI, -q]));
            assert!((a.mean - b.mean).abs() < 1e-12 && (a.var_latent - b.var_latent).abs() < 1e-12, "({p}, {q}): {a:?} vs {b:?}");
        }
        // The plain kernel knows nothing across the seam; the prior variance is unchanged.
        let far = plain.predict(&[0.02, -0.2]);
        assert!(far.mean.abs() < 1e-9 && (far.var_latent - 0.005).abs() < 1e-9, "{far:?}");
        let fresh = Gp::new(Kernel { seam: Seam::Prismatic, ..kernel2() });
        assert!((fresh.kernel().k(&[-1.0, 0.1], &[-1.0, 0.1]) - 0.005).abs() < 1e-15);
        // Prismatic kernels see across (p ± π, −q), revolute ones across p ± 2π; off by default.
        let gp = crate::config::GpConfig { seam_symmetric: true, ..Default::default() };
        assert_eq!(Kernel::for_policy(PolicyType::Prismatic, &gp).seam, Seam::Prismatic);
        assert_eq!(Kernel::for_policy(PolicyType::Revolute, &gp).seam, Seam::Periodic);
        assert_eq!(Kernel::for_policy(PolicyType::Revolute, &Default::default()).seam, Seam::None);
        // Doors: pitch 0.05 and 2π − 0.05 are 0.1 rad apart.
        let mut door = Gp::new(Kernel::for_policy(PolicyType::Revolute, &gp));
        door.add(&[0.05, 0.1, -1.5], 0.1).unwrap();
        let (a, b) = (door.predict(&[0.05, 0.1, -1.5]), door.predict(&[std::f64::consts::TAU + 0.05, 0.1, -1.5]));
        assert!((a.mean - b.mean).abs() < 1e-12, "{a:?} {b:?}");
    }

    #[test]
    fn duplicates_and_singular_kernels_never_give_nan() {
        // Zero noise and zero jitter: exact duplicates make K singular.
        let mut gp =
            Gp::new(Kernel { signal_variance: 0.005, length_scales: vec![0.1, 0.1], noise_variance: 0.0, jitter: 0.0, seam: Seam::None });
        for _ in 0..5 {
            gp.add(&[-1.0, 0.1], 0.02).unwrap();
        }
        let p = gp.predict(&[-1.0, 0.1]);
        assert!(p.mean.is_finite() && p.var_latent.is_finite());
        assert!((p.mean - 0.02).abs() < 1e-4, "{p:?}");
        // Non-finite data is refused with a typed error and the GP stays usable.
        assert!(matches!(gp.add(&[f64::NAN, 0.0], 0.0), Err(GpError::NonFinite { .. })));
        assert!(gp.predict(&[0.0, 0.0]).mean.is_finite());
        assert!(matches!(gp.add(&[0.0], 0.0), Err(GpError::Dimension { .. })));
    }

    #[test]
    fn unfitted_gp_returns_the_prior_std() {
        let gp = Gp::new(kernel2());
        let p = gp.predict(&[-1.0, 0.0]);
        assert_eq!(p.mean, 0.0);
        assert!((p.std(true) - 0.07078).abs() < 1e-5);
    }

    #[test]
    fn noise_fit_stays_in_bounds() {
        let mut gp = Gp::new(kernel2());
        for (x, y) in data(30) {
            gp.add(&x, y).unwrap();
        }
        let noise = gp.fit_noise([1e-5, 1e2]).unwrap();
        assert!((1e-5..=1e2).contains(&noise));
        assert!(gp.log_marginal_likelihood().is_finite());
    }
}
