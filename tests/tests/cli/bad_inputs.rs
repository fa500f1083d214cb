//! The corpus of bad inputs in `tests/data/bad/`: each file is refused at once (no hang, no
//! memory exhaustion) with a message that names the file and contains the substring of its
//! first line, `# error: <substring>`, and leaves no output directory behind.
//! - `*.toml`: a scenario, run with `supervisor run FILE --in-process`;
//! - `*.scans.jsonl`: scans, tracked with `config/vo_lgcv.toml`;
//! - `*.truth.jsonl`: truth for the valid scans of `ok.scans`, tracked the same way.
//!
//! The header line is removed from scans and truth files before they are read (JSON lines have
//! no comments), so their line numbers in messages count from the first record.

use rfs_tests::{bin, config, workspace_root};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// Runs the supervisor with `args`, killing it (and failing) after `limit`.
pub(crate) fn supervisor_within(args: &[&str], limit: Duration) -> (Output, Duration) {
    // Built on first use: the clock starts after the build.
    let exe = bin("supervisor");
    let start = Instant::now();
    let mut child = Command::new(exe)
        .args(args)
        .env("IOX2_LOG_LEVEL", "Error")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("starting the supervisor");
    loop {
        if child.try_wait().expect("waiting").is_some() {
            break;
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let o = child.wait_with_output().unwrap();
            panic!(
                "supervisor {args:?} still ran after {limit:?}; stderr:\n{}",
                String::from_utf8_lossy(&o.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let elapsed = start.elapsed();
    (child.wait_with_output().unwrap(), elapsed)
}

fn corpus() -> PathBuf {
    workspace_root().join("tests/data/bad")
}

/// The substring of the `# error: ` first line of `text`.
fn expected(file: &Path, text: &str) -> String {
    text.lines()
        .next()
        .and_then(|l| l.strip_prefix("# error: "))
        .unwrap_or_else(|| panic!("{}: the first line must be `# error: ...`", file.display()))
        .trim()
        .to_string()
}

/// `text` without its header line.
fn body(text: &str) -> &str {
    text.split_once('\n').map_or("", |(_, rest)| rest)
}

#[test]
fn every_bad_input_of_the_corpus_is_refused_with_its_message() {
    let _serial = rfs_tests::serial();
    let mut files: Vec<PathBuf> = std::fs::read_dir(corpus())
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    let tmp = tempfile::tempdir().unwrap();
    let mut checked = 0;
    for (i, f) in files.iter().enumerate() {
        let name = f.file_name().unwrap().to_string_lossy().into_owned();
        let out = tmp.path().join(format!("out{i}"));
        let text = std::fs::read_to_string(f).unwrap();
        let (args, named): (Vec<String>, String) = if name.ends_with(".toml") {
            (
                vec![
                    "run".into(),
                    f.display().to_string(),
                    "--in-process".into(),
                    "--quiet".into(),
                    "--out".into(),
                    out.display().to_string(),
                ],
                name.clone(),
            )
        } else if name.ends_with(".scans.jsonl") || name.ends_with(".truth.jsonl") {
            let data = tmp.path().join(&name);
            std::fs::write(&data, body(&text)).unwrap();
            let (scans, truth) = if name.ends_with(".scans.jsonl") {
                (data.clone(), None)
            } else {
                (corpus().join("ok.scans"), Some(data.clone()))
            };
            let mut a = vec![
                "track".into(),
                config("vo_lgcv.toml").display().to_string(),
                "--scans".into(),
                scans.display().to_string(),
                "--out".into(),
                out.display().to_string(),
            ];
            if let Some(t) = truth {
                a.extend(["--truth".into(), t.display().to_string()]);
            }
            (a, name.clone())
        } else {
            // ok.scans: the valid scans the truth files go with.
            continue;
        };
        let want = expected(f, &text);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let (o, took) = supervisor_within(&args, Duration::from_secs(30));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{name}: accepted");
        assert!(
            err.contains(&want),
            "{name}: the message should contain `{want}`:\n{err}"
        );
        assert!(
            err.contains(&named),
            "{name}: the message should name the file:\n{err}"
        );
        assert!(!err.contains("panicked"), "{name}: {err}");
        assert!(!out.exists(), "{name}: an output directory was left behind");
        eprintln!("{name}: refused in {:.2} s", took.as_secs_f64());
        checked += 1;
    }
    assert!(checked >= 20, "only {checked} files in the corpus");
}
