//! A uniform bucket grid over the first (up to three) coordinates, so that pairs farther apart than the
//! cut-off radius are never visited; each visited point is still tested against the cut-off by the
//! caller. Where the points are sparse (a few per radius-wide cell) cells are one radius wide and a
//! query visits the 3^k cells around its own. Where they are dense (a swarm in its deployment box)
//! cells are half a radius wide and a query visits only the cells that the ball of the radius
//! around it touches: row by row, the cells along the first axis that the ball's chord through the
//! row spans, about 1.8 times fewer candidates in 2-D.

/// Points bucketed by cell (counting sort); rebuilt in place without reallocating once warm.
#[derive(Debug, Clone, Default)]
pub struct Grid {
    k: usize,
    lo: [f64; 3],
    pub h: f64,
    h_inv: f64,
    /// The radius the grid was built for (slightly padded, so that rounding never drops a cell).
    r: f64,
    /// Cells half a radius wide, visited by the ball's chords; else one radius wide, visited as
    /// the 3^k block around the query's cell.
    pub fine: bool,
    nc: [usize; 3],
    /// `start[c]..start[c+1]` indexes `items` for cell `c`.
    start: Vec<u32>,
    /// Point indices sorted by cell.
    items: Vec<u32>,
    cell_of: Vec<u32>,
    fill: Vec<u32>,
}

/// At most this many cells per point (bounds memory when a few points are far apart): one-radius
/// cells.
const MAX_CELLS_PER_POINT: usize = 4;
/// The same bound for half-radius cells.
const MAX_FINE_CELLS_PER_POINT: usize = 16;
/// Cells per radius along each axis of a fine grid.
#[doc(hidden)] // not API: public for the unit tests
pub const CELLS_PER_RADIUS: f64 = 2.0;
/// Points per radius-wide cell from which the grid is fine: below it the chords' bookkeeping costs
/// more than the candidates it saves (measured: a formed 10,000-agent star has about 5, its
/// deployment box about 140).
const FINE_ABOVE: f64 = 12.0;
/// Most rows of cells one query visits: a ball's span covers at most 2 CELLS_PER_RADIUS + 2
/// cells per axis (6 with the padding), rows are over the other two axes; the coarse block has 9.
const MAX_ROWS: usize = 36;
/// Relative padding of the query radius against rounding in the chord computations.
const RADIUS_PAD: f64 = 1e-9;

impl Grid {
    /// Estimated fraction of all pairs a grid over `points` (`d` coordinates each) would visit for a
    /// cut-off `radius`: the product over the gridded axes of `min(1, 3 radius / extent)` (the
    /// visits of cells one radius wide, an upper bound).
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
        // Points per radius-wide cell (an axis thinner than the radius counts as one radius).
        let cells: f64 = ext[..k].iter().map(|e| e.max(radius) / radius).product();
        self.fine = n as f64 / cells >= FINE_ABOVE;
        let (mut h, per_point) = if self.fine {
            (radius / CELLS_PER_RADIUS, MAX_FINE_CELLS_PER_POINT)
        } else {
            (radius, MAX_CELLS_PER_POINT)
        };
        // Grow the cells until the grid has at most `per_point` cells per point.
        let cap = (per_point * n).max(1);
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
        self.h = h;
        self.h_inv = 1.0 / h;
        self.r = radius * (1.0 + RADIUS_PAD);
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

    /// Calls `f(j)` for every bucketed point `j` near `x` (a superset of the points within the
    /// radius), in the order of the cells (last axis slowest) and, within a cell, of the points:
    /// on a fine grid the cells the ball of the radius around `x` touches, else the 3^k cells
    /// around the cell of `x`.
    #[inline]
    pub fn for_each_near(&self, x: &[f64], mut f: impl FnMut(usize)) {
        // The ranges first, then one loop: `f` (a pair kernel) is inlined once.
        let mut rows = [(0u32, 0u32); MAX_ROWS];
        let n = if self.fine {
            self.rows_near(x, &mut rows)
        } else {
            self.block_near(x, &mut rows)
        };
        for &(s, e) in &rows[..n] {
            for &j in &self.items[s as usize..e as usize] {
                f(j as usize);
            }
        }
    }

