//! Readers (PLY, PCD v0.7, 16-bit depth PNG + intrinsics JSON) into [`PointCloud`], and a binary PLY writer with
//! extra per-point float properties. Every error names the file and the problem; nothing here panics on bad input.

use std::io::{Cursor, Write};
use std::path::{Path, PathBuf};

use ply_rs_bw::parser::{Parser, Reader};
use ply_rs_bw::ply::{ElementDef, Encoding, PropertyAccess, PropertyAccessResult, PropertyType, ScalarType};

use super::{Intrinsics, PointCloud, lzf};
use crate::error::InputError;

/// Reads a cloud by file extension: `.ply`, `.pcd`, or `.png` (a 16-bit depth image; its intrinsics come from
/// `intrinsics`, or from `PREFIX-intrinsics.json` beside `PREFIX-depth.png` / `PREFIX.png`).
pub fn read(path: &Path, intrinsics: Option<&Path>) -> Result<PointCloud, InputError> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    match ext.as_str() {
        "ply" => read_ply(path),
        "pcd" => parse_pcd(&read_bytes(path)?).map_err(|m| InputError::invalid(path, m)),
        "png" => {
            let json = match intrinsics {
                Some(p) => p.to_path_buf(),
                None => default_intrinsics_path(path).ok_or_else(|| {
                    InputError::invalid(path, "a depth PNG needs intrinsics: give --intrinsics FILE.json")
                })?,
            };
            if !json.exists() {
                return Err(InputError::invalid(
                    path,
                    format!("missing intrinsics file {} (give --intrinsics FILE.json)", json.display()),
                ));
            }
            let intr = parse_intrinsics(&read_bytes(&json)?).map_err(|m| InputError::invalid(&json, m))?;
            parse_depth_png(&read_bytes(path)?, &intr).map_err(|m| InputError::invalid(path, m))
        }
        other => Err(InputError::invalid(
            path,
            format!("unknown point-cloud format '.{other}': expected .ply, .pcd or a 16-bit depth .png"),
        )),
    }
}

fn read_bytes(path: &Path) -> Result<Vec<u8>, InputError> {
    std::fs::read(path).map_err(|source| InputError::Io { path: path.into(), source })
}

/// `PREFIX-intrinsics.json` for `PREFIX-depth.png` or `PREFIX.png`.
pub fn default_intrinsics_path(png: &Path) -> Option<PathBuf> {
    let stem = png.file_stem()?.to_str()?;
    let prefix = stem.strip_suffix("-depth").unwrap_or(stem);
    Some(png.with_file_name(format!("{prefix}-intrinsics.json")))
}

// ---------------------------------------------------------------------------------------------------------- PLY

#[derive(Default, Clone, Copy)]
struct Vertex {
    p: [f32; 3],
    n: [f32; 3],
    c: [u8; 3],
}

impl PropertyAccess for Vertex {
    fn new() -> Self {
        Self::default()
    }
    fn set_float(&mut self, name: &str, v: f32) -> PropertyAccessResult {
        set_coord(self, name, v)
    }
    fn set_double(&mut self, name: &str, v: f64) -> PropertyAccessResult {
        set_coord(self, name, v as f32)
    }
    fn set_uchar(&mut self, name: &str, v: u8) -> PropertyAccessResult {
        match color_slot(name) {
            Some(k) => self.c[k] = v,
            None => return PropertyAccessResult::Ignored,
        }
        PropertyAccessResult::Set
    }
}

/// The slot a float vertex property fills: 0–2 the position (x y z), 3–5 the normal (nx ny nz or normal_*).
fn coord_slot(name: &str) -> Option<usize> {
    match name {
        "x" => Some(0),
        "y" => Some(1),
        "z" => Some(2),
        "nx" | "normal_x" => Some(3),
        "ny" | "normal_y" => Some(4),
        "nz" | "normal_z" => Some(5),
        _ => None,
    }
}

/// The colour channel a uchar vertex property fills.
fn color_slot(name: &str) -> Option<usize> {
    match name {
        "red" | "r" => Some(0),
        "green" | "g" => Some(1),
        "blue" | "b" => Some(2),
        _ => None,
    }
}

fn set_coord(v: &mut Vertex, name: &str, x: f32) -> PropertyAccessResult {
    match coord_slot(name) {
        Some(k @ 0..3) => v.p[k] = x,
        Some(k) => v.n[k - 3] = x,
        None => return PropertyAccessResult::Ignored,
    }
    PropertyAccessResult::Set
}

/// An element whose data is read and dropped (faces, edges, anything not `vertex`).
struct Skip;

