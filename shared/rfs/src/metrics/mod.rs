//! Multi-target metrics: optimal assignment, OSPA (Schuhmacher, Vo & Vo 2008), GOSPA with
//! `alpha = 2` (Rahmathullah, Garcia-Fernandez & Svensson 2017), and assignment-error helpers for the
//! closed loop. Point sets are slices of points (`Vec<f64>`, `&[f64]`, arrays); distances are
//! Euclidean over a chosen subset of state indices (for example the positions).
//!
//! # Assignment
//!
//! One solver, [`assign_points`], serves every metric here and the controller's warm start
//! ([`crate::control::assign_components`]); [`assign`] remains for explicit cost matrices (the dense
//! Hungarian method, `O(n^2 m)`, and the reference the tests compare against).
//!
//! [`assign_points`] exploits geometry; its cost is a non-decreasing function of the distance
//! ([`PointCost`]: `d`, `d^2`, or `min(d, c)^p`):
//!
//! 1. **Candidates.** The larger set is bucketed in a uniform grid (cell size from its density,
//!    about two points per cell). Each point of the smaller set (a *row*) lists its `k = 8` nearest
//!    points of the larger set (*columns*). Under a cut-off only pairs with `d < c` are listed, and
//!    each row gets a private "unpaired" column of cost `c^p`: a pair at `d >= c` costs `c^p` too
//!    but uses up a column, so the private one is never worse and the optimum is the same as the
//!    dense problem's.
//! 2. **Sparse solve.** Successive shortest augmenting paths (Dijkstra on reduced costs, stopped at
//!    the first free column) with row and column potentials `u`, `v` — the Jonker-Volgenant
//!    shortest-path method on the listed pairs. When a search finds no free column (Hall's
//!    condition fails on the listed pairs) the rows it explored list twice as many neighbours.
//! 3. **Dual check.** The potentials satisfy `c_ij - u_i - v_j >= 0` on the listed pairs, `= 0` on
//!    the matched ones, `v <= 0` and `v = 0` on free columns. If every *other* pair also has a
//!    non-negative reduced cost, `(u, v)` is a feasible dual of the full problem with the primal's
//!    value, so the assignment is optimal for the full (dense) problem. A pair can be negative
//!    only if `c_ij < u_i + max v`; the grid visits just the cells within that radius, skipping a
//!    cell when a lower bound of its costs is at least `u_i` plus the largest `v` in it. Negative
//!    pairs are added, the potentials repaired (rows whose matched pair is no longer tight are
//!    freed) and the solve continues; it stops when a check finds nothing.
//!
//! **What is exact:** the result is an optimal assignment of the full problem, certified by the
//! dual check (no tolerance: any pair with a negative reduced cost is added), in the same
//! floating-point sense as the Hungarian method (potentials carry rounding; where two assignments
//! differ by a few ulps either may be returned). Ties are broken by a fixed order (lowest index,
//! then grid order), single-threaded: the same input always gives the same assignment, though not
//! necessarily the same one as [`assign`] where several are optimal. If the listed pairs exceed a
//! quarter of all pairs (sets that do not overlap, such as agents gathered far from their
//! targets), the dense Hungarian method solves the problem instead ([`AssignOptions`]).
#![allow(clippy::needless_range_loop)]

mod dense;
mod geometric;
#[doc(hidden)] // not API: public for the unit tests in tests/all/unit
pub mod grid;
mod pairing;
mod sparse;
pub mod tracks;

pub use dense::{Assignment, assign};
pub use geometric::{
    AssignOptions, AssignStats, PointAssignment, PointCost, assign_points, assign_points_with,
};
pub use pairing::{PairingOptions, PairingState, PairingStats, kept_pairing};

use crate::error::{Result, RfsError};
use grid::{Coords, Grid, d2};

