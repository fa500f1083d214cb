//! The control problem over a horizon, its validation, rollouts, the total cost and its exact adjoint
//! gradient, and the result types shared by the solvers.

use crate::cost::PositionCost;
use crate::dynamics::LinearModel;
use crate::error::{Result, RfsError, ensure_finite};
use crate::linalg::slice::{cholesky_in_place, norm_inf};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Steps per rayon task when the steps' costs are evaluated in parallel: at least
/// [`PAR_MIN_WORK`] component evaluations per task, so small problems stay on the calling thread
/// (the result is the same either way).
#[doc(hidden)] // not API: public for the unit tests
pub fn steps_per_task(n: usize) -> usize {
    PAR_MIN_WORK.div_ceil(n.max(1))
}

/// Fewest component-cost evaluations worth a rayon task.
pub(crate) const PAR_MIN_WORK: usize = 256;

/// One finite-horizon problem: `n` components sharing the model `x' = A x + B u`, starting from the
/// stacked state `x0` (`n * nx`), with control weight `R` and one position cost per step.
///
/// The total cost of a plan `U = [u_0 .. u_{T-1}]` (each `u_k` stacked over components, `n * nu`) is
/// `J(U) = sum_k [ sum_i u_{k,i}^T R u_{k,i} + D_k(pos(X_{k+1})) ]`: the cost of step `k` is evaluated at
/// the state *after* its control, as in the authors' code.
#[derive(Clone, Copy)]
pub struct ControlProblem<'a> {
    /// The per-component dynamics.
    pub model: &'a LinearModel,
    /// Stacked initial state, `n * nx`.
    pub x0: &'a [f64],
    /// Control weight, row-major `nu x nu`, symmetric positive definite.
    pub r: &'a [f64],
    /// One cost per step (`T = costs.len()`), each over the `n` components' positions.
    pub costs: &'a [&'a dyn PositionCost],
}

impl std::fmt::Debug for ControlProblem<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ControlProblem")
            .field("model", &self.model.name)
            .field("x0", &self.x0)
            .field("r", &self.r)
            .field("horizon", &self.costs.len())
            .finish()
    }
}

/// The sizes of a validated problem.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Dims {
    /// Number of components.
    pub n: usize,
    /// State dimension of one component.
    pub nx: usize,
    /// Control dimension of one component.
    pub nu: usize,
    /// Position dimension of one component.
    pub d: usize,
    /// Horizon (number of controls per component).
    pub t: usize,
}

impl Dims {
    /// The controls of step `k` in a plan of these sizes, `n * nu`.
    pub fn step_controls<'a>(&self, plan: &'a [f64], k: usize) -> &'a [f64] {
        let m = self.n * self.nu;
        &plan[k * m..(k + 1) * m]
    }
    /// The states of step `k` (`0..=T`) in predicted states of these sizes, `n * nx`.
    pub fn step_state<'a>(&self, states: &'a [f64], k: usize) -> &'a [f64] {
        let s = self.n * self.nx;
        &states[k * s..(k + 1) * s]
    }
    /// Length of a plan, `t * n * nu`.
    pub fn plan_len(&self) -> usize {
        self.t * self.n * self.nu
    }
    /// Length of a state trajectory, `(t + 1) * n * nx`.
    pub fn states_len(&self) -> usize {
        (self.t + 1) * self.n * self.nx
    }
}

