//! Rim segmentation: the nozzle's exit rim as a 3-D circle fitted by seeded RANSAC and refined by least squares, to
//! the depth-edge (occluding boundary) points of the frame; then the wall measured at the rim ([`measure`]) and the
//! hypothesis verified on positive evidence ([`verify`]) before anything is planned on it.
//!
//! The rim's outer edge is a depth edge almost everywhere around the exit (against the background, the case or the
//! bell's own far wall), and so is its inner edge on the near side. Points on the near side of a depth jump are
//! taken as candidates. An unorganized cloud is first re-projected through its intrinsics, or through nominal D435
//! ones, so that both kinds of input go the same way. The radius prior comes from the target model. RANSAC keeps
//! the best few distinct circles; each is refined, measured and verified in turn, and the first that passes is the
//! rim. Not done: curvature-based candidates.

pub mod measure;
pub mod verify;

use std::ops::Range;

use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::cloud::{Intrinsics, PointCloud, is_finite};
use crate::geometry::tangent_basis;

pub use measure::{ContourFit, Source, WallMeasure};
pub use verify::{Evidence, TestOutcome, VerifyTest};
// measure_half_angle moved into measure::fit_contour.

/// What the segmentation may assume.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RimPrior {
    /// Inner radius of the rim at the exit (m).
    pub inner_radius: f64,
    /// Wall thickness (m).
    pub wall_thickness: f64,
    /// Accepted radius range as a factor of the prior.
    pub radius_tolerance: f64,
    /// The model's exit half-angle (rad), for the wall's radial extent when the contour is not measured.
    pub exit_half_angle: f64,
    /// Confidence in [0, 1] a hypothesis needs ([`verify`]); 0.5 means every test passes at its threshold.
    pub min_confidence: f64,
}

impl RimPrior {
    /// A prior from a target's exit radius and wall, ±20 % on the radius, the default confidence.
    pub fn of(nozzle: &crate::models::target::Nozzle) -> Self {
        Self {
            inner_radius: nozzle.exit_radius,
            wall_thickness: nozzle.wall_thickness,
            radius_tolerance: 0.2,
            exit_half_angle: nozzle.half_angle(0.0),
            min_confidence: verify::DEFAULT_MIN_CONFIDENCE,
        }
    }
}

/// The fitted rim (camera frame, metres).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Rim {
    /// Centre of the exit plane.
    pub center: [f64; 3],
    /// Unit axis out of the exit.
    pub axis: [f64; 3],
    /// Inner radius at the exit (m): measured from the lip's inner edge or the inner wall where seen, else the
    /// outer edge less the model's wall (`wall.radius_source`).
    pub radius: f64,
    /// Wall thickness at the exit used for planning (m): measured where the lip is resolved, else the model's
    /// (`wall.thickness_source`).
    pub wall_thickness: f64,
    /// The wall and contour as measured, with sources and uncertainties.
    pub wall: WallMeasure,
    /// Inlier count.
    pub inliers: usize,
    /// Angular coverage of the inliers around the circle (degrees).
    pub arc_coverage_deg: f64,
    /// RMS distance of the inliers to the circle (m).
    pub fit_rms: f64,
    /// Exit half-angle of the inner wall near the rim, measured from the bell points behind the exit (degrees);
    /// `None` when too little of the inner wall near the rim is seen.
    pub exit_half_angle_deg: Option<f64>,
    /// The verdict on the fit.
    pub quality: RimQuality,
    /// Every verification test with its measured value and threshold.
    pub evidence: Evidence,
    /// Confidence in [0, 1]: the smallest test score (0.5 at a test's threshold).
    pub confidence: f64,
    /// Which 10° bins of azimuth (from the x of [`crate::grasp::rim_frame`]) hold inliers: the observed arc.
    #[serde(skip)]
    pub arc_bins: [bool; 36],
    /// The lip's radial departure from the fitted circle per 10° of azimuth (m, outward positive; from the x of
    /// [`crate::grasp::rim_frame`]): the median over both edges' points in the bin and its neighbours, where ≥ 12
    /// show it (4 in the bin itself). An oval exit departs by millimetres where a circle cannot follow.
    pub lip_offset_m: Vec<Option<f64>>,
}

/// The verdict on a rim fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RimQuality {
    /// At least half the rim seen, and the fit within the depth noise.
    Good,
    /// At least a quarter of the rim seen.
    Fair,
    /// A short arc (60°–90°): centre and radius are weakly determined along the chord.
    Poor,
}

impl Rim {
    /// A rim known from elsewhere (a model, ground truth, another detector): seen all round, no fit statistics.
    pub fn known(center: [f64; 3], axis: [f64; 3], radius: f64, wall_thickness: f64) -> Self {
        Self {
            center,
            axis,
            radius,
            wall_thickness,
            wall: WallMeasure::from_model(radius, wall_thickness),
            inliers: 0,
            arc_coverage_deg: 360.0,
            fit_rms: 0.0,
            exit_half_angle_deg: None,
            quality: RimQuality::Good,
            evidence: Evidence::default(),
            confidence: 1.0,
            arc_bins: [true; 36],
            lip_offset_m: vec![None; 36],
        }
    }

    /// The lip's radial departure from the circle at `azimuth` (rad, from the rim frame's x; m): interpolated
    /// between the centres of the neighbouring bins of [`Rim::lip_offset_m`] that know it, 0 where neither does.
    pub fn lip_offset_at(&self, azimuth: f64) -> f64 {
        let n = self.lip_offset_m.len();
        if n == 0 {
            return 0.0;
        }
        let x = azimuth.to_degrees().rem_euclid(360.0) / (360.0 / n as f64) - 0.5;
        let i0 = x.floor().rem_euclid(n as f64) as usize;
        let i1 = (i0 + 1) % n;
        let f = x - x.floor();
        match (self.lip_offset_m[i0], self.lip_offset_m[i1]) {
            (Some(a), Some(b)) => a + (b - a) * f,
            (Some(a), None) | (None, Some(a)) => a,
            (None, None) => 0.0,
        }
    }

    /// The point at `azimuth` (rad, from the rim frame's x) on the circle through the middle of the rim annulus.
    pub fn mid_point(&self, azimuth: f64) -> Vector3<f64> {
        let (u, v) = tangent_basis(&Vector3::from(self.axis));
        Vector3::from(self.center) + (u * azimuth.cos() + v * azimuth.sin()) * (self.radius + 0.5 * self.wall_thickness)
    }

    /// Whether the rim is seen at `azimuth` (rad, from the rim frame's x).
    pub fn observed_at(&self, azimuth: f64) -> bool {
        self.arc_bins[(azimuth.to_degrees().rem_euclid(360.0) / 10.0) as usize % 36]
    }
}

