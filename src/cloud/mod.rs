//! Point clouds: the one type every reader produces ([`PointCloud`]), the readers and writer ([`io`]) and the
//! preprocessing filters ([`filter`]).

pub mod filter;
pub mod io;
pub mod lzf;
pub mod recording;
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

/// Squared distance between two points (m², f32): the cheap test before a point's conversion and transform.
pub fn dist2(p: &[f32; 3], c: &[f32; 3]) -> f32 {
    (p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2) + (p[2] - c[2]).powi(2)
}

/// A box in normalised image coordinates, [x/z min, y/z min, x/z max, y/z max], from the camera centre.
pub type ViewBox = [f64; 4];

/// The [`ViewBox`] that holds a sphere (centre, radius in m, camera frame), or `None` when the sphere reaches the
/// camera's plane (z ≤ 1 mm: no box bounds it). Exact: each side is a plane through the camera centre tangent to
/// the sphere (x = k·z with |c_x − k·c_z| = r·√(1 + k²), and the same in y), so the box is the bounding
/// rectangle of the sphere's image.
pub fn sphere_view_box(centre: [f64; 3], radius: f64) -> Option<ViewBox> {
    let (cz, r) = (centre[2], radius.abs());
    if cz - r <= 1e-3 {
        return None;
    }
    // The two roots of k²(c_z² − r²) − 2k·c·c_z + c² − r² = 0; c_z > r keeps both real and the first the smaller.
    let a = cz * cz - r * r;
    let range = |c: f64| {
        let s = r * (c * c + a).sqrt();
        ((c * cz - s) / a, (c * cz + s) / a)
    };
    let ((x0, x1), (y0, y1)) = (range(centre[0]), range(centre[1]));
    Some([x0, y0, x1, y1])
}

/// The [`ViewBox`] that holds an axis-aligned box (lowest and highest corner, m, camera frame), or `None` when it
/// reaches the camera's plane (z ≤ 1 mm). Exact: x/z and y/z are extreme at the corners.
pub fn aabb_view_box(lo: [f64; 3], hi: [f64; 3]) -> Option<ViewBox> {
    if lo[2] <= 1e-3 || (0..3).any(|i| lo[i].is_nan() || hi[i].is_nan() || lo[i] > hi[i]) {
        return None;
    }
    let range = |l: f64, h: f64| ((l / lo[2]).min(l / hi[2]), (h / lo[2]).max(h / hi[2]));
    let ((x0, x1), (y0, y1)) = (range(lo[0], hi[0]), range(lo[1], hi[1]));
    Some([x0, y0, x1, y1])
}

impl PointCloud {
    /// The pixel rectangle [u0, u1) × [v0, v1) whose rays lie in `bb` (two pixels of margin on every side, for
    /// rounding and a reader's deprojection), as `[u0, u1, v0, v1]`: for an organized cloud with intrinsics of its
    /// size and the camera at the origin, else `None` (no image to cut).
    pub fn view_rect(&self, bb: &ViewBox) -> Option<[usize; 4]> {
        let ((w, h), i) = (self.organized?, self.intrinsics?);
        if i.width != w || i.height != h || self.viewpoint != [0.0; 3] || self.positions.len() != w * h {
            return None;
        }
        if !bb.iter().all(|x| x.is_finite()) {
            return None;
        }
        let clamp = |x: f64, n: usize| x.clamp(0.0, n as f64) as usize;
        let (u0, u1) = (clamp((i.fx * bb[0] + i.cx).floor() - 2.0, w), clamp((i.fx * bb[2] + i.cx).ceil() + 3.0, w));
        let (v0, v1) = (clamp((i.fy * bb[1] + i.cy).floor() - 2.0, h), clamp((i.fy * bb[3] + i.cy).ceil() + 3.0, h));
        Some([u0, u1.max(u0), v0, v1.max(v0)])
    }

    /// The pixels whose rays lie in any of `boxes` ([`Self::view_rect`] of each), as spans `[v, u0, u1]` (the
    /// pixels u0..u1 of row v): disjoint, in storage order. `None` where the cloud has no image to cut or a box is
    /// not finite.
    pub fn view_spans(&self, boxes: &[ViewBox]) -> Option<Vec<[usize; 3]>> {
        let (_, h) = self.organized?;
        let mut rows: Vec<Vec<[usize; 2]>> = vec![Vec::new(); h];
        for bb in boxes {
            let [u0, u1, v0, v1] = self.view_rect(bb)?;
            for row in &mut rows[v0..v1] {
                row.push([u0, u1]);
            }
        }
        let mut spans = Vec::new();
        for (v, row) in rows.iter_mut().enumerate() {
            merge_spans(row, |[a, b]| spans.push([v, a, b]));
        }
        Some(spans)
    }

