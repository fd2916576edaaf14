//! Integration tests of the web server: the API through tower's `oneshot`, a crash of the real
//! binary, a loopback load test, and the page in a real headless Chromium.

mod api;
mod browser;
mod bugs;
mod choice;
mod common;
mod containment;
mod http;
mod load;
mod pool;
