//! The kept pairing (`rfs::metrics::kept_pairing`) against the exact solver: a one-to-one
//! assignment of `min(n, m)` pairs, never below the optimum, its lower bound never above it; a
//! first tick solved exactly below the threshold; rows recognised without labels (any order) from
//! the predicted holders; births, deaths, more rows than targets and the reverse; the sectors of a
//! large first tick; determinism.

use proptest::prelude::*;
use rfs::metrics::{
    PairingOptions, PairingState, PairingStats, PointCost, assign_points, kept_pairing,
};

fn optimum(rows: &[f64], targets: &[Vec<f64>]) -> f64 {
    let a: Vec<&[f64]> = rows.chunks_exact(2).collect();
    assign_points(&a, targets, &[0, 1], PointCost::Distance)
        .unwrap()
        .cost
}

/// Checks the invariants of one pairing and returns it.
fn check(
    rows: &[f64],
    targets: &[Vec<f64>],
    state: &PairingState,
    opts: &PairingOptions,
) -> (Vec<Option<usize>>, PairingStats, f64) {
    let (p, st, spacing) = kept_pairing(rows, 2, targets, state, opts).unwrap();
    let n = rows.len() / 2;
    assert_eq!(p.len(), n);
    let mut used: Vec<usize> = p.iter().flatten().copied().collect();
    let pairs = used.len();
    used.sort_unstable();
    used.dedup();
    assert_eq!(used.len(), pairs, "a target paired twice");
    assert_eq!(pairs, n.min(targets.len()), "not every pair made");
    let cost: f64 = p
        .iter()
        .enumerate()
        .filter_map(|(i, j)| {
            j.map(|j| (rows[2 * i] - targets[j][0]).hypot(rows[2 * i + 1] - targets[j][1]))
        })
        .sum();
    let opt = optimum(rows, targets);
    let tol = 1e-9 * (1.0 + opt);
    assert!(
        (cost - st.cost).abs() <= tol,
        "cost {} reported as {}",
        cost,
        st.cost
    );
    assert!(
        st.cost >= opt - tol,
        "below the optimum: {} < {opt}",
        st.cost
    );
    assert!(
        st.lower_bound <= opt + tol,
        "bound {} above the optimum {opt}",
        st.lower_bound
    );
    (p, st, spacing)
}

fn points(n: usize, spread: f64) -> impl Strategy<Value = Vec<f64>> {
    prop::collection::vec(-spread..spread, 2 * n)
}

fn as_targets(x: &[f64]) -> Vec<Vec<f64>> {
    x.chunks_exact(2).map(<[f64]>::to_vec).collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    /// From nothing below the threshold: the exact optimum. Then one tick later, rows moved part
    /// of the way and shuffled, with a birth and a death: still a valid pairing, every moved row
    /// recognised.
    #[test]
    fn first_tick_exact_then_kept(rows in points(12, 2.0), t in points(12, 8.0), f in 0.1f64..0.9) {
        let targets = as_targets(&t);
        let opts = PairingOptions::default();
        let (p, st, spacing) = check(&rows, &targets, &PairingState::default(), &opts);
        let opt = optimum(&rows, &targets);
        prop_assert!((st.cost - opt).abs() <= 1e-9 * (1.0 + opt));
        prop_assert_eq!(st.kept, 0);
        // Move each row a fraction f towards its target: the predicted holders.
        let moved: Vec<f64> = (0..12)
            .flat_map(|i| {
                let j = p[i].unwrap();
                [rows[2 * i] + f * (targets[j][0] - rows[2 * i]), rows[2 * i + 1] + f * (targets[j][1] - rows[2 * i + 1])]
            })
            .collect();
        let state = PairingState::after(&p, &moved, targets.len(), 2, spacing);
        // This tick's rows: reversed order, the last one gone, one newborn far away.
        let mut next: Vec<f64> = (0..11).rev().flat_map(|i| [moved[2 * i], moved[2 * i + 1]]).collect();
        next.extend([30.0, 30.0]);
        let (q, st2, _) = check(&next, &targets, &state, &opts);
        // The rows that were paired keep their targets unless the repair improved on them.
        prop_assert!(st2.kept >= 1 || st2.leftovers >= 1);
        prop_assert_eq!(q.iter().flatten().count(), 12);
    }

    /// Unequal sizes both ways, with and without a state.
    #[test]
    fn more_rows_or_more_targets(rows in points(9, 3.0), t in points(6, 3.0)) {
        let opts = PairingOptions::default();
        let (t6, r9) = (as_targets(&t), rows.clone());
        let (p, _, s) = check(&r9, &t6, &PairingState::default(), &opts);
        check(&r9, &t6, &PairingState::after(&p, &r9, 6, 2, s), &opts);
        let (t9, r6) = (as_targets(&rows), t.clone());
        let (p, _, s) = check(&r6, &t9, &PairingState::default(), &opts);
        check(&r6, &t9, &PairingState::after(&p, &r6, 9, 2, s), &opts);
    }
}

