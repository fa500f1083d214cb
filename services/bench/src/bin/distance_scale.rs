//! The distance kernels at scale: one `DistanceCost` as the controller stage builds it for
//! `config/cw10000_perfect.toml` (or `--scenario FILE`), at the deployment box and on the formed
//! star (each agent 0-5 cm off its point), timed per call (value, value_grad,
//! value_grad_hess_blocks; median of `--reps`), single-threaded.
//!
//! ```text
//! cargo run --release -p bench --bin distance_scale -- [--scenario FILE] [--reps R] [--only box|formed] [--set K=V]...
//! ```

use rfs::cost::PositionCost;
use rfs::mixture::Mixture;
use rfs::scenario::Scenario;
use rfs::stages::build::controller as build_controller;
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn time(reps: usize, mut f: impl FnMut() -> f64) -> (f64, f64) {
    let mut out = 0.0;
    let t: Vec<f64> = (0..reps)
        .map(|_| {
            let t = Instant::now();
            out = f();
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    (median(t), out)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let get = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config");
    let file = get("--scenario").map_or(root.join("cw10000_perfect.toml"), Into::into);
    let reps: usize = get("--reps").map_or(10, |v| v.parse().expect("--reps"));
    let sets: Vec<String> = args
        .windows(2)
        .filter(|w| w[0] == "--set")
        .map(|w| w[1].clone())
        .collect();
    let s = Scenario::load(&file, &sets).expect("scenario");
    let stage = build_controller(&s).expect("controller");
    let desired = s.desired().expect("desired");
    let g = desired.mixture_at(0.0);
    let box_pos = s
        .initial
        .marginal(&s.model.position_indices)
        .expect("marginal");
    let d = box_pos.dim();
    let mut formed = Mixture::new(d).expect("mixture");
    for (i, p) in desired.points_at(0.0).iter().enumerate() {
        let off = |a: usize| 0.05 * (((i * 7919 + a * 104_729) % 1000) as f64 / 1000.0);
        let m: Vec<f64> = (0..d)
            .map(|a| p[a] + if a < 2 { off(a) } else { 0.0 })
            .collect();
        formed
            .push(1.0, &m, box_pos.cov(i.min(box_pos.len() - 1)))
            .expect("push");
    }
    let only = get("--only");
    for (label, pos) in [("box", &box_pos), ("formed", &formed)] {
        if only.as_deref().is_some_and(|o| o != label) {
            continue;
        }
        let (new_ms, _) = time(reps, || {
            stage.distance_cost(pos, &g).expect("cost");
            0.0
        });
        let cost = stage.distance_cost(pos, &g).expect("cost");
        let x = pos.means();
        let mut grad = vec![0.0; x.len()];
        let mut blocks = vec![0.0; pos.len() * d * d];
        let (v_ms, v) = time(reps, || cost.value(x));
        let (vg_ms, _) = time(reps, || cost.value_grad(x, &mut grad));
        let (vgh_ms, v2) = time(reps, || {
            cost.value_grad_hess_blocks(x, &mut grad, &mut blocks)
        });
        let gsum: f64 = grad.iter().map(|v: &f64| v.abs()).sum();
        let hsum: f64 = blocks.iter().sum();
        println!(
            "{label}: N={} new {new_ms:.2} ms, value {v_ms:.2} ms, value_grad {vg_ms:.2} ms, value_grad_hess_blocks {vgh_ms:.2} ms; value {v:.10e} ({v2:.10e}), |grad|_1 {gsum:.10e}, sum H {hsum:.10e}",
            pos.len()
        );
    }
}
