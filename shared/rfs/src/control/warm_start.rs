//! Warm starts for iLQR on the distance cost: an optimal one-to-one assignment of components to
//! target points, then the exact linear-quadratic plan that tracks the assigned (moving) targets.
//!
//! From zero controls the distance cost gives no pull towards targets farther than a few kernel
//! widths (`S = 0.5 I`: about 2 m) beyond the weak log term, so iLQR and L-BFGS leave most of a large
//! pattern (the 77-point star, up to 10 m out) empty. The authors warm-start iLQR with a tracking
//! controller that sends agent `i` to target `i`; [`assignment_tracking_plan`] does the same with an
//! optimal assignment instead of the index order:
//!
//! 1. **Assignment** ([`assign_components`]): the exact geometric solver
//!    ([`crate::metrics::assign_points`]) on the distances (by default; [`AssignmentMetric`])
//!    between each component's position and the target points of the first step, or of another
//!    time ([`assignment_tracking_plan_to`]; the controller stage assigns to the pattern where it is
//!    now, so the assignment does not also see one step of the pattern's motion). Minimising the summed Euclidean distance gives paths that do not cross
//!    in the plane (a crossing pair could be uncrossed for less, by the triangle inequality), which is
//!    what the repulsion of `J_ff` prefers. Components whose weight is below
//!    [`TrackingOptions::min_weight`] take no part, nor do the components left over when there are
//!    more components than targets: both follow [`TrackingOptions::unassigned`] (by default they
//!    coast, with zero controls: the distance cost, not the warm start, decides what to do with them).
//!    With fewer components than targets some targets stay uncovered.
//! 2. **Tracking**: minimise over the horizon `T`
//!    `sum_k [ sum_i u_{k,i}^T R u_{k,i} + w sum_{i tracked} |pos(x_{k+1,i}) - p_{a(i)}(t_{k+1})|^2 ]`,
//!    with the cost of step `k` at the state after its control, as in [`super::ControlProblem`]. The
//!    problem is exactly linear-quadratic and decouples by component; the Riccati matrices do not depend
//!    on the targets, so one backward recursion of size `nx` gives gains `K_k` shared by every tracked
//!    component, and a per-component affine recursion gives its feedforward. The result is the exact
//!    minimiser (one iLQR iteration from any plan would return the same), with feedback gains.
//!
//! # The tracking weight
//!
//! A position error `e` is corrected within one step by a control of about `e / dt^2`, whose cost is
//! `r e^2 / dt^4` (`r` the mean diagonal of `R`). The dimensionless ratio `rho = w dt^4 / r` therefore
//! fixes the closed-loop speed in steps: the discrete double integrator under this cost has its poles
//! at about `rho^(1/4)` radians per step. The authors' tracking controller uses a target weight of 4
//! against `R = 8 I` at `dt = 1 s`: `rho = 0.5`, poles near 0.84 rad per step, so an error decays in
//! about 5 steps. [`TrackingWeight::Relative`] with [`AUTHORS_RHO`] (the default) keeps that ratio at
//! any `dt` and `R`; for the CW star (`R = 6.48e6 I`, `dt = 30 s`) it gives `w = 4` per m^2 (the
//! scenario scales `R` as `dt^4`), i.e. the star is reached in about 2.5 min of a 40 min run.
//!
//! ```
//! use rfs::control::{TrackingOptions, assignment_tracking_plan};
//! let model = rfs::dynamics::double_integrator(0.1).unwrap();
//! // Two agents at rest, two fixed targets: agent 0 is nearer target 1.
//! let x0 = [1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0];
//! let targets = vec![vec![vec![-2.0, 0.0], vec![2.0, 0.0]]; 100];
//! let r = [1e-3, 0.0, 0.0, 1e-3];
//! let ws = assignment_tracking_plan(&model, &x0, &[1.0, 1.0], &targets, &r, &TrackingOptions::default())
//!     .unwrap();
//! assert_eq!(ws.assignment, vec![Some(1), Some(0)]);
//! let end = ws.state(100);
//! assert!((end[0] - 2.0).abs() < 1e-2 && (end[4] + 2.0).abs() < 1e-2);
//! ```

use super::problem::{Dims, FeedbackGains};
use crate::desired::Desired;
use crate::dynamics::LinearModel;
use crate::error::{Result, RfsError, ensure_finite};
use crate::linalg::slice::{cholesky_in_place, cholesky_solve_in_place};
use crate::metrics::{PointCost, assign_points};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// `rho = w dt^4 / r` of the authors' tracking controller (target weight 4, `R = 8 I`, `dt = 1 s`).
pub const AUTHORS_RHO: f64 = 0.5;

