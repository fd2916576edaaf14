//! Secrets: the session-secret header, constant-time comparison and random identifiers.

use crate::error::{AppError, AppResult};

/// The header that carries a session's secret.
pub const SESSION_SECRET_HEADER: &str = "x-session-secret";

/// Compares two byte strings in time independent of where they differ.
pub fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// `n` random bytes from the operating system, as hex (for ids, secrets and default seeds).
///
/// # Errors
/// [`AppError::Internal`] if `/dev/urandom` cannot be read.
pub fn random_hex(n: usize) -> AppResult<String> {
    use std::io::Read;
    let mut buf = vec![0u8; n];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut buf))
        .map_err(|e| AppError::Internal(format!("cannot read /dev/urandom: {e}")))?;
    Ok(buf.iter().map(|b| format!("{b:02x}")).collect())
}
