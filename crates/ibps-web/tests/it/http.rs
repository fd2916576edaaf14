//! A minimal blocking HTTP/1.1 client over a loopback socket (shared with the CLI's crash test),
//! so the real-socket tests need no HTTP client dependency.

#![allow(dead_code)]

use std::io::{Read, Write};
use std::net::TcpStream;

use serde_json::Value;

/// A server's address, e.g. `127.0.0.1:8080`.
#[derive(Debug, Clone)]
pub struct Http {
    pub addr: String,
}

impl Http {
    /// From a URL printed by `ibps teach`.
    pub fn from_url(url: &str) -> Http {
        let rest = url.trim().strip_prefix("http://").expect("an http URL");
        Http {
            addr: rest.split(['/', '#']).next().unwrap().to_string(),
        }
    }

    /// Sends one request; returns the status and the body as JSON (or a JSON string).
    pub fn send(
        &self,
        method: &str,
        path: &str,
        body: Option<&Value>,
        secret: Option<&str>,
    ) -> (u16, Value) {
        let mut stream = TcpStream::connect(&self.addr).expect("the server accepts connections");
        let body = body.map(Value::to_string).unwrap_or_default();
        let mut req = format!(
            "{method} {path} HTTP/1.1\r\nHost: {}\r\nConnection: close\r\n",
            self.addr
        );
        if !body.is_empty() {
            req.push_str("Content-Type: application/json\r\n");
        }
        if let Some(s) = secret {
            req.push_str(&format!("X-Session-Secret: {s}\r\n"));
        }
        req.push_str(&format!("Content-Length: {}\r\n\r\n{body}", body.len()));
        stream.write_all(req.as_bytes()).unwrap();
        let mut raw = Vec::new();
        stream.read_to_end(&mut raw).unwrap();
        let text = String::from_utf8_lossy(&raw);
        let (head, body) = text.split_once("\r\n\r\n").expect("an HTTP response");
        let status = head
            .split(' ')
            .nth(1)
            .and_then(|s| s.parse().ok())
            .expect("a status code");
        let body = if head
            .to_ascii_lowercase()
            .contains("transfer-encoding: chunked")
        {
            dechunk(body)
        } else {
            body.to_string()
        };
        (
            status,
            serde_json::from_str(&body).unwrap_or(Value::String(body)),
        )
    }
}

fn dechunk(mut s: &str) -> String {
    let mut out = String::new();
    while let Some((size, rest)) = s.split_once("\r\n") {
        let n = usize::from_str_radix(size.trim(), 16).unwrap_or(0);
        if n == 0 {
            break;
        }
        out.push_str(&rest[..n]);
        s = &rest[n + 2..];
    }
    out
}
