//! `supervisor run --attach`: the supervisor waits for stage processes started by hand (here: by
//! the test, from the command lines the supervisor prints), gives the in-process digest, and
//! when a hand-started stage is killed it says how to start it again, waits, and recovers.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use rfs_tests::{bin, config, read_summary, run_files, run_in_process, unique_run_id};

const SCENARIO: &str = "case1_l2_near_qn.toml";
const SHORT: [&str; 2] = ["--set", "steps=100"];

/// A stage the supervisor asked for: its name and how to start it.
struct Ask {
    stage: String,
    exe: String,
    scenario: String,
    run: String,
}

/// Parses `start the NAME stage:` and the command line printed after it.
fn parse_ask(stage_line: &str, cmd_line: &str) -> Option<Ask> {
    let stage = stage_line
        .strip_prefix("start the ")?
        .strip_suffix(" stage:")?
        .to_string();
    let toks: Vec<&str> = cmd_line.split_whitespace().collect();
    let after = |flag: &str| {
        toks.iter()
            .position(|t| *t == flag)
            .and_then(|i| toks.get(i + 1))
            .map(|s| s.to_string())
    };
    // `... SUPERVISOR stage NAME --scenario ...`: the supervisor's own executable runs the stage.
    let at = toks.iter().position(|t| *t == "stage")?;
    (toks.get(at + 1)? == &stage).then_some(())?;
    Some(Ask {
        exe: toks.get(at.checked_sub(1)?)?.to_string(),
        scenario: after("--scenario")?,
        run: after("--run")?,
        stage,
    })
}

fn start(ask: &Ask) -> Child {
    Command::new(&ask.exe)
        .args([
            "stage",
            &ask.stage,
            "--scenario",
            &ask.scenario,
            "--run",
            &ask.run,
        ])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap_or_else(|e| panic!("starting {}: {e}", ask.exe))
}

#[test]
fn attached_stages_give_the_in_process_digest_and_a_killed_one_is_asked_for_again() {
    let tmp = tempfile::tempdir().unwrap();
    let reference = run_in_process(&config(SCENARIO), &tmp.path().join("ref"), &SHORT);
    let out = tmp.path().join("run");
    let id = unique_run_id();
    let mut sup = Command::new(bin("supervisor"))
        .args(["run", config(SCENARIO).to_str().unwrap(), "--out"])
        .arg(&out)
        .args(SHORT)
        .args([
            "--quiet",
            "--attach",
            "--run-id",
            &id,
            "--tick-delay-ms",
            "20",
        ])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("supervisor");
    // Stage requests as the supervisor prints them.
    let (tx, rx) = mpsc::channel::<Ask>();
    let stderr = sup.stderr.take().unwrap();
    let said = std::sync::Arc::new(std::sync::Mutex::new(String::new()));
    let reader = {
        let said = said.clone();
        std::thread::spawn(move || {
            let mut prev = String::new();
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                if let Some(ask) = parse_ask(prev.trim(), line.trim()) {
                    let _ = tx.send(ask);
                }
                let mut all = said.lock().unwrap();
                all.push_str(&line);
                all.push('\n');
                prev = line;
            }
            said.lock().unwrap().clone()
        })
    };
    let next_ask = |what: &str| {
        rx.recv_timeout(Duration::from_secs(60))
            .unwrap_or_else(|_| {
                panic!(
                    "the supervisor never asked for {what}; it said:\n{}",
                    said.lock().unwrap()
                )
            })
    };
    let mut stages: Vec<(String, Child)> = Vec::new();
    for _ in 0..4 {
        let ask = next_ask("four stages");
        stages.push((ask.stage.clone(), start(&ask)));
    }
    let mut names: Vec<&str> = stages.iter().map(|s| s.0.as_str()).collect();
    names.sort();
    assert_eq!(names, ["controller", "filter", "plant", "sensor"]);

    // Let some ticks pass, then kill the controller the test started.
    std::thread::sleep(Duration::from_millis(400));
    let c = stages.iter_mut().find(|s| s.0 == "controller").unwrap();
    c.1.kill().unwrap();
    c.1.wait().unwrap();
    let started = Instant::now();
    let again = next_ask("the killed controller");
    assert_eq!(again.stage, "controller");
    assert!(
        started.elapsed() < Duration::from_secs(5),
        "{:?}",
        started.elapsed()
    );
    stages.push((again.stage.clone(), start(&again)));

    let status = sup.wait().unwrap();
    let log = reader.join().unwrap();
    for (_, mut c) in stages {
        let _ = c.kill();
        let _ = c.wait();
    }
    assert!(status.success(), "{log}");
    let s = read_summary(&out);
    assert_eq!(s["digest"], reference["digest"], "{log}");
    assert_eq!(s["pipeline"]["restarts"]["controller"], 1, "{log}");
    assert!(
        s["pipeline"]["events"][0]
            .as_str()
            .is_some_and(|e| e.contains("controller")),
        "{}",
        s["pipeline"]
    );
    assert!(run_files(&id).is_empty(), "{:?}", run_files(&id));
}
