//! `[model] kind = "linear"` (a user-given discrete model) and gaps in recorded scans, through the
//! library's `simulate_scans` and `track` (the `supervisor scans` / `track` code).

use rfs::phd::io::{EstimateFrame, Scan, TruthFrame, read_estimates};
use rfs::run::tracking::{simulate_scans, track};
use rfs::scenario::Scenario;

fn load(name: &str, set: &[&str]) -> Scenario {
    crate::support::load(name, set).unwrap()
}

/// Tracks `scans` with `s` into a fresh directory; returns the summary, the estimates file's bytes
/// and its frames.
fn run_track(
    s: &Scenario,
    scans: &[Scan],
    truth: Option<&[TruthFrame]>,
) -> (serde_json::Value, Vec<u8>, Vec<EstimateFrame>) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("track");
    let summary = track(s, scans, truth, &out).unwrap();
    let path = out.join("estimates.jsonl");
    let bytes = std::fs::read(&path).unwrap();
    let frames = read_estimates(&path, Some(s.model.nx())).unwrap();
    (summary, bytes, frames)
}

fn ospa_mean(summary: &serde_json::Value) -> f64 {
    summary["tracking"]["ospa_mean"].as_f64().unwrap()
}

/// A TOML list of rows of a matrix, every entry in shortest round-trip form.
fn rows(m: &nalgebra::DMatrix<f64>) -> String {
    let r: Vec<String> = (0..m.nrows())
        .map(|i| {
            let c: Vec<String> = (0..m.ncols()).map(|j| format!("{:?}", m[(i, j)])).collect();
            format!("[{}]", c.join(", "))
        })
        .collect();
    format!("[{}]", r.join(", "))
}

#[test]
fn a_linear_model_equal_to_the_cv_model_gives_the_same_tracks() {
    let cv = load("vo_lgcv.toml", &[]);
    let (scans, truth) = simulate_scans(&cv).unwrap();
    let (s0, b0, e0) = run_track(&cv, &scans, Some(&truth));
    // Vo's CV model over T = 1 s written out by hand: F, B = G and the measured entries x, y.
    let hand = load(
        "vo_lgcv.toml",
        &[
            "model.kind=linear",
            "model.transition=[[1.0, 1.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 1.0], [0.0, 0.0, 0.0, 1.0]]",
            "model.control=[[0.5, 0.0], [1.0, 0.0], [0.0, 0.5], [0.0, 1.0]]",
            "model.positions=[0, 2]",
        ],
    );
    assert_eq!(hand.model.name, "linear");
    // The zero-order hold of the CV model is exact in floating point, so this is the same model
    // bit for bit, and the tracks are the same bytes.
    assert_eq!(hand.model.a, cv.model.a);
    assert_eq!(hand.model.b, cv.model.b);
    let (s1, b1, e1) = run_track(&hand, &scans, Some(&truth));
    assert_eq!(e1.len(), 100);
    assert!(b0 == b1, "estimates.jsonl differs");
    assert_eq!(s0["tracking"], s1["tracking"]);
    assert_eq!(e0, e1);
    // Written from the model's own numbers (whatever their bits), the same again.
    let printed = load(
        "vo_lgcv.toml",
        &[
            "model.kind=linear",
            &format!("model.transition={}", rows(&cv.model.a)),
            "model.positions=[0, 2]",
        ],
    );
    assert_eq!(printed.model.nu(), 0, "no control given: none");
    let (_, b2, _) = run_track(&printed, &scans, Some(&truth));
    assert!(
        b0 == b2,
        "estimates.jsonl differs (F printed from the CV model)"
    );
    // And a different F gives different tracks (the comparison above could fail).
    let other = load(
        "vo_lgcv.toml",
        &[
            "model.kind=linear",
            "model.transition=[[1.0, 0.9, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 1.0], [0.0, 0.0, 0.0, 1.0]]",
            "model.positions=[0, 2]",
        ],
    );
    let (_, b3, _) = run_track(&other, &scans, Some(&truth));
    assert!(b0 != b3);
}

