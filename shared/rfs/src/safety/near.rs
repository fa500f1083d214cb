//! The search for near pairs of the safety filter: the pairs of agents whose positions, straight
//! between the instants of a step and its coast, come closer than their requirement.

use super::separation::segment_min;
use crate::metrics::grid::{Coords, Grid};
use rayon::prelude::*;

/// Pieces at most of one segment (see [`by_pieces`]).
const MAX_PIECES: usize = 16;
/// The relative-motion search is used while the swarm's displacement field is this close to an
/// affine map (`mu`, see [`by_relative_motion`]) ...
const MAX_MU: f64 = 0.5;
/// ... and its agents' mean departure from the map, plus their shares, is at most this many
/// `base`s (beyond it the search would reach too far; the pieces take over).
const MAX_MEAN_KEY: f64 = 1.0;

/// The separation a pair needs: `need(i, j)`.
pub type PairNeed<'a> = &'a (dyn Fn(usize, usize) -> f64 + Sync);

/// The pairs whose straight-between-instants distance comes below `need(e, f) + slack`, sorted.
/// `path[s]` holds every agent's `d` positions at instant `s`; `own[i]` is agent `i`'s share of
/// any pair's requirement beyond `base` (`need(i, j) + slack <= base + own[i] + own[j]`). By the
/// agents' motion relative to the swarm's own (one neighbour grid) when the swarm moves nearly as
/// one, else by pieces of segments (a grid per piece): the same pairs either way.
pub fn near_pairs(
    path: &[Vec<f64>],
    d: usize,
    own: &[f64],
    base: f64,
    slack: f64,
    need: PairNeed,
) -> Vec<(usize, usize)> {
    by_relative_motion(path, d, own, base, slack, need)
        .unwrap_or_else(|| by_pieces(path, d, own, base, slack, need))
}

/// The distance of two points.
fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p - q).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// Whether pair `(i, j)`'s straight path comes below `limit` on some segment. A segment whose
/// ends are `r0` and `r1` from each other and whose relative chord is `delta` long stays at
/// least `(r0 + r1 - delta) / 2` apart (the triangle inequality): only the others are solved.
fn comes_near(path: &[Vec<f64>], d: usize, i: usize, j: usize, limit: f64) -> bool {
    path.windows(2).any(|w| {
        let (a, b) = (&w[0], &w[1]);
        let (ai, aj) = (&a[i * d..(i + 1) * d], &a[j * d..(j + 1) * d]);
        let (bi, bj) = (&b[i * d..(i + 1) * d], &b[j * d..(j + 1) * d]);
        let delta: f64 = (0..d)
            .map(|k| ((bi[k] - bj[k]) - (ai[k] - aj[k])).powi(2))
            .sum::<f64>()
            .sqrt();
        if (dist(ai, aj) + dist(bi, bj) - delta) * 0.5 > limit * (1.0 + 1e-9) {
            return false;
        }
        let (m, _) = segment_min(
            &a[i * d..(i + 1) * d],
            &a[j * d..(j + 1) * d],
            &b[i * d..(i + 1) * d],
            &b[j * d..(j + 1) * d],
        );
        m < limit
    })
}

