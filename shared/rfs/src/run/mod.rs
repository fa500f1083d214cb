//! Running a scenario: per-tick records, the digest, the run directory, end-of-run figures.

pub mod record;
pub mod summary;
pub mod writer;

pub use record::{AgentRecord, RunDigest, TickRecord};
pub use writer::RunWriter;
