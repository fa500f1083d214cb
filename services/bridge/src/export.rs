//! `bridge export`: the host of the run (where the supervisor is). Started by `supervisor run
//! --zenoh`, it relays the monitor topics out and, with `--stage S`, stands in for stage S,
//! which runs on another host: it holds exactly the iceoryx2 ports S would hold (so the
//! supervisor's barrier, stepping, heartbeat watch and restarts treat it as S) and relays
//! them to the remote bridge (`bridge serve --stage S`) and back.
//!
//! Its lifetime is one incarnation of the remote stage: it exits when the remote stage ends
//! (its exit status, so a failure a restart would repeat is not retried), when the remote bridge
//! goes away, on the run's shutdown command, or when the supervisor is gone. The supervisor
//! restarts it like any stage; the remote bridge then restarts the stage, whose fresh hello
//! reaches the supervisor, which restores it to the last completed tick.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow, bail};
use serde_json::json;
use wire::topology;
use wire::*;
use zenoh::Wait;

use crate::common::{
    Applied, In, Latency, Out, OutEvent, attach_all, fired_events, report_ready, spawn_relay,
};
use crate::net::{self, Envelope, Incoming, NetArgs, control};
use crate::relay::{self, Check};

/// `bridge export` arguments.
#[derive(clap::Args, Debug, Clone)]
pub struct ExportArgs {
    /// The run id (16 hex digits).
    #[arg(long, value_name = "RUN_ID", env = wire::RUN_ENV)]
    pub run: String,
    /// The run's resolved scenario (what the supervisor hands its stages).
    #[arg(long, value_name = "FILE")]
    pub scenario: PathBuf,
    /// Stand in for this stage, which runs on the remote host.
    #[arg(long, value_name = "STAGE")]
    pub stage: Option<StageId>,
    /// Relay the monitor topics (summary, info, truth, estimates, targets) out.
    #[arg(long)]
    pub monitor: bool,
    /// Print `ready` on stdout once relaying (for the supervisor, which waits for it).
    #[arg(long, hide = true)]
    pub announce_ready: bool,
    /// With --stage: how long to wait for a remote bridge serving the stage (`bridge serve
    /// --stage S` on the other host), seconds; then this bridge exits with an error, which the
    /// supervisor counts as a failure of the stage.
    #[arg(long, value_name = "SECS", default_value_t = 60)]
    pub wait: u64,
    #[command(flatten)]
    pub net: NetArgs,
}

/// The monitor topics, and whether only the newest sample of a wake-up is relayed.
pub const MONITOR_TOPICS: [(Topic, bool); 5] = [
    (Topic::Info, false),
    (Topic::Summary, false),
    (Topic::Truth, true),
    (Topic::Estimates, true),
    (Topic::Targets, true),
];

/// Remote -> exporting bridge: the remote stage ended.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Lost {
    /// The stage's exit status (None: killed by a signal).
    pub code: Option<i32>,
    /// The last line it wrote to stderr.
    pub line: String,
}

/// What the exporting bridge offers a remote bridge (the reply of its offer queryable).
pub fn offer(run: RunId, name: &str, toml: &str, stage: Option<StageId>, monitor: bool) -> Vec<u8> {
    json!({
        "run": run.env_value(),
        "name": name,
        "scenario": toml,
        "stage": stage.map(StageId::name),
        "monitor": monitor,
    })
    .to_string()
    .into_bytes()
}

/// The topics a remote stage reads (relayed out; step and restore first, so a command and its
/// blob are there before the wake-up that makes the stage look), and whether each wakes it.
pub fn stage_inputs(stage: StageId, perfect: bool) -> Vec<(Topic, bool)> {
    let mut v = vec![(Topic::Restore, false), (Topic::Step, false)];
    for (t, r) in topology::inputs(stage, perfect) {
        if !v.iter().any(|(x, _)| *x == t) {
            v.push((t, r.wakes));
        }
    }
    v
}

/// The topics a remote stage writes (relayed back; snapshot and done before its outputs,
/// whose wake-up comes last).
pub fn stage_outputs(stage: StageId) -> Vec<Topic> {
    let mut v = vec![Topic::Snapshot, Topic::Done];
    v.extend(topology::outputs(stage));
    v
}

