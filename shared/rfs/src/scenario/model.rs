//! `[model]`: the discrete agent model of a model spec.

use super::ModelSpec;
use crate::dynamics::{self, LinearModel};
use crate::error::{Result, RfsError};

/// The discrete model of a `[model] kind = "linear"` section, or the key and the problem.
pub fn linear_model(
    transition: &[Vec<f64>],
    control: Option<&[Vec<f64>]>,
    positions: &[usize],
    dt: f64,
) -> std::result::Result<LinearModel, (String, String)> {
    let bad = |key: &str, p: String| Err((key.to_string(), p));
    let nx = transition.len();
    if nx == 0 {
        return bad(
            "model.transition",
            "is empty: give F as a list of rows".into(),
        );
    }
    if nx > crate::mixture::MAX_DIM {
        return bad(
            "model.transition",
            format!(
                "has {nx} rows: at most {} states are supported",
                crate::mixture::MAX_DIM
            ),
        );
    }
    let rows = |key: &str,
                m: &[Vec<f64>],
                ncols: usize|
     -> std::result::Result<Vec<f64>, (String, String)> {
        let mut v = Vec::with_capacity(m.len() * ncols);
        for (r, row) in m.iter().enumerate() {
            if row.len() != ncols {
                return Err((
                    key.to_string(),
                    format!("row {r} has {} entries, expected {ncols}", row.len()),
                ));
            }
            if let Some(c) = row.iter().position(|x| !x.is_finite()) {
                return Err((
                    key.to_string(),
                    format!(
                        "row {r}, entry {c} is {}: every entry must be finite",
                        row[c]
                    ),
                ));
            }
            v.extend_from_slice(row);
        }
        Ok(v)
    };
    let a = rows("model.transition", transition, nx)?;
    let (nu, b) = match control {
        None => (0, Vec::new()),
        Some(c) => {
            if c.len() != nx {
                return bad(
                    "model.control",
                    format!(
                        "has {} rows, expected {nx} (one per state of the transition)",
                        c.len()
                    ),
                );
            }
            let nu = c[0].len();
            if nu == 0 {
                return bad(
                    "model.control",
                    "has no columns: omit model.control for a model without control input".into(),
                );
            }
            (nu, rows("model.control", c, nu)?)
        }
    };
    if positions.is_empty() {
        return bad(
            "model.positions",
            "is empty: list the indices of the state entries the sensor measures".into(),
        );
    }
    let max_np = crate::measurement::MAX_MEAS_DIM;
    if positions.len() > max_np {
        return bad(
            "model.positions",
            format!(
                "lists {} indices: at most {max_np} measured axes are supported",
                positions.len()
            ),
        );
    }
    for (j, &p) in positions.iter().enumerate() {
        if p >= nx {
            return bad(
                "model.positions",
                format!(
                    "index {p} is out of range: the transition has {nx} states (indices 0..={})",
                    nx - 1
                ),
            );
        }
        if positions[..j].contains(&p) {
            return bad("model.positions", format!("index {p} is listed twice"));
        }
    }
    Ok(LinearModel {
        name: "linear".into(),
        dt,
        a: nalgebra::DMatrix::from_row_slice(nx, nx, &a),
        b: nalgebra::DMatrix::from_row_slice(nx, nu, &b),
        position_indices: positions.to_vec(),
        velocity_indices: Vec::new(),
    })
}

/// Mean motion of a Clohessy-Wiltshire model spec.
pub fn cw_mean_motion(spec: &ModelSpec) -> Result<f64> {
    match spec {
        ModelSpec::ClohessyWiltshire {
            mean_motion,
            mu,
            orbit_radius,
        } => match (mean_motion, mu, orbit_radius) {
            (Some(n), None, None) => Ok(*n),
            (None, Some(mu), Some(a)) => dynamics::mean_motion(*mu, *a),
            _ => Err(RfsError::invalid(
                "clohessy_wiltshire",
                "give either mean_motion, or both mu and orbit_radius",
            )),
        },
        _ => Err(RfsError::invalid("model", "not a Clohessy-Wiltshire model")),
    }
}

/// Builds the discrete model of a spec.
pub fn build_model(spec: &ModelSpec, dt: f64) -> Result<LinearModel> {
    match spec {
        ModelSpec::DoubleIntegrator => dynamics::double_integrator(dt),
        ModelSpec::ClohessyWiltshire { .. } => {
            dynamics::clohessy_wiltshire(cw_mean_motion(spec)?, dt)
        }
        ModelSpec::ConstantVelocity => dynamics::constant_velocity(dt),
        ModelSpec::Linear {
            transition,
            control,
            positions,
        } => linear_model(transition, control.as_deref(), positions, dt)
            .map_err(|(key, problem)| RfsError::invalid(key, problem)),
    }
}
