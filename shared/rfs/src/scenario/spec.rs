//! The scenario file's TOML schema as serde types (documented in `config/README.md`): what the file
//! says, before [`super::Scenario::from_spec`] checks its meaning.

use crate::error::{Problem, problem};
use serde::{Deserialize, Serialize};

/// A covariance written as a scalar (times identity), a diagonal, or a full matrix (rows).
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(
    untagged,
    expecting = "a number (times identity), a list of numbers (diagonal) or a list of rows (full matrix)"
)]
pub enum CovSpec {
    /// `s I`.
    Scalar(f64),
    /// `diag(v)`.
    Diagonal(Vec<f64>),
    /// Full matrix, row by row.
    Full(Vec<Vec<f64>>),
}

impl CovSpec {
    /// The row-major `d x d` matrix, or a message on a size mismatch.
    pub fn to_matrix(&self, d: usize) -> std::result::Result<Vec<f64>, Problem> {
        let mut m = vec![0.0; d * d];
        match self {
            CovSpec::Scalar(s) => (0..d).for_each(|i| m[i * d + i] = *s),
            CovSpec::Diagonal(v) => {
                if v.len() != d {
                    return Err(problem!("diagonal has {} entries, expected {d}", v.len()));
                }
                (0..d).for_each(|i| m[i * d + i] = v[i]);
            }
            CovSpec::Full(rows) => {
                if rows.len() != d || rows.iter().any(|r| r.len() != d) {
                    return Err(problem!("matrix is not {d} x {d}"));
                }
                for (i, r) in rows.iter().enumerate() {
                    m[i * d..(i + 1) * d].copy_from_slice(r);
                }
            }
        }
        Ok(m)
    }
}

/// `desired.pattern`: a named set of target points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PatternKind {
    /// `"star77"`: the authors' 77-point filled pentagram.
    Star77,
    /// `"star"`: the same fill at star77's spacing with `pattern_count` points.
    Star,
    /// `"grid"`: `pattern_count` points on a square lattice at star77's spacing (z = 0).
    Grid,
    /// `"ring"`: `pattern_count` points on a circle, star77's spacing apart (z = 0).
    Ring,
    /// `"shell"`: `pattern_count` points evenly over a sphere (3 position axes).
    Shell,
}

impl PatternKind {
    /// The name as written in the file.
    pub fn name(self) -> &'static str {
        match self {
            PatternKind::Star77 => "star77",
            PatternKind::Star => "star",
            PatternKind::Grid => "grid",
            PatternKind::Ring => "ring",
            PatternKind::Shell => "shell",
        }
    }
}

/// `distance.kind`: the distance's own kind.
pub use crate::distance::DistanceKind;

/// `controller.kind`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKind {
    /// `"qn_mpc"`: quasi-Newton MPC.
    QnMpc,
    /// `"ilqr"`: iLQR.
    Ilqr,
}

/// `controller.mode` (iLQR).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum IlqrModeKind {
    /// `"whole"`: one solve over the remaining run (the paper's Cases), then its plan and gains.
    Whole,
    /// `"receding"`: a solve over `horizon` steps at every tick.
    Receding,
}

/// `controller.warm_start` (QN-MPC).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum WarmStartKind {
    /// `"zero"`: every solve from zero controls (the authors).
    Zero,
    /// `"shift"`: from the previous plan shifted by one step.
    Shift,
}

/// `controller.hessian` (iLQR).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum HessianKind {
    /// `"dense"`: the exact, coupled cost Hessian.
    Dense,
    /// `"blocks"`: its per-component diagonal blocks.
    Blocks,
}

/// `controller.init`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum InitKind {
    /// `"zero"`: only the controller's own start.
    Zero,
    /// `"assignment"`: also the plan tracking an optimal assignment of components to target points
    /// (for the 77-agent star).
    Assignment,
}

/// `controller.assignment`: how the warm start pairs components with target points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum AssignmentKind {
    /// `"auto"` (the default): `exact` for patterns of at most 500 points, else `kept`.
    Auto,
    /// `"exact"`: the optimal assignment, solved anew every tick.
    Exact,
    /// `"kept"`: the pairing kept from tick to tick and repaired locally
    /// ([`crate::metrics::kept_pairing`]): bounded time at any scale, not always optimal.
    Kept,
    /// `"index"`: agent `i` goes to target point `i` (labeled agents with given goals, e.g. two
    /// groups exchanging sides); needs perfect information.
    Index,
}

