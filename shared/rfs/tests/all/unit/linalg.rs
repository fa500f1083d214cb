use rfs::linalg::*;
use rfs::with_dim;

fn pick(d: usize) -> Option<usize> {
    with_dim!(d, None, D => Some(D))
}

fn pick_pair(a: usize, b: usize) -> Option<(usize, usize)> {
    with_dim!((a, b), [(6, 3), (4, 2)], None, (A, B) => Some((A, B)))
}

#[test]
fn dispatch_binds_the_dimension() {
    assert_eq!(
        (0..8).map(pick).collect::<Vec<_>>(),
        [
            None,
            Some(1),
            Some(2),
            Some(3),
            Some(4),
            Some(5),
            Some(6),
            None
        ]
    );
    assert_eq!(with_dim!(2usize, [2, 3], 0, D => D * 10), 20);
    assert_eq!(with_dim!(1usize, [2, 3], 0, D => D * 10), 0);
    assert_eq!(pick_pair(6, 3), Some((6, 3)));
    assert_eq!(pick_pair(4, 2), Some((4, 2)));
    assert_eq!(pick_pair(3, 6), None);
}

#[test]
fn ln_det_sums_logs() {
    let v = ln_det_from_diagonal([2.0, 3.0]);
    assert_eq!(v, 2.0 * (2f64.ln() + 3f64.ln()));
}

mod checked;
mod fixed;
mod slice;
