//! `[desired]` formations: points from CSV and JSON-lines files (bad files are errors naming the
//! file and line), the grid, ring and shell patterns, and keyframes switched or blended.

use rfs::desired::Desired;
use rfs::scenario::Scenario;
use std::path::Path;

/// Case 1 (4 agents on the double integrator) with `desired` replaced by `desired_toml`, written
/// into `dir` beside the files the test put there.
fn case1_with(dir: &Path, desired_toml: &str, extra: &[&str]) -> rfs::Result<Scenario> {
    let text = std::fs::read_to_string(crate::support::config("case1_l2q_qn.toml")).unwrap();
    let mut table: toml::Table = text.parse().unwrap();
    let cov = table["desired"]["cov"].clone();
    let mut desired: toml::Table = desired_toml.parse().unwrap();
    desired.insert("cov".into(), cov);
    table.insert("desired".into(), toml::Value::Table(desired));
    let path = dir.join("scenario.toml");
    std::fs::write(&path, toml::to_string(&table).unwrap()).unwrap();
    let extra: Vec<String> = extra.iter().map(|s| s.to_string()).collect();
    Scenario::load(&path, &extra)
}

const SQUARE: [[f64; 2]; 4] = [[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]];

#[test]
fn points_from_csv_and_json_lines_files_are_the_listed_points() {
    let dir = tempfile::tempdir().unwrap();
    let csv = "# a square\nx, y\n1, 1\n-1.0, 1\n-1, -1\n1, -1.0\n";
    std::fs::write(dir.path().join("square.csv"), csv).unwrap();
    let jsonl = "[1, 1]\n{\"x\": -1, \"y\": 1}\n[-1.0, -1.0]\n\n{\"y\": -1, \"x\": 1}\n";
    std::fs::write(dir.path().join("square.jsonl"), jsonl).unwrap();
    let listed = case1_with(
        dir.path(),
        "points = [[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]]",
        &[],
    )
    .unwrap();
    let want: Vec<Vec<f64>> = SQUARE.iter().map(|p| p.to_vec()).collect();
    assert_eq!(listed.targets, want);
    for file in ["square.csv", "square.jsonl"] {
        let s = case1_with(dir.path(), &format!("points = \"{file}\""), &[]).unwrap();
        assert_eq!(s.targets, want, "{file}");
        // The run's scenario names the file by its absolute path.
        let toml = toml::to_string(&s.spec).unwrap();
        let abs = dir.path().join(file).display().to_string();
        assert!(toml.contains(&abs), "{toml}");
    }
    // A file's points are scaled by pattern_scale / 10.
    let s = case1_with(
        dir.path(),
        "points = \"square.csv\"\npattern_scale = 25.0",
        &[],
    )
    .unwrap();
    assert_eq!(s.targets[0], vec![2.5, 2.5]);
}

/// The error of loading case 1 with a points file holding `text`.
fn file_error(name: &str, text: &str) -> String {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join(name), text).unwrap();
    let e = case1_with(dir.path(), &format!("points = \"{name}\""), &[])
        .unwrap_err()
        .to_string();
    // Every error names the scenario's key and the file (by the path it was given as).
    assert!(e.contains("desired.points"), "{e}");
    e.replace(&dir.path().display().to_string(), "DIR")
}

#[test]
fn bad_points_files_are_errors_naming_the_file_and_line() {
    let e = file_error("f.csv", "x, w\n1, 2\n");
    assert!(e.contains("DIR/f.csv:1: unknown column \"w\""), "{e}");
    let e = file_error("f.csv", "x\n1\n");
    assert!(
        e.contains("DIR/f.csv:1: the header \"x\" lacks the column x or y"),
        "{e}"
    );
    let e = file_error("f.csv", "x, y\n1, 2\n3, NaN\n");
    assert!(
        e.contains("DIR/f.csv:3: y is NaN: every coordinate must be finite"),
        "{e}"
    );
    let e = file_error("f.csv", "x, y\n1, 2\n3, abc\n");
    assert!(e.contains("DIR/f.csv:3: y is \"abc\": not a number"), "{e}");
    let e = file_error("f.csv", "x, y\n1, 2\n3\n");
    assert!(e.contains("DIR/f.csv:3: has 1 fields, the header 2"), "{e}");
    // Three coordinates for a model with two position axes.
    let e = file_error("f.csv", "x, y, z\n1, 2, 3\n");
    assert!(
        e.contains("DIR/f.csv:2: has 3 coordinates, the model has 2 position axes"),
        "{e}"
    );
    let e = file_error("f.jsonl", "[1, 2]\n[1, 2, 3]\n");
    assert!(e.contains("DIR/f.jsonl:2: has 3 coordinates"), "{e}");
    let e = file_error("f.jsonl", "[1, 2]\n{\"x\": 1, \"q\": 2}\n");
    assert!(e.contains("DIR/f.jsonl:2: unknown key \"q\""), "{e}");
    let e = file_error("f.jsonl", "[1, 2]\n[1, \"a\"]\n");
    assert!(e.contains("DIR/f.jsonl:2: y is \"a\": not a number"), "{e}");
    let e = file_error("f.jsonl", "[1, 2]\n[1, 2\n");
    assert!(e.contains("DIR/f.jsonl:2: not JSON"), "{e}");
    let e = file_error("f.csv", "# nothing\n");
    assert!(e.contains("DIR/f.csv: no points"), "{e}");
    let e = file_error("f.csv", "x, y\n");
    assert!(e.contains("DIR/f.csv: no points (only a header)"), "{e}");
    let dir = tempfile::tempdir().unwrap();
    let e = case1_with(dir.path(), "points = \"missing.csv\"", &[])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("desired.points") && e.contains("missing.csv"),
        "{e}"
    );
}

