//! The separation of the true agents, per tick and over a run: the closest pair at each tick,
//! the closest approach during the step that follows (the model's zero-order hold at
//! [`MEASURE_SUBSTEPS`] sub-steps, straight between them, without process noise), and the pairs
//! closer than the safety radius. Both the in-process loop and the pipeline compute it from the
//! tick's record, so both write the same numbers.

use crate::dynamics::LinearModel;
use crate::safety::{SubSteps, closest_during, closest_pair, pairs_within};
use crate::scenario::{ModelSpec, Scenario};
use serde_json::{Value, json};

/// Sub-steps at which the step between two ticks is measured.
pub const MEASURE_SUBSTEPS: usize = 16;

/// The default radius of `summary.json`'s `safety.pairs_below` without `[safety]`, m.
pub const DEFAULT_RADIUS: f64 = 0.5;

/// One tick's separation figures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickSeparation {
    /// Closest pair of true agents at the tick (NaN with fewer than two).
    pub at_tick: f64,
    /// Closest approach during the step to the next tick (NaN at the last tick).
    pub between: f64,
    /// Pairs closer than the radius at the tick.
    pub pairs_below: u64,
    /// Agents with a neighbour closer than the radius at the tick.
    pub agents_below: u64,
}

/// How a scenario's separation is measured.
#[derive(Debug, Clone)]
pub struct SeparationMeter {
    sub: SubSteps,
    pidx: Vec<usize>,
    radius: f64,
    steps: u64,
}

impl SeparationMeter {
    /// The meter of scenario `s`: its sub-step model (for a `linear` model, which has no
    /// continuous form, the step itself, straight between the ticks).
    pub fn of(s: &Scenario) -> crate::error::Result<Self> {
        let sub: (LinearModel, usize) = match &s.spec.model {
            ModelSpec::Linear { .. } => (s.model.clone(), 1),
            spec => (
                crate::scenario::build_model(spec, s.spec.dt / MEASURE_SUBSTEPS as f64)?,
                MEASURE_SUBSTEPS,
            ),
        };
        Ok(Self {
            sub: SubSteps::new(sub.0, sub.1),
            pidx: s.model.position_indices.clone(),
            radius: radius_of(s),
            steps: s.spec.steps as u64,
        })
    }

    /// The figures of tick `k`, whose agents in states `xs` apply `us` until the next tick.
    pub fn measure(&self, k: u64, xs: &[&[f64]], us: &[&[f64]]) -> TickSeparation {
        let d = self.pidx.len();
        let pos: Vec<f64> = xs
            .iter()
            .flat_map(|x| self.pidx.iter().map(move |&p| x[p]))
            .collect();
        let at_tick = closest_pair(&pos, d).map_or(f64::NAN, |c| c.distance);
        let between = if k < self.steps && xs.len() >= 2 {
            let path = self.sub.positions(xs, us);
            closest_during(&path, d).map_or(f64::NAN, |c| c.distance)
        } else {
            f64::NAN
        };
        let below = pairs_within(&pos, d, self.radius);
        let mut flagged = vec![false; xs.len()];
        for &(i, j, _) in &below {
            flagged[i] = true;
            flagged[j] = true;
        }
        TickSeparation {
            at_tick,
            between,
            pairs_below: below.len() as u64,
            agents_below: flagged.iter().filter(|f| **f).count() as u64,
        }
    }
}

/// `safety.radius`, else `safety.min_separation`, else [`DEFAULT_RADIUS`].
pub fn radius_of(s: &Scenario) -> f64 {
    let sec = s.spec.safety.as_ref();
    sec.and_then(|x| x.radius)
        .or(sec.and_then(|x| x.min_separation))
        .unwrap_or(DEFAULT_RADIUS)
}

/// The run's separation figures so far (constant memory).
#[derive(Debug, Clone, Default)]
pub struct SeparationLog {
    min: Option<(f64, u64)>,
    min_between: Option<(f64, u64)>,
    pairs_below: u64,
    ticks_below: u64,
    braked: u64,
    ticks_braked: u64,
    last: Option<TickSeparation>,
}

impl SeparationLog {
    /// Adds tick `k` (`braked`: agents the safety filter braked at it).
    pub fn add(&mut self, k: u64, t: TickSeparation, braked: u64) {
        let keep = |m: &mut Option<(f64, u64)>, v: f64| {
            if v.is_finite() && m.is_none_or(|(b, _)| v < b) {
                *m = Some((v, k));
            }
        };
        keep(&mut self.min, t.at_tick);
        keep(&mut self.min_between, t.between);
        self.pairs_below += t.pairs_below;
        self.ticks_below += u64::from(t.pairs_below > 0);
        self.braked += braked;
        self.ticks_braked += u64::from(braked > 0);
        self.last = Some(t);
    }

    /// `summary.json`'s `safety` section.
    pub fn summary(&self, s: &Scenario) -> Value {
        let sec = s.spec.safety.as_ref();
        let pair = |m: Option<(f64, u64)>| {
            m.map_or((Value::Null, Value::Null), |(v, k)| (json!(v), json!(k)))
        };
        let (min, min_k) = pair(self.min);
        let (between, between_k) = pair(self.min_between);
        json!({
            "radius": radius_of(s),
            "min_separation_enforced": sec.and_then(|x| x.min_separation),
            "min_separation": min,
            "min_separation_tick": min_k,
            "min_separation_between": between,
            "min_separation_between_step": between_k,
            "pairs_below": self.pairs_below,
            "ticks_below": self.ticks_below,
            "final_min_separation": self.last.map(|t| t.at_tick),
            "final_agents_below": self.last.map(|t| t.agents_below),
            "braked": self.braked,
            "ticks_braked": self.ticks_braked,
            "between_substeps": if matches!(s.spec.model, ModelSpec::Linear { .. }) { 1 } else { MEASURE_SUBSTEPS },
        })
    }
}
