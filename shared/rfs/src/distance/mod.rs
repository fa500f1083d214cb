//! Distributional distances between Gaussian-mixture intensities (paper Section IV) with exact
//! gradients and Hessians with respect to the means of the current mixture `f`.
//!
//! With `f = sum_i w_f^i N(.; m_f^i, P_f^i)` and the desired `g = sum_j w_g^j N(.; m_g^j, P_g^j)`:
//!
//! - `J_ff = sum_{i,j} w_f^i w_f^j N(m_f^j; m_f^i, P_f^i + P_f^j)` (the `i = j` terms are included in the
//!   value; they are constant in the means), `J_fg` and `J_gg` likewise. Cross terms use
//!   `S = P_f^i + P_g^j` (the paper prints the indices swapped).
//! - [`DistanceKind::L2`]: `self_weight J_ff - 2 cross_weight J_fg [+ desired_weight J_gg]`.
//! - [`DistanceKind::L2Quadratic`]: the same plus `- alpha sum_{i,j} w_f^i w_g^j ln N(m_g^j; m_f^i, S_ij)`,
//!   a convex quadratic whose gradient is `+alpha w w S^-1 (m_f - m_g)` (it pulls towards the targets).
//! - [`DistanceKind::CauchySchwarz`]: `self_weight (0.5 ln J_ff [+ 0.5 ln J_gg] - ln J_fg)`.
//!
//! `[...]` terms are present when [`DistanceSpec::include_desired_self`] is set; they are constant.
//!
//! # The authors' costs
//!
//! - Cases 1-3 (acceleration model): `600 (J_ff - 2 J_fg) + sum w w (-ln N)`, i.e. `self_weight =
//!   cross_weight = 600`, `alpha = 1`: [`DistanceSpec::paper_acceleration`]. In the paper's notation this is
//!   `600 D_L2mod(1/600)` without the constant `J_gg`; see [`DistanceSpec::l2_mod`].
//! - Clohessy-Wiltshire star: `300 J_ff - 2400 J_fg + (1/30) sum w w (-ln N)`, i.e. `self_weight = 300`,
//!   `cross_weight = 1200`, `alpha = 1/30`: [`DistanceSpec::paper_cw`].
//!
//! # Positions only
//!
//! The authors' Gaussians are over positions. With full-state mixtures (4-D or 6-D) take the position
//! marginal first, `Mixture::marginal(&model.position_indices)`, for both `f` and `g`: the means become
//! the position sub-vectors and the covariances their position blocks. The [`DistanceCost`] then works
//! on the stacked positions.
//!
//! ```
//! use rfs::Mixture;
//! use rfs::cost::PositionCost;
//! use rfs::distance::{DistanceCost, DistanceSpec};
//! let p = [0.25, 0.0, 0.0, 0.25];
//! // Case 1: four agents at (+-3, +-3), targets at (+-1, +-1), P = 0.25 I.
//! let f = Mixture::with_shared_cov(2, &[1.0; 4], &[3., 3., -3., 3., -3., -3., 3., -3.], &p)?;
//! let g = Mixture::with_shared_cov(2, &[1.0; 4], &[1., 1., -1., 1., -1., -1., 1., -1.], &p)?;
//! let cost = DistanceCost::new(&DistanceSpec::paper_acceleration(), &f, &g)?;
//! let mut grad = vec![0.0; 8];
//! let v = cost.value_grad(f.means(), &mut grad);
//! assert!(v.is_finite() && grad[0] > 0.0); // descent moves agent 1 from (3, 3) towards (1, 1)
//! # Ok::<(), rfs::RfsError>(())
//! ```
//!
//! # Speed
//!
//! [`DistanceCost`] precomputes everything that does not depend on `f`'s means. The kernels are
//! const-generic in the dimension (1..=6, dispatched at run time). Fast paths: when every covariance of
//! a mixture is the same (within [`SHARED_COV_RTOL`]) each kind of pair has one `S` (isotropic `S = s I`
//! is cheapest); when `g`'s covariances are shared the log term collapses to `g`'s weight, centroid and
//! scatter (`O(n_f)` for value, gradient and Hessian); pair terms beyond the squared Mahalanobis
//! distance [`Q_CUT`] are skipped, and for many components a bucket grid keeps far pairs from being
//! visited at all. The Cauchy-Schwarz cross term is summed in the log domain (relative cut-off), so
//! far-apart mixtures keep a finite value and a meaningful gradient.

mod cost;
mod eval;
#[doc(hidden)] // not API: public for the unit tests in tests/all/unit
pub mod grid;
mod pairs;
mod spec;

use crate::error::{Result, RfsError};
use crate::mixture::Mixture;

pub use cost::DistanceCost;
pub use eval::Q_CUT;
pub use pairs::SHARED_COV_RTOL;
pub use spec::{DistanceKind, DistanceSpec, EvalOptions, GridPolicy, LogPath, PairPath, Strategy};

fn check_pair(f: &Mixture, g: &Mixture) -> Result<()> {
    if f.dim() != g.dim() {
        return Err(RfsError::dimension(
            "current vs desired mixture",
            g.dim(),
            f.dim(),
        ));
    }
    Ok(())
}

/// One-shot distance between the current mixture `f` and the desired `g`.
pub fn value(spec: &DistanceSpec, f: &Mixture, g: &Mixture) -> Result<f64> {
    check_pair(f, g)?;
    DistanceCost::new(spec, f, g)?.try_value(f.means())
}

/// One-shot distance and its gradient with respect to `f`'s stacked means.
pub fn gradient(spec: &DistanceSpec, f: &Mixture, g: &Mixture) -> Result<(f64, Vec<f64>)> {
    check_pair(f, g)?;
    let c = DistanceCost::new(spec, f, g)?;
    let mut grad = vec![0.0; f.means().len()];
    let v = c.try_value_grad(f.means(), &mut grad)?;
    Ok((v, grad))
}

/// One-shot dense Hessian (row-major `(n d) x (n d)`) with respect to `f`'s stacked means.
pub fn hessian(spec: &DistanceSpec, f: &Mixture, g: &Mixture) -> Result<Vec<f64>> {
    check_pair(f, g)?;
    let c = DistanceCost::new(spec, f, g)?;
    let n = f.means().len();
    let mut h = vec![0.0; n * n];
    c.try_hess_dense(f.means(), &mut h)?;
    Ok(h)
}

/// Checks that `cov` is a symmetric positive-definite `d x d` matrix; the error names it with
/// `label()`, which is built only on failure (this runs for every component of every build).
fn check_spd(label: impl Fn() -> String, cov: &[f64], d: usize) -> Result<()> {
    if crate::gaussian::cholesky("covariance", cov, d).is_ok() {
        return Ok(());
    }
    crate::gaussian::cholesky(&label(), cov, d).map(|_| ())
}
