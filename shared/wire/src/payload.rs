//! Payload types: `#[repr(C)]`, [`ZeroCopySend`] with versioned type names, bytemuck [`Pod`].
//!
//! Bulk topics (truth, scan, mixture, controls) are iceoryx2 *slice* payloads: a [`Header`] as
//! the iceoryx2 user header and a `[Record]` body of exactly `header.count` records. Small
//! topics (step, done, summary) are fixed-size structs.
//!
//! Every type name ends in `::v<N>`. Changing a layout means a new type name (and a new
//! [`SCHEMA_VERSION`]), so a process built from the old layout gets an "incompatible types"
//! error naming the service instead of misreading bytes. Version 2 added the command sequence
//! number to [`StepCommand`] and [`DoneReport`] (a done answers exactly one command, so answers
//! to an abandoned attempt of a tick are recognised), the scalar outputs of a stage to
//! [`DoneReport`], and [`RunInfo`].

use bytemuck::{Pod, Zeroable};
use iceoryx2::prelude::ZeroCopySend;

/// Schema version written into every header and checked on receive.
pub const SCHEMA_VERSION: u32 = 2;

/// Largest state dimension on the wire (`mean[6]`, `cov[36]`, `x[6]`).
pub const STATE_DIM: usize = 6;
/// Largest measurement dimension on the wire (`z[3]`).
pub const MEAS_DIM: usize = 3;
/// Largest control dimension on the wire (`u[3]`).
pub const CONTROL_DIM: usize = 3;

/// The smallest mixture every deployment must carry; publishers pre-size their shared memory
/// for the scenario and grow by powers of two beyond it (see [`crate::service`]).
pub const MIXTURE_CAPACITY: usize = 4096;

/// Upper bound on the records of one sample on any bulk topic: a sanity limit against a
/// corrupted count (256 Mi records; a snapshot blob's records are bytes). Each sender has its
/// own, smaller capacity sized from the scenario ([`rfs::stages::Capacity`]).
pub const MAX_RECORDS: usize = 1 << 28;

/// Header flag: the mixture is the truth converted to a mixture (perfect-information mode).
pub const FLAG_TRUTH_AS_MIXTURE: u32 = 1 << 0;
/// Header flag: the tick is a redo after a restore (its outputs must equal the first attempt).
pub const FLAG_REDO: u32 = 1 << 1;

/// The common header of every bulk payload (the iceoryx2 user header of slice topics).
///
/// 32 bytes, no padding. `count` is the number of records in the body; `dim` the state,
/// measurement or control dimension used by those records (unused trailing entries are zero).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Pod, Zeroable, ZeroCopySend)]
#[type_name("rfs_swarm::wire::Header::v1")]
pub struct Header {
    /// [`SCHEMA_VERSION`] of the writer.
    pub schema: u32,
    /// Dimension of the records (state, measurement or control).
    pub dim: u32,
    /// Run the sample belongs to.
    pub run_id: u64,
    /// Tick the sample belongs to.
    pub tick: u64,
    /// Number of records in the body.
    pub count: u32,
    /// `FLAG_*` bits.
    pub flags: u32,
}

impl Header {
    /// A header for `count` records of dimension `dim` at `tick` of `run_id`.
    pub fn new(run_id: u64, tick: u64, dim: usize, count: usize) -> Self {
        Self {
            schema: SCHEMA_VERSION,
            dim: u32::try_from(dim).unwrap_or(u32::MAX),
            run_id,
            tick,
            count: u32::try_from(count).unwrap_or(u32::MAX),
            flags: 0,
        }
    }
}

/// One mixture component: weight, mean and row-major covariance.
///
/// For a state dimension `d < 6` the mean uses `mean[..d]` and the covariance the top-left
/// `d x d` block of the 6x6 matrix (`cov[a * 6 + b]`); everything else is zero. 344 bytes.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable, ZeroCopySend)]
#[type_name("rfs_swarm::wire::Component::v1")]
pub struct Component {
    /// Weight (expected number of agents this component stands for).
    pub weight: f64,
    /// Mean, `mean[..dim]` used.
    pub mean: [f64; STATE_DIM],
    /// Covariance as a row-major 6x6 matrix, top-left `dim x dim` block used.
    pub cov: [f64; STATE_DIM * STATE_DIM],
}

