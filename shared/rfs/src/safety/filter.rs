//! The safety filter: the smallest change to a tick's controls that keeps every pair of estimated
//! agents at least `d` apart over the next step.
//!
//! For each pair that comes near (its relative motion closer than `d` plus a buffer), the filter
//! takes a plane between the two (normal `n`: the line of sight at the start of the step, or the
//! direction of the planned closest approach if the pair is on its side of it) and asks that the
//! pair stay on its own side of it at the step's sub-steps and a one-step coast:
//! `n . (C A(tau_s) (x_i - x_j) + C B(tau_s) (u_i - u_j)) >= d + bend`, linear in the two controls,
//! exact under the model's zero-order hold. A half-space is convex, so the chords between
//! sub-steps that satisfy it satisfy it too, and `bend` allows for the curve's departure from its
//! chords (buffered Voronoi cells, Zhou et al. 2017, over a step of the agents' own dynamics): at
//! first twice the pair's own bend under the current controls, raised when a solve bends it more.
//! Each round adds, per pair, the one sub-step its controls miss by most (for the double
//! integrator every sub-step's constraint is parallel, so one suffices). The controls closest to
//! the planned ones (least squares) under these constraints and the per-axis control bound are a
//! quadratic programme per cluster of coupled agents ([`super::qp`]: dual coordinate ascent for
//! small clusters, an interior point method for large ones); the clusters are independent and
//! run in parallel, and a cluster no new constraint reached keeps its solution from the round
//! before. The result is checked on each pair's curved path (its chords bent by the pair's
//! relative acceleration), pairs still or newly too close get constraints, and the programme is
//! solved again (at most [`ROUNDS`] times). Pairs the last solve leaves too close (no feasible control
//! within the bound: two agents already too close and too fast) brake: each accelerates away from
//! its neighbours along the line of sight at the bound, and the report counts it.
//!
//! Under imperfect information the agents are the estimate's components of weight at least
//! `min_weight`, and a pair must keep `d + k (s_i + s_j)` apart, `s` the square root of the trace of
//! a component's position covariance.

use super::near::near_pairs;
use super::qp;
use super::separation::segment_min;
use crate::dynamics::LinearModel;
use crate::error::{Result, RfsError};
use crate::mixture::Mixture;
use rayon::prelude::*;
use std::collections::BTreeMap;

/// Rounds of solve-and-check before the filter brakes the pairs still too close.
pub const ROUNDS: usize = 16;
/// Samples per step of the coast after the step: a pair must stay apart if both stopped thrusting
/// at the end of the step for `coast_steps` more steps, which bounds how fast it may close (without it, a pair
/// could end a step just apart and closing too fast for any bounded control to stop it).
const COAST: usize = 4;
/// Steps of coast at most (`safety.coast_steps`).
pub const MAX_COAST_STEPS: usize = 16;
/// Chords per sub-step of the final check's polyline.
const CURVE: usize = 8;
/// The solver asks each pair for this much more than it needs, m (it stops when no row is short
/// by more than [`qp::TOLERANCE`]).
const TIGHTEN: f64 = 1e-6;
/// Pairs whose path comes within `d` times this of their requirement are constrained.
const BUFFER_FACTOR: f64 = 0.2;
/// A new pair's plane asks its chords for this many times its bend under the current controls.
const BEND_GROWTH: f64 = 2.0;

/// The largest tilt of a closing pair's plane, rad (see [`tilted`]).
const MAX_TILT: f64 = 0.35;

