//! `supervisor scans` and `supervisor track` on Vo & Ma's standard scenario, as a user runs them.

use rfs_tests::{config, supervisor};
use serde_json::Value;
use std::path::Path;

fn lines(p: &Path) -> Vec<Value> {
    std::fs::read_to_string(p)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn points(v: &Value) -> Vec<Vec<f64>> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|p| {
            p.as_array()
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

#[test]
fn vo_scenario_is_tracked_within_the_reference_figures() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let track = dir.path().join("track");
    let scen = config("vo_lgcv.toml");
    ok(&[
        "scans",
        scen.to_str().unwrap(),
        "--out",
        data.to_str().unwrap(),
    ]);
    ok(&[
        "track",
        scen.to_str().unwrap(),
        "--scans",
        data.join("scans.jsonl").to_str().unwrap(),
        "--truth",
        data.join("truth.jsonl").to_str().unwrap(),
        "--out",
        track.to_str().unwrap(),
    ]);
    let truth = lines(&data.join("truth.jsonl"));
    let est = lines(&track.join("estimates.jsonl"));
    assert_eq!(truth.len(), 100);
    assert_eq!(est.len(), 100);
    // True cardinality follows Vo's schedule: 3 at the start, 10 at the end (12 born, 2 died at 70).
    assert_eq!(truth[0]["x"].as_array().unwrap().len(), 3);
    assert_eq!(truth[99]["x"].as_array().unwrap().len(), 10);
    let (mut ospa_sum, mut card_sum, mut n) = (0.0, 0.0, 0.0);
    for k in 2..100 {
        // From Vo's step 3 (k = 2, 0-based).
        let x = points(&truth[k]["x"]);
        let e = points(&est[k]["x"]);
        ospa_sum += rfs::metrics::ospa(&x, &e, &[0, 2], 100.0, 1.0)
            .unwrap()
            .distance;
        card_sum += (x.len() as f64 - e.len() as f64).abs();
        n += 1.0;
    }
    let (ospa, mae) = (ospa_sum / n, card_sum / n);
    assert!(ospa < 20.0, "mean OSPA {ospa}");
    assert!(mae < 0.6, "mean cardinality error {mae}");
    // A target born at a birth location is picked up within 3 scans: an estimate within 50 m of it.
    let ids = |k: usize| -> Vec<u64> {
        truth[k]["id"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap())
            .collect()
    };
    for kb in [19usize, 39, 59, 79] {
        let before = ids(kb - 1);
        for (j, id) in ids(kb).iter().enumerate() {
            if before.contains(id) {
                continue;
            }
            let found = (kb..kb + 3).any(|k| {
                let pos = ids(k).iter().position(|i| i == id).unwrap();
                let x = &points(&truth[k]["x"])[pos];
                points(&est[k]["x"])
                    .iter()
                    .any(|e| ((e[0] - x[0]).powi(2) + (e[2] - x[2]).powi(2)).sqrt() < 50.0)
            });
            assert!(
                found,
                "target {id} (born at k = {kb}, index {j}) not picked up within 3 scans"
            );
        }
    }
    let s: Value =
        serde_json::from_str(&std::fs::read_to_string(track.join("summary.json")).unwrap())
            .unwrap();
    for key in ["ospa_mean", "gospa_mean", "cardinality_mae"] {
        assert!(s["tracking"][key].as_f64().unwrap().is_finite(), "{key}");
    }
    assert!(s["timing"]["filter_step_ms"]["median"].as_f64().unwrap() > 0.0);
}

/// The labeled filter on the same scans: a count at most half the GM-PHD's error, an OSPA at most
/// 0.85 of it, labels that hold (under 1 switch per 100 target-scans), and every estimate with its
/// label and existence.
#[test]
fn the_labeled_filter_counts_better_and_keeps_its_labels_on_vos_scans() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let scen = config("vo_lgcv.toml");
    let scen = scen.to_str().unwrap();
    ok(&["scans", scen, "--out", data.to_str().unwrap()]);
    let (scans, truth) = (data.join("scans.jsonl"), data.join("truth.jsonl"));
    let track = |name: &str, extra: &[&str]| -> Value {
        let out = dir.path().join(name);
        let mut args = vec![
            "track",
            scen,
            "--scans",
            scans.to_str().unwrap(),
            "--truth",
            truth.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        ok(&args);
        let est = lines(&out.join("estimates.jsonl"));
        for e in &est {
            let n = e["x"].as_array().unwrap().len();
            if extra.is_empty() {
                assert!(e.get("label").is_none() && e.get("r").is_none());
            } else {
                assert_eq!(e["label"].as_array().unwrap().len(), n);
                assert_eq!(e["r"].as_array().unwrap().len(), n);
                assert!(e["cardinality_var"].as_f64().unwrap() >= 0.0);
            }
        }
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
    };
    let phd = track("phd", &[]);
    let lmb = track("lmb", &["--set", "filter.kind=lmb"]);
    let get = |s: &Value, k: &str| s["tracking"][k].as_f64().unwrap();
    assert_eq!(lmb["filter"], "lmb");
    assert!(
        get(&lmb, "cardinality_mae") <= 0.5 * get(&phd, "cardinality_mae"),
        "count: LMB {} vs GM-PHD {}",
        get(&lmb, "cardinality_mae"),
        get(&phd, "cardinality_mae")
    );
    assert!(get(&lmb, "ospa_mean") <= 0.85 * get(&phd, "ospa_mean"));
    let l = &lmb["labeled"];
    assert!(
        l["switches_per_100_target_scans"].as_f64().unwrap() < 1.0,
        "{l}"
    );
    assert!(l["target_scans"].as_u64().unwrap() > 600, "{l}");
    assert!(l["ospa2"].as_f64().unwrap() < 100.0, "{l}");
    assert!(phd["labeled"].is_null());
}

#[test]
fn bad_scans_are_rejected_with_the_line_and_nothing_is_left() {
    let dir = tempfile::tempdir().unwrap();
    let scen = config("vo_lgcv.toml");
    let cases = [
        (
            "{\"k\": 0, \"t\": 0.0, \"z\": [[1.0, 2.0]]}\n{\"k\": 1, \"t\": 1.0, \"z\": [[NaN, 2.0]]}\n",
            ":2",
        ),
        ("{\"k\": 0, \"t\": 0.0, \"z\": [[1.0, 2.0, 3.0]]}\n", ":1"),
        (
            "{\"k\": 1, \"t\": 0.0, \"z\": []}\n{\"k\": 0, \"t\": 1.0, \"z\": []}\n",
            ":2",
        ),
        ("not json\n", ":1"),
    ];
    for (i, (text, line)) in cases.iter().enumerate() {
        let f = dir.path().join(format!("scans{i}.jsonl"));
        std::fs::write(&f, text).unwrap();
        let out = dir.path().join(format!("out{i}"));
        let o = supervisor(&[
            "track",
            scen.to_str().unwrap(),
            "--scans",
            f.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "case {i} should fail");
        assert!(
            err.contains(&format!("scans{i}.jsonl{line}")),
            "case {i}: the message names the file and line:\n{err}"
        );
        assert!(!out.exists(), "case {i}: no output directory");
    }
    let leftovers: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with('.'))
        .collect();
    assert!(leftovers.is_empty(), "no partial directories");
}
