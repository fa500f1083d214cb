//! Minimum-cost transport on a sparse bipartite graph with integer supplies (rows) and demands
//! (columns), total supply at most total demand: successive shortest augmenting paths (Dijkstra on
//! reduced costs, stopped at the first column with demand left) with row potentials `u` and column
//! potentials `v` — the sparse form of the Jonker-Volgenant shortest-path method. With unit supplies
//! and demands it is the assignment problem; larger ones serve the coarse levels of
//! [`super::geometric`].
//!
//! Invariants between calls: every listed pair has a reduced cost `c - u - v >= 0` (up to rounding),
//! pairs carrying flow have 0, `v <= 0`, and a column with demand left has `v = 0` (the optimality
//! condition when columns may keep demand). Pairs can be added at any time; [`Sparse::repair`]
//! restores the invariants by lowering row potentials and returning the flow of pairs no longer
//! tight.
//!
//! A row's pairs not listed yet take part in the search as one heap entry keyed by a lower bound of
//! their reduced distance (`next_lb - u`, as `v <= 0`): when it comes first, the row lists more
//! pairs ([`Expand`]), so a search never runs out of columns while any remain.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// No row / no column.
pub(super) const NONE: u32 = u32::MAX;

/// A heap entry: tentative distance of a column (or, at `j >= ncols`, the unlisted pairs of row
/// `j - ncols`); the smallest distance, then the lowest index, comes first (a fixed tie order).
#[derive(PartialEq)]
struct Item {
    d: f64,
    j: u32,
}

impl Eq for Item {}

impl Ord for Item {
    fn cmp(&self, o: &Self) -> Ordering {
        o.d.total_cmp(&self.d).then_with(|| o.j.cmp(&self.j))
    }
}

impl PartialOrd for Item {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

/// The source of more pairs for a row.
pub(super) trait Expand {
    /// Fills `out` with pairs of row `i` not in `listed` (ascending columns) and returns a lower
    /// bound on `c - v` over the pairs still not listed (infinite: none left).
    fn expand(
        &mut self,
        i: usize,
        listed: &[(u32, f64)],
        v: &[f64],
        out: &mut Vec<(u32, f64)>,
    ) -> f64;
}

/// How an augmentation ended.
pub(super) enum Step {
    /// Flow was sent from the row.
    Done,
    /// Row `i` listed a pair of negative reduced cost: repair it and search again.
    Violated(usize),
    /// The search budget ([`Sparse::budget`]) is spent.
    Budget,
    /// No column with demand is reachable even with every pair listed (cannot happen when the
    /// total demand covers the supply).
    Stuck,
}

/// The solver state: listed pairs per row (ascending column), potentials, and the flow.
pub(super) struct Sparse {
    pub adj: Vec<Vec<(u32, f64)>>,
    pub u: Vec<f64>,
    pub v: Vec<f64>,
    /// Supply left per row, demand left per column.
    pub supply: Vec<u32>,
    demand: Vec<u32>,
    /// Per row: its columns with flow, and the amounts.
    pub rflow: Vec<Vec<(u32, u32)>>,
    /// Per column: its rows with flow.
    cflow: Vec<Vec<u32>>,
    /// Columns may keep demand at the end: they must then keep `v = 0`.
    rect: bool,
    dist: Vec<f64>,
    pred: Vec<u32>,
    /// 0 untouched, 1 reached, 2 settled.
    seen: Vec<u8>,
    touched: Vec<u32>,
    settled: Vec<u32>,
    /// Per row: the distance it was reached at (infinite: not reached) and through which column.
    rlabel: Vec<f64>,
    rpred: Vec<u32>,
    rtouched: Vec<u32>,
    heap: BinaryHeap<Item>,
    /// Per row: a lower bound on `c - v` over the pairs not listed (infinite: none left). Valid
    /// while `v` only decreases; [`Sparse::repair`] logs the columns it raises in `raised`.
    pub next_lb: Vec<f64>,
    /// Columns whose `v` [`Sparse::repair`] raised back to 0.
    pub raised: Vec<u32>,
    fetched: Vec<(u32, f64)>,
    listed: usize,
    /// Heap pops so far, and the most allowed before [`Step::Budget`].
    pub pops: usize,
    pub budget: usize,
}

impl Sparse {
    /// Starts from the column potentials `v` (`<= 0`; `None`: all 0), `u` = each row's smallest
    /// `c - v` over its pairs, and the greedy flow of the rows (in order) to their best column while
    /// it has demand left.
    pub fn new(
        adj: Vec<Vec<(u32, f64)>>,
        supply: Vec<u32>,
        demand: Vec<u32>,
        next_lb: Vec<f64>,
        v: Option<Vec<f64>>,
    ) -> Self {
        let (n, ncols) = (adj.len(), demand.len());
        let total_s: u64 = supply.iter().map(|&s| s as u64).sum();
        let total_d: u64 = demand.iter().map(|&d| d as u64).sum();
        let mut s = Sparse {
            u: vec![0.0; n],
            v: v.unwrap_or_else(|| vec![0.0; ncols]),
            supply,
            demand,
            rflow: vec![Vec::new(); n],
            cflow: vec![Vec::new(); ncols],
            rect: total_d > total_s,
            dist: vec![f64::INFINITY; ncols],
            pred: vec![NONE; ncols],
            seen: vec![0; ncols],
            touched: Vec::new(),
            settled: Vec::new(),
            rlabel: vec![f64::INFINITY; n],
            rpred: vec![NONE; n],
            rtouched: Vec::new(),
            heap: BinaryHeap::new(),
            next_lb,
            raised: Vec::new(),
            fetched: Vec::new(),
            listed: adj.iter().map(Vec::len).sum(),
            pops: 0,
            budget: usize::MAX,
            adj,
        };
        for i in 0..n {
            let mut best: Option<(u32, f64)> = None;
            for &(j, c) in &s.adj[i] {
                let r = c - s.v[j as usize];
                if best.is_none_or(|b| r < b.1) {
                    best = Some((j, r));
                }
            }
            if let Some((j, r)) = best {
                s.u[i] = r;
                let f = s.supply[i].min(s.demand[j as usize]);
                if f > 0 {
                    s.add_flow(i, j, f);
                    s.supply[i] -= f;
                    s.demand[j as usize] -= f;
                }
            }
        }
        s
    }

