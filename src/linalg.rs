//! Vector kernels shared by the GP and the network's Rust head (bottom layer).

/// Dot product with four independent accumulators, so the compiler can vectorise it (a
/// single running sum is a serial dependency chain that floating-point rules keep in order).
#[inline(always)]
fn dot_generic(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f64; 4];
    let chunks = n / 4;
    for k in 0..chunks {
        let i = 4 * k;
        acc[0] += a[i] * b[i];
        acc[1] += a[i + 1] * b[i + 1];
        acc[2] += a[i + 2] * b[i + 2];
        acc[3] += a[i + 3] * b[i + 3];
    }
    let mut s = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for i in 4 * chunks..n {
        s += a[i] * b[i];
    }
    s
}

/// y −= α·x.
#[inline(always)]
fn axpy_generic(alpha: f64, x: &[f64], y: &mut [f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi -= alpha * xi;
    }
}

/// The baseline x86-64 target only has SSE2; the GP's inner loops get an AVX2 build chosen at
/// run time. The bits are the same either way: the lanes are fixed in the code above, and Rust
/// never fuses a·b + c into an FMA, so only the vector width changes (issue #33).
#[cfg(target_arch = "x86_64")]
mod simd {
    #[target_feature(enable = "avx2,fma")]
    pub(super) fn dot(a: &[f64], b: &[f64]) -> f64 {
        super::dot_generic(a, b)
    }
    #[target_feature(enable = "avx2,fma")]
    pub(super) fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
        super::axpy_generic(alpha, x, y)
    }
    pub(super) fn available() -> bool {
        static AVX2: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
        *AVX2.get_or_init(|| std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma"))
    }
}

/// Σ aᵢ bᵢ over the shorter length (vectorised; summation order differs from a serial loop).
#[inline]
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if simd::available() {
        // SAFETY: the CPU supports AVX2 and FMA (checked above).
        return unsafe { simd::dot(a, b) };
    }
    dot_generic(a, b)
}

/// y −= α·x.
#[inline]
pub fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if simd::available() {
        // SAFETY: the CPU supports AVX2 and FMA (checked above).
        return unsafe { simd::axpy(alpha, x, y) };
    }
    axpy_generic(alpha, x, y)
}

/// Σ aᵢ bᵢ summed in order: L-BFGS-B's small vectors keep the reference's serial rounding,
/// so its iterates (and every result downstream) stay bit-identical.
pub fn dot_serial(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kernels_agree_with_the_plain_loops() {
        let a: Vec<f64> = (0..37).map(|i| (i as f64 * 0.37).sin()).collect();
        let b: Vec<f64> = (0..37).map(|i| (i as f64 * 0.11).cos()).collect();
        assert!((dot(&a, &b) - dot_serial(&a, &b)).abs() < 1e-12);
        let mut y = b.clone();
        axpy(0.5, &a, &mut y);
        assert!(y.iter().zip(&a).zip(&b).all(|((y, a), b)| (y - (b - 0.5 * a)).abs() < 1e-15));
    }
}
