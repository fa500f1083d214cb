//! The geometry of the live view's scatter, kept free of the terminal so it can be tested:
//! view bounds that only grow, equal metres across and up the screen, one point per cell.

/// Physical height of a terminal cell over its width (about 2 in common monospace fonts).
pub const CELL_ASPECT: f64 = 2.0;

/// A rectangle of the plane, metres: `x = [left, right]`, `y = [bottom, top]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Extent {
    pub x: [f64; 2],
    pub y: [f64; 2],
}

impl Extent {
    /// The bounding box of the finite points of `sets`; `None` when there are none.
    pub fn of(sets: &[&[[f64; 2]]]) -> Option<Self> {
        let mut e: Option<Self> = None;
        for p in sets.iter().flat_map(|s| s.iter()) {
            if !(p[0].is_finite() && p[1].is_finite()) {
                continue;
            }
            e = Some(match e {
                None => Self {
                    x: [p[0], p[0]],
                    y: [p[1], p[1]],
                },
                Some(e) => Self {
                    x: [e.x[0].min(p[0]), e.x[1].max(p[0])],
                    y: [e.y[0].min(p[1]), e.y[1].max(p[1])],
                },
            });
        }
        e
    }

    pub fn width(&self) -> f64 {
        self.x[1] - self.x[0]
    }

    pub fn height(&self) -> f64 {
        self.y[1] - self.y[0]
    }

    pub fn contains(&self, o: &Self) -> bool {
        self.x[0] <= o.x[0] && o.x[1] <= self.x[1] && self.y[0] <= o.y[0] && o.y[1] <= self.y[1]
    }

    pub fn contains_point(&self, p: [f64; 2]) -> bool {
        self.x[0] <= p[0] && p[0] <= self.x[1] && self.y[0] <= p[1] && p[1] <= self.y[1]
    }

    fn union(&self, o: &Self) -> Self {
        Self {
            x: [self.x[0].min(o.x[0]), self.x[1].max(o.x[1])],
            y: [self.y[0].min(o.y[0]), self.y[1].max(o.y[1])],
        }
    }

    /// Padded on every side by 10 % of the larger span (1 m when all points coincide), the
    /// ends rounded outwards to a multiple of a round step (1, 2 or 5 times a power of ten).
    fn padded(&self) -> Self {
        let span = self.width().max(self.height());
        let pad = if span > 0.0 { 0.1 * span } else { 1.0 };
        let step = nice_step((span + 2.0 * pad) / 10.0);
        let out = |b: [f64; 2]| {
            [
                ((b[0] - pad) / step).floor() * step,
                ((b[1] + pad) / step).ceil() * step,
            ]
        };
        Self {
            x: out(self.x),
            y: out(self.y),
        }
    }

    /// `self` widened along one axis about its centre so that a metre is as long across the
    /// screen as up it, on a plot of `cols` x `rows` cells, each [`CELL_ASPECT`] times as tall
    /// as it is wide (the plot maps its bounds onto `cols - 1` and `rows - 1` cell steps).
    pub fn equal_aspect(&self, cols: u16, rows: u16) -> Self {
        let (c, r) = (
            f64::from(cols.saturating_sub(1).max(1)),
            f64::from(rows.saturating_sub(1).max(1)),
        );
        let (w, h) = (self.width(), self.height());
        if !(w > 0.0 || h > 0.0) {
            return *self;
        }
        // Metres per cell width.
        let m = (w / c).max(h / (r * CELL_ASPECT));
        let (w2, h2) = (m * c, m * r * CELL_ASPECT);
        let (cx, cy) = (0.5 * (self.x[0] + self.x[1]), 0.5 * (self.y[0] + self.y[1]));
        Self {
            x: [cx - 0.5 * w2, cx + 0.5 * w2],
            y: [cy - 0.5 * h2, cy + 0.5 * h2],
        }
    }
}

/// The smallest of 1, 2, 5 times a power of ten that is at least `x` (1 for a non-positive or
/// non-finite `x`).
pub fn nice_step(x: f64) -> f64 {
    if !(x.is_finite() && x > 0.0) {
        return 1.0;
    }
    let p = 10f64.powf(x.log10().floor());
    [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|f| f * p)
        .find(|&s| s >= x * (1.0 - 1e-12))
        .unwrap_or(10.0 * p)
}