    /// [`Self::rows_in_view`] for the union of `boxes` ([`Self::view_spans`]): the points seen in any of them,
    /// each once, in storage order; every point where there are no spans (or a box is `None`).
    pub fn spans_in_view(&self, boxes: &[Option<ViewBox>]) -> Vec<&[[f32; 3]]> {
        let w = self.organized.map_or(0, |o| o.0);
        let spans = boxes.iter().copied().collect::<Option<Vec<ViewBox>>>().and_then(|b| self.view_spans(&b));
        match spans {
            Some(s) => s.iter().map(|&[v, u0, u1]| &self.positions[v * w + u0..v * w + u1]).collect(),
            None => vec![&self.positions[..]],
        }
    }

    /// The rows of pixels, as slices of `positions`, whose rays lie in `bb` ([`Self::view_rect`]): the only points
    /// that can be seen inside it. One slice of every point where there is no rectangle (or for `None`, an
    /// unbounded box). In either case the points come in storage order, so a filter over them gives the same list
    /// as over all points.
    pub fn rows_in_view(&self, bb: Option<ViewBox>) -> Vec<&[[f32; 3]]> {
        let Some([u0, u1, v0, v1]) = bb.and_then(|bb| self.view_rect(&bb)) else { return vec![&self.positions[..]] };
        let w = self.organized.map_or(0, |o| o.0);
        (v0..v1).map(|v| &self.positions[v * w + u0..v * w + u1]).collect()
    }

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
        use rayon::prelude::*;
        // In chunks on every core, eight points at a time ([`count_finite`]): a frame's 400k points are ~5 MB to
        // read.
        self.positions.par_chunks(1 << 15).map(count_finite).sum()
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

/// `rows` (slices of a cloud's positions) cut into pieces of at most 4096 points, in order: the units an image scan
/// runs in parallel (an unorganized cloud is one row).
pub fn row_pieces<'a>(rows: &[&'a [[f32; 3]]]) -> Vec<&'a [[f32; 3]]> {
    rows.iter().flat_map(|r| r.chunks(4096)).collect()
}

/// The union of the column spans `[u0, u1)` of one image row (sorted in place; empty ones dropped), handed to `emit`
/// as disjoint spans from left to right.
pub(crate) fn merge_spans(row: &mut [[usize; 2]], mut emit: impl FnMut([usize; 2])) {
    row.sort_unstable();
    let mut cur: Option<[usize; 2]> = None;
    for &[a, b] in row.iter().filter(|s| s[0] < s[1]) {
        match &mut cur {
            Some(c) if a <= c[1] => c[1] = c[1].max(b),
            _ => cur.replace([a, b]).into_iter().for_each(&mut emit),
        }
    }
    cur.into_iter().for_each(emit);
}

/// `rows` (slices of a cloud's positions) in batches of consecutive slices of about `points` points each (a slice
/// longer than that is cut into pieces of `points`, as [`row_pieces`] cuts them at 4096): work items for a
/// parallel scan where rows or spans are short. The points come in storage order, batch after batch.
pub fn row_batches<'a>(rows: &[&'a [[f32; 3]]], points: usize) -> Vec<Vec<&'a [[f32; 3]]>> {
    let points = points.max(1);
    let mut batches = Vec::new();
    let (mut cur, mut len) = (Vec::new(), 0);
    for piece in rows.iter().flat_map(|r| r.chunks(points)) {
        cur.push(piece);
        len += piece.len();
        if len >= points {
            batches.push(std::mem::take(&mut cur));
            len = 0;
        }
    }
    if !cur.is_empty() {
        batches.push(cur);
    }
    batches
}

