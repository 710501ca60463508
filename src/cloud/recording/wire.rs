//! The two wire formats of the messages: ROS 1 serialisation (little-endian, packed, strings without a NUL) and
//! ROS 2's CDR (an encapsulation header, then fields aligned to their size from its end, strings with a NUL), and
//! the `sensor_msgs` messages read from them.

/// A message's serialisation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wire {
    /// ROS 1 (`.bag`, and `.mcap` with message encoding `ros1`).
    Ros1,
    /// CDR (rosbag2 `.db3`, `.mcap` with message encoding `cdr`).
    Cdr,
}

/// A cursor over one message's bytes; every read checks the length.
pub(crate) struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
    /// Alignment origin (CDR: after the encapsulation header).
    origin: usize,
    big_endian: bool,
    wire: Wire,
}

/// Why a message does not decode: what was being read.
pub(crate) type DecodeError = String;

impl<'a> Reader<'a> {
    pub(crate) fn new(buf: &'a [u8], wire: Wire) -> Result<Self, DecodeError> {
        match wire {
            Wire::Ros1 => Ok(Self { buf, pos: 0, origin: 0, big_endian: false, wire }),
            Wire::Cdr => {
                if buf.len() < 4 {
                    return Err("a CDR message shorter than its 4-byte encapsulation header".into());
                }
                let big_endian = match buf[1] {
                    0 | 2 => true,
                    1 | 3 => false,
                    k => return Err(format!("unknown CDR encapsulation kind {k}")),
                };
                Ok(Self { buf, pos: 4, origin: 4, big_endian, wire })
            }
        }
    }

    fn align(&mut self, n: usize) {
        if self.wire == Wire::Cdr {
            let off = self.pos - self.origin;
            self.pos += (n - off % n) % n;
        }
    }

    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], DecodeError> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.buf.len());
        let end = end.ok_or_else(|| format!("truncated message: {what} needs {n} bytes at byte {}", self.pos))?;
        let s = &self.buf[self.pos..end];
        self.pos = end;
        Ok(s)
    }

    pub(crate) fn u8(&mut self, what: &str) -> Result<u8, DecodeError> {
        Ok(self.take(1, what)?[0])
    }

    pub(crate) fn u32(&mut self, what: &str) -> Result<u32, DecodeError> {
        self.align(4);
        let b: [u8; 4] = self.take(4, what)?.try_into().expect("4 bytes");
        Ok(if self.big_endian { u32::from_be_bytes(b) } else { u32::from_le_bytes(b) })
    }

    pub(crate) fn f32(&mut self, what: &str) -> Result<f32, DecodeError> {
        Ok(f32::from_bits(self.u32(what)?))
    }

    pub(crate) fn f64(&mut self, what: &str) -> Result<f64, DecodeError> {
        self.align(8);
        let b: [u8; 8] = self.take(8, what)?.try_into().expect("8 bytes");
        Ok(f64::from_bits(if self.big_endian { u64::from_be_bytes(b) } else { u64::from_le_bytes(b) }))
    }

    pub(crate) fn string(&mut self, what: &str) -> Result<String, DecodeError> {
        let n = self.u32(what)? as usize;
        let b = self.take(n, what)?;
        let b = if self.wire == Wire::Cdr { b.strip_suffix(&[0]).unwrap_or(b) } else { b };
        String::from_utf8(b.to_vec()).map_err(|_| format!("{what} is not UTF-8"))
    }

    pub(crate) fn bytes(&mut self, what: &str) -> Result<&'a [u8], DecodeError> {
        let n = self.u32(what)? as usize;
        self.take(n, what)
    }

    pub(crate) fn f64s(&mut self, n: usize, what: &str) -> Result<Vec<f64>, DecodeError> {
        (0..n).map(|_| self.f64(what)).collect()
    }

    /// `std_msgs/Header`: the stamp in seconds (ROS 1's `seq` skipped).
    pub(crate) fn header(&mut self) -> Result<f64, DecodeError> {
        if self.wire == Wire::Ros1 {
            self.u32("header.seq")?;
        }
        let sec = self.u32("header.stamp.sec")?;
        let nsec = self.u32("header.stamp.nanosec")?;
        self.string("header.frame_id")?;
        Ok(sec as f64 + nsec as f64 * 1e-9)
    }
}

