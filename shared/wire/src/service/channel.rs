//! A topic's publish-subscribe and event services: the one open function, the typed
//! wrappers, and the mapping of iceoryx2's errors to [`WireError`]s by their variants.

use super::*;

/// Whether a process may create a missing service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OpenMode {
    /// Open the service, creating it if it does not exist (supervisor, stages).
    OpenOrCreate,
    /// Only open an existing service (monitors: never create a ghost run).
    OpenOnly,
}

/// A topic's publish-subscribe service and its paired event service.
pub struct Channel<P: Debug + IceoryxSend + ?Sized + 'static, H: Debug + ZeroCopySend + 'static> {
    pub(super) topic: Topic,
    pub(super) name: String,
    pub(super) pubsub: PubSubFactory<Svc, P, H>,
    pub(super) event: EventFactory<Svc>,
}

/// Subscriber and listener counts of a channel, as its dynamic configuration shows them now.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counts {
    /// Publishers connected.
    pub publishers: usize,
    /// Subscribers connected.
    pub subscribers: usize,
    /// Notifiers connected.
    pub notifiers: usize,
    /// Listeners connected.
    pub listeners: usize,
}

/// Anything whose connected ports can be counted: what the start-up barrier watches.
pub trait Counted {
    /// The service name.
    fn service(&self) -> &str;
    /// The current counts.
    fn counts(&self) -> Counts;
}

impl<P: Debug + IceoryxSend + ?Sized, H: Debug + ZeroCopySend> Counted for Channel<P, H> {
    fn service(&self) -> &str {
        &self.name
    }
    fn counts(&self) -> Counts {
        let ps = self.pubsub.dynamic_config();
        let ev = self.event.dynamic_config();
        Counts {
            publishers: ps.number_of_publishers(),
            subscribers: ps.number_of_subscribers(),
            notifiers: ev.number_of_notifiers(),
            listeners: ev.number_of_listeners(),
        }
    }
}

/// Subscriber flavour: pipeline readers never get history, monitors get the last sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReaderKind {
    /// A stage or the supervisor: no history (a restart never sees stale input as new).
    Pipeline,
    /// A late-joining monitor: the last sample on connection.
    Monitor,
}

impl<P: Debug + IceoryxSend + ?Sized, H: Debug + ZeroCopySend> Channel<P, H> {
    /// The service name (`rfs/<run>/<topic>`).
    pub fn name(&self) -> &str {
        &self.name
    }
    /// The topic.
    pub fn topic(&self) -> Topic {
        self.topic
    }
    /// The underlying iceoryx2 publish-subscribe factory (for anything this crate lacks).
    pub fn pubsub(&self) -> &PubSubFactory<Svc, P, H> {
        &self.pubsub
    }
    /// The underlying iceoryx2 event factory.
    pub fn event(&self) -> &EventFactory<Svc> {
        &self.event
    }

    fn notifier(&self) -> Result<Notifier<Svc>> {
        self.event
            .notifier_builder()
            .default_event_id(EventId::new(EVENT_SAMPLE))
            .create()
            .map_err(|e| port_error(&self.name, "notifier", e))
    }

    /// A subscriber and its wake-up listener.
    pub fn receiver(&self, kind: ReaderKind) -> Result<Receiver<P, H>> {
        let reader = self.reader(kind)?;
        let listener = self.listener()?;
        Ok(Receiver { reader, listener })
    }

    /// A wake-up listener alone (its subscriber made by [`Channel::reader`]).
    pub fn listener(&self) -> Result<Listener<Svc>> {
        self.event
            .listener_builder()
            .create()
            .map_err(|e| port_error(&self.name, "listener", e))
    }

    /// A subscriber without a wake-up listener.
    pub fn reader(&self, kind: ReaderKind) -> Result<Reader<P, H>> {
        let q = self.topic.qos();
        let history = match kind {
            ReaderKind::Pipeline => 0,
            ReaderKind::Monitor => q.history,
        };
        let subscriber = self
            .pubsub
            .subscriber_builder()
            .buffer_size(q.buffer)
            .history_request(history)
            .create()
            .map_err(|e| port_error(&self.name, "subscriber", e))?;
        Ok(Reader {
            name: self.name.clone(),
            subscriber,
        })
    }
}

