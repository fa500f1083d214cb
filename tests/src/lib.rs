//! Helpers for the end-to-end tests in `tests/tests/`: they run the service binaries as a user would.
//!
//! The binaries belong to other packages of the workspace, so the first test that needs them builds
//! them (`cargo build --bins`, same profile as the tests) and every test then uses the real files in the
//! target directory. A missing binary is a failed build, never a skipped test.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

/// The target profile directory the tests run from (`target/debug` or `target/release`).
fn profile_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    // target/<profile>/deps/<test>
    exe.parent().and_then(Path::parent).expect("target/<profile>/deps layout").to_path_buf()
}

/// Path of a workspace binary, built on first use.
pub fn bin(name: &str) -> PathBuf {
    static BUILT: OnceLock<()> = OnceLock::new();
    let dir = profile_dir();
    BUILT.get_or_init(|| {
        let mut cmd = Command::new(env!("CARGO"));
        cmd.args(["build", "--workspace", "--bins", "--quiet"]);
        if dir.file_name().is_some_and(|n| n == "release") {
            cmd.arg("--release");
        }
        cmd.current_dir(workspace_root());
        let st = cmd.status().expect("running cargo build");
        assert!(st.success(), "cargo build --workspace --bins failed");
    });
    let p = dir.join(name);
    assert!(p.is_file(), "{} was not built", p.display());
    p
}

/// The workspace root (where `config/` lives).
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("tests/ is inside the workspace").to_path_buf()
}

/// A scenario file of `config/`.
pub fn config(name: &str) -> PathBuf {
    workspace_root().join("config").join(name)
}

/// Runs the supervisor with `args`; returns its output (stdout, stderr, status).
pub fn supervisor(args: &[&str]) -> Output {
    Command::new(bin("supervisor"))
        .args(args)
        .env("IOX2_LOG_LEVEL", "Error")
        .output()
        .expect("running supervisor")
}

/// Runs `supervisor run <scenario> --out <dir> --in-process --quiet <extra..>`, asserts success and
/// returns the parsed summary.json.
pub fn run_in_process(scenario: &Path, out: &Path, extra: &[&str]) -> serde_json::Value {
    let mut args = vec!["run", scenario.to_str().unwrap(), "--out", out.to_str().unwrap(), "--in-process", "--quiet"];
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
    v.as_array().expect("array").iter().map(|x| x.as_f64().expect("number")).collect()
}
