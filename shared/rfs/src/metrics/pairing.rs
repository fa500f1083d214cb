//! A pairing of rows (agents, or a filter's unlabeled estimates) with target points, kept from tick
//! to tick and repaired locally: the assignment of the controller's warm start at scale.
//!
//! The exact assignment ([`super::assign_points`]) of a swarm in transit is its worst case: agents
//! between their deployment and the pattern crowd around the same target points, the augmenting
//! paths grow long, and 10,000 agents take seconds a tick. Yet the pairing barely changes between
//! ticks: agents flying straight to their targets keep an optimal pairing optimal (along a
//! transport ray, `|x_s - t| = |x - t| - s` for the agent's own target and at least that for any
//! other: the triangle inequality). So the pairing is kept, and only repaired:
//!
//! 1. **Transfer.** The state holds, per target, the position its holder was predicted to reach
//!    (the plan's next state). This tick's rows take the target of the holder they are mutual
//!    nearest neighbours with, within a gate of half the pattern's spacing. Rows are not labeled
//!    (a filter's estimates are not), so this is how a row is recognised.
//! 2. **Leftovers.** Rows without a target (births, new estimates, the first tick) and targets
//!    without a holder are assigned exactly when either side has at most
//!    [`PairingOptions::exact_up_to`] (500) points; a larger problem (a whole swarm at its first
//!    tick) is split into angular sectors of about [`SECTOR`] points around each set's centroid,
//!    each solved exactly (densely): a swarm deployed in a box spreads radially into the pattern.
//! 3. **Local repair.** Sweeps of 2-exchanges (two rows swap targets when that shortens their
//!    summed distance, which uncrosses crossing paths), moves to free targets and takeovers by
//!    rows without a target, among each row's nearest targets.
//!
//! The result is not the exact optimum. [`PairingStats`] says how far it can be: its total
//! against a lower bound on the optimum (each row's distance to its nearest target when every row
//! is paired, each target's to its nearest row when every target is, the larger when both).
//! Deterministic: one thread, fixed orders, ties to the lower index.

use super::grid::{Coords, Grid, d2};
use super::{PointCost, assign_points, dense};
use crate::error::{Result, RfsError};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Points per sector when a large problem is split (see the module documentation).
pub const SECTOR: usize = 64;

/// Sweeps at most of the squared cost's uncrossing of neighbouring rows.
const UNCROSS_SWEEPS: usize = 32;

/// Options of [`kept_pairing`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PairingOptions {
    /// Leftover problems with at most this many points on one side are solved exactly. 500: a
    /// whole 1,000-agent swarm's first pairing took 236 ms exactly and takes 20 ms in sectors,
    /// with the same formation (BENCHMARKS.md, "Every tick bounded").
    pub exact_up_to: usize,
    /// The transfer gate as a fraction of the pattern's spacing (the median distance of a target
    /// to its nearest other target).
    pub gate: f64,
    /// Nearest targets examined per row in the local repair.
    pub neighbours: usize,
    /// Repair sweeps at most (each visits every row once).
    pub sweeps: usize,
    /// Minimise the summed squared distance instead of the summed distance (in the exact
    /// leftovers and the repair; the sectors split by angle either way).
    pub squared: bool,
}

impl Default for PairingOptions {
    fn default() -> Self {
        Self {
            exact_up_to: 500,
            gate: 0.5,
            neighbours: 8,
            sweeps: 6,
            squared: false,
        }
    }
}

/// What a pairing keeps between ticks: per target, the predicted position of its holder (`NaN`
/// where the target has none), and the pattern's spacing.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PairingState {
    /// Position dimension.
    pub d: usize,
    /// `m * d` predicted holder positions, `NaN` for a target without a holder.
    pub holders: Vec<f64>,
    /// The pattern's spacing (0: not measured yet).
    pub spacing: f64,
}

impl PairingState {
    /// The state after a tick: `assignment` (per row, its target) and the rows' predicted
    /// positions at the next tick (`n * d`), for `m` targets.
    pub fn after(
        assignment: &[Option<usize>],
        predicted: &[f64],
        m: usize,
        d: usize,
        spacing: f64,
    ) -> Self {
        let mut holders = vec![f64::NAN; m * d];
        for (i, j) in assignment.iter().enumerate() {
            if let Some(j) = *j
                && j < m
            {
                holders[j * d..(j + 1) * d].copy_from_slice(&predicted[i * d..(i + 1) * d]);
            }
        }
        Self {
            d,
            holders,
            spacing,
        }
    }
}

