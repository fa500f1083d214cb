//! Optimal assignment between two point sets under a cost that grows with their Euclidean distance:
//! nearest-neighbour candidate pairs from a bucket grid, a sparse shortest-augmenting-path solve
//! (started, for hard balanced problems, from the potentials of an aggregated coarser level), and a
//! dual check of every other pair through the grid (see the [module documentation](super)).

use super::dense::hungarian_duals;
use super::grid::{Coords, Event, Grid, d2};
use super::sparse::{Expand, NONE, Sparse, Step};
use super::{check_cp, check_points};
use crate::error::{Result, RfsError};

/// The cost of pairing two points, a non-decreasing function of their Euclidean distance `d`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PointCost {
    /// `d`.
    Distance,
    /// `d^2`.
    SquaredDistance,
    /// `min(d, c)^p` (OSPA, GOSPA): pairs at `d >= c` all cost `c^p`, as if left unpaired.
    CutOff {
        /// Cut-off distance, `> 0`.
        c: f64,
        /// Order, `>= 1`.
        p: f64,
    },
}

/// Tuning of [`assign_points_with`]; the defaults suit points of similar density in both sets.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AssignOptions {
    /// Nearest neighbours listed per point at the start (at least 1).
    pub initial_k: usize,
    /// Solve densely (the Hungarian method) once the listed pairs exceed this fraction of all
    /// pairs; `f64::INFINITY` never does.
    pub dense_above: f64,
    /// Balanced problems (equal total weight on both sides, no cut-off) with at least this many
    /// points on each side may start from the potentials of an aggregated coarser level (default
    /// 256; `usize::MAX`: never).
    pub multiscale_from: usize,
    /// Heap pops per point a cold start may spend before the coarser level is solved instead
    /// (default 16; 0: go to the coarser level at once).
    pub cold_pops: usize,
}

impl Default for AssignOptions {
    fn default() -> Self {
        Self {
            initial_k: 8,
            dense_above: 0.25,
            multiscale_from: 256,
            cold_pops: 16,
        }
    }
}

/// How a solve went (deterministic: a function of the input only).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct AssignStats {
    /// Candidate pairs listed at the end.
    pub pairs: usize,
    /// Dual checks run (the last one found no violated pair).
    pub checks: usize,
    /// Pairs the dual checks added.
    pub added: usize,
    /// Times a row listed more pairs (its best in reduced cost) during a search.
    pub enlarged: usize,
    /// Solved by the dense fallback.
    pub dense: bool,
    /// Coarser (aggregated) levels solved first for their potentials.
    pub levels: usize,
}

/// An optimal assignment of two point sets.
#[derive(Debug, Clone, PartialEq)]
pub struct PointAssignment {
    /// The optimal total: the pair costs plus, under [`PointCost::CutOff`], `c^p` for each point of
    /// the smaller set without a partner; summed over the smaller set (`a` on a tie) in index order.
    pub cost: f64,
    /// For each point of `a`, its partner in `b`. Under [`PointCost::CutOff`] only pairs closer than
    /// `c` are reported.
    pub a_to_b: Vec<Option<usize>>,
    /// The same pairs from `b`.
    pub b_to_a: Vec<Option<usize>>,
    /// Solver statistics.
    pub stats: AssignStats,
}

/// The cost of a pair from its squared distance, as the dense code computes it.
#[derive(Clone, Copy)]
enum Kind {
    Dist,
    Sq,
    Cut { c: f64, p: f64, cp: f64 },
}

impl Kind {
    /// The cost of a listed pair; `None` when cut off (`d >= c`: the unpaired cost `c^p` is cheaper).
    #[inline]
    fn pair(self, dd: f64) -> Option<f64> {
        match self {
            Kind::Dist => Some(dd.sqrt()),
            Kind::Sq => Some(dd),
            Kind::Cut { c, p, .. } => {
                let d = dd.sqrt();
                (d < c).then(|| d.powf(p))
            }
        }
    }
    /// The full dense cost `min(d, c)^p` etc.
    fn full(self, dd: f64) -> f64 {
        match self {
            Kind::Cut { c, p, .. } => dd.sqrt().min(c).powf(p),
            _ => self.pair(dd).unwrap_or(0.0),
        }
    }
    /// A lower bound on the cost of a listed pair at distance `>= lb`.
    fn lower(self, lb: f64) -> f64 {
        match self {
            Kind::Dist => lb,
            Kind::Sq => lb * lb,
            Kind::Cut { c, p, .. } => {
                if lb >= c {
                    f64::INFINITY
                } else {
                    lb.powf(p)
                }
            }
        }
    }
    /// Pairs are listed only closer than this.
    fn limit(self) -> f64 {
        match self {
            Kind::Cut { c, .. } => c,
            _ => f64::INFINITY,
        }
    }
}

