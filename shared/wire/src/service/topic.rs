//! The topics of a run and their QoS.

use super::*;

/// The topics of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Topic {
    /// supervisor -> stages: [`StepCommand`].
    Step,
    /// stages -> supervisor: [`DoneReport`].
    Done,
    /// plant -> sensor, supervisor: `[AgentState]`.
    Truth,
    /// sensor -> filter: `[Measurement]`.
    Scan,
    /// filter -> controller: `[Component]`.
    Mixture,
    /// controller -> plant: `[Control]`.
    Controls,
    /// supervisor -> monitors: [`TickSummary`].
    Summary,
    /// filter -> supervisor, monitors: the extracted estimates as `[AgentState]` (id = index).
    Estimates,
    /// supervisor -> monitors: the desired target points of the tick as `[Measurement]`.
    Targets,
    /// stages -> supervisor: a stage's state after a tick as bytes (`Header::flags` = stage code,
    /// `Header::tick` = the next tick the state is ready for).
    Snapshot,
    /// supervisor -> stages: a state to restore as bytes (`Header::flags` = stage code).
    Restore,
    /// supervisor -> monitors: [`RunInfo`], once per run.
    Info,
}

/// Quality of service of a topic's publish-subscribe and event services.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// Publishers (and notifiers) at most.
    pub max_publishers: usize,
    /// Subscribers (and listeners) at most.
    pub max_subscribers: usize,
    /// Nodes that may open the service at the same time.
    pub max_nodes: usize,
    /// Samples a subscriber buffers.
    pub buffer: usize,
    /// Samples kept for late joiners.
    pub history: usize,
    /// Samples a subscriber may hold at once.
    pub borrowed: usize,
}

impl Topic {
    /// Every topic, in pipeline order.
    pub const ALL: [Topic; 12] = [
        Topic::Step,
        Topic::Done,
        Topic::Truth,
        Topic::Scan,
        Topic::Mixture,
        Topic::Controls,
        Topic::Summary,
        Topic::Estimates,
        Topic::Targets,
        Topic::Snapshot,
        Topic::Restore,
        Topic::Info,
    ];

    /// The last segment of the service name.
    pub fn name(self) -> &'static str {
        match self {
            Topic::Step => "step",
            Topic::Done => "done",
            Topic::Truth => "truth",
            Topic::Scan => "scan",
            Topic::Mixture => "mixture",
            Topic::Controls => "controls",
            Topic::Summary => "summary",
            Topic::Estimates => "estimates",
            Topic::Targets => "targets",
            Topic::Snapshot => "snapshot",
            Topic::Restore => "restore",
            Topic::Info => "info",
        }
    }

    /// The QoS of the topic (see the module documentation for the reasons). The reader and writer
    /// limits come from the topology ([`crate::topology`]).
    pub const fn qos(self) -> Qos {
        let subs = PROCESSES + MAX_MONITORS + RESTART_SPARE;
        // A window of ticks in flight: a tick's outputs, done reports and snapshots wait in the
        // supervisor's buffers until it collects them; a leftover of an abandoned attempt and
        // the truth announced for the next tick come on top.
        let buffer = match self {
            Topic::Done | Topic::Snapshot => StageId::COUNT * (MAX_WINDOW + 2),
            Topic::Summary => 4,
            Topic::Restore => 2 * StageId::COUNT,
            // A window of steps, and bursts after a restart (restore, then step).
            Topic::Step => MAX_WINDOW + 2 * StageId::COUNT,
            Topic::Targets | Topic::Info => 3,
            _ => MAX_WINDOW + 4,
        };
        Qos {
            // Up a floor, on purpose: the port counts are the topology table's (who writes and
            // reads each topic), so that no process can ask for a QoS the table does not give.
            max_publishers: crate::topology::max_writers(self),
            max_subscribers: crate::topology::max_readers(self),
            max_nodes: subs,
            buffer,
            history: 1,
            borrowed: 2,
        }
    }
}