/// How a pairing was made.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PairingStats {
    /// Rows that kept their target from the last tick.
    pub kept: usize,
    /// Rows assigned among the leftovers.
    pub leftovers: usize,
    /// The leftovers were split into sectors (too many for the exact solver).
    pub sectors: bool,
    /// Changes made by the local repair.
    pub swaps: usize,
    /// Sweeps of the local repair.
    pub sweeps: usize,
    /// The pairing's total distance.
    pub cost: f64,
    /// A lower bound on the optimal total.
    pub lower_bound: f64,
}

impl PairingStats {
    /// `cost - lower_bound` relative to the lower bound: how far from optimal the pairing can be.
    pub fn relative_gap(&self) -> f64 {
        if self.lower_bound > 0.0 {
            (self.cost - self.lower_bound).max(0.0) / self.lower_bound
        } else {
            0.0
        }
    }
}

/// The kept pairing of the rows `rows` (`n * d` positions) with the targets `targets` (`m`
/// points of dimension `d`), from `state` (see the module documentation). Returns each row's
/// target and the statistics; the caller makes the next state with [`PairingState::after`].
pub fn kept_pairing(
    rows: &[f64],
    d: usize,
    targets: &[Vec<f64>],
    state: &PairingState,
    opts: &PairingOptions,
) -> Result<(Vec<Option<usize>>, PairingStats, f64)> {
    if d == 0 || !rows.len().is_multiple_of(d) {
        return Err(RfsError::invalid(
            "pairing rows",
            format!("length {} is not a multiple of d = {d}", rows.len()),
        ));
    }
    crate::error::ensure_finite("pairing rows", rows)?;
    for (j, t) in targets.iter().enumerate() {
        if t.len() != d {
            return Err(RfsError::dimension(
                format!("pairing target {j}"),
                d,
                t.len(),
            ));
        }
        crate::error::ensure_finite("pairing target", t)?;
    }
    let n = rows.len() / d;
    let m = targets.len();
    let r = Coords {
        n,
        d,
        x: rows.to_vec(),
    };
    let all: Vec<usize> = (0..d).collect();
    let c = Coords::new(targets, &all);
    let mut stats = PairingStats::default();
    let mut row_t = vec![None; n];
    let mut owner: Vec<Option<usize>> = vec![None; m];
    if n == 0 || m == 0 {
        return Ok((row_t, stats, state.spacing));
    }
    let t0 = std::time::Instant::now();
    let cgrid = Grid::new(&c, 2.0);
    let spacing = if state.spacing > 0.0 {
        state.spacing
    } else {
        spacing_of(&c, &cgrid)
    };

    // 1. Transfer: mutual nearest neighbours between this tick's rows and the predicted holders.
    let holders: Vec<usize> = if state.d == d && state.holders.len() == m * d {
        (0..m)
            .filter(|&j| {
                state.holders[j * d..(j + 1) * d]
                    .iter()
                    .all(|v| v.is_finite())
            })
            .collect()
    } else {
        Vec::new()
    };
    if !holders.is_empty() {
        let h = Coords {
            n: holders.len(),
            d,
            x: holders
                .iter()
                .flat_map(|&j| state.holders[j * d..(j + 1) * d].iter().copied())
                .collect(),
        };
        let hgrid = Grid::new(&h, 2.0);
        let rgrid = Grid::new(&r, 2.0);
        let gate = opts.gate * spacing;
        let near_row: Vec<Option<u32>> = (0..h.n)
            .into_par_iter()
            .map_init(Vec::new, |buf, q| {
                rgrid.knn(&r, h.pt(q), 1, gate, |_| true, buf);
                buf.first().map(|e| e.1)
            })
            .collect();
        let near_holder: Vec<Option<u32>> = (0..n)
            .into_par_iter()
            .map_init(Vec::new, |buf, i| {
                hgrid.knn(&h, r.pt(i), 1, gate, |_| true, buf);
                buf.first().map(|e| e.1)
            })
            .collect();
        for i in 0..n {
            if let Some(q) = near_holder[i]
                && near_row[q as usize] == Some(i as u32)
            {
                let j = holders[q as usize];
                row_t[i] = Some(j);
                owner[j] = Some(i);
                stats.kept += 1;
            }
        }
    }

    let t_transfer = t0.elapsed();
    // 2. Leftovers.
    let new_rows: Vec<usize> = (0..n).filter(|&i| row_t[i].is_none()).collect();
    let free: Vec<usize> = (0..m).filter(|&j| owner[j].is_none()).collect();
    if !new_rows.is_empty() && !free.is_empty() {
        let a: Vec<&[f64]> = new_rows.iter().map(|&i| r.pt(i)).collect();
        let b: Vec<&[f64]> = free.iter().map(|&j| c.pt(j)).collect();
        let pairs = if new_rows.len().min(free.len()) <= opts.exact_up_to {
            let cost = if opts.squared {
                PointCost::SquaredDistance
            } else {
                PointCost::Distance
            };
            assign_points(&a, &b, &all, cost)?.a_to_b
        } else {
            stats.sectors = true;
            sectors(&a, &b, d)?
        };
        for (k, p) in pairs.iter().enumerate() {
            if let Some(q) = *p {
                let (i, j) = (new_rows[k], free[q]);
                row_t[i] = Some(j);
                owner[j] = Some(i);
                stats.leftovers += 1;
            }
        }
    }

    let t_left = t0.elapsed();
    // 3. Local repair among each row's nearest targets.
    let k = opts.neighbours.max(1).min(m);
    let near: Vec<Vec<u32>> = (0..n)
        .into_par_iter()
        .map_init(Vec::new, |buf, i| {
            cgrid.knn(&c, r.pt(i), k, f64::INFINITY, |_| true, buf);
            buf.iter().map(|e| e.1).collect()
        })
        .collect();
    let t_near = t0.elapsed();
    // The cost of pairing row i with target j.
    let dist = |i: usize, j: usize| {
        let q = d2(r.pt(i), c.pt(j));
        if opts.squared { q } else { q.sqrt() }
    };
    // Rows to visit: every row in the first sweep, then the rows a change touched.
    let mut visit: Vec<usize> = (0..n).collect();
    let mut mark = vec![false; n];
    for _ in 0..opts.sweeps {
        stats.sweeps += 1;
        let mut changed = 0;
        let mut touched: Vec<usize> = Vec::new();
        for &i in &visit {
            for &j in &near[i] {
                let j = j as usize;
                if row_t[i] == Some(j) {
                    continue;
                }
                match (row_t[i], owner[j]) {
                    // Move to a free target.
                    (Some(mine), None) => {
                        if dist(i, j) < dist(i, mine) {
                            owner[mine] = None;
                            row_t[i] = Some(j);
                            owner[j] = Some(i);
                            changed += 1;
                            touched.push(i);
                        }
                    }
                    // Swap with the holder of j.
                    (Some(mine), Some(o)) => {
                        let before = dist(i, mine) + dist(o, j);
                        let after = dist(i, j) + dist(o, mine);
                        if after < before * (1.0 - 1e-12) {
                            row_t[i] = Some(j);
                            row_t[o] = Some(mine);
                            owner[j] = Some(i);
                            owner[mine] = Some(o);
                            changed += 1;
                            touched.extend([i, o]);
                        }
                    }
                    // A row without a target takes j from a holder farther from it.
                    (None, Some(o)) => {
                        if dist(i, j) < dist(o, j) * (1.0 - 1e-12) {
                            row_t[o] = None;
                            row_t[i] = Some(j);
                            owner[j] = Some(i);
                            changed += 1;
                            touched.extend([i, o]);
                        }
                    }
                    (None, None) => {
                        row_t[i] = Some(j);
                        owner[j] = Some(i);
                        changed += 1;
                        touched.push(i);
                    }
                }
            }
        }
        stats.swaps += changed;
        if changed == 0 {
            break;
        }
        // Next: the touched rows and the holders of their nearest targets, in row order.
        visit.clear();
        for &i in &touched {
            for t in std::iter::once(i).chain(near[i].iter().filter_map(|&j| owner[j as usize])) {
                if !mark[t] {
                    mark[t] = true;
                    visit.push(t);
                }
            }
        }
        visit.sort_unstable();
        visit.iter().for_each(|&t| mark[t] = false);
    }

    if opts.squared && !new_rows.is_empty() {
        let mut fresh = vec![false; n];
        new_rows.iter().for_each(|&i| fresh[i] = true);
        stats.swaps += uncross_neighbours(&r, &c, &fresh, &mut row_t, &mut owner, opts);
    }

    let t_repair = t0.elapsed();
    // The total and a lower bound on the optimum.
    stats.cost = (0..n).filter_map(|i| row_t[i].map(|j| dist(i, j))).sum();
    let rows_lb: f64 = (0..n).map(|i| dist(i, near[i][0] as usize)).sum();
    // Targets look for their nearest row in a coarse grid: in transit they are far from the rows.
    let rgrid = Grid::new(&r, 32.0);
    let cols_nn: Vec<f64> = (0..m)
        .into_par_iter()
        .map_init(Vec::new, |buf, j| {
            rgrid.knn(&r, c.pt(j), 1, f64::INFINITY, |_| true, buf);
            if opts.squared {
                buf[0].0
            } else {
                buf[0].0.sqrt()
            }
        })
        .collect();
    let cols_lb: f64 = cols_nn.iter().sum();
    stats.lower_bound = match n.cmp(&m) {
        std::cmp::Ordering::Less => rows_lb,
        std::cmp::Ordering::Greater => cols_lb,
        std::cmp::Ordering::Equal => rows_lb.max(cols_lb),
    };
    let ms = |d: std::time::Duration| d.as_secs_f64() * 1e3;
    tracing::trace!(
        transfer_ms = ms(t_transfer),
        leftovers_ms = ms(t_left - t_transfer),
        neighbours_ms = ms(t_near - t_left),
        repair_ms = ms(t_repair - t_near),
        bound_ms = ms(t0.elapsed() - t_repair),
        "kept pairing phases"
    );
    Ok((row_t, stats, spacing))
}