/// Why no rim was found.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NoRim {
    /// Too few valid points.
    #[error("too few points ({0}) to look for a rim")]
    TooFewPoints(usize),
    /// No circle of the expected radius among the edge points.
    #[error("no circular edge of radius {expected_mm:.0} mm ±{tol_pct:.0} % among {candidates} edge points")]
    NoCircularEdge {
        /// Prior radius (mm).
        expected_mm: f64,
        /// Tolerance (%).
        tol_pct: f64,
        /// Edge points tried.
        candidates: usize,
    },
    /// The best circle covers too short an arc.
    #[error("the best circle covers only {0:.0}° of arc (60° needed)")]
    ArcTooShort(f64),
    /// A circle was found but failed verification: the test that failed, with its numbers.
    #[error("{}", verify::describe_failure(.radius_m, .depth_m, .failed, .confidence))]
    Unverified {
        /// Inner radius of the best hypothesis (m).
        radius_m: f64,
        /// Its centre's distance from the camera (m).
        depth_m: f64,
        /// The test that failed (the lowest score).
        failed: TestOutcome,
        /// The hypothesis' confidence.
        confidence: f64,
        /// Every test of that hypothesis.
        evidence: Box<Evidence>,
    },
}

impl NoRim {
    /// A short name of the reason, for summaries.
    pub fn kind(&self) -> &'static str {
        match self {
            NoRim::TooFewPoints(_) => "too few points",
            NoRim::NoCircularEdge { .. } => "no circular edge",
            NoRim::ArcTooShort(_) => "arc too short",
            NoRim::Unverified { failed, .. } => failed.test.name(),
        }
    }
}

/// Fewest RANSAC hypotheses.
pub const RANSAC_MIN: usize = 400;
/// Fewest RANSAC hypotheses of a tracked search ([`RimSearch::along`]): its edges are those of the annulus about the
/// last frame's rim, most of them on the rim (the adaptive stop asks for ~50 where half the points are inliers).
pub const RANSAC_MIN_TRACKED: usize = 100;
/// Most RANSAC hypotheses.
pub const RANSAC_MAX: usize = 3000;

/// Edge points each RANSAC hypothesis is scored on.
pub const PROBE_POINTS: usize = 1500;

/// Distinct RANSAC circles refined and verified, best first.
pub const HYPOTHESES_VERIFIED: usize = 4;

/// Nominal D435 intrinsics for re-projecting an unorganized cloud: 848×480, 90° horizontal field of view.
fn nominal_intrinsics() -> Intrinsics {
    crate::cloud::sensor::d435_intrinsics(848, 480)
}

pub use crate::cloud::sensor::Sensor;

/// The points of a depth image by pixel (row-major), NaN where none.
pub(crate) trait Pixels: Sync {
    fn at(&self, k: usize) -> &[f32; 3];

    /// Appends the depth of each pixel of `ks` to `out` for the lanes of [`edges_of`]: NaN unless every coordinate
    /// is finite ([`crate::cloud::finite_depth`]), so a comparison with it fails where the scalar test's
    /// `is_finite` would.
    #[inline(always)]
    fn depths(&self, ks: Range<usize>, out: &mut Vec<f32>) {
        out.extend(ks.map(|k| crate::cloud::finite_depth(self.at(k))));
    }
}

impl Pixels for [[f32; 3]] {
    #[inline(always)]
    fn at(&self, k: usize) -> &[f32; 3] {
        &self[k]
    }

    #[inline(always)]
    fn depths(&self, ks: Range<usize>, out: &mut Vec<f32>) {
        crate::cloud::extend_depths(&self[ks], out);
    }
}

/// An unorganized cloud's z-buffer re-projection: the index of each pixel's nearest point (`u32::MAX`: none), 4
/// bytes a pixel where a copy of the points would be 12 (on this VM a frame's fresh pages cost more than its
/// projection).
pub(crate) struct Reprojected<'a> {
    index: Vec<u32>,
    points: &'a [[f32; 3]],
}

const NO_POINT: [f32; 3] = [f32::NAN; 3];

impl Pixels for Reprojected<'_> {
    #[inline(always)]
    fn at(&self, k: usize) -> &[f32; 3] {
        match self.index[k] {
            u32::MAX => &NO_POINT,
            i => &self.points[i as usize],
        }
    }
}

/// A cloud as a depth image: its own points when organized, else a z-buffer re-projection.
pub(crate) enum Image<'a> {
    Own(&'a [[f32; 3]]),
    Reprojected(Reprojected<'a>),
}

impl Image<'_> {
    /// Pixels.
    fn len(&self) -> usize {
        match self {
            Image::Own(p) => p.len(),
            Image::Reprojected(r) => r.index.len(),
        }
    }
}

/// An organized view of the cloud and its size: the cloud itself when organized, else a z-buffer re-projection
/// through its intrinsics (or nominal D435 ones).
pub(crate) fn organized(cloud: &PointCloud) -> (Image<'_>, usize, usize) {
    use rayon::prelude::*;
    if let Some((w, h)) = cloud.organized {
        return (Image::Own(&cloud.positions), w, h);
    }
    let i = cloud.intrinsics.unwrap_or_else(nominal_intrinsics);
    let (w, h) = (i.width.max(1), i.height.max(1));
    // Each point's pixel (u32::MAX: none), in parallel; then the nearest point of each pixel, in the cloud's order.
    // Rounding to the nearest pixel as x + 0.5 truncated (x ≥ −0.5 here): the same pixel as `round` but at exact
    // half-pixel ties, without its library call per coordinate.
    let (wf, hf) = (w as f64, h as f64);
    let project = |p: &[f32; 3]| -> u32 {
        if !is_finite(p) || p[2] <= 0.0 {
            return u32::MAX;
        }
        let iz = 1.0 / p[2] as f64;
        let u = i.fx * p[0] as f64 * iz + i.cx + 0.5;
        let v = i.fy * p[1] as f64 * iz + i.cy + 0.5;
        // Written so that a NaN fails.
        if !(u >= 0.0 && v >= 0.0 && u < wf && v < hf) {
            return u32::MAX;
        }
        // (A pixel or point beyond u32's range, at over 4·10⁹ of them, is left out.)
        u32::try_from(v as usize * w + u as usize).unwrap_or(u32::MAX)
    };
    let mut pixel = vec![0u32; cloud.len()];
    pixel.par_chunks_mut(1 << 14).zip(cloud.positions.par_chunks(1 << 14)).for_each(|(out, pts)| {
        out.iter_mut().zip(pts).for_each(|(o, p)| *o = project(p));
    });
    let points = &cloud.positions;
    let mut index = vec![u32::MAX; w * h];
    for (j, &k) in pixel.iter().enumerate().take(u32::MAX as usize) {
        if k == u32::MAX {
            continue;
        }
        let q = &mut index[k as usize];
        if *q == u32::MAX || points[*q as usize][2] > points[j][2] {
            *q = j as u32;
        }
    }
    (Image::Reprojected(Reprojected { index, points }), w, h)
}

