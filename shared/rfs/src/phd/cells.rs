//! A uniform bucket grid over points in the plane for the filter's box queries (the update's gate
//! boxes, the merge's neighbour boxes): `O(1)` candidates per query at any number of targets, where
//! a strip sorted along one coordinate visits a band across the whole surveillance region.
//!
//! Cells are stored row by row (`y` major), so the cells `cx0..=cx1` of one row are one contiguous
//! run of items: a box query is one slice per row. Within a cell the items keep their insertion
//! order. The cell of a coordinate is `floor((v - origin) * inv)` clamped to the grid: a monotone
//! function of `v`, so every point inside a query box lies in a visited cell (no rounding can lose
//! one). Callers apply their own exact test to each item: the grid only narrows the candidates.

/// The grid: `nx * ny` cells over the bounding box of the points it was built from.
#[derive(Debug, Clone, Default)]
pub struct Cells {
    x0: f64,
    y0: f64,
    inv_x: f64,
    inv_y: f64,
    pub nx: usize,
    pub ny: usize,
    /// Start of each cell's items (`nx * ny + 1` entries).
    start: Vec<u32>,
    /// Point indices, cell by cell.
    items: Vec<u32>,
    cell: Vec<u32>,
}

/// Cells along one axis for a spread `range` and a minimum cell width `h`: `floor(range / h)`,
/// at least 1 (one cell when the spread or the width is zero or not finite).
fn cells_along(range: f64, h: f64) -> f64 {
    let c = (range / h).floor();
    if c.is_finite() && c >= 1.0 { c } else { 1.0 }
}

impl Cells {
    /// Buckets the points `(x(i), y(i))`, `i < n`, in cells at least `hx` by `hy` wide (wider when
    /// more than `2 n + 64` cells would be needed). Reuses the buffers.
    pub fn build(
        &mut self,
        n: usize,
        x: impl Fn(usize) -> f64,
        y: impl Fn(usize) -> f64,
        hx: f64,
        hy: f64,
    ) {
        let (mut lx, mut hxv, mut ly, mut hyv) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for i in 0..n {
            let (a, b) = (x(i), y(i));
            lx = lx.min(a);
            hxv = hxv.max(a);
            ly = ly.min(b);
            hyv = hyv.max(b);
        }
        let (rx, ry) = (hxv - lx, hyv - ly);
        let limit = (2 * n + 64) as f64;
        let (mut fx, mut fy) = (
            cells_along(rx, hx).min(limit),
            cells_along(ry, hy).min(limit),
        );
        // Both at most `limit`, so neither falls below 1 when scaled (`fy / s >= sqrt(fy)`).
        if fx * fy > limit {
            let s = (fx * fy / limit).sqrt();
            fx = (fx / s).floor().max(1.0);
            fy = (fy / s).floor().max(1.0);
        }
        self.nx = fx as usize;
        self.ny = fy as usize;
        self.x0 = if lx.is_finite() { lx } else { 0.0 };
        self.y0 = if ly.is_finite() { ly } else { 0.0 };
        self.inv_x = if rx > 0.0 && rx.is_finite() {
            fx / rx
        } else {
            0.0
        };
        self.inv_y = if ry > 0.0 && ry.is_finite() {
            fy / ry
        } else {
            0.0
        };
        // Counting sort of the points by cell (stable: insertion order within a cell).
        let nc = self.nx * self.ny;
        self.start.clear();
        self.start.resize(nc + 1, 0);
        self.cell.clear();
        for i in 0..n {
            let c = self.row(y(i)) * self.nx + self.col(x(i));
            self.cell.push(c as u32);
            self.start[c + 1] += 1;
        }
        for c in 0..nc {
            self.start[c + 1] += self.start[c];
        }
        self.items.clear();
        self.items.resize(n, 0);
        for (i, &c) in self.cell.iter().enumerate() {
            let slot = &mut self.start[c as usize];
            self.items[*slot as usize] = i as u32;
            *slot += 1;
        }
        for c in (1..=nc).rev() {
            self.start[c] = self.start[c - 1];
        }
        self.start[0] = 0;
    }

    #[inline]
    fn index(v: f64, origin: f64, inv: f64, n: usize) -> usize {
        let f = ((v - origin) * inv).floor();
        // `!(f > 0)` also catches NaN.
        if !(f > 0.0) {
            0
        } else if f >= (n - 1) as f64 {
            n - 1
        } else {
            f as usize
        }
    }

    #[inline]
    fn col(&self, v: f64) -> usize {
        Self::index(v, self.x0, self.inv_x, self.nx)
    }

    #[inline]
    fn row(&self, v: f64) -> usize {
        Self::index(v, self.y0, self.inv_y, self.ny)
    }

    /// The cells that meet the box `[xlo, xhi] x [ylo, yhi]` as ranges of positions in
    /// [`Cells::items`], one per row of cells (rows in increasing `y`; each range is the row's
    /// cells in order, insertion order within a cell). With `everything`, every cell: the
    /// exhaustive search the tests compare the grid with.
    #[inline]
    pub fn query(
        &self,
        xlo: f64,
        xhi: f64,
        ylo: f64,
        yhi: f64,
        everything: bool,
    ) -> impl Iterator<Item = std::ops::Range<usize>> + '_ {
        let (c0, c1, r0, r1) = if everything {
            (0, self.nx - 1, 0, self.ny - 1)
        } else {
            (self.col(xlo), self.col(xhi), self.row(ylo), self.row(yhi))
        };
        (r0..=r1).map(move |r| {
            let base = r * self.nx;
            self.start[base + c0] as usize..self.start[base + c1 + 1] as usize
        })
    }

    /// The point indices in cell order: position `k` of a [`Cells::query`] range is point
    /// `items()[k]`. Callers keep their data permuted into this order for contiguous reads.
    pub fn items(&self) -> &[u32] {
        &self.items
    }
}

/// `[v - r, v + r]` widened by far more than the rounding of the callers' tests
/// (`|a - v| <= r` computed in floating point), so the grid's box contains every point they accept.
#[inline]
pub fn padded(v: f64, r: f64) -> (f64, f64) {
    let pad = r + 1e-9 * (v.abs() + r) + f64::MIN_POSITIVE;
    (v - pad, v + pad)
}
