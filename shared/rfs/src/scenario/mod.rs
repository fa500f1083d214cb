//! Scenario files: the TOML schema (documented in `config/README.md`), `--set` overrides and validation.
//!
//! Parsing happens in two steps: serde reads the TOML into the raw `*Spec` structs (unknown keys are
//! errors, reported with their dotted path), then [`Scenario::from_spec`] checks meaning (dimensions,
//! SPD covariances, ranges) and builds the algorithm inputs. Every error names the file and the key.

#[doc(hidden)] // not API: public for the unit tests in tests/all/unit
pub mod checks;
pub mod formation;
#[doc(hidden)] // not API: public for the unit tests in tests/all/unit
pub mod model;
pub mod overrides;
pub mod patterns;
pub mod safety;
#[doc(hidden)] // not API: public for the unit tests in tests/all/unit
pub mod schedule;
pub mod spec;

pub use checks::{MAX_MAGNITUDE, MAX_MODEL_ENTRY, num};
use model::linear_model;
pub use model::{build_model, cw_mean_motion};
use schedule::check_schedule;
pub use spec::*;

use crate::dynamics::LinearModel;
use crate::error::{Result, RfsError};
use crate::mixture::Mixture;
use crate::rng::{Stream, TickRng};
use std::path::Path;

/// The largest scenario file read (it is read whole; a scenario is a few kilobytes).
pub const MAX_SCENARIO_BYTES: u64 = 16 << 20;

/// A loaded, validated scenario.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// Where it came from (for messages).
    pub file: String,
    /// Scenario name.
    pub name: String,
    /// The raw (override-applied) spec, as parsed.
    pub spec: ScenarioSpec,
    /// The discrete agent model.
    pub model: LinearModel,
    /// Initial components over the full state.
    pub initial: Mixture,
    /// Desired target points at t = 0 (position dimension each).
    pub targets: Vec<Vec<f64>>,
    /// Desired covariance over positions (row-major).
    pub desired_cov: Vec<f64>,
    /// Control weight R (row-major nu x nu).
    pub r: Vec<f64>,
    /// `[desired] keyframes`: each formation's first tick and its points (the first is
    /// `targets`, at tick 0); empty without keyframes.
    pub keyframes: formation::Keyframes,
}

