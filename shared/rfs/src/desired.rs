//! The desired swarm: target points with a common covariance and weight, static or rotating, and
//! optionally a sequence of formations over time (keyframes), switched or blended.

use crate::mixture::Mixture;
use std::borrow::Cow;

/// A desired mixture over positions: `points` at t = 0, rotating counter-clockwise about the z axis
/// at `rate` rad/s (p(t) = Rot_z(rate t) p(0), computed afresh at each t, never accumulated). With
/// `keyframes`, the points before the rotation are those of the last keyframe at or before `t`
/// (or, with `blend`, a linear blend of it and the next).
#[derive(Debug, Clone, PartialEq)]
pub struct Desired {
    /// Target points at t = 0 (the first keyframe's, when there are keyframes).
    pub points: Vec<Vec<f64>>,
    /// Covariance of every component over positions (row-major).
    pub cov: Vec<f64>,
    /// Weight of every component.
    pub weight: f64,
    /// Rotation rate, rad/s.
    pub rate: f64,
    /// Formations from their start time (s) on, in time order, the first at 0; each with as many
    /// points as `points`. Empty: `points` throughout.
    pub keyframes: Vec<(f64, Vec<Vec<f64>>)>,
    /// Move each point linearly from one keyframe's position to the next's between their times
    /// (otherwise each formation holds until the next).
    pub blend: bool,
}

impl Desired {
    /// A static or rotating formation (no keyframes).
    pub fn new(points: Vec<Vec<f64>>, cov: Vec<f64>, weight: f64, rate: f64) -> Self {
        Self {
            points,
            cov,
            weight,
            rate,
            keyframes: Vec::new(),
            blend: false,
        }
    }

    /// Position dimension.
    pub fn dim(&self) -> usize {
        self.points.first().map_or(0, Vec::len)
    }

    /// The formation at time `t`, before the rotation.
    fn formation_at(&self, t: f64) -> Cow<'_, [Vec<f64>]> {
        if self.keyframes.is_empty() {
            return Cow::Borrowed(&self.points);
        }
        let i = self
            .keyframes
            .partition_point(|(start, _)| *start <= t)
            .saturating_sub(1);
        let (t0, a) = &self.keyframes[i];
        match self.keyframes.get(i + 1) {
            Some((t1, b)) if self.blend && t > *t0 => {
                let f = (t - t0) / (t1 - t0);
                Cow::Owned(
                    a.iter()
                        .zip(b)
                        .map(|(p, q)| p.iter().zip(q).map(|(x, y)| x + f * (y - x)).collect())
                        .collect(),
                )
            }
            _ => Cow::Borrowed(a),
        }
    }

    /// Target points at time `t`.
    pub fn points_at(&self, t: f64) -> Vec<Vec<f64>> {
        let base = self.formation_at(t);
        let th = self.rate * t;
        if th == 0.0 {
            return base.into_owned();
        }
        let (s, c) = th.sin_cos();
        base.iter()
            .map(|p| {
                let mut q = p.clone();
                q[0] = c * p[0] - s * p[1];
                q[1] = s * p[0] + c * p[1];
                q
            })
            .collect()
    }

    /// The desired mixture at time `t`.
    pub fn mixture_at(&self, t: f64) -> Mixture {
        let pts = self.points_at(t);
        let means: Vec<f64> = pts.iter().flatten().copied().collect();
        let weights = vec![self.weight; pts.len()];
        let mut m = Mixture::new(self.dim().max(1)).expect("desired dimension validated at load");
        for (i, w) in weights.iter().enumerate() {
            let d = self.dim();
            m.push_unchecked(*w, &means[i * d..(i + 1) * d], &self.cov);
        }
        m
    }
}