impl PropertyAccess for Skip {
    fn new() -> Self {
        Skip
    }
}

/// Parses a PLY file (ascii, binary little- or big-endian) from memory.
pub fn parse_ply(bytes: &[u8]) -> Result<PointCloud, crate::error::FormatError> {
    parse_ply_message(bytes).map_err(crate::error::FormatError)
}

/// A PLY header read and checked: the vertex element has float x, y and z; normals and colours where all three of
/// their properties are there.
struct PlyHeader {
    header: ply_rs_bw::ply::Header,
    /// Bytes before the payload.
    payload_start: usize,
    has_normals: bool,
    has_colors: bool,
}

impl PlyHeader {
    fn read(bytes: &[u8]) -> Result<Self, String> {
        // The bytes are in memory: the cursor is the buffered reader, and after the header its position is the
        // payload's.
        let mut reader = Reader::new(Cursor::new(bytes));
        let header = Parser::<Vertex>::new().read_header(&mut reader).map_err(|e| format!("PLY header: {e}"))?;
        let payload_start = reader.get_ref().position() as usize;
        let Some(vdef) = header.elements.get("vertex") else {
            return Err("no 'vertex' element in the PLY header".into());
        };
        let float_prop = |name: &str| -> Result<bool, String> {
            match vdef.properties.get(name).map(|p| &p.data_type) {
                None => Ok(false),
                Some(PropertyType::Scalar(ScalarType::Float | ScalarType::Double)) => Ok(true),
                Some(t) => Err(format!("vertex property '{name}' has type {t:?}; expected float or double")),
            }
        };
        for c in ["x", "y", "z"] {
            if !float_prop(c)? {
                return Err(format!("vertex element has no '{c}' property"));
            }
        }
        let all_float = |names: [&str; 3]| -> Result<bool, String> {
            Ok(names.iter().map(|n| float_prop(n)).collect::<Result<Vec<_>, _>>()?.iter().all(|b| *b))
        };
        let has_normals = all_float(["nx", "ny", "nz"])? || all_float(["normal_x", "normal_y", "normal_z"])?;
        let uchar = |name: &str| {
            matches!(vdef.properties.get(name).map(|p| &p.data_type), Some(PropertyType::Scalar(ScalarType::UChar)))
        };
        let has_colors = (uchar("red") && uchar("green") && uchar("blue")) || (uchar("r") && uchar("g") && uchar("b"));
        Ok(Self { header, payload_start, has_normals, has_colors })
    }

    /// The binary record layout of the vertices, where [`BinaryLayout`] applies.
    fn binary_layout(&self) -> Option<BinaryLayout> {
        BinaryLayout::of(&self.header, self.has_normals, self.has_colors)
    }
}

fn parse_ply_message(bytes: &[u8]) -> Result<PointCloud, String> {
    let head = PlyHeader::read(bytes)?;
    let payload = &bytes[head.payload_start.min(bytes.len())..];
    if let Some(layout) = head.binary_layout()
        && payload.len() / layout.stride >= layout.count
    {
        let mut cloud = layout.cloud();
        layout.decode(&payload[..layout.count * layout.stride], &mut cloud);
        return nonempty(cloud);
    }
    let mut reader = Reader::new(Cursor::new(payload));
    let (header, vparser, skip) = (&head.header, Parser::<Vertex>::new(), Parser::<Skip>::new());
    let mut vertices = None;
    for (name, def) in header.elements.iter() {
        if name == "vertex" {
            let v = vparser
                .read_payload_for_element(&mut reader, def, header)
                .map_err(|e| format!("vertex data (header declares {} vertices): {e}", def.count))?;
            if v.len() != def.count {
                return Err(format!("vertex data holds {} vertices, the header declares {}", v.len(), def.count));
            }
            vertices = Some(v);
            // Elements after the vertices are not needed.
            break;
        }
        skip.read_payload_for_element(&mut reader, def, header).map_err(|e| format!("element '{name}': {e}"))?;
    }
    let vertices = vertices.unwrap_or_default();
    nonempty(PointCloud {
        positions: vertices.iter().map(|v| v.p).collect(),
        normals: head.has_normals.then(|| vertices.iter().map(|v| v.n).collect()),
        colors: head.has_colors.then(|| vertices.iter().map(|v| v.c).collect()),
        ..Default::default()
    })
}

fn nonempty(cloud: PointCloud) -> Result<PointCloud, String> {
    if cloud.positions.is_empty() {
        return Err("the PLY file holds no vertices".into());
    }
    Ok(cloud)
}