impl<M: Debug + ZeroCopySend + Copy> Channel<M, ()> {
    /// A publisher and its notifier for a fixed-size topic.
    pub fn sender(&self) -> Result<Sender<M, ()>> {
        let publisher = self
            .pubsub
            .publisher_builder()
            .create()
            .map_err(|e| port_error(&self.name, "publisher", e))?;
        Ok(Sender {
            name: self.name.clone(),
            publisher,
            notifier: self.notifier()?,
            capacity: MAX_RECORDS,
        })
    }
}

impl<E: Record> Channel<[E], Header> {
    /// A publisher and its notifier for a bulk topic, with shared memory pre-sized for
    /// `initial_len` records per sample and power-of-two growth beyond it.
    pub fn sender(&self, initial_len: usize) -> Result<Sender<[E], Header>> {
        let publisher = self
            .pubsub
            .publisher_builder()
            .initial_max_slice_len(initial_len.clamp(1, MAX_RECORDS))
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(|e| port_error(&self.name, "publisher", e))?;
        Ok(Sender {
            name: self.name.clone(),
            publisher,
            notifier: self.notifier()?,
            capacity: MAX_RECORDS,
        })
    }
}

pub(super) fn port_error(service: &str, port: &'static str, e: impl Debug) -> WireError {
    WireError::Port {
        service: service.into(),
        port,
        problem: format!("{e:?}"),
    }
}

pub(super) fn transfer_error(service: &str, op: &'static str, e: impl Debug) -> WireError {
    WireError::Transfer {
        service: service.into(),
        op,
        problem: format!("{e:?}"),
    }
}

pub(super) fn service_name(name: &str) -> Result<ServiceName> {
    ServiceName::new(name).map_err(|e| WireError::Name {
        name: name.into(),
        problem: format!("{e:?}"),
    })
}

pub(super) fn apply_qos<P: Debug + IceoryxSend + ?Sized, H: Debug + ZeroCopySend>(
    b: PubSubBuilder<P, H, Svc>,
    q: &Qos,
) -> PubSubBuilder<P, H, Svc> {
    b.max_publishers(q.max_publishers)
        .max_subscribers(q.max_subscribers)
        .max_nodes(q.max_nodes)
        .subscriber_max_buffer_size(q.buffer)
        .history_size(q.history)
        .subscriber_max_borrowed_samples(q.borrowed)
        .enable_safe_overflow(true)
}

pub(super) fn pubsub_open_error(
    service: &str,
    expected: &str,
    e: PublishSubscribeOpenError,
) -> WireError {
    use PublishSubscribeOpenError as E;
    match e {
        E::IncompatibleTypes
        | E::IncompatibleMessagingPattern
        | E::IncompatibleAttributes
        | E::IncompatibleOverflowBehavior
        | E::DoesNotSupportRequestedMinBufferSize
        | E::DoesNotSupportRequestedMinHistorySize
        | E::DoesNotSupportRequestedMinSubscriberBorrowedSamples
        | E::DoesNotSupportRequestedAmountOfPublishers
        | E::DoesNotSupportRequestedAmountOfSubscribers
        | E::DoesNotSupportRequestedAmountOfNodes
        | E::VersionMismatch => WireError::Incompatible {
            service: service.into(),
            problem: format!("{e:?}; this process expects {expected}"),
        },
        E::DoesNotExist => WireError::Missing {
            service: service.into(),
        },
        other => WireError::Open {
            service: service.into(),
            problem: format!("{other:?}"),
        },
    }
}

pub(super) fn pubsub_error(
    service: &str,
    expected: &str,
    e: PublishSubscribeOpenOrCreateError,
) -> WireError {
    match e {
        PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(e) => {
            pubsub_open_error(service, expected, e)
        }
        other => WireError::Open {
            service: service.into(),
            problem: format!("{other:?}"),
        },
    }
}