/// The cost of pairing a component with a target in the assignment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum AssignmentMetric {
    /// Euclidean distance between positions (the default; non-crossing paths).
    Distance,
    /// Squared Euclidean distance (the LQ cost of a transfer grows with its square).
    SquaredDistance,
}

/// What the components without a target (surplus or low-weight components) do in the plan.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Unassigned {
    /// Zero controls: they follow the free dynamics (the default).
    Coast,
    /// Track their own initial position.
    Hold,
    /// Track the centroid of the target points (per step).
    Centroid,
}

/// The tracking weight `w` of `w |pos - target|^2`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum TrackingWeight {
    /// `w` itself, per squared position unit per step.
    Absolute(f64),
    /// `w = rho r / dt^4` with `r = trace(R) / nu` and `dt` the model's step (see the module docs).
    Relative(f64),
}

/// Options of [`assignment_tracking_plan`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrackingOptions {
    /// Tracking weight; default `Relative(AUTHORS_RHO)`.
    pub weight: TrackingWeight,
    /// Assignment cost; default [`AssignmentMetric::Distance`].
    pub metric: AssignmentMetric,
    /// Components without a target; default [`Unassigned::Coast`].
    pub unassigned: Unassigned,
    /// Components with a weight below this take no target (default 0.5, the usual GM-PHD extraction
    /// threshold; every perfect-information component has weight 1).
    pub min_weight: f64,
}

impl Default for TrackingOptions {
    fn default() -> Self {
        Self {
            weight: TrackingWeight::Relative(AUTHORS_RHO),
            metric: AssignmentMetric::Distance,
            unassigned: Unassigned::Coast,
            min_weight: 0.5,
        }
    }
}

impl TrackingOptions {
    /// The tracking weight `w` for a model step `dt` and control weight `R` (`nu x nu`).
    pub fn w_track(&self, dt: f64, r: &[f64], nu: usize) -> Result<f64> {
        let w = match self.weight {
            TrackingWeight::Absolute(w) => w,
            TrackingWeight::Relative(rho) => {
                if !(dt.is_finite() && dt > 0.0) {
                    return Err(RfsError::invalid(
                        "tracking weight",
                        format!("a relative weight needs a positive model step, got dt = {dt}"),
                    ));
                }
                let rbar = (0..nu).map(|i| r[i * nu + i]).sum::<f64>() / nu as f64;
                rho * rbar / dt.powi(4)
            }
        };
        if !(w.is_finite() && w > 0.0) {
            return Err(RfsError::invalid(
                "tracking weight",
                format!("w = {w} is not a positive finite number"),
            ));
        }
        Ok(w)
    }
}

/// A tracking plan: the warm start of an iLQR solve, with the same layouts as
/// [`super::Solution`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrackingPlan {
    /// Sizes (`t` the horizon).
    pub dims: Dims,
    /// The plan `[u_0 .. u_{T-1}]`, `T * n * nu`: pass it as `init` to [`super::Ilqr::solve`].
    pub plan: Vec<f64>,
    /// Predicted states `[x_0 .. x_T]` under the plan, `(T + 1) * n * nx`.
    pub states: Vec<f64>,
    /// The tracking LQR gains (`group = 1`; zero for coasting components): `u_k + K_k (x_k - xbar_k)`
    /// tracks the assigned targets from perturbed states.
    pub gains: FeedbackGains,
    /// For each component, the index of its target point (`None`: no target).
    pub assignment: Vec<Option<usize>>,
    /// The tracking weight used.
    pub w_track: f64,
    /// The LQ objective of the plan (control cost plus tracking cost).
    pub tracking_cost: f64,
}

impl TrackingPlan {
    /// Controls of step `k`, `n * nu`.
    pub fn controls(&self, k: usize) -> &[f64] {
        self.dims.step_controls(&self.plan, k)
    }
    /// Predicted state at step `k` (`0..=T`), `n * nx`.
    pub fn state(&self, k: usize) -> &[f64] {
        self.dims.step_state(&self.states, k)
    }
}

