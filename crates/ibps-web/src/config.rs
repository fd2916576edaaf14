//! [`Config`]: how the server runs (address, token, body limit, session limits, speculation).

use std::net::IpAddr;

use crate::error::{AppError, AppResult};
use crate::session::{Fault, Limits};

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
    /// ([`crate::session::Session::speculate`]). Costs CPU; off by default, on in `ibps teach`.
    pub speculate: bool,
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
            max_body: 2 * 1024 * 1024,
            limits: Limits::default(),
            speculate: false,
            inject_faults: false,
        }
    }
}

impl Config {
    /// The fault injected into a session of this name, if this server injects faults.
    pub fn fault_for(&self, name: &str) -> Option<Fault> {
        self.inject_faults.then(|| Fault::for_name(name)).flatten()
    }

    /// Checks the security rules: a non-loopback address needs a token; a token is not empty.
    ///
    /// # Errors
    /// [`AppError::BadRequest`] explaining the rule.
    pub fn check(&self) -> AppResult<()> {
        if let Some(t) = &self.token
            && t.len() < 8
        {
            return Err(AppError::BadRequest(
                "the access token must have at least 8 characters".into(),
            ));
        }
        if !self.bind.is_loopback() && self.token.is_none() {
            return Err(AppError::BadRequest(format!(
                "binding {} (not a loopback address) exposes the server to the network: give an access token (--token)",
                self.bind
            )));
        }
        Ok(())
    }
}
