//! Local geometry: normals (PCA, oriented toward the viewpoint) and signed principal curvatures in 1/m with the
//! principal direction of k1, by a quadric height-field fit in each point's tangent frame.
//!
//! Sign convention: k > 0 where the surface bends away from its oriented normal (convex as seen from the normal's
//! side), k < 0 where it bends toward it. Seen from the camera, the outside of a nozzle is convex and the inside of
//! the bell concave, matching the object-curvature sign of [`crate::score`].
//!
//! Two neighbourhood searches: a kd-tree (kiddo) for any cloud, and an image window for organized clouds. Both cap
//! the support at about [`GeometryParams::max_support`] points spread evenly over the patch (default 200): at D435
//! density a 20 mm patch holds ~1000 points, and past a couple of hundred the patch *size*, not the count, sets the
//! curvature error (σ = 1 mm, r = 20 mm on a 40 mm bore: 10 % median error at 96 points, 3.6 % at 200, 3.8 % at 400).

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Matrix3, Matrix6, SymmetricEigen, Vector3, Vector6};
use rayon::prelude::*;

use crate::cloud::{PointCloud, filter, is_finite};

/// How the neighbourhood of a point is chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Neighbourhood {
    /// All points within this radius (m).
    Radius(f32),
    /// The k nearest points.
    Knn(usize),
}

/// Parameters of the local-geometry estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeometryParams {
    /// Neighbourhood.
    pub neighbourhood: Neighbourhood,
    /// Fewer neighbours than this: no estimate (NaN) for that point.
    pub min_neighbours: usize,
    /// Most support points per fit (radius mode): the support cloud is voxel-thinned to about this many per patch.
    pub max_support: usize,
}

impl Default for GeometryParams {
    fn default() -> Self {
        Self { neighbourhood: Neighbourhood::Radius(0.02), min_neighbours: 10, max_support: 200 }
    }
}

/// Per-point local geometry; NaN where no estimate could be made.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LocalGeometry {
    /// Unit normals oriented toward the viewpoint.
    pub normals: Vec<[f32; 3]>,
    /// Larger principal curvature k1 (1/m, signed).
    pub k1: Vec<f32>,
    /// Smaller principal curvature k2 (1/m, signed), k2 ≤ k1.
    pub k2: Vec<f32>,
    /// Unit principal direction of k1.
    pub d1: Vec<[f32; 3]>,
    /// Fit quality in [0, 1]: 1 − rms residual / patch radius, times min(1, neighbours / 30); 0 for no estimate.
    pub quality: Vec<f32>,
    /// Neighbours used per point.
    pub neighbours: Vec<u32>,
}

/// One point's estimate.
#[derive(Debug, Clone, Copy)]
struct Estimate {
    n: [f32; 3],
    k1: f32,
    k2: f32,
    d1: [f32; 3],
    quality: f32,
    count: u32,
}

const NONE: Estimate =
    Estimate { n: [f32::NAN; 3], k1: f32::NAN, k2: f32::NAN, d1: [f32::NAN; 3], quality: 0.0, count: 0 };

