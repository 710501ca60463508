//! Live mode: depth frames, one at a time, into the planner's organized-frame path with the rim and grasp trackers,
//! one report per processed frame. The frames come from a RealSense device or librealsense's playback of a `.bag`
//! (cargo feature `realsense`, [`Source`]), or from any recording the default build reads ([`replay`]: `.bag`,
//! `.db3`, `.mcap`), through the same loop ([`Live`]).

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

use crate::cloud::PointCloud;
use crate::plan::Plan;
pub use crate::track::GraspTracker;

#[cfg(feature = "realsense")]
mod device;
#[cfg(feature = "realsense")]
pub use device::{DepthFilter, LiveError, Source, SourceOptions, filter_warning};

/// One depth frame as an organized cloud.
#[derive(Debug, Clone)]
pub struct Frame {
    /// The organized cloud (camera optical frame, m) with the stream's intrinsics.
    pub cloud: PointCloud,
    /// librealsense's frame number.
    pub number: u64,
    /// Frame timestamp (ms).
    pub timestamp_ms: f64,
}

/// Set by Ctrl-C (SIGINT) once [`install_interrupt_handler`] ran.
pub static INTERRUPTED: AtomicBool = AtomicBool::new(false);

extern "C" fn on_sigint(_: libc::c_int) {
    INTERRUPTED.store(true, Ordering::SeqCst);
}

/// Makes Ctrl-C set [`INTERRUPTED`] instead of killing the process, so the loop can stop cleanly.
pub fn install_interrupt_handler() {
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        libc::signal(libc::SIGINT, on_sigint as *const () as libc::sighandler_t);
    }
}

/// The live record for one frame: the plan report plus frame number, timestamp, drops and the tracked choice.
pub fn frame_json(
    input: &str,
    frame: &Frame,
    dropped: u64,
    plan: Result<&Plan, &crate::plan::PlanError>,
    tracked: Option<(usize, bool)>,
    target: &str,
    gripper: &str,
) -> serde_json::Value {
    let mut v = match plan {
        Ok(p) => serde_json::to_value(crate::report::Report {
            input: input.into(),
            frame: None,
            target: target.into(),
            gripper: gripper.into(),
            plan: p,
        })
        .expect("reports serialise"),
        Err(e) => crate::report::failure_json(input, target, gripper, e),
    };
    v["frame"] = frame.number.into();
    v["timestamp_ms"] = frame.timestamp_ms.into();
    v["frames_dropped"] = dropped.into();
    if let Some((k, changed)) = tracked {
        v["tracked"] = serde_json::json!({ "rank": k + 1, "changed": changed });
    }
    v
}

/// One processed frame, as [`run`] hands it to its caller.
pub struct FrameOutcome<'a> {
    /// The frame.
    pub frame: &'a Frame,
    /// The plan, or why none.
    pub result: &'a Result<Plan, crate::plan::PlanError>,
    /// The tracker's choice: (index into the grasps, changed since the last frame).
    pub tracked: Option<(usize, bool)>,
    /// Frames the source has dropped so far.
    pub dropped: u64,
}

impl FrameOutcome<'_> {
    /// The one-line human summary of the frame.
    pub fn line(&self) -> String {
        let n = self.frame.number;
        match (self.result, self.tracked) {
            (Ok(p), Some((k, changed))) => {
                let g = &p.grasps[k];
                format!(
                    "frame {n}: grasp #{} {}, TCP [{:.1}, {:.1}, {:.1}] mm, ψ {:+.0}°, λ_min {:.3e}, {:.0} ms{}",
                    k + 1,
                    if changed { "(new)" } else { "(held)" },
                    g.pose.position[0] * 1e3,
                    g.pose.position[1] * 1e3,
                    g.pose.position[2] * 1e3,
                    g.psi.to_degrees(),
                    g.stability.lambda_min,
                    p.timing_ms.total,
                    match (p.rim_search, p.grasp_search) {
                        (crate::plan::RimSearchKind::Tracked, crate::plan::GraspSearchKind::Held) => {
                            " (rim tracked, grasps held)"
                        }
                        (crate::plan::RimSearchKind::Tracked, _) => " (rim tracked)",
                        (crate::plan::RimSearchKind::Reacquired, _) => " (rim lost, reacquired)",
                        (crate::plan::RimSearchKind::Full, _) => "",
                    }
                )
            }
            (Ok(_), None) => format!("frame {n}: no grasp"),
            (Err(e), _) => format!("frame {n}: {e}"),
        }
    }
}

