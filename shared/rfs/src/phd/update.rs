//! GM-PHD measurement update (paper eqs. rfs2 and funcf; Vo & Ma 2006, Prop. 3).
//!
//! Per predicted component, once per scan: predicted measurement `H m`, innovation covariance
//! `S = H P H^T + R` and its Cholesky factor, `ln det S`, gain `K = P H^T S^-1` (by Cholesky solves) and
//! the posterior covariance (Joseph form, shared by every measurement). Then for each (measurement,
//! component) pair inside the gate, the log of `p_D w q(z)`; per measurement a log-sum-exp against
//! `ln kappa` normalises them. Missed-detection terms `(1 - p_D) w` come first in the output.
//!
//! Cost: the measurements are bucketed once in a uniform grid over their first two coordinates (about
//! two per cell); each component visits only the cells that meet a box containing its gate ellipsoid
//! (`|nu_k| <= sqrt(g S_kk)` is necessary for `nu^T S^-1 nu <= g`), so the work is
//! `O(J + M + pairs in the boxes)` at any number of targets, never more than `J M`. The box test is
//! the one the earlier sweep over measurements sorted by their first coordinate applied, so the pairs
//! (and the result) are the same bit for bit.
#![allow(clippy::needless_range_loop)]

use super::cells::{self, Cells};
use super::params::PhdParams;
use crate::error::{Result, RfsError};
use crate::gaussian::LN_2PI;
use crate::linalg::fixed::{
    Mat, backward_t, cholesky, forward, inv_diagonal, ln_det, load, mahalanobis2, mat_vec, mul,
    mul_bt, store, symmetrise, vload,
};
use crate::linalg::row_major as to_row_major;
use crate::linalg::with_dim;
use crate::mixture::Mixture;

/// Reusable buffers of the update (no allocation once warm).
#[derive(Debug, Clone, Default)]
pub struct UpdateWorkspace {
    zflat: Vec<f64>,
    cells: Cells,
    zsorted: Vec<f64>,
    zorig: Vec<u32>,
    zp: Vec<f64>,
    gain: Vec<f64>,
    pcov: Vec<f64>,
    pairs: Vec<Pair>,
    sorted_pairs: Vec<Pair>,
    starts: Vec<u32>,
    /// Test only: every measurement is a candidate (the grid is bypassed).
    exhaustive: bool,
}

