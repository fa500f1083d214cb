//! Single Gaussians: log densities through validated Cholesky factors (never explicit inverses).
//! The factor kernels live in the crate's linear-algebra module and are re-exported here.

use nalgebra::{Cholesky, Dyn};

pub use crate::linalg::checked::{check_symmetric, cholesky, ln_det, mahalanobis2};

pub use crate::linalg::LN_2PI;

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
