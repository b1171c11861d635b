//! Acquisition maximisation (spec §8.2, §8.4): score a fixed coarse candidate set, refine the
//! best few with projected L-BFGS on analytic gradients, keep the best.
//!
//! The coarse set is drawn once per mechanism, so the posterior at those points is cached and
//! updated in O(n·N) per new observation (one new row of L⁻¹K(X, C)) instead of O(n²·N).

use super::lbfgs::{LbfgsOptions, minimize_box};
use super::{Gp, PriorMean};
use crate::action::PolicyType;
use crate::config::{ActionBounds, Config};
use rand::Rng;
use rayon::prelude::*;

/// UCB(x) = prior(x) + μ(x) + √β·σ(x); β = 0 is the best estimate. With `guided`, πBO's
/// ln EI(x) + weight·guide(x) instead (the guide is the network, apart from the GP's mean).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Acquisition {
    pub beta: f64,
    /// σ includes the white-noise variance (the reference) or not.
    pub include_noise: bool,
    pub guided: Option<Guided>,
}

/// πBO's terms: the incumbent of EI and the weight β/(n·T) of the guide's log density.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Guided {
    pub incumbent: f64,
    pub weight: f64,
}

impl Acquisition {
    pub fn ucb(config: &Config) -> Self {
        Acquisition { beta: config.gp.beta, include_noise: config.gp.std_includes_noise, guided: None }
    }

    pub fn best_estimate(config: &Config) -> Self {
        Acquisition { beta: 0.0, include_noise: config.gp.std_includes_noise, guided: None }
    }

    /// πBO on the latent σ (EI's, as BoTorch's), after `n` observations of which the best
    /// moved `incumbent`; π^(β/n) from the first step on (n counted from 1).
    pub fn pibo(config: &Config, n: usize, incumbent: f64) -> Self {
        let p = &config.gp.pibo;
        let weight = p.beta / (n.max(1) as f64 * p.temperature);
        Acquisition { beta: 0.0, include_noise: false, guided: Some(Guided { incumbent, weight }) }
    }

    /// The UCB value (and the best estimate at β = 0).
    pub fn value(&self, prior: f64, mean: f64, std: f64) -> f64 {
        prior + mean + self.beta.sqrt() * std
    }

    /// The acquisition at a point: UCB, or πBO's with the guide's value there.
    pub fn score(&self, prior: f64, mean: f64, std: f64, guide: f64) -> f64 {
        match self.guided {
            None => self.value(prior, mean, std),
            Some(g) => super::ei::log_ei(prior + mean, std, g.incumbent).0 + g.weight * guide,
        }
    }
}

#[derive(Debug, Clone)]
pub struct SearchOptions {
    pub refine_top: usize,
    pub lbfgs: LbfgsOptions,
    /// An exploration step passes over actions whose kernel correlation with a tried one
    /// exceeds this (`search.redundant_correlation`; 1: never).
    pub redundant_correlation: f64,
}

impl SearchOptions {
    pub fn from_config(config: &Config) -> Self {
        let s = &config.search;
        SearchOptions {
            refine_top: s.refine_top,
            lbfgs: LbfgsOptions {
                max_iterations: s.max_iterations,
                gradient_tolerance: s.gradient_tolerance,
                memory: s.memory,
                ..Default::default()
            },
            redundant_correlation: s.redundant_correlation,
        }
    }
}

/// The chosen action and what the model believes about it.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    pub x: Vec<f64>,
    pub prior: f64,
    /// Posterior mean of the residual (the full mean is prior + mean).
    pub mean: f64,
    pub std: f64,
    pub acquisition: f64,
    /// Index of the coarse candidate the winning refinement started from.
    pub start: usize,
}

/// A fixed set of coarse candidates with their prior values and a cached posterior.
#[derive(Debug, Clone)]
pub struct CandidateSet {
    policy: PolicyType,
    dim: usize,
    bounds: [Vec<f64>; 2],
    xs: Vec<f64>,
    /// The prior at each candidate as drawn, and times the prior's weight (`prior`).
    raw_prior: Vec<f64>,
    prior: Vec<f64>,
    /// Rows of V = L⁻¹ K(X, C): row i holds v_i(c) for every candidate c.
    v_rows: Vec<Vec<f64>>,
    sum_v2: Vec<f64>,
    mean: Vec<f64>,
    generation: u64,
    targets_generation: u64,
    /// The prior's affine map as set: prior = weight·raw + offset.
    affine: (f64, f64),
    /// πBO's guide (the network) at each candidate; zeros unless [`Self::set_guide`].
    guide: Vec<f64>,
}

