//! The wall measured at the rim, instead of assumed: the lip's outer and inner edge radii from the depth-edge
//! points (classified by the side of the jump), the inner wall's contour ρ(d) just behind the exit, and from these
//! the inner radius, the wall thickness and the local half-angle, each with its source and uncertainty.
//!
//! Edge pixels lie on the near side of a jump, half a pixel (the last one before it) or one and a half (the one
//! before that) inside the true boundary, as [`super::edge_points`] records; each edge point is moved by that many
//! pixel footprints along the rim plane's radial direction before the radii are taken as medians.

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::{EdgePoint, Sensor};

/// Where a quantity came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Source {
    /// Measured in this frame.
    Measured,
    /// Taken from the target model (not resolved in the frame).
    Model,
}

/// The inner wall's contour just behind the exit: ρ(d) = ρ₀ − tan(α)·d + c·d² over the fitted depth range.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ContourFit {
    /// ρ₀: the inner wall's radius extrapolated to the exit plane (m).
    pub radius_at_exit: f64,
    /// Its 1-σ uncertainty (m).
    pub radius_sigma: f64,
    /// α: the wall's angle to the axis at the exit (degrees); positive when the radius shrinks with depth.
    pub half_angle_deg: f64,
    /// Its 1-σ uncertainty (degrees).
    pub half_angle_sigma_deg: f64,
    /// c (1/m): the contour's curvature term (0 for a cone).
    pub curvature: f64,
    /// The wall's angle at the deepest fitted depth (degrees), and its 1-σ uncertainty.
    pub deep_half_angle_deg: [f64; 2],
    /// Depth range of the points used, below the exit plane (m).
    pub depth_range: [f64; 2],
    /// Points used (after outlier removal).
    pub points: usize,
    /// Points in the region considered.
    pub region_points: usize,
    /// RMS radial residual of the points used (m).
    pub rms: f64,
    /// Azimuth covered by the points used (degrees, in 10° bins).
    pub coverage_deg: f64,
    /// The contour's own oval, cos 2θ and sin 2θ terms (m, θ from the x of `tangent_basis(axis)`), fitted only
    /// where the lip's edges gave none ([`fit_lip`]) and the contour covers 180°; zero otherwise.
    pub oval: [f64; 2],
    /// Where the contour puts the axis, from the centre it was fitted about, in the exit plane (m): fitted with
    /// [`Self::oval`] (a centre off by δ adds δ·e_r to every radius), zero otherwise.
    pub centre_shift: Vector3<f64>,
}

impl ContourFit {
    /// The inner radius at depth d below the exit (m).
    pub fn radius_at(&self, d: f64) -> f64 {
        self.radius_fn()(d)
    }
    /// [`Self::radius_at`] as a function, the angle's tangent taken once: for a radius per point of a scan.
    pub fn radius_fn(&self) -> impl Fn(f64) -> f64 + Copy + Sync + use<> {
        let (r0, tan, curv) = (self.radius_at_exit, self.half_angle_deg.to_radians().tan(), self.curvature);
        move |d| r0 - tan * d + curv * d * d
    }
    /// The contour angle to the axis at depth d (rad).
    pub fn half_angle_at(&self, d: f64) -> f64 {
        (self.half_angle_deg.to_radians().tan() - 2.0 * self.curvature * d).atan()
    }
}

/// The rim's wall as measured (m), with sources and 1-σ uncertainties.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WallMeasure {
    /// Outer radius of the lip at the exit (m).
    pub outer_radius: f64,
    /// Inner radius at the exit (m).
    pub inner_radius: f64,
    /// Its uncertainty (m).
    pub inner_radius_sigma: f64,
    /// Where the inner radius came from.
    pub radius_source: Source,
    /// Wall thickness at the exit (m).
    pub thickness: f64,
    /// Its uncertainty (m); 0 when taken from the model.
    pub thickness_sigma: f64,
    /// Where the thickness came from.
    pub thickness_source: Source,
    /// Edge points on the lip's outer and inner edge.
    pub edge_points: [usize; 2],
    /// The inner wall's contour near the exit, when enough of it is seen.
    pub contour: Option<ContourFit>,
    /// Where the contour (half-angle) used for the contacts came from.
    pub contour_source: Source,
}

