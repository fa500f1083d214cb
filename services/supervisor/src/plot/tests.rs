//! The figures' helpers and a whole `plot` of small runs.

use super::axes::{Axis, decimals, equal_aspect, int_range, multiples, nice_step, tick_label};
use super::density::{BALANCED, Counts, cell_side, count_color, excess_color};
use super::series::{steps_post, zoh};

use super::*;
use plotters::prelude::{RGBColor, WHITE};

#[test]
fn counts_bin_points_into_cells_and_skip_those_outside() {
    let pts = [
        (0.1, 0.1),
        (0.2, 0.3),
        (1.5, 0.5),
        (1.9, 1.9),
        (5.0, 0.0),
        (f64::NAN, 0.0),
    ];
    let c = Counts::of(pts.into_iter(), (0.0, 2.0), (0.0, 2.0), 1.0);
    assert_eq!((c.nx, c.ny), (2, 2));
    assert_eq!(c.counts, vec![2, 1, 0, 1]);
    assert_eq!(c.max(), 2);
}

#[test]
fn count_colors_darken_with_the_count() {
    let (a, b) = (count_color(1, 100), count_color(100, 100));
    assert!(a.0 > count_color(10, 100).0 && count_color(10, 100).0 > b.0);
    assert_eq!(b, RGBColor(8, 48, 107));
    assert_eq!(count_color(1, 1), b);
    assert_eq!(count_color(0, 100), WHITE);
}

#[test]
fn excess_colors_are_white_when_balanced_and_saturate_at_the_largest() {
    assert_eq!(excess_color(0, 5), BALANCED);
    assert_eq!(excess_color(5, 5), RGBColor(33, 102, 172));
    assert_eq!(excess_color(-5, 5), RGBColor(178, 24, 43));
    assert_eq!(excess_color(-9, 5), excess_color(-5, 5));
}

#[test]
fn density_cells_hold_a_few_points_each() {
    let box_ = ((0.0, 100.0), (0.0, 50.0));
    // 10,000 points: about 33 cells across; few points: at least 16, many: at most 80.
    assert!((cell_side(10_000, box_.0, box_.1) - 100.0 / 33.0).abs() < 1e-12);
    assert_eq!(cell_side(3, box_.0, box_.1), 100.0 / 16.0);
    assert_eq!(cell_side(10_000_000, box_.0, box_.1), 100.0 / 80.0);
}

#[test]
fn zoh_holds_each_control_for_one_tick_and_drops_the_last() {
    let t = [0.0, 1.0, 2.0, 3.0];
    let u = [1.0, -2.0, 3.0, 99.0];
    let segs = zoh(&t, &u, 1.0, 3.0);
    assert_eq!(
        segs,
        vec![vec![
            (0.0, 1.0),
            (1.0, 1.0),
            (1.0, -2.0),
            (2.0, -2.0),
            (2.0, 3.0),
            (3.0, 3.0)
        ]]
    );
}

#[test]
fn zoh_breaks_at_missing_samples_and_gaps() {
    let t = [0.0, 1.0, 2.0, 5.0];
    let u = [1.0, f64::NAN, 2.0, 4.0];
    let segs = zoh(&t, &u, 1.0, 10.0);
    assert_eq!(
        segs,
        vec![
            vec![(0.0, 1.0), (1.0, 1.0)],
            vec![(2.0, 2.0), (3.0, 2.0)],
            vec![(5.0, 4.0), (6.0, 4.0)],
        ]
    );
}

#[test]
fn steps_post_holds_until_the_next_sample() {
    let segs = steps_post(&[0.0, 1.0, 2.0], &[4.0, 5.0, 3.0]);
    assert_eq!(
        segs,
        vec![vec![
            (0.0, 4.0),
            (1.0, 4.0),
            (1.0, 5.0),
            (2.0, 5.0),
            (2.0, 3.0)
        ]]
    );
}

#[test]
fn count_axis_fits_the_data_with_integer_ticks() {
    let a = Axis::counts([77.0, 80.0, 71.0, 81.6].into_iter());
    assert_eq!((a.lo, a.hi), (70.0, 83.0));
    assert!(a.ticks.iter().all(|v| v.fract() == 0.0), "{:?}", a.ticks);
    assert!(a.ticks.len() >= 4, "{:?}", a.ticks);
    assert_eq!(a.label(72.0), "72");
    let flat = Axis::counts([4.0, 4.0].into_iter());
    assert_eq!((flat.lo, flat.hi), (3.0, 5.0));
    assert_eq!(flat.ticks, vec![3.0, 4.0, 5.0]);
    assert_eq!(int_range([0.0, 2.0].into_iter()), (0.0, 3.0));
}

#[test]
fn ticks_are_nice_and_labels_tidy() {
    assert_eq!(nice_step(20.0, 6), 5.0);
    assert_eq!(nice_step(0.4, 10), 0.05);
    assert_eq!(
        multiples(-10.0, 10.0, 5.0),
        vec![-10.0, -5.0, 0.0, 5.0, 10.0]
    );
    assert_eq!(tick_label(500.0, decimals(100.0)), "500");
    assert_eq!(tick_label(0.1 + 0.2, decimals(0.05)), "0.30");
    assert_eq!(tick_label(-1e-17, decimals(0.1)), "0.0");
}

#[test]
fn equal_aspect_gives_both_axes_the_same_metres_per_pixel() {
    let (x, y) = equal_aspect((0.0, 10.0), (0.0, 1.0), (100, 50));
    assert_eq!(x, (0.0, 10.0));
    assert_eq!(y, (-2.0, 3.0));
    let (x, y) = equal_aspect((-1.0, 1.0), (-4.0, 4.0), (300, 400));
    assert!(((x.1 - x.0) / 300.0 - (y.1 - y.0) / 400.0).abs() < 1e-12);
    assert!(x.0 <= -1.0 && x.1 >= 1.0 && y.0 <= -4.0 && y.1 >= 4.0);
}