/// [`near_pairs`] by the agents' motion relative to an affine fit of the swarm's displacement:
/// at each instant `s` the displacements `D_i(s) = p_i(s) - p_i(0)` are fitted by `M_s p + c_s`
/// (least squares), `e_i = max_s |D_i(s) - M_s p_i(0) - c_s|` is each agent's departure from the
/// fit and `mu = max_s |M_s|` (Frobenius, at least the spectral norm). A pair's relative position
/// moves from `r0` by `D_i - D_j = e_i(s) - e_j(s) + M_s r0`, at most `e_i + e_j + mu |r0|` at the
/// instants and so on the chords between them: it comes near only if
/// `|r0| (1 - mu) < base + k_i + k_j`, `k = own + e`. One grid at the start, each pair found from
/// the agent with the larger `k` (the lower index on ties) within `(base + 2 k) / (1 - mu)`, then
/// tested on every segment. A formed rotating formation (`M_s` a small rotation, `e = 0`) or a
/// synchronised transit (`e` small) searches about what one piece of one segment did. `None`
/// when the fit is poor (`mu` or the mean `k` too large).
#[doc(hidden)] // not API: public for the unit tests
pub fn by_relative_motion(
    path: &[Vec<f64>],
    d: usize,
    own: &[f64],
    base: f64,
    slack: f64,
    need: PairNeed,
) -> Option<Vec<(usize, usize)>> {
    let n = own.len();
    if n < 2 || path.len() < 2 {
        return Some(vec![]);
    }
    let p0 = &path[0];
    let mean = |v: &dyn Fn(usize, usize) -> f64| -> Vec<f64> {
        (0..d)
            .map(|k| (0..n).map(|i| v(i, k)).sum::<f64>() / n as f64)
            .collect()
    };
    let centre = mean(&|i, k| p0[i * d + k]);
    let x = |i: usize, k: usize| p0[i * d + k] - centre[k];
    // C = sum x x^T and its pseudo-inverse (a planar swarm has no spread along its normal).
    let mut c = nalgebra::DMatrix::<f64>::zeros(d, d);
    for i in 0..n {
        for a in 0..d {
            for b in 0..d {
                c[(a, b)] += x(i, a) * x(i, b);
            }
        }
    }
    let eig = nalgebra::SymmetricEigen::new(c);
    let top = eig.eigenvalues.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let inv = nalgebra::DMatrix::from_diagonal(
        &eig.eigenvalues
            .map(|v| if v > 1e-12 * top { 1.0 / v } else { 0.0 }),
    );
    let c_plus = &eig.eigenvectors * inv * eig.eigenvectors.transpose();
    // Each instant's fit `M_s` (fixed-order sums), then each agent's largest departure from them.
    let fits: Vec<(Vec<f64>, nalgebra::DMatrix<f64>)> = path[1..]
        .par_iter()
        .map(|p| {
            let disp = |i: usize, k: usize| p[i * d + k] - p0[i * d + k];
            let dbar = mean(&disp);
            let mut b = vec![0.0; d * d];
            for i in 0..n {
                let (pi, qi) = (&p[i * d..(i + 1) * d], &p0[i * d..(i + 1) * d]);
                for a in 0..d {
                    let y = pi[a] - qi[a] - dbar[a];
                    for k in 0..d {
                        b[a * d + k] += y * (qi[k] - centre[k]);
                    }
                }
            }
            let m = nalgebra::DMatrix::from_row_slice(d, d, &b) * &c_plus;
            (dbar, m)
        })
        .collect();
    let mu = fits.iter().fold(0.0f64, |m, f| m.max(f.1.norm()));
    let departure: Vec<f64> = (0..n)
        .into_par_iter()
        .map(|i| {
            let mut e = 0.0f64;
            for (p, (dbar, m)) in path[1..].iter().zip(&fits) {
                let r2: f64 = (0..d)
                    .map(|a| {
                        let fit: f64 = (0..d).map(|k| m[(a, k)] * x(i, k)).sum();
                        (p[i * d + a] - p0[i * d + a] - dbar[a] - fit).powi(2)
                    })
                    .sum();
                e = e.max(r2);
            }
            e.sqrt()
        })
        .collect();
    let key: Vec<f64> = (0..n).map(|i| own[i] + departure[i]).collect();
    let mean_key = key.iter().sum::<f64>() / n as f64;
    if !(mu < MAX_MU && mean_key <= MAX_MEAN_KEY * base) {
        return None;
    }
    let coords = Coords {
        n,
        d,
        x: p0.clone(),
    };
    let g = Grid::new(&coords, 2.0);
    let stretch = 1.0 / (1.0 - mu);
    const CHUNK: usize = 256;
    let found: Vec<Vec<(usize, usize)>> = (0..n.div_ceil(CHUNK))
        .into_par_iter()
        .map(|c| {
            let mut found = Vec::new();
            for i in c * CHUNK..((c + 1) * CHUNK).min(n) {
                // A hair wider, for the rounding of the bound.
                let reach = (base + 2.0 * key[i]) * stretch * (1.0 + 1e-9) + 1e-12;
                g.near(coords.pt(i), reach, &mut |j| {
                    let j = j as usize;
                    if j == i || key[j] > key[i] || (key[j] == key[i] && j < i) {
                        return;
                    }
                    let (i, j) = (i.min(j), i.max(j));
                    let limit = need(i, j) + slack;
                    // The bound itself, from the start: most neighbours stop here.
                    let r0 = dist(&p0[i * d..(i + 1) * d], &p0[j * d..(j + 1) * d]);
                    if r0 * (1.0 - mu) - departure[i] - departure[j] > limit * (1.0 + 1e-9) {
                        return;
                    }
                    if comes_near(path, d, i, j, limit) {
                        found.push((i, j));
                    }
                });
            }
            found
        })
        .collect();
    let mut out: Vec<(usize, usize)> = found.into_iter().flatten().collect();
    out.sort_unstable();
    out.dedup();
    Some(out)
}

