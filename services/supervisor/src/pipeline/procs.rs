//! The stage processes: spawning them (from this very executable), forwarding their stderr,
//! signals, kills and reaping.

use super::*;

/// Children are killed and reaped when this drops (error paths, signals, panics).
pub(super) struct Procs {
    /// The supervisor's own executable, which runs the stages (`supervisor stage NAME`).
    pub(super) exe: PathBuf,
    /// Where the stages run (`crate::affinity`).
    pub(super) cpus: crate::affinity::Plan,
    /// Agents of the run (a large run's controller may use every CPU).
    pub(super) agents: usize,
    pub(super) run: RunId,
    pub(super) scenario: PathBuf,
    pub(super) attach: bool,
    pub(super) children: [Option<Child>; StageId::COUNT],
    pub(super) restarts: [u32; StageId::COUNT],
    /// Stages that exited with [`wire::stage::EXIT_DETERMINISTIC`]: a restart would fail again.
    pub(super) deterministic: [bool; StageId::COUNT],
    /// The last line each stage wrote to stderr (its error, when it failed).
    pub(super) last_line: [std::sync::Arc<std::sync::Mutex<String>>; StageId::COUNT],
    /// Fault injection: the tick each stage's first start hangs at.
    pub(super) hang_at: [Option<u64>; StageId::COUNT],
    /// The run is relayed over Zenoh; a remote stage's place is taken by its bridge.
    pub(super) remote: Option<super::remote::Remote>,
}

/// Forwards a stage's stderr, line by line and prefixed with its name, to the supervisor's stderr
/// through the log writer (so lines never cut through the progress bar). Ends at the stage's exit.
pub(super) fn forward_lines(
    stage: &'static str,
    from: std::process::ChildStderr,
    last: std::sync::Arc<std::sync::Mutex<String>>,
) {
    use std::io::{BufRead, Write};
    let spawned = std::thread::Builder::new()
        .name(format!("{stage}-stderr"))
        .spawn(move || {
            for line in std::io::BufReader::new(from).lines().map_while(|l| l.ok()) {
                if let Ok(mut l) = last.lock() {
                    l.clone_from(&line);
                }
                match tracing_indicatif::writer::get_indicatif_stderr_writer() {
                    Some(mut w) => {
                        let _ = writeln!(w, "[{stage}] {line}");
                    }
                    None => eprintln!("[{stage}] {line}"),
                }
            }
        });
    if let Err(e) = spawned {
        tracing::warn!("cannot forward the {stage} stage's stderr: {e}");
    }
}

impl Procs {
    pub(super) fn command_line(&self, st: StageId) -> String {
        let pin = self
            .stage_cpus(st)
            .map(|c| {
                let list: Vec<String> = c.iter().map(|c| c.to_string()).collect();
                format!("taskset -c {} ", list.join(","))
            })
            .unwrap_or_default();
        format!(
            "{}={} {pin}{} stage {} --scenario {} --run {}",
            RUN_ENV,
            self.run.env_value(),
            self.exe.display(),
            st.name(),
            self.scenario.display(),
            self.run.env_value()
        )
    }

    /// The CPUs stage `st` is pinned to, if any.
    fn stage_cpus(&self, st: StageId) -> Option<Vec<usize>> {
        self.cpus.stage_cpus(st == StageId::Controller, self.agents)
    }

