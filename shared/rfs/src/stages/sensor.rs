//! The sensor: detections with probability p_D, Gaussian noise on the measured state entries, and
//! Poisson clutter uniform over the surveillance region.
//!
//! The stage ([`SensorConfig`]) draws scans from the measurement model
//! ([`crate::measurement::SensorModel`]), which the GM-PHD filter's parameters hold too. The stage
//! is stateless apart from its configuration.

use super::plant::Agent;
use crate::error::Result;
use crate::measurement::SensorModel;
use crate::rng::{Stream, TickRng};

/// The sensor stage's fixed parameters: the model, the seed of its random stream and the noise
/// factor drawn from.
#[derive(Debug, Clone)]
pub struct SensorConfig {
    /// What the sensor measures and how well.
    pub model: SensorModel,
    /// Scenario seed.
    pub seed: u64,
    /// Lower Cholesky factor of the measurement noise (row-major `nz x nz`).
    noise_chol: Vec<f64>,
}

impl SensorConfig {
    /// The stage of `model` under `seed` (the model is validated for states of dimension `nx`).
    pub fn new(model: SensorModel, nx: usize, seed: u64) -> Result<Self> {
        model.validate(nx)?;
        Ok(Self {
            noise_chol: model.noise_chol()?,
            model,
            seed,
        })
    }

    /// The scan at tick `k`: detections of `agents` (in agent order) followed by clutter.
    pub fn scan(&self, k: u64, agents: &[Agent]) -> Vec<Vec<f64>> {
        let mut rng = TickRng::new(self.seed, Stream::Sensor, k);
        let mut out = Vec::new();
        let mut noise = vec![0.0; self.model.nz()];
        for a in agents {
            // Draw detection and noise for every agent so the stream does not depend on outcomes.
            let detected = rng.bernoulli(self.model.p_detect);
            rng.correlated_normal(&self.noise_chol, &mut noise);
            if detected {
                out.push(self.model.measure(&a.x, &noise));
            }
        }
        self.model.clutter(&mut rng, &mut out);
        out
    }
}
