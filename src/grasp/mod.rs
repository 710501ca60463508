//! Candidate grasps around the fitted rim ([`candidates`]) and their collision check ([`collision`]).

pub mod candidates;
pub mod collision;

pub use candidates::{Candidate, CandidateParams, ContactPoint, Side, rim_frame, tcp_pose};
pub use collision::{Collision, CollisionParams, Obstacles};