/// The median distance of a target to its nearest other target (1 for a single target).
/// Under the squared cost, for the rows paired this tick (`fresh`: the first tick's, births):
/// sweeps over each such row's nearest *rows* (not targets), swapping the targets of two rows
/// whenever `(x_i - x_j) . (g_i - g_j) < 0` (which lowers the summed squared distance by twice
/// that amount), until no such pair has it or the sweeps run out. Every pair of neighbours then
/// moves, under synchronised motion, no closer than `min(start, goal spacing) / sqrt 2` (CAPT); the
/// target-side repair misses such pairs, since two rows in transit that are near each other are
/// rarely near each other's targets. Rows in flight are left as they are: swapping the targets of
/// two moving agents breaks the synchronisation of their motion. Returns the swaps made.
fn uncross_neighbours(
    r: &Coords,
    c: &Coords,
    fresh: &[bool],
    row_t: &mut [Option<usize>],
    owner: &mut [Option<usize>],
    opts: &PairingOptions,
) -> usize {
    let n = r.n;
    let grid = Grid::new(r, 2.0);
    let k = (2 * opts.neighbours.max(1) + 1).min(n);
    let near: Vec<Vec<u32>> = (0..n)
        .into_par_iter()
        .map_init(Vec::new, |buf, i| {
            if !fresh[i] {
                return Vec::new();
            }
            grid.knn(r, r.pt(i), k, f64::INFINITY, |_| true, buf);
            buf.iter()
                .map(|e| e.1)
                .filter(|&j| j as usize != i)
                .collect()
        })
        .collect();
    let crossed = |i: usize, j: usize, a: usize, b: usize| -> bool {
        let (xi, xj, ga, gb) = (r.pt(i), r.pt(j), c.pt(a), c.pt(b));
        let dot: f64 = (0..r.d).map(|q| (xi[q] - xj[q]) * (ga[q] - gb[q])).sum();
        dot < -1e-12
    };
    let mut swaps = 0;
    for _ in 0..UNCROSS_SWEEPS {
        let mut changed = 0;
        for i in 0..n {
            for &j in &near[i] {
                let j = j as usize;
                if let (Some(a), Some(b)) = (row_t[i], row_t[j])
                    && crossed(i, j, a, b)
                {
                    row_t[i] = Some(b);
                    row_t[j] = Some(a);
                    owner[b] = Some(i);
                    owner[a] = Some(j);
                    changed += 1;
                }
            }
        }
        swaps += changed;
        if changed == 0 {
            break;
        }
    }
    swaps
}

