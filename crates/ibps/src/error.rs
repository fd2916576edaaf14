//! The core's one error type.

use std::fmt;

/// Where in an input something is wrong: a path into a JSON document or a table.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Place(pub String);

impl fmt::Display for Place {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.0.is_empty() {
            f.write_str("(top level)")
        } else {
            f.write_str(&self.0)
        }
    }
}

/// Everything that can go wrong in the core library.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// An MDP or utility description is invalid; `place` names the state, action or index.
    #[error("{place}: {message}")]
    Invalid {
        /// Where the problem is (for example `transitions[3][1][0]`).
        place: Place,
        /// What is wrong, with the numbers.
        message: String,
    },
    /// A transition row or the start distribution does not sum to one.
    #[error("{place}: probabilities sum to {sum}, not 1 (tolerance 1e-6)")]
    NotNormalized {
        /// Where the row is.
        place: Place,
        /// The sum found.
        sum: f64,
    },
    /// A file could not be read or parsed; wraps the inner error with the file's name.
    #[error("{file}: {source}")]
    File {
        /// The file's path as given.
        file: String,
        /// What went wrong inside it.
        #[source]
        source: Box<Error>,
    },
    /// A JSON document is malformed.
    #[error("line {line}, column {column}: {message}")]
    Json {
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// The parser's message.
        message: String,
    },
    /// An I/O error.
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// A setting is out of its range.
    #[error("invalid setting `{name}`: {message}")]
    Config {
        /// The setting's name.
        name: &'static str,
        /// Why it is invalid.
        message: String,
    },
    /// No point of the unit sphere explains the judgments under the agent's noise model.
    #[error(
        "no utility on the unit sphere is consistent with the {n_judgments} judgments under the noise model {noise}: \
         the agent's model tolerates no mistake this large; use a larger M (or a noise model with full support)"
    )]
    Inconsistent {
        /// How many judgments the archive holds.
        n_judgments: usize,
        /// The noise model's name and parameter.
        noise: String,
    },
    /// An operation was called out of turn (for example `tell` before the first demonstration).
    #[error("out of turn: {0}")]
    OutOfTurn(String),
    /// A vector has the wrong length.
    #[error("{what} has length {got}, expected {expected}")]
    Dimension {
        /// What vector.
        what: &'static str,
        /// Its length.
        got: usize,
        /// The length wanted.
        expected: usize,
    },
}

impl Error {
    /// An [`Error::Invalid`] at `place`.
    pub fn invalid(place: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Invalid {
            place: Place(place.into()),
            message: message.into(),
        }
    }

    /// Wraps this error with the name of the file it came from.
    pub fn in_file(self, file: impl Into<String>) -> Self {
        Error::File {
            file: file.into(),
            source: Box::new(self),
        }
    }
}

/// The core's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;
