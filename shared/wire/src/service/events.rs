//! Event-only services: the heartbeat and the stages' doorbells.

use super::*;

/// The heartbeat event service of a run: every stage process notifies
/// [`EVENT_HEARTBEAT`]` + stage code` about every 100 ms from a thread of its own, so the
/// supervisor sees a stopped or frozen process (no heartbeat) apart from a slow tick.
pub struct Heartbeat {
    pub(super) name: String,
    pub(super) event: EventFactory<Svc>,
}

impl Heartbeat {
    /// The service name (`rfs/<run>/heartbeat`).
    pub fn name(&self) -> &str {
        &self.name
    }
    /// A notifier for the heartbeats of `stage`.
    pub fn notifier(&self, stage: crate::payload::StageId) -> Result<Notifier<Svc>> {
        self.event
            .notifier_builder()
            .default_event_id(EventId::new(EVENT_HEARTBEAT + stage as usize))
            .create()
            .map_err(|e| port_error(&self.name, "notifier", e))
    }
    /// A listener for every stage's heartbeats.
    pub fn listener(&self) -> Result<Listener<Svc>> {
        self.event
            .listener_builder()
            .create()
            .map_err(|e| port_error(&self.name, "listener", e))
    }
    /// Listeners and notifiers connected now.
    pub fn counts(&self) -> Counts {
        let ev = self.event.dynamic_config();
        Counts {
            notifiers: ev.number_of_notifiers(),
            listeners: ev.number_of_listeners(),
            ..Counts::default()
        }
    }
}

impl Counted for Heartbeat {
    fn service(&self) -> &str {
        &self.name
    }
    fn counts(&self) -> Counts {
        Heartbeat::counts(self)
    }
}

/// A stage's doorbell: the event service `rfs/<run>/wake/<stage>` the supervisor rings to wake
/// that stage alone. Step commands go to every stage's queue on the step topic, but a tick rings
/// at most its first stage, whose input is out already (the other stages wake on their inputs);
/// restore and shutdown ring every stage.
pub struct Doorbell {
    pub(super) name: String,
    pub(super) event: EventFactory<Svc>,
}

impl Doorbell {
    /// The service name.
    pub fn name(&self) -> &str {
        &self.name
    }
    /// A notifier (the supervisor).
    pub fn notifier(&self) -> Result<Notifier<Svc>> {
        self.event
            .notifier_builder()
            .default_event_id(EventId::new(EVENT_SAMPLE))
            .create()
            .map_err(|e| port_error(&self.name, "notifier", e))
    }
    /// A listener (the stage).
    pub fn listener(&self) -> Result<Listener<Svc>> {
        self.event
            .listener_builder()
            .create()
            .map_err(|e| port_error(&self.name, "listener", e))
    }
}

impl Counted for Doorbell {
    fn service(&self) -> &str {
        &self.name
    }
    fn counts(&self) -> Counts {
        let ev = self.event.dynamic_config();
        Counts {
            notifiers: ev.number_of_notifiers(),
            listeners: ev.number_of_listeners(),
            ..Counts::default()
        }
    }
}

/// Opens (or creates) the doorbell of `stage`.
pub fn open_doorbell(
    node: &Node<Svc>,
    run: RunId,
    stage: crate::payload::StageId,
    mode: OpenMode,
) -> Result<Doorbell> {
    let name = format!("rfs/{:016x}/wake/{}", run.0, stage.name());
    let sname = service_name(&name)?;
    let q = Topic::Step.qos();
    let event = open_event(node, &sname, &name, &q, mode)?;
    Ok(Doorbell { name, event })
}

/// Opens (or creates) the heartbeat event service of a run.
pub fn open_heartbeat(node: &Node<Svc>, run: RunId, mode: OpenMode) -> Result<Heartbeat> {
    let name = format!("rfs/{:016x}/heartbeat", run.0);
    let sname = service_name(&name)?;
    // One notifier per stage (plus spares for restarts): the done topic's QoS.
    let q = Topic::Done.qos();
    let event = open_event(node, &sname, &name, &q, mode)?;
    Ok(Heartbeat { name, event })
}