impl<'a> ControlProblem<'a> {
    /// Builds and validates a problem.
    pub fn new(
        model: &'a LinearModel,
        x0: &'a [f64],
        r: &'a [f64],
        costs: &'a [&'a dyn PositionCost],
    ) -> Result<Self> {
        let p = Self {
            model,
            x0,
            r,
            costs,
        };
        p.validate()?;
        Ok(p)
    }

    /// Horizon `T`.
    pub fn horizon(&self) -> usize {
        self.costs.len()
    }

    /// The same problem over the first `min(horizon, T)` steps (a prediction horizon).
    pub fn truncated(&self, horizon: usize) -> ControlProblem<'a> {
        ControlProblem {
            costs: &self.costs[..horizon.min(self.costs.len())],
            ..*self
        }
    }

    /// Checks every size, that `x0`, `R`, `A`, `B` are finite and that `R` is symmetric positive
    /// definite; returns the sizes.
    pub fn validate(&self) -> Result<Dims> {
        let (nx, nu) = (self.model.nx(), self.model.nu());
        if nx == 0 || nu == 0 {
            return Err(RfsError::invalid(
                "control model",
                "state and control dimensions must be positive",
            ));
        }
        if self.model.a.ncols() != nx || self.model.b.nrows() != nx {
            return Err(RfsError::dimension(
                "control model B rows",
                nx,
                self.model.b.nrows(),
            ));
        }
        ensure_finite("control model A", self.model.a.as_slice())?;
        ensure_finite("control model B", self.model.b.as_slice())?;
        let d = self.model.position_indices.len();
        if d == 0 || self.model.position_indices.iter().any(|&i| i >= nx) {
            return Err(RfsError::invalid(
                "control model position indices",
                format!("must be non-empty and below nx = {nx}"),
            ));
        }
        if !self.x0.len().is_multiple_of(nx) {
            return Err(RfsError::invalid(
                "control x0",
                format!("length {} is not a multiple of nx = {nx}", self.x0.len()),
            ));
        }
        ensure_finite("control x0", self.x0)?;
        let n = self.x0.len() / nx;
        if self.r.len() != nu * nu {
            return Err(RfsError::dimension(
                "control weight R",
                nu * nu,
                self.r.len(),
            ));
        }
        ensure_finite("control weight R", self.r)?;
        let scale = norm_inf(self.r);
        for i in 0..nu {
            for j in 0..i {
                if (self.r[i * nu + j] - self.r[j * nu + i]).abs() > 1e-9 * scale {
                    return Err(RfsError::NotSpd {
                        what: "control weight R (not symmetric)".into(),
                    });
                }
            }
        }
        let mut l = self.r.to_vec();
        if !cholesky_in_place(&mut l, nu) {
            return Err(RfsError::NotSpd {
                what: "control weight R".into(),
            });
        }
        if self.costs.is_empty() {
            return Err(RfsError::invalid(
                "control horizon",
                "the problem needs at least one step (one cost)",
            ));
        }
        for (k, c) in self.costs.iter().enumerate() {
            if c.dim() != d {
                return Err(RfsError::dimension(
                    format!("control cost {k} position dimension"),
                    d,
                    c.dim(),
                ));
            }
            if c.len() != n {
                return Err(RfsError::dimension(
                    format!("control cost {k} component count"),
                    n,
                    c.len(),
                ));
            }
        }
        Ok(Dims {
            n,
            nx,
            nu,
            d,
            t: self.costs.len(),
        })
    }
}

/// Why a solver stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum StopReason {
    /// The gradient is below the (relative) gradient tolerance.
    Gradient,
    /// The relative cost decrease of the last accepted step is below the cost tolerance.
    CostChange,
    /// iLQR: the predicted reduction of a full step is below the cost tolerance.
    ExpectedReduction,
    /// The iteration budget is spent.
    MaxIterations,
    /// No step along the search direction satisfied the line-search conditions.
    LineSearchFailed,
    /// iLQR: the regularisation exceeded its maximum.
    RegularisationLimit,
    /// Nothing to optimise (no components).
    Empty,
}

impl StopReason {
    /// True for the reasons that mean a (local) optimum was reached.
    pub fn is_converged(self) -> bool {
        matches!(
            self,
            StopReason::Gradient
                | StopReason::CostChange
                | StopReason::ExpectedReduction
                | StopReason::Empty
        )
    }
}

