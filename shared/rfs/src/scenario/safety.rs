//! `[safety]` and `initial.random.min_spacing`: their checks, and the Poisson-disk deployment.

use super::checks::{KeyProblem, num};
use super::spec::{ModelSpec, ScenarioSpec};
use crate::rng::TickRng;
use std::collections::HashMap;

/// The largest `safety.substeps`.
pub const MAX_SUBSTEPS: usize = 64;

fn bad<T>(key: &str, problem: String) -> Result<T, KeyProblem> {
    Err((key.to_string(), problem))
}

/// Checks `[safety]` against the model and the desired points `targets` (at t = 0).
/// `initial` (its agents: weight at least 0.5) must start at least `min_separation` apart.
pub(super) fn check_section(
    spec: &ScenarioSpec,
    targets: &[Vec<f64>],
    initial: &crate::mixture::Mixture,
    position_indices: &[usize],
) -> Result<(), KeyProblem> {
    let Some(s) = &spec.safety else {
        return Ok(());
    };
    let positive = |key: &str, v: Option<f64>, what: &str| match v {
        Some(v) if !(v.is_finite() && v > 0.0) => {
            bad(key, format!("{} is not a positive {what}", num(v)))
        }
        _ => Ok(()),
    };
    positive("safety.min_separation", s.min_separation, "distance")?;
    positive("safety.radius", s.radius, "distance")?;
    positive("safety.max_control", s.max_control, "bound")?;
    if let Some(k) = s.sigma_margin
        && !(k.is_finite() && k >= 0.0)
    {
        return bad(
            "safety.sigma_margin",
            format!("{} is not a non-negative number", num(k)),
        );
    }
    if let Some(n) = s.substeps
        && !(1..=MAX_SUBSTEPS).contains(&n)
    {
        return bad(
            "safety.substeps",
            format!("{n} is outside 1..={MAX_SUBSTEPS}"),
        );
    }
    if let Some(n) = s.coast_steps
        && !(1..=crate::safety::MAX_COAST_STEPS).contains(&n)
    {
        return bad(
            "safety.coast_steps",
            format!(
                "{n} is not between 1 and {}",
                crate::safety::MAX_COAST_STEPS
            ),
        );
    }
    let enforced = s.min_separation.is_some();
    for (key, set) in [
        ("safety.max_control", s.max_control.is_some()),
        ("safety.substeps", s.substeps.is_some()),
        ("safety.coast_steps", s.coast_steps.is_some()),
        ("safety.sigma_margin", s.sigma_margin.is_some()),
    ] {
        if set && !enforced {
            return bad(
                key,
                "configures the safety filter, which runs only with safety.min_separation".into(),
            );
        }
    }
    if let Some(d) = s.min_separation {
        if !matches!(
            spec.model,
            ModelSpec::DoubleIntegrator | ModelSpec::ClohessyWiltshire { .. }
        ) {
            return bad(
                "safety.min_separation",
                "the safety filter follows the model between ticks: it needs kind = \"double_integrator\" or \"clohessy_wiltshire\"".into(),
            );
        }
        if spec.controller.is_none() {
            return bad(
                "safety.min_separation",
                "filters the controller's controls: the scenario has no [controller]".into(),
            );
        }
        let flat: Vec<f64> = targets.iter().flatten().copied().collect();
        let dim = targets.first().map_or(0, Vec::len);
        if let Some(c) = crate::safety::closest_pair(&flat, dim)
            && d > c.distance
        {
            return bad(
                "safety.min_separation",
                format!(
                    "{} m is more than the pattern's spacing: desired points {} and {} are {} m apart, so no formation keeps it",
                    num(d),
                    c.i,
                    c.j,
                    num(c.distance)
                ),
            );
        }
        // The filter keeps pairs apart from a safe start; it cannot part agents that start
        // closer than `d` (they brake and the plan pulls them back).
        let pos: Vec<f64> = (0..initial.len())
            .filter(|&i| initial.weights()[i] >= 0.5)
            .flat_map(|i| position_indices.iter().map(move |&p| initial.mean(i)[p]))
            .collect();
        if let Some(c) = crate::safety::closest_pair(&pos, position_indices.len())
            && d > c.distance
        {
            return bad(
                "safety.min_separation",
                format!(
                    "{} m, but initial agents {} and {} start {} m apart: deploy them at least that far apart (initial.random.min_spacing)",
                    num(d),
                    c.i,
                    c.j,
                    num(c.distance)
                ),
            );
        }
    }
    Ok(())
}