    pub(super) fn spawn(&mut self, st: StageId) -> Result<()> {
        if self.attach {
            eprintln!(
                "start the {} stage:\n  {}",
                st.name(),
                self.command_line(st)
            );
            return Ok(());
        }
        // The stages run from this very executable (`supervisor stage NAME`), so no sibling
        // binary can be missing, whether built by `cargo run` or installed by `cargo install`.
        // /proc/self/exe is this very binary even after a rebuild replaced the file at its path.
        let me = Path::new("/proc/self/exe");
        let mut cmd = match self.remote.as_ref().filter(|r| r.stage == Some(st)) {
            // A stage on another host: its bridge takes its place here.
            Some(r) => r.command(self.run, &self.scenario, Some(st))?,
            None => {
                let mut c = Command::new(if me.exists() { me } else { self.exe.as_path() });
                c.arg("stage")
                    .arg(st.name())
                    .arg("--scenario")
                    .arg(&self.scenario)
                    .arg("--run")
                    .arg(self.run.env_value());
                c
            }
        };
        if let Some(cpus) = self.stage_cpus(st) {
            use std::os::unix::process::CommandExt;
            let set = crate::affinity::cpu_set(&cpus)?;
            // SAFETY: the closure runs in the child between fork and exec and makes one system
            // call (sched_setaffinity), which is async-signal-safe; it allocates nothing.
            unsafe { cmd.pre_exec(move || crate::affinity::apply(&set)) };
        }
        if let Some(t) = self.hang_at[st as usize].take() {
            cmd.env(wire::stage::HANG_AT_ENV, t.to_string());
        }
        let mut child = cmd
            .env(RUN_ENV, self.run.env_value())
            .stdin(std::process::Stdio::null())
            // Its log lines come back through the supervisor's log writer, above the progress bar.
            .stderr(std::process::Stdio::piped())
            // Own process group: a Ctrl-C in the terminal reaches the supervisor alone, which then
            // stops the stages in order.
            .process_group(0)
            .spawn()
            .with_context(|| {
                format!(
                    "starting the {} stage ({} stage {})",
                    st.name(),
                    self.exe.display(),
                    st.name()
                )
            })?;
        if let Some(err) = child.stderr.take() {
            forward_lines(st.name(), err, self.last_line[st as usize].clone());
        }
        self.children[st as usize] = Some(child);
        Ok(())
    }

    /// The exit status of a spawned stage that ended, if it did.
    pub(super) fn exited(&mut self, st: StageId) -> Option<String> {
        let c = self.children[st as usize].as_mut()?;
        match c.try_wait() {
            Ok(Some(status)) => {
                if status.code() == Some(i32::from(wire::stage::EXIT_DETERMINISTIC)) {
                    self.deterministic[st as usize] = true;
                }
                Some(format!("exited ({status})"))
            }
            Ok(None) => None,
            Err(e) => Some(format!("cannot be waited for ({e})")),
        }
    }

    pub(super) fn pid(&self, st: StageId, cfg: &wire::iox::Config) -> Option<i32> {
        if let Some(c) = &self.children[st as usize] {
            return Some(c.id() as i32);
        }
        list_nodes(cfg)
            .ok()?
            .into_iter()
            .find(|n| n.name == st.name() && n.health == NodeHealth::Alive)
            .and_then(|n| n.pid)
    }

    pub(super) fn kill(&mut self, st: StageId, cfg: &wire::iox::Config) {
        if let Some(mut c) = self.children[st as usize].take() {
            let _ = c.kill();
            let _ = c.wait();
        } else if let Some(pid) = self.pid(st, cfg) {
            // SAFETY: plain kill(2) on a process id taken from the run's node list.
            unsafe {
                libc::kill(pid, libc::SIGKILL);
            }
        }
    }

    pub(super) fn signal(&self, st: StageId, sig: i32, cfg: &wire::iox::Config) {
        if let Some(pid) = self.pid(st, cfg) {
            // SAFETY: plain kill(2) on our own child's process id.
            unsafe {
                libc::kill(pid, sig);
            }
        }
    }

    /// Waits up to `grace` for every child to exit, then kills the rest.
    pub(super) fn reap(&mut self, grace: Duration) {
        let start = Instant::now();
        for c in self.children.iter_mut().flatten() {
            loop {
                match c.try_wait() {
                    Ok(Some(_)) | Err(_) => break,
                    Ok(None) if start.elapsed() < grace => {
                        std::thread::sleep(Duration::from_millis(5))
                    }
                    Ok(None) => {
                        let _ = c.kill();
                        let _ = c.wait();
                        break;
                    }
                }
            }
        }
        self.children = Default::default();
    }
}

impl Drop for Procs {
    fn drop(&mut self) {
        for c in self.children.iter_mut().flatten() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}
