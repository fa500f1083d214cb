//! The measurement model, beside the dynamics ([`crate::dynamics`]): what the sensor measures and how
//! well ([`SensorModel`]). The sensor stage draws scans from it; the GM-PHD and labeled filters'
//! parameters hold it as their likelihood.

use crate::error::{Result, RfsError, ensure_finite};
use crate::rng::TickRng;
use nalgebra::DMatrix;

/// Largest measurement dimension the filters' fixed-size kernels support.
pub const MAX_MEAS_DIM: usize = 3;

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
            &crate::linalg::row_major(&self.noise),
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
            &crate::linalg::row_major(&self.noise),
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