/// A small two-agent Clohessy-Wiltshire run directory in a fresh temporary directory.
/// A run directory as the writer makes it (`named`: columns named after the model, as now)
/// or as run directories written before the columns were named (`x<i>`, `u<i>`, `p<a>`).
fn fake_run(tag: &str, agents_header: &str, named: bool) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rfs-plot-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let w = |f: &str, s: &str| std::fs::write(dir.join(f), s).unwrap();
    let columns = if named {
        r#","state_columns":["x","y","z","vx","vy","vz"],"control_columns":["ax","ay","az"]"#
    } else {
        ""
    };
    w(
        "summary.json",
        &format!(
            r#"{{"scenario":"fake","dt":10.0,"model":{{"name":"clohessy_wiltshire","position_indices":[0,1,2]{columns}}}}}"#
        ),
    );
    w("scenario.toml", "[filter]\nospa_cutoff = 2.5\n");
    let mut a = format!("{agents_header}\n");
    let mut tk = if named {
        "k,t,true_count,expected_count,extracted_count,ospa,min_separation,min_separation_between\n"
    } else {
        "k,t,true_count,expected_count,extracted_count,ospa\n"
    }
    .to_string();
    let mut tg = if named {
        "k,t,index,x,y,z\n"
    } else {
        "k,t,index,p0,p1,p2\n"
    }
    .to_string();
    for k in 0..5 {
        let t = 10.0 * k as f64;
        for id in 0..2 {
            let s = if id == 0 { 1.0 } else { -1.0 };
            let x = s * (1.0 + 0.1 * k as f64);
            a += &format!("{k},{t},{id},1,{x},{x},0.01,0,0,0,{},0.0002,0\n", 1e-3 * s);
            tg += &format!("{k},{t},{id},{s},{s},0\n");
        }
        tk += &format!("{k},{t},2,{},{},0.{k}", 2.0 - 0.1 * k as f64, 2 - k % 2);
        if named {
            // The two agents 2 (1 + 0.1 k) sqrt 2 apart; a closer approach at tick 1.
            let sep = 2.0 * (1.0 + 0.1 * k as f64) * 2f64.sqrt();
            let between = if k == 1 { 0.3 } else { sep };
            tk += &format!(",{sep},{between}");
        }
        tk += "\n";
    }
    w(AGENTS, &a);
    w(TICKS, &tk);
    w(TARGETS, &tg);
    dir
}

/// The contents of an SVG's text elements.
fn texts(svg: &str) -> Vec<String> {
    svg.split("<text")
        .skip(1)
        .filter_map(|s| {
            let body = &s[s.find('>')? + 1..];
            Some(body[..body.find("</text>")?].trim().to_string())
        })
        .collect()
}

#[test]
fn plots_a_run_with_named_axes_and_stated_settings() {
    // A run directory written before the columns were named still plots.
    let old = fake_run("old", "k,t,id,alive,x0,x1,x2,x3,x4,x5,u0,u1,u2", false);
    plot_run(&old).unwrap();
    assert!(
        !old.join("figures").join("separation.svg").exists(),
        "no separation columns, no figure"
    );
    std::fs::remove_dir_all(&old).unwrap();
    let dir = fake_run("ok", "k,t,id,alive,x,y,z,vx,vy,vz,ax,ay,az", true);
    let files = plot_run(&dir).unwrap();
    for name in [
        "trajectories",
        "positions",
        "controls",
        "cardinality",
        "ospa",
        "separation",
    ] {
        for ext in ["png", "svg"] {
            let p = dir.join("figures").join(format!("{name}.{ext}"));
            assert!(files.contains(&p), "{} not written", p.display());
        }
    }
    let svg = |n: &str| std::fs::read_to_string(dir.join("figures").join(n)).unwrap();
    let traj = svg("trajectories.svg");
    assert!(traj.contains("radial x [m]") && traj.contains("along-track y [m]"));
    let pos = svg("positions.svg");
    assert!(pos.contains("cross-track z [m]") && pos.contains("positions of 2 agents"));
    let ctl = svg("controls.svg");
    assert!(ctl.contains("control inputs of 2 agents"), "controls title");
    assert!(ctl.contains("radial a_x [mm/s²]"), "controls unit");
    // OSPA c from scenario.toml, p from the default.
    assert!(svg("ospa.svg").contains("c = 2.5 m, p = 1"));
    // The closest pair against the default radius (no safety section in summary.json).
    let sep = texts(&svg("separation.svg"));
    assert!(
        sep.iter().any(|t| t == "radius 0.5 m (0 ticks below)"),
        "{sep:?}"
    );
    assert!(
        sep.iter().any(|t| t == "fake: closest pair of agents"),
        "{sep:?}"
    );

    let numbers: Vec<String> = texts(&svg("cardinality.svg"))
        .into_iter()
        .filter(|t| t.parse::<f64>().is_ok())
        .collect();
    assert!(numbers.contains(&"2".to_string()), "{numbers:?}");
    assert!(
        numbers.iter().all(|t| !t.contains('.')),
        "integer count labels: {numbers:?}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_missing_column_is_named() {
    let dir = fake_run("bad", "k,t,id,alive,x,yy,z,vx,vy,vz,ax,ay,az", true);
    let e = format!("{:#}", plot_run(&dir).unwrap_err());
    assert!(e.contains("agents.csv") && e.contains("`y`"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}
