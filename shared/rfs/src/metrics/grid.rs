//! A uniform bucket grid over a point set: k-nearest-neighbour and radius queries with exact,
//! rounding-safe lower bounds on the distance to every cell.
//!
//! The grid uses up to three coordinates (those with the largest spread); distances in that
//! projection never exceed the full Euclidean distance, so every bound holds in any dimension.
//! The cell size follows the density (a chosen number of points per cell over the central 90 % of
//! each coordinate, so a few outliers do not coarsen it); only occupied cells are stored.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

const MAXG: usize = 3;
type Key = [i64; MAXG];

/// Points as a row-major array of their selected coordinates (`d` each, in index order).
pub struct Coords {
    pub n: usize,
    pub d: usize,
    pub x: Vec<f64>,
}

impl Coords {
    /// The coordinates `idx` of each point (the indices must have been checked).
    pub fn new<P: AsRef<[f64]>>(pts: &[P], idx: &[usize]) -> Self {
        let mut x = Vec::with_capacity(pts.len() * idx.len());
        for p in pts {
            let p = p.as_ref();
            x.extend(idx.iter().map(|&k| p[k]));
        }
        Self {
            n: pts.len(),
            d: idx.len(),
            x,
        }
    }

    /// Point `i`.
    #[inline]
    pub fn pt(&self, i: usize) -> &[f64] {
        &self.x[i * self.d..(i + 1) * self.d]
    }
}

/// Squared Euclidean distance summed in coordinate order: bit for bit the sum the dense code forms.
#[inline]
pub fn d2(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>()
}

/// A small multiplicative hasher for cell keys (deterministic; no per-process random state).
#[derive(Default)]
pub struct CellHasher(u64);

impl CellHasher {
    #[inline]
    fn add(&mut self, w: u64) {
        self.0 = (self.0.rotate_left(5) ^ w).wrapping_mul(0x517c_c1b7_2722_0a95);
    }
}

impl Hasher for CellHasher {
    fn finish(&self) -> u64 {
        let mut z = self.0;
        z ^= z >> 33;
        z = z.wrapping_mul(0xff51_afd7_ed55_8ccd);
        z ^= z >> 33;
        z
    }
    fn write(&mut self, bytes: &[u8]) {
        for ch in bytes.chunks(8) {
            let mut w = [0u8; 8];
            w[..ch.len()].copy_from_slice(ch);
            self.add(u64::from_le_bytes(w));
        }
    }
    fn write_u64(&mut self, v: u64) {
        self.add(v);
    }
    fn write_i64(&mut self, v: i64) {
        self.add(v as u64);
    }
    fn write_usize(&mut self, v: usize) {
        self.add(v as u64);
    }
}

/// The grid: occupied cells, each with its points in ascending index order.
pub struct Grid {
    gd: usize,
    dims: [usize; MAXG],
    origin: [f64; MAXG],
    h: f64,
    inv: f64,
    /// Largest coordinate magnitude on the grid's axes (scales the rounding slack).
    scale: f64,
    lo: Key,
    hi: Key,
    keys: Vec<Key>,
    start: Vec<u32>,
    items: Vec<u32>,
    map: HashMap<Key, u32, BuildHasherDefault<CellHasher>>,
    point_cell: Vec<u32>,
}

