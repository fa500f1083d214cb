//! Vo & Ma's (2006) standard linear-Gaussian scenario: 4-D constant velocity `[x, vx, y, vy]`,
//! `T = 1 s`, `sigma_v = 5`, `R = 10^2 I`, `p_S = 0.99`, `p_D = 0.98`, region `[-1000, 1000]^2`,
//! `lambda_c = 10`, four birth components and twelve targets over 100 steps.
//!
//! Steps here are 0-based: Vo's step `s` is `k = s - 1`, so births at Vo's steps
//! 1, 1, 1, 20, 20, 20, 40, 40, 60, 60, 80, 80 are `k = 0, 0, 0, 19, ...`, and the two targets last
//! seen at Vo's step 70 have `death = 70` (absent from `k = 70`).

use super::params::{ComponentCap, PhdParams};
#[cfg(any(test, feature = "testing"))]
use super::sim::{SimParams, TargetSpec};
use crate::dynamics::LinearModel;
use crate::error::Result;
use crate::measurement::SensorModel;
use crate::mixture::Mixture;
use nalgebra::DMatrix;

/// Half-width of the surveillance region, m.
pub const REGION: f64 = 1000.0;
/// Mean clutter points per scan.
pub const CLUTTER_RATE: f64 = 10.0;
/// Vo's birth locations `(x, y)`.
pub const BIRTH_LOCATIONS: [[f64; 2]; 4] = [
    [0.0, 0.0],
    [400.0, -600.0],
    [-800.0, -200.0],
    [-200.0, 800.0],
];

/// Constant-velocity model, state `[x, vx, y, vy]`, control `[ax, ay]` (so `B = G`, the noise gain):
/// [`crate::dynamics::constant_velocity`].
pub fn cv_model(dt: f64) -> Result<LinearModel> {
    crate::dynamics::constant_velocity(dt)
}

/// White-acceleration process noise `sigma_v^2 G G^T` of [`cv_model`] (rank 2).
pub fn cv_process_noise(sigma_v: f64, dt: f64) -> DMatrix<f64> {
    let m = cv_model(dt.max(f64::MIN_POSITIVE)).expect("positive dt");
    &m.b * m.b.transpose() * (sigma_v * sigma_v)
}

/// Position measurement matrix of [`cv_model`]: `z = [x, y]`.
pub fn position_h() -> DMatrix<f64> {
    DMatrix::from_row_slice(2, 4, &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0])
}

/// Vo's birth intensity: weight 0.03 at each birth location, zero velocity, covariance diag(10^2).
pub fn birth_intensity() -> Mixture {
    let mut m = Mixture::new(4).expect("dimension 4");
    let cov: Vec<f64> = (0..16)
        .map(|i| if i % 5 == 0 { 100.0 } else { 0.0 })
        .collect();
    for [x, y] in BIRTH_LOCATIONS {
        m.push(0.03, &[x, 0.0, y, 0.0], &cov).expect("valid birth");
    }
    m
}

/// Vo & Ma's filter parameters: `T = 1e-5`, `U = 4`, gate `chi^2_2(0.999) = 13.8155`, extraction at
/// 0.5; the cap is sized from the expected cardinality (10 per target, at least 100).
pub fn phd_params() -> PhdParams {
    PhdParams {
        p_s: 0.99,
        sensor: sensor(CLUTTER_RATE),
        q: cv_process_noise(5.0, 1.0),
        birth: birth_intensity(),
        spawn: Vec::new(),
        prune_threshold: 1e-5,
        merge_threshold: 4.0,
        cap: ComponentCap::PerTarget {
            per_target: 10.0,
            min: 100,
        },
        gate: Some(13.8155),
        likelihood_cutoff: 1e-12,
        extraction_threshold: 0.5,
    }
}

/// Vo's twelve targets (his demo's initial states and birth/death schedule, 0-based).
#[cfg(any(test, feature = "testing"))]
pub fn standard_targets() -> Vec<TargetSpec> {
    #[rustfmt::skip]
    let specs: [([f64; 4], u64, Option<u64>); 12] = [
        ([0.0, 0.0, 0.0, -10.0], 0, Some(70)),
        ([400.0, -10.0, -600.0, 5.0], 0, None),
        ([-800.0, 20.0, -200.0, -5.0], 0, Some(70)),
        ([400.0, -7.0, -600.0, -4.0], 19, None),
        ([400.0, -2.5, -600.0, 10.0], 19, None),
        ([0.0, 7.5, 0.0, -5.0], 19, None),
        ([-800.0, 12.0, -200.0, 7.0], 39, None),
        ([-200.0, 15.0, 800.0, -10.0], 39, None),
        ([-800.0, 3.0, -200.0, 15.0], 59, None),
        ([-200.0, -3.0, 800.0, -15.0], 59, None),
        ([0.0, -20.0, 0.0, -15.0], 79, None),
        ([-200.0, 15.0, 800.0, -5.0], 79, None),
    ];
    specs
        .iter()
        .map(|(x0, birth, death)| TargetSpec {
            birth: *birth,
            death: *death,
            x0: x0.to_vec(),
        })
        .collect()
}