/// A near-side depth-edge point: its position and the image direction (du, dv) toward the far side of the jump.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdgePoint {
    /// Position (m, camera frame).
    pub p: Vector3<f64>,
    /// Image step toward the farther (or missing) neighbour: one of (±1, 0), (0, ±1).
    pub toward_far: [i8; 2],
    /// Expected distance (px) from this pixel's centre to the boundary along `toward_far`: 0.5 when the next pixel
    /// is already on the far side (or missing), 1.5 when the next is near and the one after far, 1.0 when the next is
    /// missing but the one after is far (a drop-out at the boundary).
    pub to_boundary_px: f32,
}

/// A gap in the depth image up to this many pixels wide, with the same surface on its far side, is a hole, not an
/// edge.
pub const HOLE_PX: i64 = 8;

/// Near-side points of depth edges: a neighbour 2 px away is missing (with the one between, and the surface does not
/// resume within [`HOLE_PX`]), or farther by more than 3 % of the depth and 5 σ of the depth noise there. So a jump to a farther surface marks the two pixels
/// before it, a jump to missing data only the last one; [`EdgePoint::to_boundary_px`] records which.
pub fn edge_points(cloud: &PointCloud) -> Vec<EdgePoint> {
    edge_points_in(cloud, None)
}

/// [`edge_points`] of the pixels in `rect` (`[u0, u1, v0, v1]`, as [`PointCloud::view_rect`] gives) only; the
/// whole image for `None`. The neighbours looked at may lie outside it.
pub fn edge_points_in(cloud: &PointCloud, rect: Option<[usize; 4]>) -> Vec<EdgePoint> {
    edge_points_seen_in(cloud, cloud, rect)
}

/// [`edge_points_in`] of a prefiltered `cloud`, each judged against its neighbours in the unfiltered `scene` (the
/// same image): a point the filter kept is an edge point only where the scene has a depth edge, so the boundary of
/// a depth range or a crop box, which is the filter's and not the scene's, gives none.
pub fn edge_points_seen_in(cloud: &PointCloud, scene: &PointCloud, rect: Option<[usize; 4]>) -> Vec<EdgePoint> {
    let (w, h) = image_size(cloud);
    let [u0, u1, v0, v1] = rect.unwrap_or([0, w, 0, h]);
    let spans: Vec<[usize; 3]> = (v0..v1.max(v0)).map(|v| [v, u0, u1]).collect();
    edge_points_in_spans(cloud, scene, &spans)
}

/// The size of the image [`organized`] gives the cloud (its own, or the intrinsics' for a re-projection).
fn image_size(cloud: &PointCloud) -> (usize, usize) {
    cloud.organized.unwrap_or_else(|| {
        let i = cloud.intrinsics.unwrap_or_else(nominal_intrinsics);
        (i.width.max(1), i.height.max(1))
    })
}

/// [`edge_points_seen_in`] of the pixels in `spans` only: `[v, u0, u1]`, the pixels u0..u1 of row v, disjoint and
/// in image order (as [`annulus_spans`] gives), so the points come in the order of a whole-image scan.
pub fn edge_points_in_spans(cloud: &PointCloud, scene: &PointCloud, spans: &[[usize; 3]]) -> Vec<EdgePoint> {
    let (kept, w, h) = organized(cloud);
    let sensor = Sensor::of(cloud);
    // The same cloud (nothing filtered): one re-projection serves both.
    let scene_image;
    let same = std::ptr::eq(cloud, scene);
    let img = if same {
        &kept
    } else {
        let (img, ws, hs) = organized(scene);
        if (ws, hs) != (w, h) || kept.len() != img.len() {
            // Not the same image: judge the cloud by itself.
            return edge_points_in_spans(cloud, cloud, spans);
        }
        scene_image = img;
        &scene_image
    };
    match (&kept, img) {
        (Image::Own(k), Image::Own(i)) => edges_of(*k, *i, same, w, h, &sensor, spans),
        (Image::Own(k), Image::Reprojected(i)) => edges_of(*k, i, same, w, h, &sensor, spans),
        (Image::Reprojected(k), Image::Own(i)) => edges_of(k, *i, same, w, h, &sensor, spans),
        (Image::Reprojected(k), Image::Reprojected(i)) => edges_of(k, i, same, w, h, &sensor, spans),
    }
}

/// The depth rows a band of spans in [`edges_of`] keeps: the three rows of each of its last few spans (an annulus's
/// rows hold two arcs each).
const ROWS_KEPT: usize = 16;
/// The columns (px) a row read for an arc holds beyond it on each side, for the arcs of the rows two up and down.
const ARC_PAD: usize = 16;

/// The lanes of [`edges_of`]: `z` (a multiple of four long) as consecutive fours.
fn quads(z: &[f32]) -> impl Iterator<Item = wide::f32x4> + '_ {
    z.chunks_exact(4).map(|q| wide::f32x4::new(q.try_into().expect("four depths")))
}

