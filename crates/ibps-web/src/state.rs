//! [`AppState`]: the server's shared state: the store, the sessions (live or not) and the
//! speculation pool.

use std::ops::{Deref, DerefMut};
use std::sync::{Arc, Mutex, MutexGuard};

use crate::config::Config;
use crate::error::{AppError, AppResult};
use crate::limits::Limits;
use crate::lock::relock;
use crate::registry::{Cell, Registry};
use crate::session::Session;
use crate::speculate::Speculator;
use crate::store::{SessionRow, Store};

#[derive(Debug)]
struct Inner {
    store: Mutex<Store>,
    /// A read-only connection for rebuilding sessions, so that reading a large session never
    /// holds the store's lock ([`Store::reader`]); `None` on an in-memory store.
    reader: Option<Mutex<Store>>,
    registry: Registry,
    speculator: Option<Speculator>,
    config: Config,
}

/// The server's state: the store, the sessions and the speculation pool. Cheap to clone.
#[derive(Debug, Clone)]
pub struct AppState {
    inner: Arc<Inner>,
}

/// A live session, locked.
#[derive(Debug)]
pub struct SessionGuard<'a>(MutexGuard<'a, Option<Session>>);

impl Deref for SessionGuard<'_> {
    type Target = Session;
    fn deref(&self) -> &Session {
        self.0
            .as_ref()
            .expect("a guard is only made for a live session")
    }
}

impl DerefMut for SessionGuard<'_> {
    fn deref_mut(&mut self) -> &mut Session {
        self.0
            .as_mut()
            .expect("a guard is only made for a live session")
    }
}