impl CandidateSet {
    /// Draws `n` uniform candidates of `policy` (matched actions) and evaluates the prior once.
    pub fn draw(policy: PolicyType, n: usize, rng: &mut impl Rng, bounds: &ActionBounds, prior: &dyn PriorMean) -> Self {
        let b = policy.bounds(bounds);
        let dim = b.len();
        let mut xs = Vec::with_capacity(n * dim);
        for _ in 0..n {
            for bd in &b {
                xs.push(rng.random_range(bd[0]..=bd[1]));
            }
        }
        Self::from_points(policy, xs, bounds, prior)
    }

    pub fn from_points(policy: PolicyType, xs: Vec<f64>, bounds: &ActionBounds, prior: &dyn PriorMean) -> Self {
        let b = policy.bounds(bounds);
        let dim = b.len();
        let n = xs.len() / dim;
        let mut p = vec![0.0; n];
        prior.mean_batch(&xs, dim, &mut p);
        CandidateSet {
            policy,
            dim,
            bounds: [b.iter().map(|v| v[0]).collect(), b.iter().map(|v| v[1]).collect()],
            xs,
            raw_prior: p.clone(),
            prior: p,
            v_rows: vec![],
            sum_v2: vec![0.0; n],
            mean: vec![0.0; n],
            generation: u64::MAX,
            targets_generation: u64::MAX,
            affine: (1.0, 0.0),
            guide: vec![0.0; n],
        }
    }

    /// Evaluates πBO's guide once at every candidate.
    pub fn set_guide(&mut self, guide: &dyn PriorMean) {
        guide.mean_batch(&self.xs, self.dim, &mut self.guide);
    }

    pub fn policy(&self) -> PolicyType {
        self.policy
    }

    pub fn len(&self) -> usize {
        self.prior.len()
    }

    pub fn is_empty(&self) -> bool {
        self.prior.is_empty()
    }

    pub fn point(&self, i: usize) -> &[f64] {
        &self.xs[i * self.dim..(i + 1) * self.dim]
    }

    /// Maps the candidates' prior values as drawn to weight·raw + offset (the prior's fitted
    /// weight, `gp.prior_weight_sd`, and the fitted GP's constant mean).
    pub fn set_prior_affine(&mut self, weight: f64, offset: f64) {
        if self.affine != (weight, offset) {
            self.affine = (weight, offset);
            self.prior.iter_mut().zip(&self.raw_prior).for_each(|(p, raw)| *p = raw * weight + offset);
        }
    }

    pub fn bounds(&self) -> &[Vec<f64>; 2] {
        &self.bounds
    }

    /// Brings the cached posterior up to date with `gp` (appending rows, or rebuilding after a refit).
    pub fn sync(&mut self, gp: &Gp) {
        let n_c = self.len();
        if self.generation != gp.generation() || self.v_rows.len() > gp.len() {
            self.v_rows.clear();
            self.sum_v2.iter_mut().for_each(|v| *v = 0.0);
            self.mean.iter_mut().for_each(|v| *v = 0.0);
            self.generation = gp.generation();
        }
        let z = gp.z();
        if self.targets_generation != gp.targets_generation() {
            // Same factor, new targets: the means again from the rows kept, O(n·N).
            self.targets_generation = gp.targets_generation();
            self.mean.iter_mut().for_each(|v| *v = 0.0);
            for (row, &zi) in self.v_rows.iter().zip(z) {
                self.mean.iter_mut().zip(row).for_each(|(m, r)| *m += r * zi);
            }
        }
        while self.v_rows.len() < gp.len() {
            let i = self.v_rows.len();
            let l = gp.chol_row(i);
            let xi = gp.point(i);
            let mut row: Vec<f64> = (0..n_c).map(|c| gp.kernel().k(xi, self.point(c))).collect();
            for (j, prev) in self.v_rows.iter().enumerate() {
                super::axpy(l[j], prev, &mut row);
            }
            let lii = l[i];
            for ((r, s2), m) in row.iter_mut().zip(self.sum_v2.iter_mut()).zip(self.mean.iter_mut()).take(n_c) {
                *r /= lii;
                *s2 += *r * *r;
                *m += *r * z[i];
            }
            self.v_rows.push(row);
        }
    }

