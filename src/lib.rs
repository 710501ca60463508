//! nozzle-grasp: grasp a spent rocket stage by the rim of its engine nozzle with a two-finger gripper.
//!
//! The stages, in the order the data flows (see README.md): read the cloud → preprocess → local geometry →
//! rim segmentation → candidate grasps → scoring (stability [`score`], reachability) → selection → report.
//! [`plan::plan`] runs them all on a cloud; [`report`] writes its answer. The stability core is [`score`] (the
//! Intrinsic Stiffness Matrix measure of Mavrakis, Hao & Gao 2021); [`models`], [`gripper`] and
//! [`reachability::Setup`] hold the world as data; [`sweep`] is the paper's sensitivity analysis.

#![warn(missing_docs)]

pub mod batch;
pub mod cloud;
pub mod contacts_file;
pub mod eig;
pub mod error;
pub mod eval;
pub mod geometry;
pub mod grasp;
pub mod gripper;
pub mod isa;
pub mod kinematics;
pub mod live;
pub mod models;
pub mod picture;
pub mod plan;
pub mod reachability;
pub mod report;
pub mod score;
pub mod segment;
pub mod select;
pub mod sim;
pub mod stats;
pub mod sweep;
pub mod synth;
pub mod track;

// The front door: the types most callers need, at the crate root.
pub use cloud::PointCloud;
pub use cloud::io::read as read_cloud;
pub use error::{InputError, ScoreError};
pub use gripper::Gripper;
pub use models::Target;
pub use plan::{Plan, PlanConfig, PlanError, TargetChoice, plan};
pub use reachability::Setup;
pub use score::{Grasp, Stability, StabilityClass, evaluate};
pub use segment::{NoRim, Rim};
