use rfs::metrics::*;

#[test]
fn assignment_picks_the_anti_diagonal() {
    let c = [10.0, 1.0, 1.0, 10.0];
    let a = assign(&c, 2, 2).unwrap();
    assert_eq!(a.row_to_col, vec![Some(1), Some(0)]);
    assert_eq!(a.cost, 2.0);
    let tall = [5.0, 1.0, 3.0];
    let a = assign(&tall, 3, 1).unwrap();
    assert_eq!(a.row_to_col, vec![None, Some(0), None]);
    assert!(assign(&[f64::NAN], 1, 1).is_err());
}

mod tracks;
