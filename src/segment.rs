//! Rim segmentation: the nozzle's exit rim as a 3-D circle fitted by seeded RANSAC and refined by least squares, to
//! the depth-edge (occluding boundary) points of the frame.
//!
//! The rim's outer edge is a depth edge almost everywhere around the exit (against the background, the case or the
//! bell's own far wall), and so is its inner edge on the near side. Points on the near side of a depth jump are
//! taken as candidates. An unorganized cloud is first re-projected through its intrinsics, or through nominal D435
//! ones, so that both kinds of input go the same way. The radius prior comes from the target model. Not done: a
//! wall-cone surface fit (the exit half-angle is measured instead), a measured wall thickness (a 2 mm wall is below
//! the D435's resolution), and curvature-based candidates.

use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use std::borrow::Cow;

use crate::cloud::{Intrinsics, PointCloud, is_finite};
use crate::geometry::tangent_basis;
use crate::synth::SensorModel;

/// What the segmentation may assume.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RimPrior {
    /// Inner radius of the rim at the exit (m).
    pub inner_radius: f64,
    /// Wall thickness (m).
    pub wall_thickness: f64,
    /// Accepted radius range as a factor of the prior.
    pub radius_tolerance: f64,
}

/// The fitted rim (camera frame, metres).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Rim {
    /// Centre of the exit plane.
    pub center: [f64; 3],
    /// Unit axis out of the exit.
    pub axis: [f64; 3],
    /// Inner radius at the exit (m): the fitted edge radius less half the wall.
    pub radius: f64,
    /// Wall thickness used (m, from the target model).
    pub wall_thickness: f64,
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
    /// Which 10° bins of azimuth (from the x of [`crate::grasp::rim_frame`]) hold inliers: the observed arc.
    #[serde(skip)]
    pub arc_bins: [bool; 36],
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
            inliers: 0,
            arc_coverage_deg: 360.0,
            fit_rms: 0.0,
            exit_half_angle_deg: None,
            quality: RimQuality::Good,
            arc_bins: [true; 36],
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
    /// A circular edge with no bell surface behind it.
    #[error("a circular edge of the expected radius, but only {0} points of a bell behind it")]
    NoBell(usize),
    /// The best circle covers too short an arc.
    #[error("the best circle covers only {0:.0}° of arc (60° needed)")]
    ArcTooShort(f64),
    /// The fit is too poor.
    #[error("the best circle fits with {0:.1} mm RMS (3 mm + 1.5 σ of the depth noise allowed)")]
    FitTooPoor(f64),
}

/// Fewest RANSAC hypotheses.
pub const RANSAC_MIN: usize = 400;
/// Most RANSAC hypotheses.
pub const RANSAC_MAX: usize = 3000;

/// Edge points each RANSAC hypothesis is scored on.
pub const PROBE_POINTS: usize = 1500;

/// Points of the inner wall needed inside the circle, behind the exit plane, to accept a rim.
pub const BELL_EVIDENCE_MIN: usize = 200;

/// Nominal D435 intrinsics for re-projecting an unorganized cloud: 848×480, 90° horizontal field of view.
fn nominal_intrinsics() -> Intrinsics {
    crate::synth::d435_intrinsics(848, 480)
}

/// Focal length (px) of the nominal D435 depth stream (848×480), for the noise model.
const NOMINAL_FX: f64 = 424.0;

/// An organized view of the cloud: the cloud itself when organized, else a z-buffer re-projection.
fn organized(cloud: &PointCloud) -> (Cow<'_, [[f32; 3]]>, usize, usize) {
    if let Some((w, h)) = cloud.organized {
        return (Cow::Borrowed(&cloud.positions), w, h);
    }
    let i = cloud.intrinsics.unwrap_or_else(nominal_intrinsics);
    let (w, h) = (i.width.max(1), i.height.max(1));
    let mut img = vec![[f32::NAN; 3]; w * h];
    for p in &cloud.positions {
        if !is_finite(p) || p[2] <= 0.0 {
            continue;
        }
        let u = (i.fx * p[0] as f64 / p[2] as f64 + i.cx).round();
        let v = (i.fy * p[1] as f64 / p[2] as f64 + i.cy).round();
        if u < 0.0 || v < 0.0 || u >= w as f64 || v >= h as f64 {
            continue;
        }
        let k = v as usize * w + u as usize;
        if !is_finite(&img[k]) || img[k][2] > p[2] {
            img[k] = *p;
        }
    }
    (Cow::Owned(img), w, h)
}

