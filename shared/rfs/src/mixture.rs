//! Gaussian-mixture intensities: weights, means and covariances in flat, cache-friendly storage.
//!
//! The integral of the intensity is the expected number of agents: the sum of the weights.

use crate::error::{Result, RfsError, ensure_finite};
use crate::gaussian::{cholesky, ln_normal, ln_sum_exp};

/// Smallest and largest state dimension a mixture may have.
pub const MIN_DIM: usize = 1;
/// Largest state dimension a mixture may have (Clohessy-Wiltshire: 6).
pub const MAX_DIM: usize = 6;

/// A Gaussian-mixture intensity over `R^dim`.
///
/// Component `i` has weight `weights[i]`, mean `means[i*dim..(i+1)*dim]` and row-major covariance
/// `covs[i*dim*dim..(i+1)*dim*dim]`. Every covariance pushed through [`Mixture::push`] has been checked
/// to be symmetric positive definite.
#[derive(Debug, Clone, PartialEq)]
pub struct Mixture {
    dim: usize,
    weights: Vec<f64>,
    means: Vec<f64>,
    covs: Vec<f64>,
}

impl Mixture {
    /// Bytes a component over `R^dim` takes at most while a mixture grows (weight, mean and
    /// covariance, with a vector's doubling).
    pub fn bytes_per_component(dim: usize) -> usize {
        2 * size_of::<f64>() * (1 + dim + dim * dim)
    }

    /// An empty mixture over `R^dim`.
    pub fn new(dim: usize) -> Result<Self> {
        if !(MIN_DIM..=MAX_DIM).contains(&dim) {
            return Err(RfsError::invalid(
                "mixture dimension",
                format!("{dim} is outside {MIN_DIM}..={MAX_DIM}"),
            ));
        }
        Ok(Self {
            dim,
            weights: Vec::new(),
            means: Vec::new(),
            covs: Vec::new(),
        })
    }

    /// Builds a mixture from per-component slices, validating each component.
    pub fn from_components(
        dim: usize,
        weights: &[f64],
        means: &[f64],
        covs: &[f64],
    ) -> Result<Self> {
        let mut m = Self::new(dim)?;
        let n = weights.len();
        if means.len() != n * dim {
            return Err(RfsError::dimension("mixture means", n * dim, means.len()));
        }
        if covs.len() != n * dim * dim {
            return Err(RfsError::dimension(
                "mixture covariances",
                n * dim * dim,
                covs.len(),
            ));
        }
        for i in 0..n {
            m.push(
                weights[i],
                &means[i * dim..(i + 1) * dim],
                &covs[i * dim * dim..(i + 1) * dim * dim],
            )
            .map_err(|e| with_component(e, i))?;
        }
        Ok(m)
    }

    /// A mixture whose components all share one covariance.
    pub fn with_shared_cov(
        dim: usize,
        weights: &[f64],
        means: &[f64],
        cov: &[f64],
    ) -> Result<Self> {
        let covs: Vec<f64> = (0..weights.len())
            .flat_map(|_| cov.iter().copied())
            .collect();
        Self::from_components(dim, weights, means, &covs)
    }

    /// Appends a component after checking its weight, mean and covariance.
    pub fn push(&mut self, weight: f64, mean: &[f64], cov: &[f64]) -> Result<()> {
        let d = self.dim;
        if mean.len() != d {
            return Err(RfsError::dimension("component mean", d, mean.len()));
        }
        if !weight.is_finite() || weight < 0.0 {
            return Err(RfsError::invalid(
                "component weight",
                format!("{weight} is not a finite non-negative number"),
            ));
        }
        ensure_finite("component mean", mean)?;
        cholesky("component covariance", cov, d)?;
        self.push_unchecked(weight, mean, cov);
        Ok(())
    }

    /// Appends a component without validation: for hot paths whose inputs are SPD by construction
    /// (Kalman updates, merges of validated components).
    pub fn push_unchecked(&mut self, weight: f64, mean: &[f64], cov: &[f64]) {
        debug_assert_eq!(mean.len(), self.dim);
        debug_assert_eq!(cov.len(), self.dim * self.dim);
        self.weights.push(weight);
        self.means.extend_from_slice(mean);
        self.covs.extend_from_slice(cov);
    }

