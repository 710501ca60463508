//! Verification: a circle on depth edges becomes a rim only on positive, measured evidence. Each test gives a
//! number, a threshold with a meaning and a score in [0, 1] that is 0.5 at the threshold; the hypothesis'
//! confidence is the smallest score of the tests that apply, so the default `min_confidence` of 0.5 means "every
//! test passes".
//!
//! - **range**: the depth noise σ(z) at the rim is at most 5 % of its radius (beyond that no circle of that size,
//!   let alone a lip, is resolved);
//! - **support**: the a-contrario number of false alarms NFA = N_hypotheses · P[Bin(n, p₀) ≥ k] < 1, with k the
//!   inliers, n the edge points in the image disk of twice the projected radius and p₀ the share of that disk the
//!   inlier band covers (Desolneux–Moisan–Morel; the ELSD circle test); and the inliers per pixel of observed arc
//!   at least 0.5 (a real lip gives 1–4: the outer and the inner edge, two pixels each);
//! - **fit**: the fit RMS at most 2 σ_e, σ_e² = σ(z)² + pixel² + (t/2)²;
//! - **interior**: the inner wall behind the exit is a surface of revolution about the fitted axis: a contour ρ(d)
//!   fits at least half the points in the region, within 3 σ + 1 mm, over at least 40 % of the observed arc (30°
//!   minimum) in azimuth, with its angle known to 10° (1 σ);
//! - **free space**: of the camera rays that cross the exit plane inside 0.7 r, at most 20 % stop in the bore
//!   (inside the wall, from in front of the exit plane down to max(0.25 r, 15 mm) behind it): a lid, a disk, the
//!   end of a solid cylinder fail;
//! - **exterior**: of the rays that cross the exit plane just outside the lip (up to 0.3 r beyond it), at most 20 %
//!   stop on a surface in that plane: a hole in a wall or a flange fails;
//! - **geometry**: the measured inner radius inside the prior's window; the exit facing the camera (the axis within
//!   80° of the line of sight; an axis pointing away is a silhouette); the wall not widening with depth (half-angle
//!   + 2σ ≥ −5° at the exit, ≥ −10° at the deepest fitted depth: real pots bulge a little, a torus turns −20°) and not a floor (half-angle − 2σ ≤ 75°).
//!
//! Free space and exterior apply only when at least 30 rays cross their region.

use nalgebra::Vector3;
use rayon::prelude::*;
use serde::Serialize;

use super::measure;
use super::{CircleFit, EdgePoint, NoRim, Rim, RimPrior, RimQuality, Sensor, arc_bins, band};
use crate::cloud::{PointCloud, is_finite};
use crate::geometry::tangent_basis;

/// Default `min_confidence`: every test at or past its threshold.
pub const DEFAULT_MIN_CONFIDENCE: f64 = 0.5;

/// The verification tests.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum VerifyTest {
    /// σ(z) / radius.
    Range,
    /// log10 of the number of false alarms.
    SupportNfa,
    /// Inliers per pixel of observed arc.
    SupportDensity,
    /// Fit RMS / σ_e.
    FitRms,
    /// Azimuth of the inner wall seen (degrees).
    InteriorCoverage,
    /// Share of the region's points on the fitted contour.
    InteriorFit,
    /// 1-σ uncertainty of the inner wall's half-angle (degrees).
    ContourDetermined,
    /// Share of the rays through the opening that stop in the bore.
    FreeSpace,
    /// Share of the rays just outside the lip that stop in the exit plane.
    Exterior,
    /// |r / r_prior − 1|.
    RadiusWindow,
    /// Cosine between the axis and the line of sight to the camera.
    FacesCamera,
    /// Exit half-angle plus 2σ (degrees): the wall must not widen with depth.
    Contracts,
    /// Exit half-angle less 2σ (degrees): a wall, not a floor.
    NotAFloor,
}

impl VerifyTest {
    /// Name in messages and summaries.
    pub fn name(&self) -> &'static str {
        match self {
            VerifyTest::Range => "range",
            VerifyTest::SupportNfa => "support (NFA)",
            VerifyTest::SupportDensity => "support density",
            VerifyTest::FitRms => "fit RMS",
            VerifyTest::InteriorCoverage => "interior coverage",
            VerifyTest::InteriorFit => "interior fit",
            VerifyTest::ContourDetermined => "contour determined",
            VerifyTest::FreeSpace => "free space",
            VerifyTest::Exterior => "exterior",
            VerifyTest::RadiusWindow => "radius window",
            VerifyTest::FacesCamera => "faces the camera",
            VerifyTest::Contracts => "wall contracts",
            VerifyTest::NotAFloor => "not a floor",
        }
    }

    fn meaning(&self) -> &'static str {
        match self {
            VerifyTest::Range => "depth noise / radius",
            VerifyTest::SupportNfa => "log10 false alarms",
            VerifyTest::SupportDensity => "inliers per px of arc",
            VerifyTest::FitRms => "RMS / expected spread",
            VerifyTest::InteriorCoverage => "degrees of inner wall seen",
            VerifyTest::InteriorFit => "share of points on a surface of revolution",
            VerifyTest::ContourDetermined => "1-σ uncertainty of the wall angle (°)",
            VerifyTest::FreeSpace => "share of rays through the opening blocked",
            VerifyTest::Exterior => "share of rays outside the lip stopped in the exit plane",
            VerifyTest::RadiusWindow => "relative radius error to the prior",
            VerifyTest::FacesCamera => "cos(axis, line of sight)",
            VerifyTest::Contracts => "exit half-angle + 2σ (°)",
            VerifyTest::NotAFloor => "exit half-angle − 2σ (°)",
        }
    }
}

