//! `rfs.Mixture`: a Gaussian mixture (weights `(J,)`, means `(J, d)`, covariances `(J, d, d)`)
//! whose arrays are read-only numpy views of its own memory, never copies.

use crate::{bad_arg, to_py};
use numpy::ndarray::{ArrayView, Ix1, Ix2, Ix3};
use numpy::{
    PyArray1, PyArray2, PyArray3, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2,
    PyReadonlyArray3,
};
use pyo3::prelude::*;

/// A Gaussian mixture intensity: its integral (the sum of the weights) is the expected number of
/// targets. Immutable: the arrays it gives are read-only views of its own memory.
#[pyclass(module = "rfs", frozen)]
pub struct Mixture {
    pub(crate) inner: rfs::mixture::Mixture,
}

/// A read-only numpy view of `data` (owned by `owner`) with the given shape.
fn view<'py, D: numpy::ndarray::Dimension, A: numpy::Element>(
    owner: &Bound<'py, Mixture>,
    shape: D,
    data: &[A],
) -> PyResult<Bound<'py, PyAny>> {
    let v = ArrayView::from_shape(shape, data).map_err(|e| bad_arg("mixture", e))?;
    // SAFETY: the mixture is frozen (never mutated or reallocated) and `owner`, the array's base,
    // keeps it alive as long as the view.
    let arr = unsafe { numpy::PyArray::borrow_from_array(&v, owner.clone().into_any()) };
    arr.call_method1("setflags", (false,))?;
    Ok(arr.into_any())
}

#[pymethods]
impl Mixture {
    /// A mixture from its weights `(J,)`, means `(J, d)` and covariances `(J, d, d)` (each
    /// symmetric positive definite; checked by Cholesky).
    #[new]
    fn new(
        weights: PyReadonlyArray1<'_, f64>,
        means: PyReadonlyArray2<'_, f64>,
        covs: PyReadonlyArray3<'_, f64>,
    ) -> PyResult<Self> {
        let (w, m, p) = (weights.as_array(), means.as_array(), covs.as_array());
        let (j, d) = m.dim();
        if w.len() != j {
            return Err(bad_arg(
                "weights",
                format!("has {} entries, means has {j} rows", w.len()),
            ));
        }
        if p.dim() != (j, d, d) {
            return Err(bad_arg(
                "covs",
                format!("has shape {:?}: expected ({j}, {d}, {d})", p.shape()),
            ));
        }
        let (w, m, p): (Vec<f64>, Vec<f64>, Vec<f64>) = (
            w.iter().copied().collect(),
            m.iter().copied().collect(),
            p.iter().copied().collect(),
        );
        let inner = rfs::mixture::Mixture::from_components(d, &w, &m, &p).map_err(to_py)?;
        Ok(Self { inner })
    }

    /// The component weights, shape `(J,)` (a read-only view).
    #[getter]
    fn weights<'py>(this: &Bound<'py, Self>) -> PyResult<Bound<'py, PyAny>> {
        let m = &this.get().inner;
        view(this, Ix1(m.len()), m.weights())
    }

    /// The component means, shape `(J, d)` (a read-only view).
    #[getter]
    fn means<'py>(this: &Bound<'py, Self>) -> PyResult<Bound<'py, PyAny>> {
        let m = &this.get().inner;
        view(this, Ix2(m.len(), m.dim()), m.means())
    }

    /// The component covariances, shape `(J, d, d)` (a read-only view).
    #[getter]
    fn covs<'py>(this: &Bound<'py, Self>) -> PyResult<Bound<'py, PyAny>> {
        let m = &this.get().inner;
        view(this, Ix3(m.len(), m.dim(), m.dim()), m.covs())
    }

    /// The state dimension `d`.
    #[getter]
    fn dim(&self) -> usize {
        self.inner.dim()
    }

    /// The sum of the weights: the expected number of targets.
    fn total_weight(&self) -> f64 {
        self.inner.total_weight()
    }

    /// The intensity at the point `x` (shape `(d,)`), evaluated in log space.
    fn intensity(&self, x: PyReadonlyArray1<'_, f64>) -> PyResult<f64> {
        let x: Vec<f64> = x.as_array().iter().copied().collect();
        self.inner.intensity(&x).map_err(to_py)
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    fn __repr__(&self) -> String {
        format!(
            "Mixture({} components, dim {}, total weight {})",
            self.inner.len(),
            self.inner.dim(),
            self.inner.total_weight()
        )
    }
}

/// A new mixture object holding `m`.
pub fn to_py_mixture(py: Python<'_>, m: rfs::mixture::Mixture) -> PyResult<Bound<'_, Mixture>> {
    Bound::new(py, Mixture { inner: m })
}

/// Rows as a `(n, cols)` float64 array (a copy: small, per step).
pub fn array2<'py>(py: Python<'py>, rows: &[Vec<f64>], cols: usize) -> Bound<'py, PyArray2<f64>> {
    let flat: Vec<f64> = rows.iter().flatten().copied().collect();
    PyArray1::from_vec(py, flat)
        .reshape([rows.len(), cols])
        .expect("rows of equal length")
}

/// Stacked `(n, d, d)` matrices as a float64 array.
pub fn array3<'py>(
    py: Python<'py>,
    flat: Vec<f64>,
    n: usize,
    d: usize,
) -> Bound<'py, PyArray3<f64>> {
    PyArray1::from_vec(py, flat)
        .reshape([n, d, d])
        .expect("n d d values")
}
