//! The estimator stage: what the controller believes about the swarm at each tick.

use super::plant::Agent;
use crate::dynamics::LinearModel;
use crate::error::{Result, RfsError};
use crate::mixture::Mixture;
use crate::phd::{ComponentCap, GmPhd, PhdParams, PhdState};
use crate::scenario::Scenario;
use nalgebra::DMatrix;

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
    /// The GM-PHD filter on the sensor's scans. At tick 0 the estimate is the filter's prior (the
    /// known deployment); from tick 1 on, each tick predicts with the controls of the previous tick
    /// and updates with the scan.
    Phd {
        /// The filter.
        filter: Box<GmPhd>,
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
}

/// The GM-PHD parameters of a scenario: `[filter]` for the filter's own settings, `[sensor]` for the
/// measurement model (positions), detection probability and clutter density `rate / volume`.
pub fn phd_params(s: &Scenario) -> Result<PhdParams> {
    let bad = |key: &str, p: String| RfsError::Scenario {
        file: s.file.clone(),
        key: key.into(),
        problem: p,
    };
    let f = s
        .spec
        .filter
        .as_ref()
        .ok_or_else(|| bad("filter", "missing section".into()))?;
    let sn = s.spec.sensor.as_ref().ok_or_else(|| {
        bad(
            "sensor",
            "the GM-PHD filter needs a [sensor] section".into(),
        )
    })?;
    let (nx, pos) = (s.model.nx(), &s.model.position_indices);
    let nz = pos.len();
    let mut h = DMatrix::zeros(nz, nx);
    for (r, &c) in pos.iter().enumerate() {
        h[(r, c)] = 1.0;
    }
    let r = sn.noise.to_matrix(nz).map_err(|p| bad("sensor.noise", p))?;
    let q = match &f.process_noise {
        Some(c) => c
            .to_matrix(nx)
            .map_err(|p| bad("filter.process_noise", p))?,
        None => vec![0.0; nx * nx],
    };
    let volume: f64 = sn.region.iter().map(|[lo, hi]| hi - lo).product();
    if !(volume > 0.0) {
        return Err(bad("sensor.region", "must have positive volume".into()));
    }
    let mut birth = Mixture::new(nx)?;
    for (i, b) in f.births.iter().enumerate() {
        let key = format!("filter.births[{i}]");
        let cov = match &b.cov {
            Some(c) => c.to_matrix(nx).map_err(|p| bad(&format!("{key}.cov"), p))?,
            None => {
                return Err(bad(
                    &format!("{key}.cov"),
                    "a birth component needs a covariance".into(),
                ));
            }
        };
        birth
            .push(b.weight.unwrap_or(0.03), &b.mean, &cov)
            .map_err(|e| bad(&key, e.to_string()))?;
    }
    let p = PhdParams {
        p_s: f.p_survive.unwrap_or(1.0),
        p_d: sn.p_detect,
        q: DMatrix::from_row_slice(nx, nx, &q),
        h,
        r: DMatrix::from_row_slice(nz, nz, &r),
        kappa: sn.clutter_rate / volume,
        birth,
        spawn: Vec::new(),
        prune_threshold: f.prune_threshold.unwrap_or(1e-5),
        merge_threshold: f.merge_threshold.unwrap_or(4.0),
        cap: match f.max_components {
            Some(n) => ComponentCap::Fixed(n),
            None => ComponentCap::PerTarget {
                per_target: 10.0,
                min: 100,
            },
        },
        gate: f.gate,
        likelihood_cutoff: 1e-12,
        extraction_threshold: f.extract_threshold.unwrap_or(0.5),
    };
    p.validate().map_err(|e| bad("filter", e.to_string()))?;
    Ok(p)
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
                })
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
            Estimator::Phd { filter, .. } => EstimatorState::Phd(filter.snapshot()),
        }
    }

    /// Restores a snapshot.
    pub fn restore(&mut self, s: EstimatorState) -> Result<()> {
        match (self, s) {
            (Estimator::Perfect { .. }, EstimatorState::Perfect) => Ok(()),
            (Estimator::Phd { filter, .. }, EstimatorState::Phd(st)) => filter.restore(st),
            _ => Err(RfsError::invalid(
                "estimator restore",
                "snapshot of a different estimator kind",
            )),
        }
    }
}
