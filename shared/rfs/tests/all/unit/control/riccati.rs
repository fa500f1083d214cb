//! The Riccati step's unit test: the blocked dense step equals the scalar step to rounding.

use rfs::control::riccati::*;

/// The blocked dense step computes what the scalar step computes (to rounding), on a random
/// coupled group of 12 Clohessy-Wiltshire components (72 states), at several `mu`, including
/// the verdict on positive definiteness.
#[test]
fn dense_step_matches_the_scalar_step() {
    let model = rfs::dynamics::clohessy_wiltshire(0.00110678, 30.0).unwrap();
    let (nx, nu, group) = (6, 3, 12);
    let (gn, gm) = (group * nx, group * nu);
    let a: Vec<f64> = (0..nx * nx).map(|i| model.a[(i / nx, i % nx)]).collect();
    let b: Vec<f64> = (0..nx * nu).map(|i| model.b[(i / nu, i % nu)]).collect();
    let r2 = [2e4, 0.0, 0.0, 0.0, 2e4, 0.0, 0.0, 0.0, 2e4];
    let mut btb = vec![0.0; nu * nu];
    let mut bta = vec![0.0; nu * nx];
    for c in 0..nu {
        for e in 0..nu {
            btb[c * nu + e] = (0..nx).map(|r| b[r * nu + c] * b[r * nu + e]).sum();
        }
        for e in 0..nx {
            bta[c * nx + e] = (0..nx).map(|r| b[r * nu + c] * a[r * nx + e]).sum();
        }
    }
    let md = StepModel {
        a: &a,
        b: &b,
        r2: &r2,
        btb: &btb,
        bta: &bta,
        nx,
        nu,
    };
    let mut seed = 7u64;
    let mut rnd = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    };
    // A symmetric V_xx' with a strong positive diagonal and indefinite coupling.
    let mut vxx = vec![0.0; gn * gn];
    for r in 0..gn {
        for c in 0..=r {
            let v = if r == c {
                50.0 + 10.0 * rnd()
            } else {
                5.0 * rnd()
            };
            vxx[r * gn + c] = v;
            vxx[c * gn + r] = v;
        }
    }
    let vx: Vec<f64> = (0..gn).map(|_| rnd()).collect();
    let uk: Vec<f64> = (0..gm).map(|_| 1e-4 * rnd()).collect();
    let mut verdicts = Vec::new();
    for mu in [0.0, 1e2, 1e6] {
        let (mut vx1, mut vxx1) = (vx.clone(), vxx.clone());
        let (mut vx2, mut vxx2) = (vx.clone(), vxx.clone());
        let (mut k1, mut f1) = (vec![0.0; gm * gn], vec![0.0; gm]);
        let (mut k2, mut f2) = (vec![0.0; gm * gn], vec![0.0; gm]);
        let mut s = Scratch::sized(group, nx, nu);
        let one = step_group(
            md, group, mu, &uk, &mut vx1, &mut vxx1, &mut k1, &mut f1, &mut s,
        );
        let two = step_dense(md, group, mu, &uk, &mut vx2, &mut vxx2, &mut k2, &mut f2);
        assert_eq!(one.is_some(), two.is_some(), "mu {mu}");
        verdicts.push(one.is_some());
        let (Some(d1), Some(d2)) = (one, two) else {
            continue;
        };
        let close = |x: &[f64], y: &[f64], what: &str| {
            let scale = x.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-300);
            for (p, q) in x.iter().zip(y) {
                assert!((p - q).abs() <= 1e-9 * scale, "mu {mu} {what}: {p} vs {q}");
            }
        };
        close(&[d1.0, d1.1], &[d2.0, d2.1], "dV");
        close(&k1, &k2, "K");
        close(&f1, &f2, "k");
        close(&vx1, &vx2, "V_x");
        close(&vxx1, &vxx2, "V_xx");
    }
    assert!(verdicts.iter().any(|v| *v), "no mu factored: {verdicts:?}");
}
