//! The GM-PHD step split into its phases on the benchmark's cases (`benches/phd.rs`, same scenes):
//! per case the fastest of `REPS` runs (default 30) of predict, update and reduce, of a whole step on
//! a warm filter and of a whole step on a fresh clone, in **thread CPU time** (the machine is
//! shared, so CPU time moves less with the load than the wall clock), and a hash of the posteriors
//! of three further steps (to check that a change leaves the results bit for bit).
//!
//! `cargo run --release -p bench --bin phd_scale -- [REPS] [TARGETS]` (TARGETS: 10, 80, 1000 or
//! 10000; all four by default).
use rfs::Mixture;
use rfs::phd::{GmPhd, PhdParams, ReduceWorkspace, UpdateWorkspace, predict, reduce, update, vo};

#[path = "../cpu_time.rs"]
mod cpu_time;
use cpu_time::cpu;

/// `Instant` on thread CPU time.
struct Instant(f64);
impl Instant {
    fn now() -> Self {
        Instant(cpu())
    }
    fn elapsed(&self) -> std::time::Duration {
        std::time::Duration::from_secs_f64(cpu() - self.0)
    }
}

fn case(n: usize, clutter: f64) -> (PhdParams, GmPhd, Vec<Vec<f64>>) {
    vo::warmed_scale_filter(n, clutter).unwrap()
}

fn hash(m: &Mixture, h: &mut u64) {
    for i in 0..m.len() {
        for v in std::iter::once(m.weight(i))
            .chain(m.mean(i).iter().copied())
            .chain(m.cov(i).iter().copied())
        {
            *h = (*h ^ v.to_bits()).wrapping_mul(0x100000001b3);
        }
    }
}

fn main() {
    let reps: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse().unwrap())
        .unwrap_or(30);
    let only: Option<usize> = std::env::args().nth(2).map(|s| s.parse().unwrap());
    let model = vo::cv_model(1.0).unwrap();
    for (n, cl) in [(10, 10.0), (80, 20.0), (1000, 250.0), (10000, 2500.0)] {
        if only.is_some_and(|o| o != n) {
            continue;
        }
        let (params, filter, scan) = case(n, cl);
        // Hash over 3 more steps from the steady state.
        let mut h = 0xcbf29ce484222325u64;
        let mut f = filter.clone();
        for _ in 0..3 {
            let rep = f.step(&model, None, &scan).unwrap();
            hash(f.posterior(), &mut h);
            h ^= rep.estimates.len() as u64;
        }
        let (mut tp, mut tu, mut tr, mut ts) = (f64::MAX, f64::MAX, f64::MAX, f64::MAX);
        let mut pred = Mixture::new(4).unwrap();
        let mut upd = Mixture::new(4).unwrap();
        let mut red = Mixture::new(4).unwrap();
        let mut uws = UpdateWorkspace::default();
        let mut rws = ReduceWorkspace::default();
        let mut info = String::new();
        let mut warm = filter.clone();
        let mut tc = f64::MAX;
        for _ in 0..reps {
            let t = Instant::now();
            predict(&params, &model, filter.posterior(), None, &mut pred).unwrap();
            let a = t.elapsed().as_secs_f64();
            let t = Instant::now();
            let us = update(
                &params,
                &pred,
                &scan,
                params.prune_threshold,
                &mut upd,
                &mut uws,
            )
            .unwrap();
            let b = t.elapsed().as_secs_f64();
            let t = Instant::now();
            let rs = reduce(&params, &upd, &mut red, &mut rws).unwrap();
            let c = t.elapsed().as_secs_f64();
            let snap = filter.snapshot();
            let t = Instant::now();
            warm.restore(snap).unwrap();
            std::hint::black_box(warm.step(&model, None, &scan).unwrap());
            let d = t.elapsed().as_secs_f64();
            let mut g = filter.clone();
            let t = Instant::now();
            std::hint::black_box(g.step(&model, None, &scan).unwrap());
            tc = tc.min(t.elapsed().as_secs_f64());
            tp = tp.min(a);
            tu = tu.min(b);
            tr = tr.min(c);
            ts = ts.min(d);
            info = format!(
                "J={} M={} cand={} pairs={} upd={} pruned={} merged={} capped={}",
                pred.len(),
                scan.len(),
                us.candidates,
                us.pairs,
                us.components,
                rs.pruned,
                rs.merged,
                rs.capped
            );
        }
        println!(
            "{n:>6}: step {:.3} ms, fresh clone {:.3} (predict {:.3}, update {:.3}, reduce {:.3})  hash {h:016x}  {info}",
            ts * 1e3,
            tc * 1e3,
            tp * 1e3,
            tu * 1e3,
            tr * 1e3
        );
    }
}
