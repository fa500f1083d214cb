use nalgebra::DMatrix;
use rfs::measurement::SensorModel;
use rfs::stages::plant::Agent;
use rfs::stages::sensor::*;

fn model() -> SensorModel {
    SensorModel {
        measured: vec![0, 1],
        p_detect: 0.9,
        noise: DMatrix::identity(2, 2) * 0.01,
        clutter_rate: 5.0,
        region: vec![[-10.0, 10.0], [-10.0, 10.0]],
    }
}

#[test]
fn detection_rate_noise_and_clutter() {
    let s = SensorConfig::new(model(), 4, 3).unwrap();
    let agents: Vec<Agent> = (0..100)
        .map(|i| Agent {
            id: i,
            x: vec![0.0, 0.0, 0.0, 0.0],
        })
        .collect();
    let mut near = 0usize;
    let mut total = 0usize;
    for k in 0..200 {
        let z = s.scan(k, &agents);
        total += z.len();
        near += z
            .iter()
            .filter(|z| z[0].abs() < 0.5 && z[1].abs() < 0.5)
            .count();
        assert!(z.iter().all(|z| z.iter().all(|v| v.abs() <= 10.0)));
    }
    let per_scan_det = near as f64 / 200.0;
    assert!((per_scan_det - 90.0).abs() < 1.5, "{per_scan_det}");
    let per_scan_clutter = (total - near) as f64 / 200.0;
    assert!((per_scan_clutter - 5.0).abs() < 0.6, "{per_scan_clutter}");
    assert_eq!(s.scan(7, &agents), s.scan(7, &agents));
    assert_eq!(s.model.volume(), 400.0);
    assert_eq!(s.model.kappa(), 5.0 / 400.0);
    assert_eq!(
        s.model.h(4),
        DMatrix::from_row_slice(2, 4, &[1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0])
    );
}

#[test]
fn a_bad_model_is_an_error_naming_the_part() {
    let bad = |f: &dyn Fn(&mut SensorModel), name: &str| {
        let mut m = model();
        f(&mut m);
        let e = SensorConfig::new(m, 4, 0).unwrap_err().to_string();
        assert!(e.contains(name), "{e} should name {name}");
    };
    bad(&|m| m.measured = vec![], "H");
    bad(&|m| m.measured = vec![0, 4], "H");
    bad(&|m| m.p_detect = 1.5, "p_D");
    bad(&|m| m.noise = DMatrix::identity(3, 3), "R");
    bad(&|m| m.noise[(0, 0)] = -1.0, "R");
    bad(&|m| m.clutter_rate = f64::NAN, "clutter rate");
    bad(
        &|m| {
            m.region.pop();
        },
        "sensor region",
    );
    bad(&|m| m.region[1] = [1.0, 1.0], "sensor region coordinate 1");
}
