//! The live path without a camera (feature `realsense`): synthetic depth frames are recorded to a .bag through
//! librealsense's software device and recorder, then played back through `nozzle-grasp live --bag`, which must give
//! the rim and a grasp matching the truth on every frame.
#![cfg(feature = "realsense")]

use std::ffi::CString;
use std::os::raw::{c_char, c_int, c_void};
use std::ptr;

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use nozzle_grasp::eval::grasp_error;
use nozzle_grasp::models;
use nozzle_grasp::synth;

mod util;
use realsense_sys as sys;

/// rs_internal.h (not bound by realsense-sys).
#[repr(C)]
struct VideoStream {
    kind: sys::rs2_stream,
    index: c_int,
    uid: c_int,
    width: c_int,
    height: c_int,
    fps: c_int,
    bpp: c_int,
    fmt: sys::rs2_format,
    intrinsics: sys::rs2_intrinsics,
}

#[repr(C)]
struct SoftwareVideoFrame {
    pixels: *mut c_void,
    deleter: Option<unsafe extern "C" fn(*mut c_void)>,
    stride: c_int,
    bpp: c_int,
    timestamp: f64,
    domain: sys::rs2_timestamp_domain,
    frame_number: c_int,
    profile: *const sys::rs2_stream_profile,
    depth_units: f32,
}

unsafe extern "C" {
    fn rs2_create_software_device(error: *mut *mut sys::rs2_error) -> *mut sys::rs2_device;
    fn rs2_software_device_add_sensor(
        dev: *mut sys::rs2_device,
        name: *const c_char,
        error: *mut *mut sys::rs2_error,
    ) -> *mut sys::rs2_sensor;
    fn rs2_software_sensor_add_video_stream_ex(
        sensor: *mut sys::rs2_sensor,
        stream: VideoStream,
        is_default: c_int,
        error: *mut *mut sys::rs2_error,
    ) -> *mut sys::rs2_stream_profile;
    fn rs2_software_sensor_add_read_only_option(
        sensor: *mut sys::rs2_sensor,
        option: sys::rs2_option,
        val: f32,
        error: *mut *mut sys::rs2_error,
    );
    fn rs2_software_sensor_on_video_frame(
        sensor: *mut sys::rs2_sensor,
        frame: SoftwareVideoFrame,
        error: *mut *mut sys::rs2_error,
    ) -> c_int;
}

fn ok(call: &str, err: *mut sys::rs2_error) {
    if !err.is_null() {
        // SAFETY: err came from the call just made.
        let m = unsafe { std::ffi::CStr::from_ptr(sys::rs2_get_error_message(err)).to_string_lossy().into_owned() };
        panic!("{call}: {m}");
    }
}

unsafe extern "C" fn keep(_: *mut c_void) {}
unsafe extern "C" fn ignore(f: *mut sys::rs2_frame, _: *mut c_void) {
    // SAFETY: the recorder hands us a frame reference to release.
    unsafe { sys::rs2_release_frame(f) };
}

