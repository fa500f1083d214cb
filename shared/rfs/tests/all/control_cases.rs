//! The paper's Case 1 (acceleration model, four components to four targets) closed loop with
//! QN-MPC and iLQR, with the authors' parameters (notes/parameters.md): dt = 0.008 s, 50 steps,
//! R = 8e-7 I, P = 0.25 I for every component (S = 0.5 I), cost 600 (J_ff - 2 J_fg) + alpha sum -ln N.

use rfs::Mixture;
use rfs::control::{
    ControlProblem, ControllerOutput, Ilqr, IlqrController, IlqrMode, IlqrOptions, QnMpc,
    QnMpcOptions, TickController,
};
use rfs::cost::PositionCost;
use rfs::distance::{DistanceCost, DistanceKind, DistanceSpec};
use rfs::dynamics::double_integrator;

/// L2^2 (+ quadratic) between equal-weight mixtures with one shared isotropic pair covariance
/// `S = s I`: `c_self sum_{i,j} k(m_i - m_j) - 2 c_cross sum_{i,j} k(m_i - t_j) + alpha sum_{i,j}
/// -ln N(t_j; m_i, S)`, `k` the density of `N(0, S)`. An independent reference implementation of the
/// distance for these tests.
#[derive(Debug, Clone)]
struct L2Quad {
    d: usize,
    n: usize,
    targets: Vec<f64>,
    c_self: f64,
    c_cross: f64,
    alpha: f64,
    s: f64,
}

impl L2Quad {
    fn kappa(&self, r2: f64) -> f64 {
        (2.0 * std::f64::consts::PI * self.s).powf(-(self.d as f64) / 2.0)
            * (-0.5 * r2 / self.s).exp()
    }
    /// Adds `coef * kappa(delta)` with gradient/Hessian to component `i` (and `-` to `j` if given).
    fn all(&self, pos: &[f64], grad: Option<&mut [f64]>, hess: Option<(&mut [f64], bool)>) -> f64 {
        let (d, n) = (self.d, self.n);
        let ng = self.targets.len() / d;
        let mut v = 0.0;
        let mut g = vec![0.0; n * d];
        let nd = n * d;
        let mut h = vec![0.0; nd * nd];
        let add_pair = |i: usize,
                        j: Option<usize>,
                        delta: &[f64],
                        coef: f64,
                        v: &mut f64,
                        g: &mut [f64],
                        h: &mut [f64]| {
            let r2: f64 = delta.iter().map(|x| x * x).sum();
            let k = coef * self.kappa(r2);
            *v += k;
            for a in 0..d {
                let ga = -k * delta[a] / self.s;
                g[i * d + a] += ga;
                if let Some(j) = j {
                    g[j * d + a] -= ga;
                }
                for b in 0..d {
                    let hab = k
                        * (delta[a] * delta[b] / (self.s * self.s)
                            - if a == b { 1.0 / self.s } else { 0.0 });
                    h[(i * d + a) * nd + i * d + b] += hab;
                    if let Some(j) = j {
                        h[(j * d + a) * nd + j * d + b] += hab;
                        h[(i * d + a) * nd + j * d + b] -= hab;
                        h[(j * d + a) * nd + i * d + b] -= hab;
                    }
                }
            }
        };
        let mut delta = vec![0.0; d];
        // Self term: i = j constant, each unordered pair twice.
        v += self.c_self * n as f64 * self.kappa(0.0);
        for i in 0..n {
            for j in (i + 1)..n {
                for a in 0..d {
                    delta[a] = pos[i * d + a] - pos[j * d + a];
                }
                add_pair(
                    i,
                    Some(j),
                    &delta,
                    2.0 * self.c_self,
                    &mut v,
                    &mut g,
                    &mut h,
                );
            }
            for j in 0..ng {
                for a in 0..d {
                    delta[a] = pos[i * d + a] - self.targets[j * d + a];
                }
                add_pair(i, None, &delta, -2.0 * self.c_cross, &mut v, &mut g, &mut h);
                // -ln N = |delta|^2 / (2 s) + d/2 ln(2 pi s).
                let r2: f64 = delta.iter().map(|x| x * x).sum();
                v += self.alpha
                    * (0.5 * r2 / self.s
                        + 0.5 * d as f64 * (2.0 * std::f64::consts::PI * self.s).ln());
                for a in 0..d {
                    g[i * d + a] += self.alpha * delta[a] / self.s;
                    h[(i * d + a) * nd + i * d + a] += self.alpha / self.s;
                }
            }
        }
        if let Some(out) = grad {
            out.copy_from_slice(&g);
        }
        if let Some((out, dense)) = hess {
            if dense {
                out.copy_from_slice(&h);
            } else {
                for i in 0..n {
                    for a in 0..d {
                        for b in 0..d {
                            out[i * d * d + a * d + b] = h[(i * d + a) * nd + i * d + b];
                        }
                    }
                }
            }
        }
        v
    }
}