    /// Posterior (residual mean, std) at candidate `c`; call [`sync`](Self::sync) first.
    pub fn posterior(&self, gp: &Gp, c: usize, include_noise: bool) -> (f64, f64) {
        let var = (gp.kernel().signal_variance - self.sum_v2[c]).max(0.0);
        let var = var + if include_noise { gp.kernel().noise_variance } else { 0.0 };
        (self.mean[c], var.sqrt())
    }
}

/// Maximises the acquisition: score all candidates, refine the best `refine_top`, keep the best.
pub fn decide(gp: &Gp, prior: &dyn PriorMean, candidates: &mut CandidateSet, acq: Acquisition, opts: &SearchOptions) -> Decision {
    decide_guided(gp, prior, &super::ZeroPrior, candidates, acq, opts)
}

/// [`decide`] with πBO's guide (read only when `acq.guided`; the candidates' guide values must
/// be of the same guide, [`CandidateSet::set_guide`]).
pub fn decide_guided(
    gp: &Gp,
    prior: &dyn PriorMean,
    guide: &dyn PriorMean,
    candidates: &mut CandidateSet,
    acq: Acquisition,
    opts: &SearchOptions,
) -> Decision {
    candidates.sync(gp);
    let n_c = candidates.len();
    let scores: Vec<f64> = (0..n_c)
        .map(|c| {
            let (m, s) = candidates.posterior(gp, c, acq.include_noise);
            acq.score(candidates.prior[c], m, s, candidates.guide[c])
        })
        .collect();
    let mut order: Vec<usize> = (0..n_c).collect();
    // Stable: equal scores keep candidate order. NaN scores sort last.
    order.sort_by(|&a, &b| scores[b].partial_cmp(&scores[a]).unwrap_or(std::cmp::Ordering::Equal));
    let top = &order[..opts.refine_top.min(n_c)];
    let dim = candidates.dim;
    let bounds = candidates.bounds.clone();
    let refined: Vec<(Vec<f64>, f64)> = top
        .par_iter()
        .map(|&c| {
            let x0 = candidates.point(c).to_vec();
            let result = minimize_box(
                |x, g| {
                    let (v, grad) = guided_acquisition_with_gradient(gp, prior, guide, acq, x, &bounds);
                    for (gi, v) in g.iter_mut().zip(&grad) {
                        *gi = -v;
                    }
                    -v
                },
                &x0,
                &bounds,
                &opts.lbfgs,
            );
            (result.x, -result.f)
        })
        .collect();
    // Later (better-ranked) starts win ties, as the reference's `val <= min_val` loop.
    let pick = |allowed: &dyn Fn(&[f64]) -> bool| {
        let mut best: Option<(usize, &Vec<f64>, f64)> = None;
        for (rank, (x, v)) in refined.iter().enumerate().rev() {
            if allowed(x) && best.is_none_or(|(_, _, bv)| *v >= bv) {
                best = Some((rank, x, *v));
            }
        }
        best.map(|(rank, x, v)| (top[rank], x.clone(), v))
    };
    let mut chosen = pick(&|_| true).expect("at least one candidate");
    let limit = opts.redundant_correlation;
    if passes_over_redundant(acq, limit) && redundant(gp, &chosen.1, limit) {
        // A deterministic simulator answers a try close to an earlier one with what the GP
        // already knows: the best refined action that is not, else the best coarse candidate.
        let fresh = |x: &[f64]| !redundant(gp, x, limit);
        let coarse = || order.iter().find(|&&c| fresh(candidates.point(c))).map(|&c| (c, candidates.point(c).to_vec(), scores[c]));
        if let Some(other) = pick(&fresh).or_else(coarse) {
            chosen = other;
        }
    }
    let (start, x, value) = chosen;
    debug_assert_eq!(x.len(), dim);
    let pred = gp.predict(&x);
    Decision { prior: prior.mean(&x), mean: pred.mean, std: pred.std(acq.include_noise), acquisition: value, start, x }
}

/// Whether a decision under `acq` passes over redundant tries: exploration steps only (a best
/// estimate may repeat a try), and only with the option on (`limit` < 1).
fn passes_over_redundant(acq: Acquisition, limit: f64) -> bool {
    limit < 1.0 && (acq.beta > 0.0 || acq.guided.is_some())
}

