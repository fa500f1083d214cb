//! The controller stage: QN-MPC or iLQR on the estimated mixture, one control per component.
//!
//! At tick `k` the stage builds the finite-horizon problem from the estimated component means (the
//! initial state), their weights and position covariances, and one distance cost per horizon step
//! against the desired mixture at that step's time (the cost of step `j` is evaluated at
//! `t_{k+j+1}`). Modes:
//! - QN-MPC (receding horizon `Tp`, control horizon 1), from zero controls or from the previous plan
//!   shifted by one step;
//! - iLQR `whole`: one solve over the remaining run at the first tick (or whenever the number of
//!   components changes), then `u_k = u*_k + K_k (x_k - x*_k)` from that plan;
//! - iLQR `receding`: a solve over `horizon` steps at every tick, warm-started from the shifted plan.
//!
//! The modes are the tick controllers of [`crate::control`] ([`QnMpc`], [`IlqrController`]), which
//! keep the plan between ticks; the stage builds the problem and, with `init = "assignment"`,
//! offers them the assignment-tracking plan when it is cheaper than their own start. A scenario's
//! stage is built by [`super::build::controller`].

use crate::control::{ControlProblem, IlqrController, IlqrMode, QnMpc, TickController};
use crate::control::{
    PlanAssignment, TrackingOptions, assignment_tracking_plan_to, targets_over_horizon,
    tracking_plan,
};
use crate::cost::PositionCost;
use crate::desired::Desired;
use crate::distance::{DistanceCost, DistanceSpec, EvalOptions};
use crate::dynamics::LinearModel;
use crate::error::{Result, RfsError};
use crate::metrics::{PairingOptions, PairingState, PairingStats, kept_pairing};
use crate::mixture::Mixture;
use crate::safety::SafetyFilter;
use rayon::prelude::*;

/// How the stage plans: one of the tick controllers of [`crate::control`], which hold the plan
/// between ticks.
#[derive(Debug, Clone)]
pub enum Policy {
    /// Quasi-Newton MPC (receding horizon, from zero controls or the shifted plan).
    QnMpc(Box<QnMpc>),
    /// iLQR over the whole remaining run or over a receding horizon.
    Ilqr(Box<IlqrController>),
}

impl Policy {
    fn ctl(&mut self) -> &mut dyn TickController {
        match self {
            Policy::QnMpc(c) => c.as_mut(),
            Policy::Ilqr(c) => c.as_mut(),
        }
    }

    fn ctl_ref(&self) -> &dyn TickController {
        match self {
            Policy::QnMpc(c) => c.as_ref(),
            Policy::Ilqr(c) => c.as_ref(),
        }
    }

    /// The horizon the policy solves over at a tick with `remaining` steps left.
    fn horizon(&self, remaining: usize) -> usize {
        match self {
            Policy::QnMpc(c) => c.options.horizon,
            Policy::Ilqr(c) => match c.mode {
                IlqrMode::WholeHorizon => remaining,
                IlqrMode::Receding { horizon } => horizon,
            },
        }
    }
}

/// What the stage remembers between ticks (snapshot/restore holds exactly this): the tick
/// controller's state.
pub use crate::control::ControllerState;

/// One tick's output.
#[derive(Debug, Clone, PartialEq)]
pub struct ControlStep {
    /// One control per component, stacked (`n * nu`).
    pub controls: Vec<f64>,
    /// Distance between the estimated and the desired mixture at this tick.
    pub distance: f64,
    /// Control effort `sum_i u_i^T R u_i`.
    pub effort: f64,
    /// Solver iterations spent at this tick (0 when an earlier plan was followed).
    pub iterations: u64,
    /// Total cost of the solve at this tick (NaN when no solve).
    pub objective: f64,
    /// Components the safety filter braked at this tick (no control within the bound kept them
    /// apart; 0 without `[safety] min_separation`).
    pub braked: u64,
}