/// The target points of a horizon starting at tick `k`: step `j` holds the points at
/// `t_{k+j+1} = (k + j + 1) dt`, computed exactly as the controller stage computes the desired
/// mixtures of its costs.
pub fn targets_over_horizon(
    desired: &Desired,
    k: u64,
    dt: f64,
    horizon: usize,
) -> Vec<Vec<Vec<f64>>> {
    (0..horizon)
        .map(|j| desired.points_at((k + j as u64 + 1) as f64 * dt))
        .collect()
}

/// Optimal one-to-one assignment of components (positions stacked, `n * d`) to `targets` (each of
/// dimension `d`) under `metric`: for each component, its target, `None` for the surplus when
/// `n > targets.len()`. Exact and deterministic ([`crate::metrics::assign_points`]: sparse candidate
/// pairs from a grid, certified optimal by a dual check).
pub fn assign_components(
    positions: &[f64],
    d: usize,
    targets: &[Vec<f64>],
    metric: AssignmentMetric,
) -> Result<Vec<Option<usize>>> {
    if d == 0 || !positions.len().is_multiple_of(d) {
        return Err(RfsError::invalid(
            "assignment positions",
            format!("length {} is not a multiple of d = {d}", positions.len()),
        ));
    }
    ensure_finite("assignment positions", positions)?;
    for (j, t) in targets.iter().enumerate() {
        if t.len() != d {
            return Err(RfsError::dimension(
                format!("assignment target {j}"),
                d,
                t.len(),
            ));
        }
        ensure_finite("assignment target", t)?;
    }
    let agents: Vec<&[f64]> = positions.chunks_exact(d).collect();
    let idx: Vec<usize> = (0..d).collect();
    let cost = match metric {
        AssignmentMetric::Distance => PointCost::Distance,
        AssignmentMetric::SquaredDistance => PointCost::SquaredDistance,
    };
    Ok(assign_points(&agents, targets, &idx, cost)?.a_to_b)
}

/// Row-major `a (r x k) * b (k x c)`.
fn matmul(a: &[f64], b: &[f64], r: usize, k: usize, c: usize) -> Vec<f64> {
    let mut out = vec![0.0; r * c];
    for i in 0..r {
        for q in 0..k {
            let aiq = a[i * k + q];
            for j in 0..c {
                out[i * c + j] += aiq * b[q * c + j];
            }
        }
    }
    out
}

/// Row-major transpose of `a (r x c)`.
fn transpose(a: &[f64], r: usize, c: usize) -> Vec<f64> {
    let mut out = vec![0.0; r * c];
    for i in 0..r {
        for j in 0..c {
            out[j * r + i] = a[i * c + j];
        }
    }
    out
}

/// The assignment-tracking warm start (see the module documentation).
///
/// - `model`: the per-component dynamics; `x0`: stacked initial states, `n * nx`;
/// - `weights`: the components' mixture weights, `n` (below [`TrackingOptions::min_weight`]: no
///   target);
/// - `targets_per_step`: `T` steps, step `j` the target points at `t_{k+j+1}` (every step the same
///   number of points, each of the model's position dimension; see [`targets_over_horizon`]); the
///   assignment uses step 0 and keeps the pairing for the whole horizon;
/// - `r`: the control weight, `nu x nu` row-major, symmetric positive definite.
pub fn assignment_tracking_plan(
    model: &LinearModel,
    x0: &[f64],
    weights: &[f64],
    targets_per_step: &[Vec<Vec<f64>>],
    r: &[f64],
    opts: &TrackingOptions,
) -> Result<TrackingPlan> {
    let first = targets_per_step.first().map_or(&[][..], |v| v.as_slice());
    assignment_tracking_plan_to(model, x0, weights, first, targets_per_step, r, opts)
}

/// [`assignment_tracking_plan`] with the assignment made against `assign_to` (one point per
/// target, the same indices as every step of `targets_per_step`) instead of the targets of the
/// first step. A moving pattern is best assigned where it is now (the targets at the current
/// time, in the pattern's own frame), so the assignment does not see one step of the pattern's
/// own motion: a star rotating at the orbital rate moves up to 3 m per 30 s step at its tips at
/// 10,000 points, more than its spacing.
pub fn assignment_tracking_plan_to(
    model: &LinearModel,
    x0: &[f64],
    weights: &[f64],
    assign_to: &[Vec<f64>],
    targets_per_step: &[Vec<Vec<f64>>],
    r: &[f64],
    opts: &TrackingOptions,
) -> Result<TrackingPlan> {
    tracking_plan(
        model,
        x0,
        weights,
        PlanAssignment::Exact { assign_to },
        targets_per_step,
        r,
        opts,
    )
}

