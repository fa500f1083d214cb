//! [`DistanceCost`]: a distance prepared for repeated evaluation in `f`'s means (everything that
//! does not depend on them precomputed), its value, gradient and Hessian blocks.

use std::cell::RefCell;
use std::sync::OnceLock;

use super::check_spd;
use super::eval::{self, Hess, PLAIN, Side, WITH_LOG};
use super::grid::Grid;
use super::pairs::{GeneralSrc, IsoSrc, PairModel, PairSrc, SharedSrc, all_equal};
use super::spec::{
    DistanceKind, DistanceSpec, EvalOptions, GridPolicy, LogPath, PairPath, Strategy,
};
use crate::cost::PositionCost;
use crate::error::{Result, RfsError, ensure_finite};
use crate::linalg::fixed::{Tri, load};
use crate::linalg::with_dim;
use crate::mixture::Mixture;

#[derive(Debug, Clone)]
enum LogModel {
    None,
    Collapsed { mu: Vec<f64>, b_sum: f64 },
    PerPair,
}

/// A distance prepared for repeated evaluation as a function of `f`'s stacked means: implements
/// [`PositionCost`]. Built once from the spec, `f`'s weights and covariances, and `g`.
///
/// The [`PositionCost`] methods cannot fail: a `pos` of the wrong length or with non-finite entries
/// gives NaN (and NaN outputs). The `try_*` methods report such inputs as errors instead.
#[derive(Debug)]
pub struct DistanceCost {
    spec: DistanceSpec,
    opts: EvalOptions,
    d: usize,
    n_f: usize,
    f_w: Vec<f64>,
    f_lnw: Vec<f64>,
    f_covs: Vec<f64>,
    g_w: Vec<f64>,
    g_lnw: Vec<f64>,
    g_means: Vec<f64>,
    g_covs: Vec<f64>,
    ff: PairModel,
    fg: PairModel,
    log: LogModel,
    /// `sum_i w_i^2 N(0; 0, 2 P_i)`: the constant diagonal of `J_ff`.
    a_diag: f64,
    /// The mean-independent part of the value (already weighted).
    constant: f64,
    cross_grid: Option<Grid>,
    log_hess: OnceLock<Vec<f64>>,
    strategy: Strategy,
}

/// Expands `$body` with `$p` a typed [`PairSrc`] view of the model (monomorphised per kind).
macro_rules! with_src {
    ($model:expr, $D:ident, $cov_a:expr, $cov_b:expr, $p:ident => $body:expr) => {
        match $model {
            PairModel::Iso { inv_s, ln_norm, s } => {
                let $p = IsoSrc {
                    inv_s: *inv_s,
                    ln_norm: *ln_norm,
                    s: *s,
                };
                $body
            }
            PairModel::Shared {
                l,
                prec,
                ln_norm,
                lam,
            } => {
                let $p = SharedSrc::<$D> {
                    t: Tri { l: load(l) },
                    prec: load(prec),
                    ln_norm: *ln_norm,
                    lam: *lam,
                };
                $body
            }
            PairModel::General {
                index,
                table,
                lam_a,
                lam_b,
            } => {
                let $p = GeneralSrc::<$D> {
                    index: *index,
                    table,
                    lam_a,
                    lam_b,
                    cov_a: $cov_a,
                    cov_b: $cov_b,
                };
                $body
            }
        }
    };
}

thread_local! {
    static SCRATCH: RefCell<Vec<f64>> = const { RefCell::new(Vec::new()) };
    static SELF_GRID: RefCell<Grid> = RefCell::new(Grid::default());
}

/// Runs `f` on a zeroed scratch slice of `len` doubles, reused per thread (a fresh one if re-entered).
fn with_scratch<R>(len: usize, f: impl FnOnce(&mut [f64]) -> R) -> R {
    SCRATCH.with(|cell| match cell.try_borrow_mut() {
        Ok(mut v) => {
            v.clear();
            v.resize(len, 0.0);
            f(&mut v)
        }
        Err(_) => f(&mut vec![0.0; len]),
    })
}

fn not_spd(what: &str) -> RfsError {
    RfsError::NotSpd { what: what.into() }
}

