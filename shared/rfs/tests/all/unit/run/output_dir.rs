//! The output directories' rules: what an output replaces, refuses and leaves; the lock; the size check.

use rfs::scenario::Scenario;
use std::fs::{self};
use std::path::Path;

use crate::unit::run::writer::{cols, err_of};
use rfs::run::output_dir::*;
use rfs::run::writer::RunWriter;

/// Every path under `dir` with its type and contents, sorted: equal before and after means
/// byte for byte untouched.
fn snapshot(dir: &Path) -> Vec<(String, String)> {
    fn walk(base: &Path, d: &Path, out: &mut Vec<(String, String)>) {
        for e in fs::read_dir(d).unwrap().flatten() {
            let p = e.path();
            let rel = p.strip_prefix(base).unwrap().display().to_string();
            let ty = e.file_type().unwrap();
            if ty.is_dir() {
                out.push((rel, "dir".into()));
                walk(base, &p, out);
            } else if ty.is_symlink() {
                out.push((rel, format!("link {:?}", fs::read_link(&p).unwrap())));
            } else {
                out.push((rel, format!("{:?}", fs::read(&p).unwrap())));
            }
        }
    }
    let mut v = Vec::new();
    walk(dir, dir, &mut v);
    v.sort();
    v
}

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// A finished output of `kind` at `out` holding `files`.
fn output(out: &Path, kind: OutputKind, files: &[&str]) {
    let d = AtomicDir::create(out, kind).unwrap();
    for f in files {
        fs::write(d.path().join(f), format!("{f} of {}", kind.name())).unwrap();
    }
    d.commit().unwrap();
}

#[test]
fn a_user_directory_with_a_summary_is_refused_and_left_byte_for_byte() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().join("D");
    fs::create_dir_all(d.join("sub")).unwrap();
    fs::write(d.join("notes.txt"), "x\n").unwrap();
    fs::write(d.join("summary.json"), "{}\n").unwrap();
    fs::write(d.join("sub/keep.bin"), [0u8, 1, 2]).unwrap();
    let before = snapshot(dir.path());
    for kind in [OutputKind::Run, OutputKind::Track, OutputKind::Scans] {
        let e = err_of(AtomicDir::create(&d, kind));
        assert!(e.contains(&d.display().to_string()), "{e}");
        assert!(e.contains(MANIFEST) && e.contains("refusing"), "{e}");
        assert!(check_output(&d, kind).is_err());
    }
    let e = err_of(RunWriter::create(&d, &cols(), ""));
    assert!(e.contains("refusing"), "{e}");
    assert_eq!(
        snapshot(dir.path()),
        before,
        "nothing changed, nothing left beside it"
    );
}

#[test]
fn a_previous_output_is_replaced_with_its_figures_and_only_them() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    output(
        &out,
        OutputKind::Run,
        &["summary.json", "ticks.csv", "old.csv"],
    );
    let m: Manifest =
        serde_json::from_str(&fs::read_to_string(out.join(MANIFEST)).unwrap()).unwrap();
    assert_eq!(m.kind, "run");
    assert_eq!(m.program, PROGRAM);
    assert_eq!(m.version, env!("CARGO_PKG_VERSION"));
    assert_eq!(m.files, ["old.csv", "summary.json", "ticks.csv"]);
    // `supervisor plot` adds figures/.
    fs::create_dir(out.join("figures")).unwrap();
    fs::write(out.join("figures/positions.png"), "png").unwrap();
    fs::write(out.join("figures/positions.svg"), "svg").unwrap();
    output(&out, OutputKind::Run, &["summary.json", "ticks.csv"]);
    assert_eq!(names(&out), [MANIFEST, "summary.json", "ticks.csv"]);
    assert_eq!(
        names(dir.path()),
        ["run"],
        "no lock, partial or old directory left"
    );
    // An empty directory is replaced too.
    let empty = dir.path().join("empty");
    fs::create_dir(&empty).unwrap();
    output(&empty, OutputKind::Track, &["summary.json"]);
    assert_eq!(names(&empty), [MANIFEST, "summary.json"]);
}

