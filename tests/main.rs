//! The integration tests, one binary: each module is one area (readers, geometry, segmentation, the planner, the
//! command line, …); `util` holds what several of them build (the lab scene). Two tests live in binaries of their
//! own: `stream_memory` (it measures the process's RSS) and `live` (feature `realsense`).

mod util;

mod cli;
mod cloud_io;
mod geometry;
mod ism_claims;
mod kinematics;
mod pictures;
mod plan;
mod recording;
mod segment;
mod simulate;
mod synth;
mod verify;
