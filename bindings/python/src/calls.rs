//! The module's functions: mixture distances, OSPA/GOSPA, whole runs and scan simulation.

use crate::convert::{rows, scenario};
use crate::mixture::{Mixture, array2, array3};
use crate::{RfsError, bad_arg, to_py};
use numpy::{PyArray2, PyArray3, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rfs::distance::{DistanceCost, DistanceKind, DistanceSpec};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// A distance between two mixtures, its gradient and Hessian blocks with respect to the first
/// mixture's means.
#[pyclass(module = "rfs", frozen)]
pub struct Distance {
    /// The distance.
    #[pyo3(get)]
    value: f64,
    gradient: Vec<f64>,
    blocks: Vec<f64>,
    n: usize,
    d: usize,
}

#[pymethods]
impl Distance {
    /// The gradient with respect to the first mixture's means, shape `(J, d)`.
    #[getter]
    fn gradient<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let rows: Vec<Vec<f64>> = self
            .gradient
            .chunks(self.d.max(1))
            .map(<[f64]>::to_vec)
            .collect();
        array2(py, &rows, self.d)
    }

    /// The Hessian's diagonal blocks (component `i`'s mean against itself), shape `(J, d, d)`.
    #[getter]
    fn hessian_blocks<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        array3(py, self.blocks.clone(), self.n, self.d)
    }

    fn __repr__(&self) -> String {
        format!("Distance(value={})", self.value)
    }
}

/// The paper's distance `kind` (`"cs"`, `"l2"` or `"l2q"`) between the mixture `f` and the
/// desired `g`: `self_weight J_ff - 2 cross_weight J_fg + J_gg` (L2 kinds, `cross_weight`
/// defaults to `self_weight`), plus `- alpha sum w w ln N` for `l2q`; Cauchy-Schwarz scaled by
/// `self_weight`. `include_desired_self` keeps the constant `J_gg` term.
#[pyfunction]
#[pyo3(signature = (kind, f, g, self_weight = 1.0, cross_weight = None, alpha = 0.0, include_desired_self = true))]
#[allow(clippy::too_many_arguments)]
pub fn distance(
    py: Python<'_>,
    kind: &str,
    f: &Mixture,
    g: &Mixture,
    self_weight: f64,
    cross_weight: Option<f64>,
    alpha: f64,
    include_desired_self: bool,
) -> PyResult<Distance> {
    let kind = match kind {
        "cs" => DistanceKind::CauchySchwarz,
        "l2" => DistanceKind::L2,
        "l2q" => DistanceKind::L2Quadratic,
        other => {
            return Err(bad_arg(
                "kind",
                format!("{other:?} is not a distance: give \"cs\", \"l2\" or \"l2q\""),
            ));
        }
    };
    if alpha != 0.0 && kind != DistanceKind::L2Quadratic {
        return Err(bad_arg("alpha", "only the \"l2q\" distance has a log term"));
    }
    let spec = DistanceSpec {
        kind,
        self_weight,
        cross_weight: cross_weight.unwrap_or(self_weight),
        desired_weight: self_weight,
        alpha,
        include_desired_self,
    };
    spec.validate().map_err(to_py)?;
    let (f, g) = (&f.inner, &g.inner);
    py.detach(|| {
        let cost = DistanceCost::new(&spec, f, g)?;
        let (n, d) = (f.len(), f.dim());
        let mut gradient = vec![0.0; n * d];
        let value = cost.try_value_grad(f.means(), &mut gradient)?;
        let mut blocks = vec![0.0; n * d * d];
        cost.try_hess_blocks(f.means(), &mut blocks)?;
        Ok(Distance {
            value,
            gradient,
            blocks,
            n,
            d,
        })
    })
    .map_err(to_py)
}

/// Two point sets as rows, and their dimension.
type PointSets = (Vec<Vec<f64>>, Vec<Vec<f64>>, usize);

/// Simulated scans and truth, as Python tuples.
type Simulated<'py> = (Vec<Bound<'py, PyAny>>, Vec<Bound<'py, PyAny>>);

