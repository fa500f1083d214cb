//! In-process iceoryx2 tests, a module of the unit tests (one test binary less to link): each
//! test has its own run prefix and a [`RunGuard`] that removes every resource of the run even
//! when the test fails.

use std::path::Path;
use std::time::{Duration, Instant};

use crate::*;
use iceoryx2::prelude::SemanticString;
use rfs::Mixture;

fn setup() -> RunGuard {
    iceoryx_logs_to_tracing();
    RunGuard::unique().expect("run guard")
}

fn mixture(d: usize, n: usize) -> Mixture {
    let mut m = Mixture::new(d).unwrap();
    let mut cov = vec![0.0; d * d];
    for i in 0..n {
        let s = i as f64 * 0.618_033_988_749 + 0.3;
        for a in 0..d {
            for b in 0..d {
                cov[a * d + b] = if a == b {
                    2.0 + s.sin()
                } else {
                    0.1 * (s * (a + b) as f64).cos()
                };
            }
        }
        let mean: Vec<f64> = (0..d).map(|k| (s * (k + 3) as f64).tan()).collect();
        m.push(s.fract(), &mean, &cov).unwrap();
    }
    m
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// Files of the run left in /dev/shm or under /tmp/iceoryx2.
fn leftovers(run: RunId) -> Vec<String> {
    fn walk(dir: &Path, needle: &str, out: &mut Vec<String>) {
        let Ok(rd) = std::fs::read_dir(dir) else {
            return;
        };
        for e in rd.flatten() {
            let p = e.path();
            if p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.contains(needle))
            {
                out.push(p.display().to_string());
            }
            if p.is_dir() {
                walk(&p, needle, out);
            }
        }
    }
    let mut out = Vec::new();
    let needle = format!("{:016x}", run.0);
    walk(Path::new("/dev/shm"), &needle, &mut out);
    walk(Path::new("/tmp/iceoryx2"), &needle, &mut out);
    out
}

#[test]
fn mixture_round_trip_over_shared_memory_is_bit_exact_and_grows() {
    let guard = setup();
    let run = guard.run();
    {
        let node = create_node(guard.config(), "test").unwrap();
        let ch = open_mixture(&node, run, OpenMode::OpenOrCreate).unwrap();
        let rx = ch.receiver(ReaderKind::Pipeline).unwrap();
        let tx = ch.sender(4).unwrap();
        barrier(
            &node,
            &[(&ch, Need::readers(1).and(Need::writers(1)))],
            Duration::from_secs(5),
        )
        .unwrap();
        let waiter = Waiter::new().unwrap();
        let wake = waiter.attach(rx.listener(), rx.name()).unwrap();

        let mut out = Mixture::new(6).unwrap();
        // 4 components fit the initial size; 5000 force a power-of-two reallocation.
        for (tick, (d, n)) in [(6, 4), (3, 4), (6, 5000), (6, 4)].into_iter().enumerate() {
            let m = mixture(d, n);
            assert_eq!(
                tx.publish_mixture(run, tick as u64, FLAG_REDO, &m).unwrap(),
                1
            );
            match wake.wait(Duration::from_secs(5)).unwrap() {
                Wake::Ready(ev) => assert!(ev.samples),
                other => panic!("tick {tick}: {other:?}"),
            }
            assert!(
                rx.recv_mixture_into(&Expect::tick(run.0, tick as u64), &mut out)
                    .unwrap()
            );
            assert_eq!(out.dim(), d);
            assert_eq!(bits(out.weights()), bits(m.weights()));
            assert_eq!(bits(out.means()), bits(m.means()));
            assert_eq!(bits(out.covs()), bits(m.covs()));
        }
        // Wrong tick is named.
        tx.publish_mixture(run, 9, 0, &mixture(2, 1)).unwrap();
        let e = rx
            .recv_mixture_into(&Expect::tick(run.0, 10), &mut out)
            .unwrap_err();
        assert!(
            matches!(
                e,
                WireError::TickMismatch {
                    expected: 10,
                    got: 9,
                    ..
                }
            ),
            "{e}"
        );
        assert!(
            e.to_string().contains(&run.service_name(Topic::Mixture)),
            "{e}"
        );
        // Nothing pending: a wait times out, no spinning.
        let _ = wake.drain();
        let t = Instant::now();
        assert_eq!(
            wake.wait(Duration::from_millis(30)).unwrap(),
            Wake::TimedOut
        );
        assert!(t.elapsed() >= Duration::from_millis(30));
    }
    drop(guard);
    assert_eq!(leftovers(run), Vec::<String>::new());
}