/// One test: the measured value against its threshold.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TestOutcome {
    /// Which test.
    pub test: VerifyTest,
    /// Measured value (units in [`VerifyTest`]).
    pub value: f64,
    /// Threshold.
    pub threshold: f64,
    /// Passes when the value is at most (`true`) or at least (`false`) the threshold.
    pub at_most: bool,
    /// Score in [0, 1], 0.5 at the threshold.
    pub score: f64,
    /// Whether the test applies to this view (enough rays); a test that does not apply does not count.
    pub applies: bool,
}

impl TestOutcome {
    fn new(test: VerifyTest, value: f64, threshold: f64, scale: f64, at_most: bool) -> Self {
        let x = if at_most { threshold - value } else { value - threshold };
        let score = if value.is_finite() { (0.5 + 0.5 * x / scale).clamp(0.0, 1.0) } else { 0.0 };
        Self { test, value, threshold, at_most, score, applies: true }
    }
    /// Whether it passes.
    pub fn passed(&self) -> bool {
        self.score >= 0.5
    }
}

/// The evidence for a rim: every test and the numbers behind them.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Evidence {
    /// The tests in order.
    pub tests: Vec<TestOutcome>,
    /// RANSAC hypotheses drawn.
    pub hypotheses: usize,
    /// Edge points in the image disk of twice the projected radius (n of the NFA).
    pub edge_points_near: usize,
    /// Share of that disk the inlier band covers (p₀ of the NFA).
    pub band_share: f64,
    /// Rays through the opening, and how many stop in the bore.
    pub free_space_rays: [usize; 2],
    /// Rays just outside the lip, and how many stop in the exit plane.
    pub exterior_rays: [usize; 2],
}

impl Evidence {
    /// The smallest score of the tests that apply.
    pub fn confidence(&self) -> f64 {
        self.tests.iter().filter(|t| t.applies).map(|t| t.score).fold(1.0, f64::min)
    }
    /// The lowest-scoring test that applies.
    pub fn weakest(&self) -> Option<TestOutcome> {
        self.tests.iter().filter(|t| t.applies).min_by(|a, b| a.score.total_cmp(&b.score)).copied()
    }
}

/// The message of [`NoRim::Unverified`].
pub fn describe_failure(radius_m: &f64, depth_m: &f64, t: &TestOutcome, confidence: &f64) -> String {
    format!(
        "a circle of radius {:.0} mm at {:.2} m fails the {} test: {} {:.3} where {} {:.3} is needed (confidence {:.2})",
        radius_m * 1e3,
        depth_m,
        t.test.name(),
        t.test.meaning(),
        t.value,
        if t.at_most { "≤" } else { "≥" },
        t.threshold,
        confidence,
    )
}

/// The cloud as the verifier reads it.
pub struct View<'a> {
    cloud: &'a PointCloud,
    eye: Vector3<f64>,
}

impl<'a> View<'a> {
    /// A view of `cloud` from its viewpoint.
    pub fn new(cloud: &'a PointCloud) -> Self {
        Self { cloud, eye: Vector3::from(cloud.viewpoint.map(f64::from)) }
    }
    /// The camera's centre (m).
    pub(crate) fn eye(&self) -> Vector3<f64> {
        self.eye
    }
    /// `f` of each valid point within `radius` of `centre` (a cheap f32 test before the conversion), its `Some`s
    /// in storage order; the image rows in parallel.
    pub(crate) fn points_near<T: Send>(
        &self,
        centre: &Vector3<f64>,
        radius: f64,
        f: impl Fn(Vector3<f64>) -> Option<T> + Sync,
    ) -> Vec<T> {
        let rows = self.cloud.rows_in_view(crate::cloud::sphere_view_box((*centre).into(), radius));
        self.filter_points_near(&rows, centre, radius, f)
    }
    /// [`Self::points_near`] for an `f` that keeps only points behind the plane through `centre` normal to `axis`
    /// (−axis side) whose camera rays cross that plane within `disk` of the axis: what is seen through an opening.
    /// With the eye in front of the plane, only the pieces of the image rows that [`Self::band_spans`] keeps for
    /// that disk are read (every such point lies in one, a superset of its image's ellipse); else, as
    /// [`Self::points_near`], the sphere's box (and so where the disk is wider than the sphere). The same `Some`s in
    /// the same order either way.
    pub(crate) fn points_near_through_disk<T: Send>(
        &self,
        (centre, axis, disk): (&Vector3<f64>, &Vector3<f64>, f64),
        radius: f64,
        f: impl Fn(Vector3<f64>) -> Option<T> + Sync,
    ) -> Vec<T> {
        let in_front = (self.eye - centre).dot(axis) > 0.0 && disk > 0.0 && disk <= radius;
        let bands = DiskBands { inside: disk, outside: [0.0, 0.0] };
        let spans = in_front
            .then(|| self.disk_box(centre, axis, disk))
            .flatten()
            .and_then(|bb| self.band_spans(centre, axis, &bands, bb));
        match spans {
            Some(rows) => self.filter_points_near(&rows, centre, radius, f),
            None => self.points_near(centre, radius, f),
        }
    }
    /// `f` of each valid point of `rows` within `radius` of `centre` (a cheap f32 test first), in order.
    fn filter_points_near<T: Send>(
        &self,
        rows: &[&[[f32; 3]]],
        centre: &Vector3<f64>,
        radius: f64,
        f: impl Fn(Vector3<f64>) -> Option<T> + Sync,
    ) -> Vec<T> {
        let c = [centre.x as f32, centre.y as f32, centre.z as f32];
        let r2 = (radius * radius) as f32;
        let z_range = [c[2] - radius as f32, c[2] + radius as f32];
        crate::cloud::filter_map_rows(rows, z_range, |p| {
            (crate::cloud::dist2(p, &c) < r2).then(|| f(to_f64(p))).flatten()
        })
    }
    /// The camera rays of the valid points that cross the plane through `centre` normal to `axis` (in front of
    /// the camera) in one of `bands`, counted as [inside, inside and flagged, outside, outside and flagged]; `flag`
    /// takes (inside, the point's depth d behind the plane, its squared distance from the axis). A ray's crossing
    /// lies on the same image ray as the point, so only points seen inside the disk's image (a bounding box of its
    /// outline, in x/z and y/z from the eye; on an image, the pieces of its rows that [`Self::band_spans`] keeps)
    /// can count; a cheap f32 test before the conversion. Pieces of the image rows in parallel.
    fn rays_through_disk(
        &self,
        centre: &Vector3<f64>,
        axis: &Vector3<f64>,
        bands: &DiskBands,
        flag: impl Fn(bool, f64, f64) -> bool + Sync,
    ) -> [usize; 4] {
        self.rays_through_disk_cut(centre, axis, bands, flag, true)
    }