#[test]
fn cw_inplane_transition_is_the_exact_cw_matrix() {
    let s = load("cw_inplane_track.toml", &[]);
    let n = 0.00110678;
    assert_eq!(s.spec.dt, 10.0);
    // The in-plane block [x, y, vx, vy] of the 3-D closed form (state [x, y, z, vx, vy, vz]).
    let phi = rfs::dynamics::cw_state_transition(n, 10.0);
    let zoh = rfs::dynamics::clohessy_wiltshire(n, 10.0).unwrap().a;
    let idx = [0, 1, 3, 4];
    for (r, &i) in idx.iter().enumerate() {
        for (c, &j) in idx.iter().enumerate() {
            let f = s.model.a[(r, c)];
            let scale = f.abs().max(1e-6);
            assert!(
                (f - phi[(i, j)]).abs() < 1e-12 * scale.max(1.0),
                "F[{r}][{c}] = {f}, closed form {}",
                phi[(i, j)]
            );
            assert!(
                (f - zoh[(i, j)]).abs() < 1e-10,
                "F[{r}][{c}] = {f}, exp(A_c dt) {}",
                zoh[(i, j)]
            );
        }
    }
    assert_eq!(s.model.position_indices, vec![0, 1]);
    assert_eq!(s.model.nu(), 0);
}

#[test]
fn cw_inplane_is_tracked_and_a_wrong_model_is_not() {
    let s = load("cw_inplane_track.toml", &[]);
    let (scans, truth) = simulate_scans(&s).unwrap();
    assert_eq!(truth.len(), 100);
    assert_eq!(truth[0].x.len(), 40);
    assert_eq!(truth[99].x.len(), 80);
    let (sum, _, est) = run_track(&s, &scans, Some(&truth));
    let ospa = ospa_mean(&sum);
    let mae = sum["tracking"]["cardinality_mae"].as_f64().unwrap();
    eprintln!("cw_inplane_track: OSPA mean {ospa:.3} m (c = 50, p = 1), cardinality MAE {mae:.3}");
    assert!(ospa < 6.0, "OSPA mean {ospa}");
    assert!(mae < 4.0, "cardinality MAE {mae}");
    let last = est.last().unwrap();
    assert!(
        (last.cardinality - 80.0).abs() < 4.0,
        "final expected cardinality {}",
        last.cardinality
    );
    // Each extracted state carries its component's weight and covariance (symmetric positive
    // definite, small: a few m^2 on the positions after 100 scans of 2 m fixes).
    assert_eq!(last.w.len(), last.x.len());
    assert_eq!(last.p.len(), last.x.len());
    for (w, p) in last.w.iter().zip(&last.p) {
        assert!(*w > 0.5 && *w < 1.6, "w {w}");
        let flat: Vec<f64> = p.iter().flatten().copied().collect();
        rfs::gaussian::cholesky("P", &flat, 4).unwrap();
        assert!(p[0][0] > 0.1 && p[0][0] < 4.0 && p[1][1] < 4.0, "P {p:?}");
    }
    // The same scans tracked with constant velocity (the orbital dynamics left out) lose the
    // targets: the bound above would fail with a wrong model.
    let cv = load(
        "cw_inplane_track.toml",
        &[
            "model.transition=[[1.0, 0.0, 10.0, 0.0], [0.0, 1.0, 0.0, 10.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]",
        ],
    );
    let (wrong, _, _) = run_track(&cv, &scans, Some(&truth));
    eprintln!(
        "with constant velocity instead: OSPA mean {:.3} m",
        ospa_mean(&wrong)
    );
    assert!(ospa_mean(&wrong) > 4.0 * ospa, "{}", wrong["tracking"]);
}

/// `scans` and `truth` without the steps `gap`.
fn without(
    scans: &[Scan],
    truth: &[TruthFrame],
    gap: std::ops::RangeInclusive<u64>,
) -> (Vec<Scan>, Vec<TruthFrame>) {
    (
        scans
            .iter()
            .filter(|s| !gap.contains(&s.k))
            .cloned()
            .collect(),
        truth
            .iter()
            .filter(|t| !gap.contains(&t.k))
            .cloned()
            .collect(),
    )
}

/// The same scans with `t` rewritten as if every scan followed the previous one by one step (the
/// behaviour of `track` before it looked at the elapsed time).
fn hide_gaps(scans: &[Scan], dt: f64) -> Vec<Scan> {
    scans
        .iter()
        .enumerate()
        .map(|(i, s)| Scan {
            t: i as f64 * dt,
            ..s.clone()
        })
        .collect()
}

/// The truth frames with the `t` of the matching scans (track checks that they agree).
fn truth_at(truth: &[TruthFrame], scans: &[Scan]) -> Vec<TruthFrame> {
    truth
        .iter()
        .zip(scans)
        .map(|(f, sc)| TruthFrame {
            t: sc.t,
            ..f.clone()
        })
        .collect()
}

fn cardinality_at(est: &[EstimateFrame], k: u64) -> f64 {
    est.iter().find(|e| e.k == k).unwrap().cardinality
}

