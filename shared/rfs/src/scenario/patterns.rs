//! Target patterns for desired mixtures.

/// The authors' 77-point filled pentagram ("star(64) * 10" in their code): grid points
/// x in -10:1.25:10, y in -8:1.25:10 kept when inside the pentagram with vertices
/// x = (0.5, 0.2, 1.0, 0, 0.8, 0.5)*20 - 10, y = (1.0, 0.1, 0.7, 0.7, 0.1, 1)*20 - 10 under the
/// non-zero winding rule. Returns (x, y) pairs scaled by `scale / 10` (scale 10 is the authors' size).
pub fn star77(scale: f64) -> Vec<[f64; 2]> {
    let vx: Vec<f64> = [0.5, 0.2, 1.0, 0.0, 0.8, 0.5]
        .iter()
        .map(|v| v * 20.0 - 10.0)
        .collect();
    let vy: Vec<f64> = [1.0, 0.1, 0.7, 0.7, 0.1, 1.0]
        .iter()
        .map(|v| v * 20.0 - 10.0)
        .collect();
    let mut pts = Vec::new();
    // x = -10 + 1.25 i (i = 0..=16), y = -8 + 1.25 j (j = 0..=14): exact binary fractions.
    for i in 0..=16 {
        for j in 0..=14 {
            let (x, y) = (-10.0 + 1.25 * i as f64, -8.0 + 1.25 * j as f64);
            if winding_number(x, y, &vx, &vy) != 0 {
                pts.push([x * scale / 10.0, y * scale / 10.0]);
            }
        }
    }
    pts
}

/// Winding number of the closed polygon (vx, vy) around (x, y). Points on an edge count as inside.
fn winding_number(x: f64, y: f64, vx: &[f64], vy: &[f64]) -> i32 {
    let mut w = 0;
    for i in 0..vx.len() - 1 {
        let (x0, y0, x1, y1) = (vx[i], vy[i], vx[i + 1], vy[i + 1]);
        let cross = (x1 - x0) * (y - y0) - (x - x0) * (y1 - y0);
        let on_segment = cross.abs() < 1e-9
            && x >= x0.min(x1) - 1e-9
            && x <= x0.max(x1) + 1e-9
            && y >= y0.min(y1) - 1e-9
            && y <= y0.max(y1) + 1e-9;
        if on_segment {
            return 1;
        }
        if y0 <= y {
            if y1 > y && cross > 0.0 {
                w += 1;
            }
        } else if y1 <= y && cross < 0.0 {
            w -= 1;
        }
    }
    w
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