/// The normal `n` of a closing pair's plane turned in the first two position axes by up to
/// [`MAX_TILT`], so that the two pass each other instead of stopping face to face (the deadlock
/// of a symmetric head-on approach, where the least change has no sideways part). The turn grows
/// with how head-on the planned relative motion (`r0` now, `r_end` at the end of the step) is,
/// goes the way the pair already passes (else each keeps to its right, the other on its left)
/// and is halved until the pair is on its side of the plane now (`n . r0 >= need`). Any unit
/// normal keeps the pair `need` apart, so the guarantee is the same.
fn tilted(n: &[f64], r0: &[f64], r_end: &[f64], need: f64) -> Vec<f64> {
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(p, q)| p * q).sum::<f64>();
    let step: Vec<f64> = r_end.iter().zip(r0).map(|(a, b)| a - b).collect();
    let (len0, len_step) = (dot(r0, r0).sqrt(), dot(&step, &step).sqrt());
    if n.len() < 2 || len_step < 1e-12 || len0 < 1e-12 {
        return n.to_vec();
    }
    let closing = -dot(&step, r0) / (len0 * len_step);
    if closing <= 0.0 {
        return n.to_vec();
    }
    let cross = r0[0] * step[1] - r0[1] * step[0];
    let side = if cross < -1e-3 * len0 * len_step {
        -1.0
    } else {
        1.0
    };
    let mut a = side * MAX_TILT * closing;
    for _ in 0..4 {
        let (sin, cos) = a.sin_cos();
        let mut t = n.to_vec();
        t[0] = n[0] * cos - n[1] * sin;
        t[1] = n[0] * sin + n[1] * cos;
        if dot(&t, r0) >= need {
            return t;
        }
        a *= 0.5;
    }
    n.to_vec()
}

/// What one application of the filter did.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SafetyReport {
    /// Pairs constrained.
    pub pairs: u64,
    /// Agents (components) whose control the filter changed.
    pub adjusted: u64,
    /// Agents braked because no control within the bound kept them apart.
    pub braked: u64,
    /// Solve-and-check rounds run.
    pub rounds: u32,
    /// Cluster solves that stopped at the sweep limit before meeting every constraint.
    pub unconverged: u64,
}

/// The filter of a model (see the module documentation).
#[derive(Debug, Clone)]
pub struct SafetyFilter {
    /// The minimum separation `d`.
    pub min_separation: f64,
    /// `k`: the margin per standard deviation of each estimate's position (0 under perfect
    /// information).
    pub sigma_margin: f64,
    /// Bound on every control entry, `|u_a| <= b` (`None`: unbounded).
    pub max_control: Option<f64>,
    /// Components lighter than this are not agents: their controls pass unchanged.
    pub min_weight: f64,
    /// `(C A(tau_s), C B(tau_s))` (row-major, position rows) at `tau_s = s dt / S`, `s = 1..=S`.
    subs: Vec<(Vec<f64>, Vec<f64>)>,
    /// The same after the step and a coast (zero control) of `m dt / COAST`, `m = 1..=COAST K`
    /// (`K` the coast's steps).
    coast: Vec<(Vec<f64>, Vec<f64>)>,
    pidx: Vec<usize>,
    nx: usize,
    nu: usize,
    /// Sub-step length, s.
    h: f64,
}

/// A cluster's agents and their controls.
type Solved = Vec<(usize, Vec<f64>)>;

/// Every agent's positions at the instants of the step and the coast (see `SafetyFilter::path`).
type Path = Vec<Vec<f64>>;

/// A pair's plane `n . p >= target`: at each instant `g . (u_e - u_f) >= target - nc`, and which
/// instants are in the programme.
#[derive(Debug, Clone)]
struct Plane {
    rows: Vec<(Vec<f64>, f64)>,
    taken: Vec<bool>,
    target: f64,
}

/// One constraint `g . (u_e - u_f) >= h` (`g` at `g0..g0 + nu` of the cluster's coefficients).
#[derive(Debug, Clone, Copy)]
struct Con {
    e: usize,
    f: usize,
    g0: usize,
    h: f64,
}

