//! # ibps-py — the engine as a native Python module
//!
//! This crate is the extension module `ibps._ibps` of the Python package `ibps` (built by maturin
//! from `python/pyproject.toml`; the package re-exports everything here). It is a thin layer:
//!
//! - `Mdp` (module `mdp`) wraps [`ibps::Mdp`]: `ibps-mdp/1` files, numpy arrays, the paper's
//!   grid world, conversion from gymnasium's toy-text environments (in Python,
//!   `ibps/_gymnasium.py`), sampling.
//! - `Learner` (module `learner`) wraps [`ibps::Learner`]: `ask` / `features` / `tell`, the
//!   answer, `undo`, `history` and `replay`, pickling. Every learner setting is a keyword named
//!   after the field of [`ibps::Settings`]; the conversion is generic over the settings' serde
//!   form, so a new setting needs no change here.
//! - `run` runs simulated sessions with the lab's own per-run code
//!   ([`ibps_lab::sweep::run_one`], the seeds of `ibps run`) and returns the rows of the JSON Lines
//!   records as Python dicts; `read_results` reads a results file.
//!
//! Long calls run off the interpreter's thread with the GIL released, and Ctrl-C interrupts them
//! (`native`). Errors become Python exceptions (`errors`): I/O errors `OSError` (a missing file
//! `FileNotFoundError`, with the file named); invalid models, arrays, settings or calls the
//! package's own exceptions (`ibps.errors`, subclasses of `ValueError`) with the core's message
//! (the one the CLI prints); wrong argument types `TypeError`. A panic of the native code is
//! caught at the boundary and raised as `ibps.InternalError` (a `ValueError`), never as pyo3's
//! `PanicException`.
//!
//! The modules: `errors` (Rust errors as Python exceptions), `conversions` (Python values to the
//! core's and back, the settings keywords, the limits on sizes), `native` (long calls: threads,
//! signals, panics), and the API: `mdp`, `learner` and `run`.

use pyo3::prelude::*;

mod conversions;
mod errors;
mod learner;
mod mdp;
mod native;
mod pool;
mod run;

use conversions::UNIFORM_RANDOM;

/// Panics with `message` inside a native call (on a worker thread with `worker`, else on the
/// caller's): the tests' way to check that a panic becomes `ibps.InternalError`. Not API.
#[pyfunction]
#[pyo3(signature = (message, worker = true))]
fn _panic(py: Python<'_>, message: String, worker: bool) -> PyResult<()> {
    if worker {
        native::call(py, move |_| -> Result<(), errors::Failure> {
            panic!("{message}")
        })
    } else {
        native::quick(|| -> Result<(), errors::Failure> { panic!("{message}") })
    }
}

/// The native part of the `ibps` package.
#[pymodule]
fn _ibps(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<mdp::Mdp>()?;
    m.add_class::<learner::Learner>()?;
    m.add_class::<pool::Pool>()?;
    m.add_function(wrap_pyfunction!(run::run, m)?)?;
    m.add_function(wrap_pyfunction!(run::read_results, m)?)?;
    m.add_function(wrap_pyfunction!(mdp::gridworld_utility, m)?)?;
    m.add_function(wrap_pyfunction!(run::lemma1_constant, m)?)?;
    m.add_function(wrap_pyfunction!(_panic, m)?)?;
    m.add("UNIFORM_RANDOM", UNIFORM_RANDOM)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