/// `controller.assignment_cost`: what the warm start's pairing minimises.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum AssignmentCostKind {
    /// `"distance"` (the default): the summed distance (paths that do not cross in the plane).
    Distance,
    /// `"squared"`: the summed squared distance. Every pair then has
    /// `(x_i - x_j) . (g_i - g_j) >= 0`, and synchronised motion towards the targets (the tracking plan's, applied as it is
    /// with `refine = false`) keeps each pair at least `min(start, goal spacing) / sqrt 2` apart:
    /// concurrent assignment and planning (CAPT, Turpin, Michael and Kumar 2014).
    Squared,
}

/// `filter.kind`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FilterKind {
    /// `"perfect"`: the truth as a mixture, weight 1 per agent.
    Perfect,
    /// `"phd"`: the GM-PHD filter.
    Phd,
    /// `"lmb"`: the labeled multi-Bernoulli filter (labeled tracks, a non-Poisson count).
    Lmb,
}

/// `[model]`: the agent dynamics.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ModelSpec {
    /// 2-D double integrator, state `[x, y, vx, vy]`, control `[ax, ay]`.
    DoubleIntegrator,
    /// Clohessy-Wiltshire, state `[x, y, z, vx, vy, vz]`, control `[ax, ay, az]`; give `mean_motion`
    /// (rad/s) or `mu` (m^3/s^2) and `orbit_radius` (m).
    ClohessyWiltshire {
        /// Mean motion n, rad/s.
        mean_motion: Option<f64>,
        /// Gravitational parameter, m^3/s^2.
        mu: Option<f64>,
        /// Orbit radius, m.
        orbit_radius: Option<f64>,
    },
    /// 2-D constant velocity, state `[x, vx, y, vy]` (Vo & Ma's tracking model), control `[ax, ay]`.
    ConstantVelocity,
    /// A user-given discrete model `x' = F x + B u`, used as written (no zero-order hold): the
    /// matrices are already discretised for `dt`.
    Linear {
        /// The state transition `F` over one step, as rows (square, at most 6 states).
        transition: Vec<Vec<f64>>,
        /// The input matrix `B`, as rows (one per state); omitted: no control input.
        control: Option<Vec<Vec<f64>>>,
        /// Indices of the state entries the sensor measures (the positions), 0-based.
        positions: Vec<usize>,
    },
}

impl ModelSpec {
    /// True for the built-in models, which are discretised from continuous time with a zero-order
    /// hold (so they can be rediscretised for any interval); false for `linear`.
    pub fn is_zoh(&self) -> bool {
        !matches!(self, ModelSpec::Linear { .. })
    }
}

/// One explicitly listed initial component.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ComponentSpec {
    /// Full-state mean.
    pub mean: Vec<f64>,
    /// Full-state covariance (defaults to `initial.cov`).
    pub cov: Option<CovSpec>,
    /// Weight (defaults to 1: one agent).
    pub weight: Option<f64>,
}

/// Random initial agents: positions uniform in a box, velocities zero or drift-free.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RandomInitSpec {
    /// Number of agents.
    pub count: usize,
    /// Each position coordinate uniform in `[lo, hi]` (m); with `planar` the last axis of a 3-D
    /// model is 0.
    pub position_box: [f64; 2],
    /// Keep z = 0 in 3-D models.
    #[serde(default)]
    pub planar: bool,
    /// Clohessy-Wiltshire drift-free velocity `vy = -2 n x` (otherwise velocities are zero).
    #[serde(default)]
    pub drift_free: bool,
    /// No two agents closer than this (m): Poisson-disk sampling in the box (dart throwing).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_spacing: Option<f64>,
}

/// `[initial]`: the initial swarm.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct InitialSpec {
    /// Default full-state covariance of every component (default 1: the identity).
    #[serde(default = "unit_cov")]
    pub cov: CovSpec,
    /// Listed components.
    #[serde(default)]
    pub components: Vec<ComponentSpec>,
    /// Random agents appended after the listed ones.
    pub random: Option<RandomInitSpec>,
}