/// The optimal one-to-one assignment between the points `a` and `b` (coordinates `idx` of each)
/// under `cost`: `min(|a|, |b|)` pairs (fewer under a cut-off), minimising the total.
///
/// Exact, with the same optimum as the Hungarian method ([`super::assign`]) on the full cost
/// matrix; see the [module documentation](super) for the method and how optimality is verified.
/// Deterministic: the same input gives the same assignment. Errors on non-finite coordinates,
/// indices beyond a point's dimension, a bad `c` or `p`, or coordinates so large that costs overflow.
pub fn assign_points<A: AsRef<[f64]>, B: AsRef<[f64]>>(
    a: &[A],
    b: &[B],
    idx: &[usize],
    cost: PointCost,
) -> Result<PointAssignment> {
    assign_points_with(a, b, idx, cost, &AssignOptions::default())
}

/// [`assign_points`] with explicit [`AssignOptions`] (the result is optimal whatever the options).
pub fn assign_points_with<A: AsRef<[f64]>, B: AsRef<[f64]>>(
    a: &[A],
    b: &[B],
    idx: &[usize],
    cost: PointCost,
    opts: &AssignOptions,
) -> Result<PointAssignment> {
    let kind = match cost {
        PointCost::Distance => Kind::Dist,
        PointCost::SquaredDistance => Kind::Sq,
        PointCost::CutOff { c, p } => {
            check_cp(c, p)?;
            Kind::Cut {
                c,
                p,
                cp: c.powf(p),
            }
        }
    };
    if !(opts.initial_k >= 1 && opts.dense_above >= 0.0) {
        return Err(RfsError::invalid(
            "assignment options",
            "initial_k must be at least 1 and dense_above non-negative",
        ));
    }
    check_points("point of the first set", a, idx)?;
    check_points("point of the second set", b, idx)?;
    let ca = Coords::new(a, idx);
    let cb = Coords::new(b, idx);
    let a_rows = a.len() <= b.len();
    let (rows, cols) = if a_rows { (&ca, &cb) } else { (&cb, &ca) };
    let mut stats = AssignStats::default();
    let r2c = if rows.n == 0 {
        Vec::new()
    } else {
        check_range(&ca, &cb, kind)?;
        solve(rows, cols, kind, opts, &mut stats)?
    };
    let mut total = Vec::with_capacity(rows.n);
    for (i, &j) in r2c.iter().enumerate() {
        total.push(match (j, kind) {
            (NONE, Kind::Cut { cp, .. }) => cp,
            (NONE, _) => 0.0,
            (j, _) => kind.full(d2(rows.pt(i), cols.pt(j as usize))),
        });
    }
    let mut a_to_b = vec![None; a.len()];
    let mut b_to_a = vec![None; b.len()];
    for (i, &j) in r2c.iter().enumerate() {
        if j != NONE {
            let (ia, ib) = if a_rows {
                (i, j as usize)
            } else {
                (j as usize, i)
            };
            a_to_b[ia] = Some(ib);
            b_to_a[ib] = Some(ia);
        }
    }
    Ok(PointAssignment {
        cost: total.into_iter().sum(),
        a_to_b,
        b_to_a,
        stats,
    })
}

/// Rejects coordinates whose pair costs (or sums of `n` of them, as the potentials hold) overflow.
fn check_range(a: &Coords, b: &Coords, kind: Kind) -> Result<()> {
    let mut diag2 = 0.0;
    for k in 0..a.d {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for p in [a, b] {
            for i in 0..p.n {
                lo = lo.min(p.x[i * p.d + k]);
                hi = hi.max(p.x[i * p.d + k]);
            }
        }
        diag2 += (hi - lo) * (hi - lo);
    }
    let worst = match kind {
        Kind::Dist => diag2.sqrt(),
        Kind::Sq => diag2,
        Kind::Cut { cp, .. } => cp,
    };
    if (worst * 4.0 * (a.n + b.n + 2) as f64).is_finite() {
        Ok(())
    } else {
        Err(RfsError::invalid(
            "assignment",
            "coordinates (or c^p) so large that the pair costs overflow",
        ))
    }
}