impl Grid {
    /// Buckets the points `p` (finite coordinates), about `occupancy` per cell.
    pub fn new(p: &Coords, occupancy: f64) -> Self {
        let (n, d) = (p.n, p.d);
        let mut spread = vec![0.0; d];
        let mut mins = vec![0.0; d];
        let mut col = Vec::with_capacity(n);
        for k in 0..d {
            if n == 0 {
                break;
            }
            col.clear();
            col.extend((0..n).map(|i| p.x[i * d + k]));
            let lo = col.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = col.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            mins[k] = lo;
            spread[k] = if n >= 40 {
                let (a, b) = (n / 20, n - 1 - n / 20);
                let qa = *col.select_nth_unstable_by(a, f64::total_cmp).1;
                let qb = *col.select_nth_unstable_by(b, f64::total_cmp).1;
                qb - qa
            } else {
                hi - lo
            };
        }
        // Grid axes: up to three coordinates of largest spread; drop those thinner than a cell.
        let mut order: Vec<usize> = (0..d)
            .filter(|&k| spread[k] > 0.0 && spread[k].is_finite())
            .collect();
        order.sort_by(|&a, &b| spread[b].total_cmp(&spread[a]).then(a.cmp(&b)));
        order.truncate(MAXG);
        let frac = if n >= 40 { 0.9 } else { 1.0 };
        let mut h = 0.0;
        while !order.is_empty() {
            let vol: f64 = order.iter().map(|&k| spread[k]).product();
            h = (vol * occupancy / (n as f64 * frac)).powf(1.0 / order.len() as f64);
            let before = order.len();
            order.retain(|&k| spread[k] >= h);
            if order.len() == before {
                break;
            }
        }
        if !(h.is_finite() && h > 0.0) {
            order.clear();
            h = 1.0;
        }
        order.sort_unstable();
        let gd = order.len();
        let mut dims = [0; MAXG];
        let mut origin = [0.0; MAXG];
        let mut scale: f64 = 0.0;
        for (j, &k) in order.iter().enumerate() {
            dims[j] = k;
            origin[j] = mins[k];
            for i in 0..n {
                scale = scale.max(p.x[i * d + k].abs());
            }
        }
        let mut g = Grid {
            gd,
            dims,
            origin,
            h,
            inv: 1.0 / h,
            scale,
            lo: [0; MAXG],
            hi: [0; MAXG],
            keys: Vec::new(),
            start: vec![0],
            items: Vec::with_capacity(n),
            map: HashMap::default(),
            point_cell: vec![0; n],
        };
        let mut keyed: Vec<(Key, u32)> = (0..n).map(|i| (g.cell_of(p.pt(i)), i as u32)).collect();
        keyed.sort_unstable();
        g.lo = [i64::MAX; MAXG];
        g.hi = [i64::MIN; MAXG];
        for (key, i) in keyed {
            if g.keys.last() != Some(&key) {
                if !g.keys.is_empty() {
                    g.start.push(g.items.len() as u32);
                }
                g.map.insert(key, g.keys.len() as u32);
                g.keys.push(key);
                for j in 0..MAXG {
                    g.lo[j] = g.lo[j].min(key[j]);
                    g.hi[j] = g.hi[j].max(key[j]);
                }
            }
            g.point_cell[i as usize] = (g.keys.len() - 1) as u32;
            g.items.push(i);
        }
        g.start.push(g.items.len() as u32);
        g
    }

    /// Number of occupied cells.
    pub fn cells(&self) -> usize {
        self.keys.len()
    }

    /// The points of cell `c`.
    #[inline]
    pub fn items(&self, c: u32) -> &[u32] {
        &self.items[self.start[c as usize] as usize..self.start[c as usize + 1] as usize]
    }

    /// The cell of `q` (indices clamped far beyond any real grid).
    fn cell_of(&self, q: &[f64]) -> Key {
        let mut key = [0; MAXG];
        for j in 0..self.gd {
            let t = ((q[self.dims[j]] - self.origin[j]) * self.inv).floor();
            key[j] = t.clamp(-4.0e15, 4.0e15) as i64;
        }
        key
    }

    /// Rounding slack subtracted from every distance bound for `q`.
    fn slack(&self, q: &[f64]) -> f64 {
        let qs = (0..self.gd).fold(0.0f64, |s, j| s.max(q[self.dims[j]].abs()));
        1e-9 * (self.h + self.scale + qs)
    }

    /// A lower bound on the distance from `q` to any point of cell `c`.
    fn cell_lb(&self, q: &[f64], slack: f64, c: u32) -> f64 {
        let key = &self.keys[c as usize];
        let mut s = 0.0;
        for j in 0..self.gd {
            let x = q[self.dims[j]];
            let left = self.origin[j] + key[j] as f64 * self.h;
            let right = left + self.h;
            let g = if x < left {
                left - x
            } else if x > right {
                x - right
            } else {
                0.0
            };
            s += g * g;
        }
        (s.sqrt() - slack).max(0.0)
    }

    /// A lower bound on the distance from `q` to any point outside the rings `0..=r` around `qc`.
    fn beyond_ring(&self, q: &[f64], qc: &Key, r: i64, slack: f64) -> f64 {
        let mut m = f64::INFINITY;
        for j in 0..self.gd {
            let x = q[self.dims[j]];
            let left = self.origin[j] + (qc[j] - r) as f64 * self.h;
            let right = self.origin[j] + (qc[j] + r + 1) as f64 * self.h;
            m = m.min(x - left).min(right - x);
        }
        (m - slack).max(0.0)
    }

    /// The first and last ring around `qc` that can hold occupied cells.
    fn ring_range(&self, qc: &Key) -> (i64, i64) {
        let (mut r0, mut r1) = (0, 0);
        for j in 0..self.gd {
            r0 = r0.max(self.lo[j] - qc[j]).max(qc[j] - self.hi[j]);
            r1 = r1.max(qc[j] - self.lo[j]).max(self.hi[j] - qc[j]);
        }
        (r0, r1)
    }

