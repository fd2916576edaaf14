//! The server's connections: the accept loop with its cap, the timeouts on reading a request's
//! headers and body, and the early refusal of requests without the server's token.
//!
//! A client that opens connections and sends its headers slowly (or never) holds a file
//! descriptor each: without bounds, enough of them exhaust the process's open files and nobody is
//! served. So every connection must deliver its request headers within
//! [`ConnLimits::header_timeout`] (also between two requests on a kept-alive connection), and a
//! request body within [`ConnLimits::body_timeout`]; at most [`ConnLimits::max_connections`] are
//! open at once, and a connection beyond them is answered at once with a 503 and closed. A request
//! without the server's token is refused as soon as its headers are read, before its body is
//! read, and its connection is closed after the 401.

use std::convert::Infallible;
use std::sync::Arc;
use std::time::Duration;

use axum::Router;
use axum::body::Body;
use axum::extract::{Request, State};
use axum::http::{HeaderValue, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use http_body_util::BodyExt;
use hyper_util::rt::{TokioIo, TokioTimer};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{Semaphore, watch};
use tower::ServiceExt;

use crate::error::{AppError, AppResult};

/// Bounds on the server's connections.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConnLimits {
    /// Most time a connection may take to send a request's headers (from its opening, or from
    /// the end of the previous response on a kept-alive connection).
    pub header_timeout: Duration,
    /// Most time a request may take to send its body.
    pub body_timeout: Duration,
    /// Most connections open at once (kept below the process's open-file limit, see
    /// [`ConnLimits::effective_max`]).
    pub max_connections: usize,
}

impl Default for ConnLimits {
    fn default() -> Self {
        ConnLimits {
            header_timeout: Duration::from_secs(10),
            body_timeout: Duration::from_secs(60),
            max_connections: 1024,
        }
    }
}

/// File descriptors kept for everything but connections (the database, its journal, standard
/// streams, the runtime), below the open-file limit.
const RESERVED_FDS: usize = 64;

/// The soft limit on open files of this process (Linux's `/proc/self/limits`), when known.
fn open_file_limit() -> Option<usize> {
    let limits = std::fs::read_to_string("/proc/self/limits").ok()?;
    let line = limits.lines().find(|l| l.starts_with("Max open files"))?;
    line.split_whitespace().nth(3)?.parse().ok()
}

impl ConnLimits {
    /// The cap on connections in force: [`ConnLimits::max_connections`], but at most the open-file
    /// limit less a reserve, so that the server always has descriptors left for its database and
    /// for refusing one more connection.
    pub fn effective_max(&self) -> usize {
        let cap = open_file_limit().map_or(usize::MAX, |n| n.saturating_sub(RESERVED_FDS));
        self.max_connections.min(cap).max(1)
    }
}

/// The answer to a connection beyond the cap: written at once, then the connection is closed.
const FULL: &[u8] = b"HTTP/1.1 503 Service Unavailable\r\ncontent-type: application/json\r\nconnection: close\r\nretry-after: 1\r\ncontent-length: 97\r\n\r\n{\"error\":\"this server has as many open connections as it allows: try again shortly\",\"status\":503}";

async fn refuse(stream: TcpStream) {
    // Best effort, and bounded: one write into the socket's empty buffer, then the connection
    // is dropped (closed).
    if tokio::time::timeout(Duration::from_secs(1), stream.writable())
        .await
        .is_ok_and(|r| r.is_ok())
    {
        let _ = stream.try_write(FULL);
    }
}

/// Completes once `rx` says the server is closing (never, if the sender is gone first).
async fn until_closing(mut rx: watch::Receiver<bool>) {
    loop {
        if *rx.borrow_and_update() {
            return;
        }
        if rx.changed().await.is_err() {
            std::future::pending::<()>().await;
        }
    }
}

