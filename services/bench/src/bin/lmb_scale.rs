//! The labeled multi-Bernoulli filter beside the GM-PHD on the GM-PHD benchmark's scenes
//! (`rfs::phd::vo::scale_scene`: constant density, 80, 1,000 and 10,000 targets): per case the
//! fastest of `REPS` steps (default 30) on a clone of the steady-state filter (after five scans), in
//! thread CPU time, both filters on the same scan; and each filter's count error after the step
//! (`x`: extracted estimates, `E`: expected cardinality, against the truth) and the LMB's
//! association groups.
//!
//! `cargo run --release -p bench --bin lmb_scale -- [REPS] [TARGETS]`
use rfs::lmb::{Lmb, LmbParams};
use rfs::phd::{GmPhd, vo};

#[path = "../cpu_time.rs"]
mod cpu_time;
use cpu_time::cpu;

fn main() {
    let reps: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse().expect("REPS: a number"))
        .unwrap_or(30);
    let only: Option<usize> = std::env::args()
        .nth(2)
        .map(|s| s.parse().expect("TARGETS: a number"));
    let model = vo::cv_model(1.0).unwrap();
    println!(
        "targets  meas  lmb_ms  phd_ms  lmb_err_x  lmb_err_E  phd_err_x  phd_err_E  tracks  groups  largest  sampled"
    );
    for (n, cl) in [(80, 20.0), (1000, 250.0), (10000, 2500.0)] {
        if only.is_some_and(|o| o != n) {
            continue;
        }
        let scene = vo::scale_scene(n, cl).unwrap();
        let mut lmb = Lmb::with_prior(LmbParams::new(scene.params.clone()), &scene.prior).unwrap();
        let mut phd = GmPhd::with_prior(scene.params.clone(), scene.prior.clone()).unwrap();
        for scan in &scene.scans[1..6] {
            lmb.step(&model, None, scan).unwrap();
            phd.step(&model, None, scan).unwrap();
        }
        let scan = &scene.scans[6];
        let truth = scene.truth[6].len() as f64;
        let (mut tl, mut tp) = (f64::MAX, f64::MAX);
        let (mut el, mut ep, mut xl, mut xp, mut rep) = (0.0, 0.0, 0.0, 0.0, None);
        for _ in 0..reps {
            let mut f = lmb.clone();
            let t = cpu();
            let r = f.step(&model, None, scan).unwrap();
            tl = tl.min(cpu() - t);
            el = (r.cardinality.mean - truth).abs();
            xl = (r.estimates.len() as f64 - truth).abs();
            rep = Some(r);
            let mut g = phd.clone();
            let t = cpu();
            let r = g.step(&model, None, scan).unwrap();
            tp = tp.min(cpu() - t);
            ep = (r.expected_cardinality - truth).abs();
            xp = (r.estimates.len() as f64 - truth).abs();
        }
        let r = rep.expect("at least one repetition");
        println!(
            "{n:>7} {:>5} {:>7.3} {:>7.3} {xl:>10} {el:>10.2} {xp:>10} {ep:>10.2} {:>7} {:>7} {:>8} {:>8}",
            scan.len(),
            tl * 1e3,
            tp * 1e3,
            r.tracks,
            r.groups.groups,
            r.groups.largest,
            r.groups.sampled
        );
    }
}