/// One measurement `z[..dim]` (position-like, dim <= 3). 24 bytes.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable, ZeroCopySend)]
#[type_name("rfs_swarm::wire::Measurement::v1")]
pub struct Measurement {
    /// Measured values, `z[..dim]` used.
    pub z: [f64; MEAS_DIM],
}

/// One control `u[..dim]` (acceleration-like, dim <= 3), one per mixture component. 24 bytes.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable, ZeroCopySend)]
#[type_name("rfs_swarm::wire::Control::v1")]
pub struct Control {
    /// Control values, `u[..dim]` used.
    pub u: [f64; CONTROL_DIM],
}

/// One agent's true state: id, alive flag, state `x[..dim]` and the control it applied. 80 bytes.
/// On the estimates topic a record is one point estimate (id: its index); a labeled filter's
/// points have `alive = 2` and `u = [label birth step, label index, existence]`
/// (`convert::label_records`).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable, ZeroCopySend)]
#[type_name("rfs_swarm::wire::AgentState::v1")]
pub struct AgentState {
    /// Stable agent id.
    pub id: u32,
    /// 1 when the agent exists at this tick, 0 otherwise.
    pub alive: u32,
    /// State, `x[..dim]` used.
    pub x: [f64; STATE_DIM],
    /// Control applied during the tick, `u[..3]`.
    pub u: [f64; CONTROL_DIM],
}

/// What the supervisor asks the stages to do.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum StepKind {
    /// Compute tick `tick` from the inputs of tick `tick`.
    Step = 0,
    /// Save the stage state after tick `tick` (slot `arg`).
    Snapshot = 1,
    /// Restore the state saved after tick `tick` (slot `arg`).
    Restore = 2,
    /// Finish: release resources and exit 0.
    Shutdown = 3,
}

impl StepKind {
    /// The kind for a wire code, `None` for an unknown code.
    pub fn from_code(code: u32) -> Option<Self> {
        match code {
            0 => Some(Self::Step),
            1 => Some(Self::Snapshot),
            2 => Some(Self::Restore),
            3 => Some(Self::Shutdown),
            _ => None,
        }
    }
}

/// [`DoneReport::flags`]: the plant woke the reader of the next tick's truth.
pub const DONE_WOKE_NEXT: u32 = 1;

/// [`StepCommand::arg`] flag: the plant's done report for this step wakes the supervisor.
pub const STEP_WAKE: u64 = 1 << 63;

/// The supervisor's command to every stage, once per tick. 40 bytes.
///
/// `arg`: for [`StepKind::Step`] and [`StepKind::Restore`] a mask of the stages that must act
/// (`1 << stage code`; no stage bit means every stage), plus [`STEP_WAKE`] on a step whose
/// plant done report must wake the supervisor (the others it collects without a wake-up).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Pod, Zeroable, ZeroCopySend)]
#[type_name("rfs_swarm::wire::StepCommand::v2")]
pub struct StepCommand {
    /// [`SCHEMA_VERSION`].
    pub schema: u32,
    /// A [`StepKind`] code.
    pub kind: u32,
    /// Run id.
    pub run_id: u64,
    /// Tick the command is for.
    pub tick: u64,
    /// Stage mask (Step, Restore), 0 otherwise.
    pub arg: u64,
    /// Sequence number of the command, increasing over the run; echoed by [`DoneReport::seq`].
    pub seq: u64,
}

impl StepCommand {
    /// A command of `kind` for `tick`.
    pub fn new(run_id: u64, tick: u64, kind: StepKind) -> Self {
        Self {
            schema: SCHEMA_VERSION,
            kind: kind as u32,
            run_id,
            tick,
            arg: 0,
            seq: 0,
        }
    }

