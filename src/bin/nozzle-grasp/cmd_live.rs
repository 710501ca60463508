//! `live` (feature `realsense`): the planner on a camera or a recording, frame by frame.

use super::*;

#[cfg(feature = "realsense")]
pub(crate) fn run_live(a: LiveArgs, verbosity: Verbosity) -> Result<(), Failure> {
    use nozzle_grasp::live::{self, Source, SourceOptions};
    use std::io::Write;
    let cfg = plan_config(&a.models)?;
    let opts = SourceOptions { bag: a.bag.clone(), serial: a.serial.clone(), resolution: a.resolution, fps: a.fps };
    live::install_interrupt_handler();
    let mut source = Source::open(&opts).map_err(|e| input_failure(e.to_string()))?;
    let name = a.bag.as_ref().map_or_else(|| "live".to_string(), |b| b.display().to_string());
    let mut out: Option<Box<dyn Write>> = match &a.json_lines {
        Some(p) if p.as_os_str() == "-" => Some(Box::new(std::io::stdout().lock())),
        Some(p) => Some(Box::new(std::io::BufWriter::new(
            std::fs::File::create(p).map_err(|e| input_failure(format!("{}: {e}", p.display())))?,
        ))),
        None => None,
    };
    let to_stdout = a.json_lines.as_deref() == Some(Path::new("-"));
    let run_opts = live::RunOptions { frames: a.frames, every: a.every, track: !a.no_track };
    let summary = live::run(&mut source, &cfg, run_opts, |o| {
        if let Some(w) = out.as_mut() {
            let v = live::frame_json(
                &name,
                o.frame,
                o.dropped,
                o.result.as_ref(),
                o.tracked,
                &cfg.target.name,
                &cfg.gripper.name,
            );
            let line = serde_json::to_string(&v).expect("serialisable");
            if writeln!(w, "{line}").and_then(|_| w.flush()).is_err() {
                return false;
            }
        }
        if verbosity != Verbosity::Quiet {
            if to_stdout { eprintln!("{}", o.line()) } else { println!("{}", o.line()) }
        }
        true
    })
    .map_err(|e| input_failure(format!("{name}: {e}")))?;
    if verbosity != Verbosity::Quiet {
        eprintln!("{name}: {summary}");
    }
    Ok(())
}
