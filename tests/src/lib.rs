//! Helpers for the end-to-end tests in `tests/tests/`: they run the service binaries as a user would.
//!
//! The binaries belong to other packages of the workspace, so the first test of each test binary
//! that needs them builds them (`cargo build --workspace --bin ...`, same profile as the tests) and
//! every test then uses the real files in the target directory. A missing binary is a failed build,
//! never a skipped test. That build reuses everything `cargo test --workspace` built (the same
//! features: shared/workspace-hack, `.ci/features`): it compiles and links the binaries' own crates
//! only, once, in this package's unit test (which cargo runs before the test binaries); the test
//! binaries find them fresh.

#[cfg(test)]
mod architecture;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

/// The target profile directory the tests run from (`target/debug` or `target/release`).
fn profile_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    // target/<profile>/deps/<test>
    exe.parent()
        .and_then(Path::parent)
        .expect("target/<profile>/deps layout")
        .to_path_buf()
}

/// The workspace's binaries the tests run (the supervisor runs the stages from its own
/// executable; the stage binaries are there for users who start them by hand).
pub const BINARIES: [&str; 7] = [
    "supervisor",
    "plant",
    "sensor",
    "filter",
    "controller",
    "monitor",
    "bridge",
];

/// Path of a workspace binary, built on first use.
pub fn bin(name: &str) -> PathBuf {
    static BUILT: OnceLock<()> = OnceLock::new();
    let dir = profile_dir();
    BUILT.get_or_init(|| {
        let mut cmd = Command::new(env!("CARGO"));
        // `--workspace` keeps the features of `cargo test --workspace` (nothing is built again);
        // the binaries are named so that the benchmarks' are not built for nothing.
        cmd.args(["build", "--workspace", "--quiet"]);
        for b in BINARIES {
            cmd.args(["--bin", b]);
        }
        if dir.file_name().is_some_and(|n| n == "release") {
            cmd.arg("--release");
        }
        cmd.current_dir(workspace_root());
        // Cargo sets these for a test process; the nested build must not see them: a build
        // script may track one (`rerun-if-env-changed`: ring's tracks CARGO_PKG_NAME,
        // CARGO_MANIFEST_DIR and OUT_DIR), and a value the test's build did not have would
        // rebuild that crate and all above it (ring, rustls, zenoh, the bridge) here, and again in
        // the next `cargo test`.
        for (k, _) in std::env::vars_os() {
            let k = k.to_string_lossy();
            if k.starts_with("CARGO_PKG_")
                || k.starts_with("CARGO_BIN_")
                || k.starts_with("CARGO_MANIFEST_")
                || [
                    "CARGO_CRATE_NAME",
                    "CARGO_PRIMARY_PACKAGE",
                    "CARGO_TARGET_TMPDIR",
                    "CARGO_RUSTC_CURRENT_DIR",
                    "OUT_DIR",
                ]
                .contains(&k.as_ref())
            {
                cmd.env_remove(k.as_ref());
            }
        }
        let st = cmd.status().expect("running cargo build");
        assert!(st.success(), "cargo build --workspace --bin ... failed");
    });
    let p = dir.join(name);
    assert!(p.is_file(), "{} was not built", p.display());
    p
}

/// The workspace root (where `config/` lives).
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ is inside the workspace")
        .to_path_buf()
}

/// A scenario file of `config/`.
pub fn config(name: &str) -> PathBuf {
    workspace_root().join("config").join(name)
}

/// Runs the supervisor with `args`; returns its output (stdout, stderr, status).
pub fn supervisor(args: &[&str]) -> Output {
    Command::new(bin("supervisor"))
        .args(args)
        .output()
        .expect("running supervisor")
}

