//! One step of the iLQR backward pass (the Riccati recursion of the paper's Appendix A) for one
//! group of components, and the per-component backward pass of [`super::HessianMode::Blocks`].
//!
//! With block-diagonal dynamics and per-component Hessian blocks the value function never couples
//! two components, so the backward pass splits into `n` recursions of size `nx`: they run in
//! parallel (rayon), each writes only its own gains, and the expected reductions are summed
//! afterwards in the sequential order (step `T - 1` down to 0, component 0 up), so the result is the
//! same bit for bit on any number of threads.

use crate::linalg::fixed::{cholesky_by, mul, mul_at};
use crate::linalg::slice::{cholesky_in_place, cholesky_solve_in_place, dot};
use crate::linalg::with_dim;
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};

/// The model and weights one step reads: `A` (`nx x nx`), `B` (`nx x nu`), `R + R^T`, `B^T B`,
/// `B^T A`, all row-major, for one component.
#[derive(Clone, Copy)]
pub struct StepModel<'a> {
    pub a: &'a [f64],
    pub b: &'a [f64],
    pub r2: &'a [f64],
    pub btb: &'a [f64],
    pub bta: &'a [f64],
    pub nx: usize,
    pub nu: usize,
}

/// Scratch of one group step (`group` components: `gn = group nx`, `gm = group nu`).
#[derive(Debug, Clone, Default)]
pub struct Scratch {
    qx: Vec<f64>,
    qu: Vec<f64>,
    quu: Vec<f64>,
    lreg: Vec<f64>,
    qux: Vec<f64>,
    quxr: Vec<f64>,
    qxx: Vec<f64>,
    w: Vec<f64>,
    y: Vec<f64>,
    gm: Vec<f64>,
    h: Vec<f64>,
}

impl Scratch {
    pub fn sized(group: usize, nx: usize, nu: usize) -> Self {
        let mut s = Self::default();
        s.size(group, nx, nu);
        s
    }

    pub fn size(&mut self, group: usize, nx: usize, nu: usize) {
        let (gn, gm) = (group * nx, group * nu);
        self.qx.resize(gn, 0.0);
        self.qu.resize(gm, 0.0);
        self.quu.resize(gm * gm, 0.0);
        self.lreg.resize(gm * gm, 0.0);
        self.qux.resize(gm * gn, 0.0);
        self.quxr.resize(gm * gn, 0.0);
        self.qxx.resize(gn * gn, 0.0);
        self.w.resize(gn * gm, 0.0);
        self.y.resize(gn * gn, 0.0);
        self.gm.resize(gm * gn, 0.0);
        self.h.resize(gm, 0.0);
    }
}

/// `t + sum_q mat[q][c] v_q`: column `c` of the row-major `mat` (`m` columns) against `v`, added
/// to `t` in order of `q` (the run digests depend on the order). `B^T v`, `A^T v` and the rows of
/// `B^T W`, `A^T Y` of the backward step are all this.
#[inline(always)]
fn add_column_dot(
    mut t: f64,
    mat: &[f64],
    m: usize,
    c: usize,
    v: impl Iterator<Item = f64>,
) -> f64 {
    for (q, vq) in v.enumerate() {
        t += mat[q * m + c] * vq;
    }
    t
}

/// Column `col` of the `nx` rows from `row0` of the row-major `m` with rows of length `w`.
#[inline(always)]
fn column(
    m: &[f64],
    row0: usize,
    nx: usize,
    w: usize,
    col: usize,
) -> impl Iterator<Item = f64> + '_ {
    (0..nx).map(move |q| m[(row0 + q) * w + col])
}