impl WallMeasure {
    /// A wall entirely from a model.
    pub fn from_model(inner_radius: f64, thickness: f64) -> Self {
        Self {
            outer_radius: inner_radius + thickness,
            inner_radius,
            inner_radius_sigma: 0.0,
            radius_source: Source::Model,
            thickness,
            thickness_sigma: 0.0,
            thickness_source: Source::Model,
            edge_points: [0, 0],
            contour: None,
            contour_source: Source::Model,
        }
    }
}

/// The median of `v` (the element at `v.len() / 2` in sorted order) and its σ from the MAD; `v` is reordered.
fn median_sigma(v: &mut [f64]) -> (f64, f64) {
    let m = nth_smallest(v, v.len() / 2);
    let mut dev: Vec<f64> = v.iter().map(|x| (x - m).abs()).collect();
    let mad = nth_smallest(&mut dev, v.len() / 2);
    // 1.4826 MAD / √n, times 1.25 for the median's efficiency.
    (m, 1.25 * 1.4826 * mad / (v.len() as f64).sqrt())
}

/// The element at index `k` of `v` sorted by [`f64::total_cmp`] (the same bits as sorting and indexing), found by
/// selection; `v` is reordered. Panics when `k` ≥ `v.len()`, as indexing would.
fn nth_smallest(v: &mut [f64], k: usize) -> f64 {
    *v.select_nth_unstable_by(k, f64::total_cmp).1
}

/// One lip edge point about a centre and axis: its radius moved to the boundary (m), its unit radial direction, and
/// which edge it is on.
pub(crate) struct LipPoint {
    rho: f64,
    e_r: Vector3<f64>,
    outer: bool,
}

/// The lip edge points `lip` (indices into `edges`) about `centre` and `axis`, classified and moved to the boundary.
pub(crate) fn lip_points(
    edges: &[EdgePoint],
    lip: &[usize],
    centre: &Vector3<f64>,
    axis: &Vector3<f64>,
    sensor: &Sensor,
) -> Vec<LipPoint> {
    let mut out = Vec::new();
    for &i in lip {
        let e = &edges[i];
        let d = e.p - centre;
        let radial = d - axis * d.dot(axis);
        let rho = radial.norm();
        if rho < 1e-9 || e.p.z <= 0.0 {
            continue;
        }
        let e_r = radial / rho;
        // Image motion (px per m) of the point moved along e_r: J e_r, J = f/z [[1, 0, −x/z], [0, 1, −y/z]].
        let (x, y, z) = (e.p.x, e.p.y, e.p.z);
        let g = [sensor.fx / z * (e_r.x - x / z * e_r.z), sensor.fx / z * (e_r.y - y / z * e_r.z)];
        let g2 = g[0] * g[0] + g[1] * g[1];
        if g2 < 1e-9 {
            continue;
        }
        let t = [e.toward_far[0] as f64, e.toward_far[1] as f64];
        let along = t[0] * g[0] + t[1] * g[1];
        // Only jumps that run mostly radially in the image say which edge this is.
        if along.abs() < 0.5 * g2.sqrt() {
            continue;
        }
        let shift = e.to_boundary_px as f64 * along / g2; // m along e_r to the boundary on the far side
        out.push(LipPoint { rho: rho + shift, e_r, outer: along > 0.0 });
    }
    out
}

/// The (outer, inner) edge radii (m) of [`lip_points`] about `axis`, less an oval (cos 2θ, sin 2θ terms, m, θ from
/// the x of `tangent_basis(axis)`) where one was measured elsewhere ([`ContourFit::oval`]).
pub(crate) fn lip_radii(pts: &[LipPoint], axis: &Vector3<f64>, oval: [f64; 2]) -> (Vec<f64>, Vec<f64>) {
    let (u, v) = crate::geometry::tangent_basis(axis);
    // Without an oval the departure is zero at every angle (a finite cos and sin times zero): no angles to take.
    let r =
        |p: &LipPoint| if oval == [0.0; 2] { p.rho } else { p.rho - oval_at(oval, p.e_r.dot(&v).atan2(p.e_r.dot(&u))) };
    let outer = pts.iter().filter(|p| p.outer).map(r).collect();
    let inner = pts.iter().filter(|p| !p.outer).map(r).collect();
    (outer, inner)
}