    /// The x/z and y/z bounds (from the eye) of the disk of `radius` about `centre` normal to `axis`; `None` where
    /// part of it lies behind the camera.
    fn disk_box(&self, centre: &Vector3<f64>, axis: &Vector3<f64>, radius: f64) -> Option<[f64; 4]> {
        let (u, v) = tangent_basis(axis);
        let mut bb = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
        for k in 0..72 {
            let a = k as f64 * std::f64::consts::TAU / 72.0;
            // A 72-gon's edges sag inside the circle by 1 − cos(2.5°): pad the radius by it.
            let q = centre + (u * a.cos() + v * a.sin()) * (radius * 1.001) - self.eye;
            if q.z <= 1e-6 {
                return None;
            }
            bb = [bb[0].min(q.x / q.z), bb[1].min(q.y / q.z), bb[2].max(q.x / q.z), bb[3].max(q.y / q.z)];
        }
        Some(bb)
    }

    /// [`Self::rays_through_disk`], its box's rows cut by [`Self::band_spans`] or (`cut` false) whole.
    fn rays_through_disk_cut(
        &self,
        centre: &Vector3<f64>,
        axis: &Vector3<f64>,
        bands: &DiskBands,
        flag: impl Fn(bool, f64, f64) -> bool + Sync,
        cut: bool,
    ) -> [usize; 4] {
        let bb = self.disk_box(centre, axis, bands.inside.max(bands.outside[1]));
        let all = bb.is_some();
        // Part of the disk behind the camera: no box bounds it.
        let bb = bb.unwrap_or([f64::NEG_INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::INFINITY]);
        // The rows of the box, cut to the pixels whose rays can cross the plane in one of the bands.
        let rows = match (all && cut).then(|| self.band_spans(centre, axis, bands, bb)).flatten() {
            Some(spans) => spans,
            None => self.cloud.rows_in_view(all.then_some(bb)),
        };
        let (c, n, eye) = (*centre, *axis, self.eye);
        let ce = (c - eye).dot(&n);
        let (in2, lo2, hi2) =
            (bands.inside * bands.inside, bands.outside[0] * bands.outside[0], bands.outside[1] * bands.outside[1]);
        let ec = eye - c;
        // Four rays at a time in f64 SIMD lanes (IEEE per lane, nothing fused: the bits of the same expressions
        // written for one ray), then each lane's tests.
        self.count_rays(&rows, (all, bb), |ps| {
            use wide::f64x4;
            let lane = |k: usize| f64x4::new([ps[0][k], ps[1][k], ps[2][k], ps[3][k]]);
            let s = f64x4::splat;
            let (x, y, z) = (lane(0), lane(1), lane(2));
            let (nx, ny, nz) = (s(n.x), s(n.y), s(n.z));
            // The ray p − eye meets the plane at eye + dir·s, s = ce/den > 0, at q = (eye − c) + dir·s from the
            // centre; its distance from the axis is compared squared and times den², w = q·den, without the
            // division.
            let (dx, dy, dz) = (x - s(eye.x), y - s(eye.y), z - s(eye.z));
            let den = dx * nx + dy * ny + dz * nz;
            let cev = s(ce);
            let (wx, wy, wz) = (s(ec.x) * den + dx * cev, s(ec.y) * den + dy * cev, s(ec.z) * den + dz * cev);
            let wn = wx * nx + wy * ny + wz * nz;
            let (qx, qy, qz) = (wx - nx * wn, wy - ny * wn, wz - nz * wn);
            let rho_q2 = (qx * qx + qy * qy + qz * qz).to_array();
            // The point itself: its depth below the plane and its distance from the axis, squared.
            let (px, py, pz) = (x - s(c.x), y - s(c.y), z - s(c.z));
            let d = -(px * nx + py * ny + pz * nz);
            let (rx, ry, rz) = (px + nx * d, py + ny * d, pz + nz * d);
            let rho_p2 = (rx * rx + ry * ry + rz * rz).to_array();
            let (den, d) = (den.to_array(), d.to_array());
            std::array::from_fn(|k| {
                let (den, d, rho_q2, rho_p2) = (den[k], d[k], rho_q2[k], rho_p2[k]);
                if den.abs() < 1e-9 || ce * den <= 0.0 {
                    return None;
                }
                let den2 = den * den;
                let inside = rho_q2 < in2 * den2;
                let outside = rho_q2 > lo2 * den2 && rho_q2 < hi2 * den2;
                (inside || outside).then(|| (inside, flag(inside, d, rho_p2)))
            })
        })
    }