/// One backward step for a group of `group` consecutive components with regularisation `mu`:
/// from `V_x'`, `V_xx'` (`vx`, `vxx`, overwritten with `V_x`, `V_xx`) and the group's controls `uk`,
/// writes the gains `kblk` (`gm x gn`) and feedforward `kf` (`gm`). Returns the step's terms of the
/// expected reduction `(k^T Q_u, 0.5 k^T Q_uu k)`, or `None` when `Q~_uu` is not positive definite.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn step_group(
    md: StepModel,
    group: usize,
    mu: f64,
    uk: &[f64],
    vx: &mut [f64],
    vxx: &mut [f64],
    kblk: &mut [f64],
    kf: &mut [f64],
    s: &mut Scratch,
) -> Option<(f64, f64)> {
    let StepModel {
        a,
        b,
        r2,
        btb,
        bta,
        nx,
        nu,
    } = md;
    let (gn, gmu) = (group * nx, group * nu);
    // W = V_xx' B and Y = V_xx' A, block by block (block-diagonal A, B).
    for r in 0..gn {
        let vr = &vxx[r * gn..(r + 1) * gn];
        for jj in 0..group {
            let vb = &vr[jj * nx..(jj + 1) * nx];
            for c in 0..nu {
                s.w[r * gmu + jj * nu + c] = add_column_dot(0.0, b, nu, c, vb.iter().copied());
            }
            for c in 0..nx {
                s.y[r * gn + jj * nx + c] = add_column_dot(0.0, a, nx, c, vb.iter().copied());
            }
        }
    }
    for ii in 0..group {
        let vi = &vx[ii * nx..(ii + 1) * nx];
        for c in 0..nu {
            let mut t = 0.0;
            for e in 0..nu {
                t += r2[c * nu + e] * uk[ii * nu + e];
            }
            s.qu[ii * nu + c] = add_column_dot(t, b, nu, c, vi.iter().copied());
        }
        for c in 0..nx {
            s.qx[ii * nx + c] = add_column_dot(0.0, a, nx, c, vi.iter().copied());
        }
        // Rows of Q_uu, Q_ux (B^T times rows of W, Y) and Q_xx (A^T times rows of Y).
        let rows = |m, w, col| column(m, ii * nx, nx, w, col);
        for c in 0..nu {
            let row = ii * nu + c;
            for col in 0..gmu {
                s.quu[row * gmu + col] = add_column_dot(0.0, b, nu, c, rows(&s.w, gmu, col));
            }
            for col in 0..gn {
                s.qux[row * gn + col] = add_column_dot(0.0, b, nu, c, rows(&s.y, gn, col));
            }
            for e in 0..nu {
                s.quu[row * gmu + ii * nu + e] += r2[c * nu + e];
            }
        }
        for c in 0..nx {
            let row = ii * nx + c;
            for col in 0..gn {
                s.qxx[row * gn + col] = add_column_dot(0.0, a, nx, c, rows(&s.y, gn, col));
            }
        }
    }
    // Symmetrise Q_uu against round-off, then regularise: mu B^T B, mu B^T A on the diagonal
    // blocks.
    for r in 0..gmu {
        for c in 0..r {
            let v = 0.5 * (s.quu[r * gmu + c] + s.quu[c * gmu + r]);
            s.quu[r * gmu + c] = v;
            s.quu[c * gmu + r] = v;
        }
    }
    s.lreg.copy_from_slice(&s.quu);
    s.quxr.copy_from_slice(&s.qux);
    if mu != 0.0 {
        for ii in 0..group {
            for c in 0..nu {
                let row = ii * nu + c;
                for e in 0..nu {
                    s.lreg[row * gmu + ii * nu + e] += mu * btb[c * nu + e];
                }
                for e in 0..nx {
                    s.quxr[row * gn + ii * nx + e] += mu * bta[c * nx + e];
                }
            }
        }
    }
    if !cholesky_in_place(&mut s.lreg, gmu) {
        return None;
    }
    // K = -Q~_uu^-1 Q~_ux, k = -Q~_uu^-1 Q_u.
    kblk.copy_from_slice(&s.quxr);
    cholesky_solve_in_place(&s.lreg, gmu, kblk, gn);
    kblk.iter_mut().for_each(|v| *v = -*v);
    kf.copy_from_slice(&s.qu);
    cholesky_solve_in_place(&s.lreg, gmu, kf, 1);
    kf.iter_mut().for_each(|v| *v = -*v);
    // h = Q_uu k + Q_u, G = Q_uu K + Q_ux.
    for r in 0..gmu {
        let qr = &s.quu[r * gmu..(r + 1) * gmu];
        s.h[r] = dot(qr, kf) + s.qu[r];
        for col in 0..gn {
            let mut t = s.qux[r * gn + col];
            for (c, qrc) in qr.iter().enumerate() {
                t += qrc * kblk[c * gn + col];
            }
            s.gm[r * gn + col] = t;
        }
    }
    let dv = (dot(kf, &s.qu), 0.5 * (dot(kf, &s.h) - dot(kf, &s.qu)));
    // V_x = Q_x + K^T h + Q_ux^T k; V_xx = Q_xx + K^T G + Q_ux^T K (symmetrised).
    for r in 0..gn {
        let mut t = s.qx[r];
        for c in 0..gmu {
            t += kblk[c * gn + r] * s.h[c] + s.qux[c * gn + r] * kf[c];
        }
        vx[r] = t;
    }
    for r in 0..gn {
        for col in 0..gn {
            let mut t = s.qxx[r * gn + col];
            for c in 0..gmu {
                t += kblk[c * gn + r] * s.gm[c * gn + col] + s.qux[c * gn + r] * kblk[c * gn + col];
            }
            s.y[r * gn + col] = t;
        }
    }
    for r in 0..gn {
        for col in 0..gn {
            vxx[r * gn + col] = 0.5 * (s.y[r * gn + col] + s.y[col * gn + r]);
        }
    }
    Some(dv)
}