/// Fits a normal and a quadric at `p` from `nbrs` (including or excluding p), normal oriented toward `view`.
fn fit(p: &[f32; 3], nbrs: &[[f32; 3]], view: &[f32; 3], min_n: usize) -> Estimate {
    if nbrs.len() < min_n.max(6) {
        return Estimate { count: nbrs.len() as u32, ..NONE };
    }
    let p64 = Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64);
    // PCA about the centroid.
    let mut c = Vector3::zeros();
    for q in nbrs {
        c += Vector3::new(q[0] as f64, q[1] as f64, q[2] as f64);
    }
    c /= nbrs.len() as f64;
    let mut cov = Matrix3::zeros();
    for q in nbrs {
        let d = Vector3::new(q[0] as f64, q[1] as f64, q[2] as f64) - c;
        cov += d * d.transpose();
    }
    let se = SymmetricEigen::new(cov);
    let i_min = (0..3).min_by(|&a, &b| se.eigenvalues[a].total_cmp(&se.eigenvalues[b])).unwrap_or(0);
    let mut n = se.eigenvectors.column(i_min).into_owned();
    let to_view = Vector3::new(view[0] as f64, view[1] as f64, view[2] as f64) - p64;
    if n.dot(&to_view) < 0.0 {
        n = -n;
    }
    // Tangent frame (u, v, n) at p; fit h = a x² + b xy + c y² + d x + e y + f.
    let u = if n.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
    let u = (u - n * n.dot(&u)).normalize();
    let v = n.cross(&u);
    let mut ata = Matrix6::zeros();
    let mut atb = Vector6::zeros();
    let mut rmax2: f64 = 0.0;
    for q in nbrs {
        let d = Vector3::new(q[0] as f64, q[1] as f64, q[2] as f64) - p64;
        let (x, y, h) = (d.dot(&u), d.dot(&v), d.dot(&n));
        rmax2 = rmax2.max(x * x + y * y);
        let row = Vector6::new(x * x, x * y, y * y, x, y, 1.0);
        ata += row * row.transpose();
        atb += row * h;
    }
    // Scale columns for conditioning: x ~ r.
    let r = rmax2.sqrt().max(1e-9);
    let s = Vector6::new(1.0 / (r * r), 1.0 / (r * r), 1.0 / (r * r), 1.0 / r, 1.0 / r, 1.0);
    let scaled = Matrix6::from_fn(|i, j| ata[(i, j)] * s[i] * s[j]);
    let Some(chol) = scaled.cholesky() else { return Estimate { count: nbrs.len() as u32, ..NONE } };
    let sol = chol.solve(&atb.component_mul(&s)).component_mul(&s);
    let (a, b, cc, dx, dy, f0) = (sol[0], sol[1], sol[2], sol[3], sol[4], sol[5]);
    // Fundamental forms of the graph h(x, y) at the origin.
    let g = (1.0 + dx * dx + dy * dy).sqrt();
    let first = nalgebra::Matrix2::new(1.0 + dx * dx, dx * dy, dx * dy, 1.0 + dy * dy);
    let second = nalgebra::Matrix2::new(2.0 * a, b, b, 2.0 * cc) / g;
    let Some(first_inv) = first.try_inverse() else { return Estimate { count: nbrs.len() as u32, ..NONE } };
    let w = first_inv * second;
    // Eigenvalues of the (non-symmetric, but similar to symmetric) shape operator.
    let tr = w.trace();
    let det = w.determinant();
    let disc = (0.25 * tr * tr - det).max(0.0).sqrt();
    let (e_hi, e_lo) = (0.5 * tr + disc, 0.5 * tr - disc);
    // k = −eig: the surface bending away from n (h decreasing) is convex, positive.
    let (k1, k2) = (-e_lo, -e_hi);
    // Direction of k1: eigenvector of w for eigenvalue e_lo, in (x, y), then to 3-D on the tangent plane.
    let dir2 = {
        let (w00, w01, w10, w11) = (w[(0, 0)], w[(0, 1)], w[(1, 0)], w[(1, 1)]);
        let cand1 = nalgebra::Vector2::new(w01, e_lo - w00);
        let cand2 = nalgebra::Vector2::new(e_lo - w11, w10);
        let c = if cand1.norm() >= cand2.norm() { cand1 } else { cand2 };
        if c.norm() > 1e-12 { c.normalize() } else { nalgebra::Vector2::new(1.0, 0.0) }
    };
    let d3 = (u * dir2.x + v * dir2.y + n * (dx * dir2.x + dy * dir2.y)).normalize();
    // Residual RMS of the fit.
    let mut ss = 0.0;
    for q in nbrs {
        let d = Vector3::new(q[0] as f64, q[1] as f64, q[2] as f64) - p64;
        let (x, y, h) = (d.dot(&u), d.dot(&v), d.dot(&n));
        let m = a * x * x + b * x * y + cc * y * y + dx * x + dy * y + f0;
        ss += (h - m).powi(2);
    }
    let rms = (ss / nbrs.len() as f64).sqrt();
    let quality = ((1.0 - rms / r).clamp(0.0, 1.0) * (nbrs.len() as f64 / 30.0).min(1.0)) as f32;
    // Normal of the fitted surface at p (tilted by the fit's gradient).
    let nf = (n - u * dx - v * dy).normalize();
    Estimate {
        n: [nf.x as f32, nf.y as f32, nf.z as f32],
        k1: k1 as f32,
        k2: k2 as f32,
        d1: [d3.x as f32, d3.y as f32, d3.z as f32],
        quality,
        count: nbrs.len() as u32,
    }
}

fn collect(est: Vec<Estimate>) -> LocalGeometry {
    LocalGeometry {
        normals: est.iter().map(|e| e.n).collect(),
        k1: est.iter().map(|e| e.k1).collect(),
        k2: est.iter().map(|e| e.k2).collect(),
        d1: est.iter().map(|e| e.d1).collect(),
        quality: est.iter().map(|e| e.quality).collect(),
        neighbours: est.iter().map(|e| e.count).collect(),
    }
}