    /// [`Self::rays_through_disk`]'s count over the points of `rows`, those seen inside the view box (`all`: the
    /// whole disk lies in front of the camera and `bb` bounds it; else every point behind the camera counts too).
    fn count_rays(
        &self,
        rows: &[&[[f32; 3]]],
        (all, bb): (bool, [f64; 4]),
        f: impl Fn(&[Vector3<f64>; 4]) -> [Option<(bool, bool)>; 4] + Sync,
    ) -> [usize; 4] {
        let bb = bb.map(|x| x as f32);
        let e = self.eye.map(|x| x as f32);
        let through = |p: &&[f32; 3]| {
            let z = p[2] - e.z;
            if z.is_nan() || z <= 0.0 {
                return !all && is_finite(p);
            }
            // x/z and y/z within the box, times z (> 0): a prefilter only, the box holding the disk with a margin
            // of 5e-5 of its radius (far beyond the rounding either way), so `f` sees every ray it would count.
            let (x, y) = (p[0] - e.x, p[1] - e.y);
            x >= bb[0] * z && x <= bb[2] * z && y >= bb[1] * z && y <= bb[3] * z
        };
        let count = |mut n: [usize; 4], (inside, flagged): (bool, bool)| {
            let k = if inside { 0 } else { 2 };
            n[k] += 1;
            n[k + 1] += flagged as usize;
            n
        };
        // Batches of consecutive pieces of about 4096 points each in parallel, the points of a batch four at a time
        // (a row or span is often shorter than that).
        crate::cloud::row_batches(rows, 4096)
            .par_iter()
            .map(|batch| {
                let (mut n, mut four, mut k) = ([0; 4], [Vector3::zeros(); 4], 0);
                for p in batch.iter().flat_map(|r| r.iter()).filter(through) {
                    four[k] = to_f64(p);
                    k += 1;
                    if k == 4 {
                        n = f(&four).into_iter().flatten().fold(n, count);
                        k = 0;
                    }
                }
                if k > 0 {
                    let first = four[0];
                    four[k..].fill(first);
                    n = f(&four).into_iter().take(k).flatten().fold(n, count);
                }
                n
            })
            .reduce(|| [0; 4], |a, b| std::array::from_fn(|i| a[i] + b[i]))
    }
}

/// The two bands of the exit plane whose camera rays the free-space and exterior tests count: crossings within
/// `inside` of the axis, and between `outside[0]` and `outside[1]` (m; none where `outside[1]` ≤ `outside[0]`).
#[derive(Debug, Clone, Copy, PartialEq)]
struct DiskBands {
    inside: f64,
    outside: [f64; 2],
}

impl<'a> View<'a> {
    /// The pieces of the image rows of the view box `bb` (x/z and y/z bounds of a disk about `centre` normal to
    /// `axis` that holds both bands) whose pixels can see a ray crossing the plane in one of `bands`; `None` where
    /// the cloud has no image to cut ([`PointCloud::view_rect`]) or a band's outline is not an ellipse in it.
    ///
    /// A pixel's ray d = (x, y, 1) crosses the plane at distance ρ from the axis with ρ²(n·d)² = dᵀ(MᵀM)d, M the
    /// projection normal to the axis of d ↦ (eye − centre)(n·d) + ((centre − eye)·n) d: a ray crosses within R
    /// where the quadratic form dᵀ(MᵀM − R² n nᵀ)d is negative, on each row an interval of x between the roots of
    /// a quadratic. [`PointCloud::view_rect`] lets a point lie up to two pixels off its pixel's ray; that moves the
    /// crossing by at most δ = α L²/|(centre − eye)·n| to first order (L the farthest crossing's distance; α = 4 px
    /// of angle: the two pixels' diagonal, and room for the second order on a plane seen at 80°), so the bands are
    /// widened by δ: every point the exact test counts lies in a kept piece.
    fn band_spans(
        &self,
        centre: &Vector3<f64>,
        axis: &Vector3<f64>,
        bands: &DiskBands,
        bb: [f64; 4],
    ) -> Option<Vec<&'a [[f32; 3]]>> {
        let cloud = self.cloud;
        let [u0, u1, v0, v1] = cloud.view_rect(&bb)?;
        let i = cloud.intrinsics?;
        let w = i.width;
        let n = axis;
        let ce = (centre - self.eye).dot(n);
        let far = (centre - self.eye).norm() + bands.inside.max(bands.outside[1]);
        if ce.abs() < 1e-6 || !far.is_finite() {
            return None;
        }
        let delta = 4.0 / i.fx.min(i.fy) * far * far / ce.abs();
        let p = nalgebra::Matrix3::identity() - n * n.transpose();
        let m = p * ((self.eye - centre) * n.transpose() + nalgebra::Matrix3::identity() * ce);
        let mtm = m.transpose() * m;
        let nnt = n * n.transpose();
        // Each band edge's form, and its interval of x on a row (None: the row misses it).
        let form = |r: f64| mtm - nnt * (r * r);
        let g_in = form(bands.inside + delta);
        // The outer band, if any, and the gap below it, narrowed by δ (none left: no gap).
        let outer = bands.outside[1] > bands.outside[0];
        let g_hi = outer.then(|| form(bands.outside[1] + delta));
        let g_lo = (outer && bands.outside[0] - delta > 0.0).then(|| form(bands.outside[0] - delta));
        if [Some(&g_in), g_lo.as_ref(), g_hi.as_ref()]
            .into_iter()
            .flatten()
            .any(|g| g.iter().any(|x| !x.is_finite()) || g[(0, 0)] <= 0.0)
        {
            return None;
        }
        let interval = |g: &nalgebra::Matrix3<f64>, y: f64| {
            let (a, b, c) =
                (g[(0, 0)], 2.0 * (g[(0, 1)] * y + g[(0, 2)]), g[(1, 1)] * y * y + 2.0 * g[(1, 2)] * y + g[(2, 2)]);
            let disc = b * b - 4.0 * a * c;
            (disc >= 0.0).then(|| {
                let s = disc.sqrt();
                [(-b - s) / (2.0 * a), (-b + s) / (2.0 * a)]
            })
        };
        // Pixel columns (in u0..u1) whose centres' x lies in [x0, x1].
        let cols = |[x0, x1]: [f64; 2]| {
            let a = (i.fx * x0 + i.cx).floor().clamp(u0 as f64, u1 as f64) as usize;
            let b = ((i.fx * x1 + i.cx).ceil() + 1.0).clamp(u0 as f64, u1 as f64) as usize;
            [a, b.max(a)]
        };
        let mut out = Vec::new();
        let mut pieces: Vec<[usize; 2]> = Vec::with_capacity(3);
        for v in v0..v1 {
            let y = (v as f64 - i.cy) / i.fy;
            pieces.clear();
            // The outer band less the gap below it, and the inner band (which lies within the outer band's
            // ellipse, but is taken on its own for rounding).
            if let Some(hi) = g_hi.as_ref().and_then(|g| interval(g, y)) {
                match g_lo.as_ref().and_then(|g| interval(g, y)) {
                    Some(lo) => pieces.extend([cols([hi[0], lo[0]]), cols([lo[1], hi[1]])]),
                    None => pieces.push(cols(hi)),
                }
            }
            pieces.extend(interval(&g_in, y).map(cols));
            crate::cloud::merge_spans(&mut pieces, |[a, b]| out.push(&cloud.positions[v * w + a..v * w + b]));
        }
        Some(out)
    }
}