/// The [`StepModel`] of one component as fixed-size arrays (`NX x NX` `A`, `NX x NU` `B`, ...).
struct FixedModel<const NX: usize, const NU: usize> {
    a: [[f64; NX]; NX],
    b: [[f64; NU]; NX],
    r2: [[f64; NU]; NU],
    btb: [[f64; NU]; NU],
    bta: [[f64; NX]; NU],
}

impl<const NX: usize, const NU: usize> FixedModel<NX, NU> {
    fn new(md: &StepModel) -> Self {
        Self {
            a: std::array::from_fn(|r| std::array::from_fn(|c| md.a[r * NX + c])),
            b: std::array::from_fn(|r| std::array::from_fn(|c| md.b[r * NU + c])),
            r2: std::array::from_fn(|r| std::array::from_fn(|c| md.r2[r * NU + c])),
            btb: std::array::from_fn(|r| std::array::from_fn(|c| md.btb[r * NU + c])),
            bta: std::array::from_fn(|r| std::array::from_fn(|c| md.bta[r * NX + c])),
        }
    }
}

/// [`step_group`] for one component with `nx = NX`, `nu = NU` known at compile time: the same
/// equations in the same operation order (so the same results bit for bit, tested), on stack
/// arrays instead of the scratch vectors, so that the loops unroll and nothing is bounds-checked.
#[inline(always)]
fn step_fixed<const NX: usize, const NU: usize>(
    m: &FixedModel<NX, NU>,
    mu: f64,
    uk: &[f64],
    vx: &mut [f64; NX],
    vxx: &mut [[f64; NX]; NX],
    kblk: &mut [[f64; NX]; NU],
    kf: &mut [f64; NU],
) -> Option<(f64, f64)> {
    let (a, b, r2) = (&m.a, &m.b, &m.r2);
    // W = V_xx' B and Y = V_xx' A.
    let w = mul(vxx, b);
    let mut y = mul(vxx, a);
    let mut qu = [0.0; NU];
    for c in 0..NU {
        let mut t = 0.0;
        for e in 0..NU {
            t += r2[c][e] * uk[e];
        }
        for q in 0..NX {
            t += b[q][c] * vx[q];
        }
        qu[c] = t;
    }
    let mut qx = [0.0; NX];
    for c in 0..NX {
        let mut t = 0.0;
        for q in 0..NX {
            t += a[q][c] * vx[q];
        }
        qx[c] = t;
    }
    // Q_uu = B^T W + R + R^T, Q_ux = B^T Y, Q_xx = A^T Y.
    let mut quu = mul_at(b, &w);
    for c in 0..NU {
        for e in 0..NU {
            quu[c][e] += r2[c][e];
        }
    }
    let qux = mul_at(b, &y);
    let qxx = mul_at(a, &y);
    for r in 0..NU {
        for c in 0..r {
            let v = 0.5 * (quu[r][c] + quu[c][r]);
            quu[r][c] = v;
            quu[c][r] = v;
        }
    }
    let mut lreg = quu;
    let mut quxr = qux;
    if mu != 0.0 {
        for c in 0..NU {
            for e in 0..NU {
                lreg[c][e] += mu * m.btb[c][e];
            }
            for e in 0..NX {
                quxr[c][e] += mu * m.bta[c][e];
            }
        }
    }
    // The acceptance of `cholesky_in_place`: a pivot finite, positive and above `nu eps` times
    // its diagonal entry.
    let tol = NU.max(1) as f64 * f64::EPSILON;
    let l = cholesky_by(&lreg, |j, d| {
        d.is_finite() && d > tol * lreg[j][j].abs() && d > 0.0
    })?;
    // K = -Q~_uu^-1 Q~_ux, k = -Q~_uu^-1 Q_u (the solves of `cholesky_solve_in_place`).
    *kblk = quxr;
    *kf = qu;
    for i in 0..NU {
        let lii = l[i][i];
        for k in 0..i {
            let lik = l[i][k];
            if lik != 0.0 {
                for c in 0..NX {
                    kblk[i][c] -= lik * kblk[k][c];
                }
                kf[i] -= lik * kf[k];
            }
        }
        for c in 0..NX {
            kblk[i][c] /= lii;
        }
        kf[i] /= lii;
    }
    for i in (0..NU).rev() {
        let lii = l[i][i];
        for k in (i + 1)..NU {
            let lki = l[k][i];
            if lki != 0.0 {
                for c in 0..NX {
                    kblk[i][c] -= lki * kblk[k][c];
                }
                kf[i] -= lki * kf[k];
            }
        }
        for c in 0..NX {
            kblk[i][c] /= lii;
        }
        kf[i] /= lii;
    }
    kblk.iter_mut().flatten().for_each(|v| *v = -*v);
    kf.iter_mut().for_each(|v| *v = -*v);
    // h = Q_uu k + Q_u, G = Q_uu K + Q_ux.
    let mut h = [0.0; NU];
    let mut g = [[0.0; NX]; NU];
    for r in 0..NU {
        h[r] = dot(&quu[r], &kf[..]) + qu[r];
        for col in 0..NX {
            let mut t = qux[r][col];
            for c in 0..NU {
                t += quu[r][c] * kblk[c][col];
            }
            g[r][col] = t;
        }
    }
    let dv = (dot(kf, &qu), 0.5 * (dot(kf, &h) - dot(kf, &qu)));
    // V_x = Q_x + K^T h + Q_ux^T k; V_xx = Q_xx + K^T G + Q_ux^T K (symmetrised).
    for r in 0..NX {
        let mut t = qx[r];
        for c in 0..NU {
            t += kblk[c][r] * h[c] + qux[c][r] * kf[c];
        }
        vx[r] = t;
    }
    for r in 0..NX {
        for col in 0..NX {
            let mut t = qxx[r][col];
            for c in 0..NU {
                t += kblk[c][r] * g[c][col] + qux[c][r] * kblk[c][col];
            }
            y[r][col] = t;
        }
    }
    for r in 0..NX {
        for col in 0..NX {
            vxx[r][col] = 0.5 * (y[r][col] + y[col][r]);
        }
    }
    Some(dv)
}

