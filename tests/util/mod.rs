//! Shared by the integration tests (`mod util;`): the synthetic scenes they render, and running the binary for
//! JSON lines.

use nozzle_grasp::models::Target;
use nozzle_grasp::synth::SynthParams;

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
    SynthParams { resolution, seed, ..SynthParams::lab(target, distance, tilt, tilt_azimuth) }
}

/// Runs the binary with `args`, which must succeed, and returns its stdout's JSON lines and its stderr.
#[allow(dead_code)] // Not every test binary that includes this module uses it.
pub fn json_lines(args: &[&std::ffi::OsStr]) -> (Vec<serde_json::Value>, String) {
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_nozzle-grasp")).args(args).output().expect("binary runs");
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "{err}");
    let lines = String::from_utf8_lossy(&o.stdout).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    (lines, err)
}
