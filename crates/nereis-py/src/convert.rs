//! Python objects to the library's serde types and back, through `serde_json` values, with
//! errors that name the key.

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use serde::Serialize;
use serde::de::DeserializeOwned;

/// A `ValueError` carrying `e`'s message.
pub fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// A JSON value into `T`; a failure names the dotted key (`gait.amplitude_deg: ...`) and is
/// prefixed with `what` (the file name or `"scenario"`).
pub fn from_value<T: DeserializeOwned>(value: serde_json::Value, what: &str) -> PyResult<T> {
    serde_path_to_error::deserialize(value).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        if path == "." || path.is_empty() {
            value_error(format!("{what}: {inner}"))
        } else {
            value_error(format!("{what}: key {path}: {inner}"))
        }
    })
}

/// A Python object (dict, list, numbers, strings) into `T`, as [`from_value`].
pub fn from_py<T: DeserializeOwned>(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<T> {
    let value: serde_json::Value = pythonize::depythonize(obj).map_err(|e| {
        value_error(format!(
            "{what}: expected dicts, lists, numbers, strings and booleans: {e}"
        ))
    })?;
    from_value(value, what)
}

/// A serde value as Python objects (dicts, lists, floats, ...).
pub fn to_py<'py, T: Serialize>(py: Python<'py>, value: &T) -> PyResult<Bound<'py, PyAny>> {
    pythonize::pythonize(py, value).map_err(value_error)
}
