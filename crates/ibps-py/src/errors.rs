//! Rust errors as Python exceptions, and the failures of work done off the interpreter's thread.
//!
//! The exception classes live in `ibps/errors.py` (each a subclass of `ibps.Error` and of
//! `ValueError`, so that existing `except ValueError` clauses still catch them); this module
//! raises them by [`Kind`]. I/O errors are Python's own `OSError` subclasses.

use pyo3::exceptions::{PyOSError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::PyType;

/// The classes of `ibps.errors`, looked up once.
static CLASSES: PyOnceLock<Py<PyModule>> = PyOnceLock::new();

/// Which of the package's exceptions to raise.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Kind {
    /// `ibps.InvalidInputError`: a bad model, document, array or argument.
    Invalid,
    /// `ibps.SettingsError`: a setting out of its range.
    Settings,
    /// `ibps.InconsistentError`: judgments no utility explains.
    Inconsistent,
    /// `ibps.OutOfTurnError`: a call out of turn.
    OutOfTurn,
    /// `ibps.InternalError`: a panic of the native code, caught at the boundary.
    Internal,
}

impl Kind {
    fn class_name(self) -> &'static str {
        match self {
            Kind::Invalid => "InvalidInputError",
            Kind::Settings => "SettingsError",
            Kind::Inconsistent => "InconsistentError",
            Kind::OutOfTurn => "OutOfTurnError",
            Kind::Internal => "InternalError",
        }
    }
}

/// The exception of `kind` with `message` (a plain `ValueError` should `ibps.errors` be missing).
pub(crate) fn error(kind: Kind, message: impl Into<String>) -> PyErr {
    let message = message.into();
    Python::attach(|py| {
        let class = CLASSES
            .get_or_try_init(py, || py.import("ibps.errors").map(Bound::unbind))
            .and_then(|m| m.bind(py).getattr(kind.class_name()))
            .and_then(|c| c.cast_into::<PyType>().map_err(PyErr::from));
        match class {
            Ok(c) => PyErr::from_type(c, message),
            Err(_) => PyValueError::new_err(message),
        }
    })
}

/// An `ibps.InvalidInputError` (a `ValueError`).
pub(crate) fn value_error(message: impl Into<String>) -> PyErr {
    error(Kind::Invalid, message)
}

/// A `TypeError`.
pub(crate) fn type_error(message: impl Into<String>) -> PyErr {
    PyTypeError::new_err(message.into())
}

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

/// A core error as a Python exception: `OSError` for I/O, otherwise the `ibps` exception of its
/// kind with the message the CLI prints.
pub(crate) fn core_error(e: ibps::Error) -> PyErr {
    use ibps::Error as E;
    match &e {
        E::File { file, source } => match &**source {
            E::Io(io) => os_error(io, file),
            _ => error(Kind::Invalid, e.to_string()),
        },
        E::Io(io) => os_error(io, ""),
        E::Config { .. } => error(Kind::Settings, e.to_string()),
        E::Inconsistent { .. } => error(Kind::Inconsistent, e.to_string()),
        E::OutOfTurn(_) => error(Kind::OutOfTurn, e.to_string()),
        _ => error(Kind::Invalid, e.to_string()),
    }
}

/// Why work run off the interpreter's thread ([`crate::native`]) did not return a value. Plain
/// Rust data, so that it crosses threads; [`Failure::into_py`] makes the exception.
#[derive(Debug)]
pub(crate) enum Failure {
    /// A core error.
    Core(ibps::Error),
    /// A lab error (its whole chain becomes the message, as the CLI prints it).
    Lab(anyhow::Error),
    /// An exception of the package, with its message.
    Raise(Kind, String),
    /// The call was cancelled (Ctrl-C); the caller already raised the signal's exception.
    Cancelled,
    /// The native code panicked; the panic's message.
    Panic(String),
}

impl From<ibps::Error> for Failure {
    fn from(e: ibps::Error) -> Self {
        Failure::Core(e)
    }
}

impl From<anyhow::Error> for Failure {
    fn from(e: anyhow::Error) -> Self {
        Failure::Lab(e)
    }
}

impl Failure {
    /// The Python exception.
    pub(crate) fn into_py(self) -> PyErr {
        match self {
            Failure::Core(e) => core_error(e),
            Failure::Lab(e) => lab_error(e),
            Failure::Raise(kind, message) => error(kind, message),
            Failure::Cancelled => {
                pyo3::exceptions::PyKeyboardInterrupt::new_err("the call was cancelled")
            }
            Failure::Panic(message) => error(
                Kind::Internal,
                format!("internal error in the native engine: {message}"),
            ),
        }
    }
}

/// A lab error: a core error at its root keeps its kind (with the lab's context in front),
/// anything else is an `ibps.InvalidInputError` with the whole chain.
fn lab_error(e: anyhow::Error) -> PyErr {
    let kind = match e.root_cause().downcast_ref::<ibps::Error>() {
        Some(ibps::Error::Config { .. }) => Kind::Settings,
        Some(ibps::Error::Inconsistent { .. }) => Kind::Inconsistent,
        Some(ibps::Error::OutOfTurn(_)) => Kind::OutOfTurn,
        _ => Kind::Invalid,
    };
    error(kind, format!("{e:#}"))
}
