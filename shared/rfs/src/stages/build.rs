//! A [`Scenario`] turned into its stages: the one place that reads the scenario's `[plant]`,
//! `[sensor]`, `[filter]`, `[distance]` and `[controller]` sections and maps them onto the stages'
//! configurations. Errors name the file and the key.

use super::chain::Stages;
use super::controller::{ControllerStage, Policy};
use super::estimator::Estimator;
use super::plant::{Birth, Death, Plant, PlantConfig};
use super::sensor::SensorConfig;
use crate::control::{
    HessianMode, Ilqr, IlqrController, IlqrMode, IlqrOptions, QnMpc, QnMpcOptions, WarmStart,
};
use crate::distance::{DistanceSpec, EvalOptions};
use crate::error::{Result, RfsError};
use crate::lmb::{Lmb, LmbParams};
use crate::measurement::SensorModel;
use crate::mixture::Mixture;
use crate::phd::{ComponentCap, GmPhd, PhdParams};
use crate::scenario::{
    AssignmentKind, ControllerKind, ControllerSection, DistanceKind, DistanceSection, FilterKind,
    HessianKind, IlqrModeKind, InitKind, Scenario, WarmStartKind,
};
use nalgebra::DMatrix;

/// All four stages of a scenario.
pub fn stages(s: &Scenario) -> Result<Stages> {
    Ok(Stages::new(
        plant(s)?,
        sensor(s)?,
        estimator(s)?,
        controller(s)?,
    ))
}

/// An error of scenario `s` at `key`.
fn scenario_error(s: &Scenario, key: &str, problem: impl ToString) -> RfsError {
    RfsError::Scenario {
        file: s.file.clone(),
        key: key.into(),
        problem: problem.to_string(),
    }
}

/// The row-major lower Cholesky factor of the SPD `d x d` matrix `m`.
fn lower_cholesky(what: &str, m: &[f64], d: usize) -> Result<Vec<f64>> {
    let c = crate::gaussian::cholesky(what, m, d)?;
    let l = c.l();
    let mut out = vec![0.0; d * d];
    for r in 0..d {
        for k in 0..=r {
            out[r * d + k] = l[(r, k)];
        }
    }
    Ok(out)
}

/// The plant: the initial agents, `[plant]` process noise, scheduled births and deaths.
pub fn plant(s: &Scenario) -> Result<Plant> {
    s.require_swarm()?;
    let nx = s.model.nx();
    let bad = |key: &str, e: RfsError| scenario_error(s, key, e);
    let plant_spec = s.spec.plant.clone().unwrap_or_default();
    let noise_chol = match &plant_spec.process_noise {
        Some(c) => {
            let m = c
                .to_matrix(nx)
                .map_err(|p| bad("plant.process_noise", RfsError::invalid("covariance", p)))?;
            if m.iter().all(|v| *v == 0.0) {
                vec![]
            } else {
                lower_cholesky("process noise", &m, nx)
                    .map_err(|e| bad("plant.process_noise", e))?
            }
        }
        None => vec![],
    };
    let mut births = Vec::new();
    for (i, b) in plant_spec.births.iter().enumerate() {
        let key = format!("plant.births[{i}]");
        if b.mean.len() != nx {
            return Err(bad(&key, RfsError::dimension("mean", nx, b.mean.len())));
        }
        let spread_chol = match &b.cov {
            Some(c) => {
                let m = c
                    .to_matrix(nx)
                    .map_err(|p| bad(&key, RfsError::invalid("cov", p)))?;
                lower_cholesky("birth spread", &m, nx).map_err(|e| bad(&key, e))?
            }
            None => vec![],
        };
        births.push(Birth {
            k: b.k,
            count: b.count,
            mean: b.mean.clone(),
            spread_chol,
        });
    }
    let deaths = plant_spec
        .deaths
        .iter()
        .map(|d| Death {
            k: d.k,
            ids: d.ids.clone(),
            count: d.count,
        })
        .collect();
    let initial: Vec<Vec<f64>> = (0..s.initial.len())
        .map(|i| s.initial.mean(i).to_vec())
        .collect();
    Plant::new(
        PlantConfig {
            model: s.model.clone(),
            noise_chol,
            births,
            deaths,
            seed: s.spec.seed,
        },
        &initial,
    )
}

