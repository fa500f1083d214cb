//! `bridge serve`: a remote host of a run. It connects to the run's host, learns the run from
//! its offer (or `--run`), creates the run's services in this host's iceoryx2 domain (where it
//! stands in for the supervisor: stages and monitors here take it for theirs), and
//! - with `--stage S`: runs stage S here (from this executable, `bridge stage S`), supervises it
//!   and relays its topics and wake-ups to and from the host's bridge, which stands in for S
//!   there. Each incarnation of the host's bridge gets a fresh stage process (the supervisor
//!   restores it); a stage that ends is reported back, which ends that incarnation;
//! - with `--monitor`: relays the monitor topics in, so `monitor` works here as on the host.
//!
//! Only the topics of what it serves are subscribed to; every payload is checked (envelope,
//! type, run, tick, count, dimension, finiteness) before it is published here.

use std::io::BufRead;
use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, mpsc};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow, bail};
use wire::*;
use zenoh::Wait;

use crate::common::{
    Applied, In, Latency, Out, OutEvent, attach_all, fired_events, report_ready, spawn_relay,
};
use crate::export::{Lost, MONITOR_TOPICS, stage_inputs, stage_outputs};
use crate::net::{self, Envelope, Incoming, NetArgs, control};
use crate::relay::{self, Check};

/// `bridge serve` arguments.
#[derive(clap::Args, Debug, Clone)]
pub struct ServeArgs {
    /// The run (16 hex digits). Default: the only run the connected host offers.
    #[arg(long, value_name = "RUN_ID")]
    pub run: Option<String>,
    /// Run this stage here, stepped by the run's supervisor on the other host.
    #[arg(long, value_name = "STAGE")]
    pub stage: Option<StageId>,
    /// Relay the monitor topics in, for `monitor` on this host.
    #[arg(long)]
    pub monitor: bool,
    /// How long to wait for the run's host (at start, and after its bridge went away), seconds.
    #[arg(long, value_name = "SECS", default_value_t = 60)]
    pub wait: u64,
    #[command(flatten)]
    pub net: NetArgs,
}

/// A run's offer, as its host's bridge answers.
#[derive(Debug, Clone, serde::Deserialize)]
struct Offer {
    run: String,
    name: String,
    scenario: String,
    stage: Option<String>,
    monitor: bool,
}