/// Reads a PLY file. A binary one whose layout [`BinaryLayout`] takes is decoded as it streams in, a chunk at a
/// time (no copy of the whole file in memory: on a 400k-point frame its 4.8 MB of fresh pages cost more than the
/// decoding); anything else, or a file shorter than its header says, is read whole and parsed by
/// [`parse_ply`] (which names the problem).
fn read_ply(path: &Path) -> Result<PointCloud, InputError> {
    use std::io::Read;
    let io_err = |source| InputError::Io { path: path.into(), source };
    let mut file = std::fs::File::open(path).map_err(io_err)?;
    let len = file.metadata().map_err(io_err)?.len();
    // Reads into `buf` until it is full or the file ends: the bytes read.
    let fill = |file: &mut std::fs::File, buf: &mut [u8]| -> Result<usize, InputError> {
        let mut have = 0;
        while have < buf.len() {
            match file.read(&mut buf[have..]) {
                Ok(0) => break,
                Ok(n) => have += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(io_err(e)),
            }
        }
        Ok(have)
    };
    // The header is in the first chunk (a few hundred bytes in practice).
    let mut buf = vec![0u8; 1 << 18];
    let mut have = fill(&mut file, &mut buf)?;
    let streamed = PlyHeader::read(&buf[..have]).ok().and_then(|head| {
        let layout = head.binary_layout()?;
        // The whole payload is there (the count is checked against the file's size before anything is allocated).
        let need = (layout.count as u64).checked_mul(layout.stride as u64)?.checked_add(head.payload_start as u64)?;
        (need <= len && layout.stride <= buf.len() / 2).then_some((head, layout))
    });
    let Some((head, layout)) = streamed else {
        // The first chunk and the rest, without seeking back (a named pipe cannot).
        buf.truncate(have);
        file.read_to_end(&mut buf).map_err(io_err)?;
        return parse_ply(&buf).map_err(|m| InputError::invalid(path, m));
    };
    let mut cloud = layout.cloud();
    // Whole records from the buffer, the remainder carried to the front for the next read.
    let (mut start, mut left) = (head.payload_start, layout.count);
    loop {
        let records = ((have - start) / layout.stride).min(left);
        layout.decode(&buf[start..start + records * layout.stride], &mut cloud);
        left -= records;
        start += records * layout.stride;
        if left == 0 {
            break;
        }
        buf.copy_within(start..have, 0);
        have -= start;
        start = 0;
        let n = fill(&mut file, &mut buf[have..])?;
        if n == 0 {
            return Err(InputError::invalid(
                path,
                format!("vertex data holds {} vertices, the header declares {}", layout.count - left, layout.count),
            ));
        }
        have += n;
    }
    nonempty(cloud).map_err(|m| InputError::invalid(path, m))
}

/// Bytes of one binary scalar.
fn scalar_size(t: &ScalarType) -> usize {
    match t {
        ScalarType::Char | ScalarType::UChar => 1,
        ScalarType::Short | ScalarType::UShort => 2,
        ScalarType::Int | ScalarType::UInt | ScalarType::Float => 4,
        ScalarType::Double => 8,
    }
}

/// Where a binary PLY's vertex values lie in its fixed-size records, when the vertex element comes first and every
/// one of its properties is a scalar: the values [`Vertex`] takes through ply-rs's per-property calls (x y z and
/// normals from float or double properties, colours from uchar ones, the last of two names for one slot winning)
/// read straight from the bytes, ~10× faster than those calls on a 400k-point frame.
struct BinaryLayout {
    little: bool,
    /// Bytes per vertex.
    stride: usize,
    /// Vertices the header declares.
    count: usize,
    /// (offset in the record, is f64) of x, y, z.
    position: [(usize, bool); 3],
    normal: Option<[(usize, bool); 3]>,
    color: Option<[usize; 3]>,
}

