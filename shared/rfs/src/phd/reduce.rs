//! Mixture reduction (Vo & Ma 2006, Table II): prune below `T`, merge within `U`, cap at `J_max`.
//!
//! Merging follows Vo & Ma exactly: repeatedly take the heaviest remaining component `j` (ties: lowest
//! index) and merge every remaining `i` with `(m_i - m_j)^T P_i^-1 (m_i - m_j) <= U` into
//! `w = sum w_i`, `m = sum w_i m_i / w`, `P = sum w_i (P_i + (m - m_i)(m - m_i)^T) / w` (the
//! spread-of-means term included). The neighbour search is not a scan over all pairs: a candidate must
//! satisfy `|m_i,k - m_j,k| <= sqrt(U P_i,kk)` on every coordinate `k`, so the components are bucketed
//! in a uniform grid over the two most discriminating coordinates (cells as wide as the widest such
//! half-width) and each seed visits only the 3 x 3 cells around itself: `O(J)` work at constant
//! density, where a strip sorted along one coordinate grows as `J sqrt J`. Components with an unusually
//! wide box (`> 4x` the median, typically fresh births) are checked separately. Clusters are summed in
//! index order, so the result is bit-identical to the brute-force `O(J^2)` loop and reproducible.
#![allow(clippy::needless_range_loop)]

use super::cells::{Cells, padded};
use super::params::{ComponentCap, PhdParams};
use crate::error::{Result, RfsError};
use crate::linalg::fixed::{
    Mat, cholesky, inv_diagonal, load, mahalanobis2, store, symmetrise, vload,
};
use crate::linalg::with_dim;
use crate::mixture::Mixture;

/// Reusable buffers of the reduction.
#[derive(Debug, Clone, Default)]
pub struct ReduceWorkspace {
    keep: Vec<u32>,
    chol: Vec<f64>,
    inv: Vec<f64>,
    sd: Vec<f64>,
    taken: Vec<bool>,
    strip: Vec<StripEntry>,
    sorted_strip: Vec<StripEntry>,
    cells: Cells,
    seeds: Vec<(f64, u32)>,
    wide: Vec<u32>,
    cluster: Vec<u32>,
    scratch: Vec<f64>,
    merged: Option<Mixture>,
    cap_order: Vec<(f64, u32)>,
    /// Test only: every component is a candidate (the grid is bypassed).
    exhaustive: bool,
}

impl ReduceWorkspace {
    /// A workspace whose searches visit every component instead of the grid's cells around each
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

/// A narrow component as the neighbour search reads it (its two grid coordinates and box half-widths).
#[derive(Debug, Clone, Copy)]
struct StripEntry {
    x: f64,
    y: f64,
    rx: f64,
    ry: f64,
    t: u32,
}

/// What one reduction did.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ReduceStats {
    /// Components removed by pruning.
    pub pruned: usize,
    /// Components after merging.
    pub merged: usize,
    /// Components dropped by the cap.
    pub capped: usize,
}

/// Prune, merge and cap `input` into `out` (cleared first) with the thresholds of `params`.
///
/// Output order: merge order (clusters by decreasing weight of their heaviest member, ties by index);
/// when the cap bites, by decreasing merged weight (ties: merge order). Either way a deterministic
/// function of the input.
pub fn reduce(
    params: &PhdParams,
    input: &Mixture,
    out: &mut Mixture,
    ws: &mut ReduceWorkspace,
) -> Result<ReduceStats> {
    reduce_with(
        input,
        params.prune_threshold,
        params.merge_threshold,
        params.cap,
        out,
        ws,
    )
}

/// [`reduce`] with explicit thresholds.
pub fn reduce_with(
    input: &Mixture,
    prune_threshold: f64,
    merge_threshold: f64,
    cap: ComponentCap,
    out: &mut Mixture,
    ws: &mut ReduceWorkspace,
) -> Result<ReduceStats> {
    if !(prune_threshold >= 0.0 && merge_threshold >= 0.0) {
        return Err(RfsError::invalid(
            "reduction thresholds",
            "T and U must be non-negative",
        ));
    }
    let dim = input.dim();
    let mut stats = ReduceStats::default();
    prune_indices(input, prune_threshold, &mut ws.keep);
    stats.pruned = input.len() - ws.keep.len();
    let mut merged = match ws.merged.take() {
        Some(m) if m.dim() == dim => m,
        _ => Mixture::new(dim)?,
    };
    merged.clear();
    let r = with_dim!(
        dim,
        Err(RfsError::invalid("mixture dimension", "outside 1..=6")),
        N => merge_fixed::<N>(input, merge_threshold, ws, &mut merged)
    );
    if let Err(e) = r {
        ws.merged = Some(merged);
        return Err(e);
    }
    stats.merged = merged.len();
    let n = cap.cap(merged.total_weight()).max(1);
    if merged.len() <= n {
        // Nothing to cap: keep the merge order (no sort), hand the buffer over.
        std::mem::swap(out, &mut merged);
        ws.merged = Some(merged);
        return Ok(stats);
    }
    cap_into(&merged, n, out, &mut ws.cap_order)?;
    stats.capped = merged.len() - out.len();
    ws.merged = Some(merged);
    Ok(stats)
}

