//! The supervisor's ports and the start-up barrier (held again after every restart), its counts
//! derived from the topology.

use super::*;

/// The ports of the supervisor.
pub(super) struct SupervisorPorts {
    pub(super) step: Sender<StepCommand, ()>,
    pub(super) done: Receiver<DoneReport, ()>,
    pub(super) truth: Reader<[AgentState], Header>,
    pub(super) mixture: Reader<[Component], Header>,
    pub(super) estimates: Reader<[AgentState], Header>,
    pub(super) controls: Reader<[Control], Header>,
    pub(super) snapshot: Reader<[u8], Header>,
    pub(super) restore: Sender<[u8], Header>,
    pub(super) heartbeat: wire::iox::Listener,
    /// The run's info for monitors, published before the stages start.
    pub(super) info: Sender<RunInfo, ()>,
}

/// What every stage must have connected before a tick is sent (the start-up barrier, held again
/// after every restart): each topic's ports as the topology declares them
/// ([`wire::topology::need`]; topics only monitors read are not waited for), the heartbeat and
/// the stages' doorbells.
pub(super) fn needs<'a>(
    ch: &'a RunChannels,
    bells: &'a [Doorbell],
    perfect: bool,
) -> Vec<(&'a dyn Counted, Need)> {
    let mut v: Vec<(&'a dyn Counted, Need)> = Topic::ALL
        .into_iter()
        .map(|t| (ch.counted(t), wire::topology::need(t, perfect)))
        .filter(|(_, n)| n.subscribers > 0)
        .collect();
    v.push((
        &ch.heartbeat,
        Need {
            notifiers: StageId::COUNT,
            listeners: 1,
            ..Need::default()
        },
    ));
    for b in bells {
        v.push((
            b as &dyn Counted,
            Need {
                notifiers: 1,
                listeners: 1,
                ..Need::default()
            },
        ));
    }
    v
}

impl Sup<'_, '_> {
    pub(super) fn barrier(&mut self) -> Result<Duration, ExchangeFailure> {
        let start = Instant::now();
        let limit = if self.opts.attach {
            Duration::from_secs(3600)
        } else {
            Duration::from_secs(60)
        };
        loop {
            let items = needs(self.ch, self.bells, self.perfect);
            match barrier(self.node, &items, Duration::from_millis(200)) {
                Ok(_) => return Ok(start.elapsed()),
                Err(WireError::BarrierTimeout { missing, .. }) => {
                    let dead: Vec<(StageId, String)> = StageId::ALL
                        .into_iter()
                        .filter_map(|st| self.procs.exited(st).map(|why| (st, why)))
                        .collect();
                    if !dead.is_empty() {
                        return Err(ExchangeFailure::Stages(dead));
                    }
                    if start.elapsed() > limit {
                        return Err(ExchangeFailure::Fatal(anyhow!(
                            "start-up barrier timed out after {:?}: {missing}",
                            start.elapsed()
                        )));
                    }
                    // Dead nodes of an earlier incarnation may hold ports: remove them.
                    let _ = cleanup_dead_nodes(&self.cfg);
                }
                Err(e) => return Err(e.into()),
            }
        }
    }

    /// The start-up barrier plus the "hello" of each (re)started stage: all its ports exist.
    pub(super) fn connect(&mut self, stages: &[StageId]) -> Result<Duration, ExchangeFailure> {
        let start = Instant::now();
        let mut expect = [0u64; StageId::COUNT];
        for st in stages {
            expect[*st as usize] = wire::stage::HELLO;
        }
        // A remote stage's bridge gives up after --remote-wait; its exit is what counts then.
        let remote_wait = self
            .opts
            .remote
            .as_ref()
            .filter(|r| r.stage.is_some())
            .map_or(0, |r| r.wait + 15);
        let limit = if self.opts.attach {
            Duration::from_secs(3600)
        } else {
            Duration::from_secs(60.max(remote_wait))
        };
        self.await_done_for("start of stage", wire::stage::HELLO, expect, limit)?;
        self.barrier()?;
        Ok(start.elapsed())
    }
}