    /// True when the command's stage mask includes `stage`.
    pub fn targets(&self, stage: StageId) -> bool {
        let mask = self.arg & !STEP_WAKE;
        mask == 0 || mask & (1 << stage as u64) != 0
    }

    /// True when the plant's done report for this step must wake the supervisor.
    pub fn wakes_supervisor(&self) -> bool {
        self.arg & STEP_WAKE != 0
    }
}

/// The stages of one tick, in pipeline order. The numeric value is the stage id on the wire; the
/// lower-case name is the stage on a command line (`supervisor stage plant`, `--remote filter`).
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, clap::ValueEnum)]
pub enum StageId {
    /// Propagates the truth, applies controls.
    Plant = 0,
    /// Turns the truth into a scan.
    Sensor = 1,
    /// The filter (GM-PHD, labeled, or perfect information): scan to mixture and estimates.
    Filter = 2,
    /// Controller: mixture to controls.
    Controller = 3,
}

impl StageId {
    /// All stages in pipeline order.
    pub const ALL: [StageId; 4] = [
        StageId::Plant,
        StageId::Sensor,
        StageId::Filter,
        StageId::Controller,
    ];
    /// Number of stages.
    pub const COUNT: usize = 4;

    /// The stage for a wire code.
    pub fn from_code(code: u32) -> Option<Self> {
        Self::ALL.get(code as usize).copied()
    }
    /// Lower-case name, used for node names ("plant", ...).
    pub fn name(self) -> &'static str {
        match self {
            StageId::Plant => "plant",
            StageId::Sensor => "sensor",
            StageId::Filter => "filter",
            StageId::Controller => "controller",
        }
    }
}

/// Outcome of a stage's work on one command.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DoneStatus {
    /// The command was carried out; outputs for the tick are published.
    Ok = 0,
    /// The command failed; `error_code` says why, the stage keeps its previous state.
    Failed = 1,
}

impl DoneStatus {
    /// The status for a wire code.
    pub fn from_code(code: u32) -> Option<Self> {
        match code {
            0 => Some(Self::Ok),
            1 => Some(Self::Failed),
            _ => None,
        }
    }
}

/// A stage's report that it finished a command, with its scalar outputs. 88 bytes.
///
/// `values` and `iterations` carry the stage's [`StageReport`] (its [`StageReport::encode`]);
/// read them with [`DoneReport::report`]. A stage's hello (tick [`crate::stage::HELLO`]) carries
/// its process id in `values[0]`, for whoever reads the raw samples.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable, ZeroCopySend)]
#[type_name("rfs_swarm::wire::DoneReport::v3")]
pub struct DoneReport {
    /// [`SCHEMA_VERSION`].
    pub schema: u32,
    /// A [`StageId`] code.
    pub stage: u32,
    /// Run id.
    pub run_id: u64,
    /// Tick of the command being answered.
    pub tick: u64,
    /// A [`DoneStatus`] code.
    pub status: u32,
    /// Stage-specific error code (0 when `status` is Ok).
    pub error_code: u32,
    /// Time the stage spent on the command, nanoseconds (monitoring only, never in digests).
    pub latency_ns: u64,
    /// When the stage finished, CLOCK_MONOTONIC nanoseconds (the same clock in every process
    /// of the machine; monitoring only, never in digests).
    pub finished_ns: u64,
    /// [`DONE_WOKE_NEXT`] when the plant woke the reader of the next tick's truth itself (the
    /// next step was granted already); the supervisor then does not.
    pub flags: u32,
    /// Zero (explicit padding).
    pub reserved: u32,
    /// [`StepCommand::seq`] of the command answered.
    pub seq: u64,
    /// Solver iterations (controller), 0 otherwise.
    pub iterations: u64,
    /// Scalar outputs of the stage (see the type documentation).
    pub values: [f64; 4],
}

