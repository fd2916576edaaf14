//! The `ibps` binary, run for real in temporary directories.

mod hostile;
mod lab;
mod mdp_cmd;
mod peers;
mod pool_cmd;
mod run_cmd;
mod teach;