impl SafetyFilter {
    /// The filter for steps of `model`, checked at `count` sub-steps (`sub` is the model over
    /// `dt / count`) and over a coast of `coast_steps` steps after the step.
    pub fn new(
        model: &LinearModel,
        sub: &LinearModel,
        count: usize,
        min_separation: f64,
        sigma_margin: f64,
        max_control: Option<f64>,
        coast_steps: usize,
    ) -> Result<Self> {
        if !(min_separation.is_finite() && min_separation > 0.0) {
            return Err(RfsError::invalid(
                "safety.min_separation",
                format!("{min_separation} is not a positive distance"),
            ));
        }
        if let Some(b) = max_control
            && !(b.is_finite() && b > 0.0)
        {
            return Err(RfsError::invalid(
                "safety.max_control",
                format!("{b} is not a positive bound"),
            ));
        }
        if !(1..=MAX_COAST_STEPS).contains(&coast_steps) {
            return Err(RfsError::invalid(
                "safety.coast_steps",
                format!("{coast_steps} is not between 1 and {MAX_COAST_STEPS}"),
            ));
        }
        if count == 0 || sub.nx() != model.nx() || sub.nu() != model.nu() {
            return Err(RfsError::invalid(
                "safety.substeps",
                "needs at least one sub-step of the same model",
            ));
        }
        let (nx, nu) = (model.nx(), model.nu());
        let pidx = model.position_indices.clone();
        let mut a = nalgebra::DMatrix::<f64>::identity(nx, nx);
        let mut b = nalgebra::DMatrix::<f64>::zeros(nx, nu);
        let rows = |m: &nalgebra::DMatrix<f64>| -> Vec<f64> {
            pidx.iter()
                .flat_map(|&p| (0..m.ncols()).map(move |c| m[(p, c)]))
                .collect()
        };
        let mut subs = Vec::with_capacity(count);
        for _ in 0..count {
            b = &sub.a * &b + &sub.b;
            a = &sub.a * &a;
            subs.push((rows(&a), rows(&b)));
        }
        // Coasting `coast_steps` more steps: the free response A(sigma) after the step.
        let mut free = Vec::with_capacity(count * coast_steps);
        let mut f = nalgebra::DMatrix::<f64>::identity(nx, nx);
        for _ in 0..count * coast_steps {
            f = &sub.a * &f;
            free.push(f.clone());
        }
        let per = count.div_ceil(COAST).max(1);
        let coast = free
            .iter()
            .skip(per - 1)
            .step_by(per)
            .map(|fm| (rows(&(fm * &a)), rows(&(fm * &b))))
            .collect();
        Ok(Self {
            min_separation,
            sigma_margin,
            max_control,
            min_weight: 0.5,
            subs,
            coast,
            pidx,
            nx,
            nu,
            h: sub.dt,
        })
    }

    /// Filters `controls` (one row of `nu` per component of `est`) in place.
    pub fn apply(&self, est: &Mixture, controls: &mut [f64]) -> Result<SafetyReport> {
        let (nx, nu) = (self.nx, self.nu);
        let n = est.len();
        if controls.len() != n * nu || est.dim() != nx {
            return Err(RfsError::dimension(
                "safety filter controls",
                n * nu,
                controls.len(),
            ));
        }
        let planned = controls.to_vec();
        if let Some(b) = self.max_control {
            controls.iter_mut().for_each(|v| *v = v.clamp(-b, b));
        }
        let agents: Vec<usize> = (0..n)
            .filter(|&i| {
                est.weights()[i] >= self.min_weight && est.mean(i).iter().all(|v| v.is_finite())
            })
            .collect();
        let mut report = SafetyReport::default();
        if agents.len() >= 2 {
            let margin: Vec<f64> = agents
                .iter()
                .map(|&i| {
                    let c = est.cov(i);
                    let tr: f64 = self.pidx.iter().map(|&p| c[p * nx + p]).sum();
                    self.sigma_margin * tr.max(0.0).sqrt()
                })
                .collect();
            let x: Vec<&[f64]> = agents.iter().map(|&i| est.mean(i)).collect();
            let u0: Vec<f64> = agents
                .iter()
                .flat_map(|&i| controls[i * nu..(i + 1) * nu].iter().copied())
                .collect();
            let u = self.filter(&x, &u0, &margin, &mut report);
            for (e, &i) in agents.iter().enumerate() {
                controls[i * nu..(i + 1) * nu].copy_from_slice(&u[e * nu..(e + 1) * nu]);
            }
        }
        report.adjusted = (0..n)
            .filter(|&i| controls[i * nu..(i + 1) * nu] != planned[i * nu..(i + 1) * nu])
            .count() as u64;
        if report.braked > 0 {
            tracing::warn!(
                braked = report.braked,
                pairs = report.pairs,
                "safety filter: no control within the bound keeps every pair {} m apart; braking",
                self.min_separation
            );
        }
        Ok(report)
    }