/// Squared-grid visit fraction under which a grid is used (`Auto`).
const GRID_MAX_FRACTION: f64 = 0.3;
/// Fewest components of the gridded mixture for a grid (`Auto`).
const GRID_MIN_POINTS: usize = 128;

impl DistanceCost {
    /// Prepares the distance of `spec` between the current mixture `f` and the desired `g`. `f`'s
    /// weights and covariances are fixed here; its means are the argument of the cost (`f.means()` is a
    /// valid argument).
    pub fn new(spec: &DistanceSpec, f: &Mixture, g: &Mixture) -> Result<Self> {
        if f.dim() != g.dim() {
            return Err(RfsError::dimension(
                "current vs desired mixture",
                g.dim(),
                f.dim(),
            ));
        }
        Self::from_parts(spec, f.weights(), f.covs(), g)
    }

    /// [`DistanceCost::new`] from `f`'s weights and row-major covariances (`n_f * d * d` values).
    pub fn from_parts(
        spec: &DistanceSpec,
        f_weights: &[f64],
        f_covs: &[f64],
        g: &Mixture,
    ) -> Result<Self> {
        Self::with_options(spec, f_weights, f_covs, g, EvalOptions::default())
    }

    /// [`DistanceCost::new`] with explicit [`EvalOptions`].
    pub fn with_options(
        spec: &DistanceSpec,
        f_weights: &[f64],
        f_covs: &[f64],
        g: &Mixture,
        opts: EvalOptions,
    ) -> Result<Self> {
        spec.validate()?;
        if opts.q_cut.is_nan() || opts.q_cut <= 0.0 {
            return Err(RfsError::invalid(
                "distance cut-off",
                format!("{} is not positive", opts.q_cut),
            ));
        }
        let spec = *spec;
        let d = g.dim();
        let n_f = f_weights.len();
        if f_covs.len() != n_f * d * d {
            return Err(RfsError::dimension(
                "current mixture covariances",
                n_f * d * d,
                f_covs.len(),
            ));
        }
        for (i, &w) in f_weights.iter().enumerate() {
            if !(w.is_finite() && w >= 0.0) {
                return Err(RfsError::invalid(
                    format!("current mixture component {i} weight"),
                    format!("{w} is not a finite non-negative number"),
                ));
            }
        }
        for (i, c) in f_covs.chunks_exact(d * d).enumerate() {
            check_spd(|| format!("current mixture component {i} covariance"), c, d)?;
        }
        for (j, c) in g.covs().chunks_exact(d * d).enumerate() {
            check_spd(|| format!("desired mixture component {j} covariance"), c, d)?;
        }
        for (j, &w) in g.weights().iter().enumerate() {
            if !(w.is_finite() && w >= 0.0) {
                return Err(RfsError::invalid(
                    format!("desired mixture component {j} weight"),
                    format!("{w} is not a finite non-negative number"),
                ));
            }
        }
        ensure_finite("desired mixture means", g.means())?;
        if spec.kind == DistanceKind::CauchySchwarz {
            let (sf, sg): (f64, f64) = (f_weights.iter().sum(), g.weights().iter().sum());
            if !(sf > 0.0 && sg > 0.0) {
                return Err(RfsError::invalid(
                    "Cauchy-Schwarz divergence",
                    format!(
                        "undefined when a mixture has zero total weight (current {sf}, desired {sg})"
                    ),
                ));
            }
        }
        with_dim!(d, Err(RfsError::invalid("distance dimension", format!("{d} is outside 1..=6"))), D => {
            Self::build::<D>(spec, opts, f_weights, f_covs, g)
        })
    }

    fn build<const D: usize>(
        spec: DistanceSpec,
        opts: EvalOptions,
        f_w: &[f64],
        f_covs: &[f64],
        g: &Mixture,
    ) -> Result<Self> {
        let dd = D * D;
        let n_f = f_w.len();
        let n_g = g.len();
        let f_uniform = opts.fast_paths && n_f > 0 && all_equal(f_covs, D);
        let g_uniform = opts.fast_paths && n_g > 0 && all_equal(g.covs(), D);
        let budget = opts.table_budget;
        let twice = |c: &[f64]| c.iter().map(|v| 2.0 * v).collect::<Vec<f64>>();
        let sum = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x + y).collect::<Vec<f64>>();

