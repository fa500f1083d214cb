//! Across hosts: a run relayed over Zenoh by `bridge`. Two iceoryx2 domains on this machine
//! stand in for two hosts (`RFS_IOX2_DOMAIN`: the run's host in the default domain, the other
//! host in domain `b`); Zenoh runs in peer mode over TCP on localhost, multicast scouting off,
//! on a free port per test.
//! - a: a monitor on host B sees every tick of a run on host A;
//! - b: the controller runs on host B, the supervisor on A steps it: the digest is the
//!   in-process one;
//! - c: the host's bridge (standing in for the controller) or the remote controller itself
//!   killed with SIGKILL mid-run is restarted, and the digest is unchanged.
//!
//! Each test takes a few seconds; each has a bound ([`Deadline`], `RFS_BRIDGE_TEST_LIMIT_S`,
//! default 45 s) shared by all its waits, so a test that hangs fails within it, naming what it
//! was waiting for, with the stderr of every process of both hosts. The binaries are built
//! before a test's clock starts (the first test of a binary may build them: `rfs_tests::bin`).

use std::io::BufRead;
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use rfs_tests::{bin, cleanup_run, config, read_summary, run_files, run_in_process, unique_run_id};

const DOMAIN_ENV: &str = "RFS_IOX2_DOMAIN";

/// One test's bound: every wait of the test gets what is left of it.
struct Deadline {
    test: &'static str,
    start: Instant,
    limit: Duration,
}

impl Deadline {
    /// Builds the binaries (not counted), then starts the clock of test `test`.
    fn start(test: &'static str) -> Self {
        for b in ["supervisor", "bridge", "monitor"] {
            bin(b);
        }
        let limit = std::env::var("RFS_BRIDGE_TEST_LIMIT_S")
            .ok()
            .and_then(|v| v.parse().ok())
            .map_or(Duration::from_secs(45), Duration::from_secs);
        Self {
            test,
            start: Instant::now(),
            limit,
        }
    }

    /// What is left for `step` (fails the test, naming the step, when nothing is).
    fn left(&self, step: &str) -> Duration {
        let used = self.start.elapsed();
        assert!(
            used < self.limit,
            "{}: over its bound of {:?} (RFS_BRIDGE_TEST_LIMIT_S) before {step}",
            self.test,
            self.limit
        );
        self.limit - used
    }

    /// The limit in whole seconds, for `bridge serve --wait`.
    fn secs(&self) -> String {
        self.limit.as_secs().max(1).to_string()
    }

    /// Reports the test's time (shown with --nocapture).
    fn done(self) {
        eprintln!(
            "{}: {:.1} s (bound {:?})",
            self.test,
            self.start.elapsed().as_secs_f64(),
            self.limit
        );
    }
}

/// A TCP port free on localhost right now.
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A process of the test whose stderr is collected line by line; killed when dropped.
struct Proc {
    /// Who it is, for messages ("host A (supervisor run)").
    name: &'static str,
    child: Option<Child>,
    lines: Arc<Mutex<Vec<String>>>,
}

impl Proc {
    fn spawn(name: &'static str, mut cmd: Command) -> Self {
        let mut child = cmd
            .env("IOX2_LOG_LEVEL", "Error")
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("starting a process");
        let lines = Arc::new(Mutex::new(Vec::new()));
        let err = child.stderr.take().unwrap();
        let l = lines.clone();
        std::thread::spawn(move || {
            for line in std::io::BufReader::new(err).lines().map_while(|x| x.ok()) {
                l.lock().unwrap().push(line);
            }
        });
        Self {
            name,
            child: Some(child),
            lines,
        }
    }

    fn stderr(&self) -> String {
        self.lines.lock().unwrap().join("\n")
    }

    /// The stderr of `others`, each under its name (for a failure's message).
    fn report(others: &[&Proc]) -> String {
        others
            .iter()
            .map(|p| format!("\n--- {} stderr:\n{}", p.name, p.stderr()))
            .collect()
    }