/// Which of the points `xs` (row-major, `gp.dim()` wide) a decision under `acq` passes over
/// (`search.redundant_correlation` = `limit`): the explorer greys them in its acquisition map,
/// whose argmax is otherwise not the agent's next try. All false when the option is off.
pub fn passed_over(gp: &Gp, acq: Acquisition, limit: f64, xs: &[f64]) -> Vec<bool> {
    let on = passes_over_redundant(acq, limit);
    xs.chunks(gp.dim()).map(|x| on && redundant(gp, x, limit)).collect()
}

/// Whether `x`'s kernel correlation with one of the GP's points exceeds `limit`.
fn redundant(gp: &Gp, x: &[f64], limit: f64) -> bool {
    let k = gp.kernel();
    (0..gp.len()).any(|i| k.k(x, gp.point(i)) > limit * k.signal_variance)
}

/// Acquisition value and gradient at x (prior gradient analytic when the prior offers one,
/// else central differences).
pub fn acquisition_with_gradient(gp: &Gp, prior: &dyn PriorMean, acq: Acquisition, x: &[f64], bounds: &[Vec<f64>; 2]) -> (f64, Vec<f64>) {
    guided_acquisition_with_gradient(gp, prior, &super::ZeroPrior, acq, x, bounds)
}

fn guided_acquisition_with_gradient(
    gp: &Gp,
    prior: &dyn PriorMean,
    guide: &dyn PriorMean,
    acq: Acquisition,
    x: &[f64],
    bounds: &[Vec<f64>; 2],
) -> (f64, Vec<f64>) {
    let d = x.len();
    let (mut dm, mut ds) = (vec![0.0; d], vec![0.0; d]);
    let (mean, std) = gp.predict_with_gradient(x, acq.include_noise, &mut dm, &mut ds);
    let (p, dp) = value_and_gradient(prior, x, bounds);
    match acq.guided {
        None => {
            let sb = acq.beta.sqrt();
            let grad = (0..d).map(|j| dp[j] + dm[j] + sb * ds[j]).collect();
            (acq.value(p, mean, std), grad)
        }
        Some(g) => {
            let (v, df, dstd) = super::ei::log_ei(p + mean, std, g.incumbent);
            let (q, dq) = value_and_gradient(guide, x, bounds);
            let grad = (0..d).map(|j| df * (dp[j] + dm[j]) + dstd * ds[j] + g.weight * dq[j]).collect();
            (v + g.weight * q, grad)
        }
    }
}

/// A prior's value and gradient at x: analytic when it offers one, else central differences.
fn value_and_gradient(prior: &dyn PriorMean, x: &[f64], bounds: &[Vec<f64>; 2]) -> (f64, Vec<f64>) {
    let d = x.len();
    let mut dp = vec![0.0; d];
    if let Some(p) = prior.mean_and_gradient(x, &mut dp) {
        return (p, dp);
    }
    let p = prior.mean(x);
    let mut xp = x.to_vec();
    for j in 0..d {
        let h = 1e-5 * (bounds[1][j] - bounds[0][j]);
        xp[j] = x[j] + h;
        let fp = prior.mean(&xp);
        xp[j] = x[j] - h;
        let fm = prior.mean(&xp);
        xp[j] = x[j];
        dp[j] = (fp - fm) / (2.0 * h);
    }
    (p, dp)
}

/// Prior, posterior mean (full: prior + residual), σ and the acquisition (UCB, or πBO's) at a
/// batch of points.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GridValues {
    pub prior: Vec<f64>,
    pub mean: Vec<f64>,
    pub std: Vec<f64>,
    pub ucb: Vec<f64>,
}

impl GridValues {
    /// Evaluates every point of the row-major batch `xs` in one call (parallel over points).
    pub fn evaluate(gp: &Gp, prior: &dyn PriorMean, xs: &[f64], acq: Acquisition) -> Self {
        Self::evaluate_guided(gp, prior, &super::ZeroPrior, xs, acq)
    }

