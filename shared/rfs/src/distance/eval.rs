//! The pair loops: Gaussian self terms (ff), cross terms (fg, plain or in the log domain for
//! Cauchy-Schwarz), the log ("quadratic") term, with gradients and Hessian contributions.
//!
//! Notation: a pair term is `T = w_i w_j N(x_i; y_j, S)`, `q = d^T S^-1 d` with `d = x_i - y_j`,
//! `u = S^-1 d`. Then `dT/dx_i = -T u` and `d2T/dx_i2 = T (u u^T - S^-1)`.
#![allow(clippy::needless_range_loop)]

use super::grid::Grid;
use super::pairs::PairSrc;
use crate::linalg::fixed::Mat;

/// Pair terms whose squared Mahalanobis distance exceeds this are skipped: there
/// `exp(-q/2) = 4.2e-18` relative to the term's own peak `w_i w_j N(0; 0, S)` (itself at most the largest
/// possible term), and the gradient and Hessian factors `sqrt(q) exp(-q/2)` and `q exp(-q/2)` are below
/// `4e-16` relative.
pub const Q_CUT: f64 = 80.0;

/// Destination of Hessian contributions: nothing, per-component diagonal blocks (`n` row-major
/// `D x D` blocks) or the dense row-major `(n D) x (n D)` matrix.
pub(crate) enum Hess<'a> {
    None,
    Blocks(&'a mut [f64]),
    Dense(&'a mut [f64]),
}

impl Hess<'_> {
    #[inline(always)]
    fn wanted(&self) -> bool {
        !matches!(self, Hess::None)
    }

    /// Adds `c m` to block `(i, k)` (blocks mode keeps only `i == k`).
    #[inline(always)]
    pub(crate) fn add<const D: usize>(&mut self, n: usize, i: usize, k: usize, c: f64, m: &Mat<D>) {
        match self {
            Hess::None => {}
            Hess::Blocks(b) => {
                if i == k {
                    let blk = &mut b[i * D * D..(i + 1) * D * D];
                    for r in 0..D {
                        for s in 0..D {
                            blk[r * D + s] += c * m[r][s];
                        }
                    }
                }
            }
            Hess::Dense(h) => {
                let stride = n * D;
                for r in 0..D {
                    let row =
                        &mut h[(i * D + r) * stride + k * D..(i * D + r) * stride + k * D + D];
                    for s in 0..D {
                        row[s] += c * m[r][s];
                    }
                }
            }
        }
    }
}

/// One mixture as the kernels see it.
pub(crate) struct Side<'a, const D: usize> {
    pub w: &'a [f64],
    pub lnw: &'a [f64],
    pub x: &'a [[f64; D]],
}

#[inline(always)]
fn diff<const D: usize>(a: &[f64; D], b: &[f64; D]) -> ([f64; D], f64) {
    let mut d = [0.0; D];
    let mut d2 = 0.0;
    for r in 0..D {
        d[r] = a[r] - b[r];
        d2 += d[r] * d[r];
    }
    (d, d2)
}

/// `u u^T - P`.
#[inline(always)]
fn outer_minus<const D: usize>(u: &[f64; D], p: &Mat<D>) -> Mat<D> {
    let mut m = [[0.0; D]; D];
    for r in 0..D {
        for c in 0..D {
            m[r][c] = u[r] * u[c] - p[r][c];
        }
    }
    m
}

#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn ff_pair<const D: usize, P: PairSrc<D>>(
    p: &P,
    s: &Side<D>,
    i: usize,
    k: usize,
    coef: f64,
    q_cut: f64,
    sum: &mut f64,
    grad: &mut Option<&mut [[f64; D]]>,
    hess: &mut Hess,
) {
    let (delta, d2) = diff(&s.x[i], &s.x[k]);
    if p.beyond(i, k, d2, q_cut) {
        return;
    }
    let (q, lnc, w) = p.whiten(i, k, &delta, d2);
    if q > q_cut {
        return;
    }
    let t = s.w[i] * s.w[k] * (lnc - 0.5 * q).exp();
    *sum += t;
    if grad.is_none() && !hess.wanted() {
        return;
    }
    let u = p.u(&w);
    let c = 2.0 * coef * t;
    if let Some(g) = grad {
        for r in 0..D {
            g[i][r] -= c * u[r];
            g[k][r] += c * u[r];
        }
    }
    if hess.wanted() {
        let m = outer_minus(&u, &p.prec(i, k));
        let n = s.x.len();
        hess.add(n, i, i, c, &m);
        hess.add(n, k, k, c, &m);
        hess.add(n, i, k, -c, &m);
        hess.add(n, k, i, -c, &m);
    }
}

