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

/// The schema; `user_version` 1.
const SCHEMA: &str = "
CREATE TABLE IF NOT EXISTS sessions (
    id          TEXT PRIMARY KEY,
    secret      TEXT NOT NULL,
    name        TEXT NOT NULL,
    created_ms  INTEGER NOT NULL,
    seed        INTEGER NOT NULL,
    environment TEXT NOT NULL,
    settings    TEXT NOT NULL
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
    PRIMARY KEY (session_id, step),
    UNIQUE (session_id, idempotency_key)
);
PRAGMA user_version = 1;
";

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
    /// The environment, as JSON ([`crate::session::EnvironmentSpec`]).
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
    /// `user_version`. An empty file (or a new one) is fine.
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
        let ours = version == 1
            && tables
                .iter()
                .all(|t| t == "sessions" || t == "demonstrations");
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
        conn.execute_batch(SCHEMA)?;
        Ok(Store { conn })
    }

    /// Stores a new session.
    ///
    /// # Errors
    /// [`AppError::Internal`] if SQLite fails.
    pub fn insert_session(&self, s: &SessionRow) -> AppResult<()> {
        self.conn.execute(
            "INSERT INTO sessions (id, secret, name, created_ms, seed, environment, settings) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)",
            params![s.id, s.secret, s.name, s.created_ms, s.seed as i64, s.environment, s.settings],
        )?;
        Ok(())
    }

    /// Durably records a demonstration and its verdict.
    ///
    /// # Errors
    /// [`AppError::Internal`] if SQLite fails (including a duplicate step).
    pub fn insert_demo(&self, session: &str, d: &DemoRow) -> AppResult<()> {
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
        self.conn.execute(
            "INSERT INTO demonstrations
                 (session_id, step, states, poses, features, verdict, idempotency_key, shown_ms, recorded_ms)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9)",
            params![
                session,
                d.step as i64,
                states,
                poses,
                to_blob(&d.features),
                d.verdict.map(verdict_str),
                d.idempotency_key,
                d.shown_ms,
                d.recorded_ms
            ],
        )?;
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

    /// One session's row, if it exists.
    ///
    /// # Errors
    /// [`AppError::Internal`] if SQLite fails.
    pub fn session(&self, id: &str) -> AppResult<Option<SessionRow>> {
        Ok(self
            .conn
            .query_row(
                "SELECT id, secret, name, created_ms, seed, environment, settings FROM sessions WHERE id = ?1",
                params![id],
                |r| {
                    Ok(SessionRow {
                        id: r.get(0)?,
                        secret: r.get(1)?,
                        name: r.get(2)?,
                        created_ms: r.get(3)?,
                        seed: r.get::<_, i64>(4)? as u64,
                        environment: r.get(5)?,
                        settings: r.get(6)?,
                    })
                },
            )
            .optional()?)
    }

    /// Every session id, oldest first (sessions made in the same millisecond in the order they
    /// were stored: SQLite's rowid, not the random id).
    ///
    /// # Errors
    /// [`AppError::Internal`] if SQLite fails.
    pub fn session_ids(&self) -> AppResult<Vec<String>> {
        let mut st = self
            .conn
            .prepare("SELECT id FROM sessions ORDER BY created_ms, rowid")?;
        let ids = st
            .query_map([], |r| r.get(0))?
            .collect::<Result<Vec<String>, _>>()?;
        Ok(ids)
    }

    /// Every session's summary, oldest first (ties in the order stored), read from the tables
    /// alone.
    ///
    /// # Errors
    /// [`AppError::Internal`] if SQLite fails.
    pub fn summaries(&self) -> AppResult<Vec<Summary>> {
        let mut st = self.conn.prepare(
            "SELECT s.id, s.name, s.created_ms,
                    CASE WHEN json_valid(s.environment) THEN json_extract(s.environment, '$.kind') END,
                    COUNT(d.step),
                    COALESCE(SUM(d.verdict IN ('better', 'worse')), 0)
             FROM sessions s LEFT JOIN demonstrations d ON d.session_id = s.id
             GROUP BY s.id ORDER BY s.created_ms, s.rowid",
        )?;
        let rows = st
            .query_map([], |r| {
                Ok(Summary {
                    id: r.get(0)?,
                    name: r.get(1)?,
                    created_ms: r.get(2)?,
                    environment: r
                        .get::<_, Option<String>>(3)
                        .unwrap_or(None)
                        .unwrap_or_default(),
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
            "SELECT step, states, poses, features, verdict, idempotency_key, shown_ms, recorded_ms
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
            });
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_disk_says_so() {
        let store = Store::open_in_memory().unwrap();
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
        let store = Store::open_in_memory().unwrap();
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
        };
        store.insert_demo("a", &d).unwrap();
        assert_eq!(store.demos("a").unwrap(), vec![d]);
        assert!(store.delete_session("a").unwrap());
        assert!(
            store.demos("a").unwrap().is_empty(),
            "demonstrations go with their session"
        );
    }
}
