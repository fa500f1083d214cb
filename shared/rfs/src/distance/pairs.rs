//! Pair covariances `S = P_a^i + P_b^j` of the Gaussian pair terms, in the forms the evaluator exploits:
//! isotropic (`S = s I` for every pair), shared (one `S` for every pair) and general (per pair, per
//! component or computed on the fly).
//!
//! [`PairModel`] is the owned, dimension-erased form built once; [`PairSrc`] the typed view the
//! const-generic kernels use.

use crate::linalg::fixed::{Mat, Tri, load, norm2, packed_len};
use crate::linalg::slice::gershgorin_bound;

/// How the factor of a general pair covariance is found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Index {
    /// Precomputed per ordered pair (`i * n_b + j`).
    Pair { n_b: usize },
    /// Precomputed per unordered pair `i < j` of one mixture with itself (`n` components).
    SymPair { n: usize },
    /// `S` depends on `i` only (the second mixture has one shared covariance).
    ByA,
    /// `S` depends on `j` only (the first mixture has one shared covariance).
    ByB,
    /// Factored on demand from the two covariances (tables over budget).
    OnTheFly,
}

/// Owned pair-covariance model of one term (ff, fg or gg).
#[derive(Debug, Clone)]
pub(crate) enum PairModel {
    /// `S = s I` for every pair.
    Iso { inv_s: f64, ln_norm: f64, s: f64 },
    /// One `S` for every pair: its factor (row-major `d x d`), precision, constant and eigenvalue bound.
    Shared {
        l: Vec<f64>,
        prec: Vec<f64>,
        ln_norm: f64,
        lam: f64,
    },
    /// Per pair. `table` holds, per entry, the packed factor and then ln of the normalising constant.
    General {
        index: Index,
        table: Vec<f64>,
        lam_a: Vec<f64>,
        lam_b: Vec<f64>,
    },
}

/// Relative tolerance under which covariances are treated as equal (fast paths) or isotropic.
pub const SHARED_COV_RTOL: f64 = 1e-12;

/// True when every `d x d` block of `covs` equals the first within [`SHARED_COV_RTOL`].
pub(crate) fn all_equal(covs: &[f64], d: usize) -> bool {
    let dd = d * d;
    if covs.len() <= dd {
        return true;
    }
    let first = &covs[..dd];
    let scale = first.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
    covs.chunks_exact(dd).all(|c| {
        c.iter()
            .zip(first)
            .all(|(a, b)| (a - b).abs() <= SHARED_COV_RTOL * scale)
    })
}

/// `Some(s)` when the row-major `d x d` matrix is `s I` within [`SHARED_COV_RTOL`].
pub(crate) fn isotropic(m: &[f64], d: usize) -> Option<f64> {
    let s = m[0];
    let tol = SHARED_COV_RTOL * s.abs();
    for r in 0..d {
        for c in 0..d {
            let want = if r == c { s } else { 0.0 };
            if (m[r * d + c] - want).abs() > tol {
                return None;
            }
        }
    }
    Some(s)
}

impl PairModel {
    /// The model for one fixed pair covariance `S` (row-major `D x D`), isotropic when possible.
    pub fn shared<const D: usize>(s: &[f64]) -> Option<Self> {
        let t = Tri::<D>::new(&load(s))?;
        if let Some(v) = isotropic(s, D) {
            return Some(PairModel::Iso {
                inv_s: 1.0 / v,
                ln_norm: t.ln_norm(),
                s: v,
            });
        }
        let mut l = vec![0.0; D * D];
        let mut prec = vec![0.0; D * D];
        let p = t.precision();
        for r in 0..D {
            for c in 0..D {
                l[r * D + c] = t.l[r][c];
                prec[r * D + c] = p[r][c];
            }
        }
        Some(PairModel::Shared {
            l,
            prec,
            ln_norm: t.ln_norm(),
            lam: t.lambda_max_bound(),
        })
    }

