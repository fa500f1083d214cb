//! Simulated truth and scans for the filter's tests and benchmarks (feature `testing`): targets
//! with explicit births and deaths moving under a [`LinearModel`] with process noise, seen by a
//! [`SensorModel`] (detections with probability `p_D`, `z = H x + v`, `v ~ N(0, R)`, Poisson
//! clutter uniform over the region).
//!
//! Built on the stages' code: a target moves by the plant's [`move_agent`], a detection is the
//! sensor model's [`SensorModel::measure`] and the clutter its [`SensorModel::clutter`]. What
//! differs from the closed loop's plant and sensor stages is kept, so that the simulated data stay
//! what they were:
//! - all randomness comes from [`TickRng::new(seed, Stream::Scans, tick)`](crate::rng::TickRng):
//!   the truth at step `k` draws from tick `2k`, the sensor from tick `2k + 1`, so the same seed
//!   gives the same data and changing the sensor does not change the truth;
//! - targets are born and die by their [`TargetSpec`] (a target draws no noise at its death step;
//!   the plant moves every agent alive before its schedule), and with `drop_outside` a target whose
//!   measurement leaves the region dies;
//! - the process noise may be singular (`sigma_v^2 G G^T`): it is drawn through an
//!   eigen-decomposition factor, where the plant takes a Cholesky factor;
//! - measurement noise is drawn for detected targets only (the sensor stage draws it for every
//!   agent, so that its stream does not depend on the detections).

use super::io::{Scan, TruthFrame};
use crate::dynamics::LinearModel;
use crate::error::{Result, RfsError, ensure_finite};
use crate::linalg::row_major as to_row_major;
use crate::measurement::SensorModel;
use crate::rng::{Stream, TickRng};
// Up a floor, on purpose: simulated truth moves exactly as the plant moves its agents (the same
// zero-order hold and process noise), so `supervisor scans` and `run` simulate the same targets.
use crate::stages::plant::{MoveScratch, NoiseFactor, move_agent};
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
#[allow(clippy::needless_range_loop)]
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
    p.sensor.validate(nx)?;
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
    let g = psd_factor("truth process noise", &p.process_noise, nx)?;
    let lr = s.noise_chol()?;
    let zero_u = vec![0.0; p.model.nu()];
    let mut states: Vec<Option<Vec<f64>>> = vec![None; p.targets.len()];
    let mut gone = vec![false; p.targets.len()];
    let mut truth = Vec::with_capacity(p.steps as usize);
    let mut scans = Vec::with_capacity(p.steps as usize);
    let mut scratch = MoveScratch::new(nx);
    let inside = |x: &[f64]| {
        s.measured
            .iter()
            .zip(&s.region)
            .all(|(&i, [lo, hi])| x[i] >= *lo && x[i] <= *hi)
    };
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
                let noise = Some(NoiseFactor::Full(&g));
                move_agent(&p.model, x, &zero_u, noise, &mut trng, &mut scratch);
            }
            if let Some(x) = &states[i] {
                if p.drop_outside && !inside(x) {
                    states[i] = None;
                    gone[i] = true;
                    continue;
                }
                frame.x.push(x.clone());
                if let Some(ids) = frame.id.as_mut() {
                    ids.push(i as u64);
                }
            }
        }
        let mut srng = TickRng::new(p.seed, Stream::Scans, 2 * k + 1);
        let mut zs = Vec::new();
        let mut v = vec![0.0; s.nz()];
        for x in &frame.x {
            if srng.bernoulli(s.p_detect) {
                srng.correlated_normal(&lr, &mut v);
                zs.push(s.measure(x, &v));
            }
        }
        s.clutter(&mut srng, &mut zs);
        scans.push(Scan { k, t, z: zs });
        truth.push(frame);
    }
    Ok(Simulation { truth, scans })
}
