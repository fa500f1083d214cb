//! Output directories as a user meets them: a directory the program did not write is refused and
//! left byte for byte; a previous output of the same kind is replaced; `track` never replaces a
//! run; two runs racing for one `--out` give one run and one "in use"; SIGINT/SIGTERM of an
//! in-process run leave nothing; a run too large for its disk is refused before it starts.

use rfs_tests::{bin, config, read_summary, run_in_process, supervisor};
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// Every path under `dir` with its type and contents, sorted: equal before and after means
/// byte for byte untouched (and nothing added beside it).
fn snapshot(dir: &Path) -> Vec<(String, String)> {
    fn walk(base: &Path, d: &Path, out: &mut Vec<(String, String)>) {
        for e in std::fs::read_dir(d).unwrap().flatten() {
            let p = e.path();
            let rel = p.strip_prefix(base).unwrap().display().to_string();
            let ty = e.file_type().unwrap();
            if ty.is_dir() {
                out.push((rel, "dir".into()));
                walk(base, &p, out);
            } else {
                out.push((rel, format!("{:?}", std::fs::read(&p).unwrap())));
            }
        }
    }
    let mut v = Vec::new();
    walk(dir, dir, &mut v);
    v.sort();
    v
}

/// The names in `dir`, sorted.
fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn run_args<'a>(scenario: &'a str, out: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut a = vec!["run", scenario, "--out", out, "--quiet"];
    a.extend_from_slice(extra);
    a
}

#[test]
fn a_user_directory_with_a_summary_is_refused_and_left_byte_for_byte() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path().join("D");
    std::fs::create_dir_all(d.join("sub")).unwrap();
    std::fs::write(d.join("notes.txt"), "x\n").unwrap();
    std::fs::write(d.join("summary.json"), "{}\n").unwrap();
    std::fs::write(d.join("sub/data.csv"), "1,2,3\n").unwrap();
    let before = snapshot(tmp.path());
    let scen = config("case1_l2q_qn.toml");
    let (scen, ds) = (scen.to_str().unwrap(), d.to_str().unwrap());
    for mode in [&["--in-process"][..], &[][..]] {
        let o = supervisor(&run_args(scen, ds, mode));
        let err = stderr(&o);
        assert!(!o.status.success(), "{mode:?}: must fail");
        assert!(
            err.contains(ds),
            "{mode:?}: the message names the directory:\n{err}"
        );
        assert!(
            err.contains("refusing to replace it") && err.contains(".rfs-output.json"),
            "{mode:?}: the message says why:\n{err}"
        );
        assert!(!err.contains("panicked"), "{err}");
        assert_eq!(snapshot(tmp.path()), before, "{mode:?}: left byte for byte");
    }
    // Neither may scans nor track write there.
    let vo = config("vo_lgcv.toml");
    let o = supervisor(&["scans", vo.to_str().unwrap(), "--out", ds]);
    assert!(
        !o.status.success() && stderr(&o).contains("refusing"),
        "{}",
        stderr(&o)
    );
    assert_eq!(snapshot(tmp.path()), before, "scans: left byte for byte");
}

#[test]
fn a_previous_run_is_replaced_by_a_new_run_figures_included() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let scen = config("case1_l2q_qn.toml");
    let first = run_in_process(&scen, &out, &["--set", "steps=10"]);
    // `supervisor plot` adds figures/; the next run replaces them too.
    let o = supervisor(&["plot", out.to_str().unwrap()]);
    assert!(o.status.success(), "plot failed:\n{}", stderr(&o));
    assert!(out.join("figures").is_dir());
    let second = run_in_process(&scen, &out, &[]);
    assert_ne!(first["digest"], second["digest"]);
    let fresh = run_in_process(&scen, &tmp.path().join("fresh"), &[]);
    assert_eq!(second["digest"], fresh["digest"], "the new run, complete");
    assert_eq!(read_summary(&out)["digest"], second["digest"]);
    assert_eq!(
        names(&out),
        [
            ".rfs-output.json",
            "agents.csv",
            "estimates.csv",
            "scenario.toml",
            "summary.json",
            "targets.csv",
            "ticks.csv",
            "timing.csv"
        ],
        "the old figures are gone with the old run"
    );
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join(".rfs-output.json")).unwrap())
            .unwrap();
    assert_eq!(m["kind"], "run");
    assert_eq!(m["files"].as_array().unwrap().len(), 7);
    assert_eq!(
        names(tmp.path()),
        ["fresh", "run"],
        "no lock, partial or old directory left"
    );
    // A run with a file of the user's added is no longer only ours: refused, untouched.
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    let before = snapshot(tmp.path());
    let o = supervisor(&run_args(
        scen.to_str().unwrap(),
        out.to_str().unwrap(),
        &["--in-process"],
    ));
    assert!(!o.status.success());
    assert!(stderr(&o).contains("notes.txt"), "{}", stderr(&o));
    assert_eq!(snapshot(tmp.path()), before);
}