fn spacing_of(c: &Coords, grid: &Grid) -> f64 {
    if c.n < 2 {
        return 1.0;
    }
    let mut buf = Vec::new();
    let mut nn: Vec<f64> = (0..c.n)
        .map(|j| {
            grid.knn(c, c.pt(j), 2, f64::INFINITY, |_| true, &mut buf);
            buf.get(1).map_or(0.0, |e| e.0.sqrt())
        })
        .collect();
    nn.sort_unstable_by(f64::total_cmp);
    let s = nn[nn.len() / 2];
    if s > 0.0 { s } else { 1.0 }
}

/// A large assignment split into angular sectors (see the module documentation): both sets sorted
/// by their angle about their own centroid in the plane of the two coordinates the targets spread
/// most along, cut into sectors of equal rank ranges, each solved exactly.
fn sectors(a: &[&[f64]], b: &[&[f64]], d: usize) -> Result<Vec<Option<usize>>> {
    let (p, q) = plane(b, d);
    let order = |s: &[&[f64]]| -> Vec<usize> {
        let n = s.len() as f64;
        let (cx, cy) = (
            s.iter().map(|x| x[p]).sum::<f64>() / n,
            s.iter().map(|x| x[q]).sum::<f64>() / n,
        );
        let ang: Vec<f64> = s.iter().map(|x| (x[q] - cy).atan2(x[p] - cx)).collect();
        let mut o: Vec<usize> = (0..s.len()).collect();
        o.sort_by(|&i, &j| ang[i].total_cmp(&ang[j]).then(i.cmp(&j)));
        o
    };
    let (oa, ob) = (order(a), order(b));
    let k = (a.len().min(b.len()) / SECTOR).max(1);
    let solved: Vec<Vec<(usize, usize)>> = (0..k)
        .into_par_iter()
        .map(|s| {
            let ra = s * a.len() / k..(s + 1) * a.len() / k;
            let rb = s * b.len() / k..(s + 1) * b.len() / k;
            // A sector's points face each other across the swarm (a deployment box and the
            // pattern's arms): the nearest-neighbour lists of the sparse solver say nothing there,
            // so the sector is solved densely (the Hungarian method on its 64 x 64 distances).
            let (sa, sb) = (&oa[ra.clone()], &ob[rb.clone()]);
            let cost: Vec<f64> = sa
                .iter()
                .flat_map(|&i| sb.iter().map(move |&j| d2(a[i], b[j]).sqrt()))
                .collect();
            let pairs = dense::assign(&cost, sa.len(), sb.len())?.row_to_col;
            Ok(pairs
                .iter()
                .enumerate()
                .filter_map(|(x, y)| y.map(|y| (oa[ra.start + x], ob[rb.start + y])))
                .collect())
        })
        .collect::<Result<_>>()?;
    let mut out = vec![None; a.len()];
    for (i, j) in solved.into_iter().flatten() {
        out[i] = Some(j);
    }
    Ok(out)
}

/// The two coordinates along which `b` spreads most (by range), in index order.
fn plane(b: &[&[f64]], d: usize) -> (usize, usize) {
    if d < 2 {
        return (0, 0);
    }
    let mut range: Vec<(f64, usize)> = (0..d)
        .map(|k| {
            let lo = b.iter().map(|x| x[k]).fold(f64::INFINITY, f64::min);
            let hi = b.iter().map(|x| x[k]).fold(f64::NEG_INFINITY, f64::max);
            (hi - lo, k)
        })
        .collect();
    range.sort_by(|x, y| y.0.total_cmp(&x.0).then(x.1.cmp(&y.1)));
    let (p, q) = (range[0].1, range[1].1);
    (p.min(q), p.max(q))
}
