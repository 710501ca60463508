//! Writing depth frames as ROS 2 recordings (`sensor_msgs/msg/Image` 16UC1 plus one `sensor_msgs/msg/CameraInfo`,
//! CDR): `.mcap` (zstd chunks) and rosbag2 `.db3`, as `ros2 bag record` of a RealSense camera node would. The
//! fixtures are made with these; they also turn a synthetic scene into a recording to replay.

use std::path::Path;

use super::wire::CdrWriter;
use crate::cloud::Intrinsics;
use crate::error::InputError;

/// The point-cloud topic written by [`write_mcap_clouds`], as the ROS 2 RealSense wrapper names it.
pub const POINTS_TOPIC: &str = "/camera/camera/depth/color/points";
/// The image topic written, as the ROS 2 RealSense wrapper names it.
pub const IMAGE_TOPIC: &str = "/camera/camera/depth/image_rect_raw";
/// The camera-info topic written.
pub const INFO_TOPIC: &str = "/camera/camera/depth/camera_info";
const FRAME_ID: &str = "camera_depth_optical_frame";

/// One depth frame: its stamp (ns) and pixels (depth units, row-major, `width × height` of the intrinsics).
#[derive(Debug, Clone, Copy)]
pub struct DepthFrame<'a> {
    /// Header stamp and log time (ns).
    pub stamp_ns: u64,
    /// Pixels in depth units (0: none).
    pub depth: &'a [u16],
}

fn image_cdr(f: &DepthFrame, i: &Intrinsics) -> Vec<u8> {
    let mut w = CdrWriter::new();
    w.header(f.stamp_ns, FRAME_ID);
    w.u32(i.height as u32);
    w.u32(i.width as u32);
    w.string("16UC1");
    w.u8(0);
    w.u32(2 * i.width as u32);
    let bytes: Vec<u8> = f.depth.iter().flat_map(|d| d.to_le_bytes()).collect();
    w.bytes(&bytes);
    w.buf
}

fn info_cdr(stamp_ns: u64, i: &Intrinsics) -> Vec<u8> {
    let mut w = CdrWriter::new();
    w.header(stamp_ns, FRAME_ID);
    w.u32(i.height as u32);
    w.u32(i.width as u32);
    w.string("plumb_bob");
    w.u32(5);
    for _ in 0..5 {
        w.f64(0.0);
    }
    for k in [i.fx, 0.0, i.cx, 0.0, i.fy, i.cy, 0.0, 0.0, 1.0] {
        w.f64(k);
    }
    for r in [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0] {
        w.f64(r);
    }
    for p in [i.fx, 0.0, i.cx, 0.0, 0.0, i.fy, i.cy, 0.0, 0.0, 0.0, 1.0, 0.0] {
        w.f64(p);
    }
    for _ in 0..6 {
        w.u32(0);
    }
    w.u8(0);
    w.buf
}

fn check(frames: &[DepthFrame], i: &Intrinsics, path: &Path) -> Result<(), InputError> {
    match frames.iter().find(|f| f.depth.len() != i.width * i.height) {
        Some(f) => Err(InputError::invalid(
            path,
            format!("a frame of {} pixels for {}x{} intrinsics", f.depth.len(), i.width, i.height),
        )),
        None => Ok(()),
    }
}

fn mcap_error(path: &Path) -> impl Fn(mcap::McapError) -> InputError + Copy + '_ {
    move |e| InputError::invalid(path, format!("cannot write MCAP: {e}"))
}

/// A new MCAP file at `path` as `ros2 bag record` writes them: profile `ros2`, zstd chunks.
fn create_mcap(path: &Path) -> Result<mcap::Writer<std::io::BufWriter<std::fs::File>>, InputError> {
    let file = std::fs::File::create(path).map_err(|source| InputError::Io { path: path.into(), source })?;
    mcap::WriteOptions::new()
        .profile("ros2")
        .compression(Some(mcap::Compression::Zstd))
        .create(std::io::BufWriter::new(file))
        .map_err(mcap_error(path))
}

/// Writes `frames` with intrinsics `i` to an MCAP file (profile `ros2`, CDR, zstd chunks); the camera info is
/// written once, before the first frame.
pub fn write_mcap(path: &Path, frames: &[DepthFrame], i: &Intrinsics) -> Result<(), InputError> {
    check(frames, i, path)?;
    let bad = mcap_error(path);
    let mut w = create_mcap(path)?;
    let no_meta = Default::default();
    let image_schema = w.add_schema("sensor_msgs/msg/Image", "ros2msg", b"").map_err(bad)?;
    let info_schema = w.add_schema("sensor_msgs/msg/CameraInfo", "ros2msg", b"").map_err(bad)?;
    let image = w.add_channel(image_schema, IMAGE_TOPIC, "cdr", &no_meta).map_err(bad)?;
    let info = w.add_channel(info_schema, INFO_TOPIC, "cdr", &no_meta).map_err(bad)?;
    let t0 = frames.first().map_or(0, |f| f.stamp_ns);
    let header =
        |channel_id, sequence, t| mcap::records::MessageHeader { channel_id, sequence, log_time: t, publish_time: t };
    w.write_to_known_channel(&header(info, 0, t0), &info_cdr(t0, i)).map_err(bad)?;
    for (k, f) in frames.iter().enumerate() {
        w.write_to_known_channel(&header(image, k as u32, f.stamp_ns), &image_cdr(f, i)).map_err(bad)?;
    }
    w.finish().map_err(bad)?;
    Ok(())
}