/// `f` of each point of `rows` (slices of a cloud's positions, as [`PointCloud::rows_in_view`] gives them) whose
/// depth z lies in `z_range` (m; NaN does not), its `Some`s in storage order. The depth test comes first, in the
/// loop itself: in most image cuts most pixels see something nearer or farther than the region sought, and one
/// comparison pair settles them. Pieces of up to 4096 points ([`row_pieces`]) run in parallel, each as a plain
/// loop (through rayon's per-item `flat_map_iter` the same scan took about twice as long).
pub fn filter_map_rows<T: Send>(
    rows: &[&[[f32; 3]]],
    z_range: [f32; 2],
    f: impl Fn(&[f32; 3]) -> Option<T> + Sync,
) -> Vec<T> {
    use rayon::prelude::*;
    let [z0, z1] = z_range;
    let parts: Vec<Vec<T>> = row_pieces(rows)
        .par_iter()
        .map(|piece| {
            let mut out = Vec::new();
            for p in piece.iter() {
                if p[2] >= z0 && p[2] <= z1 {
                    out.extend(f(p));
                }
            }
            out
        })
        .collect();
    let mut out = Vec::with_capacity(parts.iter().map(Vec::len).sum());
    for part in parts {
        out.extend(part);
    }
    out
}

/// An f32's exponent bits: all ones for NaN and ±∞.
const EXP: u32 = 0x7f80_0000;

/// How many of `points` have all three coordinates finite ([`is_finite`]): eight points (24 coordinates) at a
/// time, a flag for each coordinate whose exponent bits are all ones, OR-ed per point (a loop the compiler turns
/// into SIMD lanes, where a test per point takes its three coordinates apart).
pub fn count_finite(points: &[[f32; 3]]) -> usize {
    let mut blocks = points.as_flattened().chunks_exact(24);
    let mut bad = 0usize;
    for b in &mut blocks {
        let f: [u32; 24] = std::array::from_fn(|i| (b[i].to_bits() & EXP == EXP) as u32);
        bad += (0..8).map(|j| (f[3 * j] | f[3 * j + 1] | f[3 * j + 2]) as usize).sum::<usize>();
    }
    let rest = blocks.remainder().len() / 3;
    let tail = &points[points.len() - rest..];
    points.len() - rest - bad + tail.iter().filter(|p| is_finite(p)).count()
}

/// A point's depth z where all three coordinates are finite, else NaN (as [`is_finite`] tests), in arithmetic, not a
/// test: z + (0·x + 0·y + 0·z) is z wherever all three are finite (the bracket is ±0), and NaN wherever one is
/// NaN or ±∞ (0·∞ is NaN), so the compiler can run many points through SIMD lanes. A depth of −0 may read +0,
/// equal to it in every comparison.
#[inline(always)]
pub fn finite_depth(p: &[f32; 3]) -> f32 {
    p[2] + (0.0 * p[0] + 0.0 * p[1] + 0.0 * p[2])
}

/// Appends each point's [`finite_depth`] to `out`, eight points at a time.
pub fn extend_depths(points: &[[f32; 3]], out: &mut Vec<f32>) {
    out.reserve(points.len());
    let mut blocks = points.chunks_exact(8);
    for b in &mut blocks {
        let z: [f32; 8] = std::array::from_fn(|j| finite_depth(&b[j]));
        out.extend_from_slice(&z);
    }
    out.extend(blocks.remainder().iter().map(finite_depth));
}

/// `true` when all three coordinates are finite: none has its exponent bits all ones ([`f32::is_finite`]), tested
/// without branches (the hot loops test every pixel, a quarter of a frame's invalid, in no predictable pattern).
#[inline(always)]
pub fn is_finite(p: &[f32; 3]) -> bool {
    let finite = |x: f32| x.to_bits() & EXP != EXP;
    finite(p[0]) & finite(p[1]) & finite(p[2])
}

/// The length unit of a point file's coordinates (`--units`): the planner works in metres.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Units {
    /// Metres (ROS, PCL, the RealSense SDK's exports).
    #[default]
    M,
    /// Millimetres (some scanners and CAD tools).
    Mm,
}

impl Units {
    /// Metres per unit.
    pub fn metres(self) -> f32 {
        match self {
            Units::M => 1.0,
            Units::Mm => 1e-3,
        }
    }
}

impl PointCloud {
    /// Rescales the coordinates from `units` to metres (a no-op for metres; the sensor origin scales with them).
    pub fn to_metres(&mut self, units: Units) {
        let s = units.metres();
        if s != 1.0 {
            for p in &mut self.positions {
                *p = p.map(|x| x * s);
            }
            self.viewpoint = self.viewpoint.map(|x| x * s);
        }
    }
}

