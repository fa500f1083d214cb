//! The geometric assignment solver (`rfs::metrics::assign_points`) against the dense Hungarian
//! method and brute force: same optimal total, same assignment where the optimum is unique, OSPA
//! and GOSPA equal to their dense computation, degenerate inputs, and large star patterns.

use proptest::prelude::*;
use rfs::metrics::{
    AssignOptions, PointCost, assign, assign_points, assign_points_with, assignment_error,
    count_within, gospa, ospa,
};

fn d(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

fn full_cost(cost: PointCost, a: &[f64], b: &[f64]) -> f64 {
    let dd = d(a, b);
    match cost {
        PointCost::Distance => dd,
        PointCost::SquaredDistance => a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum(),
        PointCost::CutOff { c, p } => dd.min(c).powf(p),
    }
}

/// The dense reference: the Hungarian method on the full matrix, rows = `a`.
fn dense(a: &[Vec<f64>], b: &[Vec<f64>], cost: PointCost) -> (f64, Vec<Option<usize>>) {
    let m: Vec<f64> = a
        .iter()
        .flat_map(|x| b.iter().map(move |y| full_cost(cost, x, y)))
        .collect();
    let r = assign(&m, a.len(), b.len()).unwrap();
    (r.cost, r.row_to_col)
}

/// [`dense`], and whether the optimum is unique (for a cut-off: its pairs closer than `c`): no
/// optimal assignment avoids any of its (counting) pairs.
fn dense_unique(
    a: &[Vec<f64>],
    b: &[Vec<f64>],
    cost: PointCost,
) -> (f64, Vec<Option<usize>>, bool) {
    let mut m: Vec<f64> = a
        .iter()
        .flat_map(|x| b.iter().map(move |y| full_cost(cost, x, y)))
        .collect();
    let r = assign(&m, a.len(), b.len()).unwrap();
    let mut unique = true;
    let big = 1e6;
    for (i, j) in effective(a, b, cost, &r.row_to_col).iter().enumerate() {
        if let Some(j) = *j {
            let k = i * b.len() + j;
            let keep = m[k];
            m[k] = big;
            let alt = assign(&m, a.len(), b.len()).unwrap().cost;
            m[k] = keep;
            if alt <= r.cost + 1e-9 * (1.0 + r.cost.abs()) {
                unique = false;
                break;
            }
        }
    }
    (r.cost, r.row_to_col, unique)
}

/// The pairs that count: all of them, or under a cut-off only those closer than `c`.
fn effective(
    a: &[Vec<f64>],
    b: &[Vec<f64>],
    cost: PointCost,
    map: &[Option<usize>],
) -> Vec<Option<usize>> {
    map.iter()
        .enumerate()
        .map(|(i, j)| {
            j.filter(|&j| match cost {
                PointCost::CutOff { c, .. } => d(&a[i], &b[j]) < c,
                _ => true,
            })
        })
        .collect()
}

/// All injective maps of the smaller side: (cost, effective assignment of `a`).
fn brute_force(a: &[Vec<f64>], b: &[Vec<f64>], cost: PointCost) -> Vec<(f64, Vec<Option<usize>>)> {
    fn rec(
        i: usize,
        n: usize,
        m: usize,
        used: &mut Vec<bool>,
        cur: &mut Vec<usize>,
        out: &mut Vec<Vec<usize>>,
    ) {
        if i == n {
            out.push(cur.clone());
            return;
        }
        for j in 0..m {
            if !used[j] {
                used[j] = true;
                cur.push(j);
                rec(i + 1, n, m, used, cur, out);
                cur.pop();
                used[j] = false;
            }
        }
    }
    let a_small = a.len() <= b.len();
    let (n, m) = if a_small {
        (a.len(), b.len())
    } else {
        (b.len(), a.len())
    };
    let mut maps = Vec::new();
    rec(0, n, m, &mut vec![false; m], &mut Vec::new(), &mut maps);
    maps.into_iter()
        .map(|p| {
            let mut amap = vec![None; a.len()];
            let mut total = 0.0;
            for (i, &j) in p.iter().enumerate() {
                let (ia, ib) = if a_small { (i, j) } else { (j, i) };
                amap[ia] = Some(ib);
                total += full_cost(cost, &a[ia], &b[ib]);
            }
            (total, effective(a, b, cost, &amap))
        })
        .collect()
}

fn check_valid(a: &[Vec<f64>], b: &[Vec<f64>], cost: PointCost, r: &rfs::metrics::PointAssignment) {
    assert_eq!(r.a_to_b.len(), a.len());
    assert_eq!(r.b_to_a.len(), b.len());
    let mut pairs = 0;
    for (i, j) in r.a_to_b.iter().enumerate() {
        if let Some(j) = *j {
            assert_eq!(r.b_to_a[j], Some(i));
            pairs += 1;
            if let PointCost::CutOff { c, .. } = cost {
                assert!(d(&a[i], &b[j]) < c);
            }
        }
    }
    assert_eq!(pairs, r.b_to_a.iter().flatten().count());
    if !matches!(cost, PointCost::CutOff { .. }) {
        assert_eq!(pairs, a.len().min(b.len()));
    }
}

fn close(x: f64, y: f64) -> bool {
    (x - y).abs() <= 1e-9 * (1.0 + x.abs().max(y.abs()))
}

fn costs() -> impl Strategy<Value = PointCost> {
    prop_oneof![
        Just(PointCost::Distance),
        Just(PointCost::SquaredDistance),
        (0.3f64..6.0, 1.0f64..3.0).prop_map(|(c, p)| PointCost::CutOff { c, p }),
    ]
}

/// Small point sets: continuous coordinates, or a coarse integer lattice (ties and duplicates).
fn sets(max: usize) -> impl Strategy<Value = (Vec<Vec<f64>>, Vec<Vec<f64>>)> {
    (1usize..=3, 0..=max, 0..=max, any::<bool>()).prop_flat_map(|(dim, n, m, lattice)| {
        let coord = if lattice {
            (0i32..4).prop_map(f64::from).boxed()
        } else {
            (-5.0f64..5.0).boxed()
        };
        (
            proptest::collection::vec(proptest::collection::vec(coord.clone(), dim), n),
            proptest::collection::vec(proptest::collection::vec(coord, dim), m),
        )
    })
}

/// Two sets of the same size (3 to `max`), continuous or on a lattice.
fn balanced_sets(max: usize) -> impl Strategy<Value = (Vec<Vec<f64>>, Vec<Vec<f64>>)> {
    (1usize..=3, 3..=max, any::<bool>()).prop_flat_map(|(dim, n, lattice)| {
        let coord = if lattice {
            (0i32..6).prop_map(f64::from).boxed()
        } else {
            (-5.0f64..5.0).boxed()
        };
        let set = proptest::collection::vec(proptest::collection::vec(coord, dim), n);
        (set.clone(), set)
    })
}

/// The sparse path only (no dense fallback), starting from `k` neighbours.
fn sparse_opts(k: usize) -> AssignOptions {
    AssignOptions {
        initial_k: k,
        dense_above: f64::INFINITY,
        ..AssignOptions::default()
    }
}

/// [`sparse_opts`] always starting balanced problems from coarser levels, even tiny ones.
fn coarse_opts(k: usize) -> AssignOptions {
    AssignOptions {
        multiscale_from: 3,
        cold_pops: 0,
        ..sparse_opts(k)
    }
}

/// [`sparse_opts`] never using a coarser level.
fn cold_opts(k: usize) -> AssignOptions {
    AssignOptions {
        multiscale_from: usize::MAX,
        ..sparse_opts(k)
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(600))]

    /// Optimal total equal to brute force; the same assignment when the optimum is unique.
    #[test]
    fn optimal_as_brute_force((a, b) in sets(6), cost in costs(), k in 1usize..4) {
        let idx: Vec<usize> = (0..a.first().or(b.first()).map_or(1, Vec::len)).collect();
        let all = brute_force(&a, &b, cost);
        let best = all.iter().map(|e| e.0).fold(f64::INFINITY, f64::min);
        for opts in [AssignOptions::default(), sparse_opts(k), coarse_opts(k)] {
            let r = assign_points_with(&a, &b, &idx, cost, &opts).unwrap();
            check_valid(&a, &b, cost, &r);
            let best = if all.is_empty() { 0.0 } else { best };
            prop_assert!(close(r.cost, best), "{} vs brute force {best}", r.cost);
            let optimal: Vec<&Vec<Option<usize>>> =
                all.iter().filter(|e| close(e.0, best)).map(|e| &e.1).collect();
            if optimal.iter().all(|m| *m == optimal[0]) && !optimal.is_empty() {
                prop_assert_eq!(&r.a_to_b, optimal[0]);
            }
        }
    }

    /// Larger problems against the Hungarian method, forcing the sparse path with few neighbours.
    #[test]
    fn optimal_as_hungarian((a, b) in sets(40), cost in costs(), k in 1usize..10) {
        let idx: Vec<usize> = (0..a.first().or(b.first()).map_or(1, Vec::len)).collect();
        let (hc, hmap, unique) = dense_unique(&a, &b, cost);
        for opts in [sparse_opts(k), coarse_opts(k)] {
            let r = assign_points_with(&a, &b, &idx, cost, &opts).unwrap();
            check_valid(&a, &b, cost, &r);
            prop_assert!(close(r.cost, hc), "{} vs Hungarian {hc}", r.cost);
            if unique {
                prop_assert_eq!(&r.a_to_b, &effective(&a, &b, cost, &hmap));
            }
        }
    }

    /// Balanced problems through coarser (aggregated, weighted) levels, down to a few points.
    #[test]
    fn coarse_levels_keep_the_optimum(
        (a, b) in balanced_sets(60),
        squared in any::<bool>(),
        k in 1usize..6,
    ) {
        let idx: Vec<usize> = (0..a[0].len()).collect();
        let cost = if squared { PointCost::SquaredDistance } else { PointCost::Distance };
        let (hc, hmap, unique) = dense_unique(&a, &b, cost);
        let r = assign_points_with(&a, &b, &idx, cost, &coarse_opts(k)).unwrap();
        check_valid(&a, &b, cost, &r);
        prop_assert!(close(r.cost, hc), "{} vs Hungarian {hc}", r.cost);
        if unique {
            prop_assert_eq!(&r.a_to_b, &hmap);
        }
    }

    /// OSPA and GOSPA equal their dense computation.
    #[test]
    fn ospa_gospa_as_dense((x, y) in sets(30), c in 0.3f64..8.0, p in 1.0f64..3.0) {
        let idx: Vec<usize> = (0..x.first().or(y.first()).map_or(1, Vec::len)).collect();
        let o = ospa(&x, &y, &idx, c, p).unwrap();
        let g = gospa(&x, &y, &idx, c, p).unwrap();
        let (n, m) = (x.len().max(y.len()), x.len().min(y.len()));
        let (small, large) = if x.len() <= y.len() { (&x, &y) } else { (&y, &x) };
        let (total, map, unique) = dense_unique(small, large, PointCost::CutOff { c, p });
        if n > 0 {
            let card = c.powf(p) * (n - m) as f64;
            let want = ((total + card) / n as f64).powf(1.0 / p);
            prop_assert!(close(o.distance, want), "OSPA {} vs {want}", o.distance);
        } else {
            prop_assert_eq!(o.distance, 0.0);
        }
        let mut loc = 0.0;
        let mut real = 0;
        for (i, j) in map.iter().enumerate() {
            if let Some(j) = *j {
                let dij = d(&small[i], &large[j]);
                if dij < c {
                    loc += dij.powf(p);
                    real += 1;
                }
            }
        }
        let gd = (loc + 0.5 * c.powf(p) * (x.len() + y.len() - 2 * real) as f64).powf(1.0 / p);
        prop_assert!(close(g.distance, gd), "GOSPA {} vs {gd}", g.distance);
        if unique {
            // A unique optimum: the same pairs, hence the same bits.
            prop_assert_eq!(g.missed, x.len() - real);
            prop_assert_eq!(g.localisation, loc);
        }
    }

    /// count_within equals the brute-force count.
    #[test]
    fn count_within_as_brute_force((t, a) in sets(30), r in 0.0f64..4.0) {
        let idx: Vec<usize> = (0..t.first().or(a.first()).map_or(1, Vec::len)).collect();
        let want = t.iter().filter(|x| a.iter().any(|y| d(x, y) <= r)).count();
        prop_assert_eq!(count_within(&t, &a, &idx, r).unwrap(), want);
    }
}