/// [`edge_points_in_spans`] of the `w`×`h` image `kept`, judged against `img`.
fn edges_of<K: Pixels + ?Sized, I: Pixels + ?Sized>(
    kept: &K,
    img: &I,
    same: bool,
    w: usize,
    h: usize,
    sensor: &Sensor,
    spans: &[[usize; 3]],
) -> Vec<EdgePoint> {
    use rayon::prelude::*;
    use wide::f32x4;
    let jump = 0.03f32;
    // The depth noise grows as z² (`DepthNoise`): σ(z) = σ(1 m)·z², without a division per pixel.
    let sigma_1m = sensor.sigma(1.0) as f32;
    let five_sigma = 5.0 * sigma_1m;
    let scan = EdgeScan { kept, img, w, h, jump, five_sigma };
    // Spans in bands, in parallel, collected in band order (the same list as a serial scan). A band keeps the depth
    // rows it read (NaN where a pixel is not finite): a row serves as a pixel's own, and as the row above and below
    // the pixels two rows away. Four pixels at a time are then tested for the common case, all four neighbours
    // present and not farther, in SIMD lanes; any other pixel takes the whole test, [`EdgeScan::pixel`].
    spans
        .par_chunks(16)
        .flat_map_iter(|band| {
            let mut out = Vec::new();
            // Depth rows read, as (row, first column, end column, depths); at most ROWS_KEPT.
            let mut rows: Vec<(usize, usize, usize, Vec<f32>)> = Vec::with_capacity(ROWS_KEPT);
            let mut own: Vec<f32> = Vec::new();
            for &[v, u0, u1] in band {
                let (c0, c1) = (u0.max(2), u1.min(w.saturating_sub(2)));
                if v < 2 || v + 2 >= h || c0 >= c1 {
                    continue;
                }
                // Depth rows of the image over c0 − 2..c1 + 2. A span of less than half a row (an arc of the
                // annulus, whose columns shift a little from row to row) reads ARC_PAD more columns on each side, so
                // that the row serves the spans two rows up and down too.
                let (a, b) = (c0 - 2, c1 + 2);
                let pad = if 2 * (c1 - c0) < w { ARC_PAD } else { 0 };
                let holds = |e: &(usize, usize, usize, Vec<f32>), r: usize| e.0 == r && e.1 <= a && e.2 >= b;
                let need = [v - 2, v, v + 2];
                for r in need {
                    if rows.iter().any(|e| holds(e, r)) {
                        continue;
                    }
                    // Of the rows this span does not need, the one nearest the image's top makes way (a row may
                    // hold several spans, each with its own columns; should every row kept be needed, one more is
                    // kept).
                    let spare = (rows.len() >= ROWS_KEPT)
                        .then(|| {
                            (0..rows.len())
                                .filter(|&i| !need.iter().any(|&r| holds(&rows[i], r)))
                                .min_by_key(|&i| rows[i].0)
                        })
                        .flatten();
                    let mut z = spare.map(|i| rows.swap_remove(i).3).unwrap_or_default();
                    let (s, e) = (a.saturating_sub(pad), (b + pad).min(w));
                    z.clear();
                    img.depths(r * w + s..r * w + e, &mut z);
                    rows.push((r, s, e, z));
                }
                let row = |r: usize| {
                    let e = rows.iter().find(|e| holds(e, r)).expect("read above");
                    &e.3[a - e.1..b - e.1]
                };
                let (up, mid, down) = (row(v - 2), row(v), row(v + 2));
                let centre = if same {
                    &mid[2..]
                } else {
                    own.clear();
                    kept.depths(v * w + c0..v * w + c1, &mut own);
                    &own[..]
                };
                // Pixel u's own depth is centre[u − c0], its neighbours two columns left and right mid[u − c0]
                // and mid[u − c0 + 4], two rows up and down up[u − c0 + 2] and down[u − c0 + 2]: the lanes of
                // four pixels are four consecutive depths of each, read by chunks (one load each, no index
                // checks).
                let n4 = (c1 - c0) / 4 * 4;
                let lanes = quads(&centre[..n4])
                    .zip(quads(&mid[..n4]))
                    .zip(quads(&mid[4..4 + n4]))
                    .zip(quads(&up[2..2 + n4]))
                    .zip(quads(&down[2..2 + n4]));
                for (k, ((((z, left), right), above), below)) in lanes.enumerate() {
                    let thresh = (f32x4::splat(jump) * z).max(f32x4::splat(five_sigma) * z * z);
                    let inside = |q: f32x4| (q - z).simd_le(thresh);
                    let mask = (inside(left) & inside(right) & inside(above) & inside(below)).to_bitmask();
                    if mask != 0b1111 {
                        for j in 0..4 {
                            if mask & (1 << j) == 0 {
                                scan.pixel(v, c0 + 4 * k + j, &mut out);
                            }
                        }
                    }
                }
                for u in c0 + n4..c1 {
                    scan.pixel(v, u, &mut out);
                }
            }
            out
        })
        .collect()
}

/// What [`edges_of`]'s test of one pixel reads: the kept and scene images, their size, and the jump thresholds
/// (a fraction of the depth, and 5 σ of the depth noise at 1 m).
struct EdgeScan<'a, K: ?Sized, I: ?Sized> {
    kept: &'a K,
    img: &'a I,
    w: usize,
    h: usize,
    jump: f32,
    five_sigma: f32,
}

impl<K: Pixels + ?Sized, I: Pixels + ?Sized> EdgeScan<'_, K, I> {
    /// The whole test of pixel (u, v), which must lie two pixels or more inside the image; an edge point found is
    /// pushed to `out`.
    #[inline(always)]
    fn pixel(&self, v: usize, u: usize, out: &mut Vec<EdgePoint>) {
        let Self { kept, img, w, h, jump, five_sigma } = *self;
        let p = *kept.at(v * w + u);
        if !is_finite(&p) {
            return;
        }
        // The jump must stand out of the depth noise at this depth (5 σ).
        let thresh = (jump * p[2]).max(five_sigma * p[2] * p[2]);
        // Most pixels lie inside a smooth surface: all four neighbours two pixels away present and not farther.
        let k = v * w + u;
        let inside = |q: &[f32; 3]| is_finite(q) && q[2] - p[2] <= thresh;
        if inside(img.at(k - 2)) && inside(img.at(k + 2)) && inside(img.at(k - 2 * w)) && inside(img.at(k + 2 * w)) {
            return;
        }
        for (du, dv) in [(-2i64, 0i64), (2, 0), (0, -2), (0, 2)] {
            let q = *img.at((v as i64 + dv) as usize * w + (u as i64 + du) as usize);
            // A missing neighbour counts as an edge only for a real gap (a drop-out is one pixel).
            let q1 = *img.at((v as i64 + dv / 2) as usize * w + (u as i64 + du / 2) as usize);
            let far = |q: &[f32; 3]| is_finite(q) && q[2] - p[2] > thresh;
            if !((!is_finite(&q) && !is_finite(&q1)) || far(&q)) {
                continue;
            }
            // A gap that the same surface resumes after (within HOLE_PX pixels, at this depth) is a hole in it
            // (specular or speckle drop-outs on metal), not its boundary.
            if !is_finite(&q) {
                let (ui, vi) = (u as i64, v as i64);
                let resumes = (3..=HOLE_PX).any(|k| {
                    let (x, y) = (ui + du / 2 * k, vi + dv / 2 * k);
                    x >= 0
                        && y >= 0
                        && (x as usize) < w
                        && (y as usize) < h
                        && is_finite(img.at(y as usize * w + x as usize))
                        && (img.at(y as usize * w + x as usize)[2] - p[2]).abs() <= thresh
                });
                if resumes {
                    continue;
                }
            }
            let to_boundary_px = match (is_finite(&q1), far(&q1)) {
                (false, _) if is_finite(&q) => 1.0,
                (false, _) | (true, true) => 0.5,
                (true, false) => 1.5,
            };
            out.push(EdgePoint {
                p: Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64),
                toward_far: [(du / 2) as i8, (dv / 2) as i8],
                to_boundary_px,
            });
            break;
        }
    }
}

