//! Counter-based random numbers: every draw is a pure function of (scenario seed, stage, tick, index).
//!
//! A stage that redoes a tick after a crash, or the pipeline and the in-process loop, draw exactly the
//! same numbers. The generator is written here (SplitMix64 keyed by a mix of the inputs) rather than
//! taken from `rand` so that its output is pinned by this crate, not by a dependency's version.

/// Stage identifiers that key the random streams.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u64)]
pub enum Stream {
    /// True agents: process noise, births, deaths.
    Plant = 1,
    /// Detections, measurement noise, clutter.
    Sensor = 2,
    /// Initial conditions drawn from the scenario.
    Init = 3,
    /// Recorded-scan simulation (`supervisor scans`).
    Scans = 4,
}

const GOLDEN: u64 = 0x9E37_79B9_7F4A_7C15;

fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A deterministic random stream for one (seed, stream, tick).
#[derive(Debug, Clone)]
pub struct TickRng {
    state: u64,
    spare_normal: Option<f64>,
}

impl TickRng {
    /// The stream of draws for `stream` at `tick` under `seed`.
    pub fn new(seed: u64, stream: Stream, tick: u64) -> Self {
        let key = mix(
            mix(mix(seed ^ GOLDEN) ^ (stream as u64).wrapping_mul(GOLDEN))
                ^ tick.wrapping_mul(0xD1B5_4A32_D192_ED03),
        );
        Self {
            state: key,
            spare_normal: None,
        }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(GOLDEN);
        mix(self.state)
    }

    /// Uniform in [0, 1), 53 bits.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi).
    pub fn uniform_in(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// True with probability `p`.
    pub fn bernoulli(&mut self, p: f64) -> bool {
        self.uniform() < p
    }

    /// Standard normal (Box-Muller, both values used).
    pub fn normal(&mut self) -> f64 {
        if let Some(v) = self.spare_normal.take() {
            return v;
        }
        let u1 = 1.0 - self.uniform(); // (0, 1]
        let u2 = self.uniform();
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (2.0 * std::f64::consts::PI * u2).sin_cos();
        self.spare_normal = Some(r * s);
        r * c
    }

    /// Poisson with mean `lambda` (inversion by sequential search; exact for any lambda, O(lambda)).
    pub fn poisson(&mut self, lambda: f64) -> u64 {
        if !(lambda > 0.0) {
            return 0;
        }
        // Split large means so exp(-lambda) cannot underflow.
        if lambda > 200.0 {
            let half = lambda / 2.0;
            return self.poisson(half) + self.poisson(lambda - half);
        }
        let u = self.uniform();
        let mut k = 0u64;
        let mut p = (-lambda).exp();
        let mut cdf = p;
        while u > cdf && k < 10_000 {
            k += 1;
            p *= lambda / k as f64;
            cdf += p;
        }
        k
    }

    /// A sample of N(0, L L^T) given the row-major lower Cholesky factor `l` (`d x d`), into `out`.
    pub fn correlated_normal(&mut self, l: &[f64], out: &mut [f64]) {
        let d = out.len();
        let z: Vec<f64> = (0..d).map(|_| self.normal()).collect();
        for r in 0..d {
            out[r] = (0..=r).map(|c| l[r * d + c] * z[c]).sum();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_key_same_draws_different_key_different_draws() {
        let a: Vec<u64> = (0..5)
            .map({
                let mut r = TickRng::new(7, Stream::Sensor, 3);
                move |_| r.next_u64()
            })
            .collect();
        let b: Vec<u64> = (0..5)
            .map({
                let mut r = TickRng::new(7, Stream::Sensor, 3);
                move |_| r.next_u64()
            })
            .collect();
        let c = TickRng::new(7, Stream::Sensor, 4).next_u64();
        let d = TickRng::new(7, Stream::Plant, 3).next_u64();
        assert_eq!(a, b);
        assert_ne!(a[0], c);
        assert_ne!(a[0], d);
    }

    #[test]
    fn moments_are_right() {
        let mut r = TickRng::new(1, Stream::Init, 0);
        let n = 200_000;
        let (mut s, mut s2, mut u) = (0.0, 0.0, 0.0);
        for _ in 0..n {
            let x = r.normal();
            s += x;
            s2 += x * x;
            u += r.uniform();
        }
        let nf = n as f64;
        assert!((s / nf).abs() < 0.01);
        assert!((s2 / nf - 1.0).abs() < 0.01);
        assert!((u / nf - 0.5).abs() < 0.005);
        let lam = 10.0;
        let m: f64 = (0..20_000).map(|_| r.poisson(lam) as f64).sum::<f64>() / 20_000.0;
        assert!((m - lam).abs() < 0.1, "poisson mean {m}");
        let big: f64 = (0..2000).map(|_| r.poisson(1000.0) as f64).sum::<f64>() / 2000.0;
        assert!((big - 1000.0).abs() < 3.0, "poisson mean {big}");
    }
}
