//! Track-level scores of a labeled filter against truth with identities: label switches and
//! OSPA-2 (Beard, Vo & Vo 2017), the OSPA between the sets of tracks over a window.

use super::{PointCost, assign, assign_points};
use crate::error::Result;
use std::collections::BTreeMap;

/// Label switches, counted as CLEAR MOT counts identity switches (Bernardin & Stiefelhagen
/// 2008): at each scan a true target keeps its previous label while that label's estimate is
/// still within `c` of it; the targets and estimates left are paired by the OSPA pairing (pairs
/// closer than `c`). A switch is a target paired with another label than at its last pairing.
/// (Where targets cross, a fresh pairing at every scan would swap labels that the filter kept.)
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LabelSwitches {
    last: BTreeMap<u64, [u64; 2]>,
    /// Switches counted.
    pub switches: usize,
    /// (target, scan) pairs with a paired estimate.
    pub target_scans: usize,
}

impl LabelSwitches {
    /// Scores one scan: truth `x` with identities `id`, estimates `y` with labels `labels`, over
    /// the coordinates `idx`, cut-off `c`.
    pub fn add(
        &mut self,
        x: &[Vec<f64>],
        id: &[u64],
        y: &[Vec<f64>],
        labels: &[[u64; 2]],
        idx: &[usize],
        c: f64,
    ) -> Result<()> {
        let dist = |a: &[f64], b: &[f64]| {
            idx.iter()
                .map(|&i| (a[i] - b[i]) * (a[i] - b[i]))
                .sum::<f64>()
                .sqrt()
        };
        let by_label: BTreeMap<[u64; 2], usize> =
            labels.iter().enumerate().map(|(j, l)| (*l, j)).collect();
        let mut paired: Vec<Option<usize>> = vec![None; x.len()];
        let mut taken = vec![false; y.len()];
        for (i, xi) in x.iter().enumerate() {
            if let Some(&j) = self.last.get(&id[i]).and_then(|l| by_label.get(l))
                && !taken[j]
                && dist(xi, &y[j]) < c
            {
                paired[i] = Some(j);
                taken[j] = true;
            }
        }
        let (rest_x, rest_y): (Vec<usize>, Vec<usize>) = (
            (0..x.len()).filter(|&i| paired[i].is_none()).collect(),
            (0..y.len()).filter(|&j| !taken[j]).collect(),
        );
        let xs: Vec<&Vec<f64>> = rest_x.iter().map(|&i| &x[i]).collect();
        let ys: Vec<&Vec<f64>> = rest_y.iter().map(|&j| &y[j]).collect();
        let a = assign_points(&xs, &ys, idx, PointCost::CutOff { c, p: 1.0 })?;
        for (k, j) in a.a_to_b.iter().enumerate() {
            if let Some(j) = *j {
                paired[rest_x[k]] = Some(rest_y[j]);
            }
        }
        for (i, j) in paired.iter().enumerate() {
            if let Some(j) = *j {
                self.target_scans += 1;
                if let Some(prev) = self.last.insert(id[i], labels[j])
                    && prev != labels[j]
                {
                    self.switches += 1;
                }
            }
        }
        Ok(())
    }

    /// Switches per 100 target-scans (0 when nothing was paired).
    pub fn per_100(&self) -> f64 {
        if self.target_scans == 0 {
            0.0
        } else {
            100.0 * self.switches as f64 / self.target_scans as f64
        }
    }
}

/// Tracks over a window of scans: for each track key, its state at each scan index where it exists.
pub type Tracks = BTreeMap<[u64; 2], BTreeMap<usize, Vec<f64>>>;

/// OSPA-2 of order `p`, cut-off `c` between the true tracks and the estimated ones over the scans
/// `0..scans`: the OSPA between the two sets of tracks whose base distance is the mean over the
/// scans where either exists of `min(c, |x_t - y_t|)` (`c` where only one exists).
pub fn ospa2(truth: &Tracks, est: &Tracks, idx: &[usize], c: f64, p: f64) -> Result<f64> {
    let (tx, ty): (Vec<_>, Vec<_>) = (truth.values().collect(), est.values().collect());
    let (n, m) = (tx.len(), ty.len());
    if n.max(m) == 0 {
        return Ok(0.0);
    }
    let base = |a: &BTreeMap<usize, Vec<f64>>, b: &BTreeMap<usize, Vec<f64>>| {
        let mut times: Vec<usize> = a.keys().chain(b.keys()).copied().collect();
        times.sort_unstable();
        times.dedup();
        let sum: f64 = times
            .iter()
            .map(|t| match (a.get(t), b.get(t)) {
                (Some(u), Some(v)) => {
                    let d2: f64 = idx.iter().map(|&i| (u[i] - v[i]) * (u[i] - v[i])).sum();
                    d2.sqrt().min(c)
                }
                _ => c,
            })
            .sum();
        sum / times.len() as f64
    };
    let (small, large, flip) = if n <= m {
        (&tx, &ty, false)
    } else {
        (&ty, &tx, true)
    };
    let mut cost = Vec::with_capacity(small.len() * large.len());
    for a in small.iter() {
        for b in large.iter() {
            let d = if flip { base(b, a) } else { base(a, b) };
            cost.push(d.powf(p));
        }
    }
    let total = if small.is_empty() {
        0.0
    } else {
        assign(&cost, small.len(), large.len())?.cost
    };
    let extra = (large.len() - small.len()) as f64 * c.powf(p);
    Ok(((total + extra) / large.len() as f64).powf(1.0 / p))
}
