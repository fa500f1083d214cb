//! iceoryx2's own messages go through tracing: `RUST_LOG` governs them (target `iceoryx2`), they
//! have the format of every other line, and an ordinary command prints none of them.

use rfs_tests::{bin, config};

/// A short pipeline run (every stage opens its iceoryx2 services) and its stderr.
fn pipeline_run(rust_log: Option<&str>) -> String {
    let tmp = tempfile::tempdir().unwrap();
    let mut cmd = std::process::Command::new(bin("supervisor"));
    cmd.arg("run")
        .arg(config("case1_l2q_qn.toml"))
        .arg("--out")
        .arg(tmp.path().join("run"))
        .args(["--set", "steps=2"])
        .env_remove("IOX2_LOG_LEVEL");
    match rust_log {
        Some(v) => cmd.env("RUST_LOG", v),
        None => cmd.env_remove("RUST_LOG"),
    };
    let o = cmd.output().expect("supervisor run");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn an_ordinary_command_prints_no_iceoryx2_message() {
    let err = pipeline_run(None);
    assert!(!err.contains("No config file"), "{err}");
    assert!(!err.lines().any(console_format), "{err}");
}

/// iceoryx2's own console format: `[W] "origin" | message`, maybe after a counter.
fn console_format(l: &str) -> bool {
    let l = l.trim_start_matches(|c: char| c.is_ascii_digit() || c == ' ');
    let b = l.as_bytes();
    b.len() > 4 && b[0] == b'[' && b"TDIWEF".contains(&b[1]) && b[2] == b']' && b[3] == b' '
}

#[test]
fn rust_log_shows_iceoryx2_messages_in_the_tracing_format() {
    let err = pipeline_run(Some("warn,iceoryx2=debug"));
    let ours: Vec<&str> = err.lines().filter(|l| l.contains(" origin=")).collect();
    assert!(
        !ours.is_empty(),
        "no iceoryx2 message with RUST_LOG=warn,iceoryx2=debug:\n{err}"
    );
    // tracing's format: the supervisor's lines start with a timestamp, the stages' (which it
    // forwards) with `[stage]`; then the level.
    for l in &ours {
        let stamped = l
            .get(..4)
            .is_some_and(|y| y.bytes().all(|b| b.is_ascii_digit()));
        let forwarded = ["[plant] ", "[sensor] ", "[filter] ", "[controller] "]
            .iter()
            .any(|p| l.starts_with(p));
        assert!(stamped || forwarded, "{l}");
        assert!(
            [" TRACE ", " DEBUG ", " INFO ", " WARN ", " ERROR "]
                .iter()
                .any(|lvl| l.contains(lvl)),
            "{l}"
        );
        assert!(!console_format(l), "{l}");
    }
    // The missing config file is not a warning here.
    assert!(
        !err.lines()
            .any(|l| l.contains("No config file") && l.contains(" WARN ")),
        "{err}"
    );
}
