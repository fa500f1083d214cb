//! What single iceoryx2 operations cost, in one process (no wake-ups): the pieces a pipeline
//! tick is made of. `cargo run --release -p bench --bin ops`
//!
//! Prints the median over many repetitions of: receiving from an empty topic, sending a small
//! fixed sample and receiving it, publishing a 4-record slice quietly and receiving it,
//! notifying one listener and draining it.

use std::time::Instant;

use wire::*;

fn median_ns(mut f: impl FnMut(), n: usize) -> f64 {
    let mut v: Vec<f64> = (0..n)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_nanos() as f64
        })
        .collect();
    v.sort_by(f64::total_cmp);
    v[n / 2]
}

fn main() -> Result<()> {
    iceoryx_logs_to_tracing();
    let _guard = RunGuard::new(RunId::unique())?;
    let run = RunId::unique();
    let _g2 = RunGuard::new(run)?;
    let cfg = run.config()?;
    let a = create_node(&cfg, "a")?;
    let b = create_node(&cfg, "b")?;
    let done_a = open_done(&a, run, OpenMode::OpenOrCreate)?;
    let done_b = open_done(&b, run, OpenMode::OpenOnly)?;
    let tx = done_a.sender()?;
    let rx = done_b.receiver(ReaderKind::Pipeline)?;
    let truth_a = open_truth(&a, run, OpenMode::OpenOrCreate)?;
    let truth_b = open_truth(&b, run, OpenMode::OpenOnly)?;
    let ttx = truth_a.sender(16)?;
    let trx = truth_b.reader(ReaderKind::Pipeline)?;
    let n = 200_000;
    let empty = median_ns(
        || {
            assert!(rx.try_recv().unwrap().is_none());
        },
        n,
    );
    let r = DoneReport::new(run.0, 0, StageId::Plant, DoneStatus::Ok);
    let fixed = median_ns(
        || {
            tx.send_quiet(&r).unwrap();
            assert!(rx.try_recv().unwrap().is_some());
        },
        n,
    );
    let recs = [AgentState::default(); 4];
    let slice = median_ns(
        || {
            ttx.publish_slice_quiet(Header::new(run.0, 0, 4, 4), &recs)
                .unwrap();
            assert!(trx.try_recv_raw().unwrap().is_some());
        },
        n,
    );
    let notify = median_ns(
        || {
            tx.notify().unwrap();
            rx.listener().try_wait(|_| {}).unwrap();
        },
        n,
    );
    println!(
        "empty receive {empty:.0} ns; fixed send+receive {fixed:.0} ns; 4-record slice publish+receive {slice:.0} ns; notify+drain (no wake-up) {notify:.0} ns"
    );
    Ok(())
}
