//! `supervisor run --format parquet`: the same tables as the CSV run directory, value for value
//! (read back with the `parquet` crate's own record reader, independent of the supervisor's), the
//! same summary.json and digest, in process and as a pipeline; `supervisor plot` draws it.

use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::record::Field;
use rfs_tests::{config, read_summary, run_in_process, run_pipeline, supervisor};
use serde_json::Value;
use std::path::Path;

/// The tables of a run directory.
const TABLES: [&str; 5] = ["ticks", "agents", "estimates", "targets", "timing"];

/// One cell, as either format holds it.
#[derive(Debug, Clone, Copy)]
enum V {
    Int(i64),
    Float(f64),
    Missing,
}

impl PartialEq for V {
    /// Bit for bit (NaN equals NaN).
    fn eq(&self, o: &Self) -> bool {
        match (self, o) {
            (V::Int(a), V::Int(b)) => a == b,
            (V::Float(a), V::Float(b)) => a.to_bits() == b.to_bits(),
            (V::Missing, V::Missing) => true,
            _ => false,
        }
    }
}

/// A table: header and rows.
type Table = (Vec<String>, Vec<Vec<V>>);

/// Reads `dir/NAME.csv`; a cell is an integer when its column is one in the Parquet twin
/// (`ints`), a float otherwise, missing when empty.
fn read_csv(path: &Path, ints: &[bool]) -> Table {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    let rows = lines
        .map(|l| {
            l.split(',')
                .zip(ints)
                .map(|(c, &int)| match (c.is_empty(), int) {
                    (true, _) => V::Missing,
                    (false, true) => V::Int(c.parse().unwrap()),
                    (false, false) => V::Float(c.parse().unwrap()),
                })
                .collect()
        })
        .collect();
    (header, rows)
}

/// Reads `path` with the `parquet` crate's record API; returns the table and which columns are
/// integers.
fn read_parquet(path: &Path) -> (Table, Vec<bool>) {
    let f = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let r = SerializedFileReader::new(f).unwrap();
    let schema = r.metadata().file_metadata().schema_descr_ptr();
    let header: Vec<String> = schema
        .columns()
        .iter()
        .map(|c| c.name().to_string())
        .collect();
    let ints: Vec<bool> = schema
        .columns()
        .iter()
        .map(|c| c.physical_type() == parquet::basic::Type::INT64)
        .collect();
    let rows = r
        .get_row_iter(None)
        .unwrap()
        .map(|row| {
            row.unwrap()
                .get_column_iter()
                .map(|(_, f)| match f {
                    Field::Long(v) => V::Int(*v),
                    Field::Double(v) => V::Float(*v),
                    Field::Null => V::Missing,
                    other => panic!("{}: unexpected cell {other:?}", path.display()),
                })
                .collect()
        })
        .collect();
    ((header, rows), ints)
}

/// summary.json without what differs between two runs of one scenario (wall times).
fn without_timing(mut s: Value) -> Value {
    s.as_object_mut().unwrap().remove("timing");
    s
}

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// Every table of the Parquet run `pq` equals the CSV run `csv`'s, value for value (timing: its
/// shape and ticks, as wall times differ between runs); so do summary.json and the digest.
fn assert_same_run(csv: &Path, pq: &Path) {
    for t in TABLES {
        assert!(
            !pq.join(format!("{t}.csv")).exists(),
            "{t}.csv in a Parquet run"
        );
        let ((ph, prows), ints) = read_parquet(&pq.join(format!("{t}.parquet")));
        let (ch, crows) = read_csv(&csv.join(format!("{t}.csv")), &ints);
        assert_eq!(ph, ch, "{t}: columns");
        assert_eq!(prows.len(), crows.len(), "{t}: rows");
        assert!(!prows.is_empty(), "{t}: no rows");
        for (i, (p, c)) in prows.iter().zip(&crows).enumerate() {
            if t == "timing" {
                assert_eq!(p[0], c[0], "timing row {i}: k");
                assert_eq!(p.len(), c.len());
            } else {
                assert_eq!(p, c, "{t} row {i}");
            }
        }
    }
    let (a, b) = (read_summary(csv), read_summary(pq));
    assert_eq!(a["digest"], b["digest"], "the digest depends on the format");
    assert!(a["digest"].as_str().is_some_and(|d| d.len() == 64));
    assert_eq!(without_timing(a), without_timing(b));
}

