//! The safety filter's quadratic programme for one cluster of coupled agents: the controls
//! nearest the planned ones (least squares) under pair rows `g . (u_e - u_f) >= h` and the
//! per-entry bound `|u_a| <= b`.
//!
//! Two solvers, chosen by the cluster's size:
//! - [`hildreth`]: over-relaxed dual coordinate ascent in a fixed order. No set-up and fast for a
//!   few dozen rows, but its rate falls with the square of the cluster's diameter (each row's
//!   dual step reaches only its two agents), so a cluster of thousands of pairs does not converge.
//! - [`interior_point`]: Clarabel's primal-dual interior point method on the sparse problem (a
//!   sparse LDL of its KKT system each iteration), whose iteration count does not grow with the
//!   cluster; it also proves a programme infeasible instead of running out of sweeps.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, SupportedConeT,
};

/// Sweeps of the dual coordinate ascent on a small cluster.
pub(super) const SWEEPS: usize = 2000;
/// Sweeps tried on a large cluster before the interior point method takes over.
pub(super) const SWEEPS_LARGE: usize = 100;
/// Clusters with more rows than this are large.
pub(super) const SMALL: usize = 48;
/// Over-relaxation of each pair's dual step (projected successive over-relaxation converges for
/// any factor in (0, 2); 1 is Hildreth's method).
const OVERRELAX: f64 = 1.5;
/// A solve stops (or is accepted) when no row is short by more than this, m.
pub(super) const TOLERANCE: f64 = 5e-7;
/// The interior point method is asked for this much more than each row needs, m: its answer is
/// met to about 1e-8 relative, which keeps it inside [`TOLERANCE`].
const IPM_TIGHTEN: f64 = 2e-7;
/// Interior point iterations at most (a well-posed cluster takes 10-30).
const IPM_ITERATIONS: u32 = 100;
/// The cost per metre a row of an infeasible programme is missed by (its elastic variable);
/// far above any row's multiplier, so every row that can be met is.
const ELASTIC: f64 = 1e4;

/// A row `g . (u_e - u_f) >= h` (cluster-local agents `e`, `f`).
pub(super) struct Row<'a> {
    pub e: usize,
    pub f: usize,
    pub g: &'a [f64],
    pub h: f64,
    /// `2 |g|^2`: the row's dual curvature.
    gg: f64,
}

impl<'a> Row<'a> {
    pub(super) fn new(e: usize, f: usize, g: &'a [f64], h: f64) -> Self {
        let gg = 2.0 * g.iter().map(|v| v * v).sum::<f64>();
        Self { e, f, g, h, gg }
    }

    /// `g . (u_e - u_f)`.
    fn value(&self, u: &[f64]) -> f64 {
        let nu = self.g.len();
        (0..nu)
            .map(|a| self.g[a] * (u[self.e * nu + a] - u[self.f * nu + a]))
            .sum()
    }
}

/// The largest shortfall of `u` on the rows and the bound, m (0 if all are met).
pub(super) fn shortfall(u: &[f64], rows: &[Row], bound: Option<f64>) -> f64 {
    let worst = rows.iter().fold(0.0_f64, |w, r| w.max(r.h - r.value(u)));
    match bound {
        Some(b) => u.iter().fold(worst, |w, v| w.max(v - b).max(-b - v)),
        None => worst,
    }
}

/// The cluster's programme from `u` (the planned controls, bounded): small clusters by
/// [`hildreth`], large ones by a short run of it and then, if that did not converge, by
/// [`interior_point`] from the planned controls. Whether every row is met within [`TOLERANCE`].
pub(super) fn solve(u: &mut [f64], rows: &[Row], nu: usize, bound: Option<f64>) -> bool {
    if rows.len() <= SMALL {
        return hildreth(u, rows, nu, bound, SWEEPS);
    }
    let planned = u.to_vec();
    if hildreth(u, rows, nu, bound, SWEEPS_LARGE) {
        return true;
    }
    u.copy_from_slice(&planned);
    interior_point(u, rows, nu, bound)
}

/// Hildreth's method from `u` (the planned controls): the nearest controls with every row met
/// and within the bound, `u = u0 + sum lambda_r g_r (e_e - e_f)`, `lambda >= 0`, one coordinate at
/// a time in a fixed order, over-relaxed, at most `sweeps` sweeps. Whether every row is met
/// within [`TOLERANCE`].
pub(super) fn hildreth(
    u: &mut [f64],
    rows: &[Row],
    nu: usize,
    bound: Option<f64>,
    sweeps: usize,
) -> bool {
    let mut lam = vec![0.0; rows.len()];
    // Bound multipliers: upper (u <= b) and lower (u >= -b) per entry.
    let mut up = vec![0.0; u.len()];
    let mut lo = vec![0.0; u.len()];
    for _ in 0..sweeps {
        for (r, l) in rows.iter().zip(lam.iter_mut()) {
            let step = (OVERRELAX * (r.h - r.value(u)) / r.gg).max(-*l);
            if step != 0.0 {
                *l += step;
                for a in 0..nu {
                    u[r.e * nu + a] += step * r.g[a];
                    u[r.f * nu + a] -= step * r.g[a];
                }
            }
        }
        if let Some(b) = bound {
            for k in 0..u.len() {
                // u <= b: multiplier pulls down; u >= -b: pushes up.
                let s = (u[k] - b).max(-up[k]);
                up[k] += s;
                u[k] -= s;
                let s = (-b - u[k]).max(-lo[k]);
                lo[k] += s;
                u[k] += s;
            }
        }
        // Every row's shortfall once the sweep is done (a row's own step can pass it, and later
        // rows' steps move it back).
        if shortfall(u, rows, bound) <= TOLERANCE {
            return true;
        }
    }
    false
}

