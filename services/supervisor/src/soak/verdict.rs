//! Verdicts.

use super::*;

/// A series' verdict: first- and last-quarter levels, the limit, the slope.
#[derive(Debug)]
pub(super) struct Trend {
    pub(super) verdict: &'static str,
    pub(super) first: f64,
    pub(super) last: f64,
    pub(super) limit: f64,
    /// Least-squares slope per unit of the time axis (a second or a lap).
    pub(super) slope: f64,
    pub(super) samples: usize,
}

impl Trend {
    /// As JSON; the slope per hour when `t` was seconds, else per lap.
    pub(super) fn to_json(&self, by_lap: bool) -> serde_json::Value {
        let num = |x: f64| x.is_finite().then_some(x);
        json!({
            "verdict": self.verdict,
            "first_quarter": num(self.first),
            "last_quarter": num(self.last),
            "limit": num(self.limit),
            "slope": num(if by_lap { self.slope } else { self.slope * 3600.0 }),
            "slope_per": if by_lap { "lap" } else { "hour" },
            "samples": self.samples,
        })
    }
}

/// Judges `v` over times `t` (NaN: no value): growing if the `p` quantile of the last quarter
/// exceeds the first quarter's by more than `rel` of it plus `abs`; with `!rising_bad`, falling
/// if the last quarter's median is below the first's by as much. "too short" if a quarter holds
/// fewer than `min` values.
pub(super) fn trend(
    t: &[f64],
    v: &[f64],
    p: f64,
    min: usize,
    rel: f64,
    abs: f64,
    rising_bad: bool,
) -> Trend {
    let pts: Vec<(f64, f64)> = t
        .iter()
        .zip(v)
        .filter(|(t, v)| t.is_finite() && v.is_finite())
        .map(|(&t, &v)| (t, v))
        .collect();
    let mut tr = Trend {
        verdict: "too short",
        first: f64::NAN,
        last: f64::NAN,
        limit: f64::NAN,
        slope: slope(&pts),
        samples: pts.len(),
    };
    let (Some(t0), Some(t1)) = (pts.first().map(|p| p.0), pts.last().map(|p| p.0)) else {
        return tr;
    };
    let q = (t1 - t0) / 4.0;
    let first: Vec<f64> = pts.iter().filter(|p| p.0 <= t0 + q).map(|p| p.1).collect();
    let last: Vec<f64> = pts.iter().filter(|p| p.0 >= t1 - q).map(|p| p.1).collect();
    if first.len() < min || last.len() < min {
        return tr;
    }
    let p = if rising_bad { p } else { 0.5 };
    tr.first = quantile(first, p);
    tr.last = quantile(last, p);
    if rising_bad {
        tr.limit = tr.first * (1.0 + rel) + abs;
        tr.verdict = if tr.last > tr.limit {
            "growing"
        } else {
            "flat"
        };
    } else {
        tr.limit = tr.first * (1.0 - rel) - abs;
        tr.verdict = if tr.last < tr.limit {
            "falling"
        } else {
            "flat"
        };
    }
    tr
}

/// The `p` quantile of `v` (linear between order statistics); `v` is not empty.
pub(super) fn quantile(mut v: Vec<f64>, p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    let x = p * (v.len() - 1) as f64;
    let (i, f) = (x.floor() as usize, x - x.floor());
    match v.get(i + 1) {
        Some(&next) => v[i] + f * (next - v[i]),
        None => v[i],
    }
}

/// Least-squares slope of `pts` (per unit of t); NaN with fewer than two distinct times.
pub(super) fn slope(pts: &[(f64, f64)]) -> f64 {
    let n = pts.len() as f64;
    let (mt, mv) = pts
        .iter()
        .fold((0.0, 0.0), |(a, b), p| (a + p.0 / n, b + p.1 / n));
    let (mut num, mut den) = (0.0, 0.0);
    for &(t, v) in pts {
        num += (t - mt) * (v - mv);
        den += (t - mt) * (t - mt);
    }
    if den > 0.0 { num / den } else { f64::NAN }
}
