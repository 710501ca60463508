//! Recordings as people keep them, read without a system library: ROS 1 `.bag` (what the RealSense Viewer
//! writes; LZ4 and BZ2 chunks), rosbag2 `.db3` (SQLite) and `.mcap` (ROS 2's CDR or ROS 1 messages). The depth
//! frames are `sensor_msgs/Image` (16UC1 or mono16 in depth units, 32FC1 in metres) back-projected with the
//! recording's `sensor_msgs/CameraInfo`, or `sensor_msgs/PointCloud2` (float x, y, z).
//!
//! A recording is scanned twice: once for its topics and camera infos ([`Recording::open`]), once to decode the
//! selected frames one at a time ([`Recording::for_each_frame`]), so a long recording is never held in memory as
//! clouds.

mod wire;
pub mod write;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::{Intrinsics, PointCloud};
pub use wire::Wire;

/// A recording's container.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Format {
    /// ROS 1 bag (`.bag`).
    Bag,
    /// rosbag2 SQLite (`.db3`).
    Db3,
    /// MCAP (`.mcap`).
    Mcap,
}

impl std::fmt::Display for Format {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Bag => "ROS 1 bag",
            Self::Db3 => "rosbag2 SQLite (.db3)",
            Self::Mcap => "MCAP",
        })
    }
}

impl Format {
    /// The format a file name says (`.bag`, `.db3`, `.mcap`), if any.
    pub fn of(path: &Path) -> Option<Self> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "bag" => Some(Self::Bag),
            "db3" => Some(Self::Db3),
            "mcap" => Some(Self::Mcap),
            _ => None,
        }
    }
}

/// Why a recording cannot be read, or has no frames to give.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// The container could not be opened or parsed.
    #[error("{path}: not a readable {format} recording: {message}")]
    Container {
        /// The file.
        path: PathBuf,
        /// Its format.
        format: Format,
        /// What the reader said.
        message: String,
    },
    /// A message on a depth or camera-info topic does not decode.
    #[error("{path}: message {index} on {topic} ({msg_type}): {message}")]
    Message {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// Its message type.
        msg_type: String,
        /// The message's index on its topic.
        index: usize,
        /// What is wrong.
        message: String,
    },
    /// No topic carries depth images or point clouds.
    #[error("{path}: no depth topic (sensor_msgs/Image or PointCloud2); topics: {}", list(.topics))]
    NoDepthTopic {
        /// The file.
        path: PathBuf,
        /// Every topic, with its type and message count.
        topics: Vec<TopicInfo>,
    },
    /// Several topics could be the depth; `--topic` must choose.
    #[error("{path}: several depth topics, choose one with --topic: {}", list(.candidates))]
    AmbiguousTopic {
        /// The file.
        path: PathBuf,
        /// The candidates.
        candidates: Vec<TopicInfo>,
    },
    /// The topic asked for is not in the recording, or carries no depth.
    #[error("{path}: topic {topic} is not a depth topic of this recording; depth topics: {}", list(.candidates))]
    UnknownTopic {
        /// The file.
        path: PathBuf,
        /// The topic asked for.
        topic: String,
        /// The depth topics there are.
        candidates: Vec<TopicInfo>,
    },
    /// A depth image topic without a camera info to back-project it.
    #[error("{path}: no sensor_msgs/CameraInfo for {topic}: its depth images cannot be made into points")]
    NoCameraInfo {
        /// The file.
        path: PathBuf,
        /// The image topic.
        topic: String,
    },
    /// The selection leaves no frame.
    #[error("{path}: no frame of {topic} is selected ({messages} messages; --start/--end/--every/--frames)")]
    NothingSelected {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// Its message count.
        messages: usize,
    },
}

fn list(t: &[TopicInfo]) -> String {
    if t.is_empty() {
        return "none".into();
    }
    t.iter().map(|t| format!("{} ({}, {} messages)", t.name, t.msg_type, t.messages)).collect::<Vec<_>>().join(", ")
}

impl From<RecordingError> for crate::error::InputError {
    fn from(e: RecordingError) -> Self {
        let path = match &e {
            RecordingError::Container { path, .. }
            | RecordingError::Message { path, .. }
            | RecordingError::NoDepthTopic { path, .. }
            | RecordingError::AmbiguousTopic { path, .. }
            | RecordingError::UnknownTopic { path, .. }
            | RecordingError::NoCameraInfo { path, .. }
            | RecordingError::NothingSelected { path, .. } => path.clone(),
        };
        let text = e.to_string();
        let prefix = format!("{}: ", path.display());
        crate::error::InputError::invalid(&path, text.strip_prefix(&prefix).unwrap_or(&text).to_string())
    }
}