/// The sensor of the scenario: positions (`[x, y]`, [`position_h`]) with `R = 10^2 I`,
/// `p_D = 0.98`, `lambda_c` clutter points per scan uniform over `[-1000, 1000]^2`.
pub fn sensor(clutter_rate: f64) -> SensorModel {
    SensorModel {
        measured: vec![0, 2],
        p_detect: 0.98,
        noise: DMatrix::identity(2, 2) * 100.0,
        clutter_rate,
        region: vec![[-REGION, REGION]; 2],
    }
}

/// The scenario's simulation: 100 steps, Vo's targets, truth process noise `sigma_truth` (Vo's demo
/// uses noiseless truth, 0), targets leaving the region die.
#[cfg(any(test, feature = "testing"))]
pub fn sim_params(seed: u64, sigma_truth: f64) -> Result<SimParams> {
    Ok(SimParams {
        model: cv_model(1.0)?,
        process_noise: cv_process_noise(sigma_truth, 1.0),
        targets: standard_targets(),
        steps: 100,
        sensor: sensor(CLUTTER_RATE),
        seed,
        drop_outside: true,
    })
}

/// The scaling scene of the benchmarks: `n` constant-velocity targets (this model, `p_D = 0.98`,
/// `R = 10^2 I`, truth process noise `sigma_v = 1`) uniform in a square region sized to keep the
/// 80-target density (`[-1000, 1000]^2` up to 80 targets), `clutter` false alarms per scan, and
/// seven scans `k = 0..=6`.
#[cfg(any(test, feature = "testing"))]
#[derive(Debug, Clone)]
pub struct ScaleScene {
    /// Vo's filter parameters with this scene's sensor.
    pub params: PhdParams,
    /// The true initial states as a prior, one component of weight 1 per target (position
    /// variance 100, velocity variance 25).
    pub prior: Mixture,
    /// The scans.
    pub scans: Vec<Vec<Vec<f64>>>,
    /// The true states at each scan.
    pub truth: Vec<Vec<Vec<f64>>>,
}

/// The GM-PHD filter of the [`ScaleScene`] of `n` targets and `clutter` false alarms, run from
/// its prior over scans 1 to 5, and scan 6, the next to process: the steady state whose step
/// the scale benchmarks time. Also the scene's parameters.
#[cfg(any(test, feature = "testing"))]
pub fn warmed_scale_filter(
    n: usize,
    clutter: f64,
) -> Result<(PhdParams, super::GmPhd, Vec<Vec<f64>>)> {
    let ScaleScene {
        params,
        prior,
        scans,
        ..
    } = scale_scene(n, clutter)?;
    let model = cv_model(1.0)?;
    let mut filter = super::GmPhd::with_prior(params.clone(), prior)?;
    for scan in &scans[1..6] {
        filter.step(&model, None, scan)?;
    }
    Ok((params, filter, scans[6].clone()))
}

/// The [`ScaleScene`] of `n` targets and `clutter` false alarms per scan (deterministic).
#[cfg(any(test, feature = "testing"))]
pub fn scale_scene(n: usize, clutter: f64) -> Result<ScaleScene> {
    use crate::rng::{Stream, TickRng};
    let half = if n <= 80 {
        1000.0
    } else {
        1000.0 * (n as f64 / 80.0).sqrt()
    };
    let mut r = TickRng::new(42, Stream::Init, n as u64);
    let targets: Vec<TargetSpec> = (0..n)
        .map(|_| TargetSpec {
            birth: 0,
            death: None,
            x0: vec![
                r.uniform_in(-0.8 * half, 0.8 * half),
                5.0 * r.normal(),
                r.uniform_in(-0.8 * half, 0.8 * half),
                5.0 * r.normal(),
            ],
        })
        .collect();
    let mut sensor = sensor(clutter);
    sensor.region = vec![[-half, half]; 2];
    let sp = SimParams {
        model: cv_model(1.0)?,
        process_noise: cv_process_noise(1.0, 1.0),
        targets: targets.clone(),
        steps: 7,
        sensor: sensor.clone(),
        seed: 9,
        drop_outside: false,
    };
    let s = super::sim::simulate(&sp)?;
    let mut params = phd_params();
    params.sensor = sensor;
    let cov: Vec<f64> = (0..16)
        .map(|i| match i {
            0 | 10 => 100.0,
            5 | 15 => 25.0,
            _ => 0.0,
        })
        .collect();
    let mut prior = Mixture::new(4)?;
    for t in &targets {
        prior.push(1.0, &t.x0, &cov)?;
    }
    Ok(ScaleScene {
        params,
        prior,
        scans: s.scans.into_iter().map(|sc| sc.z).collect(),
        truth: s.truth.into_iter().map(|t| t.x).collect(),
    })
}
