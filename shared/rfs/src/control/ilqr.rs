//! iLQR / DDP for linear dynamics (the paper's Appendix A, after Tassa, Erez & Todorov 2012).
//!
//! With `f_xx = 0` the per-step expansion is `Q_x = A^T V_x'`, `Q_u = (R + R^T) u + B^T V_x'`,
//! `Q_xx = A^T V_xx' A`, `Q_uu = R + R^T + B^T V_xx' B`, `Q_ux = B^T V_xx' A`; the cost of step `k`
//! lives at `x_{k+1}`, so it enters the value function as `V_{k+1} += D_k(x_{k+1})` (a terminal cost at
//! `x_T` for the last step). The state-regularised Levenberg-Marquardt variant uses
//! `Q~_uu = Q_uu + mu B^T B` and `Q~_ux = Q_ux + mu B^T A` (that is `mu I` added to `V_xx'`) for the
//! gains `K = -Q~_uu^-1 Q~_ux`, `k = -Q~_uu^-1 Q_u` (Cholesky; the backward pass restarts with a larger
//! `mu` when it fails), and the regularisation-consistent value update with the unregularised terms:
//! `dV = k^T Q_u + 0.5 k^T Q_uu k`, `V_x = Q_x + K^T Q_uu k + K^T Q_u + Q_ux^T k`,
//! `V_xx = Q_xx + K^T Q_uu K + K^T Q_ux + Q_ux^T K`. The forward pass
//! `u^ = u + alpha k + K (x^ - x)` backtracks over `alphas` and accepts when
//! `z = (J - J^) / (-(alpha dV_1 + alpha^2 dV_2)) > c1`.
//!
//! The dynamics are block diagonal, so `A` and `B` are applied component by component in both
//! Hessian modes: [`HessianMode::Dense`] couples all components through the exact Hessian of `D`
//! (matrices of size `n nx`); [`HessianMode::Blocks`] keeps only the per-component diagonal blocks,
//! so the backward pass splits into `n` problems of size `nx`, while `Q_x`, `Q_u` (and so the gradient
//! that drives the step) stay exact.

use super::problem::{
    ControlProblem, Diagnostics, Dims, Evaluator, FeedbackGains, Solution, StopReason,
    adjoint_step, check_plan, steps_per_task,
};
use super::riccati::{self, BlockOut, Scratch, StepModel};
use crate::error::{Result, RfsError};
use crate::linalg::slice::norm_inf;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Which Hessian of the position cost enters `l_xx`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum HessianMode {
    /// The exact dense Hessian: one coupled backward pass of size `n nx`.
    Dense,
    /// The per-component diagonal blocks: `n` independent backward passes of size `nx`.
    Blocks,
}

/// Options of [`Ilqr`]. The defaults are the authors' (Tassa's schedule with factor 2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IlqrOptions {
    /// Initial Levenberg-Marquardt parameter.
    pub mu0: f64,
    /// Smallest non-zero `mu`; below it `mu` is set to 0.
    pub mu_min: f64,
    /// Largest `mu`; beyond it the solver stops ([`StopReason::RegularisationLimit`]).
    pub mu_max: f64,
    /// Factor of Tassa's schedule.
    pub delta0: f64,
    /// Line-search steps, tried in order.
    pub alphas: Vec<f64>,
    /// Acceptance threshold on the actual / expected reduction ratio.
    pub c1: f64,
    /// Maximum iterations (backward + forward passes, rejected ones included).
    pub max_iter: usize,
    /// Relative cost tolerance: stop when an accepted step (or the predicted full step) changes the
    /// cost by less than `tol_cost_rel * |J|` while the regularisation is small (see [`Ilqr`]).
    pub tol_cost_rel: f64,
    /// Stop when the exact gradient satisfies `|g|_inf <= tol_grad_rel * |g_0|_inf`.
    pub tol_grad_rel: f64,
    /// Hessian of the position cost in `l_xx`.
    pub hessian: HessianMode,
    /// Recompute the gains at the returned plan when the last backward pass was at an older one.
    /// When false and the iteration budget is spent, the derivatives at the returned plan are not
    /// evaluated either (the diagnostics' `grad_norm` is then the previous plan's).
    pub refresh_gains: bool,
}

