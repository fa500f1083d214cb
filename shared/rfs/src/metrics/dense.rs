//! Dense optimal assignment of a cost matrix: the Hungarian method (the reference for
//! [`super::assign_points`], and its fallback when a sparse problem turns out dense).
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
    hungarian_duals(a, n, m).0
}

/// [`hungarian`] with its optimal potentials `u` (rows) and `v` (columns): `a - u - v >= 0`, zero
/// on the assigned pairs, `v <= 0` and zero on the columns left over.
pub(super) fn hungarian_duals(
    a: impl Fn(usize, usize) -> f64,
    n: usize,
    m: usize,
) -> (Vec<Option<usize>>, Vec<f64>, Vec<f64>) {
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
    (
        (1..=m).map(|j| (p[j] > 0).then(|| p[j] - 1)).collect(),
        u[1..].to_vec(),
        v[1..].to_vec(),
    )
}
