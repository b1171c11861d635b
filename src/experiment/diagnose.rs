//! Diagnostics of a prior on novel mechanisms (issue #12, `articulate diagnose`): is NN-only's
//! tested action the prior's real argmax (against a dense grid), what the encoder attends to
//! (keypoint entropy and spread against the handle's), and how much of the mechanism a linear
//! probe recovers from the keypoints — the precision the head could use.

use crate::action::{Action, PolicyType};
use crate::agent::{AgentError, AgentKind, Session};
use crate::config::Config;
use crate::gp::PriorMean;
use crate::mechanism::{Mechanism, MechanismParams};
use crate::prior::EncodedPrior;
use crate::stats::{correlation, std_dev};
use nalgebra::{DMatrix, DVector};
use serde::Serialize;

/// One action judged by the prior and by the simulator.
#[derive(Debug, Clone, Serialize)]
pub struct Judged {
    pub action: Vec<f64>,
    pub prior: f64,
    pub regret: f64,
}

/// What the diagnostics found on one mechanism.
#[derive(Debug, Clone, Serialize)]
pub struct MechanismDiagnosis {
    pub seed: u64,
    /// NN-only's tested action: the search's β = 0 argmax with no data.
    pub search: Judged,
    /// The best point of a dense grid over the whole action space.
    pub grid: Judged,
    /// The prior at the ground-truth action (what the prior should rank first).
    pub truth_prior: f64,
    /// The mechanism's best possible reward r*.
    pub r_star: f64,
    pub keypoints: Vec<[f64; 2]>,
    pub keypoint_entropy: Vec<f64>,
    /// The handle's centre at rest in keypoint units ([−1, 1] over the encoder's input).
    pub handle: [f64; 2],
    /// How far (crop pixels) keypoint 0 lands from the handle's centre and keypoints 1, 2 from
    /// the axis's ends (their mean, better assignment): what `training.keypoint_weight`
    /// supervises, measured on every network (an unsupervised one's keypoints are wherever).
    pub supervised_landing_px: Option<[f64; 2]>,
    /// Doors: the prior's best value with the hinge on the true side, and on the other side.
    pub hinge_sides: Option<[f64; 2]>,
    /// Doors: (radius, prior) at the ground truth's pitch and angle, across the radius bounds —
    /// where along the radius the prior peaks when pitch and angle are right.
    pub radius_profile: Option<Vec<[f64; 2]>>,
}

/// Summary over the evaluated mechanisms.
#[derive(Debug, Clone, Serialize)]
pub struct DiagnosisSummary {
    pub count: usize,
    /// Mechanisms whose grid optimum beats the search's by more than 1 % of r*.
    pub search_misses_argmax: usize,
    pub search_successes: usize,
    pub grid_successes: usize,
    pub median_search_regret: f64,
    pub median_grid_regret: f64,
    /// Mechanisms where the prior rates some action above r* (over-prediction).
    pub prior_above_r_star: usize,
    pub entropy_median: f64,
    pub entropy_min: f64,
    pub entropy_max: f64,
    /// Largest per-keypoint standard deviation across mechanisms (x or y), and the handle's.
    pub keypoint_spread_max: f64,
    pub handle_spread: f64,
    /// Largest |correlation| between one keypoint coordinate and the handle's x or y.
    pub best_keypoint_handle_correlation: f64,
    /// Medians over the mechanisms of [`MechanismDiagnosis::supervised_landing_px`]: keypoint 0
    /// to the handle, keypoints 1–2 to the axis's ends (crop pixels; None without 3 keypoints).
    pub median_handle_landing_px: Option<f64>,
    pub median_axis_landing_px: Option<f64>,
    /// Doors: mechanisms where the prior rates the wrong hinge side at least as high as the
    /// true one, and the median of (wrong-side best) / (true-side best).
    pub wrong_side_preferred: Option<usize>,
    pub wrong_to_true_side_ratio: Option<f64>,
    /// Linear probe from the keypoints, fitted on the probe mechanisms, tested on these (None
    /// when it could not be fitted: non-finite keypoints).
    pub probe: Option<Probe>,
}

/// A ridge-regression probe from the 2h keypoint coordinates.
#[derive(Debug, Clone, Serialize)]
pub struct Probe {
    /// Sliders: the track angle (mod π); doors: the door width (m).
    pub target: &'static str,
    pub median_error: f64,
    pub q75_error: f64,
    /// Doors: fraction of hinge sides (flipped or not) the probe gets right.
    pub hinge_side_accuracy: Option<f64>,
    pub fitted_on: usize,
}