/// `10^linspace(0, -3, 11)`: the authors' line-search steps.
pub fn default_alphas() -> Vec<f64> {
    (0..11).map(|i| 10f64.powf(-0.3 * i as f64)).collect()
}

impl Default for IlqrOptions {
    fn default() -> Self {
        Self {
            mu0: 1.0,
            mu_min: 1e-6,
            mu_max: 1e12,
            delta0: 2.0,
            alphas: default_alphas(),
            c1: 1e-4,
            max_iter: 100,
            tol_cost_rel: 1e-9,
            tol_grad_rel: 1e-7,
            hessian: HessianMode::Dense,
            refresh_gains: true,
        }
    }
}

impl IlqrOptions {
    /// Checks the ranges of the options.
    pub fn validate(&self) -> Result<()> {
        let pos = |v: f64| v.is_finite() && v > 0.0;
        if !(self.mu0.is_finite() && self.mu0 >= 0.0) {
            return Err(RfsError::invalid("iLQR mu0", "must be finite and >= 0"));
        }
        if !pos(self.mu_min)
            || self.mu_max.partial_cmp(&self.mu_min) != Some(std::cmp::Ordering::Greater)
        {
            return Err(RfsError::invalid(
                "iLQR mu_min / mu_max",
                "need 0 < mu_min < mu_max",
            ));
        }
        if !(self.delta0.is_finite() && self.delta0 > 1.0) {
            return Err(RfsError::invalid("iLQR delta0", "must be > 1"));
        }
        if self.alphas.is_empty() || self.alphas.iter().any(|&a| !pos(a)) {
            return Err(RfsError::invalid(
                "iLQR alphas",
                "need at least one positive finite step",
            ));
        }
        if !self.c1.is_finite() || !(0.0..1.0).contains(&self.c1) {
            return Err(RfsError::invalid("iLQR c1", "must be in [0, 1)"));
        }
        if !(self.tol_cost_rel >= 0.0 && self.tol_grad_rel >= 0.0) {
            return Err(RfsError::invalid("iLQR tolerances", "must be >= 0"));
        }
        Ok(())
    }
}

/// Buffers of the solver, sized on first use and reused.
#[derive(Debug, Clone, Default)]
#[doc(hidden)] // not API: public for the unit tests
pub struct Work {
    pub ev: Evaluator,
    /// Nominal and trial plans and states.
    pub u: Vec<f64>,
    pub x: Vec<f64>,
    pub u_new: Vec<f64>,
    pub x_new: Vec<f64>,
    pub step_cost: Vec<f64>,
    /// Position gradients (T * n * d) and Hessians (T * groups * (g d)^2) of D_k at x_{k+1}.
    pub grads: Vec<f64>,
    pub hess: Vec<f64>,
    /// Value function (n nx and groups * (g nx)^2).
    pub vx: Vec<f64>,
    pub vxx: Vec<f64>,
    /// Per-group scratch of the grouped (dense) backward pass.
    pub scratch: Scratch,
    /// Per-component outputs of the parallel blocks backward pass.
    pub blocks: BlockOut,
    /// Positions of every step (`t * n * d`), gathered for the parallel cost evaluations.
    pub pos_all: Vec<f64>,
    /// B^T B and B^T A of one component.
    pub btb: Vec<f64>,
    pub bta: Vec<f64>,
    /// Feedforward (T * n nu) and gains.
    pub kff: Vec<f64>,
    pub gains: Option<FeedbackGains>,
    pub grad: Vec<f64>,
    pub lam: Vec<f64>,
    pub lam2: Vec<f64>,
    pub dx: Vec<f64>,
}

/// The iLQR solver with its reusable workspace.
///
/// Convergence (all scale-aware): the exact gradient below `tol_grad_rel` times the initial one; or,
/// while the regularisation is small (`mu |B^T B|_max <= |R + R^T|_max`, so that steps are not merely
/// short because `mu` is large), an accepted cost decrease or the predicted decrease of a full step
/// below `tol_cost_rel * |J|`.
#[derive(Debug, Clone, Default)]
pub struct Ilqr {
    /// Options.
    pub options: IlqrOptions,
    #[doc(hidden)] // not API: the workspace, public for the unit tests
    pub work: Work,
}