/// A topic: its name, message type (as the recording spells it) and message count.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct TopicInfo {
    /// Topic name.
    pub name: String,
    /// Message type, e.g. `sensor_msgs/Image` or `sensor_msgs/msg/Image`.
    pub msg_type: String,
    /// Messages on it.
    pub messages: usize,
}

/// The message types read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Image,
    CameraInfo,
    PointCloud2,
    Float32,
}

fn kind_of(msg_type: &str) -> Option<Kind> {
    match msg_type.replace("/msg/", "/").as_str() {
        "sensor_msgs/Image" => Some(Kind::Image),
        "sensor_msgs/CameraInfo" => Some(Kind::CameraInfo),
        "sensor_msgs/PointCloud2" => Some(Kind::PointCloud2),
        "std_msgs/Float32" => Some(Kind::Float32),
        _ => None,
    }
}

/// Which frames to take: a topic (default: the one depth topic), a time window (s from the topic's first
/// message), every K-th, at most N.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Selection {
    /// The depth topic; `None`: the only depth image or point-cloud topic (one with "depth" in its name when
    /// there are several images).
    pub topic: Option<String>,
    /// Skip frames before this time (s after the topic's first message).
    pub start_s: Option<f64>,
    /// Skip frames after this time (s after the topic's first message).
    pub end_s: Option<f64>,
    /// Take every K-th frame in the window (1 or 0: all).
    pub every: usize,
    /// At most this many frames.
    pub max_frames: Option<usize>,
}

/// A decoded frame.
#[derive(Debug, Clone)]
pub struct Frame {
    /// The message's index on its topic (0-based, over the whole recording).
    pub index: usize,
    /// Its header stamp (s; ROS time).
    pub stamp_s: f64,
    /// Seconds after the topic's first message (by the recording's log time).
    pub offset_s: f64,
    /// The topic.
    pub topic: String,
    /// The points: organized with intrinsics for a depth image.
    pub cloud: PointCloud,
}

/// Where a frame came from, for the report.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FrameInfo {
    /// The recording.
    pub recording: PathBuf,
    /// The topic.
    pub topic: String,
    /// The message's index on its topic.
    pub index: usize,
    /// Header stamp (s).
    pub stamp_s: f64,
    /// Seconds after the topic's first message.
    pub offset_s: f64,
}

impl Frame {
    /// This frame's [`FrameInfo`] in `recording`.
    pub fn info(&self, recording: &Path) -> FrameInfo {
        FrameInfo {
            recording: recording.into(),
            topic: self.topic.clone(),
            index: self.index,
            stamp_s: self.stamp_s,
            offset_s: self.offset_s,
        }
    }
}

/// One raw message as a container gives it.
struct Raw<'a> {
    topic: &'a str,
    msg_type: &'a str,
    wire: Wire,
    log_time_ns: u64,
    data: &'a [u8],
}

/// An opened recording: its topics and camera infos, ready to decode frames.
pub struct Recording {
    path: PathBuf,
    format: Format,
    topics: Vec<TopicInfo>,
    /// The first camera info of each CameraInfo topic, as intrinsics.
    camera_infos: BTreeMap<String, Intrinsics>,
    /// The depth unit (m) a RealSense recording states (`…/option/Depth_Units/value`).
    depth_unit: Option<f64>,
    /// The first log time of each topic (ns).
    first_ns: BTreeMap<String, u64>,
}