/// What a solve did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Diagnostics {
    /// Iterations (iLQR: backward + forward passes, rejected ones included; L-BFGS: line searches).
    pub iterations: usize,
    /// Cost evaluations (rollouts).
    pub evaluations: usize,
    /// Cost at the start and after every accepted iteration.
    pub cost_history: Vec<f64>,
    /// True when a convergence criterion was met.
    pub converged: bool,
    /// Infinity norm of the exact gradient of `J` with respect to the plan, at the returned plan
    /// (iLQR without `refresh_gains` that spent its iteration budget: at the plan before it).
    pub grad_norm: f64,
    /// iLQR: the final Levenberg-Marquardt parameter; `None` for L-BFGS.
    pub mu: Option<f64>,
    /// iLQR: backward passes restarted because the regularised `Q_uu` was not positive definite.
    pub cholesky_restarts: usize,
    /// Why the solver stopped.
    pub reason: StopReason,
}

impl Diagnostics {
    /// The diagnostics of a problem with nothing to optimise ([`StopReason::Empty`]).
    pub fn empty(mu: Option<f64>) -> Self {
        Self {
            iterations: 0,
            evaluations: 0,
            cost_history: vec![0.0],
            converged: true,
            grad_norm: 0.0,
            mu,
            cholesky_restarts: 0,
            reason: StopReason::Empty,
        }
    }
}

/// Time-varying feedback gains `K_k` of an iLQR solution. Step `k` holds `n / group` blocks, each a
/// row-major `(group * nu) x (group * nx)` matrix acting on the states of `group` consecutive
/// components: `group = n` for the dense (coupled) Hessian, `group = 1` for per-component blocks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FeedbackGains {
    /// Sizes of the problem the gains belong to.
    pub dims: Dims,
    /// Components per block.
    pub group: usize,
    /// The gains, step after step.
    pub k: Vec<f64>,
}

impl FeedbackGains {
    pub(crate) fn zeros(dims: Dims, group: usize) -> Self {
        let group = group.max(1);
        let per_step = dims.n * group * dims.nu * dims.nx;
        Self {
            dims,
            group,
            k: vec![0.0; dims.t * per_step],
        }
    }

    /// Floats per step.
    pub fn per_step(&self) -> usize {
        self.dims.n * self.group * self.dims.nu * self.dims.nx
    }

    /// `out += K_step dx` (`dx`: `n * nx`, `out`: `n * nu`).
    pub fn apply(&self, step: usize, dx: &[f64], out: &mut [f64]) {
        let Dims { n, nx, nu, .. } = self.dims;
        let g = self.group;
        let (rows, cols) = (g * nu, g * nx);
        let base = step * self.per_step();
        for grp in 0..n / g {
            let blk = &self.k[base + grp * rows * cols..base + (grp + 1) * rows * cols];
            let xs = &dx[grp * cols..(grp + 1) * cols];
            let us = &mut out[grp * rows..(grp + 1) * rows];
            for (r, u) in us.iter_mut().enumerate() {
                let row = &blk[r * cols..(r + 1) * cols];
                *u += row.iter().zip(xs).map(|(a, b)| a * b).sum::<f64>();
            }
        }
    }
}

/// A solved plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Solution {
    /// Sizes.
    pub dims: Dims,
    /// The whole plan `[u_0 .. u_{T-1}]`, `T * n * nu`.
    pub plan: Vec<f64>,
    /// Predicted states `[x_0 .. x_T]` under the plan, `(T + 1) * n * nx`; empty when not kept
    /// ([`Solution::keep_plan_only`]).
    pub states: Vec<f64>,
    /// Feedback gains (iLQR only).
    pub gains: Option<FeedbackGains>,
    /// Total cost `J` of the plan.
    pub cost: f64,
    /// Solver diagnostics.
    pub diagnostics: Diagnostics,
}

impl Solution {
    /// Drops the predicted states and the gains, keeping the plan: what a receding controller
    /// reads on later ticks (it shifts the plan), so its state and snapshot are a fraction of the
    /// size (at 10,000 agents and horizon 10: 2.4 MB instead of about 22 MB).
    pub fn keep_plan_only(&mut self) {
        self.states = Vec::new();
        self.gains = None;
    }

