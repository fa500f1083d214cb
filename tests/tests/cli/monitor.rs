//! The monitor's command line: help and version, a clear error instead of a panic when the live
//! view has no terminal, `--iox2-config`, and a live view left open at the end of a run letting
//! go of it (the supervisor removes the run's shared memory without complaint).

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use rfs_tests::{PipelineRun, bin, config, monitor, run_files, unique_run_id};

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[test]
fn help_and_version_exit_zero() {
    let o = monitor(&["--help"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let help = text(&o.stdout);
    assert!(help.contains("Usage: monitor"), "{help}");
    for flag in ["--run", "--once", "--json", "--wait", "--iox2-config"] {
        assert!(help.contains(flag), "{flag} missing from:\n{help}");
    }
    let o = monitor(&["-h"]);
    assert!(o.status.success() && text(&o.stdout).contains("Usage"));
    let o = monitor(&["--version"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(
        text(&o.stdout).starts_with("monitor "),
        "{}",
        text(&o.stdout)
    );
}

#[test]
fn bad_arguments_are_usage_errors() {
    for args in [
        &["--bogus"][..],
        &["--wait", "soon"],
        &["--wait", "-1"],
        &["--run"],
        &["--print"],
    ] {
        let o = monitor(args);
        let err = text(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains("error:") && err.contains("--help"),
            "{args:?}: {err}"
        );
    }
}

#[test]
fn the_live_view_without_a_terminal_says_to_use_json() {
    // The test harness captures stdout: no terminal. With or without a matching run.
    for args in [&[][..], &["--run", "0123456789abcdef"]] {
        let o = Command::new(bin("monitor"))
            .args(args)
            .env("IOX2_LOG_LEVEL", "Error")
            .stdin(Stdio::null())
            .output()
            .unwrap();
        let err = text(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
        assert!(
            err.contains("needs a terminal") && err.contains("--json") && err.contains("--once"),
            "{args:?}: {err}"
        );
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert!(o.stdout.is_empty(), "{args:?}: nothing on stdout");
    }
}

#[test]
fn iox2_config_writes_the_runs_prefix_where_iox2_looks() {
    let id = unique_run_id();
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("iox2");
    let o = monitor(&["--iox2-config", &id, "--iox2-dir", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let file = dir.join("config").join("iceoryx2.toml");
    let toml = std::fs::read_to_string(&file).expect("config/iceoryx2.toml below the directory");
    assert!(
        toml.contains(&format!("prefix = \"rfs_{id}_\"")),
        "the run's prefix:\n{toml}"
    );
    assert!(toml.contains("root-path"), "the whole config:\n{toml}");
    let out = text(&o.stdout);
    assert!(out.contains(&file.display().to_string()), "{out}");
    assert!(
        out.contains(&format!("cd {} && iox2 service list", dir.display())),
        "{out}"
    );
    assert!(out.contains("iox2 node list"), "{out}");
    // --print: the same TOML on stdout, nothing written.
    let o = monitor(&["--iox2-config", &id, "--print"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert_eq!(text(&o.stdout), toml);
    assert!(text(&o.stderr).contains("iox2 service list"));
    // A file the monitor did not write is left alone.
    std::fs::write(&file, "[global]\nprefix = \"mine_\"\n").unwrap();
    let o = monitor(&["--iox2-config", &id, "--iox2-dir", dir.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(
        text(&o.stderr).contains("not replacing"),
        "{}",
        text(&o.stderr)
    );
    assert!(std::fs::read_to_string(&file).unwrap().contains("mine_"));
    // A name that matches no running run is an error naming the runs.
    let o = monitor(&["--iox2-config", "no-such-scenario"]);
    assert!(!o.status.success());
    assert!(
        text(&o.stderr).contains("no running run matches"),
        "{}",
        text(&o.stderr)
    );
}

/// Pid of the process started as `<exe> --run <run>` (the monitor inside `script`).
fn pid_of(exe: &str, run: &str) -> Option<u32> {
    for e in std::fs::read_dir("/proc").ok()?.flatten() {
        let cmdline = std::fs::read(e.path().join("cmdline")).unwrap_or_default();
        let args: Vec<&[u8]> = cmdline.split(|&b| b == 0).collect();
        if args.first().is_some_and(|a| a.ends_with(exe.as_bytes()))
            && args
                .windows(2)
                .any(|w| w[0] == b"--run" && w[1] == run.as_bytes())
        {
            return e.file_name().to_string_lossy().parse().ok();
        }
    }
    None
}

/// `script` running the live view; kills it (and the monitor in it) when dropped, also when
/// the test fails.
struct Tui {
    script: std::process::Child,
    run: String,
}

impl Drop for Tui {
    fn drop(&mut self) {
        if let Some(pid) = pid_of("monitor", &self.run) {
            let _ = Command::new("kill").args(["-9", &pid.to_string()]).status();
        }
        let _ = self.script.kill();
        let _ = self.script.wait();
    }
}

#[test]
fn a_live_view_open_at_the_end_of_a_run_lets_go_of_it() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let run = PipelineRun::spawn(
        &config("case1_l2_near_qn.toml"),
        &out,
        &["--tick-delay-ms", "40"],
    );
    let id = run.id.clone();
    let start = Instant::now();
    while !monitor(&["--once", "--json", "--run", &id, "--wait", "5"])
        .status
        .success()
    {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "the run never started"
        );
    }
    // The live view on a pseudo-terminal (util-linux `script`), 100 x 40 cells.
    let mon = bin("monitor");
    let log = tmp.path().join("tui.out");
    // A unique prefix of the id: the run's guard (PipelineRun's drop, at `run.wait()`) kills
    // whatever was started with `--run <id>`, and this monitor must outlive the run.
    let short = &id[..15];
    let shell = format!(
        "stty cols 100 rows 40; exec {} --run {short}",
        mon.to_str().unwrap()
    );
    let script = Command::new("script")
        .args(["-qfec", &shell, "/dev/null"])
        .env("IOX2_LOG_LEVEL", "Error")
        .env("TERM", "xterm-256color")
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&log).unwrap())
        .stderr(Stdio::null())
        .spawn()
        .expect("script (util-linux) runs the live view on a pseudo-terminal");
    let mut tui = Tui {
        script,
        run: short.to_string(),
    };
    let o = run.wait();
    let err = text(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        !err.contains("not fully removed") && !err.contains("still alive"),
        "a monitor left open is no failure to clean up: {err}"
    );
    assert!(run_files(&id).is_empty(), "{:?}", run_files(&id));
    // The monitor is still open (it shows the finished run) ...
    if let Some(st) = tui.script.try_wait().unwrap() {
        panic!(
            "the live view stays open, but it ended ({st:?}):\n{}",
            String::from_utf8_lossy(&std::fs::read(&log).unwrap_or_default())
        );
    }
    let pid = pid_of("monitor", short).expect("the monitor's pid");
    let start = Instant::now();
    while !String::from_utf8_lossy(&std::fs::read(&log).unwrap_or_default()).contains("[finished]")
    {
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "the live view shows the run as finished"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    // ... and SIGTERM ends it cleanly.
    let st = Command::new("kill")
        .args(["-TERM", &pid.to_string()])
        .status()
        .unwrap();
    assert!(st.success());
    let start = Instant::now();
    let status = loop {
        if let Some(s) = tui.script.try_wait().unwrap() {
            break s;
        }
        assert!(
            start.elapsed() < Duration::from_secs(5),
            "the live view ignores SIGTERM"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(status.success(), "{status:?}");
    assert!(run_files(&id).is_empty(), "{:?}", run_files(&id));
}