impl AppState {
    /// Opens the state on a store. No session is rebuilt now: each is rebuilt by replaying its
    /// archive the first time a request needs it, so the server answers at once. Sessions whose
    /// rows cannot be read are logged by id ([`AppState::damaged`]) and answer with an error.
    ///
    /// # Errors
    /// [`AppError::Internal`] if the store cannot be read or the speculation pool cannot start.
    pub fn new(mut store: Store, config: Config) -> AppResult<Self> {
        store.set_max_bytes(config.max_db_bytes)?;
        let (registry, damaged) = Registry::open(&store, config.budget)?;
        for (id, problem) in &damaged {
            eprintln!("ibps-web: session {id} cannot be restored: {problem}");
        }
        let speculator = if config.speculate {
            let threads = match config.speculation_threads {
                0 => std::thread::available_parallelism().map_or(1, usize::from),
                n => n,
            };
            Some(Speculator::new(threads)?)
        } else {
            None
        };
        Ok(AppState {
            inner: Arc::new(Inner {
                reader: store.reader()?.map(Mutex::new),
                store: Mutex::new(store),
                registry,
                speculator,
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

    /// The speculation pool, when the server speculates.
    pub fn speculator(&self) -> Option<&Speculator> {
        self.inner.speculator.as_ref()
    }

    /// The sessions.
    pub fn registry(&self) -> &Registry {
        &self.inner.registry
    }

    /// The damaged sessions: id and what is wrong.
    ///
    /// # Errors
    /// [`AppError::Internal`] if a lock is poisoned.
    pub fn damaged(&self) -> AppResult<Vec<(String, String)>> {
        let mut d: Vec<_> = self.inner.registry.damaged_ids()?.into_iter().collect();
        d.sort();
        Ok(d)
    }

    /// The store, locked.
    ///
    /// A panic while it was held does not close it to others (SQLite writes are transactions).
    ///
    /// # Errors
    /// None today; the signature leaves room for a store that can fail to lock.
    pub fn store(&self) -> AppResult<MutexGuard<'_, Store>> {
        Ok(relock(&self.inner.store))
    }

    /// A session's cell.
    ///
    /// # Errors
    /// [`AppError::NotFound`] for an unknown id, [`AppError::Damaged`] for a damaged one.
    pub fn session(&self, id: &str) -> AppResult<Cell> {
        self.inner.registry.cell(id)
    }

    /// Locks a session, rebuilding it from the store if it is not live (waits only for this
    /// session's own work).
    ///
    /// # Errors
    /// [`AppError::Damaged`] if it does not rebuild; [`AppError::Busy`] / [`AppError::Invalid`]
    /// when the budget has no room for it.
    pub fn lock<'a>(&self, id: &str, cell: &'a Cell) -> AppResult<SessionGuard<'a>> {
        let mut guard = match cell.lock() {
            Ok(guard) => guard,
            Err(poisoned) => {
                // A request panicked inside this session's engine (a bug) and may have left its
                // learner half-updated. Its rows are not: a demonstration is stored before it is
                // kept, and deleted from the store before it is dropped. So the session in
                // memory is dropped and rebuilt below from the store, like an evicted one.
                let mut guard = poisoned.into_inner();
                *guard = None;
                cell.clear_poison();
                self.inner.registry.release(id)?;
                guard
            }
        };
        if guard.is_none() {
            let (row, demos) = {
                // The reader, when there is one: the writes of the other sessions go on meanwhile.
                let store = match &self.inner.reader {
                    Some(reader) => relock(reader),
                    None => self.store()?,
                };
                let row = store.session(id)?;
                let demos = store.demos(id).and_then(|d| Ok((d, store.candidates(id)?)));
                (row, demos)
            };
            let rebuilt = match (row, demos) {
                (Some(row), Ok((demos, appended))) => Session::restore(row, demos, &appended),
                (None, _) => {
                    return Err(AppError::NotFound(format!(
                        "no session `{id}` on this server"
                    )));
                }
                (_, Err(e)) => Err(e),
            };
            let mut session = match rebuilt {
                Ok(s) => s,
                Err(e) => {
                    self.inner.registry.mark_damaged(id, e.to_string())?;
                    return Err(self.inner.registry.cell(id).err().unwrap_or(e));
                }
            };
            self.inner
                .registry
                .reserve(id, session.bytes(self.config().speculate))?;
            session.inject(self.config().fault_for(&session.row().name));
            *guard = Some(session);
        }
        Ok(SessionGuard(guard))
    }

    /// Stores a new session and makes it live.
    ///
    /// # Errors
    /// [`AppError::Busy`] when the budget has no room; [`AppError::Internal`] if the store fails.
    pub fn insert(&self, mut session: Session) -> AppResult<()> {
        session.inject(self.config().fault_for(&session.row().name));
        self.check_room()?;
        // The environment's text is stored, not kept: the live session has it parsed.
        let row = SessionRow {
            environment: session.take_environment(),
            ..session.row().clone()
        };
        let bytes = session.bytes(self.config().speculate);
        self.inner.registry.insert_live(session, bytes)?;
        if let Err(e) = self.store()?.insert_session(&row) {
            self.inner.registry.forget(&row.id)?;
            return Err(e);
        }
        Ok(())
    }

    /// Repairs a damaged session by removing its last stored demonstration, `step`, which must
    /// be a judgment (step 1 or later); the session is then rebuilt by the next request on it.
    /// Returns the removed step.
    ///
    /// # Errors
    /// [`AppError::Conflict`] when `step` is not the last stored judgment;
    /// [`AppError::NotFound`] for an unknown session.
    pub fn repair_by_undo(&self, id: &str, step: usize) -> AppResult<usize> {
        let store = self.store()?;
        let last = store.last_step(id)?;
        match last {
            Some(last) if last >= 1 && last == step => {}
            Some(last) if last >= 1 => {
                return Err(AppError::Conflict(format!(
                    "undo out of turn: the last stored judgment is on demonstration {last}, not {step}; only the last judgment can be undone"
                )));
            }
            _ => {
                return Err(AppError::Conflict(
                    "nothing to undo: this session has no stored judgment (delete it instead)"
                        .into(),
                ));
            }
        }
        store.delete_demo(id, step)?;
        drop(store);
        self.inner.registry.clear_damaged(id)?;
        Ok(step)
    }

    /// Checks that the database may take one more session ([`Config::max_sessions`]).
    ///
    /// # Errors
    /// [`AppError::StorageFull`] naming the cap.
    pub fn check_room(&self) -> AppResult<()> {
        let max = self.config().max_sessions;
        if self.store()?.count_sessions()? >= max {
            return Err(AppError::StorageFull(format!(
                "this server stores at most {max} sessions (--max-sessions): delete some, or restart it with a larger cap"
            )));
        }
        Ok(())
    }

    /// Deletes a session from the store and the live set.
    ///
    /// # Errors
    /// [`AppError::NotFound`] for an unknown id.
    pub fn remove(&self, id: &str) -> AppResult<()> {
        self.store()?.delete_session(id)?;
        if self.inner.registry.forget(id)? {
            Ok(())
        } else {
            Err(AppError::NotFound(format!(
                "no session `{id}` on this server"
            )))
        }
    }
}