/// Diagnoses `priors[i]` on `mechanisms[i]`: the argmax, grid and slices of its mean (one
/// network's prior, or an ensemble's), the keypoints of its first member's encoder.
pub fn diagnose(mechanisms: &[Mechanism], priors: &[EncodedPrior], config: &Config) -> Result<Vec<MechanismDiagnosis>, AgentError> {
    use rayon::prelude::*;
    mechanisms.par_iter().zip(priors).map(|(m, p)| diagnose_one(m, p, config)).collect()
}

fn diagnose_one(m: &Mechanism, diagnosed: &EncodedPrior, config: &Config) -> Result<MechanismDiagnosis, AgentError> {
    let policy = PolicyType::matched(m.kind());
    let prior = &diagnosed.mean;
    let mut session = Session::new(AgentKind::NnOnly, *m, config, Some(prior.clone()), config.search.candidates_evaluate)?;
    let (search, _) = session.best_estimate();
    let grid = grid_argmax(prior.as_ref(), policy, config);
    let judge = |a: Action| -> Result<Judged, AgentError> {
        let r = crate::sim::execute(m, &a, config)?;
        Ok(Judged { prior: prior.mean(&a.params), regret: r.regret, action: a.params })
    };
    Ok(MechanismDiagnosis {
        seed: m.seed,
        search: judge(search)?,
        grid: judge(grid)?,
        truth_prior: prior.mean(&Action::ground_truth(m, config).params),
        r_star: m.max_net_motion(config),
        keypoints: diagnosed.first.keypoints.clone(),
        keypoint_entropy: diagnosed.first.keypoint_entropy.clone(),
        handle: handle_in_keypoint_units(m, config),
        supervised_landing_px: landing_px(&diagnosed.first.keypoints, m, config),
        hinge_sides: hinge_sides(prior.as_ref(), m, config),
        radius_profile: radius_profile(prior.as_ref(), m, config),
    })
}

/// Doors: the prior along the radius (40 points over its bounds) at the ground truth's pitch
/// and angle.
fn radius_profile(prior: &dyn PriorMean, m: &Mechanism, config: &Config) -> Option<Vec<[f64; 2]>> {
    let MechanismParams::Door(_) = &m.params else { return None };
    let truth = Action::ground_truth(m, config).params;
    let [lo, hi] = config.actions.revolute_radius;
    let n = 40;
    Some(
        (0..n)
            .map(|i| {
                let r = lo + (hi - lo) * i as f64 / (n - 1) as f64;
                [r, prior.mean(&[truth[0], r, truth[2]])]
            })
            .collect(),
    )
}

/// The best point of a dense grid (sliders 400 pitch × 200 q; doors 200 pitch × 40 radius ×
/// 10 q: 80,000 points either way).
pub fn grid_argmax(prior: &dyn PriorMean, policy: PolicyType, config: &Config) -> Action {
    let (xs, dim, values) = grid_values(prior, policy, config);
    let best = values.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).map_or(0, |(i, _)| i);
    Action::clamped(policy, xs[best * dim..(best + 1) * dim].to_vec(), &config.actions)
}

/// Doors: the prior's best value with the hinge on the true side and on the other side (pitch
/// within 0.3 rad of 0/2π or of π), from the same dense grid.
fn hinge_sides(prior: &dyn PriorMean, m: &Mechanism, config: &Config) -> Option<[f64; 2]> {
    let MechanismParams::Door(d) = &m.params else { return None };
    let (xs, dim, values) = grid_values(prior, PolicyType::Revolute, config);
    let true_pitch = if d.flipped { 0.0 } else { std::f64::consts::PI };
    let near = |p: f64, to: f64| (p - to).sin().atan2((p - to).cos()).abs() < 0.3;
    let (mut right, mut wrong) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
    for (i, v) in values.iter().enumerate() {
        let p = xs[i * dim];
        if near(p, true_pitch) {
            right = right.max(*v);
        } else if near(p, true_pitch + std::f64::consts::PI) {
            wrong = wrong.max(*v);
        }
    }
    Some([right, wrong])
}

/// The dense grid's points (row-major, `dim` each) and the prior's values there.
fn grid_values(prior: &dyn PriorMean, policy: PolicyType, config: &Config) -> (Vec<f64>, usize, Vec<f64>) {
    let counts: &[usize] = match policy {
        PolicyType::Prismatic => &[400, 200],
        PolicyType::Revolute => &[200, 40, 10],
    };
    let (xs, dim) = (crate::action::dense_grid(policy, &config.actions, counts), counts.len());
    let mut values = vec![0.0; xs.len() / dim];
    prior.mean_batch(&xs, dim, &mut values);
    (xs, dim, values)
}