/// The per-component model of one backward step, from the evaluator's copies and `B^T B`, `B^T A`.
fn step_model<'a>(ev: &'a Evaluator, btb: &'a [f64], bta: &'a [f64]) -> StepModel<'a> {
    StepModel {
        a: &ev.a,
        b: &ev.b,
        r2: &ev.r2,
        btb,
        bta,
        nx: ev.nx,
        nu: ev.nu,
    }
}

/// Tassa's schedule: increase.
fn mu_increase(mu: &mut f64, delta: &mut f64, o: &IlqrOptions) {
    *delta = (*delta * o.delta0).max(o.delta0);
    *mu = (*mu * *delta).max(o.mu_min);
}

/// Tassa's schedule: decrease (to 0 below `mu_min`).
fn mu_decrease(mu: &mut f64, delta: &mut f64, o: &IlqrOptions) {
    *delta = (*delta / o.delta0).min(1.0 / o.delta0);
    *mu *= *delta;
    if *mu < o.mu_min {
        *mu = 0.0;
    }
}

impl Ilqr {
    /// A solver with validated options.
    pub fn new(options: IlqrOptions) -> Result<Self> {
        options.validate()?;
        Ok(Self {
            options,
            work: Work::default(),
        })
    }

    /// Solves `problem` from `init` (a plan, `T * n * nu`; zeros when `None`).
    pub fn solve(&mut self, problem: &ControlProblem, init: Option<&[f64]>) -> Result<Solution> {
        self.solve_from_cheapest(problem, init.as_slice())
    }

