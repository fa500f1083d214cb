//! The tick-by-tick interface: a controller receives, at every tick, the problem over the remaining
//! horizon (current state, one cost per remaining step) and returns one control per component. Its
//! whole state is a [`ControllerState`] that can be snapshot and restored exactly.

use super::ilqr::Ilqr;
use super::problem::{ControlProblem, Diagnostics, Dims, Solution};
use crate::error::{Result, RfsError};
use serde::{Deserialize, Serialize};

/// The persistent state of a tick controller: the plan in force and the tick its step 0 applies
/// at (for iLQR with its nominal states and gains, inside the [`Solution`]). Restoring a snapshot
/// makes the controller continue bit for bit as if it had never stopped. (Through JSON, enable
/// serde_json's `float_roundtrip` for exact floats.)
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ControllerState {
    /// The plan in force and the tick it was made at; `None` when later ticks read no plan.
    pub plan: Option<(u64, Solution)>,
    /// The controller stage's kept pairing of components with target points (the tick
    /// controllers themselves neither read nor write it).
    #[serde(default)]
    pub pairing: Option<crate::metrics::PairingState>,
}

/// What a controller returns for one tick.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ControllerOutput {
    /// One control per component for this tick, `n * nu`.
    pub controls: Vec<f64>,
    /// The state these controls lead to, `n * nx` (`A x + B u` per component).
    pub next_state: Vec<f64>,
    /// True when an optimisation ran this tick.
    pub solved: bool,
    /// The optimisation's diagnostics when one ran.
    pub diagnostics: Option<Diagnostics>,
    /// The total cost of the optimised plan, when an optimisation ran.
    pub objective: Option<f64>,
}

impl ControllerOutput {
    pub(crate) fn from_solution(sol: &Solution, solved: bool) -> Self {
        let s = sol.dims.n * sol.dims.nx;
        Self {
            controls: sol.first_controls().to_vec(),
            next_state: sol.states[s..2 * s].to_vec(),
            solved,
            diagnostics: Some(sol.diagnostics.clone()),
            objective: Some(sol.cost),
        }
    }
}

/// A controller driven tick by tick. A caller with its own warm start (the controller stage's
/// assignment-tracking plan) asks [`TickController::will_solve`] and
/// [`TickController::default_init`], chooses, and calls [`TickController::control_from`].
pub trait TickController {
    /// Whether [`TickController::control`] at `tick` for `n` components of sizes `nx`, `nu` runs
    /// an optimisation (false when it follows a stored plan).
    fn will_solve(&self, tick: u64, n: usize, nx: usize, nu: usize) -> bool;
    /// The plan this tick's optimisation starts from by default (the shifted previous plan, or
    /// `None`: zero controls), over the horizon the controller solves `problem` on.
    fn default_init(&self, tick: u64, problem: &ControlProblem) -> Option<Vec<f64>>;
    /// The controls for `tick`, the optimisation (if one runs) started from the cheapest of the
    /// candidate plans `starts` (the first on ties; zero controls when empty; over the horizon the
    /// controller solves on). On error the state is unchanged.
    fn control_from(
        &mut self,
        tick: u64,
        problem: &ControlProblem,
        starts: &[&[f64]],
    ) -> Result<ControllerOutput>;
    /// The controls for `tick`, given the problem over the remaining horizon from the current
    /// state, from the default start. On error the controller's state is unchanged.
    fn control(&mut self, tick: u64, problem: &ControlProblem) -> Result<ControllerOutput> {
        let init = self.default_init(tick, problem);
        self.control_from(tick, problem, init.as_deref().as_slice())
    }
    /// A copy of the whole persistent state.
    fn snapshot(&self) -> ControllerState;
    /// Replaces the persistent state (from [`TickController::snapshot`]).
    fn restore(&mut self, state: ControllerState);
}

/// The stored plan shifted to start at `tick`, zero-padded to `dims.t` steps; `None` when there is
/// no plan for the same component count and sizes, or `tick` precedes it.
#[doc(hidden)] // not API: public for the unit tests
pub fn shifted_plan(state: &ControllerState, tick: u64, dims: &Dims) -> Option<Vec<f64>> {
    let (start, sol) = state.plan.as_ref()?;
    let old = sol.dims;
    if (old.n, old.nx, old.nu) != (dims.n, dims.nx, dims.nu) || tick < *start {
        return None;
    }
    let shift = usize::try_from(tick - start).ok()?;
    let m = dims.n * dims.nu;
    let mut u = vec![0.0; dims.plan_len()];
    for k in 0..dims.t {
        let src = k + shift;
        if src < old.t {
            u[k * m..(k + 1) * m].copy_from_slice(&sol.plan[src * m..(src + 1) * m]);
        }
    }
    Some(u)
}

/// [`shifted_plan`] over the first `horizon` steps of `problem` (the horizon a controller solves).
pub(crate) fn shifted_over(
    state: &ControllerState,
    tick: u64,
    problem: &ControlProblem,
    horizon: usize,
) -> Option<Vec<f64>> {
    let dims = problem.truncated(horizon).validate().ok()?;
    shifted_plan(state, tick, &dims)
}

