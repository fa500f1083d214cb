//! Range checks of single scenario values, each naming its full key (`controller.tol_rel`,
//! `filter.prune_threshold`, `model.positions[1]`): what serde's types cannot say.

use super::{ControllerKind, ControllerSection, FilterSection, ScenarioSpec};
use crate::dynamics::LinearModel;

/// A key and the problem with its value.
pub type KeyProblem = (String, String);

/// The largest magnitude of a position or mean the scenario may give: squares and sums of
/// squares of it stay far from overflowing (1e15 m is over 6000 astronomical units).
pub const MAX_MAGNITUDE: f64 = 1e15;

/// The largest magnitude of an entry of a `linear` model's F or B: its square stays finite
/// (a larger entry overflows a state within a step or two).
pub const MAX_MODEL_ENTRY: f64 = 1e100;

/// A number as a user would write it: plain for ordinary magnitudes, exponent form for huge or
/// tiny ones (`1e300`, not 301 digits).
pub fn num(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 || !v.is_finite() || (1e-4..1e15).contains(&a) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

fn bad<T>(key: &str, problem: String) -> Result<T, KeyProblem> {
    Err((key.to_string(), problem))
}

/// `name`: printable and usable as a file name (it names run directories and plots).
pub fn check_name(name: &str) -> Result<(), KeyProblem> {
    if name.trim().is_empty() {
        return bad(
            "name",
            "is empty: give the scenario a name (or omit the key)".into(),
        );
    }
    if let Some(c) = name.chars().find(|c| c.is_control() || *c == '/') {
        return bad(
            "name",
            format!(
                "contains {}: a name may not hold '/' or control characters (NUL, newline, ...)",
                match c {
                    '/' => "'/'".to_string(),
                    c => format!("the control character U+{:04X}", c as u32),
                }
            ),
        );
    }
    Ok(())
}

/// `dt` and the built model: every entry of F and B finite (a huge `dt` overflows them).
pub fn check_model_entries(spec: &ScenarioSpec, m: &LinearModel) -> Result<(), KeyProblem> {
    let finite = |x: &nalgebra::DMatrix<f64>| x.iter().all(|v| v.is_finite());
    if !(finite(&m.a) && finite(&m.b)) {
        return bad(
            "dt",
            format!(
                "{} s gives the {} model entries that are not finite: use a smaller step",
                num(spec.dt),
                m.name
            ),
        );
    }
    if let super::ModelSpec::Linear { .. } = spec.model {
        for (key, x) in [("model.transition", &m.a), ("model.control", &m.b)] {
            for r in 0..x.nrows() {
                for c in 0..x.ncols() {
                    let v = x[(r, c)];
                    if v.abs() > MAX_MODEL_ENTRY {
                        return bad(
                            key,
                            format!(
                                "row {r}, entry {c} is {}: entries above {} in magnitude overflow the state within a step or two",
                                num(v),
                                num(MAX_MODEL_ENTRY)
                            ),
                        );
                    }
                }
            }
        }
    }
    Ok(())
}

/// Every value of `v` at most [`MAX_MAGNITUDE`] in magnitude.
pub fn check_magnitude(key: &str, v: &[f64]) -> Result<(), KeyProblem> {
    match v.iter().find(|x| !(x.abs() <= MAX_MAGNITUDE)) {
        Some(x) => bad(
            key,
            format!(
                "{} is not a finite value of magnitude at most {}",
                num(*x),
                num(MAX_MAGNITUDE)
            ),
        ),
        None => Ok(()),
    }
}

/// `desired.pattern_scale`: a positive finite size.
pub fn check_pattern_scale(v: f64) -> Result<(), KeyProblem> {
    if !(v.is_finite() && v > 0.0 && v <= MAX_MAGNITUDE) {
        return bad(
            "desired.pattern_scale",
            format!(
                "{} is not a positive size (the pattern's radius in metres)",
                num(v)
            ),
        );
    }
    Ok(())
}

/// `[filter]`'s numbers, each in its range.
pub fn check_filter(f: &FilterSection) -> Result<(), KeyProblem> {
    let key = |k: &str| format!("filter.{k}");
    let check = |k: &str, v: Option<f64>, ok: fn(f64) -> bool, want: &str| match v {
        Some(v) if !ok(v) => bad(&key(k), format!("{} {want}", num(v))),
        _ => Ok(()),
    };
    check(
        "p_survive",
        f.p_survive,
        |v| (0.0..=1.0).contains(&v),
        "is not a probability (0 to 1)",
    )?;
    check(
        "prune_threshold",
        f.prune_threshold,
        |v| (0.0..1.0).contains(&v),
        "prunes every component: a target's component has weight of about 1, so the threshold must be at least 0 and below 1 (default 1e-5)",
    )?;
    check(
        "existence_prune",
        f.existence_prune,
        |v| v > 0.0 && v < 1.0,
        "is outside (0, 1): tracks whose existence probability falls below it are removed (default 1e-3)",
    )?;
    for (k, v) in [
        ("track_components", f.track_components),
        ("hypotheses", f.hypotheses),
        ("gibbs_sweeps", f.gibbs_sweeps),
    ] {
        if v == Some(0) {
            return bad(&key(k), "must be at least 1".into());
        }
    }
    let lmb_only = [
        ("existence_prune", f.existence_prune.is_some()),
        ("track_components", f.track_components.is_some()),
        ("hypotheses", f.hypotheses.is_some()),
        ("gibbs_sweeps", f.gibbs_sweeps.is_some()),
    ];
    if f.kind != super::spec::FilterKind::Lmb
        && let Some((k, _)) = lmb_only.iter().find(|(_, set)| *set)
    {
        return bad(
            &key(k),
            "configures the labeled filter: it needs kind = \"lmb\"".into(),
        );
    }
    check(
        "merge_threshold",
        f.merge_threshold,
        |v| v.is_finite() && v >= 0.0,
        "is not a finite non-negative distance",
    )?;
    check(
        "gate",
        f.gate,
        |v| v.is_finite() && v > 0.0,
        "is not a positive finite gate (a squared Mahalanobis distance)",
    )?;
    check(
        "extract_threshold",
        f.extract_threshold,
        |v| v.is_finite() && v >= 0.0,
        "is not a finite non-negative weight",
    )?;
    check(
        "ospa_cutoff",
        f.ospa_cutoff,
        |v| v.is_finite() && v > 0.0,
        "is not a positive finite cut-off (metres)",
    )?;
    check(
        "ospa_order",
        f.ospa_order,
        |v| v.is_finite() && v >= 1.0,
        "is not a finite order of at least 1",
    )?;
    if f.max_components == Some(0) {
        return bad(&key("max_components"), "must be at least 1".into());
    }
    Ok(())
}

/// `[controller]`'s numbers, each in its range (the options of the other controller are
/// refused where the controller is built, `stages::build`).
pub fn check_controller(c: &ControllerSection) -> Result<(), KeyProblem> {
    let key = |k: &str| format!("controller.{k}");
    let check = |k: &str, v: Option<f64>, ok: fn(f64) -> bool, want: &str| match v {
        Some(v) if !ok(v) => bad(&key(k), format!("{} {want}", num(v))),
        _ => Ok(()),
    };
    let tol = |v: f64| v.is_finite() && v >= 0.0;
    check(
        "tol_rel",
        c.tol_rel,
        tol,
        "is not a finite non-negative tolerance",
    )?;
    check(
        "tol_grad",
        c.tol_grad,
        tol,
        "is not a finite non-negative tolerance",
    )?;
    for (k, v) in [
        ("max_iter", c.max_iter),
        ("memory", c.memory),
        ("horizon", c.horizon),
    ] {
        if v == Some(0) {
            return bad(&key(k), "must be at least 1".into());
        }
    }
    if c.kind == ControllerKind::Ilqr {
        check(
            "mu0",
            c.mu0,
            |v| v.is_finite() && v >= 0.0,
            "is not a finite non-negative regularisation",
        )?;
        check(
            "mu_min",
            c.mu_min,
            |v| v.is_finite() && v > 0.0 && v < crate::control::IlqrOptions::default().mu_max,
            "is not a positive regularisation below the maximum",
        )?;
        check(
            "delta0",
            c.delta0,
            |v| v.is_finite() && v > 1.0,
            "is not a finite factor above 1",
        )?;
        check(
            "c1",
            c.c1,
            |v| (0.0..1.0).contains(&v),
            "is not in [0, 1) (the accepted fraction of the expected reduction)",
        )?;
    }
    Ok(())
}

/// The key inside `[model]` of a serde error that named only `model` (its `kind` tag hides the
/// path): the model table read again as the variant's own fields.
pub fn model_key_error(model: &toml::Value) -> Option<KeyProblem> {
    #[derive(serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Linear {
        transition: Vec<Vec<f64>>,
        control: Option<Vec<Vec<f64>>>,
        positions: Vec<usize>,
    }
    #[derive(serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Cw {
        mean_motion: Option<f64>,
        mu: Option<f64>,
        orbit_radius: Option<f64>,
    }
    let mut t = model.as_table()?.clone();
    let kind = t.remove("kind")?;
    let v = toml::Value::Table(t);
    let path_of = |e: serde_path_to_error::Error<toml::de::Error>| {
        let path = e.path().to_string();
        let inner = e.into_inner().to_string();
        let first = inner.lines().next().unwrap_or_default().to_string();
        // A missing field is reported at the table itself (path ".").
        let key = if path == "." {
            "model".to_string()
        } else {
            format!("model.{path}")
        };
        (key, first)
    };
    match kind.as_str()? {
        "linear" => serde_path_to_error::deserialize::<_, Linear>(v)
            .err()
            .map(path_of),
        "clohessy_wiltshire" => serde_path_to_error::deserialize::<_, Cw>(v)
            .err()
            .map(path_of),
        _ => None,
    }
}
