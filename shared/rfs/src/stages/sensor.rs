//! The sensor: detections with probability p_D, Gaussian noise on the positions, and Poisson clutter
//! uniform over the surveillance region. Stateless apart from its configuration.

use super::plant::Agent;
use crate::rng::{Stream, TickRng};

/// Fixed parameters of the sensor.
#[derive(Debug, Clone)]
pub struct SensorConfig {
    /// State indices measured (the positions).
    pub measured: Vec<usize>,
    /// Probability of detection.
    pub p_detect: f64,
    /// Lower Cholesky factor of the measurement noise (row-major nz x nz).
    pub noise_chol: Vec<f64>,
    /// Mean number of clutter points per scan.
    pub clutter_rate: f64,
    /// Surveillance region, `[lo, hi]` per measurement axis.
    pub region: Vec<[f64; 2]>,
    /// Scenario seed.
    pub seed: u64,
}

impl SensorConfig {
    /// Volume of the surveillance region (for the clutter density kappa = rate / V).
    pub fn volume(&self) -> f64 {
        self.region.iter().map(|[lo, hi]| hi - lo).product()
    }

    /// The scan at tick `k`: detections of `agents` (in agent order) followed by clutter.
    pub fn scan(&self, k: u64, agents: &[Agent]) -> Vec<Vec<f64>> {
        let mut rng = TickRng::new(self.seed, Stream::Sensor, k);
        let nz = self.measured.len();
        let mut out = Vec::new();
        let mut noise = vec![0.0; nz];
        for a in agents {
            // Draw detection and noise for every agent so the stream does not depend on outcomes.
            let detected = rng.bernoulli(self.p_detect);
            rng.correlated_normal(&self.noise_chol, &mut noise);
            if detected {
                out.push(
                    self.measured
                        .iter()
                        .zip(&noise)
                        .map(|(&i, n)| a.x[i] + n)
                        .collect(),
                );
            }
        }
        let n_clutter = rng.poisson(self.clutter_rate);
        for _ in 0..n_clutter {
            out.push(
                self.region
                    .iter()
                    .map(|[lo, hi]| rng.uniform_in(*lo, *hi))
                    .collect(),
            );
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn detection_rate_noise_and_clutter() {
        let s = SensorConfig {
            measured: vec![0, 1],
            p_detect: 0.9,
            noise_chol: vec![0.1, 0.0, 0.0, 0.1],
            clutter_rate: 5.0,
            region: vec![[-10.0, 10.0], [-10.0, 10.0]],
            seed: 3,
        };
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
        assert_eq!(s.volume(), 400.0);
    }
}
