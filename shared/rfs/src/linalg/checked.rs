//! Validated factors of user-supplied covariances (any dimension, on nalgebra): the symmetry and
//! finiteness checks with named errors, the Cholesky factor, its `ln det` and Mahalanobis distances.
//! Public as [`crate::gaussian::cholesky`], [`crate::gaussian::check_symmetric`],
//! [`crate::gaussian::ln_det`] and [`crate::gaussian::mahalanobis2`].

use crate::error::{Result, RfsError};
use nalgebra::{Cholesky, DMatrix, DVector, Dyn};

/// Relative tolerance of the symmetry check on covariances.
const SYMMETRY_TOL: f64 = 1e-9;

/// Checks that a row-major `d x d` matrix is finite and symmetric, naming `what` otherwise.
pub fn check_symmetric(what: &str, cov: &[f64], d: usize) -> Result<()> {
    if cov.len() != d * d {
        return Err(RfsError::dimension(what, d * d, cov.len()));
    }
    crate::error::ensure_finite(what, cov)?;
    let scale = cov
        .iter()
        .fold(0.0_f64, |a, v| a.max(v.abs()))
        .max(f64::MIN_POSITIVE);
    for i in 0..d {
        for j in 0..i {
            if (cov[i * d + j] - cov[j * d + i]).abs() > SYMMETRY_TOL * scale {
                return Err(RfsError::NotSpd { what: what.into() });
            }
        }
    }
    Ok(())
}

/// Cholesky factor of a symmetric positive-definite row-major `d x d` matrix.
pub fn cholesky(what: &str, cov: &[f64], d: usize) -> Result<Cholesky<f64, Dyn>> {
    check_symmetric(what, cov, d)?;
    let m = DMatrix::from_row_slice(d, d, cov);
    Cholesky::new(m).ok_or_else(|| RfsError::NotSpd { what: what.into() })
}

/// ln det of the matrix factored by `chol` ([`super::ln_det_from_diagonal`]).
pub fn ln_det(chol: &Cholesky<f64, Dyn>) -> f64 {
    super::ln_det_from_diagonal(chol.l_dirty().diagonal().iter().copied())
}

/// Squared Mahalanobis distance `d^T P^-1 d` through the Cholesky factor of P.
pub fn mahalanobis2(chol: &Cholesky<f64, Dyn>, diff: &[f64]) -> f64 {
    let mut v = DVector::from_column_slice(diff);
    chol.l_dirty()
        .solve_lower_triangular_mut(&mut v)
        .then_some(())
        .expect("Cholesky factor has a positive diagonal");
    v.norm_squared()
}