/// `count` positions (`axes` coordinates each, the first `random_axes` of them drawn, the rest 0)
/// uniform in `[lo, hi]`, no two closer than `spacing`: candidates drawn one after another and
/// kept when far enough from every kept one (dart throwing), at most `30 count + 1000` draws.
pub(super) fn poisson_box(
    rng: &mut TickRng,
    count: usize,
    box_: [f64; 2],
    axes: usize,
    random_axes: usize,
    spacing: f64,
) -> Result<Vec<Vec<f64>>, KeyProblem> {
    let key = "initial.random.min_spacing";
    if !(spacing.is_finite() && spacing > 0.0) {
        return bad(key, format!("{} is not a positive distance", num(spacing)));
    }
    let [lo, hi] = box_;
    let side = hi - lo;
    // Random placement fills at most about 55 % of the plane (the jamming limit of random
    // sequential adsorption; about 38 % of space in 3-D): beyond it, say so at once.
    let ball = match random_axes {
        1 => spacing,
        2 => std::f64::consts::PI * spacing * spacing / 4.0,
        _ => std::f64::consts::PI * spacing.powi(3) / 6.0,
    };
    let fill = [0.75, 0.75, 0.547, 0.38][random_axes.min(3)];
    let room = (side + spacing).powi(random_axes as i32) * fill / ball;
    let need_side = |f: f64| (count as f64 * ball / f).powf(1.0 / random_axes as f64) - spacing;
    if count as f64 > room {
        return bad(
            key,
            format!(
                "{count} agents {} m apart do not fit in the box [{}, {}] (about {} at most by random placement): grow initial.random.position_box to a side of at least {:.1} m or lower min_spacing",
                num(spacing),
                num(lo),
                num(hi),
                room.floor(),
                need_side(fill * 0.8)
            ),
        );
    }
    let cell = spacing / (random_axes.max(1) as f64).sqrt();
    let key_of = |p: &[f64]| -> [i64; 3] {
        let mut k = [0i64; 3];
        for a in 0..random_axes.min(3) {
            k[a] = ((p[a] - lo) / cell).floor() as i64;
        }
        k
    };
    let mut cells: HashMap<[i64; 3], Vec<usize>> = HashMap::new();
    let mut out: Vec<Vec<f64>> = Vec::with_capacity(count);
    let reach = (spacing / cell).ceil() as i64;
    let tries = 30 * count + 1000;
    for _ in 0..tries {
        if out.len() == count {
            break;
        }
        let mut p = vec![0.0; axes];
        for v in p.iter_mut().take(random_axes) {
            *v = rng.uniform_in(lo, hi);
        }
        let k = key_of(&p);
        let mut ok = true;
        'scan: for dx in -reach..=reach {
            for dy in if random_axes > 1 {
                -reach..=reach
            } else {
                0..=0
            } {
                for dz in if random_axes > 2 {
                    -reach..=reach
                } else {
                    0..=0
                } {
                    if let Some(v) = cells.get(&[k[0] + dx, k[1] + dy, k[2] + dz]) {
                        for &j in v {
                            let d2: f64 =
                                (0..random_axes).map(|a| (p[a] - out[j][a]).powi(2)).sum();
                            if d2 < spacing * spacing {
                                ok = false;
                                break 'scan;
                            }
                        }
                    }
                }
            }
        }
        if ok {
            cells.entry(k).or_default().push(out.len());
            out.push(p);
        }
    }
    if out.len() < count {
        return bad(
            key,
            format!(
                "placed only {} of {count} agents {} m apart in the box [{}, {}] after {tries} draws: grow initial.random.position_box to a side of at least {:.1} m or lower min_spacing",
                out.len(),
                num(spacing),
                num(lo),
                num(hi),
                need_side(fill * 0.8)
            ),
        );
    }
    Ok(out)
}
