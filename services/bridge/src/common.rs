//! What both sides share: the stage names, waiting on several listeners, the relay of one
//! direction (sources drained into publishers, then the wake-ups that came with them).

use std::collections::HashMap;
use std::time::Duration;

use anyhow::{Result, anyhow};
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use wire::{EVENT_SAMPLE, StageId, Svc};

use crate::net::{self, Envelope};
use crate::relay::{Check, Sink, Source, drain_events};

/// A stage as named on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum StageName {
    /// The plant.
    Plant,
    /// The sensor.
    Sensor,
    /// The filter.
    Filter,
    /// The controller.
    Controller,
}

impl StageName {
    /// The wire's stage id.
    pub fn id(self) -> StageId {
        match self {
            StageName::Plant => StageId::Plant,
            StageName::Sensor => StageId::Sensor,
            StageName::Filter => StageId::Filter,
            StageName::Controller => StageId::Controller,
        }
    }
}

/// Blocks until one of `listeners` is notified or `timeout` passes (or a signal arrives).
pub fn wait_any(ws: &WaitSet<Svc>, timeout: Duration) -> Result<()> {
    ws.wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, timeout)
        .map(|_| ())
        .map_err(|e| anyhow!("waitset: {e:?}"))
}

/// A waitset that signal handling leaves to the process (wire's handler).
pub fn waitset() -> Result<WaitSet<Svc>> {
    WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Svc>()
        .map_err(|e| anyhow!("waitset: {e:?}"))
}

/// Attaches every event's listener to `ws`; the waitset wakes while the guards live.
pub fn attach_all<'w, 'a>(
    ws: &'w WaitSet<Svc>,
    events: &'a [OutEvent],
) -> Result<Vec<WaitSetGuard<'w, 'a, Svc>>> {
    events
        .iter()
        .map(|e| ws.attach_notification(&e.listener))
        .collect::<std::result::Result<_, _>>()
        .map_err(|e| anyhow!("waitset: {e:?}"))
}

/// One relayed source and its publisher.
pub struct Out {
    /// The reader on this host.
    pub source: Box<dyn Source>,
    /// Its Zenoh publisher.
    pub publisher: zenoh::pubsub::Publisher<'static>,
    /// Relay only the newest pending sample (monitor topics).
    pub latest: bool,
}

/// One relayed wake-up: a listener here, an event publisher there.
pub struct OutEvent {
    /// The iceoryx2 service's name.
    pub service: String,
    /// The listener.
    pub listener: Listener<Svc>,
    /// Its Zenoh publisher (`<service>/event`).
    pub publisher: zenoh::pubsub::Publisher<'static>,
    /// The event id relayed ([`EVENT_SAMPLE`] or a heartbeat's).
    pub id: usize,
}

impl Out {
    /// A relay of `source`.
    pub fn new(
        s: &zenoh::Session,
        source: Box<dyn Source>,
        block: bool,
        latest: bool,
    ) -> Result<Self> {
        let publisher = net::publisher(s, &net::data_key(source.name()), block)?;
        Ok(Self {
            source,
            publisher,
            latest,
        })
    }

    /// Relays every pending sample; `seen(bytes)` looks at each first.
    pub fn relay(&self, incarnation: u64, seen: &mut dyn FnMut(&[u8])) -> Result<usize> {
        let kind = self.source.kind();
        let mut n = 0;
        self.source.drain(self.latest, &mut |b| {
            seen(b);
            n += 1;
            net::put(&self.publisher, b, &Envelope::new(incarnation, kind))
        })?;
        Ok(n)
    }
}

impl OutEvent {
    /// A relay of `listener`'s event `id` on `service`.
    pub fn new(
        s: &zenoh::Session,
        service: &str,
        listener: Listener<Svc>,
        id: usize,
    ) -> Result<Self> {
        Ok(Self {
            service: service.to_string(),
            listener,
            publisher: net::publisher(s, &net::event_key(service), true)?,
            id,
        })
    }

    /// True when the event arrived since the last call (drains the listener).
    pub fn fired(&self) -> Result<bool> {
        Ok(drain_events(&self.listener, &self.service)?.contains(&self.id))
    }

