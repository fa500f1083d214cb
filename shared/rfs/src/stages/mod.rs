//! The four stages of the closed loop, as plain types with explicit state and one `step` per tick:
//! [`plant`] (the true agents), [`sensor`] (detections and clutter), [`estimator`] (the GM-PHD filter,
//! or the truth as a mixture under perfect information) and [`controller`] (QN-MPC or iLQR on the
//! estimated mixture). No stage reads a clock or global randomness, so the in-process loop and the
//! pipeline, which call the very same `step`s, give bit-identical results.
//!
//! [`build`] turns a scenario into the stages (the one place that reads its stage sections);
//! [`tick`] holds the four together.

pub mod build;
pub mod capacity;
pub mod controller;
pub mod estimator;
pub mod plant;
pub mod sensor;
pub mod snapshot;
pub mod tick;

pub use capacity::Capacity;
pub use controller::{ControlStep, ControllerStage};
pub use estimator::{Estimate, Estimator};
pub use plant::{Agent, Plant};
pub use sensor::{SensorConfig, SensorModel};
pub use tick::{Stages, TickOutputs};

/// Controls for the true agents from the controls of the estimated components.
///
/// Rule: every agent applies the control of the component most responsible for its true position:
/// the largest `ln w_j + ln N(p; m_j, P_j)` over the components' position marginals (ties go to the
/// lower index). A heavy component one standard deviation away thus beats a stray light component
/// sitting on the agent, and under perfect information (the components are the agents, weight 1,
/// in the same order) agent `i` applies control `i`. An agent with no component applies zero control.
pub fn assign_controls(
    agents: &[Agent],
    estimate: &crate::mixture::Mixture,
    component_controls: &[f64],
    nu: usize,
    position_indices: &[usize],
) -> crate::error::Result<Vec<Vec<f64>>> {
    let pos = estimate.marginal(position_indices)?;
    let chols = (0..pos.len())
        .map(|j| crate::gaussian::cholesky("estimated component covariance", pos.cov(j), pos.dim()))
        .collect::<crate::error::Result<Vec<_>>>()?;
    let mut p = vec![0.0; position_indices.len()];
    Ok(agents
        .iter()
        .map(|a| {
            for (q, &i) in p.iter_mut().zip(position_indices) {
                *q = a.x[i];
            }
            let mut best = (f64::NEG_INFINITY, None);
            for (j, c) in chols.iter().enumerate() {
                let w = pos.weight(j);
                if w <= 0.0 {
                    continue;
                }
                let score = w.ln() + crate::gaussian::ln_normal(&p, pos.mean(j), c);
                if score > best.0 {
                    best = (score, Some(j));
                }
            }
            match best.1 {
                Some(j) => component_controls[j * nu..(j + 1) * nu].to_vec(),
                None => vec![0.0; nu],
            }
        })
        .collect())
}
