//! Type-II maximum likelihood of the kernel, for the fitted agents (`gp-ucb-fitted`,
//! `cpp-fitted`): the reference's kernel never adapts (spec §6), a fitted one learns each
//! mechanism's length scales and noise from its own tries.
//!
//! The model is BoTorch's `SingleTaskGP` (0.18): inputs scaled to the unit cube by the action
//! bounds (`Normalize`), targets standardised (`Standardize`), a unit-variance squared
//! exponential with one length scale per dimension under a LogNormal(√2 + ½ ln d, √3) prior,
//! a Gaussian noise under a LogNormal(−4, 1) prior, and (for `gp-ucb-fitted`) a constant mean.
//! The objective is GPyTorch's `ExactMarginalLogLikelihood` plus the priors' log densities,
//! divided by n, minimised here over u = (ln ℓ₁ … ln ℓ_d, ln σₙ²) by the crate's projected
//! L-BFGS on analytic gradients. The constant mean is profiled out in closed form (its
//! optimum given the kernel), which leaves the joint optimum unchanged.

use super::lbfgs::{LbfgsOptions, minimize_box};
use super::{GpError, Kernel, Seam};
use crate::config::HyperFitConfig;
use crate::linalg::{axpy, dot};

/// The GP's mean function during the fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MeanModel {
    /// A constant, fitted (BoTorch's `ConstantMean`); targets standardised by their mean and
    /// sample standard deviation. For the GP without a prior.
    Constant,
    /// Zero: the targets are already residuals of a prior mean; standardised by their root
    /// mean square only, so that zero stays the prior's prediction.
    Zero,
    /// c + w·prior(x) (`cpp-fitted` with `gp.fit.prior_weight_sd` > 0): the prior as a basis
    /// function (Rasmussen & Williams §2.7) whose weight w ~ N(1, sd²), clamped to [0, 1], and
    /// flat constant c are profiled like the constant; a prior the data contradict is turned
    /// down towards `gp-ucb-fitted`'s constant mean. Targets are the raw rewards, standardised
    /// as `Constant`'s.
    PriorAffine,
}

/// The data of one fit: raw action coordinates and their targets.
#[derive(Debug, Clone, Copy)]
pub struct FitData<'a> {
    /// Row-major n × dim.
    pub x: &'a [f64],
    pub targets: &'a [f64],
    /// hi − lo of each action dimension (the unit cube's scale).
    pub ranges: &'a [f64],
    pub seam: Seam,
    pub mean: MeanModel,
    /// The prior at each point, in the targets' units (`PriorAffine` only; else empty).
    pub prior: &'a [f64],
}

impl FitData<'_> {
    fn dim(&self) -> usize {
        self.ranges.len()
    }

    fn len(&self) -> usize {
        self.targets.len()
    }

    fn is_empty(&self) -> bool {
        self.targets.is_empty()
    }
}

/// The standardisation of the targets: t = offset + scale·ỹ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Standardisation {
    pub offset: f64,
    pub scale: f64,
}

impl Standardisation {
    /// As BoTorch's `Standardize`, except that targets with no spread (e.g. a door that has
    /// not moved yet) keep the reference's signal scale `fallback` instead of 1: the rewards are
    /// metres, and a unit scale would make the first UCB steps explore with σ ≈ 1 m.
    pub fn of(targets: &[f64], mean: MeanModel, fallback: f64) -> Self {
        let n = targets.len() as f64;
        let (offset, scale) = match mean {
            MeanModel::Constant | MeanModel::PriorAffine => {
                let m = targets.iter().sum::<f64>() / n;
                let var = targets.iter().map(|t| (t - m) * (t - m)).sum::<f64>() / (n - 1.0).max(1.0);
                (m, var.sqrt())
            }
            MeanModel::Zero => (0.0, (targets.iter().map(|t| t * t).sum::<f64>() / n).sqrt()),
        };
        let scale = if scale.is_finite() && scale >= 1e-8 { scale } else { fallback };
        Standardisation { offset, scale }
    }
}

/// The fitted hyperparameters.
#[derive(Debug, Clone, PartialEq)]
pub struct Fitted {
    /// The kernel in raw action coordinates and units (σ_f² = scale², ℓ = ℓ_unit·range).
    pub kernel: Kernel,
    /// The GP's constant mean in raw units (standardisation offset + scale·constant).
    pub mean: f64,
    /// The prior's fitted weight w (`PriorAffine`; 1 otherwise).
    pub weight: f64,
    /// u = (ln ℓ_unit…, ln σₙ²_standardised), the warm start of the next fit.
    pub u: Vec<f64>,
    /// The minimised objective −(log marginal likelihood + log prior)/n.
    pub loss: f64,
}