        let ff = if f_uniform {
            PairModel::shared::<D>(&twice(&f_covs[..dd]))
        } else {
            PairModel::general::<D>(f_covs, f_covs, true, budget, opts.fast_paths)
        }
        .ok_or_else(|| not_spd("current mixture pair covariance"))?;
        let fg = if f_uniform && g_uniform {
            PairModel::shared::<D>(&sum(&f_covs[..dd], &g.covs()[..dd]))
        } else {
            PairModel::general::<D>(f_covs, g.covs(), false, budget, opts.fast_paths)
        }
        .ok_or_else(|| not_spd("current/desired pair covariance"))?;

        let a_diag = if f_uniform {
            let c = Tri::<D>::new(&load(&twice(&f_covs[..dd])))
                .ok_or_else(|| not_spd("current mixture covariance"))?
                .ln_norm()
                .exp();
            f_w.iter().map(|w| w * w).sum::<f64>() * c
        } else {
            let mut s = 0.0;
            for (i, c) in f_covs.chunks_exact(dd).enumerate() {
                let t = Tri::<D>::of_sum(c, c).ok_or_else(|| not_spd("current covariance"))?;
                s += f_w[i] * f_w[i] * t.ln_norm().exp();
            }
            s
        };

        let alpha = spec.log_weight();
        let log = if alpha == 0.0 || n_g == 0 || n_f == 0 {
            LogModel::None
        } else if g_uniform {
            let b_sum: f64 = g.weights().iter().sum();
            let mut mu = vec![0.0; D];
            if b_sum > 0.0 {
                for (j, m) in g.means().chunks_exact(D).enumerate() {
                    for r in 0..D {
                        mu[r] += g.weight(j) * m[r] / b_sum;
                    }
                }
            }
            LogModel::Collapsed { mu, b_sum }
        } else {
            LogModel::PerPair
        };

