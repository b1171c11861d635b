//! Projected L-BFGS for box-constrained minimisation with analytic gradients.
//!
//! Stands in for scipy's L-BFGS-B in the acquisition refinement (§8.4): variables at a bound
//! whose gradient pushes outward are frozen, the rest follow the two-loop L-BFGS direction,
//! and a projected backtracking (Armijo) line search keeps every iterate feasible.

use crate::linalg::dot_serial as dot;

/// Per-dimension [lower, upper].
pub type Bounds = [Vec<f64>; 2];

#[derive(Debug, Clone, Copy)]
pub struct LbfgsOptions {
    pub max_iterations: usize,
    /// Stop when the projected gradient's ∞-norm falls below this (scipy's gtol).
    pub gradient_tolerance: f64,
    /// Stop when the relative decrease of f falls below this (scipy's ftol default 2.2e-9).
    pub relative_tolerance: f64,
    pub memory: usize,
    pub max_line_search: usize,
}

impl Default for LbfgsOptions {
    fn default() -> Self {
        Self { max_iterations: 1000, gradient_tolerance: 1e-8, relative_tolerance: 2.220446049250313e-9, memory: 10, max_line_search: 50 }
    }
}

#[derive(Debug, Clone)]
pub struct LbfgsResult {
    pub x: Vec<f64>,
    pub f: f64,
    pub iterations: usize,
    pub evaluations: usize,
}

fn project(x: &mut [f64], b: &Bounds) {
    for (i, v) in x.iter_mut().enumerate() {
        *v = v.clamp(b[0][i], b[1][i]);
    }
}

/// Projected gradient: zero where a variable sits on a bound and the gradient pushes out.
fn projected_gradient(x: &[f64], g: &[f64], b: &Bounds, out: &mut [f64]) {
    for i in 0..x.len() {
        let at_lo = x[i] <= b[0][i] && g[i] > 0.0;
        let at_hi = x[i] >= b[1][i] && g[i] < 0.0;
        out[i] = if at_lo || at_hi { 0.0 } else { g[i] };
    }
}

/// Minimises `f` (which writes its gradient into the second argument) within `bounds`,
/// starting from `x0` (projected first).
pub fn minimize_box(mut f: impl FnMut(&[f64], &mut [f64]) -> f64, x0: &[f64], bounds: &Bounds, opts: &LbfgsOptions) -> LbfgsResult {
    let n = x0.len();
    let mut x = x0.to_vec();
    project(&mut x, bounds);
    let mut g = vec![0.0; n];
    let mut fx = f(&x, &mut g);
    let mut evaluations = 1;
    let mut memory = Memory::default();
    let mut pg = vec![0.0; n];
    let mut iterations = 0;
    let mut x_new = vec![0.0; n];
    let mut g_new = vec![0.0; n];
    while iterations < opts.max_iterations {
        projected_gradient(&x, &g, bounds, &mut pg);
        if pg.iter().fold(0.0f64, |m, v| m.max(v.abs())) < opts.gradient_tolerance || !fx.is_finite() {
            break;
        }
        let mut d = memory.direction(&pg);
        // Keep frozen variables frozen; fall back to steepest descent if not a descent direction.
        for j in 0..n {
            if pg[j] == 0.0 && ((x[j] <= bounds[0][j] && d[j] < 0.0) || (x[j] >= bounds[1][j] && d[j] > 0.0)) {
                d[j] = 0.0;
            }
        }
        if dot(&d, &pg) >= 0.0 {
            memory.clear();
            d = pg.iter().map(|v| -v).collect();
        }
        let t = first_step(&d, bounds, memory.is_empty());
        let mut search = LineSearch { x: &x, g: &g, fx, d: &d, bounds, opts, x_new: &mut x_new, g_new: &mut g_new };
        let accepted = search.run(&mut f, t, &mut evaluations);
        iterations += 1;
        let Some(f_new) = accepted else { break };
        let s: Vec<f64> = (0..n).map(|j| x_new[j] - x[j]).collect();
        let y: Vec<f64> = (0..n).map(|j| g_new[j] - g[j]).collect();
        let f_old = fx;
        x.copy_from_slice(&x_new);
        g.copy_from_slice(&g_new);
        fx = f_new;
        memory.push(s, y, opts.memory);
        if (f_old - fx) <= opts.relative_tolerance * f_old.abs().max(fx.abs()).max(1.0) {
            break;
        }
    }
    LbfgsResult { x, f: fx, iterations, evaluations }
}

/// The last few (s, y) pairs: steps and gradient changes.
#[derive(Default)]
struct Memory {
    s: Vec<Vec<f64>>,
    y: Vec<Vec<f64>>,
}

impl Memory {
    fn is_empty(&self) -> bool {
        self.s.is_empty()
    }

    fn clear(&mut self) {
        self.s.clear();
        self.y.clear();
    }

    /// Keeps the pair only when it is a curvature pair (sᵀy > 0, relative to yᵀy).
    fn push(&mut self, s: Vec<f64>, y: Vec<f64>, capacity: usize) {
        if dot(&s, &y) > 1e-12 * dot(&y, &y).max(1e-300) {
            self.s.push(s);
            self.y.push(y);
            if self.s.len() > capacity {
                self.s.remove(0);
                self.y.remove(0);
            }
        }
    }