/// Which frames [`run`] plans: at most `frames` of them, every `every`-th received.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RunOptions {
    /// Stop after this many processed frames.
    pub frames: Option<usize>,
    /// Plan every N-th frame received (1: all).
    pub every: usize,
    /// Seed each frame's rim search from the last frame's rim ([`crate::track::RimTracker`]).
    pub track: bool,
}

/// What a [`run`] did.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RunSummary {
    /// Frames received.
    pub seen: usize,
    /// Frames planned.
    pub processed: usize,
    /// Planned frames with a grasp.
    pub with_grasp: usize,
    /// Frames the source dropped.
    pub dropped: u64,
    /// Median and 95th percentile of the plan time of frames with a grasp (ms).
    pub plan_ms: [f64; 2],
    /// Frames with a grasp whose rim was tracked from the last frame's.
    pub rim_tracked: usize,
    /// Median and 95th percentile of their plan time (ms; NaN when none).
    pub tracked_plan_ms: [f64; 2],
    /// Frames with a grasp whose grasps were the last frame's, checked again ([`crate::plan::GraspSearchKind::Held`]).
    pub grasps_held: usize,
    /// Median and 95th percentile of their plan time (ms; NaN when none).
    pub held_plan_ms: [f64; 2],
    /// Stopped by Ctrl-C.
    pub interrupted: bool,
}

impl std::fmt::Display for RunSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} frames processed ({} received, {} dropped), grasp on {}; plan time median {:.1} ms, p95 {:.1} ms; \
             rim tracked on {}{}, grasps held on {}{}{}",
            self.processed,
            self.seen,
            self.dropped,
            self.with_grasp,
            self.plan_ms[0],
            self.plan_ms[1],
            self.rim_tracked,
            if self.rim_tracked > 0 { format!(" (median {:.1} ms)", self.tracked_plan_ms[0]) } else { String::new() },
            self.grasps_held,
            if self.grasps_held > 0 { format!(" (median {:.1} ms)", self.held_plan_ms[0]) } else { String::new() },
            if self.interrupted { "; interrupted" } else { "" }
        )
    }
}

/// The per-frame loop's state: the rim and grasp trackers and the statistics. [`run`] (a device or librealsense's
/// playback) and [`replay`] (a recording read in pure Rust) drive it.
pub struct Live<'a> {
    cfg: &'a crate::plan::PlanConfig,
    opts: RunOptions,
    tracker: GraspTracker,
    rims: crate::track::RimTracker,
    summary: RunSummary,
    times: Vec<f64>,
    tracked_times: Vec<f64>,
    held_times: Vec<f64>,
}

impl<'a> Live<'a> {
    /// A loop planning with `cfg`, choosing frames by `opts`.
    pub fn new(cfg: &'a crate::plan::PlanConfig, opts: RunOptions) -> Self {
        let mut rims = crate::track::RimTracker::default();
        rims.disabled = !opts.track;
        Self {
            cfg,
            opts,
            tracker: GraspTracker::default(),
            rims,
            summary: RunSummary::default(),
            times: Vec::new(),
            tracked_times: Vec::new(),
            held_times: Vec::new(),
        }
    }

    /// Whether the loop wants more frames (`opts.frames` not reached, no Ctrl-C).
    pub fn wants_more(&self) -> bool {
        self.opts.frames.is_none_or(|n| self.summary.processed < n) && !INTERRUPTED.load(Ordering::SeqCst)
    }

