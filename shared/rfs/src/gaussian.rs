//! Single Gaussians: validated Cholesky factors and log densities (never explicit inverses).

use crate::error::{Result, RfsError};
use nalgebra::{Cholesky, DMatrix, DVector, Dyn};

/// ln(2 pi).
pub const LN_2PI: f64 = 1.837_877_066_409_345_3;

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

/// ln det of the matrix factored by `chol`.
pub fn ln_det(chol: &Cholesky<f64, Dyn>) -> f64 {
    2.0 * chol
        .l_dirty()
        .diagonal()
        .iter()
        .map(|v| v.ln())
        .sum::<f64>()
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

/// ln N(x; m, P) with P given by its Cholesky factor.
pub fn ln_normal(x: &[f64], m: &[f64], chol: &Cholesky<f64, Dyn>) -> f64 {
    let d = x.len();
    let diff: Vec<f64> = x.iter().zip(m).map(|(a, b)| a - b).collect();
    -0.5 * (d as f64 * LN_2PI + ln_det(chol) + mahalanobis2(chol, &diff))
}

/// ln of a sum of exponentials, computed stably. Returns -inf for an empty slice.
pub fn ln_sum_exp(values: &[f64]) -> f64 {
    let max = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if max == f64::NEG_INFINITY {
        return max;
    }
    max + values.iter().map(|v| (v - max).exp()).sum::<f64>().ln()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn standard_normal_at_zero() {
        let c = cholesky("I", &[1.0, 0.0, 0.0, 1.0], 2).unwrap();
        let v = ln_normal(&[0.0, 0.0], &[0.0, 0.0], &c);
        assert!((v - (-LN_2PI)).abs() < 1e-14);
    }

    #[test]
    fn rejects_non_spd_and_asymmetric() {
        assert!(matches!(
            cholesky("c", &[1.0, 2.0, 2.0, 1.0], 2),
            Err(RfsError::NotSpd { .. })
        ));
        assert!(matches!(
            cholesky("c", &[1.0, 0.5, 0.0, 1.0], 2),
            Err(RfsError::NotSpd { .. })
        ));
        assert!(matches!(
            cholesky("c", &[1.0, f64::NAN, f64::NAN, 1.0], 2),
            Err(RfsError::NotFinite { .. })
        ));
    }

    #[test]
    fn ln_sum_exp_is_stable() {
        let v = ln_sum_exp(&[-1000.0, -1000.0]);
        assert!((v - (-1000.0 + 2f64.ln())).abs() < 1e-12);
        assert_eq!(ln_sum_exp(&[]), f64::NEG_INFINITY);
    }
}
