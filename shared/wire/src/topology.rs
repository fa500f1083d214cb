//! The pipeline's topology, declared once: who writes each topic, who reads it, who is woken by
//! it, and under which information mode. Everything else is derived from [`ROUTES`]:
//! - the start-up barrier's port counts ([`need`]),
//! - the QoS reader and writer limits ([`max_readers`], [`max_writers`]),
//! - which stages a tick steps ([`stepped`]) and which one begins it ([`first_stage`]),
//! - each stage's inputs and their wake-ups ([`inputs`]), its outputs ([`outputs`]) and whom it
//!   wakes when its tick is done ([`wakes_readers`]), and the stage that ends the chain
//!   ([`chain_end`]).
//!
//! Adding a topic is one [`Route`] here plus its payload in [`crate::payload`]; adding a stage is
//! one [`StageId`] and the routes it writes and reads.
//!
//! # One tick
//! ```text
//!            Step(k) ──► doorbell of the first stage (and of the plant at k = 0)
//! plant ──truth(k)──► sensor ──scan(k)──► filter ──mixture(k)──► controller ──controls(k)──► plant
//!   (GM-PHD)                    ▲ controls(k-1)                                   │ truth(k+1)
//!   (perfect)  plant ──truth(k)──► filter                                          ▼
//! every stage ──done(k), snapshot──► supervisor ◄── truth, mixture, estimates, controls
//! ```

use crate::payload::StageId;
use crate::service::{MAX_MONITORS, PROCESSES, RESTART_SPARE, Topic};
use crate::sync::Need;

/// A process taking part in a topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Party {
    /// The supervisor (steps the loop, records the run).
    Supervisor,
    /// One stage.
    Stage(StageId),
    /// Every stage.
    Stages,
    /// Up to [`MAX_MONITORS`] monitors, attached at any time; never waited for.
    Monitors,
}

/// Under which information mode a read happens.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Both.
    Always,
    /// Perfect information: the filter reads the truth, the sensor is not stepped.
    Perfect,
    /// Imperfect information: the sensor scans the truth, the GM-PHD filter reads the scans.
    Imperfect,
}

impl Mode {
    fn holds(self, perfect: bool) -> bool {
        match self {
            Mode::Always => true,
            Mode::Perfect => perfect,
            Mode::Imperfect => !perfect,
        }
    }
}

/// One reader of a topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Read {
    /// Who reads.
    pub by: Party,
    /// True when the topic's sample of the tick wakes the reader (it listens to its event);
    /// otherwise it reads the sample without a wake-up, because something it waits for comes
    /// later in the tick.
    pub wakes: bool,
    /// The tick read, counted back from the tick being worked on (the filter reads the
    /// controls of the tick before).
    pub lag: u64,
    /// Under which information mode.
    pub mode: Mode,
}

const fn reads(by: Party, wakes: bool, mode: Mode) -> Read {
    Read {
        by,
        wakes,
        lag: 0,
        mode,
    }
}

/// One topic: its writers and readers.
#[derive(Debug, Clone, Copy)]
pub struct Route {
    /// The topic.
    pub topic: Topic,
    /// Who publishes it.
    pub writer: Party,
    /// Who reads it.
    pub readers: &'static [Read],
}

use Mode::{Always, Imperfect, Perfect};
use Party::{Monitors, Stages, Supervisor};
const PLANT: Party = Party::Stage(StageId::Plant);
const SENSOR: Party = Party::Stage(StageId::Sensor);
const FILTER: Party = Party::Stage(StageId::Filter);
const CONTROLLER: Party = Party::Stage(StageId::Controller);

