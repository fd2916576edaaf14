//! The `ibps` binary, run for real in temporary directories.

mod lab;
mod run_cmd;
mod teach;
