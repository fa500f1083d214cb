//! One step of the iLQR backward pass (the Riccati recursion of the paper's Appendix A) for one
//! group of components, and the per-component backward pass of [`super::HessianMode::Blocks`].
//!
//! With block-diagonal dynamics and per-component Hessian blocks the value function never couples
//! two components, so the backward pass splits into `n` recursions of size `nx`: they run in
//! parallel (rayon), each writes only its own gains, and the expected reductions are summed
//! afterwards in the sequential order (step `T - 1` down to 0, component 0 up), so the result is the
//! same bit for bit on any number of threads.

use super::linalg::{cholesky_in_place, cholesky_solve_in_place, dot};
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};

/// The model and weights one step reads: `A` (`nx x nx`), `B` (`nx x nu`), `R + R^T`, `B^T B`,
/// `B^T A`, all row-major, for one component.
#[derive(Clone, Copy)]
pub(super) struct StepModel<'a> {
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
pub(super) struct Scratch {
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

/// One backward step for a group of `group` consecutive components with regularisation `mu`:
/// from `V_x'`, `V_xx'` (`vx`, `vxx`, overwritten with `V_x`, `V_xx`) and the group's controls `uk`,
/// writes the gains `kblk` (`gm x gn`) and feedforward `kf` (`gm`). Returns the step's terms of the
/// expected reduction `(k^T Q_u, 0.5 k^T Q_uu k)`, or `None` when `Q~_uu` is not positive definite.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn step_group(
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
                let mut t = 0.0;
                for (q, vq) in vb.iter().enumerate() {
                    t += vq * b[q * nu + c];
                }
                s.w[r * gmu + jj * nu + c] = t;
            }
            for c in 0..nx {
                let mut t = 0.0;
                for (q, vq) in vb.iter().enumerate() {
                    t += vq * a[q * nx + c];
                }
                s.y[r * gn + jj * nx + c] = t;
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
            for (q, vq) in vi.iter().enumerate() {
                t += b[q * nu + c] * vq;
            }
            s.qu[ii * nu + c] = t;
        }
        for c in 0..nx {
            let mut t = 0.0;
            for (q, vq) in vi.iter().enumerate() {
                t += a[q * nx + c] * vq;
            }
            s.qx[ii * nx + c] = t;
        }
        // Rows of Q_uu, Q_ux (B^T times rows of W, Y) and Q_xx (A^T times rows of Y).
        for c in 0..nu {
            let row = ii * nu + c;
            for col in 0..gmu {
                let mut t = 0.0;
                for q in 0..nx {
                    t += b[q * nu + c] * s.w[(ii * nx + q) * gmu + col];
                }
                s.quu[row * gmu + col] = t;
            }
            for col in 0..gn {
                let mut t = 0.0;
                for q in 0..nx {
                    t += b[q * nu + c] * s.y[(ii * nx + q) * gn + col];
                }
                s.qux[row * gn + col] = t;
            }
            for e in 0..nu {
                s.quu[row * gmu + ii * nu + e] += r2[c * nu + e];
            }
        }
        for c in 0..nx {
            let row = ii * nx + c;
            for col in 0..gn {
                let mut t = 0.0;
                for q in 0..nx {
                    t += a[q * nx + c] * s.y[(ii * nx + q) * gn + col];
                }
                s.qxx[row * gn + col] = t;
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

/// Per-component outputs of [`backward_blocks`], component-major (`t` steps each).
#[derive(Debug, Clone, Default)]
pub(super) struct BlockOut {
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
pub(super) fn backward_blocks(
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
    match (md.nx, md.nu) {
        (6, 3) => blocks_sized::<6, 3>(md, pidx, n, t, mu, u, grads, hess, out),
        (4, 2) => blocks_sized::<4, 2>(md, pidx, n, t, mu, u, grads, hess, out),
        _ => blocks_sized::<0, 0>(md, pidx, n, t, mu, u, grads, hess, out),
    }
}

/// [`backward_blocks`] with `nx = NX`, `nu = NU` known at compile time (`0`: read from `md`).
#[allow(clippy::too_many_arguments)]
fn blocks_sized<const NX: usize, const NU: usize>(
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
    let md = if NX > 0 {
        StepModel {
            nx: NX,
            nu: NU,
            ..md
        }
    } else {
        md
    };
    let (nx, nu, d) = (md.nx, md.nu, pidx.len());
    let (kn, fn_) = (t * nu * nx, t * nu);
    out.k.resize(n * kn, 0.0);
    out.kf.resize(n * fn_, 0.0);
    out.dv.resize(n * t * 2, 0.0);
    out.ok.resize(n, false);
    let failed = AtomicBool::new(false);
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
    out.k
        .par_chunks_mut(kn)
        .zip(out.kf.par_chunks_mut(fn_))
        .zip(out.dv.par_chunks_mut(t * 2))
        .zip(out.ok.par_iter_mut())
        .enumerate()
        .with_min_len(BLOCKS_PER_TASK)
        .for_each_init(
            || (Scratch::sized(1, nx, nu), vec![0.0; nx], vec![0.0; nx * nx]),
            |(s, vx, vxx), (i, (((kb, fb), dvb), ok))| {
                // Once a component has failed the pass is void (its outputs are discarded): skip.
                if failed.load(Ordering::Relaxed) {
                    *ok = false;
                    return;
                }
                vx.iter_mut().for_each(|v| *v = 0.0);
                vxx.iter_mut().for_each(|v| *v = 0.0);
                add_cost(t - 1, i, vx, vxx);
                *ok = true;
                for k in (0..t).rev() {
                    let uk = &u[k * n * nu + i * nu..k * n * nu + (i + 1) * nu];
                    let kblk = &mut kb[k * nu * nx..(k + 1) * nu * nx];
                    let kf = &mut fb[k * nu..(k + 1) * nu];
                    match step_group(md, 1, mu, uk, vx, vxx, kblk, kf, s) {
                        Some((a, b)) => {
                            dvb[2 * k] = a;
                            dvb[2 * k + 1] = b;
                        }
                        None => {
                            *ok = false;
                            failed.store(true, Ordering::Relaxed);
                            return;
                        }
                    }
                    if k >= 1 {
                        add_cost(k - 1, i, vx, vxx);
                    }
                }
            },
        );
    out.ok.iter().all(|&v| v)
}
