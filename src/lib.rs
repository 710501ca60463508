//! nozzle-grasp: grasp a spent rocket stage by the rim of its engine nozzle with a two-finger gripper.
//!
//! The stages, in the order the data flows (see README.md): read the cloud → preprocess → local geometry →
//! rim segmentation → candidate grasps → scoring (stability [`score`], reachability) → selection → report.
//! This version holds the scoring core: [`score`] (the Intrinsic Stiffness Matrix stability measure of
//! Mavrakis, Hao & Gao 2021), [`models`] (targets and materials as data), [`contacts_file`] (the N-contact JSON
//! input) and [`sweep`] (the paper's one-at-a-time sensitivity analysis).

#![warn(missing_docs)]

pub mod cloud;
pub mod contacts_file;
pub mod error;
pub mod eval;
pub mod geometry;
pub mod grasp;
pub mod gripper;
pub mod kinematics;
pub mod models;
pub mod plan;
pub mod reachability;
pub mod report;
pub mod score;
pub mod segment;
pub mod select;
pub mod sweep;
pub mod synth;