/// The objective at u, its gradient and the profiled constant mean (standardised units).
#[derive(Debug, Clone, PartialEq)]
pub struct Objective {
    pub loss: f64,
    pub gradient: Vec<f64>,
    /// The marginal log likelihood alone, divided by n (GPyTorch's `ExactMarginalLogLikelihood`
    /// without its added prior terms).
    pub mll: f64,
    pub constant: f64,
    /// The profiled prior weight (`PriorAffine`; 1 otherwise).
    pub weight: f64,
}

/// The unit-variance kernel of u in raw coordinates.
fn kernel_of(u: &[f64], data: &FitData, jitter: f64) -> Kernel {
    let d = data.dim();
    Kernel {
        signal_variance: 1.0,
        length_scales: (0..d).map(|j| u[j].exp() * data.ranges[j]).collect(),
        noise_variance: u[d].exp(),
        jitter,
        seam: data.seam,
    }
}

/// Lower Cholesky factor (row-major, full n × n) of a symmetric matrix; `None` if not PD.
fn cholesky(a: &[f64], n: usize) -> Option<Vec<f64>> {
    let mut l = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..=i {
            let s = a[i * n + j] - dot(&l[i * n..i * n + j], &l[j * n..j * n + j]);
            if i == j {
                if !(s > 0.0 && s.is_finite()) {
                    return None;
                }
                l[i * n + i] = s.sqrt();
            } else {
                l[i * n + j] = s / l[j * n + j];
            }
        }
    }
    Some(l)
}

/// K⁻¹ from its lower factor: L⁻¹ by forward substitution (row i of L⁻¹ = e_iᵀ L⁻¹), then
/// K⁻¹ = L⁻ᵀ L⁻¹ accumulated row by row.
fn inverse_from_factor(l: &[f64], n: usize) -> Vec<f64> {
    // Column c of L⁻¹, stored as row c of `inv_t` (so inv_t[c][i] = (L⁻¹)[i][c], zero for i < c).
    let mut inv_t = vec![0.0; n * n];
    for c in 0..n {
        let col = &mut inv_t[c * n..(c + 1) * n];
        col[c] = 1.0 / l[c * n + c];
        for i in c + 1..n {
            col[i] = -dot(&l[i * n + c..i * n + i], &col[c..i]) / l[i * n + i];
        }
    }
    // K⁻¹[a][b] = Σ_i L⁻¹[i][a] L⁻¹[i][b] = dot of columns a and b of L⁻¹.
    let mut inv = vec![0.0; n * n];
    for a in 0..n {
        for b in 0..=a {
            let v = dot(&inv_t[a * n + a..(a + 1) * n], &inv_t[b * n + a..(b + 1) * n]);
            inv[a * n + b] = v;
            inv[b * n + a] = v;
        }
    }
    inv
}

fn solve_with_factor(l: &[f64], n: usize, b: &[f64]) -> Vec<f64> {
    let mut v = b.to_vec();
    for i in 0..n {
        v[i] = (v[i] - dot(&l[i * n..i * n + i], &v[..i])) / l[i * n + i];
    }
    for i in (0..n).rev() {
        let wi = v[i] / l[i * n + i];
        v[i] = wi;
        // v[..i] −= wi · L[i][..i]
        axpy(wi, &l[i * n..i * n + i], &mut v[..i]);
    }
    v
}

/// ln of the LogNormal(loc, scale) density at e^u and its derivative with respect to u.
fn log_normal(u: f64, loc: f64, scale: f64) -> (f64, f64) {
    let z = (u - loc) / scale;
    let lp = -u - scale.ln() - 0.5 * (2.0 * std::f64::consts::PI).ln() - 0.5 * z * z;
    (lp, -1.0 - z / scale)
}

