//! Milliseconds per GM-PHD step: 10 targets / ~20 measurements, 80 / ~100, 1000 / ~1230,
//! 10,000 / ~12,300.
//!
//! Each case simulates `n` constant-velocity targets (Vo's model, `p_D = 0.98`, `R = 10^2 I`) in a
//! square region sized to keep the 80-target density (`[-1000, 1000]^2` for 10 and 80 targets), with
//! clutter rate 10, 20, 250 and 2500. The filter starts on the true initial states and runs 5 steps to
//! reach its steady state; the benchmark times step 6 on a clone of that filter (`fast`), or on one
//! filter whose buffers are warm, restored to the steady state before each step (`warm`: the filter
//! in a running loop). `reference` is the dense textbook implementation (`rfs::phd::reference`),
//! `no_gate` the optimised filter with the gate and the likelihood cut-off disabled (every pair
//! evaluated); neither runs at 10,000 targets (about 20 s and hours per step).
//!
//! `cargo bench -p bench --bench phd -- --warm-up-time 1 --measurement-time 3`

use criterion::{BatchSize, BenchmarkId, Criterion, criterion_group, criterion_main};
use rfs::Mixture;
use rfs::phd::{GmPhd, PhdParams, reference, vo};
use std::hint::black_box;

struct Case {
    name: String,
    params: PhdParams,
    filter: GmPhd,
    posterior: Mixture,
    scan: Vec<Vec<f64>>,
}

fn case(n: usize, clutter: f64) -> Case {
    let (params, filter, scan) = vo::warmed_scale_filter(n, clutter).unwrap();
    let model = vo::cv_model(1.0).unwrap();
    let mut probe = filter.clone();
    let rep = probe.step(&model, None, &scan).unwrap();
    eprintln!(
        "case {n} targets: predicted J = {}, M = {}, J*M = {}, box candidates = {}, gated pairs = {}, \
         updated = {}, posterior = {}, estimates = {}",
        rep.predicted,
        scan.len(),
        rep.predicted * scan.len(),
        rep.update.candidates,
        rep.update.pairs,
        rep.update.components,
        rep.components,
        rep.estimates.len()
    );
    Case {
        name: format!("{n}_targets_{}_meas", scan.len()),
        posterior: filter.posterior().clone(),
        params,
        filter,
        scan,
    }
}

fn bench(c: &mut Criterion) {
    let model = vo::cv_model(1.0).unwrap();
    let cases = [case(10, 10.0), case(80, 20.0), case(1000, 250.0)];
    let large = case(10000, 2500.0);
    let mut g = c.benchmark_group("phd_step");
    for cs in &cases {
        g.bench_with_input(BenchmarkId::new("fast", &cs.name), cs, |b, cs| {
            b.iter_batched_ref(
                || cs.filter.clone(),
                |f| black_box(f.step(&model, None, &cs.scan).unwrap()),
                BatchSize::SmallInput,
            )
        });
    }
    for cs in &cases[1..] {
        let mut p = cs.params.clone();
        p.gate = None;
        p.likelihood_cutoff = 0.0;
        let f = GmPhd::with_prior(p, cs.posterior.clone()).unwrap();
        // Warm the buffers once.
        f.clone().step(&model, None, &cs.scan).unwrap();
        g.bench_with_input(BenchmarkId::new("no_gate", &cs.name), cs, |b, cs| {
            b.iter_batched_ref(
                || f.clone(),
                |f| black_box(f.step(&model, None, &cs.scan).unwrap()),
                BatchSize::SmallInput,
            )
        });
    }
    g.sample_size(10);
    for cs in [&cases[2], &large] {
        if cs.name.starts_with("10000") {
            g.bench_with_input(BenchmarkId::new("fast", &cs.name), cs, |b, cs| {
                b.iter_batched_ref(
                    || cs.filter.clone(),
                    |f| black_box(f.step(&model, None, &cs.scan).unwrap()),
                    BatchSize::SmallInput,
                )
            });
        }
        let mut warm = cs.filter.clone();
        warm.step(&model, None, &cs.scan).unwrap();
        let snap = cs.filter.snapshot();
        g.bench_with_input(BenchmarkId::new("warm", &cs.name), cs, |b, cs| {
            b.iter_batched(
                || snap.clone(),
                |s| {
                    warm.restore(s).unwrap();
                    black_box(warm.step(&model, None, &cs.scan).unwrap())
                },
                BatchSize::SmallInput,
            )
        });
    }
    for cs in &cases[..2] {
        let mut p = cs.params.clone();
        p.gate = None;
        g.bench_with_input(BenchmarkId::new("reference", &cs.name), cs, |b, cs| {
            b.iter(|| {
                black_box(reference::step(&p, &model, &cs.posterior, None, &cs.scan).unwrap())
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