pub(super) fn event_open_error(service: &str, e: EventOpenError) -> WireError {
    use EventOpenError as E;
    match e {
        E::IncompatibleMessagingPattern
        | E::IncompatibleAttributes
        | E::IncompatibleDeadline
        | E::IncompatibleNotifierCreatedEvent
        | E::IncompatibleNotifierDroppedEvent
        | E::IncompatibleNotifierDeadEvent
        | E::DoesNotSupportRequestedAmountOfNotifiers
        | E::DoesNotSupportRequestedAmountOfListeners
        | E::DoesNotSupportRequestedMaxEventId
        | E::DoesNotSupportRequestedAmountOfNodes
        | E::VersionMismatch => WireError::Incompatible {
            service: service.into(),
            problem: format!("event service: {e:?}"),
        },
        E::DoesNotExist => WireError::Missing {
            service: service.into(),
        },
        other => WireError::Open {
            service: service.into(),
            problem: format!("event service: {other:?}"),
        },
    }
}

pub(super) fn event_error(service: &str, e: EventOpenOrCreateError) -> WireError {
    match e {
        EventOpenOrCreateError::EventOpenError(e) => event_open_error(service, e),
        other => WireError::Open {
            service: service.into(),
            problem: format!("event service: {other:?}"),
        },
    }
}

pub(super) fn open_event(
    node: &Node<Svc>,
    sname: &ServiceName,
    name: &str,
    q: &Qos,
    mode: OpenMode,
) -> Result<EventFactory<Svc>> {
    let b = node
        .service_builder(sname)
        .event()
        .max_listeners(q.max_subscribers)
        .max_notifiers(q.max_publishers)
        .max_nodes(q.max_nodes)
        .event_id_max_value(EVENT_MAX)
        .notifier_dropped_event(EventId::new(EVENT_PEER_LEFT))
        .notifier_dead_event(EventId::new(EVENT_PEER_DEAD))
        .disable_notifier_created_event()
        .disable_deadline();
    match mode {
        OpenMode::OpenOrCreate => b
            .open_or_create()
            .map_err(|e: EventOpenOrCreateError| event_error(name, e)),
        OpenMode::OpenOnly => b
            .open()
            .map_err(|e: EventOpenError| event_open_error(name, e)),
    }
}

pub(super) fn type_name_of<T: ZeroCopySend>() -> &'static str {
    // SAFETY: `type_name` is unsafe only for implementors (who promise uniqueness); calling it
    // just reads a static string.
    unsafe { <T as ZeroCopySend>::type_name() }
}

/// A topic's service name, parsed, and its QoS: the start every open shares.
fn service_of(run: RunId, topic: Topic) -> Result<(String, ServiceName, Qos)> {
    let name = run.service_name(topic);
    let sname = service_name(&name)?;
    Ok((name, sname, topic.qos()))
}

/// A topic's channel from its opened publish-subscribe result and its event service: the end
/// every open shares. (iceoryx2 builds sized payloads and slices through different impls, so
/// the two opens differ only in the builder call between [`service_of`] and this.)
fn channel_of<P: Debug + IceoryxSend + ?Sized + 'static, H: Debug + ZeroCopySend + 'static>(
    node: &Node<Svc>,
    topic: Topic,
    (name, sname, q): (String, ServiceName, Qos),
    mode: OpenMode,
    pubsub: Result<PubSubFactory<Svc, P, H>>,
) -> Result<Channel<P, H>> {
    let pubsub = pubsub?;
    let event = open_event(node, &sname, &name, &q, mode)?;
    Ok(Channel {
        topic,
        name,
        pubsub,
        event,
    })
}