impl BinaryLayout {
    fn of(header: &ply_rs_bw::ply::Header, has_normals: bool, has_colors: bool) -> Option<Self> {
        let little = match header.encoding {
            Encoding::BinaryLittleEndian => true,
            Encoding::BinaryBigEndian => false,
            Encoding::Ascii => return None,
        };
        let (name, def) = header.elements.first()?;
        if name != "vertex" {
            return None;
        }
        let def: &ElementDef = def;
        let (mut slots, mut color) = ([None; 6], [None; 3]);
        let mut stride = 0;
        for p in def.properties.values() {
            let PropertyType::Scalar(t) = &p.data_type else { return None };
            let name = p.name.as_str();
            match t {
                ScalarType::Float | ScalarType::Double => {
                    if let Some(k) = coord_slot(name) {
                        slots[k] = Some((stride, *t == ScalarType::Double));
                    }
                }
                ScalarType::UChar => {
                    if let Some(k) = color_slot(name) {
                        color[k] = Some(stride);
                    }
                }
                _ => {}
            }
            stride += scalar_size(t);
        }
        let three = |s: &[Option<(usize, bool)>]| Some([s[0]?, s[1]?, s[2]?]);
        Some(Self {
            little,
            stride: (stride > 0).then_some(stride)?,
            count: def.count,
            position: three(&slots[..3])?,
            normal: if has_normals { Some(three(&slots[3..])?) } else { None },
            color: if has_colors { Some([color[0]?, color[1]?, color[2]?]) } else { None },
        })
    }

    /// An empty cloud with room for the vertices.
    fn cloud(&self) -> PointCloud {
        PointCloud {
            positions: Vec::with_capacity(self.count),
            normals: self.normal.map(|_| Vec::with_capacity(self.count)),
            colors: self.color.map(|_| Vec::with_capacity(self.count)),
            ..Default::default()
        }
    }

    /// Appends the whole records of `bytes` to `cloud`.
    fn decode(&self, bytes: &[u8], cloud: &mut PointCloud) {
        if self.little { self.decode_in::<true>(bytes, cloud) } else { self.decode_in::<false>(bytes, cloud) }
    }

    /// [`Self::decode`] in one byte order (`LITTLE`), so that each value's read is a load, not a call.
    fn decode_in<const LITTLE: bool>(&self, bytes: &[u8], cloud: &mut PointCloud) {
        #[inline(always)]
        fn value<const LITTLE: bool>(rec: &[u8], (off, double): (usize, bool)) -> f32 {
            match (double, LITTLE) {
                (true, true) => f64::from_le_bytes(rec[off..off + 8].try_into().expect("8 bytes")) as f32,
                (true, false) => f64::from_be_bytes(rec[off..off + 8].try_into().expect("8 bytes")) as f32,
                (false, true) => f32::from_le_bytes(rec[off..off + 4].try_into().expect("4 bytes")),
                (false, false) => f32::from_be_bytes(rec[off..off + 4].try_into().expect("4 bytes")),
            }
        }
        let records = bytes.chunks_exact(self.stride);
        cloud.positions.extend(records.clone().map(|rec| self.position.map(|f| value::<LITTLE>(rec, f))));
        if let (Some(n), Some(out)) = (self.normal, cloud.normals.as_mut()) {
            out.extend(records.clone().map(|rec| n.map(|f| value::<LITTLE>(rec, f))));
        }
        if let (Some(c), Some(out)) = (self.color, cloud.colors.as_mut()) {
            out.extend(records.map(|rec| c.map(|off| rec[off])));
        }
    }
}

/// Writes a binary little-endian PLY: x y z, then nx ny nz when the cloud has normals, then red green blue when it
/// has colours, then each `(name, values)` of `extra` as a float property (one value per point).
pub fn write_ply(path: &Path, cloud: &PointCloud, extra: &[(&str, &[f32])]) -> Result<(), InputError> {
    let io = |source| InputError::Io { path: path.into(), source };
    let n = cloud.len();
    for (name, v) in extra {
        if v.len() != n {
            return Err(InputError::invalid(path, format!("property '{name}' has {} values for {n} points", v.len())));
        }
    }
    let mut out = std::io::BufWriter::new(std::fs::File::create(path).map_err(io)?);
    let mut h = format!("ply\nformat binary_little_endian 1.0\ncomment written by nozzle-grasp\nelement vertex {n}\n");
    for c in ["x", "y", "z"] {
        h += &format!("property float {c}\n");
    }
    if cloud.normals.is_some() {
        h += "property float nx\nproperty float ny\nproperty float nz\n";
    }
    if cloud.colors.is_some() {
        h += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
    }
    for (name, _) in extra {
        h += &format!("property float {name}\n");
    }
    h += "end_header\n";
    out.write_all(h.as_bytes()).map_err(io)?;
    let mut buf = Vec::with_capacity(64);
    for i in 0..n {
        buf.clear();
        cloud.positions[i].iter().for_each(|x| buf.extend_from_slice(&x.to_le_bytes()));
        if let Some(nr) = &cloud.normals {
            nr[i].iter().for_each(|x| buf.extend_from_slice(&x.to_le_bytes()));
        }
        if let Some(c) = &cloud.colors {
            buf.extend_from_slice(&c[i]);
        }
        for (_, v) in extra {
            buf.extend_from_slice(&v[i].to_le_bytes());
        }
        out.write_all(&buf).map_err(io)?;
    }
    out.flush().map_err(io)
}