/// The off-diagonal part of `J = sum_{i,k} w_i w_k N(x_k; x_i, S_ik)` (the `i = k` terms are constant
/// and left to the caller); adds `coef` times its gradient and Hessian.
pub(crate) fn ff_pass<const D: usize, P: PairSrc<D>>(
    p: &P,
    s: &Side<D>,
    coef: f64,
    q_cut: f64,
    mut grad: Option<&mut [[f64; D]]>,
    hess: &mut Hess,
    grid: Option<&Grid>,
) -> f64 {
    let n = s.x.len();
    let mut sum = 0.0;
    match grid {
        Some(gr) => {
            for i in 0..n {
                gr.for_each_near(&s.x[i], |k| {
                    if k > i {
                        ff_pair(p, s, i, k, coef, q_cut, &mut sum, &mut grad, hess);
                    }
                });
            }
        }
        None => {
            for i in 0..n {
                for k in i + 1..n {
                    ff_pair(p, s, i, k, coef, q_cut, &mut sum, &mut grad, hess);
                }
            }
        }
    }
    2.0 * sum
}

/// Cross-pass flavours.
pub(crate) const PLAIN: u8 = 0;
/// Plain Gaussian cross terms plus the general log term over every pair.
pub(crate) const WITH_LOG: u8 = 1;

#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn fg_pair<const D: usize, P: PairSrc<D>, const MODE: u8>(
    p: &P,
    f: &Side<D>,
    g: &Side<D>,
    i: usize,
    j: usize,
    coef: f64,
    coef_log: f64,
    q_cut: f64,
    acc: &mut (f64, f64),
    gi: &mut [f64; D],
    want_grad: bool,
    hess: &mut Hess,
) {
    let (delta, d2) = diff(&f.x[i], &g.x[j]);
    if MODE == PLAIN && p.beyond(i, j, d2, q_cut) {
        return;
    }
    let (q, lnc, w) = p.whiten(i, j, &delta, d2);
    let wij = f.w[i] * g.w[j];
    if MODE == WITH_LOG {
        acc.1 += wij * (0.5 * q - lnc);
        if want_grad {
            let u = p.u(&w);
            for r in 0..D {
                gi[r] += coef_log * wij * u[r];
            }
        }
    }
    if q > q_cut {
        return;
    }
    let t = wij * (lnc - 0.5 * q).exp();
    acc.0 += t;
    if !want_grad && !hess.wanted() {
        return;
    }
    let u = p.u(&w);
    if want_grad {
        for r in 0..D {
            gi[r] -= coef * t * u[r];
        }
    }
    if hess.wanted() {
        let m = outer_minus(&u, &p.prec(i, j));
        hess.add(f.x.len(), i, i, coef * t, &m);
    }
}

/// `J_fg = sum_{i,j} w_i w_j N(y_j; x_i, S_ij)` and, with [`WITH_LOG`], the log term
/// `sum w_i w_j (-ln N)`; returns `(J_fg, log term)`. Adds `coef` times the gradient and Hessian of
/// `J_fg` and `coef_log` times the gradient of the log term (its Hessian is constant, added elsewhere).
#[allow(clippy::too_many_arguments)]
pub(crate) fn fg_pass<const D: usize, P: PairSrc<D>, const MODE: u8>(
    p: &P,
    f: &Side<D>,
    g: &Side<D>,
    coef: f64,
    coef_log: f64,
    q_cut: f64,
    mut grad: Option<&mut [[f64; D]]>,
    hess: &mut Hess,
    grid: Option<&Grid>,
) -> (f64, f64) {
    let mut acc = (0.0, 0.0);
    let want_grad = grad.is_some();
    for i in 0..f.x.len() {
        let mut gi = [0.0; D];
        match grid {
            Some(gr) if MODE == PLAIN => gr.for_each_near(&f.x[i], |j| {
                fg_pair::<D, P, MODE>(
                    p, f, g, i, j, coef, coef_log, q_cut, &mut acc, &mut gi, want_grad, hess,
                )
            }),
            _ => {
                for j in 0..g.x.len() {
                    fg_pair::<D, P, MODE>(
                        p, f, g, i, j, coef, coef_log, q_cut, &mut acc, &mut gi, want_grad, hess,
                    );
                }
            }
        }
        if let Some(gr) = grad.as_deref_mut() {
            for r in 0..D {
                gr[i][r] += gi[r];
            }
        }
    }
    acc
}

