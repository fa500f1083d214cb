//! The interface between costs and solvers: a smooth function of the stacked component positions.
//!
//! Distances implement it (`distance`), controllers consume it (`control`); neither knows the other.

/// A twice-differentiable cost over the positions of `len()` components, each of dimension `dim()`,
/// stacked component after component (`pos[i*dim..(i+1)*dim]` is component `i`).
pub trait PositionCost: Send + Sync {
    /// Position dimension of one component.
    fn dim(&self) -> usize;
    /// Number of components.
    fn len(&self) -> usize;
    /// True when there are no components.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// The cost.
    fn value(&self, pos: &[f64]) -> f64;
    /// The cost and its gradient (written into `grad`, same layout as `pos`).
    fn value_grad(&self, pos: &[f64], grad: &mut [f64]) -> f64;
    /// The per-component diagonal blocks of the Hessian: `len()` row-major `dim x dim` blocks.
    fn hess_blocks(&self, pos: &[f64], out: &mut [f64]);
    /// The dense Hessian, row-major `(len*dim) x (len*dim)`.
    fn hess_dense(&self, pos: &[f64], out: &mut [f64]);
    /// [`PositionCost::value_grad`] and [`PositionCost::hess_blocks`] at once, with the same
    /// results bit for bit; an implementation may share the work of the two.
    fn value_grad_hess_blocks(&self, pos: &[f64], grad: &mut [f64], blocks: &mut [f64]) -> f64 {
        let v = self.value_grad(pos, grad);
        self.hess_blocks(pos, blocks);
        v
    }
}

/// A separable quadratic `sum_i 0.5 (p_i - c_i)^T W (p_i - c_i)`: for solver tests with known optima
/// (a test fixture, behind the `testing` feature like [`crate::control::AttractRepelCost`]).
#[cfg(any(test, feature = "testing"))]
#[derive(Debug, Clone)]
pub struct QuadraticCost {
    /// Position dimension.
    pub dim: usize,
    /// Centres, stacked.
    pub centres: Vec<f64>,
    /// Weight matrix `W` (row-major `dim x dim`, symmetric positive semi-definite).
    pub w: Vec<f64>,
}

#[cfg(any(test, feature = "testing"))]
impl PositionCost for QuadraticCost {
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
        let d = self.dim;
        let mut v = 0.0;
        for i in 0..self.len() {
            for r in 0..d {
                let mut s = 0.0;
                for c in 0..d {
                    s += self.w[r * d + c] * (pos[i * d + c] - self.centres[i * d + c]);
                }
                grad[i * d + r] = s;
                v += 0.5 * s * (pos[i * d + r] - self.centres[i * d + r]);
            }
        }
        v
    }
    fn hess_blocks(&self, _pos: &[f64], out: &mut [f64]) {
        for blk in out.chunks_mut(self.dim * self.dim) {
            blk.copy_from_slice(&self.w);
        }
    }
    fn hess_dense(&self, _pos: &[f64], out: &mut [f64]) {
        let (d, n) = (self.dim, self.len() * self.dim);
        out.iter_mut().for_each(|v| *v = 0.0);
        for i in 0..self.len() {
            for r in 0..d {
                for c in 0..d {
                    out[(i * d + r) * n + i * d + c] = self.w[r * d + c];
                }
            }
        }
    }
}
