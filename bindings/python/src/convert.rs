//! Python values in: scenarios (a path or a dict, as a TOML table) and numpy arrays (checked for
//! shape and finite numbers, errors naming the argument).

use crate::{bad_arg, to_py};
use numpy::{PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use rfs::scenario::Scenario;

/// What names a scenario built from a dict in errors.
pub const DICT_FILE: &str = "<scenario dict>";

/// A scenario from a path (`str` or `os.PathLike`) or a dict of the TOML file's tables, with
/// `--set`-style overrides.
pub fn scenario(obj: &Bound<'_, PyAny>, overrides: &[String]) -> PyResult<Scenario> {
    if let Ok(d) = obj.cast::<PyDict>() {
        let table = match to_toml(d.as_any(), "")? {
            toml::Value::Table(t) => t,
            _ => unreachable!("a dict is a table"),
        };
        return Scenario::from_table(DICT_FILE, table, overrides, None).map_err(to_py);
    }
    let path: std::path::PathBuf = obj.extract().map_err(|_| {
        bad_arg(
            "scenario",
            "give the path of a scenario file or a dict of its tables",
        )
    })?;
    Scenario::load(&path, overrides).map_err(to_py)
}

/// A Python value as a TOML value; `key` is its dotted path, for errors.
fn to_toml(v: &Bound<'_, PyAny>, key: &str) -> PyResult<toml::Value> {
    let here = |k: &str| {
        if key.is_empty() {
            k.to_string()
        } else {
            format!("{key}.{k}")
        }
    };
    let bad = |problem: String| {
        bad_arg(
            "scenario",
            format!(
                "{}: {problem}",
                if key.is_empty() { "(top level)" } else { key }
            ),
        )
    };
    if v.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(v.extract()?));
    }
    if v.is_instance_of::<PyInt>() {
        let i: i64 = v
            .extract()
            .map_err(|_| bad("is an integer out of range".into()))?;
        return Ok(toml::Value::Integer(i));
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(v.extract()?));
    }
    if v.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(v.extract()?));
    }
    if let Ok(d) = v.cast::<PyDict>() {
        let mut t = toml::Table::new();
        for (k, x) in d.iter() {
            let k: String = k
                .extract()
                .map_err(|_| bad("has a key that is not a string".into()))?;
            if x.is_none() {
                continue; // None: the key is left out (its default applies).
            }
            let value = to_toml(&x, &here(&k))?;
            t.insert(k, value);
        }
        return Ok(toml::Value::Table(t));
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let mut a = Vec::new();
        for (i, x) in v.try_iter()?.enumerate() {
            a.push(to_toml(&x?, &format!("{key}[{i}]"))?);
        }
        return Ok(toml::Value::Array(a));
    }
    // numpy arrays and scalars: as their nested lists.
    if v.hasattr("tolist")? {
        return to_toml(&v.call_method0("tolist")?, key);
    }
    Err(bad(format!(
        "a {} is not a scenario value (numbers, strings, booleans, lists and dicts are)",
        v.get_type().name()?
    )))
}

/// Rows of a 2-D float64 array with `cols` columns (a `(0,)` array is no rows), checked finite.
pub fn rows(name: &str, a: &Bound<'_, PyAny>, cols: usize) -> PyResult<Vec<Vec<f64>>> {
    if let Ok(v) = a.extract::<PyReadonlyArray1<'_, f64>>()
        && v.len() == 0
    {
        return Ok(Vec::new());
    }
    let arr: PyReadonlyArray2<'_, f64> = a.extract().map_err(|_| {
        bad_arg(
            name,
            format!("must be a 2-D float64 array of shape (n, {cols})"),
        )
    })?;
    let view = arr.as_array();
    if view.ncols() != cols {
        return Err(bad_arg(
            name,
            format!("has shape {:?}: expected (n, {cols})", arr.shape()),
        ));
    }
    let mut out = Vec::with_capacity(view.nrows());
    for (i, row) in view.rows().into_iter().enumerate() {
        if let Some(j) = row.iter().position(|x| !x.is_finite()) {
            return Err(bad_arg(
                name,
                format!(
                    "row {i}, column {j} is {}: every entry must be finite",
                    row[j]
                ),
            ));
        }
        out.push(row.to_vec());
    }
    Ok(out)
}