    /// Relays one notification.
    pub fn relay(&self, incarnation: u64) -> Result<()> {
        let env = Envelope::new(incarnation, net::EVENT_KIND);
        net::put(&self.publisher, &(self.id as u64).to_le_bytes(), &env)
    }
}

/// The receiving end of one direction: sinks by service name, and notifiers of event-only
/// services (doorbells, heartbeat) with the event id each relays.
pub struct In {
    /// Topic sinks by service name.
    pub sinks: HashMap<String, Box<dyn Sink>>,
    /// Event-only services: name -> (notifier, event id).
    pub bells: HashMap<String, (iceoryx2::port::notifier::Notifier<Svc>, usize)>,
    /// What every payload must satisfy.
    pub check: Check,
}

/// What one received message was.
#[derive(Debug, PartialEq, Eq)]
pub enum Applied {
    /// A sample published (its service).
    Sample(String),
    /// A wake-up relayed.
    Event,
}

impl In {
    /// Applies one message on `key` whose envelope was accepted: validates and publishes a
    /// sample, or notifies. An error names the key (the topic) and what is wrong; nothing is
    /// published then.
    pub fn apply(&self, key: &str, env: &Envelope, payload: &[u8]) -> Result<Applied> {
        if let Some(service) = key.strip_suffix("/event") {
            if env.kind != net::EVENT_KIND {
                return Err(anyhow!(
                    "{key}: an event with a payload of type {:?}",
                    env.kind
                ));
            }
            let id = <[u8; 8]>::try_from(payload)
                .map(u64::from_le_bytes)
                .map_err(|_| anyhow!("{key}: an event id is 8 bytes, got {}", payload.len()))?;
            if let Some(sink) = self.sinks.get(service) {
                if id != EVENT_SAMPLE as u64 {
                    return Err(anyhow!("{key}: event id {id} is not relayed"));
                }
                sink.notify()?;
                return Ok(Applied::Event);
            }
            if let Some((n, want)) = self.bells.get(service) {
                if id != *want as u64 {
                    return Err(anyhow!("{key}: event id {id} is not relayed (only {want})"));
                }
                n.notify()
                    .map_err(|e| anyhow!("{service}: notify: {e:?}"))?;
                return Ok(Applied::Event);
            }
            return Err(anyhow!("{key}: not an event this bridge relays"));
        }
        let sink = self
            .sinks
            .get(key)
            .ok_or_else(|| anyhow!("{key}: not a topic this bridge relays"))?;
        if env.kind != sink.kind() {
            return Err(anyhow!(
                "{key}: a payload of type {:?}, the topic carries {}",
                env.kind,
                sink.kind()
            ));
        }
        sink.publish(payload, &self.check)?;
        Ok(Applied::Sample(key.to_string()))
    }
}

/// Logs of the bridge, iceoryx2's among them: `RUST_LOG` (default `info`) to stderr, no colour
/// unless a terminal.
pub fn init_logs() {
    use std::io::IsTerminal;
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| {
        tracing_subscriber::EnvFilter::new(wire::logs::default_filter("info,zenoh=error"))
    });
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .with_target(false)
        .try_init();
    wire::iceoryx_logs_to_tracing();
}

/// The relay's latency as the receiving bridge sees it: from the sending bridge taking a sample
/// out of shared memory to this one having published it into shared memory here (by the send
/// time in the envelope: exact on one machine, as good as the clocks' agreement across hosts).
#[derive(Default)]
pub struct Latency {
    samples: rfs::run::summary::LogHistogram,
}

impl Latency {
    /// Counts one message sent at `sent_ns`, handled now.
    pub fn add(&mut self, sent_ns: u64) {
        let now = net::now_ns();
        if sent_ns > 0 && now >= sent_ns {
            self.samples.add((now - sent_ns) as f64 * 1e-6);
        }
    }

    /// Logs the count, median and p99 (microseconds).
    pub fn report(&self, what: &str) {
        if self.samples.is_empty() {
            return;
        }
        tracing::info!(
            "relay latency {what}: {} samples, median {:.0} us, p99 {:.0} us",
            self.samples.len(),
            self.samples.quantile(0.5) * 1e3,
            self.samples.quantile(0.99) * 1e3
        );
    }
}