impl Recording {
    /// Opens `path` (format by extension; a rosbag2 folder is read through its one `.db3` or `.mcap`) and scans
    /// its topics.
    pub fn open(path: &Path) -> Result<Self, crate::error::InputError> {
        let path = resolve_folder(path)?;
        let format = Format::of(&path)
            .ok_or_else(|| crate::error::InputError::invalid(&path, "not a .bag, .db3 or .mcap recording"))?;
        let mut topics: Vec<TopicInfo> = Vec::new();
        let mut camera_infos = BTreeMap::new();
        let mut depth_unit = None;
        let mut first_ns = BTreeMap::new();
        let mut error = None;
        scan(&path, format, &mut |m| {
            match topics.iter_mut().find(|t| t.name == m.topic) {
                Some(t) => t.messages += 1,
                None => topics.push(TopicInfo { name: m.topic.into(), msg_type: m.msg_type.into(), messages: 1 }),
            }
            first_ns.entry(m.topic.to_string()).or_insert(m.log_time_ns);
            match kind_of(m.msg_type) {
                Some(Kind::CameraInfo) if !camera_infos.contains_key(m.topic) => {
                    match wire::camera_info(m.data, m.wire).and_then(|c| intrinsics_of(&c)) {
                        Ok(i) => {
                            camera_infos.insert(m.topic.to_string(), i);
                        }
                        Err(message) => {
                            error.get_or_insert((m.topic.to_string(), m.msg_type.to_string(), message));
                        }
                    }
                }
                Some(Kind::Float32)
                    if m.topic.ends_with("/option/Depth_Units/value")
                        || m.topic.ends_with("/option/Depth Units/value") =>
                {
                    depth_unit = wire::float32(m.data, m.wire).ok().map(f64::from).filter(|u| *u > 0.0);
                }
                _ => {}
            }
            true
        })?;
        if let Some((topic, msg_type, message)) = error {
            return Err(RecordingError::Message { path, topic, msg_type, index: 0, message }.into());
        }
        if topics.is_empty() {
            return Err(RecordingError::NoDepthTopic { path, topics }.into());
        }
        Ok(Self { path, format, topics, camera_infos, depth_unit, first_ns })
    }

    /// The file read.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Its container format.
    pub fn format(&self) -> Format {
        self.format
    }

    /// Every topic, in order of first appearance.
    pub fn topics(&self) -> &[TopicInfo] {
        &self.topics
    }

    /// The topics that carry depth: images and point clouds.
    pub fn depth_topics(&self) -> Vec<TopicInfo> {
        self.topics
            .iter()
            .filter(|t| matches!(kind_of(&t.msg_type), Some(Kind::Image | Kind::PointCloud2)))
            .cloned()
            .collect()
    }

    /// The depth topic `sel` names, or the only one there is.
    pub fn depth_topic(&self, sel: &Selection) -> Result<TopicInfo, RecordingError> {
        let candidates = self.depth_topics();
        if let Some(t) = &sel.topic {
            return candidates.iter().find(|c| &c.name == t).cloned().ok_or_else(|| RecordingError::UnknownTopic {
                path: self.path.clone(),
                topic: t.clone(),
                candidates: candidates.clone(),
            });
        }
        let depthy: Vec<&TopicInfo> = candidates.iter().filter(|c| c.name.to_lowercase().contains("depth")).collect();
        match (candidates.len(), depthy.len()) {
            (0, _) => Err(RecordingError::NoDepthTopic { path: self.path.clone(), topics: self.topics.clone() }),
            (1, _) => Ok(candidates[0].clone()),
            (_, 1) => Ok(depthy[0].clone()),
            _ => Err(RecordingError::AmbiguousTopic { path: self.path.clone(), candidates }),
        }
    }

    /// The intrinsics for image topic `topic`: the camera info beside it (the CameraInfo topic sharing the longest
    /// leading path with it), with the recording's depth unit.
    fn intrinsics_for(&self, topic: &str) -> Option<Intrinsics> {
        let common = |a: &str, b: &str| a.split('/').zip(b.split('/')).take_while(|(x, y)| x == y).count();
        let (_, i) = self.camera_infos.iter().max_by_key(|(name, _)| common(name, topic))?;
        Some(Intrinsics { depth_scale: self.depth_unit.unwrap_or(0.001), ..*i })
    }