/// The pixel spans (`[v, u0, u1]`, as [`edge_points_in_spans`] takes) whose rays can see a point within `reach` (m)
/// of the circle of `radius` about `centre` normal to `axis` (camera frame): the union of the view rectangles of
/// spheres of that reach along the circle, sampled densely enough that they overlap. `None` where the cloud has no
/// image to cut ([`PointCloud::view_rect`]) or a sphere reaches the camera's plane.
pub fn annulus_spans(
    cloud: &PointCloud,
    centre: &Vector3<f64>,
    axis: &Vector3<f64>,
    radius: f64,
    reach: f64,
) -> Option<Vec<[usize; 3]>> {
    let (u, v) = tangent_basis(axis);
    // Samples at most reach/2 apart: consecutive spheres overlap to 0.97 of the reach.
    let n = ((std::f64::consts::TAU * radius / (0.5 * reach)).ceil() as usize).clamp(24, 720);
    let boxes = (0..n)
        .map(|k| {
            let a = k as f64 * std::f64::consts::TAU / n as f64;
            crate::cloud::sphere_view_box((centre + (u * a.cos() + v * a.sin()) * radius).into(), reach)
        })
        .collect::<Option<Vec<_>>>()?;
    cloud.view_spans(&boxes)
}

/// The 10° bin (0..36) of the azimuth of `d` in the rim plane spanned by `u` (0°) and `v` (90°): the bins of
/// [`Rim::arc_bins`] and every coverage count.
pub(crate) fn azimuth_bin(d: &Vector3<f64>, u: &Vector3<f64>, v: &Vector3<f64>) -> usize {
    angle_bin(d.dot(u), d.dot(v))
}

/// tan 10°, …, tan 80°: the bounds of a quadrant's nine 10° bins.
const TAN_10S: [f64; 8] = [
    0.17632698070846498,
    0.36397023426620234,
    0.5773502691896257,
    0.8390996311772799,
    1.19175359259421,
    1.7320508075688767,
    2.7474774194546216,
    5.671281819617707,
];

/// The 10° bin of the angle atan2(y, x) in [0°, 360°) (0 for the zero vector or a NaN), without a trigonometric
/// call: the quadrant from the signs, then the bin within it from the tangent, compared with those of 10°…80°.
fn angle_bin(x: f64, y: f64) -> usize {
    let r2 = x * x + y * y;
    if r2.is_nan() || r2 <= 0.0 {
        return 0;
    }
    // Turned into the first quadrant: a > 0, b ≥ 0.
    let (q, a, b) = if x > 0.0 && y >= 0.0 {
        (0, x, y)
    } else if x <= 0.0 && y > 0.0 {
        (1, y, -x)
    } else if x < 0.0 && y <= 0.0 {
        (2, -x, -y)
    } else {
        (3, -y, x)
    };
    9 * q + TAN_10S.iter().filter(|&&t| b >= a * t).count()
}

/// Degrees of azimuth that a set of 10° bins covers.
pub(crate) fn covered_deg(bins: &[bool; 36]) -> f64 {
    bins.iter().filter(|b| **b).count() as f64 * 10.0
}

/// The circle through three points: (centre, unit normal, radius), or None when they are nearly collinear.
fn circle3(a: &Vector3<f64>, b: &Vector3<f64>, c: &Vector3<f64>) -> Option<(Vector3<f64>, Vector3<f64>, f64)> {
    let (ab, ac) = (b - a, c - a);
    let n = ab.cross(&ac);
    let n2 = n.norm_squared();
    if n2 < 1e-12 {
        return None;
    }
    let centre = a + (n.cross(&ab) * ac.norm_squared() + ac.cross(&n) * ab.norm_squared()) / (2.0 * n2);
    Some((centre, n / n2.sqrt(), (a - centre).norm()))
}

/// Distance from p to the circle (centre c, unit normal n, radius r).
pub(crate) fn circle_distance(p: &Vector3<f64>, c: &Vector3<f64>, n: &Vector3<f64>, r: f64) -> f64 {
    let d = p - c;
    let h = d.dot(n);
    let radial = (d - n * h).norm();
    ((radial - r).powi(2) + h * h).sqrt()
}

/// Whether a point (x, y, z, its squared band²) lies within its band of the circle ([`circle_distance`] < band,
/// without a square root): d² = |p − c|² + r² − 2 r ρ with ρ the point's distance from the axis.
fn near_circle(q: &[f64; 4], c: &Vector3<f64>, n: &Vector3<f64>, r: f64) -> bool {
    let d = [q[0] - c.x, q[1] - c.y, q[2] - c.z];
    let h = d[0] * n.x + d[1] * n.y + d[2] * n.z;
    let dd = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    let lhs = dd + r * r - q[3];
    lhs < 0.0 || lhs * lhs < 4.0 * r * r * (dd - h * h)
}

/// Inlier band of the circle fit at a point: a few mm, growing with depth as the D435 noise does.
pub(crate) fn band(p: &Vector3<f64>) -> f64 {
    0.002 + 0.004 * p.z * p.z
}

/// A refined circle on the edge points, before orientation and verification.
#[derive(Debug, Clone)]
pub struct CircleFit {
    /// Centre (m).
    pub centre: Vector3<f64>,
    /// Unit plane normal (sign not yet meaningful).
    pub normal: Vector3<f64>,
    /// Radius of the edge circle (m): between the lip's inner and outer edges.
    pub radius: f64,
    /// Indices of the inlier edge points.
    pub inliers: Vec<usize>,
    /// RMS distance of the inliers (m).
    pub rms: f64,
    /// RANSAC hypotheses drawn (the number of tests, for the a-contrario count).
    pub hypotheses: usize,
}

/// Seeded adaptive RANSAC over the edge points: the best few distinct circles in the prior's radius window,
/// each refined by PCA of its plane and a Kåsa fit, best first. At least [`RANSAC_MIN`] hypotheses.
pub fn find_circles(edges: &[EdgePoint], prior: &RimPrior, seed: u64) -> Vec<CircleFit> {
    find_circles_from(edges, prior, seed, RANSAC_MIN)
}

/// [`find_circles`] with at least `min_hypotheses` (at most [`RANSAC_MAX`]).
fn find_circles_from(edges: &[EdgePoint], prior: &RimPrior, seed: u64, min_hypotheses: usize) -> Vec<CircleFit> {
    ransac(edges, prior, seed, min_hypotheses).refine_all(0)
}

