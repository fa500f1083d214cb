//! GM-PHD prediction (paper eq. rfs1; Vo & Ma 2006, Prop. 2) with the per-component control:
//! survivors `p_S w, A m + B u, A P A^T + Q`, then spawned components, then the birth intensity.
#![allow(clippy::needless_range_loop)]

use super::params::PhdParams;
use crate::dynamics::LinearModel;
use crate::error::{Result, RfsError};
use crate::linalg::fixed::{Mat, load, mat_vec, mul, mul_bt, store, symmetrise, vload};
use crate::linalg::row_major as to_row_major;
use crate::linalg::with_dim;
use crate::mixture::Mixture;

/// Checks that `model` fits the filter's state dimension and is finite.
pub(crate) fn check_model(params: &PhdParams, model: &LinearModel) -> Result<()> {
    let nx = params.nx();
    if model.a.shape() != (nx, nx) {
        return Err(RfsError::dimension(
            "dynamics A",
            nx * nx,
            model.a.nrows() * model.a.ncols(),
        ));
    }
    if model.b.nrows() != nx {
        return Err(RfsError::dimension("dynamics B rows", nx, model.b.nrows()));
    }
    crate::error::ensure_finite("dynamics A", model.a.as_slice())?;
    crate::error::ensure_finite("dynamics B", model.b.as_slice())
}

/// Checks that `controls` (if any) hold `n_components * nu` finite values.
pub(crate) fn check_controls(
    controls: Option<&[f64]>,
    n_components: usize,
    nu: usize,
) -> Result<()> {
    if let Some(u) = controls {
        if u.len() != n_components * nu {
            return Err(RfsError::dimension(
                "controls (one row of nu values per posterior component)",
                n_components * nu,
                u.len(),
            ));
        }
        if let Some(i) = u.iter().position(|v| !v.is_finite()) {
            return Err(RfsError::NotFinite {
                what: format!("control of component {}", i / nu.max(1)),
            });
        }
    }
    Ok(())
}

/// The predicted intensity of `posterior` into `out` (cleared first).
///
/// `controls`, when given, holds one row of `model.nu()` values per posterior component, in the
/// posterior's order: component `i` is predicted to `A m_i + B u_i`. `None` means zero control.
/// Output order: the survivors (aligned with `posterior`), then for each posterior component its
/// spawned components, then the birth components.
pub fn predict(
    params: &PhdParams,
    model: &LinearModel,
    posterior: &Mixture,
    controls: Option<&[f64]>,
    out: &mut Mixture,
) -> Result<()> {
    let nx = params.nx();
    check_model(params, model)?;
    if posterior.dim() != nx {
        return Err(RfsError::dimension(
            "posterior mixture",
            nx,
            posterior.dim(),
        ));
    }
    check_controls(controls, posterior.len(), model.nu())?;
    if out.dim() != nx {
        *out = Mixture::new(nx)?;
    }
    out.clear();
    with_dim!(
        nx,
        Err(RfsError::invalid("state dimension", "outside 1..=6")),
        NX => predict_fixed::<NX>(params, model, posterior, controls, out)
    )
}

/// A Gaussian's covariance carried through a linear map: `F P F^T + Q`, symmetrised (the
/// survival and the spawn predictions).
#[inline]
fn propagate<const NX: usize>(f: &Mat<NX, NX>, p: &Mat<NX, NX>, q: &Mat<NX, NX>) -> Mat<NX, NX> {
    let mut out = mul_bt(&mul(f, p), f);
    for r in 0..NX {
        for c in 0..NX {
            out[r][c] += q[r][c];
        }
    }
    symmetrise(&mut out);
    out
}

fn predict_fixed<const NX: usize>(
    params: &PhdParams,
    model: &LinearModel,
    posterior: &Mixture,
    controls: Option<&[f64]>,
    out: &mut Mixture,
) -> Result<()> {
    let a: Mat<NX, NX> = load(&to_row_major(&model.a));
    let q: Mat<NX, NX> = load(&to_row_major(&params.q));
    let b = to_row_major(&model.b);
    let nu = model.nu();
    let spawns: Vec<(f64, Mat<NX, NX>, [f64; NX], Mat<NX, NX>)> = params
        .spawn
        .iter()
        .map(|s| {
            (
                s.weight,
                load(&to_row_major(&s.f)),
                vload(&s.d),
                load(&to_row_major(&s.q)),
            )
        })
        .collect();
    let mut pbuf = [0.0; 36];
    let p_s = params.p_s;
    for i in 0..posterior.len() {
        let m: [f64; NX] = vload(posterior.mean(i));
        let p: Mat<NX, NX> = load(posterior.cov(i));
        let mut mp = mat_vec(&a, &m);
        if let Some(u) = controls {
            let ui = &u[i * nu..(i + 1) * nu];
            for r in 0..NX {
                let mut s = 0.0;
                for c in 0..nu {
                    s += b[r * nu + c] * ui[c];
                }
                mp[r] += s;
            }
        }
        store(&propagate(&a, &p, &q), &mut pbuf[..NX * NX]);
        out.push_unchecked(p_s * posterior.weight(i), &mp, &pbuf[..NX * NX]);
    }
    if !spawns.is_empty() {
        for i in 0..posterior.len() {
            let m: [f64; NX] = vload(posterior.mean(i));
            let p: Mat<NX, NX> = load(posterior.cov(i));
            for (w, f, d, qb) in &spawns {
                let mut ms = mat_vec(f, &m);
                for r in 0..NX {
                    ms[r] += d[r];
                }
                store(&propagate(f, &p, qb), &mut pbuf[..NX * NX]);
                out.push_unchecked(w * posterior.weight(i), &ms, &pbuf[..NX * NX]);
            }
        }
    }
    let birth = &params.birth;
    for i in 0..birth.len() {
        out.push_unchecked(birth.weight(i), birth.mean(i), birth.cov(i));
    }
    Ok(())
}