/// Near-side points of depth edges: a neighbour 2 px away is missing (with the one between), or farther by more
/// than 3 % of the depth and 5 σ of the D435 noise there.
pub fn edge_points(cloud: &PointCloud) -> Vec<Vector3<f64>> {
    let (img, w, h) = organized(cloud);
    let mut out = Vec::new();
    let jump = 0.03f32;
    let sensor = SensorModel::default();
    for v in 2..h.saturating_sub(2) {
        for u in 2..w.saturating_sub(2) {
            let p = img[v * w + u];
            if !is_finite(&p) {
                continue;
            }
            let mut edge = false;
            'n: for (du, dv) in [(-2i64, 0i64), (2, 0), (0, -2), (0, 2)] {
                let q = img[(v as i64 + dv) as usize * w + (u as i64 + du) as usize];
                // A missing neighbour counts as an edge only for a real gap (a drop-out is one pixel).
                let q1 = img[(v as i64 + dv / 2) as usize * w + (u as i64 + du / 2) as usize];
                // The jump must stand out of the D435 noise at this depth (5 σ).
                let sigma = sensor.depth_sigma(p[2] as f64, NOMINAL_FX) as f32;
                if (!is_finite(&q) && !is_finite(&q1))
                    || (is_finite(&q) && q[2] - p[2] > (jump * p[2]).max(5.0 * sigma))
                {
                    edge = true;
                    break 'n;
                }
            }
            if edge {
                out.push(Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64));
            }
        }
    }
    out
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
fn circle_distance(p: &Vector3<f64>, c: &Vector3<f64>, n: &Vector3<f64>, r: f64) -> f64 {
    let d = p - c;
    let h = d.dot(n);
    let radial = (d - n * h).norm();
    ((radial - r).powi(2) + h * h).sqrt()
}

