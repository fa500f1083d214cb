//! Multi-target metrics: optimal assignment, OSPA (Schuhmacher, Vo & Vo 2008), GOSPA with
//! `alpha = 2` (Rahmathullah, Garcia-Fernandez & Svensson 2017), and assignment-error helpers for the
//! closed loop. Point sets are slices of points (`Vec<f64>`, `&[f64]`, arrays); distances are
//! Euclidean over a chosen subset of state indices (for example the positions).
#![allow(clippy::needless_range_loop)]

use crate::error::{Result, RfsError};

/// An optimal assignment of a rectangular cost matrix.
#[derive(Debug, Clone, PartialEq)]
pub struct Assignment {
    /// Sum of the assigned costs.
    pub cost: f64,
    /// For each row, its column; `None` for the rows left over when there are more rows than columns.
    pub row_to_col: Vec<Option<usize>>,
}

/// Minimum-cost assignment of the row-major `rows x cols` matrix `cost`: `min(rows, cols)` pairs, each
/// row and column used at most once.
///
/// The shortest-augmenting-path Hungarian method with row and column potentials (Kuhn-Munkres in the
/// Jonker-Volgenant form), `O(n^2 m)` for `n = min(rows, cols)`, `m = max`. Written here rather than
/// taken from a crate: `pathfinding::kuhn_munkres` needs an `Ord` weight (integers, not `f64`) and
/// square-or-wide matrices, and the f64 LAP crates are thin or unmaintained; 50 lines with a pinned,
/// deterministic tie-breaking (lowest column first) are easier to trust. Costs must be finite.
pub fn assign(cost: &[f64], rows: usize, cols: usize) -> Result<Assignment> {
    if cost.len() != rows * cols {
        return Err(RfsError::dimension("cost matrix", rows * cols, cost.len()));
    }
    if let Some(i) = cost.iter().position(|v| !v.is_finite()) {
        return Err(RfsError::NotFinite {
            what: format!(
                "cost matrix entry ({}, {})",
                i / cols.max(1),
                i % cols.max(1)
            ),
        });
    }
    if rows == 0 || cols == 0 {
        return Ok(Assignment {
            cost: 0.0,
            row_to_col: vec![None; rows],
        });
    }
    let mut row_to_col = vec![None; rows];
    if rows <= cols {
        let p = hungarian(|i, j| cost[i * cols + j], rows, cols);
        for (j, &i) in p.iter().enumerate() {
            if let Some(i) = i {
                row_to_col[i] = Some(j);
            }
        }
    } else {
        // Transposed: columns become rows.
        let p = hungarian(|i, j| cost[j * cols + i], cols, rows);
        for (r, &c) in p.iter().enumerate() {
            if let Some(c) = c {
                row_to_col[r] = Some(c);
            }
        }
    }
    let total = row_to_col
        .iter()
        .enumerate()
        .map(|(i, j)| j.map_or(0.0, |j| cost[i * cols + j]))
        .sum();
    Ok(Assignment {
        cost: total,
        row_to_col,
    })
}

