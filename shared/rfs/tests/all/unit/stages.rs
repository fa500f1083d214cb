use rfs::mixture::Mixture;
use rfs::stages::*;

use crate::unit::test_rng::Lcg;

#[test]
fn the_grid_search_chooses_what_the_full_scan_chooses() {
    for (d, seed) in [(2, 1), (3, 2), (2, 3), (3, 4)] {
        let mut r = Lcg(seed);
        let nx = 2 * d;
        let pidx: Vec<usize> = (0..d).collect();
        let mut mix = Mixture::new(nx).unwrap();
        let nc = 400;
        for j in 0..nc {
            let mut m: Vec<f64> = (0..nx).map(|_| 40.0 * r.next() - 20.0).collect();
            if j % 17 == 5 {
                // A duplicate of the component before it: a tie, which the lower index wins.
                let prev = mix.mean(j - 1).to_vec();
                m.copy_from_slice(&prev);
            }
            let mut cov = vec![0.0; nx * nx];
            for a in 0..nx {
                cov[a * nx + a] = 0.01 + 4.0 * r.next() * r.next();
            }
            let w = match j % 11 {
                0 => 0.0,
                1 => 1e-12,
                _ => 0.2 + r.next(),
            };
            let w = if j % 17 == 5 { mix.weight(j - 1) } else { w };
            if j % 17 == 5 {
                cov.copy_from_slice(mix.cov(j - 1));
            }
            mix.push(w, &m, &cov).unwrap();
        }
        let agents: Vec<Agent> = (0..300)
            .map(|i| {
                // Near a component, in between, or far outside the swarm.
                let mut x: Vec<f64> = match i % 3 {
                    0 => mix.mean(i % nc).to_vec(),
                    1 => (0..nx).map(|_| 40.0 * r.next() - 20.0).collect(),
                    _ => (0..nx).map(|_| 400.0 * r.next() - 200.0).collect(),
                };
                x[0] += 0.3 * (r.next() - 0.5);
                Agent { id: i as u64, x }
            })
            .collect();
        let nu = 2;
        let u: Vec<f64> = (0..nc * nu).map(|k| k as f64).collect();
        let pos = mix.marginal(&pidx).unwrap();
        let scan = assign_with(&agents, &pos, &u, nu, &pidx, false).unwrap();
        let grid = assign_with(&agents, &pos, &u, nu, &pidx, true).unwrap();
        assert_eq!(scan, grid, "d = {d}");
        // Every agent got some component's control (no component wins nowhere).
        assert!(scan.iter().all(|c| c.len() == nu));
    }
}

#[test]
fn one_to_one_gives_each_track_to_one_agent_and_leaves_far_agents_alone() {
    // Tracks A (0, 0) wide and B (0.3, 0) tight; agents at 0.05, 0.2 and 30: the agent at 0.2
    // is B's (the nearest pairing) though A is more responsible for it.
    let mut mix = Mixture::new(2).unwrap();
    mix.push(1.0, &[0.0, 0.0], &[0.04, 0.0, 0.0, 0.04]).unwrap();
    mix.push(0.9, &[0.3, 0.0], &[0.0004, 0.0, 0.0, 0.0004])
        .unwrap();
    let agents: Vec<Agent> = [0.05, 0.2, 30.0]
        .iter()
        .enumerate()
        .map(|(i, &x)| Agent {
            id: i as u64,
            x: vec![x, 0.0],
        })
        .collect();
    let u = [1.0, 2.0];
    let resp =
        assign_controls_by(ControlRule::Responsibility, &agents, &mix, &u, 1, &[0, 1]).unwrap();
    let one = assign_controls_by(ControlRule::OneToOne, &agents, &mix, &u, 1, &[0, 1]).unwrap();
    assert_eq!(
        (&resp[0], &resp[1]),
        (&vec![1.0], &vec![1.0]),
        "both fly A's command"
    );
    assert_eq!(one[0], vec![1.0]);
    assert_eq!(one[1], vec![2.0]);
    // Nothing within 6 sigmas of the third agent: it keeps the responsibility rule's choice.
    assert_eq!(one[2], resp[2]);
}

mod build;
mod measure;
mod plant;
mod sensor;
mod snapshot;
