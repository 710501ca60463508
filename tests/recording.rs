//! Recordings in the default build (no librealsense): the committed fixtures (`tests/fixtures/star13b-256x144.*`,
//! the same two synthetic D435 frames as a RealSense `.bag` recorded through librealsense with LZ4 chunks, a rosbag2
//! `.db3` and an `.mcap`; rewritten by the ignored `write_the_recording_fixtures` in `tests/live.rs`), malformed
//! recordings, frame and topic selection, and `plan --shard`.

use std::path::{Path, PathBuf};
use std::process::Command;

use nozzle_grasp::cloud::recording::write::{DepthFrame, write_db3, write_mcap};
use nozzle_grasp::cloud::recording::{Recording, Selection};

fn fixture(ext: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("tests/fixtures/star13b-256x144.{ext}"))
}

fn plan_cmd(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_nozzle-grasp")).arg("plan").args(args).output().expect("binary runs")
}

#[test]
fn the_three_readers_give_the_same_points_of_the_same_frames() {
    let read = |ext: &str| Recording::open(&fixture(ext)).unwrap().frames(&Selection::default()).unwrap();
    let (bag, db3, mcap) = (read("bag"), read("db3"), read("mcap"));
    assert_eq!((bag.len(), db3.len(), mcap.len()), (2, 2, 2));
    for k in 0..2 {
        let (a, b, c) = (&bag[k].cloud, &db3[k].cloud, &mcap[k].cloud);
        assert_eq!(a.organized, Some((256, 144)));
        assert_eq!((b.organized, c.organized), (a.organized, a.organized));
        // The .db3 and .mcap hold the same CDR bytes; the .bag's intrinsics and depth unit went through
        // librealsense's float32, so its points agree to float32 rounding.
        let bits = |c: &nozzle_grasp::cloud::PointCloud| -> Vec<[u32; 3]> {
            c.positions.iter().map(|p| p.map(f32::to_bits)).collect()
        };
        assert!(bits(b) == bits(c), "frame {k}: db3 and mcap differ");
        let valid = |p: &[f32; 3]| p[2].is_finite();
        assert_eq!(a.positions.iter().filter(|p| valid(p)).count(), b.positions.iter().filter(|p| valid(p)).count());
        assert!(a.valid_count() > 5000, "frame {k}: {} points", a.valid_count());
        for (p, q) in a.positions.iter().zip(&b.positions).filter(|(p, _)| valid(p)) {
            for i in 0..3 {
                assert!((p[i] - q[i]).abs() <= 1e-6 * q[2].abs().max(1.0), "frame {k}: {p:?} vs {q:?}");
            }
        }
        // Each frame's header stamp is 1/30 s after the last.
        assert!((db3[k].stamp_s - db3[0].stamp_s - k as f64 / 30.0).abs() < 1e-6);
        assert!((bag[k].stamp_s - bag[0].stamp_s - k as f64 / 30.0).abs() < 1e-3, "{}", bag[k].stamp_s);
    }
    let rs = Recording::open(&fixture("bag")).unwrap();
    assert_eq!(rs.depth_topic(&Selection::default()).unwrap().name, "/device_0/sensor_0/Depth_0/image/data");
}

