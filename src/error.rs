//! Error types. Library functions return these; the CLI maps them to messages and exit codes.

use std::path::PathBuf;

/// Why a contact cannot be scored as a single Hertzian point contact, or what it lacks.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ContactError {
    /// L_A + L_B is singular (a conforming contact, or a planar pad where the planar model does not apply).
    #[error("contact {index}: not a single Hertzian contact: {reason}")]
    Singular {
        /// Index of the contact in the grasp.
        index: usize,
        /// What makes it singular.
        reason: String,
    },
    /// L_A + L_B is indefinite: a two-point (or edge) contact.
    #[error("contact {index}: not a single Hertzian contact: {reason}")]
    NotSingleContact {
        /// Index of the contact in the grasp.
        index: usize,
        /// Why.
        reason: String,
    },
    /// The contact's stiffness cannot be computed from what was given.
    #[error("contact {index}: no contact stiffness: {reason}")]
    NeedsStiffness {
        /// Index of the contact in the grasp.
        index: usize,
        /// What is missing.
        reason: String,
    },
    /// A value is out of its domain (non-positive force, non-unit normal, …).
    #[error("contact {index}: {field}: {reason}")]
    Invalid {
        /// Index of the contact in the grasp.
        index: usize,
        /// The offending field.
        field: &'static str,
        /// Why it is invalid.
        reason: String,
    },
}

/// Errors of the scoring core.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScoreError {
    /// A contact is invalid.
    #[error(transparent)]
    Contact(#[from] ContactError),
    /// The target's mass properties are not physical.
    #[error("target mass properties: {0}")]
    Mass(String),
    /// The grasp has no contacts.
    #[error("a grasp needs at least one contact")]
    NoContacts,
    /// The stiffness spectrum could not be computed (a NaN in it, or a solve that did not converge).
    #[error("stability spectrum: {0}")]
    Spectrum(#[from] crate::score::eig::EigenError),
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