/// SplitMix64 in [0, 1).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// About `n` points of a filled five-pointed star on a 1.25 m grid (z = 0).
fn star(n: usize) -> Vec<Vec<f64>> {
    // The unit pentagram's area fraction of its bounding box is about 0.3; scale to fit n points.
    let side = (n as f64 / 0.3).sqrt() * 1.25;
    let vx = [0.5, 0.2, 1.0, 0.0, 0.8, 0.5].map(|v| (v - 0.5) * side);
    let vy = [1.0, 0.1, 0.7, 0.7, 0.1, 1.0].map(|v| (v - 0.5) * side);
    let winding = |x: f64, y: f64| {
        let mut w = 0i32;
        for k in 0..5 {
            let (x0, y0, x1, y1) = (vx[k], vy[k], vx[k + 1], vy[k + 1]);
            let side = (x1 - x0) * (y - y0) - (x - x0) * (y1 - y0);
            if y0 <= y && y1 > y && side > 0.0 {
                w += 1;
            } else if y1 <= y && y0 > y && side < 0.0 {
                w -= 1;
            }
        }
        w
    };
    let half = (side / 2.5).ceil() as i64 + 1;
    let mut pts = Vec::new();
    for i in -half..=half {
        for j in -half..=half {
            let (x, y) = (i as f64 * 1.25, j as f64 * 1.25);
            if winding(x, y) != 0 {
                pts.push(vec![x, y, 0.0]);
            }
        }
    }
    pts
}

