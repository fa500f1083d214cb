//! The labeled filter's parameters and their validation.

use crate::error::{Result, RfsError};
use crate::phd::PhdParams;

/// Parameters of the LMB filter: the GM-PHD's model, sensor, birth intensity (a Poisson process of
/// new agents, as in the GM-PHD) and reduction parameters, and the filter's own.
#[derive(Debug, Clone, PartialEq)]
pub struct LmbParams {
    /// Model, sensor, birth, gate and the per-track reduction (prune `T`, merge `U`).
    pub phd: PhdParams,
    /// Tracks whose existence falls below this are removed (default 1e-3).
    pub existence_prune: f64,
    /// Gaussian components kept per track (default 5).
    pub track_components: usize,
    /// Groups with at most this many hypotheses (bounded by `prod (1 + gated measurements)`) are
    /// solved exactly; larger ones are sampled (default 10,000).
    pub hypotheses: usize,
    /// Gibbs sweeps per sampled group (default 1,000).
    pub gibbs_sweeps: usize,
    /// Seed of the Gibbs draws.
    pub seed: u64,
}

impl LmbParams {
    /// Defaults for the filter's own settings around `phd`.
    pub fn new(phd: PhdParams) -> Self {
        Self {
            phd,
            existence_prune: 1e-3,
            track_components: 5,
            hypotheses: 10_000,
            gibbs_sweeps: 1_000,
            seed: 0,
        }
    }

    /// Checks every parameter, naming the offending one.
    pub fn validate(&self) -> Result<()> {
        self.phd.validate()?;
        if !(self.phd.kappa() > 0.0 && self.phd.kappa().is_finite()) {
            return Err(RfsError::invalid(
                "sensor clutter_rate",
                "the labeled filter weighs each detection against clutter: the clutter intensity \
                 must be positive",
            ));
        }
        if !self.phd.spawn.is_empty() {
            return Err(RfsError::invalid(
                "spawn",
                "the labeled filter has no spawning model",
            ));
        }
        if !(self.existence_prune > 0.0 && self.existence_prune < 1.0) {
            return Err(RfsError::invalid(
                "existence_prune",
                format!("{} is outside (0, 1)", self.existence_prune),
            ));
        }
        if self.track_components == 0 {
            return Err(RfsError::invalid("track_components", "must be at least 1"));
        }
        if self.hypotheses == 0 {
            return Err(RfsError::invalid("hypotheses", "must be at least 1"));
        }
        if self.gibbs_sweeps == 0 {
            return Err(RfsError::invalid("gibbs_sweeps", "must be at least 1"));
        }
        Ok(())
    }
}