/// The objective −(log p(ỹ | u, c*, w*) + log p(u) + log p(w*))/n at u, with c* (and for
/// `PriorAffine` w*) profiled; `prior` is the prior at the points in standardised units
/// (`PriorAffine` only), `min_constant` the least c the profile may take there (−∞: none).
/// `None` where the kernel matrix is not positive definite.
pub fn objective(data: &FitData, y: &[f64], prior: &[f64], u: &[f64], cfg: &HyperFitConfig, min_constant: f64) -> Option<Objective> {
    let (n, d) = (data.len(), data.dim());
    let kernel = kernel_of(u, data, 0.0);
    let point = |i: usize| &data.x[i * d..(i + 1) * d];
    // K, and ∂K/∂u_j = Σ_images k·(Δ_j/ℓ_j)² for each j.
    let mut k = vec![0.0; n * n];
    let mut dk = vec![vec![0.0; n * n]; d];
    for a in 0..n {
        for b in 0..=a {
            let images = kernel.images(point(b));
            let copies = if kernel.seam == Seam::None { 1 } else { 3 };
            let mut kab = 0.0;
            for g in &images[..copies] {
                let g = &g[..d];
                let kg = kernel.se(point(a), g);
                kab += kg;
                for (j, dkj) in dk.iter_mut().enumerate() {
                    let r = (point(a)[j] - g[j]) / kernel.length_scales[j];
                    dkj[a * n + b] += kg * r * r;
                }
            }
            k[a * n + b] = kab;
            k[b * n + a] = kab;
            for dkj in dk.iter_mut() {
                dkj[b * n + a] = dkj[a * n + b];
            }
        }
        k[a * n + a] += kernel.noise_variance;
    }
    let l = cholesky(&k, n)?;
    let (constant, weight, penalty) = profile_mean(data.mean, &l, n, y, prior, cfg.prior_weight_sd, min_constant);
    let centred: Vec<f64> = y.iter().zip(prior.iter().chain(std::iter::repeat(&0.0))).map(|(v, p)| v - constant - weight * p).collect();
    let alpha = solve_with_factor(&l, n, &centred);
    let logdet: f64 = (0..n).map(|i| l[i * n + i].ln()).sum();
    let lml = -0.5 * dot(&centred, &alpha) - logdet - 0.5 * n as f64 * (2.0 * std::f64::consts::PI).ln();
    let inv = inverse_from_factor(&l, n);
    // ∂LML/∂θ = ½ Σ_ab (α_a α_b − K⁻¹_ab) ∂K_ab/∂θ.
    let mut gradient = vec![0.0; d + 1];
    for a in 0..n {
        for b in 0..n {
            let w = alpha[a] * alpha[b] - inv[a * n + b];
            for (j, g) in gradient.iter_mut().take(d).enumerate() {
                *g += 0.5 * w * dk[j][a * n + b];
            }
        }
    }
    let trace: f64 = (0..n).map(|i| inv[i * n + i]).sum();
    gradient[d] = 0.5 * kernel.noise_variance * (dot(&alpha, &alpha) - trace);
    // Priors: on each unit-cube length scale and on the standardised noise.
    let [loc, scale] = cfg.length_scale_prior;
    let loc = loc + 0.5 * (d as f64).ln();
    let mut log_prior = 0.0;
    for j in 0..d {
        let (lp, dlp) = log_normal(u[j], loc, scale);
        log_prior += lp;
        gradient[j] += dlp;
    }
    let (lp, dlp) = log_normal(u[d], cfg.noise_prior[0], cfg.noise_prior[1]);
    log_prior += lp;
    gradient[d] += dlp;
    let nf = n as f64;
    gradient.iter_mut().for_each(|g| *g /= -nf);
    Some(Objective { loss: (penalty - lml - log_prior) / nf, gradient, mll: lml / nf, constant, weight })
}

/// The mean's profiled coefficients (c, w) and w's penalty (w − 1)²/(2sd²): generalised least
/// squares under K, w shrunk towards 1 and clamped to [0, 1] (then c given w). Where that c is
/// below `min_constant` the optimum lies on c = `min_constant` (the problem is a convex
/// quadratic), and w is solved again given it. The objective's gradient in u needs no term of
/// theirs: they minimise it at every u (the envelope theorem; the bound does not depend on u).
fn profile_mean(mean: MeanModel, l: &[f64], n: usize, y: &[f64], prior: &[f64], sd: f64, min_constant: f64) -> (f64, f64, f64) {
    let k1 = || solve_with_factor(l, n, &vec![1.0; n]);
    match mean {
        MeanModel::Zero => (0.0, 1.0, 0.0),
        MeanModel::Constant => {
            let k1 = k1();
            (dot(&k1, y) / k1.iter().sum::<f64>(), 1.0, 0.0)
        }
        MeanModel::PriorAffine => {
            let (k1, kp) = (k1(), solve_with_factor(l, n, prior));
            let lambda = 1.0 / (sd * sd);
            let (a11, a12, a22) = (k1.iter().sum::<f64>(), dot(&k1, prior), dot(&kp, prior) + lambda);
            let (r1, r2) = (dot(&k1, y), dot(&kp, y) + lambda);
            let det = a11 * a22 - a12 * a12;
            // w in [0, 1]; a degenerate system keeps the prior whole.
            let weight = |w: f64| Some(w.clamp(0.0, 1.0)).filter(|w| w.is_finite()).unwrap_or(1.0);
            let w = weight((a11 * r2 - a12 * r1) / det);
            let c = (r1 - a12 * w) / a11;
            let (c, w) = if c < min_constant { (min_constant, weight((r2 - min_constant * a12) / a22)) } else { (c, w) };
            (c, w, 0.5 * lambda * (w - 1.0) * (w - 1.0))
        }
    }
}