impl UpdateWorkspace {
    /// A workspace whose searches visit every measurement instead of the grid's cells around each
    /// query: the straightforward search the tests compare the grid with (same results, bit for bit).
    #[cfg(any(test, feature = "testing"))]
    #[doc(hidden)]
    pub fn exhaustive() -> Self {
        Self {
            exhaustive: true,
            ..Self::default()
        }
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct Pair {
    comp: u32,
    meas: u32,
    ln: f64,
}

/// What one update did.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct UpdateStats {
    /// (measurement, component) pairs inside the box pre-filter (Mahalanobis distances computed).
    pub candidates: usize,
    /// Pairs inside the gate (likelihoods computed).
    pub pairs: usize,
    /// Components written to the output.
    pub components: usize,
}

/// Checks that every measurement has dimension `nz` and finite values, naming its index otherwise.
pub fn check_scan<Z: AsRef<[f64]>>(scan: &[Z], nz: usize) -> Result<()> {
    for (i, z) in scan.iter().enumerate() {
        let z = z.as_ref();
        if z.len() != nz {
            return Err(RfsError::dimension(format!("measurement {i}"), nz, z.len()));
        }
        if z.iter().any(|v| !v.is_finite()) {
            return Err(RfsError::NotFinite {
                what: format!("measurement {i}"),
            });
        }
    }
    if scan.len() > u32::MAX as usize {
        return Err(RfsError::Capacity {
            what: "measurements per scan".into(),
            got: scan.len(),
            capacity: u32::MAX as usize,
        });
    }
    Ok(())
}

/// The updated intensity of `predicted` given the measurements `scan`, into `out` (cleared first).
///
/// Output components with weight below `min_weight` are not written (pass the pruning threshold `T`
/// to fuse pruning into the update, or 0 for the full `J (1 + M)` textbook mixture minus the gated
/// and cut-off pairs). Output order: missed-detection terms in component order, then per measurement
/// (in scan order) its detection terms in component order.
pub fn update<Z: AsRef<[f64]>>(
    params: &PhdParams,
    predicted: &Mixture,
    scan: &[Z],
    min_weight: f64,
    out: &mut Mixture,
    ws: &mut UpdateWorkspace,
) -> Result<UpdateStats> {
    if out.dim() != params.nx() {
        *out = Mixture::new(params.nx())?;
    }
    out.clear();
    let mut stats = gate(params, predicted, scan, ws)?;
    let zflat = std::mem::take(&mut ws.zflat);
    let nx = params.nx();
    let r = with_dim!(
        (nx, params.nz()),
        [
            (1, 1), (2, 1), (2, 2), (3, 1), (3, 2), (3, 3), (4, 1), (4, 2),
            (4, 3), (5, 1), (5, 2), (5, 3), (6, 1), (6, 2), (6, 3),
        ],
        Err(RfsError::invalid(
            "H (measurement matrix)",
            "unsupported dimensions"
        )),
        (NX, NZ) => {
            normalise_fixed::<NX, NZ>(params, predicted, &zflat, min_weight, out, ws);
            Ok(())
        }
    );
    ws.zflat = zflat;
    r?;
    stats.components = out.len();
    Ok(stats)
}

/// The first half of the update, for filters that normalise the likelihoods their own way (the
/// labeled multi-Bernoulli filter): per component of `predicted` the predicted measurement, gain and
/// posterior covariance, and every (measurement, component) pair inside the gate with the log of
/// `p_D w q(z)`, grouped by measurement (read them with [`UpdateWorkspace::pairs_of`]).
#[doc(hidden)] // not API: public for the unit tests
pub fn gate<Z: AsRef<[f64]>>(
    params: &PhdParams,
    predicted: &Mixture,
    scan: &[Z],
    ws: &mut UpdateWorkspace,
) -> Result<UpdateStats> {
    let (nx, nz) = (params.nx(), params.nz());
    if predicted.dim() != nx {
        return Err(RfsError::dimension(
            "predicted mixture",
            nx,
            predicted.dim(),
        ));
    }
    if predicted.len() > u32::MAX as usize {
        return Err(RfsError::Capacity {
            what: "predicted components".into(),
            got: predicted.len(),
            capacity: u32::MAX as usize,
        });
    }
    check_scan(scan, nz)?;
    let mut zflat = std::mem::take(&mut ws.zflat);
    zflat.clear();
    for z in scan {
        zflat.extend_from_slice(z.as_ref());
    }
    // Every (nx, nz) with 1 <= nz <= min(nx, 3).
    let r = with_dim!(
        (nx, nz),
        [
            (1, 1), (2, 1), (2, 2), (3, 1), (3, 2), (3, 3), (4, 1), (4, 2),
            (4, 3), (5, 1), (5, 2), (5, 3), (6, 1), (6, 2), (6, 3),
        ],
        Err(RfsError::invalid(
            "H (measurement matrix)",
            "unsupported dimensions"
        )),
        (NX, NZ) => gate_fixed::<NX, NZ>(params, predicted, &zflat, ws)
    );
    ws.zflat = zflat;
    r
}

fn gate_fixed<const NX: usize, const NZ: usize>(
    params: &PhdParams,
    predicted: &Mixture,
    zflat: &[f64],
    ws: &mut UpdateWorkspace,
) -> Result<UpdateStats> {
    let h: Mat<NZ, NX> = load(&to_row_major(&params.h()));
    let r: Mat<NZ, NZ> = load(&to_row_major(&params.sensor.noise));
    let (nj, nm) = (predicted.len(), zflat.len() / NZ);
    let p_d = params.sensor.p_detect;
    let mut stats = UpdateStats::default();

    // Measurements in a grid over their first two coordinates (about two per cell), stored in
    // cell order.
    let coord = |i: usize, a: usize| if a < NZ { zflat[i * NZ + a] } else { 0.0 };
    let (mut zlo, mut zhi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for i in 0..nm {
        for a in 0..2 {
            zlo[a] = zlo[a].min(coord(i, a));
            zhi[a] = zhi[a].max(coord(i, a));
        }
    }
    let cell = if NZ == 1 {
        (zhi[0] - zlo[0]) * 2.0 / nm as f64
    } else {
        ((zhi[0] - zlo[0]) * (zhi[1] - zlo[1]) * 2.0 / nm as f64).sqrt()
    };
    ws.cells
        .build(nm, |i| coord(i, 0), |i| coord(i, 1), cell, cell);
    ws.zorig.clear();
    ws.zorig.extend_from_slice(ws.cells.items());
    ws.zsorted.clear();
    for &i in &ws.zorig {
        ws.zsorted
            .extend_from_slice(&zflat[i as usize * NZ..(i as usize + 1) * NZ]);
    }

    ws.zp.resize(nj * NZ, 0.0);
    ws.gain.resize(nj * NX * NZ, 0.0);
    ws.pcov.resize(nj * NX * NX, 0.0);
    ws.pairs.clear();

    let ln_pd = p_d.ln();
    let kappa = params.kappa();
    let ln_cut = if params.likelihood_cutoff > 0.0 && kappa > 0.0 {
        (params.likelihood_cutoff * kappa).ln()
    } else {
        f64::NEG_INFINITY
    };
    let user_gate = params.gate.unwrap_or(f64::INFINITY);

    for c in 0..nj {
        let w = predicted.weight(c);
        let m: [f64; NX] = vload(predicted.mean(c));
        let p: Mat<NX, NX> = load(predicted.cov(c));
        let zp = mat_vec(&h, &m);
        let hp: Mat<NZ, NX> = mul(&h, &p);
        let mut s: Mat<NZ, NZ> = mul_bt(&hp, &h);
        for a in 0..NZ {
            for b in 0..NZ {
                s[a][b] += r[a][b];
            }
        }
        symmetrise(&mut s);
        let l = cholesky(&s).ok_or_else(|| RfsError::NotSpd {
            what: format!("innovation covariance of predicted component {c}"),
        })?;
        let inv = inv_diagonal(&l);
        // K = P H^T S^-1, so row i of K is S^-1 times column i of H P.
        let mut k: Mat<NX, NZ> = [[0.0; NZ]; NX];
        for i in 0..NX {
            let mut col = [0.0; NZ];
            for a in 0..NZ {
                col[a] = hp[a][i];
            }
            k[i] = backward_t(&l, &inv, &forward(&l, &inv, &col));
        }
        // Joseph form (I - K H) P (I - K H)^T + K R K^T: symmetric positive definite by construction.
        let mut ikh: Mat<NX, NX> = mul(&k, &h);
        for a in 0..NX {
            for b in 0..NX {
                ikh[a][b] = if a == b { 1.0 } else { 0.0 } - ikh[a][b];
            }
        }
        let mut pc = mul_bt(&mul(&ikh, &p), &ikh);
        let krk = mul_bt(&mul(&k, &r), &k);
        for a in 0..NX {
            for b in 0..NX {
                pc[a][b] += krk[a][b];
            }
        }
        symmetrise(&mut pc);
        ws.zp[c * NZ..(c + 1) * NZ].copy_from_slice(&zp);
        store(&k, &mut ws.gain[c * NX * NZ..(c + 1) * NX * NZ]);
        store(&pc, &mut ws.pcov[c * NX * NX..(c + 1) * NX * NX]);

        if !(w > 0.0 && p_d > 0.0) || nm == 0 {
            continue;
        }
        let coef = ln_pd + w.ln() - 0.5 * (NZ as f64 * LN_2PI + ln_det(&l));
        // Beyond d^2 = 2 (coef - ln(cutoff kappa)) the term p_D w q(z) is below cutoff * kappa.
        let g = user_gate.min(2.0 * (coef - ln_cut));
        if g.is_nan() || g < 0.0 {
            continue;
        }
        let mut rad = [0.0; NZ];
        for a in 0..NZ {
            rad[a] = (g * s[a][a]).sqrt();
        }
        // The box `|nu_a| <= rad_a` (and, on the first coordinate, `lo <= z_0 <= hi` as the
        // sorted sweep bounded it).
        let lo = zp[0] - rad[0];
        let hi = zp[0] + rad[0];
        let (xlo, xhi) = cells::padded(zp[0], rad[0]);
        let (ylo, yhi) = if NZ >= 2 {
            cells::padded(zp[1], rad[1])
        } else {
            (0.0, 0.0)
        };
        for range in ws.cells.query(xlo, xhi, ylo, yhi, ws.exhaustive) {
            for sidx in range {
                let z = &ws.zsorted[sidx * NZ..(sidx + 1) * NZ];
                if z[0] < lo || z[0] > hi {
                    continue;
                }
                let mut nu = [0.0; NZ];
                let mut inside = true;
                for a in 0..NZ {
                    nu[a] = z[a] - zp[a];
                    inside &= nu[a].abs() <= rad[a];
                }
                if !inside {
                    continue;
                }
                stats.candidates += 1;
                let d2 = mahalanobis2(&l, &inv, &nu);
                if d2 <= g {
                    ws.pairs.push(Pair {
                        comp: c as u32,
                        meas: ws.zorig[sidx],
                        ln: coef - 0.5 * d2,
                    });
                }
            }
        }
    }
    stats.pairs = ws.pairs.len();

    // Counting sort of the pairs by measurement (stable: components stay in ascending order).
    ws.starts.clear();
    ws.starts.resize(nm + 1, 0);
    for pr in &ws.pairs {
        ws.starts[pr.meas as usize + 1] += 1;
    }
    for i in 0..nm {
        ws.starts[i + 1] += ws.starts[i];
    }
    ws.sorted_pairs.clear();
    ws.sorted_pairs.resize(ws.pairs.len(), Pair::default());
    {
        // `starts[i]` doubles as the insertion cursor of measurement i, then is restored.
        for pr in &ws.pairs {
            let slot = &mut ws.starts[pr.meas as usize];
            ws.sorted_pairs[*slot as usize] = *pr;
            *slot += 1;
        }
        for i in (1..=nm).rev() {
            ws.starts[i] = ws.starts[i - 1];
        }
        if nm > 0 {
            ws.starts[0] = 0;
        }
    }

    Ok(stats)
}

impl UpdateWorkspace {
    /// The gated pairs of measurement `q` after [`gate`]: (component, `ln(p_D w q(z))`), components
    /// ascending.
    pub(crate) fn pairs_of(&self, q: usize) -> impl Iterator<Item = (usize, f64)> + Clone + '_ {
        let (a, b) = (self.starts[q] as usize, self.starts[q + 1] as usize);
        self.sorted_pairs[a..b]
            .iter()
            .map(|p| (p.comp as usize, p.ln))
    }

    /// The posterior mean of component `c` (mean `m`) updated with measurement `z`, into `out`.
    pub(crate) fn updated_mean(&self, c: usize, m: &[f64], z: &[f64], out: &mut [f64]) {
        let (nx, nz) = (m.len(), z.len());
        let zp = &self.zp[c * nz..(c + 1) * nz];
        let k = &self.gain[c * nx * nz..(c + 1) * nx * nz];
        for i in 0..nx {
            let mut s = m[i];
            for a in 0..nz {
                s += k[i * nz + a] * (z[a] - zp[a]);
            }
            out[i] = s;
        }
    }

    /// The posterior covariance of component `c` (row-major, `nx x nx`), the same for every
    /// measurement.
    pub(crate) fn updated_cov(&self, c: usize, nx: usize) -> &[f64] {
        &self.pcov[c * nx * nx..(c + 1) * nx * nx]
    }
}

/// The PHD's half of the update: missed detections, then the detections normalised per
/// measurement against `kappa`.
fn normalise_fixed<const NX: usize, const NZ: usize>(
    params: &PhdParams,
    predicted: &Mixture,
    zflat: &[f64],
    min_weight: f64,
    out: &mut Mixture,
    ws: &UpdateWorkspace,
) {
    let (nj, nm) = (predicted.len(), zflat.len() / NZ);
    let p_d = params.sensor.p_detect;
    let ln_kappa = params.kappa().ln();
    // Missed detections.
    let q_miss = 1.0 - p_d;
    for c in 0..nj {
        let w = q_miss * predicted.weight(c);
        if w > 0.0 && w >= min_weight {
            out.push_unchecked(w, predicted.mean(c), predicted.cov(c));
        }
    }
    // Detections, normalised per measurement in log space.
    let mut mean = [0.0; NX];
    for q in 0..nm {
        let prs = &ws.sorted_pairs[ws.starts[q] as usize..ws.starts[q + 1] as usize];
        if prs.is_empty() {
            continue;
        }
        let mut max = ln_kappa;
        for pr in prs {
            max = max.max(pr.ln);
        }
        if max == f64::NEG_INFINITY {
            continue;
        }
        let mut sum = (ln_kappa - max).exp();
        for pr in prs {
            sum += (pr.ln - max).exp();
        }
        let lse = max + sum.ln();
        let z = &zflat[q * NZ..(q + 1) * NZ];
        for pr in prs {
            let w = (pr.ln - lse).exp();
            if !(w > 0.0 && w >= min_weight) {
                continue;
            }
            let c = pr.comp as usize;
            let zp = &ws.zp[c * NZ..(c + 1) * NZ];
            let k = &ws.gain[c * NX * NZ..(c + 1) * NX * NZ];
            let m = predicted.mean(c);
            let mut nu = [0.0; NZ];
            for a in 0..NZ {
                nu[a] = z[a] - zp[a];
            }
            for i in 0..NX {
                let mut s = m[i];
                for a in 0..NZ {
                    s += k[i * NZ + a] * nu[a];
                }
                mean[i] = s;
            }
            out.push_unchecked(w, &mean, &ws.pcov[c * NX * NX..(c + 1) * NX * NX]);
        }
    }
}
