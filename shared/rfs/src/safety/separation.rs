//! Separation between agents: the closest pair at an instant, the pairs closer than a radius, and
//! the closest approach during a step under the model's zero-order hold (positions exact at
//! sub-steps, straight between them). A bucket grid finds the neighbours, so each is O(N) for a
//! swarm of bounded density. Every reduction is a minimum under a total order (distance, then the
//! pair, then the time), so the result does not depend on the number of threads.

use crate::dynamics::LinearModel;
use crate::metrics::grid::{Coords, Event, Grid};
use rayon::prelude::*;
use std::cmp::Ordering;

/// The closest pair found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Closest {
    /// Their distance.
    pub distance: f64,
    /// The pair, `i < j` (indices of the points).
    pub i: usize,
    /// The pair's second index.
    pub j: usize,
    /// When, as a fraction of the step (0 for an instant).
    pub at: f64,
}

impl Closest {
    fn order(&self, o: &Closest) -> Ordering {
        self.distance
            .total_cmp(&o.distance)
            .then(self.i.cmp(&o.i))
            .then(self.j.cmp(&o.j))
            .then(self.at.total_cmp(&o.at))
    }

    /// The smaller of two (by distance, then pair, then time).
    pub fn min(a: Option<Closest>, b: Option<Closest>) -> Option<Closest> {
        match (a, b) {
            (Some(a), Some(b)) => Some(if b.order(&a).is_lt() { b } else { a }),
            (a, None) => a,
            (None, b) => b,
        }
    }
}

/// The grid of `n` points of `d` coordinates each (row-major `pos`, finite).
fn grid_of(pos: &[f64], d: usize) -> (Coords, Grid) {
    let c = Coords {
        n: pos.len() / d.max(1),
        d,
        x: pos.to_vec(),
    };
    let g = Grid::new(&c, 2.0);
    (c, g)
}

#[doc(hidden)] // not API: public for the unit tests
pub fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

/// The closest pair of the points `pos` (`d` coordinates each, row-major, finite); `None` for
/// fewer than two points.
pub fn closest_pair(pos: &[f64], d: usize) -> Option<Closest> {
    let n = pos.len() / d.max(1);
    if n < 2 || d == 0 {
        return None;
    }
    let (c, g) = grid_of(pos, d);
    // An upper bound on the closest pair: the closest of neighbours in the order of the first
    // coordinate. No point searches beyond it, so a far outlier stops after a ring or two instead
    // of walking every empty ring out to the swarm.
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| c.pt(a)[0].total_cmp(&c.pt(b)[0]).then(a.cmp(&b)));
    let ub = order
        .windows(2)
        .map(|w| dist(c.pt(w[0]), c.pt(w[1])))
        .fold(f64::INFINITY, f64::min);
    (0..n)
        .into_par_iter()
        .map(|i| {
            let q = c.pt(i);
            let mut best: Option<Closest> = None;
            let limit = |best: &Option<Closest>| best.map_or(ub, |b| b.distance.min(ub));
            g.search(q, &mut |e| match e {
                Event::Cell(cell, lb) => {
                    if lb > limit(&best) {
                        return false;
                    }
                    for &j in g.items(cell) {
                        let j = j as usize;
                        if j != i {
                            let (a, b) = (i.min(j), i.max(j));
                            let cand = Closest {
                                distance: dist(q, c.pt(j)),
                                i: a,
                                j: b,
                                at: 0.0,
                            };
                            best = Closest::min(best, Some(cand));
                        }
                    }
                    false
                }
                Event::Ring(b) => b > limit(&best),
            });
            best
        })
        .reduce(|| None, Closest::min)
}

/// Every pair of `pos` closer than `radius` (strictly), as `(i, j, distance)` with `i < j`, in
/// order of `i` then `j`.
pub fn pairs_within(pos: &[f64], d: usize, radius: f64) -> Vec<(usize, usize, f64)> {
    let n = pos.len() / d.max(1);
    if n < 2 || d == 0 || !(radius > 0.0) {
        return Vec::new();
    }
    let (c, g) = grid_of(pos, d);
    let per: Vec<Vec<(usize, usize, f64)>> = (0..n)
        .into_par_iter()
        .map(|i| {
            let q = c.pt(i);
            let mut out = Vec::new();
            g.near(q, radius, &mut |j| {
                let j = j as usize;
                if j > i {
                    let r = dist(q, c.pt(j));
                    if r < radius {
                        out.push((i, j, r));
                    }
                }
            });
            out.sort_by_key(|p| p.1);
            out
        })
        .collect();
    per.into_iter().flatten().collect()
}

/// The positions of agents along one step of `model` under a zero-order hold: `S + 1` instants
/// `tau_s = s dt / S`, exact at each (the model over `dt / S`, applied `s` times).
#[derive(Debug, Clone)]
pub struct SubSteps {
    /// The model over one sub-step.
    model: LinearModel,
    /// Sub-steps per step.
    count: usize,
}