    /// Decodes the frames `sel` selects, in recording order, handing each to `on_frame` (which returns `false` to
    /// stop). Returns how many were handed over.
    pub fn for_each_frame(
        &self,
        sel: &Selection,
        on_frame: &mut dyn FnMut(Frame) -> bool,
    ) -> Result<usize, crate::error::InputError> {
        let topic = self.depth_topic(sel)?;
        let kind = kind_of(&topic.msg_type).expect("a depth topic has a known type");
        let intr =
            match kind {
                Kind::Image => Some(self.intrinsics_for(&topic.name).ok_or_else(|| RecordingError::NoCameraInfo {
                    path: self.path.clone(),
                    topic: topic.name.clone(),
                })?),
                _ => None,
            };
        let first = self.first_ns.get(&topic.name).copied().unwrap_or(0);
        let every = sel.every.max(1);
        let (mut index, mut in_window, mut taken) = (0usize, 0usize, 0usize);
        let mut error = None;
        scan(&self.path, self.format, &mut |m| {
            if m.topic != topic.name {
                return true;
            }
            let i = index;
            index += 1;
            let offset_s = m.log_time_ns.saturating_sub(first) as f64 * 1e-9;
            if sel.start_s.is_some_and(|s| offset_s < s) || sel.end_s.is_some_and(|e| offset_s > e) {
                return true;
            }
            let k = in_window;
            in_window += 1;
            if k % every != 0 {
                return true;
            }
            if sel.max_frames.is_some_and(|n| taken >= n) {
                return false;
            }
            let decoded = match kind {
                Kind::Image => wire::image(m.data, m.wire)
                    .and_then(|img| image_cloud(&img, intr.as_ref().expect("an image topic has intrinsics"))),
                _ => wire::point_cloud2(m.data, m.wire).and_then(|pc| cloud2_points(&pc)),
            };
            match decoded {
                Ok((stamp_s, cloud)) => {
                    taken += 1;
                    on_frame(Frame { index: i, stamp_s, offset_s, topic: topic.name.clone(), cloud })
                }
                Err(message) => {
                    error = Some(RecordingError::Message {
                        path: self.path.clone(),
                        topic: topic.name.clone(),
                        msg_type: topic.msg_type.clone(),
                        index: i,
                        message,
                    });
                    false
                }
            }
        })?;
        if let Some(e) = error {
            return Err(e.into());
        }
        if taken == 0 {
            return Err(RecordingError::NothingSelected {
                path: self.path.clone(),
                topic: topic.name.clone(),
                messages: topic.messages,
            }
            .into());
        }
        Ok(taken)
    }

    /// All the frames `sel` selects, decoded (for short recordings and tests; [`Self::for_each_frame`] streams).
    pub fn frames(&self, sel: &Selection) -> Result<Vec<Frame>, crate::error::InputError> {
        let mut out = Vec::new();
        self.for_each_frame(sel, &mut |f| {
            out.push(f);
            true
        })?;
        Ok(out)
    }
}

/// A rosbag2 folder (metadata.yaml beside its storage file) read through its one `.db3` or `.mcap`.
fn resolve_folder(path: &Path) -> Result<PathBuf, crate::error::InputError> {
    if !path.is_dir() {
        return Ok(path.to_path_buf());
    }
    let rd = std::fs::read_dir(path).map_err(|source| crate::error::InputError::Io { path: path.into(), source })?;
    let mut files: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| matches!(Format::of(p), Some(Format::Db3 | Format::Mcap)))
        .collect();
    files.sort();
    match files.len() {
        1 => Ok(files.remove(0)),
        0 => Err(crate::error::InputError::invalid(path, "a folder without a .db3 or .mcap recording in it")),
        n => Err(crate::error::InputError::invalid(path, format!("{n} .db3/.mcap files in this folder: name one"))),
    }
}

fn intrinsics_of(c: &wire::CameraInfo) -> Result<Intrinsics, String> {
    let k = &c.k;
    if !(k[0] > 0.0 && k[4] > 0.0 && k.iter().all(|x| x.is_finite()) && c.width > 0 && c.height > 0) {
        return Err(format!("camera info without a usable K ({:?}) or size {}x{}", k, c.width, c.height));
    }
    Ok(Intrinsics { fx: k[0], fy: k[4], cx: k[2], cy: k[5], width: c.width, height: c.height, depth_scale: 0.001 })
}

