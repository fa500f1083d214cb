//! The one error type of the `wire` crate.

use std::time::Duration;

use thiserror::Error;

/// Everything that can go wrong on the wire. Every variant names the service (topic) or the
/// operation, so a stage process can print it as is and exit non-zero.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum WireError {
    /// The iceoryx2 configuration (prefix, names) could not be built.
    #[error("iceoryx2 config: {problem}")]
    Config {
        /// What is wrong.
        problem: String,
    },
    /// A name is not a valid iceoryx2 service, node or file name.
    #[error("invalid name {name:?}: {problem}")]
    Name {
        /// The rejected name.
        name: String,
        /// Why it was rejected.
        problem: String,
    },
    /// An iceoryx2 node could not be created, listed or cleaned up.
    #[error("node {node}: {problem}")]
    Node {
        /// Node name, or "*" for a listing over all nodes.
        node: String,
        /// What failed.
        problem: String,
    },
    /// A service exists with another payload type, header type, messaging pattern or QoS
    /// than this process asks for: the two processes were built from different wire versions.
    #[error("service {service}: incompatible with this process ({problem})")]
    Incompatible {
        /// The service name.
        service: String,
        /// The iceoryx2 reason and the type this process expected.
        problem: String,
    },
    /// A service to be opened (never created) does not exist: its run has not started or is
    /// over.
    #[error("service {service}: does not exist")]
    Missing {
        /// The service name.
        service: String,
    },
    /// A service could not be opened or created for another reason.
    #[error("service {service}: cannot open ({problem})")]
    Open {
        /// The service name.
        service: String,
        /// The iceoryx2 reason.
        problem: String,
    },
    /// A publisher, subscriber, notifier or listener could not be created.
    #[error("service {service}: cannot create {port} ({problem})")]
    Port {
        /// The service name.
        service: String,
        /// "publisher", "subscriber", "notifier" or "listener".
        port: &'static str,
        /// The iceoryx2 reason.
        problem: String,
    },
    /// Loan, send, receive, notify or wait failed on a connected port.
    #[error("service {service}: {op} failed ({problem})")]
    Transfer {
        /// The service name.
        service: String,
        /// "loan", "send", "receive", "notify", "wait".
        op: &'static str,
        /// The iceoryx2 reason.
        problem: String,
    },
    /// The payload was written by another schema version.
    #[error("{topic}: schema version {got}, this process speaks {expected}")]
    Schema {
        /// Topic (service) name.
        topic: String,
        /// Version this build writes and reads.
        expected: u32,
        /// Version found in the payload.
        got: u32,
    },
    /// The payload belongs to another run.
    #[error("{topic}: run id {got:#018x}, expected {expected:#018x}")]
    RunMismatch {
        /// Topic (service) name.
        topic: String,
        /// The run this process belongs to.
        expected: u64,
        /// The run id found in the payload.
        got: u64,
    },
    /// The payload is for another tick than the one being processed.
    #[error("{topic}: tick {got}, expected {expected}")]
    TickMismatch {
        /// Topic (service) name.
        topic: String,
        /// The tick being processed.
        expected: u64,
        /// The tick found in the payload.
        got: u64,
    },
    /// The header announces more records than the sample carries or than the topic allows.
    #[error("{topic}: count {count} exceeds the capacity of {capacity}")]
    CountOverCapacity {
        /// Topic (service) name.
        topic: String,
        /// Count found in the header.
        count: u64,
        /// Records actually present (or the topic's maximum).
        capacity: u64,
    },
    /// The header's count and the sample's record count disagree (count smaller than the body).
    #[error("{topic}: header count {count} but the sample carries {len} records")]
    CountMismatch {
        /// Topic (service) name.
        topic: String,
        /// Count found in the header.
        count: u64,
        /// Records in the sample.
        len: u64,
    },
    /// The dimension in the header is outside the topic's allowed range.
    #[error("{topic}: dimension {dim} is outside {min}..={max}")]
    Dimension {
        /// Topic (service) name.
        topic: String,
        /// Dimension found in the header.
        dim: u32,
        /// Smallest allowed.
        min: u32,
        /// Largest allowed.
        max: u32,
    },
    /// A record holds NaN or an infinity.
    #[error("{topic}: record {index}: {field} is not finite")]
    NotFinite {
        /// Topic (service) name.
        topic: String,
        /// Index of the first bad record.
        index: usize,
        /// Field of that record.
        field: &'static str,
    },
    /// A field holds a value outside its domain (negative weight, unknown enum code, ...).
    #[error("{topic}: {what}")]
    InvalidValue {
        /// Topic (service) name.
        topic: String,
        /// What is wrong, with the value.
        what: String,
    },
    /// The mixture in a payload could not be rebuilt as an `rfs::Mixture`.
    #[error("{topic}: {source}")]
    Mixture {
        /// Topic (service) name.
        topic: String,
        /// The `rfs` reason.
        source: rfs::RfsError,
    },
    /// The start-up barrier timed out: the listed services lack subscribers or listeners.
    #[error("start-up barrier timed out after {waited:?}: {missing}")]
    BarrierTimeout {
        /// How long the barrier waited.
        waited: Duration,
        /// For each service not ready: what it has against what it needs.
        missing: String,
    },
    /// A blocking wait ran past its deadline.
    #[error("{what}: nothing arrived within {waited:?}")]
    Timeout {
        /// What was awaited.
        what: String,
        /// How long it waited.
        waited: Duration,
    },
    /// Nodes of this run died (their process is gone without cleaning up).
    #[error("dead nodes in this run: {nodes}")]
    DeadNodes {
        /// Names (or ids) of the dead nodes.
        nodes: String,
    },
    /// A run's resources cannot be removed because nodes are still alive.
    #[error("cannot remove the run's resources: nodes still alive: {nodes}")]
    StillInUse {
        /// Names (or ids) of the alive nodes.
        nodes: String,
    },
    /// SIGINT or SIGTERM arrived while waiting.
    #[error("{what}: interrupted by a signal")]
    Interrupted {
        /// What was being waited for.
        what: String,
    },
    /// A WaitSet could not be created or attached.
    #[error("waitset: {problem}")]
    WaitSet {
        /// The iceoryx2 reason.
        problem: String,
    },
}