fn min_pair_distance(p: &[Vec<f64>]) -> f64 {
    let mut best = f64::INFINITY;
    for i in 0..p.len() {
        for j in i + 1..p.len() {
            let d: f64 = p[i].iter().zip(&p[j]).map(|(a, b)| (a - b).powi(2)).sum();
            best = best.min(d.sqrt());
        }
    }
    best
}

fn centroid(p: &[Vec<f64>]) -> Vec<f64> {
    (0..p[0].len())
        .map(|a| p.iter().map(|q| q[a]).sum::<f64>() / p.len() as f64)
        .collect()
}

#[test]
fn the_grid_ring_and_shell_patterns_have_their_counts_spacing_and_centre() {
    let load = |pattern: &str, n: usize, model: &str| {
        crate::support::load(
            "cw77_perfect.toml",
            &[
                &format!("desired.pattern=\"{pattern}\""),
                &format!("desired.pattern_count={n}"),
                &format!("model={model}"),
                "initial.random.planar=false",
                "initial.random.drift_free=false",
            ],
        )
    };
    let cw = "{ kind = \"clohessy_wiltshire\", mean_motion = 0.00110678 }";
    for (pattern, n) in [("grid", 77), ("ring", 60), ("shell", 77)] {
        let s = load(pattern, n, cw).unwrap();
        assert_eq!(s.targets.len(), n, "{pattern}");
        // The ring and the shell centred on their centroid, the grid (whose last row is
        // short) on its bounding box.
        let c = if pattern == "grid" {
            (0..3)
                .map(|a| {
                    let v = s.targets.iter().map(|p| p[a]);
                    (v.clone().fold(f64::INFINITY, f64::min) + v.fold(f64::NEG_INFINITY, f64::max))
                        / 2.0
                })
                .collect()
        } else {
            centroid(&s.targets)
        };
        // (The Fibonacci lattice's centroid is off by about 0.1 % of its radius.)
        let tol = if pattern == "shell" { 1e-2 } else { 1e-9 };
        assert!(c.iter().all(|x| x.abs() < tol), "{pattern}: {c:?}");
        let d = min_pair_distance(&s.targets);
        match pattern {
            // Neighbours exactly the spacing apart (1.25 m at scale 10).
            "grid" => assert!((d - 1.25).abs() < 1e-12, "{d}"),
            // Neighbours on the circle: the chord of 2 pi / n at radius n s / 2 pi.
            "ring" => {
                let r = 60.0 * 1.25 / std::f64::consts::TAU;
                let chord = 2.0 * r * (std::f64::consts::PI / 60.0).sin();
                assert!((d - chord).abs() < 1e-9, "{d} {chord}");
                assert!(s.targets.iter().all(|p| p[2] == 0.0));
            }
            // Even over the sphere: no two much closer than the spacing.
            _ => {
                assert!(d > 0.8 * 1.25 && d < 1.25 * 1.5, "{d}");
                let r = 1.25 * (77.0 / (4.0 * std::f64::consts::PI)).sqrt();
                let radii: Vec<f64> = s
                    .targets
                    .iter()
                    .map(|p| p.iter().map(|x| x * x).sum::<f64>().sqrt())
                    .collect();
                assert!(radii.iter().all(|x| (x - r).abs() < 1e-9), "{r}");
            }
        }
    }
    let di = "{ kind = \"double_integrator\" }";
    let e = load("shell", 10, di).unwrap_err().to_string();
    assert!(
        e.contains("desired.pattern: shell is spatial: it needs 3 position axes, the model has 2"),
        "{e}"
    );
    let e = load("ring", 0, cw).unwrap_err().to_string();
    assert!(
        e.contains("desired.pattern_count: must be at least 1"),
        "{e}"
    );
}

