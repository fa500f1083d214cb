//! A cost with an indefinite Hessian for solver tests and benchmarks: quadratic attraction of each
//! component to its own centre plus Gaussian repulsion between every pair of components (the shape
//! of the paper's `L2^2` self term).

use crate::cost::PositionCost;

/// `D(p) = sum_i 0.5 a |p_i - c_i|^2 + b sum_{i<j} exp(-|p_i - p_j|^2 / (2 s2))`, for `dim <= 8`.
#[derive(Debug, Clone, PartialEq)]
pub struct AttractRepelCost {
    /// Position dimension.
    pub dim: usize,
    /// Centres, stacked (`n * dim`).
    pub centres: Vec<f64>,
    /// Attraction weight `a`.
    pub attract: f64,
    /// Repulsion weight `b` (>= 0 repels).
    pub repel: f64,
    /// Squared length scale `s2` of the repulsion.
    pub s2: f64,
}

impl AttractRepelCost {
    fn pair(&self, pos: &[f64], i: usize, j: usize, delta: &mut [f64]) -> f64 {
        let d = self.dim;
        let mut r2 = 0.0;
        for a in 0..d {
            delta[a] = pos[i * d + a] - pos[j * d + a];
            r2 += delta[a] * delta[a];
        }
        self.repel * (-0.5 * r2 / self.s2).exp()
    }
}

impl PositionCost for AttractRepelCost {
    fn dim(&self) -> usize {
        self.dim
    }
    fn len(&self) -> usize {
        self.centres.len() / self.dim
    }
    fn value(&self, pos: &[f64]) -> f64 {
        let mut g = vec![0.0; pos.len()];
        self.value_grad(pos, &mut g)
    }
    fn value_grad(&self, pos: &[f64], grad: &mut [f64]) -> f64 {
        let (d, n) = (self.dim, self.len());
        let mut v = 0.0;
        for i in 0..n * d {
            let e = pos[i] - self.centres[i];
            grad[i] = self.attract * e;
            v += 0.5 * self.attract * e * e;
        }
        let mut delta = [0.0; 8];
        for i in 0..n {
            for j in (i + 1)..n {
                let e = self.pair(pos, i, j, &mut delta);
                v += e;
                for a in 0..d {
                    let g = -e * delta[a] / self.s2;
                    grad[i * d + a] += g;
                    grad[j * d + a] -= g;
                }
            }
        }
        v
    }
    fn hess_blocks(&self, pos: &[f64], out: &mut [f64]) {
        let (d, n) = (self.dim, self.len());
        out.iter_mut().for_each(|v| *v = 0.0);
        let mut delta = [0.0; 8];
        for i in 0..n {
            for a in 0..d {
                out[i * d * d + a * d + a] += self.attract;
            }
            for j in (i + 1)..n {
                let e = self.pair(pos, i, j, &mut delta);
                for a in 0..d {
                    for b in 0..d {
                        let h = e
                            * (delta[a] * delta[b] / (self.s2 * self.s2)
                                - if a == b { 1.0 / self.s2 } else { 0.0 });
                        out[i * d * d + a * d + b] += h;
                        out[j * d * d + a * d + b] += h;
                    }
                }
            }
        }
    }
    fn hess_dense(&self, pos: &[f64], out: &mut [f64]) {
        let (d, n) = (self.dim, self.len());
        let nd = n * d;
        out.iter_mut().for_each(|v| *v = 0.0);
        let mut delta = [0.0; 8];
        for i in 0..n {
            for a in 0..d {
                out[(i * d + a) * nd + i * d + a] += self.attract;
            }
            for j in (i + 1)..n {
                let e = self.pair(pos, i, j, &mut delta);
                for a in 0..d {
                    for b in 0..d {
                        let h = e
                            * (delta[a] * delta[b] / (self.s2 * self.s2)
                                - if a == b { 1.0 / self.s2 } else { 0.0 });
                        out[(i * d + a) * nd + i * d + b] += h;
                        out[(j * d + a) * nd + j * d + b] += h;
                        out[(i * d + a) * nd + j * d + b] -= h;
                        out[(j * d + a) * nd + i * d + b] -= h;
                    }
                }
            }
        }
    }
}