impl WireError {
    /// True for the validation errors of a received payload (as opposed to IPC failures).
    pub fn is_validation(&self) -> bool {
        matches!(
            self,
            WireError::Schema { .. }
                | WireError::RunMismatch { .. }
                | WireError::TickMismatch { .. }
                | WireError::CountOverCapacity { .. }
                | WireError::CountMismatch { .. }
                | WireError::Dimension { .. }
                | WireError::NotFinite { .. }
                | WireError::InvalidValue { .. }
                | WireError::Mixture { .. }
        )
    }
}

/// Result alias of the crate.
pub type Result<T> = std::result::Result<T, WireError>;

/// Why a stage's tick, restore or set-up failed.
#[derive(Debug, thiserror::Error)]
pub enum StageError {
    /// The wire: a port, a transfer, an input that failed validation (names the topic).
    #[error(transparent)]
    Wire(#[from] WireError),
    /// The algorithm or the scenario.
    #[error(transparent)]
    Rfs(#[from] rfs::RfsError),
    /// The stage was asked for a port its topology does not give it.
    #[error("the {stage} stage has no {dir} `{topic}` in this run's topology")]
    NoPort {
        /// The stage.
        stage: &'static str,
        /// The topic.
        topic: &'static str,
        /// "input" or "output".
        dir: &'static str,
    },
    /// Inputs that do not fit together or a state that does not fit the command.
    #[error("{0}")]
    Mismatch(String),
}

/// Results of stage logic.
pub type StageResult<T> = std::result::Result<T, StageError>;