/// The sensor, if the scenario has a `[sensor]` section.
pub fn sensor(s: &Scenario) -> Result<Option<SensorConfig>> {
    let Some(model) = sensor_model(s)? else {
        return Ok(None);
    };
    SensorConfig::new(model, s.model.nx(), s.spec.seed)
        .map(Some)
        .map_err(|e| scenario_error(s, "sensor", e))
}

/// The `[sensor]` section as the sensor's model: it measures the model's positions. Every check
/// names its key.
pub fn sensor_model(s: &Scenario) -> Result<Option<SensorModel>> {
    let bad = |key: &str, e: RfsError| scenario_error(s, key, e);
    let Some(sn) = &s.spec.sensor else {
        return Ok(None);
    };
    let nz = s.model.position_indices.len();
    let noise = sn
        .noise
        .to_matrix(nz)
        .map_err(|p| bad("sensor.noise", RfsError::invalid("covariance", p)))?;
    if sn.region.len() != nz {
        return Err(bad(
            "sensor.region",
            RfsError::dimension("region axes", nz, sn.region.len()),
        ));
    }
    if sn
        .region
        .iter()
        .any(|[lo, hi]| !(lo.is_finite() && hi.is_finite() && lo < hi))
    {
        return Err(bad(
            "sensor.region",
            RfsError::invalid("region", "every axis needs finite lo < hi"),
        ));
    }
    if !(0.0..=1.0).contains(&sn.p_detect) {
        return Err(bad(
            "sensor.p_detect",
            RfsError::invalid("probability", "must be in [0, 1]"),
        ));
    }
    if !(sn.clutter_rate.is_finite() && sn.clutter_rate >= 0.0) {
        return Err(bad(
            "sensor.clutter_rate",
            RfsError::invalid("rate", "must be a finite non-negative number"),
        ));
    }
    let model = SensorModel {
        measured: s.model.position_indices.clone(),
        p_detect: sn.p_detect,
        noise: DMatrix::from_row_slice(nz, nz, &noise),
        clutter_rate: sn.clutter_rate,
        region: sn.region.clone(),
    };
    let volume = model.volume();
    if !(volume > 0.0 && volume.is_finite()) {
        return Err(bad(
            "sensor.region",
            RfsError::invalid(
                "region",
                format!("volume {volume} is not positive and finite"),
            ),
        ));
    }
    model.noise_chol().map_err(|e| bad("sensor.noise", e))?;
    Ok(Some(model))
}

/// The estimator: perfect information unless `[filter] kind = "phd"`.
pub fn estimator(s: &Scenario) -> Result<Estimator> {
    let nx = s.model.nx();
    let bad = |key: &str, e: RfsError| scenario_error(s, key, e);
    let default_cov = s
        .spec
        .initial
        .cov
        .to_matrix(nx)
        .map_err(|p| bad("initial.cov", RfsError::invalid("covariance", p)))?;
    Ok(match s.spec.filter.as_ref().map(|f| f.kind) {
        None | Some(FilterKind::Perfect) => Estimator::Perfect {
            cov: default_cov,
            nx,
        },
        Some(FilterKind::Phd) => {
            let filter = GmPhd::with_prior(phd_params(s)?, s.initial.clone())
                .map_err(|e| bad("filter", e))?;
            Estimator::Phd {
                filter: Box::new(filter),
                model: s.model.clone(),
            }
        }
        Some(FilterKind::Lmb) => {
            let filter =
                Lmb::with_prior(lmb_params(s)?, &s.initial).map_err(|e| bad("filter", e))?;
            Estimator::Lmb {
                filter: Box::new(filter),
                model: s.model.clone(),
            }
        }
    })
}

/// How the plant gives the controls to the agents: one to one for the labeled filter's tracks.
pub fn control_rule(s: &Scenario) -> super::ControlRule {
    match s.spec.filter.as_ref().map(|f| f.kind) {
        Some(FilterKind::Lmb) => super::ControlRule::OneToOne,
        _ => super::ControlRule::Responsibility,
    }
}

