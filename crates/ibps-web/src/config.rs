//! [`Config`]: how the server runs (address, token, host names, body limit, session limits and
//! budget, speculation).

use std::net::IpAddr;

use crate::conn::ConnLimits;
use crate::error::{AppError, AppResult};
use crate::fault::Fault;
use crate::limits::{Budget, Limits};

/// How the server runs.
#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    /// Address to bind.
    pub bind: IpAddr,
    /// Port (0 picks a free one).
    pub port: u16,
    /// Access token required on `/api` routes, if any.
    pub token: Option<String>,
    /// Largest request body, bytes.
    pub max_body: usize,
    /// Limits on what a session may ask.
    pub limits: Limits,
    /// Precompute, while the expert watches, the learner after each possible verdict on the
    /// server's own rendition of a demonstration, so the next one appears at once
    /// ([`crate::speculate`]). Costs CPU; off by default, on in `ibps teach`.
    pub speculate: bool,
    /// Worker threads for speculation (0: one per core).
    pub speculation_threads: usize,
    /// Host names (besides IP addresses, and `localhost` on a loopback address) the server answers
    /// to: a request naming another host in its `Host` header is refused, which defeats DNS
    /// rebinding (a page elsewhere whose name resolves to this server).
    pub allowed_hosts: Vec<String>,
    /// How many sessions, and how much memory, the live sessions may take.
    pub budget: Budget,
    /// Timeouts and the cap on open connections ([`crate::conn`]).
    pub conn: ConnLimits,
    /// Most sessions stored in the database; creating one more is refused (507).
    pub max_sessions: usize,
    /// Most bytes of the database file; a write beyond is refused (507) and records nothing.
    pub max_db_bytes: u64,
    /// Test hook: sessions named after a [`Fault`] fail with it inside their engine, to show
    /// that a failure stays inside its session. Off by default; no flag of `ibps teach` sets it.
    pub inject_faults: bool,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            bind: IpAddr::from([127, 0, 0, 1]),
            port: 8080,
            token: None,
            max_body: 64 * 1024 * 1024,
            limits: Limits::default(),
            speculate: false,
            speculation_threads: 0,
            allowed_hosts: Vec::new(),
            budget: Budget::default(),
            conn: ConnLimits::default(),
            max_sessions: 10_000,
            max_db_bytes: 16 << 30,
            inject_faults: false,
        }
    }
}

impl Config {
    /// The fault injected into a session of this name, if this server injects faults.
    pub fn fault_for(&self, name: &str) -> Option<Fault> {
        self.inject_faults.then(|| Fault::for_name(name)).flatten()
    }

    /// Checks the security rules: a non-loopback address needs a token; a token has at least 8
    /// characters and no white space.
    ///
    /// # Errors
    /// [`AppError::BadRequest`] explaining the rule.
    pub fn check(&self) -> AppResult<()> {
        if let Some(t) = &self.token {
            if t.chars().any(|c| c.is_whitespace() || c.is_control()) {
                return Err(AppError::BadRequest(
                    "the access token must not contain spaces or control characters".into(),
                ));
            }
            if t.chars().count() < 8 {
                return Err(AppError::BadRequest(
                    "the access token must have at least 8 characters".into(),
                ));
            }
        }
        if !self.bind.is_loopback() && self.token.is_none() {
            return Err(AppError::BadRequest(format!(
                "binding {} (not a loopback address) exposes the server to the network: give an access token (--token)",
                self.bind
            )));
        }
        if self.budget.max_live == 0 {
            return Err(AppError::BadRequest(
                "the budget must allow at least one live session".into(),
            ));
        }
        Ok(())
    }

    /// Whether a request's `Host` header names this server: any IP address, `localhost` (and
    /// `*.localhost`) on a loopback or the unspecified address, or one of
    /// [`Config::allowed_hosts`].
    pub fn host_allowed(&self, host: &str) -> bool {
        let name = if let Some(rest) = host.strip_prefix('[') {
            rest.split(']').next().unwrap_or("")
        } else {
            host.rsplit_once(':').map_or(host, |(h, port)| {
                if port.bytes().all(|b| b.is_ascii_digit()) {
                    h
                } else {
                    host
                }
            })
        };
        let name = name.trim_end_matches('.').to_ascii_lowercase();
        if name.parse::<IpAddr>().is_ok() {
            return true;
        }
        // `localhost` reaches the server when it listens on a loopback address, or on every
        // address (0.0.0.0, ::), which includes loopback.
        let local = self.bind.is_loopback() || self.bind.is_unspecified();
        if local && (name == "localhost" || name.ends_with(".localhost")) {
            return true;
        }
        self.allowed_hosts
            .iter()
            .any(|h| h.trim_end_matches('.').eq_ignore_ascii_case(&name))
    }
}