/// Lists pairs for the solver: first each row's nearest neighbours, then (when a search or the
/// dual check needs them) the pairs of smallest `c - v`, found through the grid.
struct Lister<'a> {
    fine: &'a Grid,
    coarse: &'a Grid,
    rows: &'a Coords,
    cols: &'a Coords,
    kind: Kind,
    /// Per cell: an upper bound on `v` over its columns (exact after each scan; `v` only decreases
    /// between repairs).
    vcell: Vec<f64>,
    /// Pairs listed per expansion.
    step: usize,
    expansions: usize,
    top: Vec<(f64, u32, f64)>,
}

impl Lister<'_> {
    /// The `k` nearest columns of row `i` (closer than the cut-off) by column, and a lower bound on
    /// the cost of every other pair (infinite when there is none).
    fn nearest(&self, i: usize, k: usize, buf: &mut Vec<(f64, u32)>) -> (Vec<(u32, f64)>, f64) {
        let kind = self.kind;
        let q = self.rows.pt(i);
        self.fine.knn(
            self.cols,
            q,
            k,
            kind.limit(),
            |dd| kind.pair(dd).is_some(),
            buf,
        );
        let mut out: Vec<(u32, f64)> = buf
            .iter()
            .filter_map(|&(dd, j)| kind.pair(dd).map(|c| (j, c)))
            .collect();
        let next = if buf.len() < k || k >= self.cols.n {
            f64::INFINITY
        } else {
            out[k - 1].1
        };
        out.sort_unstable_by_key(|e| e.0);
        (out, next)
    }

    /// Into `self.top`: the pairs of row `i` not in `listed` with the smallest `c - v` (at most
    /// `t`, only those below `cap`), ascending. Returns a lower bound on `c - v` over the other
    /// pairs not listed (`cap` when fewer than `t` were found).
    fn best(&mut self, i: usize, listed: &[(u32, f64)], v: &[f64], t: usize, cap: f64) -> f64 {
        let Lister {
            coarse: grid,
            rows,
            cols,
            kind,
            vcell,
            top,
            ..
        } = self;
        let (grid, kind) = (*grid, *kind);
        let q = rows.pt(i);
        top.clear();
        let bound = |top: &Vec<(f64, u32, f64)>| if top.len() >= t { top[t - 1].0 } else { cap };
        grid.search(q, &mut |e| match e {
            Event::Cell(c, lb) => {
                if !(kind.lower(lb) - vcell[c as usize] < bound(top)) {
                    return false;
                }
                let mut vmax = f64::NEG_INFINITY;
                for &j in grid.items(c) {
                    let vj = v[j as usize];
                    vmax = vmax.max(vj);
                    if let Some(cost) = kind.pair(d2(q, cols.pt(j as usize))) {
                        let red = cost - vj;
                        if red < bound(top) && listed.binary_search_by_key(&j, |e| e.0).is_err() {
                            let pos = top.partition_point(|e| e.0 < red || (e.0 == red && e.1 < j));
                            top.insert(pos, (red, j, cost));
                            top.truncate(t);
                        }
                    }
                }
                vcell[c as usize] = vmax;
                false
            }
            // Unvisited pairs cost at least lower(b), and v <= 0.
            Event::Ring(b) => !(kind.lower(b) < bound(top)),
        });
        bound(top)
    }

    /// Every pair not listed whose reduced cost `c - u - v` is negative, by row then grid order.
    /// A row is skipped when its bound on `c - v` over the unlisted pairs is at least `u`.
    fn violations(&mut self, sp: &Sparse) -> Vec<(u32, u32, f64)> {
        let mut out = Vec::new();
        for i in 0..self.rows.n {
            let ui = sp.u[i];
            if !(sp.next_lb[i] < ui) {
                continue;
            }
            self.best(i, &sp.adj[i], &sp.v, usize::MAX, ui);
            for &(_, j, cost) in &self.top {
                if cost - ui - sp.v[j as usize] < 0.0 {
                    out.push((i as u32, j, cost));
                }
            }
        }
        out
    }
}

