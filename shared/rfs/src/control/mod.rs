//! Controllers over a [`crate::cost::PositionCost`]: quasi-Newton MPC and iLQR/DDP (the paper's
//! Section III objective, Appendices A and B).
//!
//! Problem: `n` components with the same linear model `x' = A x + B u`, stacked state
//! `X = [x_1 .. x_n]`, minimise over a horizon `T`
//! `J(U) = sum_{k=0}^{T-1} [ sum_i u_{k,i}^T R u_{k,i} + D_k(pos(X_{k+1})) ]` ([`ControlProblem`]).
//!
//! - [`QnMpc`]: L-BFGS (own, allocation-free, strong-Wolfe line search) on `J` with the exact adjoint
//!   gradient, over a prediction horizon (default 1 step, from zero controls: the authors' setting).
//! - [`Ilqr`]: iLQR with the state-regularised Levenberg-Marquardt variant, the
//!   regularisation-consistent value update, Tassa's `mu` schedule and the expected-reduction line
//!   search; dense or per-component-block Hessians.
//! - [`TickController`]: the tick-by-tick interface ([`QnMpc`], [`IlqrController`] in
//!   [`IlqrMode::WholeHorizon`] or [`IlqrMode::Receding`]), with [`ControllerState`] snapshots.
//!
//! Everything is deterministic bit for bit (no clocks, no randomness, fixed summation orders), and
//! no solver panics on bad input: sizes, finiteness and the positive definiteness of `R` are checked
//! and reported as [`crate::RfsError`].
//!
//! A tick-by-tick caller:
//! ```
//! use rfs::control::{ControlProblem, QnMpc, QnMpcOptions, TickController};
//! use rfs::cost::{PositionCost, QuadraticCost};
//! let model = rfs::dynamics::double_integrator(0.1).unwrap();
//! let target = QuadraticCost { dim: 2, centres: vec![1.0, 1.0], w: vec![1.0, 0.0, 0.0, 1.0] };
//! let costs: Vec<&dyn PositionCost> = vec![&target; 50];
//! let r = [1e-3, 0.0, 0.0, 1e-3];
//! let mut mpc = QnMpc::new(QnMpcOptions::default()).unwrap();
//! let mut x = vec![0.0; 4];
//! for tick in 0..50u64 {
//!     let p = ControlProblem::new(&model, &x, &r, &costs[tick as usize..]).unwrap();
//!     let out = mpc.control(tick, &p).unwrap();
//!     x = out.next_state;
//! }
//! assert!((x[0] - 1.0).abs() < 0.05 && (x[1] - 1.0).abs() < 0.05);
//! ```

// The numeric kernels index several arrays with one loop variable; iterators would obscure them.
#![allow(clippy::needless_range_loop)]

pub mod ilqr;
pub mod lbfgs;
pub mod problem;
pub mod qn_mpc;
pub mod receding;
#[doc(hidden)] // not API: public for the unit tests in tests/all/unit
pub mod riccati;
#[cfg(any(test, feature = "testing"))]
pub mod testcost;
pub mod warm_start;

pub use ilqr::{HessianMode, Ilqr, IlqrOptions, default_alphas};
pub use lbfgs::{LbfgsOptions, LbfgsReport, LbfgsWorkspace, LineSearchStatus};
pub use problem::{
    ControlProblem, Diagnostics, Dims, Evaluator, FeedbackGains, Solution, StopReason,
    cost_gradient, rollout, total_cost,
};
pub use qn_mpc::{QnMpc, QnMpcOptions, WarmStart};
pub use receding::{ControllerOutput, ControllerState, IlqrController, IlqrMode, TickController};
#[cfg(any(test, feature = "testing"))]
pub use testcost::AttractRepelCost;
pub use warm_start::{
    AUTHORS_RHO, AssignmentMetric, PlanAssignment, TrackingOptions, TrackingPlan, TrackingWeight,
    Unassigned, assign_components, assignment_tracking_plan, assignment_tracking_plan_to,
    targets_over_horizon, tracking_plan,
};