impl PositionCost for L2Quad {
    fn dim(&self) -> usize {
        self.d
    }
    fn len(&self) -> usize {
        self.n
    }
    fn value(&self, pos: &[f64]) -> f64 {
        self.all(pos, None, None)
    }
    fn value_grad(&self, pos: &[f64], grad: &mut [f64]) -> f64 {
        self.all(pos, Some(grad), None)
    }
    fn hess_blocks(&self, pos: &[f64], out: &mut [f64]) {
        self.all(pos, None, Some((out, false)));
    }
    fn hess_dense(&self, pos: &[f64], out: &mut [f64]) {
        self.all(pos, None, Some((out, true)));
    }
}

const DT: f64 = 0.008;
const STEPS: usize = 50;

/// Four components at (+-s, +-s), counter-clockwise from the first quadrant, outward velocity 2.
fn case1_x0(s: f64) -> Vec<f64> {
    let q = [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)];
    q.iter()
        .flat_map(|&(a, b)| [a * s, b * s, 2.0 * a, 2.0 * b])
        .collect()
}

fn case1_targets() -> Vec<f64> {
    vec![1.0, 1.0, -1.0, 1.0, -1.0, -1.0, 1.0, -1.0]
}

/// The reference implementation of the authors' cost with log weight `alpha` (0: pure L2^2).
fn reference_cost(targets: &[f64], alpha: f64) -> L2Quad {
    L2Quad {
        d: 2,
        n: 4,
        targets: targets.to_vec(),
        c_self: 600.0,
        c_cross: 600.0,
        alpha,
        s: 0.5,
    }
}

/// The crate's distance for the authors' cost: `600 (J_ff - 2 J_fg) + alpha sum -ln N`, P = 0.25 I.
fn distance_cost(targets: &[f64], alpha: f64) -> DistanceCost {
    let p = [0.25, 0.0, 0.0, 0.25];
    let f = Mixture::with_shared_cov(2, &[1.0; 4], &[0.0; 8], &p).unwrap();
    let g = Mixture::with_shared_cov(2, &vec![1.0; targets.len() / 2], targets, &p).unwrap();
    let spec = if alpha > 0.0 {
        DistanceSpec {
            alpha,
            ..DistanceSpec::paper_acceleration()
        }
    } else {
        DistanceSpec {
            kind: DistanceKind::L2,
            alpha: 0.0,
            ..DistanceSpec::paper_acceleration()
        }
    };
    DistanceCost::new(&spec, &f, &g).unwrap()
}

fn case1_cost(alpha: f64) -> DistanceCost {
    distance_cost(&case1_targets(), alpha)
}

/// Runs the closed loop; returns the position history (STEPS + 1 entries of 8) and the outputs.
fn closed_loop(
    ctl: &mut dyn TickController,
    x0: Vec<f64>,
    cost: &dyn PositionCost,
) -> (Vec<Vec<f64>>, Vec<ControllerOutput>) {
    let model = double_integrator(DT).unwrap();
    let r = [8e-7, 0.0, 0.0, 8e-7];
    let costs: Vec<&dyn PositionCost> = vec![cost; STEPS];
    let mut x = x0;
    let pos = |x: &[f64]| x.chunks(4).flat_map(|c| [c[0], c[1]]).collect::<Vec<f64>>();
    let mut hist = vec![pos(&x)];
    let mut outs = Vec::new();
    for k in 0..STEPS {
        let p = ControlProblem::new(&model, &x, &r, &costs[k..]).unwrap();
        let out = ctl.control(k as u64, &p).unwrap();
        assert!(out.controls.iter().all(|v| v.is_finite()));
        x = out.next_state.clone();
        hist.push(pos(&x));
        outs.push(out);
    }
    (hist, outs)
}