// ---------------------------------------------------------------------------------------------------------- PCD

#[derive(Debug, Clone)]
struct PcdField {
    name: String,
    size: usize,
    kind: u8,
    count: usize,
}

fn pcd_value(bytes: &[u8], kind: u8, size: usize) -> Option<f64> {
    Some(match (kind, size) {
        (b'F', 4) => f32::from_le_bytes(bytes.try_into().ok()?) as f64,
        (b'F', 8) => f64::from_le_bytes(bytes.try_into().ok()?),
        (b'U', 1) => bytes[0] as f64,
        (b'I', 1) => bytes[0] as i8 as f64,
        (b'U', 2) => u16::from_le_bytes(bytes.try_into().ok()?) as f64,
        (b'I', 2) => i16::from_le_bytes(bytes.try_into().ok()?) as f64,
        (b'U', 4) => u32::from_le_bytes(bytes.try_into().ok()?) as f64,
        (b'I', 4) => i32::from_le_bytes(bytes.try_into().ok()?) as f64,
        (b'U', 8) => u64::from_le_bytes(bytes.try_into().ok()?) as f64,
        (b'I', 8) => i64::from_le_bytes(bytes.try_into().ok()?) as f64,
        _ => return None,
    })
}

/// Parses a PCD v0.7 file (DATA ascii, binary or binary_compressed) from memory.
pub fn parse_pcd(bytes: &[u8]) -> Result<PointCloud, crate::error::FormatError> {
    parse_pcd_message(bytes).map_err(crate::error::FormatError)
}