impl Scenario {
    /// Reads `path`, applies `overrides` (`key=value`, dotted keys) and validates.
    pub fn load(path: &Path, overrides: &[String]) -> Result<Self> {
        let file = path.display().to_string();
        crate::phd::io::check_regular_file(path, MAX_SCENARIO_BYTES)?;
        let text = std::fs::read_to_string(path).map_err(|e| RfsError::Io {
            path: file.clone(),
            problem: e.to_string(),
        })?;
        let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned());
        Self::parse(&file, &text, overrides, stem)
    }

    /// Parses scenario text (`file` names it in errors).
    pub fn parse(
        file: &str,
        text: &str,
        overrides: &[String],
        default_name: Option<String>,
    ) -> Result<Self> {
        let err = |key: &str, problem: String| RfsError::Scenario {
            file: file.to_string(),
            key: key.to_string(),
            problem,
        };
        let table: toml::Table = text.parse().map_err(|e: toml::de::Error| {
            err(&location(text, e.span()), e.message().to_string())
        })?;
        Self::from_table(file, table, overrides, default_name)
    }

    /// A scenario from its parsed table (a TOML file's, or one built by a program, e.g. from a
    /// Python dict): overrides, then the checks of [`Scenario::parse`], with the same errors.
    pub fn from_table(
        file: &str,
        mut table: toml::Table,
        overrides: &[String],
        default_name: Option<String>,
    ) -> Result<Self> {
        let err = |key: &str, problem: String| RfsError::Scenario {
            file: file.to_string(),
            key: key.to_string(),
            problem,
        };
        let mut steps_overridden = false;
        for o in overrides {
            let (key, value) = overrides::parse_assignment(o).map_err(|p| err("--set", p))?;
            steps_overridden |= key == "steps";
            overrides::apply(&mut table, &key, value).map_err(|p| err(&key, p))?;
        }
        let model_value = table.get("model").cloned();
        let mut spec: ScenarioSpec = serde_path_to_error::deserialize(toml::Value::Table(table))
            .map_err(|e| {
                let path = e.path().to_string();
                // `[model]` is tagged by its kind, which hides the path inside it: read the
                // table again as the kind's own fields for the full key.
                if path == "model"
                    && let Some((key, problem)) =
                        model_value.as_ref().and_then(checks::model_key_error)
                {
                    return err(&key, problem);
                }
                let inner = e.into_inner().to_string();
                // The TOML deserialiser appends "in `key`" lines: the key is already named.
                let first = inner.lines().next().unwrap_or_default().to_string();
                err(if path == "." { "(top level)" } else { &path }, first)
            })?;
        if steps_overridden {
            // `--set steps=N` shortens a run: what the file schedules after tick N does not happen
            // in it, and is dropped here (and from the scenario.toml of the run) instead of being an
            // error. In the file itself, an event after the last step is an error (see from_spec).
            let last = spec.steps as u64;
            if let Some(p) = spec.plant.as_mut() {
                p.births.retain(|b| b.k <= last);
                p.deaths.retain(|d| d.k <= last);
            }
            // Likewise the formations that would start after it.
            if let Some(d) = spec.desired.as_mut() {
                d.keyframes.retain(|kf| kf.k <= last);
            }
        }
        Self::from_spec(file, spec, default_name)
    }

    /// Validates a parsed spec and builds the algorithm inputs.
    pub fn from_spec(file: &str, spec: ScenarioSpec, default_name: Option<String>) -> Result<Self> {
        let err = |key: &str, problem: String| RfsError::Scenario {
            file: file.to_string(),
            key: key.to_string(),
            problem,
        };
        let wrap = |key: &str, e: RfsError| err(key, e.to_string());
        let keyed = |(key, problem): checks::KeyProblem| err(&key, problem);
        if !(spec.dt.is_finite() && spec.dt > 0.0) {
            return Err(err(
                "dt",
                format!("{} is not a positive number of seconds", num(spec.dt)),
            ));
        }
        if let Some(n) = &spec.name {
            checks::check_name(n).map_err(keyed)?;
        }
        if let Some(f) = &spec.filter {
            checks::check_filter(f).map_err(keyed)?;
        }
        if let Some(c) = &spec.controller {
            checks::check_controller(c).map_err(keyed)?;
        }
        if let Some(d) = &spec.desired {
            checks::check_pattern_scale(d.pattern_scale).map_err(keyed)?;
            if let PointsSpec::List(points) = &d.points {
                for (i, p) in points.iter().enumerate() {
                    checks::check_magnitude(&format!("desired.points[{i}]"), p).map_err(keyed)?;
                }
            }
        }
        for (i, c) in spec.initial.components.iter().enumerate() {
            checks::check_magnitude(&format!("initial.components[{i}].mean"), &c.mean)
                .map_err(keyed)?;
        }
        if let Some(r) = &spec.initial.random {
            checks::check_magnitude("initial.random.position_box", &r.position_box)
                .map_err(keyed)?;
        }
        if let Some(p) = &spec.plant {
            for (i, b) in p.births.iter().enumerate() {
                checks::check_magnitude(&format!("plant.births[{i}].mean"), &b.mean)
                    .map_err(keyed)?;
            }
        }
        // A scenario with a swarm to run needs its steps; one for tracking alone does not.
        if spec.steps == 0 && !spec.is_track_only() {
            return Err(err("steps", "must be at least 1".into()));
        }
        let model = match &spec.model {
            ModelSpec::Linear {
                transition,
                control,
                positions,
            } => linear_model(transition, control.as_deref(), positions, spec.dt)
                .map_err(|(key, problem)| err(&key, problem))?,
            other => build_model(other, spec.dt).map_err(|e| wrap("model", e))?,
        };
        checks::check_model_entries(&spec, &model).map_err(keyed)?;
        let (nx, np) = (model.nx(), model.position_indices.len());

        // Initial components.
        let default_cov = spec
            .initial
            .cov
            .to_matrix(nx)
            .map_err(|p| err("initial.cov", p.into()))?;
        let mut initial = Mixture::new(nx).map_err(|e| wrap("initial", e))?;
        for (i, c) in spec.initial.components.iter().enumerate() {
            let key = format!("initial.components[{i}]");
            if c.mean.len() != nx {
                return Err(err(
                    &format!("{key}.mean"),
                    format!(
                        "has {} entries, the {} model has {nx} states",
                        c.mean.len(),
                        model.name
                    ),
                ));
            }
            let cov = match &c.cov {
                Some(cs) => cs
                    .to_matrix(nx)
                    .map_err(|p| err(&format!("{key}.cov"), p.into()))?,
                None => default_cov.clone(),
            };
            initial
                .push(c.weight.unwrap_or(1.0), &c.mean, &cov)
                .map_err(|e| wrap(&key, e))?;
        }
        if let Some(r) = &spec.initial.random {
            let mut rng = TickRng::new(spec.seed, Stream::Init, 0);
            let n_motion = match &spec.model {
                ModelSpec::ClohessyWiltshire { .. } => {
                    cw_mean_motion(&spec.model).map_err(|e| wrap("model", e))?
                }
                _ => 0.0,
            };
            if !(r.position_box[0] < r.position_box[1]) {
                return Err(err("initial.random.position_box", "needs lo < hi".into()));
            }
            // The components are built here, before any other estimate can run: their memory
            // is checked first (a count of 1e9 would exhaust it).
            let need = r.count as f64 * Mixture::bytes_per_component(nx) as f64;
            if let Some(free) = crate::stages::capacity::available_memory()
                && need > free as f64
            {
                return Err(err(
                    "initial.random.count",
                    format!(
                        "{} agents need about {} of memory for their components alone; this machine has {} available",
                        r.count,
                        crate::run::output_dir::human_bytes(need),
                        crate::run::output_dir::human_bytes(free as f64)
                    ),
                ));
            }
            if r.drift_free && n_motion <= 0.0 {
                return Err(err(
                    "initial.random.drift_free",
                    format!(
                        "the drift-free velocity is a Clohessy-Wiltshire condition; the model is {}",
                        model.name
                    ),
                ));
            }
            // With min_spacing, Poisson-disk positions (the planar axis last, at 0).
            let spaced = match r.min_spacing {
                Some(sp) => {
                    let random_axes = if r.planar { np.min(2) } else { np };
                    Some(
                        safety::poisson_box(&mut rng, r.count, r.position_box, np, random_axes, sp)
                            .map_err(keyed)?,
                    )
                }
                None => None,
            };
            for i in 0..r.count {
                let mut x = vec![0.0; nx];
                for (a, &pi) in model.position_indices.iter().enumerate() {
                    let planar_axis = r.planar && a == 2;
                    x[pi] = match &spaced {
                        Some(p) => p[i][a],
                        None if planar_axis => 0.0,
                        None => rng.uniform_in(r.position_box[0], r.position_box[1]),
                    };
                }
                if r.drift_free && n_motion > 0.0 {
                    x[model.velocity_indices[1]] = -2.0 * n_motion * x[model.position_indices[0]];
                }
                initial
                    .push(1.0, &x, &default_cov)
                    .map_err(|e| wrap("initial.random", e))?;
            }
        }
        check_position_block(&initial, &model).map_err(|e| wrap("initial.cov", e))?;
        if let Some(p) = &spec.plant {
            check_schedule(p, spec.steps as u64, initial.len() as u64)
                .map_err(|(key, problem)| err(&key, problem))?;
        }

        // Desired mixture: one formation, or keyframes.
        let mut targets: Vec<Vec<f64>> = Vec::new();
        let mut keyframes: formation::Keyframes = Vec::new();
        let mut desired_cov = Vec::new();
        if let Some(desired) = &spec.desired {
            let agents = initial.len()
                + spec
                    .plant
                    .as_ref()
                    .map_or(0, |p| p.births.iter().map(|b| b.count).sum());
            if desired.keyframes.is_empty() {
                targets = formation::points(
                    file,
                    "desired",
                    &desired.points,
                    desired.pattern,
                    desired.pattern_count,
                    desired.pattern_scale,
                    np,
                )
                .map_err(keyed)?;
                formation::check_size(desired.pattern, desired.pattern_count, agents, "desired")
                    .map_err(keyed)?;
            } else {
                keyframes =
                    formation::keyframes(file, &spec, desired, np, agents).map_err(keyed)?;
                targets = keyframes[0].1.clone();
            }
            if targets.is_empty() {
                return Err(err(
                    "desired",
                    "no target points: give desired.points or desired.pattern".into(),
                ));
            }
            desired_cov = desired
                .cov
                .to_matrix(np)
                .map_err(|p| err("desired.cov", p.into()))?;
            crate::gaussian::cholesky("desired covariance", &desired_cov, np)
                .map_err(|e| wrap("desired.cov", e))?;
            if !(desired.weight.is_finite() && desired.weight > 0.0) {
                return Err(err("desired.weight", "must be a positive number".into()));
            }
            if !desired.rotation_rate.is_finite() {
                return Err(err("desired.rotation_rate", "is not finite".into()));
            }
        }

        // Distance and controller: ranges (options are mapped by `stages::build`).
        if let Some(d) = &spec.distance {
            for (k, v) in [
                ("distance.self_weight", d.self_weight),
                ("distance.alpha", d.alpha),
            ] {
                if !v.is_finite() || v < 0.0 {
                    return Err(err(k, format!("{v} is not a finite non-negative number")));
                }
            }
        }
        let nu = model.nu();
        let mut r = Vec::new();
        if let Some(c) = &spec.controller {
            r =
                c.r.to_matrix(nu)
                    .map_err(|p| err("controller.r", p.into()))?;
            crate::gaussian::cholesky("control weight R", &r, nu)
                .map_err(|e| wrap("controller.r", e))?;
        }
        safety::check_section(&spec, &targets, &initial, &model.position_indices).map_err(keyed)?;
        let mut spec = spec;
        formation::pin_paths(&mut spec, file);
        let name = spec
            .name
            .clone()
            .or(default_name)
            .unwrap_or_else(|| "scenario".into());
        Ok(Self {
            file: file.to_string(),
            name,
            spec,
            model,
            initial,
            targets,
            desired_cov,
            r,
            keyframes,
        })
    }

    /// Perfect information (no `[filter]`, or `kind = "perfect"`: the truth is the estimate) or a
    /// filter's estimate, as the estimator [`crate::stages::build::estimator`] builds would be.
    pub fn is_perfect_information(&self) -> bool {
        matches!(
            self.spec.filter.as_ref().map(|f| f.kind),
            None | Some(crate::scenario::FilterKind::Perfect)
        )
    }

    /// Whether the scenario has a swarm to simulate (`run`, `scans`): initial agents or scheduled
    /// births, and steps. A scenario of `[model]`, `[sensor]` and `[filter]` alone can be tracked
    /// (`supervisor track`, the Python filters) but not run.
    pub fn require_swarm(&self) -> Result<()> {
        let err = |key: &str, problem: &str| RfsError::Scenario {
            file: self.file.clone(),
            key: key.to_string(),
            problem: problem.to_string(),
        };
        let has_births = self
            .spec
            .plant
            .as_ref()
            .is_some_and(|p| !p.births.is_empty());
        if self.initial.is_empty() && !has_births {
            return Err(err(
                "initial",
                "no agents: list initial.components, give initial.random or schedule plant.births (a scenario without agents can only be tracked: supervisor track)",
            ));
        }
        if self.spec.steps == 0 {
            return Err(err(
                "steps",
                "missing: simulating the swarm needs the number of steps (at least 1)",
            ));
        }
        Ok(())
    }

    /// The desired mixture (targets, covariance, weight, rotation), if the scenario has one.
    pub fn desired(&self) -> Option<crate::desired::Desired> {
        let d = self.spec.desired.as_ref()?;
        Some(crate::desired::Desired {
            points: self.targets.clone(),
            cov: self.desired_cov.clone(),
            weight: d.weight,
            rate: d.rotation_rate,
            keyframes: self
                .keyframes
                .iter()
                .map(|(k, p)| (*k as f64 * self.spec.dt, p.clone()))
                .collect(),
            blend: d.blend == Blend::Linear,
        })
    }

    /// Checks that the scenario can be run in closed loop (it has desired, distance and controller
    /// sections), naming the first missing one.
    pub fn require_control(&self) -> Result<()> {
        for (key, present) in [
            ("desired", self.spec.desired.is_some()),
            ("distance", self.spec.distance.is_some()),
            ("controller", self.spec.controller.is_some()),
        ] {
            if !present {
                return Err(RfsError::Scenario {
                    file: self.file.clone(),
                    key: key.into(),
                    problem: "missing section: `supervisor run` needs [desired], [distance] and [controller]".into(),
                });
            }
        }
        if self.model.nu() == 0 {
            return Err(RfsError::Scenario {
                file: self.file.clone(),
                key: "model.control".into(),
                problem: "the model has no control input: `supervisor run` needs one (give model.control)".into(),
            });
        }
        Ok(())
    }

    /// The model over `m` steps of `dt` (a gap in recorded scans), with the filter's per-step process
    /// noise `q` accumulated over them (`sum_{j<m} A^j Q A^j^T`). The built-in models are
    /// rediscretised (zero-order hold) for `m dt`; a `linear` model's fixed `F` is raised to the
    /// power `m` (and `B` summed). `m = 1` is the scenario's own model and `q` itself.
    pub fn model_over_steps(
        &self,
        m: u64,
        q: &nalgebra::DMatrix<f64>,
    ) -> Result<(LinearModel, nalgebra::DMatrix<f64>)> {
        if m == 1 {
            return Ok((self.model.clone(), q.clone()));
        }
        let (powered, qm) = self.model.over_steps(m, q)?;
        if self.spec.model.is_zoh() {
            let model = build_model(&self.spec.model, m as f64 * self.spec.dt)?;
            Ok((model, qm))
        } else {
            Ok((powered, qm))
        }
    }
}

fn check_position_block(m: &Mixture, model: &LinearModel) -> Result<()> {
    // Every full-state covariance was checked SPD on push; its position block is then SPD too.
    m.marginal(&model.position_indices).map(|_| ())
}

/// "line L, column C" of a byte span, for TOML syntax errors.
fn location(text: &str, span: Option<std::ops::Range<usize>>) -> String {
    match span {
        Some(r) => {
            let before = &text[..r.start.min(text.len())];
            let line = before.matches('\n').count() + 1;
            let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
            format!("line {line}, column {col}")
        }
        None => "(syntax)".into(),
    }
}