fn to_f64(p: &[f32; 3]) -> Vector3<f64> {
    Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64)
}

/// ln P[Bin(n, p) ≥ k].
fn ln_binomial_tail(n: usize, k: usize, p: f64) -> f64 {
    if k == 0 || p >= 1.0 {
        return 0.0;
    }
    if k > n || p <= 0.0 {
        return f64::NEG_INFINITY;
    }
    if (k as f64) <= n as f64 * p {
        return 0.0;
    }
    let ln_c: f64 = (0..k).map(|j| ((n - j) as f64).ln() - ((j + 1) as f64).ln()).sum();
    let mut ln_term = ln_c + k as f64 * p.ln() + (n - k) as f64 * (1.0 - p).ln();
    let (mut acc, first) = (0.0f64, ln_term);
    let ratio = (p / (1.0 - p)).ln();
    for j in k..=n {
        acc += (ln_term - first).exp();
        if j == n {
            break;
        }
        ln_term += ((n - j) as f64).ln() - ((j + 1) as f64).ln() + ratio;
        if ln_term - first < -40.0 {
            break;
        }
    }
    (first + acc.ln()).min(0.0)
}

/// Support numbers in the image: (n edge points near, band share p₀, expected edge pixels on the observed arc).
fn image_support(
    edges: &[EdgePoint],
    domain_px: Option<f64>,
    c: &Vector3<f64>,
    axis: &Vector3<f64>,
    r: f64,
    bins: &[bool; 36],
    fx: f64,
) -> (usize, f64, f64) {
    let proj = |p: &Vector3<f64>| [fx * p.x / p.z, fx * p.y / p.z];
    let (u, v) = tangent_basis(axis);
    let pc = proj(c);
    let samples: Vec<Vector3<f64>> =
        (0..=72).map(|i| (i as f64 * 5f64).to_radians()).map(|a| c + (u * a.cos() + v * a.sin()) * r).collect();
    let (mut area, mut arc_px, mut rmax) = (0.0, 0.0, 0.0f64);
    for w in samples.windows(2) {
        if w[0].z <= 0.0 || w[1].z <= 0.0 {
            continue;
        }
        let (a, b) = (proj(&w[0]), proj(&w[1]));
        let len = (a[0] - b[0]).hypot(a[1] - b[1]);
        area += len * 2.0 * band(&w[0]) * fx / w[0].z;
        if bins[super::azimuth_bin(&(w[0] - c), &u, &v)] {
            arc_px += len;
        }
        rmax = rmax.max((a[0] - pc[0]).hypot(a[1] - pc[1]));
    }
    // The domain: the disk of twice the circle's image radius, or the region the edges came from.
    let (n, domain) = match domain_px {
        Some(d) => (edges.iter().filter(|e| e.p.z > 0.0).count(), d),
        None => {
            let big = 2.0 * rmax;
            let n = edges
                .iter()
                .filter(|e| e.p.z > 0.0)
                .filter(|e| {
                    let q = proj(&e.p);
                    (q[0] - pc[0]).hypot(q[1] - pc[1]) < big
                })
                .count();
            (n, std::f64::consts::PI * big * big)
        }
    };
    (n, if domain > 0.0 { (area / domain).min(1.0) } else { 1.0 }, arc_px)
}

/// Verifies a circle: orients it, measures the wall, runs every test. The rim on success, else the weakest test.
/// `edges` are the whole image's (the support count's domain is the disk of twice the circle's image radius).
pub fn verify(
    view: &View,
    edges: &[EdgePoint],
    fit: &CircleFit,
    prior: &RimPrior,
    sensor: &Sensor,
) -> Result<Rim, NoRim> {
    verify_in(view, edges, None, fit, prior, sensor)
}

