//! `live`: the planner frame by frame with tracking, on a recording (`--replay`) or, with the `realsense` feature,
//! a camera or librealsense's playback of a `.bag`.

use super::*;

pub(crate) fn run_live(a: LiveArgs, verbosity: Verbosity) -> Result<(), Failure> {
    use nozzle_grasp::live::{self, FrameOutcome};
    use std::io::Write;
    let cfg = plan_config(&a.models)?;
    let name = match (&a.replay, &a.bag) {
        (Some(p), _) | (None, Some(p)) => p.display().to_string(),
        (None, None) => "live".to_string(),
    };
    let mut out: Option<Box<dyn Write>> = match &a.json_lines {
        Some(p) if p.as_os_str() == "-" => Some(Box::new(std::io::stdout().lock())),
        Some(p) => Some(Box::new(std::io::BufWriter::new(
            std::fs::File::create(p).map_err(|e| input_failure(format!("{}: {e}", p.display())))?,
        ))),
        None => None,
    };
    let to_stdout = a.json_lines.as_deref() == Some(Path::new("-"));
    let filters = filters_named(&a);
    let run_opts = live::RunOptions { frames: a.frames, every: a.every, track: !a.no_track };
    let on_frame = |o: &FrameOutcome| {
        if let Some(w) = out.as_mut() {
            let (target, gripper) = (&cfg.target.name, &cfg.gripper.name);
            let mut v = live::frame_json(&name, o.frame, o.dropped, o.result.as_ref(), o.tracked, target, gripper);
            if let Some(f) = &filters {
                v["depth_filters"] = f.clone();
            }
            if writeln!(w, "{}", serde_json::to_string(&v).expect("serialisable")).and_then(|_| w.flush()).is_err() {
                return false;
            }
        }
        if verbosity != Verbosity::Quiet {
            if to_stdout { eprintln!("{}", o.line()) } else { println!("{}", o.line()) }
        }
        true
    };
    live::install_interrupt_handler();
    let summary = match &a.replay {
        Some(rec) => {
            let sel = nozzle_grasp::cloud::recording::Selection {
                topic: a.topic.clone(),
                start_s: a.start,
                end_s: a.end,
                ..Default::default()
            };
            live::replay(rec, &sel, &cfg, run_opts, on_frame)?
        }
        None => device(&a, &cfg, run_opts, on_frame, &name)?,
    };
    if verbosity != Verbosity::Quiet {
        eprintln!("{name}: {summary}");
    }
    Ok(())
}

#[cfg(feature = "realsense")]
fn device(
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
fn device(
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
fn filters_named(a: &LiveArgs) -> Option<serde_json::Value> {
    let mut f = a.filters.clone();
    f.sort();
    f.dedup();
    (!f.is_empty() && a.replay.is_none()).then(|| serde_json::to_value(f).expect("serialisable"))
}

#[cfg(not(feature = "realsense"))]
fn filters_named(_: &LiveArgs) -> Option<serde_json::Value> {
    None
}
