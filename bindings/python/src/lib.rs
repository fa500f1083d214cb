//! The `rfs` Python package's native module, `rfs._native`: a thin pyo3 layer over `rfs` (no
//! algorithm here). The pure-Python part (`python/rfs/__init__.py`) builds the scenario tables and
//! reads run directories; every number comes from `rfs`.

mod calls;
mod convert;
mod filter;
mod mixture;

use pyo3::prelude::*;

pyo3::create_exception!(
    _native,
    RfsError,
    pyo3::exceptions::PyValueError,
    "An error of rfs: a bad scenario, argument or file, with the message the command line gives."
);

/// An `rfs` error as the Python exception [`RfsError`], with the CLI's message; a stop (Ctrl-C)
/// as `KeyboardInterrupt`.
pub(crate) fn to_py(e: rfs::error::RfsError) -> PyErr {
    match e {
        rfs::error::RfsError::Stopped { what } => {
            pyo3::exceptions::PyKeyboardInterrupt::new_err(format!("{what}: stopped"))
        }
        e => RfsError::new_err(e.to_string()),
    }
}

/// An argument error naming the argument.
pub(crate) fn bad_arg(name: &str, problem: impl std::fmt::Display) -> PyErr {
    RfsError::new_err(format!("{name}: {problem}"))
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("RfsError", m.py().get_type::<RfsError>())?;
    m.add_class::<mixture::Mixture>()?;
    m.add_class::<filter::Filter>()?;
    m.add_class::<calls::Distance>()?;
    m.add_function(wrap_pyfunction!(calls::distance, m)?)?;
    m.add_function(wrap_pyfunction!(calls::ospa, m)?)?;
    m.add_function(wrap_pyfunction!(calls::gospa, m)?)?;
    m.add_function(wrap_pyfunction!(calls::run, m)?)?;
    m.add_function(wrap_pyfunction!(calls::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(calls::check_scenario, m)?)?;
    Ok(())
}
