use rfs::lmb::cardinality::*;

#[test]
fn small_sets_match_enumeration() {
    let r = [0.3, 0.9, 1.0, 0.0, 0.5, 0.75];
    let c = Cardinality::of(&r);
    let mut want = [0.0; 7];
    for mask in 0u32..64 {
        let mut p = 1.0;
        for (i, &ri) in r.iter().enumerate() {
            p *= if mask >> i & 1 == 1 { ri } else { 1.0 - ri };
        }
        want[mask.count_ones() as usize] += p;
    }
    for (k, &w) in want.iter().enumerate() {
        assert!((c.probability(k) - w).abs() < 1e-14, "n = {k}");
    }
    assert!((c.mean - 3.45).abs() < 1e-12);
    assert_eq!(c.map(), 3);
}

#[test]
fn a_large_set_keeps_a_narrow_window_and_its_moments() {
    let r: Vec<f64> = (0..10_000)
        .map(|i| 0.9 + 0.099 * ((i % 7) as f64 / 6.0))
        .collect();
    let c = Cardinality::of(&r);
    let total: f64 = c.pmf.iter().sum();
    assert!((total - 1.0).abs() < 1e-9);
    let mean: f64 = c
        .pmf
        .iter()
        .enumerate()
        .map(|(i, &v)| (c.offset + i) as f64 * v)
        .sum();
    assert!((mean - c.mean).abs() < 1e-6, "{mean} vs {}", c.mean);
    assert!(c.pmf.len() < 400, "window {}", c.pmf.len());
    assert!((c.map() as f64 - c.mean).abs() <= 1.0);
}
