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
    let filter_warning = filter_warning(&a);
    if let Some(w) = filter_warning.as_ref().filter(|_| verbosity != Verbosity::Quiet) {
        eprintln!("warning: {w}");
    }
    let run_opts = live::RunOptions { frames: a.frames, every: a.every, track: !a.no_track };
    let on_frame = |o: &FrameOutcome| {
        if let Some(w) = out.as_mut() {
            let (target, gripper) = (&cfg.target.name, &cfg.gripper.name);
            let mut v = live::frame_json(&name, o.frame, o.dropped, o.result.as_ref(), o.tracked, target, gripper);
            if let Some(f) = &filters {
                v["depth_filters"] = f.clone();
            }
            if let Some(w) = &filter_warning {
                match v["warnings"].as_array_mut() {
                    Some(all) => all.push(w.as_str().into()),
                    None => v["warnings"] = serde_json::json!([w]),
                }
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