/// [`crate::prior::keypoint_targets::landing_px`] against the points the simulator projects into
/// this mechanism's image (under `config.render`, for `config.network.image_pool`).
fn landing_px(keypoints: &[[f64; 2]], m: &Mechanism, config: &Config) -> Option<[f64; 2]> {
    let targets = crate::render::look::supervised_pixels(m, config);
    crate::prior::keypoint_targets::landing_px(keypoints, &targets, config.network.image_pool).map(|(h, a)| [h, a])
}

/// The handle's centre at rest in the keypoints' coordinates, as the image shows it (the
/// look's own camera in the realistic style; the encoder's pooling): the point
/// `training.keypoint_weight` supervises keypoint 0 onto.
fn handle_in_keypoint_units(m: &Mechanism, config: &Config) -> [f64; 2] {
    let [handle, _, _] = crate::render::look::supervised_pixels(m, config);
    crate::prior::keypoint_targets::keypoint_units(handle, config.network.image_pool)
}

/// Summarises `eval`, with the probe fitted on `probe_fit` (other mechanisms, e.g. training seeds).
pub fn summarise(
    eval: &[MechanismDiagnosis],
    probe_fit: &[MechanismDiagnosis],
    mechanisms: &[Mechanism],
    fit_mechanisms: &[Mechanism],
    config: &Config,
) -> DiagnosisSummary {
    let e = config.protocol.success_regret;
    let med = |mut v: Vec<f64>| crate::stats::median(&mut v);
    let entropies: Vec<f64> = eval.iter().flat_map(|d| d.keypoint_entropy.iter().copied()).collect();
    let coords = |d: &MechanismDiagnosis| d.keypoints.iter().flat_map(|k| [k[0], k[1]]).collect::<Vec<f64>>();
    let columns: Vec<Vec<f64>> = transpose(&eval.iter().map(coords).collect::<Vec<_>>());
    let handle_x: Vec<f64> = eval.iter().map(|d| d.handle[0]).collect();
    let handle_y: Vec<f64> = eval.iter().map(|d| d.handle[1]).collect();
    let best_corr = columns.iter().flat_map(|c| [correlation(c, &handle_x).abs(), correlation(c, &handle_y).abs()]).fold(0.0, f64::max);
    DiagnosisSummary {
        count: eval.len(),
        search_misses_argmax: eval.iter().filter(|d| d.grid.prior > d.search.prior + 0.01 * d.r_star).count(),
        search_successes: eval.iter().filter(|d| d.search.regret < e).count(),
        grid_successes: eval.iter().filter(|d| d.grid.regret < e).count(),
        median_search_regret: med(eval.iter().map(|d| d.search.regret).collect()),
        median_grid_regret: med(eval.iter().map(|d| d.grid.regret).collect()),
        prior_above_r_star: eval.iter().filter(|d| d.grid.prior > d.r_star).count(),
        entropy_median: med(entropies.clone()),
        entropy_min: entropies.iter().copied().fold(f64::INFINITY, f64::min),
        entropy_max: entropies.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        keypoint_spread_max: columns.iter().map(|c| std_dev(c)).fold(0.0, f64::max),
        handle_spread: std_dev(&handle_x).max(std_dev(&handle_y)),
        best_keypoint_handle_correlation: best_corr,
        median_handle_landing_px: landing_median(eval, 0),
        median_axis_landing_px: landing_median(eval, 1),
        wrong_side_preferred: sides(eval).map(|s| s.iter().filter(|[r, w]| w >= r).count()),
        wrong_to_true_side_ratio: sides(eval).map(|s| crate::stats::median(&mut s.iter().map(|[r, w]| w / r).collect::<Vec<_>>())),
        probe: probe(eval, probe_fit, mechanisms, fit_mechanisms, coords),
    }
}

fn landing_median(eval: &[MechanismDiagnosis], which: usize) -> Option<f64> {
    let mut v: Vec<f64> = eval.iter().map(|d| d.supervised_landing_px.map(|l| l[which])).collect::<Option<_>>()?;
    (!v.is_empty()).then(|| crate::stats::median(&mut v))
}

fn sides(eval: &[MechanismDiagnosis]) -> Option<Vec<[f64; 2]>> {
    eval.iter().map(|d| d.hinge_sides).collect()
}