/// Per-component outputs of [`backward_blocks`], component-major (`t` steps each).
#[derive(Debug, Clone, Default)]
pub struct BlockOut {
    /// Gains, `n * t * nu * nx`.
    pub k: Vec<f64>,
    /// Feedforward, `n * t * nu`.
    pub kf: Vec<f64>,
    /// Expected-reduction terms, `n * t * 2`.
    pub dv: Vec<f64>,
    /// Per component: whether every step factored.
    pub ok: Vec<bool>,
}

/// Components per rayon task in the per-component backward pass.
const BLOCKS_PER_TASK: usize = 16;

/// The per-component backward pass with regularisation `mu`: position gradients `grads`
/// (`t * n * d`) and Hessian blocks `hess` (`t * n * d * d`) of every step's cost, the plan `u`
/// (`t * n * nu`). Fills `out` (component-major) and returns whether every component factored.
#[allow(clippy::too_many_arguments)]
pub fn backward_blocks(
    md: StepModel,
    pidx: &[usize],
    n: usize,
    t: usize,
    mu: f64,
    u: &[f64],
    grads: &[f64],
    hess: &[f64],
    out: &mut BlockOut,
) -> bool {
    // The common models with their sizes as constants: the same code, unrolled.
    with_dim!(
        (md.nx, md.nu),
        [(6, 3), (4, 2)],
        blocks_runtime(md, pidx, n, t, mu, u, grads, hess, out),
        (NX, NU) => blocks_fixed::<NX, NU>(md, pidx, n, t, mu, u, grads, hess, out)
    )
}

