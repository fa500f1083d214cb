//! What both sides share: the stage names, waiting on several listeners, the relay of one
//! direction (sources drained into publishers, then the wake-ups that came with them).

use std::collections::HashMap;
use std::sync::mpsc;
use std::thread::JoinHandle;

use anyhow::{Context, Result, anyhow};
use wire::iox::{Listener, Notifier};
use wire::{Attached, EVENT_SAMPLE, Waiter};

use crate::net::{self, Envelope};
use crate::relay::{Check, Sink, Source, drain_events};

/// Starts the relay thread `name`, running `body(ready)`, and waits until it says on `ready` that
/// its set-up is done or failed ([`report_ready`]): the set-up's error, or the thread's own when it
/// ends before saying either, is this call's.
pub fn spawn_relay<F>(name: &str, body: F) -> Result<JoinHandle<Result<()>>>
where
    F: FnOnce(mpsc::Sender<Result<()>>) -> Result<()> + Send + 'static,
{
    let (ready_tx, ready_rx) = mpsc::channel();
    let h = std::thread::Builder::new()
        .name(name.into())
        .spawn(move || body(ready_tx))
        .context("starting the relay thread")?;
    match ready_rx.recv() {
        Ok(Ok(())) => Ok(h),
        Ok(Err(e)) => Err(e),
        Err(_) => Err(match h.join() {
            Ok(Err(e)) => e,
            _ => anyhow!("the relay thread ended during set-up"),
        }),
    }
}

/// Tells the caller of [`spawn_relay`] how the relay thread's set-up went: its values, or `None`
/// once its error is passed on (the thread then ends).
pub fn report_ready<T>(ready: &mpsc::Sender<Result<()>>, setup: Result<T>) -> Option<T> {
    match setup {
        Ok(v) => {
            let _ = ready.send(Ok(()));
            Some(v)
        }
        Err(e) => {
            let _ = ready.send(Err(e));
            None
        }
    }
}

/// Which of `events` arrived since the last call, in order (drains their listeners).
pub fn fired_events(events: &[OutEvent]) -> Result<Vec<bool>> {
    events.iter().map(OutEvent::fired).collect()
}

/// Attaches every event's listener to `waiter`; it wakes on them while the attachments live.
pub fn attach_all<'w, 'a>(
    waiter: &'w Waiter,
    events: &'a [OutEvent],
) -> Result<Vec<Attached<'w, 'a>>> {
    events
        .iter()
        .map(|e| waiter.attach(&e.listener, &e.service).map_err(Into::into))
        .collect()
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
    pub listener: Listener,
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
    pub fn new(s: &zenoh::Session, service: &str, listener: Listener, id: usize) -> Result<Self> {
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
    pub bells: HashMap<String, (Notifier, usize)>,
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