    /// Total number of listed pairs.
    pub fn pairs_listed(&self) -> usize {
        self.listed
    }

    /// Adds `f` to the flow of pair `(i, j)` (supplies and demands are the caller's).
    fn add_flow(&mut self, i: usize, j: u32, f: u32) {
        match self.rflow[i].iter_mut().find(|e| e.0 == j) {
            Some(e) => e.1 += f,
            None => {
                self.rflow[i].push((j, f));
                self.cflow[j as usize].push(i as u32);
            }
        }
    }

    /// Takes `f` off the flow of pair `(i, j)` (supplies and demands are the caller's).
    fn sub_flow(&mut self, i: usize, j: u32, f: u32) {
        let t = self.rflow[i]
            .iter()
            .position(|e| e.0 == j)
            .expect("flow on the path");
        self.rflow[i][t].1 -= f;
        if self.rflow[i][t].1 == 0 {
            self.rflow[i].remove(t);
            let c = &mut self.cflow[j as usize];
            let k = c.iter().position(|&r| r == i as u32).expect("column flow");
            c.remove(k);
        }
    }

    fn relax(&mut self, i: usize, base: f64) {
        let ui = self.u[i];
        for t in 0..self.adj[i].len() {
            let (j, c) = self.adj[i][t];
            let ju = j as usize;
            if self.seen[ju] == 2 {
                continue;
            }
            let nd = base + (c - ui - self.v[ju]);
            if nd < self.dist[ju] {
                if self.seen[ju] == 0 {
                    self.seen[ju] = 1;
                    self.touched.push(j);
                }
                self.dist[ju] = nd;
                self.pred[ju] = i as u32;
                self.heap.push(Item { d: nd, j });
            }
        }
    }

    /// Reaches row `i` at distance `base`: relaxes its listed pairs and queues its unlisted ones.
    fn visit(&mut self, i: usize, base: f64) {
        self.rlabel[i] = base;
        self.rtouched.push(i as u32);
        self.relax(i, base);
        self.queue_rest(i, base);
    }

    fn queue_rest(&mut self, i: usize, base: f64) {
        let lb = self.next_lb[i];
        if lb.is_finite() {
            let d = base + (lb - self.u[i]).max(0.0);
            self.heap.push(Item {
                d,
                j: (self.v.len() + i) as u32,
            });
        }
    }

    fn reset(&mut self) {
        for &j in &self.touched {
            self.dist[j as usize] = f64::INFINITY;
            self.seen[j as usize] = 0;
        }
        for &i in &self.rtouched {
            self.rlabel[i as usize] = f64::INFINITY;
        }
        self.touched.clear();
        self.rtouched.clear();
        self.settled.clear();
        self.heap.clear();
    }

