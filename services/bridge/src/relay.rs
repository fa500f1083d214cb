//! The iceoryx2 side: a topic's port read as bytes on the host that writes it ([`Source`]) and
//! written from bytes on the host that reads it ([`Sink`]). The bytes are the payload's own
//! fixed layout with its versioned header, never re-encoded; what arrives from the network is
//! validated like any wire input (type, length, schema version, run, tick, count, dimension,
//! finiteness) and refused with an error naming the topic before anything reaches a reader.

use core::fmt::Debug;
use core::mem::size_of;

use bytemuck::Pod;
use wire::iox::{Listener, Node, ZeroCopySend};
use wire::*;

/// What a payload arriving for a run must satisfy besides its own validation.
#[derive(Debug, Clone, Copy)]
pub struct Check {
    /// The run.
    pub run: RunId,
    /// The largest tick a sample of the run may carry (the run's steps + 1: a snapshot is for
    /// the tick after its own), `None` while unknown.
    pub max_tick: Option<u64>,
}

impl Check {
    fn tick(&self, topic: &str, tick: u64) -> Result<()> {
        match self.max_tick {
            Some(m) if tick > m => Err(WireError::InvalidValue {
                topic: topic.into(),
                what: format!("tick {tick} is beyond the run's last tick {m}"),
            }),
            _ => Ok(()),
        }
    }
}

/// The iceoryx2 type name of `T` (what the envelope carries).
pub fn type_name<T: ZeroCopySend>() -> &'static str {
    // SAFETY: `type_name` is unsafe only for implementors (who promise uniqueness); calling it
    // just reads a static string.
    unsafe { <T as ZeroCopySend>::type_name() }
}

/// A fixed-size payload and its validation.
pub trait Fixed: Pod + ZeroCopySend + Debug + 'static {
    /// Checks a received message (schema, run, tick, codes).
    fn check(&self, topic: &str, c: &Check) -> Result<()>;
}

impl Fixed for StepCommand {
    fn check(&self, topic: &str, c: &Check) -> Result<()> {
        check_step(topic, self, &Expect::any_tick(c.run.0))?;
        c.tick(topic, self.tick)
    }
}

impl Fixed for DoneReport {
    fn check(&self, topic: &str, c: &Check) -> Result<()> {
        check_done(topic, self, &Expect::any_tick(c.run.0))?;
        if self.tick == wire::stage::HELLO {
            return Ok(());
        }
        c.tick(topic, self.tick)
    }
}

impl Fixed for TickSummary {
    fn check(&self, topic: &str, c: &Check) -> Result<()> {
        check_stamp(
            topic,
            self.schema,
            self.run_id,
            self.tick,
            &Expect::any_tick(c.run.0),
        )?;
        c.tick(topic, self.tick)
    }
}

impl Fixed for RunInfo {
    fn check(&self, topic: &str, c: &Check) -> Result<()> {
        check_stamp(
            topic,
            self.schema,
            self.run_id,
            0,
            &Expect::any_tick(c.run.0),
        )?;
        if !self.dt.is_finite() || self.dt <= 0.0 {
            return Err(WireError::InvalidValue {
                topic: topic.into(),
                what: format!("time step {} is not positive", self.dt),
            });
        }
        Ok(())
    }
}

/// A topic read on the host that writes it.
pub trait Source {
    /// The service name.
    fn name(&self) -> &str;
    /// The payload's type name.
    fn kind(&self) -> &'static str;
    /// Hands every pending sample, encoded, to `out` (only the newest when `latest`).
    fn drain(
        &self,
        latest: bool,
        out: &mut dyn FnMut(&[u8]) -> anyhow::Result<()>,
    ) -> anyhow::Result<()>;
}

/// A topic written on the host that reads it.
pub trait Sink {
    /// The service name.
    fn name(&self) -> &str;
    /// The payload's type name.
    fn kind(&self) -> &'static str;
    /// Validates `bytes` and publishes them without waking the readers.
    fn publish(&self, bytes: &[u8], c: &Check) -> Result<()>;
    /// Wakes the readers.
    fn notify(&self) -> Result<()>;
}

struct FixedSource<M: Fixed>(Reader<M, ()>);
struct BulkSource<E: Record>(Reader<[E], Header>);
struct FixedSink<M: Fixed>(Sender<M, ()>);
struct BulkSink<E: Record>(Sender<[E], Header>);

