//! Simulated truth and scans: targets with explicit births and deaths moving under a
//! [`LinearModel`] with process noise, detected with probability `p_D` through `z = H x + v`,
//! `v ~ N(0, R)`, plus Poisson clutter uniform over a rectangular region.
//!
//! All randomness comes from [`TickRng::new(seed, Stream::Scans, tick)`](crate::rng::TickRng): the
//! truth at step `k` draws from tick `2k`, the sensor from tick `2k + 1`, so the same seed gives the
//! same data and changing the sensor does not change the truth.
#![allow(clippy::needless_range_loop)]

use super::io::{Scan, TruthFrame};
use super::params::to_row_major;
use crate::dynamics::LinearModel;
use crate::error::{Result, RfsError, ensure_finite};
use crate::rng::{Stream, TickRng};
use nalgebra::{DMatrix, SymmetricEigen};

/// One target of the truth model: present for `birth <= k < death`.
#[derive(Debug, Clone, PartialEq)]
pub struct TargetSpec {
    /// First step at which the target exists.
    pub birth: u64,
    /// First step at which it no longer exists (`None`: never dies).
    pub death: Option<u64>,
    /// Its state at the birth step.
    pub x0: Vec<f64>,
}

/// The sensor: linear-Gaussian detections and uniform Poisson clutter.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorModel {
    /// Measurement matrix `H`, `nz x nx`.
    pub h: DMatrix<f64>,
    /// Measurement noise `R`, `nz x nz`, symmetric positive definite.
    pub r: DMatrix<f64>,
    /// Detection probability.
    pub p_d: f64,
    /// Mean number of clutter points per scan (`lambda_c`).
    pub clutter_rate: f64,
    /// Surveillance region `[lo, hi]` per measurement coordinate (clutter is uniform over it).
    pub region: Vec<[f64; 2]>,
}

impl SensorModel {
    /// Volume of the surveillance region (so `kappa = clutter_rate / volume`).
    pub fn volume(&self) -> f64 {
        self.region.iter().map(|[lo, hi]| hi - lo).product()
    }
    /// The clutter intensity `lambda_c / V`.
    pub fn kappa(&self) -> f64 {
        self.clutter_rate / self.volume()
    }
}

/// Everything a simulation needs.
#[derive(Debug, Clone, PartialEq)]
pub struct SimParams {
    /// Target motion (zero control).
    pub model: LinearModel,
    /// Truth process noise, `nx x nx`, symmetric positive semi-definite.
    pub process_noise: DMatrix<f64>,
    /// The targets, in the order the truth frames list them.
    pub targets: Vec<TargetSpec>,
    /// Number of steps; scans and truth frames for `k = 0..steps`.
    pub steps: u64,
    /// The sensor.
    pub sensor: SensorModel,
    /// Scenario seed.
    pub seed: u64,
    /// When true, a target whose noiseless measurement `H x` leaves the region dies there.
    pub drop_outside: bool,
}

/// Simulated truth and scans, one of each per step.
#[derive(Debug, Clone, PartialEq)]
pub struct Simulation {
    /// True states per step (ids are indices into [`SimParams::targets`]).
    pub truth: Vec<TruthFrame>,
    /// Scans per step: detections in target order, then clutter.
    pub scans: Vec<Scan>,
}

/// A factor `G` with `G G^T = M` for a symmetric positive semi-definite `M` (eigen-decomposition, so
/// singular `M` such as `sigma^2 B B^T` work).
fn psd_factor(what: &str, m: &DMatrix<f64>, n: usize) -> Result<Vec<f64>> {
    if m.shape() != (n, n) {
        return Err(RfsError::dimension(what, n * n, m.len()));
    }
    ensure_finite(what, m.as_slice())?;
    crate::gaussian::check_symmetric(what, &to_row_major(m), n)?;
    let eig = SymmetricEigen::new(m.clone());
    let scale = m.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
    let mut g = vec![0.0; n * n];
    for j in 0..n {
        let lam = eig.eigenvalues[j];
        if lam < -1e-9 * scale.max(f64::MIN_POSITIVE) {
            return Err(RfsError::invalid(what, "not positive semi-definite"));
        }
        let s = lam.max(0.0).sqrt();
        for i in 0..n {
            g[i * n + j] = eig.eigenvectors[(i, j)] * s;
        }
    }
    Ok(g)
}