/// What a stage reports of one tick, by stage: the typed content of a [`DoneReport`]'s `values`
/// and `iterations`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum StageReport {
    /// No values (a failed or unanswered command, a restore).
    #[default]
    Empty,
    /// The plant: the true agents it holds.
    Plant {
        /// Agents.
        agents: u64,
    },
    /// The sensor: the measurements of its scan.
    Sensor {
        /// Measurements published.
        measurements: u64,
    },
    /// The filter.
    Filter {
        /// The expected number of agents (the intensity's integral).
        expected_count: f64,
        /// Components of the posterior mixture.
        components: u64,
        /// The labeled filter's count variance (0 for the GM-PHD and perfect information).
        count_variance: f64,
    },
    /// The controller.
    Controller {
        /// Distance between the estimated and the desired mixture.
        distance: f64,
        /// Control effort `sum_i u_i^T R u_i`.
        effort: f64,
        /// Total cost of the tick's solve (NaN without a solve).
        objective: f64,
        /// Components the safety filter braked.
        braked: u64,
        /// Solver iterations.
        iterations: u64,
    },
}

impl StageReport {
    /// The report as a [`DoneReport`]'s `(values, iterations)`.
    pub fn encode(&self) -> ([f64; 4], u64) {
        match *self {
            Self::Empty => ([0.0; 4], 0),
            Self::Plant { agents } => ([agents as f64, 0.0, 0.0, 0.0], 0),
            Self::Sensor { measurements } => ([measurements as f64, 0.0, 0.0, 0.0], 0),
            Self::Filter {
                expected_count,
                components,
                count_variance,
            } => ([expected_count, components as f64, count_variance, 0.0], 0),
            Self::Controller {
                distance,
                effort,
                objective,
                braked,
                iterations,
            } => ([distance, effort, objective, braked as f64], iterations),
        }
    }

    /// The report of `stage` from a [`DoneReport`]'s `values` and `iterations`.
    pub fn decode(stage: StageId, values: [f64; 4], iterations: u64) -> Self {
        let [a, b, c, d] = values;
        match stage {
            StageId::Plant => Self::Plant { agents: a as u64 },
            StageId::Sensor => Self::Sensor {
                measurements: a as u64,
            },
            StageId::Filter => Self::Filter {
                expected_count: a,
                components: b as u64,
                count_variance: c,
            },
            StageId::Controller => Self::Controller {
                distance: a,
                effort: b,
                objective: c,
                braked: d as u64,
                iterations,
            },
        }
    }
}

impl DoneReport {
    /// The stage's report, or `None` for an unknown stage code.
    pub fn report(&self) -> Option<StageReport> {
        StageId::from_code(self.stage)
            .map(|st| StageReport::decode(st, self.values, self.iterations))
    }

    /// Sets `values` and `iterations` from `report`.
    pub fn set_report(&mut self, report: &StageReport) {
        (self.values, self.iterations) = report.encode();
    }

    /// A report of `stage` for `tick`.
    pub fn new(run_id: u64, tick: u64, stage: StageId, status: DoneStatus) -> Self {
        Self {
            schema: SCHEMA_VERSION,
            stage: stage as u32,
            run_id,
            tick,
            status: status as u32,
            error_code: 0,
            latency_ns: 0,
            finished_ns: 0,
            flags: 0,
            reserved: 0,
            seq: 0,
            iterations: 0,
            values: [0.0; 4],
        }
    }
}

/// The supervisor's per-tick summary for monitors. 112 bytes.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable, ZeroCopySend)]
#[type_name("rfs_swarm::wire::TickSummary::v2")]
pub struct TickSummary {
    /// [`SCHEMA_VERSION`].
    pub schema: u32,
    /// Number of agents alive in the truth.
    pub true_count: u32,
    /// Run id.
    pub run_id: u64,
    /// Tick summarised.
    pub tick: u64,
    /// Number of targets extracted from the mixture.
    pub extracted_count: u32,
    /// Number of mixture components.
    pub components: u32,
    /// Expected number of agents: the mixture's total weight.
    pub expected_count: f64,
    /// OSPA distance between truth and extracted targets.
    pub ospa: f64,
    /// Controller cost of the tick.
    pub cost: f64,
    /// Per-stage latency, nanoseconds, indexed by [`StageId`] code.
    pub stage_latency_ns: [u64; StageId::COUNT],
    /// Supervisor round trip step(k) -> all done(k), nanoseconds.
    pub round_trip_ns: u64,
    /// The closest pair of true agents at the tick, m (NaN with fewer than two).
    pub min_separation: f64,
    /// The closest approach of two true agents during the step after the tick, m (NaN with
    /// fewer than two, and at the last tick).
    pub min_separation_between: f64,
}