#[test]
fn a_gap_in_vo_scans_is_predicted_over_the_time_that_elapsed() {
    let s = load("vo_lgcv.toml", &[]);
    let (scans, truth) = simulate_scans(&s).unwrap();
    let (gs, gt) = without(&scans, &truth, 10..=14);
    assert_eq!(gs.len(), 95);
    assert_eq!(gs[10].k, 15);
    assert_eq!(gt[10].x.len(), 3);
    let (_, _, full) = run_track(&s, &scans, Some(&truth));
    let (sum, _, est) = run_track(&s, &gs, Some(&gt));
    let hidden = hide_gaps(&gs, s.spec.dt);
    let (old_sum, _, old) = run_track(&s, &hidden, Some(&truth_at(&gt, &hidden)));
    let show = |e: &[EstimateFrame]| {
        (15..19)
            .map(|k| format!("{:.2}", cardinality_at(e, k)))
            .collect::<Vec<_>>()
            .join(" ")
    };
    eprintln!(
        "expected cardinality at k = 9: {:.2}; k = 15..18: all scans {}, gap {}, gap hidden {}",
        cardinality_at(&est, 9),
        show(&full),
        show(&est),
        show(&old)
    );
    eprintln!(
        "OSPA mean: gap {:.2}, gap hidden {:.2}",
        ospa_mean(&sum),
        ospa_mean(&old_sum)
    );
    assert_eq!(sum["gaps"]["count"], 1);
    assert_eq!(sum["gaps"]["missing_steps"], 5);
    assert_eq!(old_sum["gaps"]["count"], 0);
    // Three targets are present throughout k = 0..18.
    for k in 15..19 {
        assert!(
            cardinality_at(&est, k) > 2.5,
            "k {k}: {}",
            cardinality_at(&est, k)
        );
        assert!(
            cardinality_at(&est, k) < 4.5,
            "k {k}: {}",
            cardinality_at(&est, k)
        );
    }
    // One step per line instead: the targets are lost at the gap (the check above would fail).
    assert!(
        cardinality_at(&old, 15) < 1.5,
        "{}",
        cardinality_at(&old, 15)
    );
    // After the gap the estimates are where the targets are (OSPA, c = 100 m, over k = 16..18).
    let loc = |e: &[EstimateFrame], t: &[TruthFrame]| -> f64 {
        let mut sum = 0.0;
        for k in 16..19 {
            let a = e.iter().find(|f| f.k == k).unwrap();
            let b = t.iter().find(|f| f.k == k).unwrap();
            sum += rfs::metrics::ospa(&b.x, &a.x, &[0, 2], 100.0, 1.0)
                .unwrap()
                .distance;
        }
        sum / 3.0
    };
    assert!(loc(&est, &gt) < 20.0, "{}", loc(&est, &gt));
}

#[test]
fn a_gap_in_linear_model_scans_uses_f_to_the_power_m() {
    let s = load("cw_inplane_track.toml", &[]);
    let (scans, truth) = simulate_scans(&s).unwrap();
    let (gs, gt) = without(&scans, &truth, 50..=57);
    let (sum, _, est) = run_track(&s, &gs, Some(&gt));
    let hidden = hide_gaps(&gs, s.spec.dt);
    let (_, _, old) = run_track(&s, &hidden, Some(&truth_at(&gt, &hidden)));
    eprintln!(
        "cw_inplane_track without k = 50..57: expected cardinality at k = 58: {:.2} (gap hidden: {:.2}); OSPA mean {:.3}",
        cardinality_at(&est, 58),
        cardinality_at(&old, 58),
        ospa_mean(&sum)
    );
    assert!(cardinality_at(&est, 58) > 75.0);
    assert!(cardinality_at(&old, 58) < 40.0);
    assert!(ospa_mean(&sum) < 6.0);
}

#[test]
fn scans_must_be_whole_steps_apart() {
    let s = load("vo_lgcv.toml", &[]);
    let (scans, _) = simulate_scans(&s).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let mut bad = scans[..5].to_vec();
    bad[3].t = 3.5;
    bad[4].t = 4.5;
    let e = track(&s, &bad, None, &dir.path().join("a"))
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("scans:4: t = 3.5 is 1.5 steps of dt = 1 s") && e.contains("whole number"),
        "{e}"
    );
    let mut same = scans[..3].to_vec();
    same[2].t = same[1].t;
    let e = track(&s, &same, None, &dir.path().join("b"))
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("scans:3: t = 1 is 0 steps"), "{e}");
    assert!(!dir.path().join("a").exists() && !dir.path().join("b").exists());
    // Within the tolerance of a whole step: accepted.
    let mut jitter = scans[..5].to_vec();
    jitter[3].t += 1e-4;
    track(&s, &jitter, None, &dir.path().join("c")).unwrap();
}
