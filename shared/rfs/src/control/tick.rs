//! The tick-by-tick interface: a controller receives, at every tick, the problem over the remaining
//! horizon (current state, one cost per remaining step) and returns one control per component. Its
//! whole state is a [`ControllerState`] that can be snapshot and restored exactly.

use super::ilqr::Ilqr;
use super::problem::{ControlProblem, Diagnostics, Dims, FeedbackGains, Solution};
use crate::error::{Result, RfsError};
use serde::{Deserialize, Serialize};

/// The persistent state of a tick controller: the last plan, where it starts and, for iLQR, its
/// nominal states and gains. Restoring a snapshot makes the controller continue bit for bit as if it
/// had never stopped. (Through JSON, enable serde_json's `float_roundtrip` for exact floats.)
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ControllerState {
    /// The last tick served.
    pub last_tick: Option<u64>,
    /// Sizes of the stored plan.
    pub dims: Option<Dims>,
    /// Tick at which the stored plan's step 0 applies.
    pub plan_start: u64,
    /// The stored plan, `T * n * nu`.
    pub plan: Vec<f64>,
    /// Its nominal states, `(T + 1) * n * nx`.
    pub states: Vec<f64>,
    /// Its feedback gains (iLQR).
    pub gains: Option<FeedbackGains>,
}

/// What a controller returns for one tick.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepOutput {
    /// One control per component for this tick, `n * nu`.
    pub controls: Vec<f64>,
    /// The state these controls lead to, `n * nx` (`A x + B u` per component).
    pub next_state: Vec<f64>,
    /// True when an optimisation ran this tick.
    pub solved: bool,
    /// The optimisation's diagnostics when one ran.
    pub diagnostics: Option<Diagnostics>,
}

impl StepOutput {
    pub(crate) fn from_solution(sol: &Solution, solved: bool) -> Self {
        let s = sol.dims.n * sol.dims.nx;
        Self {
            controls: sol.first_controls().to_vec(),
            next_state: sol.states[s..2 * s].to_vec(),
            solved,
            diagnostics: Some(sol.diagnostics.clone()),
        }
    }
}

/// A controller driven tick by tick.
pub trait TickController {
    /// The controls for `tick`, given the problem over the remaining horizon from the current state.
    /// On error the controller's state is unchanged.
    fn control(&mut self, tick: u64, problem: &ControlProblem) -> Result<StepOutput>;
    /// A copy of the whole persistent state.
    fn snapshot(&self) -> ControllerState;
    /// Replaces the persistent state (from [`TickController::snapshot`]).
    fn restore(&mut self, state: ControllerState);
}

/// The stored plan shifted to start at `tick`, zero-padded to `dims.t` steps; `None` when there is
/// no plan for the same component count and sizes, or `tick` precedes it.
pub(crate) fn shifted_plan(state: &ControllerState, tick: u64, dims: &Dims) -> Option<Vec<f64>> {
    let old = state.dims?;
    if (old.n, old.nx, old.nu) != (dims.n, dims.nx, dims.nu) || tick < state.plan_start {
        return None;
    }
    let shift = usize::try_from(tick - state.plan_start).ok()?;
    let m = dims.n * dims.nu;
    let mut u = vec![0.0; dims.plan_len()];
    for k in 0..dims.t {
        let src = k + shift;
        if src < old.t {
            u[k * m..(k + 1) * m].copy_from_slice(&state.plan[src * m..(src + 1) * m]);
        }
    }
    Some(u)
}

/// How [`IlqrController`] uses iLQR over time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum IlqrMode {
    /// Solve once over the whole remaining horizon; on later ticks apply `u_k + K_k (x_k - xbar_k)`.
    /// Re-solves (from zero controls) when the component count changes or the plan is used up.
    WholeHorizon,
    /// Re-solve every tick over the next `horizon` steps, warm-started from the shifted plan.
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
    /// A controller; fails on invalid options or a zero receding horizon.
    pub fn new(solver: Ilqr, mode: IlqrMode) -> Result<Self> {
        solver.options.validate()?;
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

    fn store(&mut self, tick: u64, sol: Solution) {
        self.state = ControllerState {
            last_tick: Some(tick),
            dims: Some(sol.dims),
            plan_start: tick,
            plan: sol.plan,
            states: sol.states,
            gains: sol.gains,
        };
    }
}

impl TickController for IlqrController {
    fn control(&mut self, tick: u64, problem: &ControlProblem) -> Result<StepOutput> {
        let dims = problem.validate()?;
        match self.mode {
            IlqrMode::WholeHorizon => {
                let st = &self.state;
                let reuse = match (st.dims, &st.gains) {
                    (Some(old), Some(_)) => {
                        (old.n, old.nx, old.nu) == (dims.n, dims.nx, dims.nu)
                            && tick >= st.plan_start
                            && ((tick - st.plan_start) as u128) < old.t as u128
                    }
                    _ => false,
                };
                if reuse {
                    let old = st.dims.expect("checked");
                    let idx = (tick - st.plan_start) as usize;
                    let (s, m) = (old.n * old.nx, old.n * old.nu);
                    let mut u = st.plan[idx * m..(idx + 1) * m].to_vec();
                    let dx: Vec<f64> = problem
                        .x0
                        .iter()
                        .zip(&st.states[idx * s..(idx + 1) * s])
                        .map(|(a, b)| a - b)
                        .collect();
                    st.gains.as_ref().expect("checked").apply(idx, &dx, &mut u);
                    let mut next = vec![0.0; s];
                    for i in 0..old.n {
                        problem.model.step_into(
                            &problem.x0[i * old.nx..(i + 1) * old.nx],
                            &u[i * old.nu..(i + 1) * old.nu],
                            &mut next[i * old.nx..(i + 1) * old.nx],
                        );
                    }
                    self.state.last_tick = Some(tick);
                    return Ok(StepOutput {
                        controls: u,
                        next_state: next,
                        solved: false,
                        diagnostics: None,
                    });
                }
                let sol = self.solver.solve(problem, None)?;
                let out = StepOutput::from_solution(&sol, true);
                self.store(tick, sol);
                Ok(out)
            }
            IlqrMode::Receding { horizon } => {
                let p = problem.truncated(horizon);
                let pd = p.validate()?;
                let init = shifted_plan(&self.state, tick, &pd);
                let sol = self.solver.solve(&p, init.as_deref())?;
                let out = StepOutput::from_solution(&sol, true);
                self.store(tick, sol);
                Ok(out)
            }
        }
    }

    fn snapshot(&self) -> ControllerState {
        self.state.clone()
    }

    fn restore(&mut self, state: ControllerState) {
        self.state = state;
    }
}