fn prune_indices(input: &Mixture, t: f64, keep: &mut Vec<u32>) {
    keep.clear();
    for (i, &w) in input.weights().iter().enumerate() {
        if w >= t && w > 0.0 {
            keep.push(i as u32);
        }
    }
}

/// The components with weight at least `t` (zero weights are removed too), in their order.
pub fn prune(input: &Mixture, t: f64) -> Mixture {
    let mut out = input.clone();
    out.clear();
    for (i, &w) in input.weights().iter().enumerate() {
        if w >= t && w > 0.0 {
            out.push_unchecked(w, input.mean(i), input.cov(i));
        }
    }
    out
}

/// Vo & Ma's merge of all of `input` with threshold `u` (no pruning, no cap), in seed order.
pub fn merge(input: &Mixture, u: f64) -> Result<Mixture> {
    let mut ws = ReduceWorkspace::default();
    ws.keep.clear();
    ws.keep.extend(0..input.len() as u32);
    let mut out = Mixture::new(input.dim())?;
    with_dim!(
        input.dim(),
        Err(RfsError::invalid("mixture dimension", "outside 1..=6")),
        N => merge_fixed::<N>(input, u, &mut ws, &mut out)
    )?;
    Ok(out)
}

/// The `j_max` heaviest components of `input`, heaviest first (ties: lower index first).
pub fn cap(input: &Mixture, j_max: usize) -> Result<Mixture> {
    let mut out = Mixture::new(input.dim())?;
    cap_into(input, j_max, &mut out, &mut Vec::new())?;
    Ok(out)
}

fn cap_into(
    input: &Mixture,
    n: usize,
    out: &mut Mixture,
    order: &mut Vec<(f64, u32)>,
) -> Result<()> {
    if out.dim() != input.dim() {
        *out = Mixture::new(input.dim())?;
    }
    out.clear();
    order.clear();
    order.extend(
        input
            .weights()
            .iter()
            .enumerate()
            .map(|(i, &w)| (w, i as u32)),
    );
    order.sort_unstable_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    for &(w, i) in order.iter().take(n) {
        let i = i as usize;
        out.push_unchecked(w, input.mean(i), input.cov(i));
    }
    Ok(())
}