fn perturbed(pts: &[Vec<f64>], amp: f64, seed: u64) -> Vec<Vec<f64>> {
    let mut r = Rng(seed);
    let mut out: Vec<Vec<f64>> = pts
        .iter()
        .map(|p| {
            vec![
                p[0] + amp * (2.0 * r.next() - 1.0),
                p[1] + amp * (2.0 * r.next() - 1.0),
                0.0,
            ]
        })
        .collect();
    // A different order than the targets'.
    for i in (1..out.len()).rev() {
        let j = (r.next() * (i + 1) as f64) as usize;
        out.swap(i, j);
    }
    out
}

#[test]
fn star_patterns_match_the_hungarian_method() {
    let t = star(600);
    for (amp, cost) in [
        (0.3, PointCost::Distance),
        (1.0, PointCost::Distance),
        (1.0, PointCost::SquaredDistance),
        (1.0, PointCost::CutOff { c: 1.0, p: 2.0 }),
        (2.0, PointCost::CutOff { c: 5.0, p: 1.0 }),
    ] {
        let a = perturbed(&t, amp, 3);
        let (hc, hmap) = dense(&a, &t, cost);
        let r = assign_points(&a, &t, &[0, 1, 2], cost).unwrap();
        assert!(close(r.cost, hc), "{cost:?}: {} vs {hc}", r.cost);
        assert_eq!(r.a_to_b, effective(&a, &t, cost, &hmap), "{cost:?}");
    }
}