impl Expand for Lister<'_> {
    fn expand(
        &mut self,
        i: usize,
        listed: &[(u32, f64)],
        v: &[f64],
        out: &mut Vec<(u32, f64)>,
    ) -> f64 {
        self.expansions += 1;
        let b = self.best(i, listed, v, self.step, f64::INFINITY);
        out.clear();
        out.extend(self.top.iter().map(|&(_, j, c)| (j, c)));
        out.sort_unstable_by_key(|e| e.0);
        b
    }
}

/// Points per cell when aggregating a level into the next coarser one.
const AGGREGATE: f64 = 4.0;
/// Points per cell of the grid for nearest neighbours, and of the grid for reduced-cost searches
/// (coarser: the pairs of smallest `c - v` may lie far away, along the transport).
const FINE: f64 = 2.0;
const COARSE: f64 = 16.0;

/// A solved level: each row's flows, and the potentials.
struct Solved {
    rflow: Vec<Vec<(u32, u32)>>,
    u: Vec<f64>,
    v: Vec<f64>,
}

/// Row `i`'s column (`NONE`: unpaired) for rows no more numerous than columns.
fn solve(
    rows: &Coords,
    cols: &Coords,
    kind: Kind,
    opts: &AssignOptions,
    stats: &mut AssignStats,
) -> Result<Vec<u32>> {
    let (n, m) = (rows.n, cols.n);
    if n > u32::MAX as usize / 4 || m > u32::MAX as usize / 4 {
        return Err(RfsError::invalid("assignment", "too many points"));
    }
    let s = solve_level(
        rows,
        &vec![1; n],
        cols,
        &vec![1; m],
        kind,
        opts,
        stats,
        true,
    )?;
    Ok(s.rflow
        .iter()
        .map(|f| match f.first() {
            Some(&(j, _)) if (j as usize) < m => j,
            _ => NONE,
        })
        .collect())
}

/// Points and weights of the next coarser level: one point per occupied cell of a grid with about
/// [`AGGREGATE`] points per cell, at the weighted centroid, carrying the summed weight.
fn aggregate(p: &Coords, w: &[u32]) -> (Coords, Vec<u32>) {
    let grid = Grid::new(p, AGGREGATE);
    let mut x = Vec::with_capacity(grid.cells() * p.d);
    let mut cw = Vec::with_capacity(grid.cells());
    for c in 0..grid.cells() {
        let items = grid.items(c as u32);
        let total: u64 = items.iter().map(|&i| w[i as usize] as u64).sum();
        for k in 0..p.d {
            let s: f64 = items
                .iter()
                .map(|&i| w[i as usize] as f64 * p.pt(i as usize)[k])
                .sum();
            x.push(s / total as f64);
        }
        cw.push(total as u32);
    }
    (
        Coords {
            n: grid.cells(),
            d: p.d,
            x,
        },
        cw,
    )
}

/// Initial column potentials from the coarser level: each column takes the smallest `c - U`
/// over the coarse rows sending flow to its four nearest coarse columns (a local c-transform of the
/// coarse row potentials `U`), shifted so that the largest is 0. `None` when aggregation does not
/// shrink the problem.
#[allow(clippy::too_many_arguments)]
fn warm_potentials(
    rows: &Coords,
    rw: &[u32],
    cols: &Coords,
    cw: &[u32],
    kind: Kind,
    opts: &AssignOptions,
    stats: &mut AssignStats,
) -> Result<Option<Vec<f64>>> {
    let (cr, crw) = aggregate(rows, rw);
    let (cc, ccw) = aggregate(cols, cw);
    if 10 * cr.n > 7 * rows.n || 10 * cc.n > 7 * cols.n {
        return Ok(None);
    }
    stats.levels += 1;
    let sub = solve_level(
        &cr,
        &crw,
        &cc,
        &ccw,
        kind,
        opts,
        &mut AssignStats::default(),
        false,
    )?;
    let mut into: Vec<Vec<u32>> = vec![Vec::new(); cc.n];
    for (i, f) in sub.rflow.iter().enumerate() {
        for &(j, _) in f {
            into[j as usize].push(i as u32);
        }
    }
    let grid = Grid::new(&cc, FINE);
    let mut buf = Vec::new();
    let mut v = Vec::with_capacity(cols.n);
    for j in 0..cols.n {
        let q = cols.pt(j);
        grid.knn(&cc, q, 4, f64::INFINITY, |_| true, &mut buf);
        let mut best = f64::INFINITY;
        for &(_, cj) in &buf {
            for &i in &into[cj as usize] {
                let i = i as usize;
                best = best.min(kind.full(d2(cr.pt(i), q)) - sub.u[i]);
            }
        }
        if best == f64::INFINITY {
            best = buf.first().map_or(0.0, |&(_, cj)| sub.v[cj as usize]);
        }
        v.push(best);
    }
    let top = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    v.iter_mut().for_each(|x| *x -= top);
    Ok(Some(v))
}

