//! Long native calls: run off the interpreter's thread, with the GIL released, signals checked
//! and panics caught.
//!
//! [`call`] runs the work on a fresh thread and waits for it in slices of [`POLL`], checking
//! Python's signal handlers between slices (`PyErr_CheckSignals`, which runs them on the main
//! thread). When a handler raises (Ctrl-C: `KeyboardInterrupt`), the call raises it at once and
//! sets the work's [`Cancel`] flag. Work that polls the flag (a simulated session checks it
//! after every interaction, a batch of runs before each run) stops there; work that cannot poll
//! (one `ask` or `tell`) finishes in the background on its own copy of the data and its result
//! is dropped, so the objects the caller sees are unchanged.
//!
//! A panic of the native code never reaches Python as `PanicException`: it becomes
//! `ibps.InternalError` (a `ValueError`) with the panic's message.

use std::any::Any;
use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::Duration;

use pyo3::prelude::*;

use crate::errors::Failure;

/// How often a waiting call checks for signals.
const POLL: Duration = Duration::from_millis(20);

/// A cancellation flag, set when the caller was interrupted.
#[derive(Clone, Default)]
pub(crate) struct Cancel(Arc<AtomicBool>);

/// The payload of the unwinding that [`Cancel::check`] starts.
struct Cancelled;

impl Cancel {
    /// Whether the call was cancelled.
    pub(crate) fn is_set(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }

    /// Unwinds out of the work when the call was cancelled (without the panic hook's message:
    /// `resume_unwind`); [`call`] turns that into [`Failure::Cancelled`]. For callbacks handed to
    /// code that cannot return an error (the lab's per-interaction callback).
    pub(crate) fn check(&self) {
        if self.is_set() {
            resume_unwind(Box::new(Cancelled));
        }
    }

    fn set(&self) {
        self.0.store(true, Ordering::Relaxed);
    }
}

/// A panic's message.
fn panic_message(payload: &(dyn Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "a panic without a message".to_string()
    }
}

/// Runs `f`, turning a panic into [`Failure::Panic`] and a cancellation into
/// [`Failure::Cancelled`].
pub(crate) fn caught<T>(f: impl FnOnce() -> Result<T, Failure>) -> Result<T, Failure> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(payload) if payload.is::<Cancelled>() => Err(Failure::Cancelled),
        Err(payload) => Err(Failure::Panic(panic_message(&*payload))),
    }
}

/// Runs a short native computation on this thread with panics caught.
pub(crate) fn quick<T>(f: impl FnOnce() -> Result<T, Failure>) -> PyResult<T> {
    caught(f).map_err(Failure::into_py)
}

/// Runs `work` on its own thread with the GIL released, raising the exception of a signal
/// handler (Ctrl-C: `KeyboardInterrupt`) within [`POLL`] of the signal, and a panic as
/// `ibps.InternalError`. `work` owns its data (`'static`), so that an interrupted call can
/// return while the work finishes.
pub(crate) fn call<T, F>(py: Python<'_>, work: F) -> PyResult<T>
where
    T: Send + 'static,
    F: FnOnce(&Cancel) -> Result<T, Failure> + Send + 'static,
{
    let cancel = Cancel::default();
    let (tx, rx) = mpsc::sync_channel(1);
    let flag = cancel.clone();
    std::thread::Builder::new()
        .name("ibps-native".into())
        .spawn(move || {
            let r = caught(|| work(&flag));
            // The caller may have gone (interrupted): nobody to tell.
            let _ = tx.send(r);
        })
        .map_err(|e| {
            Failure::Raise(
                crate::errors::Kind::Internal,
                format!("cannot start a thread: {e}"),
            )
            .into_py()
        })?;
    let mut rx = rx;
    loop {
        // The receiver goes into the GIL-free closure and back (it is not `Sync`).
        let (r, back) = py.detach(move || (rx.recv_timeout(POLL), rx));
        rx = back;
        match r {
            Ok(r) => return r.map_err(Failure::into_py),
            Err(mpsc::RecvTimeoutError::Timeout) => {
                if let Err(e) = py.check_signals() {
                    cancel.set();
                    return Err(e);
                }
            }
            Err(mpsc::RecvTimeoutError::Disconnected) => {
                return Err(Failure::Panic("the worker thread vanished".into()).into_py());
            }
        }
    }
}

/// Waits for `lock` with the GIL released, checking signals meanwhile (another thread may hold
/// it for a long call).
pub(crate) fn lock<'a, T>(
    py: Python<'_>,
    lock: &'a std::sync::Mutex<T>,
) -> PyResult<std::sync::MutexGuard<'a, T>> {
    loop {
        match lock.try_lock() {
            Ok(g) => return Ok(g),
            // Work runs on copies, so a panic cannot leave the data half-changed.
            Err(std::sync::TryLockError::Poisoned(p)) => return Ok(p.into_inner()),
            Err(std::sync::TryLockError::WouldBlock) => {
                py.detach(|| std::thread::sleep(Duration::from_millis(2)));
                py.check_signals()?;
            }
        }
    }
}