/// How [`IlqrController`] uses iLQR over time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum IlqrMode {
    /// Solve once over the whole remaining horizon; on later ticks apply `u_k + K_k (x_k - xbar_k)`.
    /// Re-solves (from zero controls, or the caller's start through
    /// [`TickController::control_from`]) when the component count changes or the plan is used up.
    WholeHorizon,
    /// Re-solve every tick over the next `horizon` steps, warm-started from the shifted plan (or
    /// the caller's start).
    Receding {
        /// Prediction horizon.
        horizon: usize,
    },
}

/// iLQR in one of the [`IlqrMode`]s, for a tick-by-tick caller.
#[derive(Debug, Clone)]
pub struct IlqrController {
    /// The solver (options and buffers).
    pub solver: Ilqr,
    /// Whole-horizon or receding.
    pub mode: IlqrMode,
    state: ControllerState,
}

impl IlqrController {
    /// A controller; fails on invalid options or a zero receding horizon. In receding mode the
    /// gains of a plan are never applied (every tick solves anew), so the solver skips the final
    /// backward pass that would refresh them (`refresh_gains = false`).
    pub fn new(mut solver: Ilqr, mode: IlqrMode) -> Result<Self> {
        solver.options.validate()?;
        if matches!(mode, IlqrMode::Receding { .. }) {
            solver.options.refresh_gains = false;
        }
        if mode == (IlqrMode::Receding { horizon: 0 }) {
            return Err(RfsError::invalid(
                "iLQR receding horizon",
                "must be at least 1",
            ));
        }
        Ok(Self {
            solver,
            mode,
            state: ControllerState::default(),
        })
    }

    /// The tick the stored plan was made at (`None`: no plan).
    pub fn plan_tick(&self) -> Option<u64> {
        self.state.plan.as_ref().map(|p| p.0)
    }

    fn store(&mut self, tick: u64, sol: Solution) {
        self.state = ControllerState {
            plan: Some((tick, sol)),
            pairing: None,
        };
    }

    /// The stored whole-horizon plan's step for `tick`, when it covers `tick` for these sizes.
    fn plan_step(&self, tick: u64, n: usize, nx: usize, nu: usize) -> Option<usize> {
        let (start, sol) = self.state.plan.as_ref()?;
        let old = sol.dims;
        (self.mode == IlqrMode::WholeHorizon
            && sol.gains.is_some()
            && (old.n, old.nx, old.nu) == (n, nx, nu)
            && tick >= *start
            && ((tick - start) as u128) < old.t as u128)
            .then(|| (tick - start) as usize)
    }
}

impl TickController for IlqrController {
    fn will_solve(&self, tick: u64, n: usize, nx: usize, nu: usize) -> bool {
        self.plan_step(tick, n, nx, nu).is_none()
    }

    fn default_init(&self, tick: u64, problem: &ControlProblem) -> Option<Vec<f64>> {
        match self.mode {
            IlqrMode::WholeHorizon => None,
            IlqrMode::Receding { horizon } => shifted_over(&self.state, tick, problem, horizon),
        }
    }

    fn control_from(
        &mut self,
        tick: u64,
        problem: &ControlProblem,
        starts: &[&[f64]],
    ) -> Result<ControllerOutput> {
        let dims = problem.validate()?;
        let p = match self.mode {
            IlqrMode::WholeHorizon => {
                if let Some(idx) = self.plan_step(tick, dims.n, dims.nx, dims.nu) {
                    let (_, sol) = self.state.plan.as_ref().expect("checked");
                    let old = sol.dims;
                    let (s, m) = (old.n * old.nx, old.n * old.nu);
                    let mut u = sol.plan[idx * m..(idx + 1) * m].to_vec();
                    let dx: Vec<f64> = problem
                        .x0
                        .iter()
                        .zip(&sol.states[idx * s..(idx + 1) * s])
                        .map(|(a, b)| a - b)
                        .collect();
                    sol.gains.as_ref().expect("checked").apply(idx, &dx, &mut u);
                    let mut next = vec![0.0; s];
                    for i in 0..old.n {
                        problem.model.step_into(
                            &problem.x0[i * old.nx..(i + 1) * old.nx],
                            &u[i * old.nu..(i + 1) * old.nu],
                            &mut next[i * old.nx..(i + 1) * old.nx],
                        );
                    }
                    return Ok(ControllerOutput {
                        controls: u,
                        next_state: next,
                        solved: false,
                        diagnostics: None,
                        objective: None,
                    });
                }
                *problem
            }
            IlqrMode::Receding { horizon } => problem.truncated(horizon),
        };
        let mut sol = self.solver.solve_from_cheapest(&p, starts)?;
        let out = ControllerOutput::from_solution(&sol, true);
        if matches!(self.mode, IlqrMode::Receding { .. }) {
            // Later ticks only shift the plan.
            sol.keep_plan_only();
        }
        self.store(tick, sol);
        Ok(out)
    }

    fn snapshot(&self) -> ControllerState {
        self.state.clone()
    }

    fn restore(&mut self, state: ControllerState) {
        self.state = state;
    }
}
