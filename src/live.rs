//! Live camera mode (cargo feature `realsense`): depth frames from a RealSense device or a recorded `.bag`, through
//! librealsense's own pipeline, into the planner's organized-frame path, one report per processed frame.
//!
//! Built on `realsense-sys` (the C API of the realsense-rust project): realsense-rust's safe wrapper does not give
//! access to the playback device, which non-real-time playback needs. Playback of a `.bag` is non-real-time, so no
//! frame is dropped however slow the planner; live capture keeps only the newest frame (the pipeline's queue) and
//! counts the frames it skipped from the frame numbers.

use std::ffi::{CStr, CString};
use std::path::{Path, PathBuf};
use std::ptr;
use std::sync::atomic::{AtomicBool, Ordering};

use realsense_sys as sys;

use crate::cloud::{Intrinsics, PointCloud, io::depth_to_cloud};
use crate::plan::Plan;
pub use crate::track::GraspTracker;

/// Why the live source stopped or could not start.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// A librealsense call failed.
    #[error("librealsense: {call}: {message}")]
    RealSense {
        /// The function.
        call: &'static str,
        /// librealsense's message.
        message: String,
    },
    /// The recording does not exist or is not a bag.
    #[error("{0}: {1}")]
    File(PathBuf, String),
    /// A frame that is not 16-bit depth.
    #[error("the stream is not Z16 depth")]
    NotDepth,
}

/// Where frames come from and how.
#[derive(Debug, Clone, PartialEq)]
pub struct SourceOptions {
    /// A recorded `.bag` to play back (non-real-time); `None`: a live device.
    pub bag: Option<PathBuf>,
    /// Serial number of the device (live; any when `None`).
    pub serial: Option<String>,
    /// Depth resolution (live).
    pub resolution: (usize, usize),
    /// Frame rate (live).
    pub fps: usize,
}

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

/// Turns an rs2_error into a [`LiveError`] (and frees it).
fn check(call: &'static str, err: *mut sys::rs2_error) -> Result<(), LiveError> {
    if err.is_null() {
        return Ok(());
    }
    // SAFETY: err is a live rs2_error from the call just made; the message is copied before the error is freed.
    let message = unsafe {
        let m = sys::rs2_get_error_message(err);
        let s = if m.is_null() { String::new() } else { CStr::from_ptr(m).to_string_lossy().into_owned() };
        sys::rs2_free_error(err);
        s
    };
    Err(LiveError::RealSense { call, message })
}

/// A running librealsense pipeline.
pub struct Source {
    ctx: *mut sys::rs2_context,
    pipe: *mut sys::rs2_pipeline,
    config: *mut sys::rs2_config,
    profile: *mut sys::rs2_pipeline_profile,
    playback: Option<*mut sys::rs2_device>,
    opts: SourceOptions,
    last_number: Option<u64>,
    /// Frames the live device produced that were not processed (skipped for newer ones).
    pub dropped: u64,
}

// SAFETY: the librealsense handles are used from one thread at a time (the Source is moved, not shared).
unsafe impl Send for Source {}

impl Source {
    /// Starts the pipeline on the bag or the device.
    pub fn open(opts: &SourceOptions) -> Result<Self, LiveError> {
        if let Some(b) = &opts.bag
            && !b.is_file()
        {
            return Err(LiveError::File(b.clone(), "no such recording".into()));
        }
        let mut err = ptr::null_mut();
        // SAFETY: plain librealsense C calls; every handle is checked before use and released in Drop.
        unsafe {
            let ctx = sys::rs2_create_context(sys::RS2_API_VERSION as i32, &mut err);
            check("rs2_create_context", err)?;
            let mut s = Self {
                ctx,
                pipe: ptr::null_mut(),
                config: ptr::null_mut(),
                profile: ptr::null_mut(),
                playback: None,
                opts: opts.clone(),
                last_number: None,
                dropped: 0,
            };
            s.start()?;
            Ok(s)
        }
    }

