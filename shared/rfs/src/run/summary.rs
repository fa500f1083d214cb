//! End-of-run figures: final errors to the targets, settling times, timing statistics.

/// Per-axis and Euclidean distance from `p` to the nearest of `targets` (the first on ties).
pub fn nearest_target_error(p: &[f64], targets: &[Vec<f64>]) -> (Vec<f64>, f64) {
    let mut best = (None, f64::INFINITY);
    for (j, t) in targets.iter().enumerate() {
        // The sum in the order of the axes, without a per-target allocation.
        let e = p
            .iter()
            .zip(t)
            .map(|(a, b)| (a - b).abs())
            .map(|v| v * v)
            .sum::<f64>()
            .sqrt();
        if e < best.1 {
            best = (Some(j), e);
        }
    }
    match best.0 {
        Some(j) => (
            p.iter()
                .zip(&targets[j])
                .map(|(a, b)| (a - b).abs())
                .collect(),
            best.1,
        ),
        None => (vec![f64::NAN; p.len()], best.1),
    }
}

/// Settling time of a sampled signal with the usual 2 % band: the first time after which every
/// sample stays within 2 % of the total change `|x_final - x_0|` of the final value. `None` when that
/// time falls in the last 10 % of the run (a signal still moving at the end, such as a ramp or a
/// diverging component, is not settled) or the signal is constant.
pub fn settling_time(times: &[f64], values: &[f64], band_fraction: f64) -> Option<f64> {
    let n = values.len();
    if n < 2 {
        return None;
    }
    let (x0, xf) = (values[0], values[n - 1]);
    let band = band_fraction * (xf - x0).abs();
    if band == 0.0 {
        return None;
    }
    let mut first_in = n - 1;
    for i in (0..n).rev() {
        if (values[i] - xf).abs() <= band {
            first_in = i;
        } else {
            break;
        }
    }
    let (t0, tf) = (times[0], times[n - 1]);
    (times[first_in] < t0 + 0.9 * (tf - t0)).then(|| times[first_in])
}

/// Median and 99th percentile (nearest rank) of `v`; zeros for an empty slice.
pub fn median_p99(v: &[f64]) -> (f64, f64) {
    if v.is_empty() {
        return (0.0, 0.0);
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let rank = |q: f64| s[((q * s.len() as f64).ceil() as usize).clamp(1, s.len()) - 1];
    let n = s.len();
    let median = if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    };
    (median, rank(0.99))
}

/// Constant-memory quantiles of positive samples (wall times): a histogram with buckets 1 % wide in
/// log scale from 1 ns to about 3 h. Quantiles are exact to within the bucket width (1 %), whatever
/// the number of samples, so a run of days keeps a fixed footprint.
#[derive(Debug, Clone)]
pub struct LogHistogram {
    counts: Vec<u64>,
    zeros: u64,
    n: u64,
}

const LOG_MIN: f64 = -6.0; // 1e-6 ms = 1 ns
const BUCKETS_PER_DECADE: f64 = 231.4; // ln(10) / ln(1.01)
const DECADES: f64 = 13.0;

impl Default for LogHistogram {
    fn default() -> Self {
        Self {
            counts: vec![0; (BUCKETS_PER_DECADE * DECADES) as usize + 1],
            zeros: 0,
            n: 0,
        }
    }
}

impl LogHistogram {
    /// Adds a sample (ms); zero and negative samples count in a bucket of their own below all others.
    pub fn add(&mut self, v: f64) {
        self.n += 1;
        if !(v > 0.0) {
            self.zeros += 1;
            return;
        }
        let b = ((v.log10() - LOG_MIN) * BUCKETS_PER_DECADE)
            .floor()
            .clamp(0.0, (self.counts.len() - 1) as f64);
        self.counts[b as usize] += 1;
    }

    /// Number of samples.
    pub fn len(&self) -> u64 {
        self.n
    }

    /// True when no sample was added.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// The `q` quantile (nearest rank; bucket centre), 0 when empty.
    pub fn quantile(&self, q: f64) -> f64 {
        if self.n == 0 {
            return 0.0;
        }
        let rank = ((q * self.n as f64).ceil() as u64).clamp(1, self.n);
        if rank <= self.zeros {
            return 0.0;
        }
        let mut seen = self.zeros;
        for (b, c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                return 10f64.powf(LOG_MIN + (b as f64 + 0.5) / BUCKETS_PER_DECADE);
            }
        }
        unreachable!("the counts sum to n")
    }
}

/// Wall time per tick of each part of the loop, ms: the summary's `timing.stage_ms`, one
/// `{median, p99}` per part. In process each is a clock around that stage's call; as a pipeline the
/// stages' own reports (step received to done sent) and the recorder's clock.
#[derive(Debug, Clone, Default)]
pub struct StageTimes {
    /// The plant: each agent's control and the step to the next tick.
    pub plant: LogHistogram,
    /// The sensor's scan (not recorded without a sensor).
    pub sensor: LogHistogram,
    /// The estimator.
    pub filter: LogHistogram,
    /// The controller (the final tick, which computes no control, is not counted).
    pub controller: LogHistogram,
    /// Turning the tick into records and writing them.
    pub record: LogHistogram,
}

impl StageTimes {
    /// `{"plant": {"median": ms, "p99": ms}, ...}`; a part with no sample is left out.
    pub fn json(&self) -> serde_json::Value {
        let parts = [
            ("plant", &self.plant),
            ("sensor", &self.sensor),
            ("filter", &self.filter),
            ("controller", &self.controller),
            ("record", &self.record),
        ];
        serde_json::Value::Object(
            parts
                .iter()
                .filter(|(_, h)| !h.is_empty())
                .map(|(name, h)| {
                    (
                        name.to_string(),
                        serde_json::json!({ "median": h.quantile(0.5), "p99": h.quantile(0.99) }),
                    )
                })
                .collect(),
        )
    }
}
