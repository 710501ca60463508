//! The part of `live` that needs librealsense (the `realsense` feature): a camera or librealsense's `.bag`
//! playback, and its depth filters; without the feature, the message that says so.

use super::*;

#[cfg(feature = "realsense")]
pub(crate) fn device(
    a: &LiveArgs,
    cfg: &nozzle_grasp::plan::PlanConfig,
    run_opts: nozzle_grasp::live::RunOptions,
    on_frame: impl FnMut(&nozzle_grasp::live::FrameOutcome) -> bool,
    name: &str,
) -> Result<nozzle_grasp::live::RunSummary, Failure> {
    use nozzle_grasp::live::{self, Source, SourceOptions};
    let filters = a.filters.clone();
    let opts =
        SourceOptions { bag: a.bag.clone(), serial: a.serial.clone(), resolution: a.resolution, fps: a.fps, filters };
    let mut source = Source::open(&opts).map_err(|e| input_failure(e.to_string()))?;
    live::run(&mut source, cfg, run_opts, on_frame).map_err(|e| input_failure(format!("{name}: {e}")))
}

#[cfg(not(feature = "realsense"))]
pub(crate) fn device(
    a: &LiveArgs,
    _: &nozzle_grasp::plan::PlanConfig,
    _: nozzle_grasp::live::RunOptions,
    _: impl FnMut(&nozzle_grasp::live::FrameOutcome) -> bool,
    _: &str,
) -> Result<nozzle_grasp::live::RunSummary, Failure> {
    let what = if a.bag.is_some() { "--bag (librealsense's playback)" } else { "a live camera" };
    Err(input_failure(format!(
        "{what} needs the `realsense` feature (cargo build --features realsense); without it, replay a recording \
         with --replay REC.bag|REC.db3|REC.mcap"
    )))
}

/// The depth filters applied, in the order applied, for the report (`None` without any).
#[cfg(feature = "realsense")]
pub(crate) fn filters_named(a: &LiveArgs) -> Option<serde_json::Value> {
    let f = nozzle_grasp::live::DepthFilter::in_order(&a.filters);
    (!f.is_empty() && a.replay.is_none()).then(|| serde_json::to_value(f).expect("serialisable"))
}

#[cfg(not(feature = "realsense"))]
pub(crate) fn filters_named(_: &LiveArgs) -> Option<serde_json::Value> {
    None
}

/// The warning each frame's report carries about the depth filters applied ([`nozzle_grasp::live::filter_warning`]).
#[cfg(feature = "realsense")]
pub(crate) fn filter_warning(a: &LiveArgs) -> Option<String> {
    a.replay.is_none().then(|| nozzle_grasp::live::filter_warning(&a.filters)).flatten()
}

#[cfg(not(feature = "realsense"))]
pub(crate) fn filter_warning(_: &LiveArgs) -> Option<String> {
    None
}