    unsafe fn start(&mut self) -> Result<(), LiveError> {
        let mut err = ptr::null_mut();
        // SAFETY: the context is live; handles are stored in self and released in stop()/Drop.
        unsafe {
            self.pipe = sys::rs2_create_pipeline(self.ctx, &mut err);
            check("rs2_create_pipeline", err)?;
            self.config = sys::rs2_create_config(&mut err);
            check("rs2_create_config", err)?;
            match &self.opts.bag {
                Some(bag) => {
                    let c = CString::new(bag.to_string_lossy().as_bytes())
                        .map_err(|_| LiveError::File(bag.clone(), "path holds a NUL byte".into()))?;
                    sys::rs2_config_enable_device_from_file_repeat_option(self.config, c.as_ptr(), 0, &mut err);
                    check("rs2_config_enable_device_from_file", err)?;
                    sys::rs2_config_enable_stream(
                        self.config,
                        sys::rs2_stream_RS2_STREAM_DEPTH,
                        -1,
                        0,
                        0,
                        sys::rs2_format_RS2_FORMAT_Z16,
                        0,
                        &mut err,
                    );
                    check("rs2_config_enable_stream", err)?;
                }
                None => {
                    if let Some(serial) = &self.opts.serial {
                        let c = CString::new(serial.as_bytes()).unwrap_or_default();
                        sys::rs2_config_enable_device(self.config, c.as_ptr(), &mut err);
                        check("rs2_config_enable_device", err)?;
                    }
                    let (w, h) = self.opts.resolution;
                    sys::rs2_config_enable_stream(
                        self.config,
                        sys::rs2_stream_RS2_STREAM_DEPTH,
                        -1,
                        w as i32,
                        h as i32,
                        sys::rs2_format_RS2_FORMAT_Z16,
                        self.opts.fps as i32,
                        &mut err,
                    );
                    check("rs2_config_enable_stream", err)?;
                }
            }
            self.profile = sys::rs2_pipeline_start_with_config(self.pipe, self.config, &mut err);
            check("rs2_pipeline_start", err)?;
            if self.opts.bag.is_some() {
                let dev = sys::rs2_pipeline_profile_get_device(self.profile, &mut err);
                check("rs2_pipeline_profile_get_device", err)?;
                sys::rs2_playback_device_set_real_time(dev, 0, &mut err);
                check("rs2_playback_device_set_real_time", err)?;
                self.playback = Some(dev);
            }
        }
        Ok(())
    }

    unsafe fn stop(&mut self) {
        let mut err = ptr::null_mut();
        // SAFETY: each handle is released once and nulled.
        unsafe {
            if !self.pipe.is_null() {
                sys::rs2_pipeline_stop(self.pipe, &mut err);
                if !err.is_null() {
                    sys::rs2_free_error(err);
                }
            }
            if let Some(d) = self.playback.take() {
                sys::rs2_delete_device(d);
            }
            if !self.profile.is_null() {
                sys::rs2_delete_pipeline_profile(self.profile);
                self.profile = ptr::null_mut();
            }
            if !self.config.is_null() {
                sys::rs2_delete_config(self.config);
                self.config = ptr::null_mut();
            }
            if !self.pipe.is_null() {
                sys::rs2_delete_pipeline(self.pipe);
                self.pipe = ptr::null_mut();
            }
        }
    }

    /// Whether the source plays a recording.
    pub fn is_playback(&self) -> bool {
        self.opts.bag.is_some()
    }

