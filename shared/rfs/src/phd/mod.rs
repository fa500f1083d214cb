//! The Gaussian-mixture PHD filter (Vo & Ma 2006; paper eqs. rfs1, rfs2, funcf) with the control in
//! the prediction (`m' = A m + B u` per component), plus JSON-lines I/O and (feature `testing`) scan
//! simulation.
//!
//! The filter is four parts, each a plain function usable on its own:
//! [`predict()`] (survival, control, spawning, birth), [`update()`] (detections against clutter
//! `kappa`, in log space), [`reduce()`] (prune, merge, cap) and [`extract()`] (`round(w)` estimates per
//! component above 0.5). [`GmPhd`] strings them together with its state ([`PhdState`], clonable for
//! snapshot and restore) and reusable buffers. Everything is deterministic: same inputs, same bits.
//!
//! With Vo & Ma's scenario (`vo`, a test fixture: cargo feature `testing`):
//! ```
//! use rfs::phd::{GmPhd, vo};
//! let model = vo::cv_model(1.0).unwrap();
//! let mut filter = GmPhd::new(vo::phd_params()).unwrap();
//! let scan = vec![vec![1.0, 2.0], vec![400.0, -600.0]];
//! let controls = vec![0.0; filter.posterior().len() * model.nu()];
//! let report = filter.step(&model, Some(&controls), &scan).unwrap();
//! assert!(report.expected_cardinality > 0.0);
//! ```

#[doc(hidden)] // not API: public for the unit tests in tests/all/unit
pub mod cells;
pub mod io;
#[doc(hidden)] // not API: public for the unit tests in tests/all/unit
pub mod json;
pub mod params;
pub mod predict;
pub mod reduce;
// The dense textbook filter, the tests' oracle and the benchmark's baseline (feature `testing`).
#[cfg(feature = "testing")]
#[doc(hidden)]
pub mod reference;
#[cfg(any(test, feature = "testing"))]
pub mod sim;
pub mod update;
// Vo & Ma's scenario as test and benchmark fixtures (feature `testing`).
#[cfg(feature = "testing")]
pub mod vo;

pub use params::{ComponentCap, PhdParams, SpawnComponent};
pub use predict::predict;
pub use reduce::{ReduceStats, ReduceWorkspace, cap, merge, prune, reduce};
pub use update::{UpdateStats, UpdateWorkspace, update};

use crate::dynamics::LinearModel;
use crate::error::{Result, RfsError};
use crate::mixture::Mixture;

/// State estimates of the components with weight above `threshold`: `round(w)` copies of each mean,
/// in component order.
pub fn extract(mixture: &Mixture, threshold: f64) -> Vec<Vec<f64>> {
    let mut out = Vec::new();
    for i in 0..mixture.len() {
        let w = mixture.weight(i);
        if w > threshold {
            for _ in 0..(w.round() as usize) {
                out.push(mixture.mean(i).to_vec());
            }
        }
    }
    out
}

/// The filter's state: everything needed to continue from here (clone it to snapshot).
#[derive(Debug, Clone, PartialEq)]
pub struct PhdState {
    /// Number of steps taken.
    pub steps: u64,
    /// The posterior intensity after the last step.
    pub posterior: Mixture,
}

/// What one filter step did and produced.
#[derive(Debug, Clone, PartialEq)]
pub struct StepReport {
    /// Index of this step (the filter's step counter before it).
    pub step: u64,
    /// Components after prediction.
    pub predicted: usize,
    /// Update statistics (pairs inside the gate, components written).
    pub update: UpdateStats,
    /// Reduction statistics.
    pub reduce: ReduceStats,
    /// Components of the posterior.
    pub components: usize,
    /// Expected cardinality: the sum of the posterior weights.
    pub expected_cardinality: f64,
    /// Extracted state estimates.
    pub estimates: Vec<Vec<f64>>,
}