/// Checks that every point has the coordinates `idx` and that they are finite.
fn check_points<P: AsRef<[f64]>>(what: &str, pts: &[P], idx: &[usize]) -> Result<()> {
    for (i, x) in pts.iter().enumerate() {
        let x = x.as_ref();
        if let Some(&bad) = idx.iter().find(|&&k| k >= x.len()) {
            return Err(RfsError::invalid(
                format!("{what} {i}"),
                format!("index {bad} is beyond its dimension {}", x.len()),
            ));
        }
        if idx.iter().any(|&k| !x[k].is_finite()) {
            return Err(RfsError::NotFinite {
                what: format!("{what} {i}"),
            });
        }
    }
    Ok(())
}

fn dist(x: &[f64], y: &[f64], idx: &[usize]) -> f64 {
    idx.iter()
        .map(|&k| (x[k] - y[k]) * (x[k] - y[k]))
        .sum::<f64>()
        .sqrt()
}

fn check_cp(c: f64, p: f64) -> Result<()> {
    if !(c.is_finite() && c > 0.0) {
        return Err(RfsError::invalid(
            "cut-off c",
            format!("{c} is not positive"),
        ));
    }
    if !(p.is_finite() && p >= 1.0) {
        return Err(RfsError::invalid("order p", format!("{p} is not >= 1")));
    }
    Ok(())
}

/// OSPA and its localisation and cardinality parts: `distance^p = localisation^p + cardinality^p`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ospa {
    /// The OSPA distance.
    pub distance: f64,
    /// Localisation component.
    pub localisation: f64,
    /// Cardinality component.
    pub cardinality: f64,
}

/// OSPA distance of order `p` with cut-off `c` between `x` and `y` over the state indices `idx`:
/// `( (min_pi sum_i min(c, d(x_i, y_pi(i)))^p + c^p (n - m)) / n )^(1/p)` with `m <= n` the set sizes.
/// 0 for two empty sets, `c` when exactly one is empty.
pub fn ospa<X: AsRef<[f64]>, Y: AsRef<[f64]>>(
    x: &[X],
    y: &[Y],
    idx: &[usize],
    c: f64,
    p: f64,
) -> Result<Ospa> {
    check_cp(c, p)?;
    check_points("point of the first set", x, idx)?;
    check_points("point of the second set", y, idx)?;
    let n = x.len().max(y.len());
    let m = x.len().min(y.len());
    if n == 0 {
        return Ok(Ospa {
            distance: 0.0,
            localisation: 0.0,
            cardinality: 0.0,
        });
    }
    let a = assign_points(x, y, idx, PointCost::CutOff { c, p })?;
    let nf = n as f64;
    let card = c.powf(p) * (n - m) as f64;
    Ok(Ospa {
        distance: ((a.cost + card) / nf).powf(1.0 / p),
        localisation: (a.cost / nf).powf(1.0 / p),
        cardinality: (card / nf).powf(1.0 / p),
    })
}

/// GOSPA (alpha = 2) and its decomposition.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gospa {
    /// The GOSPA distance.
    pub distance: f64,
    /// Sum of `d^p` over the pairs assigned with `d < c`.
    pub localisation: f64,
    /// Points of `x` (the truth) left unassigned: missed targets.
    pub missed: usize,
    /// Points of `y` (the estimates) left unassigned: false targets.
    pub false_targets: usize,
}