/// Two point sets as rows of the same dimension.
fn point_sets(x: &Bound<'_, PyAny>, y: &Bound<'_, PyAny>) -> PyResult<PointSets> {
    let dim = |a: &Bound<'_, PyAny>| -> Option<usize> {
        a.extract::<numpy::PyReadonlyArray2<'_, f64>>()
            .ok()
            .map(|v| v.shape()[1])
    };
    let d = dim(x).or_else(|| dim(y)).ok_or_else(|| {
        bad_arg(
            "x",
            "give the point sets as 2-D float64 arrays of shape (n, d)",
        )
    })?;
    Ok((rows("x", x, d)?, rows("y", y, d)?, d))
}

/// A part of a metric's result: a distance or a count.
enum Part {
    Distance(f64),
    Count(usize),
}

/// A multi-target metric of two point sets: its distance (the first part), or with `parts` the
/// dict of the `(name, part)` pairs that `parts_of` gives of its result.
fn point_metric<'py, R: Send>(
    py: Python<'py>,
    (x, y): (&Bound<'py, PyAny>, &Bound<'py, PyAny>),
    parts: bool,
    metric: impl FnOnce(&[Vec<f64>], &[Vec<f64>], &[usize]) -> rfs::Result<R> + Send,
    parts_of: impl FnOnce(&R) -> Vec<(&'static str, Part)>,
) -> PyResult<Bound<'py, PyAny>> {
    let (x, y, d) = point_sets(x, y)?;
    let idx: Vec<usize> = (0..d).collect();
    let r = py.detach(|| metric(&x, &y, &idx)).map_err(to_py)?;
    let parts_list = parts_of(&r);
    let value = |p: &Part| -> PyResult<Bound<'py, PyAny>> {
        Ok(match *p {
            Part::Distance(v) => v.into_pyobject(py)?.into_any(),
            Part::Count(n) => n.into_pyobject(py)?.into_any(),
        })
    };
    if !parts {
        return value(&parts_list[0].1);
    }
    let out = PyDict::new(py);
    for (name, p) in &parts_list {
        out.set_item(*name, value(p)?)?;
    }
    Ok(out.into_any())
}

/// OSPA distance of order `p` with cut-off `c` between the point sets `x` `(n, d)` and `y`
/// `(m, d)`. With `parts`, a dict of the distance and its localisation and cardinality parts.
#[pyfunction]
#[pyo3(signature = (x, y, c, p = 1.0, parts = false))]
pub fn ospa<'py>(
    py: Python<'py>,
    x: &Bound<'py, PyAny>,
    y: &Bound<'py, PyAny>,
    c: f64,
    p: f64,
    parts: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let metric =
        |x: &[Vec<f64>], y: &[Vec<f64>], idx: &[usize]| rfs::metrics::ospa(x, y, idx, c, p);
    point_metric(py, (x, y), parts, metric, |o| {
        vec![
            ("distance", Part::Distance(o.distance)),
            ("localisation", Part::Distance(o.localisation)),
            ("cardinality", Part::Distance(o.cardinality)),
        ]
    })
}

/// GOSPA (alpha = 2) of order `p` with cut-off `c` between the truth `x` and the estimates `y`.
/// With `parts`, a dict of the distance, localisation, missed and false targets.
#[pyfunction]
#[pyo3(signature = (x, y, c, p = 1.0, parts = false))]
pub fn gospa<'py>(
    py: Python<'py>,
    x: &Bound<'py, PyAny>,
    y: &Bound<'py, PyAny>,
    c: f64,
    p: f64,
    parts: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let metric =
        |x: &[Vec<f64>], y: &[Vec<f64>], idx: &[usize]| rfs::metrics::gospa(x, y, idx, c, p);
    point_metric(py, (x, y), parts, metric, |o| {
        vec![
            ("distance", Part::Distance(o.distance)),
            ("localisation", Part::Distance(o.localisation)),
            ("missed", Part::Count(o.missed)),
            ("false_targets", Part::Count(o.false_targets)),
        ]
    })
}

/// Set by a Ctrl-C that arrived during [`run`]: rfs's solvers and the loop ask it.
static INTERRUPTED: AtomicBool = AtomicBool::new(false);

fn interrupted() -> bool {
    INTERRUPTED.load(Ordering::Relaxed)
}