    /// The next depth frame; `Ok(None)` at the end of a recording or on Ctrl-C. A live device that stops
    /// delivering (unplugged) is waited for and restarted, with a message on stderr, until it returns or Ctrl-C.
    pub fn next_frame(&mut self) -> Result<Option<Frame>, LiveError> {
        loop {
            if INTERRUPTED.load(Ordering::SeqCst) {
                return Ok(None);
            }
            let mut err = ptr::null_mut();
            let mut frames: *mut sys::rs2_frame = ptr::null_mut();
            // SAFETY: the pipeline is live; the composite frame is released below.
            let got = unsafe { sys::rs2_pipeline_try_wait_for_frames(self.pipe, &mut frames, 1000, &mut err) };
            if !err.is_null() {
                // SAFETY: err came from the call above.
                unsafe { sys::rs2_free_error(err) };
            }
            if got == 0 || frames.is_null() {
                if let Some(dev) = self.playback {
                    let mut err = ptr::null_mut();
                    // SAFETY: the playback device handle is live while the pipeline runs.
                    let status = unsafe { sys::rs2_playback_device_get_current_status(dev, &mut err) };
                    check("rs2_playback_device_get_current_status", err)?;
                    if status == sys::rs2_playback_status_RS2_PLAYBACK_STATUS_STOPPED {
                        return Ok(None);
                    }
                    continue;
                }
                eprintln!("no frame for 1 s: is the camera connected? retrying (Ctrl-C to stop)");
                // SAFETY: stop releases the handles; start makes new ones.
                unsafe {
                    self.stop();
                    std::thread::sleep(std::time::Duration::from_millis(500));
                    if let Err(e) = self.start() {
                        eprintln!("restart failed: {e}");
                        std::thread::sleep(std::time::Duration::from_millis(500));
                    }
                }
                continue;
            }
            // SAFETY: frames is a live composite frame; it is released after the depth frame is copied out.
            let result = unsafe { self.depth_from(frames) };
            // SAFETY: releases the composite taken above.
            unsafe { sys::rs2_release_frame(frames) };
            match result? {
                Some(f) => {
                    if let Some(last) = self.last_number
                        && !self.is_playback()
                        && f.number > last + 1
                    {
                        self.dropped += f.number - last - 1;
                    }
                    self.last_number = Some(f.number);
                    return Ok(Some(f));
                }
                None => continue,
            }
        }
    }

    unsafe fn depth_from(&self, frames: *mut sys::rs2_frame) -> Result<Option<Frame>, LiveError> {
        let mut err = ptr::null_mut();
        // SAFETY: frames is a live composite; each extracted frame is released before returning.
        unsafe {
            let n = sys::rs2_embedded_frames_count(frames, &mut err);
            check("rs2_embedded_frames_count", err)?;
            for k in 0..n {
                let f = sys::rs2_extract_frame(frames, k, &mut err);
                check("rs2_extract_frame", err)?;
                let is_depth =
                    sys::rs2_is_frame_extendable_to(f, sys::rs2_extension_RS2_EXTENSION_DEPTH_FRAME, &mut err);
                if check("rs2_is_frame_extendable_to", err).is_err() || is_depth == 0 {
                    sys::rs2_release_frame(f);
                    continue;
                }
                let out = Self::copy_depth(f);
                sys::rs2_release_frame(f);
                return out.map(Some);
            }
        }
        Ok(None)
    }

    unsafe fn copy_depth(f: *mut sys::rs2_frame) -> Result<Frame, LiveError> {
        let mut err = ptr::null_mut();
        // SAFETY: f is a live depth frame; its data holds height rows of stride bytes.
        unsafe {
            let w = sys::rs2_get_frame_width(f, &mut err) as usize;
            check("rs2_get_frame_width", err)?;
            let h = sys::rs2_get_frame_height(f, &mut err) as usize;
            check("rs2_get_frame_height", err)?;
            let stride = sys::rs2_get_frame_stride_in_bytes(f, &mut err) as usize;
            check("rs2_get_frame_stride_in_bytes", err)?;
            let units = sys::rs2_depth_frame_get_units(f, &mut err) as f64;
            check("rs2_depth_frame_get_units", err)?;
            let number = sys::rs2_get_frame_number(f, &mut err);
            check("rs2_get_frame_number", err)?;
            let timestamp_ms = sys::rs2_get_frame_timestamp(f, &mut err);
            check("rs2_get_frame_timestamp", err)?;
            let profile = sys::rs2_get_frame_stream_profile(f, &mut err);
            check("rs2_get_frame_stream_profile", err)?;
            let mut intr: sys::rs2_intrinsics = std::mem::zeroed();
            sys::rs2_get_video_stream_intrinsics(profile, &mut intr, &mut err);
            check("rs2_get_video_stream_intrinsics", err)?;
            let data = sys::rs2_get_frame_data(f, &mut err) as *const u8;
            check("rs2_get_frame_data", err)?;
            if data.is_null() || stride < 2 * w {
                return Err(LiveError::NotDepth);
            }
            let mut depth = Vec::with_capacity(w * h);
            for row in 0..h {
                let line = std::slice::from_raw_parts(data.add(row * stride), 2 * w);
                depth.extend(line.chunks_exact(2).map(|b| u16::from_le_bytes([b[0], b[1]])));
            }
            let i = Intrinsics {
                fx: intr.fx as f64,
                fy: intr.fy as f64,
                cx: intr.ppx as f64,
                cy: intr.ppy as f64,
                depth_scale: if units > 0.0 { units } else { 0.001 },
                width: w,
                height: h,
            };
            Ok(Frame { cloud: depth_to_cloud(&depth, w, h, &i), number, timestamp_ms })
        }
    }
}

