//! The estimator stage: what the controller believes about the swarm at each tick.

use super::plant::Agent;
use crate::dynamics::LinearModel;
use crate::error::{Result, RfsError};
use crate::lmb::{Label, Lmb, LmbState};
use crate::mixture::Mixture;
use crate::phd::{GmPhd, PhdState};

/// The estimate at one tick.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    /// The intensity the controller acts on (full state).
    pub mixture: Mixture,
    /// Extracted point estimates (full state).
    pub points: Vec<Vec<f64>>,
    /// Expected number of agents (sum of weights).
    pub expected_count: f64,
    /// The labeled filter's extra: each point's track label and existence, and the count's
    /// variance (`None` for the other estimators).
    pub labeled: Option<Labeled>,
}

/// What the labeled filter adds to an estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct Labeled {
    /// Track label of each point (aligned with [`Estimate::points`]).
    pub labels: Vec<Label>,
    /// Existence probability of each point's track.
    pub existence: Vec<f64>,
    /// Variance of the cardinality, `sum r (1 - r)`.
    pub variance: f64,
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
    /// The GM-PHD filter on the sensor's scans. At tick 0 the estimate is the filter's prior (the
    /// known deployment); from tick 1 on, each tick predicts with the controls of the previous tick
    /// and updates with the scan.
    Phd {
        /// The filter.
        filter: Box<GmPhd>,
        /// The dynamics used in the prediction (with the controls).
        model: LinearModel,
    },
    /// The labeled multi-Bernoulli filter, stepped as the GM-PHD is; the controller acts on one
    /// Gaussian per track (its mixture collapsed, weighted by its existence), so each control is a
    /// track's, and the plant gives each track's control to one agent ([`super::ControlRule`]).
    Lmb {
        /// The filter.
        filter: Box<Lmb>,
        /// The dynamics used in the prediction (with the controls).
        model: LinearModel,
    },
}

/// The estimator's mutable state, for snapshot and restore.
#[derive(Debug, Clone, PartialEq)]
pub enum EstimatorState {
    /// Perfect information holds no state.
    Perfect,
    /// The filter's state.
    Phd(PhdState),
    /// The labeled filter's tracks.
    Lmb(LmbState),
}

impl Estimator {
    /// The estimate at tick `k` from the truth (perfect information) or the scan.
    ///
    /// `controls` are the previous tick's controls, one row per component of the previous estimate.
    pub fn step(
        &mut self,
        k: u64,
        truth: &[Agent],
        scan: &[Vec<f64>],
        controls: &[f64],
    ) -> Result<Estimate> {
        match self {
            Estimator::Perfect { cov, nx } => {
                let mut m = Mixture::new(*nx)?;
                for a in truth {
                    m.push(1.0, &a.x, cov)?;
                }
                let points = truth.iter().map(|a| a.x.clone()).collect();
                Ok(Estimate {
                    expected_count: truth.len() as f64,
                    mixture: m,
                    points,
                    labeled: None,
                })
            }
            Estimator::Phd { filter, model } => {
                if k > 0 {
                    let controls = (!controls.is_empty()).then_some(controls);
                    filter.step(model, controls, scan)?;
                }
                let post = filter.posterior().clone();
                let points = crate::phd::extract(&post, filter.params().extraction_threshold);
                Ok(Estimate {
                    expected_count: post.total_weight(),
                    mixture: post,
                    points,
                    labeled: None,
                })
            }
            Estimator::Lmb { filter, model } => {
                if k > 0 {
                    let per_comp = if controls.is_empty() {
                        None
                    } else {
                        Some(
                            filter
                                .state()
                                .controls_per_component(controls, model.nu())?,
                        )
                    };
                    filter.step(model, per_comp.as_deref(), scan)?;
                }
                let (card, chosen) = filter.extract();
                let st = filter.state();
                Ok(Estimate {
                    expected_count: card.mean,
                    mixture: st.collapsed(),
                    points: chosen
                        .iter()
                        .map(|&i| filter.track_mean(i).to_vec())
                        .collect(),
                    labeled: Some(Labeled {
                        labels: chosen.iter().map(|&i| st.labels[i]).collect(),
                        existence: chosen.iter().map(|&i| st.existence[i]).collect(),
                        variance: card.variance,
                    }),
                })
            }
        }
    }

    /// How the plant gives this estimator's per-component controls to the agents.
    pub fn control_rule(&self) -> super::ControlRule {
        match self {
            Estimator::Lmb { .. } => super::ControlRule::OneToOne,
            _ => super::ControlRule::Responsibility,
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
            Estimator::Phd { filter, .. } => EstimatorState::Phd(filter.snapshot()),
            Estimator::Lmb { filter, .. } => EstimatorState::Lmb(filter.snapshot()),
        }
    }

    /// Restores a snapshot.
    pub fn restore(&mut self, s: EstimatorState) -> Result<()> {
        match (self, s) {
            (Estimator::Perfect { .. }, EstimatorState::Perfect) => Ok(()),
            (Estimator::Phd { filter, .. }, EstimatorState::Phd(st)) => filter.restore(st),
            (Estimator::Lmb { filter, .. }, EstimatorState::Lmb(st)) => filter.restore(st),
            _ => Err(RfsError::invalid(
                "estimator restore",
                "snapshot of a different estimator kind",
            )),
        }
    }
}
