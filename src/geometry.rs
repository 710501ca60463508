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
    /// 1-σ uncertainty of the principal curvatures (1/m): the noise term 8·rms/(R²·√n) for n points with residual
    /// rms over a patch of radius R (the variance of a quadratic coefficient of a least-squares fit over a uniform
    /// disk, whose x² has variance R⁴/16, doubled for the curvature), and in quadrature the quadric's truncation,
    /// |k|·(k·R)²/4 for the larger |k| (a circle of curvature k departs from its parabola by k³x⁴/8 over the
    /// patch); NaN for no estimate.
    pub curvature_sigma: Vec<f32>,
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
    k_sigma: f32,
}

const NONE: Estimate = Estimate {
    n: [f32::NAN; 3],
    k1: f32::NAN,
    k2: f32::NAN,
    d1: [f32::NAN; 3],
    quality: 0.0,
    count: 0,
    k_sigma: f32::NAN,
};

/// An orthonormal pair (u, v) with u × v = n, for a unit normal `n`.
pub fn tangent_basis(n: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let u = if n.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
    let u = (u - n * n.dot(&u)).normalize();
    (u, n.cross(&u))
}

/// A quadric height field h = a x² + b xy + c y² + d x + e y + f fitted in the tangent frame (u, v, n) at `origin`.
#[derive(Debug, Clone, Copy)]
struct Quadric {
    origin: Vector3<f64>,
    u: Vector3<f64>,
    v: Vector3<f64>,
    n: Vector3<f64>,
    coef: [f64; 6],
    quality: f32,
    count: u32,
    k_sigma: f32,
    extent: f64,
}

impl Quadric {
    /// Normal, principal curvatures and direction of the fitted surface at the point above/below `q`.
    fn at(&self, q: &[f32; 3]) -> Estimate {
        let d = Vector3::new(q[0] as f64, q[1] as f64, q[2] as f64) - self.origin;
        let (x, y) = (d.dot(&self.u), d.dot(&self.v));
        let [a, b, c, dx0, dy0, _] = self.coef;
        let (hx, hy) = (2.0 * a * x + b * y + dx0, b * x + 2.0 * c * y + dy0);
        let g = (1.0 + hx * hx + hy * hy).sqrt();
        let first = nalgebra::Matrix2::new(1.0 + hx * hx, hx * hy, hx * hy, 1.0 + hy * hy);
        let second = nalgebra::Matrix2::new(2.0 * a, b, b, 2.0 * c) / g;
        let Some(first_inv) = first.try_inverse() else { return Estimate { count: self.count, ..NONE } };
        let w = first_inv * second;
        // Eigenvalues of the shape operator (similar to a symmetric matrix, so real).
        let (tr, det) = (w.trace(), w.determinant());
        let disc = (0.25 * tr * tr - det).max(0.0).sqrt();
        let (e_hi, e_lo) = (0.5 * tr + disc, 0.5 * tr - disc);
        // k = −eig: the surface bending away from n (h decreasing) is convex, positive.
        let (k1, k2) = (-e_lo, -e_hi);
        let (w00, w01, w10, w11) = (w[(0, 0)], w[(0, 1)], w[(1, 0)], w[(1, 1)]);
        let c1 = nalgebra::Vector2::new(w01, e_lo - w00);
        let c2 = nalgebra::Vector2::new(e_lo - w11, w10);
        let dir = if c1.norm() >= c2.norm() { c1 } else { c2 };
        let dir = if dir.norm() > 1e-12 { dir.normalize() } else { nalgebra::Vector2::new(1.0, 0.0) };
        let d3 = (self.u * dir.x + self.v * dir.y + self.n * (hx * dir.x + hy * dir.y)).normalize();
        let nf = (self.n - self.u * hx - self.v * hy) / g;
        let k_max = k1.abs().max(k2.abs());
        let truncation = k_max * (k_max * self.extent).powi(2) / 4.0;
        Estimate {
            n: [nf.x as f32, nf.y as f32, nf.z as f32],
            k1: k1 as f32,
            k2: k2 as f32,
            d1: [d3.x as f32, d3.y as f32, d3.z as f32],
            quality: self.quality,
            count: self.count,
            k_sigma: (self.k_sigma as f64).hypot(truncation) as f32,
        }
    }
}