    /// The controls of the first step, `n * nu`.
    pub fn first_controls(&self) -> &[f64] {
        self.controls(0)
    }
    /// Controls of step `k`.
    pub fn controls(&self, k: usize) -> &[f64] {
        self.dims.step_controls(&self.plan, k)
    }
    /// Predicted state at step `k` (`0..=T`).
    pub fn state(&self, k: usize) -> &[f64] {
        self.dims.step_state(&self.states, k)
    }
}

/// Flat copies of the model and weights, and the scratch of rollouts and adjoint sweeps. Reused
/// between calls: no allocation once sized.
#[derive(Debug, Clone, Default)]
pub struct Evaluator {
    pub(crate) dims: Option<Dims>,
    pub(crate) nx: usize,
    pub(crate) nu: usize,
    /// A, row-major nx x nx.
    pub(crate) a: Vec<f64>,
    /// B, row-major nx x nu.
    pub(crate) b: Vec<f64>,
    /// R + R^T (the Hessian of u^T R u), row-major nu x nu.
    pub(crate) r2: Vec<f64>,
    pub(crate) r: Vec<f64>,
    pub(crate) pidx: Vec<usize>,
    /// States (T+1) * n * nx.
    pub(crate) xs: Vec<f64>,
    /// Positions and position gradients of every step, `t * n * d`.
    pub(crate) pos_all: Vec<f64>,
    pub(crate) gpos_all: Vec<f64>,
    pub(crate) lam: Vec<f64>,
    pub(crate) lam2: Vec<f64>,
    pub(crate) step_cost: Vec<f64>,
}

impl Evaluator {
    /// An empty evaluator; [`Evaluator::prepare`] sizes it.
    pub fn new() -> Self {
        Self::default()
    }

    /// Validates the problem and copies the model; returns the sizes.
    pub fn prepare(&mut self, p: &ControlProblem) -> Result<Dims> {
        let dims = p.validate()?;
        let Dims { n, nx, nu, d, t } = dims;
        self.a.clear();
        self.b.clear();
        for r in 0..nx {
            for c in 0..nx {
                self.a.push(p.model.a[(r, c)]);
            }
            for c in 0..nu {
                self.b.push(p.model.b[(r, c)]);
            }
        }
        self.r.clear();
        self.r.extend_from_slice(p.r);
        self.r2.clear();
        for i in 0..nu {
            for j in 0..nu {
                self.r2.push(p.r[i * nu + j] + p.r[j * nu + i]);
            }
        }
        self.pidx.clear();
        self.pidx.extend_from_slice(&p.model.position_indices);
        self.xs.resize((t + 1) * n * nx, 0.0);
        self.pos_all.resize(t * n * d, 0.0);
        self.gpos_all.resize(t * n * d, 0.0);
        self.lam.resize(n * nx, 0.0);
        self.lam2.resize(n * nx, 0.0);
        self.step_cost.resize(t, 0.0);
        self.nx = nx;
        self.nu = nu;
        self.dims = Some(dims);
        Ok(dims)
    }

    /// `out = A x + B u` for every component (`x`: `n * nx`, `u`: `n * nu`).
    #[inline]
    pub(crate) fn step(&self, x: &[f64], u: &[f64], out: &mut [f64]) {
        let (nx, nu) = (self.nx, self.nu);
        let n = x.len() / nx;
        for i in 0..n {
            let xi = &x[i * nx..(i + 1) * nx];
            let ui = &u[i * nu..(i + 1) * nu];
            for r in 0..nx {
                let ar = &self.a[r * nx..(r + 1) * nx];
                let br = &self.b[r * nu..(r + 1) * nu];
                let mut s = 0.0;
                for c in 0..nx {
                    s += ar[c] * xi[c];
                }
                for c in 0..nu {
                    s += br[c] * ui[c];
                }
                out[i * nx + r] = s;
            }
        }
    }

    /// `sum_i u_i^T R u_i` over the components of one step.
    #[inline]
    pub(crate) fn control_cost(&self, u: &[f64]) -> f64 {
        let nu = self.nu;
        let mut s = 0.0;
        for ui in u.chunks_exact(nu) {
            for r in 0..nu {
                let mut t = 0.0;
                for c in 0..nu {
                    t += self.r[r * nu + c] * ui[c];
                }
                s += ui[r] * t;
            }
        }
        s
    }

