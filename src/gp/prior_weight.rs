//! A prior the GP can turn down (`gp.prior_weight_sd`, a named improvement): the GP's mean is
//! w·prior(x) + residual, and w is fitted on the mechanism's own observations. CPP with a bad
//! prior spends its first tries where the prior is confidently wrong, and every later choice
//! still leans on it; fitting w lets those tries say how far the prior is to be believed.
//!
//! Model: y = w·p(x) + f(x), f ~ GP(0, k), w ~ N(1, sd²). The posterior mean of w is the
//! generalised-least-squares estimate shrunk towards 1,
//! w = (1/sd² + pᵀK⁻¹y) / (1/sd² + pᵀK⁻¹p), clamped to [0, 1]: with no data it is 1 (the
//! reference's CPP), with data that contradict the prior it falls towards 0 (GP-UCB).

use super::{Gp, PriorMean};
use crate::linalg::dot;
use std::sync::Arc;

/// The prior scaled by a weight, plus a constant (the fitted GP's constant mean, else 0).
pub struct ScaledPrior {
    pub inner: Arc<dyn PriorMean>,
    pub weight: f64,
    pub offset: f64,
}

impl PriorMean for ScaledPrior {
    fn mean_batch(&self, xs: &[f64], dim: usize, out: &mut [f64]) {
        self.inner.mean_batch(xs, dim, out);
        out.iter_mut().for_each(|o| *o = *o * self.weight + self.offset);
    }

    fn mean_and_gradient(&self, x: &[f64], grad: &mut [f64]) -> Option<f64> {
        let m = self.inner.mean_and_gradient(x, grad)?;
        grad.iter_mut().for_each(|g| *g *= self.weight);
        Some(m * self.weight + self.offset)
    }
}

/// The fitted weight of the prior values `p` at the GP's points, given the observations `y`
/// there (raw rewards, not residuals) and the prior's spread `sd` (> 0).
pub fn fit_prior_weight(gp: &Gp, y: &[f64], p: &[f64], sd: f64) -> f64 {
    debug_assert!(sd > 0.0 && y.len() == gp.len() && p.len() == gp.len());
    let kp = gp.solve(p);
    let precision = 1.0 / (sd * sd);
    let w = (precision + dot(&kp, y)) / (precision + dot(&kp, p));
    if w.is_finite() { w.clamp(0.0, 1.0) } else { 1.0 }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::action::PolicyType;
    use crate::config::GpConfig;
    use crate::gp::Kernel;

    fn gp_at(xs: &[[f64; 2]], residuals: &[f64]) -> Gp {
        let mut gp = Gp::new(Kernel::for_policy(PolicyType::Prismatic, &GpConfig::default()));
        for (x, r) in xs.iter().zip(residuals) {
            gp.add(x, *r).unwrap();
        }
        gp
    }

    /// Data that agree with the prior keep w = 1; data that contradict it (zero reward where the
    /// prior promised a lot) bring it towards 0, the more so the more points say so and the wider
    /// the prior on w; no contradiction can push it below 0 or an agreement above 1.
    #[test]
    fn the_weight_follows_the_evidence_and_stays_in_the_unit_interval() {
        let xs = [[0.1, 0.05], [0.5, 0.1], [0.9, 0.15], [1.3, 0.2]];
        let p = [0.1, 0.12, 0.08, 0.1];
        let agree = gp_at(&xs, &[0.0; 4]);
        assert_eq!(fit_prior_weight(&agree, &p, &p, 0.5), 1.0);
        let y0 = [0.0; 4];
        let one = fit_prior_weight(&gp_at(&xs[..1], &[0.0]), &y0[..1], &p[..1], 0.5);
        let four = fit_prior_weight(&gp_at(&xs, &[0.0; 4]), &y0, &p, 0.5);
        assert!(one < 1.0 && four < one && four >= 0.0, "one point {one}, four {four}");
        let tight = fit_prior_weight(&gp_at(&xs, &[0.0; 4]), &y0, &p, 0.05);
        assert!(tight > four, "a tight prior on w moves less: {tight} vs {four}");
        let negative = [-0.3; 4];
        assert_eq!(fit_prior_weight(&gp_at(&xs, &[0.0; 4]), &negative, &p, 10.0), 0.0);
        let doubled: Vec<f64> = p.iter().map(|v| 2.0 * v).collect();
        assert_eq!(fit_prior_weight(&gp_at(&xs, &[0.0; 4]), &doubled, &p, 10.0), 1.0);
    }

    /// The scaled prior and its gradient are the inner one's times the weight.
    #[test]
    fn the_scaled_prior_scales_values_and_gradients() {
        let inner: Arc<dyn PriorMean> = Arc::new(crate::episode::testing::Wavy);
        let scaled = ScaledPrior { inner: inner.clone(), weight: 0.25, offset: 0.0 };
        let x = [0.7, 0.1];
        assert!((scaled.mean(&x) - 0.25 * inner.mean(&x)).abs() < 1e-15);
        let mut out = [0.0; 2];
        scaled.mean_batch(&[0.7, 0.1, 1.4, 0.2], 2, &mut out);
        assert!((out[1] - 0.25 * inner.mean(&[1.4, 0.2])).abs() < 1e-15);
        /// 2·x₀ + 3·x₁, with its gradient.
        struct Plane;
        impl PriorMean for Plane {
            fn mean_batch(&self, xs: &[f64], dim: usize, out: &mut [f64]) {
                out.iter_mut().enumerate().for_each(|(i, o)| *o = 2.0 * xs[i * dim] + 3.0 * xs[i * dim + 1]);
            }
            fn mean_and_gradient(&self, x: &[f64], grad: &mut [f64]) -> Option<f64> {
                grad.copy_from_slice(&[2.0, 3.0]);
                Some(2.0 * x[0] + 3.0 * x[1])
            }
        }
        let shifted = ScaledPrior { inner: Arc::new(Plane), weight: 0.5, offset: 0.03 };
        let mut grad = [0.0; 2];
        let m = shifted.mean_and_gradient(&x, &mut grad).unwrap();
        assert!((m - (0.5 * Plane.mean(&x) + 0.03)).abs() < 1e-15 && grad == [1.0, 1.5], "the offset shifts the value, not the gradient");
        assert!((shifted.mean(&x) - m).abs() < 1e-15);
    }
}
