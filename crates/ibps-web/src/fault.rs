//! The test hook that injects a failure into one session's engine ([`Fault`]).

/// A failure injected into one session's engine, to show that it stays inside that session.
///
/// Only a server whose [`crate::Config::inject_faults`] is set (tests; no flag of `ibps teach`
/// sets it) injects them, into the sessions named after them: `inject-panic` panics while the
/// learner chooses demonstration 1 or later (as Policy Iteration once did on an MDP with
/// overflowing features), `inject-nan` renders those demonstrations with a NaN feature.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    /// The learner panics.
    Panic,
    /// The learner's rendition holds a NaN.
    NonFinite,
}

impl Fault {
    /// The fault a session of this name gets, on a server that injects faults.
    pub fn for_name(name: &str) -> Option<Fault> {
        match name {
            "inject-panic" => Some(Fault::Panic),
            "inject-nan" => Some(Fault::NonFinite),
            _ => None,
        }
    }
}
