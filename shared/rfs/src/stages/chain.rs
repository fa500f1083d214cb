//! The four stages of a scenario together, and one tick of the closed loop through them:
//! plant -> sensor -> estimator -> controller, then the plant moves on. The in-process loop
//! ([`crate::run::run_in_process`]) and `pipeline-bench` both run [`Stages::tick`].

use super::controller::{ControlStep, ControllerStage};
use super::estimator::{Estimate, Estimator};
use super::plant::{Agent, Plant};
use super::sensor::SensorConfig;
use crate::error::{Result, RfsError};
use crate::scenario::Scenario;
use std::time::Instant;

/// The four stages of a scenario (built by [`super::build::stages`]).
pub struct Stages {
    /// True agents.
    pub plant: Plant,
    /// Sensor, when the scenario has one.
    pub sensor: Option<SensorConfig>,
    /// Perfect information or the GM-PHD filter.
    pub estimator: Estimator,
    /// QN-MPC or iLQR.
    pub controller: ControllerStage,
    /// The controller's output of the previous tick (one row per component of its estimate), which
    /// the estimator predicts with.
    prev_controls: Vec<f64>,
}

/// What one tick of the stages produced.
#[derive(Debug, Clone)]
pub struct TickOutputs {
    /// The tick.
    pub k: u64,
    /// The true agents at tick `k` (before the plant moved on).
    pub truth: Vec<Agent>,
    /// The scan of tick `k` (empty without a sensor).
    pub scan: Vec<Vec<f64>>,
    /// The estimate at tick `k`.
    pub estimate: Estimate,
    /// The controller's output at tick `k`.
    pub control: ControlStep,
    /// The control each true agent applies from `k` to `k + 1` (see [`super::assign_controls_by`]).
    pub agent_controls: Vec<Vec<f64>>,
    /// The desired target points at tick `k`.
    pub targets: Vec<Vec<f64>>,
    /// Wall time of the sensor's scan, ms (0 without a sensor).
    pub sensor_ms: f64,
    /// Wall time of the estimator step, ms.
    pub filter_ms: f64,
    /// Wall time of the controller step, ms (0 at the final tick, which computes no control).
    pub control_ms: f64,
    /// Wall time of the plant: each agent's share of the controls and the step to `k + 1`, ms.
    pub plant_ms: f64,
}

impl TickOutputs {
    /// The outputs of tick `k` as a pipeline's supervisor collects them from the stage
    /// processes. Each true agent's control is derived here by the rule the plant process applies
    /// (the one [`Stages::tick`] applies); the scan is not collected (empty), and the sensor's and
    /// the plant's times are not measured (0).
    #[allow(clippy::too_many_arguments)]
    pub fn collected(
        s: &Scenario,
        k: u64,
        truth: Vec<Agent>,
        estimate: Estimate,
        control: ControlStep,
        targets: Vec<Vec<f64>>,
        filter_ms: f64,
        control_ms: f64,
    ) -> Result<Self> {
        let agent_controls = super::assign_controls_by(
            super::build::control_rule(s),
            &truth,
            &estimate.mixture,
            &control.controls,
            s.model.nu(),
            &s.model.position_indices,
        )?;
        Ok(Self {
            k,
            truth,
            scan: Vec::new(),
            estimate,
            control,
            agent_controls,
            targets,
            sensor_ms: 0.0,
            filter_ms,
            control_ms,
            plant_ms: 0.0,
        })
    }
}

impl Stages {
    /// The stages at tick 0.
    pub fn new(
        plant: Plant,
        sensor: Option<SensorConfig>,
        estimator: Estimator,
        controller: ControllerStage,
    ) -> Self {
        Self {
            plant,
            sensor,
            estimator,
            controller,
            prev_controls: Vec::new(),
        }
    }

    /// Tick `k` (the plant's current tick): the scan of the truth, the estimate (predicted with the
    /// previous tick's controls), the controls and each agent's share of them; then, before the run's
    /// last tick, the plant moves on to `k + 1`.
    pub fn tick(&mut self, k: u64) -> Result<TickOutputs> {
        if k != self.plant.tick() {
            return Err(RfsError::invalid(
                "stages tick",
                format!(
                    "asked for tick {k}, the plant is at tick {}",
                    self.plant.tick()
                ),
            ));
        }
        let steps = self.controller.steps;
        let truth = self.plant.agents().to_vec();
        let ts = Instant::now();
        let scan = match &self.sensor {
            Some(sn) => sn.scan(k, &truth),
            None => vec![],
        };
        let sensor_ms = ts.elapsed().as_secs_f64() * 1e3;
        crate::stop::check("tick")?;
        let t0 = Instant::now();
        let estimate = self.estimator.step(k, &truth, &scan, &self.prev_controls)?;
        let filter_ms = t0.elapsed().as_secs_f64() * 1e3;
        crate::stop::check("tick")?;
        let t1 = Instant::now();
        let control = self.controller.step(k, &estimate.mixture)?;
        let control_ms = if k < steps {
            t1.elapsed().as_secs_f64() * 1e3
        } else {
            0.0
        };
        let targets = self
            .controller
            .desired()
            .points_at(k as f64 * self.controller.dt);
        let tp = Instant::now();
        let model = self.plant.model();
        let agent_controls = super::assign_controls_by(
            self.estimator.control_rule(),
            &truth,
            &estimate.mixture,
            &control.controls,
            model.nu(),
            &model.position_indices,
        )?;
        if k < steps {
            self.plant.step(k, &agent_controls)?;
        }
        let plant_ms = tp.elapsed().as_secs_f64() * 1e3;
        self.prev_controls.clone_from(&control.controls);
        Ok(TickOutputs {
            k,
            truth,
            scan,
            estimate,
            control,
            agent_controls,
            targets,
            sensor_ms,
            filter_ms,
            control_ms,
            plant_ms,
        })
    }
}