    /// The item ranges of the 3^k cells around the cell of `x` (one range per row along axis 0),
    /// in order, into `out`; returns how many.
    #[inline]
    fn block_near(&self, x: &[f64], out: &mut [(u32, u32); MAX_ROWS]) -> usize {
        let k = self.k;
        let mut lo = [0usize; 3];
        let mut hi = [0usize; 3];
        for a in 0..k {
            let t = (x[a] - self.lo[a]) * self.h_inv;
            // Cells c with |t - (c + 0.5)| < 1.5 can hold points within one cell width: from
            // floor(t - 1) to floor(t + 1), clamped (truncation is the floor where it is kept).
            let (t_lo, t_hi) = (t - 1.0, t + 1.0);
            let max = self.nc[a] - 1;
            if !(t_hi >= 0.0 && t_lo < (max + 1) as f64) {
                return 0;
            }
            lo[a] = if t_lo > 0.0 { t_lo as i64 as usize } else { 0 };
            hi[a] = if t_hi < max as f64 {
                t_hi as i64 as usize
            } else {
                max
            };
        }
        let (n0, n1) = (self.nc[0], if k > 1 { self.nc[1] } else { 1 });
        let mut n = 0;
        for c2 in lo[2]..=hi[2] {
            for c1 in lo[1]..=hi[1] {
                let base = (c2 * n1 + c1) * n0;
                // Cells along axis 0 are contiguous, so their items are one range.
                out[n] = (self.start[base + lo[0]], self.start[base + hi[0] + 1]);
                n += 1;
            }
        }
        n
    }

    /// The item ranges (one per row of cells along axis 0) that the ball around `x` touches, in
    /// order, into `out`; returns how many.
    #[inline]
    fn rows_near(&self, x: &[f64], out: &mut [(u32, u32); MAX_ROWS]) -> usize {
        let k = self.k;
        let r2 = self.r * self.r;
        let mut n = 0;
        let (n0, n1) = (self.nc[0], if k > 1 { self.nc[1] } else { 1 });
        let (z_lo, z_hi) = if k > 2 {
            match self.span(2, x[2], self.r) {
                Some(v) => v,
                None => return 0,
            }
        } else {
            (0, 0)
        };
        let (y_lo, y_hi) = if k > 1 {
            match self.span(1, x[1], self.r) {
                Some(v) => v,
                None => return 0,
            }
        } else {
            (0, 0)
        };
        for c2 in z_lo..=z_hi {
            let rest_z = if k > 2 {
                r2 - self.gap2(2, x[2], c2)
            } else {
                r2
            };
            if rest_z < 0.0 {
                continue;
            }
            for c1 in y_lo..=y_hi {
                let rest = if k > 1 {
                    rest_z - self.gap2(1, x[1], c1)
                } else {
                    rest_z
                };
                if rest < 0.0 {
                    continue;
                }
                // The chord of the ball along axis 0 in this row; its cells are contiguous.
                if let Some((c_lo, c_hi)) = self.span(0, x[0], rest.sqrt()) {
                    assert!(n < MAX_ROWS, "a ball spans at most {MAX_ROWS} rows");
                    let base = (c2 * n1 + c1) * n0;
                    out[n] = (self.start[base + c_lo], self.start[base + c_hi + 1]);
                    n += 1;
                }
            }
        }
        n
    }

    /// The clamped range of cells along axis `a` that `[c - half, c + half]` overlaps.
    #[inline(always)]
    fn span(&self, a: usize, c: f64, half: f64) -> Option<(usize, usize)> {
        let t_lo = (c - half - self.lo[a]) * self.h_inv;
        let t_hi = (c + half - self.lo[a]) * self.h_inv;
        let max = self.nc[a] - 1;
        if !(t_hi >= 0.0 && t_lo < (max + 1) as f64) {
            return None;
        }
        // Truncation is the floor for the non-negative values kept (through i64: one instruction).
        let lo = if t_lo > 0.0 { t_lo as i64 as usize } else { 0 };
        let hi = if t_hi < max as f64 {
            t_hi as i64 as usize
        } else {
            max
        };
        Some((lo, hi))
    }

    /// Squared distance from coordinate `c` to the slab of cell `i` along axis `a`.
    #[inline(always)]
    fn gap2(&self, a: usize, c: f64, i: usize) -> f64 {
        let s_lo = self.lo[a] + i as f64 * self.h;
        let g = if c < s_lo {
            s_lo - c
        } else {
            (c - (s_lo + self.h)).max(0.0)
        };
        g * g
    }
}

fn extent(points: &[f64], d: usize, a: usize) -> (f64, f64) {
    points
        .chunks_exact(d)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), p| {
            (l.min(p[a]), h.max(p[a]))
        })
}
