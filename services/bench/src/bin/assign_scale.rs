//! The assignment of a swarm to its pattern at scale: the exact solver against the kept pairing
//! (`rfs::metrics::kept_pairing`), from the deployment box and along a transit (agents moving a
//! fraction of the way to their targets each tick while the pattern rotates), with the pairing's
//! bound on its distance from the optimum.
//!
//! ```text
//! cargo run --release -p bench --bin assign_scale -- [N] [--exact] [--ticks K] [--step F]
//! ```
//! The scenario is `config/cw1000_perfect.toml` made N agents (count, pattern_count and the box
//! half-width `3.6037 sqrt(N / 1000)` m), as `scale-bench` makes it.

use rfs::metrics::{PairingOptions, PairingState, PointCost, assign_points, kept_pairing};
use rfs::scenario::Scenario;
use std::time::Instant;

fn arg<T: std::str::FromStr>(args: &[String], name: &str, default: T) -> T {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .map_or(default, |v| v.parse().ok().expect(name))
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let n: usize = args
        .first()
        .filter(|a| !a.starts_with("--"))
        .map_or(10_000, |a| a.parse().expect("N"));
    let exact = args.iter().any(|a| a == "--exact");
    let ticks: usize = arg(&args, "--ticks", 10);
    let step: f64 = arg(&args, "--step", 0.15);
    let h = 3.6037 * (n as f64 / 1000.0).sqrt();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config");
    let s = Scenario::load(
        &root.join("cw1000_perfect.toml"),
        &[
            format!("initial.random.count={n}"),
            format!("desired.pattern_count={n}"),
            format!("initial.random.position_box=[{:?}, {:?}]", -h, h),
        ],
    )
    .expect("scenario");
    let desired = s.desired().expect("desired");
    let pidx = &s.model.position_indices;
    let d = pidx.len();
    let mut pos: Vec<f64> = (0..s.initial.len())
        .flat_map(|i| {
            pidx.iter()
                .map(|&k| s.initial.mean(i)[k])
                .collect::<Vec<_>>()
        })
        .collect();
    let all: Vec<usize> = (0..d).collect();
    let opts = PairingOptions::default();
    let mut state = PairingState::default();
    for k in 0..ticks {
        let targets = desired.points_at(k as f64 * s.spec.dt);
        let pts: Vec<&[f64]> = pos.chunks_exact(d).collect();
        let opt = if exact {
            let t = Instant::now();
            let e = assign_points(&pts, &targets, &all, PointCost::Distance).expect("exact");
            let ms = t.elapsed().as_secs_f64() * 1e3;
            println!("tick {k}: exact {ms:.1} ms, cost {:.3}", e.cost);
            Some(e.cost)
        } else {
            None
        };
        let t = Instant::now();
        let (a, st, spacing) = kept_pairing(&pos, d, &targets, &state, &opts).expect("pairing");
        let ms = t.elapsed().as_secs_f64() * 1e3;
        println!(
            "tick {k}: kept pairing {ms:.2} ms, cost {:.3} (lower bound {:.3}, gap bound {:.2e}{}), kept {}, leftovers {}{}, swaps {} in {} sweeps",
            st.cost,
            st.lower_bound,
            st.relative_gap(),
            opt.map_or(String::new(), |o| format!(
                ", true gap {:.2e}",
                (st.cost - o) / o
            )),
            st.kept,
            st.leftovers,
            if st.sectors { " (sectors)" } else { "" },
            st.swaps,
            st.sweeps
        );
        // Move every agent a fraction of the way to its target; the pattern rotates.
        for (i, t) in a.iter().enumerate() {
            if let Some(j) = *t {
                for q in 0..d {
                    pos[i * d + q] += step * (targets[j][q] - pos[i * d + q]);
                }
            }
        }
        state = PairingState::after(&a, &pos, targets.len(), d, spacing);
    }
}
