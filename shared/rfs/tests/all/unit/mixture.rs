use rfs::mixture::*;

/// The paper's 1-D example: unit Gaussians at 1, 4, 7, 11 integrate to 4 agents.
#[test]
fn paper_1d_example_integrates_to_four() {
    let m = Mixture::with_shared_cov(1, &[1.0; 4], &[1.0, 4.0, 7.0, 11.0], &[1.0]).unwrap();
    assert_eq!(m.total_weight(), 4.0);
    // Trapezoid quadrature of the intensity over a wide interval.
    let (a, b, n) = (-10.0, 22.0, 32_000);
    let h = (b - a) / n as f64;
    let mut s = 0.0;
    for k in 0..=n {
        let x = a + k as f64 * h;
        let w = if k == 0 || k == n { 0.5 } else { 1.0 };
        s += w * m.intensity(&[x]).unwrap();
    }
    assert!((s * h - 4.0).abs() < 1e-9, "integral {}", s * h);
    // Local maxima at the agent locations.
    for x in [1.0, 4.0, 7.0, 11.0] {
        let v = m.intensity(&[x]).unwrap();
        assert!(v > m.intensity(&[x - 0.1]).unwrap() && v > m.intensity(&[x + 0.1]).unwrap());
    }
}

#[test]
fn log_intensity_does_not_underflow() {
    let m = Mixture::with_shared_cov(2, &[1.0], &[0.0, 0.0], &[1.0, 0.0, 0.0, 1.0]).unwrap();
    let v = m.ln_intensity(&[100.0, 0.0]).unwrap();
    assert!(v.is_finite() && (v - (-5000.0 - rfs::gaussian::LN_2PI)).abs() < 1e-9);
}

#[test]
fn rejects_bad_components_with_names() {
    let e = Mixture::from_components(2, &[1.0], &[0.0, 0.0], &[1.0, 2.0, 2.0, 1.0]).unwrap_err();
    assert!(e.to_string().contains("component 0"), "{e}");
    assert!(Mixture::from_components(2, &[1.0], &[0.0], &[1.0, 0.0, 0.0, 1.0]).is_err());
    assert!(Mixture::from_components(2, &[-1.0], &[0.0, 0.0], &[1.0, 0.0, 0.0, 1.0]).is_err());
    assert!(Mixture::new(7).is_err());
}

#[test]
fn marginal_takes_sub_blocks() {
    let cov: Vec<f64> = (0..16)
        .map(|k| if k % 5 == 0 { 2.0 + k as f64 } else { 0.0 })
        .collect();
    let m = Mixture::from_components(4, &[0.5], &[1.0, 2.0, 3.0, 4.0], &cov).unwrap();
    let p = m.marginal(&[0, 2]).unwrap();
    assert_eq!(p.mean(0), &[1.0, 3.0]);
    assert_eq!(p.cov(0), &[2.0, 0.0, 0.0, 12.0]);
    assert_eq!(p.weight(0), 0.5);
}