/// Opens (or creates) the fixed-size topic `topic` carrying `M`, with the topic's QoS and its
/// event service. The typed wrappers ([`open_step`], ...) are what processes call; this generic
/// form exists so a test can play a foreign process with another type, which gets
/// [`WireError::Incompatible`] naming the service.
pub fn open_fixed<M: Debug + ZeroCopySend + 'static>(
    node: &Node<Svc>,
    run: RunId,
    topic: Topic,
    mode: OpenMode,
) -> Result<Channel<M, ()>> {
    let svc = service_of(run, topic)?;
    let (name, expected) = (svc.0.clone(), format!("payload {}", type_name_of::<M>()));
    let b = apply_qos(
        node.service_builder(&svc.1).publish_subscribe::<M>(),
        &svc.2,
    );
    let pubsub = match mode {
        OpenMode::OpenOrCreate => b
            .open_or_create()
            .map_err(|e| pubsub_error(&name, &expected, e)),
        OpenMode::OpenOnly => b.open().map_err(|e| pubsub_open_error(&name, &expected, e)),
    };
    channel_of(node, topic, svc, mode, pubsub)
}

/// Opens (or creates) the bulk topic `topic`: a slice of `E` records behind a [`Header`].
/// See [`open_fixed`].
pub fn open_bulk<E: Record + 'static>(
    node: &Node<Svc>,
    run: RunId,
    topic: Topic,
    mode: OpenMode,
) -> Result<Channel<[E], Header>> {
    let svc = service_of(run, topic)?;
    let name = svc.0.clone();
    let expected = format!(
        "payload [{}] with header {}",
        type_name_of::<E>(),
        type_name_of::<Header>()
    );
    let b = apply_qos(
        node.service_builder(&svc.1)
            .publish_subscribe::<[E]>()
            .user_header::<Header>(),
        &svc.2,
    );
    let pubsub = match mode {
        OpenMode::OpenOrCreate => b
            .open_or_create()
            .map_err(|e| pubsub_error(&name, &expected, e)),
        OpenMode::OpenOnly => b.open().map_err(|e| pubsub_open_error(&name, &expected, e)),
    };
    channel_of(node, topic, svc, mode, pubsub)
}

/// The step topic (supervisor -> stages).
pub type StepChannel = Channel<StepCommand, ()>;
/// The done topic (stages -> supervisor).
pub type DoneChannel = Channel<DoneReport, ()>;
/// The summary topic (supervisor -> monitors).
pub type SummaryChannel = Channel<TickSummary, ()>;
/// The truth topic (plant -> sensor, supervisor).
pub type TruthChannel = Channel<[AgentState], Header>;
/// The scan topic (sensor -> filter).
pub type ScanChannel = Channel<[Measurement], Header>;
/// The mixture topic (filter -> controller).
pub type MixtureChannel = Channel<[Component], Header>;
/// The controls topic (controller -> plant).
pub type ControlsChannel = Channel<[Control], Header>;
/// The estimates topic (filter -> supervisor, monitors).
pub type EstimatesChannel = Channel<[AgentState], Header>;
/// The targets topic (supervisor -> monitors).
pub type TargetsChannel = Channel<[Measurement], Header>;
/// The snapshot and restore topics (bytes).
pub type BlobChannel = Channel<[u8], Header>;
/// The run information topic (supervisor -> monitors).
pub type InfoChannel = Channel<RunInfo, ()>;

/// Opens the step topic.
pub fn open_step(node: &Node<Svc>, run: RunId, mode: OpenMode) -> Result<StepChannel> {
    open_fixed(node, run, Topic::Step, mode)
}
/// Opens the done topic.
pub fn open_done(node: &Node<Svc>, run: RunId, mode: OpenMode) -> Result<DoneChannel> {
    open_fixed(node, run, Topic::Done, mode)
}
/// Opens the summary topic.
pub fn open_summary(node: &Node<Svc>, run: RunId, mode: OpenMode) -> Result<SummaryChannel> {
    open_fixed(node, run, Topic::Summary, mode)
}
/// Opens the truth topic.
pub fn open_truth(node: &Node<Svc>, run: RunId, mode: OpenMode) -> Result<TruthChannel> {
    open_bulk(node, run, Topic::Truth, mode)
}
/// Opens the scan topic.
pub fn open_scan(node: &Node<Svc>, run: RunId, mode: OpenMode) -> Result<ScanChannel> {
    open_bulk(node, run, Topic::Scan, mode)
}
/// Opens the mixture topic.
pub fn open_mixture(node: &Node<Svc>, run: RunId, mode: OpenMode) -> Result<MixtureChannel> {
    open_bulk(node, run, Topic::Mixture, mode)
}
/// Opens the controls topic.
pub fn open_controls(node: &Node<Svc>, run: RunId, mode: OpenMode) -> Result<ControlsChannel> {
    open_bulk(node, run, Topic::Controls, mode)
}

