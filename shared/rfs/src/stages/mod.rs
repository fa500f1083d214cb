//! The four stages of the closed loop, as plain types with explicit state and one `step` per tick:
//! [`plant`] (the true agents), [`sensor`] (detections and clutter), [`estimator`] (the GM-PHD filter,
//! or the truth as a mixture under perfect information) and [`controller`] (QN-MPC or iLQR on the
//! estimated mixture). No stage reads a clock or global randomness, so the in-process loop and the
//! pipeline, which call the very same `step`s, give bit-identical results.
//!
//! [`build`] turns a scenario into the stages (the one place that reads its stage sections);
//! [`tick`] holds the four together.

pub mod build;
pub mod capacity;
pub mod chain;
pub mod controller;
pub mod estimator;
pub mod plant;
pub mod sensor;
pub mod snapshot;

pub use capacity::Capacity;
pub use chain::{Stages, TickOutputs};
pub use controller::{ControlStep, ControllerStage};
pub use estimator::{Estimate, Estimator};
pub use plant::{Agent, Plant};
pub use sensor::SensorConfig;

/// Controls for the true agents from the controls of the estimated components.
///
/// Rule: every agent applies the control of the component most responsible for its true position:
/// the largest `ln w_j + ln N(p; m_j, P_j)` over the components' position marginals (ties go to the
/// lower index). A heavy component one standard deviation away thus beats a stray light component
/// sitting on the agent, and under perfect information (the components are the agents, weight 1,
/// in the same order) agent `i` applies control `i`. An agent with no component applies zero control.
///
/// Large problems look only at the components that can win: a bucket grid over the component
/// means is searched ring by ring outwards from the agent, and the search stops once no component
/// farther out can beat the best found (`ln w_j - ln |2 pi P_j| / 2 - r^2 / (2 tr P_j)` bounds the
/// score of a component at distance `r`, since the largest eigenvalue of `P_j` is at most its trace). The scores are the same numbers as the full scan's, and
/// so is the choice, ties included.
pub fn assign_controls(
    agents: &[Agent],
    estimate: &crate::mixture::Mixture,
    component_controls: &[f64],
    nu: usize,
    position_indices: &[usize],
) -> crate::error::Result<Vec<Vec<f64>>> {
    let pos = estimate.marginal(position_indices)?;
    let grid = agents.len().saturating_mul(pos.len()) >= GRID_MIN_PAIRS;
    assign_with(agents, &pos, component_controls, nu, position_indices, grid)
}

/// How the plant gives the controller's per-component controls to the true agents.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ControlRule {
    /// Every agent takes the control of its most responsible component ([`assign_controls`]):
    /// the GM-PHD's components are not agents (one may stand for two, or for none).
    Responsibility,
    /// The labeled filter's components are tracks, each at most one agent: the tracks of existence
    /// at least 0.5 are paired one to one with the agents within [`PAIR_SIGMAS`] (the nearest
    /// pairing, least sum of squared position distances), so every paired track's control moves
    /// exactly one agent, the one the track follows. Two paired agents never share a track's
    /// control, which would leave the other track predicting a motion nobody flies. An agent no
    /// track is near (one the filter lost) takes the responsibility rule.
    OneToOne,
}

/// [`assign_controls`] under `rule`.
pub fn assign_controls_by(
    rule: ControlRule,
    agents: &[Agent],
    estimate: &crate::mixture::Mixture,
    component_controls: &[f64],
    nu: usize,
    position_indices: &[usize],
) -> crate::error::Result<Vec<Vec<f64>>> {
    let mut out = assign_controls(agents, estimate, component_controls, nu, position_indices)?;
    if rule == ControlRule::OneToOne {
        let strong: Vec<usize> = (0..estimate.len())
            .filter(|&j| estimate.weight(j) >= 0.5)
            .collect();
        if strong.is_empty() {
            return Ok(out);
        }
        let of = |x: &[f64]| -> Vec<f64> { position_indices.iter().map(|&i| x[i]).collect() };
        let a: Vec<Vec<f64>> = agents.iter().map(|a| of(&a.x)).collect();
        let b: Vec<Vec<f64>> = strong.iter().map(|&j| of(estimate.mean(j))).collect();
        let idx: Vec<usize> = (0..position_indices.len()).collect();
        // Pairs farther apart than PAIR_SIGMAS standard deviations of a typical track are not
        // paired: a forced complete pairing (a track of an agent that just died, say) would
        // shift agents onto their neighbours' tracks in a chain, and each would fly a
        // neighbour's command from its own place, where no track expects it.
        let pos = estimate.marginal(position_indices)?;
        let d = pos.dim();
        let mut sd: Vec<f64> = strong
            .iter()
            .map(|&j| {
                let p = pos.cov(j);
                (0..d).map(|i| p[i * d + i]).fold(0.0, f64::max).sqrt()
            })
            .collect();
        sd.sort_by(f64::total_cmp);
        let c = PAIR_SIGMAS * sd[sd.len() / 2];
        if !(c.is_finite() && c > 0.0) {
            return Ok(out);
        }
        let pairs = crate::metrics::assign_points(
            &a,
            &b,
            &idx,
            crate::metrics::PointCost::CutOff { c, p: 2.0 },
        )?;
        for (i, j) in pairs.a_to_b.iter().enumerate() {
            if let Some(j) = *j {
                let c = strong[j];
                out[i] = component_controls[c * nu..(c + 1) * nu].to_vec();
            }
        }
    }
    Ok(out)
}