    /// Solves `problem` from the cheapest of the candidate starts `inits` (plans, `T * n * nu`;
    /// the first on ties; zeros when empty). Each candidate costs one rollout, which for the
    /// chosen one is the solve's nominal rollout.
    pub fn solve_from_cheapest(
        &mut self,
        problem: &ControlProblem,
        inits: &[&[f64]],
    ) -> Result<Solution> {
        self.options.validate()?;
        let o = self.options.clone();
        let w = &mut self.work;
        let dims = w.ev.prepare(problem)?;
        let n = dims.n;
        let group = match o.hessian {
            HessianMode::Dense => n.max(1),
            HessianMode::Blocks => 1,
        };
        for u0 in inits {
            check_plan(&dims, u0)?;
        }
        if n == 0 {
            return Ok(Solution {
                dims,
                plan: Vec::new(),
                states: Vec::new(),
                gains: Some(FeedbackGains::zeros(dims, group)),
                cost: 0.0,
                diagnostics: Diagnostics::empty(Some(o.mu0)),
            });
        }
        w.size(dims, group);
        // Regularisation scale: mu |B^T B| against |R + R^T|.
        let reg_small = |mu: f64, w: &Work| mu * norm_inf(&w.btb) <= norm_inf(&w.ev.r2);

        // Nominal rollout (value only, forward summation, like every later rollout) of each
        // candidate; the cheapest one's states stay in `x`.
        let mut cost = f64::INFINITY;
        let mut evaluations = 0;
        let mut best = None;
        if inits.is_empty() {
            w.u.iter_mut().for_each(|v| *v = 0.0);
            cost = w.forward(problem, 0.0, false);
            std::mem::swap(&mut w.x, &mut w.x_new);
            evaluations += 1;
        }
        for (i, u0) in inits.iter().enumerate() {
            w.u.copy_from_slice(u0);
            let c = w.forward(problem, 0.0, false);
            evaluations += 1;
            if best.is_none() || c < cost {
                (cost, best) = (c, Some(i));
                std::mem::swap(&mut w.x, &mut w.x_new);
            }
        }
        if let Some(i) = best {
            w.u.copy_from_slice(inits[i]);
        }
        if !cost.is_finite() {
            return Err(RfsError::NotFinite {
                what: "iLQR initial cost".into(),
            });
        }
        crate::stop::check("iLQR")?;
        w.derivatives(problem, group);
        let g0 = w.gradient();
        let mut gnorm = g0;
        let mut history = vec![cost];
        let (mut mu, mut delta) = (o.mu0, 1.0);
        let mut restarts = 0;
        let mut iterations = 0;
        let mut gains_current = false;
        let mut reason = StopReason::MaxIterations;
        if g0 == 0.0 {
            reason = StopReason::Gradient;
        }
        while reason == StopReason::MaxIterations && iterations < o.max_iter {
            crate::stop::check("iLQR")?;
            iterations += 1;
            // Backward pass, restarted with a larger mu while Q~_uu is not positive definite.
            let (dv1, dv2) = loop {
                crate::stop::check("iLQR")?;
                match w.backward(dims, group, mu) {
                    Some(dv) => break dv,
                    None => {
                        restarts += 1;
                        mu_increase(&mut mu, &mut delta, &o);
                        if mu > o.mu_max {
                            break (f64::NAN, f64::NAN);
                        }
                    }
                }
            };
            if dv1.is_nan() {
                reason = StopReason::RegularisationLimit;
                break;
            }
            gains_current = true;
            let scale = cost.abs();
            let expected_full = -(dv1 + dv2);
            if reg_small(mu, w) && expected_full <= o.tol_cost_rel * scale {
                reason = StopReason::ExpectedReduction;
                break;
            }
            // Forward pass with backtracking.
            let mut accepted = None;
            for &alpha in &o.alphas {
                let c = w.forward(problem, alpha, true);
                crate::stop::check("iLQR")?;
                evaluations += 1;
                let expected = -(alpha * dv1 + alpha * alpha * dv2);
                let z = (cost - c) / expected;
                if c.is_finite() && expected > 0.0 && z > o.c1 {
                    accepted = Some((c, alpha));
                    break;
                }
            }
            match accepted {
                Some((c, alpha)) => {
                    tracing::debug!(
                        iteration = iterations,
                        cost = c,
                        step = alpha,
                        mu,
                        expected = -(dv1 + dv2),
                        "iLQR step accepted"
                    );
                    std::mem::swap(&mut w.u, &mut w.u_new);
                    std::mem::swap(&mut w.x, &mut w.x_new);
                    let dj = cost - c;
                    let small = reg_small(mu, w);
                    let scale = cost.abs().max(c.abs());
                    cost = c;
                    history.push(c);
                    gains_current = false;
                    mu_decrease(&mut mu, &mut delta, &o);
                    if iterations == o.max_iter && !o.refresh_gains {
                        // The budget is spent and nothing reads the derivatives at the returned
                        // plan (no gains refresh): skip their evaluation, the costliest pass;
                        // `gnorm` stays the previous plan's.
                        if small && dj <= o.tol_cost_rel * scale {
                            reason = StopReason::CostChange;
                        }
                        continue;
                    }
                    w.derivatives(problem, group);
                    gnorm = w.gradient();
                    if gnorm <= o.tol_grad_rel * g0 {
                        reason = StopReason::Gradient;
                    } else if small && dj <= o.tol_cost_rel * scale {
                        reason = StopReason::CostChange;
                    }
                }
                None => {
                    mu_increase(&mut mu, &mut delta, &o);
                    tracing::debug!(
                        iteration = iterations,
                        cost,
                        mu,
                        "iLQR: no step accepted, regularisation raised"
                    );
                    if mu > o.mu_max {
                        reason = StopReason::RegularisationLimit;
                    }
                }
            }
        }
        tracing::debug!(iterations, cost, restarts, reason = ?reason, "iLQR done");
        if o.refresh_gains && !gains_current {
            // Gains at the returned plan (a backward pass with the final mu, raised if needed).
            let mut m = mu;
            let mut dl = delta;
            while w.backward(dims, group, m).is_none() {
                restarts += 1;
                mu_increase(&mut m, &mut dl, &o);
                if m > o.mu_max {
                    break;
                }
            }
        }
        let mut gains = w.gains.clone().expect("sized");
        if !gains.k.iter().all(|v| v.is_finite()) {
            gains.k.iter_mut().for_each(|v| *v = 0.0);
        }
        Ok(Solution {
            dims,
            plan: w.u.clone(),
            states: w.x.clone(),
            gains: Some(gains),
            cost,
            diagnostics: Diagnostics {
                iterations,
                evaluations,
                cost_history: history,
                converged: reason.is_converged(),
                grad_norm: gnorm,
                mu: Some(mu),
                cholesky_restarts: restarts,
                reason,
            },
        })
    }
}