/// Fits a normal (PCA) and a quadric at `p` from `nbrs`, the normal oriented toward `view`.
fn fit_quadric(p: &[f32; 3], nbrs: &[[f32; 3]], view: &[f32; 3], min_n: usize) -> Option<Quadric> {
    if nbrs.len() < min_n.max(6) {
        return None;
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
    let (u, v) = tangent_basis(&n);
    // Normal equations of the least-squares fit, with Σh² for the residual (one pass).
    let mut ata = Matrix6::zeros();
    let mut atb = Vector6::zeros();
    let mut hh = 0.0;
    let mut rmax2: f64 = 0.0;
    for q in nbrs {
        let d = Vector3::new(q[0] as f64, q[1] as f64, q[2] as f64) - p64;
        let (x, y, h) = (d.dot(&u), d.dot(&v), d.dot(&n));
        rmax2 = rmax2.max(x * x + y * y);
        let row = Vector6::new(x * x, x * y, y * y, x, y, 1.0);
        ata.syger(1.0, &row, &row, 1.0);
        atb += row * h;
        hh += h * h;
    }
    ata.fill_upper_triangle_with_lower_triangle();
    // Scale columns for conditioning (x ~ r).
    let r = rmax2.sqrt().max(1e-9);
    let s = Vector6::new(1.0 / (r * r), 1.0 / (r * r), 1.0 / (r * r), 1.0 / r, 1.0 / r, 1.0);
    let scaled = Matrix6::from_fn(|i, j| ata[(i, j)] * s[i] * s[j]);
    let chol = scaled.cholesky()?;
    let sol = chol.solve(&atb.component_mul(&s)).component_mul(&s);
    // RSS = Σh² − 2 solᵀ Aᵀb + solᵀ AᵀA sol.
    let rss = (hh - 2.0 * sol.dot(&atb) + sol.dot(&(ata * sol))).max(0.0);
    let rms = (rss / nbrs.len() as f64).sqrt();
    let quality = ((1.0 - rms / r).clamp(0.0, 1.0) * (nbrs.len() as f64 / 30.0).min(1.0)) as f32;
    Some(Quadric {
        origin: p64,
        u,
        v,
        n,
        coef: [sol[0], sol[1], sol[2], sol[3], sol[4], sol[5]],
        quality,
        count: nbrs.len() as u32,
        k_sigma: (8.0 * rms / (r * r * (nbrs.len() as f64).sqrt())) as f32,
        extent: r,
    })
}

fn collect(est: Vec<Estimate>) -> LocalGeometry {
    LocalGeometry {
        normals: est.iter().map(|e| e.n).collect(),
        k1: est.iter().map(|e| e.k1).collect(),
        k2: est.iter().map(|e| e.k2).collect(),
        d1: est.iter().map(|e| e.d1).collect(),
        quality: est.iter().map(|e| e.quality).collect(),
        neighbours: est.iter().map(|e| e.count).collect(),
        curvature_sigma: est.iter().map(|e| e.k_sigma).collect(),
    }
}

/// Seeds are spaced this fraction of the patch radius apart: the quadric fitted at a seed is evaluated at every
/// point within that spacing, so one fit serves (0.35 r / pitch)² points. On the analytic tests this moves the
/// median curvature error by < 0.3 % (of κ) against fitting at every point.
pub const SEED_SPACING: f32 = 0.35;

/// Seed spacing of the organized path, as a fraction of the patch radius: wider than [`SEED_SPACING`] because
/// the live camera needs the frame rate; each pixel evaluates its cell's quadric at its own position.
pub const ORGANIZED_SEED_SPACING: f32 = 0.7;

/// Local geometry of every point of `cloud` (kd-tree search; any cloud). Invalid points get NaN.
///
/// In radius mode the quadric is fitted at seed points (voxel centroids [`SEED_SPACING`] × r apart) and each point
/// takes the fitted surface's normal and curvatures at its own position from the nearest seed; k-NN mode fits at
/// every point.
pub fn estimate(cloud: &PointCloud, params: &GeometryParams) -> LocalGeometry {
    // The support: valid points, voxel-thinned in radius mode so a patch holds about max_support points.
    let mut support = PointCloud::from_positions(cloud.positions.iter().copied().filter(is_finite).collect());
    if support.is_empty() {
        return collect(vec![NONE; cloud.len()]);
    }
    // One tree over the valid points serves the spacing estimate, and the queries too when no thinning is needed.
    let mut tree: ImmutableKdTree<f32, 3> = ImmutableKdTree::new_from_slice(&support.positions);
    let pitch = spacing_with(&tree, &support.positions);
    if let Neighbourhood::Radius(r) = params.neighbourhood {
        // A disc of radius r holds ~π r² / s² points on a voxel grid of pitch s.
        let s = r * (std::f32::consts::PI / params.max_support.max(8) as f32).sqrt();
        if s > 1.5 * pitch {
            filter::voxel_grid(&mut support, s);
            tree = ImmutableKdTree::new_from_slice(&support.positions);
        }
    }
    let view = cloud.viewpoint;
    let gather = |p: &[f32; 3], buf: &mut Vec<[f32; 3]>| {
        buf.clear();
        match params.neighbourhood {
            Neighbourhood::Radius(r) => buf.extend(
                tree.within_unsorted::<SquaredEuclidean>(p, r * r).iter().map(|nb| support.positions[nb.item as usize]),
            ),
            Neighbourhood::Knn(k) => {
                let k = std::num::NonZero::new(k.max(1)).expect("k ≥ 1");
                buf.extend(
                    tree.nearest_n::<SquaredEuclidean>(p, k).iter().map(|nb| support.positions[nb.item as usize]),
                )
            }
        }
    };
    let direct = |p: &[f32; 3], buf: &mut Vec<[f32; 3]>| {
        gather(p, buf);
        fit_quadric(p, buf, &view, params.min_neighbours)
            .map(|q| q.at(p))
            .unwrap_or(Estimate { count: buf.len() as u32, ..NONE })
    };
    let Neighbourhood::Radius(r) = params.neighbourhood else {
        let est = cloud
            .positions
            .par_iter()
            .map_init(Vec::new, |buf, p| if is_finite(p) { direct(p, buf) } else { NONE })
            .collect();
        return collect(est);
    };
    // Seeds: voxel centroids of the valid points.
    let spacing = SEED_SPACING * r;
    let mut seeds = support.clone();
    if spacing > 1.5 * pitch.max(1e-9) {
        filter::voxel_grid(&mut seeds, spacing);
    }
    let fits: Vec<Option<Quadric>> = seeds
        .positions
        .par_iter()
        .map_init(Vec::new, |buf, p| {
            gather(p, buf);
            fit_quadric(p, buf, &view, params.min_neighbours)
        })
        .collect();
    let good: Vec<usize> = (0..fits.len()).filter(|&i| fits[i].is_some()).collect();
    if good.is_empty() {
        return collect(vec![NONE; cloud.len()]);
    }
    let seed_pos: Vec<[f32; 3]> = good.iter().map(|&i| seeds.positions[i]).collect();
    let seed_tree: ImmutableKdTree<f32, 3> = ImmutableKdTree::new_from_slice(&seed_pos);
    let est = cloud
        .positions
        .par_iter()
        .map_init(Vec::new, |buf, p| {
            if !is_finite(p) {
                return NONE;
            }
            let nn = seed_tree.nearest_one::<SquaredEuclidean>(p);
            if nn.distance <= spacing * spacing {
                fits[good[nn.item as usize]].as_ref().map(|q| q.at(p)).unwrap_or(NONE)
            } else {
                direct(p, buf)
            }
        })
        .collect();
    collect(est)
}

/// Local geometry at arbitrary `queries` (for example a model's contact points, which need not be cloud points)
/// from the `support` points within `radius` of each, the normal oriented toward `view`. NaN where fewer than
/// `min_neighbours` support points are near.
pub fn estimate_at(
    support: &[[f32; 3]],
    queries: &[[f32; 3]],
    radius: f32,
    view: [f32; 3],
    min_neighbours: usize,
) -> LocalGeometry {
    if support.is_empty() {
        return collect(vec![NONE; queries.len()]);
    }
    let tree: ImmutableKdTree<f32, 3> = ImmutableKdTree::new_from_slice(support);
    let mut buf = Vec::new();
    let est = queries
        .iter()
        .map(|q| {
            buf.clear();
            buf.extend(
                tree.within_unsorted::<SquaredEuclidean>(q, radius * radius).iter().map(|n| support[n.item as usize]),
            );
            fit_quadric(q, &buf, &view, min_neighbours)
                .map(|f| f.at(q))
                .unwrap_or(Estimate { count: buf.len() as u32, ..NONE })
        })
        .collect();
    collect(est)
}

/// The organized fast path: neighbours from an image window around each pixel (no tree), sampled on a grid of
/// at most `max_support` pixels spread over the window that a `radius` patch covers at that depth. Quadrics are
/// fitted on a pixel grid of seeds about [`SEED_SPACING`] × r apart and evaluated at every pixel of their cell.
/// Needs intrinsics; otherwise (or in k-NN mode) it is [`estimate`].
pub fn estimate_organized(cloud: &PointCloud, params: &GeometryParams) -> LocalGeometry {
    let (Some((w, h)), Some(intr), Neighbourhood::Radius(r)) =
        (cloud.organized, cloud.intrinsics, params.neighbourhood)
    else {
        return estimate(cloud, params);
    };
    let side = (params.max_support as f64).sqrt().floor().max(3.0) as i64;
    let view = cloud.viewpoint;
    let pos = &cloud.positions;
    let window_fit = |idx: usize, buf: &mut Vec<[f32; 3]>| -> Option<Quadric> {
        let p = &pos[idx];
        if !is_finite(p) || p[2] <= 0.0 {
            return None;
        }
        let (u0, v0) = ((idx % w) as i64, (idx / w) as i64);
        let rad_px = (r as f64 * intr.fx / p[2] as f64).max(1.0);
        let step = ((2.0 * rad_px / side as f64).floor() as i64).max(1);
        let half = (rad_px as i64 / step) * step;
        buf.clear();
        let r2 = r * r;
        for dv in (-half..=half).step_by(step as usize) {
            let v = v0 + dv;
            if v < 0 || v >= h as i64 {
                continue;
            }
            for du in (-half..=half).step_by(step as usize) {
                let u = u0 + du;
                if u < 0 || u >= w as i64 {
                    continue;
                }
                let q = pos[v as usize * w + u as usize];
                if is_finite(&q) && (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) + (q[2] - p[2]).powi(2) <= r2 {
                    buf.push(q);
                }
            }
        }
        fit_quadric(p, buf, &view, params.min_neighbours)
    };
    // Seed grid stride (px) from the median depth: seeds ~SEED_SPACING·r apart on the surface.
    let mut zs: Vec<f32> = pos.iter().step_by(97).filter(|p| is_finite(p)).map(|p| p[2]).collect();
    if zs.is_empty() {
        return collect(vec![NONE; cloud.len()]);
    }
    zs.sort_by(f32::total_cmp);
    let z_med = zs[zs.len() / 2] as f64;
    let stride = ((ORGANIZED_SEED_SPACING as f64 * r as f64 * intr.fx / z_med).floor() as usize).max(1);
    let (gw, gh) = (w.div_ceil(stride), h.div_ceil(stride));
    // The seed of a cell is its centre pixel.
    let seed_idx =
        |gx: usize, gy: usize| ((gy * stride + stride / 2).min(h - 1)) * w + (gx * stride + stride / 2).min(w - 1);
    let fits: Vec<Option<Quadric>> =
        (0..gw * gh).into_par_iter().map_init(Vec::new, |buf, g| window_fit(seed_idx(g % gw, g / gw), buf)).collect();
    let spacing2 = (ORGANIZED_SEED_SPACING * r).powi(2) * 4.0;
    let est = (0..w * h)
        .into_par_iter()
        .map_init(Vec::new, |buf, idx| {
            let p = &pos[idx];
            if !is_finite(p) {
                return NONE;
            }
            let (gx, gy) = ((idx % w) / stride, (idx / w) / stride);
            if let Some(q) = &fits[gy * gw + gx] {
                let o = q.origin;
                let d2 = (p[0] as f64 - o.x).powi(2) + (p[1] as f64 - o.y).powi(2) + (p[2] as f64 - o.z).powi(2);
                // Across a depth edge the cell's seed lies on another surface: fit this pixel on its own.
                if d2 <= spacing2 as f64 {
                    return q.at(p);
                }
            }
            window_fit(idx, buf).map(|q| q.at(p)).unwrap_or(NONE)
        })
        .collect();
    collect(est)
}

/// Median nearest-neighbour spacing of a sample of the points (m); 0 for fewer than two points.
pub fn median_spacing(points: &[[f32; 3]]) -> f32 {
    if points.len() < 2 {
        return 0.0;
    }
    spacing_with(&ImmutableKdTree::new_from_slice(points), points)
}

/// [`median_spacing`] with a tree already built over `points`.
fn spacing_with(tree: &ImmutableKdTree<f32, 3>, points: &[[f32; 3]]) -> f32 {
    if points.len() < 2 {
        return 0.0;
    }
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

/// Writes the valid points of `cloud` with their normals and `g`'s curvatures as a binary PLY (`x y z nx ny nz k1
/// k2 d1x d1y d1z quality`; CloudCompare and MeshLab do not take NaN coordinates, so invalid points are left out),
/// and returns how many of them have a curvature estimate.
pub fn write_ply(
    path: &std::path::Path,
    cloud: &PointCloud,
    g: &LocalGeometry,
) -> Result<usize, crate::error::InputError> {
    let keep: Vec<usize> = (0..cloud.len()).filter(|&i| is_finite(&cloud.positions[i])).collect();
    let out = PointCloud {
        positions: keep.iter().map(|&i| cloud.positions[i]).collect(),
        normals: Some(keep.iter().map(|&i| g.normals[i]).collect()),
        colors: cloud.colors.as_ref().map(|c| keep.iter().map(|&i| c[i]).collect()),
        ..Default::default()
    };
    let col = |f: &dyn Fn(usize) -> f32| -> Vec<f32> { keep.iter().map(|&i| f(i)).collect() };
    let (k1, k2) = (col(&|i| g.k1[i]), col(&|i| g.k2[i]));
    let (d1x, d1y, d1z) = (col(&|i| g.d1[i][0]), col(&|i| g.d1[i][1]), col(&|i| g.d1[i][2]));
    let quality = col(&|i| g.quality[i]);
    crate::cloud::io::write_ply(
        path,
        &out,
        &[("k1", &k1), ("k2", &k2), ("d1x", &d1x), ("d1y", &d1y), ("d1z", &d1z), ("quality", &quality)],
    )?;
    Ok(k1.iter().filter(|k| k.is_finite()).count())
}