/// Runs the exporting bridge; returns the process's exit status.
pub fn run(a: ExportArgs) -> Result<u8> {
    let run = RunId::parse(&a.run)?;
    let s = rfs::scenario::Scenario::load(&a.scenario, &[])
        .map_err(|e| anyhow::Error::new(net::BadConfig(format!("{e:#}"))))?;
    let toml = std::fs::read_to_string(&a.scenario)
        .with_context(|| format!("reading {}", a.scenario.display()))?;
    let perfect = s.is_perfect_information();
    let check = Check {
        run,
        max_tick: Some(s.spec.steps as u64 + 1),
    };
    let stage = a.stage;
    if stage.is_none() && !a.monitor {
        bail!("nothing to relay: give --stage STAGE and/or --monitor");
    }
    let incarnation = RunId::unique().0;
    let cfg = run.config()?;
    let session = a.net.open()?;
    let reply = offer(run, &s.name, &toml, stage, a.monitor);
    let offer_key = control::offer(run);
    let _offer = {
        let key = offer_key.clone();
        let env = Envelope::new(incarnation, net::JSON_KIND).encode();
        session
            .declare_queryable(offer_key.clone())
            .callback(move |q| {
                let _ = q
                    .reply(key.clone(), reply.clone())
                    .attachment(env.clone())
                    .wait();
            })
            .wait()
            .map_err(|e| anyhow!("declaring {offer_key}: {e}"))?
    };

    // The ports the stage would hold on this host, written from the network.
    let node_name = stage.map_or("bridge-export", StageId::name);
    let node = create_node(&cfg, node_name)?;
    let mut inbound = In {
        sinks: Default::default(),
        bells: Default::default(),
        check,
    };
    let (tx, rx) = mpsc::channel::<Incoming>();
    let mut subs = Vec::new();
    if let Some(st) = stage {
        for t in stage_outputs(st) {
            let sink = relay::sink(&node, run, t, OpenMode::OpenOnly)?;
            let name = sink.name().to_string();
            subs.push(net::subscribe(&session, &net::data_key(&name), tx.clone())?);
            subs.push(net::subscribe(
                &session,
                &net::event_key(&name),
                tx.clone(),
            )?);
            inbound.sinks.insert(name, sink);
        }
        let hb = open_heartbeat(&node, run, OpenMode::OpenOnly)?;
        inbound.bells.insert(
            hb.name().to_string(),
            (hb.notifier(st)?, EVENT_HEARTBEAT + st as usize),
        );
        subs.push(net::subscribe(
            &session,
            &net::event_key(hb.name()),
            tx.clone(),
        )?);
        subs.push(net::subscribe(&session, &control::lost(run), tx.clone())?);
        subs.push(net::follow_tokens(
            &session,
            &control::remote_tokens(run, st.name()),
            tx.clone(),
        )?);
    }

    // The other direction on a thread of its own (iceoryx2 ports belong to one thread).
    let stop = Arc::new(AtomicBool::new(false));
    let out_thread = {
        let (session, stop, cfg) = (session.clone(), stop.clone(), cfg.clone());
        let monitor = a.monitor;
        spawn_relay("export-out", move |ready| {
            outbound(
                &session,
                &cfg,
                run,
                stage,
                perfect,
                monitor,
                incarnation,
                &stop,
                ready,
            )
        })?
    };
    // Announced last: a remote bridge that sees this token finds every subscription in place.
    let _token = session
        .liveliness()
        .declare_token(control::host_token(run, incarnation))
        .wait()
        .map_err(|e| anyhow!("declaring this bridge's token: {e}"))?;
    // For the supervisor, which waits for this line before it starts the stages: relayed
    // from the first tick on (to the peers connected by now).
    if a.announce_ready {
        use std::io::Write;
        let mut out = std::io::stdout().lock();
        let _ = writeln!(out, "ready").and_then(|_| out.flush());
    }
    tracing::info!(
        "run {}: relaying over Zenoh{}{} (incarnation {incarnation:016x})",
        run.env_value(),
        stage.map_or(String::new(), |s| format!(
            ", standing in for the remote {} stage",
            s.name()
        )),
        if a.monitor { ", monitor topics" } else { "" }
    );

    let status = inbound_loop(
        &rx,
        &inbound,
        &cfg,
        run,
        stage,
        incarnation,
        Duration::from_secs(a.wait),
        &stop,
        &out_thread,
    );
    stop.store(true, Ordering::Relaxed);
    let out_result = out_thread.join();
    // Tell remote bridges the run is over when it is (not when this incarnation fails: the
    // supervisor starts another one).
    if matches!(status, Ok(0)) {
        let _ = session
            .put(control::end(run), Vec::<u8>::new())
            .attachment(Envelope::new(incarnation, net::JSON_KIND).encode())
            .wait();
    }
    drop(subs);
    let _ = session.close().wait();
    match out_result {
        Ok(Err(e)) => Err(e),
        Err(_) => Err(anyhow!("the relay thread panicked")),
        Ok(Ok(())) => status,
    }
}

