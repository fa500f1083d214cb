//! The cardinality distribution of a labeled multi-Bernoulli set: the number of tracks that exist is
//! a sum of independent Bernoulli variables (a Poisson-binomial distribution), with mean `sum r` and
//! variance `sum r (1 - r)`: where the PHD's count is Poisson (variance equal to the mean), this one
//! narrows as the tracks' existences approach 0 or 1.

/// Tail mass below which the distribution's ends are trimmed as it is built.
const TAIL: f64 = 1e-15;

/// A cardinality distribution: `P(n = offset + i) = pmf[i]`; outside, zero (to within the trimmed
/// tails, at most [`TAIL`] per track).
#[derive(Debug, Clone, PartialEq)]
pub struct Cardinality {
    /// The smallest cardinality with a stored probability.
    pub offset: usize,
    /// The probabilities from `offset` on.
    pub pmf: Vec<f64>,
    /// The mean `sum r`.
    pub mean: f64,
    /// The variance `sum r (1 - r)`.
    pub variance: f64,
}

impl Cardinality {
    /// The distribution of the number of successes of independent Bernoullis with probabilities `r`,
    /// by convolution in the given order. The window is trimmed at both ends where the mass is
    /// below [`TAIL`], so the cost is `O(N sigma)`, not `O(N^2)`.
    pub fn of(r: &[f64]) -> Self {
        let mut offset = 0usize;
        let mut pmf = vec![1.0];
        let (mut mean, mut variance) = (0.0, 0.0);
        let mut next = Vec::new();
        for &p in r {
            mean += p;
            variance += p * (1.0 - p);
            if p <= 0.0 {
                continue;
            }
            if p >= 1.0 {
                offset += 1;
                continue;
            }
            next.clear();
            next.resize(pmf.len() + 1, 0.0);
            for (i, &v) in pmf.iter().enumerate() {
                next[i] += v * (1.0 - p);
                next[i + 1] += v * p;
            }
            std::mem::swap(&mut pmf, &mut next);
            let lead = pmf.iter().take_while(|&&v| v < TAIL).count();
            let lead = lead.min(pmf.len() - 1);
            if lead > 0 {
                pmf.drain(..lead);
                offset += lead;
            }
            while pmf.len() > 1 && pmf[pmf.len() - 1] < TAIL {
                pmf.pop();
            }
        }
        Self {
            offset,
            pmf,
            mean,
            variance,
        }
    }

    /// The most probable cardinality (the smallest on ties).
    pub fn map(&self) -> usize {
        let mut best = 0;
        for (i, &v) in self.pmf.iter().enumerate() {
            if v > self.pmf[best] {
                best = i;
            }
        }
        self.offset + best
    }

    /// `P(n = k)`.
    pub fn probability(&self, k: usize) -> f64 {
        k.checked_sub(self.offset)
            .and_then(|i| self.pmf.get(i))
            .copied()
            .unwrap_or(0.0)
    }
}
