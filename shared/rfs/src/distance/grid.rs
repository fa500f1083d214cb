//! A uniform bucket grid over the first (up to three) coordinates, so that pairs farther apart than the
//! cut-off radius are never visited. Cells are at least one radius wide, so every point within the
//! radius of a query lies in the 3^k cells around it.

/// Points bucketed by cell (counting sort); rebuilt in place without reallocating once warm.
#[derive(Debug, Clone, Default)]
pub(crate) struct Grid {
    k: usize,
    lo: [f64; 3],
    h_inv: f64,
    nc: [usize; 3],
    /// `start[c]..start[c+1]` indexes `items` for cell `c`.
    start: Vec<u32>,
    /// Point indices sorted by cell.
    items: Vec<u32>,
    cell_of: Vec<u32>,
    fill: Vec<u32>,
}

/// At most this many cells per point (bounds memory when a few points are far apart).
const MAX_CELLS_PER_POINT: usize = 4;

impl Grid {
    /// Estimated fraction of all pairs a grid over `points` (`d` coordinates each) would visit for a
    /// cut-off `radius`: the product over the gridded axes of `min(1, 3 h / extent)`.
    pub fn visit_fraction(points: &[f64], d: usize, radius: f64) -> f64 {
        let n = points.len() / d.max(1);
        if n == 0 || radius <= 0.0 || !radius.is_finite() {
            return 1.0;
        }
        let k = d.min(3);
        let mut frac = 1.0;
        for a in 0..k {
            let (lo, hi) = extent(points, d, a);
            let ext = hi - lo;
            if !(ext.is_finite()) {
                return 1.0;
            }
            frac *= (3.0 * radius / ext.max(f64::MIN_POSITIVE)).min(1.0);
        }
        frac
    }

    /// Rebuilds the grid over `points` for the cut-off `radius`. Returns false (grid unusable) when the
    /// points or the radius are not finite.
    pub fn rebuild(&mut self, points: &[f64], d: usize, radius: f64) -> bool {
        let n = points.len() / d;
        let k = d.min(3);
        self.k = k;
        if radius <= 0.0 || !radius.is_finite() || n >= u32::MAX as usize {
            return false;
        }
        let mut h = radius;
        let mut lo = [0.0; 3];
        let mut ext = [0.0; 3];
        for a in 0..k {
            let (l, hi) = extent(points, d, a);
            if !(l.is_finite() && hi.is_finite()) {
                return false;
            }
            lo[a] = l;
            ext[a] = hi - l;
        }
        // Grow the cells until the grid has at most MAX_CELLS_PER_POINT cells per point.
        let cap = (MAX_CELLS_PER_POINT * n).max(1);
        let mut nc = [1usize; 3];
        loop {
            let mut total = 1usize;
            for a in 0..k {
                nc[a] = ((ext[a] / h).floor() as usize).saturating_add(1);
                total = total.saturating_mul(nc[a]);
            }
            if total <= cap {
                break;
            }
            h *= 1.5;
        }
        self.lo = lo;
        self.h_inv = 1.0 / h;
        self.nc = nc;
        let total: usize = nc[..k].iter().product();
        self.start.clear();
        self.start.resize(total + 1, 0);
        self.cell_of.clear();
        for i in 0..n {
            let p = &points[i * d..i * d + k];
            let mut c = 0usize;
            for a in (0..k).rev() {
                let ia = (((p[a] - lo[a]) * self.h_inv) as usize).min(nc[a] - 1);
                c = c * nc[a] + ia;
            }
            self.cell_of.push(c as u32);
            self.start[c + 1] += 1;
        }
        for c in 0..total {
            self.start[c + 1] += self.start[c];
        }
        self.items.clear();
        self.items.resize(n, 0);
        self.fill.clear();
        self.fill.extend_from_slice(&self.start);
        for (i, &c) in self.cell_of.iter().enumerate() {
            let slot = &mut self.fill[c as usize];
            self.items[*slot as usize] = i as u32;
            *slot += 1;
        }
        true
    }

    /// Calls `f(j)` for every bucketed point `j` in the cells within one cell of `x` (a superset of the
    /// points within the radius).
    #[inline]
    pub fn for_each_near(&self, x: &[f64], mut f: impl FnMut(usize)) {
        let k = self.k;
        let mut lo = [0usize; 3];
        let mut hi = [0usize; 3];
        for a in 0..k {
            let t = (x[a] - self.lo[a]) * self.h_inv;
            // Cells c with |t - (c + 0.5)| < 1.5 can hold points within one cell width.
            let a_lo = (t - 1.0).floor();
            let a_hi = (t + 1.0).floor();
            let max = (self.nc[a] - 1) as f64;
            if !(a_hi >= 0.0 && a_lo <= max) {
                return;
            }
            lo[a] = a_lo.max(0.0) as usize;
            hi[a] = a_hi.min(max) as usize;
        }
        for a in k..3 {
            lo[a] = 0;
            hi[a] = 0;
        }
        let (n0, n1) = (self.nc[0], if k > 1 { self.nc[1] } else { 1 });
        for c2 in lo[2]..=hi[2] {
            for c1 in lo[1]..=hi[1] {
                let base = (c2 * n1 + c1) * n0;
                // Cells along axis 0 are contiguous, so their items are one range.
                let s = self.start[base + lo[0]] as usize;
                let e = self.start[base + hi[0] + 1] as usize;
                for &j in &self.items[s..e] {
                    f(j as usize);
                }
            }
        }
    }
}

fn extent(points: &[f64], d: usize, a: usize) -> (f64, f64) {
    points
        .chunks_exact(d)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), p| {
            (l.min(p[a]), h.max(p[a]))
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_every_point_within_the_radius() {
        // Random points in 3-D (dense enough that cells are exactly one radius wide), queried from
        // many points inside and outside their bounding box.
        let mut rng = crate::distance::tests::Rng::new(99);
        let d = 3;
        let pts: Vec<f64> = (0..3 * 2000).map(|_| rng.uniform(-20.0, 20.0)).collect();
        let mut g = Grid::default();
        let r = 3.0;
        assert!(g.rebuild(&pts, d, r));
        assert!(
            (g.h_inv * r - 1.0).abs() < 1e-12,
            "cells wider than the radius"
        );
        let mut queries: Vec<[f64; 3]> = (0..100)
            .map(|_| [0; 3].map(|_| rng.uniform(-21.0, 21.0)))
            .collect();
        queries.extend([[22.0, 0.0, 0.0], [-60.0, 0.0, 0.0], [19.9, -19.9, 19.9]]);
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
        assert!(Grid::visit_fraction(&pts, d, r) < 0.2);
    }
}
