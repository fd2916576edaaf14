//! Locks that outlive a panicking holder.

use std::sync::{Mutex, MutexGuard};

/// Locks a mutex whose data stays consistent even if a holder panicked (the store, whose
/// writes are transactions; the registry, whose updates are single assignments): the poison is
/// cleared, so one failed request never closes it to every client.
pub fn relock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|poisoned| {
        m.clear_poison();
        poisoned.into_inner()
    })
}