    /// Sends flow from row `s` (with supply left) along a shortest path to a column with demand
    /// left, listing more pairs through `expand` when a row's unlisted pairs may come next.
    pub fn augment(&mut self, s: usize, expand: &mut impl Expand) -> Step {
        let ncols = self.v.len();
        self.visit(s, 0.0);
        self.rpred[s] = NONE;
        let (sink, dmax) = loop {
            if self.pops >= self.budget {
                self.reset();
                return Step::Budget;
            }
            let Some(Item { d, j }) = self.heap.pop() else {
                self.reset();
                return Step::Stuck;
            };
            self.pops += 1;
            let ju = j as usize;
            if ju >= ncols {
                // Row i's pairs not listed may come next: list more.
                let i = ju - ncols;
                let base = self.rlabel[i];
                let mut got = std::mem::take(&mut self.fetched);
                got.clear();
                self.next_lb[i] = expand.expand(i, &self.adj[i], &self.v, &mut got);
                let ui = self.u[i];
                let adj = &self.adj[i];
                got.retain(|e| adj.binary_search_by_key(&e.0, |a| a.0).is_err());
                let violated = got.iter().any(|&(j, c)| c - ui - self.v[j as usize] < 0.0);
                self.add_pairs(i, &got);
                self.fetched = got;
                if violated {
                    self.reset();
                    return Step::Violated(i);
                }
                // The merged list: the old pairs cannot improve on their labels.
                self.relax(i, base);
                self.queue_rest(i, base);
                continue;
            }
            if self.seen[ju] == 2 || d > self.dist[ju] {
                continue;
            }
            self.seen[ju] = 2;
            self.settled.push(j);
            if self.demand[ju] > 0 {
                break (ju, d);
            }
            for t in 0..self.cflow[ju].len() {
                let i = self.cflow[ju][t] as usize;
                if self.rlabel[i] == f64::INFINITY {
                    self.rpred[i] = j;
                    self.visit(i, d);
                }
            }
        };
        // Potentials: every pair of the tree stays tight, every other pair non-negative.
        for &i in &self.rtouched {
            let i = i as usize;
            self.u[i] += dmax - self.rlabel[i];
        }
        for &j in &self.settled {
            let ju = j as usize;
            self.v[ju] -= dmax - self.dist[ju];
        }
        // The bottleneck, then the flow along the path.
        let mut amount = self.supply[s].min(self.demand[sink]);
        let mut j = sink;
        loop {
            let i = self.pred[j] as usize;
            if i == s {
                break;
            }
            let back = self.rpred[i];
            let f = self.rflow[i]
                .iter()
                .find(|e| e.0 == back)
                .map_or(0, |e| e.1);
            amount = amount.min(f);
            j = back as usize;
        }
        let mut j = sink;
        loop {
            let i = self.pred[j] as usize;
            self.add_flow(i, j as u32, amount);
            if i == s {
                break;
            }
            let back = self.rpred[i];
            self.sub_flow(i, back, amount);
            j = back as usize;
        }
        self.supply[s] -= amount;
        self.demand[sink] -= amount;
        self.reset();
        Step::Done
    }

    /// Merges `new` (ascending columns) into row `i`'s pairs; returns how many were not listed.
    pub fn add_pairs(&mut self, i: usize, new: &[(u32, f64)]) -> usize {
        let old = std::mem::take(&mut self.adj[i]);
        let mut out = Vec::with_capacity(old.len() + new.len());
        let (mut a, mut b) = (0, 0);
        while a < old.len() || b < new.len() {
            if b == new.len() || (a < old.len() && old[a].0 <= new[b].0) {
                if b < new.len() && old[a].0 == new[b].0 {
                    b += 1;
                }
                out.push(old[a]);
                a += 1;
            } else {
                out.push(new[b]);
                b += 1;
            }
        }
        let added = out.len() - old.len();
        self.adj[i] = out;
        self.listed += added;
        added
    }

    /// Lowers `u[i]` to the largest feasible value if a listed pair violates it; returns the flow
    /// of its pairs that are then no longer tight.
    fn fix_row(&mut self, i: usize, freed: &mut Vec<u32>) {
        let mut best = f64::INFINITY;
        for &(j, c) in &self.adj[i] {
            best = best.min(c - self.v[j as usize]);
        }
        if !(best < self.u[i]) {
            return;
        }
        self.u[i] = best;
        let loose: Vec<(u32, u32)> = self.rflow[i]
            .iter()
            .copied()
            .filter(|&(j, _)| {
                let c = self.adj[i][self.adj[i]
                    .binary_search_by_key(&j, |e| e.0)
                    .expect("flow on a listed pair")]
                .1;
                c - self.v[j as usize] > best
            })
            .collect();
        for (j, f) in loose {
            self.sub_flow(i, j, f);
            self.supply[i] += f;
            self.demand[j as usize] += f;
            freed.push(j);
        }
    }

    /// Restores the invariants after pairs were added to `rows`.
    pub fn repair(&mut self, rows: &[u32]) {
        let mut freed = Vec::new();
        for &i in rows {
            self.fix_row(i as usize, &mut freed);
        }
        if !self.rect || freed.is_empty() {
            return;
        }
        // A column with demand left must return to v = 0; that can violate other rows' pairs.
        let ncols = self.v.len();
        let mut start = vec![0u32; ncols + 1];
        for l in &self.adj {
            for &(j, _) in l {
                start[j as usize + 1] += 1;
            }
        }
        for j in 0..ncols {
            start[j + 1] += start[j];
        }
        let mut fill = start.clone();
        let mut rows_of = vec![0u32; start[ncols] as usize];
        for (i, l) in self.adj.iter().enumerate() {
            for &(j, _) in l {
                rows_of[fill[j as usize] as usize] = i as u32;
                fill[j as usize] += 1;
            }
        }
        while let Some(j) = freed.pop() {
            let ju = j as usize;
            if self.demand[ju] == 0 || self.v[ju] >= 0.0 {
                continue;
            }
            self.v[ju] = 0.0;
            self.raised.push(j);
            for t in start[ju]..start[ju + 1] {
                let i = rows_of[t as usize] as usize;
                self.fix_row(i, &mut freed);
            }
        }
    }
}