/// The box the fit searches: length scales at least `length_scale_min` (and, across a seam,
/// the pitch's at most 1/8 of its range, so the kernel's images stay a seam apart), the noise
/// in [noise_min, 10].
pub fn bounds(data: &FitData, cfg: &HyperFitConfig) -> [Vec<f64>; 2] {
    let d = data.dim();
    let mut lo = vec![cfg.length_scale_min.ln(); d + 1];
    let mut hi = vec![1e3f64.ln(); d + 1];
    if data.seam != Seam::None {
        hi[0] = (1.0f64 / 8.0).ln();
    }
    lo[d] = cfg.noise_min.ln();
    hi[d] = 10f64.ln();
    [lo, hi]
}

/// Starting points: the previous fit's optimum (`warm`), then, when `restart`, the priors'
/// modes and the reference kernel's values in the same units.
fn starts(data: &FitData, cfg: &HyperFitConfig, reference: &Kernel, scale: f64, warm: Option<&[f64]>, restart: bool) -> Vec<Vec<f64>> {
    let d = data.dim();
    let mut out: Vec<Vec<f64>> = warm.filter(|w| w.len() == d + 1).map(|w| vec![w.to_vec()]).unwrap_or_default();
    if restart || out.is_empty() {
        let [loc, s] = cfg.length_scale_prior;
        let mode = loc + 0.5 * (d as f64).ln() - s * s;
        let mut prior_modes = vec![mode; d];
        prior_modes.push(cfg.noise_prior[0] - cfg.noise_prior[1] * cfg.noise_prior[1]);
        let mut reference_u: Vec<f64> = (0..d).map(|j| (reference.length_scales[j] / data.ranges[j]).ln()).collect();
        reference_u.push((reference.noise_variance / (scale * scale)).ln());
        out.push(prior_modes);
        out.push(reference_u);
    }
    out
}

/// Fits the kernel to `data` from the starts (see [`starts`]), keeping the best optimum.
/// `reference` is the fixed kernel (its jitter is kept; its values are a start, its signal
/// scale the fallback of targets without spread).
pub fn fit(data: &FitData, cfg: &HyperFitConfig, reference: &Kernel, warm: Option<&[f64]>, restart: bool) -> Result<Fitted, GpError> {
    let n = data.len();
    if data.x.len() != n * data.dim() || n == 0 {
        return Err(GpError::Dimension { expected: n * data.dim(), got: data.x.len() });
    }
    let st = Standardisation::of(data.targets, data.mean, reference.signal_variance.sqrt());
    let y: Vec<f64> = data.targets.iter().map(|t| (t - st.offset) / st.scale).collect();
    if let Some(&bad) = y.iter().find(|v| !v.is_finite()) {
        return Err(GpError::NonFinite { x: vec![], y: bad });
    }
    let prior: Vec<f64> = match data.mean {
        MeanModel::PriorAffine if data.prior.len() == n => data.prior.iter().map(|p| p / st.scale).collect(),
        MeanModel::PriorAffine => return Err(GpError::Dimension { expected: n, got: data.prior.len() }),
        _ => vec![],
    };
    // `gp.fit.nonnegative_offset`: the raw constant offset + scale·c stays ≥ 0.
    let min_constant = match data.mean {
        MeanModel::PriorAffine if cfg.nonnegative_offset => -st.offset / st.scale,
        _ => f64::NEG_INFINITY,
    };
    let loss_at = |u: &[f64], g: &mut [f64]| match objective(data, &y, &prior, u, cfg, min_constant) {
        Some(o) => {
            g.copy_from_slice(&o.gradient);
            o.loss
        }
        None => f64::INFINITY,
    };
    let (u, loss) =
        lowest_minimum(starts(data, cfg, reference, st.scale, warm, restart), data, cfg, loss_at).ok_or(GpError::HyperFit { n })?;
    let o = objective(data, &y, &prior, &u, cfg, min_constant).ok_or(GpError::HyperFit { n })?;
    // The fit is BoTorch's; under a prior mean the GP's amplitude is raised to
    // `gp.fit.min_signal_sd` afterwards (raising it inside the fit would make flat data look
    // smooth: long length scales), or to w times it with `gp.fit.floor_follows_weight`.
    let floor = match data.mean {
        MeanModel::Constant => 0.0,
        MeanModel::PriorAffine if cfg.floor_follows_weight => cfg.min_signal_sd * o.weight,
        _ => cfg.min_signal_sd,
    };
    let kernel = raw_kernel(&u, data, st.scale.max(floor), st.scale, reference.jitter);
    Ok(Fitted { kernel, mean: st.offset + st.scale * o.constant, weight: o.weight, u, loss })
}

