//! OSPA, GOSPA and optimal assignment.

use rfs::metrics::{assign, assignment_error, count_within, gospa, ospa};
use rfs::rng::{Stream, TickRng};

fn brute_force(cost: &[f64], rows: usize, cols: usize) -> f64 {
    // Minimum over injective maps from the smaller side into the larger one.
    fn rec(
        c: &dyn Fn(usize, usize) -> f64,
        i: usize,
        n: usize,
        m: usize,
        used: &mut Vec<bool>,
    ) -> f64 {
        if i == n {
            return 0.0;
        }
        let mut best = f64::INFINITY;
        for j in 0..m {
            if !used[j] {
                used[j] = true;
                best = best.min(c(i, j) + rec(c, i + 1, n, m, used));
                used[j] = false;
            }
        }
        best
    }
    if rows <= cols {
        rec(
            &|i, j| cost[i * cols + j],
            0,
            rows,
            cols,
            &mut vec![false; cols],
        )
    } else {
        rec(
            &|i, j| cost[j * cols + i],
            0,
            cols,
            rows,
            &mut vec![false; rows],
        )
    }
}

#[test]
fn assignment_is_optimal_on_small_random_matrices() {
    let mut r = TickRng::new(11, Stream::Init, 0);
    for trial in 0..300 {
        let rows = 1 + (r.uniform() * 6.0) as usize;
        let cols = 1 + (r.uniform() * 6.0) as usize;
        let cost: Vec<f64> = (0..rows * cols)
            .map(|_| {
                if trial % 3 == 0 {
                    (r.uniform() * 4.0).floor()
                } else {
                    r.uniform_in(-5.0, 10.0)
                }
            })
            .collect();
        let a = assign(&cost, rows, cols).unwrap();
        let b = brute_force(&cost, rows, cols);
        assert!(
            (a.cost - b).abs() < 1e-9,
            "{rows}x{cols}: {} vs {b}",
            a.cost
        );
        // One-to-one, min(rows, cols) pairs, and the reported cost is the sum of the pairs.
        let cols_used: Vec<usize> = a.row_to_col.iter().flatten().copied().collect();
        assert_eq!(cols_used.len(), rows.min(cols));
        let mut s = cols_used.clone();
        s.sort();
        s.dedup();
        assert_eq!(s.len(), cols_used.len());
        let sum: f64 = a
            .row_to_col
            .iter()
            .enumerate()
            .filter_map(|(i, j)| j.map(|j| cost[i * cols + j]))
            .sum();
        assert!((sum - a.cost).abs() < 1e-12);
    }
}

#[test]
fn ospa_limits() {
    let x = vec![
        vec![0.0, 5.0, 1.0],
        vec![10.0, -3.0, 2.0],
        vec![4.0, 0.0, 0.0],
    ];
    let none: Vec<Vec<f64>> = Vec::new();
    for p in [1.0, 2.0] {
        assert_eq!(ospa(&x, &x, &[0, 2], 100.0, p).unwrap().distance, 0.0);
        assert_eq!(ospa(&none, &x, &[0, 2], 100.0, p).unwrap().distance, 100.0);
        assert_eq!(ospa(&x, &none, &[0, 2], 100.0, p).unwrap().distance, 100.0);
        assert_eq!(ospa(&none, &none, &[0], 100.0, p).unwrap().distance, 0.0);
        assert_eq!(gospa(&x, &x, &[0, 2], 100.0, p).unwrap().distance, 0.0);
        let g = gospa(&none, &x, &[0, 2], 100.0, p).unwrap();
        let expect = (100f64.powf(p) / 2.0 * 3.0).powf(1.0 / p);
        assert!(
            (g.distance - expect).abs() < 1e-9,
            "{} vs {expect}",
            g.distance
        );
        assert_eq!(g.false_targets, 3);
        let g = gospa(&x, &none, &[0, 2], 100.0, p).unwrap();
        assert_eq!((g.missed, g.false_targets), (3, 0));
    }
}

#[test]
fn ospa_and_gospa_on_a_known_case() {
    // One point 3 m off, one extra estimate: OSPA(p=1, c=10) = (3 + 10) / 2; GOSPA = 3 + 10/2.
    let x = vec![[0.0, 0.0]];
    let y = vec![[3.0, 0.0], [50.0, 50.0]];
    let o = ospa(&x, &y, &[0, 1], 10.0, 1.0).unwrap();
    assert!((o.distance - 6.5).abs() < 1e-12);
    assert!((o.localisation - 1.5).abs() < 1e-12 && (o.cardinality - 5.0).abs() < 1e-12);
    let g = gospa(&x, &y, &[0, 1], 10.0, 1.0).unwrap();
    assert!((g.distance - 8.0).abs() < 1e-12, "{}", g.distance);
    assert_eq!((g.missed, g.false_targets), (0, 1));
    // Indices select the coordinates: on index 1 only, the points coincide.
    assert_eq!(ospa(&x, &y[..1], &[1], 10.0, 1.0).unwrap().distance, 0.0);
    assert!(ospa(&x, &y, &[2], 10.0, 1.0).is_err());
    assert!(ospa(&x, &y, &[0], 0.0, 1.0).is_err());
}

#[test]
fn assignment_error_helpers() {
    let targets = vec![[0.0, 0.0], [10.0, 0.0], [20.0, 0.0]];
    let agents = vec![[10.0, 1.0], [0.0, 2.0]];
    let e = assignment_error(&targets, &agents, &[0, 1], 1.5).unwrap();
    assert_eq!(e.pairs, 2);
    assert!((e.mean_distance - 1.5).abs() < 1e-12);
    assert_eq!(e.max_distance, 2.0);
    assert_eq!(e.within_radius, 1);
    assert_eq!(count_within(&targets, &agents, &[0, 1], 2.0).unwrap(), 2);
    assert_eq!(count_within(&targets, &agents, &[0], 0.5).unwrap(), 2);
}