impl Drop for Source {
    fn drop(&mut self) {
        // SAFETY: releases the pipeline handles, then the context, once.
        unsafe {
            self.stop();
            if !self.ctx.is_null() {
                sys::rs2_delete_context(self.ctx);
            }
        }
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
                    match p.rim_search {
                        crate::plan::RimSearchKind::Tracked => " (rim tracked)",
                        crate::plan::RimSearchKind::Reacquired => " (rim lost, reacquired)",
                        crate::plan::RimSearchKind::Full => "",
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
    /// Stopped by Ctrl-C.
    pub interrupted: bool,
}

impl std::fmt::Display for RunSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} frames processed ({} received, {} dropped), grasp on {}; plan time median {:.1} ms, p95 {:.1} ms; \
             rim tracked on {}{}{}",
            self.processed,
            self.seen,
            self.dropped,
            self.with_grasp,
            self.plan_ms[0],
            self.plan_ms[1],
            self.rim_tracked,
            if self.rim_tracked > 0 { format!(" (median {:.1} ms)", self.tracked_plan_ms[0]) } else { String::new() },
            if self.interrupted { "; interrupted" } else { "" }
        )
    }
}

/// The per-frame loop: plans the selected frames of `source` with `cfg`, keeps the chosen grasp steady with a
/// [`GraspTracker`], and hands each processed frame to `on_frame`, which returns `false` to stop. Ends at the
/// source's end, after `opts.frames`, or on Ctrl-C ([`INTERRUPTED`]).
pub fn run(
    source: &mut Source,
    cfg: &crate::plan::PlanConfig,
    opts: RunOptions,
    mut on_frame: impl FnMut(&FrameOutcome) -> bool,
) -> Result<RunSummary, LiveError> {
    let mut tracker = GraspTracker::default();
    let mut rims = crate::track::RimTracker::default();
    rims.disabled = !opts.track;
    let mut s = RunSummary::default();
    let (mut times, mut tracked_times) = (Vec::new(), Vec::new());
    while opts.frames.is_none_or(|n| s.processed < n) {
        let Some(frame) = source.next_frame()? else { break };
        s.seen += 1;
        if (s.seen - 1) % opts.every.max(1) != 0 {
            continue;
        }
        s.processed += 1;
        let result = rims.plan(&frame.cloud, cfg);
        let tracked = result.as_ref().ok().and_then(|p| tracker.update(&p.grasps));
        if let Ok(p) = &result {
            s.with_grasp += 1;
            times.push(p.timing_ms.total);
            if p.rim_search == crate::plan::RimSearchKind::Tracked {
                s.rim_tracked += 1;
                tracked_times.push(p.timing_ms.total);
            }
        }
        if !on_frame(&FrameOutcome { frame: &frame, result: &result, tracked, dropped: source.dropped }) {
            break;
        }
    }
    let q = crate::stats::quantiles(times, &[0.5, 0.95]);
    s.plan_ms = [q[0], q[1]];
    let q = crate::stats::quantiles(tracked_times, &[0.5, 0.95]);
    s.tracked_plan_ms = [q[0], q[1]];
    s.dropped = source.dropped;
    s.interrupted = INTERRUPTED.load(Ordering::SeqCst);
    Ok(s)
}

/// Whether a path looks like a RealSense recording.
pub fn is_bag(p: &Path) -> bool {
    p.extension().is_some_and(|e| e.eq_ignore_ascii_case("bag"))
}