fn parse_pcd_message(bytes: &[u8]) -> Result<PointCloud, String> {
    // Header: ascii lines up to and including DATA.
    let mut pos = 0;
    let mut fields: Vec<String> = Vec::new();
    let (mut sizes, mut types, mut counts) = (Vec::new(), Vec::new(), Vec::new());
    let (mut width, mut height, mut points) = (None, None, None);
    let mut viewpoint = [0f32; 3];
    let data;
    loop {
        let end =
            bytes[pos..].iter().position(|&b| b == b'\n').map(|e| pos + e).ok_or("PCD header has no DATA line")?;
        let line = std::str::from_utf8(&bytes[pos..end]).map_err(|_| "PCD header is not text")?.trim();
        pos = end + 1;
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut it = line.split_whitespace();
        let key = it.next().unwrap_or("").to_ascii_uppercase();
        let rest: Vec<&str> = it.collect();
        let num = |s: &str, what: &str| s.parse::<usize>().map_err(|_| format!("PCD {what}: '{s}' is not a count"));
        match key.as_str() {
            "VERSION" => {}
            "FIELDS" => fields = rest.iter().map(|s| s.to_string()).collect(),
            "SIZE" => sizes = rest.iter().map(|s| num(s, "SIZE")).collect::<Result<_, _>>()?,
            "TYPE" => {
                types = rest
                    .iter()
                    .map(|s| match *s {
                        "F" | "U" | "I" => Ok(s.as_bytes()[0]),
                        o => Err(format!("PCD TYPE '{o}' unknown (expected F, U or I)")),
                    })
                    .collect::<Result<_, _>>()?
            }
            "COUNT" => counts = rest.iter().map(|s| num(s, "COUNT")).collect::<Result<_, _>>()?,
            "WIDTH" => width = Some(num(rest.first().unwrap_or(&""), "WIDTH")?),
            "HEIGHT" => height = Some(num(rest.first().unwrap_or(&""), "HEIGHT")?),
            "POINTS" => points = Some(num(rest.first().unwrap_or(&""), "POINTS")?),
            "VIEWPOINT" => {
                let v: Vec<f32> = rest.iter().filter_map(|s| s.parse().ok()).collect();
                if v.len() != 7 {
                    return Err("PCD VIEWPOINT needs 7 numbers (tx ty tz qw qx qy qz)".into());
                }
                viewpoint = [v[0], v[1], v[2]];
            }
            "DATA" => {
                data = rest.first().map(|s| s.to_ascii_lowercase()).ok_or("PCD DATA line names no encoding")?;
                break;
            }
            other => return Err(format!("PCD header: unknown line '{other}'")),
        }
    }
    if fields.is_empty() {
        return Err("PCD header has no FIELDS".into());
    }
    if counts.is_empty() {
        counts = vec![1; fields.len()];
    }
    if sizes.len() != fields.len() || types.len() != fields.len() || counts.len() != fields.len() {
        return Err(format!(
            "PCD header: FIELDS has {} entries but SIZE {}, TYPE {}, COUNT {}",
            fields.len(),
            sizes.len(),
            types.len(),
            counts.len()
        ));
    }
    let fields: Vec<PcdField> = fields
        .into_iter()
        .zip(sizes)
        .zip(types)
        .zip(counts)
        .map(|(((name, size), kind), count)| PcdField { name, size, kind, count })
        .collect();
    for f in &fields {
        if !matches!(f.size, 1 | 2 | 4 | 8) || pcd_value(&[0u8; 8][..f.size], f.kind, f.size).is_none() {
            return Err(format!("PCD field '{}': type {} of size {} is not supported", f.name, f.kind as char, f.size));
        }
        if f.count == 0 || f.count > 1024 {
            return Err(format!("PCD field '{}': COUNT {} out of range", f.name, f.count));
        }
    }
    let width = width.ok_or("PCD header has no WIDTH")?;
    let height = height.unwrap_or(1);
    let n = points.unwrap_or(width.saturating_mul(height));
    if width.checked_mul(height) != Some(n) {
        return Err(format!("PCD header: WIDTH × HEIGHT = {width} × {height} does not match POINTS {n}"));
    }
    let find = |name: &str| fields.iter().position(|f| f.name == name);
    let (ix, iy, iz) = match (find("x"), find("y"), find("z")) {
        (Some(a), Some(b), Some(c)) => (a, b, c),
        _ => return Err("PCD has no x, y, z fields".into()),
    };
    let normal_idx = match (find("normal_x"), find("normal_y"), find("normal_z")) {
        (Some(a), Some(b), Some(c)) => Some([a, b, c]),
        _ => None,
    };
    let rgb_idx = find("rgb").or_else(|| find("rgba"));
    let record: usize = fields.iter().map(|f| f.size * f.count).sum();
    let payload = &bytes[pos..];
    // values[field] for each point: the first element of each field.
    let mut get: Vec<Vec<f64>> = vec![Vec::new(); fields.len()];
    let mut rgb_raw: Vec<u32> = Vec::new();
    let wanted: Vec<usize> = [ix, iy, iz].into_iter().chain(normal_idx.into_iter().flatten()).collect();
    match data.as_str() {
        "ascii" => {
            let text = std::str::from_utf8(payload).map_err(|_| "PCD ascii data is not text")?;
            let per_point: usize = fields.iter().map(|f| f.count).sum();
            let mut lines = text.lines().filter(|l| !l.trim().is_empty());
            for i in 0..n {
                let line = lines.next().ok_or_else(|| format!("PCD ascii data ends after {i} of {n} points"))?;
                let toks: Vec<&str> = line.split_whitespace().collect();
                if toks.len() != per_point {
                    return Err(format!("PCD point {i}: {} values, the header declares {per_point}", toks.len()));
                }
                let mut t = 0;
                for (fi, f) in fields.iter().enumerate() {
                    if wanted.contains(&fi) {
                        let v = toks[t]
                            .parse::<f64>()
                            .map_err(|_| format!("PCD point {i}, field {}: '{}' is not a number", f.name, toks[t]))?;
                        get[fi].push(v);
                    }
                    if Some(fi) == rgb_idx {
                        // PCL writes a packed float's value for TYPE F, the integer for TYPE U.
                        let v = toks[t];
                        let raw = if f.kind == b'F' {
                            v.parse::<f32>().map(f32::to_bits).ok()
                        } else {
                            v.parse::<u32>().ok()
                        };
                        rgb_raw.push(
                            raw.ok_or_else(|| format!("PCD point {i}, field {}: '{v}' is not a colour", f.name))?,
                        );
                    }
                    t += f.count;
                }
            }
        }
        "binary" => {
            let need = n.checked_mul(record).ok_or("PCD size overflow")?;
            if payload.len() < need {
                return Err(format!(
                    "PCD binary data holds {} bytes, {n} points of {record} bytes need {need}",
                    payload.len()
                ));
            }
            let mut offsets = Vec::with_capacity(fields.len());
            let mut o = 0;
            for f in &fields {
                offsets.push(o);
                o += f.size * f.count;
            }
            for i in 0..n {
                let rec = &payload[i * record..(i + 1) * record];
                for &fi in &wanted {
                    let f = &fields[fi];
                    get[fi]
                        .push(pcd_value(&rec[offsets[fi]..offsets[fi] + f.size], f.kind, f.size).unwrap_or(f64::NAN));
                }
                if let Some(fi) = rgb_idx {
                    let b = &rec[offsets[fi]..offsets[fi] + 4.min(fields[fi].size)];
                    rgb_raw.push(if b.len() == 4 { u32::from_le_bytes(b.try_into().unwrap_or([0; 4])) } else { 0 });
                }
            }
        }
        "binary_compressed" => {
            if payload.len() < 8 {
                return Err("PCD binary_compressed data has no size header".into());
            }
            let csize = u32::from_le_bytes(payload[0..4].try_into().unwrap_or([0; 4])) as usize;
            let usize_ = u32::from_le_bytes(payload[4..8].try_into().unwrap_or([0; 4])) as usize;
            let need = n.checked_mul(record).ok_or("PCD size overflow")?;
            if usize_ != need {
                return Err(format!(
                    "PCD binary_compressed: uncompressed size {usize_}, {n} points of {record} bytes need {need}"
                ));
            }
            if payload.len() < 8 + csize {
                return Err(format!(
                    "PCD binary_compressed: {} compressed bytes, the header says {csize}",
                    payload.len() - 8
                ));
            }
            let raw =
                lzf::decompress(&payload[8..8 + csize], usize_).map_err(|e| format!("PCD binary_compressed: {e}"))?;
            // Column-major: all of field 0, then all of field 1, …
            let mut off = 0;
            for (fi, f) in fields.iter().enumerate() {
                let stride = f.size * f.count;
                if wanted.contains(&fi) {
                    get[fi] = (0..n)
                        .map(|i| {
                            pcd_value(&raw[off + i * stride..off + i * stride + f.size], f.kind, f.size)
                                .unwrap_or(f64::NAN)
                        })
                        .collect();
                }
                if Some(fi) == rgb_idx && f.size == 4 {
                    rgb_raw = (0..n)
                        .map(|i| {
                            u32::from_le_bytes(raw[off + i * stride..off + i * stride + 4].try_into().unwrap_or([0; 4]))
                        })
                        .collect();
                }
                off += stride * n;
            }
        }
        other => return Err(format!("PCD DATA '{other}' unknown (expected ascii, binary or binary_compressed)")),
    }
    if n == 0 {
        return Err("the PCD file holds no points".into());
    }
    let positions = (0..n).map(|i| [get[ix][i] as f32, get[iy][i] as f32, get[iz][i] as f32]).collect();
    let normals =
        normal_idx.map(|[a, b, c]| (0..n).map(|i| [get[a][i] as f32, get[b][i] as f32, get[c][i] as f32]).collect());
    let colors = (rgb_idx.is_some() && rgb_raw.len() == n)
        .then(|| rgb_raw.iter().map(|v| [(v >> 16) as u8, (v >> 8) as u8, *v as u8]).collect());
    let mut cloud = PointCloud {
        positions,
        normals,
        colors,
        organized: (height > 1).then_some((width, height)),
        viewpoint,
        intrinsics: None,
    };
    // An organized PCD that is a back-projected depth image (a Kinect's, PCL's grabbers'): its intrinsics.
    cloud.intrinsics = super::sensor::fit_intrinsics(&cloud);
    Ok(cloud)
}

