//! The live sessions and the server's memory budget.
//!
//! Every stored session has a slot; a slot holds its [`Session`] only while it is live. On start
//! nothing is rebuilt: the server answers at once, and a session is rebuilt from the store (by
//! replaying its archive with its seed, which gives the identical learner) the first time a request
//! needs it. The live sessions are bounded in number and in estimated memory
//! ([`Budget`], [`estimate_bytes`]); to make room, the least recently used idle session (no request
//! holds it) is evicted: its learner is dropped, its archive stays in the store, and the next
//! request rebuilds it. A session that would need more than the whole budget is refused with a
//! 422; when every live session is in use at once, a request that needs another one gets a 429.
//!
//! A session whose stored row cannot be read or replayed is reported by id and answers with an
//! error of its own; the others are served as usual.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, MutexGuard};

use crate::error::{AppError, AppResult};
pub use crate::limits::{Budget, estimate_bytes, selection_bytes};
use crate::session::Session;
use crate::store::Store;

/// One session's place: the session itself while it is live.
pub type Cell = Arc<Mutex<Option<Session>>>;

#[derive(Debug)]
struct Slot {
    cell: Cell,
    /// The session's secret (empty when its row cannot be read).
    secret: String,
    /// Estimated bytes while live, 0 otherwise.
    bytes: usize,
    last_used: u64,
    damaged: Option<String>,
}

#[derive(Debug, Default)]
struct Slots {
    map: HashMap<String, Slot>,
    tick: u64,
}

impl Slots {
    fn live(&self) -> (usize, usize) {
        self.map
            .values()
            .filter(|s| s.bytes > 0)
            .fold((0, 0), |(n, b), s| (n + 1, b + s.bytes))
    }
}

/// The sessions the server knows, live or not.
#[derive(Debug)]
pub struct Registry {
    slots: Mutex<Slots>,
    budget: Budget,
}

fn mib(b: usize) -> String {
    format!("{:.0} MiB", b as f64 / f64::from(1u32 << 20))
}

impl Registry {
    /// The registry of every session in `store`, none of them live. Returns it with the damaged
    /// sessions found by a quick check of their rows (id and what is wrong).
    ///
    /// # Errors
    /// [`AppError::Internal`] if the store cannot list its sessions.
    pub fn open(store: &Store, budget: Budget) -> AppResult<(Self, Vec<(String, String)>)> {
        let mut slots = Slots::default();
        let mut damaged = Vec::new();
        // The sessions' heads and the blobs' lengths only: no environment (an MDP can take tens
        // of megabytes) and no feature vector is read at the start.
        let bad_blobs: HashMap<String, usize> = store.bad_blobs()?.into_iter().collect();
        for head in store.heads()? {
            let problem = Session::check_settings(&head.id, &head.settings)
                .err()
                .map(|e| e.to_string())
                .or_else(|| {
                    bad_blobs.get(&head.id).map(|step| {
                        format!(
                            "session {} step {step}: bad stored features: not a multiple of 8 bytes",
                            head.id
                        )
                    })
                });
            if let Some(p) = &problem {
                damaged.push((head.id.clone(), p.clone()));
            }
            slots.map.insert(
                head.id,
                Slot {
                    cell: Arc::new(Mutex::new(None)),
                    secret: head.secret,
                    bytes: 0,
                    last_used: 0,
                    damaged: problem,
                },
            );
        }
        Ok((
            Registry {
                slots: Mutex::new(slots),
                budget,
            },
            damaged,
        ))
    }

