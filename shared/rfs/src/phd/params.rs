//! Parameters of the GM-PHD filter and their validation.

use crate::error::{Result, RfsError, ensure_finite};
use crate::gaussian::check_symmetric;
use crate::linalg::row_major;
pub use crate::measurement::MAX_MEAS_DIM;
use crate::measurement::SensorModel;
use crate::mixture::{MAX_DIM, Mixture};
use nalgebra::{DMatrix, SymmetricEigen};

/// One Gaussian spawning component `beta(x | zeta) = w N(x; F zeta + d, Q)` (Vo & Ma 2006, eq. 25).
#[derive(Debug, Clone, PartialEq)]
pub struct SpawnComponent {
    /// Spawn weight `w_beta` (expected number spawned per parent).
    pub weight: f64,
    /// Spawn transition `F_beta`, `nx x nx`.
    pub f: DMatrix<f64>,
    /// Spawn offset `d_beta`, length `nx`.
    pub d: Vec<f64>,
    /// Spawn covariance `Q_beta`, `nx x nx`, symmetric positive semi-definite.
    pub q: DMatrix<f64>,
}

/// How many components the reduced posterior may keep.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ComponentCap {
    /// At most this many components (Vo & Ma's `J_max`).
    Fixed(usize),
    /// Sized from the expected cardinality `N = sum of weights`: at most
    /// `max(min, ceil(per_target * N))` components. A fixed cap of 100 starves an 80-agent swarm.
    PerTarget {
        /// Components allowed per expected target.
        per_target: f64,
        /// Lower bound of the cap.
        min: usize,
    },
}

impl ComponentCap {
    /// The cap for a mixture whose weights sum to `expected_cardinality`.
    pub fn cap(&self, expected_cardinality: f64) -> usize {
        match *self {
            ComponentCap::Fixed(n) => n,
            ComponentCap::PerTarget { per_target, min } => {
                let c = (per_target * expected_cardinality.max(0.0)).ceil();
                if c >= usize::MAX as f64 {
                    usize::MAX
                } else {
                    (c as usize).max(min)
                }
            }
        }
    }
}

/// Parameters of the linear-Gaussian GM-PHD filter (Vo & Ma 2006).
///
/// The dynamics `(A, B)` are not stored here: they are passed to every step (see
/// [`crate::dynamics::LinearModel`]) so a controller may change them. The measurement model
/// (`H`, `R`, `p_D` and the clutter intensity `kappa`) is the sensor's own description,
/// [`SensorModel`]. Construct, then [`PhdParams::validate`] (the filter does it for you).
#[derive(Debug, Clone, PartialEq)]
pub struct PhdParams {
    /// Survival probability `p_S` in [0, 1].
    pub p_s: f64,
    /// The sensor: measurement matrix `H` (`nz x nx`, `1 <= nz <= 3`), noise `R`, detection
    /// probability `p_D` and clutter `kappa = lambda_c / V` (Vo: 10 / 2000^2 = 2.5e-6 m^-2).
    pub sensor: SensorModel,
    /// Process noise `Q`, `nx x nx`, symmetric positive semi-definite (`sigma_v^2 G G^T` is singular).
    pub q: DMatrix<f64>,
    /// Birth intensity: a mixture over the full state (dimension `nx`).
    pub birth: Mixture,
    /// Spawning components; empty for no spawning.
    pub spawn: Vec<SpawnComponent>,
    /// Pruning threshold `T`: components with weight below it are removed (Vo: 1e-5).
    pub prune_threshold: f64,
    /// Merging threshold `U` on the squared Mahalanobis distance (Vo: 4).
    pub merge_threshold: f64,
    /// Cap on the number of posterior components (`J_max`).
    pub cap: ComponentCap,
    /// Optional gate on the squared Mahalanobis distance of the innovation, e.g. chi^2_nz(0.999)
    /// (13.8155 for nz = 2); (measurement, component) pairs beyond it are skipped.
    pub gate: Option<f64>,
    /// Pairs whose unnormalised likelihood term `p_D w q(z)` is below `likelihood_cutoff * kappa` are
    /// skipped: each would change the normaliser by less than this fraction of the clutter term.
    /// Default 1e-12; 0 disables the cut-off.
    pub likelihood_cutoff: f64,
    /// Extraction threshold: components with weight above it give `round(w)` estimates (Vo: 0.5).
    pub extraction_threshold: f64,
}