// ---------------------------------------------------------------------------------------------------- depth PNG

#[derive(serde::Deserialize)]
struct IntrinsicsFile {
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    depth_scale: f64,
    #[serde(default)]
    width: Option<usize>,
    #[serde(default)]
    height: Option<usize>,
    #[serde(default)]
    distortion: Option<serde_json::Value>,
    #[serde(default)]
    #[allow(dead_code)]
    model: Option<String>,
    #[serde(flatten)]
    #[allow(dead_code)]
    other: serde_json::Map<String, serde_json::Value>,
}

/// Parses an intrinsics JSON: `fx, fy, cx, cy` (px), `depth_scale` (m per unit), optional `width`, `height`,
/// `distortion` (ignored, with a warning on stderr).
pub fn parse_intrinsics(bytes: &[u8]) -> Result<Intrinsics, crate::error::FormatError> {
    parse_intrinsics_message(bytes).map_err(crate::error::FormatError)
}

fn parse_intrinsics_message(bytes: &[u8]) -> Result<Intrinsics, String> {
    let de = &mut serde_json::Deserializer::from_slice(bytes);
    let f: IntrinsicsFile = serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        if path == "." { e.into_inner().to_string() } else { format!("{path}: {}", e.into_inner()) }
    })?;
    for (name, v) in [("fx", f.fx), ("fy", f.fy), ("depth_scale", f.depth_scale)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(format!("{name} must be positive, got {v}"));
        }
    }
    if !(f.cx.is_finite() && f.cy.is_finite()) {
        return Err("cx and cy must be finite".into());
    }
    if let Some(d) = &f.distortion {
        let nonzero = d.as_array().is_some_and(|a| a.iter().any(|x| x.as_f64().is_some_and(|v| v != 0.0)));
        if nonzero {
            eprintln!("warning: lens distortion coefficients are ignored (a D435 depth stream is undistorted)");
        }
    }
    Ok(Intrinsics {
        fx: f.fx,
        fy: f.fy,
        cx: f.cx,
        cy: f.cy,
        depth_scale: f.depth_scale,
        width: f.width.unwrap_or(0),
        height: f.height.unwrap_or(0),
    })
}