/// Runs `supervisor run <scenario> --out <dir> --in-process --quiet <extra..>`, asserts success and
/// returns the parsed summary.json.
pub fn run_in_process(scenario: &Path, out: &Path, extra: &[&str]) -> serde_json::Value {
    let mut args = vec![
        "run",
        scenario.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--in-process",
        "--quiet",
    ];
    args.extend_from_slice(extra);
    let o = supervisor(&args);
    assert!(
        o.status.success(),
        "supervisor {args:?} failed:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    read_summary(out)
}

/// Parses `dir/summary.json`.
pub fn read_summary(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json");
    serde_json::from_str(&text).expect("summary.json is JSON")
}

/// `v` as a vector of f64 (panics with the key on a mismatch).
pub fn f64s(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

// ---- Pipeline helpers (tests/tests/pipeline_*.rs) ----

/// A fresh run id for a pipeline test (16 hex digits), unique across tests and processes.
pub fn unique_run_id() -> String {
    wire::RunId::unique().env_value()
}

/// The files of run `id` left in `/dev/shm` and under `/tmp/iceoryx2` (its prefix `rfs_<id>_`).
pub fn run_files(id: &str) -> Vec<PathBuf> {
    let prefix = format!("rfs_{id}_");
    let mut out = Vec::new();
    for dir in ["/dev/shm", "/tmp/iceoryx2/services", "/tmp/iceoryx2/nodes"] {
        if let Ok(rd) = std::fs::read_dir(dir) {
            for e in rd.flatten() {
                if e.file_name().to_string_lossy().starts_with(&prefix) {
                    out.push(e.path());
                }
            }
        }
    }
    out
}

/// How long a test lets one supervisor run take (`RFS_TEST_RUN_TIMEOUT_S`, default 300 s).
pub fn run_timeout() -> std::time::Duration {
    let s = std::env::var("RFS_TEST_RUN_TIMEOUT_S")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(300);
    std::time::Duration::from_secs(s)
}

/// A supervisor pipeline run started in the background. Dropping it (also when a test fails)
/// kills the supervisor and its stages and removes every file under the run's prefix.
pub struct PipelineRun {
    /// The run id (`--run-id`).
    pub id: String,
    child: Option<std::process::Child>,
}

impl PipelineRun {
    /// Starts `supervisor run <scenario> --out <out> --quiet --run-id <fresh id> <extra..>`
    /// with stdout and stderr captured.
    pub fn spawn(scenario: &Path, out: &Path, extra: &[&str]) -> Self {
        let id = unique_run_id();
        let child = Command::new(bin("supervisor"))
            .args([
                "run",
                scenario.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
                "--quiet",
                "--run-id",
                &id,
            ])
            .args(extra)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("starting the supervisor");
        Self {
            id,
            child: Some(child),
        }
    }

    /// The supervisor's process id.
    pub fn pid(&self) -> u32 {
        self.child.as_ref().expect("running").id()
    }

    /// Waits for the supervisor to exit; returns its output.
    pub fn wait(self) -> Output {
        self.wait_for(run_timeout())
    }

    /// [`PipelineRun::wait`] with its own time limit (long soaks).
    pub fn wait_for(mut self, limit: std::time::Duration) -> Output {
        let child = self.child.take().expect("running");
        // A run that hangs fails the test instead of hanging it: after RUN_TIMEOUT the
        // supervisor gets SIGTERM (it stops its stages), and the test reports the timeout.
        let pid = child.id().to_string();
        let done = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let watchdog = {
            let done = done.clone();
            std::thread::spawn(move || {
                let start = std::time::Instant::now();
                while !done.load(std::sync::atomic::Ordering::Relaxed) {
                    if start.elapsed() > limit {
                        let _ = Command::new("kill").args(["-TERM", &pid]).status();
                        return true;
                    }
                    std::thread::sleep(std::time::Duration::from_millis(50));
                }
                false
            })
        };
        let out = child
            .wait_with_output()
            .expect("waiting for the supervisor");
        done.store(true, std::sync::atomic::Ordering::Relaxed);
        assert!(
            !watchdog.join().unwrap(),
            "the run did not finish within {limit:?} (RFS_TEST_RUN_TIMEOUT_S); stderr:\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        out
    }
}

impl Drop for PipelineRun {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
        cleanup_run(&self.id);
    }
}

/// Kills what is left of run `id` (stage processes found by their `--run <id>` argument) and
/// removes its files. For guards: a passing test leaves nothing for this to do.
pub fn cleanup_run(id: &str) {
    if let Ok(rd) = std::fs::read_dir("/proc") {
        for e in rd.flatten() {
            let cmdline = std::fs::read(e.path().join("cmdline")).unwrap_or_default();
            let args: Vec<&[u8]> = cmdline.split(|&b| b == 0).collect();
            if args
                .windows(2)
                .any(|w| w[0] == b"--run" && w[1] == id.as_bytes())
                && let Ok(pid) = e.file_name().to_string_lossy().parse::<i32>()
            {
                let _ = Command::new("kill").args(["-9", &pid.to_string()]).status();
            }
        }
    }
    std::thread::sleep(std::time::Duration::from_millis(50));
    // The resolved scenario the supervisor wrote for its stages.
    let _ = std::fs::remove_dir_all(std::env::temp_dir().join(format!("rfs-run-{id}")));
    for f in run_files(id) {
        let _ = if f.is_dir() {
            std::fs::remove_dir_all(&f)
        } else {
            std::fs::remove_file(&f)
        };
    }
}

/// Runs `supervisor run <scenario> --out <dir> --quiet <extra..>` as a pipeline, asserts success and
/// that nothing of the run is left in shared memory; returns the parsed summary.json.
pub fn run_pipeline(scenario: &Path, out: &Path, extra: &[&str]) -> serde_json::Value {
    let run = PipelineRun::spawn(scenario, out, extra);
    let id = run.id.clone();
    let o = run.wait();
    assert!(
        o.status.success(),
        "pipeline run of {} {extra:?} failed:\n{}",
        scenario.display(),
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(
        run_files(&id),
        Vec::<PathBuf>::new(),
        "files of run {id} left behind"
    );
    read_summary(out)
}

/// Runs `monitor <args..>`; returns its output.
pub fn monitor(args: &[&str]) -> Output {
    Command::new(bin("monitor"))
        .args(args)
        .output()
        .expect("running monitor")
}

/// The `k` column of `dir/ticks.csv`.
pub fn ticks_column(dir: &Path) -> Vec<u64> {
    let text = std::fs::read_to_string(dir.join("ticks.csv")).expect("ticks.csv");
    text.lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap().parse().expect("tick number"))
        .collect()
}

/// Serialises the tests of one binary that load the machine (`cli/stop_signals.rs`: a long
/// parallel solve) with those that judge its load (`cli/soak.rs`: growth of memory, files and
/// descriptors over a lap or two). Hold the guard for the whole test.
pub fn serial() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

#[cfg(test)]
mod tests {
    /// Cargo runs this package's unit tests before its test binaries: the binaries are built
    /// here, in a test of its own, so that their build is not counted in the first end-to-end test
    /// that needs them (most of `tests/bridge.rs`'s 281 s in CI was that build, BENCHMARKS.md "CI
    /// and test times").
    #[test]
    fn the_workspace_binaries_are_built_first() {
        for b in super::BINARIES {
            assert!(super::bin(b).is_file(), "{b}");
        }
    }
}