/// Local geometry of every point of `cloud` (kd-tree search; any cloud). Invalid points get NaN.
pub fn estimate(cloud: &PointCloud, params: &GeometryParams) -> LocalGeometry {
    // The support: valid points, voxel-thinned in radius mode so a patch holds about max_support points.
    let mut support = cloud.clone();
    support.normals = None;
    support.colors = None;
    filter::remove_invalid(&mut support);
    if let Neighbourhood::Radius(r) = params.neighbourhood {
        // A disc of radius r holds ~π r² / s² points on a voxel grid of pitch s.
        let s = r * (std::f32::consts::PI / params.max_support.max(8) as f32).sqrt();
        let density_pitch = median_spacing(&support.positions);
        if s > 1.5 * density_pitch {
            filter::voxel_grid(&mut support, s);
        }
    }
    if support.is_empty() {
        return collect(vec![NONE; cloud.len()]);
    }
    let tree: ImmutableKdTree<f32, 3> = ImmutableKdTree::new_from_slice(&support.positions);
    let view = cloud.viewpoint;
    let est = cloud
        .positions
        .par_iter()
        .map_init(Vec::new, |buf: &mut Vec<[f32; 3]>, p| {
            if !is_finite(p) {
                return NONE;
            }
            buf.clear();
            match params.neighbourhood {
                Neighbourhood::Radius(r) => {
                    for nb in tree.within_unsorted::<SquaredEuclidean>(p, r * r) {
                        buf.push(support.positions[nb.item as usize]);
                    }
                }
                Neighbourhood::Knn(k) => {
                    let k = std::num::NonZero::new(k.max(1)).expect("k ≥ 1");
                    for nb in tree.nearest_n::<SquaredEuclidean>(p, k) {
                        buf.push(support.positions[nb.item as usize]);
                    }
                }
            }
            fit(p, buf, &view, params.min_neighbours)
        })
        .collect();
    collect(est)
}

/// The organized fast path: neighbours from an image window around each pixel (no tree), sampled on a grid of
/// at most `max_support` pixels spread over the window that a `radius` patch covers at that depth. Needs intrinsics
/// (or falls back to [`estimate`] when the cloud is not organized or has no intrinsics).
pub fn estimate_organized(cloud: &PointCloud, params: &GeometryParams) -> LocalGeometry {
    let (Some((w, h)), Some(intr), Neighbourhood::Radius(r)) =
        (cloud.organized, cloud.intrinsics, params.neighbourhood)
    else {
        return estimate(cloud, params);
    };
    let side = (params.max_support as f64).sqrt().floor().max(3.0) as i64;
    let view = cloud.viewpoint;
    let pos = &cloud.positions;
    let est = (0..w * h)
        .into_par_iter()
        .map_init(Vec::new, |buf: &mut Vec<[f32; 3]>, idx| {
            let p = &pos[idx];
            if !is_finite(p) || p[2] <= 0.0 {
                return NONE;
            }
            let (u0, v0) = ((idx % w) as i64, (idx / w) as i64);
            let rad_px = (r as f64 * intr.fx / p[2] as f64).max(1.0);
            let step = ((2.0 * rad_px / side as f64).floor() as i64).max(1);
            let half = (rad_px as i64 / step) * step;
            buf.clear();
            let r2 = r * r;
            let mut dv = -half;
            while dv <= half {
                let v = v0 + dv;
                if v >= 0 && v < h as i64 {
                    let mut du = -half;
                    while du <= half {
                        let u = u0 + du;
                        if u >= 0 && u < w as i64 {
                            let q = pos[v as usize * w + u as usize];
                            if is_finite(&q) {
                                let d2 = (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) + (q[2] - p[2]).powi(2);
                                if d2 <= r2 {
                                    buf.push(q);
                                }
                            }
                        }
                        du += step;
                    }
                }
                dv += step;
            }
            fit(p, buf, &view, params.min_neighbours)
        })
        .collect();
    collect(est)
}

/// Median nearest-neighbour spacing of a sample of the points (m); 0 for fewer than two points.
pub fn median_spacing(points: &[[f32; 3]]) -> f32 {
    if points.len() < 2 {
        return 0.0;
    }
    let tree: ImmutableKdTree<f32, 3> = ImmutableKdTree::new_from_slice(points);
    let step = (points.len() / 512).max(1);
    let two = std::num::NonZero::new(2).expect("2 > 0");
    let mut d: Vec<f32> = points
        .iter()
        .step_by(step)
        .map(|p| tree.nearest_n::<SquaredEuclidean>(p, two).get(1).map(|n| n.distance.sqrt()).unwrap_or(0.0))
        .collect();
    d.sort_by(f32::total_cmp);
    d[d.len() / 2]
}
