//! Measured step/done round trip between two processes over iceoryx2.
//!
//! The supervisor (this process) spawns itself as the worker, waits at the start-up barrier,
//! then runs lock-step ticks: step(k) -> worker [writes mixture(k) in place] -> done(k) ->
//! supervisor [reads mixture(k) fully]. Every wait is a blocking WaitSet wait.
//!
//! ```text
//! cargo run --release -p bench --bin roundtrip -- --ticks 100000 --components 0
//! cargo run --release -p bench --bin roundtrip -- --ticks 20000 --components 1000
//! cargo run --release -p bench --bin roundtrip -- --ticks 20000 --components 1000 --fixed
//! ```
//! `--components 0` sends no mixture; `--fixed` uses a fixed-capacity 4096-component payload
//! instead of the slice payload, for comparison.

use std::mem::MaybeUninit;
use std::os::unix::fs::MetadataExt;
use std::process::{Command, ExitCode};
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use rfs::Mixture;
use wire::*;

/// Fixed-capacity alternative to the slice payload (bench only).
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("rfs_swarm::bench::FixedMixture4096::v1")]
struct FixedMixture {
    header: Header,
    comps: [MaybeUninit<Component>; MIXTURE_CAPACITY],
}

#[derive(Debug, Clone, Copy)]
struct Opts {
    ticks: u64,
    warmup: u64,
    components: usize,
    fixed: bool,
}

fn parse() -> std::result::Result<(bool, Opts), String> {
    let mut o = Opts {
        ticks: 10_000,
        warmup: 1_000,
        components: 0,
        fixed: false,
    };
    let mut worker = false;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut num = |name: &str| -> std::result::Result<u64, String> {
            args.next()
                .and_then(|v| v.parse().ok())
                .ok_or(format!("{name} needs a number"))
        };
        match a.as_str() {
            "worker" => worker = true,
            "--ticks" => o.ticks = num("--ticks")?,
            "--warmup" => o.warmup = num("--warmup")?,
            "--components" => o.components = num("--components")? as usize,
            "--fixed" => o.fixed = true,
            other => return Err(format!("unknown argument {other}")),
        }
    }
    if o.components > MIXTURE_CAPACITY {
        return Err(format!("--components is at most {MIXTURE_CAPACITY}"));
    }
    Ok((worker, o))
}

fn test_mixture(n: usize) -> Mixture {
    let mut m = Mixture::new(6).expect("dim 6");
    let mut cov = [0.0; 36];
    for i in 0..n {
        for a in 0..6 {
            for b in 0..6 {
                cov[a * 6 + b] = if a == b { 1.0 + i as f64 } else { 0.01 };
            }
        }
        let mean = [i as f64, 1.0, 2.0, 3.0, 4.0, 5.0];
        m.push_unchecked(1.0, &mean, &cov);
    }
    m
}

const TIMEOUT: Duration = Duration::from_secs(10);

enum MixTx {
    None,
    Slice(Sender<[Component], Header>),
    Fixed(Sender<FixedMixture, ()>),
}

enum MixRx {
    None,
    Slice(Receiver<[Component], Header>),
    Fixed(Receiver<FixedMixture, ()>),
}

fn worker(run: RunId, o: Opts) -> Result<()> {
    let cfg = run.config()?;
    let node = create_node(&cfg, "worker")?;
    let step = open_step(&node, run, OpenMode::OpenOrCreate)?;
    let done = open_done(&node, run, OpenMode::OpenOrCreate)?;
    let steps = step.receiver(ReaderKind::Pipeline)?;
    let done_tx = done.sender()?;
    let _mix_ch;
    let _fix_ch;
    let mix = if o.components == 0 {
        MixTx::None
    } else if o.fixed {
        _fix_ch = open_fixed::<FixedMixture>(&node, run, Topic::Mixture, OpenMode::OpenOrCreate)?;
        MixTx::Fixed(_fix_ch.sender()?)
    } else {
        _mix_ch = open_mixture(&node, run, OpenMode::OpenOrCreate)?;
        MixTx::Slice(_mix_ch.sender(o.components)?)
    };
    let mut m = test_mixture(o.components);
    let waiter = Waiter::new()?;
    let w = waiter.attach(steps.listener(), steps.name())?;
    loop {
        match w.wait(TIMEOUT)? {
            Wake::Ready(_) => {}
            Wake::TimedOut => {
                return Err(WireError::Timeout {
                    what: "worker: step".into(),
                    waited: TIMEOUT,
                });
            }
            Wake::Interrupted | Wake::Terminated => return Ok(()),
        }
        while let Some(cmd) = steps.try_recv()? {
            let t0 = Instant::now();
            match check_step(steps.name(), &cmd, &Expect::any_tick(run.0))? {
                StepKind::Shutdown => return Ok(()),
                _ => {
                    if !m.is_empty() {
                        m.weights_mut()[0] = cmd.tick as f64;
                    }
                    match &mix {
                        MixTx::None => {}
                        MixTx::Slice(tx) => {
                            tx.publish_mixture(run, cmd.tick, 0, &m)?;
                        }
                        MixTx::Fixed(tx) => publish_fixed(tx, run, cmd.tick, &m)?,
                    }
                    let mut r = DoneReport::new(run.0, cmd.tick, StageId::Filter, DoneStatus::Ok);
                    r.latency_ns = t0.elapsed().as_nanos() as u64;
                    done_tx.send(&r)?;
                }
            }
        }
    }
}

