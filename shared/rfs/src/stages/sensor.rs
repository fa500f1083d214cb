//! The sensor: detections with probability p_D, Gaussian noise on the measured state entries, and
//! Poisson clutter uniform over the surveillance region.
//!
//! [`SensorModel`] is the one description of the sensor: the sensor stage ([`SensorConfig`]) draws
//! scans from it and the GM-PHD filter's parameters ([`crate::phd::PhdParams`]) hold it as their
//! measurement model. The stage is stateless apart from its configuration.

use super::plant::Agent;
use crate::error::{Result, RfsError, ensure_finite};
use crate::phd::params::MAX_MEAS_DIM;
use crate::rng::{Stream, TickRng};
use nalgebra::DMatrix;

/// What the sensor measures and how well: `z = (x[measured[0]], x[measured[1]], ...) + v` with
/// `v ~ N(0, noise)`, each agent detected with probability `p_detect`, plus Poisson(`clutter_rate`)
/// false alarms uniform over `region`.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorModel {
    /// State indices measured (the positions), 1 to 3 of them: the measurement matrix `H` selects
    /// them.
    pub measured: Vec<usize>,
    /// Probability of detection p_D.
    pub p_detect: f64,
    /// Measurement-noise covariance `R` (`nz x nz`, symmetric positive definite).
    pub noise: DMatrix<f64>,
    /// Mean number of clutter points per scan (`lambda_c`).
    pub clutter_rate: f64,
    /// Surveillance region, `[lo, hi]` per measurement axis.
    pub region: Vec<[f64; 2]>,
}

impl SensorModel {
    /// Measurement dimension `nz`.
    pub fn nz(&self) -> usize {
        self.measured.len()
    }

    /// The measurement matrix `H` (`nz x nx`): row `r` selects state entry `measured[r]`.
    pub fn h(&self, nx: usize) -> DMatrix<f64> {
        let mut h = DMatrix::zeros(self.nz(), nx);
        for (r, &c) in self.measured.iter().enumerate() {
            h[(r, c)] = 1.0;
        }
        h
    }

    /// Volume of the surveillance region.
    pub fn volume(&self) -> f64 {
        self.region.iter().map(|[lo, hi]| hi - lo).product()
    }

    /// The clutter intensity `kappa = clutter_rate / volume` (a density in measurement units).
    pub fn kappa(&self) -> f64 {
        self.clutter_rate / self.volume()
    }

    /// The measurement of state `x` with noise `v`: `x[measured] + v`.
    pub fn measure(&self, x: &[f64], v: &[f64]) -> Vec<f64> {
        self.measured
            .iter()
            .zip(v)
            .map(|(&i, n)| x[i] + n)
            .collect()
    }

    /// Appends the clutter of one scan, drawn from `rng`: a Poisson(`clutter_rate`) count of points
    /// uniform over the region.
    pub fn clutter(&self, rng: &mut TickRng, out: &mut Vec<Vec<f64>>) {
        let n = rng.poisson(self.clutter_rate);
        for _ in 0..n {
            out.push(
                self.region
                    .iter()
                    .map(|[lo, hi]| rng.uniform_in(*lo, *hi))
                    .collect(),
            );
        }
    }

    /// Checks the model for a state of dimension `nx`, naming the offending part (`H`, `p_D`, `R`,
    /// `clutter rate`, `sensor region`, `kappa`).
    pub fn validate(&self, nx: usize) -> Result<()> {
        let nz = self.nz();
        if !(1..=MAX_MEAS_DIM.min(nx)).contains(&nz) {
            return Err(RfsError::invalid(
                "H (measurement matrix)",
                format!(
                    "measurement dimension {nz} is outside 1..={}",
                    MAX_MEAS_DIM.min(nx)
                ),
            ));
        }
        if let Some(&i) = self.measured.iter().find(|&&i| i >= nx) {
            return Err(RfsError::invalid(
                "H (measurement matrix)",
                format!("measured state entry {i} is out of range: the state has {nx} entries"),
            ));
        }
        if !(self.p_detect.is_finite() && (0.0..=1.0).contains(&self.p_detect)) {
            return Err(RfsError::invalid(
                "p_D",
                format!("{} is outside [0, 1]", self.p_detect),
            ));
        }
        if self.noise.shape() != (nz, nz) {
            return Err(RfsError::dimension(
                "R (measurement noise)",
                nz * nz,
                self.noise.len(),
            ));
        }
        crate::gaussian::cholesky(
            "R (measurement noise)",
            &crate::phd::params::to_row_major(&self.noise),
            nz,
        )?;
        if !(self.clutter_rate.is_finite() && self.clutter_rate >= 0.0) {
            return Err(RfsError::invalid(
                "clutter rate",
                format!("{} is not a finite non-negative number", self.clutter_rate),
            ));
        }
        if self.region.len() != nz {
            return Err(RfsError::dimension("sensor region", nz, self.region.len()));
        }
        for (i, [lo, hi]) in self.region.iter().enumerate() {
            ensure_finite(&format!("sensor region coordinate {i}"), &[*lo, *hi])?;
            if !(lo < hi) {
                return Err(RfsError::invalid(
                    format!("sensor region coordinate {i}"),
                    format!("[{lo}, {hi}] is not a non-empty interval"),
                ));
            }
        }
        let kappa = self.kappa();
        if !kappa.is_finite() {
            return Err(RfsError::invalid(
                "kappa (clutter intensity)",
                format!(
                    "clutter rate / region volume = {} / {} is not finite",
                    self.clutter_rate,
                    self.volume()
                ),
            ));
        }
        Ok(())
    }

    /// The row-major lower Cholesky factor of the noise, for drawing `v`.
    pub fn noise_chol(&self) -> Result<Vec<f64>> {
        let nz = self.nz();
        let c = crate::gaussian::cholesky(
            "R (measurement noise)",
            &crate::phd::params::to_row_major(&self.noise),
            nz,
        )?;
        let l = c.l();
        let mut out = vec![0.0; nz * nz];
        for r in 0..nz {
            for k in 0..=r {
                out[r * nz + k] = l[(r, k)];
            }
        }
        Ok(out)
    }
}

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