/// Hungarian method for `n <= m`; returns for each column the row assigned to it.
fn hungarian(a: impl Fn(usize, usize) -> f64, n: usize, m: usize) -> Vec<Option<usize>> {
    // 1-based potentials as in the classical formulation; row 0 / column 0 are sentinels.
    let mut u = vec![0.0; n + 1];
    let mut v = vec![0.0; m + 1];
    let mut p = vec![0usize; m + 1];
    let mut way = vec![0usize; m + 1];
    let mut minv = vec![0.0; m + 1];
    let mut used = vec![false; m + 1];
    for i in 1..=n {
        p[0] = i;
        let mut j0 = 0;
        minv.fill(f64::INFINITY);
        used.fill(false);
        loop {
            used[j0] = true;
            let i0 = p[j0];
            let mut delta = f64::INFINITY;
            let mut j1 = 0;
            for j in 1..=m {
                if !used[j] {
                    let cur = a(i0 - 1, j - 1) - u[i0] - v[j];
                    if cur < minv[j] {
                        minv[j] = cur;
                        way[j] = j0;
                    }
                    if minv[j] < delta {
                        delta = minv[j];
                        j1 = j;
                    }
                }
            }
            for j in 0..=m {
                if used[j] {
                    u[p[j]] += delta;
                    v[j] -= delta;
                } else {
                    minv[j] -= delta;
                }
            }
            j0 = j1;
            if p[j0] == 0 {
                break;
            }
        }
        loop {
            let j1 = way[j0];
            p[j0] = p[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    (1..=m).map(|j| (p[j] > 0).then(|| p[j] - 1)).collect()
}

/// Checks the points and returns the Euclidean distance function over `idx`.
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

/// The optimal assignment under the cost `min(d, c)^p` between the smaller and the larger set.
/// Returns (assignment with rows = the smaller set, whether `x` is the smaller set, distances).
fn cut_assignment<X: AsRef<[f64]>, Y: AsRef<[f64]>>(
    x: &[X],
    y: &[Y],
    idx: &[usize],
    c: f64,
    p: f64,
) -> Result<(Assignment, bool, Vec<f64>)> {
    let x_small = x.len() <= y.len();
    let (ns, nl) = if x_small {
        (x.len(), y.len())
    } else {
        (y.len(), x.len())
    };
    let mut d = vec![0.0; ns * nl];
    let mut cost = vec![0.0; ns * nl];
    for i in 0..ns {
        for j in 0..nl {
            let (a, b) = if x_small {
                (x[i].as_ref(), y[j].as_ref())
            } else {
                (y[i].as_ref(), x[j].as_ref())
            };
            let dij = dist(a, b, idx);
            d[i * nl + j] = dij;
            cost[i * nl + j] = dij.min(c).powf(p);
        }
    }
    Ok((assign(&cost, ns, nl)?, x_small, d))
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
    let (a, _, _) = cut_assignment(x, y, idx, c, p)?;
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
    let (a, _, d) = cut_assignment(x, y, idx, c, p)?;
    let nl = x.len().max(y.len());
    let mut loc = 0.0;
    let mut real = 0usize;
    for (i, j) in a.row_to_col.iter().enumerate() {
        if let Some(j) = j {
            let dij = d[i * nl + j];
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
    let (nt, na) = (targets.len(), agents.len());
    let mut cost = vec![0.0; nt * na];
    for i in 0..nt {
        for j in 0..na {
            cost[i * na + j] = dist(targets[i].as_ref(), agents[j].as_ref(), idx);
        }
    }
    let a = assign(&cost, nt, na)?;
    let mut e = AssignmentError {
        pairs: 0,
        mean_distance: 0.0,
        max_distance: 0.0,
        within_radius: 0,
    };
    for (i, j) in a.row_to_col.iter().enumerate() {
        if let Some(j) = j {
            let d = cost[i * na + j];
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
pub fn count_within<T: AsRef<[f64]>, A: AsRef<[f64]>>(
    targets: &[T],
    agents: &[A],
    idx: &[usize],
    radius: f64,
) -> Result<usize> {
    check_points("target", targets, idx)?;
    check_points("agent", agents, idx)?;
    Ok(targets
        .iter()
        .filter(|t| {
            agents
                .iter()
                .any(|a| dist(t.as_ref(), a.as_ref(), idx) <= radius)
        })
        .count())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn assignment_picks_the_anti_diagonal() {
        let c = [10.0, 1.0, 1.0, 10.0];
        let a = assign(&c, 2, 2).unwrap();
        assert_eq!(a.row_to_col, vec![Some(1), Some(0)]);
        assert_eq!(a.cost, 2.0);
        let tall = [5.0, 1.0, 3.0];
        let a = assign(&tall, 3, 1).unwrap();
        assert_eq!(a.row_to_col, vec![None, Some(0), None]);
        assert!(assign(&[f64::NAN], 1, 1).is_err());
    }
}
