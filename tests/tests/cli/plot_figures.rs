//! `supervisor plot`: the figures of a double-integrator case and of a Clohessy-Wiltshire run name
//! their axes after the model, state what they draw, and keep their legends off the data.

use rfs_tests::{config, run_in_process, supervisor};
use std::path::Path;

/// The text elements of an SVG figure: (x of the anchor, content).
fn texts(dir: &Path, figure: &str) -> Vec<(f64, String)> {
    let p = dir.join("figures").join(format!("{figure}.svg"));
    let svg = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    svg.split("<text")
        .skip(1)
        .filter_map(|s| {
            let x = s.split("x=\"").nth(1)?.split('"').next()?.parse().ok()?;
            let body = &s[s.find('>')? + 1..];
            Some((x, body[..body.find("</text>")?].trim().to_string()))
        })
        .collect()
}

fn has(texts: &[(f64, String)], needle: &str) -> bool {
    texts.iter().any(|(_, t)| t.contains(needle))
}

fn plot(dir: &Path) {
    let o = supervisor(&["plot", dir.to_str().unwrap()]);
    assert!(
        o.status.success(),
        "plot failed:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Legend labels start right of the plots (the figures are 1000 px wide, the legend strip 200).
fn legend_outside(texts: &[(f64, String)], label: &str) {
    let (x, _) = texts
        .iter()
        .find(|(_, t)| t == label)
        .unwrap_or_else(|| panic!("no legend entry `{label}`"));
    assert!(
        *x >= 800.0,
        "legend entry `{label}` at x = {x}, over the plot"
    );
}

#[test]
fn figures_name_their_axes_and_state_what_they_draw() {
    let dir = tempfile::tempdir().unwrap();

    let case = dir.path().join("case1");
    run_in_process(&config("case1_l2q_qn.toml"), &case, &[]);
    plot(&case);
    let traj = texts(&case, "trajectories");
    assert!(has(&traj, "x [m]") && has(&traj, "y [m]") && !has(&traj, "radial"));
    legend_outside(&traj, "agent 0");
    let ctl = texts(&case, "controls");
    assert!(has(&ctl, "control inputs of 4 agents"), "controls title");
    assert!(has(&ctl, "a_x [m/s²]"), "controls unit");
    legend_outside(&ctl, "agent 3");
    // Four agents throughout: an integer axis fitted to 3..5, not 0..4 with "4.0" labels.
    let labels: Vec<String> = texts(&case, "cardinality")
        .into_iter()
        .map(|(_, t)| t)
        .collect();
    for n in ["3", "4", "5"] {
        assert!(
            labels.iter().any(|t| t == n),
            "count {n} labelled: {labels:?}"
        );
    }
    assert!(
        !labels
            .iter()
            .any(|t| ["0", "4.0", "3.5"].contains(&t.as_str())),
        "counts from 0 or with decimals: {labels:?}"
    );

    let cw = dir.path().join("cw");
    run_in_process(&config("cw77_imperfect.toml"), &cw, &["--set", "steps=10"]);
    plot(&cw);
    let snaps = texts(&cw, "trajectories");
    assert!(has(&snaps, "radial x [m]") && has(&snaps, "along-track y [m]"));
    let pos = texts(&cw, "positions");
    assert!(has(&pos, "cross-track z [m]"));
    assert!(has(&pos, "positions of 12 of "), "positions title");
    legend_outside(&pos, "agent 11");
    let ctl = texts(&cw, "controls");
    assert!(has(&ctl, "control inputs of 5 of "), "controls title");
    assert!(has(&ctl, "radial a_x [mm/s²]"), "controls axis");
    let ospa = texts(&cw, "ospa");
    assert!(has(&ospa, "c = 1 m, p = 1"), "OSPA settings stated");
}

#[test]
fn a_labeled_filter_run_gets_its_tracks_figure_and_others_do_not() {
    let dir = tempfile::tempdir().unwrap();
    let lmb = dir.path().join("lmb");
    let s = run_in_process(
        &config("cw77_imperfect_lmb.toml"),
        &lmb,
        &["--set", "steps=12"],
    );
    // The labeled filter's count is nearly certain; the GM-PHD's is Poisson (variance 77-80).
    let var = s["tracking"]["cardinality_var_mean"].as_f64().unwrap();
    assert!(var < 5.0, "{var}");
    plot(&lmb);
    let t = texts(&lmb, "tracks");
    // 77 prior tracks and the 3 started by the births at tick 10 (and maybe a clutter track).
    let title = t
        .iter()
        .find(|(_, s)| s.contains("estimated tracks, one colour per label"))
        .expect("the tracks figure's title");
    let n: usize = title
        .1
        .split(": ")
        .nth(1)
        .unwrap()
        .split(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!((80..=85).contains(&n), "{}", title.1);
    legend_outside(&t, "track 0.0");
    assert!(has(&t, "radial x [m]"));
    let phd = dir.path().join("phd");
    let s = run_in_process(&config("cw77_imperfect.toml"), &phd, &["--set", "steps=3"]);
    let var = s["tracking"]["cardinality_var_mean"].as_f64().unwrap();
    assert!((70.0..90.0).contains(&var), "{var}");
    plot(&phd);
    assert!(!phd.join("figures").join("tracks.svg").exists());
}