    /// A general model for the pairs of mixtures with covariances `a` (`n_a` blocks) and `b`.
    /// `sym` marks a mixture paired with itself (only `i < j` is ever asked for). Tables are built when
    /// they fit in `budget` doubles; with `by_component`, a mixture with one shared covariance gets a
    /// factor per component of the other. Returns `None` if some pair covariance is not SPD.
    pub fn general<const D: usize>(
        a: &[f64],
        b: &[f64],
        sym: bool,
        budget: usize,
        by_component: bool,
    ) -> Option<Self> {
        let dd = D * D;
        let (na, nb) = (a.len() / dd, b.len() / dd);
        let lam_a: Vec<f64> = a.chunks_exact(dd).map(|c| gershgorin_bound(c, D)).collect();
        let lam_b: Vec<f64> = b.chunks_exact(dd).map(|c| gershgorin_bound(c, D)).collect();
        let stride = packed_len(D) + 1;
        let (index, entries) = if by_component && !sym && all_equal(b, D) && nb > 0 {
            (Index::ByA, na)
        } else if by_component && !sym && all_equal(a, D) && na > 0 {
            (Index::ByB, nb)
        } else if sym {
            (Index::SymPair { n: na }, na * na.saturating_sub(1) / 2)
        } else {
            (Index::Pair { n_b: nb }, na * nb)
        };
        let index = if entries.saturating_mul(stride) > budget {
            Index::OnTheFly
        } else {
            index
        };
        let mut table = Vec::new();
        let mut push = |t: Tri<D>| {
            let k = table.len();
            table.resize(k + stride, 0.0);
            t.pack(&mut table[k..k + packed_len(D)]);
            table[k + stride - 1] = t.ln_norm();
        };
        match index {
            Index::ByA => {
                for i in 0..na {
                    push(Tri::<D>::of_sum(&a[i * dd..(i + 1) * dd], &b[..dd])?);
                }
            }
            Index::ByB => {
                for j in 0..nb {
                    push(Tri::<D>::of_sum(&a[..dd], &b[j * dd..(j + 1) * dd])?);
                }
            }
            Index::SymPair { n } => {
                for i in 0..n {
                    for j in i + 1..n {
                        push(Tri::<D>::of_sum(
                            &a[i * dd..(i + 1) * dd],
                            &a[j * dd..(j + 1) * dd],
                        )?);
                    }
                }
            }
            Index::Pair { .. } => {
                for i in 0..na {
                    for j in 0..nb {
                        push(Tri::<D>::of_sum(
                            &a[i * dd..(i + 1) * dd],
                            &b[j * dd..(j + 1) * dd],
                        )?);
                    }
                }
            }
            Index::OnTheFly => {
                // Sums of SPD matrices are SPD; the factors are formed when needed.
            }
        }
        Some(PairModel::General {
            index,
            table,
            lam_a,
            lam_b,
        })
    }

    /// Short description for [`super::Strategy`].
    pub fn describe(&self) -> super::PairPath {
        match self {
            PairModel::Iso { .. } => super::PairPath::Isotropic,
            PairModel::Shared { .. } => super::PairPath::Shared,
            PairModel::General { index, .. } => match index {
                Index::ByA | Index::ByB => super::PairPath::PerComponent,
                Index::Pair { .. } | Index::SymPair { .. } => super::PairPath::PerPairTable,
                Index::OnTheFly => super::PairPath::OnTheFly,
            },
        }
    }
}

/// The pair-covariance interface of the kernels. `i` indexes the first mixture, `j` the second.
pub(crate) trait PairSrc<const D: usize> {
    /// Whitening state of one pair, enough to form `S^-1 delta`.
    type W: Copy;
    /// True when the squared Mahalanobis distance of the pair certainly exceeds `q_cut`, judged from
    /// the squared Euclidean distance `d2` alone.
    fn beyond(&self, i: usize, j: usize, d2: f64, q_cut: f64) -> bool;
    /// `(q, ln c, w)`: squared Mahalanobis distance of `delta`, ln of the normalising constant of `S`
    /// and the whitening state.
    fn whiten(&self, i: usize, j: usize, delta: &[f64; D], d2: f64) -> (f64, f64, Self::W);
    /// `S^-1 delta` from the whitening state.
    fn u(&self, w: &Self::W) -> [f64; D];
    /// The precision `S^-1` of pair `(i, j)`.
    fn prec(&self, i: usize, j: usize) -> Mat<D>;
    /// Squared Euclidean radius beyond which every pair's Mahalanobis distance exceeds `q_cut`.
    fn radius2(&self, q_cut: f64) -> f64;
}

/// `S = s I`.
pub(crate) struct IsoSrc {
    pub inv_s: f64,
    pub ln_norm: f64,
    pub s: f64,
}

