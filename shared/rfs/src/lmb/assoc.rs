//! Marginal association probabilities of one group of tracks and measurements: each track takes
//! at most one measurement and each measurement at most one track. A hypothesis `gamma` (track `t`
//! takes option `gamma_t`: none, or one of its gated measurements) has weight `prod_t eta_t(gamma_t)`;
//! the marginals are `P(gamma_t = o)`, summed over the hypotheses and normalised.
//!
//! Two solvers: [`exact`] enumerates every hypothesis (depth first, in log space with a running
//! maximum); [`gibbs`] samples hypotheses with the Gibbs sampler of Vo, Vo & Hoang (2017) and sums the
//! exact weights of the distinct ones it visited (a truncation of the exact sum, never a frequency
//! estimate). The filter uses `exact` while the hypotheses fit its budget.

use crate::rng::TickRng;
use std::collections::BTreeSet;

/// One track's options: not assigned (`ln_none`) or one of its gated measurements.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackOptions {
    /// `ln eta(none) = ln(1 - r p_D)`: the track is missed or does not exist.
    pub ln_none: f64,
    /// (measurement index within the group, `ln eta = ln(r p_D q(z) / kappa)`), measurement ascending.
    pub detections: Vec<(u32, f64)>,
}

/// The marginal association probabilities of a group.
#[derive(Debug, Clone, PartialEq)]
pub struct Marginals {
    /// `P(track t not assigned)`.
    pub none: Vec<f64>,
    /// `P(track t takes its detection option o)`, aligned with [`TrackOptions::detections`].
    pub detections: Vec<Vec<f64>>,
    /// Hypotheses whose weights were summed (all of them for [`exact`]).
    pub hypotheses: usize,
}

/// An upper bound on the number of hypotheses: `prod_t (1 + options_t)` (as a float: it overflows).
pub fn hypothesis_bound(tracks: &[TrackOptions]) -> f64 {
    tracks
        .iter()
        .map(|t| 1.0 + t.detections.len() as f64)
        .product()
}

/// Running sums of the marginals in log space: every term is `exp(lw - max)`, rescaled when a larger
/// `lw` arrives, so no weight underflows however small the hypotheses' weights are.
struct Accumulator {
    max: f64,
    total: f64,
    none: Vec<f64>,
    det: Vec<Vec<f64>>,
    hypotheses: usize,
}

impl Accumulator {
    fn new(tracks: &[TrackOptions]) -> Self {
        Self {
            max: f64::NEG_INFINITY,
            total: 0.0,
            none: vec![0.0; tracks.len()],
            det: tracks
                .iter()
                .map(|t| vec![0.0; t.detections.len()])
                .collect(),
            hypotheses: 0,
        }
    }

    /// Adds hypothesis `choice` (`-1`: none, else the option index) of log weight `lw`.
    fn add(&mut self, lw: f64, choice: &[i32]) {
        self.hypotheses += 1;
        if lw == f64::NEG_INFINITY {
            return;
        }
        if lw > self.max {
            let s = (self.max - lw).exp();
            self.total *= s;
            for v in &mut self.none {
                *v *= s;
            }
            for d in &mut self.det {
                for v in d {
                    *v *= s;
                }
            }
            self.max = lw;
        }
        let e = (lw - self.max).exp();
        self.total += e;
        for (t, &c) in choice.iter().enumerate() {
            if c < 0 {
                self.none[t] += e;
            } else {
                self.det[t][c as usize] += e;
            }
        }
    }

    fn finish(mut self) -> Marginals {
        let total = self.total;
        if total > 0.0 {
            for v in &mut self.none {
                *v /= total;
            }
            for d in &mut self.det {
                for v in d {
                    *v /= total;
                }
            }
        } else {
            // Every hypothesis has weight zero (cannot happen with eta(none) > 0): no assignment.
            self.none.fill(1.0);
        }
        Marginals {
            none: self.none,
            detections: self.det,
            hypotheses: self.hypotheses,
        }
    }
}