#[test]
fn plan_on_each_recording_prints_one_report_per_frame_with_the_true_rim() {
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fixture("truth.json")).unwrap()).unwrap();
    for ext in ["bag", "db3", "mcap"] {
        let f = fixture(ext);
        let args = ["plan", f.to_str().unwrap(), "--target", "star13b", "--json", "-"];
        let (lines, err) = crate::util::json_lines(&args.map(std::ffi::OsStr::new));
        assert_eq!(lines.len(), 2, "{ext}: one line per frame");
        for (k, v) in lines.iter().enumerate() {
            assert_eq!(v["frame"]["index"], k as u64, "{ext}");
            assert!(v["frame"]["stamp_s"].is_f64() && v["frame"]["topic"].is_string(), "{ext}: {}", v["frame"]);
            let c: Vec<f64> = v["rim"]["center"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
            let t: Vec<f64> =
                truth[k]["rim"]["center"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
            let d = ((c[0] - t[0]).powi(2) + (c[1] - t[1]).powi(2) + (c[2] - t[2]).powi(2)).sqrt();
            assert!(d < 0.002, "{ext} frame {k}: rim centre {d} m from the truth");
            assert!(!v["grasps"].as_array().unwrap().is_empty(), "{ext} frame {k}");
        }
        // The human lines name each frame with its time.
        assert!(err.contains("frame 0 (0.000 s)") && err.contains("frame 1 ("), "{ext}: {err}");
    }
}

#[test]
fn frames_and_topics_are_selected_and_a_wrong_topic_lists_the_right_ones() {
    let rec = Recording::open(&fixture("mcap")).unwrap();
    let one = rec.frames(&Selection { max_frames: Some(1), ..Default::default() }).unwrap();
    assert_eq!(one.len(), 1);
    let second = rec.frames(&Selection { every: 2, start_s: Some(0.01), ..Default::default() }).unwrap();
    assert_eq!(second.iter().map(|f| f.index).collect::<Vec<_>>(), vec![1]);
    let none = rec.frames(&Selection { start_s: Some(5.0), ..Default::default() }).unwrap_err().to_string();
    assert!(none.contains("no frame") && none.contains("star13b-256x144.mcap"), "{none}");
    let f = fixture("db3");
    let o = plan_cmd(&[f.to_str().unwrap(), "--topic", "/nope", "--target", "star13b"]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("/nope") && err.contains("/camera/camera/depth/image_rect_raw"), "{err}");
    let o = plan_cmd(&[f.to_str().unwrap(), "--frames", "1", "--target", "star13b", "--json", "-"]);
    assert!(o.status.success());
    assert_eq!(String::from_utf8_lossy(&o.stdout).lines().count(), 1);
}

#[test]
fn malformed_truncated_and_empty_recordings_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let mut cases: Vec<(PathBuf, &str)> = Vec::new();
    for ext in ["bag", "db3", "mcap"] {
        let bytes = std::fs::read(fixture(ext)).unwrap();
        let empty = dir.path().join(format!("empty.{ext}"));
        std::fs::write(&empty, b"").unwrap();
        let garbage = dir.path().join(format!("garbage.{ext}"));
        std::fs::write(&garbage, b"this is not a recording at all, just some text\n".repeat(40)).unwrap();
        let truncated = dir.path().join(format!("truncated.{ext}"));
        std::fs::write(&truncated, &bytes[..bytes.len() * 2 / 3]).unwrap();
        cases.extend([(empty, "empty"), (garbage, "garbage"), (truncated, "truncated")]);
    }
    for (path, what) in &cases {
        let o = plan_cmd(&[path.to_str().unwrap(), "--target", "star13b"]);
        let err = String::from_utf8_lossy(&o.stderr);
        // A truncated recording may still give its first frames; it must then stop with an error, not a panic.
        assert_eq!(o.status.code(), Some(2), "{what} {}: {err}", path.display());
        assert!(err.contains(&path.display().to_string()) && !err.contains("panicked"), "{what}: {err}");
    }
    // A depth image whose size disagrees with its camera info.
    let intr = nozzle_grasp::synth::d435_intrinsics(64, 48);
    let short = vec![500u16; 64 * 47];
    let bad = dir.path().join("short.mcap");
    assert!(write_mcap(&bad, &[DepthFrame { stamp_ns: 0, depth: &short }], &intr).is_err(), "the writer checks");
    let good = vec![500u16; 64 * 48];
    let small = dir.path().join("small.db3");
    write_db3(&small, &[DepthFrame { stamp_ns: 0, depth: &good }], &intr).unwrap();
    let frames = Recording::open(&small).unwrap().frames(&Selection::default()).unwrap();
    assert_eq!(frames[0].cloud.valid_count(), 64 * 48);
    assert!(frames[0].cloud.positions.iter().all(|p| (p[2] - 0.5).abs() < 1e-6));
}