impl<const D: usize> PairSrc<D> for IsoSrc {
    type W = [f64; D];
    #[inline(always)]
    fn beyond(&self, _: usize, _: usize, d2: f64, q_cut: f64) -> bool {
        d2 * self.inv_s > q_cut
    }
    #[inline(always)]
    fn whiten(&self, _: usize, _: usize, delta: &[f64; D], d2: f64) -> (f64, f64, [f64; D]) {
        (d2 * self.inv_s, self.ln_norm, *delta)
    }
    #[inline(always)]
    fn u(&self, w: &[f64; D]) -> [f64; D] {
        w.map(|v| v * self.inv_s)
    }
    fn prec(&self, _: usize, _: usize) -> Mat<D> {
        let mut p = [[0.0; D]; D];
        for (r, row) in p.iter_mut().enumerate() {
            row[r] = self.inv_s;
        }
        p
    }
    fn radius2(&self, q_cut: f64) -> f64 {
        q_cut * self.s
    }
}

/// One shared `S` given by its factor.
pub(crate) struct SharedSrc<const D: usize> {
    pub t: Tri<D>,
    pub prec: Mat<D>,
    pub ln_norm: f64,
    pub lam: f64,
}

impl<const D: usize> PairSrc<D> for SharedSrc<D> {
    type W = [f64; D];
    #[inline(always)]
    fn beyond(&self, _: usize, _: usize, d2: f64, q_cut: f64) -> bool {
        d2 > q_cut * self.lam
    }
    #[inline(always)]
    fn whiten(&self, _: usize, _: usize, delta: &[f64; D], _: f64) -> (f64, f64, [f64; D]) {
        let y = self.t.solve_l(delta);
        (norm2(&y), self.ln_norm, y)
    }
    #[inline(always)]
    fn u(&self, w: &[f64; D]) -> [f64; D] {
        self.t.solve_lt(w)
    }
    fn prec(&self, _: usize, _: usize) -> Mat<D> {
        self.prec
    }
    fn radius2(&self, q_cut: f64) -> f64 {
        q_cut * self.lam
    }
}

/// Per-pair covariances.
pub(crate) struct GeneralSrc<'a, const D: usize> {
    pub index: Index,
    pub table: &'a [f64],
    pub lam_a: &'a [f64],
    pub lam_b: &'a [f64],
    /// Covariances of the two mixtures (for [`Index::OnTheFly`]).
    pub cov_a: &'a [f64],
    pub cov_b: &'a [f64],
}

impl<const D: usize> GeneralSrc<'_, D> {
    const STRIDE: usize = packed_len(D) + 1;

    #[inline(always)]
    fn factor(&self, i: usize, j: usize) -> (Tri<D>, f64) {
        let e = match self.index {
            Index::Pair { n_b } => i * n_b + j,
            Index::SymPair { n } => {
                let (a, b) = if i < j { (i, j) } else { (j, i) };
                a * n - a * (a + 1) / 2 + (b - a - 1)
            }
            Index::ByA => i,
            Index::ByB => j,
            Index::OnTheFly => {
                let dd = D * D;
                let t = Tri::<D>::of_sum(
                    &self.cov_a[i * dd..(i + 1) * dd],
                    &self.cov_b[j * dd..(j + 1) * dd],
                );
                // A sum of validated SPD matrices factors; if rounding defeats that, NaN propagates.
                return match t {
                    Some(t) => {
                        let c = t.ln_norm();
                        (t, c)
                    }
                    None => (
                        Tri {
                            l: [[f64::NAN; D]; D],
                        },
                        f64::NAN,
                    ),
                };
            }
        };
        let s = &self.table[e * Self::STRIDE..(e + 1) * Self::STRIDE];
        (Tri::unpack(s), s[Self::STRIDE - 1])
    }
}

impl<const D: usize> PairSrc<D> for GeneralSrc<'_, D> {
    type W = (Tri<D>, [f64; D]);
    #[inline(always)]
    fn beyond(&self, i: usize, j: usize, d2: f64, q_cut: f64) -> bool {
        d2 > q_cut * (self.lam_a[i] + self.lam_b[j])
    }
    #[inline(always)]
    fn whiten(&self, i: usize, j: usize, delta: &[f64; D], _: f64) -> (f64, f64, Self::W) {
        let (t, c) = self.factor(i, j);
        let y = t.solve_l(delta);
        (norm2(&y), c, (t, y))
    }
    #[inline(always)]
    fn u(&self, w: &Self::W) -> [f64; D] {
        w.0.solve_lt(&w.1)
    }
    fn prec(&self, i: usize, j: usize) -> Mat<D> {
        self.factor(i, j).0.precision()
    }
    fn radius2(&self, q_cut: f64) -> f64 {
        let a = self.lam_a.iter().copied().fold(0.0, f64::max);
        let b = self.lam_b.iter().copied().fold(0.0, f64::max);
        q_cut * (a + b)
    }
}