    /// The filtered controls of agents `x` planning `u0` (bounded already), with margins.
    fn filter(
        &self,
        x: &[&[f64]],
        u0: &[f64],
        margin: &[f64],
        report: &mut SafetyReport,
    ) -> Vec<f64> {
        let nu = self.nu;
        let need = |e: usize, f: usize| self.min_separation + margin[e] + margin[f];
        // What the straight segments between instants must keep under controls `u` for the
        // curve to keep `need`: the pair's own bend, `h^2 / 8 |u_e - u_f|`.
        let bend_of = |u: &[f64], e: usize, f: usize| -> f64 {
            let r2: f64 = (0..nu)
                .map(|a| (u[e * nu + a] - u[f * nu + a]).powi(2))
                .sum();
            self.h * self.h / 8.0 * r2.sqrt()
        };
        // Each agent's share of any pair's requirement beyond `d`: its margin and its part of
        // the bend (`|u_e - u_f| <= |u_e| + |u_f|`).
        let own = |u: &[f64]| -> Vec<f64> {
            (0..margin.len())
                .map(|e| {
                    let r2: f64 = u[e * nu..(e + 1) * nu].iter().map(|v| v * v).sum();
                    margin[e] + self.h * self.h / 8.0 * r2.sqrt()
                })
                .collect()
        };
        let buffer = BUFFER_FACTOR * self.min_separation;
        // The pairs whose curved path under `u` comes closer than `need + slack`: found by
        // their chords (which the curve can undercut by its bend), checked on the curve.
        let too_close = |path: &[Vec<f64>], u: &[f64], slack: f64| -> Vec<(usize, usize)> {
            let req = |e: usize, f: usize| need(e, f) + bend_of(u, e, f);
            let base = self.min_separation + slack;
            near_pairs(path, self.pidx.len(), &own(u), base, slack, &req)
                .into_iter()
                .filter(|&(e, f)| {
                    // Within rounding of the requirement is kept.
                    self.curve_min(path, u, e, f) < (need(e, f) + slack) * (1.0 - 1e-9)
                })
                .collect()
        };
        let mut u = u0.to_vec();
        // Each constrained pair's plane (fixed when the pair is first constrained) and the
        // instants constrained so far.
        let mut planes: BTreeMap<(usize, usize), Plane> = BTreeMap::new();
        let mut cons: Vec<Con> = Vec::new();
        let mut coef: Vec<f64> = Vec::new();
        let mut solved = BTreeMap::new();
        // The last round's path and near pairs, when it added nothing (its controls are final).
        let mut settled: Option<(Path, Vec<(usize, usize)>)> = None;
        for round in 0..ROUNDS {
            let t_round = std::time::Instant::now();
            let path = self.path(x, &u);
            // Every round constrains each pair that comes near and has no constraint yet (the
            // first, those of the plan; later ones, those the change brought near), and adds an
            // instant to a constrained pair that a solve left too close.
            let near = too_close(&path, &u, buffer);
            let before = cons.len();
            for &(e, f) in &near {
                let new = !planes.contains_key(&(e, f));
                // The chords between instants must keep the pair's bend more than `need`: at
                // first twice its bend under the current controls (the solve may change them).
                let plane = planes.entry((e, f)).or_insert_with(|| {
                    self.plane(x, &u, e, f, need(e, f) + BEND_GROWTH * bend_of(&u, e, f))
                });
                // The instant the current controls miss by most (for a new pair, the tightest
                // even if met): one constraint per pair and round keeps the programme
                // small and well conditioned (for the double integrator every instant's
                // constraint is parallel, so the tightest implies the others).
                let du: Vec<f64> = (0..nu).map(|a| u[e * nu + a] - u[f * nu + a]).collect();
                let pick = plane
                    .rows
                    .iter()
                    .enumerate()
                    .filter(|(k, _)| !plane.taken[*k])
                    .map(|(k, (g, nc))| {
                        let gu: f64 = g.iter().zip(&du).map(|(a, b)| a * b).sum();
                        let len = g.iter().map(|v| v * v).sum::<f64>().sqrt();
                        (k, (plane.target - nc - gu) / len)
                    })
                    .fold(None, |m: Option<(usize, f64)>, v| match m {
                        Some(m) if m.1 >= v.1 => Some(m),
                        _ => Some(v),
                    });
                let mut push = |g: &[f64], h: f64| {
                    cons.push(Con {
                        e,
                        f,
                        g0: coef.len(),
                        h,
                    });
                    coef.extend_from_slice(g);
                };
                match pick {
                    Some((k, miss)) if new || miss > qp::TOLERANCE => {
                        plane.taken[k] = true;
                        let (g, nc) = &plane.rows[k];
                        push(g, plane.target - nc);
                    }
                    _ if !new => {
                        // Every instant it needs is met, and its curve still dips below `need`
                        // between them (the solve grew its bend): raise its plane by the
                        // shortfall (and half as much again) and constrain its instants anew
                        // (the old rows are implied by the new).
                        let short = need(e, f) - self.curve_min(&path, &u, e, f);
                        if short > 0.0 {
                            plane.target += 1.5 * short + TIGHTEN;
                            for (k, (g, nc)) in plane.rows.iter().enumerate() {
                                if plane.taken[k] {
                                    push(g, plane.target - nc);
                                }
                            }
                        }
                    }
                    _ => {}
                }
            }
            if cons.len() == before {
                settled = Some((path, near));
                break;
            }
            let t_found = t_round.elapsed();
            report.rounds = round as u32 + 1;
            u = self.solve(u0, &cons, &coef, &mut solved, report);
            tracing::trace!(
                round,
                pairs = planes.len(),
                rows = cons.len(),
                added = cons.len() - before,
                find_ms = t_found.as_secs_f64() * 1e3,
                solve_ms = (t_round.elapsed() - t_found).as_secs_f64() * 1e3,
                "safety round"
            );
        }
        report.pairs = planes.len() as u64;
        // Pairs still too close: brake them. (Those of a settled last round are among its near
        // pairs, found with a slack.)
        let (path, close) = match settled {
            Some((path, near)) => {
                let close: Vec<(usize, usize)> = near
                    .into_iter()
                    .filter(|&(e, f)| self.curve_min(&path, &u, e, f) < need(e, f) * (1.0 - 1e-9))
                    .collect();
                (path, close)
            }
            None => {
                let path = self.path(x, &u);
                let close = too_close(&path, &u, 0.0);
                (path, close)
            }
        };
        if !close.is_empty() {
            let d = self.pidx.len();
            let bound = self
                .max_control
                .unwrap_or_else(|| u0.iter().map(|v| v.abs()).fold(0.0, f64::max));
            let mut dir = vec![0.0; x.len() * d];
            let mut braked = vec![false; x.len()];
            for &(e, f) in &close {
                let los = self.line_of_sight(&path, e, f);
                for k in 0..d {
                    dir[e * d + k] += los[k];
                    dir[f * d + k] -= los[k];
                }
                braked[e] = true;
                braked[f] = true;
            }
            for (e, _) in braked.iter().enumerate().filter(|b| *b.1) {
                // Away from the neighbours along the position axes the controls act on (one
                // control per position axis; other models brake to zero control).
                let v = &dir[e * d..(e + 1) * d];
                let top = v.iter().map(|c| c.abs()).fold(0.0, f64::max);
                for a in 0..nu {
                    u[e * nu + a] = if nu == d && top > 0.0 {
                        bound * v[a] / top
                    } else {
                        0.0
                    };
                }
            }
            report.braked = braked.iter().filter(|b| **b).count() as u64;
        }
        u
    }

