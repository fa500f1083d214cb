//! The estimator stage: what the controller believes about the swarm at each tick.

use super::plant::Agent;
use crate::error::Result;
use crate::mixture::Mixture;

/// The estimate at one tick.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    /// The intensity the controller acts on (full state).
    pub mixture: Mixture,
    /// Extracted point estimates (full state).
    pub points: Vec<Vec<f64>>,
    /// Expected number of agents (sum of weights).
    pub expected_count: f64,
}

/// Perfect information (the truth as a mixture) or the GM-PHD filter.
#[derive(Debug, Clone)]
pub enum Estimator {
    /// Truth as a mixture: one component of weight 1 per agent, with a fixed covariance.
    Perfect {
        /// Full-state covariance given to every agent (row-major).
        cov: Vec<f64>,
        /// State dimension.
        nx: usize,
    },
}

/// The estimator's mutable state, for snapshot and restore.
#[derive(Debug, Clone, PartialEq)]
pub enum EstimatorState {
    /// Perfect information holds no state.
    Perfect,
}

impl Estimator {
    /// The estimate at tick `k` from the truth (perfect information) or the scan.
    pub fn step(&mut self, _k: u64, truth: &[Agent], _scan: &[Vec<f64>], _controls: &[f64]) -> Result<Estimate> {
        match self {
            Estimator::Perfect { cov, nx } => {
                let mut m = Mixture::new(*nx)?;
                for a in truth {
                    m.push(1.0, &a.x, cov)?;
                }
                let points = truth.iter().map(|a| a.x.clone()).collect();
                Ok(Estimate { expected_count: truth.len() as f64, mixture: m, points })
            }
        }
    }

    /// True when the estimate is the truth itself (component `i` is agent `i`).
    pub fn is_perfect(&self) -> bool {
        matches!(self, Estimator::Perfect { .. })
    }

    /// The state to restore after a crash.
    pub fn snapshot(&self) -> EstimatorState {
        match self {
            Estimator::Perfect { .. } => EstimatorState::Perfect,
        }
    }

    /// Restores a snapshot.
    pub fn restore(&mut self, s: EstimatorState) {
        match (self, s) {
            (Estimator::Perfect { .. }, EstimatorState::Perfect) => {}
        }
    }
}
