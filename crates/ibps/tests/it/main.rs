//! Integration tests of the engine: the paper's statements, determinism and learning.

mod dead_ends;
mod feature_candidates;
mod paper;
mod scale;
mod session;
