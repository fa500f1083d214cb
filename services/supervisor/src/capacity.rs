//! What a scenario needs, checked before anything starts: the pipeline's shared-memory buffers
//! ([`check`]), and the memory of a run in one process, of `scans` and of `track`
//! ([`check_in_process`], [`check_scans`], [`check_track`]), all from the same per-tick bounds
//! ([`Capacity`]). A scenario that cannot fit fails at once, naming the key that makes it big
//! and the size it needs (never after the stages have started, and never retried).

use anyhow::{Result, bail};
use rfs::scenario::Scenario;
use rfs::stages::Capacity;
use rfs::stages::capacity::available_memory;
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
            c.components
                .saturating_add(c.measurements)
                .saturating_add(c.agents),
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
fn mb(bytes: f64) -> String {
    match bytes {
        b if b >= 1e12 => format!("{:.1} TB", b / 1e12),
        b if b >= 1e9 => format!("{:.1} GB", b / 1e9),
        b => format!("{:.1} MB", b / 1e6),
    }
}

/// Checks that every buffer scenario `s` needs fits the wire's limits and the shared memory of
/// this machine; returns the bounds the buffers are sized with.
pub fn check(s: &Scenario) -> Result<Capacity> {
    let c = Capacity::of(s)?;
    // Suggest one process only where it fits.
    let instead = || match check_in_process(s) {
        Ok(()) => "run it with --in-process, or make it smaller".to_string(),
        Err(e) => format!("make it smaller (in one process: {e:#})"),
    };
    let mut touched = 0f64;
    for (topic, records, size) in buffers(&c) {
        let bytes = records as f64 * size as f64;
        if records > MAX_RECORDS {
            bail!(
                "scenario {}: the {} buffer would need {records} records ({}) a sample, over the wire's limit of {MAX_RECORDS} records; {}",
                s.name,
                topic.name(),
                mb(bytes),
                instead()
            );
        }
        // Samples a topic may hold at once: one per reader plus the writer's own.
        let q = topic.qos();
        touched += bytes * (q.max_subscribers as f64 + q.history as f64 + 2.0);
    }
    if let Some(free) = shm_free()
        && touched > free as f64
    {
        bail!(
            "scenario {}: the pipeline's buffers need up to {} of shared memory and /dev/shm has {} free; {}, or free /dev/shm",
            s.name,
            mb(touched),
            mb(free as f64),
            instead()
        );
    }
    tracing::debug!(?c, shared_memory = touched, "buffer capacities");
    Ok(c)
}

/// The parts of a process's memory, each with the key that makes it grow.
struct Parts(Vec<(&'static str, String, f64)>);

impl Parts {
    fn total(&self) -> f64 {
        self.0.iter().map(|p| p.2).sum()
    }

    /// Refuses `what` when the parts exceed the memory available, naming the largest part's key.
    fn check(&self, s: &Scenario, what: &str) -> Result<()> {
        let need = self.total();
        let Some(free) = available_memory() else {
            return Ok(());
        };
        if need <= free as f64 {
            return Ok(());
        }
        let (key, part, _) = self
            .0
            .iter()
            .max_by(|a, b| a.2.total_cmp(&b.2))
            .expect("at least one part");
        let human = rfs::run::output_dir::human_bytes;
        bail!(
            "{}: {key}: {what} needs about {} of memory (most of it {part}); this machine has {} available: make it smaller",
            s.file,
            human(need),
            human(free as f64)
        )
    }
}

/// Memory of the stages' per-tick data: a few copies of every buffer (the stages and the record
/// each hold about one).
fn per_tick(s: &Scenario, c: &Capacity) -> Parts {
    let b = buffers(c);
    let bytes = |i: usize| b[i].1 as f64 * b[i].2 as f64;
    let agent_key = if s.spec.initial.random.is_some() {
        "initial.random.count"
    } else {
        "plant.births"
    };
    let component_key = component_key(c);
    Parts(vec![
        (
            agent_key,
            format!("{} agents", c.agents),
            4.0 * (bytes(0) + bytes(4)),
        ),
        (
            "sensor.clutter_rate",
            format!("scans of up to {} measurements", c.measurements),
            4.0 * bytes(1),
        ),
        (
            component_key,
            format!("{} estimated components", c.components),
            4.0 * (bytes(2) + bytes(3)),
        ),
    ])
}

/// The key that makes the estimated components many: the clutter when the scans are mostly
/// clutter (the GM-PHD keeps a component for each measurement), else the filter's cap.
fn component_key(c: &Capacity) -> &'static str {
    if c.measurements > 2 * c.agents.max(1) && c.components > 2 * c.agents.max(1) {
        "sensor.clutter_rate"
    } else {
        "filter.max_components"
    }
}

/// Checks that a run of `s` in this process fits the memory available: the per-tick data and
/// the controller's plan over its horizon (states, gains, the solver's history).
pub fn check_in_process(s: &Scenario) -> Result<()> {
    let c = Capacity::of(s)?;
    let mut parts = per_tick(s, &c);
    let controller = rfs::stages::build::controller(s)?;
    let (t, _, group, _) = controller.plan_shape(c.components, s.spec.steps);
    let (n, nx, nu) = (
        c.components.max(1) as f64,
        s.model.nx() as f64,
        s.model.nu() as f64,
    );
    let d = s.model.position_indices.len() as f64;
    // Per step and component: the plan and its L-BFGS pairs or trial plans, the states, the
    // gains and the cost's derivatives.
    let per_step = 8.0 * n * (24.0 * nu + nx * (group as f64 * nu + 4.0) + d * d * group as f64);
    let key = if component_key(&c) == "sensor.clutter_rate" {
        "sensor.clutter_rate"
    } else {
        "controller.horizon"
    };
    parts.0.push((
        key,
        format!(
            "the controller's plan over {t} steps of {} components",
            c.components
        ),
        t as f64 * per_step + c.snapshot_bytes as f64,
    ));
    parts.check(s, "running it in process")
}

/// Checks that `supervisor scans` of `s` fits: it holds every step's truth and scan.
pub fn check_scans(s: &Scenario) -> Result<()> {
    let c = Capacity::of_estimation(s)?;
    let steps = s.spec.steps as f64 + 1.0;
    let per_step = c.agents as f64 * 8.0 * (s.model.nx() as f64 + 2.0)
        + c.measurements as f64 * 8.0 * s.model.position_indices.len() as f64;
    let mut parts = per_tick(s, &c);
    parts.0.push((
        "steps",
        format!("{} steps of truth and scans", s.spec.steps),
        2.0 * steps * per_step,
    ));
    parts.check(s, "simulating its scans")
}

/// Checks that `supervisor track` of `s` fits, before the scans (a file of `file_bytes`) are
/// read: the records read (at most about the file's size) and the filter's update.
pub fn check_track(s: &Scenario, scans: &std::path::Path) -> Result<()> {
    let c = Capacity::of_estimation(s)?;
    let file_bytes = std::fs::metadata(scans).map_or(0, |m| m.len()) as f64;
    let mut parts = per_tick(s, &c);
    parts.0.push((
        "--scans",
        format!("the records of {}", scans.display()),
        2.0 * file_bytes,
    ));
    parts.check(s, "tracking these scans")
}