/// The direction network -> this host, on the main thread. Returns the exit status.
#[allow(clippy::too_many_arguments)]
fn inbound_loop(
    rx: &mpsc::Receiver<Incoming>,
    inbound: &In,
    cfg: &wire::iox::Config,
    run: RunId,
    stage: Option<StageId>,
    incarnation: u64,
    wait: Duration,
    stop: &AtomicBool,
    out_thread: &std::thread::JoinHandle<Result<()>>,
) -> Result<u8> {
    let mut last_check = Instant::now();
    // The remote bridge this incarnation relays for: the first one seen. Its stage process is
    // the one the supervisor restored; when that bridge goes, so does the stage, whatever
    // other bridge may have connected since (one started again on the remote host runs a
    // fresh stage, which needs a restart and a restore here).
    let mut remote: Option<u64> = None;
    let started = Instant::now();
    let mut latency = Latency::default();
    let status = loop {
        if wire::signals::stop_signal().is_some() || stop.load(Ordering::Relaxed) {
            break Ok(0);
        }
        if out_thread.is_finished() {
            break Ok(0);
        }
        if let Some(st) = stage
            && remote.is_none()
            && started.elapsed() > wait
        {
            eprintln!(
                "no bridge serving the remote {} stage connected within {} s (is `bridge serve ... --stage {}` running on the other host, and can it reach this one?)",
                st.name(),
                wait.as_secs(),
                st.name()
            );
            break Ok(1);
        }
        if last_check.elapsed() > Duration::from_millis(500) {
            last_check = Instant::now();
            if !wire::supervisor_alive(cfg).unwrap_or(true) {
                tracing::info!("run {}: the supervisor is gone", run.env_value());
                break Ok(0);
            }
        }
        let msg = match rx.recv_timeout(Duration::from_millis(100)) {
            Ok(m) => m,
            Err(mpsc::RecvTimeoutError::Timeout) => continue,
            Err(mpsc::RecvTimeoutError::Disconnected) => {
                break Err(anyhow!("the Zenoh session ended"));
            }
        };
        match msg {
            Incoming::Token { key, alive } => {
                let Some(inc) = control::incarnation_of(&key) else {
                    continue;
                };
                if alive {
                    match remote {
                        None => remote = Some(inc),
                        Some(r) if r != inc => tracing::warn!(
                            "another bridge serving the {} stage connected (incarnation {inc:016x}); this one relays for {r:016x}",
                            stage.map_or("?", StageId::name)
                        ),
                        Some(_) => {}
                    }
                } else if remote == Some(inc) {
                    if stop.load(Ordering::Relaxed) {
                        break Ok(0); // the run is over: the remote side left with it
                    }
                    let st = stage.map_or("?", StageId::name);
                    eprintln!("the remote bridge serving the {st} stage is gone");
                    break Ok(1);
                }
            }
            Incoming::Msg {
                key,
                payload,
                attachment,
            } => {
                let env = match Envelope::decode(&key, attachment.as_deref()) {
                    Ok(e) => e,
                    Err(e) => {
                        tracing::error!("rejected: {e}");
                        continue;
                    }
                };
                if env.incarnation != incarnation {
                    tracing::debug!("{key}: for another incarnation, dropped");
                    continue;
                }
                if key == control::lost(run) {
                    let lost: Lost = match serde_json::from_slice(&payload) {
                        Ok(l) => l,
                        Err(e) => {
                            tracing::error!("rejected: {key}: not a lost report: {e}");
                            continue;
                        }
                    };
                    let st = stage.map_or("?", StageId::name);
                    // The stage's own last words, for the supervisor's message.
                    eprintln!("remote {st}: {}", lost.line);
                    eprintln!(
                        "the remote {st} stage ended ({})",
                        lost.code
                            .map_or("killed by a signal".into(), |c| format!("exit status {c}"))
                    );
                    break Ok(match lost.code {
                        Some(c) if c == i32::from(wire::stage::EXIT_DETERMINISTIC) => {
                            wire::stage::EXIT_DETERMINISTIC
                        }
                        _ => 1,
                    });
                }
                match inbound.apply(&key, &env, &payload) {
                    Ok(Applied::Sample(_)) => latency.add(env.sent_ns),
                    Ok(Applied::Event) => {}
                    Err(e) => tracing::error!("rejected: {e}"),
                }
            }
        }
    };
    latency.report("from the remote host (samples)");
    status
}

