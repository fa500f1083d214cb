//! The crate's small dense linear algebra, in one place: Cholesky factors, triangular solves,
//! log-determinants and quadratic forms (never explicit inverses of covariances).
//!
//! - [`fixed`]: const-generic `R x C` arrays on the stack (dimensions up to 6), for the distance and
//!   GM-PHD kernels; [`with_dim!`] turns a run-time dimension into the const generic.
//! - [`slice`]: row-major slices with a run-time size, for the controllers (in-place Cholesky and
//!   multi-right-hand-side solves, dot products, norms).
//! - [`checked`]: validated factors of user-supplied covariances on nalgebra, public as
//!   [`crate::gaussian::cholesky`] and friends.
//!
//! Results are bit for bit part of the run digests, so the kernels keep their exact operation order.
//! Two pairs look alike but round differently, and both forms are on digest paths:
//! - triangular solves dividing by the diagonal ([`fixed::Tri`], [`slice::cholesky_solve_in_place`])
//!   versus multiplying by its precomputed reciprocals ([`fixed::forward`], [`fixed::backward_t`]);
//! - `ln det` as one logarithm of the product of the diagonal ([`fixed::Tri::ln_det`]) versus the sum
//!   of the logarithms ([`ln_det_from_diagonal`]).
//!
//! The Cholesky recurrence itself is one ([`fixed::cholesky_by`]); its callers differ only in which
//! pivots they accept (the in-place [`slice::cholesky_in_place`] also rejects pivots that are small
//! relative to the diagonal).

pub mod checked;
pub mod fixed;
pub mod slice;

/// ln(2 pi) (public as [`crate::gaussian::LN_2PI`]).
pub const LN_2PI: f64 = 1.837_877_066_409_345_3;

/// Row-major copy of a matrix (the layout of [`crate::Mixture`] covariances).
pub fn row_major(m: &nalgebra::DMatrix<f64>) -> Vec<f64> {
    let mut v = Vec::with_capacity(m.len());
    for r in 0..m.nrows() {
        for c in 0..m.ncols() {
            v.push(m[(r, c)]);
        }
    }
    v
}

/// `ln det (L L^T) = 2 sum_i ln L_ii` from the diagonal of a Cholesky factor `L`, summed in order.
#[inline]
pub fn ln_det_from_diagonal(diag: impl IntoIterator<Item = f64>) -> f64 {
    2.0 * diag.into_iter().map(f64::ln).sum::<f64>()
}

/// Expands `$body` with the run-time dimension(s) bound as `const` items, one match arm per supported
/// value, and evaluates `$fallback` for any other value.
///
/// - `with_dim!(d, fallback, D => body)`: `d` in `1..=6`.
/// - `with_dim!(d, [1, 2, 3], fallback, D => body)`: `d` in the listed values.
/// - `with_dim!((nx, nu), [(6, 3), (4, 2)], fallback, (NX, NU) => body)`: the listed pairs.
#[doc(hidden)] // not API: exported for the unit tests (`rfs::with_dim!`)
#[macro_export]
macro_rules! with_dim {
    (($a:expr, $b:expr), [$(($va:literal, $vb:literal)),+ $(,)?], $fallback:expr, ($A:ident, $B:ident) => $body:expr) => {
        match ($a, $b) {
            $(
                ($va, $vb) => {
                    const $A: usize = $va;
                    const $B: usize = $vb;
                    $body
                }
            )+
            _ => $fallback,
        }
    };
    ($d:expr, [$($v:literal),+ $(,)?], $fallback:expr, $D:ident => $body:expr) => {
        match $d {
            $(
                $v => {
                    const $D: usize = $v;
                    $body
                }
            )+
            _ => $fallback,
        }
    };
    ($d:expr, $fallback:expr, $D:ident => $body:expr) => {
        $crate::with_dim!($d, [1, 2, 3, 4, 5, 6], $fallback, $D => $body)
    };
}

pub use crate::with_dim;