/// Bytes of [`RunInfo::name`] and [`RunInfo::scenario`].
pub const INFO_TEXT: usize = 128;

/// What a run is, for monitors: published once by the supervisor (history 1). 312 bytes.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable, ZeroCopySend)]
#[type_name("rfs_swarm::wire::RunInfo::v2")]
pub struct RunInfo {
    /// [`SCHEMA_VERSION`].
    pub schema: u32,
    /// Position dimension of agents, estimates and targets.
    pub positions: u32,
    /// Run id.
    pub run_id: u64,
    /// Last tick of the run (`steps`; ticks are `0..=steps`).
    pub steps: u64,
    /// Time step, s.
    pub dt: f64,
    /// Supervisor process id.
    pub pid: u64,
    /// Scenario name, NUL-padded UTF-8.
    pub name: [u8; INFO_TEXT],
    /// Scenario file, NUL-padded UTF-8 (truncated).
    pub scenario: [u8; INFO_TEXT],
    /// Position indices within the state (first `positions` used).
    pub position_indices: [u32; 4],
}

impl RunInfo {
    /// Writes `text` NUL-padded (truncated to fit) into a text field.
    pub fn text(text: &str) -> [u8; INFO_TEXT] {
        let mut out = [0u8; INFO_TEXT];
        let mut n = text.len().min(INFO_TEXT);
        while !text.is_char_boundary(n) {
            n -= 1;
        }
        out[..n].copy_from_slice(&text.as_bytes()[..n]);
        out
    }
    /// A text field as a string (up to the first NUL).
    pub fn read_text(field: &[u8; INFO_TEXT]) -> String {
        let n = field.iter().position(|&b| b == 0).unwrap_or(INFO_TEXT);
        String::from_utf8_lossy(&field[..n]).into_owned()
    }
}

/// A body record of a bulk topic: knows which of its fields must be finite.
pub trait Record: Pod + ZeroCopySend + core::fmt::Debug {
    /// Allowed range of the header's `dim` for this record type.
    const DIM_RANGE: (u32, u32);
    /// The name of the first non-finite field among the first `dim` used entries, if any.
    fn non_finite_field(&self, dim: usize) -> Option<&'static str>;
}

fn all_finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

impl Record for Component {
    const DIM_RANGE: (u32, u32) = (rfs::mixture::MIN_DIM as u32, STATE_DIM as u32);
    fn non_finite_field(&self, dim: usize) -> Option<&'static str> {
        let d = dim.min(STATE_DIM);
        if !self.weight.is_finite() {
            return Some("weight");
        }
        if !all_finite(&self.mean[..d]) {
            return Some("mean");
        }
        if !(0..d).all(|a| all_finite(&self.cov[a * STATE_DIM..a * STATE_DIM + d])) {
            return Some("cov");
        }
        None
    }
}

impl Record for Measurement {
    const DIM_RANGE: (u32, u32) = (1, MEAS_DIM as u32);
    fn non_finite_field(&self, dim: usize) -> Option<&'static str> {
        (!all_finite(&self.z[..dim.min(MEAS_DIM)])).then_some("z")
    }
}

impl Record for Control {
    const DIM_RANGE: (u32, u32) = (1, CONTROL_DIM as u32);
    fn non_finite_field(&self, dim: usize) -> Option<&'static str> {
        (!all_finite(&self.u[..dim.min(CONTROL_DIM)])).then_some("u")
    }
}