/// An oval's radial departure (m) at azimuth θ (rad) from its cos 2θ and sin 2θ terms (m).
fn oval_at(oval: [f64; 2], theta: f64) -> f64 {
    oval[0] * (2.0 * theta).cos() + oval[1] * (2.0 * theta).sin()
}

/// The lip's radial departure from the circle per 10° of azimuth (see [`super::Rim::lip_offset_m`]), from
/// [`lip_points`] about the final centre and `axis`: the fitted oval where there is a [`LipFit`], plus the median over the bin and its two
/// neighbours of each edge point's radius less its edge's radius and the oval there.
pub(crate) fn lip_offsets(pts: &[LipPoint], axis: &Vector3<f64>, fit: Option<&LipFit>) -> Vec<Option<f64>> {
    let median = |mut v: Vec<f64>| {
        let k = v.len() / 2;
        (!v.is_empty()).then(|| nth_smallest(&mut v, k))
    };
    let (u, v) = crate::geometry::tangent_basis(axis);
    let theta = |p: &LipPoint| p.e_r.dot(&v).atan2(p.e_r.dot(&u));
    // The fit's oval at an angle; a point's angle is taken only where there is a fit.
    let oval = |th: f64| fit.map_or(0.0, |f| f.oval_at(th));
    let edge_radius = |outer: bool| match fit {
        Some(f) => Some(f.radii[usize::from(!outer)]),
        None => median(pts.iter().filter(|p| p.outer == outer).map(|p| p.rho).collect()),
    };
    let (m_out, m_in) = (edge_radius(true), edge_radius(false));
    let mut bins: Vec<Vec<f64>> = vec![Vec::new(); 36];
    for p in pts {
        let Some(m) = (if p.outer { m_out } else { m_in }) else { continue };
        let off = if fit.is_some() { oval(theta(p)) } else { 0.0 };
        bins[super::azimuth_bin(&p.e_r, &u, &v)].push(p.rho - m - off);
    }
    // Each bin pools its neighbours' points (30° of arc), where it has points of its own.
    (0..36)
        .map(|i| {
            if bins[i].len() < 4 {
                return None;
            }
            let pooled: Vec<f64> = [35, 0, 1].iter().flat_map(|k| bins[(i + k) % 36].iter().copied()).collect();
            let centre_th = ((i as f64 + 0.5) * 10.0).to_radians();
            if pooled.len() >= 12 { median(pooled).map(|r| r + oval(centre_th)) } else { None }
        })
        .collect()
}

/// The lip's two edges fitted together ([`fit_lip`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LipFit {
    /// The centre (m, camera frame), in the rim plane.
    pub centre: Vector3<f64>,
    /// Outer and inner edge radii (m), as a circle's (the mean over the oval).
    pub radii: [f64; 2],
    /// Their 1-σ uncertainties from the fit (m).
    pub radii_sigma: [f64; 2],
    /// The oval's cos 2θ and sin 2θ terms (m), θ from the x of `tangent_basis(axis)`; zero when not fitted.
    pub oval: [f64; 2],
}

impl LipFit {
    /// The oval's radial departure at azimuth θ (rad) (m).
    pub fn oval_at(&self, theta: f64) -> f64 {
        oval_at(self.oval, theta)
    }
}