/// [`near_pairs`] by pieces of segments: each segment is cut into `P` pieces (about one per
/// `base` of the agents' mean travel over it) and searched through one neighbour grid at each
/// piece's midpoint: over a piece the agents move
/// at most `len_i / 2P` and `len_j / 2P` from their midpoints, so a pair comes near in it only if
/// its midpoint distance is below `base + k_i + k_j`, `k = len / 2P + own`; it is found from the
/// agent with the larger `k` (the lower index on ties), within `base + 2 k`, and tested over the
/// whole segment. (A deployment's first steps move agents metres a segment, nearly together: one
/// grid per segment searched its neighbours out to twice that, 300 ms a round at 10,000 agents.)
#[doc(hidden)] // not API: public for the unit tests
pub fn by_pieces(
    path: &[Vec<f64>],
    d: usize,
    own: &[f64],
    base: f64,
    slack: f64,
    need: PairNeed,
) -> Vec<(usize, usize)> {
    let n = own.len();
    // (segment, piece, pieces) for every piece of every segment.
    let lens: Vec<Vec<f64>> = (0..path.len() - 1)
        .into_par_iter()
        .map(|s| {
            let (a, b) = (&path[s], &path[s + 1]);
            (0..n)
                .map(|i| {
                    (0..d)
                        .map(|k| (b[i * d + k] - a[i * d + k]).powi(2))
                        .sum::<f64>()
                        .sqrt()
                })
                .collect()
        })
        .collect();
    let pieces: Vec<(usize, usize, usize)> = lens
        .iter()
        .enumerate()
        .flat_map(|(s, len)| {
            let mean = len.iter().sum::<f64>() / n.max(1) as f64;
            let p = ((mean / base).ceil() as usize).clamp(1, MAX_PIECES);
            (0..p).map(move |q| (s, q, p))
        })
        .collect();
    let mut out: Vec<(usize, usize)> = pieces
        .into_par_iter()
        .flat_map_iter(|(s, q, p)| {
            let (a, b) = (&path[s], &path[s + 1]);
            let len = &lens[s];
            let t = (q as f64 + 0.5) / p as f64;
            let mid: Vec<f64> = a.iter().zip(b).map(|(x, y)| x + t * (y - x)).collect();
            let key: Vec<f64> = (0..n).map(|i| len[i] / (2 * p) as f64 + own[i]).collect();
            let coords = Coords { n, d, x: mid };
            let g = Grid::new(&coords, 2.0);
            let mut found = Vec::new();
            for i in 0..n {
                let reach = base + 2.0 * key[i];
                g.near(coords.pt(i), reach, &mut |j| {
                    let j = j as usize;
                    if j == i || key[j] > key[i] || (key[j] == key[i] && j < i) {
                        return;
                    }
                    let (i, j) = (i.min(j), i.max(j));
                    let (m, _) = segment_min(
                        &a[i * d..(i + 1) * d],
                        &a[j * d..(j + 1) * d],
                        &b[i * d..(i + 1) * d],
                        &b[j * d..(j + 1) * d],
                    );
                    if m < need(i, j) + slack {
                        found.push((i, j));
                    }
                });
            }
            found
        })
        .collect();
    out.sort_unstable();
    out.dedup();
    out
}