/// Finds the rim. `seed` makes RANSAC deterministic.
pub fn find_rim(cloud: &PointCloud, prior: &RimPrior, seed: u64) -> Result<Rim, NoRim> {
    let valid = cloud.valid_count();
    if valid < 200 {
        return Err(NoRim::TooFewPoints(valid));
    }
    let pts = edge_points(cloud);
    let r_lo = prior.inner_radius * (1.0 - prior.radius_tolerance);
    let r_hi = (prior.inner_radius + prior.wall_thickness) * (1.0 + prior.radius_tolerance);
    let no_edge = || NoRim::NoCircularEdge {
        expected_mm: prior.inner_radius * 1e3,
        tol_pct: prior.radius_tolerance * 100.0,
        candidates: pts.len(),
    };
    if pts.len() < 20 {
        return Err(no_edge());
    }
    // Inlier band: a few mm, growing with depth as the D435 noise does.
    let band = |p: &Vector3<f64>| 0.002 + 0.004 * p.z * p.z;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut best: Option<(usize, Vector3<f64>, Vector3<f64>, f64)> = None;
    let tree: kiddo::ImmutableKdTree<f64, 3> =
        kiddo::ImmutableKdTree::new_from_slice(&pts.iter().map(|p| [p.x, p.y, p.z]).collect::<Vec<_>>());
    // Hypotheses are scored on at most PROBE_POINTS edge points spread evenly through the list (the refinement
    // below uses them all): the count ratios between hypotheses are what matters.
    let stride = pts.len().div_ceil(PROBE_POINTS).max(1);
    let probe: Vec<Vector3<f64>> = pts.iter().step_by(stride).copied().collect();
    // Adaptive stop (p = 0.999 of having drawn one all-inlier triple at the best inlier ratio so far), at least
    // RANSAC_MIN and at most RANSAC_MAX hypotheses.
    let mut needed = RANSAC_MAX;
    let mut it = 0;
    while it < needed {
        it += 1;
        // Local sampling: the second and third points within a rim diameter of the first.
        let a = pts[rng.random_range(0..pts.len())];
        let near = tree.within_unsorted::<kiddo::SquaredEuclidean>(&[a.x, a.y, a.z], (2.0 * r_hi).powi(2));
        if near.len() < 3 {
            continue;
        }
        let b = pts[near[rng.random_range(0..near.len())].item as usize];
        let c = pts[near[rng.random_range(0..near.len())].item as usize];
        let Some((centre, n, r)) = circle3(&a, &b, &c) else { continue };
        if r < r_lo || r > r_hi || (b - a).norm() < 0.3 * r || (c - a).norm() < 0.3 * r || (c - b).norm() < 0.3 * r {
            continue;
        }
        let count = probe.iter().filter(|p| circle_distance(p, &centre, &n, r) < band(p)).count();
        if best.is_none_or(|b| count > b.0) {
            best = Some((count, centre, n, r));
            let w = (count as f64 / probe.len() as f64).min(0.999);
            let n_req = ((1.0 - 0.999f64).ln() / (1.0 - w.powi(3)).ln()).ceil();
            needed = (n_req as usize).clamp(RANSAC_MIN, RANSAC_MAX);
        }
    }
    let Some((_, mut centre, mut n, mut r)) = best else { return Err(no_edge()) };
    // Refine: plane by PCA of the inliers, then the circle in that plane by algebraic least squares; repeat.
    let mut inliers: Vec<Vector3<f64>> = Vec::new();
    for _ in 0..5 {
        inliers = pts.iter().copied().filter(|p| circle_distance(p, &centre, &n, r) < band(p)).collect();
        if inliers.len() < 10 {
            return Err(no_edge());
        }
        let m = inliers.iter().sum::<Vector3<f64>>() / inliers.len() as f64;
        let cov = inliers.iter().fold(Matrix3::zeros(), |acc, p| acc + (p - m) * (p - m).transpose());
        let se = SymmetricEigen::new(cov);
        let k = (0..3).min_by(|&i, &j| se.eigenvalues[i].total_cmp(&se.eigenvalues[j])).unwrap_or(0);
        let nn = se.eigenvectors.column(k).into_owned();
        n = if nn.dot(&n) < 0.0 { -nn } else { nn };
        let (u, v) = tangent_basis(&n);
        // Kåsa fit: x² + y² + D x + E y + F = 0.
        let mut ata = nalgebra::Matrix3::zeros();
        let mut atb = Vector3::zeros();
        for p in &inliers {
            let d = p - m;
            let (x, y) = (d.dot(&u), d.dot(&v));
            let row = Vector3::new(x, y, 1.0);
            ata += row * row.transpose();
            atb += row * -(x * x + y * y);
        }
        let Some(sol) = ata.cholesky().map(|c| c.solve(&atb)) else { return Err(no_edge()) };
        let (cx, cy) = (-sol.x / 2.0, -sol.y / 2.0);
        r = (cx * cx + cy * cy - sol.z).max(0.0).sqrt();
        centre = m + u * cx + v * cy;
    }
    // Axis out of the exit: the bell's inner wall lies behind the exit plane. Points of the cloud inside the circle
    // (radially) and near the plane tell which side is "behind".
    let (mut ahead, mut behind) = (0usize, 0usize);
    for p in cloud.positions.iter().filter(|p| is_finite(p)) {
        let d = Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64) - centre;
        let h = d.dot(&n);
        let radial = (d - n * h).norm();
        if radial < 0.8 * r && h.abs() < 1.5 * r && h.abs() > 0.005 {
            if h > 0.0 {
                ahead += 1;
            } else {
                behind += 1;
            }
        }
    }
    if ahead > behind {
        n = -n;
    }
    // A rim has its bell behind it: a circular edge around an empty hole (or a disc) is not a nozzle exit.
    if ahead.max(behind) < BELL_EVIDENCE_MIN {
        return Err(NoRim::NoBell(ahead.max(behind)));
    }
    // Arc coverage in 10° bins.
    let (u, v) = tangent_basis(&n);
    let mut bins = [false; 36];
    for p in &inliers {
        let d = p - centre;
        let ang = d.dot(&v).atan2(d.dot(&u)).to_degrees().rem_euclid(360.0);
        bins[(ang / 10.0) as usize % 36] = true;
    }
    let arc = bins.iter().filter(|b| **b).count() as f64 * 10.0;
    let rms =
        (inliers.iter().map(|p| circle_distance(p, &centre, &n, r).powi(2)).sum::<f64>() / inliers.len() as f64).sqrt();
    if arc < 60.0 {
        return Err(NoRim::ArcTooShort(arc));
    }
    // Allowed RMS: 3 mm plus 1.5 σ of the D435 depth noise at the rim's depth.
    let sigma = SensorModel::default().depth_sigma(centre.z, NOMINAL_FX);
    if rms > 0.003 + 1.5 * sigma {
        return Err(NoRim::FitTooPoor(rms * 1e3));
    }
    let exit_half_angle_deg = measure_half_angle(cloud, &centre, &n, r - prior.wall_thickness / 2.0);
    let quality = if arc >= 180.0 && rms <= 0.0015 + sigma {
        RimQuality::Good
    } else if arc >= 90.0 {
        RimQuality::Fair
    } else {
        RimQuality::Poor
    };
    Ok(Rim {
        center: centre.into(),
        axis: n.into(),
        // The edge lies between the inner and outer edge of the rim annulus: take its middle.
        radius: r - prior.wall_thickness / 2.0,
        wall_thickness: prior.wall_thickness,
        inliers: inliers.len(),
        arc_coverage_deg: arc,
        fit_rms: rms,
        exit_half_angle_deg,
        quality,
        arc_bins: bins,
    })
}

