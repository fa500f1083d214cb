//! # rfs: random-finite-set swarm estimation and control
//!
//! The algorithms of Doerr, Linares, Zhu & Ferrari, "Random Finite Set Theory and Centralized Control of
//! Large Collaborative Swarms", as plain library code with explicit state and no IPC: the same code runs
//! in one process (tests, offline use) and behind the multi-process pipeline, with bit-identical results.
//!
//! - [`mixture`], [`gaussian`]: Gaussian-mixture intensities (their integral is the number of agents).
//! - [`distance`]: Cauchy-Schwarz, L2^2 and L2^2 + quadratic distances with exact gradients and Hessians.
//! - [`dynamics`]: zero-order-hold double integrator and Clohessy-Wiltshire models.
//! - [`control`]: quasi-Newton MPC and iLQR/DDP over a [`cost::PositionCost`].
//! - [`phd`]: the GM-PHD filter; [`metrics`]: OSPA, GOSPA and optimal assignment.
//! - [`rng`]: counter-based random streams keyed by (seed, stage, tick).

// Negated comparisons (`!(x > 0.0)`) are used on purpose: they also reject NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod control;
pub mod cost;
pub mod desired;
pub mod distance;
pub mod dynamics;
pub mod error;
pub mod gaussian;
#[doc(hidden)] // not API: public for the unit tests in tests/all/unit
pub mod linalg;
pub mod lmb;
pub mod measurement;
pub mod metrics;
pub mod mixture;
pub mod phd;
pub mod rng;
pub mod run;
pub mod safety;
pub mod scenario;
pub mod stages;
pub mod stop;

pub use error::{Result, RfsError};
pub use mixture::Mixture;
