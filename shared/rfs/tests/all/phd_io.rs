//! JSON-lines scans, truth and estimates: round trips and rejected lines.

use rfs::phd::io::{
    EstimateFrame, JsonlWriter, Scan, TruthFrame, parse_scans, parse_truth, read_estimates,
    read_scans, read_truth, write_estimates, write_scans, write_truth,
};
use rfs::phd::{sim, vo};

#[test]
fn simulated_scans_and_truth_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let s = sim::simulate(&vo::sim_params(3, 1.0).unwrap()).unwrap();
    let sp = dir.path().join("scans.jsonl");
    let tp = dir.path().join("truth.jsonl");
    write_scans(&sp, &s.scans).unwrap();
    write_truth(&tp, &s.truth).unwrap();
    assert_eq!(read_scans(&sp, Some(2)).unwrap(), s.scans);
    assert_eq!(read_truth(&tp, Some(4)).unwrap(), s.truth);
    assert_eq!(read_scans(&sp, None).unwrap(), s.scans);
    let est = vec![
        EstimateFrame {
            k: 0,
            t: 0.0,
            cardinality: 1.2,
            components: 5,
            x: vec![vec![1.0, 2.0, 3.0, 4.0]],
            w: vec![1.2],
            p: vec![
                (0..4)
                    .map(|r| (0..4).map(|c| f64::from(u8::from(r == c))).collect())
                    .collect(),
            ],
            label: Some(vec![[3, 1]]),
            r: Some(vec![0.97]),
            cardinality_var: Some(0.03),
            cardinality_dist: Some(rfs::phd::io::CardinalityDist {
                offset: 0,
                p: vec![0.03, 0.97],
            }),
            sampled_groups: Some(0),
        },
        EstimateFrame {
            k: 1,
            t: 1.0,
            cardinality: 0.1,
            components: 2,
            x: vec![],
            w: vec![],
            p: vec![],
            label: None,
            r: None,
            cardinality_var: None,
            cardinality_dist: None,
            sampled_groups: None,
        },
    ];
    let ep = dir.path().join("est.jsonl");
    write_estimates(&ep, &est).unwrap();
    assert_eq!(read_estimates(&ep, Some(4)).unwrap(), est);
    // Nothing but the three files is left in the directory.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 3);
}

fn scan_err(text: &str) -> String {
    parse_scans("scans.jsonl", text.as_bytes(), Some(2))
        .unwrap_err()
        .to_string()
}

#[test]
fn bad_lines_are_rejected_with_their_line_number() {
    let ok = "{\"k\": 0, \"t\": 0.0, \"z\": [[1, 2]]}\n";
    assert_eq!(parse_scans("s", ok.as_bytes(), Some(2)).unwrap().len(), 1);
    let e = scan_err(&format!(
        "{ok}{{\"k\": 1, \"t\": 1.0, \"z\": [[1, NaN]]}}\n"
    ));
    assert!(e.starts_with("scans.jsonl:2:"), "{e}");
    let e = scan_err(&format!(
        "{ok}\n{{\"k\": 1, \"t\": 1.0, \"z\": [[1, 2], [1, 2, 3]]}}\n"
    ));
    assert!(
        e.starts_with("scans.jsonl:3:") && e.contains("measurement 1"),
        "{e}"
    );
    let e = scan_err(&format!("{ok}{{\"k\": 0, \"t\": 1.0, \"z\": []}}\n"));
    assert!(
        e.starts_with("scans.jsonl:2:") && e.contains("duplicate"),
        "{e}"
    );
    let e = scan_err(&format!(
        "{ok}{{\"k\": 5, \"t\": 1.0, \"z\": []}}\n{{\"k\": 3, \"t\": 2.0, \"z\": []}}\n"
    ));
    assert!(
        e.starts_with("scans.jsonl:3:") && e.contains("out of order"),
        "{e}"
    );
    let e = scan_err(&format!("{ok}{{\"k\": 1, \"t\": 1.0, \"z\": [[1, 2]]\n"));
    assert!(
        e.starts_with("scans.jsonl:2:") && e.contains("bad JSON"),
        "{e}"
    );
    let e = scan_err("{\"k\": 0, \"t\": 1e999, \"z\": []}\n");
    assert!(e.starts_with("scans.jsonl:1:"), "{e}");
    let e = parse_truth(
        "truth.jsonl",
        "{\"k\": 0, \"t\": 0, \"x\": [[1,2,3,4]], \"id\": [1, 2]}".as_bytes(),
        Some(4),
    )
    .unwrap_err()
    .to_string();
    assert!(e.starts_with("truth.jsonl:1:") && e.contains("id"), "{e}");
}

#[test]
fn writers_refuse_bad_records_and_leave_nothing_behind() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("scans.jsonl");
    let bad = vec![
        Scan {
            k: 0,
            t: 0.0,
            z: vec![vec![1.0, 2.0]],
        },
        Scan {
            k: 1,
            t: 1.0,
            z: vec![vec![f64::NAN, 2.0]],
        },
    ];
    let e = write_scans(&p, &bad).unwrap_err().to_string();
    assert!(e.contains(":2:"), "{e}");
    assert!(!p.exists());
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    // An unfinished streaming writer leaves nothing either.
    {
        let mut w = JsonlWriter::create(&p).unwrap();
        w.write_truth(&TruthFrame {
            k: 0,
            t: 0.0,
            x: vec![vec![1.0]],
            id: None,
        })
        .unwrap();
    }
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}
