//! The pipeline's buffers checked against the scenario before any stage starts: a scenario that
//! cannot fit fails at once, naming the buffer and the size it needs (never after the stages have
//! started, and never retried).

use anyhow::{Result, bail};
use rfs::scenario::Scenario;
use rfs::stages::Capacity;
use wire::{AgentState, Component, Control, MAX_RECORDS, Measurement, Topic};

/// The buffers of scenario `s`: (topic, records a sample, bytes a record).
fn buffers(c: &Capacity) -> [(Topic, usize, usize); 6] {
    [
        (Topic::Truth, c.agents, size_of::<AgentState>()),
        (Topic::Scan, c.measurements, size_of::<Measurement>()),
        (Topic::Mixture, c.components, size_of::<Component>()),
        (Topic::Controls, c.components, size_of::<Control>()),
        (
            Topic::Estimates,
            c.components + c.measurements + c.agents,
            size_of::<AgentState>(),
        ),
        (Topic::Snapshot, c.snapshot_bytes, 1),
    ]
}

/// Free bytes of the file system behind `/dev/shm`, where iceoryx2 keeps its segments.
fn shm_free() -> Option<u64> {
    let path = std::ffi::CString::new("/dev/shm").ok()?;
    let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
    // SAFETY: statvfs(3) fills `st` for a valid NUL-terminated path.
    let r = unsafe { libc::statvfs(path.as_ptr(), &mut st) };
    (r == 0).then(|| st.f_bavail as u64 * st.f_frsize as u64)
}

/// `bytes` in the largest decimal unit that keeps a number of at least 1.
fn mb(bytes: u64) -> String {
    let b = bytes as f64;
    match b {
        b if b >= 1e12 => format!("{:.1} TB", b / 1e12),
        b if b >= 1e9 => format!("{:.1} GB", b / 1e9),
        b => format!("{:.1} MB", b / 1e6),
    }
}

/// Checks that every buffer scenario `s` needs fits the wire's limits and the shared memory of
/// this machine; returns the bounds the buffers are sized with.
pub fn check(s: &Scenario) -> Result<Capacity> {
    let c = Capacity::of(s)?;
    let mut touched = 0u64;
    for (topic, records, size) in buffers(&c) {
        let bytes = (records * size) as u64;
        if records > MAX_RECORDS {
            bail!(
                "scenario {}: the {} buffer would need {records} records ({}) a sample, over the wire's limit of {MAX_RECORDS} records; run it with --in-process, or make it smaller",
                s.name,
                topic.name(),
                mb(bytes)
            );
        }
        // Samples a topic may hold at once: one per reader plus the writer's own.
        let q = topic.qos();
        touched += bytes * (q.max_subscribers as u64 + q.history as u64 + 2);
    }
    if let Some(free) = shm_free()
        && touched > free
    {
        bail!(
            "scenario {}: the pipeline's buffers need up to {} of shared memory and /dev/shm has {} free; run it with --in-process, or free /dev/shm",
            s.name,
            mb(touched),
            mb(free)
        );
    }
    tracing::debug!(?c, shared_memory = touched, "buffer capacities");
    Ok(c)
}