/// GOSPA with `alpha = 2`, order `p`, cut-off `c` between the truth `x` and the estimates `y`:
/// `( min_gamma sum_{(i,j) in gamma} d(x_i, y_j)^p + c^p / 2 (|x| + |y| - 2 |gamma|) )^(1/p)`.
/// Empty against `n` points: `(c^p / 2 n)^(1/p)`.
pub fn gospa<X: AsRef<[f64]>, Y: AsRef<[f64]>>(
    x: &[X],
    y: &[Y],
    idx: &[usize],
    c: f64,
    p: f64,
) -> Result<Gospa> {
    check_cp(c, p)?;
    check_points("point of the first set", x, idx)?;
    check_points("point of the second set", y, idx)?;
    let cp = c.powf(p);
    let a = assign_points(x, y, idx, PointCost::CutOff { c, p })?;
    // Over the smaller set in index order, as the dense computation summed.
    let (small, map): (Vec<&[f64]>, &[Option<usize>]) = if x.len() <= y.len() {
        (x.iter().map(AsRef::as_ref).collect(), &a.a_to_b)
    } else {
        (y.iter().map(AsRef::as_ref).collect(), &a.b_to_a)
    };
    let large: Vec<&[f64]> = if x.len() <= y.len() {
        y.iter().map(AsRef::as_ref).collect()
    } else {
        x.iter().map(AsRef::as_ref).collect()
    };
    let mut loc = 0.0;
    let mut real = 0usize;
    for (i, j) in map.iter().enumerate() {
        if let Some(j) = *j {
            let dij = dist(small[i], large[j], idx);
            if dij < c {
                loc += dij.powf(p);
                real += 1;
            }
        }
    }
    let missed = x.len() - real;
    let false_targets = y.len() - real;
    let total = loc + 0.5 * cp * (missed + false_targets) as f64;
    Ok(Gospa {
        distance: total.powf(1.0 / p),
        localisation: loc,
        missed,
        false_targets,
    })
}

/// How well a set of agents covers a set of target points under the optimal one-to-one assignment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AssignmentError {
    /// Number of assigned pairs: `min(targets, agents)`.
    pub pairs: usize,
    /// Mean Euclidean distance over the assigned pairs (0 when there are none).
    pub mean_distance: f64,
    /// Largest assigned distance (0 when there are none).
    pub max_distance: f64,
    /// Targets whose assigned agent is within the radius.
    pub within_radius: usize,
}

/// The assignment minimising the summed Euclidean distance between `targets` and `agents` over
/// `idx`, and its error statistics with `radius` for the coverage count.
pub fn assignment_error<T: AsRef<[f64]>, A: AsRef<[f64]>>(
    targets: &[T],
    agents: &[A],
    idx: &[usize],
    radius: f64,
) -> Result<AssignmentError> {
    check_points("target", targets, idx)?;
    check_points("agent", agents, idx)?;
    if radius.is_nan() || radius < 0.0 {
        return Err(RfsError::invalid("radius", "must be non-negative"));
    }
    let a = assign_points(targets, agents, idx, PointCost::Distance)?;
    let mut e = AssignmentError {
        pairs: 0,
        mean_distance: 0.0,
        max_distance: 0.0,
        within_radius: 0,
    };
    for (i, j) in a.a_to_b.iter().enumerate() {
        if let Some(j) = *j {
            let d = dist(targets[i].as_ref(), agents[j].as_ref(), idx);
            e.pairs += 1;
            e.mean_distance += d;
            e.max_distance = e.max_distance.max(d);
            if d <= radius {
                e.within_radius += 1;
            }
        }
    }
    if e.pairs > 0 {
        e.mean_distance /= e.pairs as f64;
    }
    Ok(e)
}

/// Number of target points with at least one agent within `radius` (no one-to-one constraint).
/// The agents are bucketed in a grid, so only those near a target are measured.
pub fn count_within<T: AsRef<[f64]>, A: AsRef<[f64]>>(
    targets: &[T],
    agents: &[A],
    idx: &[usize],
    radius: f64,
) -> Result<usize> {
    check_points("target", targets, idx)?;
    check_points("agent", agents, idx)?;
    if radius.is_nan() || radius < 0.0 {
        return Err(RfsError::invalid("radius", "must be non-negative"));
    }
    if agents.is_empty() {
        return Ok(0);
    }
    let pts = Coords::new(agents, idx);
    let grid = Grid::new(&pts, 2.0);
    let mut q = Vec::with_capacity(idx.len());
    Ok(targets
        .iter()
        .filter(|t| {
            let t = t.as_ref();
            q.clear();
            q.extend(idx.iter().map(|&k| t[k]));
            grid.any_within(&q, radius, |j| d2(&q, pts.pt(j as usize)).sqrt() <= radius)
        })
        .count())
}
