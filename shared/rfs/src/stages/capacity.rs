//! Upper bounds on what the stages of a scenario can produce in one tick: the sizes the
//! pipeline's shared-memory buffers must hold. Computed before anything starts, so a scenario
//! that does not fit fails at once with the buffer and the size it needs, not after the stages
//! have started.
//!
//! - agents: the initial agents plus every scheduled birth (deaths only lower it);
//! - measurements: every agent detected plus the clutter count, Poisson(`lambda`), bounded by
//!   `lambda + 12 sqrt(lambda) + 40` (exceeded with probability below 1e-30);
//! - estimated components: the agents under perfect information; for the GM-PHD the cap at the
//!   largest expected cardinality the update allows. Each measurement adds at most 1 to it and
//!   the missed-detection part keeps `(1 - p_D)` of the prediction, so with births `b` and
//!   survival `p_S`: `N <= (m + (1 - p_D) b) / (1 - (1 - p_D) p_S)` (and at most the prior's
//!   weight at tick 0);
//! - snapshot bytes: the largest encoding of each stage's state (see [`super::snapshot`]).

use super::controller::ControllerStage;
use super::estimator::Estimator;
use super::sensor::SensorConfig;
use super::snapshot;
use crate::error::Result;
use crate::scenario::Scenario;

/// What one tick of a scenario can put on each kind of buffer, at most.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Capacity {
    /// True agents alive at once.
    pub agents: usize,
    /// Measurements in one scan (detections and clutter).
    pub measurements: usize,
    /// Components of the estimated mixture (and of the controls, one row each).
    pub components: usize,
    /// Bytes of the largest stage snapshot (plant, filter or controller).
    pub snapshot_bytes: usize,
}

/// Bytes of memory this process may still take: the smaller of the kernel's `MemAvailable` and
/// what the cgroup's `memory.max` leaves (`None` when neither is known, e.g. off Linux).
pub fn available_memory() -> Option<u64> {
    let meminfo = std::fs::read_to_string("/proc/meminfo").ok().and_then(|t| {
        t.lines()
            .find_map(|l| l.strip_prefix("MemAvailable:"))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
            .map(|kb| kb * 1024)
    });
    let read = |f: &str| {
        std::fs::read_to_string(format!("/sys/fs/cgroup/{f}"))
            .ok()
            .and_then(|v| v.trim().parse::<u64>().ok())
    };
    let cgroup = match (read("memory.max"), read("memory.current")) {
        (Some(max), Some(cur)) => Some(max.saturating_sub(cur)),
        _ => None,
    };
    match (meminfo, cgroup) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    }
}

/// The clutter count that a Poisson(`lambda`) draw exceeds with negligible probability.
pub fn clutter_bound(lambda: f64) -> usize {
    if lambda <= 0.0 {
        return 0;
    }
    (lambda + 12.0 * lambda.sqrt() + 40.0).ceil() as usize
}

impl Capacity {
    /// The bounds for scenario `s` (builds its stages, which validates it).
    pub fn of(s: &Scenario) -> Result<Self> {
        let controller = super::build::controller(s)?;
        Self::with_controller(s, Some(&controller))
    }

    /// The bounds of `s` without a controller (`supervisor scans` and `track`: plant, sensor
    /// and estimator only).
    pub fn of_estimation(s: &Scenario) -> Result<Self> {
        Self::with_controller(s, None)
    }

    fn with_controller(s: &Scenario, controller: Option<&ControllerStage>) -> Result<Self> {
        let sensor = super::build::sensor(s)?;
        let estimator = super::build::estimator(s)?;
        let births: usize = s
            .spec
            .plant
            .as_ref()
            .map_or(0, |p| p.births.iter().map(|b| b.count).sum());
        // One agent per initial component (the plant's), none in a scenario for tracking alone.
        let agents = s.initial.len() + births;
        let measurements = sensor.as_ref().map_or(0, |c| max_scan(c, agents));
        // The GM-PHD's bound on its expected cardinality: what the measurements and births can
        // sustain against missed detections.
        let n_max = |p: &crate::phd::PhdParams, now: f64| {
            let b = p.birth.total_weight() + p.spawn.len() as f64 * agents as f64;
            let p_d = p.sensor.p_detect;
            let keep = (1.0 - p_d) * p.p_s;
            if keep < 1.0 {
                (measurements as f64 + (1.0 - p_d) * b) / (1.0 - keep)
            } else {
                f64::INFINITY
            }
            .max(now)
        };
        let components = match &estimator {
            Estimator::Perfect { .. } => agents,
            Estimator::Phd { filter, .. } => {
                let p = filter.params();
                p.cap
                    .cap(n_max(p, filter.expected_cardinality()).max(agents as f64))
            }
            Estimator::Lmb { filter, .. } => {
                // Every measurement may start or keep a track; each track keeps at most
                // `track_components` components.
                let p = filter.params();
                // Births that no measurement confirms linger for at most two steps.
                let tracks =
                    (measurements.max(agents) + 4 * p.phd.birth.len()).max(filter.state().len());
                tracks.saturating_mul(p.track_components)
            }
        };
        let nx = s.model.nx();
        let snapshot_bytes = snapshot::plant_bytes(agents, nx)
            .max(snapshot::estimator_bytes(components, nx))
            .max(controller.map_or(0, |c| controller_bytes(c, components, s)));
        Ok(Self {
            agents,
            measurements,
            components,
            snapshot_bytes,
        })
    }
}

fn max_scan(c: &SensorConfig, agents: usize) -> usize {
    let detections = if c.model.p_detect > 0.0 { agents } else { 0 };
    detections.saturating_add(clutter_bound(c.model.clutter_rate))
}

fn controller_bytes(c: &ControllerStage, components: usize, s: &Scenario) -> usize {
    let (t, iterations, group, full) = c.plan_shape(components, s.spec.steps);
    let (nx, nu) = (s.model.nx(), s.model.nu());
    snapshot::controller_bytes(
        components,
        nx,
        nu,
        t,
        group,
        iterations,
        full,
        c.pairing_entries(),
    )
}
