//! Fixed-size kernels on row-major `[[f64; C]; R]` arrays (dimensions up to 6): on the stack, so the
//! compiler unrolls every loop, and nothing allocates. Index loops mirror the textbook recurrences.
//!
//! Two factor interfaces share one Cholesky recurrence ([`cholesky_by`]):
//! - [`Tri`], the distance kernels' factor: solves divide by the diagonal; packing into tables,
//!   `ln det` from the product of the diagonal, the precision formed from the factor.
//! - a bare factor [`Mat`] with the reciprocals of its diagonal ([`inv_diagonal`]), the GM-PHD
//!   kernels' form: [`forward`], [`backward_t`] and [`mahalanobis2`] multiply by the reciprocals.
//!
//! The two solve forms round differently (`s / l` is not `s * (1 / l)`), and both are on digest
//! paths, so both stay.
#![allow(clippy::needless_range_loop)]

use super::LN_2PI;

/// A row-major `R x C` matrix on the stack (`m[r][c]`); `Mat<D>` is square.
pub type Mat<const R: usize, const C: usize = R> = [[f64; C]; R];

/// Loads a row-major `R x C` matrix from a slice of length `R * C`.
#[inline(always)]
pub fn load<const R: usize, const C: usize>(s: &[f64]) -> Mat<R, C> {
    let mut m = [[0.0; C]; R];
    for r in 0..R {
        m[r].copy_from_slice(&s[r * C..(r + 1) * C]);
    }
    m
}

/// Stores a row-major `R x C` matrix into a slice of length `R * C`.
#[inline(always)]
pub fn store<const R: usize, const C: usize>(m: &Mat<R, C>, out: &mut [f64]) {
    for r in 0..R {
        out[r * C..(r + 1) * C].copy_from_slice(&m[r]);
    }
}

/// Loads a vector of length `N`.
#[inline(always)]
pub fn vload<const N: usize>(s: &[f64]) -> [f64; N] {
    let mut v = [0.0; N];
    v.copy_from_slice(&s[..N]);
    v
}