/// Projected L-BFGS on the fit's box from each start; the lowest finite minimum.
fn lowest_minimum(
    starts: Vec<Vec<f64>>,
    data: &FitData,
    cfg: &HyperFitConfig,
    mut loss: impl FnMut(&[f64], &mut [f64]) -> f64,
) -> Option<(Vec<f64>, f64)> {
    let b = bounds(data, cfg);
    let opts = LbfgsOptions { max_iterations: cfg.max_iterations, gradient_tolerance: cfg.gradient_tolerance, ..Default::default() };
    let mut best: Option<(Vec<f64>, f64)> = None;
    for x0 in starts {
        let r = minimize_box(&mut loss, &x0, &b, &opts);
        if r.f.is_finite() && best.as_ref().is_none_or(|(_, f)| r.f < *f) {
            best = Some((r.x, r.f));
        }
    }
    best
}

/// The kernel of u in raw units: amplitude² as its signal variance, the standardised noise
/// times `scale`².
fn raw_kernel(u: &[f64], data: &FitData, amplitude: f64, scale: f64, jitter: f64) -> Kernel {
    let unit = kernel_of(u, data, jitter);
    Kernel { signal_variance: amplitude * amplitude, noise_variance: scale * scale * unit.noise_variance, ..unit }
}

/// One kernel for many tasks (the pre-trained GP of Wang, Kim and Kaelbling 2018): the summed
/// objective of every task's targets (residuals of a shared prior mean, `MeanModel::Zero`)
/// under one (ℓ, σₙ²), each task weighted by its points. The targets of all tasks share one
/// standardisation (their pooled root mean square), so the amplitude is the tasks' common
/// residual scale. Starts: the priors' modes and the reference's values.
pub fn fit_shared(tasks: &[FitData], cfg: &HyperFitConfig, reference: &Kernel) -> Result<Fitted, GpError> {
    let first = tasks.first().ok_or(GpError::HyperFit { n: 0 })?;
    let total: usize = tasks.iter().map(|t| t.len()).sum();
    for t in tasks {
        if t.mean != MeanModel::Zero || t.ranges != first.ranges || t.x.len() != t.len() * t.dim() || t.is_empty() {
            return Err(GpError::Dimension { expected: t.len() * first.dim(), got: t.x.len() });
        }
    }
    let pooled: Vec<f64> = tasks.iter().flat_map(|t| t.targets.iter().copied()).collect();
    let st = Standardisation::of(&pooled, MeanModel::Zero, reference.signal_variance.sqrt());
    let ys: Vec<Vec<f64>> = tasks.iter().map(|t| t.targets.iter().map(|v| v / st.scale).collect()).collect();
    if ys.iter().flatten().any(|v| !v.is_finite()) {
        return Err(GpError::HyperFit { n: total });
    }
    let summed = |u: &[f64], g: &mut [f64]| -> f64 {
        g.iter_mut().for_each(|v| *v = 0.0);
        let mut loss = 0.0;
        for (t, y) in tasks.iter().zip(&ys) {
            let Some(o) = objective(t, y, &[], u, cfg, f64::NEG_INFINITY) else { return f64::INFINITY };
            let w = t.len() as f64 / total as f64;
            loss += w * o.loss;
            g.iter_mut().zip(&o.gradient).for_each(|(gi, oi)| *gi += w * oi);
        }
        loss
    };
    let (u, loss) =
        lowest_minimum(starts(first, cfg, reference, st.scale, None, true), first, cfg, summed).ok_or(GpError::HyperFit { n: total })?;
    let kernel = raw_kernel(&u, first, st.scale, st.scale, reference.jitter);
    Ok(Fitted { kernel, mean: 0.0, weight: 1.0, u, loss })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::action::PolicyType;
    use crate::config::GpConfig;
    use rand::Rng;

    /// n slider-like rewards: sin(2·pitch)·|q|, which varies fast in pitch, plus noise.
    fn sample(n: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let mut rng = crate::mechanism::rng_for(11, 0);
        let ranges = vec![std::f64::consts::PI, 0.5];
        let mut x = vec![];
        let mut t = vec![];
        for _ in 0..n {
            let (p, q): (f64, f64) = (rng.random_range(-3.1..0.0), rng.random_range(-0.25..0.25));
            x.extend([p, q]);
            t.push(0.05 * (2.0 * p).sin() * q.abs() * 4.0 + 0.002 * rng.random_range(-1.0..1.0));
        }
        (x, t, ranges)
    }

    /// The analytic gradient of the objective (likelihood, priors, profiled constant, seam
    /// images) against central differences.
    #[test]
    fn the_gradient_matches_finite_differences() {
        let cfg = HyperFitConfig { prior_weight_sd: 0.3, ..HyperFitConfig::default() };
        let cases = [
            (Seam::None, MeanModel::Constant, f64::NEG_INFINITY),
            (Seam::Prismatic, MeanModel::Zero, f64::NEG_INFINITY),
            (Seam::None, MeanModel::PriorAffine, f64::NEG_INFINITY),
            // The constant's bound active (`gp.fit.nonnegative_offset`).
            (Seam::None, MeanModel::PriorAffine, 0.5),
        ];
        for (seam, mean, min_constant) in cases {
            let (x, t, ranges) = sample(25);
            // A prior that is half right: the weight lands inside (0, 1).
            let p: Vec<f64> = if mean == MeanModel::PriorAffine {
                x.chunks(2).map(|v| 0.1 * (2.0 * v[0]).sin() * v[1].abs() * 4.0 + 0.01).collect()
            } else {
                vec![]
            };
            let data = FitData { x: &x, targets: &t, ranges: &ranges, seam, mean, prior: &p };
            let st = Standardisation::of(&t, mean, 0.07);
            let y: Vec<f64> = t.iter().map(|v| (v - st.offset) / st.scale).collect();
            let ps: Vec<f64> = p.iter().map(|v| v / st.scale).collect();
            let u = [-1.7, -1.2, -3.0];
            let o = objective(&data, &y, &ps, &u, &cfg, min_constant).unwrap();
            if mean == MeanModel::PriorAffine && min_constant.is_infinite() {
                assert!(o.weight > 0.05 && o.weight < 0.95, "an interior weight: {}", o.weight);
                assert!(o.constant < 0.5, "so 0.5 binds: {}", o.constant);
            }
            if min_constant.is_finite() {
                assert_eq!(o.constant, min_constant, "the bound is active");
            }
            for j in 0..3 {
                let h = 1e-5;
                let (mut up, mut um) = (u, u);
                up[j] += h;
                um[j] -= h;
                let loss = |u: &[f64; 3]| objective(&data, &y, &ps, u, &cfg, min_constant).unwrap().loss;
                let fd = (loss(&up) - loss(&um)) / (2.0 * h);
                assert!((fd - o.gradient[j]).abs() < 1e-6 * (1.0 + fd.abs()), "{seam:?} {mean:?} du{j}: fd {fd} vs {}", o.gradient[j]);
            }
        }
    }

    /// `PriorAffine`: a prior that is the truth keeps w ≈ 1; one the data contradict is turned
    /// down to w ≈ 0 (then the fit is `Constant`'s).
    #[test]
    fn the_prior_weight_follows_the_data() {
        let cfg = HyperFitConfig { prior_weight_sd: 0.5, ..HyperFitConfig::default() };
        let reference = Kernel::for_policy(PolicyType::Prismatic, &GpConfig::default());
        let (x, t, ranges) = sample(30);
        let truth: Vec<f64> = x.chunks(2).map(|v| 0.05 * (2.0 * v[0]).sin() * v[1].abs() * 4.0).collect();
        // Motion where there is none and none where there is.
        let wrong: Vec<f64> = truth.iter().map(|v| 0.05 - v).collect();
        let fit_with = |p: &[f64]| {
            let data = FitData { x: &x, targets: &t, ranges: &ranges, seam: Seam::None, mean: MeanModel::PriorAffine, prior: p };
            fit(&data, &cfg, &reference, None, true).unwrap()
        };
        let good = fit_with(&truth);
        assert!(good.weight > 0.9, "the truth as a prior: w = {}", good.weight);
        let bad = fit_with(&wrong);
        assert!(bad.weight < 0.05, "a contradicted prior: w = {}", bad.weight);
        // The amplitude floor stays whole by default; with `floor_follows_weight` it goes with w.
        let scale = Standardisation::of(&t, MeanModel::PriorAffine, 0.07).scale;
        assert!(scale < cfg.min_signal_sd, "the sample's spread is under the floor: {scale}");
        assert_eq!(bad.kernel.signal_variance, cfg.min_signal_sd.powi(2));
        let follows = HyperFitConfig { floor_follows_weight: true, ..cfg.clone() };
        let data = FitData { x: &x, targets: &t, ranges: &ranges, seam: Seam::None, mean: MeanModel::PriorAffine, prior: &wrong };
        let turned_down = fit(&data, &follows, &reference, None, true).unwrap();
        let amplitude = scale.max(turned_down.weight * cfg.min_signal_sd);
        assert!((turned_down.kernel.signal_variance - amplitude * amplitude).abs() < 1e-15, "{:?}", turned_down.kernel);
        let data = FitData { x: &x, targets: &t, ranges: &ranges, seam: Seam::None, mean: MeanModel::PriorAffine, prior: &truth[..3] };
        assert!(matches!(fit(&data, &cfg, &reference, None, true), Err(GpError::Dimension { .. })));
    }

    /// `gp.fit.nonnegative_offset`: a prior that predicts the same large motion at every tried
    /// action, all of which fail, is shifted down by a free constant (w stays near 1, and every
    /// untried action is then predicted to move less than nothing) but turned down with the bound.
    #[test]
    fn a_prior_that_fails_alike_is_turned_down_not_shifted_down() {
        let reference = Kernel::for_policy(PolicyType::Revolute, &GpConfig::default());
        let ranges = [std::f64::consts::TAU, 0.095, std::f64::consts::PI];
        // Validation door 900,003's first three tries under a weak prior: a ridge, rewards 0.
        let tau = std::f64::consts::TAU;
        let x = [tau, 0.15, 0.0, tau, 0.1126, 0.0, tau, 0.055, 0.0];
        let (t, p) = ([0.0; 3], [0.3716, 0.3672, 0.3604]);
        let data = FitData { x: &x, targets: &t, ranges: &ranges, seam: Seam::None, mean: MeanModel::PriorAffine, prior: &p };
        let free = fit(&data, &HyperFitConfig::default(), &reference, None, true).unwrap();
        assert!(free.mean < -0.3 && free.weight > 0.8, "shifted down: c = {}, w = {}", free.mean, free.weight);
        let cfg = HyperFitConfig { nonnegative_offset: true, ..HyperFitConfig::default() };
        let bounded = fit(&data, &cfg, &reference, None, true).unwrap();
        assert_eq!(bounded.mean, 0.0, "the constant at its bound");
        assert!(bounded.weight < 0.5, "turned down: w = {}", bounded.weight);
        // Data with motion leave the bound inactive: the same fit either way.
        let (t, p) = ([0.2, 0.25, 0.1], [0.1, 0.12, 0.05]);
        let moving = FitData { targets: &t, prior: &p, ..data };
        assert_eq!(
            fit(&moving, &cfg, &reference, None, true).unwrap(),
            fit(&moving, &HyperFitConfig::default(), &reference, None, true).unwrap()
        );
    }

    /// The fit lowers the objective below every start's, recovers a short pitch scale for data
    /// that vary fast in pitch, and returns a kernel in raw units.
    #[test]
    fn the_fit_improves_on_its_starts_and_learns_the_data_scales() {
        let cfg = HyperFitConfig::default();
        let reference = Kernel::for_policy(PolicyType::Prismatic, &GpConfig::default());
        let (x, t, ranges) = sample(40);
        let data = FitData { x: &x, targets: &t, ranges: &ranges, seam: Seam::None, mean: MeanModel::Constant, prior: &[] };
        let fitted = fit(&data, &cfg, &reference, None, true).unwrap();
        let st = Standardisation::of(&t, MeanModel::Constant, 0.07);
        let y: Vec<f64> = t.iter().map(|v| (v - st.offset) / st.scale).collect();
        for x0 in starts(&data, &cfg, &reference, st.scale, None, true) {
            assert!(fitted.loss <= objective(&data, &y, &[], &x0, &cfg, f64::NEG_INFINITY).unwrap().loss + 1e-12);
        }
        let o = objective(&data, &y, &[], &fitted.u, &cfg, f64::NEG_INFINITY).unwrap();
        assert!(o.gradient.iter().all(|g| g.abs() < 1e-3), "a stationary point: {:?}", o.gradient);
        // sin(2p) has a period of π in pitch: a scale of a fraction of the range.
        assert!(fitted.kernel.length_scales[0] < 1.0, "{:?}", fitted.kernel);
        assert_eq!(fitted.kernel.signal_variance, st.scale * st.scale, "no floor without a prior mean");
        let amplitude = st.scale;
        assert!((fitted.kernel.signal_variance - amplitude * amplitude).abs() < 1e-15);
        // A warm start at the optimum stays there.
        let again = fit(&data, &cfg, &reference, Some(&fitted.u), false).unwrap();
        assert!((again.loss - fitted.loss).abs() < 1e-9);
    }

    /// Targets without spread keep the reference's signal scale; bad input is a typed error.
    #[test]
    fn flat_targets_and_bad_input() {
        let st = Standardisation::of(&[0.0, 0.0, 0.0], MeanModel::Constant, 0.07);
        assert_eq!(st, Standardisation { offset: 0.0, scale: 0.07 });
        let small = Standardisation::of(&[0.010, 0.012, 0.011], MeanModel::Constant, 0.07);
        assert!((small.scale - 0.001).abs() < 1e-12, "BoTorch's sample standard deviation: {small:?}");
        let cfg = HyperFitConfig::default();
        let reference = Kernel::for_policy(PolicyType::Prismatic, &GpConfig::default());
        let ranges = [1.0, 1.0];
        let data =
            FitData { x: &[0.0, 0.0, 0.5], targets: &[0.0, 0.0], ranges: &ranges, seam: Seam::None, mean: MeanModel::Constant, prior: &[] };
        assert!(matches!(fit(&data, &cfg, &reference, None, true), Err(GpError::Dimension { .. })));
        let data = FitData { x: &[0.0, 0.0, 0.5, 0.5], targets: &[0.0, f64::NAN], ..data };
        assert!(matches!(fit(&data, &cfg, &reference, None, true), Err(GpError::NonFinite { .. })));
    }

    #[test]
    fn the_inverse_and_solves_agree_with_nalgebra() {
        use nalgebra::DMatrix;
        let n = 6;
        let a = DMatrix::from_fn(n, n, |i, j| if i == j { 2.0 } else { 0.3 / (1.0 + (i as f64 - j as f64).abs()) });
        let flat: Vec<f64> = (0..n * n).map(|k| a[(k / n, k % n)]).collect();
        let l = cholesky(&flat, n).unwrap();
        let inv = inverse_from_factor(&l, n);
        let reference = a.clone().try_inverse().unwrap();
        for k in 0..n * n {
            assert!((inv[k] - reference[(k / n, k % n)]).abs() < 1e-12);
        }
        let b: Vec<f64> = (0..n).map(|i| i as f64 - 2.0).collect();
        let x = solve_with_factor(&l, n, &b);
        let r = &a * nalgebra::DVector::from_vec(x) - nalgebra::DVector::from_vec(b);
        assert!(r.amax() < 1e-12);
        assert!(cholesky(&[1.0, 2.0, 2.0, 1.0], 2).is_none(), "indefinite");
    }

    /// The shared fit: one task is that task's own fit (same objective, same optimum); two
    /// halves of one data set give the kernel of the whole, near; mismatched tasks are refused.
    #[test]
    fn the_shared_fit_of_many_tasks() {
        let cfg = HyperFitConfig::default();
        let reference = Kernel::for_policy(PolicyType::Prismatic, &GpConfig::default());
        let (x, t, ranges) = sample(40);
        let whole = FitData { x: &x, targets: &t, ranges: &ranges, seam: Seam::None, mean: MeanModel::Zero, prior: &[] };
        let own = fit(&whole, &cfg, &reference, None, true).unwrap();
        let shared = fit_shared(&[whole], &cfg, &reference).unwrap();
        assert!((own.loss - shared.loss).abs() < 1e-6, "{} vs {}", own.loss, shared.loss);
        let halves = [FitData { x: &x[..40], targets: &t[..20], ..whole }, FitData { x: &x[40..], targets: &t[20..], ..whole }];
        let split = fit_shared(&halves, &cfg, &reference).unwrap();
        assert!(split.u.iter().zip(&own.u).all(|(a, b)| (a - b).abs() < 1.0), "{:?} vs {:?}", split.u, own.u);
        let bad = FitData { x: &x[..10], ..halves[0] };
        assert!(fit_shared(&[halves[0], bad], &cfg, &reference).is_err());
        assert!(fit_shared(&[], &cfg, &reference).is_err());
    }
}
