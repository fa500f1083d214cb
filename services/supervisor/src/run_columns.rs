//! Column names of the run directory's tables, in one place so that a renaming touches only this
//! (the figures and the Rerun export read them).

/// Tick index (every file).
pub const K: &str = "k";
/// Time [s] (agents.csv, ticks.csv).
pub const T: &str = "t";
/// Agent id (agents.csv).
pub const ID: &str = "id";
/// True number of agents (ticks.csv).
pub const TRUE_COUNT: &str = "true_count";
/// Sum of the filter's weights (ticks.csv).
pub const EXPECTED_COUNT: &str = "expected_count";
/// Number of extracted estimates (ticks.csv).
pub const EXTRACTED_COUNT: &str = "extracted_count";
/// OSPA of the estimates (ticks.csv).
pub const OSPA: &str = "ospa";
/// The closest pair of true agents at the tick (ticks.csv).
pub const MIN_SEPARATION: &str = "min_separation";
/// The closest approach of two true agents during the step after the tick (ticks.csv).
pub const MIN_SEPARATION_BETWEEN: &str = "min_separation_between";
/// A labeled filter's track label (estimates.csv).
pub const LABEL_BIRTH: &str = "label_birth";
/// A labeled filter's track label, its index part (estimates.csv).
pub const LABEL_INDEX: &str = "label_index";

/// The names of the per-agent columns, as the run wrote them into summary.json
/// (`model.state_columns`, `model.control_columns`: `x, y, z, vx, ...` after the model); a
/// run directory without them (written before they were named) used `x<i>`, `u<i>`, `p<a>`.
pub struct Names {
    state: Option<Vec<String>>,
    control: Option<Vec<String>>,
}

impl Names {
    /// The names summary.json gives.
    pub fn of(summary: &serde_json::Value) -> Self {
        let list = |key: &str| {
            summary["model"][key].as_array().map(|a| {
                a.iter()
                    .map(|v| v.as_str().unwrap_or("").to_string())
                    .collect::<Vec<_>>()
            })
        };
        Self {
            state: list("state_columns"),
            control: list("control_columns"),
        }
    }

    /// State component `i` (agents.csv, estimates.csv).
    pub fn state(&self, i: usize) -> String {
        match &self.state {
            Some(v) => v.get(i).cloned().unwrap_or_else(|| format!("s{i}")),
            None => format!("x{i}"),
        }
    }

    /// Control component `i` (agents.csv); `None` beyond the model's controls.
    pub fn control(&self, i: usize) -> Option<String> {
        match &self.control {
            Some(v) => v.get(i).cloned(),
            None => Some(format!("u{i}")),
        }
    }

    /// Target position component `a`, the state's entry `i` (targets.csv).
    pub fn target(&self, a: usize, i: usize) -> String {
        match &self.state {
            Some(_) => self.state(i),
            None => format!("p{a}"),
        }
    }
}