/// RANSAC's best distinct circles before refinement, best supported first, over the edge points `pts`.
struct Hypotheses {
    pts: Vec<Vector3<f64>>,
    /// (centre, normal, radius) of each.
    best: Vec<(Vector3<f64>, Vector3<f64>, f64)>,
    /// Hypotheses drawn.
    drawn: usize,
}

impl Hypotheses {
    /// Hypothesis `k` refined ([`refine`]); `None` where its refinement keeps too few inliers.
    fn refine(&self, k: usize) -> Option<CircleFit> {
        let (c, n, r) = self.best[k];
        refine(&self.pts, c, n, r, self.drawn)
    }

    /// The hypotheses from `from` on, each refined on its own, side by side, in order (those that refine).
    fn refine_all(&self, from: usize) -> Vec<CircleFit> {
        use rayon::prelude::*;
        (from..self.best.len()).into_par_iter().filter_map(|k| self.refine(k)).collect()
    }
}

/// [`find_circles_from`]'s search, its circles not yet refined.
fn ransac(edges: &[EdgePoint], prior: &RimPrior, seed: u64, min_hypotheses: usize) -> Hypotheses {
    use rayon::prelude::*;
    let pts: Vec<Vector3<f64>> = edges.iter().map(|e| e.p).collect();
    let r_lo = prior.inner_radius * (1.0 - prior.radius_tolerance);
    let r_hi = (prior.inner_radius + prior.wall_thickness) * (1.0 + prior.radius_tolerance);
    if pts.len() < 20 {
        return Hypotheses { pts, best: Vec::new(), drawn: 0 };
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    // The best hypotheses so far, by count, distinct in centre (> r/4 apart) or radius (> 10 %).
    let mut best: Vec<(usize, Vector3<f64>, Vector3<f64>, f64)> = Vec::new();
    // Built only when the cheap draw below fails.
    let tree: std::cell::OnceCell<kiddo::ImmutableKdTree<f64, 3>> = std::cell::OnceCell::new();
    let reach2 = (2.0 * r_hi).powi(2);
    // Hypotheses are scored on at most PROBE_POINTS edge points spread evenly through the list (the refinement
    // below uses them all): the count ratios between hypotheses are what matters. Each with its squared band.
    let stride = pts.len().div_ceil(PROBE_POINTS).max(1);
    let probe: Vec<[f64; 4]> = pts.iter().step_by(stride).map(|p| [p.x, p.y, p.z, band(p).powi(2)]).collect();
    // One hypothesis: three points and their circle, or `None` where the draw gives none in the radius window.
    let hypothesis = |rng: &mut ChaCha8Rng| -> Option<(Vector3<f64>, Vector3<f64>, f64)> {
        // Local sampling: the second and third points within a rim diameter of the first.
        let a = pts[rng.random_range(0..pts.len())];
        // Each drawn uniformly among them: by rejection from all points (a few tries where the edges are mostly
        // near each other, as on a rim), else from a k-d tree's list of them.
        let draw = |rng: &mut ChaCha8Rng| {
            (0..32).map(|_| pts[rng.random_range(0..pts.len())]).find(|q| (q - a).norm_squared() <= reach2)
        };
        let (b, c) = match (draw(rng), draw(rng)) {
            (Some(b), Some(c)) => (b, c),
            (b, c) => {
                let tree = tree.get_or_init(|| {
                    kiddo::ImmutableKdTree::new_from_slice(&pts.iter().map(|p| [p.x, p.y, p.z]).collect::<Vec<_>>())
                });
                let near = tree.within_unsorted::<kiddo::SquaredEuclidean>(&[a.x, a.y, a.z], reach2);
                if near.len() < 3 {
                    return None;
                }
                let mut pick = || pts[near[rng.random_range(0..near.len())].item as usize];
                (b.unwrap_or_else(&mut pick), c.unwrap_or_else(&mut pick))
            }
        };
        let (centre, n, r) = circle3(&a, &b, &c)?;
        let out =
            r < r_lo || r > r_hi || (b - a).norm() < 0.3 * r || (c - a).norm() < 0.3 * r || (c - b).norm() < 0.3 * r;
        (!out).then_some((centre, n, r))
    };
    // Adaptive stop (p = 0.999 of having drawn one all-inlier triple at the best inlier ratio so far), at least
    // `min_hypotheses` and at most RANSAC_MAX hypotheses. They are drawn in batches, the same draws in the same
    // order as one at a time, their probe counts in parallel, and then taken in order; a stop within a batch leaves
    // its end unused (nothing after the search draws again), so the result is the one-at-a-time search's.
    const BATCH: usize = 32;
    let mut needed = RANSAC_MAX;
    let mut it = 0;
    'search: while it < needed {
        let batch: Vec<_> = (0..BATCH).map(|_| hypothesis(&mut rng)).collect();
        let counts: Vec<Option<usize>> = batch
            .par_iter()
            .map(|h| h.map(|(c, n, r)| probe.iter().filter(|q| near_circle(q, &c, &n, r)).count()))
            .collect();
        for (h, count) in batch.into_iter().zip(counts) {
            if it >= needed {
                break 'search;
            }
            it += 1;
            let (Some((centre, n, r)), Some(count)) = (h, count) else { continue };
            if best.len() == HYPOTHESES_VERIFIED && count <= best[HYPOTHESES_VERIFIED - 1].0 {
                continue;
            }
            let same = best.iter().position(|h| (h.1 - centre).norm() < 0.25 * r && (h.3 - r).abs() < 0.1 * r);
            match same {
                Some(k) if best[k].0 >= count => continue,
                Some(k) => best[k] = (count, centre, n, r),
                None => best.push((count, centre, n, r)),
            }
            best.sort_by_key(|h| std::cmp::Reverse(h.0));
            best.truncate(HYPOTHESES_VERIFIED);
            if best[0].0 == count {
                let w = (count as f64 / probe.len() as f64).min(0.999);
                let n_req = ((1.0 - 0.999f64).ln() / (1.0 - w.powi(3)).ln()).ceil();
                needed = (n_req as usize).clamp(min_hypotheses.min(RANSAC_MAX), RANSAC_MAX);
            }
        }
    }
    Hypotheses { best: best.into_iter().map(|(_, c, n, r)| (c, n, r)).collect(), pts, drawn: it }
}

