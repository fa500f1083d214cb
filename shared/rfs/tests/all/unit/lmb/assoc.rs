use rfs::lmb::assoc::*;
use rfs::rng::Stream;
use rfs::rng::TickRng;

/// Every injective assignment, listed without recursion tricks: the oracle.
fn brute_force(tracks: &[TrackOptions], measurements: usize) -> (Vec<f64>, Vec<Vec<f64>>) {
    let n = tracks.len();
    let mut total = 0.0;
    let mut none = vec![0.0; n];
    let mut det: Vec<Vec<f64>> = tracks
        .iter()
        .map(|t| vec![0.0; t.detections.len()])
        .collect();
    let radix: Vec<usize> = tracks.iter().map(|t| t.detections.len() + 1).collect();
    let count: usize = radix.iter().product();
    for mut code in 0..count {
        let mut c = vec![0usize; n];
        for t in 0..n {
            c[t] = code % radix[t];
            code /= radix[t];
        }
        let mut taken = vec![0; measurements];
        let mut w = 1.0;
        for t in 0..n {
            if c[t] == 0 {
                w *= tracks[t].ln_none.exp();
            } else {
                let (m, ln) = tracks[t].detections[c[t] - 1];
                taken[m as usize] += 1;
                w *= ln.exp();
            }
        }
        if taken.iter().any(|&k| k > 1) {
            continue;
        }
        total += w;
        for t in 0..n {
            if c[t] == 0 {
                none[t] += w;
            } else {
                det[t][c[t] - 1] += w;
            }
        }
    }
    none.iter_mut().for_each(|v| *v /= total);
    det.iter_mut().flatten().for_each(|v| *v /= total);
    (none, det)
}

fn problem(seed: u64, n: usize, m: usize) -> Vec<TrackOptions> {
    let mut rng = TickRng::new(seed, Stream::Init, 0);
    (0..n)
        .map(|_| {
            let r = rng.uniform_in(0.05, 0.999);
            let mut detections = Vec::new();
            for j in 0..m {
                if rng.bernoulli(0.7) {
                    detections.push((j as u32, (r * 0.95).ln() + rng.uniform_in(-6.0, 8.0)));
                }
            }
            TrackOptions {
                ln_none: (1.0 - r * 0.95).ln(),
                detections,
            }
        })
        .collect()
}

#[test]
fn enumeration_matches_brute_force_on_small_groups() {
    for seed in 0..40 {
        let (n, m) = (2 + seed as usize % 2, 2 + seed as usize % 3);
        let tracks = problem(seed, n, m);
        let got = exact(&tracks, m);
        let (none, det) = brute_force(&tracks, m);
        for t in 0..n {
            assert!(
                (got.none[t] - none[t]).abs() < 1e-12,
                "seed {seed} track {t}"
            );
            for (g, d) in got.detections[t].iter().zip(&det[t]) {
                assert!((g - d).abs() < 1e-12);
            }
            let sum: f64 = got.none[t] + got.detections[t].iter().sum::<f64>();
            assert!((sum - 1.0).abs() < 1e-12);
        }
    }
}

#[test]
fn weights_far_below_the_smallest_float_still_normalise() {
    let tracks = vec![
        TrackOptions {
            ln_none: -800.0,
            detections: vec![(0, -790.0), (1, -805.0)],
        },
        TrackOptions {
            ln_none: -801.0,
            detections: vec![(0, -795.0)],
        },
    ];
    let got = exact(&tracks, 2);
    let (none, det) = brute_force(
        &tracks
            .iter()
            .map(|t| TrackOptions {
                ln_none: t.ln_none + 790.0,
                detections: t.detections.iter().map(|&(m, l)| (m, l + 790.0)).collect(),
            })
            .collect::<Vec<_>>(),
        2,
    );
    assert!((got.none[1] - none[1]).abs() < 1e-12);
    assert!((got.detections[0][0] - det[0][0]).abs() < 1e-12);
}

#[test]
fn gibbs_converges_to_the_exact_marginals() {
    let tracks = problem(7, 6, 5);
    let want = exact(&tracks, 5);
    let err = |sweeps: usize| {
        let mut rng = TickRng::new(1, Stream::Init, 3);
        let got = gibbs(&tracks, 5, sweeps, &mut rng);
        let mut e: f64 = 0.0;
        for t in 0..tracks.len() {
            e = e.max((got.none[t] - want.none[t]).abs());
            for o in 0..got.detections[t].len() {
                e = e.max((got.detections[t][o] - want.detections[t][o]).abs());
            }
        }
        (e, got.hypotheses)
    };
    let (few, h_few) = err(3);
    let (many, h_many) = err(30_000);
    assert!(h_many > h_few, "more sweeps visit more hypotheses");
    assert!(many < 2e-3, "30,000 sweeps: max error {many}");
    assert!(many <= few);
    // Same draws, same answer.
    let mut a = TickRng::new(1, Stream::Init, 3);
    let mut b = TickRng::new(1, Stream::Init, 3);
    assert_eq!(gibbs(&tracks, 5, 50, &mut a), gibbs(&tracks, 5, 50, &mut b));
}

#[test]
fn the_hypothesis_bound_counts_options() {
    let tracks = problem(3, 3, 4);
    let bound = hypothesis_bound(&tracks);
    let got = exact(&tracks, 4);
    assert!(got.hypotheses as f64 <= bound);
    assert!(got.hypotheses >= 1);
}