/// Why a cloud's coordinates look like the wrong unit: its valid points' depths (5th to 95th percentile, in the
/// units given) lie where a depth camera cannot see (beyond 20 m or all within 5 cm).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct UnitsWarning {
    /// The units the coordinates were read in.
    pub given: Units,
    /// 5th and 95th percentile of z, in the given units.
    pub z_span: [f64; 2],
    /// The units that would make it plausible.
    pub likely: Units,
}

impl std::fmt::Display for UnitsWarning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let [lo, hi] = self.z_span;
        match self.likely {
            Units::Mm => write!(f, "z spans {lo:.0}–{hi:.0} (read as metres): millimetres? pass --units mm"),
            Units::M => write!(f, "z spans {lo:.1}–{hi:.1} mm (read as millimetres): metres? pass --units m"),
        }
    }
}

/// A [`UnitsWarning`] when `cloud`'s depths (as read in `given` units, before [`PointCloud::to_metres`]) are
/// implausible for a depth camera in those units; `None` when they are plausible or there are no valid points.
pub fn units_warning(cloud: &PointCloud, given: Units) -> Option<UnitsWarning> {
    let step = (cloud.len() / 20_000).max(1);
    let z = cloud.positions.iter().step_by(step).filter(|p| is_finite(p)).map(|p| p[2].abs() as f64);
    let q = crate::stats::quantiles(z, &[0.05, 0.95]);
    let (lo, hi) = (*q.first()?, *q.get(1)?);
    if !(lo.is_finite() && hi.is_finite()) {
        return None;
    }
    let metres = |x: f64| x * given.metres() as f64;
    let likely = if metres(lo) > 20.0 {
        Units::Mm
    } else if metres(hi) < 0.05 && given == Units::Mm {
        Units::M
    } else {
        return None;
    };
    Some(UnitsWarning { given, z_span: [lo, hi], likely })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The eight-at-a-time count is the per-point test's, and each depth [`extend_depths`] gives is the point's z
    /// where it is finite, else NaN: points with one, two or three coordinates NaN, ±∞ or the largest finite
    /// values, at random places, in clouds of every length from 0 to 70 (every remainder).
    #[test]
    fn counting_finite_points_eight_at_a_time_counts_each_point() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(8);
        let odd = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, f32::MAX, f32::MIN, -0.0, f32::MIN_POSITIVE];
        for len in 0..=70 {
            for _ in 0..20 {
                let points: Vec<[f32; 3]> = (0..len)
                    .map(|_| {
                        std::array::from_fn(|_| {
                            if rng.random_bool(0.2) { odd[rng.random_range(0..odd.len())] } else { rng.random() }
                        })
                    })
                    .collect();
                let each = points.iter().filter(|p| p.iter().all(|x| x.is_finite())).count();
                assert_eq!(count_finite(&points), each, "{points:?}");
                let mut depths = vec![7.0];
                extend_depths(&points, &mut depths);
                assert_eq!(depths.len(), len + 1);
                assert_eq!(depths[0], 7.0, "appended after what was there");
                for (p, z) in points.iter().zip(&depths[1..]) {
                    match p.iter().all(|x| x.is_finite()) {
                        true => assert_eq!(*z, p[2], "{p:?}"),
                        false => assert!(z.is_nan(), "{p:?}: {z}"),
                    }
                }
            }
        }
    }

    #[test]
    fn valid_count_and_is_finite_agree_with_f32_is_finite_on_every_kind_of_non_finite_coordinate() {
        let odd = [f32::NAN, -f32::NAN, f32::INFINITY, f32::NEG_INFINITY];
        let fine = [0.0, -0.0, f32::MIN_POSITIVE / 2.0, f32::MAX, -f32::MAX, 1.5];
        let mut positions = Vec::new();
        // Each odd value in each coordinate among finite points, and 70k finite points (several parallel chunks).
        for (k, &x) in odd.iter().chain(&fine).enumerate() {
            for axis in 0..3 {
                let mut p = [0.25, -1.0, 2.0];
                p[axis] = x;
                positions.push(p);
                positions.push([fine[k % fine.len()]; 3]);
            }
        }
        positions.extend((0..70_000).map(|i| [i as f32 * 1e-3, -0.5, 1.0 + (i % 7) as f32]));
        positions.push([f32::NAN; 3]);
        let cloud = PointCloud::from_positions(positions);
        for p in &cloud.positions {
            assert_eq!(is_finite(p), p.iter().all(|x| x.is_finite()), "{p:?}");
        }
        let expected = cloud.positions.iter().filter(|p| p.iter().all(|x| x.is_finite())).count();
        assert_eq!(expected, cloud.len() - 4 * 3 - 1);
        assert_eq!(cloud.valid_count(), expected);
    }

    /// Points spread over a sphere's surface (a Fibonacci lattice), camera frame.
    fn on_sphere(c: [f64; 3], r: f64, n: usize) -> Vec<[f64; 3]> {
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        (0..n)
            .map(|i| {
                let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
                let (s, a) = ((1.0 - z * z).sqrt(), golden * i as f64);
                [c[0] + r * s * a.cos(), c[1] + r * s * a.sin(), c[2] + r * z]
            })
            .collect()
    }

    /// The smallest box over the points' projections, [x/z min, y/z min, x/z max, y/z max].
    fn hull(points: &[[f64; 3]]) -> ViewBox {
        points.iter().fold([f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY], |b, p| {
            let (x, y) = (p[0] / p[2], p[1] / p[2]);
            [b[0].min(x), b[1].min(y), b[2].max(x), b[3].max(y)]
        })
    }

    #[test]
    fn a_spheres_view_box_is_the_bounding_rectangle_of_its_image() {
        for (c, r) in [([0.0, 0.0, 1.0], 0.5), ([-0.29, -0.08, 0.65], 0.26), ([0.4, -0.3, 2.0], 0.065)] {
            let b = sphere_view_box(c, r).unwrap();
            let h = hull(&on_sphere(c, r, 200_000));
            for k in 0..4 {
                // Holds every point, and no wider than the lattice's spacing allows.
                let (inside, gap) = if k < 2 { (b[k] <= h[k], h[k] - b[k]) } else { (b[k] >= h[k], b[k] - h[k]) };
                assert!(inside && gap < 1e-3 * (b[2] - b[0]), "side {k}: box {b:?}, points {h:?}");
            }
        }
        // 30° either side for a sphere of half its distance's radius, straight ahead.
        let b = sphere_view_box([0.0, 0.0, 1.0], 0.5).unwrap();
        assert!((b[2] - 30f64.to_radians().tan()).abs() < 1e-12 && (b[0] + b[2]).abs() < 1e-12);
        assert_eq!(sphere_view_box([0.0, 0.0, 0.5], 0.5), None);
    }

    #[test]
    fn a_boxs_view_box_is_the_bounding_rectangle_of_its_corners() {
        let (lo, hi) = ([-0.3, 0.1, 0.4], [0.2, 0.25, 0.9]);
        let corners: Vec<[f64; 3]> =
            (0..8).map(|i| [[lo[0], hi[0]][i & 1], [lo[1], hi[1]][(i >> 1) & 1], [lo[2], hi[2]][i >> 2]]).collect();
        assert_eq!(aabb_view_box(lo, hi), Some(hull(&corners)));
        assert_eq!(aabb_view_box([0.0, 0.0, 0.0], hi), None);
        assert_eq!(aabb_view_box(hi, lo), None);
        assert_eq!(aabb_view_box([f64::NAN, 0.0, 0.5], hi), None);
    }

    #[test]
    fn filtered_rows_keep_storage_order_and_leave_out_depths_outside_the_window() {
        // Rows longer and shorter than a parallel piece, NaN holes among them.
        let pts: Vec<[f32; 3]> = (0..20_000)
            .map(|i| if i % 7 == 3 { [f32::NAN; 3] } else { [i as f32, 0.0, (i % 100) as f32 / 4.0] })
            .collect();
        let rows: Vec<&[[f32; 3]]> = vec![&pts[..9000], &pts[9000..9001], &pts[9001..]];
        let got = filter_map_rows(&rows, [5.0, 12.5], |p| (p[0] as usize % 3 != 0).then_some(p[0] as usize));
        let want: Vec<usize> =
            (0..20_000).filter(|i| i % 7 != 3 && (20..=50).contains(&(i % 100)) && i % 3 != 0).collect();
        assert_eq!(got, want);
    }
}