/// Refines a circle: plane by PCA of the inliers, then the circle in that plane by algebraic least squares; 5 times,
/// or until a pass takes the inliers of the one before (the same sums give the same circle, and every later pass
/// would repeat it).
fn refine(
    pts: &[Vector3<f64>],
    mut centre: Vector3<f64>,
    mut n: Vector3<f64>,
    mut r: f64,
    it: usize,
) -> Option<CircleFit> {
    let (mut inliers, mut before): (Vec<usize>, Vec<usize>) = (Vec::new(), Vec::new());
    for pass in 0..5 {
        std::mem::swap(&mut inliers, &mut before);
        inliers.clear();
        inliers.extend((0..pts.len()).filter(|&i| circle_distance(&pts[i], &centre, &n, r) < band(&pts[i])));
        if inliers.len() < 10 {
            return None;
        }
        if pass > 0 && inliers == before {
            break;
        }
        let m = inliers.iter().map(|&i| pts[i]).sum::<Vector3<f64>>() / inliers.len() as f64;
        let cov = inliers.iter().fold(Matrix3::zeros(), |acc, &i| acc + (pts[i] - m) * (pts[i] - m).transpose());
        let se = SymmetricEigen::new(cov);
        let k = (0..3).min_by(|&i, &j| se.eigenvalues[i].total_cmp(&se.eigenvalues[j])).unwrap_or(0);
        let nn = se.eigenvectors.column(k).into_owned();
        n = if nn.dot(&n) < 0.0 { -nn } else { nn };
        let (u, v) = tangent_basis(&n);
        // Kåsa fit: x² + y² + D x + E y + F = 0.
        let mut ata = Matrix3::zeros();
        let mut atb = Vector3::zeros();
        for &i in &inliers {
            let d = pts[i] - m;
            let (x, y) = (d.dot(&u), d.dot(&v));
            let row = Vector3::new(x, y, 1.0);
            ata += row * row.transpose();
            atb += row * -(x * x + y * y);
        }
        let sol = ata.cholesky()?.solve(&atb);
        let (cx, cy) = (-sol.x / 2.0, -sol.y / 2.0);
        r = (cx * cx + cy * cy - sol.z).max(0.0).sqrt();
        centre = m + u * cx + v * cy;
    }
    let rms = (inliers.iter().map(|&i| circle_distance(&pts[i], &centre, &n, r).powi(2)).sum::<f64>()
        / inliers.len() as f64)
        .sqrt();
    Some(CircleFit { centre, normal: n, radius: r, inliers, rms, hypotheses: it })
}

/// Arc coverage of points about a circle in 10° bins from the x of [`tangent_basis`] of the axis.
pub(crate) fn arc_bins<'a>(
    pts: impl IntoIterator<Item = &'a Vector3<f64>>,
    centre: &Vector3<f64>,
    axis: &Vector3<f64>,
) -> [bool; 36] {
    let (u, v) = tangent_basis(axis);
    let mut bins = [false; 36];
    for p in pts {
        bins[azimuth_bin(&(p - centre), &u, &v)] = true;
    }
    bins
}

/// Finds the rim: circles by RANSAC, each measured and verified, best first; the first that passes is the rim.
/// `seed` makes RANSAC deterministic. On failure the best hypothesis' failed test is named.
pub fn find_rim(cloud: &PointCloud, prior: &RimPrior, seed: u64) -> Result<Rim, NoRim> {
    RimSearch::new(cloud).find(prior, seed)
}

/// [`find_rim`] for each of several priors (one per known target), sharing the edge points and the view: one
/// result per prior, in order.
pub fn find_rims(cloud: &PointCloud, priors: &[RimPrior], seed: u64) -> Vec<Result<Rim, NoRim>> {
    let search = RimSearch::new(cloud);
    priors.iter().map(|p| search.find(p, seed)).collect()
}

/// What the rim search sees in a frame, for a picture of a failure: its depth-edge points and the best circles
/// RANSAC finds for a prior (before the arc and verification tests), best first.
#[derive(Debug, Clone, Default)]
pub struct SearchView {
    /// Depth-edge points (m, camera frame).
    pub edges: Vec<Vector3<f64>>,
    /// The refined circles, best supported first.
    pub circles: Vec<CircleFit>,
}

/// The [`SearchView`] of `cloud` for `prior` (the same edges and seeded RANSAC as [`find_rim`]).
pub fn search_view(cloud: &PointCloud, prior: &RimPrior, seed: u64) -> SearchView {
    let edges = edge_points(cloud);
    let circles = find_circles(&edges, prior, seed);
    SearchView { edges: edges.into_iter().map(|e| e.p).collect(), circles }
}

/// A frame prepared once for rim searches with any number of priors: its depth-edge points, sensor and view.
pub struct RimSearch<'a> {
    valid: usize,
    edges: Vec<EdgePoint>,
    /// A search about a known circle ([`Self::along`]): the area its edges were taken from (the verification's
    /// a-contrario domain) and the circle's axis.
    tracked: Option<verify::TrackedRegion>,
    sensor: Sensor,
    view: verify::View<'a>,
}

impl<'a> RimSearch<'a> {
    /// Extracts the edge points of `cloud` (none when it has too few valid points to search).
    pub fn new(cloud: &'a PointCloud) -> Self {
        Self::in_rect(cloud, cloud, None, cloud.valid_count())
    }

    /// Like [`Self::new`] for a prefiltered `cloud`, with its edges judged in the unfiltered `scene`
    /// ([`edge_points_seen_in`]): the filter's own boundary is not a rim.
    pub fn prefiltered(cloud: &'a PointCloud, scene: &PointCloud) -> Self {
        Self::counted(cloud, scene, cloud.valid_count())
    }

    /// [`Self::prefiltered`] of a `cloud` with `valid` valid points ([`PointCloud::valid_count`], which reads every
    /// point: a caller that has it passes it).
    pub(crate) fn counted(cloud: &'a PointCloud, scene: &PointCloud, valid: usize) -> Self {
        Self::in_rect(cloud, scene, None, valid)
    }

    /// The edge points of the pixels in `rect` only ([`edge_points_seen_in`]).
    fn in_rect(cloud: &'a PointCloud, scene: &PointCloud, rect: Option<[usize; 4]>, valid: usize) -> Self {
        let edges = if valid < 200 { Vec::new() } else { edge_points_seen_in(cloud, scene, rect) };
        Self { valid, edges, tracked: None, sensor: Sensor::of(cloud), view: verify::View::new(cloud) }
    }

