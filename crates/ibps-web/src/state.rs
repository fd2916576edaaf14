//! [`AppState`]: the server's shared state, the store and the live sessions, each behind its own
//! lock.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};

use crate::config::Config;
use crate::error::{AppError, AppResult};
use crate::session::{Limits, Session};
use crate::store::Store;

/// A live session behind its own lock.
pub type SharedSession = Arc<Mutex<Session>>;

/// Locks a mutex whose data stays consistent even if a holder panicked (the store, the map of
/// sessions): the poison is cleared, so one failed request never closes it to every client.
fn relock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|poisoned| {
        m.clear_poison();
        poisoned.into_inner()
    })
}

/// Locks a session for work on its learner.
///
/// A request that panicked inside the engine (a bug) left this session's lock poisoned and its
/// learner perhaps half-updated. Its rows are not: a demonstration joins [`Session::demos`] only
/// once it is told and stored, and leaves it only after the store deleted it. So the session is
/// rebuilt from its rows by replaying them with its seed, and swapped in only if that succeeds;
/// until then every request on it fails (with the rebuild's error, or the same panic again) and
/// the poison stays, while every other session and the listing go on.
///
/// # Errors
/// [`AppError::Internal`] if the rebuild fails.
pub fn lock_session(s: &SharedSession) -> AppResult<MutexGuard<'_, Session>> {
    match s.lock() {
        Ok(guard) => Ok(guard),
        Err(poisoned) => {
            let mut guard = poisoned.into_inner();
            let mut fresh = Session::restore(guard.row().clone(), guard.demos().to_vec())?;
            fresh.inject(guard.fault());
            *guard = fresh;
            s.clear_poison();
            Ok(guard)
        }
    }
}

/// Locks a session only to read its stored row and its demonstrations (the secret, the listing,
/// the export), which stay consistent even after a panic in its engine: never fails.
pub fn peek_session(s: &SharedSession) -> MutexGuard<'_, Session> {
    s.lock().unwrap_or_else(PoisonError::into_inner)
}

#[derive(Debug)]
struct Inner {
    store: Mutex<Store>,
    sessions: Mutex<HashMap<String, SharedSession>>,
    config: Config,
}

/// The server's state: the store and the live sessions. Cheap to clone.
#[derive(Debug, Clone)]
pub struct AppState {
    inner: Arc<Inner>,
}

impl AppState {
    /// Opens the state on a store, rebuilding every stored session by replaying its archive.
    ///
    /// # Errors
    /// [`AppError::Internal`] if the store cannot be read or a session does not replay.
    pub fn new(store: Store, config: Config) -> AppResult<Self> {
        let mut sessions = HashMap::new();
        for id in store.session_ids()? {
            let row = store
                .session(&id)?
                .ok_or_else(|| AppError::Internal(format!("session {id} vanished")))?;
            let demos = store.demos(&id)?;
            let mut session = Session::restore(row, demos)?;
            session.inject(config.fault_for(&session.row().name));
            sessions.insert(id, Arc::new(Mutex::new(session)));
        }
        Ok(AppState {
            inner: Arc::new(Inner {
                store: Mutex::new(store),
                sessions: Mutex::new(sessions),
                config,
            }),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &Config {
        &self.inner.config
    }

    /// The limits on sessions.
    pub fn limits(&self) -> Limits {
        self.inner.config.limits
    }

    /// The store, locked. A panic while it was held (SQLite's own state is transactional) does not
    /// close it to everyone else.
    ///
    /// # Errors
    /// None today; the signature leaves room for a store that can fail to lock.
    pub fn store(&self) -> AppResult<MutexGuard<'_, Store>> {
        Ok(relock(&self.inner.store))
    }

    fn map(&self) -> AppResult<MutexGuard<'_, HashMap<String, SharedSession>>> {
        Ok(relock(&self.inner.sessions))
    }

    /// A live session.
    ///
    /// # Errors
    /// [`AppError::NotFound`] for an unknown id.
    pub fn session(&self, id: &str) -> AppResult<SharedSession> {
        self.map()?
            .get(id)
            .cloned()
            .ok_or_else(|| AppError::NotFound(format!("no session `{id}` on this server")))
    }

    /// Every live session.
    ///
    /// # Errors
    /// [`AppError::Internal`] if a lock is poisoned.
    pub fn sessions(&self) -> AppResult<Vec<SharedSession>> {
        Ok(self.map()?.values().cloned().collect())
    }

    /// Stores a new session and makes it live.
    ///
    /// # Errors
    /// [`AppError::Internal`] if the store fails.
    pub fn insert(&self, mut session: Session) -> AppResult<()> {
        session.inject(self.inner.config.fault_for(&session.row().name));
        self.store()?.insert_session(session.row())?;
        let id = session.row().id.clone();
        self.map()?.insert(id, Arc::new(Mutex::new(session)));
        Ok(())
    }

    /// Deletes a session from the store and the live set.
    ///
    /// # Errors
    /// [`AppError::NotFound`] for an unknown id.
    pub fn remove(&self, id: &str) -> AppResult<()> {
        self.store()?.delete_session(id)?;
        self.map()?
            .remove(id)
            .map(|_| ())
            .ok_or_else(|| AppError::NotFound(format!("no session `{id}` on this server")))
    }
}