/// The view after new data: unchanged while every point lies inside it; otherwise grown to
/// hold the old view and the new points, padded and rounded (so it grows rarely, by steps).
/// It never shrinks by itself, so the axes do not rescale as the agents move.
pub fn grow(view: Option<Extent>, data: Option<Extent>) -> Option<Extent> {
    match (view, data) {
        (v, None) => v,
        (None, Some(d)) => Some(d.padded()),
        (Some(v), Some(d)) if v.contains(&d) => Some(v),
        (Some(v), Some(d)) => Some(v.union(&d).padded()),
    }
}

/// The points of `pts` inside `view`, at most one per cell of the `cols` x `rows` plot (all a
/// one-glyph-per-cell marker can show), mapped to cells as the plot maps them: drawing costs
/// at most `cols * rows` points however many agents there are. Also returns how many finite
/// points lie outside the view.
pub fn decimate(pts: &[[f64; 2]], view: &Extent, cols: u16, rows: u16) -> (Vec<(f64, f64)>, usize) {
    let (c, r) = (usize::from(cols.max(1)), usize::from(rows.max(1)));
    let (w, h) = (view.width(), view.height());
    let mut seen = vec![false; c * r];
    let mut out = Vec::with_capacity(pts.len().min(c * r));
    let mut outside = 0;
    for &p in pts {
        if !(p[0].is_finite() && p[1].is_finite()) {
            continue;
        }
        if !view.contains_point(p) {
            outside += 1;
            continue;
        }
        if !(w > 0.0 && h > 0.0) {
            continue; // nothing can be drawn on a degenerate plot
        }
        // As ratatui's canvas places a point: rounded, rows counted from the top.
        let i = (((p[0] - view.x[0]) * (c - 1) as f64 / w).round() as usize).min(c - 1);
        let j = (((view.y[1] - p[1]) * (r - 1) as f64 / h).round() as usize).min(r - 1);
        let k = j * c + i;
        if !seen[k] {
            seen[k] = true;
            out.push((p[0], p[1]));
        }
    }
    (out, outside)
}

