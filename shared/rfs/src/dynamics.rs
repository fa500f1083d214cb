//! Linear agent dynamics discretised with a zero-order hold: the 2-D double integrator and
//! Clohessy-Wiltshire relative motion.
//!
//! Every agent (and every mixture component) shares one `(A, B)` pair, so the swarm's dynamics are
//! block diagonal: algorithms apply the per-agent matrices component by component.

use crate::error::{Result, RfsError, ensure_finite};
use nalgebra::DMatrix;

/// A discrete linear time-invariant agent model `x' = A x + B u`.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearModel {
    /// Human-readable model name.
    pub name: String,
    /// Time step of the discretisation, s.
    pub dt: f64,
    /// Discrete state matrix, `nx x nx`.
    pub a: DMatrix<f64>,
    /// Discrete input matrix, `nx x nu`.
    pub b: DMatrix<f64>,
    /// Indices of the position coordinates within the state.
    pub position_indices: Vec<usize>,
    /// Indices of the velocity coordinates within the state.
    pub velocity_indices: Vec<usize>,
}

impl LinearModel {
    /// Column names of the state in the run directory: `x, y, z` at the position indices,
    /// `vx, vy, vz` at the velocity indices, `s<i>` for any other entry.
    pub fn state_names(&self) -> Vec<String> {
        let mut names: Vec<String> = (0..self.nx()).map(|i| format!("s{i}")).collect();
        for (set, prefix) in [(&self.position_indices, ""), (&self.velocity_indices, "v")] {
            for (a, &i) in set.iter().enumerate() {
                if let (Some(axis), Some(slot)) = (["x", "y", "z"].get(a), names.get_mut(i)) {
                    *slot = format!("{prefix}{axis}");
                }
            }
        }
        names
    }

    /// Column names of the control: `ax, ay, az` for accelerations on the position axes (a model
    /// with velocities and one input per position axis), `u<i>` otherwise.
    pub fn control_names(&self) -> Vec<String> {
        let d = self.position_indices.len();
        let accel = !self.velocity_indices.is_empty() && self.nu() == d && d <= 3;
        (0..self.nu())
            .map(|i| {
                if accel {
                    format!("a{}", ["x", "y", "z"][i])
                } else {
                    format!("u{i}")
                }
            })
            .collect()
    }

    /// State dimension.
    pub fn nx(&self) -> usize {
        self.a.nrows()
    }
    /// Control dimension.
    pub fn nu(&self) -> usize {
        self.b.ncols()
    }

    /// `x' = A x + B u` for one agent, written into `out`.
    pub fn step_into(&self, x: &[f64], u: &[f64], out: &mut [f64]) {
        for (r, o) in out.iter_mut().enumerate().take(self.nx()) {
            let ax: f64 = x
                .iter()
                .enumerate()
                .map(|(c, xc)| self.a[(r, c)] * xc)
                .sum();
            let bu: f64 = u
                .iter()
                .enumerate()
                .map(|(c, uc)| self.b[(r, c)] * uc)
                .sum();
            *o = ax + bu;
        }
    }

