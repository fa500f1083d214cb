use rfs::distance::grid::*;

/// Every point within the radius of a query is visited, from many queries inside and
/// outside the points' bounding box.
fn check_finds_every_point(pts: &[f64], r: f64, fine: bool, rng: &mut crate::unit::distance::Rng) {
    let d = 3;
    let mut g = Grid::default();
    assert!(g.rebuild(pts, d, r));
    assert_eq!(g.fine, fine, "fine grid");
    let per_radius = if fine { CELLS_PER_RADIUS } else { 1.0 };
    assert!(
        (g.h * per_radius / r - 1.0).abs() < 1e-12,
        "cells wider than the radius / {per_radius}"
    );
    let mut queries: Vec<[f64; 3]> = (0..200)
        .map(|_| [0; 3].map(|_| rng.uniform(-21.0, 21.0)))
        .collect();
    queries.extend([[22.0, 0.0, 0.0], [-60.0, 0.0, 0.0], [19.9, -19.9, 19.9]]);
    // Queries on the points themselves and exactly one radius from one along an axis.
    for p in pts.chunks_exact(d).take(50) {
        queries.push([p[0], p[1], p[2]]);
        queries.push([p[0] + r, p[1], p[2]]);
        queries.push([p[0], p[1] - r, p[2]]);
    }
    let mut found = 0;
    for q in queries {
        let mut seen = vec![false; pts.len() / d];
        g.for_each_near(&q, |j| seen[j] = true);
        for (j, p) in pts.chunks_exact(d).enumerate() {
            let d2: f64 = p.iter().zip(&q).map(|(a, b)| (a - b) * (a - b)).sum();
            if d2 <= r * r {
                assert!(seen[j], "missed point {j} at distance {}", d2.sqrt());
                found += 1;
            }
        }
    }
    assert!(found > 100, "{found}");
}

#[test]
fn finds_every_point_within_the_radius() {
    let mut rng = crate::unit::distance::Rng::new(99);
    // Sparse in 3-D (under one point per radius-wide cell): cells one radius wide.
    let pts: Vec<f64> = (0..3 * 2000).map(|_| rng.uniform(-20.0, 20.0)).collect();
    check_finds_every_point(&pts, 3.0, false, &mut rng);
    assert!(Grid::visit_fraction(&pts, 3, 3.0) < 0.2);
    // Dense and planar (a swarm in its box, z = 0): half-radius cells visited by chords.
    let pts: Vec<f64> = (0..3000)
        .flat_map(|_| [rng.uniform(-20.0, 20.0), rng.uniform(-20.0, 20.0), 0.0])
        .collect();
    check_finds_every_point(&pts, 3.0, true, &mut rng);
    // Dense in 3-D.
    let pts: Vec<f64> = (0..3 * 20_000).map(|_| rng.uniform(-8.0, 8.0)).collect();
    check_finds_every_point(&pts, 2.0, true, &mut rng);
}
