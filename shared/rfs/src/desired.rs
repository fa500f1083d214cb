//! The desired swarm: target points with a common covariance and weight, static or rotating.

use crate::mixture::Mixture;

/// A desired mixture over positions: `points` at t = 0, rotating counter-clockwise about the z axis
/// at `rate` rad/s (p(t) = Rot_z(rate t) p(0), computed afresh at each t, never accumulated).
#[derive(Debug, Clone, PartialEq)]
pub struct Desired {
    /// Target points at t = 0.
    pub points: Vec<Vec<f64>>,
    /// Covariance of every component over positions (row-major).
    pub cov: Vec<f64>,
    /// Weight of every component.
    pub weight: f64,
    /// Rotation rate, rad/s.
    pub rate: f64,
}

impl Desired {
    /// Position dimension.
    pub fn dim(&self) -> usize {
        self.points.first().map_or(0, Vec::len)
    }

    /// Target points at time `t`.
    pub fn points_at(&self, t: f64) -> Vec<Vec<f64>> {
        let th = self.rate * t;
        if th == 0.0 {
            return self.points.clone();
        }
        let (s, c) = th.sin_cos();
        self.points
            .iter()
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