/// The controller stage.
#[derive(Debug, Clone)]
pub struct ControllerStage {
    /// The agents' model (the plan's dynamics).
    pub(super) model: LinearModel,
    /// Control weight R (row-major nu x nu).
    pub(super) r: Vec<f64>,
    /// The distance to the desired mixture.
    pub(super) spec: DistanceSpec,
    /// Evaluation options of the distance (its pair cut-off).
    pub(super) eval: EvalOptions,
    /// The desired mixture over time.
    pub(super) desired: Desired,
    /// Time step, s.
    pub(super) dt: f64,
    /// Ticks of the run.
    pub(super) steps: u64,
    /// The tick controller.
    pub(super) policy: Policy,
    /// Initialise solves from the assignment-tracking plan (`init = "assignment"`).
    pub(super) assignment_init: bool,
    /// The assignment-tracking plan's options (`assignment_cost`).
    pub(super) tracking: TrackingOptions,
    /// Refine the tracking plan by the policy's solve (`refine`, default true); `false` applies
    /// the tracking plan as it is (with `assignment_cost = "squared"`: concurrent assignment and
    /// planning).
    pub(super) refine: bool,
    /// Pair component `i` with target point `i` (`assignment = "index"`).
    pub(super) index_pairing: bool,
    /// Pair components with targets by the kept pairing (`assignment = "kept"`) instead of the
    /// exact assignment of every tick.
    pub(super) kept_pairing: Option<PairingOptions>,
    /// The kept pairing's state (part of the snapshot).
    pub(super) pairing: Option<PairingState>,
    /// The kept pairing's statistics at the last tick that made one (not part of the state).
    pub(super) last_pairing: Option<PairingStats>,
    /// The safety filter on the applied controls (`[safety] min_separation`); the plan the
    /// policy keeps is its own.
    pub(super) safety: Option<SafetyFilter>,
}

/// `controller.assignment = "auto"` keeps the pairing for patterns of more points than this.
pub const KEPT_ABOVE: usize = 500;

impl ControllerStage {
    /// The largest plan this stage keeps for `components` components in a run of `steps` ticks:
    /// (horizon steps, cost-history entries, components per gain block, whether the predicted
    /// states and gains are kept: only a whole-horizon plan, which later ticks follow, keeps them).
    /// Sizes its snapshot.
    pub fn plan_shape(&self, components: usize, steps: usize) -> (usize, usize, usize, bool) {
        let group = |s: &crate::control::Ilqr| match s.options.hessian {
            crate::control::HessianMode::Dense => components.max(1),
            crate::control::HessianMode::Blocks => 1,
        };
        match &self.policy {
            Policy::QnMpc(q) => (q.options.horizon, q.options.lbfgs.max_iter + 2, 1, false),
            Policy::Ilqr(c) => (
                self.policy.horizon(steps),
                c.solver.options.max_iter + 2,
                group(&c.solver),
                c.mode == IlqrMode::WholeHorizon,
            ),
        }
    }

    /// The distance cost this stage optimises between the positions `pos` and the desired
    /// mixture `g` (the scenario's spec, the log term normalised if asked, its pair cut-off).
    pub fn distance_cost(&self, pos: &Mixture, g: &Mixture) -> Result<DistanceCost> {
        if pos.dim() != g.dim() {
            return Err(RfsError::dimension(
                "current vs desired mixture",
                g.dim(),
                pos.dim(),
            ));
        }
        DistanceCost::with_options(&self.spec, pos.weights(), pos.covs(), g, self.eval)
    }

    /// The desired mixture.
    pub fn desired(&self) -> &Desired {
        &self.desired
    }

    /// The distance of `est` (full state) to the desired mixture at tick `k`.
    pub fn distance_at(&self, k: u64, est: &Mixture) -> Result<f64> {
        let pos = est.marginal(&self.model.position_indices)?;
        if pos.is_empty() {
            return Ok(f64::NAN);
        }
        let cost = self.distance_cost(&pos, &self.desired.mixture_at(k as f64 * self.dt))?;
        Ok(cost.value(pos.means()))
    }

