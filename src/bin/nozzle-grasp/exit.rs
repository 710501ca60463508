//! Exit codes and the failure a command returns.

use super::*;

/// Exit code for bad input (unreadable or malformed file, invalid contact, unknown model).
pub(crate) const EXIT_INPUT: u8 = 2;

/// Exit code for an unreachable pose.
pub(crate) const EXIT_UNREACHABLE: u8 = 3;

/// Exit code of `plan` when no rim is found.
pub(crate) const EXIT_NO_RIM: u8 = 4;

/// Exit code of `plan` when a rim is found but no valid grasp.
pub(crate) const EXIT_NO_GRASP: u8 = 5;

/// Exit code of `simulate` when the grasp slips under a profile.
pub(crate) const EXIT_SLIPS: u8 = 6;

pub(crate) struct Failure {
    pub(crate) message: String,
    pub(crate) code: u8,
}

impl From<InputError> for Failure {
    fn from(e: InputError) -> Self {
        Self { message: e.to_string(), code: EXIT_INPUT }
    }
}

pub(crate) fn input_failure(message: String) -> Failure {
    Failure { message, code: EXIT_INPUT }
}