/// How [`tracking_plan`] pairs components with targets.
#[derive(Debug, Clone)]
pub enum PlanAssignment<'a> {
    /// The exact optimal assignment of the eligible components (weight at least
    /// [`TrackingOptions::min_weight`]) to `assign_to` (one point per target).
    Exact {
        /// The target points to assign to.
        assign_to: &'a [Vec<f64>],
    },
    /// Given by the caller: per component, its target (the caller decides eligibility).
    Given(Vec<Option<usize>>),
}

/// The LQ plan tracking the targets of `how` (see [`assignment_tracking_plan_to`]).
pub fn tracking_plan(
    model: &LinearModel,
    x0: &[f64],
    weights: &[f64],
    how: PlanAssignment<'_>,
    targets_per_step: &[Vec<Vec<f64>>],
    r: &[f64],
    opts: &TrackingOptions,
) -> Result<TrackingPlan> {
    let (nx, nu) = (model.nx(), model.nu());
    let pidx = &model.position_indices;
    let d = pidx.len();
    if nx == 0 || nu == 0 || d == 0 || pidx.iter().any(|&i| i >= nx) {
        return Err(RfsError::invalid(
            "tracking model",
            "needs positive dimensions and position indices below nx",
        ));
    }
    if !x0.len().is_multiple_of(nx) {
        return Err(RfsError::invalid(
            "tracking x0",
            format!("length {} is not a multiple of nx = {nx}", x0.len()),
        ));
    }
    ensure_finite("tracking x0", x0)?;
    let n = x0.len() / nx;
    if weights.len() != n {
        return Err(RfsError::dimension("tracking weights", n, weights.len()));
    }
    if r.len() != nu * nu {
        return Err(RfsError::dimension("tracking R", nu * nu, r.len()));
    }
    ensure_finite("tracking R", r)?;
    let mut l = r.to_vec();
    if !cholesky_in_place(&mut l, nu) {
        return Err(RfsError::NotSpd {
            what: "tracking R".into(),
        });
    }
    let t = targets_per_step.len();
    if t == 0 {
        return Err(RfsError::invalid(
            "tracking horizon",
            "needs at least one step of targets",
        ));
    }
    let m = targets_per_step[0].len();
    for (k, step) in targets_per_step.iter().enumerate() {
        if step.len() != m {
            return Err(RfsError::dimension(
                format!("tracking targets of step {k}"),
                m,
                step.len(),
            ));
        }
        for p in step {
            if p.len() != d {
                return Err(RfsError::dimension("tracking target point", d, p.len()));
            }
            ensure_finite("tracking target point", p)?;
        }
    }
    let w = opts.w_track(model.dt, r, nu)?;

    // 1. Assignment of the eligible components to the targets.
    let assignment = match how {
        PlanAssignment::Exact { assign_to } => {
            let eligible: Vec<usize> = (0..n).filter(|&i| weights[i] >= opts.min_weight).collect();
            let mut pos = Vec::with_capacity(eligible.len() * d);
            for &i in &eligible {
                pos.extend(pidx.iter().map(|&p| x0[i * nx + p]));
            }
            let mut assignment = vec![None; n];
            let t_assign = std::time::Instant::now();
            if assign_to.len() != m {
                return Err(RfsError::dimension(
                    "tracking assignment targets",
                    m,
                    assign_to.len(),
                ));
            }
            for (e, a) in eligible
                .iter()
                .zip(assign_components(&pos, d, assign_to, opts.metric)?)
            {
                assignment[*e] = a;
            }
            tracing::debug!(
                assign_ms = t_assign.elapsed().as_secs_f64() * 1e3,
                "warm start assignment"
            );
            assignment
        }
        PlanAssignment::Given(a) => {
            if a.len() != n {
                return Err(RfsError::dimension("tracking assignment", n, a.len()));
            }
            if let Some(j) = a.iter().flatten().find(|&&j| j >= m) {
                return Err(RfsError::invalid(
                    "tracking assignment",
                    format!("target {j} is beyond the {m} targets"),
                ));
            }
            a
        }
    };

    // 2. Shared Riccati recursion: V_k(x) = 0.5 x^T S_k x + s_k^T x, V_T = 0; the cost of step k is
    // w |C x_{k+1} - ref|^2, so W_{k+1} = w |C x - ref|^2 + V_{k+1} has Hessian H_k = S_{k+1} + 2 w C^T C.
    let a: Vec<f64> = (0..nx * nx).map(|i| model.a[(i / nx, i % nx)]).collect();
    let b: Vec<f64> = (0..nx * nu).map(|i| model.b[(i / nu, i % nu)]).collect();
    ensure_finite("tracking model A", &a)?;
    ensure_finite("tracking model B", &b)?;
    let bt = transpose(&b, nx, nu);
    let mut s_mat = vec![0.0; nx * nx];
    // Per step: K_k (nu x nx), G_k = M_k^-1 B^T (nu x nx), Acl_k^T (nx x nx).
    let mut ks = vec![0.0; t * nu * nx];
    let mut gs = vec![0.0; t * nu * nx];
    let mut aclt = vec![0.0; t * nx * nx];
    for k in (0..t).rev() {
        let mut h = s_mat.clone();
        for &p in pidx {
            h[p * nx + p] += 2.0 * w;
        }
        let hb = matmul(&h, &b, nx, nx, nu);
        let mut mm = matmul(&bt, &hb, nu, nx, nu);
        for i in 0..nu {
            for j in 0..nu {
                mm[i * nu + j] += r[i * nu + j] + r[j * nu + i];
            }
        }
        for i in 0..nu {
            for j in 0..i {
                let v = 0.5 * (mm[i * nu + j] + mm[j * nu + i]);
                mm[i * nu + j] = v;
                mm[j * nu + i] = v;
            }
        }
        if !cholesky_in_place(&mut mm, nu) {
            return Err(RfsError::NotSpd {
                what: format!("tracking 2 R + B^T H B at step {k}"),
            });
        }
        let mut g = bt.clone();
        cholesky_solve_in_place(&mm, nu, &mut g, nx);
        let ha = matmul(&h, &a, nx, nx, nx);
        let mut kk = matmul(&g, &ha, nu, nx, nx);
        kk.iter_mut().for_each(|v| *v = -*v);
        let mut acl = a.clone();
        let bk = matmul(&b, &kk, nx, nu, nx);
        acl.iter_mut().zip(&bk).for_each(|(x, y)| *x += y);
        // S_k = Acl^T H Acl + 2 K^T R K (the symmetric, round-off-robust form), symmetrised.
        let at = transpose(&acl, nx, nx);
        let mut sk = matmul(&at, &matmul(&h, &acl, nx, nx, nx), nx, nx, nx);
        let rk = matmul(r, &kk, nu, nu, nx);
        let krk = matmul(&transpose(&kk, nu, nx), &rk, nx, nu, nx);
        sk.iter_mut().zip(&krk).for_each(|(x, y)| *x += 2.0 * y);
        for i in 0..nx {
            for j in 0..i {
                let v = 0.5 * (sk[i * nx + j] + sk[j * nx + i]);
                sk[i * nx + j] = v;
                sk[j * nx + i] = v;
            }
        }
        s_mat = sk;
        ks[k * nu * nx..(k + 1) * nu * nx].copy_from_slice(&kk);
        gs[k * nu * nx..(k + 1) * nu * nx].copy_from_slice(&g);
        aclt[k * nx * nx..(k + 1) * nx * nx].copy_from_slice(&at);
    }

    // 3. Per component (in parallel, each into its own rows): the reference, the affine
    // recursion s_k = Acl_k^T h_k with h_k = s_{k+1} - 2 w C^T ref_{k+1}, feedforward
    // kff_k = -G_k h_k, and the rollout with the terms of its tracking cost in order.
    let dims = Dims { n, nx, nu, d, t };
    let (sn, mn) = (n * nx, n * nu);
    let terms = t * (nu + d);
    let mut plan_c = vec![0.0; n * t * nu];
    let mut states_c = vec![0.0; n * t * nx];
    let mut terms_c = vec![0.0; n * terms];
    let mut tracked_c = vec![false; n];
    // Per thread: the reference, the feedforward, s, h, x and x' of one component.
    type Scratch = (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>);
    let one = |i: usize,
               plan_i: &mut [f64],
               states_i: &mut [f64],
               terms_i: &mut [f64],
               (refs, kff, sv, hv, x, xn): &mut Scratch|
     -> bool {
        let tracked = match assignment[i] {
            Some(j) => {
                for k in 0..t {
                    refs[k * d..(k + 1) * d].copy_from_slice(&targets_per_step[k][j]);
                }
                true
            }
            None => match opts.unassigned {
                Unassigned::Coast => false,
                Unassigned::Hold => {
                    for k in 0..t {
                        for (a_, &p) in pidx.iter().enumerate() {
                            refs[k * d + a_] = x0[i * nx + p];
                        }
                    }
                    true
                }
                Unassigned::Centroid => {
                    if m == 0 {
                        false
                    } else {
                        for k in 0..t {
                            for a_ in 0..d {
                                refs[k * d + a_] =
                                    targets_per_step[k].iter().map(|p| p[a_]).sum::<f64>()
                                        / m as f64;
                            }
                        }
                        true
                    }
                }
            },
        };
        if tracked {
            sv.iter_mut().for_each(|v| *v = 0.0);
            for k in (0..t).rev() {
                hv.copy_from_slice(sv);
                for (a_, &p) in pidx.iter().enumerate() {
                    hv[p] -= 2.0 * w * refs[k * d + a_];
                }
                let g = &gs[k * nu * nx..(k + 1) * nu * nx];
                for c in 0..nu {
                    kff[k * nu + c] = -(0..nx).map(|q| g[c * nx + q] * hv[q]).sum::<f64>();
                }
                let at = &aclt[k * nx * nx..(k + 1) * nx * nx];
                for rr in 0..nx {
                    sv[rr] = (0..nx).map(|q| at[rr * nx + q] * hv[q]).sum();
                }
            }
        }
        x.copy_from_slice(&x0[i * nx..(i + 1) * nx]);
        let mut e_at = 0;
        for k in 0..t {
            let u = &mut plan_i[k * nu..(k + 1) * nu];
            if tracked {
                let kk = &ks[k * nu * nx..(k + 1) * nu * nx];
                for c in 0..nu {
                    u[c] = kff[k * nu + c] + (0..nx).map(|q| kk[c * nx + q] * x[q]).sum::<f64>();
                }
            }
            model.step_into(x, u, xn);
            for rr in 0..nu {
                let ru: f64 = (0..nu).map(|c| r[rr * nu + c] * u[c]).sum();
                terms_i[e_at] = u[rr] * ru;
                e_at += 1;
            }
            if tracked {
                for (a_, &p) in pidx.iter().enumerate() {
                    let e = xn[p] - refs[k * d + a_];
                    terms_i[e_at] = w * e * e;
                    e_at += 1;
                }
            }
            states_i[k * nx..(k + 1) * nx].copy_from_slice(xn);
            std::mem::swap(x, xn);
        }
        tracked
    };
    plan_c
        .par_chunks_mut(t * nu)
        .zip(states_c.par_chunks_mut(t * nx))
        .zip(terms_c.par_chunks_mut(terms))
        .zip(tracked_c.par_iter_mut())
        .enumerate()
        .with_min_len(64)
        .for_each_init(
            || {
                let v = |len| vec![0.0; len];
                (v(t * d), v(t * nu), v(nx), v(nx), v(nx), v(nx))
            },
            |scratch, (i, (((p, st), te), tr))| *tr = one(i, p, st, te, scratch),
        );
    // Gathered step-major, and the tracking cost summed in the order of the components and
    // steps (the order of a sequential pass: the same total on any number of threads).
    let mut plan = vec![0.0; t * mn];
    let mut states = vec![0.0; (t + 1) * sn];
    states[..sn].copy_from_slice(x0);
    let mut gains = FeedbackGains::zeros(dims, 1);
    let per_step = gains.per_step();
    let mut tracking_cost = 0.0;
    for i in 0..n {
        for k in 0..t {
            plan[k * mn + i * nu..k * mn + (i + 1) * nu]
                .copy_from_slice(&plan_c[(i * t + k) * nu..(i * t + k + 1) * nu]);
            states[(k + 1) * sn + i * nx..(k + 1) * sn + (i + 1) * nx]
                .copy_from_slice(&states_c[(i * t + k) * nx..(i * t + k + 1) * nx]);
            if tracked_c[i] {
                gains.k[k * per_step + i * nu * nx..k * per_step + (i + 1) * nu * nx]
                    .copy_from_slice(&ks[k * nu * nx..(k + 1) * nu * nx]);
            }
        }
        let used = if tracked_c[i] { terms } else { t * nu };
        for v in &terms_c[i * terms..i * terms + used] {
            tracking_cost += v;
        }
    }
    ensure_finite("tracking plan", &plan)?;
    Ok(TrackingPlan {
        dims,
        plan,
        states,
        gains,
        assignment,
        w_track: w,
        tracking_cost,
    })
}