fn merge_fixed<const N: usize>(
    input: &Mixture,
    u: f64,
    ws: &mut ReduceWorkspace,
    out: &mut Mixture,
) -> Result<()> {
    let n = ws.keep.len();
    if n == 0 {
        return Ok(());
    }
    let sqrt_u = u.sqrt();
    // Per kept component: Cholesky factor of P_i, reciprocal diagonal, sqrt of the diagonal of P_i.
    ws.chol.resize(n * N * N, 0.0);
    ws.inv.resize(n * N, 0.0);
    ws.sd.resize(n * N, 0.0);
    for t in 0..n {
        let i = ws.keep[t] as usize;
        let p: Mat<N, N> = load(input.cov(i));
        let l = cholesky(&p).ok_or_else(|| RfsError::NotSpd {
            what: format!("covariance of component {i} (merging)"),
        })?;
        let inv = inv_diagonal(&l);
        for a in 0..N {
            ws.chol[(t * N + a) * N..(t * N + a + 1) * N].copy_from_slice(&l[a]);
            ws.inv[t * N + a] = inv[a];
            ws.sd[t * N + a] = p[a][a].sqrt();
        }
    }
    // Grid axes: the coordinate whose spread of means is largest relative to the box widths, and the
    // runner-up.
    let mut scores = [0.0; N];
    for a in 0..N {
        let (mut lo, mut hi, mut sdsum) = (f64::INFINITY, f64::NEG_INFINITY, 0.0);
        for t in 0..n {
            let v = input.mean(ws.keep[t] as usize)[a];
            lo = lo.min(v);
            hi = hi.max(v);
            sdsum += ws.sd[t * N + a];
        }
        scores[a] = (hi - lo) / (sdsum / n as f64 + f64::MIN_POSITIVE);
    }
    let mut axis = 0;
    for a in 1..N {
        if scores[a] > scores[axis] {
            axis = a;
        }
    }
    let mut axis2 = axis;
    for a in 0..N {
        if a != axis && (axis2 == axis || scores[a] > scores[axis2]) {
            axis2 = a;
        }
    }
    // Strip half-widths along the axis; components wider than 4x the median go to the wide list.
    ws.scratch.clear();
    ws.scratch
        .extend((0..n).map(|t| sqrt_u * ws.sd[t * N + axis]));
    let median = *ws
        .scratch
        .select_nth_unstable_by(n / 2, |a, b| a.total_cmp(b))
        .1;
    let r_lim = 4.0 * median;
    let (mut r_cut, mut r_cut2): (f64, f64) = (0.0, 0.0);
    ws.strip.clear();
    ws.wide.clear();
    for t in 0..n {
        let r = sqrt_u * ws.sd[t * N + axis];
        if r <= r_lim {
            let m = input.mean(ws.keep[t] as usize);
            let ry = sqrt_u * ws.sd[t * N + axis2];
            ws.strip.push(StripEntry {
                x: m[axis],
                y: m[axis2],
                rx: r,
                ry,
                t: t as u32,
            });
            r_cut = r_cut.max(r);
            r_cut2 = r_cut2.max(ry);
        } else {
            ws.wide.push(t as u32);
        }
    }
    // The narrow components in a grid over (axis, axis2) with cells at least the widest strip
    // half-widths, stored in cell order: a seed visits the 3 x 3 cells around itself.
    {
        let strip = &ws.strip;
        ws.cells
            .build(strip.len(), |k| strip[k].x, |k| strip[k].y, r_cut, r_cut2);
    }
    ws.sorted_strip.clear();
    ws.sorted_strip
        .extend(ws.cells.items().iter().map(|&k| ws.strip[k as usize]));
    // Seeds: heaviest first, ties by index.
    ws.seeds.clear();
    for t in 0..n {
        ws.seeds.push((input.weight(ws.keep[t] as usize), t as u32));
    }
    ws.seeds
        .sort_unstable_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    ws.taken.clear();
    ws.taken.resize(n, false);

    let mut pbuf = [0.0; 36];
    for oi in 0..n {
        let s = ws.seeds[oi].1 as usize;
        if ws.taken[s] {
            continue;
        }
        let ms: [f64; N] = vload(input.mean(ws.keep[s] as usize));
        ws.cluster.clear();
        let within = |t: usize, ws: &ReduceWorkspace| -> bool {
            let m = input.mean(ws.keep[t] as usize);
            let mut d = [0.0; N];
            for a in 0..N {
                d[a] = m[a] - ms[a];
                if d[a].abs() > sqrt_u * ws.sd[t * N + a] {
                    return false;
                }
            }
            let l: Mat<N, N> = load(&ws.chol[t * N * N..(t + 1) * N * N]);
            let inv: [f64; N] = vload(&ws.inv[t * N..(t + 1) * N]);
            mahalanobis2(&l, &inv, &d) <= u
        };
        let (mx, my) = (ms[axis], ms[axis2]);
        // The strip along the axis (as the one-dimensional sweep bounded it), then each entry's
        // own half-widths on both coordinates.
        let (lo, hi) = (mx - r_cut, mx + r_cut);
        let (xlo, xhi) = padded(mx, r_cut);
        let (ylo, yhi) = padded(my, r_cut2);
        for range in ws.cells.query(xlo, xhi, ylo, yhi, ws.exhaustive) {
            for q in range {
                let e = ws.sorted_strip[q];
                if e.x < lo || e.x > hi {
                    continue;
                }
                if (e.x - mx).abs() > e.rx || (e.y - my).abs() > e.ry {
                    continue;
                }
                let t = e.t as usize;
                if !ws.taken[t] && within(t, ws) {
                    ws.cluster.push(t as u32);
                }
            }
        }
        for q in 0..ws.wide.len() {
            let t = ws.wide[q] as usize;
            if !ws.taken[t] && within(t, ws) {
                ws.cluster.push(t as u32);
            }
        }
        if !ws.cluster.contains(&(s as u32)) {
            ws.cluster.push(s as u32);
        }
        ws.cluster.sort_unstable();
        for &t in &ws.cluster {
            ws.taken[t as usize] = true;
        }
        if ws.cluster.len() == 1 {
            let i = ws.keep[s] as usize;
            out.push_unchecked(input.weight(i), input.mean(i), input.cov(i));
            continue;
        }
        let mut wsum = 0.0;
        let mut mean = [0.0; N];
        for &t in &ws.cluster {
            let i = ws.keep[t as usize] as usize;
            let w = input.weight(i);
            wsum += w;
            let m = input.mean(i);
            for a in 0..N {
                mean[a] += w * m[a];
            }
        }
        for a in 0..N {
            mean[a] /= wsum;
        }
        let mut cov: Mat<N, N> = [[0.0; N]; N];
        for &t in &ws.cluster {
            let i = ws.keep[t as usize] as usize;
            let w = input.weight(i);
            let m = input.mean(i);
            let p = input.cov(i);
            let mut d = [0.0; N];
            for a in 0..N {
                d[a] = mean[a] - m[a];
            }
            for a in 0..N {
                for b in 0..N {
                    cov[a][b] += w * (p[a * N + b] + d[a] * d[b]);
                }
            }
        }
        for a in 0..N {
            for b in 0..N {
                cov[a][b] /= wsum;
            }
        }
        symmetrise(&mut cov);
        store(&cov, &mut pbuf[..N * N]);
        out.push_unchecked(wsum, &mean, &pbuf[..N * N]);
    }
    Ok(())
}