    /// Gathers the positions of a stacked state into `pos`.
    #[inline]
    pub(crate) fn gather(pidx: &[usize], nx: usize, x: &[f64], pos: &mut [f64]) {
        let d = pidx.len();
        for (i, xi) in x.chunks_exact(nx).enumerate() {
            for (a, &pi) in pidx.iter().enumerate() {
                pos[i * d + a] = xi[pi];
            }
        }
    }

    /// Rolls out the plan from `x0` into `self.xs`.
    pub(crate) fn rollout(&mut self, x0: &[f64], u: &[f64]) {
        let dims = self.dims.expect("prepared");
        let (s, m) = (dims.n * dims.nx, dims.n * dims.nu);
        let mut xs = std::mem::take(&mut self.xs);
        xs[..s].copy_from_slice(x0);
        for k in 0..dims.t {
            let (head, tail) = xs.split_at_mut((k + 1) * s);
            self.step(&head[k * s..], &u[k * m..(k + 1) * m], &mut tail[..s]);
        }
        self.xs = xs;
    }

    /// Gathers the positions of every step's state `x_{k+1}` into `pos_all` (`t * n * d`).
    fn gather_all(&mut self) {
        let Dims { n, nx, d, t, .. } = self.dims.expect("prepared");
        let s = n * nx;
        for k in 0..t {
            Self::gather(
                &self.pidx,
                nx,
                &self.xs[(k + 1) * s..(k + 2) * s],
                &mut self.pos_all[k * n * d..(k + 1) * n * d],
            );
        }
    }

    /// The total cost of a plan (rollout included): the steps' costs in parallel, summed in
    /// forward order.
    pub(crate) fn cost(&mut self, p: &ControlProblem, u: &[f64]) -> f64 {
        let Dims { n, nu, d, .. } = self.dims.expect("prepared");
        self.rollout(p.x0, u);
        self.gather_all();
        let mut step_cost = std::mem::take(&mut self.step_cost);
        let this = &*self;
        step_cost
            .par_iter_mut()
            .zip(this.pos_all.par_chunks(n * d))
            .zip(u.par_chunks(n * nu))
            .enumerate()
            .with_min_len(steps_per_task(n))
            .for_each(|(k, ((c, pos), uk))| *c = this.control_cost(uk) + p.costs[k].value(pos));
        let total = step_cost.iter().fold(0.0, |acc, c| acc + c);
        self.step_cost = step_cost;
        total
    }

    /// The total cost and its exact gradient with respect to the plan, by the adjoint (costate)
    /// recursion `lambda_T = P^T grad D_{T-1}(x_T)`, `g_k = (R + R^T) u_k + B^T lambda_{k+1}`,
    /// `lambda_k = A^T lambda_{k+1} + P^T grad D_{k-1}(x_k)`. The steps' position gradients are
    /// computed in parallel, the recursion is sequential.
    pub(crate) fn cost_grad(&mut self, p: &ControlProblem, u: &[f64], grad: &mut [f64]) -> f64 {
        let dims = self.dims.expect("prepared");
        self.rollout(p.x0, u);
        self.gather_all();
        let Dims { n, nx, nu, d, t } = dims;
        let m = n * nu;
        let mut step_cost = std::mem::take(&mut self.step_cost);
        let mut gpos = std::mem::take(&mut self.gpos_all);
        {
            let this = &*self;
            step_cost
                .par_iter_mut()
                .zip(gpos.par_chunks_mut(n * d))
                .zip(this.pos_all.par_chunks(n * d))
                .zip(u.par_chunks(m))
                .enumerate()
                .with_min_len(steps_per_task(n))
                .for_each(|(k, (((c, g), pos), uk))| {
                    let dk = p.costs[k].value_grad(pos, g);
                    *c = this.control_cost(uk) + dk;
                });
        }
        self.lam.iter_mut().for_each(|v| *v = 0.0);
        for k in (0..t).rev() {
            // lambda_{k+1} += P^T grad D_k(x_{k+1}).
            let gk = &gpos[k * n * d..(k + 1) * n * d];
            for i in 0..n {
                for (a, &pi) in self.pidx.iter().enumerate() {
                    self.lam[i * nx + pi] += gk[i * d + a];
                }
            }
            let uk = &u[k * m..(k + 1) * m];
            // g_k and lambda_k = A^T lambda_{k+1}.
            for i in 0..n {
                adjoint_step(
                    (&self.r2, &self.a, &self.b),
                    &uk[i * nu..(i + 1) * nu],
                    &self.lam[i * nx..(i + 1) * nx],
                    &mut grad[k * m + i * nu..k * m + (i + 1) * nu],
                    &mut self.lam2[i * nx..(i + 1) * nx],
                );
            }
            std::mem::swap(&mut self.lam, &mut self.lam2);
        }
        let total = step_cost.iter().sum();
        self.step_cost = step_cost;
        self.gpos_all = gpos;
        total
    }
}