/// The lip's two edges as concentric circles with a common oval (m): one circle through both edges, as the RANSAC
/// fit is, sits up to half a wall off the axis where one side of the lip shows mostly its outer edge and the other
/// mostly its inner edge (an oblique view of a thick wall); and where the two edges are seen on different sides of
/// an oval exit, their radii differ by the oval as well as by the wall. Each point's radius about the centre is
/// R_outer or R_inner + δ·e_r (the centre's offset) + a cos 2θ + b sin 2θ (the oval, fitted when the edges cover
/// 240° together), solved by least squares in three passes, re-centred each pass, points beyond 3 RMS of the last
/// pass's model (at least 1 mm) dropped. `None` (keep the circle) unless both edges have ≥ 12 points, one covers
/// half a turn and the other a quarter.
pub fn fit_lip(
    edges: &[EdgePoint],
    lip: &[usize],
    centre: &Vector3<f64>,
    axis: &Vector3<f64>,
    sensor: &Sensor,
) -> Option<LipFit> {
    let (u, v) = crate::geometry::tangent_basis(axis);
    let theta = |p: &LipPoint| p.e_r.dot(&v).atan2(p.e_r.dot(&u));
    let coverage = |pts: &mut dyn Iterator<Item = &LipPoint>| {
        let mut bins = [false; 36];
        for p in pts {
            bins[super::azimuth_bin(&p.e_r, &u, &v)] = true;
        }
        super::covered_deg(&bins)
    };
    let mut c = *centre;
    let mut sol = SVector::<f64, 6>::zeros();
    let mut limit = f64::INFINITY;
    let mut cov = SMatrix::<f64, 6, 6>::zeros();
    for pass in 0..3 {
        let pts = lip_points(edges, lip, &c, axis, sensor);
        let n_out = pts.iter().filter(|p| p.outer).count();
        let (co, ci) = (coverage(&mut pts.iter().filter(|p| p.outer)), coverage(&mut pts.iter().filter(|p| !p.outer)));
        if n_out < 12 || pts.len() - n_out < 12 || co.max(ci) < 180.0 || co.min(ci) < 90.0 {
            return None;
        }
        let free_oval = coverage(&mut pts.iter()) >= 240.0;
        let row = |p: &LipPoint| {
            let (o, th) = (if p.outer { 1.0 } else { 0.0 }, theta(p));
            SVector::<f64, 6>::from([o, 1.0 - o, th.cos(), th.sin(), (2.0 * th).cos(), (2.0 * th).sin()])
        };
        // The first pass trims about each edge's median (generously: the oval is not known yet), later passes
        // about the last model (its centre offset is now zero).
        let median = |outer: bool| {
            let mut r: Vec<f64> = pts.iter().filter(|p| p.outer == outer).map(|p| p.rho).collect();
            median_sigma(&mut r).0
        };
        let (m_out, m_in) = (median(true), median(false));
        // Each point's row once a pass (its azimuth's trigonometry), for the trim and the sums.
        let predicted = |p: &LipPoint, r: &SVector<f64, 6>| {
            if pass == 0 {
                if p.outer { m_out } else { m_in }
            } else {
                r[0] * sol[0] + r[1] * sol[1] + r[4] * sol[4] + r[5] * sol[5]
            }
        };
        let lim = if pass == 0 { 0.03 * m_in.max(0.01) } else { limit };
        let mut ata = SMatrix::<f64, 6, 6>::zeros();
        let mut atb = SVector::<f64, 6>::zeros();
        let mut used = Vec::new();
        for (p, r) in pts.iter().map(|p| (p, row(p))).filter(|(p, r)| (p.rho - predicted(p, r)).abs() <= lim) {
            ata += r * r.transpose();
            atb += r * p.rho;
            used.push((r, p.rho));
        }
        if !free_oval {
            ata[(4, 4)] += 1e12;
            ata[(5, 5)] += 1e12;
        }
        sol = ata.cholesky()?.solve(&atb);
        let rms =
            (used.iter().map(|(r, rho)| (rho - r.dot(&sol)).powi(2)).sum::<f64>() / used.len().max(1) as f64).sqrt();
        limit = (3.0 * rms).max(0.001);
        cov = ata.try_inverse()? * (rms * rms);
        c += u * sol[2] + v * sol[3];
    }
    Some(LipFit {
        centre: c,
        radii: [sol[0], sol[1]],
        radii_sigma: [cov[(0, 0)].max(0.0).sqrt(), cov[(1, 1)].max(0.0).sqrt()],
        oval: [sol[4], sol[5]],
    })
}