/// Opens the estimates topic.
pub fn open_estimates(node: &Node<Svc>, run: RunId, mode: OpenMode) -> Result<EstimatesChannel> {
    open_bulk(node, run, Topic::Estimates, mode)
}
/// Opens the targets topic.
pub fn open_targets(node: &Node<Svc>, run: RunId, mode: OpenMode) -> Result<TargetsChannel> {
    open_bulk(node, run, Topic::Targets, mode)
}
/// Opens the snapshot topic.
pub fn open_snapshot(node: &Node<Svc>, run: RunId, mode: OpenMode) -> Result<BlobChannel> {
    open_bulk(node, run, Topic::Snapshot, mode)
}
/// Opens the restore topic.
pub fn open_restore(node: &Node<Svc>, run: RunId, mode: OpenMode) -> Result<BlobChannel> {
    open_bulk(node, run, Topic::Restore, mode)
}
/// Opens the run information topic.
pub fn open_info(node: &Node<Svc>, run: RunId, mode: OpenMode) -> Result<InfoChannel> {
    open_fixed(node, run, Topic::Info, mode)
}

/// Every channel of a run, as the supervisor holds them (it creates all services before
/// spawning the stages, so they exist as long as the supervisor lives).
pub struct RunChannels {
    /// step
    pub step: StepChannel,
    /// done
    pub done: DoneChannel,
    /// truth
    pub truth: TruthChannel,
    /// scan
    pub scan: ScanChannel,
    /// mixture
    pub mixture: MixtureChannel,
    /// controls
    pub controls: ControlsChannel,
    /// summary
    pub summary: SummaryChannel,
    /// estimates
    pub estimates: EstimatesChannel,
    /// targets
    pub targets: TargetsChannel,
    /// snapshot
    pub snapshot: BlobChannel,
    /// restore
    pub restore: BlobChannel,
    /// info
    pub info: InfoChannel,
    /// heartbeat (event only)
    pub heartbeat: Heartbeat,
}

impl RunChannels {
    /// The channel of `topic`, for its port counts.
    pub fn counted(&self, topic: Topic) -> &dyn Counted {
        match topic {
            Topic::Step => &self.step,
            Topic::Done => &self.done,
            Topic::Truth => &self.truth,
            Topic::Scan => &self.scan,
            Topic::Mixture => &self.mixture,
            Topic::Controls => &self.controls,
            Topic::Summary => &self.summary,
            Topic::Estimates => &self.estimates,
            Topic::Targets => &self.targets,
            Topic::Snapshot => &self.snapshot,
            Topic::Restore => &self.restore,
            Topic::Info => &self.info,
        }
    }

    /// Opens (or creates) every topic and the heartbeat service.
    pub fn open(node: &Node<Svc>, run: RunId, mode: OpenMode) -> Result<Self> {
        Ok(Self {
            step: open_step(node, run, mode)?,
            done: open_done(node, run, mode)?,
            truth: open_truth(node, run, mode)?,
            scan: open_scan(node, run, mode)?,
            mixture: open_mixture(node, run, mode)?,
            controls: open_controls(node, run, mode)?,
            summary: open_summary(node, run, mode)?,
            estimates: open_estimates(node, run, mode)?,
            targets: open_targets(node, run, mode)?,
            snapshot: open_snapshot(node, run, mode)?,
            restore: open_restore(node, run, mode)?,
            info: open_info(node, run, mode)?,
            heartbeat: open_heartbeat(node, run, mode)?,
        })
    }
}