/// The common driver of the per-component backward passes: sizes `out`, runs `body(scratch, i,
/// gains, feedforward, dv)` for every component `i` in parallel (`init` makes a thread's scratch)
/// and records its verdict; once one component fails (or a stop is requested) the others are
/// skipped, as the pass is void.
fn per_component<S>(
    nx: usize,
    nu: usize,
    n: usize,
    t: usize,
    out: &mut BlockOut,
    init: impl Fn() -> S + Sync + Send,
    body: impl Fn(&mut S, usize, &mut [f64], &mut [f64], &mut [f64]) -> bool + Sync + Send,
) -> bool {
    let (kn, fn_) = (t * nu * nx, t * nu);
    out.k.resize(n * kn, 0.0);
    out.kf.resize(n * fn_, 0.0);
    out.dv.resize(n * t * 2, 0.0);
    out.ok.resize(n, false);
    let failed = AtomicBool::new(false);
    out.k
        .par_chunks_mut(kn)
        .zip(out.kf.par_chunks_mut(fn_))
        .zip(out.dv.par_chunks_mut(t * 2))
        .zip(out.ok.par_iter_mut())
        .enumerate()
        .with_min_len(BLOCKS_PER_TASK)
        .for_each_init(init, |s, (i, (((kb, fb), dvb), ok))| {
            if failed.load(Ordering::Relaxed) || crate::stop::requested() {
                *ok = false;
                failed.store(true, Ordering::Relaxed);
                return;
            }
            *ok = body(s, i, kb, fb, dvb);
            if !*ok {
                failed.store(true, Ordering::Relaxed);
            }
        });
    out.ok.iter().all(|&v| v)
}

/// [`backward_blocks`] for any `nx`, `nu` (read from `md`), on [`step_group`].
#[allow(clippy::too_many_arguments)]
fn blocks_runtime(
    md: StepModel,
    pidx: &[usize],
    n: usize,
    t: usize,
    mu: f64,
    u: &[f64],
    grads: &[f64],
    hess: &[f64],
    out: &mut BlockOut,
) -> bool {
    let (nx, nu, d) = (md.nx, md.nu, pidx.len());
    let add_cost = |k: usize, i: usize, vx: &mut [f64], vxx: &mut [f64]| {
        for (a, &pa) in pidx.iter().enumerate() {
            vx[pa] += grads[k * n * d + i * d + a];
        }
        let h = &hess[(k * n + i) * d * d..(k * n + i + 1) * d * d];
        for (a, &pa) in pidx.iter().enumerate() {
            for (bb, &pb) in pidx.iter().enumerate() {
                vxx[pa * nx + pb] += h[a * d + bb];
            }
        }
    };
    per_component(
        nx,
        nu,
        n,
        t,
        out,
        || (Scratch::sized(1, nx, nu), vec![0.0; nx], vec![0.0; nx * nx]),
        |(s, vx, vxx), i, kb, fb, dvb| {
            vx.iter_mut().for_each(|v| *v = 0.0);
            vxx.iter_mut().for_each(|v| *v = 0.0);
            add_cost(t - 1, i, vx, vxx);
            for k in (0..t).rev() {
                let uk = &u[k * n * nu + i * nu..k * n * nu + (i + 1) * nu];
                let kblk = &mut kb[k * nu * nx..(k + 1) * nu * nx];
                let kf = &mut fb[k * nu..(k + 1) * nu];
                let Some((a, b)) = step_group(md, 1, mu, uk, vx, vxx, kblk, kf, s) else {
                    return false;
                };
                dvb[2 * k] = a;
                dvb[2 * k + 1] = b;
                if k >= 1 {
                    add_cost(k - 1, i, vx, vxx);
                }
            }
            true
        },
    )
}

