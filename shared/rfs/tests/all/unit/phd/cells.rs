use rfs::phd::cells::*;

#[test]
fn a_box_query_returns_every_point_inside_it() {
    let mut r = rfs::rng::TickRng::new(3, rfs::rng::Stream::Init, 0);
    let pts: Vec<[f64; 2]> = (0..2000)
        .map(|i| {
            if i % 7 == 0 {
                // Duplicates and points on a line stress the cell boundaries.
                [10.0, (i as f64) * 0.5]
            } else {
                [r.uniform_in(-500.0, 500.0), r.uniform_in(-50.0, 50.0)]
            }
        })
        .collect();
    let mut g = Cells::default();
    g.build(pts.len(), |i| pts[i][0], |i| pts[i][1], 7.0, 3.0);
    let mut sorted = g.items().to_vec();
    sorted.sort_unstable();
    assert_eq!(sorted, (0..pts.len() as u32).collect::<Vec<_>>());
    for q in 0..300 {
        let (cx, cy) = if q % 3 == 0 {
            (pts[q][0], pts[q][1])
        } else {
            (r.uniform_in(-600.0, 600.0), r.uniform_in(-80.0, 80.0))
        };
        let (rx, ry) = (r.uniform_in(0.0, 40.0), r.uniform_in(0.0, 10.0));
        let want: Vec<u32> = (0..pts.len() as u32)
            .filter(|&i| {
                let p = pts[i as usize];
                (p[0] - cx).abs() <= rx && (p[1] - cy).abs() <= ry
            })
            .collect();
        let (xlo, xhi) = padded(cx, rx);
        let (ylo, yhi) = padded(cy, ry);
        let mut got: Vec<u32> = g
            .query(xlo, xhi, ylo, yhi, false)
            .flatten()
            .map(|k| g.items()[k])
            .filter(|&i| {
                let p = pts[i as usize];
                (p[0] - cx).abs() <= rx && (p[1] - cy).abs() <= ry
            })
            .collect();
        got.sort_unstable();
        assert_eq!(got, want, "query {q}");
    }
}

#[test]
fn degenerate_sets_use_one_cell_per_flat_axis() {
    let mut g = Cells::default();
    g.build(0, |_| 0.0, |_| 0.0, 1.0, 1.0);
    assert_eq!(g.query(-1.0, 1.0, -1.0, 1.0, false).flatten().count(), 0);
    let pts = [[5.0, 5.0]; 10];
    g.build(10, |i| pts[i][0], |i| pts[i][1], 0.0, f64::NAN);
    assert_eq!(g.query(4.0, 6.0, 4.0, 6.0, false).flatten().count(), 10);
    assert_eq!((g.nx, g.ny), (1, 1));
}
