use rfs::error::RfsError;
use rfs::linalg::checked::*;

#[test]
fn rejects_non_spd_and_asymmetric() {
    assert!(matches!(
        cholesky("c", &[1.0, 2.0, 2.0, 1.0], 2),
        Err(RfsError::NotSpd { .. })
    ));
    assert!(matches!(
        cholesky("c", &[1.0, 0.5, 0.0, 1.0], 2),
        Err(RfsError::NotSpd { .. })
    ));
    assert!(matches!(
        cholesky("c", &[1.0, f64::NAN, f64::NAN, 1.0], 2),
        Err(RfsError::NotFinite { .. })
    ));
}

#[test]
fn ln_det_and_mahalanobis_of_a_diagonal() {
    let c = cholesky("D", &[4.0, 0.0, 0.0, 9.0], 2).unwrap();
    assert!((ln_det(&c) - 36f64.ln()).abs() < 1e-14);
    assert!((mahalanobis2(&c, &[2.0, 3.0]) - 2.0).abs() < 1e-14);
}