/// The inner wall's half-angle at the exit: a least-squares fit of the radial distance ρ = a − b·d − c·d² to the
/// points 5 mm to 0.3 r_e behind the exit plane and inside the rim, the slope at d = 0 giving atan(b).
fn measure_half_angle(cloud: &PointCloud, centre: &Vector3<f64>, axis: &Vector3<f64>, r_inner: f64) -> Option<f64> {
    let mut ata = Matrix3::zeros();
    let mut atb = Vector3::zeros();
    let mut pts = Vec::new();
    for p in cloud.positions.iter().filter(|p| is_finite(p)) {
        let d = Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64) - centre;
        let depth = -d.dot(axis);
        if !(0.005..=0.3 * r_inner).contains(&depth) {
            continue;
        }
        let rho = (d + axis * depth).norm();
        if rho > 0.6 * r_inner && rho < r_inner + 0.002 {
            pts.push((depth, rho));
        }
    }
    if pts.len() < 50 {
        return None;
    }
    // Two passes: fit, then refit without points farther than 2.5 RMS (the outer face of the far wall, noise).
    let mut keep = vec![true; pts.len()];
    let mut sol = Vector3::zeros();
    for pass in 0..2 {
        ata.fill(0.0);
        atb.fill(0.0);
        for (&(d, rho), _) in pts.iter().zip(&keep).filter(|(_, k)| **k) {
            let row = Vector3::new(1.0, -d, -d * d);
            ata += row * row.transpose();
            atb += row * rho;
        }
        sol = ata.cholesky()?.solve(&atb);
        if pass == 0 {
            let res: Vec<f64> = pts.iter().map(|&(d, rho)| rho - (sol.x - sol.y * d - sol.z * d * d)).collect();
            let rms = (res.iter().map(|e| e * e).sum::<f64>() / res.len() as f64).sqrt();
            for (k, e) in keep.iter_mut().zip(&res) {
                *k = e.abs() <= 2.5 * rms;
            }
        }
    }
    let a = sol.y.atan().to_degrees();
    (a.is_finite() && a > -5.0 && a < 60.0).then_some(a)
}