fn probe(
    eval: &[MechanismDiagnosis],
    fit: &[MechanismDiagnosis],
    mechanisms: &[Mechanism],
    fit_mechanisms: &[Mechanism],
    coords: impl Fn(&MechanismDiagnosis) -> Vec<f64>,
) -> Option<Probe> {
    let design = |ds: &[MechanismDiagnosis]| {
        let rows: Vec<Vec<f64>> = ds.iter().map(|d| [coords(d), vec![1.0]].concat()).collect();
        DMatrix::from_fn(rows.len(), rows.first().map_or(0, Vec::len), |i, j| rows[i][j])
    };
    let (x_fit, x_eval) = (design(fit), design(eval));
    let fit_on = |targets: &dyn Fn(&Mechanism) -> f64| -> Option<Vec<f64>> {
        let y = DVector::from_iterator(fit_mechanisms.len(), fit_mechanisms.iter().map(targets));
        let w = ridge(&x_fit, &y)?;
        Some((&x_eval * w).iter().copied().collect())
    };
    let quartiles = |mut errs: Vec<f64>| {
        let s = sorted(&mut errs);
        (crate::stats::quantile(&s, 0.5), crate::stats::quantile(&s, 0.75))
    };
    match mechanisms.first().map(|m| &m.params) {
        Some(MechanismParams::Door(_)) => {
            let width = |m: &Mechanism| if let MechanismParams::Door(d) = &m.params { d.width } else { 0.0 };
            let side = |m: &Mechanism| {
                if let MechanismParams::Door(d) = &m.params
                    && d.flipped
                {
                    1.0
                } else {
                    -1.0
                }
            };
            let (w_hat, s_hat) = (fit_on(&width)?, fit_on(&side)?);
            let errs = mechanisms.iter().zip(&w_hat).map(|(m, w)| (width(m) - w).abs()).collect();
            let right = mechanisms.iter().zip(&s_hat).filter(|(m, s)| side(m) * **s > 0.0).count();
            let (median_error, q75_error) = quartiles(errs);
            let accuracy = right as f64 / mechanisms.len().max(1) as f64;
            Some(Probe { target: "door width (m)", median_error, q75_error, hinge_side_accuracy: Some(accuracy), fitted_on: fit.len() })
        }
        _ => {
            // The track is a line: regress the doubled angle's cosine and sine, halve the angle back.
            let angle = |m: &Mechanism| if let MechanismParams::Slider(s) = &m.params { s.angle } else { 0.0 };
            let (c, s) = (fit_on(&|m| (2.0 * angle(m)).cos())?, fit_on(&|m| (2.0 * angle(m)).sin())?);
            let errs = mechanisms
                .iter()
                .zip(c.iter().zip(&s))
                .map(|(m, (c, s))| {
                    let d = s.atan2(*c) / 2.0 - angle(m);
                    // Distance on the circle of lines (period π).
                    (2.0 * d).sin().atan2((2.0 * d).cos()).abs() / 2.0
                })
                .collect();
            let (median_error, q75_error) = quartiles(errs);
            Some(Probe {
                target: "slider track angle (rad, mod π)",
                median_error,
                q75_error,
                hinge_side_accuracy: None,
                fitted_on: fit.len(),
            })
        }
    }
}

/// Ridge regression (λ = 1e-3 per row) through nalgebra's Cholesky: XᵀX + λI is positive
/// definite for finite X, so None means non-finite inputs.
fn ridge(x: &DMatrix<f64>, y: &DVector<f64>) -> Option<DVector<f64>> {
    let lambda = 1e-3 * x.nrows() as f64;
    let a = x.transpose() * x + DMatrix::identity(x.ncols(), x.ncols()) * lambda;
    Some(a.cholesky()?.solve(&(x.transpose() * y)))
}

fn sorted(v: &mut [f64]) -> Vec<f64> {
    v.sort_by(f64::total_cmp);
    v.to_vec()
}

fn transpose(rows: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let n = rows.first().map_or(0, Vec::len);
    (0..n).map(|j| rows.iter().map(|r| r[j]).collect()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ridge_recovers_a_linear_map() {
        let x = DMatrix::from_fn(50, 3, |i, j| if j == 2 { 1.0 } else { ((i * (j + 3)) % 7) as f64 });
        let w = DVector::from_vec(vec![0.5, -2.0, 1.0]);
        let got = ridge(&x, &(&x * &w)).unwrap();
        assert!((got - w).norm() < 0.02);
        let bad = DMatrix::from_element(5, 2, f64::NAN);
        assert!(ridge(&bad, &DVector::zeros(5)).is_none(), "non-finite inputs give no probe");
    }

    #[test]
    fn the_grid_argmax_finds_a_known_optimum() {
        struct Peak;
        impl PriorMean for Peak {
            fn mean_batch(&self, xs: &[f64], dim: usize, out: &mut [f64]) {
                for (i, o) in out.iter_mut().enumerate() {
                    let x = &xs[i * dim..(i + 1) * dim];
                    *o = -((x[0] + 1.0).powi(2) + (x[1] - 0.1).powi(2));
                }
            }
        }
        let c = Config::default();
        let a = grid_argmax(&Peak, PolicyType::Prismatic, &c);
        assert!((a.params[0] + 1.0).abs() < 0.01 && (a.params[1] - 0.1).abs() < 0.002, "{:?}", a.params);
    }
}
