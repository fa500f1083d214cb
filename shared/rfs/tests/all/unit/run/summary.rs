#[test]
fn histogram_quantiles_within_one_percent() {
    let mut h = rfs::run::summary::LogHistogram::default();
    let v: Vec<f64> = (1..=10_000).map(|i| i as f64 * 0.01).collect();
    v.iter().for_each(|x| h.add(*x));
    let (m, p) = rfs::run::summary::median_p99(&v);
    assert!(
        (h.quantile(0.5) / m - 1.0).abs() < 0.01,
        "{} vs {m}",
        h.quantile(0.5)
    );
    assert!((h.quantile(0.99) / p - 1.0).abs() < 0.01);
    assert_eq!(
        rfs::run::summary::LogHistogram::default().quantile(0.5),
        0.0
    );
}

use rfs::run::summary::*;

#[test]
fn settling_of_a_first_order_response() {
    // x(t) = 1 - exp(-t/tau): settles to 2 % at about 4 tau.
    let tau = 0.05;
    let t: Vec<f64> = (0..=400).map(|k| k as f64 * 0.001).collect();
    let x: Vec<f64> = t.iter().map(|t| 1.0 - (-t / tau).exp()).collect();
    let ts = settling_time(&t, &x, 0.02).unwrap();
    assert!((ts - 0.196).abs() < 0.005, "{ts}");
    // A ramp never settles.
    assert_eq!(settling_time(&t, &t, 0.02), None);
}

#[test]
fn nearest_and_percentiles() {
    let (axis, e) = nearest_target_error(&[1.1, 0.9], &[vec![5.0, 5.0], vec![1.0, 1.0]]);
    assert!((axis[0] - 0.1).abs() < 1e-12 && (e - 0.02f64.sqrt()).abs() < 1e-12);
    let v: Vec<f64> = (1..=100).map(f64::from).collect();
    assert_eq!(median_p99(&v), (50.5, 99.0));
}
