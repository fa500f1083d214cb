//! A plain, dense textbook GM-PHD (Vo & Ma 2006, Tables I and II) on `nalgebra::DMatrix`: every
//! (measurement, component) pair, the full `J (1 + M)` mixture, brute-force `O(J^2)` merging. It is the
//! "before" of the benchmark and the oracle of the tests, not for production use.
#![allow(clippy::needless_range_loop)]

use super::params::PhdParams;
use crate::dynamics::LinearModel;
use crate::error::{Result, RfsError};
use crate::gaussian::{cholesky, ln_normal};
use crate::linalg::row_major as to_row_major;
use crate::mixture::Mixture;
use nalgebra::{DMatrix, DVector};

fn cov_of(m: &Mixture, i: usize) -> DMatrix<f64> {
    let d = m.dim();
    DMatrix::from_row_slice(d, d, m.cov(i))
}

fn push(out: &mut Mixture, w: f64, m: &DVector<f64>, p: &DMatrix<f64>) {
    let sym = (p + p.transpose()) * 0.5;
    out.push_unchecked(w, m.as_slice(), &to_row_major(&sym));
}

/// Dense prediction (survivors with control, spawns, births).
pub fn predict(
    params: &PhdParams,
    model: &LinearModel,
    post: &Mixture,
    controls: Option<&[f64]>,
) -> Result<Mixture> {
    let mut out = Mixture::new(post.dim())?;
    let nu = model.nu();
    for i in 0..post.len() {
        let m = DVector::from_column_slice(post.mean(i));
        let mut mp = &model.a * &m;
        if let Some(u) = controls {
            mp += &model.b * DVector::from_column_slice(&u[i * nu..(i + 1) * nu]);
        }
        let pp = &model.a * cov_of(post, i) * model.a.transpose() + &params.q;
        push(&mut out, params.p_s * post.weight(i), &mp, &pp);
    }
    for i in 0..post.len() {
        for s in &params.spawn {
            let m =
                &s.f * DVector::from_column_slice(post.mean(i)) + DVector::from_column_slice(&s.d);
            let p = &s.f * cov_of(post, i) * s.f.transpose() + &s.q;
            push(&mut out, s.weight * post.weight(i), &m, &p);
        }
    }
    for i in 0..params.birth.len() {
        out.push_unchecked(
            params.birth.weight(i),
            params.birth.mean(i),
            params.birth.cov(i),
        );
    }
    Ok(out)
}

/// Dense update over every pair (no gate, no cut-off), textbook formulas with an explicit inverse.
pub fn update(params: &PhdParams, pred: &Mixture, scan: &[Vec<f64>]) -> Result<Mixture> {
    let mut out = Mixture::new(pred.dim())?;
    let (h, r) = (&params.h(), &params.sensor.noise);
    let nz = h.nrows();
    let mut parts = Vec::new();
    for j in 0..pred.len() {
        let p = cov_of(pred, j);
        let m = DVector::from_column_slice(pred.mean(j));
        let s = h * &p * h.transpose() + r;
        let s = (&s + s.transpose()) * 0.5;
        let sinv = s
            .clone()
            .try_inverse()
            .ok_or_else(|| RfsError::NotSpd { what: "S".into() })?;
        let k = &p * h.transpose() * sinv;
        let pc = (DMatrix::identity(p.nrows(), p.nrows()) - &k * h) * &p;
        let chol = cholesky("S", &to_row_major(&s), nz)?;
        parts.push((h * &m, k, pc, chol, m));
    }
    for j in 0..pred.len() {
        let p = cov_of(pred, j);
        push(
            &mut out,
            (1.0 - params.sensor.p_detect) * pred.weight(j),
            &parts[j].4,
            &p,
        );
    }
    for z in scan {
        let zv = DVector::from_column_slice(z);
        let terms: Vec<f64> = (0..pred.len())
            .map(|j| {
                params.sensor.p_detect
                    * pred.weight(j)
                    * ln_normal(z, parts[j].0.as_slice(), &parts[j].3).exp()
            })
            .collect();
        let denom = params.kappa() + terms.iter().sum::<f64>();
        for j in 0..pred.len() {
            let m = &parts[j].4 + &parts[j].1 * (&zv - &parts[j].0);
            push(&mut out, terms[j] / denom, &m, &parts[j].2);
        }
    }
    Ok(out)
}

/// Brute-force prune, merge and cap (same output order as [`super::reduce()`]).
pub fn reduce(params: &PhdParams, m: &Mixture) -> Result<Mixture> {
    let d = m.dim();
    let idx: Vec<usize> = (0..m.len())
        .filter(|&i| m.weight(i) >= params.prune_threshold && m.weight(i) > 0.0)
        .collect();
    let mut taken = vec![false; idx.len()];
    let mut order: Vec<usize> = (0..idx.len()).collect();
    order.sort_by(|&a, &b| {
        m.weight(idx[b])
            .total_cmp(&m.weight(idx[a]))
            .then(a.cmp(&b))
    });
    let chols: Vec<_> = idx
        .iter()
        .map(|&i| cholesky("P", m.cov(i), d))
        .collect::<Result<_>>()?;
    let mut merged = Mixture::new(d)?;
    for &s in &order {
        if taken[s] {
            continue;
        }
        let ms = m.mean(idx[s]);
        let cl: Vec<usize> = (0..idx.len())
            .filter(|&t| {
                !taken[t] && {
                    let diff: Vec<f64> =
                        m.mean(idx[t]).iter().zip(ms).map(|(a, b)| a - b).collect();
                    crate::gaussian::mahalanobis2(&chols[t], &diff) <= params.merge_threshold
                }
            })
            .collect();
        let w: f64 = cl.iter().map(|&t| m.weight(idx[t])).sum();
        let mut mean = DVector::zeros(d);
        for &t in &cl {
            mean += DVector::from_column_slice(m.mean(idx[t])) * m.weight(idx[t]);
            taken[t] = true;
        }
        mean /= w;
        let mut p = DMatrix::zeros(d, d);
        for &t in &cl {
            let dm = &mean - DVector::from_column_slice(m.mean(idx[t]));
            p += (cov_of(m, idx[t]) + &dm * dm.transpose()) * m.weight(idx[t]);
        }
        push(&mut merged, w, &mean, &(p / w));
    }
    let n = params.cap.cap(merged.total_weight()).max(1);
    if merged.len() <= n {
        return Ok(merged);
    }
    super::reduce::cap(&merged, n)
}

/// One dense filter step; returns the posterior.
pub fn step(
    params: &PhdParams,
    model: &LinearModel,
    post: &Mixture,
    controls: Option<&[f64]>,
    scan: &[Vec<f64>],
) -> Result<Mixture> {
    let pred = predict(params, model, post, controls)?;
    let upd = update(params, &pred, scan)?;
    reduce(params, &upd)
}
