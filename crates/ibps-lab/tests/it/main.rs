//! Integration tests of ibps-lab: sweeps are reproducible, resumable and shardable.

mod committed;
mod peers;
mod records;
mod sweeps;