impl Work {
    pub fn size(&mut self, dims: Dims, group: usize) {
        let Dims { n, nx, nu, d, t } = dims;
        let (gn, gp) = (group * nx, group * d);
        let groups = n / group;
        let (s, m) = (n * nx, n * nu);
        self.u.resize(t * m, 0.0);
        self.u_new.resize(t * m, 0.0);
        self.x.resize((t + 1) * s, 0.0);
        self.x_new.resize((t + 1) * s, 0.0);
        self.step_cost.resize(t, 0.0);
        self.grads.resize(t * n * d, 0.0);
        self.hess.resize(t * groups * gp * gp, 0.0);
        self.vx.resize(s, 0.0);
        self.vxx.resize(groups * gn * gn, 0.0);
        self.scratch.size(group, nx, nu);
        self.pos_all.resize(t * n * d, 0.0);
        self.kff.resize(t * m, 0.0);
        self.grad.resize(t * m, 0.0);
        self.lam.resize(s, 0.0);
        self.lam2.resize(s, 0.0);
        self.dx.resize(s, 0.0);
        match &mut self.gains {
            Some(g) if g.dims == dims && g.group == group => {}
            slot => *slot = Some(FeedbackGains::zeros(dims, group)),
        }
        let (a, b) = (&self.ev.a, &self.ev.b);
        self.btb.clear();
        for c in 0..nu {
            for e in 0..nu {
                self.btb
                    .push((0..nx).map(|r| b[r * nu + c] * b[r * nu + e]).sum());
            }
        }
        self.bta.clear();
        for c in 0..nu {
            for e in 0..nx {
                self.bta
                    .push((0..nx).map(|r| b[r * nu + c] * a[r * nx + e]).sum());
            }
        }
    }

    /// Rolls out `u^ = u + alpha k + K (x^ - x)` (with `feedback`; else the nominal plan `u`) into
    /// `u_new`, `x_new`; returns the total cost (infinite when not finite). The rollout is
    /// sequential; the steps' costs are then evaluated in parallel and summed in step order.
    pub fn forward(&mut self, p: &ControlProblem, alpha: f64, feedback: bool) -> f64 {
        let dims = self.ev.dims.expect("prepared");
        let Dims { n, nx, nu, d, t } = dims;
        let (s, m) = (n * nx, n * nu);
        self.x_new[..s].copy_from_slice(p.x0);
        let gains = self.gains.as_ref().expect("sized");
        for k in 0..t {
            if k % 1024 == 1023 && crate::stop::requested() {
                // The solver returns its stop error after this pass (see crate::stop).
                return f64::INFINITY;
            }
            let un = &mut self.u_new[k * m..(k + 1) * m];
            un.copy_from_slice(&self.u[k * m..(k + 1) * m]);
            if feedback {
                for (v, kf) in un.iter_mut().zip(&self.kff[k * m..(k + 1) * m]) {
                    *v += alpha * kf;
                }
                for i in 0..s {
                    self.dx[i] = self.x_new[k * s + i] - self.x[k * s + i];
                }
                gains.apply(k, &self.dx, un);
            }
            let (head, tail) = self.x_new.split_at_mut((k + 1) * s);
            self.ev.step(&head[k * s..], un, &mut tail[..s]);
            Evaluator::gather(
                &self.ev.pidx,
                nx,
                &tail[..s],
                &mut self.pos_all[k * n * d..(k + 1) * n * d],
            );
        }
        let (ev, costs) = (&self.ev, p.costs);
        self.step_cost
            .par_iter_mut()
            .zip(self.pos_all.par_chunks(n * d))
            .zip(self.u_new.par_chunks(m))
            .enumerate()
            .with_min_len(steps_per_task(n))
            .for_each(|(k, ((c, pos), un))| *c = ev.control_cost(un) + costs[k].value(pos));
        let c: f64 = self.step_cost.iter().sum();
        if c.is_finite() { c } else { f64::INFINITY }
    }

