//! Fixed-size small-matrix kernels (`N <= 6`): row-major `[[f64; C]; R]` arrays on the stack, so the
//! compiler unrolls every loop. Cholesky factors and triangular solves only, never explicit inverses.
#![allow(clippy::needless_range_loop)]

/// A row-major `R x C` matrix on the stack.
pub(crate) type Mat<const R: usize, const C: usize> = [[f64; C]; R];

/// Loads a row-major `R x C` matrix from a slice of length `R * C`.
#[inline(always)]
pub(crate) fn load<const R: usize, const C: usize>(s: &[f64]) -> Mat<R, C> {
    let mut m = [[0.0; C]; R];
    for r in 0..R {
        m[r].copy_from_slice(&s[r * C..(r + 1) * C]);
    }
    m
}

/// Stores a row-major `R x C` matrix into a slice of length `R * C`.
#[inline(always)]
pub(crate) fn store<const R: usize, const C: usize>(m: &Mat<R, C>, out: &mut [f64]) {
    for r in 0..R {
        out[r * C..(r + 1) * C].copy_from_slice(&m[r]);
    }
}

/// Loads a vector of length `N`.
#[inline(always)]
pub(crate) fn vload<const N: usize>(s: &[f64]) -> [f64; N] {
    let mut v = [0.0; N];
    v.copy_from_slice(&s[..N]);
    v
}

/// `A B`.
#[inline(always)]
pub(crate) fn mul<const R: usize, const K: usize, const C: usize>(
    a: &Mat<R, K>,
    b: &Mat<K, C>,
) -> Mat<R, C> {
    let mut o = [[0.0; C]; R];
    for r in 0..R {
        for k in 0..K {
            let v = a[r][k];
            for c in 0..C {
                o[r][c] += v * b[k][c];
            }
        }
    }
    o
}

/// `A B^T`.
#[inline(always)]
pub(crate) fn mul_bt<const R: usize, const K: usize, const C: usize>(
    a: &Mat<R, K>,
    b: &Mat<C, K>,
) -> Mat<R, C> {
    let mut o = [[0.0; C]; R];
    for r in 0..R {
        for c in 0..C {
            let mut s = 0.0;
            for k in 0..K {
                s += a[r][k] * b[c][k];
            }
            o[r][c] = s;
        }
    }
    o
}

/// `A x`.
#[inline(always)]
pub(crate) fn mat_vec<const R: usize, const C: usize>(a: &Mat<R, C>, x: &[f64; C]) -> [f64; R] {
    let mut o = [0.0; R];
    for r in 0..R {
        let mut s = 0.0;
        for c in 0..C {
            s += a[r][c] * x[c];
        }
        o[r] = s;
    }
    o
}

/// `(A + A^T) / 2`: keeps round-off from breaking the symmetry of a covariance.
#[inline(always)]
pub(crate) fn symmetrise<const N: usize>(a: &mut Mat<N, N>) {
    for r in 0..N {
        for c in 0..r {
            let v = 0.5 * (a[r][c] + a[c][r]);
            a[r][c] = v;
            a[c][r] = v;
        }
    }
}

/// Lower Cholesky factor `L` with `A = L L^T`, or `None` when `A` is not (numerically) positive definite.
#[inline(always)]
pub(crate) fn cholesky<const N: usize>(a: &Mat<N, N>) -> Option<Mat<N, N>> {
    let mut l = [[0.0; N]; N];
    for j in 0..N {
        let mut d = a[j][j];
        for k in 0..j {
            d -= l[j][k] * l[j][k];
        }
        if !(d > 0.0 && d.is_finite()) {
            return None;
        }
        let ljj = d.sqrt();
        l[j][j] = ljj;
        for i in j + 1..N {
            let mut s = a[i][j];
            for k in 0..j {
                s -= l[i][k] * l[j][k];
            }
            l[i][j] = s / ljj;
        }
    }
    Some(l)
}

/// Solves `L y = b` by forward substitution, given the reciprocals of the diagonal of `L`.
#[inline(always)]
pub(crate) fn forward<const N: usize>(
    l: &Mat<N, N>,
    inv_diag: &[f64; N],
    b: &[f64; N],
) -> [f64; N] {
    let mut y = [0.0; N];
    for i in 0..N {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i][k] * y[k];
        }
        y[i] = s * inv_diag[i];
    }
    y
}

