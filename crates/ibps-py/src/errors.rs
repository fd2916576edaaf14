//! Rust errors as Python exceptions.

use std::path::Path;

use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;

/// An `OSError` built like Python's own, `OSError(errno, strerror, filename)`, which Python turns
/// into the matching subclass (`FileNotFoundError` for ENOENT, `PermissionError`, ...).
pub(crate) fn os_error(e: &std::io::Error, file: &str) -> PyErr {
    let text = e.to_string();
    match e.raw_os_error() {
        Some(errno) => {
            // Rust appends " (os error N)"; Python prints the number itself.
            let suffix = format!(" (os error {errno})");
            let strerror = text.strip_suffix(&suffix).unwrap_or(&text).to_string();
            PyOSError::new_err((errno, strerror, file.to_string()))
        }
        None => PyOSError::new_err(format!("{file}: {text}")),
    }
}

/// A core error as a Python exception: `OSError` for I/O, otherwise `ValueError` with the
/// message the CLI prints.
pub(crate) fn core_error(e: ibps::Error) -> PyErr {
    match &e {
        ibps::Error::File { file, source } => match &**source {
            ibps::Error::Io(io) => os_error(io, file),
            _ => PyValueError::new_err(e.to_string()),
        },
        ibps::Error::Io(io) => os_error(io, ""),
        _ => PyValueError::new_err(e.to_string()),
    }
}

/// A lab (anyhow) error: `OSError` when an I/O error is at its root, else `ValueError` with the
/// whole chain, as the CLI prints it on one line.
pub(crate) fn lab_error(e: anyhow::Error, file: &Path) -> PyErr {
    let io = e
        .chain()
        .find_map(|c| c.downcast_ref::<std::io::Error>())
        .map(|io| os_error(io, &file.display().to_string()));
    io.unwrap_or_else(|| PyValueError::new_err(format!("{e:#}")))
}

pub(crate) fn value_error(message: impl Into<String>) -> PyErr {
    PyValueError::new_err(message.into())
}
