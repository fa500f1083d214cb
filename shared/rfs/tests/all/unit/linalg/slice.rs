use rfs::linalg::slice::*;

#[test]
fn cholesky_solves_spd_system() {
    // A = M M^T + I, 4 x 4.
    let m = [
        1.0, 2.0, 0.5, -1.0, 0.0, 1.0, 3.0, 2.0, -2.0, 0.5, 1.0, 0.0, 1.0, 1.0, 1.0, 1.0,
    ];
    let n = 4;
    let mut a = vec![0.0; 16];
    for i in 0..n {
        for j in 0..n {
            let mut s = if i == j { 1.0 } else { 0.0 };
            for k in 0..n {
                s += m[i * n + k] * m[j * n + k];
            }
            a[i * n + j] = s;
        }
    }
    let x = [1.0, -2.0, 3.0, 0.5, 2.0, 1.0, -1.0, 4.0];
    let mut b = vec![0.0; 8];
    for i in 0..n {
        for c in 0..2 {
            b[i * 2 + c] = (0..n).map(|k| a[i * n + k] * x[k * 2 + c]).sum();
        }
    }
    let mut l = a.clone();
    assert!(cholesky_in_place(&mut l, n));
    cholesky_solve_in_place(&l, n, &mut b, 2);
    for (got, want) in b.iter().zip(x) {
        assert!((got - want).abs() < 1e-12, "{got} vs {want}");
    }
    // The same recurrence as the fixed-size factor.
    let fixed = rfs::linalg::fixed::cholesky::<4>(&rfs::linalg::fixed::load(&a)).unwrap();
    assert_eq!(fixed.as_flattened(), &l[..]);
    assert!(gershgorin_bound(&a, n) >= a[0]);
}

#[test]
fn cholesky_rejects_indefinite_and_singular() {
    let mut a = vec![1.0, 2.0, 2.0, 1.0];
    assert!(!cholesky_in_place(&mut a, 2));
    let mut s = vec![1.0, 1.0, 1.0, 1.0];
    assert!(!cholesky_in_place(&mut s, 2));
    let mut nan = vec![f64::NAN, 0.0, 0.0, 1.0];
    assert!(!cholesky_in_place(&mut nan, 2));
}