/// Largest per-axis distance of each final position to its nearest target.
fn final_error(hist: &[Vec<f64>]) -> f64 {
    final_error_to(hist, &case1_targets())
}

fn final_error_to(hist: &[Vec<f64>], t: &[f64]) -> f64 {
    let last = hist.last().unwrap();
    let mut worst = 0.0_f64;
    for p in last.chunks(2) {
        let e = t
            .chunks(2)
            .map(|q| (p[0] - q[0]).abs().max((p[1] - q[1]).abs()))
            .fold(f64::INFINITY, f64::min);
        worst = worst.max(e);
    }
    worst
}

/// 2 % settling time (s): the last time any coordinate is outside 2 % of its total change around
/// its final value.
fn settling_time(hist: &[Vec<f64>]) -> f64 {
    let last = hist.last().unwrap();
    let first = &hist[0];
    let mut k_settle = 0;
    for c in 0..last.len() {
        let band = 0.02 * (last[c] - first[c]).abs();
        for (k, h) in hist.iter().enumerate() {
            if (h[c] - last[c]).abs() > band {
                k_settle = k_settle.max(k + 1);
            }
        }
    }
    k_settle.min(STEPS) as f64 * DT
}

fn qn_mpc() -> QnMpc {
    QnMpc::new(QnMpcOptions::default()).unwrap()
}

#[test]
fn case1_l2_quadratic_qn_mpc_converges() {
    let cost = case1_cost(1.0);
    let mut ctl = qn_mpc();
    let (hist, outs) = closed_loop(&mut ctl, case1_x0(3.0), &cost);
    let (e, ts) = (final_error(&hist), settling_time(&hist));
    let iters: Vec<usize> = outs
        .iter()
        .map(|o| o.diagnostics.as_ref().unwrap().iterations)
        .collect();
    eprintln!(
        "Case 1 L2+q QN-MPC: final per-axis error {e:.4}, settling {ts:.3} s, iterations per tick {iters:?}"
    );
    eprintln!("final positions {:?}", hist.last().unwrap());
    let bad: Vec<_> = outs
        .iter()
        .enumerate()
        .filter(|(_, o)| !o.diagnostics.as_ref().unwrap().converged)
        .map(|(k, o)| (k, o.diagnostics.clone().unwrap()))
        .collect();
    assert!(bad.is_empty(), "every tick converges: {bad:?}");
    assert!(e < 0.03, "error {e}");
    assert!(ts <= 0.25, "settling {ts}");
}

#[test]
fn case1_l2_quadratic_ilqr_whole_horizon_converges() {
    let cost = case1_cost(1.0);
    let mut ctl = IlqrController::new(
        Ilqr::new(IlqrOptions::default()).unwrap(),
        IlqrMode::WholeHorizon,
    )
    .unwrap();
    let (hist, outs) = closed_loop(&mut ctl, case1_x0(3.0), &cost);
    let d = outs[0].diagnostics.clone().unwrap();
    let (e, ts) = (final_error(&hist), settling_time(&hist));
    eprintln!(
        "Case 1 L2+q iLQR: {} iterations ({:?}, restarts {}, mu {:?}), J {:.4} -> {:.4}, final per-axis error {e:.4}, settling {ts:.3} s",
        d.iterations,
        d.reason,
        d.cholesky_restarts,
        d.mu,
        d.cost_history[0],
        d.cost_history.last().unwrap()
    );
    eprintln!("final positions {:?}", hist.last().unwrap());
    assert!(
        outs[1..].iter().all(|o| !o.solved),
        "one solve, then the plan"
    );
    assert!(d.converged, "{d:?}");
    assert!(d.iterations < 50, "{d:?}");
    assert!(e < 0.03, "error {e}");
    assert!(ts <= 0.1, "settling {ts}");
}

#[test]
fn case1_pure_l2_qn_mpc_fails_from_far_and_converges_from_near() {
    let cost = case1_cost(0.0);
    let (far, _) = closed_loop(&mut qn_mpc(), case1_x0(3.0), &cost);
    let (near, _) = closed_loop(&mut qn_mpc(), case1_x0(1.5), &cost);
    let (ef, en) = (final_error(&far), final_error(&near));
    eprintln!(
        "Case 1 pure L2 QN-MPC: from 3: error {ef:.4}; from 1.5: error {en:.4}, settling {:.3} s",
        settling_time(&near)
    );
    assert!(ef > 1.0, "from +-3 pure L2 should fail: {ef}");
    assert!(en < 0.05, "from +-1.5 pure L2 should converge: {en}");
}