/// The labeled filter's parameters: the GM-PHD's (model, sensor, births, gate, the per-track
/// reduction) and `[filter]`'s `existence_prune`, `track_components`, `hypotheses`,
/// `gibbs_sweeps`; the Gibbs draws are keyed by the scenario's seed.
pub fn lmb_params(s: &Scenario) -> Result<LmbParams> {
    let f = s
        .spec
        .filter
        .as_ref()
        .ok_or_else(|| scenario_error(s, "filter", "missing section".to_string()))?;
    let mut p = LmbParams::new(phd_params(s)?);
    p.existence_prune = f.existence_prune.unwrap_or(p.existence_prune);
    p.track_components = f.track_components.unwrap_or(p.track_components);
    p.hypotheses = f.hypotheses.unwrap_or(p.hypotheses);
    p.gibbs_sweeps = f.gibbs_sweeps.unwrap_or(p.gibbs_sweeps);
    p.seed = s.spec.seed;
    p.validate().map_err(|e| scenario_error(s, "filter", e))?;
    Ok(p)
}

/// The GM-PHD parameters: `[filter]` for the filter's own settings, `[sensor]` (the sensor's
/// [`SensorModel`], as the sensor stage has it) for the measurement model.
pub fn phd_params(s: &Scenario) -> Result<PhdParams> {
    let bad = |key: &str, p: String| scenario_error(s, key, p);
    let f = s
        .spec
        .filter
        .as_ref()
        .ok_or_else(|| bad("filter", "missing section".into()))?;
    let sensor = sensor_model(s)?.ok_or_else(|| {
        bad(
            "sensor",
            "the GM-PHD filter needs a [sensor] section".into(),
        )
    })?;
    let nx = s.model.nx();
    let q = match &f.process_noise {
        Some(c) => c
            .to_matrix(nx)
            .map_err(|p| bad("filter.process_noise", p.into()))?,
        None => vec![0.0; nx * nx],
    };
    let mut birth = Mixture::new(nx)?;
    for (i, b) in f.births.iter().enumerate() {
        let key = format!("filter.births[{i}]");
        let cov = match &b.cov {
            Some(c) => c
                .to_matrix(nx)
                .map_err(|p| bad(&format!("{key}.cov"), p.into()))?,
            None => {
                return Err(bad(
                    &format!("{key}.cov"),
                    "a birth component needs a covariance".into(),
                ));
            }
        };
        birth
            .push(b.weight.unwrap_or(0.03), &b.mean, &cov)
            .map_err(|e| bad(&key, e.to_string()))?;
    }
    let p = PhdParams {
        p_s: f.p_survive.unwrap_or(1.0),
        sensor,
        q: DMatrix::from_row_slice(nx, nx, &q),
        birth,
        spawn: Vec::new(),
        prune_threshold: f.prune_threshold.unwrap_or(1e-5),
        merge_threshold: f.merge_threshold.unwrap_or(4.0),
        cap: match f.max_components {
            Some(n) => ComponentCap::Fixed(n),
            None => ComponentCap::PerTarget {
                per_target: 10.0,
                min: 100,
            },
        },
        gate: f.gate,
        likelihood_cutoff: 1e-12,
        extraction_threshold: f.extract_threshold.unwrap_or(0.5),
    };
    p.validate().map_err(|e| bad("filter", e.to_string()))?;
    Ok(p)
}

/// The distance of a `[distance]` section, as written (before `normalise_log`).
pub fn distance_spec(d: &DistanceSection) -> DistanceSpec {
    DistanceSpec {
        kind: d.kind,
        self_weight: d.self_weight,
        cross_weight: d.cross_weight.unwrap_or(d.self_weight),
        desired_weight: d.self_weight,
        alpha: if d.kind == DistanceKind::L2Quadratic {
            d.alpha
        } else {
            0.0
        },
        include_desired_self: d.include_desired_self,
    }
}