fn publish_fixed(tx: &Sender<FixedMixture, ()>, run: RunId, tick: u64, m: &Mixture) -> Result<()> {
    let err = |op, e: &dyn std::fmt::Debug| WireError::Transfer {
        service: tx.name().into(),
        op,
        problem: format!("{e:?}"),
    };
    let mut s = tx.publisher().loan_uninit().map_err(|e| err("loan", &e))?;
    let p = s.payload_mut().as_mut_ptr();
    // SAFETY: `p` points to the loaned, properly aligned sample; only the header and the first
    // `m.len()` (<= capacity) components are written, the rest stays `MaybeUninit`, which
    // makes `assume_init` sound.
    let s = unsafe {
        (&raw mut (*p).header).write(mixture_header(m, run.0, tick));
        let comps = (&raw mut (*p).comps).cast::<Component>();
        for i in 0..m.len().min(MIXTURE_CAPACITY) {
            comps.add(i).write(component_of(m, i));
        }
        s.assume_init()
    };
    s.send().map_err(|e| err("send", &e))?;
    tx.notify()
}

fn read_fixed(rx: &Receiver<FixedMixture, ()>, expect: &Expect, out: &mut Mixture) -> Result<bool> {
    let Some(s) = rx.subscriber().receive().map_err(|e| WireError::Transfer {
        service: rx.name().into(),
        op: "receive",
        problem: format!("{e:?}"),
    })?
    else {
        return Ok(false);
    };
    let p = s.payload();
    let n = (p.header.count as usize).min(MIXTURE_CAPACITY);
    // SAFETY: the writer initialised the first `header.count` components; `n` is clamped to
    // the capacity, and `validate` rejects a count above `n` before anything is read.
    let comps = unsafe { std::slice::from_raw_parts(p.comps.as_ptr().cast::<Component>(), n) };
    read_mixture_into(rx.name(), &p.header, comps, expect, out)?;
    Ok(true)
}

fn shm_usage(run: RunId) -> (u64, u64) {
    let needle = format!("{:016x}", run.0);
    let mut apparent = 0;
    let mut allocated = 0;
    if let Ok(rd) = std::fs::read_dir("/dev/shm") {
        for e in rd.flatten() {
            if e.file_name().to_string_lossy().contains(&needle)
                && let Ok(md) = e.metadata()
            {
                apparent += md.len();
                allocated += md.blocks() * 512;
            }
        }
    }
    (apparent, allocated)
}

fn percentile(sorted: &[u64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i] as f64 / 1000.0
}