    fn slots(&self) -> AppResult<MutexGuard<'_, Slots>> {
        Ok(crate::lock::relock(&self.slots))
    }

    /// The budget.
    pub fn budget(&self) -> Budget {
        self.budget
    }

    /// The number of stored sessions, and of live ones.
    ///
    /// # Errors
    /// [`AppError::Internal`] if the lock is poisoned.
    pub fn counts(&self) -> AppResult<(usize, usize)> {
        let slots = self.slots()?;
        Ok((slots.map.len(), slots.live().0))
    }

    /// Whether (and why) a session is damaged.
    ///
    /// # Errors
    /// [`AppError::Internal`] if the lock is poisoned.
    pub fn damaged(&self, id: &str) -> AppResult<Option<String>> {
        Ok(self.slots()?.map.get(id).and_then(|s| s.damaged.clone()))
    }

    /// A session's cell (its session is `None` until rebuilt).
    ///
    /// # Errors
    /// [`AppError::NotFound`] for an unknown id; [`AppError::Damaged`] for a session whose
    /// stored rows cannot be read or replayed.
    pub fn cell(&self, id: &str) -> AppResult<Cell> {
        let mut slots = self.slots()?;
        slots.tick += 1;
        let tick = slots.tick;
        let slot = slots
            .map
            .get_mut(id)
            .ok_or_else(|| AppError::NotFound(format!("no session `{id}` on this server")))?;
        if let Some(problem) = &slot.damaged {
            eprintln!("ibps-web: session {id} is damaged: {problem}");
            return Err(AppError::Damaged(format!(
                "session {id} is damaged in the server's database and cannot be restored (details are in the server's log); the other sessions are not affected"
            )));
        }
        slot.last_used = tick;
        Ok(Arc::clone(&slot.cell))
    }

    /// A session's cell, when `given` is its secret.
    ///
    /// # Errors
    /// As [`Registry::cell`]; [`AppError::Forbidden`] for a missing or wrong secret.
    pub fn authorise(&self, id: &str, given: Option<&str>) -> AppResult<Cell> {
        self.check_secret(id, given)?;
        self.cell(id)
    }

    /// Checks the caller's secret of a session, damaged or not.
    ///
    /// # Errors
    /// [`AppError::NotFound`] for an unknown id; [`AppError::Forbidden`] for a missing or wrong
    /// secret.
    pub fn check_secret(&self, id: &str, given: Option<&str>) -> AppResult<()> {
        let given = given.ok_or_else(|| {
            AppError::Forbidden(format!(
                "this session's secret is required in the `{}` header",
                crate::auth::SESSION_SECRET_HEADER
            ))
        })?;
        let slots = self.slots()?;
        let secret = slots
            .map
            .get(id)
            .ok_or_else(|| AppError::NotFound(format!("no session `{id}` on this server")))?
            .secret
            .as_str();
        if !secret.is_empty() && crate::auth::constant_time_eq(secret.as_bytes(), given.as_bytes())
        {
            Ok(())
        } else {
            Err(AppError::Forbidden("wrong session secret".into()))
        }
    }

    /// Marks a session damaged (its rebuild failed).
    ///
    /// # Errors
    /// [`AppError::Internal`] if the lock is poisoned.
    pub fn mark_damaged(&self, id: &str, problem: String) -> AppResult<()> {
        if let Some(slot) = self.slots()?.map.get_mut(id) {
            slot.damaged = Some(problem);
        }
        Ok(())
    }

    /// Clears a session's damage (its rows were repaired): the next request rebuilds it.
    ///
    /// # Errors
    /// [`AppError::Internal`] if the lock is poisoned.
    pub fn clear_damaged(&self, id: &str) -> AppResult<()> {
        if let Some(slot) = self.slots()?.map.get_mut(id) {
            slot.damaged = None;
        }
        Ok(())
    }

    /// Makes room for session `id` of `bytes` estimated bytes, evicting the least recently used
    /// idle sessions as needed, and counts it live.
    ///
    /// # Errors
    /// [`AppError::Invalid`] when one session needs more than the whole budget;
    /// [`AppError::Busy`] when every live session is in use and there is no room.
    pub fn reserve(&self, id: &str, bytes: usize) -> AppResult<()> {
        let mut slots = self.slots()?;
        self.make_room(&mut slots, id, bytes)?;
        if let Some(slot) = slots.map.get_mut(id) {
            slot.bytes = bytes;
        }
        Ok(())
    }

    /// Adds a new session, live, making room for it as [`Registry::reserve`] does.
    ///
    /// # Errors
    /// As [`Registry::reserve`].
    pub fn insert_live(&self, session: Session, bytes: usize) -> AppResult<()> {
        let mut slots = self.slots()?;
        let id = session.row().id.clone();
        let secret = session.row().secret.clone();
        self.make_room(&mut slots, &id, bytes)?;
        slots.tick += 1;
        let tick = slots.tick;
        slots.map.insert(
            id,
            Slot {
                cell: Arc::new(Mutex::new(Some(session))),
                secret,
                bytes,
                last_used: tick,
                damaged: None,
            },
        );
        Ok(())
    }

    /// Checks that a session of `bytes` fits the budget at all.
    ///
    /// # Errors
    /// [`AppError::Invalid`] when one session needs more than the whole budget.
    pub fn check_size(&self, bytes: usize) -> AppResult<()> {
        let b = self.budget;
        if bytes > b.max_bytes {
            return Err(AppError::Invalid(format!(
                "this session would need about {} of memory, above this server's budget of {}: use fewer particles (or a smaller MDP or pool)",
                mib(bytes),
                mib(b.max_bytes)
            )));
        }
        Ok(())
    }

    fn make_room(&self, slots: &mut Slots, id: &str, bytes: usize) -> AppResult<()> {
        self.check_size(bytes)?;
        let b = self.budget;
        let own = slots.map.get(id).map_or(0, |s| s.bytes);
        loop {
            let (n, used) = slots.live();
            let (n, used) = if own > 0 {
                (n - 1, used - own)
            } else {
                (n, used)
            };
            if n < b.max_live && used + bytes <= b.max_bytes {
                return Ok(());
            }
            // The least recently used live session that no request holds.
            let victim = slots
                .map
                .iter()
                .filter(|(k, s)| k.as_str() != id && s.bytes > 0 && Arc::strong_count(&s.cell) == 1)
                .min_by_key(|(_, s)| s.last_used)
                .map(|(k, _)| k.clone());
            let evicted = victim.and_then(|k| {
                let slot = slots.map.get_mut(&k)?;
                let mut guard = slot.cell.try_lock().ok()?;
                *guard = None;
                drop(guard);
                slot.bytes = 0;
                Some(())
            });
            if evicted.is_none() {
                return Err(AppError::Busy(format!(
                    "this server is at its budget of live sessions ({n} of {}, {} of {}) and all of them are in use: try again in a moment",
                    b.max_live,
                    mib(used),
                    mib(b.max_bytes)
                )));
            }
        }
    }

    /// Counts a session no longer live (its rebuild failed, or it was dropped).
    ///
    /// # Errors
    /// [`AppError::Internal`] if the lock is poisoned.
    pub fn release(&self, id: &str) -> AppResult<()> {
        if let Some(slot) = self.slots()?.map.get_mut(id) {
            slot.bytes = 0;
        }
        Ok(())
    }

    /// Forgets a session; whether it was known.
    ///
    /// # Errors
    /// [`AppError::Internal`] if the lock is poisoned.
    pub fn forget(&self, id: &str) -> AppResult<bool> {
        Ok(self.slots()?.map.remove(id).is_some())
    }

    /// Which sessions are damaged.
    ///
    /// # Errors
    /// [`AppError::Internal`] if the lock is poisoned.
    pub fn damaged_ids(&self) -> AppResult<HashMap<String, String>> {
        Ok(self
            .slots()?
            .map
            .iter()
            .filter_map(|(k, s)| s.damaged.clone().map(|d| (k.clone(), d)))
            .collect())
    }
}
