use rfs::scenario::patterns::*;

#[test]
fn star_of_n_has_n_points_at_the_spacing_of_star77() {
    assert_eq!(star(77, 10.0), star77(10.0));
    for n in [1, 10, 300, 1000, 3000] {
        let s = star(n, 10.0);
        assert_eq!(s.len(), n);
        // Grid points 1.25 apart: the nearest neighbour of every point is 1.25 away.
        if n >= 10 {
            let p = s[n / 2];
            let nearest = s
                .iter()
                .filter(|q| **q != p)
                .map(|q| ((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2)).sqrt())
                .fold(f64::INFINITY, f64::min);
            assert!((nearest - 1.25).abs() < 1e-12, "n = {n}: {nearest}");
        }
    }
    assert!(star(0, 10.0).is_empty());
}

#[test]
fn the_star_has_77_points() {
    let s = star77(10.0);
    assert_eq!(s.len(), 77, "{s:?}");
    // Symmetric about x = 0 (the pentagram's axis).
    for p in &s {
        assert!(
            s.iter()
                .any(|q| (q[0] + p[0]).abs() < 1e-12 && (q[1] - p[1]).abs() < 1e-12)
        );
    }
}