/// Solves one level: a cold start first (within [`AssignOptions::cold_pops`] when a coarser level
/// could help),
/// else from the coarser level's potentials. `exact`: the caller's own problem (unit weights; may
/// fall back to the dense method), not a coarse level.
#[allow(clippy::too_many_arguments)]
fn solve_level(
    rows: &Coords,
    rw: &[u32],
    cols: &Coords,
    cw: &[u32],
    kind: Kind,
    opts: &AssignOptions,
    stats: &mut AssignStats,
    exact: bool,
) -> Result<Solved> {
    let balanced =
        rw.iter().map(|&w| w as u64).sum::<u64>() == cw.iter().map(|&w| w as u64).sum::<u64>();
    let can_warm = !matches!(kind, Kind::Cut { .. })
        && balanced
        && rows.n >= opts.multiscale_from
        && cols.n >= opts.multiscale_from;
    let budget = if can_warm {
        opts.cold_pops.saturating_mul(rows.n + 256)
    } else {
        usize::MAX
    };
    if budget > 0
        && let Some(s) = attempt(rows, rw, cols, cw, kind, opts, stats, None, budget, exact)?
    {
        return Ok(s);
    }
    let warm = warm_potentials(rows, rw, cols, cw, kind, opts, stats)?;
    *stats = AssignStats {
        levels: stats.levels,
        ..AssignStats::default()
    };
    match attempt(
        rows,
        rw,
        cols,
        cw,
        kind,
        opts,
        stats,
        warm,
        usize::MAX,
        exact,
    )? {
        Some(s) => Ok(s),
        None => Err(RfsError::invalid(
            "assignment",
            "internal error: a search without budget ran out of it",
        )),
    }
}