/// A depth image's points (m, camera optical frame), organized.
fn image_cloud(img: &wire::Image, intr: &Intrinsics) -> Result<(f64, PointCloud), String> {
    let (w, h) = (img.width, img.height);
    let bpp = match img.encoding.to_ascii_uppercase().as_str() {
        "16UC1" | "MONO16" | "Z16" => 2,
        "32FC1" => 4,
        other => return Err(format!("depth encoding {other}: expected 16UC1, mono16 or 32FC1")),
    };
    // In u128: sizes from the message cannot overflow the check that bounds them by the data.
    let need = |step: usize, rows: usize, last: usize| (step as u128) * (rows.saturating_sub(1) as u128) + last as u128;
    if w == 0
        || h == 0
        || (img.step as u128) < (w * bpp) as u128
        || (img.data.len() as u128) < need(img.step, h, w * bpp)
    {
        return Err(format!("{w}x{h} image with step {} and {} bytes of data", img.step, img.data.len()));
    }
    if (intr.width, intr.height) != (w, h) {
        return Err(format!("{w}x{h} image but its camera info is {}x{}", intr.width, intr.height));
    }
    let at = |v: usize, u: usize| &img.data[v * img.step + u * bpp..v * img.step + (u + 1) * bpp];
    let depth_m = |b: &[u8]| -> f64 {
        match (bpp, img.big_endian) {
            (2, false) => u16::from_le_bytes([b[0], b[1]]) as f64 * intr.depth_scale,
            (2, true) => u16::from_be_bytes([b[0], b[1]]) as f64 * intr.depth_scale,
            (_, false) => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            (_, true) => f32::from_be_bytes([b[0], b[1], b[2], b[3]]) as f64,
        }
    };
    let mut positions = Vec::with_capacity(w * h);
    for v in 0..h {
        for u in 0..w {
            let z = depth_m(at(v, u));
            positions.push(if z > 0.0 && z.is_finite() {
                [((u as f64 - intr.cx) * z / intr.fx) as f32, ((v as f64 - intr.cy) * z / intr.fy) as f32, z as f32]
            } else {
                [f32::NAN; 3]
            });
        }
    }
    let cloud = PointCloud { positions, organized: Some((w, h)), intrinsics: Some(*intr), ..Default::default() };
    Ok((img.stamp_s, cloud))
}

/// A PointCloud2's x, y, z (FLOAT32 or FLOAT64 fields); organized when it has rows.
fn cloud2_points(pc: &wire::PointCloud2) -> Result<(f64, PointCloud), String> {
    let field = |n: &str| pc.fields.iter().find(|f| f.0 == n).map(|f| (f.1, f.2));
    let (Some(x), Some(y), Some(z)) = (field("x"), field("y"), field("z")) else {
        return Err("a point cloud without x, y and z fields".into());
    };
    let n = pc.width as u128 * pc.height as u128;
    for (off, t) in [x, y, z] {
        let size = match t {
            7 => 4,
            8 => 8,
            t => return Err(format!("coordinate datatype {t}: expected FLOAT32 (7) or FLOAT64 (8)")),
        };
        if off + size > pc.point_step {
            return Err(format!("a field at byte {off} beyond point_step {}", pc.point_step));
        }
    }
    let row = pc.width as u128 * pc.point_step as u128;
    let need = pc.row_step as u128 * pc.height.saturating_sub(1) as u128 + row;
    if n > 0 && (pc.point_step == 0 || (pc.row_step as u128) < row || (pc.data.len() as u128) < need) {
        return Err(format!(
            "{}x{} points with row_step {} and {} bytes",
            pc.width,
            pc.height,
            pc.row_step,
            pc.data.len()
        ));
    }
    let read = |b: &[u8], (off, t): (usize, u8)| -> f32 {
        let s = &b[off..];
        match (t, pc.big_endian) {
            (7, false) => f32::from_le_bytes(s[..4].try_into().expect("4")),
            (7, true) => f32::from_be_bytes(s[..4].try_into().expect("4")),
            (_, false) => f64::from_le_bytes(s[..8].try_into().expect("8")) as f32,
            (_, true) => f64::from_be_bytes(s[..8].try_into().expect("8")) as f32,
        }
    };
    let mut positions = Vec::with_capacity(n as usize);
    for v in 0..pc.height {
        for u in 0..pc.width {
            let b = &pc.data[v * pc.row_step + u * pc.point_step..];
            let p = [read(b, x), read(b, y), read(b, z)];
            positions.push(if super::is_finite(&p) { p } else { [f32::NAN; 3] });
        }
    }
    let organized = (pc.height > 1).then_some((pc.width, pc.height));
    let mut cloud = PointCloud { positions, organized, ..Default::default() };
    // Rows that are a back-projected depth image: their intrinsics (image cuts and tracking then work on them).
    cloud.intrinsics = crate::cloud::sensor::fit_intrinsics(&cloud);
    Ok((pc.stamp_s, cloud))
}

/// Every message of the recording in file order, until `f` returns `false`.
fn scan(path: &Path, format: Format, f: &mut dyn FnMut(Raw) -> bool) -> Result<(), RecordingError> {
    let fail = |message: String| RecordingError::Container { path: path.into(), format, message };
    match format {
        Format::Bag => scan_bag(path, f).map_err(fail),
        Format::Db3 => scan_db3(path, f).map_err(fail),
        Format::Mcap => scan_mcap(path, f).map_err(fail),
    }
}

