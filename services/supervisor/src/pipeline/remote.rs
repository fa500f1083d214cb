//! Across hosts: `--zenoh ENDPOINT` relays the run over Zenoh through the `bridge` executable
//! (beside this one, or on `PATH`), and `--remote STAGE` runs a stage on another host. The
//! supervisor then spawns `bridge export --stage STAGE` in that stage's place: a process
//! holding the stage's ports here, watched, killed and restarted like the stage itself, which
//! relays them to `bridge serve --stage STAGE` on the other host. Without `--remote` the bridge
//! relays the monitor topics only, as a child the run never waits for.

use super::*;

/// How the run is relayed over Zenoh.
#[derive(Debug, Clone, Default)]
pub struct Remote {
    /// The stage that runs on another host.
    pub stage: Option<StageId>,
    /// Zenoh endpoints to listen on.
    pub listen: Vec<String>,
    /// Zenoh endpoints to connect to.
    pub connect: Vec<String>,
    /// A Zenoh configuration file (TLS, authentication).
    pub config: Option<PathBuf>,
    /// How long a remote stage's bridge here waits for the other host's bridge, seconds.
    pub wait: u64,
}

/// The `bridge` executable: beside this one (a cargo build or install puts them together),
/// else on `PATH`.
fn bridge_exe() -> Result<PathBuf> {
    let me = std::env::current_exe().context("locating the supervisor executable")?;
    let beside = me.with_file_name("bridge");
    if beside.is_file() {
        return Ok(beside);
    }
    if let Some(path) = std::env::var_os("PATH") {
        for dir in std::env::split_paths(&path) {
            let p = dir.join("bridge");
            if p.is_file() {
                return Ok(p);
            }
        }
    }
    bail!(
        "--zenoh needs the `bridge` executable beside {} or on PATH (cargo build --release -p bridge, or cargo install --path services/bridge)",
        me.display()
    )
}

impl Remote {
    /// `bridge export` for the run, standing in for `stage` if given, relaying the monitor
    /// topics.
    pub(super) fn command(
        &self,
        run: RunId,
        scenario: &Path,
        stage: Option<StageId>,
    ) -> Result<Command> {
        let mut cmd = Command::new(bridge_exe()?);
        cmd.arg("export")
            .arg("--run")
            .arg(run.env_value())
            .arg("--scenario")
            .arg(scenario)
            .arg("--monitor");
        if let Some(st) = stage {
            cmd.arg("--stage")
                .arg(st.name())
                .arg("--wait")
                .arg(self.wait.to_string());
        }
        for e in &self.listen {
            cmd.arg("--listen").arg(e);
        }
        for e in &self.connect {
            cmd.arg("--connect").arg(e);
        }
        if let Some(c) = &self.config {
            cmd.arg("--zenoh-config").arg(c);
        }
        Ok(cmd)
    }

    /// What to run on the other host: it connects to where this host listens, or, when this
    /// host only dials out (`--zenoh-connect`), listens where this host connects.
    pub(super) fn hint(&self, run: RunId) -> String {
        let how = match (self.listen.first(), self.connect.first()) {
            (Some(e), _) => format!(
                "--connect {}",
                e.replace("0.0.0.0", "HOST").replace("[::]", "HOST")
            ),
            (None, Some(e)) => format!("--listen {e}"),
            (None, None) => "--connect tcp/HOST:PORT".into(),
        };
        match self.stage {
            Some(st) => format!(
                "on the host of the {} stage run: bridge serve {how} --run {} --stage {}",
                st.name(),
                run.env_value(),
                st.name()
            ),
            None => format!(
                "to watch from another host run there: bridge serve {how} --run {} --monitor, then monitor",
                run.env_value()
            ),
        }
    }
}

/// The monitor relay of a run without a remote stage: killed when dropped.
pub(super) struct MonitorRelay(Child);

impl Drop for MonitorRelay {
    fn drop(&mut self) {
        // SIGTERM first: the bridge tells the remote bridges the run is over.
        // SAFETY: plain kill(2) on our own child's process id.
        unsafe {
            libc::kill(self.0.id() as i32, libc::SIGTERM);
        }
        let t = Instant::now();
        while t.elapsed() < Duration::from_secs(2) {
            if let Ok(Some(_)) = self.0.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts the monitor relay when the run is relayed and no stage is remote (a remote stage's
/// bridge relays the monitor topics too).
pub(super) fn monitor_relay(
    remote: Option<&Remote>,
    run: RunId,
    scenario: &Path,
) -> Result<Option<MonitorRelay>> {
    let Some(r) = remote.filter(|r| r.stage.is_none()) else {
        if let Some(r) = remote {
            tracing::info!("{}", r.hint(run));
        }
        return Ok(None);
    };
    let mut child = r
        .command(run, scenario, None)?
        .arg("--announce-ready")
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .process_group(0)
        .spawn()
        .context("starting the bridge (bridge export)")?;
    let last: std::sync::Arc<std::sync::Mutex<String>> = Default::default();
    if let Some(err) = child.stderr.take() {
        procs::forward_lines("bridge", err, last.clone());
    }
    // The relay is up (and connected to the peers it could reach) before the first tick, so
    // remote monitors see the run from its start.
    let (tx, rx) = std::sync::mpsc::channel();
    if let Some(out) = child.stdout.take() {
        std::thread::spawn(move || {
            use std::io::BufRead;
            let mut line = String::new();
            let _ = std::io::BufReader::new(out).read_line(&mut line);
            let _ = tx.send(line);
        });
    }
    let relay = MonitorRelay(child);
    match rx.recv_timeout(Duration::from_secs(30)) {
        Ok(l) if l.trim() == "ready" => {}
        _ => {
            std::thread::sleep(Duration::from_millis(50));
            let said = last.lock().map(|l| l.clone()).unwrap_or_default();
            bail!("the bridge (bridge export) did not start: {said}");
        }
    }
    tracing::info!("{}", r.hint(run));
    Ok(Some(relay))
}