#[test]
fn track_over_a_run_directory_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    let data = tmp.path().join("data");
    run_in_process(&config("case1_l2q_qn.toml"), &run, &[]);
    let vo = config("vo_lgcv.toml");
    let vo = vo.to_str().unwrap();
    let o = supervisor(&["scans", vo, "--out", data.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let before = snapshot(tmp.path());
    let scans = data.join("scans.jsonl");
    let o = supervisor(&[
        "track",
        vo,
        "--scans",
        scans.to_str().unwrap(),
        "--out",
        run.to_str().unwrap(),
    ]);
    let err = stderr(&o);
    assert!(!o.status.success(), "track must not replace a run");
    assert!(
        err.contains(run.to_str().unwrap())
            && err.contains("holds a `run` output, and a `track` output never replaces it"),
        "{err}"
    );
    // Nor scans over a run, nor a run over scans.
    let o = supervisor(&["scans", vo, "--out", run.to_str().unwrap()]);
    assert!(!o.status.success() && stderr(&o).contains("`run` output"));
    let c1 = config("case1_l2q_qn.toml");
    let o = supervisor(&run_args(
        c1.to_str().unwrap(),
        data.to_str().unwrap(),
        &["--in-process"],
    ));
    assert!(
        !o.status.success() && stderr(&o).contains("`scans` output"),
        "{}",
        stderr(&o)
    );
    assert_eq!(snapshot(tmp.path()), before, "all left byte for byte");
    // track over a track output is fine.
    let tr = tmp.path().join("track");
    for _ in 0..2 {
        let o = supervisor(&[
            "track",
            vo,
            "--scans",
            scans.to_str().unwrap(),
            "--out",
            tr.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
}

#[test]
fn two_runs_racing_for_one_out_give_one_run_and_one_in_use() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let scen = config("cw77_perfect.toml");
    // About a second each in release: the two certainly overlap.
    let args = run_args(
        scen.to_str().unwrap(),
        out.to_str().unwrap(),
        &["--in-process", "--set", "steps=30"],
    );
    for pair in 0..3 {
        let spawn = || {
            Command::new(bin("supervisor"))
                .args(&args)
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        };
        let (a, b) = (spawn(), spawn());
        let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
        let ok: Vec<&Output> = [&a, &b]
            .into_iter()
            .filter(|o| o.status.success())
            .collect();
        let failed: Vec<&Output> = [&a, &b]
            .into_iter()
            .filter(|o| !o.status.success())
            .collect();
        assert_eq!(
            ok.len(),
            1,
            "pair {pair}: exactly one succeeds:\n{}\n{}",
            stderr(&a),
            stderr(&b)
        );
        let err = stderr(failed[0]);
        assert!(
            err.contains("in use") && err.contains(out.to_str().unwrap()),
            "{err}"
        );
        assert_eq!(
            names(tmp.path()),
            ["run"],
            "pair {pair}: nothing left beside it"
        );
        assert!(read_summary(&out)["digest"].is_string());
    }
}

/// Runs `cmd` (stdout and stderr captured); a run still going after `limit` is killed and fails
/// the test (a refusal must come up front, not after the disk fills).
fn within(limit: Duration, cmd: &mut Command) -> Output {
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let started = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if started.elapsed() > limit {
            let _ = child.kill();
            let o = child.wait_with_output().unwrap();
            panic!("still running after {limit:?}: {}", stderr(&o));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

/// Starts an in-process cw77 run into `out`, waits until it writes, sends `signal`; returns the
/// exit code and stderr.
fn signalled_run(out: &Path, signal: &str) -> (Option<i32>, String) {
    let scen = config("cw77_imperfect.toml");
    let child = Command::new(bin("supervisor"))
        .args(run_args(
            scen.to_str().unwrap(),
            out.to_str().unwrap(),
            &["--in-process"],
        ))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let parent = out.parent().unwrap();
    let started = Instant::now();
    while !names(parent).iter().any(|n| n.contains(".partial-")) {
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "the run never started writing"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(1000));
    let st = Command::new("kill")
        .args([&format!("-{signal}"), &child.id().to_string()])
        .status()
        .unwrap();
    assert!(st.success());
    let o = child.wait_with_output().unwrap();
    (o.status.code(), stderr(&o))
}

#[test]
fn sigint_or_sigterm_of_an_in_process_run_leaves_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let (code, err) = signalled_run(&out, "INT");
    assert_eq!(code, Some(130), "{err}");
    assert!(err.contains("stopped by SIGINT"), "{err}");
    assert_eq!(
        names(tmp.path()),
        Vec::<String>::new(),
        "nothing left in the parent of --out"
    );
    // With a previous run in place: SIGTERM, and the previous run is untouched.
    run_in_process(&config("cw77_imperfect.toml"), &out, &["--set", "steps=2"]);
    let before = snapshot(tmp.path());
    let (code, err) = signalled_run(&out, "TERM");
    assert_eq!(code, Some(143), "{err}");
    assert!(err.contains("stopped by SIGTERM"), "{err}");
    assert_eq!(
        snapshot(tmp.path()),
        before,
        "the previous run is as it was"
    );
}

#[test]
fn a_run_too_large_for_its_disk_is_refused_with_the_estimate() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let scen = config("cw77_imperfect.toml");
    for mode in [&["--in-process"][..], &[][..]] {
        let mut extra = vec!["--set", "steps=1000000000000"];
        extra.extend_from_slice(mode);
        let o = within(
            Duration::from_secs(20),
            Command::new(bin("supervisor")).args(run_args(
                scen.to_str().unwrap(),
                out.to_str().unwrap(),
                &extra,
            )),
        );
        let err = stderr(&o);
        assert!(!o.status.success(), "{mode:?}: must be refused");
        assert!(
            err.contains("run needs about")
                && err.contains("for 1000000000000 ticks")
                && err.contains("free"),
            "{mode:?}: {err}"
        );
        assert!(
            err.contains(" PB ") || err.contains(" TB ") || err.contains(" EB "),
            "{mode:?}: the estimate in large units: {err}"
        );
        assert_eq!(
            names(tmp.path()),
            Vec::<String>::new(),
            "{mode:?}: nothing written"
        );
    }
}