fn scan_bag(path: &Path, f: &mut dyn FnMut(Raw) -> bool) -> Result<(), String> {
    use rosbag::{ChunkRecord, IndexRecord, MessageRecord, RosBag};
    check_bag_sections(path)?;
    let bag = RosBag::new(path).map_err(|e| e.to_string())?;
    let mut conns: BTreeMap<u32, (String, String)> = BTreeMap::new();
    for r in bag.index_records() {
        if let IndexRecord::Connection(c) = r.map_err(|e| e.to_string())? {
            conns.insert(c.id, (c.topic.to_string(), c.tp.to_string()));
        }
    }
    for r in bag.chunk_records() {
        let ChunkRecord::Chunk(chunk) = r.map_err(|e| e.to_string())? else { continue };
        for m in chunk.messages() {
            match m.map_err(|e| e.to_string())? {
                MessageRecord::Connection(c) => {
                    conns.entry(c.id).or_insert_with(|| (c.topic.to_string(), c.tp.to_string()));
                }
                MessageRecord::MessageData(d) => {
                    let (topic, tp) =
                        conns.get(&d.conn_id).ok_or_else(|| format!("message on unknown connection {}", d.conn_id))?;
                    let raw = Raw { topic, msg_type: tp, wire: Wire::Ros1, log_time_ns: d.time, data: d.data };
                    if !f(raw) {
                        return Ok(());
                    }
                }
            }
        }
    }
    Ok(())
}

/// The bag header's `index_pos` must lie between the end of the header record and the end of the file: the
/// `rosbag` crate slices the file there without checking (an unfinished recording has `index_pos` 0, a truncated
/// one points past the end).
fn check_bag_sections(path: &Path) -> Result<(), String> {
    use std::io::Read;
    let len = std::fs::metadata(path).map_err(|e| e.to_string())?.len();
    let mut head = Vec::new();
    std::fs::File::open(path)
        .map_err(|e| e.to_string())?
        .take(4096 + 17)
        .read_to_end(&mut head)
        .map_err(|e| e.to_string())?;
    let u32_at = |i: usize| le_u32(&head, i).map(|x| x as usize);
    if !head.starts_with(b"#ROSBAG V2.0\n") {
        return Err("not a ROS 1 bag (no '#ROSBAG V2.0' line)".into());
    }
    let header_len = u32_at(13).ok_or("no bag header")?;
    let (mut i, end) = (17usize, 17 + header_len);
    let mut index_pos = None;
    while i + 4 <= end.min(head.len()) {
        let n = u32_at(i).ok_or("bag header truncated")?;
        let field = head.get(i + 4..i + 4 + n).ok_or("bag header truncated")?;
        if let Some(v) = field.strip_prefix(b"index_pos=") {
            index_pos = v.try_into().ok().map(u64::from_le_bytes);
        }
        i += 4 + n;
    }
    let index_pos = index_pos.ok_or("the bag header has no index_pos")?;
    let data_len = u32_at(end).ok_or("bag header truncated")? as u64;
    let start = end as u64 + 4 + data_len;
    if index_pos == 0 {
        return Err("the bag was not closed (index_pos 0): its recording was interrupted".into());
    }
    if index_pos < start || index_pos > len {
        return Err(format!("the bag's index is at byte {index_pos} of a {len}-byte file: truncated or corrupt"));
    }
    Ok(())
}

/// The little-endian u32 at byte `i` of `b`, if it is there.
fn le_u32(b: &[u8], i: usize) -> Option<u32> {
    b.get(i..i.checked_add(4)?).map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes")))
}

/// The little-endian u64 at byte `i` of `b`, if it is there.
fn le_u64(b: &[u8], i: usize) -> Option<u64> {
    b.get(i..i.checked_add(8)?).map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")))
}

