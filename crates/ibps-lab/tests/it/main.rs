//! Integration tests of ibps-lab: sweeps are reproducible, resumable and shardable.

mod records;
mod sweeps;
