//! Grasp stability by the Intrinsic Stiffness Matrix (paper §2; the formulas in `docs/ism.md`).
//!
//! [`contact`] builds each contact's curvature matrices (Eqs. 1–2) and stiffness K_c (Eq. 4);
//! [`compliance`] gives k_n, k_t, k_θ (Hertz/Mindlin/Lubkin); [`ism`] assembles K_o (Eqs. 5–6), the mass matrix
//! and the generalised eigenvalues; [`pinch`] builds the two-finger nozzle pinch; [`eig`] is the fixed-size solver.

pub mod compliance;
pub mod contact;
/// The eigenvalue solvers, a module of their own below every layer ([`crate::eig`]; `geometry` uses them too).
pub use crate::eig;
pub mod error;
pub mod ism;
pub mod pinch;
pub mod pull;

pub use compliance::{Compliance, ComplianceSource, Material, StiffnessOverride};
pub use contact::{Contact, ContactModel, ContactStiffness};
pub use error::{ContactError, ScoreError};
pub use ism::{ContactPencil, Grasp, MassProperties, Metric, ScoreOptions, Stability, StabilityClass, evaluate};
pub use pinch::{FingerShape, Fingertip, PinchParams, PinchScorer, WallSite, evaluate_pinch, pinch_body, pinch_grasp};
