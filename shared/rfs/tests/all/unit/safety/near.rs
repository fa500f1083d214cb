use rfs::safety::near::*;

/// `n` agents in a `side` box (a few placed close), moved over 12 instants by a rotation
/// through `angle` about the origin, a drift and a per-agent wobble of up to `wobble`.
fn path(n: usize, side: f64, angle: f64, wobble: f64, seed: u64) -> Vec<Vec<f64>> {
    let mut s = seed;
    let mut next = move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let p0: Vec<[f64; 3]> = (0..n)
        .map(|_| [side * (next() - 0.5), side * (next() - 0.5), 0.0])
        .collect();
    let w: Vec<[f64; 2]> = (0..n)
        .map(|_| [wobble * (next() - 0.5), wobble * (next() - 0.5)])
        .collect();
    (0..=12)
        .map(|s| {
            let t = s as f64 / 12.0;
            let (sin, cos) = (angle * t).sin_cos();
            p0.iter()
                .zip(&w)
                .flat_map(|(p, w)| {
                    [
                        cos * p[0] - sin * p[1] + 0.3 * t + w[0] * t * t,
                        sin * p[0] + cos * p[1] - 0.1 * t + w[1] * t,
                        0.0,
                    ]
                })
                .collect()
        })
        .collect()
}

#[test]
fn the_relative_motion_search_finds_the_pairs_the_pieces_find() {
    let need = |i: usize, j: usize| 0.5 + 0.01 * ((i + j) % 3) as f64;
    let mut used = 0;
    for (seed, (n, side, angle, wobble)) in [
        (400, 12.0, 0.05, 0.0),
        (400, 12.0, 0.1, 0.3),
        (800, 14.0, 0.02, 0.8),
        (300, 8.0, 0.3, 2.0),
        (300, 8.0, 0.0, 6.0),
    ]
    .into_iter()
    .enumerate()
    {
        let path = path(n, side, angle, wobble, seed as u64 + 1);
        let own: Vec<f64> = (0..n).map(|i| 0.01 + 0.02 * (i % 5) as f64).collect();
        let slack = 0.1;
        let base = 0.5 + slack;
        let want = by_pieces(&path, 3, &own, base, slack, &need);
        assert!(!want.is_empty(), "case {seed}: no near pairs to find");
        if let Some(got) = by_relative_motion(&path, 3, &own, base, slack, &need) {
            used += 1;
            assert_eq!(got, want, "case {seed}");
        }
        assert_eq!(near_pairs(&path, 3, &own, base, slack, &need), want);
    }
    // The rotating and the lightly wobbling cases take the relative search; the wild one
    // falls back to the pieces.
    assert!((2..5).contains(&used), "{used}");
}