/// The direction this host -> network: waits on the wake-ups of what it relays, then relays
/// the pending samples and after them the wake-ups.
#[allow(clippy::too_many_arguments)]
fn outbound(
    session: &zenoh::Session,
    cfg: &wire::iox::Config,
    run: RunId,
    stage: Option<StageId>,
    perfect: bool,
    monitor: bool,
    incarnation: u64,
    stop: &AtomicBool,
    ready: mpsc::Sender<Result<()>>,
) -> Result<()> {
    let setup = (|| -> Result<_> {
        let node = create_node(cfg, stage.map_or("bridge-export", StageId::name))?;
        let mut outs = Vec::new();
        let mut events = Vec::new();
        let mut step_index = None;
        if let Some(st) = stage {
            for (t, wakes) in stage_inputs(st, perfect) {
                let p = relay::source(
                    &node,
                    run,
                    t,
                    OpenMode::OpenOnly,
                    ReaderKind::Pipeline,
                    wakes,
                )?;
                let name = p.source.name().to_string();
                if t == Topic::Step {
                    step_index = Some(outs.len());
                }
                outs.push(Out::new(session, p.source, true, false)?);
                if let Some(l) = p.listener {
                    events.push(OutEvent::new(session, &name, l, EVENT_SAMPLE)?);
                }
            }
            let bell = open_doorbell(&node, run, st, OpenMode::OpenOnly)?;
            events.push(OutEvent::new(
                session,
                bell.name(),
                bell.listener()?,
                EVENT_SAMPLE,
            )?);
        }
        let mut info_index = None;
        if monitor {
            for (t, latest) in MONITOR_TOPICS {
                let wakes = t == Topic::Summary;
                let p = relay::source(
                    &node,
                    run,
                    t,
                    OpenMode::OpenOnly,
                    ReaderKind::Monitor,
                    wakes,
                )?;
                let name = p.source.name().to_string();
                if t == Topic::Info {
                    info_index = Some(outs.len());
                }
                outs.push(Out::new(session, p.source, false, latest)?);
                if let Some(l) = p.listener {
                    events.push(OutEvent::new(session, &name, l, EVENT_SAMPLE)?);
                }
            }
        }
        Ok((node, outs, events, step_index, info_index))
    })();
    let Some((_node, outs, events, step_index, info_index)) = report_ready(&ready, setup) else {
        return Ok(());
    };
    let ws = Waiter::new()?;
    let _attached = attach_all(&ws, &events)?;
    // The run's info is sent once by the supervisor: it is relayed again every second for
    // remote monitors that join later.
    let mut info: Option<Vec<u8>> = None;
    let mut info_sent = Instant::now();
    while !stop.load(Ordering::Relaxed) && wire::signals::stop_signal().is_none() {
        ws.wait_any(Duration::from_millis(50))?;
        let fired = fired_events(&events)?;
        let mut shutdown = false;
        for (i, o) in outs.iter().enumerate() {
            if Some(i) == step_index {
                o.relay(incarnation, &mut |b| {
                    let cmd: StepCommand = bytemuck::pod_read_unaligned(&b[..size_of_step()]);
                    if cmd.kind == StepKind::Shutdown as u32 {
                        shutdown = true;
                    }
                })?;
            } else if Some(i) == info_index {
                o.relay(incarnation, &mut |b| info = Some(b.to_vec()))?;
            } else {
                o.relay(incarnation, &mut |_| {})?;
            }
        }
        for (e, f) in events.iter().zip(fired) {
            if f {
                e.relay(incarnation)?;
            }
        }
        if let (Some(b), Some(i)) = (&info, info_index)
            && info_sent.elapsed() > Duration::from_secs(1)
        {
            info_sent = Instant::now();
            let env = Envelope::new(incarnation, relay::kind_of(Topic::Info));
            net::put(&outs[i].publisher, b, &env)?;
        }
        if shutdown {
            tracing::info!("run {}: shut down", run.env_value());
            stop.store(true, Ordering::Relaxed);
        }
    }
    Ok(())
}

fn size_of_step() -> usize {
    core::mem::size_of::<StepCommand>()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_remote_controller_gets_its_commands_before_its_input() {
        let ins = stage_inputs(StageId::Controller, false);
        assert_eq!(
            ins,
            [
                (Topic::Restore, false),
                (Topic::Step, false),
                (Topic::Mixture, true)
            ]
        );
        assert_eq!(
            stage_outputs(StageId::Controller),
            [Topic::Snapshot, Topic::Done, Topic::Controls]
        );
        // The GM-PHD filter reads the truth (perfect) or scans and controls (imperfect).
        let f: Vec<Topic> = stage_inputs(StageId::Filter, false)
            .iter()
            .map(|x| x.0)
            .collect();
        assert!(
            f.contains(&Topic::Scan) && f.contains(&Topic::Controls),
            "{f:?}"
        );
    }
}