#[test]
fn gathered_agents_far_from_the_targets_are_still_optimal() {
    // The CW start: agents in a 2 m box, targets spread over the star. Nearest neighbours are the
    // wrong candidates, so the solver starts from an aggregated coarser level (or, without it,
    // lists more pairs, or falls back to the dense method).
    let t = star(400);
    let mut r = Rng(9);
    let a: Vec<Vec<f64>> = (0..t.len())
        .map(|_| vec![2.0 * r.next() - 1.0, 2.0 * r.next() - 1.0, 0.0])
        .collect();
    for cost in [PointCost::Distance, PointCost::SquaredDistance] {
        let (hc, hmap) = dense(&a, &t, cost);
        for opts in [AssignOptions::default(), coarse_opts(8), cold_opts(8)] {
            let s = assign_points_with(&a, &t, &[0, 1, 2], cost, &opts).unwrap();
            assert!(close(s.cost, hc), "{cost:?} {opts:?}: {} vs {hc}", s.cost);
            assert_eq!(s.a_to_b, hmap, "{cost:?} {opts:?}");
            let coarse = opts.multiscale_from < usize::MAX;
            assert_eq!(s.stats.levels > 0, coarse, "{cost:?} {opts:?}");
        }
    }
}

#[test]
fn independent_uniform_sets_match_the_hungarian_method() {
    // Two independent uniform sets (long augmenting paths): solved from a coarser level.
    let mut r = Rng(21);
    let side = 1.25 * 700f64.sqrt();
    let mut pts = |n: usize| -> Vec<Vec<f64>> {
        (0..n)
            .map(|_| vec![side * r.next(), side * r.next()])
            .collect()
    };
    let (a, b) = (pts(700), pts(700));
    for cost in [PointCost::Distance, PointCost::SquaredDistance] {
        let (hc, hmap) = dense(&a, &b, cost);
        let s = assign_points(&a, &b, &[0, 1], cost).unwrap();
        assert!(close(s.cost, hc), "{cost:?}: {} vs {hc}", s.cost);
        assert_eq!(s.a_to_b, hmap, "{cost:?}");
        assert!(s.stats.levels > 0, "{cost:?}: {:?}", s.stats);
    }
    // Unbalanced: no coarser level, still optimal.
    let c = &b[..650];
    for cost in [PointCost::Distance, PointCost::SquaredDistance] {
        let (hc, hmap) = dense(&a, c, cost);
        let s = assign_points(&a, c, &[0, 1], cost).unwrap();
        assert!(close(s.cost, hc), "{cost:?}: {} vs {hc}", s.cost);
        assert_eq!(s.a_to_b, hmap, "{cost:?}");
    }
}

