//! A scenario for tracking alone (`config/vo_track.toml`: `dt`, `[model]`, `[sensor]`, `[filter]`)
//! tracks recorded scans as the full scenario does; `scans` and `run` refuse it and say why.

use rfs_tests::{config, supervisor};

fn ok(args: &[&str]) -> String {
    let o = supervisor(args);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{args:?}: {err}");
    err
}

#[test]
fn a_track_only_scenario_tracks_like_the_full_one() {
    let tmp = tempfile::tempdir().unwrap();
    let p = |n: &str| tmp.path().join(n).to_str().unwrap().to_string();
    let full = config("vo_lgcv.toml");
    let only = config("vo_track.toml");
    ok(&["scans", full.to_str().unwrap(), "--out", &p("data")]);
    let scans = p("data/scans.jsonl");
    let truth = p("data/truth.jsonl");
    for (scenario, out) in [(&full, "a"), (&only, "b")] {
        ok(&[
            "track",
            scenario.to_str().unwrap(),
            "--scans",
            &scans,
            "--truth",
            &truth,
            "--out",
            &p(out),
        ]);
    }
    let a = std::fs::read_to_string(tmp.path().join("a/estimates.jsonl")).unwrap();
    let b = std::fs::read_to_string(tmp.path().join("b/estimates.jsonl")).unwrap();
    assert_eq!(a.lines().count(), 100);
    assert!(a == b, "the track-only scenario's estimates differ");

    for cmd in ["scans", "run"] {
        let out = p(cmd);
        let mut args = vec![cmd, only.to_str().unwrap(), "--out", &out];
        if cmd == "run" {
            args.push("--in-process");
        }
        let o = supervisor(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{cmd} ran a track-only scenario");
        assert!(
            err.contains("no agents") && err.contains("can only be tracked"),
            "{cmd}: {err}"
        );
        assert!(!tmp.path().join(cmd).exists());
    }
}
