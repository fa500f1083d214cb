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

/// The authors' pentagram filled at star77's density with exactly `n` points: the pentagram is
/// grown by the smallest factor whose fill on the same 1.25 grid (x = -10 + 1.25 i,
/// y = -8 + 1.25 j at scale 10) holds at least `n` points, and the points beyond `n` farthest from
/// the centre (ties by grid order) are left out. `star(77, s)` is `star77(s)`. Scaled by
/// `scale / 10` like [`star77`].
pub fn star(n: usize, scale: f64) -> Vec<[f64; 2]> {
    if n == 0 {
        return Vec::new();
    }
    let fill = |f: f64| -> Vec<[f64; 2]> {
        let vx: Vec<f64> = [0.5, 0.2, 1.0, 0.0, 0.8, 0.5]
            .iter()
            .map(|v| (v * 20.0 - 10.0) * f)
            .collect();
        let vy: Vec<f64> = [1.0, 0.1, 0.7, 0.7, 0.1, 1.0]
            .iter()
            .map(|v| (v * 20.0 - 10.0) * f)
            .collect();
        // The grid of star77, extended over the grown pentagram's bounding box.
        let (i0, i1) = ((-10.0 * f + 10.0) / 1.25, (10.0 * f + 10.0) / 1.25);
        let (j0, j1) = ((-8.0 * f + 8.0) / 1.25, (10.0 * f + 8.0) / 1.25);
        let mut pts = Vec::new();
        for i in i0.floor() as i64..=i1.ceil() as i64 {
            for j in j0.floor() as i64..=j1.ceil() as i64 {
                let (x, y) = (-10.0 + 1.25 * i as f64, -8.0 + 1.25 * j as f64);
                if winding_number(x, y, &vx, &vy) != 0 {
                    pts.push([x, y]);
                }
            }
        }
        pts
    };
    // Bisection on the growth factor: the count grows with it (area ~ f^2, 77 points at f = 1).
    let (mut lo, mut hi) = (0.0f64, (n as f64 / 77.0).sqrt().max(1.0) * 1.5 + 1.0);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if fill(mid).len() >= n {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    let mut pts = fill(hi);
    if pts.len() > n {
        // Keep the n nearest the centroid; a stable sort keeps the grid order among ties.
        let c = pts
            .iter()
            .fold([0.0, 0.0], |a, p| [a[0] + p[0], a[1] + p[1]]);
        let c = [c[0] / pts.len() as f64, c[1] / pts.len() as f64];
        let d = |p: &[f64; 2]| (p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2);
        let mut order: Vec<usize> = (0..pts.len()).collect();
        order.sort_by(|&a, &b| d(&pts[a]).total_cmp(&d(&pts[b])));
        let mut keep = vec![false; pts.len()];
        for &i in &order[..n] {
            keep[i] = true;
        }
        let mut k = keep.iter();
        pts.retain(|_| *k.next().unwrap_or(&false));
    }
    pts.iter()
        .map(|[x, y]| [x * scale / 10.0, y * scale / 10.0])
        .collect()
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

/// The spacing of the built-in patterns at `scale` (star77's grid: 1.25 at scale 10).
pub fn spacing(scale: f64) -> f64 {
    1.25 * scale / 10.0
}

/// `n` points on a square lattice of [`spacing`]`(scale)` centred on the origin (z = 0): rows of
/// `ceil(sqrt(n))` points, the last row centred.
pub fn grid(n: usize, scale: f64) -> Vec<[f64; 3]> {
    if n == 0 {
        return Vec::new();
    }
    let s = spacing(scale);
    let cols = (n as f64).sqrt().ceil() as usize;
    let rows = n.div_ceil(cols);
    (0..n)
        .map(|i| {
            let (r, c) = (i / cols, i % cols);
            let in_row = if r + 1 == rows { n - r * cols } else { cols };
            let x = (c as f64 - (in_row as f64 - 1.0) / 2.0) * s;
            let y = (r as f64 - (rows as f64 - 1.0) / 2.0) * s;
            [x, y, 0.0]
        })
        .collect()
}

/// `n` points evenly on a circle in the z = 0 plane, [`spacing`]`(scale)` apart along it (radius
/// `n s / 2 pi`), the first on the x axis.
pub fn ring(n: usize, scale: f64) -> Vec<[f64; 3]> {
    let radius = n as f64 * spacing(scale) / std::f64::consts::TAU;
    (0..n)
        .map(|i| {
            let (s, c) = (std::f64::consts::TAU * i as f64 / n as f64).sin_cos();
            [radius * c, radius * s, 0.0]
        })
        .collect()
}

/// `n` points evenly over a sphere (the Fibonacci lattice), each with the area of a square of
/// [`spacing`]`(scale)` (radius `s sqrt(n / 4 pi)`).
pub fn shell(n: usize, scale: f64) -> Vec<[f64; 3]> {
    let radius = spacing(scale) * (n as f64 / (4.0 * std::f64::consts::PI)).sqrt();
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let rho = (1.0 - z * z).max(0.0).sqrt();
            let (s, c) = (golden * i as f64).sin_cos();
            [radius * rho * c, radius * rho * s, radius * z]
        })
        .collect()
}