/// [`backward_blocks`] with `nx = NX`, `nu = NU` known at compile time, on [`step_fixed`]: the
/// same results as [`blocks_runtime`] bit for bit.
#[allow(clippy::too_many_arguments)]
fn blocks_fixed<const NX: usize, const NU: usize>(
    md: StepModel,
    pidx: &[usize],
    n: usize,
    t: usize,
    mu: f64,
    u: &[f64],
    grads: &[f64],
    hess: &[f64],
    out: &mut BlockOut,
) -> bool {
    let d = pidx.len();
    let m = FixedModel::<NX, NU>::new(&md);
    let add_cost = |k: usize, i: usize, vx: &mut [f64; NX], vxx: &mut [[f64; NX]; NX]| {
        let g = &grads[k * n * d + i * d..k * n * d + (i + 1) * d];
        for (a, &pa) in pidx.iter().enumerate() {
            vx[pa] += g[a];
        }
        let h = &hess[(k * n + i) * d * d..(k * n + i + 1) * d * d];
        for (a, &pa) in pidx.iter().enumerate() {
            for (bb, &pb) in pidx.iter().enumerate() {
                vxx[pa][pb] += h[a * d + bb];
            }
        }
    };
    per_component(
        NX,
        NU,
        n,
        t,
        out,
        || (),
        |_, i, kb, fb, dvb| {
            let mut vx = [0.0; NX];
            let mut vxx = [[0.0; NX]; NX];
            let mut kblk = [[0.0; NX]; NU];
            let mut kf = [0.0; NU];
            add_cost(t - 1, i, &mut vx, &mut vxx);
            for k in (0..t).rev() {
                let uk = &u[k * n * NU + i * NU..k * n * NU + (i + 1) * NU];
                let Some((a, b)) = step_fixed(&m, mu, uk, &mut vx, &mut vxx, &mut kblk, &mut kf)
                else {
                    return false;
                };
                for (dst, src) in kb[k * NU * NX..(k + 1) * NU * NX]
                    .chunks_exact_mut(NX)
                    .zip(&kblk)
                {
                    dst.copy_from_slice(src);
                }
                fb[k * NU..(k + 1) * NU].copy_from_slice(&kf);
                dvb[2 * k] = a;
                dvb[2 * k + 1] = b;
                if k >= 1 {
                    add_cost(k - 1, i, &mut vx, &mut vxx);
                }
            }
            true
        },
    )
}

/// Coupled groups at least this large (`group * nx` states) take [`step_dense`]: blocked
/// matrix products instead of the scalar loops of [`step_group`], which stay for the paper's
/// small Cases (their results unchanged bit for bit).
pub const DENSE_GEMM_MIN: usize = 64;

