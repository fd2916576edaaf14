//! The SQLite archive: sessions (settings, seed, secret) and their demonstrations with verdicts.
//!
//! The database runs in WAL mode with `synchronous = FULL`: when [`Store::insert_demo`] returns,
//! the demonstration and its verdict survive a crash of the process or of the machine. Nothing
//! else is stored: a session's learner is rebuilt by replaying its demonstrations with its seed
//! ([`ibps::Learner::replay`]), which gives the identical posterior and the identical next
//! demonstration. Feature vectors are stored as little-endian `f64` bytes, so they come back bit
//! for bit.

use std::path::Path;

use ibps::Verdict;
use ibps::env::reaching::Pose;
use rusqlite::{Connection, OptionalExtension, params};

use crate::error::{AppError, AppResult};

/// The schema; `user_version` 4. A session's environment (an uploaded MDP can take tens of
/// megabytes) has its own table, and its kind a column: the listing, the start and the checks read
/// the `sessions` rows and an index of the demonstrations' verdicts, never an MDP or a feature blob.
/// A pool session's demonstrations name the candidate shown (`candidate`), and the candidates it
/// was given after its creation are stored batch by batch (`candidates`, an `ibps-pool/1`-shaped
/// JSON of `features` with their `ids` and `media`), so a restored pool is the grown pool. The
/// demonstrations shown together for a choice of the best (docs/algorithm.md §11) each carry the
/// choice (`choice`, [`ChoiceMark`] as JSON): a restored session tells the choice as it was made.
const SCHEMA: &str = "
CREATE TABLE IF NOT EXISTS sessions (
    id          TEXT PRIMARY KEY,
    secret      TEXT NOT NULL,
    name        TEXT NOT NULL,
    created_ms  INTEGER NOT NULL,
    seed        INTEGER NOT NULL,
    settings    TEXT NOT NULL,
    kind        TEXT NOT NULL DEFAULT ''
);
CREATE TABLE IF NOT EXISTS environments (
    session_id  TEXT PRIMARY KEY REFERENCES sessions(id) ON DELETE CASCADE,
    environment TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS demonstrations (
    session_id      TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
    step            INTEGER NOT NULL,
    states          TEXT,
    poses           TEXT,
    features        BLOB NOT NULL,
    verdict         TEXT,
    idempotency_key TEXT,
    shown_ms        INTEGER,
    recorded_ms     INTEGER NOT NULL,
    candidate       INTEGER,
    choice          TEXT,
    PRIMARY KEY (session_id, step),
    UNIQUE (session_id, idempotency_key)
);
CREATE INDEX IF NOT EXISTS demonstrations_verdicts ON demonstrations (session_id, verdict);
CREATE TABLE IF NOT EXISTS candidates (
    session_id  TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
    batch       INTEGER NOT NULL,
    body        TEXT NOT NULL,
    PRIMARY KEY (session_id, batch)
);
PRAGMA user_version = 4;
";

/// From `user_version` 1 (the environment inside the `sessions` row) to 2, in one transaction.
const MIGRATE_1_TO_2: &str = "
BEGIN;
CREATE TABLE environments (
    session_id  TEXT PRIMARY KEY REFERENCES sessions(id) ON DELETE CASCADE,
    environment TEXT NOT NULL
);
INSERT INTO environments (session_id, environment) SELECT id, environment FROM sessions;
ALTER TABLE sessions ADD COLUMN kind TEXT NOT NULL DEFAULT '';
UPDATE sessions SET kind = COALESCE(
    CASE WHEN json_valid(environment) THEN json_extract(environment, '$.kind') END, '');
ALTER TABLE sessions DROP COLUMN environment;
CREATE INDEX demonstrations_verdicts ON demonstrations (session_id, verdict);
PRAGMA user_version = 2;
COMMIT;
";

/// From `user_version` 2 to 3 (pool sessions: the candidate of a demonstration, the appended
/// candidates), in one transaction.
const MIGRATE_2_TO_3: &str = "
BEGIN;
ALTER TABLE demonstrations ADD COLUMN candidate INTEGER;
CREATE TABLE candidates (
    session_id  TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
    batch       INTEGER NOT NULL,
    body        TEXT NOT NULL,
    PRIMARY KEY (session_id, batch)
);
PRAGMA user_version = 3;
COMMIT;
";

/// From `user_version` 3 to 4 (the choice a demonstration was shown for), in one transaction.
const MIGRATE_3_TO_4: &str = "
BEGIN;
ALTER TABLE demonstrations ADD COLUMN choice TEXT;
PRAGMA user_version = 4;
COMMIT;
";

/// A stored session's head: what the start reads of it (no environment, no demonstration).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SessionHead {
    /// Identifier.
    pub id: String,
    /// The session's secret.
    pub secret: String,
    /// The learner's settings, as JSON.
    pub settings: String,
}

