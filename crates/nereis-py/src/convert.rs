//! Python objects to the library's serde types (read directly) and back, with
//! errors that name the key.

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use serde::Serialize;
use serde::de::DeserializeOwned;

/// A `ValueError` carrying `e`'s message.
pub fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// `T` from `de`; a failure names the dotted key (`gait.amplitude_deg: ...`) and is prefixed
/// with `what` (the file name or `"scenario"`).
fn deserialize<'de, D, T>(de: D, what: &str) -> PyResult<T>
where
    D: serde::Deserializer<'de>,
    T: DeserializeOwned,
{
    serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        if path == "." || path.is_empty() {
            value_error(format!("{what}: {inner}"))
        } else {
            value_error(format!("{what}: key {path}: {inner}"))
        }
    })
}

/// A JSON value into `T`, as [`from_py`].
pub fn from_value<T: DeserializeOwned>(value: serde_json::Value, what: &str) -> PyResult<T> {
    deserialize(value, what)
}

/// A Python object (dict, list, numbers, strings) into `T`, read directly from the Python
/// objects (not through a `serde_json` value, which has no NaN or infinity and would read them
/// as missing keys): a non-finite number reaches `T` as it is and its validation refuses it, as
/// the command refuses `nan` and `inf` in a TOML file. A failure names the dotted key
/// (`gait.amplitude_deg: ...`) and is prefixed with `what` (`"scenario"`, ...).
pub fn from_py<T: DeserializeOwned>(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<T> {
    deserialize(&mut pythonize::Depythonizer::from_object(obj), what)
}

/// A serde value as Python objects (dicts, lists, floats, ...).
pub fn to_py<'py, T: Serialize>(py: Python<'py>, value: &T) -> PyResult<Bound<'py, PyAny>> {
    pythonize::pythonize(py, value).map_err(value_error)
}