/// Writes `frames` with intrinsics `i` to a rosbag2 SQLite file (the `topics` and `messages` tables of rosbag2's
/// sqlite3 storage; no `metadata.yaml`, which the reader does not need).
pub fn write_db3(path: &Path, frames: &[DepthFrame], i: &Intrinsics) -> Result<(), InputError> {
    check(frames, i, path)?;
    let bad = |e: rusqlite::Error| InputError::invalid(path, format!("cannot write the rosbag2 database: {e}"));
    if path.exists() {
        std::fs::remove_file(path).map_err(|source| InputError::Io { path: path.into(), source })?;
    }
    let db = rusqlite::Connection::open(path).map_err(bad)?;
    db.execute_batch(
        "CREATE TABLE schema(schema_version INTEGER PRIMARY KEY, ros_distro TEXT NOT NULL);
         INSERT INTO schema VALUES (4, 'humble');
         CREATE TABLE metadata(id INTEGER PRIMARY KEY, metadata_version INTEGER NOT NULL, metadata TEXT NOT NULL);
         CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL,
             serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL, type_description_hash TEXT NOT NULL);
         CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, timestamp INTEGER NOT NULL,
             data BLOB NOT NULL);
         CREATE INDEX timestamp_idx ON messages (timestamp ASC);",
    )
    .map_err(bad)?;
    for (id, name, tp) in [(1, IMAGE_TOPIC, "sensor_msgs/msg/Image"), (2, INFO_TOPIC, "sensor_msgs/msg/CameraInfo")] {
        db.execute("INSERT INTO topics VALUES (?1, ?2, ?3, 'cdr', '', '')", rusqlite::params![id, name, tp])
            .map_err(bad)?;
    }
    let t0 = frames.first().map_or(0, |f| f.stamp_ns);
    let insert = |topic: i64, t: u64, data: Vec<u8>| {
        db.execute(
            "INSERT INTO messages (topic_id, timestamp, data) VALUES (?1, ?2, ?3)",
            rusqlite::params![topic, t as i64, data],
        )
    };
    insert(2, t0, info_cdr(t0, i)).map_err(bad)?;
    for f in frames {
        insert(1, f.stamp_ns, image_cdr(f, i)).map_err(bad)?;
    }
    Ok(())
}

fn cloud2_cdr(stamp_ns: u64, c: &crate::cloud::PointCloud) -> Vec<u8> {
    let (w, h) = c.organized.unwrap_or((c.len(), 1));
    let mut m = CdrWriter::new();
    m.header(stamp_ns, FRAME_ID);
    m.u32(h as u32);
    m.u32(w as u32);
    m.u32(3);
    for (k, name) in ["x", "y", "z"].into_iter().enumerate() {
        m.string(name);
        m.u32(4 * k as u32);
        m.u8(7);
        m.u32(1);
    }
    m.u8(0);
    m.u32(12);
    m.u32(12 * w as u32);
    let bytes: Vec<u8> = c.positions.iter().flat_map(|p| p.iter().flat_map(|x| x.to_le_bytes())).collect();
    m.bytes(&bytes);
    m.u8(u8::from(c.organized.is_none()));
    m.buf
}

/// Writes `clouds` (stamp in ns, points) as `sensor_msgs/msg/PointCloud2` (float32 x, y, z; organized clouds keep
/// their rows) to an MCAP file.
pub fn write_mcap_clouds(path: &Path, clouds: &[(u64, &crate::cloud::PointCloud)]) -> Result<(), InputError> {
    let bad = mcap_error(path);
    let mut w = create_mcap(path)?;
    let schema = w.add_schema("sensor_msgs/msg/PointCloud2", "ros2msg", b"").map_err(bad)?;
    let channel = w.add_channel(schema, POINTS_TOPIC, "cdr", &Default::default()).map_err(bad)?;
    for (k, (t, c)) in clouds.iter().enumerate() {
        let header =
            mcap::records::MessageHeader { channel_id: channel, sequence: k as u32, log_time: *t, publish_time: *t };
        w.write_to_known_channel(&header, &cloud2_cdr(*t, c)).map_err(bad)?;
    }
    w.finish().map_err(bad)?;
    Ok(())
}
