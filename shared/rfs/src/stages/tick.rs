//! The four stages of a scenario together.

use super::controller::ControllerStage;
use super::estimator::Estimator;
use super::plant::Plant;
use super::sensor::SensorConfig;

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
        }
    }
}