/// What a search about the last frame's rim (tracking) knows besides the edges.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackedRegion {
    /// The image area (px) the edges were taken from: the support count's domain (the edge points in it against
    /// the share of it the circle's band covers).
    pub domain_px: f64,
    /// The axis of the circle searched about (unit, out of the exit): a fitted normal within 30° of it is oriented
    /// by it, without the count of the points ahead of and behind the exit plane.
    pub axis: Vector3<f64>,
}

/// [`verify`] with `edges` taken from the image region of `tracked` only (`None`: the whole image).
pub fn verify_in(
    view: &View,
    edges: &[EdgePoint],
    tracked: Option<&TrackedRegion>,
    fit: &CircleFit,
    prior: &RimPrior,
    sensor: &Sensor,
) -> Result<Rim, NoRim> {
    let mut c = fit.centre;
    let r_edge = fit.radius;
    let z = c.z.max(1e-3);
    let sigma = sensor.sigma(z);
    let pix = sensor.pixel(z);
    // A point's scatter about a surface it lies on: depth noise and the pixel footprint.
    let scatter = (sigma * sigma + pix * pix).sqrt();
    // Axis out of the exit: the bell lies behind the exit plane, so more points sit inside the circle on that side.
    // (Or, tracking, the side of the last frame's axis, when the normal lies within 30° of it.)
    let mut n = fit.normal;
    let along = tracked.map(|t| t.axis.dot(&n)).filter(|c| c.abs() >= 30f64.to_radians().cos());
    let flip = match along {
        Some(cos) => cos < 0.0,
        None => {
            // Only points within √(1.5² + 1) r of the centre can count.
            let sides = view.points_near(&c, 1.81 * r_edge, |p| {
                let d = p - c;
                let h = d.dot(&n);
                (h.abs() > 0.005 && h.abs() < 1.5 * r_edge && (d - n * h).norm() < r_edge).then_some(h > 0.0)
            });
            let ahead = sides.iter().filter(|a| **a).count();
            2 * ahead > sides.len()
        }
    };
    if flip {
        n = -n;
    }
    // The lip: edge points near the circle's plane within a wall's reach of it, classified inner or outer.
    let reach = (0.012 + band(&c)).min(0.15 * r_edge);
    let lip: Vec<usize> = (0..edges.len())
        .filter(|&i| {
            let d = edges[i].p - c;
            let h = d.dot(&n);
            h.abs() < band(&edges[i].p) && ((d - n * h).norm() - r_edge).abs() < reach
        })
        .collect();
    // Centre the lip's two edges (a thick wall seen obliquely shows one edge more on each side).
    let lip_fit = measure::fit_lip(edges, &lip, &c, &n, sensor).filter(|f| (f.centre - c).norm() < 0.05 * r_edge);
    if let Some(f) = &lip_fit {
        c = f.centre;
    }
    let contour = measure::fit_contour(view, &c, &n, r_edge, sensor, lip_fit.as_ref());
    // Without the lip's fit, the contour's own centre and oval (when it fitted them): the edges are compared with
    // it as a circle's about its centre.
    if let Some(k) = &contour {
        c += k.centre_shift;
    }
    let lip_pts = measure::lip_points(edges, &lip, &c, &n, sensor);
    let lip_offset_m = measure::lip_offsets(&lip_pts, &n, lip_fit.as_ref());
    let (mut outer, mut inner) = measure::lip_radii(&lip_pts, &n, contour.map_or([0.0; 2], |k| k.oval));
    let wall = measure::wall(&mut outer, &mut inner, contour, r_edge, prior, pix, lip_fit.as_ref());
    let r_in = wall.inner_radius;

    let inlier_pts: Vec<&Vector3<f64>> = fit.inliers.iter().map(|&i| &edges[i].p).collect();
    let bins = arc_bins(inlier_pts.iter().copied(), &c, &n);
    let arc = super::covered_deg(&bins);
    let (n_near, p0, arc_px) = image_support(edges, tracked.map(|t| t.domain_px), &c, &n, r_edge, &bins, sensor.fx);
    let k = fit.inliers.len();
    let log10_nfa = (fit.hypotheses.max(1) as f64).log10() + ln_binomial_tail(n_near, k, p0) / std::f64::consts::LN_10;

    let mut tests = Vec::new();
    use VerifyTest as T;
    tests.push(TestOutcome::new(T::Range, sigma / r_edge, 0.05, 0.05, true));
    tests.push(TestOutcome::new(T::SupportNfa, log10_nfa, 0.0, 10.0, true));
    tests.push(TestOutcome::new(T::SupportDensity, k as f64 / arc_px.max(1.0), 0.5, 0.5, false));
    let sigma_e = scatter.hypot(0.5 * wall.thickness);
    tests.push(TestOutcome::new(T::FitRms, fit.rms / sigma_e, 2.0, 2.0, true));
    let needed = (0.4 * arc).max(30.0);
    let (coverage, fit_share) =
        contour.map_or((0.0, 0.0), |k| (k.coverage_deg, k.points as f64 / k.region_points as f64));
    tests.push(TestOutcome::new(T::InteriorCoverage, coverage, needed, needed, false));
    let mut interior_fit = TestOutcome::new(T::InteriorFit, fit_share, 0.5, 0.5, false);
    if let Some(k) = &contour
        && k.rms > 3.0 * scatter + 0.001
    {
        interior_fit.score = interior_fit.score.min(0.49);
    }
    tests.push(interior_fit);
    // A surface of revolution must be determined: its angle known to 10° (1 σ), or the wall tests below say nothing.
    let sa = contour.map_or(f64::INFINITY, |k| k.half_angle_sigma_deg);
    tests.push(TestOutcome::new(T::ContourDetermined, sa, 10.0, 10.0, true));

    // Free space and exterior along the camera rays.
    let eye = view.eye;
    // The fitted contour's radius at depth d (its angle's tangent once, not per ray).
    let contour_line = contour.as_ref().map(|k| (k.radius_fn(), k.depth_range[1]));
    let wall_at = |d: f64| contour_line.map_or(r_in, |(radius, deepest)| radius(d.clamp(0.0, deepest)));
    let d_free = (0.25 * r_in).max(0.015);
    let margin = (3.0 * scatter).max(0.05 * r_in);
    let m_ext = 0.005f64.max(3.0 * sigma).max(2.0 * pix);
    let (ext_lo, ext_hi) = (wall.outer_radius + m_ext, wall.outer_radius + m_ext + 0.3 * r_in);
    let plane_band = (3.0 * sigma + 0.002).max(0.05 * r_in);
    // Each counted ray: (inside, and blocked or stopped); the radii compared squared.
    let (lo2, hi2) = (ext_lo * ext_lo, ext_hi * ext_hi);
    let bands = DiskBands { inside: 0.7 * r_in, outside: [ext_lo, ext_hi] };
    let rays = view.rays_through_disk(&c, &n, &bands, |inside, d, rho_p2| {
        if inside {
            let free_r = wall_at(d.max(0.0)) - margin;
            d < d_free && free_r > 0.0 && rho_p2 < free_r * free_r
        } else {
            d.abs() <= plane_band && rho_p2 > lo2 && rho_p2 < hi2
        }
    });
    let [rays_in, blocked, rays_out, stopped] = rays;
    let mut free = TestOutcome::new(T::FreeSpace, blocked as f64 / rays_in.max(1) as f64, 0.2, 0.2, true);
    free.applies = rays_in >= 30;
    tests.push(free);
    let mut ext = TestOutcome::new(T::Exterior, stopped as f64 / rays_out.max(1) as f64, 0.2, 0.2, true);
    ext.applies = rays_out >= 30;
    tests.push(ext);

    let tol = prior.radius_tolerance;
    tests.push(TestOutcome::new(T::RadiusWindow, (r_in / prior.inner_radius - 1.0).abs(), tol, tol, true));
    let facing = n.dot(&(eye - c).normalize());
    tests.push(TestOutcome::new(T::FacesCamera, facing, 80f64.to_radians().cos(), 0.17, false));
    // The half-angle's 2σ bounds: a wall fails only when it widens (or lies flat) beyond its uncertainty.
    // "Contracts" holds at the exit and (5° more loosely) at the deepest fitted depth: a ring (torus) turns outward
    // below its waist.
    let (alpha_hi, alpha_lo) = contour.map_or((f64::NAN, f64::NAN), |k| {
        let [deep, deep_s] = k.deep_half_angle_deg;
        (
            (k.half_angle_deg + 2.0 * k.half_angle_sigma_deg).min(deep + 2.0 * deep_s + 5.0),
            k.half_angle_deg - 2.0 * k.half_angle_sigma_deg,
        )
    });
    let mut contracts = TestOutcome::new(T::Contracts, alpha_hi, -5.0, 5.0, false);
    let mut floor = TestOutcome::new(T::NotAFloor, alpha_lo, 75.0, 15.0, true);
    // Without a contour the interior tests have already failed; these two have nothing to say.
    contracts.applies = contour.is_some();
    floor.applies = contour.is_some();
    tests.push(contracts);
    tests.push(floor);

    let evidence = Evidence {
        tests,
        hypotheses: fit.hypotheses,
        edge_points_near: n_near,
        band_share: p0,
        free_space_rays: [rays_in, blocked],
        exterior_rays: [rays_out, stopped],
    };
    let confidence = evidence.confidence();
    if confidence < prior.min_confidence {
        let failed = evidence.weakest().expect("tests always apply");
        return Err(NoRim::Unverified {
            radius_m: r_in,
            depth_m: (c - eye).norm(),
            failed,
            confidence,
            evidence: Box::new(evidence),
        });
    }
    let quality = if arc >= 180.0 && fit.rms <= 0.0015 + sigma {
        RimQuality::Good
    } else if arc >= 90.0 {
        RimQuality::Fair
    } else {
        RimQuality::Poor
    };
    Ok(Rim {
        center: c.into(),
        axis: n.into(),
        radius: r_in,
        wall_thickness: wall.thickness,
        exit_half_angle_deg: contour.map(|k| k.half_angle_deg),
        wall,
        inliers: k,
        arc_coverage_deg: arc,
        fit_rms: fit.rms,
        quality,
        evidence,
        confidence,
        arc_bins: bins,
        lip_offset_m,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The frames the disk tests read: the lab scene and a real RealSense frame (6-DOF GraspNet's white bowl).
    const DISK_FRAMES: [&str; 2] = ["data/star24c-lab-depth.png", "../shared/real/6dof_graspnet/white_bowl-depth.png"];

    /// A disk's centre seen near the image's middle, 0.4–1.2 m away, and its axis toward the camera tilted up to 60°.
    fn random_disk(next: &mut impl FnMut() -> f64) -> (Vector3<f64>, Vector3<f64>) {
        let z = 0.4 + 0.8 * next();
        let centre = Vector3::new((next() - 0.5) * 0.4 * z, (next() - 0.5) * 0.3 * z, z);
        let (tilt, turn) = ((60.0 * next()).to_radians(), std::f64::consts::TAU * next());
        (centre, Vector3::new(tilt.sin() * turn.cos(), tilt.sin() * turn.sin(), -tilt.cos()))
    }

    /// The rays the free-space and exterior tests count are the same whether the box's rows are cut to the bands'
    /// pieces or read whole: on the lab scene and a real RealSense frame (6-DOF GraspNet's white bowl), for disks
    /// about the image's middle tilted up to 60°, with narrow and wide bands. Fails if a piece drops a counted ray.
    #[test]
    fn cutting_the_rows_to_the_bands_keeps_every_counted_ray() {
        let files = DISK_FRAMES;
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(24);
        let mut next = move || rng.random::<f64>();
        let mut cut_some = 0;
        for file in files {
            let cloud = crate::cloud::io::read(std::path::Path::new(file), None).expect(file);
            let view = View::new(&cloud);
            let mut saw = [0usize; 4];
            for k in 0..40 {
                let (centre, axis) = random_disk(&mut next);
                let r = 0.03 + 0.2 * next();
                let gap = if k % 4 == 0 { 0.0 } else { 0.3 * r * next() };
                let bands = DiskBands { inside: 0.7 * r, outside: [r + gap, r + gap + 0.3 * r * (0.2 + next())] };
                let flag =
                    |inside: bool, d: f64, rho2: f64| if inside { d < 0.02 } else { d.abs() < 0.01 && rho2 > 0.0 };
                let whole = view.rays_through_disk_cut(&centre, &axis, &bands, flag, false);
                let cut = view.rays_through_disk_cut(&centre, &axis, &bands, flag, true);
                assert_eq!(cut, whole, "{file}: disk {k} about {centre:?}, axis {axis:?}, {bands:?}");
                saw = std::array::from_fn(|i| saw[i] + whole[i]);
                // The cut reads fewer pixels than the box's rows (the corners and the gap between the bands).
                let size = |rows: &[&[[f32; 3]]]| rows.iter().map(|r| r.len()).sum::<usize>();
                if let Some(bb) = view.disk_box(&centre, &axis, bands.outside[1])
                    && let Some(cut) = view.band_spans(&centre, &axis, &bands, bb)
                    && size(&cut) < size(&cloud.rows_in_view(Some(bb))) * 9 / 10
                {
                    cut_some += 1;
                }
            }
            assert!(saw.iter().all(|&n| n > 1000), "{file}: counts {saw:?}");
        }
        assert!(cut_some >= 60, "the cut applied {cut_some} times of 80");
    }

    /// The points seen through a disk are the same whether the pixels are read from the disk's pieces of the rows
    /// or from the whole box of the sphere about it: on the lab scene and a real RealSense frame, for disks about
    /// the image's middle tilted up to 60°, with an `f` of the contour fit's form (behind the plane, the ray
    /// through the disk). Fails if a piece drops a point `f` keeps.
    #[test]
    fn points_through_a_disk_are_those_of_the_whole_box() {
        let files = DISK_FRAMES;
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(25);
        let mut next = move || rng.random::<f64>();
        let mut fewer = 0;
        for file in files {
            let cloud = crate::cloud::io::read(std::path::Path::new(file), None).expect(file);
            let view = View::new(&cloud);
            let mut kept = 0;
            for k in 0..40 {
                let (centre, axis) = random_disk(&mut next);
                let disk = 0.03 + 0.2 * next();
                let (reach, deep) = (disk * (1.1 + next()), 0.5 * disk * next() + 0.01);
                let eye = view.eye();
                let f = |p: Vector3<f64>| {
                    let q = p - centre;
                    let depth = -q.dot(&axis);
                    let (ray, ce) = (p - eye, (centre - eye).dot(&axis));
                    let x = eye + ray * (ce / ray.dot(&axis)) - centre;
                    ((0.001..=deep).contains(&depth) && (x - axis * x.dot(&axis)).norm() <= disk).then_some(p)
                };
                let whole = view.points_near(&centre, reach, f);
                let cut = view.points_near_through_disk((&centre, &axis, disk), reach, f);
                assert_eq!(cut, whole, "{file}: disk {k} about {centre:?}, axis {axis:?}, radius {disk}");
                kept += whole.len();
                let size = |rows: &[&[[f32; 3]]]| rows.iter().map(|r| r.len()).sum::<usize>();
                let bands = DiskBands { inside: disk, outside: [0.0, 0.0] };
                if let Some(bb) = view.disk_box(&centre, &axis, disk)
                    && let Some(cut) = view.band_spans(&centre, &axis, &bands, bb)
                    && let sphere = crate::cloud::sphere_view_box(centre.into(), reach)
                    && size(&cut) < size(&cloud.rows_in_view(sphere)) * 2 / 3
                {
                    fewer += 1;
                }
            }
            assert!(kept > 10_000, "{file}: {kept} points kept in all");
        }
        assert!(fewer >= 60, "the disk's pieces read a third fewer pixels {fewer} times of 80");
    }

    #[test]
    fn binomial_tail_matches_small_cases() {
        // P[Bin(3, 0.5) ≥ 2] = 0.5; P[Bin(10, 0.1) ≥ 10] = 1e-10.
        assert!((ln_binomial_tail(3, 2, 0.5) - 0.5f64.ln()).abs() < 1e-12);
        assert!((ln_binomial_tail(10, 10, 0.1) / std::f64::consts::LN_10 + 10.0).abs() < 1e-9);
        assert_eq!(ln_binomial_tail(100, 5, 0.2), 0.0);
    }

    #[test]
    fn scores_are_one_half_at_the_threshold() {
        let t = TestOutcome::new(VerifyTest::FreeSpace, 0.2, 0.2, 0.2, true);
        assert!((t.score - 0.5).abs() < 1e-12 && t.passed());
        assert_eq!(TestOutcome::new(VerifyTest::FreeSpace, 0.5, 0.2, 0.2, true).score, 0.0);
        assert_eq!(TestOutcome::new(VerifyTest::Contracts, f64::NAN, -5.0, 5.0, false).score, 0.0);
    }
}