/// A session as stored.
#[derive(Debug, Clone, PartialEq)]
pub struct SessionRow {
    /// Public identifier.
    pub id: String,
    /// The session's secret.
    pub secret: String,
    /// A label chosen by the user.
    pub name: String,
    /// Creation time, milliseconds since the Unix epoch.
    pub created_ms: i64,
    /// The learner's seed.
    pub seed: u64,
    /// The environment, as JSON ([`crate::world::EnvironmentSpec`]).
    pub environment: String,
    /// The learner's settings, as JSON ([`ibps::Settings`]).
    pub settings: String,
}

/// One demonstration and the verdict on it (none for the first).
#[derive(Debug, Clone, PartialEq)]
pub struct DemoRow {
    /// 0-based index of the demonstration in the session.
    pub step: usize,
    /// Visited model states, when known.
    pub states: Option<Vec<usize>>,
    /// The reaching robot's poses, when the server rendered the demonstration in its simulator.
    pub poses: Option<Vec<Pose>>,
    /// The trajectory's feature vector `u`.
    pub features: Vec<f64>,
    /// The verdict against the best so far (`None` for the first demonstration).
    pub verdict: Option<Verdict>,
    /// The client's idempotency key, if it sent one.
    pub idempotency_key: Option<String>,
    /// When the demonstration was first shown, milliseconds since the Unix epoch, when known.
    pub shown_ms: Option<i64>,
    /// When the verdict was recorded, milliseconds since the Unix epoch.
    pub recorded_ms: i64,
    /// The pool candidate shown (pool sessions; `None` for a behaviour told by its features).
    pub candidate: Option<usize>,
    /// The choice of the best this demonstration was shown for, with others (`None` for a
    /// demonstration judged alone).
    pub choice: Option<ChoiceMark>,
}

/// What a demonstration shown for a choice of the best records (docs/algorithm.md §11): the
/// choice as it was made, and the demonstration's place in it. The `k` demonstrations of one
/// choice are `k` consecutive rows from `first`, in the order of the choice's pairwise tells
/// ([`ibps::Choice::tells`]); each row's verdict is its tell's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChoiceMark {
    /// The step of the choice's first row.
    pub first: usize,
    /// How many new demonstrations were shown together.
    pub k: usize,
    /// This demonstration's 0-based index in the order shown.
    pub shown: usize,
    /// The choice: the index of the new demonstration named best, `"kept"` or `"cant_tell"`.
    #[serde(with = "crate::choice_json")]
    pub choice: ibps::Choice,
}

/// A session as listed: its row's public part and counts of its demonstrations.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Summary {
    /// Identifier.
    pub id: String,
    /// Label.
    pub name: String,
    /// Creation time, ms since the Unix epoch.
    pub created_ms: i64,
    /// The environment's kind (empty if its JSON cannot be read).
    pub environment: String,
    /// Demonstrations recorded.
    pub n_demonstrations: usize,
    /// Better or worse verdicts among them.
    pub n_judgments: usize,
}

/// The database connection.
#[derive(Debug)]
pub struct Store {
    conn: Connection,
    /// The cap on the file's size, when set ([`Store::set_max_bytes`]).
    max_bytes: Option<u64>,
}

/// A verdict as stored and as in the JSON.
pub fn verdict_str(v: Verdict) -> &'static str {
    match v {
        Verdict::Better => "better",
        Verdict::Worse => "worse",
        Verdict::CantTell => "cant_tell",
    }
}

fn to_blob(u: &[f64]) -> Vec<u8> {
    u.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn from_blob(b: &[u8]) -> AppResult<Vec<f64>> {
    if !b.len().is_multiple_of(8) {
        return Err(AppError::Internal(format!(
            "stored feature vector has {} bytes, not a multiple of 8",
            b.len()
        )));
    }
    Ok(b.chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().expect("chunks of 8 bytes")))
        .collect())
}