/// The controller stage: `[controller]` on the `[distance]` to `[desired]`.
pub fn controller(s: &Scenario) -> Result<ControllerStage> {
    s.require_control()?;
    let (Some(c), Some(dist), Some(desired)) = (
        s.spec.controller.as_ref(),
        s.spec.distance.as_ref(),
        s.desired(),
    ) else {
        return Err(scenario_error(
            s,
            "controller",
            "needs [desired], [distance] and [controller]",
        ));
    };
    let bad = |k: &str, p: String| scenario_error(s, &format!("controller.{k}"), p);
    let policy = match c.kind {
        ControllerKind::QnMpc => qn_mpc(c, &bad)?,
        ControllerKind::Ilqr => ilqr(c, &bad)?,
    };
    let mut spec = distance_spec(dist);
    if dist.normalise_log {
        // The log term sums over every desired component: per unit of desired weight, its
        // pull on an agent does not grow with the swarm.
        let total = desired.weight * desired.points.len() as f64;
        if !(total > 0.0 && total.is_finite()) {
            return Err(scenario_error(
                s,
                "distance.normalise_log",
                format!("the desired mixture's total weight is {total}: nothing to normalise by"),
            ));
        }
        spec.alpha /= total;
    }
    if let Some(r0) = dist.log_reference_radius {
        let key = "distance.log_reference_radius";
        if !(r0.is_finite() && r0 > 0.0) {
            return Err(scenario_error(
                s,
                key,
                format!("{r0} m is not a positive length"),
            ));
        }
        let n = desired.points.len();
        let d = desired.points.first().map_or(0, Vec::len);
        let centroid: Vec<f64> = (0..d)
            .map(|a| desired.points.iter().map(|p| p[a]).sum::<f64>() / n.max(1) as f64)
            .collect();
        let r = (desired
            .points
            .iter()
            .map(|p| {
                p.iter()
                    .zip(&centroid)
                    .map(|(x, c)| (x - c) * (x - c))
                    .sum::<f64>()
            })
            .sum::<f64>()
            / n.max(1) as f64)
            .sqrt();
        if !(r > 0.0 && r.is_finite()) {
            return Err(scenario_error(
                s,
                key,
                format!("the desired points have no spread (rms radius {r} m) to scale by"),
            ));
        }
        spec.alpha *= r0 / r;
    }
    let mut eval = EvalOptions::default();
    if let Some(q) = dist.q_cut {
        if !(q.is_finite() && q > 0.0) {
            return Err(scenario_error(
                s,
                "distance.q_cut",
                format!("{q} is not a positive finite number"),
            ));
        }
        eval.q_cut = q;
    }
    let assignment_init = c.init == Some(InitKind::Assignment);
    if c.assignment.is_some() && !assignment_init {
        return Err(scenario_error(
            s,
            "controller.assignment",
            "pairs components with target points for the assignment warm start: it needs controller.init = \"assignment\"",
        ));
    }
    for (set, key) in [
        (c.assignment_cost.is_some(), "controller.assignment_cost"),
        (c.refine.is_some(), "controller.refine"),
    ] {
        if set && !assignment_init {
            return Err(scenario_error(
                s,
                key,
                "belongs to the assignment warm start: it needs controller.init = \"assignment\"",
            ));
        }
    }
    let mut tracking = crate::control::TrackingOptions::default();
    if c.assignment_cost == Some(crate::scenario::AssignmentCostKind::Squared) {
        tracking.metric = crate::control::AssignmentMetric::SquaredDistance;
    }
    let index_pairing = c.assignment == Some(AssignmentKind::Index);
    if index_pairing
        && !matches!(
            s.spec.filter.as_ref().map(|f| f.kind),
            None | Some(FilterKind::Perfect)
        )
    {
        return Err(scenario_error(
            s,
            "controller.assignment",
            "\"index\" pairs agent i with target point i: it needs perfect information (no [filter] kind), whose estimate lists the agents in order",
        ));
    }
    let kept = match c.assignment.unwrap_or(AssignmentKind::Auto) {
        AssignmentKind::Exact | AssignmentKind::Index => false,
        AssignmentKind::Kept => true,
        AssignmentKind::Auto => desired.points.len() > super::controller::KEPT_ABOVE,
    };
    Ok(ControllerStage {
        eval,
        assignment_init,
        tracking,
        refine: c.refine.unwrap_or(true),
        index_pairing,
        kept_pairing: kept.then(|| crate::metrics::PairingOptions {
            squared: tracking.metric == crate::control::AssignmentMetric::SquaredDistance,
            ..Default::default()
        }),
        pairing: None,
        last_pairing: None,
        model: s.model.clone(),
        r: s.r.clone(),
        spec,
        desired,
        dt: s.spec.dt,
        steps: s.spec.steps as u64,
        policy,
        safety: safety_filter(s)?,
    })
}