/// How far (in a typical track's position standard deviations) [`ControlRule::OneToOne`] pairs an
/// agent with a track.
pub const PAIR_SIGMAS: f64 = 6.0;

/// Agent-component pairs from which [`assign_controls`] searches a grid instead of every pair.
const GRID_MIN_PAIRS: usize = 1 << 16;

#[doc(hidden)] // not API: public for the unit tests
pub fn assign_with(
    agents: &[Agent],
    pos: &crate::mixture::Mixture,
    component_controls: &[f64],
    nu: usize,
    position_indices: &[usize],
    use_grid: bool,
) -> crate::error::Result<Vec<Vec<f64>>> {
    use crate::metrics::grid::{Coords, Event, Grid};
    let chols = (0..pos.len())
        .map(|j| crate::gaussian::cholesky("estimated component covariance", pos.cov(j), pos.dim()))
        .collect::<crate::error::Result<Vec<_>>>()?;
    let score = |p: &[f64], j: usize| {
        let w = pos.weight(j);
        (w > 0.0).then(|| w.ln() + crate::gaussian::ln_normal(p, pos.mean(j), &chols[j]))
    };
    // Better: a higher score, or the same score at a lower index (the full scan's first maximum).
    let better = |s: f64, j: usize, best: &(f64, Option<usize>)| {
        s > best.0 || (s == best.0 && best.1.is_some_and(|b| j < b))
    };
    let d = pos.dim();
    // Score bounds of the grid search: the largest constant part, the largest variance.
    let (mut c_max, mut var_max) = (f64::NEG_INFINITY, 0.0_f64);
    if use_grid {
        for (j, chol) in chols.iter().enumerate() {
            let w = pos.weight(j);
            if w > 0.0 {
                let ln_det = crate::gaussian::ln_det(chol);
                let ln_norm = 0.5 * (d as f64 * crate::gaussian::LN_2PI + ln_det);
                c_max = c_max.max(w.ln() - ln_norm);
                var_max = var_max.max((0..d).map(|a| pos.cov(j)[a * d + a]).sum());
            }
        }
    }
    let grid = use_grid.then(|| {
        let means: Vec<&[f64]> = (0..pos.len()).map(|j| pos.mean(j)).collect();
        let idx: Vec<usize> = (0..d).collect();
        let coords = Coords::new(&means, &idx);
        Grid::new(&coords, 2.0)
    });
    let mut p = vec![0.0; position_indices.len()];
    Ok(agents
        .iter()
        .map(|a| {
            for (q, &i) in p.iter_mut().zip(position_indices) {
                *q = a.x[i];
            }
            let mut best = (f64::NEG_INFINITY, None);
            match &grid {
                Some(g) if p.iter().all(|v| v.is_finite()) && var_max > 0.0 => {
                    // A component at distance >= r scores at most `bound(r)`; the margin covers
                    // the rounding of the scores themselves.
                    let bound = |r: f64| c_max - 0.5 * r * r / var_max;
                    let beaten = |r: f64, best: &(f64, Option<usize>)| {
                        best.1.is_some() && bound(r) < best.0 - 1e-9 * (1.0 + best.0.abs())
                    };
                    g.search(&p, &mut |e| match e {
                        Event::Cell(c, lb) => {
                            if !beaten(lb, &best) {
                                for &j in g.items(c) {
                                    let j = j as usize;
                                    if let Some(s) = score(&p, j)
                                        && better(s, j, &best)
                                    {
                                        best = (s, Some(j));
                                    }
                                }
                            }
                            false
                        }
                        Event::Ring(b) => beaten(b, &best),
                    });
                }
                _ => {
                    for j in 0..pos.len() {
                        if let Some(s) = score(&p, j)
                            && s > best.0
                        {
                            best = (s, Some(j));
                        }
                    }
                }
            }
            match best.1 {
                Some(j) => component_controls[j * nu..(j + 1) * nu].to_vec(),
                None => vec![0.0; nu],
            }
        })
        .collect())
}