/// Opaque bytes (snapshots and restore blobs); `dim` is 1.
impl Record for u8 {
    const DIM_RANGE: (u32, u32) = (1, 1);
    fn non_finite_field(&self, _dim: usize) -> Option<&'static str> {
        None
    }
}

impl Record for AgentState {
    const DIM_RANGE: (u32, u32) = (1, STATE_DIM as u32);
    fn non_finite_field(&self, dim: usize) -> Option<&'static str> {
        if !all_finite(&self.x[..dim.min(STATE_DIM)]) {
            Some("x")
        } else if !all_finite(&self.u) {
            Some("u")
        } else {
            None
        }
    }
}

/// CLOCK_MONOTONIC now, nanoseconds: comparable between the processes of one machine.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes the timespec it is given; CLOCK_MONOTONIC always exists.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::{align_of, offset_of, size_of};

    #[test]
    fn layouts_are_fixed() {
        assert_eq!(size_of::<Header>(), 32);
        assert_eq!(offset_of!(Header, run_id), 8);
        assert_eq!(offset_of!(Header, tick), 16);
        assert_eq!(offset_of!(Header, count), 24);
        assert_eq!(size_of::<Component>(), 344);
        assert_eq!(offset_of!(Component, mean), 8);
        assert_eq!(offset_of!(Component, cov), 56);
        assert_eq!(size_of::<Measurement>(), 24);
        assert_eq!(size_of::<Control>(), 24);
        assert_eq!(size_of::<AgentState>(), 80);
        assert_eq!(offset_of!(AgentState, x), 8);
        assert_eq!(size_of::<StepCommand>(), 40);
        assert_eq!(size_of::<DoneReport>(), 104);
        assert_eq!(offset_of!(DoneReport, finished_ns), 40);
        assert_eq!(offset_of!(DoneReport, flags), 48);
        assert_eq!(offset_of!(DoneReport, seq), 56);
        assert_eq!(offset_of!(DoneReport, values), 72);
        assert_eq!(size_of::<RunInfo>(), 312);
        assert_eq!(size_of::<TickSummary>(), 112);
        for a in [
            align_of::<Header>(),
            align_of::<Component>(),
            align_of::<AgentState>(),
            align_of::<StepCommand>(),
            align_of::<DoneReport>(),
            align_of::<TickSummary>(),
        ] {
            assert_eq!(a, 8);
        }
        // A full 4096-component mixture: about 1.4 MB.
        assert_eq!(MIXTURE_CAPACITY * size_of::<Component>(), 1_409_024);
    }

    #[test]
    fn type_names_are_versioned() {
        use iceoryx2::prelude::ZeroCopySend;
        // SAFETY: `type_name` is an unsafe trait method only because implementors promise the
        // name is unique; reading it is harmless.
        let names = unsafe {
            [
                Header::type_name(),
                Component::type_name(),
                Measurement::type_name(),
                Control::type_name(),
                AgentState::type_name(),
                StepCommand::type_name(),
                DoneReport::type_name(),
                TickSummary::type_name(),
                RunInfo::type_name(),
            ]
        };
        for n in names {
            let version = n.rsplit("::v").next().unwrap_or("");
            assert!(
                n.starts_with("rfs_swarm::wire::")
                    && !version.is_empty()
                    && version.chars().all(|c| c.is_ascii_digit()),
                "{n}"
            );
        }
    }

    #[test]
    fn enum_codes_round_trip() {
        for k in [
            StepKind::Step,
            StepKind::Snapshot,
            StepKind::Restore,
            StepKind::Shutdown,
        ] {
            assert_eq!(StepKind::from_code(k as u32), Some(k));
        }
        assert_eq!(StepKind::from_code(9), None);
        for s in StageId::ALL {
            assert_eq!(StageId::from_code(s as u32), Some(s));
        }
        assert_eq!(StageId::from_code(4), None);
        assert_eq!(DoneStatus::from_code(2), None);
    }
}