    /// Like [`Self::prefiltered`], with the edge points of the image region that can see a point within `reach`
    /// (m) of the circle of `radius` about `centre` normal to `axis` only ([`annulus_spans`]; tracking: the last
    /// frame's rim). The verification's support count then takes that region as its domain: the edge points in it,
    /// against the share of it that the rim's band covers. `None` where the cloud has no image to cut or the
    /// region reaches the camera's plane. `scene` is `cloud` when nothing was filtered; `valid` is the cloud's
    /// [`PointCloud::valid_count`] (which reads every point: the caller that has it passes it).
    pub fn along(
        cloud: &'a PointCloud,
        scene: &PointCloud,
        circle: (&Vector3<f64>, &Vector3<f64>, f64),
        reach: f64,
        valid: usize,
    ) -> Option<Self> {
        let (centre, axis, radius) = circle;
        let spans = annulus_spans(cloud, centre, axis, radius, reach)?;
        let edges = if valid < 200 { Vec::new() } else { edge_points_in_spans(cloud, scene, &spans) };
        let domain_px = spans.iter().map(|s| s[2].saturating_sub(s[1]) as f64).sum();
        Some(Self {
            valid,
            edges,
            tracked: Some(verify::TrackedRegion { domain_px, axis: *axis }),
            sensor: Sensor::of(cloud),
            view: verify::View::new(cloud),
        })
    }

    /// The rim for `prior`, as [`find_rim`].
    pub fn find(&self, prior: &RimPrior, seed: u64) -> Result<Rim, NoRim> {
        if self.valid < 200 {
            return Err(NoRim::TooFewPoints(self.valid));
        }
        rim_for(&self.edges, self.tracked.as_ref(), &self.view, &self.sensor, prior, seed)
    }
}

fn rim_for(
    edges: &[EdgePoint],
    tracked: Option<&verify::TrackedRegion>,
    view: &verify::View,
    sensor: &Sensor,
    prior: &RimPrior,
    seed: u64,
) -> Result<Rim, NoRim> {
    let no_edge = || NoRim::NoCircularEdge {
        expected_mm: prior.inner_radius * 1e3,
        tol_pct: prior.radius_tolerance * 100.0,
        candidates: edges.len(),
    };
    let least = if tracked.is_some() { RANSAC_MIN_TRACKED } else { RANSAC_MIN };
    let hypotheses = ransac(edges, prior, seed, least);
    if hypotheses.best.is_empty() {
        return Err(no_edge());
    }
    // The best supported circle is refined alone, since it verifies on most frames; the others (in parallel) only
    // when it does not. The circles are the same, verified in the same order, as refining all of them first.
    let rest = std::iter::once_with(|| hypotheses.refine_all(1)).flatten();
    let mut first_failure: Option<NoRim> = None;
    for fit in hypotheses.refine(0).into_iter().chain(rest) {
        let pts: Vec<&Vector3<f64>> = fit.inliers.iter().map(|&i| &edges[i].p).collect();
        let arc = covered_deg(&arc_bins(pts.iter().copied(), &fit.centre, &fit.normal));
        if arc < 60.0 {
            first_failure.get_or_insert(NoRim::ArcTooShort(arc));
            continue;
        }
        match verify::verify_in(view, edges, tracked, &fit, prior, sensor) {
            Ok(rim) => return Ok(rim),
            Err(e) => {
                // Keep the failure of the best-supported hypothesis.
                if first_failure.as_ref().is_none_or(|f| matches!(f, NoRim::ArcTooShort(_))) {
                    first_failure = Some(e);
                }
            }
        }
    }
    Err(first_failure.unwrap_or_else(no_edge))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_search_about_the_last_rim_draws_fewer_hypotheses_and_finds_the_same_rim() {
        // The lab sample and a real bowl: the search about the full search's rim stops before RANSAC_MIN hypotheses
        // (at RANSAC_MIN_TRACKED on these), where the full one drew RANSAC_MIN or more (3000 on the bowl's
        // clutter), and its rim is the same within a tenth of a millimetre, also about a circle 12 % too large.
        for (file, target) in [
            ("data/star24c-lab-depth.png", "models/targets/star24c.toml"),
            ("../shared/real/mosd/learn34.pcd", "tests/targets/bowl.toml"),
        ] {
            let cloud = crate::cloud::io::read(std::path::Path::new(file), None).unwrap();
            let t = crate::models::target(target).unwrap();
            let prior = RimPrior::of(&t.nozzle);
            let full = find_rim(&cloud, &prior, 1).unwrap();
            let (c, a) = (Vector3::from(full.center), Vector3::from(full.axis));
            let valid = cloud.valid_count();
            let along = RimSearch::along(&cloud, &cloud, (&c, &a, full.radius), 0.15 * full.radius + 0.025, valid);
            let tracked = along.unwrap().find(&prior, 1).unwrap();
            assert!(full.evidence.hypotheses >= RANSAC_MIN, "{file}");
            assert!(tracked.evidence.hypotheses < RANSAC_MIN, "{file}: {}", tracked.evidence.hypotheses);
            assert!((Vector3::from(tracked.center) - c).norm() < 1e-4, "{file}: {:?} {:?}", tracked.center, c);
            assert!((tracked.radius - full.radius).abs() < 1e-4, "{file}: {} {}", tracked.radius, full.radius);
            // About a circle 12 % too large (the target moved or was misjudged; still inside the annulus searched):
            // the same rim, not the circle nearest the one searched about. (Refining that circle on the frame's
            // edges as a first hypothesis, tried on 2026-12-25, verified a circle 5.7 mm off on the bowl.)
            let reach = 0.15 * full.radius + 0.025;
            let wide = RimSearch::along(&cloud, &cloud, (&c, &a, 1.12 * full.radius), reach, valid).unwrap();
            let wide = wide.find(&prior, 1).unwrap();
            assert!((Vector3::from(wide.center) - c).norm() < 1e-4, "{file}: {:?} {:?}", wide.center, c);
            assert!((wide.radius - full.radius).abs() < 1e-4, "{file}: {} {}", wide.radius, full.radius);
        }
    }

    #[test]
    fn the_angle_bin_is_that_of_atan2_away_from_the_bounds() {
        // 200k directions over every quadrant and scale: the bin of the angle atan2 gives, except within 1e-9 rad of
        // a 10° bound (where rounding may fall either way); the axes and the zero vector as atan2's.
        let oracle = |x: f64, y: f64| (y.atan2(x).to_degrees().rem_euclid(360.0) / 10.0) as usize % 36;
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for _ in 0..200_000 {
            let a: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            let r = 10f64.powf(rng.random_range(-6.0..3.0));
            let (x, y) = (r * a.cos(), r * a.sin());
            let to_bound =
                (y.atan2(x).to_degrees().rem_euclid(10.0)).min(10.0 - y.atan2(x).to_degrees().rem_euclid(10.0));
            if to_bound.to_radians() > 1e-9 {
                assert_eq!(angle_bin(x, y), oracle(x, y), "({x}, {y})");
            }
        }
        for (x, y) in [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0), (0.0, 0.0), (-1.0, -0.0), (f64::NAN, 1.0)] {
            assert_eq!(angle_bin(x, y), oracle(x, y), "({x}, {y})");
        }
    }
}
