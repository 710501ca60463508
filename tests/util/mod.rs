//! Shared by the integration tests (`mod util;`): the synthetic scenes they render.

use nozzle_grasp::models::Target;
use nozzle_grasp::synth::{Background, SensorModel, SynthParams};

/// A full-view synthetic D435 frame of `target` in front of the lab wall and floor, at `distance` (m), tilted by
/// `tilt` (rad) toward `tilt_azimuth` (rad), with the default sensor and no flaws.
pub fn lab_scene(
    target: &Target,
    distance: f64,
    tilt: f64,
    tilt_azimuth: f64,
    resolution: (usize, usize),
    seed: u64,
) -> SynthParams {
    SynthParams {
        target: target.clone(),
        distance,
        tilt,
        tilt_azimuth,
        closeup: false,
        background: Background::Lab,
        resolution,
        seed,
        sensor: SensorModel::default(),
        flaws: Default::default(),
    }
}
