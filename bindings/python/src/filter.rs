//! `rfs._native.Filter`: a scenario's GM-PHD or labeled filter, stepped one scan at a time
//! (`rfs::run::tracking::Tracker`, the filter `supervisor track` runs).

use crate::convert::{rows, scenario};
use crate::mixture::{Mixture, array2, to_py_mixture};
use crate::{bad_arg, to_py};
use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pyo3::prelude::*;
use rfs::phd::io::{EstimateFrame, Scan};
use rfs::run::tracking::{Tracker, gap_steps};

/// A scenario's filter (its `[model]`, `[sensor]` and `[filter]`), stepped one scan at a time.
#[pyclass(module = "rfs")]
pub struct Filter {
    tracker: Tracker,
    /// The scenario's step, s.
    dt: f64,
    /// The next scan's step index and time.
    k: u64,
    t: f64,
    last: Option<EstimateFrame>,
}

#[pymethods]
impl Filter {
    /// The filter of a scenario: a path or a dict of its tables, with `key=value` overrides.
    #[new]
    #[pyo3(signature = (scenario_or_path, overrides = Vec::new()))]
    fn new(scenario_or_path: &Bound<'_, PyAny>, overrides: Vec<String>) -> PyResult<Self> {
        let s = scenario(scenario_or_path, &overrides)?;
        let tracker = Tracker::new(&s).map_err(to_py)?;
        Ok(Self {
            tracker,
            dt: s.spec.dt,
            k: 0,
            t: 0.0,
            last: None,
        })
    }

    /// One scan `z` (shape `(m, nz)`, or empty), `dt` seconds after the previous one (default
    /// the scenario's `dt`; a whole number of its steps). Returns the estimates, `(n, nx)`. On
    /// error the filter is unchanged.
    #[pyo3(signature = (z, dt = None))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        z: &Bound<'py, PyAny>,
        dt: Option<f64>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let z = rows("z", z, self.tracker.nz())?;
        let steps = match dt {
            None => 1,
            Some(dt) if !dt.is_finite() => {
                return Err(bad_arg("dt", format!("{dt} is not finite")));
            }
            Some(dt) => gap_steps(0.0, dt, self.k, self.dt).map_err(|p| bad_arg("dt", p))?,
        };
        let t = self.t + steps as f64 * self.dt;
        let scan = Scan { k: self.k, t, z };
        let tracker = &mut self.tracker;
        let frame = py.detach(|| tracker.step(steps, &scan)).map_err(to_py)?;
        self.k += 1;
        self.t = t;
        let out = array2(py, &frame.x, self.tracker.model().nx());
        self.last = Some(frame);
        Ok(out)
    }

    /// The last step's estimates, `(n, nx)` (empty before the first step).
    fn estimates<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let x = self.last.as_ref().map_or(&[][..], |f| &f.x[..]);
        array2(py, x, self.tracker.model().nx())
    }

    /// The labeled filter: the last step's track labels `(n, 2)` (`[birth step, index]`), aligned
    /// with the estimates; `None` for the GM-PHD.
    fn labels<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray2<u64>>> {
        let labels = self.last.as_ref()?.label.as_ref()?;
        let flat: Vec<u64> = labels.iter().flatten().copied().collect();
        Some(
            PyArray1::from_vec(py, flat)
                .reshape([labels.len(), 2])
                .expect("two per label"),
        )
    }

    /// The labeled filter: the last step's existence probability of each estimate; `None` for
    /// the GM-PHD.
    fn existence<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        let r = self.last.as_ref()?.r.as_ref()?;
        Some(PyArray1::from_vec(py, r.clone()))
    }

    /// The expected number of targets.
    fn cardinality(&self) -> f64 {
        self.tracker.expected_cardinality()
    }

    /// The posterior intensity as a mixture (its arrays are read-only views of one copy).
    fn components<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, Mixture>> {
        to_py_mixture(py, self.tracker.intensity().into_owned())
    }

    /// Whether this is the labeled filter.
    #[getter]
    fn labeled(&self) -> bool {
        self.tracker.is_labeled()
    }

    /// Steps taken.
    #[getter]
    fn steps(&self) -> u64 {
        self.k
    }

    /// The state dimension.
    #[getter]
    fn nx(&self) -> usize {
        self.tracker.model().nx()
    }

    /// The measurement dimension.
    #[getter]
    fn nz(&self) -> usize {
        self.tracker.nz()
    }
}