/// Walks an MCAP file's records by their lengths and checks each chunk's stated uncompressed size against its
/// compressed bytes before the `mcap` crate allocates it (a corrupt size would ask for exabytes): a stored chunk
/// must state its own length, a compressed one at most 20,000 times it (far beyond zstd's or LZ4's ratio on depth
/// images) and 1 GiB.
fn check_mcap_chunks(data: &[u8]) -> Result<(), String> {
    const MAGIC: &[u8] = b"\x89MCAP0\r\n";
    if !data.starts_with(MAGIC) {
        return Err("not an MCAP file (no magic)".into());
    }
    let (u64_at, u32_at) = (|i| le_u64(data, i), |i| le_u32(data, i));
    let mut i = MAGIC.len();
    while i + 9 <= data.len() {
        let op = data[i];
        let len = u64_at(i + 1).ok_or("truncated record")?;
        let body = i + 9;
        let end = (body as u64).checked_add(len).filter(|&e| e <= data.len() as u64);
        let Some(end) = end else {
            // The rest is a truncated record; the reader reports it.
            return Ok(());
        };
        if op == 0x09 && !attachment_fits(&data[body..end as usize]) {
            // The mcap crate slices an attachment's CRC without checking that it is there (found by the fuzzer).
            return Err(format!("an attachment record at byte {i} is shorter than its fields: corrupt"));
        }
        if op == 0x06 {
            let uncompressed = u64_at(body + 16).ok_or("truncated chunk header")?;
            let clen = u32_at(body + 28).ok_or("truncated chunk header")? as usize;
            let compression = data.get(body + 32..body + 32 + clen).ok_or("truncated chunk header")?;
            let records = u64_at(body + 32 + clen).ok_or("truncated chunk header")?;
            let plausible = if compression.is_empty() {
                uncompressed == records
            } else {
                uncompressed <= records.saturating_mul(20_000).max(1 << 16) && uncompressed <= 1 << 30
            };
            if !plausible {
                return Err(format!(
                    "a chunk at byte {i} says it holds {uncompressed} bytes in {records} stored: corrupt"
                ));
            }
        }
        i = end as usize;
    }
    Ok(())
}

fn scan_db3(path: &Path, f: &mut dyn FnMut(Raw) -> bool) -> Result<(), String> {
    use rusqlite::{Connection, OpenFlags};
    if !path.is_file() {
        return Err("no such file".into());
    }
    let db = Connection::open_with_flags(path, OpenFlags::SQLITE_OPEN_READ_ONLY).map_err(|e| e.to_string())?;
    let mut topics: BTreeMap<i64, (String, String, Wire)> = BTreeMap::new();
    {
        let mut q = db.prepare("SELECT id, name, type, serialization_format FROM topics").map_err(|e| e.to_string())?;
        let rows = q
            .query_map([], |r| {
                Ok((r.get::<_, i64>(0)?, r.get::<_, String>(1)?, r.get::<_, String>(2)?, r.get::<_, String>(3)?))
            })
            .map_err(|e| e.to_string())?;
        for row in rows {
            let (id, name, tp, ser) = row.map_err(|e| e.to_string())?;
            let wire = if ser == "cdr" {
                Wire::Cdr
            } else {
                return Err(format!("topic {name}: serialization {ser}, not cdr"));
            };
            topics.insert(id, (name, tp, wire));
        }
    }
    let mut q = db
        .prepare("SELECT topic_id, timestamp, data FROM messages ORDER BY timestamp, id")
        .map_err(|e| e.to_string())?;
    let mut rows = q.query([]).map_err(|e| e.to_string())?;
    while let Some(r) = rows.next().map_err(|e| e.to_string())? {
        let id: i64 = r.get(0).map_err(|e| e.to_string())?;
        let t: i64 = r.get(1).map_err(|e| e.to_string())?;
        let data = r.get_ref(2).map_err(|e| e.to_string())?.as_blob().map_err(|e| e.to_string())?;
        let (topic, tp, wire) = topics.get(&id).ok_or_else(|| format!("message on unknown topic id {id}"))?;
        if !f(Raw { topic, msg_type: tp, wire: *wire, log_time_ns: t.max(0) as u64, data }) {
            return Ok(());
        }
    }
    Ok(())
}

