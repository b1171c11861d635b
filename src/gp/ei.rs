//! ln of expected improvement, stable far below the incumbent, for πBO (`pibo`): πBO multiplies
//! EI by π(x)^(β/n), so in log space it adds, and an EI that underflows to 0 (a tenth of the
//! action space at n = 30) would make the prior's term unable to rank those actions.
//!
//! EI(f, s; f*) = s·h(z) with z = (f − f*)/s and h(z) = φ(z) + z·Φ(z); for z < −8, where h's two
//! terms cancel, h(z) = φ(z)·(1/z² − 3/z⁴ + 15/z⁶ − 105/z⁸) (the Mills ratio's asymptotic
//! series; its next term is below 1e-4 of the sum there).

use std::f64::consts::PI;

/// Below this z, the asymptotic series.
const ASYMPTOTIC_BELOW: f64 = -8.0;
/// σ is floored here (a point the GP is certain of still has a finite log EI).
const MIN_STD: f64 = 1e-12;

/// ln EI at (mean f, std s) against incumbent f*, and its derivatives (∂/∂f, ∂/∂s).
pub fn log_ei(f: f64, s: f64, incumbent: f64) -> (f64, f64, f64) {
    let s = s.max(MIN_STD);
    let z = (f - incumbent) / s;
    let ln_phi = -0.5 * z * z - 0.5 * (2.0 * PI).ln();
    // (ln h, Φ/h, φ/h); ∂h/∂z = Φ.
    let (ln_h, cdf_over_h, pdf_over_h) = if z < ASYMPTOTIC_BELOW {
        let w = 1.0 / (z * z);
        let series = w * (1.0 - 3.0 * w + 15.0 * w * w - 105.0 * w * w * w);
        // Φ(z)/φ(z) by the same series: 1/|z|·(1 − w + 3w² − 15w³).
        let mills = (1.0 - w + 3.0 * w * w - 15.0 * w * w * w) / -z;
        (ln_phi + series.ln(), mills / series, 1.0 / series)
    } else {
        let pdf = ln_phi.exp();
        let cdf = 0.5 * libm::erfc(-z / std::f64::consts::SQRT_2);
        let h = pdf + z * cdf;
        (h.ln(), cdf / h, pdf / h)
    };
    // EI = s·h(z): ∂ln EI/∂f = Φ/(s·h); ∂ln EI/∂s = (h − z·Φ)/(s·h) = φ/(s·h).
    (s.ln() + ln_h, cdf_over_h / s, pdf_over_h / s)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// EI by its definition, as a Riemann sum of max(y − f*, 0) under N(f, s²).
    fn ei_by_quadrature(f: f64, s: f64, incumbent: f64) -> f64 {
        let steps = 200_000;
        let (lo, hi) = (f - 12.0 * s, f + 12.0 * s);
        let dy = (hi - lo) / steps as f64;
        (0..steps)
            .map(|i| {
                let y = lo + (i as f64 + 0.5) * dy;
                let density = (-0.5 * ((y - f) / s).powi(2)).exp() / (s * (2.0 * PI).sqrt());
                (y - incumbent).max(0.0) * density * dy
            })
            .sum()
    }

    #[test]
    fn log_ei_matches_its_definition_and_is_continuous_at_the_series() {
        for &(f, s, best) in &[(0.05, 0.02, 0.03), (0.0, 0.01, 0.03), (0.1, 0.05, 0.0), (0.0, 0.01, 0.06)] {
            let (v, _, _) = log_ei(f, s, best);
            let q = ei_by_quadrature(f, s, best);
            assert!((v - q.ln()).abs() < 1e-4, "({f}, {s}, {best}): {v} vs ln {q} = {}", q.ln());
        }
        // Either side of z = −8 the two branches agree to the series' accuracy.
        let (a, da, sa) = log_ei(-8.0 + 1e-9, 1.0, 0.0);
        let (b, db, sb) = log_ei(-8.0 - 1e-9, 1.0, 0.0);
        assert!((a - b).abs() < 1e-4 && (da / db - 1.0).abs() < 1e-3 && (sa / sb - 1.0).abs() < 1e-3, "{a} {b} {da} {db}");
        // Far below the incumbent: finite, decreasing, no underflow to −∞.
        let (far, _, _) = log_ei(-1.0, 0.01, 1.0);
        assert!(far.is_finite() && far < log_ei(-0.5, 0.01, 1.0).0, "{far}");
    }

    #[test]
    fn log_ei_gradients_match_finite_differences() {
        for &(f, s, best) in &[(0.05, 0.02, 0.03), (0.0, 0.01, 0.05), (0.0, 0.01, 0.2)] {
            let (_, df, ds) = log_ei(f, s, best);
            let h = 1e-7;
            let nf = (log_ei(f + h, s, best).0 - log_ei(f - h, s, best).0) / (2.0 * h);
            let ns = (log_ei(f, s + h, best).0 - log_ei(f, s - h, best).0) / (2.0 * h);
            assert!((df - nf).abs() < 1e-4 * nf.abs().max(1.0), "∂f at ({f}, {s}, {best}): {df} vs {nf}");
            assert!((ds - ns).abs() < 1e-4 * ns.abs().max(1.0), "∂s at ({f}, {s}, {best}): {ds} vs {ns}");
        }
    }
}