    /// `x' = A x + B u` for one agent.
    pub fn step(&self, x: &[f64], u: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; self.nx()];
        self.step_into(x, u, &mut out);
        out
    }

    /// The model over `m` steps with the control held: `A^m` and `sum_{j<m} A^j B`, with the process
    /// noise `q` (per step, `nx x nx`) accumulated over the same steps, `sum_{j<m} A^j Q A^j^T`
    /// (symmetrised). By repeated squaring: `O(log m)` products. `m = 0` is the identity.
    pub fn over_steps(&self, m: u64, q: &DMatrix<f64>) -> Result<(LinearModel, DMatrix<f64>)> {
        let n = self.nx();
        if q.shape() != (n, n) {
            return Err(RfsError::dimension("process noise", n * n, q.len()));
        }
        // (A, B, Q) over k steps; `then(first, second)` is `first` followed by `second`.
        let then = |first: &(DMatrix<f64>, DMatrix<f64>, DMatrix<f64>),
                    second: &(DMatrix<f64>, DMatrix<f64>, DMatrix<f64>)| {
            let (a1, b1, q1) = first;
            let (a2, b2, q2) = second;
            let qs = a2 * q1 * a2.transpose() + q2;
            (a2 * a1, a2 * b1 + b2, (&qs + qs.transpose()) * 0.5)
        };
        let mut acc = (
            DMatrix::identity(n, n),
            DMatrix::zeros(n, self.nu()),
            DMatrix::zeros(n, n),
        );
        let mut base = (self.a.clone(), self.b.clone(), (q + q.transpose()) * 0.5);
        let mut left = m;
        while left > 0 {
            if left & 1 == 1 {
                acc = then(&acc, &base);
            }
            left >>= 1;
            if left > 0 {
                base = then(&base, &base);
            }
        }
        let (a, b, qm) = acc;
        let model = LinearModel {
            name: self.name.clone(),
            dt: self.dt * m as f64,
            a,
            b,
            position_indices: self.position_indices.clone(),
            velocity_indices: self.velocity_indices.clone(),
        };
        ensure_finite("dynamics over the interval", model.a.as_slice())?;
        ensure_finite("process noise over the interval", qm.as_slice())?;
        Ok((model, qm))
    }

    /// Covariance propagation `P' = A P A^T + Sigma` (row-major slices).
    pub fn propagate_cov(&self, p: &[f64], sigma: &[f64]) -> Vec<f64> {
        let n = self.nx();
        let pm = DMatrix::from_row_slice(n, n, p);
        let sm = DMatrix::from_row_slice(n, n, sigma);
        let out = &self.a * pm * self.a.transpose() + sm;
        let mut v = vec![0.0; n * n];
        for r in 0..n {
            for c in 0..n {
                // Symmetrise: round-off must not make a covariance fail the symmetry check later.
                v[r * n + c] = 0.5 * (out[(r, c)] + out[(c, r)]);
            }
        }
        v
    }
}

/// Zero-order-hold discretisation of `x_dot = A_c x + B_c u` over `dt`, through the exact matrix
/// exponential of the augmented matrix `[[A_c, B_c], [0, 0]] dt`.
pub fn zoh(ac: &DMatrix<f64>, bc: &DMatrix<f64>, dt: f64) -> Result<(DMatrix<f64>, DMatrix<f64>)> {
    let (n, m) = (ac.nrows(), bc.ncols());
    if ac.ncols() != n {
        return Err(RfsError::dimension("A_c columns", n, ac.ncols()));
    }
    if bc.nrows() != n {
        return Err(RfsError::dimension("B_c rows", n, bc.nrows()));
    }
    if !(dt.is_finite() && dt > 0.0) {
        return Err(RfsError::invalid(
            "dt",
            format!("{dt} is not a positive number"),
        ));
    }
    let mut aug = DMatrix::zeros(n + m, n + m);
    aug.view_mut((0, 0), (n, n)).copy_from(&(ac * dt));
    aug.view_mut((0, n), (n, m)).copy_from(&(bc * dt));
    let e = aug.exp();
    Ok((
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, m)).into_owned(),
    ))
}

/// Continuous 2-D double integrator, state `[x, y, vx, vy]`, control `[ax, ay]`.
pub fn double_integrator_continuous() -> (DMatrix<f64>, DMatrix<f64>) {
    let mut ac = DMatrix::zeros(4, 4);
    ac[(0, 2)] = 1.0;
    ac[(1, 3)] = 1.0;
    let mut bc = DMatrix::zeros(4, 2);
    bc[(2, 0)] = 1.0;
    bc[(3, 1)] = 1.0;
    (ac, bc)
}

/// The discrete 2-D double integrator (the paper's acceleration model).
pub fn double_integrator(dt: f64) -> Result<LinearModel> {
    let (ac, bc) = double_integrator_continuous();
    let (a, b) = zoh(&ac, &bc, dt)?;
    Ok(LinearModel {
        name: "double_integrator".into(),
        dt,
        a,
        b,
        position_indices: vec![0, 1],
        velocity_indices: vec![2, 3],
    })
}