    /// The step of a tick without a solve: the run's final state (its distance, no control:
    /// nothing is applied after it), or an empty estimate (the plan is dropped).
    fn no_solve(&mut self, k: u64, n: usize, nu: usize, distance: f64) -> ControlStep {
        if k < self.steps {
            self.policy.ctl().restore(ControllerState::default());
        }
        ControlStep {
            controls: vec![0.0; n * nu],
            distance,
            effort: 0.0,
            iterations: 0,
            objective: f64::NAN,
            braked: 0,
        }
    }

    /// The controls at tick `k` for the estimated mixture `est` (full state). At the final tick
    /// (`k >= steps`) only the distance is computed and the controls are zero.
    pub fn step(&mut self, k: u64, est: &Mixture) -> Result<ControlStep> {
        let (nx, nu) = (self.model.nx(), self.model.nu());
        let n = est.len();
        if k >= self.steps || n == 0 {
            let distance = self.distance_at(k, est)?;
            return Ok(self.no_solve(k, n, nu, distance));
        }
        let pos = est.marginal(&self.model.position_indices)?;
        let x0 = est.means();
        let remaining = self.steps.saturating_sub(k).max(1) as usize;
        if !self.refine {
            return self.tracking_step(k, est, remaining);
        }
        let solves = self.policy.ctl_ref().will_solve(k, n, nx, nu);
        // A tick that follows a stored plan needs only the current state: one step of cost.
        let horizon = if solves {
            self.policy.horizon(remaining)
        } else {
            1
        };
        let t_start = std::time::Instant::now();
        // The tick's distance (a metric) beside one cost per horizon step, built in parallel
        // (each is independent of the others).
        let (distance, costs) = rayon::join(
            || self.distance_at(k, est),
            || {
                (0..horizon)
                    .into_par_iter()
                    .map(|j| {
                        self.distance_cost(
                            &pos,
                            &self.desired.mixture_at((k + j as u64 + 1) as f64 * self.dt),
                        )
                    })
                    .collect::<Result<Vec<DistanceCost>>>()
            },
        );
        let (distance, costs) = (distance?, costs?);
        let cost_refs: Vec<&dyn PositionCost> =
            costs.iter().map(|c| c as &dyn PositionCost).collect();
        // The problem borrows its model and weights; the warm start below updates the pairing.
        let (model, r) = (self.model.clone(), self.r.clone());
        let problem = ControlProblem::new(&model, x0, &r, &cost_refs)?;
        let t_costs = t_start.elapsed();
        let out = if !solves {
            self.policy.ctl().control(k, &problem)?
        } else {
            let own = self.policy.ctl_ref().default_init(k, &problem);
            let mut starts: Vec<Vec<f64>> = own.into_iter().collect();
            let mut kept: Option<(Vec<Option<usize>>, usize)> = None;
            if self.assignment_init {
                // A pairing of components with target points (the exact optimal assignment, or
                // the kept pairing at scale), then the LQ plan tracking them. A filter's
                // component order is not stable from tick to tick, so a shifted plan may pair
                // components with the wrong controls: the controller starts from whichever is
                // cheaper.
                let ws = self.tracking_plan(k, est, horizon)?;
                kept = Some((ws.assignment.clone(), self.desired.points_at(0.0).len()));
                starts.push(ws.plan);
            }
            let t_warm = t_start.elapsed();
            let refs: Vec<&[f64]> = starts.iter().map(Vec::as_slice).collect();
            let out = self.policy.ctl().control_from(k, &problem, &refs)?;
            tracing::debug!(
                tick = k,
                costs_ms = t_costs.as_secs_f64() * 1e3,
                warm_start_ms = (t_warm - t_costs).as_secs_f64() * 1e3,
                solve_ms = (t_start.elapsed() - t_warm).as_secs_f64() * 1e3,
                iterations = out.diagnostics.as_ref().map_or(0, |d| d.iterations),
                "control step"
            );
            if let Some((assignment, m)) = kept {
                self.keep_pairing(&assignment, m, &out.next_state);
            }
            out
        };
        self.finish(
            k,
            est,
            out.controls,
            distance,
            out.diagnostics.as_ref().map_or(0, |d| d.iterations as u64),
            out.objective.unwrap_or(f64::NAN),
        )
    }

