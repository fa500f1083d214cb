//! Limited-memory BFGS with a strong-Wolfe line search (Nocedal & Wright, Algorithms 3.5 and 3.6:
//! bracketing, then zoom by safeguarded cubic interpolation).
//!
//! Own implementation rather than the `argmin` crate: the problems here have 8 to a few thousand
//! variables and are solved every tick, so the per-tick overhead matters. This solver keeps every
//! buffer in an [`LbfgsWorkspace`] that is sized once and reused (no allocation per iteration except
//! the cost history), works on plain slices (no conversion to argmin's `Vec` backend, whose
//! operations allocate a new vector per `x + alpha d`), and supports a diagonal initial inverse
//! Hessian, which the controllers need because controls range from 1e-3 to 1e4 between scenarios.
//! All tolerances are relative: to the initial gradient and to the cost.

use super::problem::StopReason;
use crate::linalg::slice::{dot, norm_inf};

/// A differentiable function of a flat vector.
pub trait Objective {
    /// The value at `x`, with the gradient written into `grad`.
    fn eval(&mut self, x: &[f64], grad: &mut [f64]) -> f64;
}

impl<F: FnMut(&[f64], &mut [f64]) -> f64> Objective for F {
    fn eval(&mut self, x: &[f64], grad: &mut [f64]) -> f64 {
        self(x, grad)
    }
}

/// Options of [`minimize`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LbfgsOptions {
    /// Number of correction pairs kept.
    pub memory: usize,
    /// Maximum number of iterations (line searches).
    pub max_iter: usize,
    /// Stop when `|g|_inf <= tol_grad_rel * |g_0|_inf`.
    pub tol_grad_rel: f64,
    /// Stop when `|g|_inf <= tol_grad_abs` (0 disables).
    pub tol_grad_abs: f64,
    /// Stop when `f_prev - f <= tol_cost_rel * max(|f_prev|, |f|)`, or when the predicted decrease
    /// `-g^T d` of the quasi-Newton step is below `tol_cost_rel * |f|`.
    pub tol_cost_rel: f64,
    /// Sufficient-decrease constant of the Wolfe conditions.
    pub c1: f64,
    /// Curvature constant of the strong Wolfe conditions.
    pub c2: f64,
    /// Maximum function evaluations per line search.
    pub max_linesearch: usize,
}

impl Default for LbfgsOptions {
    fn default() -> Self {
        Self {
            memory: 10,
            max_iter: 200,
            tol_grad_rel: 1e-7,
            tol_grad_abs: 0.0,
            tol_cost_rel: 1e-12,
            c1: 1e-4,
            c2: 0.9,
            max_linesearch: 40,
        }
    }
}

/// Reusable buffers of [`minimize`] and [`line_search`].
#[derive(Debug, Clone, Default)]
pub struct LbfgsWorkspace {
    s: Vec<f64>,
    y: Vec<f64>,
    rho: Vec<f64>,
    alpha: Vec<f64>,
    g: Vec<f64>,
    d: Vec<f64>,
    /// Trial point and its gradient.
    xt: Vec<f64>,
    gt: Vec<f64>,
    /// Accepted (lowest) point of the line search and its gradient.
    xl: Vec<f64>,
    gl: Vec<f64>,
}

impl LbfgsWorkspace {
    /// An empty workspace; it grows to the problem on first use.
    pub fn new() -> Self {
        Self::default()
    }

    fn size(&mut self, n: usize, m: usize) {
        self.s.resize(n * m, 0.0);
        self.y.resize(n * m, 0.0);
        self.rho.resize(m, 0.0);
        self.alpha.resize(m, 0.0);
        for v in [
            &mut self.g,
            &mut self.d,
            &mut self.xt,
            &mut self.gt,
            &mut self.xl,
            &mut self.gl,
        ] {
            v.resize(n, 0.0);
        }
    }

    /// The gradient at the last point returned by [`minimize`].
    pub fn gradient(&self) -> &[f64] {
        &self.g
    }
}

/// Result of [`minimize`].
#[derive(Debug, Clone, PartialEq)]
pub struct LbfgsReport {
    /// Final value.
    pub f: f64,
    /// Iterations (line searches started).
    pub iterations: usize,
    /// Function evaluations.
    pub evaluations: usize,
    /// Infinity norm of the final gradient.
    pub grad_norm: f64,
    /// Value at the start and after every iteration.
    pub history: Vec<f64>,
    /// Why it stopped.
    pub reason: StopReason,
}

/// How a line search ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LineSearchStatus {
    /// The returned step satisfies the strong Wolfe conditions.
    StrongWolfe,
    /// Only sufficient decrease holds (the interval shrank to round-off or the budget ran out).
    Armijo,
    /// No step with sufficient decrease was found.
    Failed,
}