/// Serves `app` on `listener` within `limits` until `shutdown` completes; then stops accepting,
/// lets the requests in flight finish (closing idle connections) and returns.
///
/// # Errors
/// None today: a failed accept (for example the open-file limit reached by other descriptors)
/// is retried after a pause.
pub async fn serve_limited(
    listener: TcpListener,
    app: Router,
    limits: ConnLimits,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> AppResult<()> {
    let max = limits.effective_max();
    let slots = Arc::new(Semaphore::new(max));
    let (closing, closed) = watch::channel(false);
    let mut shutdown = std::pin::pin!(shutdown);
    loop {
        let accepted = tokio::select! {
            () = &mut shutdown => break,
            a = listener.accept() => a,
        };
        let stream = match accepted {
            Ok((stream, _)) => stream,
            Err(e) => {
                eprintln!("ibps-web: accepting a connection failed: {e}");
                tokio::time::sleep(Duration::from_millis(50)).await;
                continue;
            }
        };
        let Ok(permit) = Arc::clone(&slots).try_acquire_owned() else {
            tokio::spawn(refuse(stream));
            continue;
        };
        let _ = stream.set_nodelay(true);
        let app = app.clone();
        let closed = closed.clone();
        tokio::spawn(async move {
            let service = hyper::service::service_fn(move |req: Request<hyper::body::Incoming>| {
                let app = app.clone();
                async move { Ok::<_, Infallible>(app.oneshot(req.map(Body::new)).await.into_response()) }
            });
            let mut builder = hyper::server::conn::http1::Builder::new();
            builder
                .timer(TokioTimer::new())
                .header_read_timeout(limits.header_timeout);
            let conn = builder.serve_connection(TokioIo::new(stream), service);
            let mut conn = std::pin::pin!(conn);
            tokio::select! {
                _ = conn.as_mut() => {}
                () = until_closing(closed) => {
                    conn.as_mut().graceful_shutdown();
                    let _ = conn.await;
                }
            }
            drop(permit);
        });
    }
    let _ = closing.send(true);
    // Wait for the connections to finish their requests in flight.
    let _ = slots.acquire_many(max as u32).await;
    Ok(())
}

/// How much of a request's body [`read_body_in_time`] reads, and for how long.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BodyLimits {
    /// Most bytes.
    pub max_bytes: usize,
    /// Most time ([`ConnLimits::body_timeout`]).
    pub timeout: Duration,
}

/// Middleware: reads the request's body within [`BodyLimits`], so that a client trickling its
/// body does not hold the server's worker; a body late is a 408, one too large a 413, and the
/// connection is closed after either.
pub async fn read_body_in_time(
    State(limits): State<BodyLimits>,
    req: Request,
    next: Next,
) -> Response {
    let (parts, body) = req.into_parts();
    let (limit, timeout) = (limits.max_bytes, limits.timeout);
    let collected =
        tokio::time::timeout(timeout, http_body_util::Limited::new(body, limit).collect()).await;
    let bytes = match collected {
        Ok(Ok(c)) => c.to_bytes(),
        Ok(Err(e)) if e.is::<http_body_util::LengthLimitError>() => {
            return closing(AppError::TooLarge(format!(
                "request body too large: the limit is {limit} bytes"
            )));
        }
        Ok(Err(e)) => return closing(AppError::BadRequest(format!("reading the body: {e}"))),
        Err(_) => {
            return closing(AppError::Timeout(format!(
                "the request's body did not arrive within {} s",
                timeout.as_secs()
            )));
        }
    };
    next.run(Request::from_parts(parts, Body::from(bytes)))
        .await
}

/// An error response after which the connection is closed.
pub fn closing(e: AppError) -> Response {
    let mut resp = e.into_response();
    resp.headers_mut()
        .insert(header::CONNECTION, HeaderValue::from_static("close"));
    resp
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_refusal_is_a_whole_http_response() {
        let text = std::str::from_utf8(FULL).unwrap();
        let (head, body) = text.split_once("\r\n\r\n").unwrap();
        let length: usize = head
            .lines()
            .find_map(|l| l.strip_prefix("content-length: "))
            .unwrap()
            .parse()
            .unwrap();
        assert_eq!(length, body.len());
        let v: serde_json::Value = serde_json::from_str(body).unwrap();
        assert_eq!(v["status"], 503);
    }
}
