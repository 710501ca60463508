//! `live` (feature `realsense`): the planner on a camera or a recording, frame by frame.

use super::*;

#[cfg(feature = "realsense")]
pub(crate) fn run_live(a: LiveArgs, verbosity: Verbosity) -> Result<(), Failure> {
    use nozzle_grasp::live::{self, GraspTracker, Source, SourceOptions};
    use std::io::Write;
    let cfg = plan_config(&a.models)?;
    let resolution = a
        .resolution
        .split_once('x')
        .and_then(|(w, h)| Some((w.parse().ok()?, h.parse().ok()?)))
        .ok_or_else(|| input_failure(format!("--resolution: expected WxH, got '{}'", a.resolution)))?;
    let opts = SourceOptions { bag: a.bag.clone(), serial: a.serial.clone(), resolution, fps: a.fps };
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
    let mut tracker = GraspTracker::default();
    let (mut seen, mut processed, mut with_grasp) = (0usize, 0usize, 0usize);
    let mut times = Vec::new();
    loop {
        if a.frames.is_some_and(|n| processed >= n) {
            break;
        }
        let frame = match source.next_frame() {
            Ok(Some(f)) => f,
            Ok(None) => break,
            Err(e) => return Err(input_failure(format!("{name}: {e}"))),
        };
        seen += 1;
        if (seen - 1) % a.every.max(1) != 0 {
            continue;
        }
        processed += 1;
        let result = nozzle_grasp::plan::plan(&frame.cloud, &cfg);
        let tracked = result.as_ref().ok().and_then(|p| tracker.update(&p.grasps));
        if let Ok(p) = &result {
            with_grasp += 1;
            times.push(p.timing_ms.total);
        }
        let v = live::frame_json(
            &name,
            &frame,
            source.dropped,
            result.as_ref(),
            tracked,
            &cfg.target.name,
            &cfg.gripper.name,
        );
        if let Some(w) = out.as_mut() {
            let line = serde_json::to_string(&v).expect("serialisable");
            if writeln!(w, "{line}").and_then(|_| w.flush()).is_err() {
                break;
            }
        }
        if verbosity != Verbosity::Quiet {
            let msg = match (&result, tracked) {
                (Ok(p), Some((k, changed))) => {
                    let g = &p.grasps[k];
                    format!(
                        "frame {}: grasp #{} {}, TCP [{:.1}, {:.1}, {:.1}] mm, ψ {:+.0}°, λ_min {:.3e}, {:.0} ms",
                        frame.number,
                        k + 1,
                        if changed { "(new)" } else { "(held)" },
                        g.pose.position[0] * 1e3,
                        g.pose.position[1] * 1e3,
                        g.pose.position[2] * 1e3,
                        g.psi.to_degrees(),
                        g.stability.lambda_min,
                        p.timing_ms.total
                    )
                }
                (Ok(_), None) => format!("frame {}: no grasp", frame.number),
                (Err(e), _) => format!("frame {}: {e}", frame.number),
            };
            if to_stdout { eprintln!("{msg}") } else { println!("{msg}") }
        }
    }
    let qs = nozzle_grasp::stats::quantiles(times.iter().copied(), &[0.5, 0.95]);
    let summary = format!(
        "{name}: {processed} frames processed ({seen} received, {} dropped), grasp on {with_grasp}; plan time median {:.1} ms, p95 {:.1} ms{}",
        source.dropped,
        qs[0],
        qs[1],
        if live::INTERRUPTED.load(std::sync::atomic::Ordering::SeqCst) { "; interrupted" } else { "" }
    );
    if verbosity != Verbosity::Quiet {
        eprintln!("{summary}");
    }
    Ok(())
}