#[test]
fn step_and_done_lock_step() {
    let guard = setup();
    let run = guard.run();
    let node = create_node(guard.config(), "test").unwrap();
    let ch = RunChannels::open(&node, run, OpenMode::OpenOrCreate).unwrap();
    let step_tx = ch.step.sender().unwrap();
    let step_rx = ch.step.receiver(ReaderKind::Pipeline).unwrap();
    let done_tx = ch.done.sender().unwrap();
    let done_rx = ch.done.receiver(ReaderKind::Pipeline).unwrap();
    let waiter = Waiter::new().unwrap();
    let w_step = waiter.attach(step_rx.listener(), step_rx.name()).unwrap();
    let w_done = waiter.attach(done_rx.listener(), done_rx.name()).unwrap();
    for k in 0..100 {
        step_tx
            .send(&StepCommand::new(run.0, k, StepKind::Step))
            .unwrap();
        assert!(matches!(
            w_step.wait(Duration::from_secs(5)).unwrap(),
            Wake::Ready(_)
        ));
        let cmd = step_rx.try_recv().unwrap().unwrap();
        assert_eq!(
            check_step(step_rx.name(), &cmd, &Expect::tick(run.0, k)),
            Ok(StepKind::Step)
        );
        let mut r = DoneReport::new(run.0, k, StageId::Plant, DoneStatus::Ok);
        r.latency_ns = 17;
        done_tx.send(&r).unwrap();
        assert!(matches!(
            w_done.wait(Duration::from_secs(5)).unwrap(),
            Wake::Ready(_)
        ));
        let got = done_rx.try_recv().unwrap().unwrap();
        assert_eq!(got, r);
        assert_eq!(
            check_done(done_rx.name(), &got, &Expect::tick(run.0, k)),
            Ok((StageId::Plant, DoneStatus::Ok))
        );
    }
}

#[test]
fn late_monitor_gets_the_last_sample() {
    let guard = setup();
    let run = guard.run();
    let node = create_node(guard.config(), "supervisor").unwrap();
    let ch = open_summary(&node, run, OpenMode::OpenOrCreate).unwrap();
    let tx = ch.sender().unwrap();
    for tick in 0..5 {
        let s = TickSummary {
            schema: SCHEMA_VERSION,
            run_id: run.0,
            tick,
            ospa: tick as f64 * 0.5,
            ..Default::default()
        };
        tx.send(&s).unwrap();
    }
    // A monitor in its own node joins afterwards, opening only.
    let mon_node = create_node(guard.config(), "monitor").unwrap();
    let mon_ch = open_summary(&mon_node, run, OpenMode::OpenOnly).unwrap();
    let mon = mon_ch.receiver(ReaderKind::Monitor).unwrap();
    tx.update_connections().unwrap();
    let got = mon.try_recv().unwrap().expect("history sample");
    assert_eq!(got.tick, 4);
    assert_eq!(got.ospa, 2.0);
    assert!(mon.try_recv().unwrap().is_none());
    // A pipeline reader gets no history.
    let pipe = ch.receiver(ReaderKind::Pipeline).unwrap();
    tx.update_connections().unwrap();
    assert!(pipe.try_recv().unwrap().is_none());
}

#[test]
fn foreign_type_gets_a_clear_error_naming_the_service() {
    let guard = setup();
    let run = guard.run();
    let node = create_node(guard.config(), "owner").unwrap();
    let _step = open_step(&node, run, OpenMode::OpenOrCreate).unwrap();
    let _mix = open_mixture(&node, run, OpenMode::OpenOrCreate).unwrap();

    let other = create_node(guard.config(), "foreign").unwrap();
    let step_name = run.service_name(Topic::Step);
    let e = open_fixed::<u64>(&other, run, Topic::Step, OpenMode::OpenOrCreate)
        .err()
        .expect("incompatible");
    assert!(
        matches!(&e, WireError::Incompatible { service, .. } if *service == step_name),
        "{e}"
    );
    let msg = e.to_string();
    assert!(
        msg.contains(&step_name) && msg.contains("IncompatibleTypes"),
        "{msg}"
    );

    let e = open_bulk::<Measurement>(&other, run, Topic::Mixture, OpenMode::OpenOnly)
        .err()
        .expect("incompatible");
    assert!(
        e.to_string().contains(&run.service_name(Topic::Mixture)),
        "{e}"
    );
    assert!(
        e.to_string().contains("rfs_swarm::wire::Measurement::v1"),
        "{e}"
    );

    // A fixed payload where a slice is expected is incompatible too.
    let e = open_fixed::<Component>(&other, run, Topic::Mixture, OpenMode::OpenOrCreate)
        .err()
        .expect("incompatible");
    assert!(matches!(e, WireError::Incompatible { .. }), "{e}");

    // A monitor cannot create a ghost run.
    let e = open_fixed::<TickSummary>(&other, run, Topic::Summary, OpenMode::OpenOnly)
        .err()
        .expect("missing");
    assert!(matches!(e, WireError::Missing { .. }), "{e}");
}

#[test]
fn barrier_times_out_naming_what_is_missing() {
    let guard = setup();
    let run = guard.run();
    let node = create_node(guard.config(), "supervisor").unwrap();
    let step = open_step(&node, run, OpenMode::OpenOrCreate).unwrap();
    let _rx = step.receiver(ReaderKind::Pipeline).unwrap();
    assert!(barrier(&node, &[(&step, Need::readers(1))], Duration::from_secs(1)).is_ok());
    let e = barrier(
        &node,
        &[(&step, Need::readers(3))],
        Duration::from_millis(20),
    )
    .unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, WireError::BarrierTimeout { .. }));
    assert!(
        msg.contains(&run.service_name(Topic::Step)) && msg.contains("subscribers 1/3"),
        "{msg}"
    );
}

