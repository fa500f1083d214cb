//! Recorded scans and truth: unknown keys are errors naming the file and line, truth that does not
//! match the scans names both files and lines, and empty scans say so.

use rfs::phd::io::{
    parse_scans, parse_truth, read_estimates, read_scans_recorded, read_truth_recorded,
    write_scans, write_truth,
};
use rfs::run::tracking::{simulate_scans, track, track_recorded};
use rfs::scenario::Scenario;

fn vo() -> Scenario {
    Scenario::load(&crate::support::config("vo_lgcv.toml"), &[]).unwrap()
}

#[test]
fn unknown_or_repeated_keys_in_scan_and_truth_lines_are_errors() {
    let ok = "{\"k\": 0, \"t\": 0.0, \"z\": [[1, 2]]}\n";
    let e = parse_scans(
        "scans.jsonl",
        format!("{ok}\n{{\"k\": 1, \"t\": 1.0, \"z\": [], \"Z\": [[1, 2]]}}\n").as_bytes(),
        Some(2),
    )
    .unwrap_err()
    .to_string();
    assert_eq!(
        e,
        "scans.jsonl:3: unknown key \"Z\" (expected \"k\", \"t\", \"z\")"
    );
    let e = parse_scans(
        "scans.jsonl",
        "{\"k\": 0, \"t\": 0.0, \"z\": [], \"k\": 1}\n".as_bytes(),
        Some(2),
    )
    .unwrap_err()
    .to_string();
    assert_eq!(e, "scans.jsonl:1: duplicate key \"k\"");
    // A typo of an optional key would otherwise drop the identities without a word.
    let e = parse_truth(
        "truth.jsonl",
        "{\"k\": 0, \"t\": 0.0, \"x\": [[1, 2, 3, 4]], \"ids\": [7]}\n".as_bytes(),
        Some(4),
    )
    .unwrap_err()
    .to_string();
    assert_eq!(
        e,
        "truth.jsonl:1: unknown key \"ids\" (expected \"k\", \"t\", \"x\", \"id\")"
    );
    let t = parse_truth(
        "truth.jsonl",
        "{\"k\": 0, \"t\": 0.0, \"x\": [[1, 2, 3, 4]], \"id\": [7]}\n".as_bytes(),
        Some(4),
    )
    .unwrap();
    assert_eq!(t[0].id, Some(vec![7]));
}

#[test]
fn truth_that_does_not_match_the_scans_names_the_files_and_lines() {
    let s = vo();
    let (scans, truth) = simulate_scans(&s).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let sp = dir.path().join("scans.jsonl");
    let tp = dir.path().join("truth.jsonl");
    write_scans(&sp, &scans[..20]).unwrap();
    // Truth with k = 7 missing: line 8 holds k = 8 against the scan k = 7. A blank line first,
    // so lines and indices differ.
    let mut t: Vec<_> = truth[..20].to_vec();
    t.remove(7);
    write_truth(&tp, &t).unwrap();
    let text = std::fs::read_to_string(&tp).unwrap();
    std::fs::write(&tp, format!("\n{text}")).unwrap();
    let rs = read_scans_recorded(&sp, Some(2)).unwrap();
    let rt = read_truth_recorded(&tp, Some(4)).unwrap();
    assert_eq!(rt.lines[0], 2);
    let out = dir.path().join("out");
    let e = track_recorded(&s, &rs, Some(&rt), &out)
        .unwrap_err()
        .to_string();
    assert_eq!(
        e,
        format!(
            "{}:9: k 8 does not match the scan on {}:8 (k 7): truth frames must match the scans one for one",
            tp.display(),
            sp.display()
        )
    );
    // Truth running past the scans, and scans running past the truth.
    write_truth(&tp, &truth[..21]).unwrap();
    let rt = read_truth_recorded(&tp, Some(4)).unwrap();
    let e = track_recorded(&s, &rs, Some(&rt), &out)
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with(&format!(
            "{}:21: k 20 has no scan ({} ends after 20 scans)",
            tp.display(),
            sp.display()
        )),
        "{e}"
    );
    write_truth(&tp, &truth[..19]).unwrap();
    let rt = read_truth_recorded(&tp, Some(4)).unwrap();
    let e = track_recorded(&s, &rs, Some(&rt), &out)
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with(&format!(
            "{}: ends after line 19 (19 frames), but the scan on {}:20 (k 19) has no truth frame",
            tp.display(),
            sp.display()
        )),
        "{e}"
    );
    assert!(!out.exists(), "nothing written");
    // Matching: tracked, estimates for every scan.
    write_truth(&tp, &truth[..20]).unwrap();
    let rt = read_truth_recorded(&tp, Some(4)).unwrap();
    track_recorded(&s, &rs, Some(&rt), &out).unwrap();
    assert_eq!(
        read_estimates(&out.join("estimates.jsonl"), Some(4))
            .unwrap()
            .len(),
        20
    );
}

#[test]
fn empty_scans_are_reported_as_empty() {
    let s = vo();
    let (_, truth) = simulate_scans(&s).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let sp = dir.path().join("scans.jsonl");
    std::fs::write(&sp, "\n\n").unwrap();
    let tp = dir.path().join("truth.jsonl");
    write_truth(&tp, &truth).unwrap();
    let rs = read_scans_recorded(&sp, Some(2)).unwrap();
    let rt = read_truth_recorded(&tp, Some(4)).unwrap();
    let out = dir.path().join("out");
    let want = format!(
        "{}: no scans: the scans are empty (nothing to track)",
        sp.display()
    );
    let e = track_recorded(&s, &rs, Some(&rt), &out).unwrap_err();
    assert_eq!(e.to_string(), want);
    let e = track_recorded(&s, &rs, None, &out).unwrap_err();
    assert_eq!(e.to_string(), want);
    let e = track(&s, &[], Some(&truth), &out).unwrap_err();
    assert_eq!(
        e.to_string(),
        "scans: no scans: the scans are empty (nothing to track)"
    );
    assert!(!out.exists());
}