#[test]
fn shards_concatenated_are_the_whole_batch() {
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("data");
    let strip = |out: &[u8]| -> Vec<serde_json::Value> {
        String::from_utf8_lossy(out)
            .lines()
            .map(|l| {
                let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
                v.as_object_mut().unwrap().remove("timing_ms");
                v
            })
            .collect()
    };
    let args = |shard: Option<&str>| {
        let mut a = vec![data.to_str().unwrap().to_string(), "--json".into(), "-".into(), "-q".into()];
        if let Some(s) = shard {
            a.extend(["--shard".into(), s.into()]);
        }
        a
    };
    let run = |shard: Option<String>| {
        let a = args(shard.as_deref());
        let o = Command::new(env!("CARGO_BIN_EXE_nozzle-grasp")).arg("plan").args(&a).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        strip(&o.stdout)
    };
    let whole = run(None);
    // data/ holds six clouds (star13b-closeup as a PLY and as a depth image).
    assert_eq!(whole.len(), 6);
    let mut parts = Vec::new();
    for k in 1..=3 {
        parts.extend(run(Some(format!("{k}/3"))));
    }
    assert_eq!(parts, whole);
    let o = Command::new(env!("CARGO_BIN_EXE_nozzle-grasp")).args(["plan", "data", "--shard", "4/3"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn point_clouds_in_a_recording_are_read_as_written_and_planned() {
    use nozzle_grasp::cloud::recording::write::write_mcap_clouds;
    let ply = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/star13b-closeup.ply");
    let cloud = nozzle_grasp::cloud::io::read(&ply, None).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("points.mcap");
    write_mcap_clouds(&rec, &[(1_000_000_000, &cloud), (1_100_000_000, &cloud)]).unwrap();
    let frames = Recording::open(&rec).unwrap().frames(&Selection::default()).unwrap();
    assert_eq!(frames.len(), 2);
    assert_eq!(frames[1].cloud.positions, cloud.positions, "x, y, z as written");
    assert!((frames[1].offset_s - 0.1).abs() < 1e-9 && (frames[1].stamp_s - 1.1).abs() < 1e-9);
    let o = plan_cmd(&[rec.to_str().unwrap(), "--target", "star13b", "--frames", "1", "--json", "-"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&o.stdout).lines().next().unwrap()).unwrap();
    assert!(!v["grasps"].as_array().unwrap().is_empty(), "{v}");
    assert_eq!(v["frame"]["topic"], "/camera/camera/depth/color/points");
}

#[test]
fn live_replays_a_recording_without_librealsense_through_the_tracker() {
    let f = fixture("bag");
    let args = ["live", "--replay", f.to_str().unwrap(), "--target", "star13b", "--json-lines", "-"];
    let (lines, err) = crate::util::json_lines(&args.map(std::ffi::OsStr::new));
    assert_eq!(lines.len(), 2, "{err}");
    assert_eq!(lines[0]["rim_search"], "full");
    assert_eq!(lines[1]["rim_search"], "tracked", "the second frame is searched around the first's rim");
    assert!((lines[1]["timestamp_ms"].as_f64().unwrap() - 1000.0 / 30.0).abs() < 1.0, "{}", lines[1]["timestamp_ms"]);
    assert_eq!(lines[1]["grasp_search"], "held", "and its grasps are the first's, checked again");
    assert!(err.contains("2 frames processed") && err.contains("rim tracked on 1"), "{err}");
    assert!(err.contains("grasps held on 1"), "{err}");
}

#[test]
fn two_depth_topics_need_a_choice_and_the_error_lists_them() {
    // The .db3 fixture with a colour image topic beside the depth one: only one has "depth" in its name, so it is
    // chosen. A second depth-named image topic makes it ambiguous: an error listing both, and --topic chooses.
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("two.db3");
    std::fs::copy(fixture("db3"), &db).unwrap();
    let conn = rusqlite::Connection::open(&db).unwrap();
    conn.execute_batch(
        "INSERT INTO topics VALUES (3, '/camera/color/image_raw', 'sensor_msgs/msg/Image', 'cdr', '', '');
         INSERT INTO messages (topic_id, timestamp, data) SELECT 3, timestamp, data FROM messages WHERE topic_id = 1;",
    )
    .unwrap();
    let rec = Recording::open(&db).unwrap();
    assert_eq!(rec.depth_topic(&Selection::default()).unwrap().name, "/camera/camera/depth/image_rect_raw");
    conn.execute_batch(
        "INSERT INTO topics VALUES (4, '/camera/aligned_depth_to_color/image_raw', 'sensor_msgs/msg/Image', 'cdr', '', '');
         INSERT INTO messages (topic_id, timestamp, data) SELECT 4, timestamp, data FROM messages WHERE topic_id = 1;",
    )
    .unwrap();
    drop(conn);
    let o = plan_cmd(&[db.to_str().unwrap(), "--target", "star13b"]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("--topic")
            && err.contains("/camera/aligned_depth_to_color/image_raw")
            && err.contains("image_rect_raw"),
        "{err}"
    );
    let o = plan_cmd(&[
        db.to_str().unwrap(),
        "--target",
        "star13b",
        "--topic",
        "/camera/camera/depth/image_rect_raw",
        "-q",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}