/// The exact marginals by enumerating every hypothesis (cost: the number of hypotheses times the
/// group's tracks; bound it with [`hypothesis_bound`]). `measurements` is the group's count.
pub fn exact(tracks: &[TrackOptions], measurements: usize) -> Marginals {
    let mut acc = Accumulator::new(tracks);
    let mut used = vec![false; measurements];
    let mut choice = vec![-1i32; tracks.len()];
    enumerate(tracks, 0, 0.0, &mut used, &mut choice, &mut acc);
    acc.finish()
}

fn enumerate(
    tracks: &[TrackOptions],
    t: usize,
    lw: f64,
    used: &mut [bool],
    choice: &mut [i32],
    acc: &mut Accumulator,
) {
    if t == tracks.len() {
        acc.add(lw, choice);
        return;
    }
    choice[t] = -1;
    enumerate(tracks, t + 1, lw + tracks[t].ln_none, used, choice, acc);
    for (o, &(m, ln)) in tracks[t].detections.iter().enumerate() {
        if !used[m as usize] {
            used[m as usize] = true;
            choice[t] = o as i32;
            enumerate(tracks, t + 1, lw + ln, used, choice, acc);
            used[m as usize] = false;
        }
    }
    choice[t] = -1;
}

/// The marginals over the distinct hypotheses that `sweeps` Gibbs sweeps visit (each sweep draws
/// every track's option given the others'), starting from "no track assigned". Deterministic:
/// the draws come from `rng`.
pub fn gibbs(
    tracks: &[TrackOptions],
    measurements: usize,
    sweeps: usize,
    rng: &mut TickRng,
) -> Marginals {
    let n = tracks.len();
    let mut choice = vec![-1i32; n];
    // owner[m]: the track holding measurement m, or u32::MAX.
    let mut owner = vec![u32::MAX; measurements];
    let mut seen: BTreeSet<Vec<i32>> = BTreeSet::new();
    seen.insert(choice.clone());
    let mut lnw: Vec<f64> = Vec::new();
    for _ in 0..sweeps {
        for t in 0..n {
            let opts = &tracks[t];
            lnw.clear();
            lnw.push(opts.ln_none);
            for &(m, ln) in &opts.detections {
                let o = owner[m as usize];
                lnw.push(if o == u32::MAX || o == t as u32 {
                    ln
                } else {
                    f64::NEG_INFINITY
                });
            }
            let pick = sample_log(&lnw, rng);
            if choice[t] >= 0 {
                owner[opts.detections[choice[t] as usize].0 as usize] = u32::MAX;
            }
            choice[t] = pick as i32 - 1;
            if pick > 0 {
                owner[opts.detections[pick - 1].0 as usize] = t as u32;
            }
            // Every state of the chain is a valid hypothesis: in small groups keep each one it
            // passes through (cheap, and more of the mass), in large ones each sweep's last.
            if n <= EVERY_MOVE && !seen.contains(&choice) {
                seen.insert(choice.clone());
            }
        }
        if n > EVERY_MOVE && !seen.contains(&choice) {
            seen.insert(choice.clone());
        }
    }
    let mut acc = Accumulator::new(tracks);
    for h in &seen {
        let lw: f64 = h
            .iter()
            .enumerate()
            .map(|(t, &c)| {
                if c < 0 {
                    tracks[t].ln_none
                } else {
                    tracks[t].detections[c as usize].1
                }
            })
            .sum();
        acc.add(lw, h);
    }
    acc.finish()
}

/// Groups of at most this many tracks keep every state of the chain, larger ones the state after
/// each sweep (keeping every state costs `O(tracks^2)` per sweep).
const EVERY_MOVE: usize = 16;

/// An index drawn with probabilities proportional to `exp(lnw)`.
fn sample_log(lnw: &[f64], rng: &mut TickRng) -> usize {
    let max = lnw.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if max == f64::NEG_INFINITY {
        return 0;
    }
    let total: f64 = lnw.iter().map(|&l| (l - max).exp()).sum();
    let mut u = rng.uniform() * total;
    for (i, &l) in lnw.iter().enumerate() {
        let e = (l - max).exp();
        if u < e {
            return i;
        }
        u -= e;
    }
    // Rounding: the last option with a non-zero weight.
    lnw.iter()
        .rposition(|&l| l > f64::NEG_INFINITY)
        .unwrap_or(0)
}