#[test]
fn ten_thousand_points_agree_across_neighbour_counts_and_threads() {
    let t = star(10_000);
    assert!(t.len() > 9_000, "{} points", t.len());
    let a = perturbed(&t, 1.0, 5);
    let base = assign_points(&a, &t, &[0, 1, 2], PointCost::Distance).unwrap();
    assert!(!base.stats.dense);
    let wide =
        assign_points_with(&a, &t, &[0, 1, 2], PointCost::Distance, &sparse_opts(32)).unwrap();
    assert!(
        close(base.cost, wide.cost),
        "{} vs {}",
        base.cost,
        wide.cost
    );
    // The same result from other threads, concurrently.
    let again: Vec<_> = std::thread::scope(|s| {
        let hs: Vec<_> = (0..2)
            .map(|_| s.spawn(|| assign_points(&a, &t, &[0, 1, 2], PointCost::Distance).unwrap()))
            .collect();
        hs.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for r in again {
        assert_eq!(r, base);
    }
    // OSPA at this size, equal to the same computation with more neighbours listed.
    let o = ospa(&a, &t, &[0, 1, 2], 2.0, 2.0).unwrap();
    let w = assign_points_with(
        &a,
        &t,
        &[0, 1, 2],
        PointCost::CutOff { c: 2.0, p: 2.0 },
        &sparse_opts(32),
    )
    .unwrap();
    assert!(close(o.distance, (w.cost / t.len() as f64).sqrt()));
}

#[test]
fn degenerate_inputs() {
    let none: Vec<Vec<f64>> = Vec::new();
    let two = vec![vec![0.0, 0.0], vec![1.0, 0.0]];
    for cost in [
        PointCost::Distance,
        PointCost::SquaredDistance,
        PointCost::CutOff { c: 1.0, p: 1.0 },
    ] {
        // Empty sets.
        let r = assign_points(&none, &none, &[0, 1], cost).unwrap();
        assert_eq!((r.cost, r.a_to_b.len()), (0.0, 0));
        let r = assign_points(&none, &two, &[0, 1], cost).unwrap();
        assert_eq!((r.cost, r.b_to_a), (0.0, vec![None, None]));
        let r = assign_points(&two, &none, &[0, 1], cost).unwrap();
        assert_eq!((r.cost, r.a_to_b), (0.0, vec![None, None]));
        // Duplicates: every point at one place, on both sides.
        let same = vec![vec![2.0, 2.0]; 50];
        let r = assign_points(&same, &same, &[0, 1], cost).unwrap();
        assert_eq!(r.cost, 0.0);
        assert_eq!(r.a_to_b.iter().flatten().count(), 50);
        let r = assign_points(&same, &two, &[0, 1], cost).unwrap();
        check_valid(&same, &two, cost, &r);
        // NaN and infinity are errors naming the point.
        let bad = vec![vec![0.0, f64::NAN]];
        let e = assign_points(&bad, &two, &[0, 1], cost).unwrap_err();
        assert!(e.to_string().contains("first set 0"), "{e}");
        let bad = vec![vec![0.0, 0.0], vec![f64::INFINITY, 0.0]];
        let e = assign_points(&two, &bad, &[0, 1], cost).unwrap_err();
        assert!(e.to_string().contains("second set 1"), "{e}");
        // An index beyond a point's dimension.
        assert!(assign_points(&two, &two, &[0, 2], cost).is_err());
        // Coordinates so large that costs overflow.
        let huge = vec![vec![1e300, 0.0], vec![-1e300, 0.0]];
        if !matches!(cost, PointCost::CutOff { .. }) {
            assert!(assign_points(&huge, &huge, &[0, 1], cost).is_err());
        }
    }
    for (c, p) in [
        (0.0, 1.0),
        (-1.0, 1.0),
        (f64::NAN, 1.0),
        (1.0, 0.5),
        (1.0, f64::NAN),
    ] {
        assert!(assign_points(&two, &two, &[0], PointCost::CutOff { c, p }).is_err());
    }
    let opts = AssignOptions {
        initial_k: 0,
        ..AssignOptions::default()
    };
    assert!(assign_points_with(&two, &two, &[0], PointCost::Distance, &opts).is_err());
    // No coordinates at all: every pair at distance 0.
    let r = assign_points(&two, &two, &[], PointCost::Distance).unwrap();
    assert_eq!(r.a_to_b.iter().flatten().count(), 2);
    // The metrics report the same errors.
    assert!(ospa(&[vec![f64::NAN]], &[vec![0.0]], &[0], 1.0, 1.0).is_err());
    assert!(gospa(&[vec![0.0]], &[vec![f64::NAN]], &[0], 1.0, 1.0).is_err());
    assert!(assignment_error(&[vec![f64::NAN]], &[vec![0.0]], &[0], 1.0).is_err());
    assert!(count_within(&[vec![0.0]], &[vec![0.0]], &[0], f64::NAN).is_err());
}

/// Timings and solver statistics (not a test):
/// `cargo test -p rfs --release --test all -- --ignored --nocapture assignment_scale::measure`.
#[test]
#[ignore]
fn measure() {
    use std::time::Instant;
    let sizes: Vec<usize> = std::env::var("SIZES")
        .map(|s| s.split(',').map(|v| v.parse().unwrap()).collect())
        .unwrap_or(vec![77, 1000, 3000, 10_000]);
    for &n in &sizes {
        let t = star(n);
        let mut r = Rng(1);
        let side = 1.25 * (t.len() as f64).sqrt();
        let uniform = |r: &mut Rng| -> Vec<Vec<f64>> {
            (0..t.len())
                .map(|_| vec![r.next() * side, r.next() * side, 0.0])
                .collect()
        };
        let uni_t = uniform(&mut r);
        let uni_a = uniform(&mut r);
        let gathered: Vec<Vec<f64>> = (0..t.len())
            .map(|_| vec![2.0 * r.next() - 1.0, 2.0 * r.next() - 1.0, 0.0])
            .collect();
        // The star a control step later (rotated by n dt = 0.033 rad about the origin): the warm
        // start's case for a formed swarm.
        let (c, sn) = (0.0332f64.cos(), 0.0332f64.sin());
        let rotated: Vec<Vec<f64>> = t
            .iter()
            .map(|p| vec![c * p[0] - sn * p[1], sn * p[0] + c * p[1], p[2]])
            .collect();
        let cases = [
            ("rotated", t.clone(), rotated),
            ("star +-0.1", perturbed(&t, 0.1, 2), t.clone()),
            ("star +-1", perturbed(&t, 1.0, 2), t.clone()),
            ("uniform", uni_a, uni_t),
            ("gathered", gathered, t.clone()),
        ];
        let only = std::env::var("CASES").unwrap_or_default();
        for (name, a, b) in &cases {
            if !only.is_empty() && !only.split(',').any(|c| name.starts_with(c)) {
                continue;
            }
            for cost in [
                PointCost::Distance,
                PointCost::SquaredDistance,
                PointCost::CutOff { c: 2.0, p: 2.0 },
            ] {
                let cname = format!("{cost:?}");
                if std::env::var("COSTS").is_ok_and(|c| !c.split(',').any(|c| cname.starts_with(c)))
                {
                    continue;
                }
                let s = Instant::now();
                let opts = AssignOptions {
                    dense_above: std::env::var("DENSE_ABOVE").map_or(0.25, |v| v.parse().unwrap()),
                    ..AssignOptions::default()
                };
                let res = assign_points_with(a, b, &[0, 1, 2], cost, &opts).unwrap();
                let dt = s.elapsed().as_secs_f64() * 1e3;
                println!(
                    "n = {:5} {name:11} {cost:?}: {dt:9.2} ms  pairs/n {:.1} checks {} added {} enlarged {} dense {}",
                    t.len(),
                    res.stats.pairs as f64 / t.len() as f64,
                    res.stats.checks,
                    res.stats.added,
                    res.stats.enlarged,
                    res.stats.dense
                );
            }
        }
    }
}