/// Back-projects a depth image (row-major `width × height` raw units, 0 = no depth) into an organized cloud in
/// the camera optical frame.
pub fn depth_to_cloud(depth: &[u16], width: usize, height: usize, intr: &Intrinsics) -> PointCloud {
    let mut positions = Vec::with_capacity(width * height);
    for v in 0..height {
        for u in 0..width {
            let d = depth[v * width + u];
            if d == 0 {
                positions.push([f32::NAN; 3]);
            } else {
                let z = d as f64 * intr.depth_scale;
                positions.push([
                    ((u as f64 - intr.cx) * z / intr.fx) as f32,
                    ((v as f64 - intr.cy) * z / intr.fy) as f32,
                    z as f32,
                ]);
            }
        }
    }
    PointCloud {
        positions,
        organized: Some((width, height)),
        intrinsics: Some(Intrinsics { width, height, ..*intr }),
        ..Default::default()
    }
}

/// Decodes a 16-bit grayscale PNG depth image and back-projects it with `intr`.
pub fn parse_depth_png(png: &[u8], intr: &Intrinsics) -> Result<PointCloud, crate::error::FormatError> {
    parse_depth_png_message(png, intr).map_err(crate::error::FormatError)
}

fn parse_depth_png_message(png: &[u8], intr: &Intrinsics) -> Result<PointCloud, String> {
    let img = image::load_from_memory_with_format(png, image::ImageFormat::Png)
        .map_err(|e| format!("unreadable PNG: {e}"))?;
    let img = match img {
        image::DynamicImage::ImageLuma16(i) => i,
        other => return Err(format!("a depth PNG must be 16-bit grayscale, this one is {:?}", other.color())),
    };
    let (w, h) = (img.width() as usize, img.height() as usize);
    if (intr.width != 0 && intr.width != w) || (intr.height != 0 && intr.height != h) {
        return Err(format!("the image is {w}×{h} but the intrinsics are for {}×{}", intr.width, intr.height));
    }
    let cloud = depth_to_cloud(img.as_raw(), w, h, intr);
    if cloud.valid_count() == 0 {
        return Err("the depth image has no valid (non-zero) pixel".into());
    }
    Ok(cloud)
}

/// Writes a depth image (raw units) as a 16-bit grayscale PNG.
pub fn write_depth_png(path: &Path, depth: &[u16], width: usize, height: usize) -> Result<(), InputError> {
    let img = image::ImageBuffer::<image::Luma<u16>, _>::from_raw(width as u32, height as u32, depth.to_vec())
        .ok_or_else(|| InputError::invalid(path, "depth buffer size does not match width × height"))?;
    img.save(path).map_err(|e| InputError::invalid(path, format!("cannot write PNG: {e}")))
}

/// Writes `cloud` as an organized (or unorganized) binary PCD v0.7 with fields x y z.
pub fn write_pcd(path: &Path, cloud: &PointCloud) -> Result<(), InputError> {
    let io = |source| InputError::Io { path: path.into(), source };
    let (w, h) = cloud.organized.unwrap_or((cloud.len(), 1));
    let mut out = std::io::BufWriter::new(std::fs::File::create(path).map_err(io)?);
    let v = cloud.viewpoint;
    write!(
        out,
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH {w}\nHEIGHT {h}\nVIEWPOINT {} {} {} 1 0 0 0\nPOINTS {}\nDATA binary\n",
        v[0],
        v[1],
        v[2],
        cloud.len()
    )
    .map_err(io)?;
    for p in &cloud.positions {
        for x in p {
            out.write_all(&x.to_le_bytes()).map_err(io)?;
        }
    }
    out.flush().map_err(io)
}