    /// Positions of every agent at the `S + 1` instants of the step (row-major, `d` per agent).
    /// (and of the coast after it, which the constraints also hold).
    fn path(&self, x: &[&[f64]], u: &[f64]) -> Vec<Vec<f64>> {
        let (nx, nu, d) = (self.nx, self.nu, self.pidx.len());
        let mut out = Vec::with_capacity(self.subs.len() + self.coast.len() + 1);
        out.push(
            x.iter()
                .flat_map(|xi| self.pidx.iter().map(move |&p| xi[p]))
                .collect(),
        );
        for (ca, cb) in self.subs.iter().chain(&self.coast) {
            let mut p = vec![0.0; x.len() * d];
            for (e, xi) in x.iter().enumerate() {
                let ui = &u[e * nu..(e + 1) * nu];
                for r in 0..d {
                    let ax: f64 = (0..nx).map(|c| ca[r * nx + c] * xi[c]).sum();
                    let bu: f64 = (0..nu).map(|c| cb[r * nu + c] * ui[c]).sum();
                    p[e * d + r] = ax + bu;
                }
            }
            out.push(p);
        }
        out
    }

    /// A lower bound on the distance of pair `(e, f)` along its curved path: over each sub-step
    /// of the step the chord bent by the pair's relative acceleration (`-a h^2 t (1 - t) / 2` at
    /// `t` in [0, 1]; the coast is straight), as a polyline of [`CURVE`] chords per sub-step, less
    /// what the curve can bend away from them.
    fn curve_min(&self, path: &[Vec<f64>], u: &[f64], e: usize, f: usize) -> f64 {
        let (d, nu) = (self.pidx.len(), self.nu);
        // One control per position axis (double integrator, Clohessy-Wiltshire); other models
        // are taken as straight between instants.
        let a: Vec<f64> = (0..d)
            .map(|k| {
                if nu == d {
                    u[e * nu + k] - u[f * nu + k]
                } else {
                    0.0
                }
            })
            .collect();
        let a_len = a.iter().map(|v| v * v).sum::<f64>().sqrt();
        let h2 = self.h * self.h;
        let residual = a_len * h2 / (8.0 * (CURVE * CURVE) as f64);
        let rel = |p: &[f64]| -> Vec<f64> { (0..d).map(|k| p[e * d + k] - p[f * d + k]).collect() };
        let rels: Vec<Vec<f64>> = path.iter().map(|p| rel(p)).collect();
        let drift = self.drift(&rels, &a);
        let mut best = f64::INFINITY;
        for s in 0..path.len() - 1 {
            let (r0, r1) = (&rels[s], &rels[s + 1]);
            let bent = if s < self.subs.len() { 0.5 * h2 } else { 0.0 };
            let at = |k: usize| -> Vec<f64> {
                let t = k as f64 / CURVE as f64;
                (0..d)
                    .map(|c| r0[c] + (r1[c] - r0[c]) * t - bent * t * (1.0 - t) * a[c])
                    .collect()
            };
            let zero = vec![0.0; d];
            let mut prev = at(0);
            for k in 1..=CURVE {
                let next = at(k);
                let (m, _) = segment_min(&prev, &zero, &next, &zero);
                best = best.min(m - if bent > 0.0 { residual } else { 0.0 } - drift[s]);
                prev = next;
            }
        }
        best
    }

