use rfs::rng::*;

#[test]
fn same_key_same_draws_different_key_different_draws() {
    let a: Vec<u64> = (0..5)
        .map({
            let mut r = TickRng::new(7, Stream::Sensor, 3);
            move |_| r.next_u64()
        })
        .collect();
    let b: Vec<u64> = (0..5)
        .map({
            let mut r = TickRng::new(7, Stream::Sensor, 3);
            move |_| r.next_u64()
        })
        .collect();
    let c = TickRng::new(7, Stream::Sensor, 4).next_u64();
    let d = TickRng::new(7, Stream::Plant, 3).next_u64();
    assert_eq!(a, b);
    assert_ne!(a[0], c);
    assert_ne!(a[0], d);
}

#[test]
fn moments_are_right() {
    let mut r = TickRng::new(1, Stream::Init, 0);
    let n = 200_000;
    let (mut s, mut s2, mut u) = (0.0, 0.0, 0.0);
    for _ in 0..n {
        let x = r.normal();
        s += x;
        s2 += x * x;
        u += r.uniform();
    }
    let nf = n as f64;
    assert!((s / nf).abs() < 0.01);
    assert!((s2 / nf - 1.0).abs() < 0.01);
    assert!((u / nf - 0.5).abs() < 0.005);
    let lam = 10.0;
    let m: f64 = (0..20_000).map(|_| r.poisson(lam) as f64).sum::<f64>() / 20_000.0;
    assert!((m - lam).abs() < 0.1, "poisson mean {m}");
    let big: f64 = (0..2000).map(|_| r.poisson(1000.0) as f64).sum::<f64>() / 2000.0;
    assert!((big - 1000.0).abs() < 3.0, "poisson mean {big}");
}

#[test]
fn poisson_draws_of_the_shipped_clutter_rates_are_pinned() {
    // The inversion draws (lambda up to POISSON_INVERSION_MAX) are what the shipped
    // scenarios' digests hold: these sums change only if those draws change.
    let sums: Vec<u64> = [0.5, 64.9, 649.0, 2500.0, 10_000.0]
        .iter()
        .map(|&lam| {
            let mut r = TickRng::new(42, Stream::Sensor, 7);
            (0..50).map(|_| r.poisson(lam)).sum()
        })
        .collect();
    assert_eq!(sums, PINNED_SUMS, "{sums:?}");
}

const PINNED_SUMS: [u64; 5] = [22, 3228, 32393, 124821, 499262];

#[test]
fn poisson_of_a_large_mean_is_o1_and_has_the_right_moments() {
    for lam in [10_000.5, 1e5, 1e12] {
        let mut r = TickRng::new(3, Stream::Sensor, 1);
        let n = 20_000;
        let started = std::time::Instant::now();
        let draws: Vec<f64> = (0..n).map(|_| r.poisson(lam) as f64).collect();
        // 20000 draws by inversion of 1e12 would take hours; PTRS takes milliseconds.
        assert!(started.elapsed().as_secs() < 5, "lambda {lam}");
        let mean = draws.iter().sum::<f64>() / n as f64;
        let var = draws.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n as f64;
        let se = (lam / n as f64).sqrt();
        assert!((mean - lam).abs() < 5.0 * se, "lambda {lam}: mean {mean}");
        assert!(
            (var / lam - 1.0).abs() < 0.05,
            "lambda {lam}: variance {var}"
        );
    }
    assert!((ln_factorial(20.0) - 42.335_616_460_753_485).abs() < 1e-9);
    assert!((ln_factorial(9.0) - 12.801_827_480_081_469).abs() < 1e-12);
}