fn validate(p: &SimParams) -> Result<()> {
    let nx = p.model.nx();
    let s = &p.sensor;
    let nz = s.h.nrows();
    if s.h.ncols() != nx {
        return Err(RfsError::dimension("sensor H columns", nx, s.h.ncols()));
    }
    ensure_finite("sensor H", s.h.as_slice())?;
    if !(s.p_d.is_finite() && (0.0..=1.0).contains(&s.p_d)) {
        return Err(RfsError::invalid(
            "sensor p_D",
            format!("{} is outside [0, 1]", s.p_d),
        ));
    }
    if !(s.clutter_rate.is_finite() && s.clutter_rate >= 0.0) {
        return Err(RfsError::invalid(
            "clutter rate",
            format!("{} is not a finite non-negative number", s.clutter_rate),
        ));
    }
    if s.region.len() != nz {
        return Err(RfsError::dimension("sensor region", nz, s.region.len()));
    }
    for (i, [lo, hi]) in s.region.iter().enumerate() {
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(RfsError::invalid(
                format!("sensor region coordinate {i}"),
                format!("[{lo}, {hi}] is not a finite non-empty interval"),
            ));
        }
    }
    for (i, t) in p.targets.iter().enumerate() {
        if t.x0.len() != nx {
            return Err(RfsError::dimension(
                format!("target {i} x0"),
                nx,
                t.x0.len(),
            ));
        }
        ensure_finite(&format!("target {i} x0"), &t.x0)?;
        if let Some(d) = t.death
            && d <= t.birth
        {
            return Err(RfsError::invalid(
                format!("target {i}"),
                format!("death {d} is not after birth {}", t.birth),
            ));
        }
    }
    Ok(())
}

/// Simulates truth and scans for `k = 0..steps`.
pub fn simulate(p: &SimParams) -> Result<Simulation> {
    validate(p)?;
    let nx = p.model.nx();
    let s = &p.sensor;
    let nz = s.h.nrows();
    let g = psd_factor("truth process noise", &p.process_noise, nx)?;
    let rl = crate::gaussian::cholesky("sensor R", &to_row_major(&s.r), nz)?;
    let mut lr = vec![0.0; nz * nz];
    let l = rl.l();
    for i in 0..nz {
        for j in 0..nz {
            lr[i * nz + j] = l[(i, j)];
        }
    }
    let h = to_row_major(&s.h);
    let zero_u = vec![0.0; p.model.nu()];
    let mut states: Vec<Option<Vec<f64>>> = vec![None; p.targets.len()];
    let mut gone = vec![false; p.targets.len()];
    let mut truth = Vec::with_capacity(p.steps as usize);
    let mut scans = Vec::with_capacity(p.steps as usize);
    let mut noise = vec![0.0; nx];
    let mut next = vec![0.0; nx];
    let measure = |x: &[f64], out: &mut [f64]| {
        for r in 0..nz {
            out[r] = (0..nx).map(|c| h[r * nx + c] * x[c]).sum();
        }
    };
    let mut hx = vec![0.0; nz];
    for k in 0..p.steps {
        let t = k as f64 * p.model.dt;
        let mut trng = TickRng::new(p.seed, Stream::Scans, 2 * k);
        let mut frame = TruthFrame {
            k,
            t,
            x: Vec::new(),
            id: Some(Vec::new()),
        };
        for (i, spec) in p.targets.iter().enumerate() {
            if gone[i] {
                continue;
            }
            if spec.death.is_some_and(|d| k >= d) {
                states[i] = None;
                gone[i] = true;
                continue;
            }
            if k == spec.birth {
                states[i] = Some(spec.x0.clone());
            } else if let Some(x) = states[i].as_mut() {
                p.model.step_into(x, &zero_u, &mut next);
                let z: Vec<f64> = (0..nx).map(|_| trng.normal()).collect();
                for r in 0..nx {
                    noise[r] = (0..nx).map(|c| g[r * nx + c] * z[c]).sum();
                }
                for r in 0..nx {
                    x[r] = next[r] + noise[r];
                }
            }
            if let Some(x) = &states[i] {
                if p.drop_outside {
                    measure(x, &mut hx);
                    let inside = hx
                        .iter()
                        .zip(&s.region)
                        .all(|(v, [lo, hi])| *v >= *lo && *v <= *hi);
                    if !inside {
                        states[i] = None;
                        gone[i] = true;
                        continue;
                    }
                }
                frame.x.push(x.clone());
                if let Some(ids) = frame.id.as_mut() {
                    ids.push(i as u64);
                }
            }
        }
        let mut srng = TickRng::new(p.seed, Stream::Scans, 2 * k + 1);
        let mut zs = Vec::new();
        let mut v = vec![0.0; nz];
        for x in &frame.x {
            if srng.bernoulli(s.p_d) {
                measure(x, &mut hx);
                srng.correlated_normal(&lr, &mut v);
                zs.push(hx.iter().zip(&v).map(|(a, b)| a + b).collect());
            }
        }
        let nc = srng.poisson(s.clutter_rate);
        for _ in 0..nc {
            zs.push(
                s.region
                    .iter()
                    .map(|[lo, hi]| srng.uniform_in(*lo, *hi))
                    .collect(),
            );
        }
        scans.push(Scan { k, t, z: zs });
        truth.push(frame);
    }
    Ok(Simulation { truth, scans })
}
