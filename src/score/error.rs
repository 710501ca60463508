//! The scoring core's errors: invalid contacts and what stops a score.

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
    Spectrum(#[from] super::eig::EigenError),
}

/// A value outside its domain: which field and why.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct ValueError(pub String);

impl From<ValueError> for String {
    fn from(e: ValueError) -> Self {
        e.0
    }
}