impl Store {
    /// Opens (creating if needed) the database at `path`.
    ///
    /// # Errors
    /// [`AppError::Internal`] when the file cannot be opened or is not an ibps database.
    pub fn open(path: impl AsRef<Path>) -> AppResult<Self> {
        let path = path.as_ref();
        let conn = Connection::open(path).map_err(|e| {
            AppError::Internal(format!("cannot open database {}: {e}", path.display()))
        })?;
        Self::check_ours(&conn).map_err(|e| match e {
            AppError::Internal(m) => AppError::Internal(format!("{}: {m}", path.display())),
            other => other,
        })?;
        Self::init(conn)
    }

    /// Refuses a database that is not ibps's: one with tables of its own, or another
    /// `user_version` than 1 to 3 (migrated to 4 on open) or 4. An empty file (or a new one) is
    /// fine.
    fn check_ours(conn: &Connection) -> AppResult<()> {
        let version: i64 = conn.pragma_query_value(None, "user_version", |r| r.get(0))?;
        let mut st = conn.prepare(
            "SELECT name FROM sqlite_master WHERE type IN ('table', 'view') AND name NOT LIKE 'sqlite_%' ORDER BY name",
        )?;
        let tables = st
            .query_map([], |r| r.get::<_, String>(0))?
            .collect::<Result<Vec<_>, _>>()?;
        if tables.is_empty() && version == 0 {
            return Ok(());
        }
        let ours = (1..=4).contains(&version)
            && tables.iter().all(|t| {
                t == "sessions" || t == "demonstrations" || t == "environments" || t == "candidates"
            });
        if ours {
            return Ok(());
        }
        let shown: Vec<&str> = tables.iter().take(5).map(String::as_str).collect();
        Err(AppError::Internal(format!(
            "not an ibps teach database (user_version {version}, tables: {}); it is left untouched: give another --db",
            if shown.is_empty() {
                "none".to_string()
            } else {
                shown.join(", ")
            }
        )))
    }

    /// A second, read-only connection to the same file, for reads that may take long (a
    /// session's environment and demonstrations, when it is rebuilt) while the first one goes on
    /// writing: WAL lets them run side by side. `None` for an in-memory database.
    ///
    /// # Errors
    /// [`AppError::Internal`] if the file cannot be opened.
    pub fn reader(&self) -> AppResult<Option<Store>> {
        let Some(path) = self.conn.path().filter(|p| !p.is_empty()) else {
            return Ok(None);
        };
        let conn = Connection::open_with_flags(
            path,
            rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY | rusqlite::OpenFlags::SQLITE_OPEN_NO_MUTEX,
        )?;
        conn.busy_timeout(std::time::Duration::from_secs(5))?;
        Ok(Some(Store {
            conn,
            max_bytes: None,
        }))
    }

    /// A private in-memory database (for tests).
    ///
    /// # Errors
    /// [`AppError::Internal`] if SQLite fails.
    pub fn open_in_memory() -> AppResult<Self> {
        Self::init(Connection::open_in_memory()?)
    }

    fn init(conn: Connection) -> AppResult<Self> {
        conn.pragma_update(None, "journal_mode", "WAL")?;
        conn.pragma_update(None, "synchronous", "FULL")?;
        conn.pragma_update(None, "foreign_keys", "ON")?;
        conn.busy_timeout(std::time::Duration::from_secs(5))?;
        let version: i64 = conn.pragma_query_value(None, "user_version", |r| r.get(0))?;
        if version == 1 {
            conn.execute_batch(MIGRATE_1_TO_2).inspect_err(|_| {
                let _ = conn.execute_batch("ROLLBACK");
            })?;
        }
        if version == 1 || version == 2 {
            conn.execute_batch(MIGRATE_2_TO_3).inspect_err(|_| {
                let _ = conn.execute_batch("ROLLBACK");
            })?;
        }
        if (1..=3).contains(&version) {
            conn.execute_batch(MIGRATE_3_TO_4).inspect_err(|_| {
                let _ = conn.execute_batch("ROLLBACK");
            })?;
        }
        conn.execute_batch(SCHEMA)?;
        Ok(Store {
            conn,
            max_bytes: None,
        })
    }

