//! Quasi-Newton MPC: at every tick, L-BFGS on `J` over a prediction horizon `Tp` (the authors: `Tp = 1`,
//! from zero controls), exact gradients by the adjoint; the first control is applied.

use super::lbfgs::{LbfgsOptions, LbfgsWorkspace, minimize};
use super::problem::{
    ControlProblem, Diagnostics, Dims, Evaluator, Solution, check_plan, total_cost,
};
use super::receding::{ControllerOutput, ControllerState, TickController, shifted_over};
use crate::error::{Result, RfsError};
use serde::{Deserialize, Serialize};

/// Initial plan of each tick's optimisation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum WarmStart {
    /// Zero controls (the authors' `fminunc` from zeros).
    Zero,
    /// The previous tick's plan shifted by the ticks elapsed, zero-padded (zeros when the component
    /// count changed).
    Shift,
}

/// Options of [`QnMpc`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QnMpcOptions {
    /// Prediction horizon `Tp` (capped by the steps the caller provides).
    pub horizon: usize,
    /// Initial plan of each tick.
    pub warm_start: WarmStart,
    /// L-BFGS options (memory, iterations, relative tolerances, Wolfe constants).
    pub lbfgs: LbfgsOptions,
    /// Precondition the first L-BFGS step with `(R + R^T)^-1` per control coordinate (recommended:
    /// it puts the first trial step on the scale of the controls, 1e-3 or 1e4 alike).
    pub precondition: bool,
}

impl Default for QnMpcOptions {
    fn default() -> Self {
        Self {
            horizon: 1,
            warm_start: WarmStart::Zero,
            lbfgs: LbfgsOptions::default(),
            precondition: true,
        }
    }
}

impl QnMpcOptions {
    /// Checks the ranges of the options.
    pub fn validate(&self) -> Result<()> {
        if self.horizon == 0 {
            return Err(RfsError::invalid("QN-MPC horizon", "must be at least 1"));
        }
        let l = &self.lbfgs;
        if l.memory == 0 || l.max_iter == 0 || l.max_linesearch == 0 {
            return Err(RfsError::invalid(
                "QN-MPC L-BFGS",
                "memory, max_iter and max_linesearch must be positive",
            ));
        }
        if !(0.0 < l.c1 && l.c1 < l.c2 && l.c2 < 1.0) {
            return Err(RfsError::invalid("QN-MPC L-BFGS", "need 0 < c1 < c2 < 1"));
        }
        if !(l.tol_grad_rel >= 0.0 && l.tol_grad_abs >= 0.0 && l.tol_cost_rel >= 0.0) {
            return Err(RfsError::invalid(
                "QN-MPC L-BFGS tolerances",
                "must be >= 0",
            ));
        }
        Ok(())
    }
}

/// Quasi-Newton MPC, stateful for the tick-by-tick caller (the state is the last plan, for
/// [`WarmStart::Shift`]), with reusable buffers.
#[derive(Debug, Clone, Default)]
pub struct QnMpc {
    /// Options.
    pub options: QnMpcOptions,
    state: ControllerState,
    ev: Evaluator,
    ws: LbfgsWorkspace,
    h0: Vec<f64>,
}

impl QnMpc {
    /// A controller with validated options.
    pub fn new(options: QnMpcOptions) -> Result<Self> {
        options.validate()?;
        Ok(Self {
            options,
            ..Default::default()
        })
    }

    /// Minimises `J` over the whole of `problem` (no truncation) from `init` (zeros when `None`).
    pub fn solve(&mut self, problem: &ControlProblem, init: Option<&[f64]>) -> Result<Solution> {
        self.options.validate()?;
        let dims = self.ev.prepare(problem)?;
        let mut u = vec![0.0; dims.plan_len()];
        if let Some(u0) = init {
            check_plan(&dims, u0)?;
            u.copy_from_slice(u0);
        }
        let Dims { nu, .. } = dims;
        self.h0.clear();
        if self.options.precondition {
            for _ in 0..dims.t * dims.n {
                for c in 0..nu {
                    self.h0.push(1.0 / self.ev.r2[c * nu + c]);
                }
            }
        }
        let ev = &mut self.ev;
        let mut obj = |x: &[f64], g: &mut [f64]| ev.cost_grad(problem, x, g);
        let h0 = self.options.precondition.then_some(&self.h0[..]);
        let rep = if dims.plan_len() == 0 {
            None
        } else {
            Some(minimize(
                &mut obj,
                &mut u,
                h0,
                &self.options.lbfgs,
                &mut self.ws,
            ))
        };
        crate::stop::check("QN-MPC")?;
        self.ev.rollout(problem.x0, &u);
        let states = self.ev.xs.clone();
        let diagnostics = match rep {
            Some(r) => Diagnostics {
                iterations: r.iterations,
                evaluations: r.evaluations,
                cost_history: r.history,
                converged: r.reason.is_converged(),
                grad_norm: r.grad_norm,
                mu: None,
                cholesky_restarts: 0,
                reason: r.reason,
            },
            None => Diagnostics::empty(None),
        };
        Ok(Solution {
            dims,
            plan: u,
            states,
            gains: None,
            cost: *diagnostics.cost_history.last().unwrap_or(&0.0),
            diagnostics,
        })
    }
}

impl QnMpc {
    /// The tick the stored plan was made at (`None`: no plan kept).
    pub fn plan_tick(&self) -> Option<u64> {
        self.state.plan.as_ref().map(|p| p.0)
    }
}

impl TickController for QnMpc {
    fn will_solve(&self, _tick: u64, _n: usize, _nx: usize, _nu: usize) -> bool {
        true
    }

    fn default_init(&self, tick: u64, problem: &ControlProblem) -> Option<Vec<f64>> {
        match self.options.warm_start {
            WarmStart::Zero => None,
            WarmStart::Shift => shifted_over(&self.state, tick, problem, self.options.horizon),
        }
    }

    fn control_from(
        &mut self,
        tick: u64,
        problem: &ControlProblem,
        starts: &[&[f64]],
    ) -> Result<ControllerOutput> {
        let p = problem.truncated(self.options.horizon);
        p.validate()?;
        let mut init = None;
        if let [only] = starts {
            init = Some(*only);
        } else if !starts.is_empty() {
            let mut best = f64::INFINITY;
            for &u in starts {
                let c = total_cost(&p, u)?;
                let c = if c.is_finite() { c } else { f64::INFINITY };
                if init.is_none() || c < best {
                    (best, init) = (c, Some(u));
                }
            }
        }
        let mut sol = self.solve(&p, init)?;
        let out = ControllerOutput::from_solution(&sol, true);
        // A later tick only shifts the plan.
        sol.keep_plan_only();
        // Keep the plan only where a later tick reads it (a shifted warm start): a stateless
        // controller has nothing to snapshot.
        self.state = ControllerState {
            plan: (self.options.warm_start == WarmStart::Shift).then_some((tick, sol)),
            pairing: None,
        };
        Ok(out)
    }

    fn snapshot(&self) -> ControllerState {
        self.state.clone()
    }

    fn restore(&mut self, state: ControllerState) {
        self.state = state;
    }
}