    /// What the relative curve `rels` (at the instants of the step and the coast) can depart
    /// from its model in [`Self::curve_min`] on each interval: the chords bent by the relative
    /// control `a` in the step, straight in the coast. The model is exact for the double
    /// integrator; Clohessy-Wiltshire adds the free motion's acceleration (Coriolis, tidal), which
    /// shows in the second differences of the instants beyond `a`: the departure is at most an
    /// eighth of the excess times the interval squared, the larger of the interval's two ends
    /// (it varies over an orbit, not a sub-step) and half as much again.
    fn drift(&self, rels: &[Vec<f64>], a: &[f64]) -> Vec<f64> {
        let (steps, h2) = (self.subs.len(), self.h * self.h);
        // The excess at each interior instant of uniform spacing (the step's sub-steps, then the
        // coast's samples; not the instant between the two).
        let excess: Vec<f64> = (0..rels.len())
            .map(|k| {
                if k == 0 || k == steps || k + 1 >= rels.len() {
                    return 0.0;
                }
                let ctrl = if k < steps { h2 } else { 0.0 };
                let sq: f64 = (0..a.len())
                    .map(|c| {
                        (rels[k + 1][c] - 2.0 * rels[k][c] + rels[k - 1][c] - ctrl * a[c]).powi(2)
                    })
                    .sum();
                sq.sqrt() / 8.0
            })
            .collect();
        (0..rels.len() - 1)
            .map(|s| {
                // The interval's ends, or their neighbour where an end has no second difference.
                let lo = if s == 0 || s == steps { s + 1 } else { s };
                let hi = if s + 1 == steps || s + 2 >= rels.len() {
                    s
                } else {
                    s + 1
                };
                1.5 * excess[lo.min(rels.len() - 1)].max(excess[hi])
            })
            .collect()
    }