    /// [`GridValues::evaluate`] with πBO's guide (read only when `acq.guided`).
    pub fn evaluate_guided(gp: &Gp, prior: &dyn PriorMean, guide: &dyn PriorMean, xs: &[f64], acq: Acquisition) -> Self {
        let d = gp.dim();
        let n = xs.len() / d;
        let mut p = vec![0.0; n];
        prior.mean_batch(xs, d, &mut p);
        let post: Vec<(f64, f64)> = (0..n)
            .into_par_iter()
            .map(|i| {
                let pr = gp.predict(&xs[i * d..(i + 1) * d]);
                (pr.mean, pr.std(acq.include_noise))
            })
            .collect();
        let mut q = vec![0.0; n];
        if acq.guided.is_some() {
            guide.mean_batch(xs, d, &mut q);
        }
        let mean: Vec<f64> = (0..n).map(|i| p[i] + post[i].0).collect();
        let std: Vec<f64> = post.iter().map(|v| v.1).collect();
        let ucb = (0..n).map(|i| acq.score(p[i], post[i].0, std[i], q[i])).collect();
        GridValues { prior: p, mean, std, ucb }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gp::{Kernel, ZeroPrior};

    /// A smooth prior with several local maxima and a known global one.
    struct Bumps;
    impl PriorMean for Bumps {
        fn mean_batch(&self, xs: &[f64], dim: usize, out: &mut [f64]) {
            for (i, o) in out.iter_mut().enumerate() {
                let x = &xs[i * dim..(i + 1) * dim];
                *o = bumps(x);
            }
        }
    }
    fn bumps(x: &[f64]) -> f64 {
        // Global maximum 1.0 at (−2.0, 0.15); local maxima 0.6 at (−0.7, −0.1) and 0.5 at (−2.8, −0.2).
        let g = |cx: f64, cz: f64, h: f64, w: f64| h * (-((x[0] - cx).powi(2) + ((x[1] - cz) * 10.0).powi(2)) / (2.0 * w * w)).exp();
        g(-2.0, 0.15, 1.0, 0.3) + g(-0.7, -0.1, 0.6, 0.3) + g(-2.8, -0.2, 0.5, 0.2)
    }

    #[test]
    fn search_finds_the_global_maximum_of_a_multimodal_function() {
        let c = Config::default();
        let gp = Gp::new(Kernel::for_policy(PolicyType::Prismatic, &c.gp));
        let mut rng = crate::mechanism::rng_for(1, 2);
        let mut cands = CandidateSet::draw(PolicyType::Prismatic, 1000, &mut rng, &c.actions, &Bumps);
        let acq = Acquisition { beta: 0.0, include_noise: true, guided: None };
        let d = decide(&gp, &Bumps, &mut cands, acq, &SearchOptions::from_config(&c));
        assert!((d.x[0] + 2.0).abs() < 1e-3 && (d.x[1] - 0.15).abs() < 1e-4, "{d:?}");
        assert!((d.prior - 1.0).abs() < 1e-6);
    }

    #[test]
    fn cached_candidate_posterior_equals_direct_prediction() {
        let c = Config::default();
        let mut gp = Gp::new(Kernel::for_policy(PolicyType::Revolute, &c.gp));
        let mut rng = crate::mechanism::rng_for(9, 2);
        let mut cands = CandidateSet::draw(PolicyType::Revolute, 200, &mut rng, &c.actions, &ZeroPrior);
        for i in 0..30 {
            let x = cands.point(i * 3).to_vec();
            gp.add(&x, 0.01 * (i as f64).sin()).unwrap();
            if i % 7 == 0 {
                cands.sync(&gp);
            }
        }
        cands.sync(&gp);
        for cidx in 0..cands.len() {
            let (m, s) = cands.posterior(&gp, cidx, true);
            let p = gp.predict(cands.point(cidx));
            assert!((m - p.mean).abs() < 1e-10 && (s - p.std(true)).abs() < 1e-8, "candidate {cidx}");
        }
    }

    #[test]
    fn ucb_moves_away_from_observed_points() {
        let c = Config::default();
        let mut gp = Gp::new(Kernel::for_policy(PolicyType::Prismatic, &c.gp));
        gp.add(&[-1.0, 0.0], 0.0).unwrap();
        let mut rng = crate::mechanism::rng_for(2, 2);
        let mut cands = CandidateSet::draw(PolicyType::Prismatic, 500, &mut rng, &c.actions, &ZeroPrior);
        let d = decide(&gp, &ZeroPrior, &mut cands, Acquisition::ucb(&c), &SearchOptions::from_config(&c));
        let dist = ((d.x[0] + 1.0) / 0.1).hypot(d.x[1] / 0.1);
        assert!(dist > 2.0, "{d:?}");
        assert!(d.acquisition.is_finite());
    }

    /// `search.redundant_correlation`: with a prior whose peak has been tried, UCB goes back
    /// there (the reference); with the option it goes to the best action the tried one does not
    /// explain, and the best estimate (a test) is exempt.
    #[test]
    fn exploration_passes_over_redundant_tries() {
        let c = Config::default();
        let mut gp = Gp::new(Kernel::for_policy(PolicyType::Prismatic, &c.gp));
        gp.add(&[-2.0, 0.15], 0.0).unwrap();
        let mut rng = crate::mechanism::rng_for(1, 2);
        let mut cands = CandidateSet::draw(PolicyType::Prismatic, 1000, &mut rng, &c.actions, &Bumps);
        let mut opts = SearchOptions::from_config(&c);
        let correlation = |x: &[f64]| gp.kernel().k(x, gp.point(0)) / gp.kernel().signal_variance;
        let back = decide(&gp, &Bumps, &mut cands, Acquisition::ucb(&c), &opts);
        assert!(correlation(&back.x) > 0.5, "the reference stays by the peak: {back:?}");
        opts.redundant_correlation = 0.5;
        let away = decide(&gp, &Bumps, &mut cands, Acquisition::ucb(&c), &opts);
        assert!(correlation(&away.x) <= 0.5, "{away:?}");
        assert!(away.acquisition < back.acquisition);
        let test = decide(&gp, &Bumps, &mut cands, Acquisition::best_estimate(&c), &opts);
        assert!(correlation(&test.x) > 0.9, "the best estimate is exempt: {test:?}");
    }

    /// πBO's ln EI + w·guide: its gradient is the finite differences', and with a strong guide
    /// the search lands on the guide's global maximum; with the guide's weight at zero it is EI,
    /// which leaves a point that moved little for one it knows nothing of.
    #[test]
    fn guided_ei_has_the_right_gradient_and_follows_its_guide() {
        let c = Config::default();
        let mut gp = Gp::new(Kernel::for_policy(PolicyType::Prismatic, &c.gp));
        gp.add(&[-1.0, 0.0], 0.01).unwrap();
        gp.add(&[-2.1, 0.1], 0.03).unwrap();
        let bounds = [vec![-std::f64::consts::PI, -0.25], vec![0.0, 0.25]];
        let acq = Acquisition::pibo(&c, 2, 0.03);
        for x in [[-1.1, 0.05], [-2.0, 0.15], [-0.3, -0.2]] {
            let (v, g) = guided_acquisition_with_gradient(&gp, &ZeroPrior, &Bumps, acq, &x, &bounds);
            for j in 0..2 {
                let h = 1e-6;
                let mut xp = x.to_vec();
                xp[j] += h;
                let vp = guided_acquisition_with_gradient(&gp, &ZeroPrior, &Bumps, acq, &xp, &bounds).0;
                xp[j] -= 2.0 * h;
                let vm = guided_acquisition_with_gradient(&gp, &ZeroPrior, &Bumps, acq, &xp, &bounds).0;
                let fd = (vp - vm) / (2.0 * h);
                assert!((g[j] - fd).abs() < 1e-4 * fd.abs().max(1.0), "∂{j} at {x:?}: {} vs {fd} (value {v})", g[j]);
            }
        }
        let mut rng = crate::mechanism::rng_for(3, 2);
        let mut cands = CandidateSet::draw(PolicyType::Prismatic, 500, &mut rng, &c.actions, &ZeroPrior);
        cands.set_guide(&Bumps);
        let opts = SearchOptions::from_config(&c);
        let d = decide_guided(&gp, &ZeroPrior, &Bumps, &mut cands, Acquisition::pibo(&c, 1, 0.03), &opts);
        assert!(Bumps.mean(&d.x) > 0.99, "{d:?}");
        let mut plain = Acquisition::pibo(&c, 2, 0.03);
        plain.guided = plain.guided.map(|g| Guided { weight: 0.0, ..g });
        let d = decide_guided(&gp, &ZeroPrior, &Bumps, &mut cands, plain, &opts);
        assert!(((d.x[0] + 1.0) / 0.1).hypot(d.x[1] / 0.1) > 2.0, "EI stays away from the point that barely moved: {d:?}");
    }
}
