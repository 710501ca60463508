//! Point clouds: the one type every reader produces ([`PointCloud`]), the readers and writer ([`io`]) and the
//! preprocessing filters ([`filter`]).

pub mod filter;
pub mod io;
pub mod lzf;
pub mod sensor;

/// A point cloud in the camera optical frame (x right, y down, z forward), metres.
///
/// When `width × height` is set the cloud is *organized*: `positions[v * width + u]` is pixel (u, v), and pixels
/// without depth hold NaN coordinates. Filters that remove points make a cloud unorganized.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointCloud {
    /// Point positions (m).
    pub positions: Vec<[f32; 3]>,
    /// Unit normals, when the source had them.
    pub normals: Option<Vec<[f32; 3]>>,
    /// Colours (8-bit RGB), when the source had them.
    pub colors: Option<Vec<[u8; 3]>>,
    /// Image width and height for an organized cloud.
    pub organized: Option<(usize, usize)>,
    /// The sensor origin (m), toward which normals are oriented.
    pub viewpoint: [f32; 3],
    /// Pinhole intrinsics, when known (a depth image or a recorded camera).
    pub intrinsics: Option<Intrinsics>,
}

/// Pinhole camera intrinsics (pixels) and the depth unit.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Intrinsics {
    /// Focal length along x (px).
    pub fx: f64,
    /// Focal length along y (px).
    pub fy: f64,
    /// Principal point x (px).
    pub cx: f64,
    /// Principal point y (px).
    pub cy: f64,
    /// Metres per depth unit (D435: 0.001).
    pub depth_scale: f64,
    /// Image width (px).
    pub width: usize,
    /// Image height (px).
    pub height: usize,
}

impl PointCloud {
    /// An unorganized cloud from positions, viewpoint at the origin.
    pub fn from_positions(positions: Vec<[f32; 3]>) -> Self {
        Self { positions, ..Default::default() }
    }

    /// Number of points (including NaN holes of an organized cloud).
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// `true` when there are no points.
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// Number of points with finite coordinates.
    pub fn valid_count(&self) -> usize {
        self.positions.iter().filter(|p| is_finite(p)).count()
    }

    /// Keeps the points where `keep[i]` is true; the cloud becomes unorganized. Returns how many were removed.
    pub fn retain_mask(&mut self, keep: &[bool]) -> usize {
        let before = self.positions.len();
        let mut it = keep.iter();
        self.positions.retain(|_| *it.next().unwrap_or(&false));
        if let Some(n) = &mut self.normals {
            let mut it = keep.iter();
            n.retain(|_| *it.next().unwrap_or(&false));
        }
        if let Some(c) = &mut self.colors {
            let mut it = keep.iter();
            c.retain(|_| *it.next().unwrap_or(&false));
        }
        self.organized = None;
        before - self.positions.len()
    }
}

/// `true` when all three coordinates are finite.
pub fn is_finite(p: &[f32; 3]) -> bool {
    p[0].is_finite() && p[1].is_finite() && p[2].is_finite()
}
