//! The labeled filter's state: labeled tracks, each an existence probability and a mixture.

use crate::error::{Result, RfsError};
use crate::mixture::Mixture;

/// A track's identity: the step it was born at (0 for the prior's tracks, `s + 1` for births at the
/// filter's step `s`) and its index: the prior component's, or the measurement's that started it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Label {
    /// Birth step.
    pub birth: u64,
    /// The prior component's or the measurement's index.
    pub index: u32,
}

impl std::fmt::Display for Label {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}.{}", self.birth, self.index)
    }
}

/// The filter's state: the tracks (label, existence, a mixture each) and the step counter.
#[derive(Debug, Clone, PartialEq)]
pub struct LmbState {
    /// Number of steps taken.
    pub steps: u64,
    /// Each track's label, in track order (creation order).
    pub labels: Vec<Label>,
    /// Each track's existence probability.
    pub existence: Vec<f64>,
    /// Track `i`'s components are `offsets[i]..offsets[i + 1]` of `density` (length tracks + 1).
    pub offsets: Vec<u32>,
    /// Every track's components; each track's weights sum to 1.
    pub density: Mixture,
}

impl LmbState {
    /// The tracks of a prior intensity: one track per component, existence its weight, labels
    /// `(0, i)`. Weights must be in (0, 1] (a track holds at most one agent).
    pub fn from_prior(prior: &Mixture) -> Result<Self> {
        let mut density = Mixture::new(prior.dim())?;
        let (mut labels, mut existence, mut offsets) = (vec![], vec![], vec![0u32]);
        for i in 0..prior.len() {
            let w = prior.weight(i);
            if !(w > 0.0 && w <= 1.0) {
                return Err(RfsError::invalid(
                    format!("prior component {i}: weight"),
                    format!(
                        "{w} is outside (0, 1]: a labeled track holds at most one agent (split \
                         the component)"
                    ),
                ));
            }
            density.push_unchecked(1.0, prior.mean(i), prior.cov(i));
            labels.push(Label {
                birth: 0,
                index: i as u32,
            });
            existence.push(w);
            offsets.push(density.len() as u32);
        }
        Ok(Self {
            steps: 0,
            labels,
            existence,
            offsets,
            density,
        })
    }

    /// Number of tracks.
    pub fn len(&self) -> usize {
        self.labels.len()
    }
    /// True without tracks.
    pub fn is_empty(&self) -> bool {
        self.labels.is_empty()
    }
    /// Track `i`'s components.
    pub fn components(&self, i: usize) -> std::ops::Range<usize> {
        self.offsets[i] as usize..self.offsets[i + 1] as usize
    }

    /// Checks the layout (offsets, finite existences in [0, 1], each track's weights summing to 1),
    /// naming what is wrong: a restored or decoded state is checked before use.
    pub fn validate(&self, nx: usize) -> Result<()> {
        let n = self.labels.len();
        if self.density.dim() != nx {
            return Err(RfsError::dimension(
                "track densities",
                nx,
                self.density.dim(),
            ));
        }
        if self.existence.len() != n || self.offsets.len() != n + 1 || self.offsets[0] != 0 {
            return Err(RfsError::invalid(
                "LMB state",
                "labels, existences and offsets disagree on the number of tracks",
            ));
        }
        if self.offsets.windows(2).any(|w| w[1] <= w[0])
            || self.offsets[n] as usize != self.density.len()
        {
            return Err(RfsError::invalid(
                "LMB state",
                "every track needs at least one component, and the offsets must cover the density",
            ));
        }
        for i in 0..n {
            let r = self.existence[i];
            if !(0.0..=1.0).contains(&r) {
                return Err(RfsError::invalid(
                    format!("track {}: existence", self.labels[i]),
                    format!("{r} is outside [0, 1]"),
                ));
            }
            let sum: f64 = self.components(i).map(|c| self.density.weight(c)).sum();
            if (sum - 1.0).abs() > 1e-9 {
                return Err(RfsError::invalid(
                    format!("track {}: weights", self.labels[i]),
                    format!("sum to {sum}, not 1"),
                ));
            }
        }
        Ok(())
    }

    /// One Gaussian per track (its mixture's mean and covariance), weighted by its existence: what
    /// the controller acts on, one control per track.
    pub fn collapsed(&self) -> Mixture {
        let nx = self.density.dim();
        let mut out = Mixture::new(nx).expect("the state's dimension is valid");
        let (mut mean, mut cov) = (vec![0.0; nx], vec![0.0; nx * nx]);
        for i in 0..self.len() {
            let d = &self.density;
            mean.fill(0.0);
            cov.fill(0.0);
            for c in self.components(i) {
                for (a, m) in mean.iter_mut().zip(d.mean(c)) {
                    *a += d.weight(c) * m;
                }
            }
            for c in self.components(i) {
                let (w, m, p) = (d.weight(c), d.mean(c), d.cov(c));
                for a in 0..nx {
                    for b in 0..nx {
                        cov[a * nx + b] +=
                            w * (p[a * nx + b] + (m[a] - mean[a]) * (m[b] - mean[b]));
                    }
                }
            }
            out.push_unchecked(self.existence[i], &mean, &cov);
        }
        out
    }

    /// Per-component control rows from per-track rows (`nu` values each): every component of a
    /// track moves with its track's control.
    pub fn controls_per_component(&self, per_track: &[f64], nu: usize) -> Result<Vec<f64>> {
        if per_track.len() != self.len() * nu {
            return Err(RfsError::dimension(
                "controls (one row of nu values per track)",
                self.len() * nu,
                per_track.len(),
            ));
        }
        let mut out = Vec::with_capacity(self.density.len() * nu);
        for i in 0..self.len() {
            for _ in self.components(i) {
                out.extend_from_slice(&per_track[i * nu..(i + 1) * nu]);
            }
        }
        Ok(out)
    }

    /// The intensity (first moment) of the set: track `i`'s components weighted by `r_i`. Its
    /// components are the density's, in order (controls align with them).
    pub fn intensity(&self) -> Mixture {
        let mut m = self.density.clone();
        for i in 0..self.len() {
            let r = self.existence[i];
            for c in self.components(i) {
                m.weights_mut()[c] *= r;
            }
        }
        m
    }
}