/// Result of [`line_search`]: the step, the value there and how it ended. The point and its gradient
/// are left in the workspace ([`LineSearch::point`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineSearchResult {
    /// Step length.
    pub alpha: f64,
    /// Value at `x + alpha d`.
    pub f: f64,
    /// Evaluations used.
    pub evaluations: usize,
    /// Outcome.
    pub status: LineSearchStatus,
}

/// Access to the accepted point of the last line search.
pub trait LineSearch {
    /// `(x + alpha d, gradient there)`.
    fn point(&self) -> (&[f64], &[f64]);
}

impl LineSearch for LbfgsWorkspace {
    fn point(&self) -> (&[f64], &[f64]) {
        (&self.xl, &self.gl)
    }
}

/// Minimiser of the cubic interpolating `(a, fa, da)` and `(b, fb, db)` (N&W eq. 3.59), safeguarded
/// into the middle 80 % of the interval; bisection when the cubic has no real minimiser.
fn cubic_step(a: f64, fa: f64, da: f64, b: f64, fb: f64, db: f64) -> f64 {
    let (lo, hi) = if a < b { (a, b) } else { (b, a) };
    let w = hi - lo;
    let d1 = da + db - 3.0 * (fa - fb) / (a - b);
    let disc = d1 * d1 - da * db;
    let mut t = f64::NAN;
    if disc >= 0.0 && disc.is_finite() {
        let d2 = (b - a).signum() * disc.sqrt();
        let den = db - da + 2.0 * d2;
        if den != 0.0 {
            t = b - (b - a) * (db + d2 - d1) / den;
        }
    }
    if !t.is_finite() || t < lo + 0.1 * w || t > hi - 0.1 * w {
        // Out of the safe region: clamp, or bisect when the interpolation is meaningless.
        if t.is_finite() {
            t.clamp(lo + 0.1 * w, hi - 0.1 * w)
        } else {
            0.5 * (lo + hi)
        }
    } else {
        t
    }
}

/// Strong-Wolfe line search along `d` from `x` (value `f0`, gradient `g0`), first trial `alpha0`.
/// On success the accepted point and its gradient are in `ws` ([`LineSearch::point`]).
#[allow(clippy::too_many_arguments)]
pub fn line_search<O: Objective + ?Sized>(
    obj: &mut O,
    x: &[f64],
    f0: f64,
    g0: &[f64],
    d: &[f64],
    alpha0: f64,
    opts: &LbfgsOptions,
    ws: &mut LbfgsWorkspace,
) -> LineSearchResult {
    let n = x.len();
    if ws.xt.len() != n {
        ws.size(n, opts.memory.max(1));
    }
    let dphi0 = dot(g0, d);
    let (c1, c2) = (opts.c1, opts.c2);
    let mut evals = 0usize;
    let mut eval = |alpha: f64, ws: &mut LbfgsWorkspace, evals: &mut usize| -> (f64, f64) {
        for i in 0..n {
            ws.xt[i] = x[i] + alpha * d[i];
        }
        *evals += 1;
        let f = obj.eval(&ws.xt, &mut ws.gt);
        let df = dot(&ws.gt, d);
        if f.is_finite() && df.is_finite() {
            (f, df)
        } else {
            (f64::INFINITY, f64::NAN)
        }
    };
    let keep = |ws: &mut LbfgsWorkspace| {
        ws.xl.copy_from_slice(&ws.xt);
        ws.gl.copy_from_slice(&ws.gt);
    };
    // A requested stop (crate::stop) ends the search without a step.
    let stopped = |evaluations: usize, f0: f64| LineSearchResult {
        alpha: 0.0,
        f: f0,
        evaluations,
        status: LineSearchStatus::Failed,
    };
    let armijo = |a: f64, f: f64| f <= f0 + c1 * a * dphi0;
    let curvature = |df: f64| df.abs() <= -c2 * dphi0;

    // Bracketing phase.
    let (mut a_prev, mut f_prev, mut d_prev) = (0.0, f0, dphi0);
    let mut a = alpha0;
    let (mut lo, mut flo, mut dlo, mut hi, mut fhi, mut dhi);
    let mut have_lo = false;
    loop {
        let (f, df) = eval(a, ws, &mut evals);
        if crate::stop::requested() {
            return stopped(evals, f0);
        }
        if !armijo(a, f) || (evals > 1 && f >= f_prev) {
            (lo, flo, dlo, hi, fhi, dhi) = (a_prev, f_prev, d_prev, a, f, df);
            break;
        }
        keep(ws);
        have_lo = true;
        if curvature(df) {
            return LineSearchResult {
                alpha: a,
                f,
                evaluations: evals,
                status: LineSearchStatus::StrongWolfe,
            };
        }
        if df >= 0.0 {
            (lo, flo, dlo, hi, fhi, dhi) = (a, f, df, a_prev, f_prev, d_prev);
            break;
        }
        if evals >= opts.max_linesearch {
            return LineSearchResult {
                alpha: a,
                f,
                evaluations: evals,
                status: LineSearchStatus::Armijo,
            };
        }
        // Extrapolate: the next trial lies three times the last increment further.
        let next = a + 3.0 * (a - a_prev);
        (a_prev, f_prev, d_prev) = (a, f, df);
        a = next;
    }

    // Zoom phase: lo always satisfies sufficient decrease and has the lowest value so far.
    loop {
        if crate::stop::requested() {
            return stopped(evals, f0);
        }
        if evals >= opts.max_linesearch
            || (hi - lo).abs() <= 4.0 * f64::EPSILON * lo.abs().max(hi.abs())
        {
            return if have_lo && lo > 0.0 {
                LineSearchResult {
                    alpha: lo,
                    f: flo,
                    evaluations: evals,
                    status: LineSearchStatus::Armijo,
                }
            } else {
                LineSearchResult {
                    alpha: 0.0,
                    f: f0,
                    evaluations: evals,
                    status: LineSearchStatus::Failed,
                }
            };
        }
        let a = if fhi.is_finite() && dhi.is_finite() {
            cubic_step(lo, flo, dlo, hi, fhi, dhi)
        } else {
            // Non-finite or unknown slope at hi: quadratic through (lo, flo, dlo) and (hi, fhi) if
            // fhi is finite, bisection otherwise.
            let w = hi - lo;
            let mut t = f64::NAN;
            if fhi.is_finite() {
                let den = 2.0 * (fhi - flo - dlo * w);
                if den > 0.0 {
                    t = lo - dlo * w * w / den;
                }
            }
            let (l, h) = if lo < hi { (lo, hi) } else { (hi, lo) };
            if t.is_finite() {
                t.clamp(l + 0.1 * (h - l), h - 0.1 * (h - l))
            } else {
                0.5 * (l + h)
            }
        };
        let (f, df) = eval(a, ws, &mut evals);
        if !armijo(a, f) || f >= flo {
            (hi, fhi, dhi) = (a, f, df);
        } else {
            keep(ws);
            have_lo = true;
            if curvature(df) {
                return LineSearchResult {
                    alpha: a,
                    f,
                    evaluations: evals,
                    status: LineSearchStatus::StrongWolfe,
                };
            }
            if df * (hi - lo) >= 0.0 {
                (hi, fhi, dhi) = (lo, flo, dlo);
            }
            (lo, flo, dlo) = (a, f, df);
        }
    }
}