fn supervisor(o: Opts) -> std::result::Result<(), String> {
    let guard = RunGuard::unique().map_err(|e| e.to_string())?;
    let run = guard.run();
    let r = (|| -> Result<String> {
        let node = create_node(guard.config(), "supervisor")?;
        let step = open_step(&node, run, OpenMode::OpenOrCreate)?;
        let done = open_done(&node, run, OpenMode::OpenOrCreate)?;
        let step_tx = step.sender()?;
        let done_rx = done.receiver(ReaderKind::Pipeline)?;
        let mix_slice;
        let mix_fixed;
        let (mix, mix_counted): (MixRx, Option<&dyn Counted>) = if o.components == 0 {
            (MixRx::None, None)
        } else if o.fixed {
            mix_fixed =
                open_fixed::<FixedMixture>(&node, run, Topic::Mixture, OpenMode::OpenOrCreate)?;
            (
                MixRx::Fixed(mix_fixed.receiver(ReaderKind::Pipeline)?),
                Some(&mix_fixed),
            )
        } else {
            mix_slice = open_mixture(&node, run, OpenMode::OpenOrCreate)?;
            (
                MixRx::Slice(mix_slice.receiver(ReaderKind::Pipeline)?),
                Some(&mix_slice),
            )
        };

        let exe = std::env::current_exe().map_err(|e| WireError::Node {
            node: "worker".into(),
            problem: format!("current_exe: {e}"),
        })?;
        let mut args = vec![
            "worker".to_string(),
            "--components".into(),
            o.components.to_string(),
        ];
        if o.fixed {
            args.push("--fixed".into());
        }
        let mut child = Command::new(exe)
            .args(&args)
            .env(RUN_ENV, run.env_value())
            .spawn()
            .map_err(|e| WireError::Node {
                node: "worker".into(),
                problem: format!("spawn: {e}"),
            })?;

        let mut items: Vec<(&dyn Counted, Need)> =
            vec![(&step, Need::readers(1)), (&done, Need::writers(1))];
        if let Some(c) = mix_counted {
            items.push((c, Need::writers(1)));
        }
        let barrier_time = barrier(&node, &items, Duration::from_secs(10))?;

        let waiter = Waiter::new()?;
        let w = waiter.attach(done_rx.listener(), done_rx.name())?;
        let mut out = Mixture::new(6).map_err(|source| WireError::Mixture {
            topic: "bench".into(),
            source,
        })?;
        let total = o.warmup + o.ticks;
        let mut rtt = Vec::with_capacity(o.ticks as usize);
        let mut write_ns = Vec::with_capacity(o.ticks as usize);
        let mut read_ns = Vec::with_capacity(o.ticks as usize);
        let mut checksum = 0.0;
        let wall = Instant::now();
        for k in 0..total {
            let t0 = Instant::now();
            step_tx.send(&StepCommand::new(run.0, k, StepKind::Step))?;
            let report = loop {
                match w.wait(TIMEOUT)? {
                    Wake::Ready(_) => {
                        if let Some(r) = done_rx.try_recv()? {
                            break r;
                        }
                    }
                    Wake::TimedOut => {
                        ensure_no_dead_nodes(guard.config())?;
                        return Err(WireError::Timeout {
                            what: format!("done({k})"),
                            waited: TIMEOUT,
                        });
                    }
                    Wake::Interrupted | Wake::Terminated => {
                        return Err(WireError::Interrupted {
                            what: format!("done({k})"),
                        });
                    }
                }
            };
            check_done(done_rx.name(), &report, &Expect::tick(run.0, k))?;
            let expect = Expect::tick(run.0, k);
            let t_read = Instant::now();
            let got = match &mix {
                MixRx::None => true,
                MixRx::Slice(rx) => rx.recv_mixture_into(&expect, &mut out)?,
                MixRx::Fixed(rx) => read_fixed(rx, &expect, &mut out)?,
            };
            if !got {
                return Err(WireError::Timeout {
                    what: format!("mixture({k}) missing after done({k})"),
                    waited: Duration::ZERO,
                });
            }
            if !out.is_empty() {
                // Touch every value read, so nothing is optimised away.
                checksum += out.covs().iter().sum::<f64>() + out.weight(0);
            }
            let dt = t0.elapsed().as_nanos() as u64;
            if k >= o.warmup {
                rtt.push(dt);
                read_ns.push(t_read.elapsed().as_nanos() as u64);
                write_ns.push(report.latency_ns);
            }
        }
        let wall = wall.elapsed();
        let shm = shm_usage(run);
        step_tx.send(&StepCommand::new(run.0, total, StepKind::Shutdown))?;
        let status = child.wait().map_err(|e| WireError::Node {
            node: "worker".into(),
            problem: format!("wait: {e}"),
        })?;
        if !status.success() {
            return Err(WireError::Node {
                node: "worker".into(),
                problem: format!("exited with {status}"),
            });
        }
        rtt.sort_unstable();
        write_ns.sort_unstable();
        read_ns.sort_unstable();
        let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
        let load = load.split_whitespace().next().unwrap_or("?").to_string();
        let mode = if o.components == 0 {
            "none".to_string()
        } else if o.fixed {
            format!("fixed4096 x {}", o.components)
        } else {
            format!("slice x {}", o.components)
        };
        Ok(format!(
            "payload={mode} bytes={} ticks={} median={:.2}us p90={:.2}us p99={:.2}us p99.9={:.2}us max={:.1}us mean={:.2}us worker_write_median={:.2}us read_median={:.2}us barrier={:.1}ms shm_apparent={:.1}MB shm_allocated={:.1}MB load1={load} (checksum {checksum:.3e})",
            o.components * size_of::<Component>(),
            o.ticks,
            percentile(&rtt, 0.5),
            percentile(&rtt, 0.9),
            percentile(&rtt, 0.99),
            percentile(&rtt, 0.999),
            percentile(&rtt, 1.0),
            wall.as_secs_f64() * 1e6 / total as f64,
            percentile(&write_ns, 0.5),
            percentile(&read_ns, 0.5),
            barrier_time.as_secs_f64() * 1e3,
            shm.0 as f64 / 1e6,
            shm.1 as f64 / 1e6,
        ))
    })();
    match r {
        Ok(line) => {
            println!("{line}");
            Ok(())
        }
        Err(e) => Err(e.to_string()),
    }
}

fn main() -> ExitCode {
    iceoryx_logs_to_tracing();
    let (is_worker, o) = match parse() {
        Ok(v) => v,
        Err(e) => {
            eprintln!("roundtrip: {e}");
            return ExitCode::from(2);
        }
    };
    let r = if is_worker {
        match RunId::from_env() {
            Ok(Some(run)) => worker(run, o).map_err(|e| e.to_string()),
            Ok(None) => Err(format!("worker needs {RUN_ENV}")),
            Err(e) => Err(e.to_string()),
        }
    } else {
        supervisor(o)
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("roundtrip{}: {e}", if is_worker { " worker" } else { "" });
            ExitCode::FAILURE
        }
    }
}