#[test]
fn keyframes_switch_or_blend_between_formations() {
    let a = vec![vec![0.0, 0.0], vec![1.0, 0.0]];
    let b = vec![vec![4.0, 2.0], vec![5.0, 2.0]];
    let mut d = Desired::new(a.clone(), vec![1.0, 0.0, 0.0, 1.0], 1.0, 0.0);
    d.keyframes = vec![(0.0, a.clone()), (10.0, b.clone())];
    assert_eq!(d.points_at(0.0), a);
    assert_eq!(d.points_at(9.99), a);
    assert_eq!(d.points_at(10.0), b);
    assert_eq!(d.points_at(50.0), b);
    d.blend = true;
    assert_eq!(d.points_at(0.0), a);
    assert_eq!(d.points_at(5.0), vec![vec![2.0, 1.0], vec![3.0, 1.0]]);
    assert_eq!(d.points_at(10.0), b);
    // The rotation turns the blended formation.
    d.rate = std::f64::consts::FRAC_PI_2 / 5.0;
    let p = d.points_at(5.0);
    assert!(
        (p[0][0] + 1.0).abs() < 1e-12 && (p[0][1] - 2.0).abs() < 1e-12,
        "{p:?}"
    );
}

#[test]
fn keyframes_are_checked_and_name_the_keyframe() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("three.csv"), "x, y\n0, 0\n1, 0\n2, 0\n").unwrap();
    let square = "[[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]]";
    let e = |desired: &str| {
        case1_with(dir.path(), desired, &[])
            .unwrap_err()
            .to_string()
    };
    let msg = e(&format!("keyframes = [ {{ k = 3, points = {square} }} ]"));
    assert!(
        msg.contains("desired.keyframes[0].k: is 3: the first keyframe is at k = 0"),
        "{msg}"
    );
    let msg = e(&format!(
        "keyframes = [ {{ k = 0, points = {square} }}, {{ k = 0, points = {square} }} ]"
    ));
    assert!(
        msg.contains("desired.keyframes[1].k: is 0: keyframes are in increasing k"),
        "{msg}"
    );
    let msg = e(&format!(
        "keyframes = [ {{ k = 0, points = {square} }}, {{ k = 10, points = \"three.csv\" }} ]"
    ));
    assert!(
        msg.contains("desired.keyframes[1].points: three.csv gives 3 points, the first keyframe 4"),
        "{msg}"
    );
    let msg = e(&format!(
        "points = {square}\nkeyframes = [ {{ k = 0, points = {square} }} ]"
    ));
    assert!(
        msg.contains("desired.keyframes: give the formations either as keyframes"),
        "{msg}"
    );
    let msg = e(&format!(
        "keyframes = [ {{ k = 0, points = {square} }}, {{ k = 100000 }} ]"
    ));
    assert!(
        msg.contains("desired.keyframes[1].k: is 100000: after the last step"),
        "{msg}"
    );
    let msg = e(&format!(
        "keyframes = [ {{ k = 0, points = {square}, size = 2 }} ]"
    ));
    assert!(msg.contains("unknown field `size`"), "{msg}");
}

#[test]
fn a_keyframed_run_forms_each_formation_and_reports_its_coverage() {
    let dir = tempfile::tempdir().unwrap();
    let s = case1_with(
        dir.path(),
        "keyframes = [ { k = 0, points = [[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]] }, \
         { k = 150, points = [[3.0, 1.0], [1.0, 1.0], [1.0, -1.0], [3.0, -1.0]] } ]",
        &["steps=300"],
    )
    .unwrap();
    assert_eq!(s.keyframes.len(), 2);
    let out = dir.path().join("run");
    let outcome = rfs::run::closed_loop::run_in_process(&s, &out, &mut |_, _| {}).unwrap();
    let kf = outcome.summary["keyframes"].as_array().unwrap();
    assert_eq!(kf.len(), 2, "{kf:?}");
    assert_eq!(kf[0]["k"], 0);
    assert_eq!(kf[0]["until"], 149);
    assert_eq!(kf[1]["k"], 150);
    assert_eq!(kf[1]["until"], 300);
    for f in kf {
        assert_eq!(f["targets"], 4);
        assert_eq!(f["targets_covered"], 4, "{f}");
        assert_eq!(f["targets_covered_at_end"], 4, "{f}");
        // Formed some ticks after the keyframe started, and its time in seconds.
        let (k, at) = (f["k"].as_u64().unwrap(), f["formed_at_k"].as_u64().unwrap());
        assert!(at > k && at <= f["until"].as_u64().unwrap(), "{f}");
        assert_eq!(
            f["time_to_form_s"].as_f64().unwrap(),
            (at - k) as f64 * s.spec.dt
        );
    }
    // The final targets are the second formation's.
    assert_eq!(outcome.summary["final"]["targets"][0][0], 3.0);
    // `--set steps=N` drops the formations that would start after tick N, as it drops births.
    let short = Scenario::load(&dir.path().join("scenario.toml"), &["steps=100".into()]).unwrap();
    assert_eq!(short.keyframes.len(), 1);
    assert_eq!(short.spec.desired.as_ref().unwrap().keyframes.len(), 1);
}