/// Solves `L^T x = y` by back substitution, given the reciprocals of the diagonal of `L`.
#[inline(always)]
pub(crate) fn backward_t<const N: usize>(
    l: &Mat<N, N>,
    inv_diag: &[f64; N],
    y: &[f64; N],
) -> [f64; N] {
    let mut x = [0.0; N];
    for i in (0..N).rev() {
        let mut s = y[i];
        for k in i + 1..N {
            s -= l[k][i] * x[k];
        }
        x[i] = s * inv_diag[i];
    }
    x
}

/// Reciprocals of the diagonal of `L`.
#[inline(always)]
pub(crate) fn inv_diagonal<const N: usize>(l: &Mat<N, N>) -> [f64; N] {
    let mut d = [0.0; N];
    for i in 0..N {
        d[i] = 1.0 / l[i][i];
    }
    d
}

/// `x^T A^-1 x` through the Cholesky factor of `A`.
#[inline(always)]
pub(crate) fn mahalanobis2<const N: usize>(
    l: &Mat<N, N>,
    inv_diag: &[f64; N],
    x: &[f64; N],
) -> f64 {
    let y = forward(l, inv_diag, x);
    let mut s = 0.0;
    for v in y {
        s += v * v;
    }
    s
}

/// Calls `$f::<NX, NZ>($args)` for the runtime dimensions `($nx, $nz)` with `1 <= nz <= nx <= 6`,
/// `nz <= 3`; evaluates `$otherwise` for any other pair.
macro_rules! dispatch_nx_nz {
    ($nx:expr, $nz:expr, $f:ident ( $($arg:expr),* ), $otherwise:expr) => {
        match ($nx, $nz) {
            (1, 1) => $f::<1, 1>($($arg),*),
            (2, 1) => $f::<2, 1>($($arg),*),
            (2, 2) => $f::<2, 2>($($arg),*),
            (3, 1) => $f::<3, 1>($($arg),*),
            (3, 2) => $f::<3, 2>($($arg),*),
            (3, 3) => $f::<3, 3>($($arg),*),
            (4, 1) => $f::<4, 1>($($arg),*),
            (4, 2) => $f::<4, 2>($($arg),*),
            (4, 3) => $f::<4, 3>($($arg),*),
            (5, 1) => $f::<5, 1>($($arg),*),
            (5, 2) => $f::<5, 2>($($arg),*),
            (5, 3) => $f::<5, 3>($($arg),*),
            (6, 1) => $f::<6, 1>($($arg),*),
            (6, 2) => $f::<6, 2>($($arg),*),
            (6, 3) => $f::<6, 3>($($arg),*),
            _ => $otherwise,
        }
    };
}

/// Calls `$f::<N>($args)` for the runtime dimension `$n` in `1..=6`; evaluates `$otherwise` otherwise.
macro_rules! dispatch_n {
    ($n:expr, $f:ident ( $($arg:expr),* ), $otherwise:expr) => {
        match $n {
            1 => $f::<1>($($arg),*),
            2 => $f::<2>($($arg),*),
            3 => $f::<3>($($arg),*),
            4 => $f::<4>($($arg),*),
            5 => $f::<5>($($arg),*),
            6 => $f::<6>($($arg),*),
            _ => $otherwise,
        }
    };
}

pub(crate) use dispatch_n;
pub(crate) use dispatch_nx_nz;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_and_solves_agree_with_the_matrix() {
        let a: Mat<3, 3> = [[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]];
        let l = cholesky(&a).unwrap();
        let llt = mul_bt(&l, &l);
        for r in 0..3 {
            for c in 0..3 {
                assert!((llt[r][c] - a[r][c]).abs() < 1e-14);
            }
        }
        let inv = inv_diagonal(&l);
        let b = [1.0, -2.0, 0.5];
        let x = backward_t(&l, &inv, &forward(&l, &inv, &b));
        let ax = mat_vec(&a, &x);
        for i in 0..3 {
            assert!((ax[i] - b[i]).abs() < 1e-13);
        }
        assert!(cholesky(&[[1.0, 2.0], [2.0, 1.0]]).is_none());
        assert!(cholesky(&[[f64::NAN]]).is_none());
    }
}