/// Fits the inner wall's contour behind the exit: points `d0..d1` below the plane, radially between half the radius
/// and the edge radius plus a band, seen through the opening, less the lip's oval where `lip` has one, ρ(d) by least squares in two passes (outliers beyond 2.5 RMS dropped).
pub fn fit_contour(
    view: &super::verify::View,
    centre: &Vector3<f64>,
    axis: &Vector3<f64>,
    edge_radius: f64,
    sensor: &Sensor,
    lip: Option<&LipFit>,
) -> Option<ContourFit> {
    let (bu, bv) = crate::geometry::tangent_basis(axis);
    let z = centre.z.max(0.1);
    let d0 = 0.005f64.max(2.0 * sensor.sigma(z));
    let d1 = (0.3 * edge_radius).max(0.02).max(d0 + 0.01);
    let eye = view.eye();
    let reach = (edge_radius + super::band(centre) + 0.05).hypot(d1);
    let mut pts = view.points_near_through_disk((centre, axis, edge_radius), reach, |p| {
        let q = p - centre;
        let depth = -q.dot(axis);
        if !(d0..=d1).contains(&depth) {
            return None;
        }
        let radial = q + axis * depth;
        let rho = radial.norm();
        if !(rho > 0.5 * edge_radius && rho < edge_radius + super::band(&(centre + q))) {
            return None;
        }
        // The inner wall is seen through the opening: the ray from the camera crosses the exit plane inside the
        // lip. (Deeper down a bell's outer wall comes within the lip's radius, seen from outside.)
        let ray = p - eye;
        let den = ray.dot(axis);
        if den.abs() > 1e-9 {
            let s = (centre - eye).dot(axis) / den;
            let x = eye + ray * s - centre;
            if s > 0.0 && s < 1.0 && (x - axis * x.dot(axis)).norm() > edge_radius {
                return None;
            }
        }
        Some((depth, rho, radial))
    });
    let region_points = pts.len();
    if pts.len() < 30 {
        return None;
    }
    // Without the lip's fit, the contour fits its own oval (cos 2θ, sin 2θ) and centre (cos θ, sin θ) where it sees
    // half the turn: a circle's ρ₀ over an arc of an oval exit is biased by the oval there, and over an arc about a
    // centre off the axis (the circle through both edges of a thick wall) by the offset.
    // (The radial vectors are about the centre: their bins are those of points about the origin.)
    // Each point's azimuth bin (about the origin: the bins of `arc_bins` about the centre), once.
    let point_bins: Vec<usize> = pts.par_iter().map(|p| super::azimuth_bin(&p.2, &bu, &bv)).collect();
    let mut all_bins = [false; 36];
    for &b in &point_bins {
        all_bins[b] = true;
    }
    let covers_half = super::covered_deg(&all_bins) >= 180.0;
    let floor = 3.0 * sensor.sigma(z);
    // Kept only where it is an oval and an offset, not another shape: each within 3 % of the radius.
    let plausible = |f: &ContourSolve| {
        f.sol[3].hypot(f.sol[4]) <= 0.03 * edge_radius && f.sol[5].hypot(f.sol[6]) <= 0.03 * edge_radius
    };
    // Each point's row (1, −d, d², cos 2θ, sin 2θ, cos θ, sin θ), once for both fits; the bins and rows of the
    // points side by side, in order.
    let rows: Vec<SVector<f64, 7>> = pts
        .par_iter()
        .map(|(d, _, r)| {
            let [c1, s1, c2, s2] = azimuth_terms(r.dot(&bu), r.dot(&bv));
            SVector::<f64, 7>::from([1.0, -d, d * d, c2, s2, c1, s1])
        })
        .collect();
    // Less the lip's oval at each point's azimuth (its row's cos 2θ and sin 2θ): the contour is fitted as a
    // circle's.
    if let Some(f) = lip {
        for (p, row) in pts.iter_mut().zip(&rows) {
            p.1 -= f.oval[0] * row[3] + f.oval[1] * row[4];
        }
    }
    let own = (lip.is_none() && covers_half).then(|| solve_contour(&pts, &rows, true, floor)).flatten();
    let (own_oval, ContourSolve { sol, ata, keep, rms }) = match own.filter(plausible) {
        Some(f) => (true, f),
        None => (false, solve_contour(&pts, &rows, false, floor)?),
    };
    let n = keep.iter().filter(|k| **k).count();
    if n < 30 {
        return None;
    }
    let mut bins = [false; 36];
    for (&b, _) in point_bins.iter().zip(&keep).filter(|(_, k)| **k) {
        bins[b] = true;
    }
    let cov = ata.try_inverse()? * (rms * rms);
    let b = sol[1];
    // tan α(d1) = b − 2 c d1; its variance from the fit's covariance (b and c).
    let slope = b - 2.0 * sol[2] * d1;
    let var = cov[(1, 1)] + 4.0 * d1 * d1 * cov[(2, 2)] - 4.0 * d1 * cov[(1, 2)];
    Some(ContourFit {
        radius_at_exit: sol[0],
        radius_sigma: cov[(0, 0)].max(0.0).sqrt(),
        half_angle_deg: b.atan().to_degrees(),
        half_angle_sigma_deg: (cov[(1, 1)].max(0.0).sqrt() / (1.0 + b * b)).to_degrees(),
        curvature: sol[2],
        oval: if own_oval { [sol[3], sol[4]] } else { [0.0, 0.0] },
        centre_shift: if own_oval { bu * sol[5] + bv * sol[6] } else { Vector3::zeros() },
        deep_half_angle_deg: [slope.atan().to_degrees(), (var.max(0.0).sqrt() / (1.0 + slope * slope)).to_degrees()],
        depth_range: [d0, d1],
        points: n,
        region_points,
        rms,
        coverage_deg: super::covered_deg(&bins),
    })
}

