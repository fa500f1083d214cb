//! `[model] kind = "linear"` as a user runs it: `supervisor scans` and `track` on
//! config/cw_inplane_track.toml (in-plane Clohessy-Wiltshire written as its discrete F), Vo's CV
//! model written as an explicit F, and bad models rejected with the key named.

use rfs_tests::{config, read_summary, supervisor};
use serde_json::Value;
use std::path::Path;

fn lines(p: &Path) -> Vec<Value> {
    std::fs::read_to_string(p)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn matrix(v: &Value) -> Vec<Vec<f64>> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|r| {
            r.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        })
        .collect()
}

fn ok(args: &[&str]) {
    let o = supervisor(args);
    assert!(
        o.status.success(),
        "supervisor {args:?}:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

fn track(scen: &Path, data: &Path, out: &Path, set: &[&str]) {
    let (scans, truth) = (data.join("scans.jsonl"), data.join("truth.jsonl"));
    let mut a = vec![
        "track",
        scen.to_str().unwrap(),
        "--scans",
        scans.to_str().unwrap(),
        "--truth",
        truth.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    for s in set {
        a.extend_from_slice(&["--set", s]);
    }
    ok(&a);
}

const CV_F_10S: &str = "model.transition=[[1.0, 0.0, 10.0, 0.0], [0.0, 1.0, 0.0, 10.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]";

#[test]
fn cw_inplane_scans_are_tracked_end_to_end() {
    let dir = tempfile::tempdir().unwrap();
    let (data, out, wrong) = (
        dir.path().join("data"),
        dir.path().join("track"),
        dir.path().join("wrong"),
    );
    let scen = config("cw_inplane_track.toml");
    ok(&[
        "scans",
        scen.to_str().unwrap(),
        "--out",
        data.to_str().unwrap(),
    ]);
    track(&scen, &data, &out, &[]);
    let truth = lines(&data.join("truth.jsonl"));
    let est = lines(&out.join("estimates.jsonl"));
    assert_eq!((truth.len(), est.len()), (100, 100));
    assert_eq!(truth[0]["x"].as_array().unwrap().len(), 40);
    assert_eq!(truth[99]["x"].as_array().unwrap().len(), 80);
    // OSPA from the files (c = 50 m, p = 1, over x and y), from k = 30 (every deployment seen).
    let mut sum = 0.0;
    for k in 30..100 {
        let x = matrix(&truth[k]["x"]);
        let e = matrix(&est[k]["x"]);
        sum += rfs::metrics::ospa(&x, &e, &[0, 1], 50.0, 1.0)
            .unwrap()
            .distance;
    }
    let ospa_late = sum / 70.0;
    let s = read_summary(&out);
    let ospa = s["tracking"]["ospa_mean"].as_f64().unwrap();
    eprintln!("cw_inplane_track: OSPA mean {ospa:.3} m (all scans), {ospa_late:.3} m (k >= 30)");
    assert!(ospa < 6.0, "{}", s["tracking"]);
    assert!(ospa_late < 6.0, "{ospa_late}");
    // Each extracted state with its component's weight and 4 x 4 covariance.
    for e in &est {
        let n = e["x"].as_array().unwrap().len();
        let w = e["w"].as_array().unwrap();
        let p = e["P"].as_array().unwrap();
        assert_eq!((w.len(), p.len()), (n, n), "k {}", e["k"]);
        for (wi, pi) in w.iter().zip(p) {
            assert!(wi.as_f64().unwrap() > 0.5);
            let m = matrix(pi);
            assert!(m.len() == 4 && m.iter().all(|r| r.len() == 4));
            for (r, row) in m.iter().enumerate() {
                assert!(row[r] > 0.0);
                for (c, v) in row.iter().enumerate() {
                    assert_eq!(*v, m[c][r], "P is symmetric");
                }
            }
        }
    }
    // The same scans with the orbital dynamics left out (constant velocity): the bound fails.
    track(&scen, &data, &wrong, &[CV_F_10S]);
    let w = read_summary(&wrong)["tracking"]["ospa_mean"]
        .as_f64()
        .unwrap();
    eprintln!("with constant velocity instead: OSPA mean {w:.3} m");
    assert!(w > 6.0, "{w}");
}

#[test]
fn vo_written_as_an_explicit_linear_model_gives_the_same_estimates() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let scen = config("vo_lgcv.toml");
    ok(&[
        "scans",
        scen.to_str().unwrap(),
        "--out",
        data.to_str().unwrap(),
    ]);
    let (a, b) = (dir.path().join("cv"), dir.path().join("linear"));
    track(&scen, &data, &a, &[]);
    track(
        &scen,
        &data,
        &b,
        &[
            "model.kind=linear",
            "model.transition=[[1.0, 1.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 1.0], [0.0, 0.0, 0.0, 1.0]]",
            "model.control=[[0.5, 0.0], [1.0, 0.0], [0.0, 0.5], [0.0, 1.0]]",
            "model.positions=[0, 2]",
        ],
    );
    let ea = std::fs::read(a.join("estimates.jsonl")).unwrap();
    let eb = std::fs::read(b.join("estimates.jsonl")).unwrap();
    assert!(!ea.is_empty() && ea == eb, "estimates differ");
    assert_eq!(read_summary(&a)["tracking"], read_summary(&b)["tracking"]);
}

#[test]
fn a_bad_linear_model_is_rejected_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let scans = dir.path().join("scans.jsonl");
    std::fs::write(&scans, "{\"k\": 0, \"t\": 0.0, \"z\": [[1.0, 2.0]]}\n").unwrap();
    let scen = config("vo_lgcv.toml");
    let base = [
        "model.kind=linear",
        "model.transition=[[1.0, 1.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 1.0], [0.0, 0.0, 0.0, 1.0]]",
        "model.positions=[0, 2]",
    ];
    let cases: [(&str, &str); 4] = [
        (
            "model.transition=[[1.0, 1.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 1.0]]",
            "vo_lgcv.toml: model.transition: row 2 has 3 entries, expected 4",
        ),
        (
            "model.positions=[0, 4]",
            "vo_lgcv.toml: model.positions: index 4 is out of range",
        ),
        (
            "model.control=[[0.5, 0.0], [1.0, 0.0], [0.0, 0.5]]",
            "vo_lgcv.toml: model.control: has 3 rows, expected 4",
        ),
        (
            "model.transition.1=[0.0, nan, 0.0, 0.0]",
            "vo_lgcv.toml: model.transition: row 1, entry 1 is NaN",
        ),
    ];
    for (i, (bad, msg)) in cases.iter().enumerate() {
        let out = dir.path().join(format!("out{i}"));
        let mut a = vec![
            "track",
            scen.to_str().unwrap(),
            "--scans",
            scans.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ];
        for s in base.iter().chain([bad]) {
            a.extend_from_slice(&["--set", s]);
        }
        let o = supervisor(&a);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "case {i} should fail");
        assert!(err.contains(msg), "case {i}: expected `{msg}` in:\n{err}");
        assert!(!err.contains("panicked"), "{err}");
        assert!(!out.exists());
    }
}
