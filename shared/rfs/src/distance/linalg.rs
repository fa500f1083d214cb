//! Fixed-size dense kernels for `D x D` symmetric positive-definite matrices (`D` in 1..=6):
//! Cholesky factors, triangular solves and the precision matrix formed from a factor.
//!
//! Everything is plain arrays so the compiler unrolls the loops; nothing allocates. Index loops mirror
//! the textbook recurrences.
#![allow(clippy::needless_range_loop)]

use crate::gaussian::LN_2PI;

/// A `D x D` matrix, row-major (`m[r][c]`).
pub(crate) type Mat<const D: usize> = [[f64; D]; D];

/// Lower-triangular Cholesky factor `L` of an SPD matrix `S = L L^T` (entries above the diagonal are 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Tri<const D: usize> {
    pub l: Mat<D>,
}

/// Loads a row-major `D x D` matrix from a slice of length `D*D`.
#[inline]
pub(crate) fn load_mat<const D: usize>(s: &[f64]) -> Mat<D> {
    let mut m = [[0.0; D]; D];
    for (r, row) in m.iter_mut().enumerate() {
        row.copy_from_slice(&s[r * D..(r + 1) * D]);
    }
    m
}

/// Number of stored entries of a packed lower triangle.
pub(crate) const fn packed_len(d: usize) -> usize {
    d * (d + 1) / 2
}

impl<const D: usize> Tri<D> {
    /// Cholesky factor of `a` (only the lower triangle is read); `None` when `a` is not positive definite.
    #[inline]
    pub fn new(a: &Mat<D>) -> Option<Self> {
        let mut l = [[0.0; D]; D];
        for r in 0..D {
            for c in 0..=r {
                let mut s = a[r][c];
                for k in 0..c {
                    s -= l[r][k] * l[c][k];
                }
                if r == c {
                    if s.is_nan() || s <= 0.0 {
                        return None;
                    }
                    l[r][r] = s.sqrt();
                } else {
                    l[r][c] = s / l[c][c];
                }
            }
        }
        Some(Self { l })
    }

    /// Factor of `a + b`.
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

    /// ln det S = 2 sum ln L_rr.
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
    #[cfg(test)]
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

    /// Largest eigenvalue bound of `S = L L^T`: the largest absolute row sum (Gershgorin).
    pub fn lambda_max_bound(&self) -> f64 {
        let s = self.product();
        s.iter()
            .map(|row| row.iter().map(|v| v.abs()).sum::<f64>())
            .fold(0.0, f64::max)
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

/// Gershgorin bound on the largest eigenvalue of a symmetric row-major `d x d` matrix.
pub(crate) fn lambda_max_bound_dyn(a: &[f64], d: usize) -> f64 {
    (0..d)
        .map(|r| a[r * d..(r + 1) * d].iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn factor_solves_and_precision() {
        let a: Mat<3> = [[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]];
        let t = Tri::new(&a).unwrap();
        let p = t.product();
        for r in 0..3 {
            for c in 0..3 {
                assert!((p[r][c] - a[r][c]).abs() < 1e-14);
            }
        }
        let b = [1.0, -2.0, 0.5];
        let x = t.solve(&b);
        for r in 0..3 {
            let ax: f64 = (0..3).map(|c| a[r][c] * x[c]).sum();
            assert!((ax - b[r]).abs() < 1e-13);
        }
        let prec = t.precision();
        for r in 0..3 {
            for c in 0..3 {
                let v: f64 = (0..3).map(|k| a[r][k] * prec[k][c]).sum();
                assert!((v - if r == c { 1.0 } else { 0.0 }).abs() < 1e-13);
            }
        }
        let det = 4.0 * (3.0 * 2.0 - 0.04) - 1.0 * (2.0 - 0.1) + 0.5 * (0.2 - 1.5);
        assert!((t.ln_det() - f64::ln(det)).abs() < 1e-13);
        let mut packed = [0.0; 6];
        t.pack(&mut packed);
        assert_eq!(Tri::<3>::unpack(&packed), t);
        assert!(t.lambda_max_bound() >= 4.0);
    }

    #[test]
    fn rejects_indefinite_and_nan() {
        assert!(Tri::<2>::new(&[[1.0, 2.0], [2.0, 1.0]]).is_none());
        assert!(Tri::<2>::new(&[[f64::NAN, 0.0], [0.0, 1.0]]).is_none());
    }
}