        let mut me = Self {
            spec,
            opts,
            d: D,
            n_f,
            f_w: f_w.to_vec(),
            f_lnw: f_w.iter().map(|w| w.ln()).collect(),
            f_covs: f_covs.to_vec(),
            g_w: g.weights().to_vec(),
            g_lnw: g.weights().iter().map(|w| w.ln()).collect(),
            g_means: g.means().to_vec(),
            g_covs: g.covs().to_vec(),
            ff,
            fg,
            log,
            a_diag,
            constant: 0.0,
            cross_grid: None,
            log_hess: OnceLock::new(),
            strategy: Strategy {
                self_pairs: PairPath::Isotropic,
                cross_pairs: PairPath::Isotropic,
                log: LogPath::None,
                cross_grid: false,
                self_grid: opts.grid,
            },
        };
        me.constant = me.constant_part::<D>(g_uniform)?;
        me.cross_grid = me.make_cross_grid::<D>();
        me.strategy = Strategy {
            self_pairs: me.ff.describe(),
            cross_pairs: me.fg.describe(),
            log: match me.log {
                LogModel::None => LogPath::None,
                LogModel::Collapsed { .. } => LogPath::Collapsed,
                LogModel::PerPair => LogPath::PerPair,
            },
            cross_grid: me.cross_grid.is_some(),
            self_grid: opts.grid,
        };
        Ok(me)
    }

    /// The weighted, mean-independent part of the value: desired self term and the constant part
    /// of a collapsed log term.
    fn constant_part<const D: usize>(&self, g_uniform: bool) -> Result<f64> {
        let dd = D * D;
        let spec = &self.spec;
        let mut c = 0.0;
        if spec.include_desired_self && !self.g_w.is_empty() {
            let gg = if g_uniform {
                let twice: Vec<f64> = self.g_covs[..dd].iter().map(|v| 2.0 * v).collect();
                PairModel::shared::<D>(&twice)
            } else {
                PairModel::general::<D>(&self.g_covs, &self.g_covs, true, 0, false)
            }
            .ok_or_else(|| not_spd("desired mixture pair covariance"))?;
            let mut diag = 0.0;
            for (j, cv) in self.g_covs.chunks_exact(dd).enumerate() {
                let t = Tri::<D>::of_sum(cv, cv).ok_or_else(|| not_spd("desired covariance"))?;
                diag += self.g_w[j] * self.g_w[j] * t.ln_norm().exp();
            }
            let side = Side {
                w: &self.g_w,
                lnw: &self.g_lnw,
                x: self.g_means.as_chunks::<D>().0,
            };
            let mut grid = Grid::default();
            let off = with_src!(&gg, D, &self.g_covs, &self.g_covs, p => {
                let r = PairSrc::<D>::radius2(&p, self.opts.q_cut).sqrt();
                let use_grid = self.g_w.len() >= GRID_MIN_POINTS
                    && Grid::visit_fraction(&self.g_means, D, r) < GRID_MAX_FRACTION
                    && grid.rebuild(&self.g_means, D, r);
                eval::ff_pass(&p, &side, 1.0, self.opts.q_cut, None, &mut Hess::None, use_grid.then_some(&grid))
            });
            let j_gg = diag + off;
            c += match spec.kind {
                DistanceKind::CauchySchwarz => spec.self_weight * 0.5 * j_gg.ln(),
                _ => spec.desired_weight * j_gg,
            };
        }
        if let LogModel::Collapsed { mu, b_sum } = &self.log {
            // sum_j w_j (m_j - mu)(m_j - mu)^T, then per i: w_i (0.5 tr(S_i^-1 C) - B ln c_i).
            let mut scatter = [[0.0; D]; D];
            for (j, m) in self.g_means.chunks_exact(D).enumerate() {
                for r in 0..D {
                    for s in 0..D {
                        scatter[r][s] += self.g_w[j] * (m[r] - mu[r]) * (m[s] - mu[s]);
                    }
                }
            }
            let part = with_src!(&self.fg, D, &self.f_covs, &self.g_covs, p => {
                let mut acc = 0.0;
                for i in 0..self.n_f {
                    let (_, lnc, _) = PairSrc::<D>::whiten(&p, i, 0, &[0.0; D], 0.0);
                    let prec: [[f64; D]; D] = p.prec(i, 0);
                    let mut tr = 0.0;
                    for r in 0..D {
                        for s in 0..D {
                            tr += prec[r][s] * scatter[s][r];
                        }
                    }
                    acc += self.f_w[i] * (0.5 * tr - b_sum * lnc);
                }
                acc
            });
            c += spec.alpha * part;
        }
        Ok(c)
    }

    fn make_cross_grid<const D: usize>(&self) -> Option<Grid> {
        let n_g = self.g_w.len();
        let allowed = self.spec.kind != DistanceKind::CauchySchwarz
            && !matches!(self.log, LogModel::PerPair)
            && n_g > 0;
        if !allowed || self.opts.grid == GridPolicy::Never {
            return None;
        }
        let r = with_src!(&self.fg, D, &self.f_covs, &self.g_covs, p => {
            PairSrc::<D>::radius2(&p, self.opts.q_cut).sqrt()
        });
        if self.opts.grid == GridPolicy::Auto
            && (n_g < GRID_MIN_POINTS
                || Grid::visit_fraction(&self.g_means, D, r) >= GRID_MAX_FRACTION)
        {
            return None;
        }
        let mut g = Grid::default();
        g.rebuild(&self.g_means, D, r).then_some(g)
    }

    /// The distance specification.
    pub fn spec(&self) -> &DistanceSpec {
        &self.spec
    }

    /// The evaluation paths chosen at construction.
    pub fn strategy(&self) -> Strategy {
        self.strategy
    }

    fn check_pos(&self, pos: &[f64]) -> Result<()> {
        if pos.len() != self.n_f * self.d {
            return Err(RfsError::dimension(
                "stacked positions",
                self.n_f * self.d,
                pos.len(),
            ));
        }
        ensure_finite("stacked positions", pos)
    }

    /// The value, or an error for positions of the wrong length or non-finite positions.
    pub fn try_value(&self, pos: &[f64]) -> Result<f64> {
        self.check_pos(pos)?;
        Ok(self.value(pos))
    }

    /// Value and gradient, or an error for bad positions or a gradient buffer of the wrong length.
    pub fn try_value_grad(&self, pos: &[f64], grad: &mut [f64]) -> Result<f64> {
        self.check_pos(pos)?;
        if grad.len() != pos.len() {
            return Err(RfsError::dimension(
                "gradient buffer",
                pos.len(),
                grad.len(),
            ));
        }
        Ok(self.value_grad(pos, grad))
    }

    /// Hessian diagonal blocks, or an error for bad positions or an output of the wrong length.
    pub fn try_hess_blocks(&self, pos: &[f64], out: &mut [f64]) -> Result<()> {
        self.check_pos(pos)?;
        let want = self.n_f * self.d * self.d;
        if out.len() != want {
            return Err(RfsError::dimension(
                "Hessian blocks buffer",
                want,
                out.len(),
            ));
        }
        self.hess_blocks(pos, out);
        Ok(())
    }

    /// Dense Hessian, or an error for bad positions or an output of the wrong length.
    pub fn try_hess_dense(&self, pos: &[f64], out: &mut [f64]) -> Result<()> {
        self.check_pos(pos)?;
        let want = (self.n_f * self.d).pow(2);
        if out.len() != want {
            return Err(RfsError::dimension("dense Hessian buffer", want, out.len()));
        }
        self.hess_dense(pos, out);
        Ok(())
    }

    /// Shared entry point: value; optional gradient; Hessian into `hess`. Outputs are overwritten.
    fn eval(&self, pos: &[f64], grad: Option<&mut [f64]>, mut hess: Hess) -> f64 {
        let nd = self.n_f * self.d;
        let ok_out = grad.as_ref().is_none_or(|g| g.len() == nd)
            && match &hess {
                Hess::None => true,
                Hess::Blocks(b) => b.len() == nd * self.d,
                Hess::Dense(h) => h.len() == nd * nd,
            };
        let bad = pos.len() != nd || !ok_out || pos.iter().any(|v| !v.is_finite());
        let mut grad = grad;
        let fill = |v: f64, grad: &mut Option<&mut [f64]>, hess: &mut Hess| {
            if let Some(g) = grad.as_deref_mut() {
                g.fill(v);
            }
            match hess {
                Hess::None => {}
                Hess::Blocks(b) => b.fill(v),
                Hess::Dense(h) => h.fill(v),
            }
        };
        if bad {
            fill(f64::NAN, &mut grad, &mut hess);
            return f64::NAN;
        }
        fill(0.0, &mut grad, &mut hess);
        with_dim!(self.d, f64::NAN, D => self.eval_typed::<D>(pos, grad, hess))
    }

    fn eval_typed<const D: usize>(&self, pos: &[f64], grad: Option<&mut [f64]>, hess: Hess) -> f64 {
        match self.spec.kind {
            DistanceKind::CauchySchwarz => self.eval_cs::<D>(pos, grad, hess),
            _ => self.eval_l2::<D>(pos, grad, hess),
        }
    }

    /// Runs the self-pair pass, with a per-thread grid when the policy and the layout call for one.
    fn self_pass<const D: usize>(
        &self,
        side: &Side<D>,
        pos: &[f64],
        coef: f64,
        grad: Option<&mut [[f64; D]]>,
        hess: &mut Hess,
    ) -> f64 {
        with_src!(&self.ff, D, &self.f_covs, &self.f_covs, p => {
            let q_cut = self.opts.q_cut;
            let r = PairSrc::<D>::radius2(&p, q_cut).sqrt();
            let try_grid = match self.opts.grid {
                GridPolicy::Never => false,
                GridPolicy::Always => true,
                GridPolicy::Auto => {
                    self.n_f >= GRID_MIN_POINTS
                        && Grid::visit_fraction(pos, D, r) < GRID_MAX_FRACTION
                }
            };
            if try_grid {
                SELF_GRID.with(|cell| match cell.try_borrow_mut() {
                    Ok(mut gr) => {
                        let ok = gr.rebuild(pos, D, r);
                        eval::ff_pass(&p, side, coef, q_cut, grad, hess, ok.then_some(&*gr))
                    }
                    Err(_) => eval::ff_pass(&p, side, coef, q_cut, grad, hess, None),
                })
            } else {
                eval::ff_pass(&p, side, coef, q_cut, grad, hess, None)
            }
        })
    }

    fn sides<'a, const D: usize>(&'a self, pos: &'a [f64]) -> (Side<'a, D>, Side<'a, D>) {
        (
            Side {
                w: &self.f_w,
                lnw: &self.f_lnw,
                x: pos.as_chunks::<D>().0,
            },
            Side {
                w: &self.g_w,
                lnw: &self.g_lnw,
                x: self.g_means.as_chunks::<D>().0,
            },
        )
    }

    fn eval_l2<const D: usize>(
        &self,
        pos: &[f64],
        grad: Option<&mut [f64]>,
        mut hess: Hess,
    ) -> f64 {
        let (fs, gs) = self.sides::<D>(pos);
        let spec = &self.spec;
        let (sw, cw, alpha) = (spec.self_weight, spec.cross_weight, spec.log_weight());
        let mut gr: Option<&mut [[f64; D]]> = grad.map(|g| g.as_chunks_mut::<D>().0);
        let a = self.a_diag + self.self_pass::<D>(&fs, pos, sw, gr.as_deref_mut(), &mut hess);
        let (b, mut log_v) = with_src!(&self.fg, D, &self.f_covs, &self.g_covs, p => {
            match self.log {
                LogModel::PerPair => eval::fg_pass::<D, _, WITH_LOG>(
                    &p, &fs, &gs, -2.0 * cw, alpha, self.opts.q_cut, gr.as_deref_mut(), &mut hess, None,
                ),
                _ => eval::fg_pass::<D, _, PLAIN>(
                    &p, &fs, &gs, -2.0 * cw, 0.0, self.opts.q_cut, gr.as_deref_mut(), &mut hess,
                    self.cross_grid.as_ref(),
                ),
            }
        });
        if let LogModel::Collapsed { mu, b_sum } = &self.log {
            let mu: [f64; D] = std::array::from_fn(|r| mu[r]);
            log_v += with_src!(&self.fg, D, &self.f_covs, &self.g_covs, p => {
                eval::log_collapsed(&p, &fs, &mu, *b_sum, alpha, gr)
            });
        }
        if !matches!(self.log, LogModel::None) && !matches!(hess, Hess::None) {
            let blocks = self.log_hessian::<D>();
            let m = [[0.0; D]; D];
            for (i, blk) in blocks.chunks_exact(D * D).enumerate() {
                let mut mm = m;
                for r in 0..D {
                    for c in 0..D {
                        mm[r][c] = blk[r * D + c];
                    }
                }
                hess.add(self.n_f, i, i, 1.0, &mm);
            }
        }
        sw * a - 2.0 * cw * b + alpha * log_v + self.constant
    }

    /// `alpha w_i sum_j w_j S_ij^-1` per component: the constant Hessian blocks of the log term.
    fn log_hessian<const D: usize>(&self) -> &[f64] {
        self.log_hess.get_or_init(|| {
            let dd = D * D;
            let alpha = self.spec.log_weight();
            let mut out = vec![0.0; self.n_f * dd];
            with_src!(&self.fg, D, &self.f_covs, &self.g_covs, p => {
                for i in 0..self.n_f {
                    let mut acc = [[0.0; D]; D];
                    match &self.log {
                        LogModel::Collapsed { b_sum, .. } => {
                            let pr: [[f64; D]; D] = p.prec(i, 0);
                            for r in 0..D {
                                for c in 0..D {
                                    acc[r][c] = b_sum * pr[r][c];
                                }
                            }
                        }
                        LogModel::PerPair => {
                            for j in 0..self.g_w.len() {
                                let pr: [[f64; D]; D] = p.prec(i, j);
                                for r in 0..D {
                                    for c in 0..D {
                                        acc[r][c] += self.g_w[j] * pr[r][c];
                                    }
                                }
                            }
                        }
                        LogModel::None => {}
                    }
                    for r in 0..D {
                        for c in 0..D {
                            out[i * dd + r * D + c] = alpha * self.f_w[i] * acc[r][c];
                        }
                    }
                }
            });
            out
        })
    }

    fn eval_cs<const D: usize>(
        &self,
        pos: &[f64],
        grad: Option<&mut [f64]>,
        mut hess: Hess,
    ) -> f64 {
        let (fs, gs) = self.sides::<D>(pos);
        let sw = self.spec.self_weight;
        let n = self.n_f;
        let nd = n * D;
        let want_h = !matches!(hess, Hess::None);
        let want_g = grad.is_some() || want_h;
        let len = if want_g { 2 * nd + n } else { n } + if want_h { n * D * D } else { 0 };
        with_scratch(len, |scr| {
            let (row_max, rest) = scr.split_at_mut(n);
            let (ga, rest) = rest.split_at_mut(if want_g { nd } else { 0 });
            let (gb, hb) = rest.split_at_mut(if want_g { nd } else { 0 });
            let ga_c = ga.as_chunks_mut::<D>().0;
            let gb_c = gb.as_chunks_mut::<D>().0;
            let a = self.a_diag
                + self.self_pass::<D>(&fs, pos, 1.0, want_g.then_some(&mut *ga_c), &mut hess);
            let (m, bt) = with_src!(&self.fg, D, &self.f_covs, &self.g_covs, p => {
                eval::fg_log_domain(
                    &p, &fs, &gs, want_g.then_some(&mut *gb_c),
                    want_h.then_some(&mut *hb), row_max, self.opts.q_cut,
                )
            });
            let value = sw * (0.5 * a.ln() - (m + bt.ln())) + self.constant;
            if let Some(g) = grad {
                for k in 0..nd {
                    g[k] = sw * (0.5 * ga[k] / a - gb[k] / bt);
                }
            }
            let (ca, cb) = (0.5 * sw / a, sw / bt);
            let (ra, rb) = (0.5 * sw / (a * a), sw / (bt * bt));
            match &mut hess {
                Hess::None => {}
                Hess::Blocks(out) => {
                    let dd = D * D;
                    for i in 0..n {
                        for r in 0..D {
                            for c in 0..D {
                                let (ir, ic) = (i * D + r, i * D + c);
                                let o = &mut out[i * dd + r * D + c];
                                *o = ca * *o - cb * hb[i * dd + r * D + c] - ra * ga[ir] * ga[ic]
                                    + rb * gb[ir] * gb[ic];
                            }
                        }
                    }
                }
                Hess::Dense(out) => {
                    for (r, row) in out.chunks_exact_mut(nd).enumerate() {
                        for (c, o) in row.iter_mut().enumerate() {
                            *o = ca * *o - ra * ga[r] * ga[c] + rb * gb[r] * gb[c];
                        }
                    }
                    let dd = D * D;
                    for i in 0..n {
                        for r in 0..D {
                            for c in 0..D {
                                out[(i * D + r) * nd + i * D + c] -= cb * hb[i * dd + r * D + c];
                            }
                        }
                    }
                }
            }
            value
        })
    }
}