    /// Removes every component, keeping the allocations.
    pub fn clear(&mut self) {
        self.weights.clear();
        self.means.clear();
        self.covs.clear();
    }

    /// State dimension.
    pub fn dim(&self) -> usize {
        self.dim
    }
    /// Number of components.
    pub fn len(&self) -> usize {
        self.weights.len()
    }
    /// True when there are no components.
    pub fn is_empty(&self) -> bool {
        self.weights.is_empty()
    }
    /// All weights.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }
    /// All weights, mutable.
    pub fn weights_mut(&mut self) -> &mut [f64] {
        &mut self.weights
    }
    /// All means, component after component.
    pub fn means(&self) -> &[f64] {
        &self.means
    }
    /// All means, mutable (means carry no validity invariant beyond being finite).
    pub fn means_mut(&mut self) -> &mut [f64] {
        &mut self.means
    }
    /// All covariances, component after component, each row-major.
    pub fn covs(&self) -> &[f64] {
        &self.covs
    }
    /// All covariances, mutable: the caller keeps them symmetric positive definite.
    pub fn covs_mut(&mut self) -> &mut [f64] {
        &mut self.covs
    }
    /// Weight of component `i`.
    pub fn weight(&self, i: usize) -> f64 {
        self.weights[i]
    }
    /// Mean of component `i`.
    pub fn mean(&self, i: usize) -> &[f64] {
        &self.means[i * self.dim..(i + 1) * self.dim]
    }
    /// Covariance of component `i`, row-major.
    pub fn cov(&self, i: usize) -> &[f64] {
        let dd = self.dim * self.dim;
        &self.covs[i * dd..(i + 1) * dd]
    }

    /// The integral of the intensity: the expected number of agents.
    pub fn total_weight(&self) -> f64 {
        self.weights.iter().sum()
    }

    /// ln of the intensity at `x`, through Cholesky factors and log-sum-exp (no underflow far away).
    pub fn ln_intensity(&self, x: &[f64]) -> Result<f64> {
        if x.len() != self.dim {
            return Err(RfsError::dimension("evaluation point", self.dim, x.len()));
        }
        let mut terms = Vec::with_capacity(self.len());
        for i in 0..self.len() {
            if self.weights[i] > 0.0 {
                let c = cholesky("component covariance", self.cov(i), self.dim)?;
                terms.push(self.weights[i].ln() + ln_normal(x, self.mean(i), &c));
            }
        }
        Ok(ln_sum_exp(&terms))
    }

    /// The intensity at `x`.
    pub fn intensity(&self, x: &[f64]) -> Result<f64> {
        Ok(self.ln_intensity(x)?.exp())
    }

    /// The marginal mixture over the state indices `idx` (for example the positions only):
    /// sub-vectors of the means and sub-blocks of the covariances.
    pub fn marginal(&self, idx: &[usize]) -> Result<Mixture> {
        if let Some(&bad) = idx.iter().find(|&&i| i >= self.dim) {
            return Err(RfsError::invalid(
                "marginal index",
                format!("{bad} >= dimension {}", self.dim),
            ));
        }
        let mut out = Mixture::new(idx.len())?;
        let k = idx.len();
        let mut mean = vec![0.0; k];
        let mut cov = vec![0.0; k * k];
        for i in 0..self.len() {
            let (m, c) = (self.mean(i), self.cov(i));
            for (a, &ia) in idx.iter().enumerate() {
                mean[a] = m[ia];
                for (b, &ib) in idx.iter().enumerate() {
                    cov[a * k + b] = c[ia * self.dim + ib];
                }
            }
            out.push_unchecked(self.weights[i], &mean, &cov);
        }
        Ok(out)
    }
}

fn with_component(e: RfsError, i: usize) -> RfsError {
    match e {
        RfsError::NotSpd { what } => RfsError::NotSpd {
            what: format!("component {i}: {what}"),
        },
        RfsError::NotFinite { what } => RfsError::NotFinite {
            what: format!("component {i}: {what}"),
        },
        RfsError::Invalid { what, problem } => RfsError::Invalid {
            what: format!("component {i}: {what}"),
            problem,
        },
        other => other,
    }
}