    /// Caps the database file at `bytes` (rounded down to whole pages): a write that would grow
    /// it beyond is refused with [`AppError::StorageFull`] naming the cap, and nothing is
    /// recorded.
    ///
    /// # Errors
    /// [`AppError::Internal`] if SQLite fails.
    pub fn set_max_bytes(&mut self, bytes: u64) -> AppResult<()> {
        let page: i64 = self
            .conn
            .pragma_query_value(None, "page_size", |r| r.get(0))?;
        let pages = (bytes / page.max(1) as u64).max(1);
        self.conn
            .pragma_update(None, "max_page_count", pages as i64)?;
        self.max_bytes = Some(bytes);
        Ok(())
    }

    /// The database's size, bytes (its pages, used or free).
    ///
    /// # Errors
    /// [`AppError::Internal`] if SQLite fails.
    pub fn size_bytes(&self) -> AppResult<u64> {
        let pages: i64 = self
            .conn
            .pragma_query_value(None, "page_count", |r| r.get(0))?;
        let page: i64 = self
            .conn
            .pragma_query_value(None, "page_size", |r| r.get(0))?;
        Ok((pages * page) as u64)
    }

    /// A write's error: a full database at its cap says so (the disk may have room).
    fn write_error(&self, e: rusqlite::Error) -> AppError {
        if e.sqlite_error_code() == Some(rusqlite::ErrorCode::DiskFull)
            && let Some(cap) = self.max_bytes
            && self.size_bytes().is_ok_and(|n| n + (64 << 10) >= cap)
        {
            return AppError::StorageFull(format!(
                "the database is at this server's cap of {} MiB (--max-db-mib): nothing was recorded; delete sessions, or restart the server with a larger cap",
                cap >> 20
            ));
        }
        e.into()
    }

