//! Running a scenario: per-tick records, the digest, the run directory, end-of-run figures.

pub mod closed_loop;
pub mod output_dir;
pub mod record;
pub mod separation;
pub mod summary;
pub mod tables;
pub mod tracking;
pub mod writer;

pub use closed_loop::{
    RunOutcome, TickObserver, run_in_process, run_in_process_as, run_in_process_until,
};
pub use record::{AgentRecord, RunDigest, TickRecord};
pub use writer::RunWriter;