/// Asks for the offers of `run` (or of every run) until one answers or `wait` passes.
fn find_offer(s: &zenoh::Session, run: Option<RunId>, wait: Duration) -> Result<Offer> {
    let key = run.map_or_else(|| control::ANY_OFFER.to_string(), control::offer);
    let start = Instant::now();
    let mut said = false;
    loop {
        if let Some(sig) = wire::signals::stop_signal() {
            bail!("stopped by {} while waiting for the run's host", sig.name());
        }
        let replies = s
            .get(key.clone())
            .timeout(Duration::from_millis(500))
            .wait()
            .map_err(|e| anyhow!("asking {key}: {e}"))?;
        let mut offers = Vec::new();
        while let Ok(r) = replies.recv() {
            if let Ok(sample) = r.result() {
                let bytes = sample.payload().to_bytes();
                match serde_json::from_slice::<Offer>(&bytes) {
                    Ok(o) => offers.push(o),
                    Err(e) => tracing::error!("{}: not an offer: {e}", sample.key_expr()),
                }
            }
        }
        match offers.len() {
            1 => return Ok(offers.remove(0)),
            0 => {}
            _ => bail!(
                "several runs are offered; pick one with --run ID:\n{}",
                offers
                    .iter()
                    .map(|o| format!("  {}  {}", o.run, o.name))
                    .collect::<Vec<_>>()
                    .join("\n")
            ),
        }
        if start.elapsed() > wait {
            bail!(
                "no run's host answered {key} within {} s (is `supervisor run ... --zenoh` running there, and --connect right?)",
                wait.as_secs()
            );
        }
        if !said {
            said = true;
            tracing::info!("waiting for the run's host to answer {key}");
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The stage process this bridge runs, and what it said last.
struct StageProc {
    child: Child,
    last_line: Arc<Mutex<String>>,
}

fn spawn_stage(st: StageId, scenario: &std::path::Path, run: RunId) -> Result<StageProc> {
    let me = std::path::Path::new("/proc/self/exe");
    let exe = if me.exists() {
        me.to_path_buf()
    } else {
        std::env::current_exe().context("locating the bridge executable")?
    };
    let mut child = Command::new(exe)
        .arg("stage")
        .arg(st.name())
        .arg("--scenario")
        .arg(scenario)
        .arg("--run")
        .arg(run.env_value())
        .env(RUN_ENV, run.env_value())
        .env("IOX2_LOG_LEVEL", "Error")
        .stdin(Stdio::null())
        .stderr(Stdio::piped())
        .process_group(0)
        .spawn()
        .with_context(|| format!("starting the {} stage", st.name()))?;
    let last_line = Arc::new(Mutex::new(String::new()));
    if let Some(err) = child.stderr.take() {
        let last = last_line.clone();
        let name = st.name();
        std::thread::spawn(move || {
            for line in std::io::BufReader::new(err).lines().map_while(|l| l.ok()) {
                eprintln!("[{name}] {line}");
                if let Ok(mut l) = last.lock() {
                    l.clone_from(&line);
                }
            }
        });
    }
    tracing::info!("started the {} stage (pid {})", st.name(), child.id());
    Ok(StageProc { child, last_line })
}

impl StageProc {
    fn kill(mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Stops stage processes of the run left on this host by an earlier bridge (one killed with
/// its stage still running) and removes what dead ones left.
fn clear_leftovers(cfg: &wire::iox::Config, st: StageId) {
    if let Ok(nodes) = list_nodes(cfg) {
        for n in nodes {
            if n.name == st.name()
                && n.health == NodeHealth::Alive
                && let Some(pid) = n.pid
                && pid as u32 != std::process::id()
            {
                tracing::warn!("stopping a leftover {} stage (pid {pid})", st.name());
                // SAFETY: plain kill(2) on a process id taken from the run's node list.
                unsafe {
                    libc::kill(pid, libc::SIGKILL);
                }
            }
        }
    }
    let deadline = Instant::now() + Duration::from_secs(2);
    loop {
        let _ = cleanup_dead_nodes(cfg);
        let left = dead_nodes(cfg).map(|d| d.is_empty()).unwrap_or(true);
        if left || Instant::now() > deadline {
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Runs the remote bridge; returns the process's exit status.
pub fn run(a: ServeArgs) -> Result<u8> {
    let stage = a.stage;
    if stage.is_none() && !a.monitor {
        bail!("nothing to serve: give --stage STAGE and/or --monitor");
    }
    let wait = Duration::from_secs(a.wait);
    let given = a.run.as_deref().map(RunId::parse).transpose()?;
    let session = a.net.open()?;
    // A monitor-only bridge told its run needs nothing from the host to begin: its services
    // exist at once, so monitors here can attach before the run's first tick.
    let offer = match (given, stage) {
        (Some(_), None) => None,
        _ => Some(find_offer(&session, given, wait)?),
    };
    let run = match (&offer, given) {
        (_, Some(r)) => r,
        (Some(o), None) => RunId::parse(&o.run)?,
        (None, None) => unreachable!("an offer is asked for without --run"),
    };
    // Declared before any node of the run: removes the run's files here at the end.
    let _guard = RunGuard::new(run)?;
    let cfg = run.config()?;
    let mut scenario_file = None;
    let mut max_tick = None;
    let mut perfect = false;
    if let (Some(st), Some(o)) = (stage, &offer) {
        if o.stage.as_deref() != Some(st.name()) {
            bail!(
                "run {} ({}) does not run its {} stage remotely (its host relays {}); start it with `supervisor run ... --remote {} --zenoh ...`",
                o.run,
                o.name,
                st.name(),
                o.stage
                    .as_deref()
                    .map_or("no stage".into(), |s| format!("the {s} stage")),
                st.name()
            );
        }
        if a.monitor && !o.monitor {
            bail!("run {} relays no monitor topics", o.run);
        }
        let s = rfs::scenario::Scenario::parse(
            &format!("the scenario offered by run {}", o.run),
            &o.scenario,
            &[],
            Some(o.name.clone()),
        )?;
        perfect = s.is_perfect_information();
        max_tick = Some(s.spec.steps as u64 + 1);
        let dir = std::env::temp_dir().join(format!(
            "rfs-run-{}_{}",
            run.env_value(),
            wire::domain()?.unwrap_or_else(|| "remote".into())
        ));
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        let stem: String = o
            .name
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '_' || c == '-' {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        let f = dir.join(format!("{stem}.toml"));
        std::fs::write(&f, &o.scenario).with_context(|| format!("writing {}", f.display()))?;
        scenario_file = Some((dir, f));
    }
    let _tmp = scenario_file.as_ref().map(|(d, _)| RemoveDir(d.clone()));
    if let Some(st) = stage {
        clear_leftovers(&cfg, st);
    }

    let node = create_node(&cfg, wire::BRIDGE_NODE)?;
    // Every service of the run exists here as long as this bridge lives.
    let _channels = match stage {
        Some(st) => Some((
            RunChannels::open(&node, run, OpenMode::OpenOrCreate)?,
            open_doorbell(&node, run, st, OpenMode::OpenOrCreate)?,
        )),
        None => None,
    };
    let mut inbound = In {
        sinks: Default::default(),
        bells: Default::default(),
        check: Check { run, max_tick },
    };
    let mut stage_keys = std::collections::HashSet::new();
    let (tx, rx) = mpsc::channel::<Incoming>();
    let mut subs = Vec::new();
    if let Some(st) = stage {
        for (t, wakes) in stage_inputs(st, perfect) {
            let sink = relay::sink(&node, run, t, OpenMode::OpenOrCreate)?;
            let name = sink.name().to_string();
            subs.push(net::subscribe(&session, &net::data_key(&name), tx.clone())?);
            stage_keys.insert(net::data_key(&name));
            if wakes {
                subs.push(net::subscribe(
                    &session,
                    &net::event_key(&name),
                    tx.clone(),
                )?);
                stage_keys.insert(net::event_key(&name));
            }
            inbound.sinks.insert(name, sink);
        }
        let bell = open_doorbell(&node, run, st, OpenMode::OpenOrCreate)?;
        let key = net::event_key(bell.name());
        subs.push(net::subscribe(&session, &key, tx.clone())?);
        stage_keys.insert(key);
        inbound
            .bells
            .insert(bell.name().to_string(), (bell.notifier()?, EVENT_SAMPLE));
    }
    if a.monitor {
        for (t, _) in MONITOR_TOPICS {
            let sink = relay::sink(&node, run, t, OpenMode::OpenOrCreate)?;
            let name = sink.name().to_string();
            subs.push(net::subscribe(&session, &net::data_key(&name), tx.clone())?);
            if t == Topic::Summary {
                subs.push(net::subscribe(
                    &session,
                    &net::event_key(&name),
                    tx.clone(),
                )?);
            }
            inbound.sinks.insert(name, sink);
        }
    }
    subs.push(net::subscribe(&session, &control::end(run), tx.clone())?);
    subs.push(net::follow_tokens(
        &session,
        &control::host_tokens(run),
        tx.clone(),
    )?);

    // The incarnation of the host's bridge this stage belongs to (0: none).
    let bound = Arc::new(AtomicU64::new(0));
    let stop = Arc::new(AtomicBool::new(false));
    let out_thread = match stage {
        Some(st) => {
            let (session, cfg, bound, stop) =
                (session.clone(), cfg.clone(), bound.clone(), stop.clone());
            Some(spawn_relay("serve-out", move |ready| {
                outbound(&session, &cfg, run, st, &bound, &stop, ready)
            })?)
        }
        None => None,
    };
    let what = stage.map_or("monitor", StageId::name);
    let my_inc = RunId::unique().0;
    let _token = session
        .liveliness()
        .declare_token(control::remote_token(run, what, my_inc))
        .wait()
        .map_err(|e| anyhow!("declaring this bridge's token: {e}"))?;
    tracing::info!(
        "run {}: serving {} here{}",
        run.env_value(),
        stage.map_or("the monitor topics".into(), |s| format!(
            "the {} stage",
            s.name()
        )),
        if a.monitor && stage.is_some() {
            " and the monitor topics"
        } else {
            ""
        }
    );

    let lost_pub = net::publisher(&session, &control::lost(run), true)?;
    let mut proc_: Option<StageProc> = None;
    let mut hosts: Vec<u64> = Vec::new();
    let mut host_gone_since: Option<Instant> = Some(Instant::now());
    let mut shutdown_relayed = false;
    let mut ended = false;
    let step_key = net::data_key(&run.service_name(Topic::Step));
    let mut latency = Latency::default();
    let status: Result<u8> = loop {
        if let Some(sig) = wire::signals::stop_signal() {
            tracing::info!("stopped by {}", sig.name());
            break Ok(0);
        }
        if let Some(h) = &out_thread
            && h.is_finished()
        {
            break Err(anyhow!("the relay thread ended"));
        }
        // The stage ended: the run is over, or this incarnation is.
        if let Some(p) = proc_.as_mut()
            && let Ok(Some(status)) = p.child.try_wait()
        {
            let line = p.last_line.lock().map(|l| l.clone()).unwrap_or_default();
            proc_ = None;
            if status.success() && (shutdown_relayed || ended) {
                break Ok(0);
            }
            let inc = bound.swap(0, Ordering::Relaxed);
            tracing::warn!("the stage ended ({status}); reporting it to the run's host");
            let lost = Lost {
                code: status.code(),
                line,
            };
            let env = Envelope::new(inc, net::JSON_KIND);
            net::put(&lost_pub, &serde_json::to_vec(&lost)?, &env)?;
        }
        if ended && proc_.is_none() {
            break Ok(0);
        }
        if let Some(t) = host_gone_since
            && t.elapsed() > wait
        {
            break Err(anyhow!(
                "run {}: no bridge of the run's host for {} s",
                run.env_value(),
                wait.as_secs()
            ));
        }
        let msg = match rx.recv_timeout(Duration::from_millis(50)) {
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
                    hosts.push(inc);
                    host_gone_since = None;
                    if let (Some(st), Some((_, f))) = (stage, &scenario_file)
                        && bound.load(Ordering::Relaxed) != inc
                    {
                        // A new incarnation of the host's bridge: a fresh stage process for it.
                        bound.store(0, Ordering::Relaxed);
                        if let Some(p) = proc_.take() {
                            tracing::info!("a new bridge on the run's host: restarting the stage");
                            p.kill();
                        }
                        clear_leftovers(&cfg, st);
                        shutdown_relayed = false;
                        proc_ = Some(spawn_stage(st, f, run)?);
                        bound.store(inc, Ordering::Relaxed);
                    }
                } else {
                    hosts.retain(|h| *h != inc);
                    if hosts.is_empty() {
                        host_gone_since = Some(Instant::now());
                    }
                    if bound.load(Ordering::Relaxed) == inc {
                        bound.store(0, Ordering::Relaxed);
                    }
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
                if key == control::end(run) {
                    tracing::info!("run {}: over", run.env_value());
                    ended = true;
                    if proc_.is_none() {
                        break Ok(0);
                    }
                    continue;
                }
                // The stage's topics come from the incarnation it belongs to, and only then.
                if stage_keys.contains(&key) && env.incarnation != bound.load(Ordering::Relaxed) {
                    tracing::debug!(
                        "{key}: from another incarnation of the host's bridge, dropped"
                    );
                    continue;
                }
                match inbound.apply(&key, &env, &payload) {
                    Ok(Applied::Sample(k)) => {
                        latency.add(env.sent_ns);
                        if k == step_key {
                            let cmd: StepCommand = bytemuck::pod_read_unaligned(&payload);
                            if cmd.kind == StepKind::Shutdown as u32 {
                                shutdown_relayed = true;
                            }
                        }
                    }
                    Ok(Applied::Event) => {}
                    Err(e) => tracing::error!("rejected: {e}"),
                }
            }
        }
    };
    latency.report("from the run's host (samples)");
    stop.store(true, Ordering::Relaxed);
    if let Some(mut p) = proc_.take() {
        // Give a stage told to shut down a moment to leave by itself.
        let t = Instant::now();
        while t.elapsed() < Duration::from_secs(2) {
            if let Ok(Some(_)) = p.child.try_wait() {
                break;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        p.kill();
    }
    if let Some(h) = out_thread {
        let _ = h.join();
    }
    drop(subs);
    let _ = session.close().wait();
    status
}

struct RemoveDir(PathBuf);

impl Drop for RemoveDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The direction this host -> the run's host: the stage's snapshot, done reports and outputs,
/// then their wake-ups and its heartbeat, for the incarnation it belongs to.
fn outbound(
    session: &zenoh::Session,
    cfg: &wire::iox::Config,
    run: RunId,
    st: StageId,
    bound: &AtomicU64,
    stop: &AtomicBool,
    ready: mpsc::Sender<Result<()>>,
) -> Result<()> {
    let setup = (|| -> Result<_> {
        let node = create_node(cfg, wire::BRIDGE_NODE)?;
        let mut outs = Vec::new();
        let mut events = Vec::new();
        for t in stage_outputs(st) {
            // Every output's wake-up is relayed (done's wakes the supervisor).
            let p = relay::source(
                &node,
                run,
                t,
                OpenMode::OpenOnly,
                ReaderKind::Pipeline,
                t != Topic::Snapshot,
            )?;
            let name = p.source.name().to_string();
            outs.push(Out::new(session, p.source, true, false)?);
            if let Some(l) = p.listener {
                events.push(OutEvent::new(session, &name, l, EVENT_SAMPLE)?);
            }
        }
        let hb = open_heartbeat(&node, run, OpenMode::OpenOnly)?;
        let beat = OutEvent::new(
            session,
            hb.name(),
            hb.listener()?,
            EVENT_HEARTBEAT + st as usize,
        )?;
        Ok((node, hb, outs, events, beat))
    })();
    let Some((_node, _hb, outs, events, beat)) = report_ready(&ready, setup) else {
        return Ok(());
    };
    let ws = Waiter::new()?;
    let _attached = attach_all(&ws, &events)?;
    while !stop.load(Ordering::Relaxed) {
        ws.wait_any(Duration::from_millis(20))?;
        let fired = fired_events(&events)?;
        let beat_fired = beat.fired()?;
        let inc = bound.load(Ordering::Relaxed);
        if inc == 0 {
            // Nobody to relay to: what the stage writes meanwhile is dropped.
            for o in &outs {
                o.source.drain(false, &mut |_| Ok(()))?;
            }
            continue;
        }
        for o in &outs {
            o.relay(inc, &mut |_| {})?;
        }
        for (e, f) in events.iter().zip(fired) {
            if f {
                e.relay(inc)?;
            }
        }
        if beat_fired {
            beat.relay(inc)?;
        }
    }
    Ok(())
}