/// One component's step of the adjoint (backward) pass of the gradient: its gradient in its
/// controls `u`, `g = R2 u + B^T lambda` (`R2 = R + R^T`), and `A^T lambda`, the costate one step
/// earlier (before the cost's own term is added), each summed in a fixed order. `(r2, a, b)` are
/// the component's row-major `nu x nu`, `nx x nx` and `nx x nu` matrices.
pub(crate) fn adjoint_step(
    (r2, a, b): (&[f64], &[f64], &[f64]),
    u: &[f64],
    lambda: &[f64],
    g: &mut [f64],
    at_lambda: &mut [f64],
) {
    let (nu, nx) = (u.len(), lambda.len());
    for (c, gc) in g.iter_mut().enumerate() {
        let mut t = 0.0;
        for e in 0..nu {
            t += r2[c * nu + e] * u[e];
        }
        for (r, lr) in lambda.iter().enumerate() {
            t += b[r * nu + c] * lr;
        }
        *gc = t;
    }
    for (c, v) in at_lambda.iter_mut().enumerate() {
        let mut t = 0.0;
        for (r, lr) in lambda.iter().enumerate() {
            t += a[r * nx + c] * lr;
        }
        *v = t;
    }
}

/// The total cost `J` of a plan (`T * n * nu`).
pub fn total_cost(problem: &ControlProblem, plan: &[f64]) -> Result<f64> {
    let mut ev = Evaluator::new();
    let dims = ev.prepare(problem)?;
    check_plan(&dims, plan)?;
    Ok(ev.cost(problem, plan))
}

/// The total cost and its exact gradient (adjoint), written into `grad` (`T * n * nu`).
pub fn cost_gradient(problem: &ControlProblem, plan: &[f64], grad: &mut [f64]) -> Result<f64> {
    let mut ev = Evaluator::new();
    let dims = ev.prepare(problem)?;
    check_plan(&dims, plan)?;
    if grad.len() != dims.plan_len() {
        return Err(RfsError::dimension(
            "gradient buffer",
            dims.plan_len(),
            grad.len(),
        ));
    }
    Ok(ev.cost_grad(problem, plan, grad))
}

/// The states `[x_0 .. x_T]` under a plan, `(T + 1) * n * nx`.
pub fn rollout(problem: &ControlProblem, plan: &[f64]) -> Result<Vec<f64>> {
    let mut ev = Evaluator::new();
    let dims = ev.prepare(problem)?;
    check_plan(&dims, plan)?;
    ev.rollout(problem.x0, plan);
    Ok(ev.xs.clone())
}

#[doc(hidden)] // not API: public for the unit tests
pub fn check_plan(dims: &Dims, plan: &[f64]) -> Result<()> {
    if plan.len() != dims.plan_len() {
        return Err(RfsError::dimension(
            "control plan",
            dims.plan_len(),
            plan.len(),
        ));
    }
    ensure_finite("control plan", plan)
}
