//! The four stages of the closed loop, as plain types with explicit state and one `step` per tick:
//! [`plant`] (the true agents), [`sensor`] (detections and clutter), [`estimator`] (the GM-PHD filter,
//! or the truth as a mixture under perfect information) and [`controller`] (QN-MPC or iLQR on the
//! estimated mixture). No stage reads a clock or global randomness, so the in-process loop and the
//! pipeline, which call the very same `step`s, give bit-identical results.

pub mod controller;
pub mod estimator;
pub mod plant;
pub mod sensor;
pub mod snapshot;

pub use controller::{ControlStep, ControllerStage};
pub use estimator::{Estimate, Estimator};
pub use plant::{Agent, Plant};
pub use sensor::SensorConfig;

/// Controls for the true agents from the controls of the estimated components.
///
/// Rule: every agent applies the control of the estimated component whose mean position is nearest
/// to its true position (Euclidean; ties go to the lower component index), among the components of
/// weight at least `min_weight` (the ones the estimate believes are agents), or among all components
/// when none is that heavy. Under perfect information the components are the agents in the same order
/// (weight 1), so agent `i` applies control `i`. An agent with no component at all applies zero control.
pub fn assign_controls(
    agents: &[Agent],
    component_positions: &[Vec<f64>],
    component_weights: &[f64],
    min_weight: f64,
    component_controls: &[f64],
    nu: usize,
    position_indices: &[usize],
) -> Vec<Vec<f64>> {
    let any_heavy = component_weights.iter().any(|&w| w >= min_weight);
    agents
        .iter()
        .map(|a| {
            let mut best = (f64::INFINITY, None);
            for (j, p) in component_positions.iter().enumerate() {
                if any_heavy && component_weights[j] < min_weight {
                    continue;
                }
                let d2: f64 = position_indices
                    .iter()
                    .zip(p)
                    .map(|(&i, q)| (a.x[i] - q).powi(2))
                    .sum();
                if d2 < best.0 {
                    best = (d2, Some(j));
                }
            }
            match best.1 {
                Some(j) => component_controls[j * nu..(j + 1) * nu].to_vec(),
                None => vec![0.0; nu],
            }
        })
        .collect()
}