/// [`step_group`] for one large coupled group (the dense Hessian), with the same inputs, outputs
/// and equations, on nalgebra matrices: the products with the block-diagonal `A` and `B` go block
/// by block, the `gm x gm x gn` and `gn x gm x gn` products through nalgebra's blocked GEMM.
/// Rounding differs from [`step_group`] (another summation order), not the algorithm.
#[allow(clippy::too_many_arguments)]
pub fn step_dense(
    md: StepModel,
    group: usize,
    mu: f64,
    uk: &[f64],
    vx: &mut [f64],
    vxx: &mut [f64],
    kblk: &mut [f64],
    kf: &mut [f64],
) -> Option<(f64, f64)> {
    use nalgebra::{DMatrix, DVector};
    let StepModel {
        a,
        b,
        r2,
        btb,
        bta,
        nx,
        nu,
    } = md;
    let (gn, gmu) = (group * nx, group * nu);
    let am = DMatrix::from_row_slice(nx, nx, a);
    let bm = DMatrix::from_row_slice(nx, nu, b);
    let r2m = DMatrix::from_row_slice(nu, nu, r2);
    // V_xx' is symmetric: its row-major buffer is its column-major one.
    let v = DMatrix::from_column_slice(gn, gn, vxx);
    let vxv = DVector::from_column_slice(vx);
    // W = V B_d (gn x gm), Y = V A_d (gn x gn), block column by block column.
    let mut w = DMatrix::zeros(gn, gmu);
    let mut y = DMatrix::zeros(gn, gn);
    for j in 0..group {
        let vc = v.columns(j * nx, nx);
        w.columns_mut(j * nu, nu).copy_from(&(vc * &bm));
        y.columns_mut(j * nx, nx).copy_from(&(vc * &am));
    }
    // Q_uu = B_d^T W + blockdiag(R + R^T), Q_ux = B_d^T Y, Q_xx = A_d^T Y, by block rows.
    let bt = bm.transpose();
    let at = am.transpose();
    let mut quu = DMatrix::zeros(gmu, gmu);
    let mut qux = DMatrix::zeros(gmu, gn);
    let mut qxx = DMatrix::zeros(gn, gn);
    let mut qu = DVector::zeros(gmu);
    let mut qx = DVector::zeros(gn);
    for i in 0..group {
        quu.rows_mut(i * nu, nu)
            .copy_from(&(&bt * w.rows(i * nx, nx)));
        qux.rows_mut(i * nu, nu)
            .copy_from(&(&bt * y.rows(i * nx, nx)));
        qxx.rows_mut(i * nx, nx)
            .copy_from(&(&at * y.rows(i * nx, nx)));
        let vi = vxv.rows(i * nx, nx);
        let ui = DVector::from_column_slice(&uk[i * nu..(i + 1) * nu]);
        qu.rows_mut(i * nu, nu).copy_from(&(&r2m * &ui + &bt * vi));
        qx.rows_mut(i * nx, nx).copy_from(&(&at * vi));
        let mut blk = quu.view_mut((i * nu, i * nu), (nu, nu));
        blk += &r2m;
    }
    let quu = (&quu + quu.transpose()) * 0.5;
    // Regularised Q~_uu and Q~_ux.
    let mut lreg = quu.clone();
    let mut quxr = qux.clone();
    if mu != 0.0 {
        for i in 0..group {
            for c in 0..nu {
                for e in 0..nu {
                    lreg[(i * nu + c, i * nu + e)] += mu * btb[c * nu + e];
                }
                for e in 0..nx {
                    quxr[(i * nu + c, i * nx + e)] += mu * bta[c * nx + e];
                }
            }
        }
    }
    // The same acceptance as the solvers' own Cholesky: every pivot finite and above
    // `gm eps` times its diagonal entry.
    let diag: Vec<f64> = (0..gmu).map(|j| lreg[(j, j)]).collect();
    let chol = nalgebra::Cholesky::new(lreg)?;
    let tol = gmu as f64 * f64::EPSILON;
    let l = chol.l_dirty();
    for (j, d) in diag.iter().enumerate() {
        let p = l[(j, j)] * l[(j, j)];
        if !(p.is_finite() && p > tol * d.abs() && p > 0.0) {
            return None;
        }
    }
    // K = -Q~_uu^-1 Q~_ux, k = -Q~_uu^-1 Q_u.
    let mut km = quxr;
    chol.solve_mut(&mut km);
    km.neg_mut();
    let mut kv = qu.clone();
    chol.solve_mut(&mut kv);
    kv.neg_mut();
    for r in 0..gmu {
        for c in 0..gn {
            kblk[r * gn + c] = km[(r, c)];
        }
    }
    kf.copy_from_slice(kv.as_slice());
    // h = Q_uu k + Q_u, G = Q_uu K + Q_ux.
    let h = &quu * &kv + &qu;
    let g = &quu * &km + &qux;
    let dv = (kv.dot(&qu), 0.5 * (kv.dot(&h) - kv.dot(&qu)));
    // V_x = Q_x + K^T h + Q_ux^T k; V_xx = Q_xx + K^T G + Q_ux^T K (symmetrised).
    let vxn = &qx + km.tr_mul(&h) + qux.tr_mul(&kv);
    vx.copy_from_slice(vxn.as_slice());
    // (Explicit transposes: `tr_mul` is a dot-product loop, `*` nalgebra's blocked GEMM.)
    let (kt, quxt) = (km.transpose(), qux.transpose());
    let yn = &qxx + &kt * &g + &quxt * &km;
    let sym = (&yn + yn.transpose()) * 0.5;
    // Symmetric: its column-major buffer is the row-major one.
    vxx.copy_from_slice(sym.as_slice());
    Some(dv)
}