const CHILD_ENV: &str = "WIRE_TEST_CHILD_RUN";

/// Not a test on its own: the body of the child process of `dead_node_is_detected_and_cleaned`.
#[test]
#[ignore = "run as a child process by dead_node_is_detected_and_cleaned"]
fn child_creates_node_then_aborts() {
    let Ok(v) = std::env::var(CHILD_ENV) else {
        return;
    };
    let run = RunId::parse(&v).unwrap();
    let node = create_node(&run.config().unwrap(), "victim").unwrap();
    let ch = open_done(&node, run, OpenMode::OpenOrCreate).unwrap();
    let tx = ch.sender().unwrap();
    tx.send(&DoneReport::new(run.0, 0, StageId::Sensor, DoneStatus::Ok))
        .unwrap();
    // Die without running any destructor, like kill -9.
    std::process::abort();
}

#[test]
fn dead_node_is_detected_and_cleaned() {
    let guard = setup();
    let run = guard.run();
    let cfg = guard.config().clone();
    {
        let node = create_node(&cfg, "supervisor").unwrap();
        let done = open_done(&node, run, OpenMode::OpenOrCreate).unwrap();
        let rx = done.receiver(ReaderKind::Pipeline).unwrap();
        let status = std::process::Command::new(std::env::current_exe().unwrap())
            .args([
                "ipc_tests::child_creates_node_then_aborts",
                "--exact",
                "--ignored",
                "--quiet",
            ])
            .env(CHILD_ENV, run.env_value())
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .status()
            .unwrap();
        assert!(!status.success());
        let got = rx
            .try_recv()
            .unwrap()
            .expect("report sent before the crash");
        assert_eq!(got.stage, StageId::Sensor as u32);

        let dead = dead_nodes(&cfg).unwrap();
        assert_eq!(dead.len(), 1, "{dead:?}");
        assert_eq!(dead[0].name, "victim");
        let e = ensure_no_dead_nodes(&cfg).unwrap_err();
        assert!(e.to_string().contains("victim"), "{e}");
        let cleaned = cleanup_dead_nodes(&cfg).unwrap();
        assert_eq!(cleaned.len(), 1);
        assert!(dead_nodes(&cfg).unwrap().is_empty());
        // The supervisor is still alive, so the run cannot be removed yet.
        assert!(matches!(
            remove_run(&cfg),
            Err(WireError::StillInUse { .. })
        ));
        let alive = list_nodes(&cfg).unwrap();
        assert_eq!(alive.len(), 1);
        assert_eq!(alive[0].name, "supervisor");
        assert_eq!(alive[0].pid, Some(std::process::id() as i32));
        // A restarted stage can open its services again.
        let node2 = create_node(&cfg, "victim").unwrap();
        let _tx = open_done(&node2, run, OpenMode::OpenOrCreate)
            .unwrap()
            .sender()
            .unwrap();
    }
    drop(guard);
    assert_eq!(leftovers(run), Vec::<String>::new());
}

#[test]
fn run_ids_and_names() {
    let a = RunId::unique();
    let b = RunId::unique();
    assert_ne!(a, b);
    assert_eq!(RunId::parse(&a.env_value()).unwrap(), a);
    assert!(RunId::parse("zz").is_err());
    let r = RunId(0xabc);
    assert_eq!(r.prefix(), "rfs_0000000000000abc_");
    assert_eq!(
        r.service_name(Topic::Mixture),
        "rfs/0000000000000abc/mixture"
    );
    assert_eq!(
        r.config().unwrap().global.prefix.as_bytes(),
        b"rfs_0000000000000abc_" as &[u8]
    );
    for t in Topic::ALL {
        let q = t.qos();
        // The readers of the topology: snapshots and done reports go to the supervisor alone,
        // steps and restores to the stages alone, mixtures (controller, plant, supervisor),
        // scans (filter) and controls (plant, filter, supervisor) to pipeline processes alone;
        // monitors read the rest. Each allows ports of restarted processes on top.
        let readers = match t {
            Topic::Snapshot | Topic::Done | Topic::Scan => 1,
            Topic::Restore | Topic::Step => StageId::COUNT,
            Topic::Mixture | Topic::Controls => 3,
            _ => PROCESSES + MAX_MONITORS,
        };
        assert!(q.max_subscribers >= readers + RESTART_SPARE, "{t:?}");
        assert!(q.buffer >= q.history && q.history == 1);
        // A window of ticks waits in the supervisor's buffers.
        let per_tick = match t {
            Topic::Done | Topic::Snapshot => StageId::COUNT,
            Topic::Summary | Topic::Restore | Topic::Targets | Topic::Info => 0,
            _ => 1,
        };
        assert!(q.buffer >= per_tick * MAX_WINDOW, "{t:?}");
    }
    assert!(Topic::Done.qos().max_publishers >= StageId::COUNT);
}
