use rfs::metrics::tracks::*;
use std::collections::BTreeMap;

fn track(points: &[(usize, f64)]) -> BTreeMap<usize, Vec<f64>> {
    points.iter().map(|&(t, x)| (t, vec![x, 0.0])).collect()
}

#[test]
fn ospa2_is_zero_on_equal_tracks_and_counts_gaps_and_extras() {
    let truth: Tracks = [([0, 0], track(&[(0, 0.0), (1, 1.0), (2, 2.0)]))].into();
    assert_eq!(ospa2(&truth, &truth, &[0, 1], 10.0, 1.0).unwrap(), 0.0);
    // The estimate misses scan 2: mean of (0, 0, c) = c/3.
    let est: Tracks = [([1, 0], track(&[(0, 0.0), (1, 1.0)]))].into();
    assert!((ospa2(&truth, &est, &[0, 1], 9.0, 1.0).unwrap() - 3.0).abs() < 1e-12);
    // Plus a false track: (3 + 9) / 2.
    let mut est2 = est.clone();
    est2.insert([2, 0], track(&[(1, 50.0)]));
    assert!((ospa2(&truth, &est2, &[0, 1], 9.0, 1.0).unwrap() - 6.0).abs() < 1e-12);
}

#[test]
fn a_swap_of_labels_is_one_switch_per_target() {
    let mut s = LabelSwitches::default();
    let x = vec![vec![0.0, 0.0], vec![10.0, 0.0]];
    s.add(&x, &[7, 8], &x, &[[1, 0], [1, 1]], &[0, 1], 2.0)
        .unwrap();
    s.add(&x, &[7, 8], &x, &[[1, 0], [1, 1]], &[0, 1], 2.0)
        .unwrap();
    s.add(&x, &[7, 8], &x, &[[1, 1], [1, 0]], &[0, 1], 2.0)
        .unwrap();
    assert_eq!((s.switches, s.target_scans), (2, 6));
}