#[test]
fn anything_not_in_the_manifest_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    type Spoil = Box<dyn Fn(&Path)>;
    let cases: Vec<(&str, Spoil, &str)> = vec![
        (
            "an extra file",
            Box::new(|o| fs::write(o.join("notes.txt"), "mine").unwrap()),
            "notes.txt",
        ),
        (
            "an extra directory",
            Box::new(|o| fs::create_dir(o.join("sub")).unwrap()),
            "sub/",
        ),
        (
            "a listed name that is a directory now",
            Box::new(|o| {
                fs::remove_file(o.join("ticks.csv")).unwrap();
                fs::create_dir(o.join("ticks.csv")).unwrap();
            }),
            "ticks.csv/",
        ),
        (
            "a non-figure in figures/",
            Box::new(|o| {
                fs::create_dir(o.join("figures")).unwrap();
                fs::write(o.join("figures/a.png"), "png").unwrap();
                fs::write(o.join("figures/notes.txt"), "mine").unwrap();
            }),
            "figures/notes.txt",
        ),
        (
            "a directory in figures/",
            Box::new(|o| fs::create_dir_all(o.join("figures/mine")).unwrap()),
            "figures/mine/",
        ),
        (
            "a manifest of another kind",
            Box::new(|o| {
                let p = o.join(MANIFEST);
                let t = fs::read_to_string(&p)
                    .unwrap()
                    .replace("\"run\"", "\"scans\"");
                fs::write(p, t).unwrap();
            }),
            "holds a `scans` output",
        ),
        (
            "a manifest naming a path outside",
            Box::new(|o| {
                let p = o.join(MANIFEST);
                let t = fs::read_to_string(&p)
                    .unwrap()
                    .replace("\"ticks.csv\"", "\"../ticks.csv\"");
                fs::write(p, t).unwrap();
            }),
            "not a plain file name",
        ),
        (
            "a broken manifest",
            Box::new(|o| fs::write(o.join(MANIFEST), "{").unwrap()),
            "not a valid manifest",
        ),
        (
            "a manifest of another program",
            Box::new(|o| {
                let p = o.join(MANIFEST);
                let t = fs::read_to_string(&p).unwrap().replace(PROGRAM, "other");
                fs::write(p, t).unwrap();
            }),
            "another program",
        ),
    ];
    for (what, spoil, needle) in cases {
        if out.exists() {
            fs::remove_dir_all(&out).unwrap();
        }
        output(&out, OutputKind::Run, &["summary.json", "ticks.csv"]);
        spoil(&out);
        let before = snapshot(dir.path());
        let e = err_of(AtomicDir::create(&out, OutputKind::Run));
        assert!(e.contains(needle), "{what}: {e}");
        assert!(e.contains(&out.display().to_string()), "{what}: {e}");
        assert_eq!(snapshot(dir.path()), before, "{what}: left as it was");
    }
}

#[test]
fn an_output_never_replaces_one_of_another_kind() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("D");
    output(&out, OutputKind::Run, &["summary.json"]);
    let before = snapshot(dir.path());
    for kind in [OutputKind::Track, OutputKind::Scans] {
        let e = err_of(AtomicDir::create(&out, kind));
        assert!(e.contains("holds a `run` output"), "{e}");
        assert!(
            e.contains(&format!("a `{}` output never replaces it", kind.name())),
            "{e}"
        );
    }
    assert_eq!(snapshot(dir.path()), before);
}

