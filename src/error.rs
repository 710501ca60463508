//! Error types. Library functions return these; the CLI maps them to messages and exit codes.

use std::path::PathBuf;

// The scoring core's errors live with it (it depends on nothing else in the crate); re-exported here.
pub use crate::score::error::{ContactError, ScoreError, ValueError};

/// A file's content does not parse as its format: what is wrong (the reader adds the path).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct FormatError(pub String);

impl From<FormatError> for String {
    fn from(e: FormatError) -> Self {
        e.0
    }
}

/// Errors reading a model or input file: always names the file.
#[derive(Debug, thiserror::Error)]
pub enum InputError {
    /// The file could not be read.
    #[error("{path}: cannot read: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file's content is malformed or out of range.
    #[error("{path}: {message}")]
    Invalid {
        /// The file (or a model name).
        path: PathBuf,
        /// What is wrong, naming the field.
        message: String,
    },
    /// A named model does not exist.
    #[error("unknown {kind} '{name}'; known: {known}")]
    UnknownModel {
        /// Model kind (target, material, …).
        kind: &'static str,
        /// The name asked for.
        name: String,
        /// The names available.
        known: String,
    },
}

impl InputError {
    /// A malformed-content error for `path`.
    pub fn invalid(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        Self::Invalid { path: path.into(), message: message.into() }
    }
}
