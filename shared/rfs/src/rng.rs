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
    /// The labeled filter's sampled data associations.
    Filter = 5,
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

    /// Poisson with mean `lambda`. Up to [`POISSON_INVERSION_MAX`]: inversion by sequential
    /// search (exact, O(lambda); means above 200 are split in halves so exp(-lambda) cannot
    /// underflow). Above it: Hoermann's transformed rejection (PTRS, exact, O(1) expected), so
    /// a huge clutter rate costs no more than a small one. The draws below the limit are those of
    /// every earlier version (the shipped scenarios' digests depend on them).
    pub fn poisson(&mut self, lambda: f64) -> u64 {
        if !(lambda > 0.0) {
            return 0;
        }
        if lambda > POISSON_INVERSION_MAX {
            return self.poisson_ptrs(lambda);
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

    /// PTRS (W. Hoermann, "The transformed rejection method for generating Poisson random
    /// variables", 1993) for `lambda >= 10`; saturates at `u64::MAX` for a mean beyond it.
    fn poisson_ptrs(&mut self, lambda: f64) -> u64 {
        let slam = lambda.sqrt();
        let loglam = lambda.ln();
        let b = 0.931 + 2.53 * slam;
        let a = -0.059 + 0.02483 * b;
        let inv_alpha = 1.1239 + 1.1328 / (b - 3.4);
        let vr = 0.9277 - 3.6224 / (b - 2.0);
        loop {
            let u = self.uniform() - 0.5;
            let v = self.uniform();
            let us = 0.5 - u.abs();
            let k = ((2.0 * a / us + b) * u + lambda + 0.43).floor();
            if us >= 0.07 && v <= vr {
                return k as u64;
            }
            if k < 0.0 || (us < 0.013 && v > us) {
                continue;
            }
            if v.ln() + inv_alpha.ln() - (a / (us * us) + b).ln()
                <= -lambda + k * loglam - ln_factorial(k)
            {
                return k as u64;
            }
        }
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

/// The largest mean [`TickRng::poisson`] draws by inversion (above it, by PTRS).
pub const POISSON_INVERSION_MAX: f64 = 10_000.0;

/// ln(k!) for a whole `k >= 0`: a table below 10, Stirling's series (error below 1e-10) above.
#[doc(hidden)] // not API: public for the unit tests
pub fn ln_factorial(k: f64) -> f64 {
    const SMALL: [f64; 10] = [
        0.0,
        0.0,
        std::f64::consts::LN_2,
        1.791_759_469_228_055,
        3.178_053_830_347_945_8,
        4.787_491_742_782_046,
        6.579_251_212_010_101,
        8.525_161_361_065_415,
        10.604_602_902_745_25,
        12.801_827_480_081_469,
    ];
    if k < 10.0 {
        return SMALL[k as usize];
    }
    let n = k + 1.0;
    let inv = 1.0 / n;
    let inv2 = inv * inv;
    (n - 0.5) * n.ln() - n
        + 0.5 * (2.0 * std::f64::consts::PI).ln()
        + inv * (1.0 / 12.0 - inv2 * (1.0 / 360.0 - inv2 / 1260.0))
}