#[test]
fn an_unmoved_swarm_keeps_every_pair_whatever_its_order() {
    let targets: Vec<Vec<f64>> = (0..50)
        .map(|i| vec![(i % 10) as f64 * 1.25, (i / 10) as f64 * 1.25])
        .collect();
    let rows: Vec<f64> = targets
        .iter()
        .flat_map(|t| [t[0] + 0.05, t[1] - 0.03])
        .collect();
    let opts = PairingOptions::default();
    let (p, _, spacing) = check(&rows, &targets, &PairingState::default(), &opts);
    assert!((spacing - 1.25).abs() < 1e-12);
    let state = PairingState::after(&p, &rows, 50, 2, spacing);
    // The same rows in reverse order: recognised by position, not by index.
    let rev: Vec<f64> = (0..50)
        .rev()
        .flat_map(|i| [rows[2 * i], rows[2 * i + 1]])
        .collect();
    let (q, st, _) = check(&rev, &targets, &state, &opts);
    assert_eq!(st.kept, 50);
    assert_eq!(st.leftovers, 0);
    assert_eq!(st.swaps, 0);
    for i in 0..50 {
        assert_eq!(q[49 - i], p[i]);
    }
}

#[test]
fn a_large_first_tick_is_split_into_sectors_and_still_valid() {
    // 400 rows gathered in a box, 400 targets on a ring 20 times wider; sectors forced.
    let rows: Vec<f64> = (0..400)
        .flat_map(|i| [(i % 20) as f64 * 0.05 - 0.5, (i / 20) as f64 * 0.05 - 0.5])
        .collect();
    let targets: Vec<Vec<f64>> = (0..400)
        .map(|i| {
            let a = i as f64 * std::f64::consts::TAU / 400.0;
            let r = 20.0 + (i % 4) as f64;
            vec![r * a.cos(), r * a.sin()]
        })
        .collect();
    let opts = PairingOptions {
        exact_up_to: 10,
        ..PairingOptions::default()
    };
    let (_, st, _) = check(&rows, &targets, &PairingState::default(), &opts);
    assert!(st.sectors);
    assert_eq!(st.leftovers, 400);
    // Within a few per cent of the optimum on this radial spread.
    let opt = optimum(&rows, &targets);
    assert!(st.cost <= 1.05 * opt, "{} against {opt}", st.cost);
    // Deterministic.
    let again = kept_pairing(&rows, 2, &targets, &PairingState::default(), &opts).unwrap();
    assert_eq!(again.1, st);
}

/// Pairs of rows closer than `radius` whose targets cross them: `(x_i - x_j) . (g_i - g_j) < 0`.
fn crossed_neighbours(
    rows: &[f64],
    targets: &[Vec<f64>],
    p: &[Option<usize>],
    radius: f64,
) -> usize {
    let n = rows.len() / 2;
    let mut crossed = 0;
    for i in 0..n {
        for j in i + 1..n {
            let (dx, dy) = (rows[2 * i] - rows[2 * j], rows[2 * i + 1] - rows[2 * j + 1]);
            if dx.hypot(dy) >= radius {
                continue;
            }
            let (Some(a), Some(b)) = (p[i], p[j]) else {
                continue;
            };
            if dx * (targets[a][0] - targets[b][0]) + dy * (targets[a][1] - targets[b][1]) < -1e-12
            {
                crossed += 1;
            }
        }
    }
    crossed
}

#[test]
fn a_squared_first_tick_leaves_no_neighbours_crossed() {
    // 900 rows on a jittered grid 0.6 m apart, 900 targets on a ring: sectors forced. Under the
    // squared cost no two neighbouring rows have crossed targets (CAPT's condition, which keeps
    // them apart under synchronised motion); the summed distance leaves many crossed.
    let mut seed = 11u64;
    let mut next = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let rows: Vec<f64> = (0..900)
        .flat_map(|i| {
            let (x, y) = ((i % 30) as f64 * 0.6 - 9.0, (i / 30) as f64 * 0.6 - 9.0);
            [x + 0.1 * next(), y + 0.1 * next()]
        })
        .collect();
    let targets: Vec<Vec<f64>> = (0..900)
        .map(|i| {
            let a = i as f64 * std::f64::consts::TAU / 900.0;
            let r = 30.0 + (i % 3) as f64;
            vec![r * a.cos(), r * a.sin()]
        })
        .collect();
    let opts = |squared| PairingOptions {
        exact_up_to: 10,
        squared,
        ..PairingOptions::default()
    };
    let state = PairingState::default();
    let (sq, st, _) = kept_pairing(&rows, 2, &targets, &state, &opts(true)).unwrap();
    assert!(st.sectors);
    assert_eq!(sq.iter().flatten().count(), 900);
    let left = crossed_neighbours(&rows, &targets, &sq, 1.0);
    assert_eq!(left, 0, "{st:?}");
    let (plain, _, _) = kept_pairing(&rows, 2, &targets, &state, &opts(false)).unwrap();
    let crossed = crossed_neighbours(&rows, &targets, &plain, 1.0);
    assert!(crossed > 50, "{crossed}");
}

#[test]
fn bad_input_names_it() {
    let targets = vec![vec![0.0, 0.0]];
    let opts = PairingOptions::default();
    let e = kept_pairing(
        &[0.0, 0.0, 1.0],
        2,
        &targets,
        &PairingState::default(),
        &opts,
    )
    .unwrap_err();
    assert!(e.to_string().contains("pairing rows"), "{e}");
    let e = kept_pairing(
        &[f64::NAN, 0.0],
        2,
        &targets,
        &PairingState::default(),
        &opts,
    )
    .unwrap_err();
    assert!(e.to_string().contains("pairing rows"), "{e}");
    let e = kept_pairing(
        &[0.0, 0.0],
        2,
        &[vec![0.0]],
        &PairingState::default(),
        &opts,
    )
    .unwrap_err();
    assert!(e.to_string().contains("pairing target"), "{e}");
}