    /// The tick of `refine = false`: the tracking plan's first controls, as they are (no cost is
    /// built and no solve is made; the policy's plan is not used).
    fn tracking_step(&mut self, k: u64, est: &Mixture, remaining: usize) -> Result<ControlStep> {
        let (nx, nu, n) = (self.model.nx(), self.model.nu(), est.len());
        let t_start = std::time::Instant::now();
        let horizon = self.policy.horizon(remaining);
        let distance = self.distance_at(k, est)?;
        let ws = self.tracking_plan(k, est, horizon)?;
        tracing::debug!(
            tick = k,
            warm_start_ms = t_start.elapsed().as_secs_f64() * 1e3,
            "tracking step"
        );
        let next = &ws.states[n * nx..2 * n * nx];
        self.keep_pairing(&ws.assignment, self.desired.points_at(0.0).len(), next);
        let controls = ws.plan[..n * nu].to_vec();
        self.finish(k, est, controls, distance, 0, f64::NAN)
    }

    /// The assignment-tracking plan at tick `k` over `horizon` steps: a pairing of components
    /// with target points (the exact optimal assignment, the kept pairing at scale, or agent `i`
    /// to point `i`), made against the pattern where it is now (its own frame), then the LQ plan
    /// tracking them.
    fn tracking_plan(
        &mut self,
        k: u64,
        est: &Mixture,
        horizon: usize,
    ) -> Result<crate::control::TrackingPlan> {
        let x0 = est.means();
        let targets = targets_over_horizon(&self.desired, k, self.dt, horizon);
        let now = self.desired.points_at(k as f64 * self.dt);
        let opts = self.tracking;
        let given = if self.index_pairing {
            (0..est.len())
                .map(|i| (i < now.len() && est.weights()[i] >= opts.min_weight).then_some(i))
                .collect()
        } else if let Some(popts) = self.kept_pairing {
            let (given, state, stats) = self.kept_assignment(k, est, &now, &opts, &popts)?;
            self.pairing = Some(state);
            self.last_pairing = Some(stats);
            given
        } else {
            return assignment_tracking_plan_to(
                &self.model,
                x0,
                est.weights(),
                &now,
                &targets,
                &self.r,
                &opts,
            );
        };
        tracking_plan(
            &self.model,
            x0,
            est.weights(),
            PlanAssignment::Given(given),
            &targets,
            &self.r,
            &opts,
        )
    }

    /// With the kept pairing: each paired component's target is held, at the next tick, where
    /// this tick's controls take it (`next`: the predicted states, `n * nx`).
    fn keep_pairing(&mut self, assignment: &[Option<usize>], m: usize, next: &[f64]) {
        if self.kept_pairing.is_none() {
            return;
        }
        let nx = self.model.nx();
        let pidx = &self.model.position_indices;
        let d = pidx.len();
        let predicted: Vec<f64> = next
            .chunks_exact(nx)
            .flat_map(|x| pidx.iter().map(move |&p| x[p]))
            .collect();
        let spacing = self.pairing.as_ref().map_or(0.0, |p| p.spacing);
        self.pairing = Some(PairingState::after(assignment, &predicted, m, d, spacing));
    }