    /// Calls `f` on each occupied cell at Chebyshev distance exactly `r` from `qc`, in a fixed
    /// order; stops (and returns true) when `f` does.
    fn shell(&self, qc: &Key, r: i64, f: &mut impl FnMut(u32) -> bool) -> bool {
        if self.keys.is_empty() {
            return false;
        }
        let gd = self.gd;
        if gd == 0 {
            return r == 0 && f(0);
        }
        for k in 0..gd {
            let sides = [qc[k] - r, qc[k] + r];
            let sides = if r == 0 { &sides[..1] } else { &sides[..] };
            for &s in sides {
                if s < self.lo[k] || s > self.hi[k] {
                    continue;
                }
                let (mut a, mut b) = ([0i64; MAXG], [0i64; MAXG]);
                let mut empty = false;
                for j in 0..gd {
                    let (x, y) = if j == k {
                        (s, s)
                    } else if j < k {
                        (self.lo[j].max(qc[j] - r + 1), self.hi[j].min(qc[j] + r - 1))
                    } else {
                        (self.lo[j].max(qc[j] - r), self.hi[j].min(qc[j] + r))
                    };
                    if x > y {
                        empty = true;
                        break;
                    }
                    a[j] = x;
                    b[j] = y;
                }
                if empty {
                    continue;
                }
                let mut c = a;
                'face: loop {
                    if let Some(&ci) = self.map.get(&c)
                        && f(ci)
                    {
                        return true;
                    }
                    let mut j = 0;
                    loop {
                        if j == gd {
                            break 'face;
                        }
                        c[j] += 1;
                        if c[j] <= b[j] {
                            break;
                        }
                        c[j] = a[j];
                        j += 1;
                    }
                }
            }
        }
        false
    }

    /// Visits the occupied cells around `q` ring by ring (Chebyshev distance from its cell):
    /// `f(Event::Cell(c, lb))` for each cell, `lb` a lower bound on the distance of its points, then
    /// `f(Event::Ring(b))` after each ring, `b` a lower bound on the distance of every point not yet
    /// visited. Stops when `f` returns true.
    pub fn search(&self, q: &[f64], f: &mut impl FnMut(Event) -> bool) {
        if self.keys.is_empty() {
            return;
        }
        let qc = self.cell_of(q);
        let (r0, r1) = self.ring_range(&qc);
        let s = self.slack(q);
        for r in r0..=r1 {
            let stop = self.shell(&qc, r, &mut |c| f(Event::Cell(c, self.cell_lb(q, s, c))));
            let b = if r == r1 {
                f64::INFINITY
            } else {
                self.beyond_ring(q, &qc, r, s)
            };
            if stop || f(Event::Ring(b)) {
                return;
            }
        }
    }

    /// The up to `k` nearest points to `q`, by (squared distance, index), among those closer than
    /// `limit` for which `keep(d2)` holds; ascending in `out`.
    pub fn knn(
        &self,
        pts: &Coords,
        q: &[f64],
        k: usize,
        limit: f64,
        keep: impl Fn(f64) -> bool,
        out: &mut Vec<(f64, u32)>,
    ) {
        out.clear();
        if k == 0 {
            return;
        }
        self.search(q, &mut |e| match e {
            Event::Cell(c, lb) => {
                if lb >= limit || (out.len() == k && lb * lb > out[k - 1].0) {
                    return false;
                }
                for &j in self.items(c) {
                    let dd = d2(q, pts.pt(j as usize));
                    if !keep(dd) {
                        continue;
                    }
                    if let Some(&(ld, lj)) = out.get(k - 1)
                        && !(dd < ld || (dd == ld && j < lj))
                    {
                        continue;
                    }
                    let pos = out.partition_point(|e| e.0 < dd || (e.0 == dd && e.1 < j));
                    out.insert(pos, (dd, j));
                    out.truncate(k);
                }
                false
            }
            Event::Ring(b) => b >= limit || (out.len() == k && b * b > out[k - 1].0),
        });
    }

    /// Whether some point `j` within `radius` of `q` has `hit(j)`.
    pub fn any_within(&self, q: &[f64], radius: f64, hit: impl Fn(u32) -> bool) -> bool {
        let mut found = false;
        self.search(q, &mut |e| match e {
            Event::Cell(c, lb) => {
                found = lb <= radius && self.items(c).iter().any(|&j| hit(j));
                found
            }
            Event::Ring(b) => b > radius,
        });
        found
    }

    /// Calls `f(j)` for every point `j` of the cells that may hold points within `radius` of `q`
    /// (a superset: the caller checks the distance), cell by cell outwards from `q`.
    pub fn near(&self, q: &[f64], radius: f64, f: &mut impl FnMut(u32)) {
        self.search(q, &mut |e| match e {
            Event::Cell(c, lb) => {
                if lb <= radius {
                    self.items(c).iter().for_each(|&j| f(j));
                }
                false
            }
            Event::Ring(b) => b > radius,
        });
    }

    /// The cell of point `j` (of the grid's own points).
    #[inline]
    pub fn cell_of_point(&self, j: u32) -> u32 {
        self.point_cell[j as usize]
    }
}

/// What [`Grid::search`] reports.
#[derive(Clone, Copy)]
pub enum Event {
    /// An occupied cell and a lower bound on the distance of its points.
    Cell(u32, f64),
    /// A ring is done; every point not visited yet is at least this far.
    Ring(f64),
}