impl SubSteps {
    /// `count` sub-steps of `sub` (the model over `dt / count`).
    pub fn new(sub: LinearModel, count: usize) -> Self {
        Self {
            model: sub,
            count: count.max(1),
        }
    }

    /// Sub-steps per step.
    pub fn count(&self) -> usize {
        self.count
    }

    /// The positions (row-major, one row per agent) at each of the `S + 1` instants, for agents in
    /// states `xs` applying controls `us` (one per agent; an empty control is zero).
    pub fn positions(&self, xs: &[&[f64]], us: &[&[f64]]) -> Vec<Vec<f64>> {
        let m = &self.model;
        let (nx, nu) = (m.nx(), m.nu());
        let pidx = &m.position_indices;
        let zero = vec![0.0; nu];
        let mut state: Vec<f64> = xs.iter().flat_map(|x| x.iter().copied()).collect();
        let mut next = vec![0.0; nx];
        let pick = |state: &[f64]| -> Vec<f64> {
            state
                .chunks_exact(nx)
                .flat_map(|x| pidx.iter().map(move |&p| x[p]))
                .collect()
        };
        let mut out = Vec::with_capacity(self.count + 1);
        out.push(pick(&state));
        for _ in 0..self.count {
            for (x, u) in state.chunks_exact_mut(nx).zip(us) {
                let u = if u.len() == nu { u } else { &zero[..] };
                m.step_into(x, u, &mut next);
                x.copy_from_slice(&next);
            }
            out.push(pick(&state));
        }
        out
    }
}

/// The closest approach over a step sampled at `path` (the positions at `S + 1` instants, as
/// [`SubSteps::positions`] gives them; each pair's relative motion is taken straight between
/// consecutive instants, the minimum of each segment exact). `None` for fewer than two agents.
pub fn closest_during(path: &[Vec<f64>], d: usize) -> Option<Closest> {
    let (first, last) = (path.first()?, path.last()?);
    let end = closest_pair(last, d).map(|c| Closest { at: 1.0, ..c });
    let best = Closest::min(closest_pair(first, d), end)?;
    let steps = path.len() - 1;
    let found = (0..steps)
        .into_par_iter()
        .map(|s| segment_closest(&path[s], &path[s + 1], d, best.distance, s, steps))
        .reduce(|| None, Closest::min);
    Closest::min(Some(best), found)
}

/// The closest segment minimum between instants `a` and `b` (sub-step `s` of `steps`) among the
/// pairs that can come closer than `bound`.
fn segment_closest(
    a: &[f64],
    b: &[f64],
    d: usize,
    bound: f64,
    s: usize,
    steps: usize,
) -> Option<Closest> {
    let n = a.len() / d;
    let len: Vec<f64> = (0..n)
        .map(|i| dist(&a[i * d..(i + 1) * d], &b[i * d..(i + 1) * d]))
        .collect();
    let (c, g) = grid_of(a, d);
    let mut best: Option<Closest> = None;
    for q in 0..n {
        // Each pair is looked at from the agent that moves farther (the lower index on ties).
        let r = bound + 2.0 * len[q];
        g.near(c.pt(q), r, &mut |j| {
            let j = j as usize;
            if j == q || len[j] > len[q] || (len[j] == len[q] && j < q) {
                return;
            }
            let (i, j) = (q.min(j), q.max(j));
            let (dist, t) = segment_min(
                &a[i * d..(i + 1) * d],
                &a[j * d..(j + 1) * d],
                &b[i * d..(i + 1) * d],
                &b[j * d..(j + 1) * d],
            );
            if dist <= bound {
                let cand = Closest {
                    distance: dist,
                    i,
                    j,
                    at: (s as f64 + t) / steps as f64,
                };
                best = Closest::min(best, Some(cand));
            }
        });
    }
    best
}

/// The smallest distance between two points moving straight from `ai` to `bi` and from `aj` to
/// `bj` over the same interval, and when (a fraction of it).
pub fn segment_min(ai: &[f64], aj: &[f64], bi: &[f64], bj: &[f64]) -> (f64, f64) {
    let d = ai.len();
    let (mut r0r, mut rr, mut r00) = (0.0, 0.0, 0.0);
    for k in 0..d {
        let r0 = ai[k] - aj[k];
        let dr = (bi[k] - bj[k]) - r0;
        r0r += r0 * dr;
        rr += dr * dr;
        r00 += r0 * r0;
    }
    let t = if rr > 0.0 {
        (-r0r / rr).clamp(0.0, 1.0)
    } else {
        0.0
    };
    // |r0 + t dr|^2, clamped at 0 against rounding.
    let d2 = (r00 + 2.0 * t * r0r + t * t * rr).max(0.0);
    (d2.sqrt(), t)
}