#[test]
fn reference_cost_agrees_with_distance_cost() {
    // Both implementations of 600 (J_ff - 2 J_fg) + alpha sum -ln N: values up to the constant
    // i = j self terms, gradients and Hessians exactly (to round-off).
    let pos = [2.1, 2.9, -3.2, 2.5, -1.0, -0.4, 0.3, -2.0];
    for alpha in [0.0, 1.0] {
        let (a, b) = (reference_cost(&case1_targets(), alpha), case1_cost(alpha));
        let (mut ga, mut gb) = (vec![0.0; 8], vec![0.0; 8]);
        let (va, vb) = (a.value_grad(&pos, &mut ga), b.value_grad(&pos, &mut gb));
        let pos2 = [1.0, 1.0, -1.0, 1.0, -1.0, -1.0, 1.0, -1.0];
        let offset = a.value(&pos2) - b.value(&pos2);
        assert!(
            (va - vb - offset).abs() < 1e-9 * va.abs().max(1.0),
            "{va} {vb} {offset}"
        );
        for i in 0..8 {
            assert!(
                (ga[i] - gb[i]).abs() < 1e-9 * ga[i].abs().max(1.0),
                "grad {i}"
            );
        }
        let (mut ha, mut hb) = (vec![0.0; 64], vec![0.0; 64]);
        a.hess_dense(&pos, &mut ha);
        b.hess_dense(&pos, &mut hb);
        for i in 0..64 {
            assert!(
                (ha[i] - hb[i]).abs() < 1e-9 * ha[i].abs().max(1.0),
                "hess {i}"
            );
        }
    }
}

/// Cases 2 (targets (1, 1), (-1, 1), (-1, -1)) and 3 (Case 1's four plus (0, 0)): the offsets the
/// paper reports come from the log term pulling towards the targets' centroid and the repulsion.
#[test]
fn cases_2_and_3_offsets() {
    let case2 = vec![1.0, 1.0, -1.0, 1.0, -1.0, -1.0];
    let mut case3 = case1_targets();
    case3.extend([0.0, 0.0]);
    for (name, t) in [("Case 2", case2), ("Case 3", case3)] {
        let cost = distance_cost(&t, 1.0);
        let (hq, _) = closed_loop(&mut qn_mpc(), case1_x0(3.0), &cost);
        let mut il = IlqrController::new(
            Ilqr::new(IlqrOptions {
                max_iter: 1000,
                ..Default::default()
            })
            .unwrap(),
            IlqrMode::WholeHorizon,
        )
        .unwrap();
        let (hi, oi) = closed_loop(&mut il, case1_x0(3.0), &cost);
        let d = oi[0].diagnostics.clone().unwrap();
        let per_comp = |h: &[Vec<f64>]| -> Vec<String> {
            h.last()
                .unwrap()
                .chunks(2)
                .map(|p| {
                    let e = t
                        .chunks(2)
                        .map(|q| (p[0] - q[0]).abs().max((p[1] - q[1]).abs()))
                        .fold(f64::INFINITY, f64::min);
                    format!("({:.3}, {:.3}) err {e:.3}", p[0], p[1])
                })
                .collect()
        };
        eprintln!(
            "{name} QN-MPC: settling {:.3} s, {:?}",
            settling_time(&hq),
            per_comp(&hq)
        );
        eprintln!(
            "{name} iLQR: {} iterations {:?}, settling {:.3} s, {:?}",
            d.iterations,
            d.reason,
            settling_time(&hi),
            per_comp(&hi)
        );
        assert!(d.converged, "{name}: {d:?}");
        if name == "Case 3" {
            // The paper: steady-state error about 0.17 (QN-MPC), every component pulled inwards.
            let e = final_error_to(&hq, &case1_targets());
            assert!((0.1..0.25).contains(&e), "{name} QN-MPC offset {e}");
        }
        assert!(final_error_to(&hq, &t) < 0.7 && final_error_to(&hi, &t) < 0.7);
    }
}
