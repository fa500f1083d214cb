//! What a distance is: its kind and weights ([`DistanceSpec`], with the authors' costs), and how it
//! is evaluated ([`EvalOptions`], [`Strategy`]).

use super::eval::Q_CUT;
use crate::error::{Result, ensure_finite};

/// Which distance; also a scenario's `distance.kind` (`"l2"`, `"l2q"`, `"cs"`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
pub enum DistanceKind {
    /// `"l2"`: weighted `L2^2` distance.
    #[serde(rename = "l2")]
    L2,
    /// `"l2q"`: weighted `L2^2` plus the log ("quadratic") term.
    #[serde(rename = "l2q")]
    L2Quadratic,
    /// `"cs"`: Cauchy-Schwarz divergence (scale invariant: `f = c g` gives 0).
    #[serde(rename = "cs")]
    CauchySchwarz,
}

/// The distance and its weights (see the module documentation for the formulas).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DistanceSpec {
    /// Which distance.
    pub kind: DistanceKind,
    /// Weight of `J_ff` (L2 kinds) or overall factor (Cauchy-Schwarz).
    pub self_weight: f64,
    /// Weight of `-2 J_fg` (L2 kinds only).
    pub cross_weight: f64,
    /// Weight of `J_gg` (L2 kinds, when `include_desired_self`).
    pub desired_weight: f64,
    /// Weight of `-sum w w ln N` ([`DistanceKind::L2Quadratic`] only).
    pub alpha: f64,
    /// Include the constant desired self term (`J_gg`, or `0.5 ln J_gg` for Cauchy-Schwarz).
    pub include_desired_self: bool,
}

impl DistanceSpec {
    /// Plain `L2^2 = J_ff - 2 J_fg + J_gg` (non-negative, zero when `f = g`).
    pub fn l2() -> Self {
        Self {
            kind: DistanceKind::L2,
            self_weight: 1.0,
            cross_weight: 1.0,
            desired_weight: 1.0,
            alpha: 0.0,
            include_desired_self: true,
        }
    }

    /// The Cauchy-Schwarz divergence with its constant term (non-negative, zero when `f = c g`).
    pub fn cauchy_schwarz() -> Self {
        Self {
            kind: DistanceKind::CauchySchwarz,
            ..Self::l2()
        }
    }

    /// The paper's `scale * D_L2mod(alpha)`: `self = cross = desired = scale`, log weight `scale * alpha`.
    pub fn l2_mod(scale: f64, alpha: f64) -> Self {
        Self {
            kind: DistanceKind::L2Quadratic,
            self_weight: scale,
            cross_weight: scale,
            desired_weight: scale,
            alpha: scale * alpha,
            include_desired_self: true,
        }
    }

    /// The authors' Cases 1-3 cost `600 (J_ff - 2 J_fg) + sum w w (-ln N)`: `600 D_L2mod(1/600)` without
    /// the constant `J_gg`.
    pub fn paper_acceleration() -> Self {
        Self {
            include_desired_self: false,
            ..Self::l2_mod(600.0, 1.0 / 600.0)
        }
    }

    /// The authors' Clohessy-Wiltshire cost `300 J_ff - 2400 J_fg + (1/30) sum w w (-ln N)`.
    pub fn paper_cw() -> Self {
        Self {
            kind: DistanceKind::L2Quadratic,
            self_weight: 300.0,
            cross_weight: 1200.0,
            desired_weight: 300.0,
            alpha: 1.0 / 30.0,
            include_desired_self: false,
        }
    }

    /// Checks that every weight is finite.
    pub fn validate(&self) -> Result<()> {
        ensure_finite(
            "distance weights",
            &[
                self.self_weight,
                self.cross_weight,
                self.desired_weight,
                self.alpha,
            ],
        )
    }

    pub(super) fn log_weight(&self) -> f64 {
        if self.kind == DistanceKind::L2Quadratic {
            self.alpha
        } else {
            0.0
        }
    }
}

/// When the bucket grid is used to skip far pairs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GridPolicy {
    /// When the components are many and spread over several cut-off radii.
    Auto,
    /// Never.
    Never,
    /// Whenever the term allows it (for tests).
    Always,
}

/// Evaluation options; the defaults are the fastest exact choices.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvalOptions {
    /// Use the shared-covariance and collapsed-log fast paths when they apply. `false` forces the
    /// general per-pair code (for cross-checks).
    pub fast_paths: bool,
    /// Bucket grid policy.
    pub grid: GridPolicy,
    /// Largest per-pair factor table, in doubles; beyond it pair factors are formed on the fly
    /// (the same arithmetic, bit for bit). The default, 2^16 (512 KiB), tables the pairs of up to
    /// about 140 components in 3-D: a table of every pair grows as `n^2` while the cut-off visits
    /// only near pairs, and the controller builds one cost per horizon step (at 1,000 filter
    /// components a table was 28 MB and half a million factorisations per step).
    pub table_budget: usize,
    /// Squared-Mahalanobis cut-off of the pair terms ([`Q_CUT`]; `f64::INFINITY` keeps every pair).
    pub q_cut: f64,
}

impl Default for EvalOptions {
    fn default() -> Self {
        Self {
            fast_paths: true,
            grid: GridPolicy::Auto,
            table_budget: 1 << 16,
            q_cut: Q_CUT,
        }
    }
}

/// How the pair covariances of one term are handled.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PairPath {
    /// Every pair has `S = s I`.
    Isotropic,
    /// Every pair has the same `S`.
    Shared,
    /// `S` depends on one index only (one mixture has a shared covariance): a factor per component.
    PerComponent,
    /// A precomputed factor per pair.
    PerPairTable,
    /// Factors formed on the fly (tables over budget).
    OnTheFly,
}

/// How the log term is evaluated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LogPath {
    /// No log term.
    None,
    /// Collapsed to the moments of `g` (its covariances are shared).
    Collapsed,
    /// Summed over every pair.
    PerPair,
}

/// The evaluation paths a [`DistanceCost`] chose (for tests and diagnostics).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Strategy {
    /// Self (ff) pairs.
    pub self_pairs: PairPath,
    /// Cross (fg) pairs.
    pub cross_pairs: PairPath,
    /// Log term.
    pub log: LogPath,
    /// Whether a grid over `g` prunes the cross pairs.
    pub cross_grid: bool,
    /// Grid policy for the self pairs (decided per evaluation under [`GridPolicy::Auto`]).
    pub self_grid: GridPolicy,
}