/// Three labels for an axis (both ends and the middle), with as many decimals as a quarter of
/// the span needs.
pub fn labels(b: [f64; 2]) -> [String; 3] {
    let span = b[1] - b[0];
    let d = if span.is_finite() && span > 0.0 {
        (-(span / 4.0).log10()).ceil().clamp(0.0, 6.0) as usize
    } else {
        2
    };
    let f = |v: f64| {
        let s = format!("{v:.d$}");
        // "-0" and "-0.00" read as zero.
        if s.trim_start_matches('-')
            .chars()
            .all(|c| c == '0' || c == '.')
        {
            s.trim_start_matches('-').to_string()
        } else {
            s
        }
    };
    [f(b[0]), f(0.5 * (b[0] + b[1])), f(b[1])]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-9 * (1.0 + a.abs().max(b.abs()))
    }

    #[test]
    fn extent_ignores_non_finite_points() {
        let a = [[1.0, 2.0], [f64::NAN, 9.0], [-3.0, 5.0]];
        let b = [[0.0, f64::INFINITY], [2.0, -1.0]];
        let e = Extent::of(&[&a, &b]).unwrap();
        assert_eq!(e.x, [-3.0, 2.0]);
        assert_eq!(e.y, [-1.0, 5.0]);
        assert_eq!(Extent::of(&[&[[f64::NAN, 0.0]]]), None);
        assert_eq!(Extent::of(&[]), None);
    }

    #[test]
    fn nice_steps_are_one_two_five() {
        assert_eq!(nice_step(0.7), 1.0);
        assert_eq!(nice_step(1.0), 1.0);
        assert_eq!(nice_step(1.5), 2.0);
        assert_eq!(nice_step(3.0), 5.0);
        assert_eq!(nice_step(6.0), 10.0);
        assert!(close(nice_step(0.013), 0.02));
        assert_eq!(nice_step(0.0), 1.0);
        assert_eq!(nice_step(f64::NAN), 1.0);
    }

    #[test]
    fn bounds_grow_only_and_rarely() {
        let start = Extent {
            x: [-1.0, 1.0],
            y: [-1.0, 1.0],
        };
        let v = grow(None, Some(start)).unwrap();
        assert!(v.contains(&start) && v.width() > start.width(), "{v:?}");
        // Round ends.
        let s = nice_step((2.0 + 0.4) / 10.0);
        for b in [v.x[0], v.x[1], v.y[0], v.y[1]] {
            assert!(close((b / s).round() * s, b), "{b} is a multiple of {s}");
        }
        // Points moving inside the view: the view does not change (no rescaling per tick).
        let inside = Extent {
            x: [-0.2, 0.3],
            y: [0.1, 0.2],
        };
        assert_eq!(grow(Some(v), Some(inside)), Some(v));
        // Nothing new: unchanged.
        assert_eq!(grow(Some(v), None), Some(v));
        // A point outside: grows to hold the old view and the point, with margin.
        let out = Extent {
            x: [0.0, 5.0],
            y: [0.0, 0.5],
        };
        let g = grow(Some(v), Some(out)).unwrap();
        assert!(g.contains(&v) && g.contains(&out) && g.x[1] > 5.0, "{g:?}");
        // ... and a little further is still inside (hysteresis: no growth every tick).
        let further = Extent {
            x: [0.0, 5.2],
            y: [0.0, 0.5],
        };
        assert_eq!(grow(Some(g), Some(further)), Some(g));
        // Coinciding points get a 1 m margin.
        let p = Extent {
            x: [3.0, 3.0],
            y: [4.0, 4.0],
        };
        let q = grow(None, Some(p)).unwrap();
        assert!(
            q.width() >= 2.0 && q.height() >= 2.0 && q.contains(&p),
            "{q:?}"
        );
    }

    #[test]
    fn equal_aspect_makes_a_metre_as_long_across_as_up() {
        let e = Extent {
            x: [-10.0, 10.0],
            y: [-10.0, 10.0],
        };
        // 81 x 21 cells: 80 column steps, 20 row steps, each row two columns tall.
        let a = e.equal_aspect(81, 21);
        let per_col = a.width() / 80.0;
        let per_row = a.height() / 20.0;
        assert!(close(per_row, CELL_ASPECT * per_col), "{a:?}");
        // It only widens, about the centre, and keeps the data inside.
        assert!(a.contains(&e));
        assert!(close(a.x[0] + a.x[1], 0.0) && close(a.y[0] + a.y[1], 0.0));
        // A square of 20 m spans 20 / per_col columns and 20 / per_row rows: equal on screen.
        let cols = 20.0 / per_col;
        let rows = 20.0 / per_row;
        assert!(
            close(cols, CELL_ASPECT * rows),
            "{cols} columns, {rows} rows"
        );
        // A tall plot widens y instead.
        let t = e.equal_aspect(11, 41);
        assert!(close(t.width(), 20.0) && t.height() > 20.0, "{t:?}");
        assert!(close(t.height() / 40.0, CELL_ASPECT * t.width() / 10.0));
        // Degenerate sizes do not divide by zero.
        let z = e.equal_aspect(0, 0);
        assert!(z.width().is_finite() && z.height().is_finite());
    }

    #[test]
    fn decimation_keeps_one_point_per_cell_and_counts_the_rest() {
        let view = Extent {
            x: [0.0, 9.9],
            y: [0.0, 9.9],
        };
        // 10,000 agents on a 100 x 100 grid, plotted on 20 x 10 cells.
        let pts: Vec<[f64; 2]> = (0..10_000)
            .map(|i| [(i % 100) as f64 * 0.1, (i / 100) as f64 * 0.1])
            .collect();
        let (kept, outside) = decimate(&pts, &view, 20, 10);
        assert_eq!(outside, 0);
        assert_eq!(kept.len(), 200, "every cell once, no more");
        // Every cell is still covered (the picture is the same as with every point).
        let mut cells = std::collections::HashSet::new();
        for (x, y) in &kept {
            cells.insert((
                (x * 19.0 / 9.9).round() as usize,
                ((9.9 - y) * 9.0 / 9.9).round() as usize,
            ));
        }
        assert_eq!(cells.len(), 200);
        // Few points: all kept, in order; points outside and NaN are not drawn.
        let few = [
            [1.0, 1.0],
            [9.0, 9.0],
            [11.0, 5.0],
            [f64::NAN, 1.0],
            [5.0, -0.1],
        ];
        let (kept, outside) = decimate(&few, &view, 20, 10);
        assert_eq!(kept, vec![(1.0, 1.0), (9.0, 9.0)]);
        assert_eq!(outside, 2);
    }

    #[test]
    fn labels_have_the_decimals_the_span_needs() {
        assert_eq!(labels([-15.0, 15.0]), ["-15", "0", "15"]);
        assert_eq!(labels([-1.0, 1.0]), ["-1.0", "0.0", "1.0"]);
        assert_eq!(labels([0.0, 0.03]), ["0.000", "0.015", "0.030"]);
        assert_eq!(labels([-0.001, 0.0]), ["-0.0010", "-0.0005", "0.0000"]);
        assert_eq!(labels([1.0, 1.0]), ["1.00", "1.00", "1.00"]);
    }
}