impl<M: Fixed> Source for FixedSource<M> {
    fn name(&self) -> &str {
        self.0.name()
    }
    fn kind(&self) -> &'static str {
        type_name::<M>()
    }
    fn drain(
        &self,
        latest: bool,
        out: &mut dyn FnMut(&[u8]) -> anyhow::Result<()>,
    ) -> anyhow::Result<()> {
        let mut last = None;
        while let Some(m) = self.0.try_recv()? {
            if latest {
                last = Some(m);
            } else {
                out(bytemuck::bytes_of(&m))?;
            }
        }
        if let Some(m) = last {
            out(bytemuck::bytes_of(&m))?;
        }
        Ok(())
    }
}

impl<E: Record> Source for BulkSource<E> {
    fn name(&self) -> &str {
        self.0.name()
    }
    fn kind(&self) -> &'static str {
        type_name::<E>()
    }
    fn drain(
        &self,
        latest: bool,
        out: &mut dyn FnMut(&[u8]) -> anyhow::Result<()>,
    ) -> anyhow::Result<()> {
        let mut buf = Vec::new();
        let encode = |s: &BulkSample<E>, buf: &mut Vec<u8>| {
            buf.clear();
            buf.extend_from_slice(bytemuck::bytes_of(s.user_header()));
            buf.extend_from_slice(bytemuck::cast_slice(s.payload()));
        };
        if latest {
            let mut last = None;
            while let Some(s) = self.0.try_recv_raw()? {
                last = Some(s);
            }
            if let Some(s) = last {
                encode(&s, &mut buf);
                out(&buf)?;
            }
        } else {
            while let Some(s) = self.0.try_recv_raw()? {
                encode(&s, &mut buf);
                out(&buf)?;
            }
        }
        Ok(())
    }
}

fn wrong_length(topic: &str, what: String) -> WireError {
    WireError::InvalidValue {
        topic: topic.into(),
        what,
    }
}

impl<M: Fixed> Sink for FixedSink<M> {
    fn name(&self) -> &str {
        self.0.name()
    }
    fn kind(&self) -> &'static str {
        type_name::<M>()
    }
    fn publish(&self, b: &[u8], c: &Check) -> Result<()> {
        if b.len() != size_of::<M>() {
            return Err(wrong_length(
                self.name(),
                format!(
                    "{} bytes, a {} has {}",
                    b.len(),
                    type_name::<M>(),
                    size_of::<M>()
                ),
            ));
        }
        let m: M = bytemuck::pod_read_unaligned(b);
        m.check(self.name(), c)?;
        self.0.send_quiet(&m).map(|_| ())
    }
    fn notify(&self) -> Result<()> {
        self.0.notify()
    }
}

impl<E: Record> Sink for BulkSink<E> {
    fn name(&self) -> &str {
        self.0.name()
    }
    fn kind(&self) -> &'static str {
        type_name::<E>()
    }
    fn publish(&self, b: &[u8], c: &Check) -> Result<()> {
        let hs = size_of::<Header>();
        if b.len() < hs {
            return Err(wrong_length(
                self.name(),
                format!("{} bytes, shorter than the {hs}-byte header", b.len()),
            ));
        }
        let h: Header = bytemuck::pod_read_unaligned(&b[..hs]);
        let body = &b[hs..];
        let want = (h.count as usize).checked_mul(size_of::<E>());
        if want != Some(body.len()) {
            return Err(wrong_length(
                self.name(),
                format!(
                    "the header counts {} records of {} bytes, the body has {} bytes",
                    h.count,
                    size_of::<E>(),
                    body.len()
                ),
            ));
        }
        let records: Vec<E> = body
            .chunks_exact(size_of::<E>())
            .map(bytemuck::pod_read_unaligned)
            .collect();
        validate(self.name(), &h, &records, &Expect::any_tick(c.run.0))?;
        c.tick(self.name(), h.tick)?;
        self.0.publish_slice_quiet(h, &records).map(|_| ())
    }
    fn notify(&self) -> Result<()> {
        self.0.notify()
    }
}

/// A topic's source and, when asked for, the listener of its wake-up.
pub struct SourcePort {
    /// The reader.
    pub source: Box<dyn Source>,
    /// The wake-up listener.
    pub listener: Option<Listener>,
}

fn fixed_source<M: Fixed>(
    ch: Channel<M, ()>,
    kind: ReaderKind,
    listen: bool,
) -> Result<SourcePort> {
    Ok(SourcePort {
        listener: if listen { Some(ch.listener()?) } else { None },
        source: Box::new(FixedSource(ch.reader(kind)?)),
    })
}

fn bulk_source<E: Record>(
    ch: Channel<[E], Header>,
    kind: ReaderKind,
    listen: bool,
) -> Result<SourcePort> {
    Ok(SourcePort {
        listener: if listen { Some(ch.listener()?) } else { None },
        source: Box::new(BulkSource(ch.reader(kind)?)),
    })
}