/// `A B`.
#[inline(always)]
pub fn mul<const R: usize, const K: usize, const C: usize>(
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

/// `A^T B`, each entry summed over the shared row index in order.
#[inline(always)]
pub fn mul_at<const K: usize, const R: usize, const C: usize>(
    a: &Mat<K, R>,
    b: &Mat<K, C>,
) -> Mat<R, C> {
    let mut o = [[0.0; C]; R];
    for r in 0..R {
        for c in 0..C {
            let mut s = 0.0;
            for k in 0..K {
                s += a[k][r] * b[k][c];
            }
            o[r][c] = s;
        }
    }
    o
}

/// `A B^T`.
#[inline(always)]
pub fn mul_bt<const R: usize, const K: usize, const C: usize>(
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
pub fn mat_vec<const R: usize, const C: usize>(a: &Mat<R, C>, x: &[f64; C]) -> [f64; R] {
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
pub fn symmetrise<const N: usize>(a: &mut Mat<N>) {
    for r in 0..N {
        for c in 0..r {
            let v = 0.5 * (a[r][c] + a[c][r]);
            a[r][c] = v;
            a[c][r] = v;
        }
    }
}

/// `sum_i y_i^2`, in order.
#[inline(always)]
pub fn norm2<const N: usize>(y: &[f64; N]) -> f64 {
    let mut s = 0.0;
    for v in y {
        s += v * v;
    }
    s
}

/// Lower Cholesky factor `L` with `A = L L^T` (only the lower triangle of `A` is read; `L` is zero
/// above the diagonal), or `None` as soon as a pivot `j` (the value whose square root becomes
/// `L_jj`) fails `pivot_ok(j, pivot)`.
#[inline(always)]
pub fn cholesky_by<const N: usize>(
    a: &Mat<N>,
    pivot_ok: impl Fn(usize, f64) -> bool,
) -> Option<Mat<N>> {
    let mut l = [[0.0; N]; N];
    for j in 0..N {
        let mut d = a[j][j];
        for k in 0..j {
            d -= l[j][k] * l[j][k];
        }
        if !pivot_ok(j, d) {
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

/// [`cholesky_by`] accepting only finite positive pivots: `None` when `A` is not (numerically)
/// positive definite or not finite.
#[inline(always)]
pub fn cholesky<const N: usize>(a: &Mat<N>) -> Option<Mat<N>> {
    cholesky_by(a, |_, d| d > 0.0 && d.is_finite())
}

/// Reciprocals of the diagonal of `L`.
#[inline(always)]
pub fn inv_diagonal<const N: usize>(l: &Mat<N>) -> [f64; N] {
    let mut d = [0.0; N];
    for i in 0..N {
        d[i] = 1.0 / l[i][i];
    }
    d
}

/// Solves `L y = b` by forward substitution, given the reciprocals of the diagonal of `L`.
#[inline(always)]
pub fn forward<const N: usize>(l: &Mat<N>, inv_diag: &[f64; N], b: &[f64; N]) -> [f64; N] {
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
pub fn backward_t<const N: usize>(l: &Mat<N>, inv_diag: &[f64; N], y: &[f64; N]) -> [f64; N] {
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

/// `x^T A^-1 x` through the Cholesky factor of `A` and the reciprocals of its diagonal.
#[inline(always)]
pub fn mahalanobis2<const N: usize>(l: &Mat<N>, inv_diag: &[f64; N], x: &[f64; N]) -> f64 {
    norm2(&forward(l, inv_diag, x))
}

/// `ln det (L L^T)` of a bare factor: the sum of the logarithms of its diagonal
/// ([`super::ln_det_from_diagonal`]).
#[inline(always)]
pub fn ln_det<const N: usize>(l: &Mat<N>) -> f64 {
    super::ln_det_from_diagonal((0..N).map(|a| l[a][a]))
}

/// Number of stored entries of a packed lower triangle.
pub const fn packed_len(d: usize) -> usize {
    d * (d + 1) / 2
}

/// Lower-triangular Cholesky factor `L` of an SPD matrix `S = L L^T` (entries above the diagonal are
/// 0); its solves divide by the diagonal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tri<const D: usize> {
    pub l: Mat<D>,
}

impl<const D: usize> Tri<D> {
    /// Cholesky factor of `a` (only the lower triangle is read); `None` when a pivot is not positive
    /// (NaN included; unlike [`cholesky`], an infinite pivot is accepted).
    #[inline]
    pub fn new(a: &Mat<D>) -> Option<Self> {
        cholesky_by(a, |_, d| d > 0.0).map(|l| Self { l })
    }

    /// Factor of `a + b` (row-major slices, lower triangles read).
    #[inline]
    pub fn of_sum(a: &[f64], b: &[f64]) -> Option<Self> {
        let mut s = [[0.0; D]; D];
        for r in 0..D {
            for c in 0..=r {
                s[r][c] = a[r * D + c] + b[r * D + c];
            }
        }
        Self::new(&s)
    }

    /// Writes the lower triangle row by row into `out` (length [`packed_len`]).
    #[inline]
    pub fn pack(&self, out: &mut [f64]) {
        let mut k = 0;
        for r in 0..D {
            for c in 0..=r {
                out[k] = self.l[r][c];
                k += 1;
            }
        }
    }

    /// Inverse of [`Tri::pack`].
    #[inline]
    pub fn unpack(p: &[f64]) -> Self {
        let mut l = [[0.0; D]; D];
        let mut k = 0;
        for (r, row) in l.iter_mut().enumerate() {
            for v in row.iter_mut().take(r + 1) {
                *v = p[k];
                k += 1;
            }
        }
        Self { l }
    }

    /// `ln det S = 2 ln prod L_rr`: one logarithm of the product (rounds differently from
    /// [`ln_det`], the sum of logarithms).
    #[inline]
    pub fn ln_det(&self) -> f64 {
        let mut p = 1.0;
        for r in 0..D {
            p *= self.l[r][r];
        }
        // One logarithm of the product; the diagonal of a factor of a covariance is far from overflow.
        2.0 * p.ln()
    }

    /// ln of the Gaussian normalising constant `(2 pi)^(-D/2) det(S)^(-1/2)`.
    #[inline]
    pub fn ln_norm(&self) -> f64 {
        -0.5 * (D as f64 * LN_2PI + self.ln_det())
    }

    /// Solves `L y = b`.
    #[inline]
    pub fn solve_l(&self, b: &[f64; D]) -> [f64; D] {
        let mut y = [0.0; D];
        for r in 0..D {
            let mut s = b[r];
            for c in 0..r {
                s -= self.l[r][c] * y[c];
            }
            y[r] = s / self.l[r][r];
        }
        y
    }

    /// Solves `L^T x = y`.
    #[inline]
    pub fn solve_lt(&self, y: &[f64; D]) -> [f64; D] {
        let mut x = [0.0; D];
        for r in (0..D).rev() {
            let mut s = y[r];
            for c in r + 1..D {
                s -= self.l[c][r] * x[c];
            }
            x[r] = s / self.l[r][r];
        }
        x
    }

    /// `S^-1 b` by two triangular solves.
    #[cfg(feature = "testing")]
    pub fn solve(&self, b: &[f64; D]) -> [f64; D] {
        self.solve_lt(&self.solve_l(b))
    }

    /// The precision `S^-1 = L^-T L^-1`, formed from the factor (needed as such in Hessians).
    #[inline]
    pub fn precision(&self) -> Mat<D> {
        // Columns of L^-1 by forward substitution on unit vectors, then P = (L^-1)^T (L^-1).
        let mut linv = [[0.0; D]; D];
        for c in 0..D {
            let mut e = [0.0; D];
            e[c] = 1.0;
            let col = self.solve_l(&e);
            for r in 0..D {
                linv[r][c] = col[r];
            }
        }
        let mut p = [[0.0; D]; D];
        for r in 0..D {
            for c in 0..=r {
                let mut s = 0.0;
                for k in r.max(c)..D {
                    s += linv[k][r] * linv[k][c];
                }
                p[r][c] = s;
                p[c][r] = s;
            }
        }
        p
    }

    /// Largest eigenvalue bound of `S = L L^T` ([`super::slice::gershgorin_bound`] of the product).
    pub fn lambda_max_bound(&self) -> f64 {
        super::slice::gershgorin_bound(self.product().as_flattened(), D)
    }

    /// `L L^T`.
    pub fn product(&self) -> Mat<D> {
        let mut s = [[0.0; D]; D];
        for r in 0..D {
            for c in 0..D {
                let mut v = 0.0;
                for k in 0..=r.min(c) {
                    v += self.l[r][k] * self.l[c][k];
                }
                s[r][c] = v;
            }
        }
        s
    }
}