/// JSON as Python objects.
fn from_json<'py>(py: Python<'py>, v: &serde_json::Value) -> PyResult<Bound<'py, PyAny>> {
    py.import("json")?.call_method1("loads", (v.to_string(),))
}

/// Runs a scenario (a path or a dict) in this process into the run directory `out`, exactly as
/// `supervisor run --in-process`; returns its summary. Ctrl-C stops it within a tick (no run
/// directory is written) and raises `KeyboardInterrupt`.
#[pyfunction]
#[pyo3(signature = (scenario_or_path, out, overrides = Vec::new()))]
pub fn run<'py>(
    py: Python<'py>,
    scenario_or_path: &Bound<'py, PyAny>,
    out: PathBuf,
    overrides: Vec<String>,
) -> PyResult<Bound<'py, PyAny>> {
    let s = scenario(scenario_or_path, &overrides)?;
    s.require_swarm().map_err(to_py)?;
    s.require_control().map_err(to_py)?;
    rfs::run::output_dir::check_run_output(&s, &out).map_err(to_py)?;
    rfs::stop::set_check(interrupted);
    INTERRUPTED.store(false, Ordering::Relaxed);
    rfs::stop::reset();
    let worker = std::thread::spawn(move || {
        let stop = || interrupted().then(|| "rfs.run: interrupted (Ctrl-C)".to_string());
        rfs::run::closed_loop::run_in_process_until(&s, &out, &mut |_, _| {}, &stop)
    });
    // Wait without the GIL; every 50 ms, with it, ask Python whether a signal arrived.
    while !worker.is_finished() {
        py.detach(|| {
            for _ in 0..25 {
                if worker.is_finished() {
                    break;
                }
                std::thread::sleep(Duration::from_millis(2));
            }
        });
        if let Err(e) = py.check_signals() {
            INTERRUPTED.store(true, Ordering::Relaxed);
            let _ = py.detach(|| worker.join());
            INTERRUPTED.store(false, Ordering::Relaxed);
            rfs::stop::reset();
            return Err(e);
        }
    }
    let outcome = worker
        .join()
        .map_err(|_| RfsError::new_err("rfs.run: the run failed with an internal error (a panic)"))?
        .map_err(to_py)?;
    from_json(py, &outcome.summary)
}

/// Simulates a scenario's scans and truth (as `supervisor scans`): a list of `(k, t, z)` and a
/// list of `(k, t, x, ids)`, `z` `(m, nz)` and `x` `(n, nx)` arrays.
#[pyfunction]
#[pyo3(signature = (scenario_or_path, overrides = Vec::new()))]
pub fn simulate<'py>(
    py: Python<'py>,
    scenario_or_path: &Bound<'py, PyAny>,
    overrides: Vec<String>,
) -> PyResult<Simulated<'py>> {
    let s = scenario(scenario_or_path, &overrides)?;
    s.require_swarm().map_err(to_py)?;
    let nz = s.model.position_indices.len();
    let nx = s.model.nx();
    let (scans, truth) = py
        .detach(|| rfs::run::tracking::simulate_scans(&s))
        .map_err(to_py)?;
    let mut zs = Vec::with_capacity(scans.len());
    for sc in &scans {
        zs.push(
            (sc.k, sc.t, array2(py, &sc.z, nz))
                .into_pyobject(py)?
                .into_any(),
        );
    }
    let mut xs = Vec::with_capacity(truth.len());
    for tf in &truth {
        xs.push(
            (tf.k, tf.t, array2(py, &tf.x, nx), tf.id.clone())
                .into_pyobject(py)?
                .into_any(),
        );
    }
    Ok((zs, xs))
}

/// Loads and checks a scenario (a path or a dict); returns its parsed tables as a dict (the
/// form `run` and the filters take), so a dict can be built from a file and changed.
#[pyfunction]
#[pyo3(signature = (scenario_or_path, overrides = Vec::new()))]
pub fn check_scenario<'py>(
    py: Python<'py>,
    scenario_or_path: &Bound<'py, PyAny>,
    overrides: Vec<String>,
) -> PyResult<Bound<'py, PyAny>> {
    let s = scenario(scenario_or_path, &overrides)?;
    let v = serde_json::to_value(&s.spec).map_err(|e| bad_arg("scenario", e))?;
    from_json(py, &v)
}