/// Minimises `obj` from `x` (overwritten with the result) by L-BFGS with a strong-Wolfe line search.
///
/// `h0_diag`, when given, is the diagonal of the initial inverse-Hessian approximation `D`: the
/// first direction is `-D g`, and later iterations scale it as `gamma D` with
/// `gamma = s^T y / (y^T D y)` (preconditioned L-BFGS). Without it `D = I` and the first trial step
/// has unit length. Deterministic: no clocks, no randomness.
pub fn minimize<O: Objective + ?Sized>(
    obj: &mut O,
    x: &mut [f64],
    h0_diag: Option<&[f64]>,
    opts: &LbfgsOptions,
    ws: &mut LbfgsWorkspace,
) -> LbfgsReport {
    let n = x.len();
    let mem = opts.memory.max(1);
    ws.size(n, mem);
    let mut f = obj.eval(x, &mut ws.g);
    let mut evaluations = 1;
    let mut history = vec![f];
    let g0 = norm_inf(&ws.g);
    let mut gnorm = g0;
    let report = |f, iterations, evaluations, gnorm, history, reason| LbfgsReport {
        f,
        iterations,
        evaluations,
        grad_norm: gnorm,
        history,
        reason,
    };
    if !f.is_finite() || !gnorm.is_finite() {
        return report(
            f,
            0,
            evaluations,
            gnorm,
            history,
            StopReason::LineSearchFailed,
        );
    }
    if gnorm == 0.0 || gnorm <= opts.tol_grad_abs {
        return report(f, 0, evaluations, gnorm, history, StopReason::Gradient);
    }
    let hd = |i: usize| h0_diag.map_or(1.0, |h| h[i]);
    let (mut stored, mut head) = (0usize, 0usize); // pairs kept; next slot
    let mut gamma = 1.0;
    let mut iterations = 0;
    while iterations < opts.max_iter {
        if crate::stop::requested() {
            // The caller turns a requested stop into its error (see crate::stop).
            return report(
                f,
                iterations,
                evaluations,
                gnorm,
                history,
                StopReason::MaxIterations,
            );
        }
        iterations += 1;
        // Two-loop recursion: d = -H g.
        ws.d.copy_from_slice(&ws.g);
        for j in 0..stored {
            let slot = (head + mem - 1 - j) % mem;
            let s = &ws.s[slot * n..(slot + 1) * n];
            let y = &ws.y[slot * n..(slot + 1) * n];
            let a = ws.rho[slot] * dot(s, &ws.d);
            ws.alpha[slot] = a;
            for i in 0..n {
                ws.d[i] -= a * y[i];
            }
        }
        for i in 0..n {
            ws.d[i] *= gamma * hd(i);
        }
        for j in (0..stored).rev() {
            let slot = (head + mem - 1 - j) % mem;
            let s = &ws.s[slot * n..(slot + 1) * n];
            let y = &ws.y[slot * n..(slot + 1) * n];
            let b = ws.rho[slot] * dot(y, &ws.d);
            let a = ws.alpha[slot];
            for i in 0..n {
                ws.d[i] += (a - b) * s[i];
            }
        }
        ws.d.iter_mut().for_each(|v| *v = -*v);
        let mut dphi = dot(&ws.g, &ws.d);
        if !(dphi < 0.0 && dphi.is_finite()) {
            // Not a descent direction (round-off in the memory): restart from the scaled gradient.
            stored = 0;
            for i in 0..n {
                ws.d[i] = -gamma * hd(i) * ws.g[i];
            }
            dphi = dot(&ws.g, &ws.d);
            if !(dphi < 0.0 && dphi.is_finite()) {
                return report(
                    f,
                    iterations,
                    evaluations,
                    gnorm,
                    history,
                    StopReason::LineSearchFailed,
                );
            }
        }
        // The predicted decrease of the (quasi-)Newton step is below the cost tolerance: no line
        // search can resolve it against round-off in f.
        if stored > 0 && -dphi <= opts.tol_cost_rel * f.abs() {
            return report(
                f,
                iterations,
                evaluations,
                gnorm,
                history,
                StopReason::ExpectedReduction,
            );
        }
        let alpha0 = if stored == 0 && h0_diag.is_none() && iterations == 1 {
            1.0 / norm_inf(&ws.d).max(f64::MIN_POSITIVE)
        } else {
            1.0
        };
        let g_now = std::mem::take(&mut ws.g);
        let d_now = std::mem::take(&mut ws.d);
        let ls = line_search(obj, x, f, &g_now, &d_now, alpha0, opts, ws);
        ws.g = g_now;
        ws.d = d_now;
        evaluations += ls.evaluations;
        if ls.status == LineSearchStatus::Failed {
            if stored > 0 {
                // Retry once from the scaled gradient before giving up.
                stored = 0;
                continue;
            }
            return report(
                f,
                iterations,
                evaluations,
                gnorm,
                history,
                StopReason::LineSearchFailed,
            );
        }
        // Correction pair s = x_new - x, y = g_new - g, into the ring buffer.
        let slot = head;
        let mut sy = 0.0;
        let mut ydy = 0.0;
        {
            let s = &mut ws.s[slot * n..(slot + 1) * n];
            let y = &mut ws.y[slot * n..(slot + 1) * n];
            for i in 0..n {
                s[i] = ws.xl[i] - x[i];
                y[i] = ws.gl[i] - ws.g[i];
                sy += s[i] * y[i];
                ydy += y[i] * y[i] * hd(i);
            }
        }
        if sy > 0.0 && ydy > 0.0 && sy.is_finite() && ydy.is_finite() {
            ws.rho[slot] = 1.0 / sy;
            gamma = sy / ydy;
            head = (head + 1) % mem;
            stored = (stored + 1).min(mem);
        }
        x.copy_from_slice(&ws.xl);
        ws.g.copy_from_slice(&ws.gl);
        let f_prev = f;
        f = ls.f;
        history.push(f);
        gnorm = norm_inf(&ws.g);
        tracing::debug!(
            iteration = iterations,
            cost = f,
            step = ls.alpha,
            gradient_inf = gnorm,
            evaluations = ls.evaluations,
            "L-BFGS"
        );
        if gnorm <= opts.tol_grad_rel * g0 || gnorm <= opts.tol_grad_abs {
            return report(
                f,
                iterations,
                evaluations,
                gnorm,
                history,
                StopReason::Gradient,
            );
        }
        if f_prev - f <= opts.tol_cost_rel * f_prev.abs().max(f.abs()) {
            return report(
                f,
                iterations,
                evaluations,
                gnorm,
                history,
                StopReason::CostChange,
            );
        }
    }
    report(
        f,
        iterations,
        evaluations,
        gnorm,
        history,
        StopReason::MaxIterations,
    )
}