/// `[desired]`: the desired mixture over the positions, static or rotating.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DesiredSpec {
    /// Position-space covariance of every desired component.
    pub cov: CovSpec,
    /// Weight of every desired component.
    #[serde(default = "one")]
    pub weight: f64,
    /// Listed target points (position dimension each), or the path of a points file (CSV with a
    /// header `x, y[, z]`, or JSON lines; relative to the scenario file).
    #[serde(default)]
    pub points: PointsSpec,
    /// A named pattern appended to the points.
    pub pattern: Option<PatternKind>,
    /// Scale of the pattern (star77: 10 is the authors' size, about 20 m across).
    #[serde(default = "ten")]
    pub pattern_scale: f64,
    /// Points of the `"star"` pattern.
    pub pattern_count: Option<usize>,
    /// Counter-clockwise rotation rate about the z axis (rad/s): p(t) = Rot_z(rate t) p(0).
    #[serde(default)]
    pub rotation_rate: f64,
    /// A sequence of formations, each from its tick `k` on (the first at 0), instead of `points`
    /// and `pattern`; every formation has the same number of points.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub keyframes: Vec<KeyframeSpec>,
    /// Between keyframes: `"switch"` (each formation holds until the next, the default) or
    /// `"linear"` (each point moves at constant speed from one formation to the next).
    #[serde(default, skip_serializing_if = "Blend::is_switch")]
    pub blend: Blend,
}

/// `desired.points`: listed points, or the path of a points file.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(
    untagged,
    expecting = "a list of points (each a list of coordinates) or the path of a points file (CSV or JSON lines)"
)]
pub enum PointsSpec {
    /// Points as written.
    List(Vec<Vec<f64>>),
    /// A CSV (header `x, y[, z]`) or JSON-lines file of positions.
    File(String),
}

impl Default for PointsSpec {
    fn default() -> Self {
        PointsSpec::List(Vec::new())
    }
}

impl PointsSpec {
    /// No points listed and no file named.
    pub fn is_empty_list(&self) -> bool {
        matches!(self, PointsSpec::List(v) if v.is_empty())
    }
}

/// One entry of `desired.keyframes`: a formation from tick `k` on.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct KeyframeSpec {
    /// The first tick of this formation.
    pub k: u64,
    /// Its points, listed or from a file (scaled like `desired.points`).
    #[serde(default)]
    pub points: PointsSpec,
    /// A named pattern appended to the points.
    pub pattern: Option<PatternKind>,
    /// Points of the pattern (`star`, `grid`, `ring`, `shell`).
    pub pattern_count: Option<usize>,
}

/// `desired.blend`: how the formation changes between keyframes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Blend {
    /// Each formation holds until the next keyframe.
    #[default]
    Switch,
    /// Each point moves linearly from one keyframe's position to the next's.
    Linear,
}

impl Blend {
    /// The default.
    pub fn is_switch(&self) -> bool {
        *self == Blend::Switch
    }
}

/// `[distance]`: the distance between the swarm and the desired mixture.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DistanceSection {
    /// Which distance.
    pub kind: DistanceKind,
    /// Weight of the swarm's self term J_ff (default 1).
    #[serde(default = "one")]
    pub self_weight: f64,
    /// Weight of the cross term: the cost has `- 2 cross_weight J_fg` (default: `self_weight`).
    pub cross_weight: Option<f64>,
    /// Weight of the log term `- alpha sum w w ln N` (l2q only).
    #[serde(default)]
    pub alpha: f64,
    /// Divide the log term by the desired mixture's total weight (l2q only), so that one `alpha`
    /// balances the cost the same way at 77 and at 10,000 agents (default false: the paper's).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub normalise_log: bool,
    /// Scale the log term by `R0 / R`, `R` the desired points' rms distance from their centroid
    /// (l2q only). The log term pulls every agent towards the desired centroid with a force that
    /// grows with its distance from it, so a large pattern is compressed inwards; with `R0` the
    /// pull at the pattern's edge is the same as for a pattern of rms radius `R0` (the 77-point
    /// star's is 5.068 m), at any size.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub log_reference_radius: Option<f64>,
    /// Include the desired self term J_gg (constant in the controls) in reported values.
    #[serde(default)]
    pub include_desired_self: bool,
    /// Squared Mahalanobis distance beyond which a pair's Gaussian terms are skipped (default 80:
    /// `exp(-40)` of the term's peak). A smaller cut-off visits fewer pairs at scale.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q_cut: Option<f64>,
}

