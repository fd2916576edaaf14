//! Tests that run the real `ibps` binary.

mod teach;