impl PositionCost for DistanceCost {
    fn dim(&self) -> usize {
        self.d
    }
    fn len(&self) -> usize {
        self.n_f
    }
    fn value(&self, pos: &[f64]) -> f64 {
        self.eval(pos, None, Hess::None)
    }
    fn value_grad(&self, pos: &[f64], grad: &mut [f64]) -> f64 {
        self.eval(pos, Some(grad), Hess::None)
    }
    fn hess_blocks(&self, pos: &[f64], out: &mut [f64]) {
        self.eval(pos, None, Hess::Blocks(out));
    }
    fn hess_dense(&self, pos: &[f64], out: &mut [f64]) {
        self.eval(pos, None, Hess::Dense(out));
    }
    fn value_grad_hess_blocks(&self, pos: &[f64], grad: &mut [f64], blocks: &mut [f64]) -> f64 {
        match self.spec.kind {
            // One pass over the pairs: each pair's gradient and Hessian terms come from the same
            // kernel value, computed as in the separate passes.
            DistanceKind::L2 | DistanceKind::L2Quadratic => {
                self.eval(pos, Some(grad), Hess::Blocks(blocks))
            }
            DistanceKind::CauchySchwarz => {
                let v = self.value_grad(pos, grad);
                self.hess_blocks(pos, blocks);
                v
            }
        }
    }
}