    /// The unit line of sight from `f` to `e` at the start of the step (at the end when they
    /// coincide, the first axis when they coincide throughout).
    fn line_of_sight(&self, path: &[Vec<f64>], e: usize, f: usize) -> Vec<f64> {
        let d = self.pidx.len();
        for p in [&path[0], &path[path.len() - 1]] {
            let r: Vec<f64> = (0..d).map(|k| p[e * d + k] - p[f * d + k]).collect();
            let len = r.iter().map(|v| v * v).sum::<f64>().sqrt();
            if len > 1e-12 {
                return r.iter().map(|v| v / len).collect();
            }
        }
        let mut r = vec![0.0; d];
        r[0] = 1.0;
        r
    }

    /// The plane of pair `(e, f)` at distance `need` and its constraint at every instant of the
    /// step and the coast.
    fn plane(&self, x: &[&[f64]], u: &[f64], e: usize, f: usize, need: f64) -> Plane {
        let (nx, nu, d) = (self.nx, self.nu, self.pidx.len());
        let path = self.path(
            &[x[e], x[f]],
            &[&u[e * nu..(e + 1) * nu], &u[f * nu..(f + 1) * nu]].concat(),
        );
        // The plane: normal to the pair's direction where it planned to come closest, if the
        // pair is on its side of it now (a pair passing by keeps passing by), else normal to the
        // line of sight now.
        let rel_at = |p: &Vec<f64>| -> Vec<f64> { (0..d).map(|k| p[k] - p[d + k]).collect() };
        let (s_min, _) = (0..path.len())
            .map(|s| (s, rel_at(&path[s]).iter().map(|v| v * v).sum::<f64>()))
            .fold((0, f64::INFINITY), |m, v| if v.1 < m.1 { v } else { m });
        let r0 = rel_at(&path[0]);
        let r_min = rel_at(&path[s_min]);
        let len = r_min.iter().map(|v| v * v).sum::<f64>().sqrt();
        let n: Vec<f64> = if len > 1e-12
            && r0.iter().zip(&r_min).map(|(a, b)| a * b).sum::<f64>() / len >= need
        {
            r_min.iter().map(|v| v / len).collect()
        } else {
            self.line_of_sight(&path, 0, 1)
        };
        let n = tilted(&n, &r0, &rel_at(&path[self.subs.len()]), need);
        let rel: Vec<f64> = (0..nx).map(|c| x[e][c] - x[f][c]).collect();
        let rows: Vec<(Vec<f64>, f64)> = self
            .subs
            .iter()
            .chain(&self.coast)
            .filter_map(|(ca, cb)| {
                let nc: f64 = (0..d)
                    .map(|r| n[r] * (0..nx).map(|c| ca[r * nx + c] * rel[c]).sum::<f64>())
                    .sum();
                let g: Vec<f64> = (0..nu)
                    .map(|c| (0..d).map(|r| n[r] * cb[r * nu + c]).sum::<f64>())
                    .collect();
                g.iter().any(|v| *v != 0.0).then_some((g, nc))
            })
            .collect();
        Plane {
            taken: vec![false; rows.len()],
            rows,
            // A hair above the requirement, so that the solver's tolerance stays on the safe side.
            target: need + TIGHTEN,
        }
    }