impl PhdParams {
    /// State dimension `nx` (of `Q`).
    pub fn nx(&self) -> usize {
        self.q.nrows()
    }
    /// Measurement dimension `nz`.
    pub fn nz(&self) -> usize {
        self.sensor.nz()
    }
    /// The measurement matrix `H` (`nz x nx`).
    pub fn h(&self) -> DMatrix<f64> {
        self.sensor.h(self.nx())
    }
    /// The clutter intensity `kappa(z)` (a density in measurement units).
    pub fn kappa(&self) -> f64 {
        self.sensor.kappa()
    }

    /// Checks every parameter (ranges, finiteness, symmetric positive (semi-)definiteness, sizes),
    /// returning an error that names the offending parameter.
    pub fn validate(&self) -> Result<()> {
        let nx = self.nx();
        if !(1..=MAX_DIM).contains(&nx) {
            return Err(RfsError::invalid(
                "Q (process noise)",
                format!("state dimension {nx} is outside 1..={MAX_DIM}"),
            ));
        }
        probability("p_S", self.p_s)?;
        self.sensor.validate(nx)?;
        psd("Q (process noise)", &self.q, nx)?;
        if self.birth.dim() != nx {
            return Err(RfsError::dimension("birth intensity", nx, self.birth.dim()));
        }
        for (i, s) in self.spawn.iter().enumerate() {
            let what = |p: &str| format!("spawn component {i}: {p}");
            if !(s.weight.is_finite() && s.weight >= 0.0) {
                return Err(RfsError::invalid(
                    what("w_beta"),
                    format!("{} is not a finite non-negative weight", s.weight),
                ));
            }
            if s.f.shape() != (nx, nx) {
                return Err(RfsError::dimension(what("F_beta"), nx * nx, s.f.len()));
            }
            ensure_finite(&what("F_beta"), s.f.as_slice())?;
            if s.d.len() != nx {
                return Err(RfsError::dimension(what("d_beta"), nx, s.d.len()));
            }
            ensure_finite(&what("d_beta"), &s.d)?;
            psd(&what("Q_beta"), &s.q, nx)?;
        }
        non_negative("prune threshold T", self.prune_threshold)?;
        non_negative("merge threshold U", self.merge_threshold)?;
        match self.cap {
            ComponentCap::Fixed(0) => {
                return Err(RfsError::invalid("J_max", "must be at least 1"));
            }
            ComponentCap::PerTarget { per_target, min } => {
                if !(per_target.is_finite() && per_target > 0.0) {
                    return Err(RfsError::invalid(
                        "J_max per target",
                        format!("{per_target} is not a positive number"),
                    ));
                }
                if min == 0 {
                    return Err(RfsError::invalid("J_max minimum", "must be at least 1"));
                }
            }
            ComponentCap::Fixed(_) => {}
        }
        if let Some(g) = self.gate
            && !(g.is_finite() && g > 0.0)
        {
            return Err(RfsError::invalid(
                "gate",
                format!("{g} is not a positive squared Mahalanobis distance"),
            ));
        }
        if !(self.likelihood_cutoff.is_finite() && (0.0..1.0).contains(&self.likelihood_cutoff)) {
            return Err(RfsError::invalid(
                "likelihood cut-off",
                format!("{} is outside [0, 1)", self.likelihood_cutoff),
            ));
        }
        if !(self.extraction_threshold.is_finite() && self.extraction_threshold > 0.0) {
            return Err(RfsError::invalid(
                "extraction threshold",
                format!("{} is not a positive number", self.extraction_threshold),
            ));
        }
        Ok(())
    }
}

fn probability(what: &str, p: f64) -> Result<()> {
    if p.is_finite() && (0.0..=1.0).contains(&p) {
        Ok(())
    } else {
        Err(RfsError::invalid(what, format!("{p} is outside [0, 1]")))
    }
}

fn non_negative(what: &str, v: f64) -> Result<()> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(RfsError::invalid(
            what,
            format!("{v} is not a finite non-negative number"),
        ))
    }
}

fn psd(what: &str, m: &DMatrix<f64>, n: usize) -> Result<()> {
    if m.shape() != (n, n) {
        return Err(RfsError::dimension(what, n * n, m.len()));
    }
    check_symmetric(what, &row_major(m), n)?;
    let scale = m.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
    let eig = SymmetricEigen::new(m.clone());
    let min = eig
        .eigenvalues
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min);
    if min < -1e-9 * scale.max(f64::MIN_POSITIVE) {
        return Err(RfsError::invalid(
            what,
            format!("not positive semi-definite (smallest eigenvalue {min})"),
        ));
    }
    Ok(())
}