/// The safety filter of `[safety] min_separation` (`None` without it): checked at
/// `safety.substeps` sub-steps of the model, with the covariance margin under a filter.
pub fn safety_filter(s: &Scenario) -> Result<Option<crate::safety::SafetyFilter>> {
    let Some(sec) = s.spec.safety.as_ref() else {
        return Ok(None);
    };
    let Some(d) = sec.min_separation else {
        return Ok(None);
    };
    let count = sec.substeps.unwrap_or(8);
    let sub = crate::scenario::build_model(&s.spec.model, s.spec.dt / count as f64)
        .map_err(|e| scenario_error(s, "safety.substeps", e))?;
    let filtered = s
        .spec
        .filter
        .as_ref()
        .is_some_and(|f| f.kind != FilterKind::Perfect);
    let k = if filtered {
        sec.sigma_margin.unwrap_or(2.0)
    } else {
        0.0
    };
    let coast = sec.coast_steps.unwrap_or(1);
    crate::safety::SafetyFilter::new(&s.model, &sub, count, d, k, sec.max_control, coast)
        .map(Some)
        .map_err(|e| scenario_error(s, "safety", e))
}

/// An error at `controller.<key>`.
type KeyError<'a> = &'a dyn Fn(&str, String) -> RfsError;

/// QN-MPC from `[controller]`; an iLQR option is an error.
fn qn_mpc(c: &ControllerSection, bad: KeyError) -> Result<Policy> {
    for (k, set) in [
        ("mode", c.mode.is_some()),
        ("mu0", c.mu0.is_some()),
        ("mu_min", c.mu_min.is_some()),
        ("delta0", c.delta0.is_some()),
        ("c1", c.c1.is_some()),
        ("hessian", c.hessian.is_some()),
    ] {
        if set {
            return Err(bad(
                k,
                "is an iLQR option; this controller is qn_mpc".into(),
            ));
        }
    }
    let mut o = QnMpcOptions::default();
    if let Some(v) = c.max_iter {
        o.lbfgs.max_iter = v;
    }
    if let Some(v) = c.tol_rel {
        o.lbfgs.tol_cost_rel = v;
    }
    if let Some(v) = c.tol_grad {
        o.lbfgs.tol_grad_rel = v;
    }
    if let Some(v) = c.memory {
        o.lbfgs.memory = v;
    }
    o.warm_start = match c.warm_start.unwrap_or(WarmStartKind::Zero) {
        WarmStartKind::Zero => WarmStart::Zero,
        WarmStartKind::Shift => WarmStart::Shift,
    };
    let horizon = c.horizon.unwrap_or(1);
    if horizon == 0 {
        return Err(bad("horizon", "must be at least 1".into()));
    }
    o.horizon = horizon;
    Ok(Policy::QnMpc(Box::new(
        QnMpc::new(o).map_err(|e| bad("kind", e.to_string()))?,
    )))
}

/// iLQR from `[controller]`; a QN-MPC option is an error.
fn ilqr(c: &ControllerSection, bad: KeyError) -> Result<Policy> {
    if c.memory.is_some() {
        return Err(bad(
            "memory",
            "is a qn_mpc option; this controller is ilqr".into(),
        ));
    }
    let mut o = IlqrOptions::default();
    if let Some(v) = c.mu0 {
        o.mu0 = v;
    }
    if let Some(v) = c.mu_min {
        o.mu_min = v;
    }
    if let Some(v) = c.delta0 {
        o.delta0 = v;
    }
    if let Some(v) = c.c1 {
        o.c1 = v;
    }
    if let Some(v) = c.max_iter {
        o.max_iter = v;
    }
    if let Some(v) = c.tol_rel {
        o.tol_cost_rel = v;
    }
    if let Some(v) = c.tol_grad {
        o.tol_grad_rel = v;
    }
    o.hessian = match c.hessian.unwrap_or(HessianKind::Blocks) {
        HessianKind::Dense => HessianMode::Dense,
        HessianKind::Blocks => HessianMode::Blocks,
    };
    let solver = Ilqr::new(o).map_err(|e| bad("kind", e.to_string()))?;
    let mode = match c.mode.unwrap_or(IlqrModeKind::Whole) {
        IlqrModeKind::Whole => IlqrMode::WholeHorizon,
        IlqrModeKind::Receding => {
            let horizon = c
                .horizon
                .ok_or_else(|| bad("horizon", "receding iLQR needs a horizon".into()))?;
            if horizon == 0 {
                return Err(bad("horizon", "must be at least 1".into()));
            }
            IlqrMode::Receding { horizon }
        }
    };
    Ok(Policy::Ilqr(Box::new(
        IlqrController::new(solver, mode).map_err(|e| bad("kind", e.to_string()))?,
    )))
}