/// `sensor_msgs/Image`.
#[derive(Debug, Clone)]
pub(crate) struct Image<'a> {
    pub stamp_s: f64,
    pub height: usize,
    pub width: usize,
    pub encoding: String,
    pub big_endian: bool,
    pub step: usize,
    pub data: &'a [u8],
}

pub(crate) fn image(buf: &[u8], wire: Wire) -> Result<Image<'_>, DecodeError> {
    let mut r = Reader::new(buf, wire)?;
    let stamp_s = r.header()?;
    let height = r.u32("height")? as usize;
    let width = r.u32("width")? as usize;
    let encoding = r.string("encoding")?;
    let big_endian = r.u8("is_bigendian")? != 0;
    let step = r.u32("step")? as usize;
    let data = r.bytes("data")?;
    Ok(Image { stamp_s, height, width, encoding, big_endian, step, data })
}

/// `sensor_msgs/CameraInfo`: size, distortion model and coefficients, and K (row-major).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct CameraInfo {
    pub height: usize,
    pub width: usize,
    pub distortion_model: String,
    pub d: Vec<f64>,
    pub k: Vec<f64>,
}

pub(crate) fn camera_info(buf: &[u8], wire: Wire) -> Result<CameraInfo, DecodeError> {
    let mut r = Reader::new(buf, wire)?;
    r.header()?;
    let height = r.u32("height")? as usize;
    let width = r.u32("width")? as usize;
    let distortion_model = r.string("distortion_model")?;
    let n = r.u32("D")? as usize;
    if n > 64 {
        return Err(format!("D has {n} coefficients"));
    }
    let d = r.f64s(n, "D")?;
    let k = r.f64s(9, "K")?;
    Ok(CameraInfo { height, width, distortion_model, d, k })
}

/// `sensor_msgs/PointCloud2`'s layout and data.
#[derive(Debug, Clone)]
pub(crate) struct PointCloud2<'a> {
    pub stamp_s: f64,
    pub height: usize,
    pub width: usize,
    /// (name, offset, datatype).
    pub fields: Vec<(String, usize, u8)>,
    pub big_endian: bool,
    pub point_step: usize,
    pub row_step: usize,
    pub data: &'a [u8],
}

pub(crate) fn point_cloud2(buf: &[u8], wire: Wire) -> Result<PointCloud2<'_>, DecodeError> {
    let mut r = Reader::new(buf, wire)?;
    let stamp_s = r.header()?;
    let height = r.u32("height")? as usize;
    let width = r.u32("width")? as usize;
    let n = r.u32("fields")? as usize;
    if n > 256 {
        return Err(format!("{n} point fields"));
    }
    let mut fields = Vec::with_capacity(n);
    for _ in 0..n {
        let name = r.string("field name")?;
        let offset = r.u32("field offset")? as usize;
        let datatype = r.u8("field datatype")?;
        r.u32("field count")?;
        fields.push((name, offset, datatype));
    }
    let big_endian = r.u8("is_bigendian")? != 0;
    let point_step = r.u32("point_step")? as usize;
    let row_step = r.u32("row_step")? as usize;
    let data = r.bytes("data")?;
    Ok(PointCloud2 { stamp_s, height, width, fields, big_endian, point_step, row_step, data })
}

/// `std_msgs/Float32`.
pub(crate) fn float32(buf: &[u8], wire: Wire) -> Result<f32, DecodeError> {
    Reader::new(buf, wire)?.f32("data")
}

/// A CDR (little-endian) writer for the messages above: what the fixtures and [`super::write`] use.
pub(crate) struct CdrWriter {
    pub buf: Vec<u8>,
}

impl CdrWriter {
    pub(crate) fn new() -> Self {
        Self { buf: vec![0, 1, 0, 0] }
    }
    fn align(&mut self, n: usize) {
        while (self.buf.len() - 4) % n != 0 {
            self.buf.push(0);
        }
    }
    pub(crate) fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }
    pub(crate) fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub(crate) fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub(crate) fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }
    pub(crate) fn bytes(&mut self, b: &[u8]) {
        self.u32(b.len() as u32);
        self.buf.extend_from_slice(b);
    }
    pub(crate) fn header(&mut self, stamp_ns: u64, frame_id: &str) {
        self.u32((stamp_ns / 1_000_000_000) as u32);
        self.u32((stamp_ns % 1_000_000_000) as u32);
        self.string(frame_id);
    }
}
