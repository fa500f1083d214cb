//! A stage started by hand with no supervisor says what it waits for, and for how long, and
//! leaves no files when stopped with SIGTERM.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};

use rfs_tests::{bin, config, run_files, unique_run_id};

#[test]
fn a_lone_stage_says_what_it_waits_for_and_leaves_nothing_after_sigterm() {
    let id = unique_run_id();
    let mut child = Command::new(bin("plant"))
        .args([
            "--scenario",
            config("cw77_perfect.toml").to_str().unwrap(),
            "--run",
            &id,
        ])
        .stdin(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
    let first = lines.next().expect("a line").unwrap();
    assert!(
        first.contains("waiting up to 30 s") && first.contains("supervisor"),
        "{first}"
    );
    let st = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(st.success());
    let rest: Vec<String> = lines.map_while(Result::ok).collect();
    assert!(!child.wait().unwrap().success());
    assert!(rest.iter().any(|l| l.contains("SIGTERM")), "{rest:?}");
    assert_eq!(run_files(&id), Vec::<std::path::PathBuf>::new());
}