/// The topology of a run. Control topics: `step` is read without a wake-up (the supervisor rings
/// a stage's doorbell when it must wake), `done` wakes the supervisor. Data topics: each stage
/// is woken by the last input of its tick and reads the earlier ones without a wake-up.
pub const ROUTES: &[Route] = &[
    Route {
        topic: Topic::Step,
        writer: Supervisor,
        readers: &[reads(Stages, false, Always)],
    },
    Route {
        topic: Topic::Done,
        writer: Stages,
        readers: &[reads(Supervisor, true, Always)],
    },
    Route {
        topic: Topic::Truth,
        writer: PLANT,
        readers: &[
            reads(SENSOR, true, Imperfect),
            reads(FILTER, true, Perfect),
            reads(Supervisor, false, Always),
            reads(Monitors, false, Always),
        ],
    },
    Route {
        topic: Topic::Scan,
        writer: SENSOR,
        readers: &[reads(FILTER, true, Imperfect)],
    },
    Route {
        topic: Topic::Mixture,
        writer: FILTER,
        readers: &[
            reads(CONTROLLER, true, Always),
            // The plant reads the mixture of its tick when the controls wake it.
            reads(PLANT, false, Always),
            reads(Supervisor, false, Always),
        ],
    },
    Route {
        topic: Topic::Estimates,
        writer: FILTER,
        readers: &[
            reads(Supervisor, false, Always),
            reads(Monitors, false, Always),
        ],
    },
    Route {
        topic: Topic::Controls,
        writer: CONTROLLER,
        readers: &[
            reads(PLANT, true, Always),
            // The GM-PHD filter predicts with the controls of the tick before.
            Read {
                by: FILTER,
                wakes: false,
                lag: 1,
                mode: Imperfect,
            },
            reads(Supervisor, false, Always),
        ],
    },
    Route {
        topic: Topic::Snapshot,
        writer: Stages,
        readers: &[reads(Supervisor, false, Always)],
    },
    Route {
        topic: Topic::Restore,
        writer: Supervisor,
        readers: &[reads(Stages, false, Always)],
    },
    Route {
        topic: Topic::Summary,
        writer: Supervisor,
        readers: &[reads(Monitors, false, Always)],
    },
    Route {
        topic: Topic::Targets,
        writer: Supervisor,
        readers: &[reads(Monitors, false, Always)],
    },
    Route {
        topic: Topic::Info,
        writer: Supervisor,
        readers: &[reads(Monitors, false, Always)],
    },
];

/// The route of `topic`.
pub const fn route(topic: Topic) -> &'static Route {
    let mut i = 0;
    while i < ROUTES.len() {
        if ROUTES[i].topic as u8 == topic as u8 {
            return &ROUTES[i];
        }
        i += 1;
    }
    panic!("a topic without a route (checked by a test)")
}

impl Party {
    /// True when `stage` is (one of) this party.
    pub fn includes(self, stage: StageId) -> bool {
        match self {
            Party::Stage(s) => s == stage,
            Stages => true,
            Supervisor | Monitors => false,
        }
    }

    /// How many processes this party is, at most.
    const fn processes(self) -> usize {
        match self {
            Supervisor | Party::Stage(_) => 1,
            Stages => StageId::COUNT,
            Monitors => MAX_MONITORS,
        }
    }
}

/// Publishers a topic allows: its writers, plus ports of restarted processes that may coexist
/// with their dead predecessors until those are cleaned up.
pub const fn max_writers(topic: Topic) -> usize {
    route(topic).writer.processes() + RESTART_SPARE
}

/// Subscribers a topic allows: every process that may read it (a stage counted once even if it
/// reads under both modes), plus the restart spares. Topics no monitor reads allow no monitor,
/// so a snapshot of megabytes or a stage's input is never held up by one.
pub const fn max_readers(topic: Topic) -> usize {
    let r = route(topic).readers;
    let mut seen = [false; StageId::COUNT];
    let (mut n, mut i) = (0, 0);
    while i < r.len() {
        match r[i].by {
            Party::Stage(s) => {
                if !seen[s as usize] {
                    seen[s as usize] = true;
                    n += 1;
                }
            }
            // Only monitor topics: every pipeline process may hold a port there too.
            Monitors => return PROCESSES + MAX_MONITORS + RESTART_SPARE,
            p => n += p.processes(),
        }
        i += 1;
    }
    n + RESTART_SPARE
}

/// The readers of `topic` under the information mode `perfect`.
fn readers(topic: Topic, perfect: bool) -> impl Iterator<Item = &'static Read> {
    route(topic)
        .readers
        .iter()
        .filter(move |r| r.mode.holds(perfect))
}

/// What the start-up barrier waits for on `topic`: every writer, and every reader of the mode
/// with its listener if the topic wakes it (monitors are never waited for).
pub fn need(topic: Topic, perfect: bool) -> Need {
    let rt = route(topic);
    let writers = rt.writer.processes();
    let wakes_any = readers(topic, perfect).any(|r| r.wakes && r.by != Monitors);
    let mut n = Need {
        publishers: writers,
        notifiers: if wakes_any { writers } else { 0 },
        ..Need::default()
    };
    for r in readers(topic, perfect).filter(|r| r.by != Monitors) {
        let k = r.by.processes();
        n.subscribers += k;
        if r.wakes {
            n.listeners += k;
        }
    }
    n
}

/// The topics `stage` reads under the mode, with how it reads them.
pub fn inputs(stage: StageId, perfect: bool) -> impl Iterator<Item = (Topic, &'static Read)> {
    ROUTES.iter().flat_map(move |rt| {
        rt.readers
            .iter()
            .filter(move |r| r.mode.holds(perfect) && r.by.includes(stage))
            .map(move |r| (rt.topic, r))
    })
}

