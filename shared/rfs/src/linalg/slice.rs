//! Kernels on row-major slices with a run-time size, for the solvers' inner loops (the controllers'
//! systems are `nu x nu` per component or coupled groups of them): Cholesky factorisation and solves,
//! no explicit inverses, no allocation.

/// In-place Cholesky factorisation of the symmetric row-major `n x n` matrix `a` (the lower triangle
/// is read). On success the lower triangle holds `L` with `a = L L^T` and the strict upper triangle is
/// zeroed. Fails (returns `false`) when a pivot is not finite or not clearly positive: a pivot below
/// `n * eps` times the original diagonal entry counts as a failure, so numerically singular matrices
/// are rejected rather than producing huge gains. The recurrence is that of
/// [`super::fixed::cholesky_by`].
#[inline]
pub fn cholesky_in_place(a: &mut [f64], n: usize) -> bool {
    debug_assert!(a.len() >= n * n);
    let tol = n.max(1) as f64 * f64::EPSILON;
    for j in 0..n {
        let orig = a[j * n + j];
        let mut d = orig;
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        if !(d.is_finite() && d > tol * orig.abs() && d > 0.0) {
            return false;
        }
        let ljj = d.sqrt();
        a[j * n + j] = ljj;
        for i in (j + 1)..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s / ljj;
        }
        for i in 0..j {
            a[i * n + j] = 0.0;
        }
    }
    true
}

/// Solves `L L^T X = B` in place for `B` row-major `n x m` (`m` right-hand sides as columns), with `l`
/// the factor from [`cholesky_in_place`]. Divides by the diagonal; zero entries of `L` are skipped.
#[inline]
pub fn cholesky_solve_in_place(l: &[f64], n: usize, b: &mut [f64], m: usize) {
    debug_assert!(b.len() >= n * m);
    // Forward: L Y = B.
    for i in 0..n {
        let lii = l[i * n + i];
        for k in 0..i {
            let lik = l[i * n + k];
            if lik != 0.0 {
                for c in 0..m {
                    b[i * m + c] -= lik * b[k * m + c];
                }
            }
        }
        for c in 0..m {
            b[i * m + c] /= lii;
        }
    }
    // Backward: L^T X = Y.
    for i in (0..n).rev() {
        let lii = l[i * n + i];
        for k in (i + 1)..n {
            let lki = l[k * n + i];
            if lki != 0.0 {
                for c in 0..m {
                    b[i * m + c] -= lki * b[k * m + c];
                }
            }
        }
        for c in 0..m {
            b[i * m + c] /= lii;
        }
    }
}

/// Dot product.
#[inline]
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Infinity norm.
#[inline]
pub fn norm_inf(a: &[f64]) -> f64 {
    a.iter().fold(0.0_f64, |m, v| m.max(v.abs()))
}

/// Gershgorin bound on the largest eigenvalue of a symmetric row-major `d x d` matrix: the largest
/// absolute row sum.
pub fn gershgorin_bound(a: &[f64], d: usize) -> f64 {
    (0..d)
        .map(|r| a[r * d..(r + 1) * d].iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max)
}
