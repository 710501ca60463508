//! The RealSense device and librealsense's `.bag` playback (cargo feature `realsense`).
//!
//! Built on `realsense-sys` (the C API of the realsense-rust project): realsense-rust's safe wrapper does not give
//! access to the playback device, which non-real-time playback needs. Playback of a `.bag` is non-real-time, so no
//! frame is dropped however slow the planner; live capture keeps only the newest frame (the pipeline's queue) and
//! counts the frames it skipped from the frame numbers.

use std::ffi::{CStr, CString};
use std::path::PathBuf;
use std::ptr;

use realsense_sys as sys;

use std::sync::atomic::Ordering;

use super::{Frame, INTERRUPTED};
use crate::cloud::{Intrinsics, io::depth_to_cloud};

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
    /// librealsense's depth post-processing, applied in [`DepthFilter`]'s order whatever the order given.
    pub filters: Vec<DepthFilter>,
}

/// librealsense's depth post-processing blocks, as the RealSense Viewer offers them (default settings), in the
/// order librealsense recommends applying them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, serde::Serialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum DepthFilter {
    /// Decimation (magnitude 2: half the width and height, intrinsics scaled).
    Decimation,
    /// Edge-preserving spatial smoothing.
    Spatial,
    /// Temporal smoothing over the last frames.
    Temporal,
    /// Hole filling from the neighbours.
    HoleFilling,
}

impl DepthFilter {
    /// `filters` in the order they are applied ([`DepthFilter`]'s), each once.
    pub fn in_order(filters: &[DepthFilter]) -> Vec<DepthFilter> {
        let mut f = filters.to_vec();
        f.sort();
        f.dedup();
        f
    }

    /// What this filter does to the depth the rim is measured from, where that moves the measurement
    /// (README, Live camera, gives the sizes measured on a synthetic bag).
    pub fn caveat(self) -> &'static str {
        match self {
            DepthFilter::Decimation => {
                "decimation takes a median of each 2×2 block, which moves the lip's edges where a block straddles \
                 them (the rim reads wider)"
            }
            DepthFilter::Spatial => {
                "spatial smoothing blends depth across steps below its threshold: the lip's edges move and the \
                 bore's contour bends"
            }
            DepthFilter::Temporal => {
                "temporal smoothing blends successive frames: a moving target's rim lags behind it"
            }
            DepthFilter::HoleFilling => {
                "hole filling invents depth where there was none: beside a lip with nothing behind it, the \
                 exterior test then rejects the rim"
            }
        }
    }
}

/// The warning each frame's report carries when `filters` are applied: what each does to the rim's measurement.
/// With decimation and spatial smoothing the measured radius and contour are biased beyond their reported σ.
pub fn filter_warning(filters: &[DepthFilter]) -> Option<String> {
    let f = DepthFilter::in_order(filters);
    (!f.is_empty()).then(|| {
        let each: Vec<&str> = f.iter().map(|k| k.caveat()).collect();
        format!(
            "librealsense's depth filters change what the rim is measured from ({}); the measured radius and \
             contour can be off by more than their reported σ: plan unfiltered frames where the frame rate allows",
            each.join("; ")
        )
    })
}

/// One processing block with the queue its output goes to.
struct Block {
    block: *mut sys::rs2_processing_block,
    queue: *mut sys::rs2_frame_queue,
}

impl Block {
    unsafe fn new(kind: DepthFilter) -> Result<Self, LiveError> {
        let mut err = ptr::null_mut();
        // SAFETY: creates a block and a one-frame queue, both released in Drop.
        unsafe {
            let block = match kind {
                DepthFilter::Decimation => sys::rs2_create_decimation_filter_block(&mut err),
                DepthFilter::Spatial => sys::rs2_create_spatial_filter_block(&mut err),
                DepthFilter::Temporal => sys::rs2_create_temporal_filter_block(&mut err),
                DepthFilter::HoleFilling => sys::rs2_create_hole_filling_filter_block(&mut err),
            };
            check("rs2_create_*_filter_block", err)?;
            let queue = sys::rs2_create_frame_queue(1, &mut err);
            check("rs2_create_frame_queue", err)?;
            let b = Self { block, queue };
            sys::rs2_start_processing_queue(block, queue, &mut err);
            check("rs2_start_processing_queue", err)?;
            Ok(b)
        }
    }

    /// Processes `f` (whose reference it takes) and returns the output frame (to be released by the caller).
    unsafe fn apply(&self, f: *mut sys::rs2_frame) -> Result<*mut sys::rs2_frame, LiveError> {
        let mut err = ptr::null_mut();
        // SAFETY: f is a live frame whose ownership moves to the block; the output is waited for in its queue.
        unsafe {
            sys::rs2_process_frame(self.block, f, &mut err);
            check("rs2_process_frame", err)?;
            let out = sys::rs2_wait_for_frame(self.queue, 5000, &mut err);
            check("rs2_wait_for_frame", err)?;
            Ok(out)
        }
    }
}

impl Drop for Block {
    fn drop(&mut self) {
        // SAFETY: each handle was created in new() and is released once.
        unsafe {
            sys::rs2_delete_processing_block(self.block);
            sys::rs2_delete_frame_queue(self.queue);
        }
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
    /// The depth filters, in order.
    blocks: Vec<Block>,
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
                blocks: Vec::new(),
                dropped: 0,
            };
            for k in DepthFilter::in_order(&opts.filters) {
                s.blocks.push(Block::new(k)?);
            }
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
                let mut f = f;
                for b in &self.blocks {
                    f = b.apply(f)?;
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