/// The data topics `stage` writes (not the control topics every stage writes: done, snapshot).
pub fn outputs(stage: StageId) -> impl Iterator<Item = Topic> {
    ROUTES
        .iter()
        .filter(move |rt| rt.writer == Party::Stage(stage))
        .map(|rt| rt.topic)
}

/// True when a stage reader of `topic` is woken by it under the mode: its writer notifies once
/// its tick is done.
pub fn wakes_readers(topic: Topic, perfect: bool) -> bool {
    readers(topic, perfect).any(|r| r.wakes && matches!(r.by, Party::Stage(_) | Stages))
}

/// True when a tick steps `stage` under the mode: something of the tick wakes it.
pub fn is_stepped(stage: StageId, perfect: bool) -> bool {
    inputs(stage, perfect).any(|(t, r)| r.wakes && t != Topic::Step)
}

/// The stages a tick steps under the mode (the sensor is not stepped under perfect information:
/// nothing reads its scans; it stays connected, watched and restarted like the others).
pub fn stepped(perfect: bool) -> impl Iterator<Item = StageId> {
    StageId::ALL
        .into_iter()
        .filter(move |s| is_stepped(*s, perfect))
}

/// The stage that begins a tick: the one the truth wakes.
pub fn first_stage(perfect: bool) -> StageId {
    StageId::ALL
        .into_iter()
        .find(|s| inputs(*s, perfect).any(|(t, r)| t == Topic::Truth && r.wakes))
        .expect("the truth wakes a stage in both modes (checked by a test)")
}

/// The stage that ends a tick's chain: the writer of the truth, which it announces for the next
/// tick. Its done report goes to the supervisor; it wakes the first stage of the next tick only
/// when that tick is granted already.
pub fn chain_end() -> StageId {
    match route(Topic::Truth).writer {
        Party::Stage(s) => s,
        _ => unreachable!("the truth is written by a stage"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_topic_has_one_route() {
        for t in Topic::ALL {
            assert_eq!(ROUTES.iter().filter(|r| r.topic == t).count(), 1, "{t:?}");
        }
        assert_eq!(ROUTES.len(), Topic::ALL.len());
    }

    #[test]
    fn the_chain_of_a_tick() {
        assert_eq!(first_stage(true), StageId::Filter);
        assert_eq!(first_stage(false), StageId::Sensor);
        assert_eq!(chain_end(), StageId::Plant);
        let perfect: Vec<_> = stepped(true).collect();
        assert_eq!(
            perfect,
            [StageId::Plant, StageId::Filter, StageId::Controller]
        );
        assert_eq!(stepped(false).count(), StageId::COUNT);
        // Every stepped stage is woken by exactly one input.
        for perfect in [true, false] {
            for s in stepped(perfect) {
                let woken: Vec<_> = inputs(s, perfect).filter(|(_, r)| r.wakes).collect();
                assert_eq!(woken.len(), 1, "{s:?} perfect={perfect}: {woken:?}");
            }
        }
        assert!(wakes_readers(Topic::Mixture, true));
        assert!(!wakes_readers(Topic::Estimates, false));
        assert!(!wakes_readers(Topic::Scan, true));
    }

    #[test]
    fn the_barrier_counts() {
        let n = need(Topic::Controls, false);
        assert_eq!((n.publishers, n.subscribers, n.listeners), (1, 3, 1));
        let n = need(Topic::Controls, true);
        assert_eq!((n.publishers, n.subscribers, n.listeners), (1, 2, 1));
        let n = need(Topic::Done, true);
        assert_eq!(
            (n.publishers, n.notifiers, n.subscribers),
            (StageId::COUNT, StageId::COUNT, 1)
        );
        let n = need(Topic::Truth, true);
        assert_eq!((n.subscribers, n.listeners), (2, 1));
        let n = need(Topic::Snapshot, true);
        assert_eq!(
            (n.publishers, n.notifiers, n.subscribers),
            (StageId::COUNT, 0, 1)
        );
    }

    #[test]
    fn qos_limits() {
        assert_eq!(max_readers(Topic::Snapshot), 1 + RESTART_SPARE);
        assert_eq!(max_readers(Topic::Restore), StageId::COUNT + RESTART_SPARE);
        assert_eq!(max_readers(Topic::Mixture), 3 + RESTART_SPARE);
        assert_eq!(
            max_readers(Topic::Truth),
            PROCESSES + MAX_MONITORS + RESTART_SPARE
        );
        assert_eq!(max_writers(Topic::Done), StageId::COUNT + RESTART_SPARE);
        assert_eq!(max_writers(Topic::Truth), 1 + RESTART_SPARE);
    }
}
