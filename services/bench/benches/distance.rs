//! Criterion benchmarks of the distance evaluator ([`rfs::distance::DistanceCost`]).
//!
//! Layouts: the 77-point star of the Clohessy-Wiltshire case (z = 0) against agents uniform in a 20 m
//! box, and 1000 vs 1000 components uniform in a 47 m cube (the same density). P = 0.25 I ("iso")
//! unless "fgen" (a random SPD covariance per component of `f`, as a filter estimate has; `g` iso) or
//! "bothgen" (per component in both). The ablation group switches the optimisations off one at a time
//! (see notes/bench-distance.md).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use rfs::Mixture;
use rfs::cost::PositionCost;
use rfs::distance::{DistanceCost, DistanceSpec, EvalOptions, GridPolicy};

/// SplitMix64.
struct Rng(u64);

impl Rng {
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        lo + (hi - lo) * (z >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The filled pentagram of the CW case: a 1.25 m grid kept inside the star (non-zero winding), z = 0.
fn star() -> Vec<f64> {
    let vx = [0.5, 0.2, 1.0, 0.0, 0.8, 0.5].map(|v| v * 20.0 - 10.0);
    let vy = [1.0, 0.1, 0.7, 0.7, 0.1, 1.0].map(|v| v * 20.0 - 10.0);
    let winding = |x: f64, y: f64| {
        let mut w = 0i32;
        for k in 0..5 {
            let (x0, y0, x1, y1) = (vx[k], vy[k], vx[k + 1], vy[k + 1]);
            let side = (x1 - x0) * (y - y0) - (x - x0) * (y1 - y0);
            if y0 <= y && y1 > y && side > 0.0 {
                w += 1;
            } else if y0 > y && y1 <= y && side < 0.0 {
                w -= 1;
            }
        }
        w
    };
    let mut pts = Vec::new();
    for iy in 0..=14 {
        for ix in 0..=16 {
            let (x, y) = (-10.0 + 1.25 * ix as f64, -8.0 + 1.25 * iy as f64);
            if winding(x, y) != 0 {
                pts.extend_from_slice(&[x, y, 0.0]);
            }
        }
    }
    pts
}

fn spd(rng: &mut Rng) -> Vec<f64> {
    let b: Vec<f64> = (0..9).map(|_| rng.uniform(-0.35, 0.35)).collect();
    let mut a = vec![0.0; 9];
    for r in 0..3 {
        for c in 0..3 {
            a[r * 3 + c] = (0..3).map(|k| b[r * 3 + k] * b[c * 3 + k]).sum::<f64>()
                + if r == c { 0.15 } else { 0.0 };
        }
    }
    a
}

fn mixture(means: &[f64], general: bool, rng: &mut Rng) -> Mixture {
    let iso = [0.25, 0.0, 0.0, 0.0, 0.25, 0.0, 0.0, 0.0, 0.25];
    let mut m = Mixture::new(3).unwrap();
    for p in means.chunks_exact(3) {
        let cov = if general { spd(rng) } else { iso.to_vec() };
        m.push(1.0, p, &cov).unwrap();
    }
    m
}

fn uniform(rng: &mut Rng, n: usize, half: [f64; 3]) -> Vec<f64> {
    (0..n)
        .flat_map(|_| half)
        .map(|h| rng.uniform(-h, h))
        .collect()
}

/// (cost, positions) for `n` agents against `n` targets (77: the star).
fn setup(
    n: usize,
    layout: &str,
    spec: &DistanceSpec,
    opts: EvalOptions,
) -> (DistanceCost, Vec<f64>) {
    let mut rng = Rng(42);
    let (targets, agents) = if n == 77 {
        (star(), uniform(&mut rng, 77, [10.0, 10.0, 1.0]))
    } else {
        let h = 0.5 * 20.0 * (n as f64 / 77.0).cbrt();
        (uniform(&mut rng, n, [h; 3]), uniform(&mut rng, n, [h; 3]))
    };
    assert_eq!(targets.len(), 3 * n);
    let g = mixture(&targets, layout == "bothgen", &mut rng);
    let f = mixture(&agents, layout != "iso", &mut rng);
    let cost = DistanceCost::with_options(spec, f.weights(), f.covs(), &g, opts).unwrap();
    (cost, agents)
}

fn bench_value_grad(c: &mut Criterion, name: &str, cost: &DistanceCost, pos: &[f64]) {
    let mut grad = vec![0.0; pos.len()];
    c.bench_function(name, |b| {
        b.iter(|| black_box(cost.value_grad(black_box(pos), &mut grad)))
    });
}

fn main_cases(c: &mut Criterion) {
    let cw = DistanceSpec::paper_cw();
    let cs = DistanceSpec::cauchy_schwarz();
    let def = EvalOptions::default();
    for (n, tag) in [
        (77, "iso"),
        (77, "fgen"),
        (77, "bothgen"),
        (1000, "iso"),
        (1000, "fgen"),
        (1000, "bothgen"),
    ] {
        let (cost, pos) = setup(n, tag, &cw, def);
        bench_value_grad(c, &format!("value_grad/l2q/{tag}/{n}"), &cost, &pos);
        if n == 77 {
            let mut h = vec![0.0; pos.len() * pos.len()];
            c.bench_function(&format!("hess_dense/l2q/{tag}/{n}"), |b| {
                b.iter(|| cost.hess_dense(black_box(&pos), &mut h))
            });
        } else {
            let mut h = vec![0.0; pos.len() * 3];
            c.bench_function(&format!("hess_blocks/l2q/{tag}/{n}"), |b| {
                b.iter(|| cost.hess_blocks(black_box(&pos), &mut h))
            });
        }
    }
    for n in [77, 1000] {
        let (cost, pos) = setup(n, "iso", &cs, def);
        bench_value_grad(c, &format!("value_grad/cs/iso/{n}"), &cost, &pos);
    }
    // Construction (what a controller pays once per step when the estimate changes).
    let mut rng = Rng(7);
    let g = mixture(&star(), false, &mut rng);
    let f = mixture(&uniform(&mut rng, 77, [10.0, 10.0, 1.0]), false, &mut rng);
    c.bench_function("build/l2q/iso/77", |b| {
        b.iter(|| DistanceCost::new(black_box(&cw), &f, &g).unwrap())
    });
}

/// The optimisations switched off one at a time, for the before/after table.
fn ablation(c: &mut Criterion) {
    let cw = DistanceSpec::paper_cw();
    let base = EvalOptions {
        fast_paths: false,
        grid: GridPolicy::Never,
        q_cut: f64::INFINITY,
        ..EvalOptions::default()
    };
    let steps = [
        ("0-general-nocut", base),
        (
            "1-fast-nocut",
            EvalOptions {
                fast_paths: true,
                ..base
            },
        ),
        (
            "2-fast-cut",
            EvalOptions {
                fast_paths: true,
                q_cut: rfs::distance::Q_CUT,
                ..base
            },
        ),
        ("3-fast-cut-grid", EvalOptions::default()),
    ];
    for n in [77, 1000] {
        for (name, opts) in steps {
            let (cost, pos) = setup(n, "iso", &cw, opts);
            bench_value_grad(c, &format!("ablation/value_grad/{n}/{name}"), &cost, &pos);
        }
    }
}

criterion_group!(benches, main_cases, ablation);
criterion_main!(benches);
