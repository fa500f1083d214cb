//! Ticks in transit at scale: 3,000 agents leave their box for the star (`cw1000_perfect.toml` made
//! 3,000 agents with `--set`-style overrides). The warm start's pairing is counted, not timed:
//! the first tick splits the whole swarm into sectors, every later tick recognises every agent from
//! its predicted position (no leftovers, no exact solve) within the repair's sweep budget. A
//! snapshot restored mid-transit continues bit for bit. About 3 s in release.

use rfs::metrics::PairingOptions;
use rfs::scenario::Scenario;
use rfs::stages::build::stages;

fn scenario(n: usize) -> Scenario {
    let h = 3.6037 * (n as f64 / 1000.0).sqrt();
    Scenario::load(
        &crate::support::config("cw1000_perfect.toml"),
        &[
            format!("initial.random.count={n}"),
            format!("desired.pattern_count={n}"),
            format!("initial.random.position_box=[{:?}, {:?}]", -h, h),
        ],
    )
    .unwrap()
}

#[test]
fn transit_ticks_keep_the_pairing_and_a_restore_continues_bit_for_bit() {
    let n = 3000;
    let s = scenario(n);
    let mut st = stages(&s).unwrap();
    let sweeps = PairingOptions::default().sweeps;
    let mut snapshot = None;
    let mut outputs = Vec::new();
    for k in 0..5 {
        let out = st.tick(k).unwrap();
        let p = *st
            .controller
            .last_pairing()
            .expect("a kept pairing at 3,000 points");
        if k == 0 {
            assert!(p.sectors, "tick 0: {p:?}");
            assert_eq!(p.leftovers, n, "tick 0: {p:?}");
        } else {
            assert_eq!(p.kept, n, "tick {k}: every agent recognised: {p:?}");
            assert_eq!(p.leftovers, 0, "tick {k}: {p:?}");
            assert!(!p.sectors);
            assert!(p.sweeps <= sweeps, "tick {k}: {p:?}");
        }
        assert!(p.cost >= p.lower_bound, "tick {k}: {p:?}");
        if k == 2 {
            snapshot = Some((
                st.plant.snapshot(),
                st.estimator.snapshot(),
                st.controller.snapshot(),
            ));
        }
        outputs.push(out.control.controls.clone());
    }
    // Restore after tick 2 into freshly built stages and redo ticks 3 and 4.
    let (plant, est, ctl) = snapshot.unwrap();
    let mut again = stages(&s).unwrap();
    again.plant.restore(plant);
    again.estimator.restore(est).unwrap();
    again.controller.restore(ctl);
    for k in 3..5 {
        let out = again.tick(k).unwrap();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(
            bits(&out.control.controls),
            bits(&outputs[k as usize]),
            "tick {k} after a restore"
        );
    }
}