    /// This process's and `others`' stderr.
    fn with(&self, others: &[&Proc]) -> String {
        let mut all = vec![self];
        all.extend_from_slice(others);
        Proc::report(&all)
    }

    /// Waits until a stderr line contains `what`; returns it. Past `limit` the test fails,
    /// naming the wait, with this process's and `others`' stderr.
    fn await_line(&self, what: &str, limit: Duration, others: &[&Proc]) -> String {
        let start = Instant::now();
        loop {
            if let Some(l) = self.lines.lock().unwrap().iter().find(|l| l.contains(what)) {
                return l.clone();
            }
            assert!(
                start.elapsed() < limit,
                "{} wrote no line with {what:?} within {limit:?}{}",
                self.name,
                self.with(others)
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Waits for the exit (SIGTERM after `limit`, which fails the test, naming the process,
    /// with its and `others`' stderr); stdout and status.
    fn wait(mut self, limit: Duration, others: &[&Proc]) -> (Output, String) {
        let mut child = self.child.take().unwrap();
        let start = Instant::now();
        loop {
            if child.try_wait().unwrap().is_some() {
                break;
            }
            if start.elapsed() > limit {
                let _ = Command::new("kill")
                    .args(["-TERM", &child.id().to_string()])
                    .status();
                let _ = child.wait();
                std::thread::sleep(Duration::from_millis(50));
                panic!(
                    "{} did not exit within {limit:?}{}",
                    self.name,
                    self.with(others)
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let out = child.wait_with_output().unwrap();
        // The stderr reader ends with the process.
        std::thread::sleep(Duration::from_millis(50));
        (out, self.stderr())
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Kills what is left of run `id` in both domains when a test ends (a passing test leaves
/// nothing for it to do).
struct RunCleanup(String);

impl Drop for RunCleanup {
    fn drop(&mut self) {
        cleanup_run(&self.0);
        let _ = std::fs::remove_dir_all(std::env::temp_dir().join(format!("rfs-run-{}_b", self.0)));
    }
}

/// `supervisor run` on host A (the default domain) with `--run-id id`.
fn host_a(scenario: &Path, out: &Path, id: &str, extra: &[&str]) -> Proc {
    let mut cmd = Command::new(bin("supervisor"));
    cmd.args([
        "run",
        scenario.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ])
    .args(["--quiet", "--run-id", id])
    .args(extra)
    .env_remove(DOMAIN_ENV);
    Proc::spawn("host A (supervisor run)", cmd)
}

/// `bridge serve` on host B (domain `b`), waiting for host A no longer than the test's bound.
fn host_b(d: &Deadline, args: &[&str]) -> Proc {
    let mut cmd = Command::new(bin("bridge"));
    cmd.arg("serve")
        .args(args)
        .args(["--wait", &d.secs()])
        .env(DOMAIN_ENV, "b");
    Proc::spawn("host B (bridge serve)", cmd)
}

/// The iceoryx2 nodes of run `id` in domain `b`.
fn nodes_in_b(id: &str) -> usize {
    let prefix = format!("rfs_{id}_b_");
    std::fs::read_dir("/tmp/iceoryx2/nodes")
        .map(|rd| {
            rd.flatten()
                .filter(|e| {
                    let n = e.file_name().to_string_lossy().into_owned();
                    n.starts_with(&prefix) && n.ends_with(".node_monitor")
                })
                .count()
        })
        .unwrap_or(0)
}

fn endpoint(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

/// The digest of a scenario run in process with `set`.
fn in_process_digest(scenario: &Path, set: &[&str]) -> String {
    let tmp = tempfile::tempdir().unwrap();
    let s = run_in_process(scenario, &tmp.path().join("in"), set);
    s["digest"].as_str().unwrap().to_string()
}

/// Runs the scenario with its controller on host B; returns A's summary and B's stderr.
/// `during(a, b)` acts while the run is under way.
fn remote_controller_run(
    d: &Deadline,
    scenario: &Path,
    set: &[&str],
    extra: &[&str],
    during: impl FnOnce(&Proc, &Proc),
) -> (serde_json::Value, String, String) {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let id = unique_run_id();
    let _cleanup = RunCleanup(id.clone());
    let ep = endpoint(free_port());
    let mut args = vec!["--zenoh", &ep, "--remote", "controller"];
    args.extend_from_slice(set);
    args.extend_from_slice(extra);
    let a = host_a(scenario, &out, &id, &args);
    let b = host_b(
        d,
        &["--connect", &ep, "--run", &id, "--stage", "controller"],
    );
    during(&a, &b);
    let (o, a_err) = a.wait(d.left("the end of the run on host A"), &[&b]);
    assert!(o.status.success(), "host A failed:\n{a_err}");
    let (ob, b_err) = b.wait(d.left("host B leaving after the run"), &[]);
    assert!(ob.status.success(), "host B failed:\n{b_err}");
    assert_eq!(
        run_files(&id),
        Vec::<std::path::PathBuf>::new(),
        "files of run {id} left in either domain"
    );
    (read_summary(&out), a_err, b_err)
}

#[test]
fn a_monitor_on_another_host_sees_every_tick() {
    let d = Deadline::start("a_monitor_on_another_host_sees_every_tick");
    let scenario = config("case1_l2_near_qn.toml");
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let id = unique_run_id();
    let _cleanup = RunCleanup(id.clone());
    let ep = endpoint(free_port());
    // Host B first, listening: told the run, its services exist before the run starts, so a
    // monitor there attaches before the first tick; host A's bridge connects to it before the
    // supervisor starts the stages.
    let b = host_b(&d, &["--listen", &ep, "--run", &id, "--monitor"]);
    b.await_line(
        "serving the monitor topics",
        d.left("host B serving the monitor topics"),
        &[],
    );
    let mut mon = Command::new(bin("monitor"));
    mon.args(["--json", "--run", &id]).env(DOMAIN_ENV, "b");
    let m = Proc::spawn("the monitor on host B", mon);
    // The monitor has a node in domain b (the bridge has the other one) and, a moment later,
    // its subscription; host A needs longer than that to start its stages.
    let limit = d.left("the monitor attaching on host B");
    let start = Instant::now();
    while nodes_in_b(&id) < 2 {
        assert!(
            start.elapsed() < limit,
            "the monitor did not attach{}",
            Proc::report(&[&b, &m])
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(300));
    let a = host_a(
        &scenario,
        &out,
        &id,
        &["--zenoh-connect", &ep, "--tick-delay-ms", "20"],
    );
    let (o, a_err) = a.wait(d.left("the end of the run on host A"), &[&b, &m]);
    assert!(o.status.success(), "host A failed:\n{a_err}");
    let (mo, m_err) = m.wait(d.left("the monitor on host B leaving"), &[&b]);
    assert!(
        mo.status.success(),
        "the monitor on host B failed:\n{m_err}"
    );
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&mo.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("one JSON object per line"))
        .collect();
    let ticks: Vec<u64> = lines.iter().map(|l| l["tick"].as_u64().unwrap()).collect();
    // From the tick it attached at (the monitor opens its ports once the run's info has crossed,
    // which on a loaded machine can be some ticks into the run) every tick to the last, none
    // lost or repeated on the way.
    let first = *ticks.first().expect("the monitor saw no tick");
    assert!(
        first < 50,
        "the monitor attached only after the run: {ticks:?}"
    );
    assert_eq!(
        ticks,
        (first..=50).collect::<Vec<u64>>(),
        "every tick from the first, in order; host B:\n{}",
        b.stderr()
    );
    let last = lines.last().unwrap();
    assert_eq!(last["run"], id.as_str());
    assert_eq!(last["scenario"], "case1_l2_near_qn");
    assert_eq!(last["true_count"], 4);
    assert!(read_summary(&out)["digest"].is_string());
    // The run's end reaches host B, whose bridge leaves and removes the run's files there.
    let (ob, b_err) = b.wait(d.left("host B leaving after the run"), &[]);
    assert!(ob.status.success(), "host B failed:\n{b_err}");
    assert_eq!(run_files(&id), Vec::<std::path::PathBuf>::new());
    d.done();
}

#[test]
fn a_remote_controller_gives_the_in_process_digest() {
    let d = Deadline::start("a_remote_controller_gives_the_in_process_digest");
    // The 77 spacecraft with the GM-PHD filter: mixtures of some 100 components cross the link.
    let scenario = config("cw77_imperfect.toml");
    let set = ["--set", "steps=15"];
    let want = in_process_digest(&scenario, &set);
    let (s, _, b_err) = remote_controller_run(&d, &scenario, &set, &[], |_, _| {});
    assert_eq!(s["digest"].as_str().unwrap(), want, "host B:\n{b_err}");
    assert_eq!(s["mode"], "pipeline");
    assert_eq!(s["pipeline"]["restarts"]["controller"], 0);
    assert!(b_err.contains("started the controller stage"), "{b_err}");
    d.done();
}

#[test]
fn a_killed_bridge_or_remote_stage_is_restarted_with_the_same_digest() {
    let d = Deadline::start("a_killed_bridge_or_remote_stage_is_restarted_with_the_same_digest");
    let scenario = config("case1_l2_near_qn.toml");
    let want = in_process_digest(&scenario, &[]);

    // The host's bridge, which stands in for the controller there, SIGKILLed after step 10.
    let (s, a_err, _) = remote_controller_run(
        &d,
        &scenario,
        &[],
        &["--kill-at", "controller:10"],
        |_, _| {},
    );
    assert_eq!(s["digest"].as_str().unwrap(), want, "{a_err}");
    assert_eq!(s["pipeline"]["restarts"]["controller"], 1, "{a_err}");

    // The controller process on host B SIGKILLed mid-run: its bridge reports it, the
    // supervisor restarts the host's bridge, host B a fresh controller, which is restored.
    let (s, a_err, b_err) =
        remote_controller_run(&d, &scenario, &[], &["--tick-delay-ms", "30"], |a, b| {
            let line = b.await_line(
                "started the controller stage (pid ",
                d.left("host B starting the controller"),
                &[a],
            );
            let pid: String = line
                .rsplit("(pid ")
                .next()
                .unwrap()
                .chars()
                .take_while(char::is_ascii_digit)
                .collect();
            // A few ticks in (each waits 30 ms).
            std::thread::sleep(Duration::from_millis(600));
            let st = Command::new("kill").args(["-9", &pid]).status().unwrap();
            assert!(st.success());
        });
    assert_eq!(
        s["digest"].as_str().unwrap(),
        want,
        "host A:\n{a_err}\nhost B:\n{b_err}"
    );
    assert_eq!(s["pipeline"]["restarts"]["controller"], 1, "{a_err}");
    assert_eq!(
        b_err.matches("started the controller stage").count(),
        2,
        "{b_err}"
    );
    d.done();
}

#[test]
fn a_remote_host_refuses_a_run_that_runs_no_stage_remotely() {
    let d = Deadline::start("a_remote_host_refuses_a_run_that_runs_no_stage_remotely");
    let scenario = config("case1_l2_near_qn.toml");
    let tmp = tempfile::tempdir().unwrap();
    let id = unique_run_id();
    let _cleanup = RunCleanup(id.clone());
    let ep = endpoint(free_port());
    let a = host_a(
        &scenario,
        &tmp.path().join("run"),
        &id,
        &["--zenoh", &ep, "--tick-delay-ms", "100"],
    );
    let b = host_b(
        &d,
        &["--connect", &ep, "--run", &id, "--stage", "controller"],
    );
    let (o, err) = b.wait(d.left("host B refusing the run"), &[&a]);
    assert!(!o.status.success());
    assert!(
        err.contains("does not run its controller stage remotely"),
        "{err}"
    );
    drop(a);
    d.done();
}