/// Cauchy-Schwarz cross term in the log domain: returns `(M, B)` with `J_fg = e^M B`, so that far
/// mixtures neither underflow nor lose their gradient. Terms more than `e^(-q_cut/2)` below their
/// row's largest term are skipped. Writes (overwrites) the gradient of `B` into `grad` and adds its Hessian
/// blocks into `blocks`, both in the same `e^-M` scale; `row_max` (length `n_f`) is scratch.
pub(crate) fn fg_log_domain<const D: usize, P: PairSrc<D>>(
    p: &P,
    f: &Side<D>,
    g: &Side<D>,
    mut grad: Option<&mut [[f64; D]]>,
    mut blocks: Option<&mut [f64]>,
    row_max: &mut [f64],
    q_cut: f64,
) -> (f64, f64) {
    let ln_cut = 0.5 * q_cut;
    let (mut big_m, mut big_s) = (f64::NEG_INFINITY, 0.0);
    let mut nan = false;
    let dd = D * D;
    for i in 0..f.x.len() {
        let (mut m, mut s) = (f64::NEG_INFINITY, 0.0);
        let mut gi = [0.0; D];
        let mut hi = [[0.0; D]; D];
        for j in 0..g.x.len() {
            let (delta, d2) = diff(&f.x[i], &g.x[j]);
            let (q, lnc, w) = p.whiten(i, j, &delta, d2);
            let lt = f.lnw[i] + g.lnw[j] + lnc - 0.5 * q;
            if lt.is_nan() || lt <= m - ln_cut {
                nan |= lt.is_nan();
                continue;
            }
            if lt > m {
                let r = (m - lt).exp();
                s *= r;
                gi.iter_mut().for_each(|v| *v *= r);
                hi.iter_mut().flatten().for_each(|v| *v *= r);
                m = lt;
            }
            let t = (lt - m).exp();
            s += t;
            if grad.is_some() || blocks.is_some() {
                let u = p.u(&w);
                for r in 0..D {
                    gi[r] -= t * u[r];
                }
                if blocks.is_some() {
                    let mm = outer_minus(&u, &p.prec(i, j));
                    for r in 0..D {
                        for c in 0..D {
                            hi[r][c] += t * mm[r][c];
                        }
                    }
                }
            }
        }
        row_max[i] = m;
        if m > big_m {
            big_s = big_s * (big_m - m).exp() + s;
            big_m = m;
        } else if m > f64::NEG_INFINITY {
            big_s += s * (m - big_m).exp();
        }
        if let Some(gr) = grad.as_deref_mut() {
            gr[i] = gi;
        }
        if let Some(b) = blocks.as_deref_mut() {
            for r in 0..D {
                for c in 0..D {
                    b[i * dd + r * D + c] += hi[r][c];
                }
            }
        }
    }
    if nan {
        return (f64::NAN, f64::NAN);
    }
    if big_m == f64::NEG_INFINITY {
        return (big_m, 0.0);
    }
    for (i, &m) in row_max.iter().enumerate().take(f.x.len()) {
        let r = (m - big_m).exp();
        if let Some(gr) = grad.as_deref_mut() {
            gr[i].iter_mut().for_each(|v| *v *= r);
        }
        if let Some(b) = blocks.as_deref_mut() {
            b[i * dd..(i + 1) * dd].iter_mut().for_each(|v| *v *= r);
        }
    }
    (big_m, big_s)
}

/// The mean-dependent part of the log term when `S_ij` depends on `i` only:
/// `sum_i w_i B 0.5 (x_i - mu)^T S_i^-1 (x_i - mu)` with `B = sum_j w_j` and `mu` the weighted centroid
/// of the targets (the scatter part is constant). Adds `coef` times its gradient.
pub(crate) fn log_collapsed<const D: usize, P: PairSrc<D>>(
    p: &P,
    f: &Side<D>,
    mu: &[f64; D],
    b_sum: f64,
    coef: f64,
    grad: Option<&mut [[f64; D]]>,
) -> f64 {
    let mut v = 0.0;
    match grad {
        Some(gr) => {
            for i in 0..f.x.len() {
                let (delta, d2) = diff(&f.x[i], mu);
                let (q, _, w) = p.whiten(i, 0, &delta, d2);
                let c = f.w[i] * b_sum;
                v += 0.5 * c * q;
                let u = p.u(&w);
                for r in 0..D {
                    gr[i][r] += coef * c * u[r];
                }
            }
        }
        None => {
            for i in 0..f.x.len() {
                let (delta, d2) = diff(&f.x[i], mu);
                let (q, _, _) = p.whiten(i, 0, &delta, d2);
                v += 0.5 * f.w[i] * b_sum * q;
            }
        }
    }
    v
}