/// One solve from the potentials `warm` (`None`: zero); `None` when `budget` heap pops do not
/// suffice.
#[allow(clippy::too_many_arguments)]
fn attempt(
    rows: &Coords,
    rw: &[u32],
    cols: &Coords,
    cw: &[u32],
    kind: Kind,
    opts: &AssignOptions,
    stats: &mut AssignStats,
    warm: Option<Vec<f64>>,
    budget: usize,
    exact: bool,
) -> Result<Option<Solved>> {
    let (n, m) = (rows.n, cols.n);
    // Under a cut-off each row also has its own "unpaired" column m + i at cost c^p.
    let dummy = match kind {
        Kind::Cut { cp, .. } => Some(cp),
        _ => None,
    };
    let fine = Grid::new(cols, FINE);
    let coarse = Grid::new(cols, COARSE);
    let vcell = (0..coarse.cells())
        .map(|c| match &warm {
            Some(v) => coarse
                .items(c as u32)
                .iter()
                .fold(f64::NEG_INFINITY, |a, &j| a.max(v[j as usize])),
            None => 0.0,
        })
        .collect();
    let mut lister = Lister {
        fine: &fine,
        coarse: &coarse,
        rows,
        cols,
        kind,
        vcell,
        step: opts.initial_k,
        expansions: 0,
        top: Vec::new(),
    };
    let k0 = opts.initial_k.min(m);
    let mut buf = Vec::new();
    let mut adj = Vec::with_capacity(n);
    let mut cost_lb = Vec::with_capacity(n);
    let mut next_lb = Vec::with_capacity(n);
    for i in 0..n {
        let (mut l, lb) = lister.nearest(i, k0, &mut buf);
        cost_lb.push(lb);
        match &warm {
            // The pairs of smallest c - v; nearest neighbours bound only the cost.
            Some(v) => {
                let b = lister.best(i, &[], v, k0, f64::INFINITY);
                l = lister.top.iter().map(|&(_, j, c)| (j, c)).collect();
                l.sort_unstable_by_key(|e| e.0);
                next_lb.push(b);
            }
            None => next_lb.push(lb),
        }
        if let Some(cp) = dummy {
            l.push(((m + i) as u32, cp));
        }
        adj.push(l);
    }
    let mut demand = cw.to_vec();
    if dummy.is_some() {
        demand.extend(std::iter::repeat_n(1, n));
    }
    let mut sp = Sparse::new(adj, rw.to_vec(), demand, next_lb, warm);
    sp.budget = budget;
    let dense_limit = if exact {
        opts.dense_above * n as f64 * m as f64
    } else {
        f64::INFINITY
    };
    let mut too_many = false;
    'solve: loop {
        // Send every row's supply.
        let mut s = 0;
        while s < n {
            if sp.supply[s] == 0 {
                s += 1;
                continue;
            }
            match sp.augment(s, &mut lister) {
                Step::Done => {}
                Step::Violated(i) => repair(&mut sp, &mut lister, &cost_lb, &[i as u32], m),
                Step::Budget => return Ok(None),
                Step::Stuck => {
                    return Err(RfsError::invalid(
                        "assignment",
                        "internal error: no augmenting path on the complete graph",
                    ));
                }
            }
            if sp.pairs_listed() as f64 > dense_limit {
                too_many = true;
                break 'solve;
            }
        }
        if sp.supply.iter().any(|&s| s > 0) {
            continue; // A repair returned the flow of a row already passed.
        }
        // Dual check of the pairs not listed.
        stats.checks += 1;
        let viol = lister.violations(&sp);
        if viol.is_empty() {
            break;
        }
        stats.added += viol.len();
        let mut touched = Vec::new();
        let mut t = 0;
        while t < viol.len() {
            let i = viol[t].0;
            let mut l: Vec<(u32, f64)> = Vec::new();
            while t < viol.len() && viol[t].0 == i {
                l.push((viol[t].1, viol[t].2));
                t += 1;
            }
            l.sort_unstable_by_key(|e| e.0);
            sp.add_pairs(i as usize, &l);
            touched.push(i);
        }
        repair(&mut sp, &mut lister, &cost_lb, &touched, m);
    }
    stats.enlarged += lister.expansions;
    stats.pairs = sp.pairs_listed();
    stats.dense = too_many;
    if too_many {
        return Ok(Some(dense(rows, cols, kind)));
    }
    Ok(Some(Solved {
        rflow: sp.rflow,
        u: sp.u,
        v: sp.v,
    }))
}

/// [`Sparse::repair`], then the bounds that a raised `v` invalidates: the cells' `v` bounds and
/// the rows' bounds on `c - v` (back to the cost bound of their nearest neighbours, valid for any
/// `v <= 0`).
fn repair(sp: &mut Sparse, lister: &mut Lister, cost_lb: &[f64], rows: &[u32], m: usize) {
    sp.repair(rows);
    if sp.raised.is_empty() {
        return;
    }
    for j in std::mem::take(&mut sp.raised) {
        if (j as usize) < m {
            let c = lister.coarse.cell_of_point(j) as usize;
            lister.vcell[c] = lister.vcell[c].max(0.0);
        }
    }
    for (b, &c) in sp.next_lb.iter_mut().zip(cost_lb) {
        *b = b.min(c);
    }
}

/// The dense fallback for unit weights: the Hungarian method on the full costs (computed on the
/// fly above 4M pairs).
fn dense(rows: &Coords, cols: &Coords, kind: Kind) -> Solved {
    let (n, m) = (rows.n, cols.n);
    let (p, u, v) = if n * m <= 1 << 22 {
        let mut c = vec![0.0; n * m];
        for i in 0..n {
            for j in 0..m {
                c[i * m + j] = kind.full(d2(rows.pt(i), cols.pt(j)));
            }
        }
        hungarian_duals(|i, j| c[i * m + j], n, m)
    } else {
        hungarian_duals(|i, j| kind.full(d2(rows.pt(i), cols.pt(j))), n, m)
    };
    let mut rflow = vec![Vec::new(); n];
    for (j, i) in p.iter().enumerate() {
        if let Some(i) = *i
            && kind.pair(d2(rows.pt(i), cols.pt(j))).is_some()
        {
            rflow[i].push((j as u32, 1));
        }
    }
    Solved { rflow, u, v }
}