/// `[controller]`: the controller and its options. Unused options of the other kind are rejected.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ControllerSection {
    /// Which controller.
    pub kind: ControllerKind,
    /// Control weight: `u^T R u` per component; scalar (times I), diagonal or full.
    pub r: CovSpec,
    /// Prediction horizon in steps (qn_mpc, ilqr receding). Default 1 for qn_mpc.
    pub horizon: Option<usize>,
    /// iLQR: over the whole run or a receding horizon (default whole).
    pub mode: Option<IlqrModeKind>,
    /// qn_mpc: where each solve starts (default zero).
    pub warm_start: Option<WarmStartKind>,
    /// Iteration limit per solve.
    pub max_iter: Option<usize>,
    /// Relative cost-change tolerance.
    pub tol_rel: Option<f64>,
    /// Gradient-norm tolerance (relative to the gradient at the start of the solve).
    pub tol_grad: Option<f64>,
    /// L-BFGS memory (qn_mpc).
    pub memory: Option<usize>,
    /// iLQR initial Levenberg-Marquardt parameter.
    pub mu0: Option<f64>,
    /// iLQR smallest non-zero mu.
    pub mu_min: Option<f64>,
    /// iLQR mu growth factor (Tassa's delta0).
    pub delta0: Option<f64>,
    /// iLQR acceptance threshold on actual / expected reduction.
    pub c1: Option<f64>,
    /// iLQR cost Hessian (default blocks).
    pub hessian: Option<HessianKind>,
    /// Where each solve may start besides the controller's own start (default zero: nowhere else).
    pub init: Option<InitKind>,
    /// With `init = "assignment"`: how components are paired with target points (default auto).
    pub assignment: Option<AssignmentKind>,
    /// With `init = "assignment"`: what the pairing minimises (default distance).
    pub assignment_cost: Option<AssignmentCostKind>,
    /// With `init = "assignment"`: whether iLQR on the distance cost refines the tracking plan
    /// (default true); `false` applies the tracking plan as it is.
    pub refine: Option<bool>,
}

/// `[plant]`: the true agents beyond the initial ones: noise, births and deaths.
#[derive(Debug, Clone, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PlantSection {
    /// Process-noise covariance on the full state (per step).
    pub process_noise: Option<CovSpec>,
    /// Scheduled births.
    #[serde(default)]
    pub births: Vec<BirthSpec>,
    /// Scheduled deaths.
    #[serde(default)]
    pub deaths: Vec<DeathSpec>,
}

/// A scheduled birth of `count` agents at tick `k` near `position`.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BirthSpec {
    /// Tick of the birth.
    pub k: u64,
    /// Number of agents born.
    #[serde(default = "one_usize")]
    pub count: usize,
    /// Full-state mean of the newborn agents.
    pub mean: Vec<f64>,
    /// Spread of the newborn agents' states (default: 0).
    pub cov: Option<CovSpec>,
}

/// A scheduled death of `count` agents at tick `k` (the lowest ids alive, or the listed ids).
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DeathSpec {
    /// Tick of the death.
    pub k: u64,
    /// Agent ids that die (alternative to `count`).
    #[serde(default)]
    pub ids: Vec<u64>,
    /// Number of agents that die, chosen by the plant's random stream.
    #[serde(default)]
    pub count: usize,
}

/// `[sensor]`: detections, noise and clutter.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SensorSection {
    /// Probability of detection.
    pub p_detect: f64,
    /// Measurement-noise covariance (measurement space = positions).
    pub noise: CovSpec,
    /// Mean number of clutter points per scan.
    #[serde(default)]
    pub clutter_rate: f64,
    /// Surveillance region: `[[lo, hi], ...]` per measurement axis.
    pub region: Vec<[f64; 2]>,
}