    /// The quasi-Newton direction −H·pg by the two-loop recursion.
    fn direction(&self, pg: &[f64]) -> Vec<f64> {
        let (n, k) = (pg.len(), self.s.len());
        let (s_hist, y_hist) = (&self.s, &self.y);
        let mut d: Vec<f64> = pg.iter().map(|v| -v).collect();
        let mut alphas = vec![0.0; k];
        for i in (0..k).rev() {
            let rho = 1.0 / dot(&y_hist[i], &s_hist[i]);
            alphas[i] = rho * dot(&s_hist[i], &d);
            for j in 0..n {
                d[j] -= alphas[i] * y_hist[i][j];
            }
        }
        if k > 0 {
            let gamma = dot(&s_hist[k - 1], &y_hist[k - 1]) / dot(&y_hist[k - 1], &y_hist[k - 1]);
            d.iter_mut().for_each(|v| *v *= gamma);
        }
        for i in 0..k {
            let rho = 1.0 / dot(&y_hist[i], &s_hist[i]);
            let beta = rho * dot(&y_hist[i], &d);
            for j in 0..n {
                d[j] += s_hist[i][j] * (alphas[i] - beta);
            }
        }
        d
    }
}

/// First trial step: with a fresh memory, scaled so the step is modest relative to the box.
fn first_step(d: &[f64], bounds: &Bounds, fresh: bool) -> f64 {
    if !fresh {
        return 1.0;
    }
    let dn = d.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let span = (0..d.len()).map(|j| bounds[1][j] - bounds[0][j]).fold(f64::INFINITY, f64::min);
    if dn > 0.0 { (0.1 * span / dn).min(1.0) } else { 1.0 }
}

/// Backtracking along the projected ray x + t·d with the Armijo condition.
struct LineSearch<'a> {
    x: &'a [f64],
    g: &'a [f64],
    fx: f64,
    d: &'a [f64],
    bounds: &'a Bounds,
    opts: &'a LbfgsOptions,
    x_new: &'a mut [f64],
    g_new: &'a mut [f64],
}

impl LineSearch<'_> {
    /// The accepted point's value (x_new, g_new hold it), or None when no step is accepted.
    fn run(&mut self, f: &mut impl FnMut(&[f64], &mut [f64]) -> f64, mut t: f64, evaluations: &mut usize) -> Option<f64> {
        let (x, g, fx, d, bounds, opts) = (self.x, self.g, self.fx, self.d, self.bounds, self.opts);
        let n = x.len();
        let slope: f64 = dot(g, d);
        let f_scale = fx.abs().max(1.0);
        for _ in 0..opts.max_line_search {
            // A step whose whole predicted decrease is below the relative tolerance would end
            // the search anyway (the f-change test): stop without evaluating it.
            if -slope * t <= opts.relative_tolerance * f_scale {
                break;
            }
            for j in 0..n {
                self.x_new[j] = x[j] + t * d[j];
            }
            project(self.x_new, bounds);
            let f_new = f(self.x_new, self.g_new);
            *evaluations += 1;
            let decrease: f64 = (0..n).map(|j| g[j] * (self.x_new[j] - x[j])).sum();
            if f_new.is_finite() && f_new <= fx + 1e-4 * decrease {
                return Some(f_new);
            }
            // Quadratic interpolation of f along the ray, kept within [0.1 t, 0.5 t].
            let t_q = if f_new.is_finite() && slope < 0.0 { -slope * t * t / (2.0 * (f_new - fx - slope * t)) } else { 0.5 * t };
            t = t_q.clamp(0.1 * t, 0.5 * t);
            // A step below rounding of the box is no step: converged.
            if (0..n).all(|j| (t * d[j]).abs() <= 1e-12 * (bounds[1][j] - bounds[0][j])) {
                break;
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_the_rosenbrock_minimum() {
        let r = minimize_box(
            |x, g| {
                let (a, b) = (x[0], x[1]);
                g[0] = -2.0 * (1.0 - a) - 400.0 * a * (b - a * a);
                g[1] = 200.0 * (b - a * a);
                (1.0 - a).powi(2) + 100.0 * (b - a * a).powi(2)
            },
            &[-1.2, 1.0],
            &[vec![-2.0, -2.0], vec![2.0, 2.0]],
            &LbfgsOptions { relative_tolerance: 0.0, ..Default::default() },
        );
        assert!((r.x[0] - 1.0).abs() < 1e-4 && (r.x[1] - 1.0).abs() < 1e-4, "{r:?}");
    }

    #[test]
    fn respects_bounds_and_stops_at_the_active_bound() {
        // Minimum of (x − 3)² outside the box [0, 1]: the solution is the bound 1.
        let r = minimize_box(
            |x, g| {
                g[0] = 2.0 * (x[0] - 3.0);
                (x[0] - 3.0).powi(2)
            },
            &[0.2],
            &[vec![0.0], vec![1.0]],
            &LbfgsOptions::default(),
        );
        assert_eq!(r.x[0], 1.0);
    }
}