    /// The tick's step from its planned controls: the safety filter (if any) on them, and the
    /// effort.
    fn finish(
        &mut self,
        k: u64,
        est: &Mixture,
        mut controls: Vec<f64>,
        distance: f64,
        iterations: u64,
        objective: f64,
    ) -> Result<ControlStep> {
        let mut braked = 0;
        if let Some(f) = &self.safety {
            let t = std::time::Instant::now();
            let rep = f.apply(est, &mut controls)?;
            braked = rep.braked;
            tracing::debug!(
                tick = k,
                pairs = rep.pairs,
                adjusted = rep.adjusted,
                braked = rep.braked,
                rounds = rep.rounds,
                unconverged = rep.unconverged,
                safety_ms = t.elapsed().as_secs_f64() * 1e3,
                "safety filter"
            );
        }
        let effort = self.effort(&controls);
        Ok(ControlStep {
            iterations,
            objective,
            controls,
            distance,
            effort,
            braked,
        })
    }

    /// The kept pairing of the eligible components of `est` with the targets `now` (every
    /// component's target, `None` for the ineligible and the unpaired); keeps the pattern's
    /// spacing in the state.
    fn kept_assignment(
        &self,
        k: u64,
        est: &Mixture,
        now: &[Vec<f64>],
        opts: &TrackingOptions,
        popts: &PairingOptions,
    ) -> Result<(Vec<Option<usize>>, PairingState, PairingStats)> {
        let pidx = &self.model.position_indices;
        let nx = self.model.nx();
        let eligible: Vec<usize> = (0..est.len())
            .filter(|&i| est.weights()[i] >= opts.min_weight)
            .collect();
        let rows: Vec<f64> = eligible
            .iter()
            .flat_map(|&i| pidx.iter().map(move |&p| est.means()[i * nx + p]))
            .collect();
        let t = std::time::Instant::now();
        let state = self.pairing.clone().unwrap_or_default();
        let (pairs, stats, spacing) = kept_pairing(&rows, pidx.len(), now, &state, popts)?;
        tracing::debug!(
            tick = k,
            pairing_ms = t.elapsed().as_secs_f64() * 1e3,
            kept = stats.kept,
            leftovers = stats.leftovers,
            sectors = stats.sectors,
            swaps = stats.swaps,
            sweeps = stats.sweeps,
            cost = stats.cost,
            lower_bound = stats.lower_bound,
            gap_bound = stats.relative_gap(),
            "kept pairing"
        );
        let mut given = vec![None; est.len()];
        for (e, p) in eligible.iter().zip(pairs) {
            given[*e] = p;
        }
        Ok((given, PairingState { spacing, ..state }, stats))
    }

    /// The kept pairing's statistics at the last tick that made one.
    pub fn last_pairing(&self) -> Option<&PairingStats> {
        self.last_pairing.as_ref()
    }

    /// Entries of the kept pairing's state in the snapshot (0 without a kept pairing).
    pub fn pairing_entries(&self) -> usize {
        if self.kept_pairing.is_some() {
            self.desired.points_at(0.0).len() * self.model.position_indices.len()
        } else {
            0
        }
    }

    fn effort(&self, u: &[f64]) -> f64 {
        let nu = self.model.nu();
        u.chunks(nu)
            .map(|ui| {
                (0..nu)
                    .map(|a| {
                        (0..nu)
                            .map(|b| ui[a] * self.r[a * nu + b] * ui[b])
                            .sum::<f64>()
                    })
                    .sum::<f64>()
            })
            .sum()
    }

    /// The state to restore after a crash.
    pub fn snapshot(&self) -> ControllerState {
        ControllerState {
            pairing: self.pairing.clone(),
            ..self.policy.ctl_ref().snapshot()
        }
    }

    /// The tick the plan in force was made at (`None`: no plan): a caller that publishes
    /// snapshots only when the plan changed compares this.
    pub fn plan_tick(&self) -> Option<u64> {
        match &self.policy {
            Policy::QnMpc(c) => c.plan_tick(),
            Policy::Ilqr(c) => c.plan_tick(),
        }
    }

    /// Restores a snapshot.
    pub fn restore(&mut self, mut s: ControllerState) {
        self.pairing = s.pairing.take();
        self.policy.ctl().restore(s);
    }
}
