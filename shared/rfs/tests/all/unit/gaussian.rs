use rfs::gaussian::*;

#[test]
fn standard_normal_at_zero() {
    let c = cholesky("I", &[1.0, 0.0, 0.0, 1.0], 2).unwrap();
    let v = ln_normal(&[0.0, 0.0], &[0.0, 0.0], &c);
    assert!((v - (-LN_2PI)).abs() < 1e-14);
}

#[test]
fn ln_sum_exp_is_stable() {
    let v = ln_sum_exp(&[-1000.0, -1000.0]);
    assert!((v - (-1000.0 + 2f64.ln())).abs() < 1e-12);
    assert_eq!(ln_sum_exp(&[]), f64::NEG_INFINITY);
}
