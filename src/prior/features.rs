//! What the network's action encoder sees (`network.action_features`).
//!
//! `raw` is the reference: the action vector itself (§4.1). `seam-free` removes the two seams
//! of the parameterisation, where equal motions get distant vectors: a prismatic (p, q) and
//! (p ± π, −q) are one motion, so the encoder sees the commanded displacement
//! q·(cos p, −sin p)/q_max, a point of the disc that depends on the motion only; a revolute
//! pitch is an angle, so it enters as (cos p, sin p), beside radius and q mapped to [−1, 1].
//! Half of all doors (the flipped ones) have their optimal pitch exactly on the seam 0 ≡ 2π.

use crate::action::PolicyType;
use crate::config::ActionBounds;
pub use crate::config::ActionFeatures;

/// Number of features for a policy type.
pub fn dim(features: ActionFeatures, policy: PolicyType) -> usize {
    match (features, policy) {
        (ActionFeatures::Raw, p) => p.dim(),
        (ActionFeatures::SeamFree, PolicyType::Prismatic) => 2,
        (ActionFeatures::SeamFree, PolicyType::Revolute) => 4,
    }
}

/// The features of action `x` into `f`, and, if asked, their Jacobian ∂f/∂x (row-major,
/// `f.len()` × `x.len()`).
pub fn apply(features: ActionFeatures, policy: PolicyType, bounds: &ActionBounds, x: &[f64], f: &mut [f64], jac: Option<&mut [f64]>) {
    let n = x.len();
    match (features, policy) {
        (ActionFeatures::Raw, _) => {
            f.copy_from_slice(x);
            if let Some(j) = jac {
                j.fill(0.0);
                (0..n).for_each(|i| j[i * n + i] = 1.0);
            }
        }
        (ActionFeatures::SeamFree, PolicyType::Prismatic) => {
            let s = bounds.prismatic_q[0].abs().max(bounds.prismatic_q[1].abs());
            let (sin, cos) = x[0].sin_cos();
            let q = x[1];
            f[0] = q * cos / s;
            f[1] = -q * sin / s;
            if let Some(j) = jac {
                j.copy_from_slice(&[-q * sin / s, cos / s, -q * cos / s, -sin / s]);
            }
        }
        (ActionFeatures::SeamFree, PolicyType::Revolute) => {
            let (sin, cos) = x[0].sin_cos();
            let (r, q) = (bounds.revolute_radius, bounds.revolute_q);
            let (rh, qh) = (0.5 * (r[1] - r[0]), 0.5 * (q[1] - q[0]));
            f[0] = cos;
            f[1] = sin;
            f[2] = (x[1] - 0.5 * (r[0] + r[1])) / rh;
            f[3] = (x[2] - 0.5 * (q[0] + q[1])) / qh;
            if let Some(j) = jac {
                j.fill(0.0);
                j[0] = -sin;
                j[3] = cos;
                j[2 * 3 + 1] = 1.0 / rh;
                j[3 * 3 + 2] = 1.0 / qh;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn seam_free_features_are_equal_for_equal_motions_and_their_jacobian_is_right() {
        let b = ActionBounds::default();
        let mut f = [0.0; 2];
        let mut g = [0.0; 2];
        apply(ActionFeatures::SeamFree, PolicyType::Prismatic, &b, &[-PI + 0.01, 0.2], &mut f, None);
        apply(ActionFeatures::SeamFree, PolicyType::Prismatic, &b, &[0.01, -0.2], &mut g, None);
        assert!((f[0] - g[0]).abs() < 1e-12 && (f[1] - g[1]).abs() < 1e-12, "{f:?} {g:?}");
        let (mut f4, mut g4) = ([0.0; 4], [0.0; 4]);
        apply(ActionFeatures::SeamFree, PolicyType::Revolute, &b, &[0.0, 0.1, -1.0], &mut f4, None);
        apply(ActionFeatures::SeamFree, PolicyType::Revolute, &b, &[2.0 * PI, 0.1, -1.0], &mut g4, None);
        assert!(f4.iter().zip(&g4).all(|(a, b)| (a - b).abs() < 1e-12));
        for (policy, x) in [(PolicyType::Prismatic, vec![-1.1, 0.13]), (PolicyType::Revolute, vec![2.5, 0.09, -0.7])] {
            for features in [ActionFeatures::Raw, ActionFeatures::SeamFree] {
                let m = dim(features, policy);
                let (mut f, mut jac) = (vec![0.0; m], vec![0.0; m * x.len()]);
                apply(features, policy, &b, &x, &mut f, Some(&mut jac));
                for i in 0..x.len() {
                    let h = 1e-6;
                    let (mut xp, mut xm) = (x.clone(), x.clone());
                    xp[i] += h;
                    xm[i] -= h;
                    let (mut fp, mut fm) = (vec![0.0; m], vec![0.0; m]);
                    apply(features, policy, &b, &xp, &mut fp, None);
                    apply(features, policy, &b, &xm, &mut fm, None);
                    for k in 0..m {
                        let fd = (fp[k] - fm[k]) / (2.0 * h);
                        assert!((fd - jac[k * x.len() + i]).abs() < 1e-6, "{features:?} {policy:?} ∂f{k}/∂x{i}");
                    }
                }
            }
        }
    }
}