/// Records `frames` (Z16 depth, 1 mm units) with intrinsics `i` into `path`, LZ4-compressed when `compress` (as
/// the RealSense Viewer records).
fn record_bag(path: &std::path::Path, frames: &[Vec<u16>], i: &nozzle_grasp::cloud::Intrinsics, compress: bool) {
    let mut err = ptr::null_mut();
    // SAFETY: librealsense C calls in their documented order; the pixel buffers outlive the recording.
    unsafe {
        let dev = rs2_create_software_device(&mut err);
        ok("create_software_device", err);
        let name = CString::new("Depth").unwrap();
        let sensor = rs2_software_device_add_sensor(dev, name.as_ptr(), &mut err);
        ok("add_sensor", err);
        let intr = sys::rs2_intrinsics {
            width: i.width as c_int,
            height: i.height as c_int,
            ppx: i.cx as f32,
            ppy: i.cy as f32,
            fx: i.fx as f32,
            fy: i.fy as f32,
            model: sys::rs2_distortion_RS2_DISTORTION_BROWN_CONRADY,
            coeffs: [0.0; 5],
        };
        let stream = VideoStream {
            kind: sys::rs2_stream_RS2_STREAM_DEPTH,
            index: 0,
            uid: 0,
            width: i.width as c_int,
            height: i.height as c_int,
            fps: 30,
            bpp: 2,
            fmt: sys::rs2_format_RS2_FORMAT_Z16,
            intrinsics: intr,
        };
        let profile = rs2_software_sensor_add_video_stream_ex(sensor, stream, 1, &mut err);
        ok("add_video_stream", err);
        rs2_software_sensor_add_read_only_option(sensor, sys::rs2_option_RS2_OPTION_DEPTH_UNITS, 0.001, &mut err);
        ok("add_read_only_option", err);
        let file = CString::new(path.to_str().unwrap()).unwrap();
        let rec = sys::rs2_create_record_device_ex(dev, file.as_ptr(), compress as c_int, &mut err);
        ok("create_record_device", err);
        let list = sys::rs2_query_sensors(rec, &mut err);
        ok("query_sensors", err);
        let rs = sys::rs2_create_sensor(list, 0, &mut err);
        ok("create_sensor", err);
        sys::rs2_open(rs, profile, &mut err);
        ok("open", err);
        sys::rs2_start(rs, Some(ignore), ptr::null_mut(), &mut err);
        ok("start", err);
        for (k, d) in frames.iter().enumerate() {
            let f = SoftwareVideoFrame {
                pixels: d.as_ptr() as *mut c_void,
                deleter: Some(keep),
                stride: 2 * i.width as c_int,
                bpp: 2,
                timestamp: k as f64 * 1000.0 / 30.0,
                domain: sys::rs2_timestamp_domain_RS2_TIMESTAMP_DOMAIN_SYSTEM_TIME,
                frame_number: k as c_int + 1,
                profile,
                depth_units: 0.001,
            };
            rs2_software_sensor_on_video_frame(sensor, f, &mut err);
            ok("on_video_frame", err);
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
        sys::rs2_stop(rs, &mut err);
        ok("stop", err);
        sys::rs2_close(rs, &mut err);
        ok("close", err);
        sys::rs2_delete_sensor(rs);
        sys::rs2_delete_sensor_list(list);
        sys::rs2_delete_device(rec);
        sys::rs2_delete_device(dev);
    }
}

#[test]
fn a_recorded_bag_plays_back_through_live_with_a_grasp_on_every_frame() {
    let t = models::target("star24c").unwrap();
    // NOZZLE_GRASP_BAG_FRAMES sets the frame count (default 4); NOZZLE_GRASP_BAG_OUT keeps a copy of the bag.
    let n: usize = std::env::var("NOZZLE_GRASP_BAG_FRAMES").ok().and_then(|v| v.parse().ok()).unwrap_or(4);
    let scenes: Vec<_> = (0..n)
        .map(|k| {
            let tilt = 30f64.to_radians() + 0.02 * k as f64;
            synth::render(&util::lab_scene(&t, 0.75, tilt, 1.0 + 0.05 * k as f64, (848, 480), 40 + k as u64))
        })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("synthetic.bag");
    let depth: Vec<Vec<u16>> = scenes.iter().map(|s| s.depth.clone()).collect();
    record_bag(&bag, &depth, &scenes[0].intrinsics, false);
    assert!(std::fs::metadata(&bag).unwrap().len() > 100_000, "the bag holds the frames");
    if let Ok(keep) = std::env::var("NOZZLE_GRASP_BAG_OUT") {
        std::fs::copy(&bag, keep).unwrap();
    }
    let live = |extra: &[&str]| {
        let mut args: Vec<&std::ffi::OsStr> = vec!["live".as_ref(), "--bag".as_ref(), bag.as_os_str()];
        args.extend(["--target", "star24c", "--json-lines", "-"].iter().chain(extra).map(std::ffi::OsStr::new));
        util::json_lines(&args)
    };
    let (lines, err) = live(&[]);
    assert_eq!(lines.len(), scenes.len(), "every recorded frame is processed: {err}");
    let mut times = Vec::new();
    for (k, (v, s)) in lines.iter().zip(&scenes).enumerate() {
        assert_eq!(v["frame"], k as u64 + 1);
        assert_eq!(v["frames_dropped"], 0);
        assert!(!v["rim"].is_null(), "frame {k}: {v}");
        // The first frame is searched in full; the rest around the last frame's rim (tracking is on by default).
        assert_eq!(v["rim_search"], if k == 0 { "full" } else { "tracked" }, "frame {k}");
        // On a tracked rim the last frame's grasps are checked again (every 10th frame searches every candidate).
        assert_eq!(v["grasp_search"], if k % 10 == 0 { "full" } else { "held" }, "frame {k}");
        let g = &v["grasps"][0];
        let p: Vec<f64> = g["pose"]["position"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
        let q: Vec<f64> =
            g["pose"]["orientation_xyzw"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
        let tcp = Isometry3::from_parts(
            Translation3::new(p[0], p[1], p[2]),
            UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[3], q[0], q[1], q[2])),
        );
        let truth = Isometry3::from_parts(Translation3::from(s.translation), UnitQuaternion::from_matrix(&s.rotation));
        let e = grasp_error(&tcp, &t, &truth);
        assert!(e.closing_deg < 5.0 && e.tcp_to_wall < 0.003, "frame {k}: {e:?}");
        times.push(v["timing_ms"]["total"].as_f64().unwrap());
    }
    times.sort_by(f64::total_cmp);
    eprintln!("per-frame plan time (ms, this build's profile): {times:?}");
    // The same bag through librealsense's post-processing: decimation halves each side, the report names the
    // filters and warns what each does to the rim's measurement, and the rim is still found on every frame within
    // 3 mm of its radius. (The filters bias it: −0.2 to +3.7 mm over 30 frames of this bag, README, Live camera.)
    let (lines, err) = live(&["--filters", "temporal,decimation,spatial"]);
    assert_eq!(lines.len(), scenes.len(), "{err}");
    assert!(err.contains("warning: librealsense's depth filters change what the rim is measured from"), "{err}");
    for (k, v) in lines.iter().enumerate() {
        assert_eq!(v["depth_filters"], serde_json::json!(["decimation", "spatial", "temporal"]), "applied in order");
        let warned = v["warnings"].as_array().unwrap().iter().filter_map(|w| w.as_str()).any(|w| {
            ["2×2 block", "spatial smoothing", "temporal smoothing"].iter().all(|c| w.contains(c))
                && !w.contains("hole filling")
        });
        assert!(warned, "frame {k}: every filter applied is named in the warnings: {}", v["warnings"]);
        assert_eq!(v["points"], 424 * 240, "frame {k}: decimated");
        let r = v["rim"]["radius"].as_f64().unwrap_or(f64::NAN);
        assert!((r - t.nozzle.exit_radius).abs() < 0.003, "frame {k}: rim radius {r}: {err}");
    }
}

/// The frames of the committed recording fixtures (`tests/fixtures/star13b-256x144.{bag,db3,mcap}`): a STAR-13B
/// seen whole at 0.32 m in the D435's 256×144 depth mode, drifting 2 mm between its two frames, nothing behind it.
fn fixture_scenes() -> Vec<synth::Scene> {
    let t = models::target("star13b").unwrap();
    (0..2)
        .map(|k| {
            let mut p = synth::SynthParams::lab(&t, 0.32 + 0.002 * k as f64, 15f64.to_radians(), 0.5);
            p.background = synth::Background::None;
            p.resolution = (256, 144);
            p.seed = 7 + k as u64;
            synth::render(&p)
        })
        .collect()
}

/// Rewrites the recording fixtures: the `.bag` through librealsense's recorder (LZ4 chunks, as the Viewer
/// writes), the `.db3` and `.mcap` through the library's writers, the same three frames in each. Run once by hand
/// (`cargo test --features realsense --test live -- --ignored write_the_recording_fixtures`) and commit.
#[test]
#[ignore]
fn write_the_recording_fixtures() {
    use nozzle_grasp::cloud::recording::write::{DepthFrame, write_db3, write_mcap};
    let scenes = fixture_scenes();
    let dir = std::path::Path::new("tests/fixtures");
    std::fs::create_dir_all(dir).unwrap();
    let depth: Vec<Vec<u16>> = scenes.iter().map(|s| s.depth.clone()).collect();
    let i = scenes[0].intrinsics;
    record_bag(&dir.join("star13b-256x144.bag"), &depth, &i, true);
    // 30 fps stamps from an arbitrary ROS time.
    let frames: Vec<DepthFrame> = depth
        .iter()
        .enumerate()
        .map(|(k, d)| DepthFrame { stamp_ns: 1_765_000_000_000_000_000 + k as u64 * 33_333_333, depth: d })
        .collect();
    write_db3(&dir.join("star13b-256x144.db3"), &frames, &i).unwrap();
    write_mcap(&dir.join("star13b-256x144.mcap"), &frames, &i).unwrap();
    let truth: Vec<_> = scenes.iter().map(|s| &s.truth).collect();
    std::fs::write(dir.join("star13b-256x144.truth.json"), serde_json::to_string_pretty(&truth).unwrap()).unwrap();
}