    /// Gradients and Hessians of every `D_k` at the nominal `x_{k+1}`, the steps in parallel.
    pub fn derivatives(&mut self, p: &ControlProblem, group: usize) {
        let Dims { n, nx, d, t, .. } = self.ev.dims.expect("prepared");
        let s = n * nx;
        let hs = (n / group) * (group * d) * (group * d);
        for k in 0..t {
            Evaluator::gather(
                &self.ev.pidx,
                nx,
                &self.x[(k + 1) * s..(k + 2) * s],
                &mut self.pos_all[k * n * d..(k + 1) * n * d],
            );
        }
        let costs = p.costs;
        self.grads
            .par_chunks_mut(n * d)
            .zip(self.hess.par_chunks_mut(hs))
            .zip(self.pos_all.par_chunks(n * d))
            .enumerate()
            .with_min_len(steps_per_task(n))
            .for_each(|(k, ((g, h), pos))| {
                if crate::stop::requested() {
                    // The solver returns its stop error after this pass (see crate::stop).
                    return;
                }
                if group == 1 {
                    costs[k].value_grad_hess_blocks(pos, g, h);
                } else {
                    costs[k].value_grad(pos, g);
                    costs[k].hess_dense(pos, h);
                }
            });
    }

    /// The exact open-loop gradient of J at the nominal plan (adjoint, from the stored position
    /// gradients) into `grad`; returns its infinity norm.
    pub fn gradient(&mut self) -> f64 {
        let Dims { n, nx, nu, d, t } = self.ev.dims.expect("prepared");
        let m = n * nu;
        let ev = &self.ev;
        self.lam.iter_mut().for_each(|v| *v = 0.0);
        for k in (0..t).rev() {
            for i in 0..n {
                for (a, &pi) in ev.pidx.iter().enumerate() {
                    self.lam[i * nx + pi] += self.grads[k * n * d + i * d + a];
                }
            }
            for i in 0..n {
                adjoint_step(
                    (&ev.r2, &ev.a, &ev.b),
                    &self.u[k * m + i * nu..k * m + (i + 1) * nu],
                    &self.lam[i * nx..(i + 1) * nx],
                    &mut self.grad[k * m + i * nu..k * m + (i + 1) * nu],
                    &mut self.lam2[i * nx..(i + 1) * nx],
                );
            }
            std::mem::swap(&mut self.lam, &mut self.lam2);
        }
        norm_inf(&self.grad)
    }

    /// Adds `l_x`, `l_xx` of `D_k` (at `x_{k+1}`) to the value function.
    pub fn add_cost_terms(&mut self, dims: Dims, group: usize, k: usize) {
        let Dims { n, nx, d, .. } = dims;
        let (gn, gp) = (group * nx, group * d);
        let pidx = &self.ev.pidx;
        for i in 0..n {
            for (a, &pa) in pidx.iter().enumerate() {
                self.vx[i * nx + pa] += self.grads[k * n * d + i * d + a];
            }
        }
        let groups = n / group;
        let hs = groups * gp * gp;
        for grp in 0..groups {
            let h = &self.hess[k * hs + grp * gp * gp..k * hs + (grp + 1) * gp * gp];
            let v = &mut self.vxx[grp * gn * gn..(grp + 1) * gn * gn];
            for ii in 0..group {
                for (a, &pa) in pidx.iter().enumerate() {
                    let row = (ii * nx + pa) * gn;
                    let hrow = (ii * d + a) * gp;
                    for jj in 0..group {
                        for (b, &pb) in pidx.iter().enumerate() {
                            v[row + jj * nx + pb] += h[hrow + jj * d + b];
                        }
                    }
                }
            }
        }
    }

