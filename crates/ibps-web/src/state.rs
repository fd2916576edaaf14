//! [`AppState`]: the server's shared state, the store and the live sessions, each behind its own
//! lock.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, MutexGuard};

use crate::config::Config;
use crate::error::{AppError, AppResult};
use crate::session::{Limits, Session};
use crate::store::Store;

/// A live session behind its own lock.
pub type SharedSession = Arc<Mutex<Session>>;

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
            sessions.insert(id, Arc::new(Mutex::new(Session::restore(row, demos)?)));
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

    /// The store, locked.
    ///
    /// # Errors
    /// [`AppError::Internal`] if the lock is poisoned.
    pub fn store(&self) -> AppResult<MutexGuard<'_, Store>> {
        self.inner
            .store
            .lock()
            .map_err(|_| AppError::Internal("the store's lock is poisoned".into()))
    }

    fn map(&self) -> AppResult<MutexGuard<'_, HashMap<String, SharedSession>>> {
        self.inner
            .sessions
            .lock()
            .map_err(|_| AppError::Internal("the sessions' lock is poisoned".into()))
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
    pub fn insert(&self, session: Session) -> AppResult<()> {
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
