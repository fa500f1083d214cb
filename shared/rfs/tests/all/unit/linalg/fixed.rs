// Index loops mirror the matrix formulas, as in the module under test.
#![allow(clippy::needless_range_loop)]

use rfs::linalg::fixed::*;

#[test]
fn factor_solves_and_precision() {
    let a: Mat<3> = [[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]];
    let t = Tri::new(&a).unwrap();
    let p = t.product();
    for r in 0..3 {
        for c in 0..3 {
            assert!((p[r][c] - a[r][c]).abs() < 1e-14);
        }
    }
    let b = [1.0, -2.0, 0.5];
    let x = t.solve(&b);
    for r in 0..3 {
        let ax: f64 = (0..3).map(|c| a[r][c] * x[c]).sum();
        assert!((ax - b[r]).abs() < 1e-13);
    }
    let prec = t.precision();
    for r in 0..3 {
        for c in 0..3 {
            let v: f64 = (0..3).map(|k| a[r][k] * prec[k][c]).sum();
            assert!((v - if r == c { 1.0 } else { 0.0 }).abs() < 1e-13);
        }
    }
    let det = 4.0 * (3.0 * 2.0 - 0.04) - 1.0 * (2.0 - 0.1) + 0.5 * (0.2 - 1.5);
    assert!((t.ln_det() - f64::ln(det)).abs() < 1e-13);
    assert!((ln_det(&t.l) - f64::ln(det)).abs() < 1e-13);
    let mut packed = [0.0; 6];
    t.pack(&mut packed);
    assert_eq!(Tri::<3>::unpack(&packed), t);
    assert!(t.lambda_max_bound() >= 4.0);
    // One recurrence: the same factor through either interface.
    assert_eq!(cholesky(&a), Some(t.l));
}

#[test]
fn rejects_indefinite_and_nan() {
    assert!(Tri::<2>::new(&[[1.0, 2.0], [2.0, 1.0]]).is_none());
    assert!(Tri::<2>::new(&[[f64::NAN, 0.0], [0.0, 1.0]]).is_none());
    assert!(cholesky(&[[1.0, 2.0], [2.0, 1.0]]).is_none());
    assert!(cholesky(&[[f64::NAN]]).is_none());
    // The pivot rules differ on an infinite pivot only.
    assert!(cholesky(&[[f64::INFINITY]]).is_none());
    assert!(Tri::<1>::new(&[[f64::INFINITY]]).is_some());
}

#[test]
fn cholesky_and_solves_agree_with_the_matrix() {
    let a: Mat<3, 3> = [[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]];
    let l = cholesky(&a).unwrap();
    let llt = mul_bt(&l, &l);
    for r in 0..3 {
        for c in 0..3 {
            assert!((llt[r][c] - a[r][c]).abs() < 1e-14);
        }
    }
    let inv = inv_diagonal(&l);
    let b = [1.0, -2.0, 0.5];
    let x = backward_t(&l, &inv, &forward(&l, &inv, &b));
    let ax = mat_vec(&a, &x);
    for i in 0..3 {
        assert!((ax[i] - b[i]).abs() < 1e-13);
    }
    let q: f64 = (0..3).map(|i| b[i] * x[i]).sum();
    assert!((mahalanobis2(&l, &inv, &b) - q).abs() < 1e-13);
}
