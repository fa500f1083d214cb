//! Controller benchmarks: one QN-MPC tick and one iLQR iteration on the paper's Case 1 (4 components,
//! double integrator) and on 77 Clohessy-Wiltshire components (block Hessians), with the crate's
//! `DistanceCost` (the authors' costs). Results and method: notes/bench-control.md.

use criterion::{Criterion, criterion_group, criterion_main};
use rfs::Mixture;
use rfs::control::{
    ControlProblem, HessianMode, Ilqr, IlqrOptions, QnMpc, QnMpcOptions, TickController,
};
use rfs::cost::PositionCost;
use rfs::distance::{DistanceCost, DistanceSpec};
use rfs::dynamics::{clohessy_wiltshire, double_integrator};
use std::hint::black_box;

fn case1() -> (rfs::dynamics::LinearModel, Vec<f64>, Vec<f64>, DistanceCost) {
    let model = double_integrator(0.008).unwrap();
    let q = [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)];
    let x0: Vec<f64> = q
        .iter()
        .flat_map(|&(a, b)| [3.0 * a, 3.0 * b, 2.0 * a, 2.0 * b])
        .collect();
    let targets: Vec<f64> = q.iter().flat_map(|&(a, b)| [a, b]).collect();
    let p = [0.25, 0.0, 0.0, 0.25];
    let f = Mixture::with_shared_cov(2, &[1.0; 4], &[0.0; 8], &p).unwrap();
    let g = Mixture::with_shared_cov(2, &[1.0; 4], &targets, &p).unwrap();
    let cost = DistanceCost::new(&DistanceSpec::paper_acceleration(), &f, &g).unwrap();
    (model, x0, vec![8e-7, 0.0, 0.0, 8e-7], cost)
}

const N_CW: f64 = 0.00110678;
const DT_CW: f64 = 30.0;
const STEPS_CW: usize = 80;

/// 77 agents near the origin (x, y in [-1, 1], drift-free velocity) and 77 targets on an 11 x 7
/// lattice in a 20 m x 12 m box, rotating about z at rate n; P = 0.25 I; the authors' CW cost.
fn cw77() -> (
    rfs::dynamics::LinearModel,
    Vec<f64>,
    Vec<f64>,
    Vec<DistanceCost>,
) {
    let model = clohessy_wiltshire(N_CW, DT_CW).unwrap();
    let n = 77;
    let mut s: u64 = 0x9E3779B97F4A7C15;
    let mut uni = || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    };
    let mut x0 = Vec::with_capacity(n * 6);
    for _ in 0..n {
        let (x, y) = (uni(), uni());
        x0.extend([x, y, 0.0, 0.0, -2.0 * N_CW * x, 0.0]);
    }
    let mut t0 = Vec::with_capacity(n * 3);
    for i in 0..11 {
        for j in 0..7 {
            t0.extend([-10.0 + 2.0 * i as f64, -6.0 + 2.0 * j as f64, 0.0]);
        }
    }
    let p = [0.25, 0.0, 0.0, 0.0, 0.25, 0.0, 0.0, 0.0, 0.25];
    let f = Mixture::with_shared_cov(3, &vec![1.0; n], &vec![0.0; 3 * n], &p).unwrap();
    let costs = (0..STEPS_CW)
        .map(|k| {
            let (sn, cs) = (N_CW * DT_CW * (k + 1) as f64).sin_cos();
            let t: Vec<f64> = t0
                .chunks(3)
                .flat_map(|q| [cs * q[0] - sn * q[1], sn * q[0] + cs * q[1], q[2]])
                .collect();
            let g = Mixture::with_shared_cov(3, &vec![1.0; n], &t, &p).unwrap();
            DistanceCost::new(&DistanceSpec::paper_cw(), &f, &g).unwrap()
        })
        .collect();
    // R = 8 I at dt = 1 s scaled as dt^4.
    let r = 8.0 * DT_CW.powi(4);
    let rm = vec![r, 0.0, 0.0, 0.0, r, 0.0, 0.0, 0.0, r];
    (model, x0, rm, costs)
}

fn bench_case1(c: &mut Criterion) {
    let (model, x0, r, cost) = case1();
    let costs: Vec<&dyn PositionCost> = vec![&cost; 50];
    let p = ControlProblem::new(&model, &x0, &r, &costs).unwrap();
    let mut mpc = QnMpc::new(QnMpcOptions::default()).unwrap();
    c.bench_function("case1/qn_mpc_step_tp1", |b| {
        b.iter(|| black_box(mpc.control(0, black_box(&p)).unwrap()))
    });
    let mut one = Ilqr::new(IlqrOptions {
        max_iter: 1,
        refresh_gains: false,
        ..Default::default()
    })
    .unwrap();
    c.bench_function("case1/ilqr_one_iteration_dense_T50", |b| {
        b.iter(|| black_box(one.solve(black_box(&p), None).unwrap()))
    });
    let mut full = Ilqr::new(IlqrOptions::default()).unwrap();
    c.bench_function("case1/ilqr_full_solve_dense_T50", |b| {
        b.iter(|| black_box(full.solve(black_box(&p), None).unwrap()))
    });
}

fn bench_cw77(c: &mut Criterion) {
    let (model, x0, r, owned) = cw77();
    let costs: Vec<&dyn PositionCost> = owned.iter().map(|c| c as &dyn PositionCost).collect();
    let p = ControlProblem::new(&model, &x0, &r, &costs).unwrap();
    let mut g = c.benchmark_group("cw77");
    g.sample_size(20);
    let mut one = Ilqr::new(IlqrOptions {
        mu0: 1e4,
        max_iter: 1,
        hessian: HessianMode::Blocks,
        refresh_gains: false,
        ..Default::default()
    })
    .unwrap();
    g.bench_function("ilqr_one_iteration_blocks_T80", |b| {
        b.iter(|| black_box(one.solve(black_box(&p), None).unwrap()))
    });
    let mut mpc = QnMpc::new(QnMpcOptions::default()).unwrap();
    g.bench_function("qn_mpc_step_tp1", |b| {
        b.iter(|| black_box(mpc.control(0, black_box(&p)).unwrap()))
    });
    g.finish();
}

criterion_group!(benches, bench_case1, bench_cw77);
criterion_main!(benches);