/// cos θ, sin θ, cos 2θ and sin 2θ of the azimuth θ = atan2(y, x), without the angle (θ = 0 at the origin, as
/// atan2 gives). For coordinates of points (m), not subnormal ones: x² + y² would underflow.
fn azimuth_terms(x: f64, y: f64) -> [f64; 4] {
    let h = (x * x + y * y).sqrt();
    let (c1, s1) = if h > 0.0 { (x / h, y / h) } else { (1.0, 0.0) };
    [c1, s1, c1 * c1 - s1 * s1, 2.0 * s1 * c1]
}

/// A contour fit's solution (ρ₀, tan α, c, oval cos 2θ, sin 2θ, centre cos θ, sin θ), its normal matrix, the points
/// kept and their RMS.
struct ContourSolve {
    sol: SVector<f64, 7>,
    ata: SMatrix<f64, 7, 7>,
    keep: Vec<bool>,
    rms: f64,
}

/// Least squares of ρ(d, θ) over `pts` (depth, radius, radial vector) in three passes, points beyond 2.5 RMS (at
/// least `floor`) dropped after each of the first two; the oval and centre terms only when `own_oval`.
fn solve_contour(
    pts: &[(f64, f64, Vector3<f64>)],
    rows: &[SVector<f64, 7>],
    own_oval: bool,
    floor: f64,
) -> Option<ContourSolve> {
    let mask = SVector::<f64, 7>::from_fn(|k, _| if k < 3 || own_oval { 1.0 } else { 0.0 });
    let row = |k: usize| rows[k].component_mul(&mask);
    let mut keep = vec![true; pts.len()];
    let mut sol = SVector::<f64, 7>::zeros();
    let mut ata = SMatrix::<f64, 7, 7>::zeros();
    let mut rms = 0.0;
    let mut res: Vec<f64> = Vec::with_capacity(pts.len());
    for pass in 0..3 {
        ata.fill(0.0);
        let mut atb = SVector::<f64, 7>::zeros();
        if own_oval {
            // Rank-one updates of the lower triangle, mirrored once after.
            for (k, ((_, rho, _), _)) in pts.iter().zip(&keep).enumerate().filter(|(_, (_, k))| **k) {
                ata.syger(1.0, &rows[k], &rows[k], 1.0);
                atb.axpy(*rho, &rows[k], 1.0);
            }
            ata.fill_upper_triangle_with_lower_triangle();
        } else {
            // The 3×3 block alone (the rest of the rows are zero): unit diagonal below keeps the solve regular.
            let (mut a3, mut b3) = (Matrix3::zeros(), Vector3::zeros());
            for (k, ((_, rho, _), _)) in pts.iter().zip(&keep).enumerate().filter(|(_, (_, k))| **k) {
                let r3 = rows[k].fixed_rows::<3>(0);
                a3 += r3 * r3.transpose();
                b3 += r3 * *rho;
            }
            ata.fixed_view_mut::<3, 3>(0, 0).copy_from(&a3);
            atb.fixed_rows_mut::<3>(0).copy_from(&b3);
            for k in 3..7 {
                ata[(k, k)] = 1.0;
            }
        }
        sol = ata.cholesky()?.solve(&atb);
        // (With the oval's terms the mask is all ones, and a row times it is the row itself.)
        res.clear();
        res.extend(
            pts.iter()
                .enumerate()
                .map(|(k, (_, rho, _))| rho - if own_oval { rows[k].dot(&sol) } else { row(k).dot(&sol) }),
        );
        let (mut sum, mut used) = (0.0, 0usize);
        for (e, _) in res.iter().zip(&keep).filter(|(_, k)| **k) {
            sum += e * e;
            used += 1;
        }
        rms = (sum / used.max(1) as f64).sqrt();
        if pass < 2 {
            let mut changed = false;
            for (k, e) in keep.iter_mut().zip(&res) {
                let kept = e.abs() <= (2.5 * rms).max(floor);
                changed |= kept != *k;
                *k = kept;
            }
            // The same points as this pass: the next passes would repeat it, sums, solution and all.
            if !changed {
                break;
            }
        }
    }
    Some(ContourSolve { sol, ata, keep, rms })
}