    /// One backward pass with regularisation `mu`; `None` when some `Q~_uu` is not positive definite.
    /// Returns `(dV_1, dV_2) = (sum k^T Q_u, sum 0.5 k^T Q_uu k)`, summed from step `T - 1` down
    /// and over the groups in order. With one component per group the components' recursions run
    /// in parallel ([`riccati::backward_blocks`]) with the same result.
    pub fn backward(&mut self, dims: Dims, group: usize, mu: f64) -> Option<(f64, f64)> {
        if group != 1 {
            return self.backward_grouped(dims, group, mu);
        }
        let Dims { n, nx, nu, t, .. } = dims;
        let m = n * nu;
        let md = step_model(&self.ev, &self.btb, &self.bta);
        let out = &mut self.blocks;
        if !riccati::backward_blocks(
            md,
            &self.ev.pidx,
            n,
            t,
            mu,
            &self.u,
            &self.grads,
            &self.hess,
            out,
        ) {
            return None;
        }
        let gains = self.gains.as_mut().expect("sized");
        let per_step = gains.per_step();
        let (kn, fln) = (nu * nx, nu);
        for i in 0..n {
            for k in 0..t {
                gains.k[k * per_step + i * kn..k * per_step + (i + 1) * kn]
                    .copy_from_slice(&out.k[(i * t + k) * kn..(i * t + k + 1) * kn]);
                self.kff[k * m + i * fln..k * m + (i + 1) * fln]
                    .copy_from_slice(&out.kf[(i * t + k) * fln..(i * t + k + 1) * fln]);
            }
        }
        let (mut dv1, mut dv2) = (0.0, 0.0);
        for k in (0..t).rev() {
            for i in 0..n {
                dv1 += out.dv[(i * t + k) * 2];
                dv2 += out.dv[(i * t + k) * 2 + 1];
            }
        }
        (dv1.is_finite() && dv2.is_finite()).then_some((dv1, dv2))
    }

    /// [`Work::backward`] group by group on the calling thread (any `group`, also 1).
    pub fn backward_grouped(&mut self, dims: Dims, group: usize, mu: f64) -> Option<(f64, f64)> {
        let Dims { n, nx, nu, t, .. } = dims;
        let (gn, gmu) = (group * nx, group * nu);
        let groups = n / group;
        let m = n * nu;
        let (mut dv1, mut dv2) = (0.0, 0.0);
        let mut gains = self.gains.take().expect("sized");
        let per_step = gains.per_step();
        let mut ok = true;
        {
            self.vx.iter_mut().for_each(|v| *v = 0.0);
            self.vxx.iter_mut().for_each(|v| *v = 0.0);
            self.add_cost_terms(dims, group, t - 1);
            'steps: for k in (0..t).rev() {
                if k % 1024 == 0 && crate::stop::requested() {
                    // A requested stop voids the pass (the solver returns its error).
                    ok = false;
                    break 'steps;
                }
                for grp in 0..groups {
                    let md = step_model(&self.ev, &self.btb, &self.bta);
                    let kblk = &mut gains.k
                        [k * per_step + grp * gmu * gn..k * per_step + (grp + 1) * gmu * gn];
                    let kf = &mut self.kff[k * m + grp * gmu..k * m + (grp + 1) * gmu];
                    let uk = &self.u[k * m + grp * gmu..k * m + (grp + 1) * gmu];
                    let vx = &mut self.vx[grp * gn..(grp + 1) * gn];
                    let vxx = &mut self.vxx[grp * gn * gn..(grp + 1) * gn * gn];
                    let step = if gn >= riccati::DENSE_GEMM_MIN {
                        riccati::step_dense(md, group, mu, uk, vx, vxx, kblk, kf)
                    } else {
                        riccati::step_group(md, group, mu, uk, vx, vxx, kblk, kf, &mut self.scratch)
                    };
                    match step {
                        Some((a, b)) => {
                            dv1 += a;
                            dv2 += b;
                        }
                        None => {
                            ok = false;
                            break 'steps;
                        }
                    }
                }
                if k >= 1 {
                    self.add_cost_terms(dims, group, k - 1);
                }
            }
        }
        self.gains = Some(gains);
        if ok && dv1.is_finite() && dv2.is_finite() {
            Some((dv1, dv2))
        } else {
            None
        }
    }
}