    /// The controls nearest `u0` under `cons` and the bound: per cluster of coupled agents, in
    /// parallel.
    /// A cluster whose constraints are those of an earlier round's cluster has that cluster's
    /// solution (`solved`, keyed by the constraints' indices), and is not solved again.
    fn solve(
        &self,
        u0: &[f64],
        cons: &[Con],
        coef: &[f64],
        solved: &mut BTreeMap<Vec<usize>, (Solved, bool)>,
        report: &mut SafetyReport,
    ) -> Vec<f64> {
        let nu = self.nu;
        let n = u0.len() / nu;
        let mut parent: Vec<usize> = (0..n).collect();
        fn root(p: &mut [usize], mut i: usize) -> usize {
            while p[i] != i {
                p[i] = p[p[i]];
                i = p[i];
            }
            i
        }
        for c in cons {
            let (a, b) = (root(&mut parent, c.e), root(&mut parent, c.f));
            let (lo, hi) = (a.min(b), a.max(b));
            parent[hi] = lo;
        }
        let mut by_root: std::collections::BTreeMap<usize, Vec<usize>> = Default::default();
        for (k, c) in cons.iter().enumerate() {
            by_root.entry(root(&mut parent, c.e)).or_default().push(k);
        }
        let clusters: Vec<Vec<usize>> = by_root.into_values().collect();
        let new: Vec<(Solved, bool)> = clusters
            .par_iter()
            .filter(|ks| !solved.contains_key(*ks))
            .map(|ks| self.solve_cluster(u0, cons, coef, ks))
            .collect();
        let fresh: Vec<&Vec<usize>> = clusters
            .iter()
            .filter(|ks| !solved.contains_key(*ks))
            .collect();
        for (ks, sol) in fresh.into_iter().zip(new) {
            solved.insert(ks.clone(), sol);
        }
        let mut u = u0.to_vec();
        // The iterate of a cluster that did not converge is kept unless it has grown far beyond
        // the planned controls (an infeasible programme's iterate grows without bound): then its
        // agents keep their planned controls. Pairs still too close brake either way.
        let plan_top = u0.iter().map(|v| v.abs()).fold(0.0, f64::max);
        let limit = 10.0 * self.max_control.unwrap_or(0.0).max(plan_top);
        for ks in &clusters {
            let (cluster, converged) = &solved[ks];
            let converged = *converged;
            report.unconverged += u64::from(!converged);
            let sane = cluster
                .iter()
                .all(|(_, ue)| ue.iter().all(|v| v.is_finite() && v.abs() <= limit));
            if converged || sane {
                for (e, ue) in cluster {
                    u[e * nu..(e + 1) * nu].copy_from_slice(ue);
                }
            }
        }
        u
    }

    /// One cluster (constraints `ks`), jointly.
    fn solve_cluster(
        &self,
        u0: &[f64],
        cons: &[Con],
        coef: &[f64],
        ks: &[usize],
    ) -> (Solved, bool) {
        let nu = self.nu;
        let mut members: Vec<usize> = ks.iter().flat_map(|&k| [cons[k].e, cons[k].f]).collect();
        members.sort_unstable();
        members.dedup();
        let local = |e: usize| members.binary_search(&e).unwrap_or(0);
        let g_of = |k: usize| &coef[cons[k].g0..cons[k].g0 + nu];
        let start = |e: usize| u0[e * nu..(e + 1) * nu].to_vec();
        let mut u: Vec<f64> = members.iter().flat_map(|&e| start(e)).collect();
        let rows: Vec<qp::Row> = ks
            .iter()
            .map(|&k| {
                let c = cons[k];
                qp::Row::new(local(c.e), local(c.f), g_of(k), c.h)
            })
            .collect();
        let converged = qp::solve(&mut u, &rows, nu, self.max_control);
        let out = members
            .iter()
            .enumerate()
            .map(|(l, &e)| (e, u[l * nu..(l + 1) * nu].to_vec()))
            .collect();
        (out, converged)
    }
}