/// `[filter]`: the GM-PHD filter.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FilterSection {
    /// Which estimator.
    pub kind: FilterKind,
    /// Probability of survival.
    pub p_survive: Option<f64>,
    /// Process noise assumed by the filter (full state).
    pub process_noise: Option<CovSpec>,
    /// Birth intensity components.
    #[serde(default)]
    pub births: Vec<ComponentSpec>,
    /// Pruning threshold T.
    pub prune_threshold: Option<f64>,
    /// Merging threshold U (squared Mahalanobis).
    pub merge_threshold: Option<f64>,
    /// Largest number of components kept.
    pub max_components: Option<usize>,
    /// Chi-square gate (squared Mahalanobis), if any.
    pub gate: Option<f64>,
    /// Extraction weight threshold (default 0.5).
    pub extract_threshold: Option<f64>,
    /// OSPA cut-off c for the tracking figures (default 100, Vo's; in the units of the positions).
    pub ospa_cutoff: Option<f64>,
    /// OSPA order p (default 1).
    pub ospa_order: Option<f64>,
    /// `lmb`: tracks whose existence falls below this are removed (default 1e-3).
    pub existence_prune: Option<f64>,
    /// `lmb`: Gaussian components kept per track (default 5).
    pub track_components: Option<usize>,
    /// `lmb`: association groups with at most this many hypotheses are solved exactly, larger ones
    /// sampled (default 10,000).
    pub hypotheses: Option<usize>,
    /// `lmb`: Gibbs sweeps per sampled group (default 1,000).
    pub gibbs_sweeps: Option<usize>,
}

/// The whole scenario file.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ScenarioSpec {
    /// Scenario name (defaults to the file stem).
    pub name: Option<String>,
    /// Free text.
    pub description: Option<String>,
    /// Seed of every random stream.
    #[serde(default)]
    pub seed: u64,
    /// Time step, s.
    pub dt: f64,
    /// Number of control ticks (0, or left out, only in a scenario for tracking alone).
    #[serde(default)]
    pub steps: usize,
    /// Agent dynamics.
    pub model: ModelSpec,
    /// Initial swarm (may be empty when every agent is a scheduled birth).
    #[serde(default)]
    pub initial: InitialSpec,
    /// Desired mixture (required by `run`; tracking scenarios omit it).
    pub desired: Option<DesiredSpec>,
    /// Distance (required by `run`).
    pub distance: Option<DistanceSection>,
    /// Controller (required by `run`).
    pub controller: Option<ControllerSection>,
    /// True agents' noise, births and deaths.
    pub plant: Option<PlantSection>,
    /// Sensor.
    pub sensor: Option<SensorSection>,
    /// Filter.
    pub filter: Option<FilterSection>,
    /// Minimum separation: measured always, enforced with `min_separation`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub safety: Option<SafetySection>,
}

impl ScenarioSpec {
    /// Nothing to drive: no `[plant]`, `[controller]` or `[desired]`, so `steps` may be left out
    /// (`supervisor track` and the Python filters need `[model]`, `[sensor]` and `[filter]`).
    pub fn is_track_only(&self) -> bool {
        self.plant.is_none() && self.controller.is_none() && self.desired.is_none()
    }
}

/// `[safety]`: the minimum separation between agents, measured every tick (`ticks.csv`,
/// `summary.json`) and, with `min_separation`, enforced by the safety filter on each tick's
/// controls.
#[derive(Debug, Clone, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SafetySection {
    /// No two agents closer than this (m) at any tick or between ticks: the safety filter.
    pub min_separation: Option<f64>,
    /// Pairs closer than this (m) count in the summary's `pairs_below` (default: `min_separation`,
    /// else 0.5).
    pub radius: Option<f64>,
    /// Bound on every entry of the applied control, `|u_a| <= max_control`.
    pub max_control: Option<f64>,
    /// Sub-steps per step at which the filter holds pairs apart (default 8, at most 64).
    pub substeps: Option<usize>,
    /// Steps of coast after each step that every pair must also survive apart (default 1, at
    /// most 16): a longer coast sees closing pairs earlier and asks every pair for a lower
    /// closing speed.
    pub coast_steps: Option<usize>,
    /// Under imperfect information, a pair of estimates keeps `min_separation + k (s_i + s_j)`
    /// apart, `s` the root of the trace of an estimate's position covariance (default k = 2).
    pub sigma_margin: Option<f64>,
}

impl Default for InitialSpec {
    fn default() -> Self {
        Self {
            cov: unit_cov(),
            components: vec![],
            random: None,
        }
    }
}

fn unit_cov() -> CovSpec {
    CovSpec::Scalar(1.0)
}

fn one() -> f64 {
    1.0
}
fn ten() -> f64 {
    10.0
}
fn one_usize() -> usize {
    1
}