/// The discrete 2-D constant-velocity model of Vo & Ma's tracking demo, state `[x, vx, y, vy]`,
/// control `[ax, ay]` (white-acceleration input).
pub fn constant_velocity(dt: f64) -> Result<LinearModel> {
    let mut ac = DMatrix::zeros(4, 4);
    ac[(0, 1)] = 1.0;
    ac[(2, 3)] = 1.0;
    let mut bc = DMatrix::zeros(4, 2);
    bc[(1, 0)] = 1.0;
    bc[(3, 1)] = 1.0;
    let (a, b) = zoh(&ac, &bc, dt)?;
    Ok(LinearModel {
        name: "constant_velocity".into(),
        dt,
        a,
        b,
        position_indices: vec![0, 2],
        velocity_indices: vec![1, 3],
    })
}

/// Continuous Clohessy-Wiltshire model, state `[x, y, z, vx, vy, vz]` (LVLH), control `[ax, ay, az]`.
pub fn clohessy_wiltshire_continuous(n: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let mut ac = DMatrix::zeros(6, 6);
    for i in 0..3 {
        ac[(i, i + 3)] = 1.0;
    }
    ac[(3, 0)] = 3.0 * n * n;
    ac[(3, 4)] = 2.0 * n;
    ac[(4, 3)] = -2.0 * n;
    ac[(5, 2)] = -n * n;
    let mut bc = DMatrix::zeros(6, 3);
    for i in 0..3 {
        bc[(i + 3, i)] = 1.0;
    }
    (ac, bc)
}

/// The discrete Clohessy-Wiltshire model with mean motion `n` (rad/s).
pub fn clohessy_wiltshire(n: f64, dt: f64) -> Result<LinearModel> {
    if !(n.is_finite() && n > 0.0) {
        return Err(RfsError::invalid(
            "mean motion n",
            format!("{n} is not a positive number"),
        ));
    }
    let (ac, bc) = clohessy_wiltshire_continuous(n);
    let (a, b) = zoh(&ac, &bc, dt)?;
    Ok(LinearModel {
        name: "clohessy_wiltshire".into(),
        dt,
        a,
        b,
        position_indices: vec![0, 1, 2],
        velocity_indices: vec![3, 4, 5],
    })
}

/// Mean motion of a circular orbit, `n = sqrt(mu / a^3)`.
pub fn mean_motion(mu: f64, radius: f64) -> Result<f64> {
    if !(mu > 0.0 && radius > 0.0 && mu.is_finite() && radius.is_finite()) {
        return Err(RfsError::invalid(
            "mean motion",
            "mu and the orbit radius must be positive",
        ));
    }
    Ok((mu / radius.powi(3)).sqrt())
}

/// The closed-form Clohessy-Wiltshire state-transition matrix over `t` (for tests and checks).
pub fn cw_state_transition(n: f64, t: f64) -> DMatrix<f64> {
    let (s, c) = (n * t).sin_cos();
    #[rustfmt::skip]
    let m = [
        4.0 - 3.0 * c,        0.0, 0.0,   s / n,                   2.0 * (1.0 - c) / n,           0.0,
        6.0 * (s - n * t),    1.0, 0.0,   -2.0 * (1.0 - c) / n,    (4.0 * s - 3.0 * n * t) / n,   0.0,
        0.0,                  0.0, c,     0.0,                     0.0,                           s / n,
        3.0 * n * s,          0.0, 0.0,   c,                       2.0 * s,                       0.0,
        -6.0 * n * (1.0 - c), 0.0, 0.0,   -2.0 * s,                4.0 * c - 3.0,                 0.0,
        0.0,                  0.0, -n * s, 0.0,                    0.0,                           c,
    ];
    DMatrix::from_row_slice(6, 6, &m)
}
