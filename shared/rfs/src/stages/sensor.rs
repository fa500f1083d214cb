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

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    fn model() -> SensorModel {
        SensorModel {
            measured: vec![0, 1],
            p_detect: 0.9,
            noise: DMatrix::identity(2, 2) * 0.01,
            clutter_rate: 5.0,
            region: vec![[-10.0, 10.0], [-10.0, 10.0]],
        }
    }

    #[test]
    fn detection_rate_noise_and_clutter() {
        let s = SensorConfig::new(model(), 4, 3).unwrap();
        let agents: Vec<Agent> = (0..100)
            .map(|i| Agent {
                id: i,
                x: vec![0.0, 0.0, 0.0, 0.0],
            })
            .collect();
        let mut near = 0usize;
        let mut total = 0usize;
        for k in 0..200 {
            let z = s.scan(k, &agents);
            total += z.len();
            near += z
                .iter()
                .filter(|z| z[0].abs() < 0.5 && z[1].abs() < 0.5)
                .count();
            assert!(z.iter().all(|z| z.iter().all(|v| v.abs() <= 10.0)));
        }
        let per_scan_det = near as f64 / 200.0;
        assert!((per_scan_det - 90.0).abs() < 1.5, "{per_scan_det}");
        let per_scan_clutter = (total - near) as f64 / 200.0;
        assert!((per_scan_clutter - 5.0).abs() < 0.6, "{per_scan_clutter}");
        assert_eq!(s.scan(7, &agents), s.scan(7, &agents));
        assert_eq!(s.model.volume(), 400.0);
        assert_eq!(s.model.kappa(), 5.0 / 400.0);
        assert_eq!(
            s.model.h(4),
            DMatrix::from_row_slice(2, 4, &[1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0])
        );
    }

    #[test]
    fn a_bad_model_is_an_error_naming_the_part() {
        let bad = |f: &dyn Fn(&mut SensorModel), name: &str| {
            let mut m = model();
            f(&mut m);
            let e = SensorConfig::new(m, 4, 0).unwrap_err().to_string();
            assert!(e.contains(name), "{e} should name {name}");
        };
        bad(&|m| m.measured = vec![], "H");
        bad(&|m| m.measured = vec![0, 4], "H");
        bad(&|m| m.p_detect = 1.5, "p_D");
        bad(&|m| m.noise = DMatrix::identity(3, 3), "R");
        bad(&|m| m.noise[(0, 0)] = -1.0, "R");
        bad(&|m| m.clutter_rate = f64::NAN, "clutter rate");
        bad(
            &|m| {
                m.region.pop();
            },
            "sensor region",
        );
        bad(&|m| m.region[1] = [1.0, 1.0], "sensor region coordinate 1");
    }
}