#[test]
fn a_parquet_run_holds_the_csv_runs_tables_and_digest() {
    let dir = tempfile::tempdir().unwrap();
    // Imperfect information: estimates, OSPA, targets; 3-D Clohessy-Wiltshire with 77 agents.
    let short = ["--set", "steps=6"];
    let csv = dir.path().join("csv");
    run_in_process(&config("cw77_imperfect.toml"), &csv, &short);
    let pq = dir.path().join("pq");
    run_in_process(
        &config("cw77_imperfect.toml"),
        &pq,
        &[&short[..], &["--format", "parquet"]].concat(),
    );
    assert_same_run(&csv, &pq);
    let files = names(&pq);
    for t in TABLES {
        assert!(files.contains(&format!("{t}.parquet")), "{files:?}");
    }
    // The manifest lists the Parquet files, so a later run may replace the directory.
    let manifest = std::fs::read_to_string(pq.join(".rfs-output.json")).unwrap();
    assert!(manifest.contains("agents.parquet"), "{manifest}");
    run_in_process(&config("cw77_imperfect.toml"), &pq, &short);
    assert!(pq.join("agents.csv").is_file() && !pq.join("agents.parquet").exists());
}

#[test]
fn a_2d_run_matches_too() {
    // A double-integrator case: 2-D, two controls, and the final settling times (read back from
    // agents.parquet) in summary.json. (Missing cells are covered by the supervisor's unit tests.)
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("csv");
    let pq = dir.path().join("pq");
    run_in_process(&config("case1_l2q_qn.toml"), &csv, &[]);
    run_in_process(&config("case1_l2q_qn.toml"), &pq, &["--format", "parquet"]);
    assert_same_run(&csv, &pq);
    let s = read_summary(&pq);
    assert!(
        s["final"]["settling_time_s"]
            .as_array()
            .is_some_and(|a| a.iter().any(Value::is_number)),
        "settling times from agents.parquet: {}",
        s["final"]
    );
}

#[test]
fn a_parquet_pipeline_run_has_the_in_process_digest() {
    let dir = tempfile::tempdir().unwrap();
    let short = ["--set", "steps=4"];
    let csv = dir.path().join("csv");
    run_in_process(&config("cw77_perfect.toml"), &csv, &short);
    let pq = dir.path().join("pq");
    run_pipeline(
        &config("cw77_perfect.toml"),
        &pq,
        &[&short[..], &["--format", "parquet"]].concat(),
    );
    let ((_, rows), _) = read_parquet(&pq.join("agents.parquet"));
    assert_eq!(rows.len(), 77 * 5);
    let (a, b) = (read_summary(&csv), read_summary(&pq));
    assert_eq!(a["digest"], b["digest"]);
    assert_eq!(b["mode"], "pipeline");
}

#[test]
fn plot_draws_a_parquet_run_as_it_draws_the_csv_run() {
    let dir = tempfile::tempdir().unwrap();
    let short = ["--set", "steps=6"];
    let csv = dir.path().join("csv");
    let pq = dir.path().join("pq");
    run_in_process(&config("cw77_imperfect.toml"), &csv, &short);
    run_in_process(
        &config("cw77_imperfect.toml"),
        &pq,
        &[&short[..], &["--format", "parquet"]].concat(),
    );
    for d in [&csv, &pq] {
        let o = supervisor(&["plot", d.to_str().unwrap()]);
        assert!(
            o.status.success(),
            "plot {} failed:\n{}",
            d.display(),
            String::from_utf8_lossy(&o.stderr)
        );
    }
    let figures = names(&pq.join("figures"));
    assert_eq!(figures, names(&csv.join("figures")));
    assert!(
        figures.iter().any(|f| f == "trajectories.svg"),
        "{figures:?}"
    );
    // The same data draws the same vector figures.
    for f in figures.iter().filter(|f| f.ends_with(".svg")) {
        let a = std::fs::read_to_string(csv.join("figures").join(f)).unwrap();
        let b = std::fs::read_to_string(pq.join("figures").join(f)).unwrap();
        assert!(a.len() > 1000, "{f} is nearly empty");
        assert!(a == b, "{f} differs between the CSV and the Parquet run");
    }
}

#[test]
fn a_bad_format_is_refused_with_the_choices() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = supervisor(&[
        "run",
        config("cw77_perfect.toml").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--in-process",
        "--format",
        "feather",
    ]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("feather") && e.contains("parquet"), "{e}");
    assert!(!out.exists());
}