fn scan_mcap(path: &Path, f: &mut dyn FnMut(Raw) -> bool) -> Result<(), String> {
    use mcap::records::Record;
    let file = std::fs::File::open(path).map_err(|e| e.to_string())?;
    // SAFETY: the file is only read, and a recording is not expected to change while it is read (as rosbag's
    // reader also assumes); a concurrent truncation would be a bus error, not a wrong answer.
    let map = unsafe { memmap2::Mmap::map(&file) }.map_err(|e| e.to_string())?;
    check_mcap_chunks(&map)?;
    let mut schemas: std::collections::HashMap<u16, String> = Default::default();
    let mut channels: std::collections::HashMap<u16, mcap::records::Channel> = Default::default();
    // One record (outside or inside a chunk): Some(false) to stop.
    let mut take = |r: Record, f: &mut dyn FnMut(Raw) -> bool| -> Result<bool, String> {
        match r {
            Record::Schema { header, .. } => {
                schemas.insert(header.id, header.name);
            }
            Record::Channel(c) => {
                channels.insert(c.id, c);
            }
            Record::Message { header, data } => {
                let c = channels.get(&header.channel_id).ok_or("a message on an unknown channel")?;
                let wire = match c.message_encoding.as_str() {
                    "cdr" => Wire::Cdr,
                    "ros1" => Wire::Ros1,
                    other => return Err(format!("topic {}: message encoding {other}, not cdr or ros1", c.topic)),
                };
                let tp = schemas.get(&c.schema_id).map_or("", String::as_str);
                return Ok(f(Raw { topic: &c.topic, msg_type: tp, wire, log_time_ns: header.log_time, data: &data }));
            }
            _ => {}
        }
        Ok(true)
    };
    // Records one at a time, chunks whole (bounded by the file), each chunk decompressed here into a buffer of its
    // checked size and its records parsed within it: the mcap crate's streaming chunk reader trusts the lengths
    // inside a chunk, and a corrupt one made it allocate exabytes (found by the fuzzer).
    for r in mcap::read::LinearReader::new(&map).map_err(|e| e.to_string())? {
        match r.map_err(|e| e.to_string())? {
            Record::Chunk { header, data } => {
                let raw = decompress_chunk(&header, &data)?;
                let mut i = 0;
                while i < raw.len() {
                    let (op, len) = match (raw.get(i), le_u64(&raw, i + 1)) {
                        (Some(&op), Some(len)) => (op, len),
                        _ => return Err("a truncated record in a chunk".into()),
                    };
                    let end = (i as u64 + 9).checked_add(len).filter(|&e| e <= raw.len() as u64);
                    let end = end.ok_or("a record longer than its chunk")? as usize;
                    if op == 0x09 || op == 0x06 {
                        return Err("an attachment or a chunk inside a chunk".into());
                    }
                    let rec = mcap::parse_record(op, &raw[i + 9..end]).map_err(|e| e.to_string())?;
                    if !take(rec, f)? {
                        return Ok(());
                    }
                    i = end;
                }
            }
            other => {
                if !take(other, f)? {
                    return Ok(());
                }
            }
        }
    }
    Ok(())
}

/// Whether an MCAP attachment record's body holds all its fields: two times, two strings, the data (as long as it
/// says) and a CRC.
fn attachment_fits(body: &[u8]) -> bool {
    let (u32_at, u64_at) = (|i| le_u32(body, i).map(u64::from), |i| le_u64(body, i));
    let Some(n1) = u32_at(16) else { return false };
    let i2 = 20 + n1;
    let Some(n2) = usize::try_from(i2).ok().and_then(u32_at) else { return false };
    let at = i2 + 4 + n2;
    let Some(len) = usize::try_from(at).ok().and_then(u64_at) else { return false };
    (at + 8).checked_add(len).and_then(|x| x.checked_add(4)).is_some_and(|need| need <= body.len() as u64)
}

/// A chunk's records, decompressed into a buffer of the size it states ([`check_mcap_chunks`] bounds it).
fn decompress_chunk(header: &mcap::records::ChunkHeader, data: &[u8]) -> Result<Vec<u8>, String> {
    use std::io::Read;
    let size = usize::try_from(header.uncompressed_size).map_err(|_| "a chunk too large for memory")?;
    let raw = match header.compression.as_str() {
        "" => data.to_vec(),
        "zstd" => zstd::bulk::decompress(data, size).map_err(|e| format!("zstd chunk: {e}"))?,
        "lz4" => {
            let mut out = Vec::with_capacity(size);
            lz4::Decoder::new(data)
                .map_err(|e| format!("lz4 chunk: {e}"))?
                .take(size as u64)
                .read_to_end(&mut out)
                .map_err(|e| format!("lz4 chunk: {e}"))?;
            out
        }
        other => return Err(format!("chunk compression '{other}', expected zstd, lz4 or none")),
    };
    if raw.len() != size {
        return Err(format!("a chunk decompressed to {} bytes where it states {size}", raw.len()));
    }
    Ok(raw)
}