/// The same programme by Clarabel's interior point method, from the planned controls `u`
/// (replaced by the solution). Whether every row is met within [`TOLERANCE`].
///
/// An infeasible programme (no control within the bound keeps every pair apart) is solved again
/// with every row elastic (`g . (u_e - u_f) + xi >= h`, `xi >= 0`, at a cost of [`ELASTIC`] per
/// metre of `xi`): the rows that can be met are, and the rest are missed by as little as the
/// bound allows (the filter then brakes their pairs). If even that fails, `u` is left as it is.
pub(super) fn interior_point(u: &mut [f64], rows: &[Row], nu: usize, bound: Option<f64>) -> bool {
    match clarabel_solve(u, rows, nu, bound, false) {
        Outcome::Solved(w) => u.copy_from_slice(&w),
        Outcome::Infeasible => {
            if let Outcome::Solved(w) = clarabel_solve(u, rows, nu, bound, true) {
                u.copy_from_slice(&w);
            }
        }
        Outcome::Failed => {}
    }
    shortfall(u, rows, bound) <= TOLERANCE
}

/// What a Clarabel solve gave.
enum Outcome {
    Solved(Vec<f64>),
    Infeasible,
    Failed,
}

/// The programme (elastic or not) by Clarabel, from the planned controls `u0`.
///
/// The variables are scaled to metres (`w = s u`, `s` the rows' mean `|g|`), so that the rows'
/// coefficients are of order one whatever the model's step: `min 1/2 |w - w0|^2 (+ ELASTIC sum xi)`
/// subject to `-(g / s) . (w_e - w_f) (- xi) <= -h` (`xi >= 0`) and `|w_a| <= s b`, all in one
/// nonnegative cone.
fn clarabel_solve(
    u0: &[f64],
    rows: &[Row],
    nu: usize,
    bound: Option<f64>,
    elastic: bool,
) -> Outcome {
    let n = u0.len();
    let s = rows
        .iter()
        .map(|r| r.g.iter().map(|v| v * v).sum::<f64>().sqrt())
        .sum::<f64>()
        / rows.len().max(1) as f64;
    if !(s.is_finite() && s > 0.0) {
        return Outcome::Failed;
    }
    let nvar = if elastic { n + rows.len() } else { n };
    let (mut ri, mut ci, mut v) = (Vec::new(), Vec::new(), Vec::new());
    let mut b = Vec::with_capacity(2 * rows.len() + 2 * n);
    for (k, r) in rows.iter().enumerate() {
        for a in 0..nu {
            if r.g[a] != 0.0 {
                ri.extend([k, k]);
                ci.extend([r.e * nu + a, r.f * nu + a]);
                v.extend([-r.g[a] / s, r.g[a] / s]);
            }
        }
        if elastic {
            ri.push(k);
            ci.push(n + k);
            v.push(-1.0);
        }
        b.push(-(r.h + IPM_TIGHTEN));
    }
    let mut m = rows.len();
    if elastic {
        for k in 0..rows.len() {
            ri.push(m + k);
            ci.push(n + k);
            v.push(-1.0);
            b.push(0.0);
        }
        m += rows.len();
    }
    if let Some(bound) = bound {
        for k in 0..n {
            ri.extend([m + 2 * k, m + 2 * k + 1]);
            ci.extend([k, k]);
            v.extend([1.0, -1.0]);
            b.extend([s * bound, s * bound]);
        }
        m += 2 * n;
    }
    let a = CscMatrix::new_from_triplets(m, nvar, ri, ci, v);
    let p =
        CscMatrix::new_from_triplets(nvar, nvar, (0..n).collect(), (0..n).collect(), vec![1.0; n]);
    let mut q: Vec<f64> = u0.iter().map(|x| -s * x).collect();
    q.resize(nvar, ELASTIC);
    let cones: [SupportedConeT<f64>; 1] = [NonnegativeConeT(m)];
    let settings = DefaultSettings {
        verbose: false,
        max_iter: IPM_ITERATIONS,
        ..DefaultSettings::default()
    };
    let Ok(mut solver) = DefaultSolver::new(&p, &q, &a, &b, &cones, settings) else {
        return Outcome::Failed;
    };
    solver.solve();
    let status = solver.solution.status;
    tracing::trace!(
        ?status,
        rows = rows.len(),
        agents = n / nu.max(1),
        elastic,
        iterations = solver.solution.iterations,
        ms = solver.solution.solve_time * 1e3,
        "safety programme"
    );
    match status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {}
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
            return Outcome::Infeasible;
        }
        _ => {
            tracing::debug!(
                ?status,
                rows = rows.len(),
                elastic,
                "safety programme not solved"
            );
            return Outcome::Failed;
        }
    }
    let w = &solver.solution.x[..n];
    if w.iter().any(|x| !x.is_finite()) {
        return Outcome::Failed;
    }
    Outcome::Solved(
        w.iter()
            .map(|wk| match bound {
                Some(b) => (wk / s).clamp(-b, b),
                None => wk / s,
            })
            .collect(),
    )
}