#[test]
fn symlinks_and_files_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("file");
    fs::write(&file, "x").unwrap();
    assert!(err_of(AtomicDir::create(&file, OutputKind::Run)).contains("not a directory"));
    #[cfg(unix)]
    {
        let real = dir.path().join("real");
        output(&real, OutputKind::Run, &["summary.json"]);
        let link = dir.path().join("link");
        std::os::unix::fs::symlink(&real, &link).unwrap();
        let before = snapshot(dir.path());
        let e = err_of(AtomicDir::create(&link, OutputKind::Run));
        assert!(e.contains("symbolic link"), "{e}");
        assert_eq!(snapshot(dir.path()), before);
    }
}

#[test]
fn a_second_writer_is_refused_while_the_first_writes() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let first = AtomicDir::create(&out, OutputKind::Run).unwrap();
    let e = err_of(AtomicDir::create(&out, OutputKind::Run));
    assert!(e.contains("in use"), "{e}");
    assert!(e.contains(&format!("pid {}", std::process::id())), "{e}");
    // Another place in the same parent is not affected.
    drop(AtomicDir::create(&dir.path().join("other"), OutputKind::Run).unwrap());
    fs::write(first.path().join("summary.json"), "{}").unwrap();
    first.commit().unwrap();
    assert_eq!(names(dir.path()), ["run"], "the lock file is gone");
    // Free again.
    output(&out, OutputKind::Run, &["summary.json"]);
}

#[test]
fn errors_and_panics_remove_the_partial_directory_and_the_lock() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    output(&out, OutputKind::Run, &["summary.json"]);
    let before = snapshot(dir.path());
    let r = std::panic::catch_unwind(|| {
        let d = AtomicDir::create(&out, OutputKind::Run).unwrap();
        fs::write(d.path().join("ticks.csv"), "half").unwrap();
        assert_eq!(
            names(dir.path()).len(),
            3,
            "run, its lock, the partial directory"
        );
        panic!("mid-run");
    });
    assert!(r.is_err());
    assert_eq!(
        snapshot(dir.path()),
        before,
        "the previous output is untouched"
    );
    // A commit that is refused (the place changed meanwhile) leaves nothing either.
    let d = AtomicDir::create(&out, OutputKind::Run).unwrap();
    fs::write(out.join("notes.txt"), "written during the run").unwrap();
    let before = snapshot(dir.path());
    let e = err_of(d.commit());
    assert!(e.contains("notes.txt"), "{e}");
    assert_ne!(snapshot(dir.path()), before);
    let mut left = names(dir.path());
    left.retain(|n| n != "run");
    assert!(left.is_empty(), "{left:?}");
    assert!(out.join("notes.txt").exists() && out.join("summary.json").exists());
}

#[test]
fn the_size_estimate_is_close_from_above_and_reads_well() {
    let cfg = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/case1_l2q_qn.toml");
    let s = Scenario::load(&cfg, &[]).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    rfs::run::run_in_process(&s, &out, &mut |_, _| {}).unwrap();
    let written: u64 = fs::read_dir(&out)
        .unwrap()
        .flatten()
        .map(|e| e.metadata().unwrap().len())
        .sum();
    let est = estimate_run_bytes(&s);
    assert!(
        est >= written as f64 && est < 3.0 * written as f64 + 65536.0,
        "estimate {est} for {written} bytes written"
    );
    let big = Scenario::load(&cfg, &["steps=1000000000000".into()]).unwrap();
    let e = estimate_run_bytes(&big);
    assert!(e > 1e14, "{e}");
    assert_eq!(human_bytes(2.1e12), "2.1 TB");
    assert_eq!(human_bytes(80.4e9), "80 GB");
    assert_eq!(human_bytes(512.0), "512 B");
    assert_eq!(human_bytes(999.6e3), "1000 kB");
    assert!(available_space(dir.path()).is_some_and(|b| b > 0));
    let e = err_of(check_run_output(&big, &out));
    assert!(
        e.contains("run needs about") && e.contains("for 1000000000000 ticks"),
        "{e}"
    );
    assert!(e.contains("free"), "{e}");
}