/// The wall at the exit from the lip's edges and the contour, falling back to the model's thickness and exit
/// half-angle (`prior`), with the edges' radii from `lip` ([`fit_lip`]) when given. `pixel` (m) is the pixel
/// footprint at the rim: an edge's radius keeps a systematic error of about a quarter of it (the boundary's place
/// within its pixel, flying pixels beside it) that more edge points do not average away, so it is added to each
/// edge's σ.
pub fn wall(
    outer: &mut [f64],
    inner: &mut [f64],
    contour: Option<ContourFit>,
    edge_radius: f64,
    prior: &super::RimPrior,
    pixel: f64,
    lip: Option<&LipFit>,
) -> WallMeasure {
    let (t_model, alpha_model) = (prior.wall_thickness, prior.exit_half_angle);
    const MIN_EDGE: usize = 12;
    let edge = |v: &mut [f64]| {
        let (m, s) = median_sigma(v);
        (m, s.hypot(0.25 * pixel))
    };
    // The edges' radii from the joint fit where there is one (free of the oval), else each edge's median.
    let fitted = |k: usize| lip.map(|f| (f.radii[k], f.radii_sigma[k].hypot(0.25 * pixel)));
    let out = (outer.len() >= MIN_EDGE).then(|| fitted(0).unwrap_or_else(|| edge(outer)));
    let lip_in = (inner.len() >= MIN_EDGE).then(|| fitted(1).unwrap_or_else(|| edge(inner)));
    // The inner radius: the contour at the exit (a fit to the whole inner wall seen) where it is known to 2 mm,
    // else the lip's inner edge (on synthetic frames its pixels sit ~1 px inside the bore; the contour does not).
    let from_contour =
        contour.filter(|c| c.radius_sigma <= 0.002).map(|c| (c.radius_at_exit, c.radius_sigma.max(2e-4)));
    let inner_m = match (from_contour, lip_in) {
        (Some((a, sa)), Some((b, sb))) => {
            let sa = sa.max(0.25 * pixel);
            let (wa, wb) = (1.0 / (sa * sa), 1.0 / (sb * sb));
            Some(((a * wa + b * wb) / (wa + wb), (1.0 / (wa + wb)).sqrt()))
        }
        (c, l) => c.or(l),
    };
    // Radial extent to normal thickness: the wall meets the exit plane at the contour angle.
    let cos_a =
        contour.filter(|c| c.half_angle_sigma_deg < 2.0).map_or(alpha_model, |c| c.half_angle_deg.to_radians()).cos();
    let outer_radius = out.map_or(edge_radius + 0.5 * t_model, |o| o.0);
    let measured_t = match (out, inner_m) {
        (Some(o), Some(i)) => {
            let t = (o.0 - i.0) * cos_a;
            let s = (o.1 * o.1 + i.1 * i.1).sqrt() * cos_a;
            // Resolved: at least 1.5 pixels across (a D435 at 1 m resolves 4 mm), below a third of the radius, and
            // known to 1 mm (1 σ) and to half its value.
            (t >= 1.5 * pixel && t < edge_radius / 3.0 && s <= 0.001 && s < 0.5 * t).then_some((t, s))
        }
        _ => None,
    };
    let (inner_radius, inner_sigma, radius_source) = match (inner_m, measured_t) {
        (Some(i), Some(_)) => (i.0, i.1, Source::Measured),
        // An inner edge or contour without a resolved outer edge: still a measured radius.
        (Some(i), None) if out.is_none() => (i.0, i.1, Source::Measured),
        _ => (outer_radius - t_model / alpha_model.cos(), out.map_or(0.0, |o| o.1), Source::Model),
    };
    let (thickness, thickness_sigma, thickness_source) = match measured_t {
        Some((t, s)) => (t, s, Source::Measured),
        None => (t_model, 0.0, Source::Model),
    };
    let contour_source =
        if contour.is_some_and(|c| c.half_angle_sigma_deg < 2.0) { Source::Measured } else { Source::Model };
    WallMeasure {
        outer_radius,
        inner_radius,
        inner_radius_sigma: inner_sigma,
        radius_source,
        thickness,
        thickness_sigma,
        thickness_source,
        edge_points: [outer.len(), inner.len()],
        contour,
        contour_source,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_selected_element_is_the_sorted_one_bit_for_bit() {
        // Vectors of 1 to 300 values with repeats, ±0, ±∞ and NaNs: at every index, the selection gives the bits
        // that sorting by total_cmp and indexing give (the medians of the lip and wall measures rely on it).
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let specials = [0.0, -0.0, f64::INFINITY, f64::NEG_INFINITY, f64::NAN, -f64::NAN, 1e-310];
        for n in (1..300).step_by(7) {
            let v: Vec<f64> = (0..n)
                .map(|_| match rng.random_range(0..10) {
                    0 => specials[rng.random_range(0..specials.len())],
                    1..=3 => rng.random_range(0..5) as f64 * 0.001,
                    _ => rng.random_range(-1.0..1.0),
                })
                .collect();
            let mut sorted = v.clone();
            sorted.sort_by(f64::total_cmp);
            for (k, want) in sorted.iter().enumerate() {
                assert_eq!(nth_smallest(&mut v.clone(), k).to_bits(), want.to_bits(), "n {n}, k {k}");
            }
            let mut w = v.clone();
            let (m, s) = median_sigma(&mut w);
            let mut dev: Vec<f64> = sorted.iter().map(|x| (x - sorted[n / 2]).abs()).collect();
            dev.sort_by(f64::total_cmp);
            assert_eq!(m.to_bits(), sorted[n / 2].to_bits());
            assert_eq!(s.to_bits(), (1.25 * 1.4826 * dev[n / 2] / (n as f64).sqrt()).to_bits(), "n {n}");
        }
    }

    #[test]
    fn the_oval_from_the_azimuth_terms_is_the_oval_at_the_angle() {
        // 100k points over every quadrant, 1 µm to 1 km from the origin, the axes and the origin: the oval from
        // cos 2θ and sin 2θ without the angle is within 1e-12 of the oval's size of the one at atan2's angle.
        let fit =
            LipFit { centre: Vector3::zeros(), radii: [0.1, 0.09], radii_sigma: [0.0; 2], oval: [0.0007, -0.0004] };
        let mut state = 7u64;
        let mut next = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let mut pts: Vec<(f64, f64)> = (0..100_000)
            .map(|_| (next() * 10f64.powf(4.5 * next() - 1.5), next() * 10f64.powf(4.5 * next() - 1.5)))
            .collect();
        pts.extend([(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0), (0.0, 0.0)]);
        for (x, y) in pts {
            let [c1, s1, c2, s2] = azimuth_terms(x, y);
            let a = y.atan2(x);
            assert!((c1 - a.cos()).abs() < 1e-12 && (s1 - a.sin()).abs() < 1e-12, "({x}, {y})");
            let (want, got) = (fit.oval_at(a), fit.oval[0] * c2 + fit.oval[1] * s2);
            assert!((want - got).abs() <= 1e-12 * 0.0008, "({x}, {y}): {want} vs {got}");
        }
    }
}