    /// Takes one received frame: plans it when it is one of the `every`-th and hands it to `on_frame` (with the
    /// source's drop count), whose `false` means stop. Returns whether to go on.
    pub fn take(&mut self, frame: &Frame, dropped: u64, on_frame: &mut dyn FnMut(&FrameOutcome) -> bool) -> bool {
        let s = &mut self.summary;
        s.seen += 1;
        s.dropped = dropped;
        if (s.seen - 1) % self.opts.every.max(1) != 0 {
            return true;
        }
        s.processed += 1;
        let result = self.rims.plan(&frame.cloud, self.cfg);
        let tracked = result.as_ref().ok().and_then(|p| self.tracker.update(&p.grasps));
        if let Ok(p) = &result {
            s.with_grasp += 1;
            self.times.push(p.timing_ms.total);
            if p.rim_search == crate::plan::RimSearchKind::Tracked {
                s.rim_tracked += 1;
                self.tracked_times.push(p.timing_ms.total);
            }
            if p.grasp_search == crate::plan::GraspSearchKind::Held {
                s.grasps_held += 1;
                self.held_times.push(p.timing_ms.total);
            }
        }
        on_frame(&FrameOutcome { frame, result: &result, tracked, dropped }) && self.wants_more()
    }

    /// The run's summary.
    pub fn finish(mut self) -> RunSummary {
        let q = crate::stats::quantiles(std::mem::take(&mut self.times), &[0.5, 0.95]);
        self.summary.plan_ms = [q[0], q[1]];
        let q = crate::stats::quantiles(std::mem::take(&mut self.tracked_times), &[0.5, 0.95]);
        self.summary.tracked_plan_ms = [q[0], q[1]];
        let q = crate::stats::quantiles(std::mem::take(&mut self.held_times), &[0.5, 0.95]);
        self.summary.held_plan_ms = [q[0], q[1]];
        self.summary.interrupted = INTERRUPTED.load(Ordering::SeqCst);
        self.summary
    }
}

/// The per-frame loop on a device or librealsense's playback: plans the selected frames of `source` with `cfg`,
/// keeps the chosen grasp steady with a [`GraspTracker`], and hands each processed frame to `on_frame`, which
/// returns `false` to stop. Ends at the source's end, after `opts.frames`, or on Ctrl-C ([`INTERRUPTED`]).
#[cfg(feature = "realsense")]
pub fn run(
    source: &mut Source,
    cfg: &crate::plan::PlanConfig,
    opts: RunOptions,
    mut on_frame: impl FnMut(&FrameOutcome) -> bool,
) -> Result<RunSummary, LiveError> {
    let mut live = Live::new(cfg, opts);
    while live.wants_more() {
        let Some(frame) = source.next_frame()? else { break };
        if !live.take(&frame, source.dropped, &mut on_frame) {
            break;
        }
    }
    Ok(live.finish())
}

/// The same loop on a recording read without librealsense (`.bag`, `.db3`, `.mcap`; [`crate::cloud::recording`]):
/// the frames `sel` selects, in order, none dropped. A frame's number is its index on the topic, its timestamp the
/// header stamp.
pub fn replay(
    path: &Path,
    sel: &crate::cloud::recording::Selection,
    cfg: &crate::plan::PlanConfig,
    opts: RunOptions,
    mut on_frame: impl FnMut(&FrameOutcome) -> bool,
) -> Result<RunSummary, crate::error::InputError> {
    let rec = crate::cloud::recording::Recording::open(path)?;
    let mut live = Live::new(cfg, opts);
    rec.for_each_frame(sel, &mut |f| {
        let frame = Frame { cloud: f.cloud, number: f.index as u64, timestamp_ms: f.stamp_s * 1e3 };
        live.take(&frame, 0, &mut on_frame)
    })?;
    Ok(live.finish())
}

/// Whether a path looks like a RealSense recording.
pub fn is_bag(p: &Path) -> bool {
    p.extension().is_some_and(|e| e.eq_ignore_ascii_case("bag"))
}