/// Opens `topic` of `run` for reading (`kind`: history or not), with its wake-up listener when
/// `listen`.
pub fn source(
    node: &Node,
    run: RunId,
    topic: Topic,
    mode: OpenMode,
    kind: ReaderKind,
    listen: bool,
) -> Result<SourcePort> {
    match topic {
        Topic::Step => fixed_source(
            open_fixed::<StepCommand>(node, run, topic, mode)?,
            kind,
            listen,
        ),
        Topic::Done => fixed_source(
            open_fixed::<DoneReport>(node, run, topic, mode)?,
            kind,
            listen,
        ),
        Topic::Summary => fixed_source(
            open_fixed::<TickSummary>(node, run, topic, mode)?,
            kind,
            listen,
        ),
        Topic::Info => fixed_source(open_fixed::<RunInfo>(node, run, topic, mode)?, kind, listen),
        Topic::Truth | Topic::Estimates => bulk_source(
            open_bulk::<AgentState>(node, run, topic, mode)?,
            kind,
            listen,
        ),
        Topic::Scan | Topic::Targets => bulk_source(
            open_bulk::<Measurement>(node, run, topic, mode)?,
            kind,
            listen,
        ),
        Topic::Mixture => bulk_source(
            open_bulk::<Component>(node, run, topic, mode)?,
            kind,
            listen,
        ),
        Topic::Controls => bulk_source(open_bulk::<Control>(node, run, topic, mode)?, kind, listen),
        Topic::Snapshot | Topic::Restore => {
            bulk_source(open_bulk::<u8>(node, run, topic, mode)?, kind, listen)
        }
    }
}

/// Opens `topic` of `run` for writing (a publisher and its notifier).
pub fn sink(node: &Node, run: RunId, topic: Topic, mode: OpenMode) -> Result<Box<dyn Sink>> {
    fn fixed<M: Fixed + Copy>(ch: Channel<M, ()>) -> Result<Box<dyn Sink>> {
        Ok(Box::new(FixedSink(ch.sender()?)))
    }
    fn bulk<E: Record>(ch: Channel<[E], Header>, initial: usize) -> Result<Box<dyn Sink>> {
        Ok(Box::new(BulkSink(ch.sender(initial)?)))
    }
    match topic {
        Topic::Step => fixed(open_fixed::<StepCommand>(node, run, topic, mode)?),
        Topic::Done => fixed(open_fixed::<DoneReport>(node, run, topic, mode)?),
        Topic::Summary => fixed(open_fixed::<TickSummary>(node, run, topic, mode)?),
        Topic::Info => fixed(open_fixed::<RunInfo>(node, run, topic, mode)?),
        Topic::Truth | Topic::Estimates => {
            bulk(open_bulk::<AgentState>(node, run, topic, mode)?, 64)
        }
        Topic::Scan | Topic::Targets => bulk(open_bulk::<Measurement>(node, run, topic, mode)?, 64),
        Topic::Mixture => bulk(open_bulk::<Component>(node, run, topic, mode)?, 64),
        Topic::Controls => bulk(open_bulk::<Control>(node, run, topic, mode)?, 64),
        Topic::Snapshot | Topic::Restore => bulk(open_bulk::<u8>(node, run, topic, mode)?, 4096),
    }
}

/// The payload type name of `topic` (what its envelope must say).
pub fn kind_of(topic: Topic) -> &'static str {
    match topic {
        Topic::Step => type_name::<StepCommand>(),
        Topic::Done => type_name::<DoneReport>(),
        Topic::Summary => type_name::<TickSummary>(),
        Topic::Info => type_name::<RunInfo>(),
        Topic::Truth | Topic::Estimates => type_name::<AgentState>(),
        Topic::Scan | Topic::Targets => type_name::<Measurement>(),
        Topic::Mixture => type_name::<Component>(),
        Topic::Controls => type_name::<Control>(),
        Topic::Snapshot | Topic::Restore => type_name::<u8>(),
    }
}

/// Drains a listener: the event ids that arrived (a wake-up is [`EVENT_SAMPLE`], a heartbeat
/// [`EVENT_HEARTBEAT`] + stage code; the peer-left and peer-dead events are local to a host).
pub fn drain_events(l: &Listener, name: &str) -> Result<Vec<usize>> {
    let mut ids = Vec::new();
    l.try_wait(|a| ids.push(a.id.as_value()))
        .map_err(|e| WireError::Transfer {
            service: name.into(),
            op: "wait",
            problem: format!("{e:?}"),
        })?;
    Ok(ids)
}
