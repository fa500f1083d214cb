//! Separation between agents: measured ([`separation`]: the closest pair at an instant and during
//! a step, O(N) through a bucket grid) and enforced ([`filter`]: the smallest change to a tick's
//! controls that keeps every pair at least `d` apart over the step).

pub mod filter;
#[doc(hidden)] // not API: public for the unit tests in tests/all/unit
pub mod near;
pub(crate) mod qp;
pub mod separation;

pub use filter::{MAX_COAST_STEPS, SafetyFilter, SafetyReport};
pub use separation::{Closest, SubSteps, closest_during, closest_pair, pairs_within};