    /// Stores a new session (its row and its environment, in one transaction).
    ///
    /// # Errors
    /// [`AppError::StorageFull`] at the database's cap or on a full disk; [`AppError::Internal`]
    /// if SQLite fails.
    pub fn insert_session(&mut self, s: &SessionRow) -> AppResult<()> {
        let run = |conn: &mut Connection| -> rusqlite::Result<()> {
            let tx = conn.transaction()?;
            tx.execute(
                "INSERT INTO sessions (id, secret, name, created_ms, seed, settings, kind)
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6,
                         COALESCE(CASE WHEN json_valid(?7) THEN json_extract(?7, '$.kind') END, ''))",
                params![s.id, s.secret, s.name, s.created_ms, s.seed as i64, s.settings, s.environment],
            )?;
            tx.execute(
                "INSERT INTO environments (session_id, environment) VALUES (?1, ?2)",
                params![s.id, s.environment],
            )?;
            tx.commit()
        };
        run(&mut self.conn).map_err(|e| self.write_error(e))
    }

    /// The number of stored sessions.
    ///
    /// # Errors
    /// [`AppError::Internal`] if SQLite fails.
    pub fn count_sessions(&self) -> AppResult<usize> {
        let n: i64 = self
            .conn
            .query_row("SELECT COUNT(*) FROM sessions", [], |r| r.get(0))?;
        Ok(n as usize)
    }

    /// Whether a session is stored.
    ///
    /// # Errors
    /// [`AppError::Internal`] if SQLite fails.
    pub fn exists(&self, id: &str) -> AppResult<bool> {
        Ok(self
            .conn
            .query_row("SELECT 1 FROM sessions WHERE id = ?1", params![id], |_| {
                Ok(())
            })
            .optional()?
            .is_some())
    }

    /// Durably records a demonstration and its verdict.
    ///
    /// # Errors
    /// [`AppError::Internal`] if SQLite fails (including a duplicate step).
    pub fn insert_demo(&self, session: &str, d: &DemoRow) -> AppResult<()> {
        self.insert_demo_row(session, d)
    }

    /// Durably records the demonstrations of one choice, all or none.
    ///
    /// # Errors
    /// [`AppError::Internal`] if SQLite fails (including a duplicate step); nothing is recorded.
    pub fn insert_demos(&self, session: &str, rows: &[DemoRow]) -> AppResult<()> {
        let tx = self.conn.unchecked_transaction()?;
        for d in rows {
            self.insert_demo_row(session, d)?;
        }
        tx.commit().map_err(|e| self.write_error(e))
    }

    fn insert_demo_row(&self, session: &str, d: &DemoRow) -> AppResult<()> {
        let json = |v: Option<String>| v;
        let states = json(
            d.states
                .as_ref()
                .map(|s| serde_json::to_string(s).expect("integers serialise")),
        );
        let poses = json(
            d.poses
                .as_ref()
                .map(|p| serde_json::to_string(p).expect("finite poses serialise")),
        );
        self.conn
            .execute(
                "INSERT INTO demonstrations
                 (session_id, step, states, poses, features, verdict, idempotency_key, shown_ms, recorded_ms, candidate, choice)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11)",
                params![
                    session,
                    d.step as i64,
                    states,
                    poses,
                    to_blob(&d.features),
                    d.verdict.map(verdict_str),
                    d.idempotency_key,
                    d.shown_ms,
                    d.recorded_ms,
                    d.candidate.map(|c| c as i64),
                    d.choice
                        .map(|c| serde_json::to_string(&c).expect("a choice serialises"))
                ],
            )
            .map_err(|e| self.write_error(e))?;
        Ok(())
    }

    /// Deletes demonstration `step` of a session (undo).
    ///
    /// # Errors
    /// [`AppError::Internal`] if SQLite fails.
    pub fn delete_demo(&self, session: &str, step: usize) -> AppResult<()> {
        self.conn.execute(
            "DELETE FROM demonstrations WHERE session_id = ?1 AND step = ?2",
            params![session, step as i64],
        )?;
        Ok(())
    }

    /// Deletes the demonstrations of a session from `step` on (undo of a choice).
    ///
    /// # Errors
    /// [`AppError::Internal`] if SQLite fails.
    pub fn delete_demos_from(&self, session: &str, step: usize) -> AppResult<()> {
        self.conn.execute(
            "DELETE FROM demonstrations WHERE session_id = ?1 AND step >= ?2",
            params![session, step as i64],
        )?;
        Ok(())
    }

    /// The last stored step of a session, if it has any demonstration.
    ///
    /// # Errors
    /// [`AppError::Internal`] if SQLite fails.
    pub fn last_step(&self, session: &str) -> AppResult<Option<usize>> {
        let last: Option<i64> = self.conn.query_row(
            "SELECT MAX(step) FROM demonstrations WHERE session_id = ?1",
            params![session],
            |r| r.get(0),
        )?;
        Ok(last.map(|s| s as usize))
    }

    /// Deletes a session and its demonstrations; whether it existed.
    ///
    /// # Errors
    /// [`AppError::Internal`] if SQLite fails.
    pub fn delete_session(&self, id: &str) -> AppResult<bool> {
        Ok(self
            .conn
            .execute("DELETE FROM sessions WHERE id = ?1", params![id])?
            > 0)
    }

    /// One session's row, with its environment, if it exists.
    ///
    /// # Errors
    /// [`AppError::Internal`] if SQLite fails.
    pub fn session(&self, id: &str) -> AppResult<Option<SessionRow>> {
        Ok(self
            .conn
            .query_row(
                "SELECT s.id, s.secret, s.name, s.created_ms, s.seed, e.environment, s.settings
                 FROM sessions s LEFT JOIN environments e ON e.session_id = s.id WHERE s.id = ?1",
                params![id],
                |r| {
                    Ok(SessionRow {
                        id: r.get(0)?,
                        secret: r.get(1)?,
                        name: r.get(2)?,
                        created_ms: r.get(3)?,
                        seed: r.get::<_, i64>(4)? as u64,
                        environment: r.get::<_, Option<String>>(5)?.unwrap_or_default(),
                        settings: r.get(6)?,
                    })
                },
            )
            .optional()?)
    }

    /// Every session's head, oldest first (sessions made in the same millisecond in the order
    /// they were stored: SQLite's rowid, not the random id). Reads no environment and no
    /// demonstration.
    ///
    /// # Errors
    /// [`AppError::Internal`] if SQLite fails.
    pub fn heads(&self) -> AppResult<Vec<SessionHead>> {
        let mut st = self
            .conn
            .prepare("SELECT id, secret, settings FROM sessions ORDER BY created_ms, rowid")?;
        let heads = st
            .query_map([], |r| {
                Ok(SessionHead {
                    id: r.get(0)?,
                    secret: r.get(1)?,
                    settings: r.get(2)?,
                })
            })?
            .collect::<Result<Vec<_>, _>>()?;
        Ok(heads)
    }

    /// The sessions with a stored feature vector that cannot be read back (a length that is not
    /// a multiple of 8 bytes), and the first such step of each. SQLite reads the blobs' lengths
    /// from the rows' headers, not the blobs.
    ///
    /// # Errors
    /// [`AppError::Internal`] if SQLite fails.
    pub fn bad_blobs(&self) -> AppResult<Vec<(String, usize)>> {
        let mut st = self.conn.prepare(
            "SELECT session_id, MIN(step) FROM demonstrations
             WHERE length(features) % 8 != 0 GROUP BY session_id",
        )?;
        let bad = st
            .query_map([], |r| Ok((r.get(0)?, r.get::<_, i64>(1)? as usize)))?
            .collect::<Result<Vec<_>, _>>()?;
        Ok(bad)
    }

    /// Every session's summary, oldest first (ties in the order stored), from the sessions'
    /// rows and the index of the verdicts alone.
    ///
    /// # Errors
    /// [`AppError::Internal`] if SQLite fails.
    pub fn summaries(&self) -> AppResult<Vec<Summary>> {
        let mut st = self.conn.prepare(
            "SELECT s.id, s.name, s.created_ms, s.kind,
                    (SELECT COUNT(*) FROM demonstrations d WHERE d.session_id = s.id),
                    (SELECT COUNT(*) FROM demonstrations d
                      WHERE d.session_id = s.id AND d.verdict IN ('better', 'worse'))
             FROM sessions s ORDER BY s.created_ms, s.rowid",
        )?;
        let rows = st
            .query_map([], |r| {
                Ok(Summary {
                    id: r.get(0)?,
                    name: r.get(1)?,
                    created_ms: r.get(2)?,
                    environment: r.get(3)?,
                    n_demonstrations: r.get::<_, i64>(4)? as usize,
                    n_judgments: r.get::<_, i64>(5)? as usize,
                })
            })?
            .collect::<Result<Vec<_>, _>>()?;
        Ok(rows)
    }

    /// A session's demonstrations, in order.
    ///
    /// # Errors
    /// [`AppError::Internal`] if SQLite fails or a row is corrupt.
    pub fn demos(&self, session: &str) -> AppResult<Vec<DemoRow>> {
        let mut st = self.conn.prepare(
            "SELECT step, states, poses, features, verdict, idempotency_key, shown_ms, recorded_ms, candidate, choice
             FROM demonstrations WHERE session_id = ?1 ORDER BY step",
        )?;
        let mut rows = st.query(params![session])?;
        let mut out = Vec::new();
        while let Some(r) = rows.next()? {
            let step: i64 = r.get(0)?;
            let corrupt = |what: &str, e: &dyn std::fmt::Display| {
                AppError::Internal(format!(
                    "session {session} step {step}: bad stored {what}: {e}"
                ))
            };
            let states: Option<String> = r.get(1)?;
            let poses: Option<String> = r.get(2)?;
            let verdict: Option<String> = r.get(4)?;
            let choice: Option<String> = r.get(9)?;
            out.push(DemoRow {
                step: step as usize,
                states: states
                    .map(|s| serde_json::from_str(&s))
                    .transpose()
                    .map_err(|e| corrupt("states", &e))?,
                poses: poses
                    .map(|s| serde_json::from_str(&s))
                    .transpose()
                    .map_err(|e| corrupt("poses", &e))?,
                features: from_blob(&r.get::<_, Vec<u8>>(3)?)?,
                verdict: verdict
                    .map(|v| v.parse::<Verdict>())
                    .transpose()
                    .map_err(|e| corrupt("verdict", &e))?,
                idempotency_key: r.get(5)?,
                shown_ms: r.get(6)?,
                recorded_ms: r.get(7)?,
                candidate: r.get::<_, Option<i64>>(8)?.map(|c| c as usize),
                choice: choice
                    .map(|s| serde_json::from_str(&s))
                    .transpose()
                    .map_err(|e| corrupt("choice", &e))?,
            });
        }
        Ok(out)
    }

    /// Durably records a batch of candidates appended to a pool session (`body`: their JSON);
    /// returns the batch's number.
    ///
    /// # Errors
    /// [`AppError::StorageFull`] at the database's cap or on a full disk; [`AppError::Internal`]
    /// if SQLite fails.
    pub fn insert_candidates(&self, session: &str, body: &str) -> AppResult<usize> {
        let batch: i64 = self.conn.query_row(
            "SELECT COALESCE(MAX(batch) + 1, 0) FROM candidates WHERE session_id = ?1",
            params![session],
            |r| r.get(0),
        )?;
        self.conn
            .execute(
                "INSERT INTO candidates (session_id, batch, body) VALUES (?1, ?2, ?3)",
                params![session, batch, body],
            )
            .map_err(|e| self.write_error(e))?;
        Ok(batch as usize)
    }

    /// The batches of candidates appended to a pool session, in order (their JSON).
    ///
    /// # Errors
    /// [`AppError::Internal`] if SQLite fails.
    pub fn candidates(&self, session: &str) -> AppResult<Vec<String>> {
        let mut st = self
            .conn
            .prepare("SELECT body FROM candidates WHERE session_id = ?1 ORDER BY batch")?;
        let rows = st
            .query_map(params![session], |r| r.get(0))?
            .collect::<Result<Vec<String>, _>>()?;
        Ok(rows)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_disk_says_so() {
        let mut store = Store::open_in_memory().unwrap();
        let row = SessionRow {
            id: "a".into(),
            secret: "s".into(),
            name: "n".into(),
            created_ms: 1,
            seed: 1,
            environment: "{}".into(),
            settings: "{}".into(),
        };
        store.insert_session(&row).unwrap();
        // No page may be added: the next insert fails as on a full disk.
        let pages: i64 = store
            .conn
            .pragma_query_value(None, "page_count", |r| r.get(0))
            .unwrap();
        store
            .conn
            .pragma_update(None, "max_page_count", pages)
            .unwrap();
        let big = DemoRow {
            step: 0,
            states: None,
            poses: None,
            features: vec![0.5; 20_000],
            verdict: None,
            idempotency_key: None,
            shown_ms: None,
            recorded_ms: 2,
            candidate: None,
            choice: None,
        };
        let e = store.insert_demo("a", &big).unwrap_err();
        assert_eq!(e.status(), axum::http::StatusCode::INSUFFICIENT_STORAGE);
        assert!(e.to_string().contains("disk is full"), "{e}");
    }

    #[test]
    fn someone_elses_database_is_refused() {
        let conn = Connection::open_in_memory().unwrap();
        conn.execute_batch("CREATE TABLE photos (id INTEGER);")
            .unwrap();
        let e = Store::check_ours(&conn).unwrap_err().to_string();
        assert!(
            e.contains("not an ibps teach database") && e.contains("photos"),
            "{e}"
        );
        let fresh = Connection::open_in_memory().unwrap();
        assert!(Store::check_ours(&fresh).is_ok());
        let ours = Store::open_in_memory().unwrap();
        assert!(Store::check_ours(&ours.conn).is_ok());
    }

    #[test]
    fn demonstrations_round_trip_bit_for_bit() {
        let mut store = Store::open_in_memory().unwrap();
        let row = SessionRow {
            id: "a".into(),
            secret: "s".into(),
            name: "n".into(),
            created_ms: 1,
            seed: u64::MAX - 3,
            environment: "{}".into(),
            settings: "{}".into(),
        };
        store.insert_session(&row).unwrap();
        assert_eq!(store.session("a").unwrap(), Some(row));
        let d = DemoRow {
            step: 0,
            states: Some(vec![1, 2, 3]),
            poses: Some(vec![Pose {
                x: 0.1,
                y: -0.2,
                heading: 1.5,
            }]),
            features: vec![0.1 + 0.2, 1.0 / 3.0, f64::MIN_POSITIVE],
            verdict: Some(Verdict::CantTell),
            idempotency_key: Some("k".into()),
            shown_ms: None,
            recorded_ms: 5,
            candidate: Some(4),
            choice: Some(ChoiceMark {
                first: 0,
                k: 3,
                shown: 2,
                choice: ibps::Choice::New(2),
            }),
        };
        store.insert_demo("a", &d).unwrap();
        assert_eq!(store.demos("a").unwrap(), vec![d]);
        assert!(store.delete_session("a").unwrap());
        assert!(
            store.demos("a").unwrap().is_empty(),
            "demonstrations go with their session"
        );
    }

    #[test]
    fn a_first_version_database_is_migrated_and_keeps_its_sessions() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("v1.db");
        {
            let conn = Connection::open(&path).unwrap();
            conn.execute_batch(
                "CREATE TABLE sessions (id TEXT PRIMARY KEY, secret TEXT NOT NULL, name TEXT NOT NULL,
                     created_ms INTEGER NOT NULL, seed INTEGER NOT NULL, environment TEXT NOT NULL,
                     settings TEXT NOT NULL);
                 CREATE TABLE demonstrations (session_id TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
                     step INTEGER NOT NULL, states TEXT, poses TEXT, features BLOB NOT NULL, verdict TEXT,
                     idempotency_key TEXT, shown_ms INTEGER, recorded_ms INTEGER NOT NULL,
                     PRIMARY KEY (session_id, step), UNIQUE (session_id, idempotency_key));
                 PRAGMA user_version = 1;
                 INSERT INTO sessions VALUES ('a', 's', 'n', 1, 7, '{\"kind\":\"gridworld\"}', '{}');
                 INSERT INTO demonstrations (session_id, step, features, recorded_ms) VALUES ('a', 0, x'0000000000000000', 2);",
            )
            .unwrap();
        }
        let store = Store::open(&path).unwrap();
        let version: i64 = store
            .conn
            .pragma_query_value(None, "user_version", |r| r.get(0))
            .unwrap();
        assert_eq!(version, 4);
        let row = store.session("a").unwrap().unwrap();
        assert_eq!(row.environment, "{\"kind\":\"gridworld\"}");
        assert_eq!(row.settings, "{}");
        let listed = store.summaries().unwrap();
        assert_eq!(listed[0].environment, "gridworld");
        assert_eq!(listed[0].n_demonstrations, 1);
        assert_eq!(store.demos("a").unwrap()[0].features, vec![0.0]);
        drop(store);
        // Opening it again changes nothing.
        assert_eq!(
            Store::open(&path).unwrap().session("a").unwrap().unwrap(),
            row
        );
    }

    #[test]
    fn the_listing_and_the_start_read_no_environment_and_no_features() {
        let mut store = Store::open_in_memory().unwrap();
        let row = SessionRow {
            id: "a".into(),
            secret: "s".into(),
            name: "n".into(),
            created_ms: 1,
            seed: 1,
            environment: "{\"kind\":\"mdp\",\"mdp\":{}}".into(),
            settings: "{}".into(),
        };
        store.insert_session(&row).unwrap();
        let plan = |sql: &str| -> String {
            let mut st = store
                .conn
                .prepare(&format!("EXPLAIN QUERY PLAN {sql}"))
                .unwrap();
            st.query_map([], |r| r.get::<_, String>(3))
                .unwrap()
                .map(Result::unwrap)
                .collect::<Vec<_>>()
                .join("; ")
        };
        let listing = plan(
            "SELECT s.id, s.name, s.created_ms, s.kind,
                    (SELECT COUNT(*) FROM demonstrations d WHERE d.session_id = s.id),
                    (SELECT COUNT(*) FROM demonstrations d
                      WHERE d.session_id = s.id AND d.verdict IN ('better', 'worse'))
             FROM sessions s ORDER BY s.created_ms, s.rowid",
        );
        // The counts come from the covering index, never from the demonstrations' rows (whose
        // blobs come before their verdicts), and the environments' table is not read.
        assert!(
            listing.contains("COVERING INDEX demonstrations_verdicts"),
            "{listing}"
        );
        assert!(!listing.contains("environments"), "{listing}");
        assert_eq!(store.summaries().unwrap()[0].environment, "mdp");
        assert_eq!(store.heads().unwrap()[0].settings, "{}");
    }

    #[test]
    fn a_database_at_its_cap_refuses_writes_and_says_so() {
        let mut store = Store::open_in_memory().unwrap();
        let row = |id: &str| SessionRow {
            id: id.into(),
            secret: "s".into(),
            name: "n".into(),
            created_ms: 1,
            seed: 1,
            environment: "{}".into(),
            settings: "{}".into(),
        };
        store.insert_session(&row("a")).unwrap();
        let size = store.size_bytes().unwrap();
        store.set_max_bytes(size).unwrap();
        let big = DemoRow {
            step: 0,
            states: None,
            poses: None,
            features: vec![0.5; 20_000],
            verdict: None,
            idempotency_key: None,
            shown_ms: None,
            recorded_ms: 2,
            candidate: None,
            choice: None,
        };
        let e = store.insert_demo("a", &big).unwrap_err();
        assert_eq!(e.status(), axum::http::StatusCode::INSUFFICIENT_STORAGE);
        assert!(e.to_string().contains("--max-db-mib"), "{e}");
        assert!(store.demos("a").unwrap().is_empty());
    }
}
