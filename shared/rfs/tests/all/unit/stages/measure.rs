use rfs::mixture::Mixture;
use rfs::stages::*;

/// `cargo test --release -p rfs --lib stages::measure -- --ignored --nocapture`: the agent-to-
/// component rule at 10,000 agents under perfect information (components = agents), grid
/// against full scan.
#[test]
#[ignore = "a measurement, not a test"]
fn assign_controls_at_10000() {
    let n = 10_000;
    let nx = 6;
    let side = (n as f64).sqrt().ceil() as usize;
    let mut mix = Mixture::new(nx).unwrap();
    let mut agents = Vec::new();
    let mut cov = vec![0.0; nx * nx];
    for a in 0..nx {
        cov[a * nx + a] = 0.15;
    }
    for i in 0..n {
        let x = vec![
            1.25 * (i % side) as f64,
            1.25 * (i / side) as f64,
            0.0,
            0.0,
            0.0,
            0.0,
        ];
        mix.push(1.0, &x, &cov).unwrap();
        agents.push(Agent { id: i as u64, x });
    }
    let pidx = [0, 1, 2];
    let u: Vec<f64> = (0..n * 3).map(|k| k as f64).collect();
    let pos = mix.marginal(&pidx).unwrap();
    for grid in [true, false] {
        let t = std::time::Instant::now();
        let got = assign_with(&agents, &pos, &u, 3, &pidx, grid).unwrap();
        println!("grid {grid}: {:.1} ms", t.elapsed().as_secs_f64() * 1e3);
        assert_eq!(got[n - 1], u[(n - 1) * 3..].to_vec());
    }
}