/// The GM-PHD filter: validated parameters, state and reusable buffers.
#[derive(Debug, Clone)]
pub struct GmPhd {
    params: PhdParams,
    state: PhdState,
    predicted: Mixture,
    updated: Mixture,
    reduced: Mixture,
    uws: UpdateWorkspace,
    rws: ReduceWorkspace,
}

impl GmPhd {
    /// A filter with an empty prior (targets enter through the birth intensity).
    pub fn new(params: PhdParams) -> Result<Self> {
        let nx = params.nx();
        params.validate()?;
        Self::with_prior(params, Mixture::new(nx)?)
    }

    /// A filter starting from the intensity `prior` (dimension `nx`).
    pub fn with_prior(params: PhdParams, prior: Mixture) -> Result<Self> {
        params.validate()?;
        let nx = params.nx();
        if prior.dim() != nx {
            return Err(RfsError::dimension("prior intensity", nx, prior.dim()));
        }
        Ok(Self {
            params,
            state: PhdState {
                steps: 0,
                posterior: prior,
            },
            predicted: Mixture::new(nx)?,
            updated: Mixture::new(nx)?,
            reduced: Mixture::new(nx)?,
            uws: UpdateWorkspace::default(),
            rws: ReduceWorkspace::default(),
        })
    }

    /// The parameters.
    pub fn params(&self) -> &PhdParams {
        &self.params
    }
    /// The current posterior intensity (controls passed to [`GmPhd::step`] align with its components).
    pub fn posterior(&self) -> &Mixture {
        &self.state.posterior
    }
    /// The state.
    pub fn state(&self) -> &PhdState {
        &self.state
    }
    /// A copy of the state, to [`GmPhd::restore`] later.
    pub fn snapshot(&self) -> PhdState {
        self.state.clone()
    }
    /// Continues from a snapshot.
    pub fn restore(&mut self, state: PhdState) -> Result<()> {
        if state.posterior.dim() != self.params.nx() {
            return Err(RfsError::dimension(
                "restored posterior",
                self.params.nx(),
                state.posterior.dim(),
            ));
        }
        self.state = state;
        Ok(())
    }
    /// The predicted intensity of the last step.
    pub fn last_predicted(&self) -> &Mixture {
        &self.predicted
    }

    /// Expected cardinality of the posterior.
    pub fn expected_cardinality(&self) -> f64 {
        self.state.posterior.total_weight()
    }

    /// One predict-update-reduce-extract cycle on the measurements `scan` (each of length `nz`).
    ///
    /// `controls`: one row of `model.nu()` values per current posterior component (see
    /// [`predict()`]), or `None` for zero control. On error the state is unchanged.
    pub fn step<Z: AsRef<[f64]>>(
        &mut self,
        model: &LinearModel,
        controls: Option<&[f64]>,
        scan: &[Z],
    ) -> Result<StepReport> {
        update::check_scan(scan, self.params.nz())?;
        predict(
            &self.params,
            model,
            &self.state.posterior,
            controls,
            &mut self.predicted,
        )?;
        let ust = update(
            &self.params,
            &self.predicted,
            scan,
            self.params.prune_threshold,
            &mut self.updated,
            &mut self.uws,
        )?;
        let rst = reduce(
            &self.params,
            &self.updated,
            &mut self.reduced,
            &mut self.rws,
        )?;
        tracing::debug!(
            step = self.state.steps,
            measurements = scan.len(),
            predicted = self.predicted.len(),
            updated = self.updated.len(),
            pruned = rst.pruned,
            after_merge = rst.merged,
            capped = rst.capped,
            components = self.reduced.len(),
            cardinality = self.reduced.total_weight(),
            "GM-PHD step"
        );
        std::mem::swap(&mut self.reduced, &mut self.state.posterior);
        let step = self.state.steps;
        self.state.steps += 1;
        let post = &self.state.posterior;
        Ok(StepReport {
            step,
            predicted: self.predicted.len(),
            update: ust,
            reduce: rst,
            components: post.len(),
            expected_cardinality: post.total_weight(),
            estimates: extract(post, self.params.extraction_threshold),
        })
    }
}
