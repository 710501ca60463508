//! Local geometry: normals (PCA, oriented toward the viewpoint) and signed principal curvatures in 1/m with the
//! principal direction of k1, by a quadric height-field fit in each point's tangent frame.
//!
//! Sign convention: k > 0 where the surface bends away from its oriented normal (convex as seen from the normal's
//! side), k < 0 where it bends toward it. Seen from the camera, the outside of a nozzle is convex and the inside of
//! the bell concave, matching the object-curvature sign of [`crate::score`].
//!
//! Two neighbourhood searches: for any cloud the "kd-tree path" (its points or its voxels' centroids in a hash grid of
//! r-wide cubes in radius mode, a kiddo k-d tree in k-NN mode), and image cells for organized clouds. In radius mode
//! both sum every point of a patch through power sums ([`moments`]), per cell where cells hold many points: the fit's
//! cost is then the cells a patch covers, not its points, so no support is thinned (at D435 density a 20 mm patch
//! holds ~1000 points). Exact fits from a list of points remain for k-NN mode, [`estimate_at`] and the organized
//! path's depth edges.

use std::ops::Range;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use rayon::prelude::*;

use crate::cloud::{PointCloud, filter, is_finite};
use crate::eig;
use crate::isa::Isa;

mod lanes;
mod moments;
use lanes::Lanes;
use moments::Moments;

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
}

impl Default for GeometryParams {
    fn default() -> Self {
        Self { neighbourhood: Neighbourhood::Radius(0.02), min_neighbours: 10 }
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

/// A quadric height field h = a x² + b xy + c y² + d x + e y + f fitted in the tangent frame (u, v, n) at `origin`;
/// the frame and coefficients in f32, which holds the estimates' precision (they are reported in f32) at half the
/// cost of evaluating them at every point.
#[derive(Debug, Clone, Copy, Default)]
struct Quadric {
    origin: Vector3<f64>,
    u: Vector3<f32>,
    v: Vector3<f32>,
    n: Vector3<f32>,
    coef: [f32; 5],
    /// The height field's constant term f (m).
    height0: f32,
    /// The fit's rms residual along n (m): the patch's noise.
    rms: f32,
    quality: f32,
    count: u32,
    k_sigma: f32,
    extent: f32,
}

impl Quadric {
    /// Whether this quadric serves the point `p` of the cloud: `p` lies within `bound2` (m²) of its origin, or its
    /// offset along the tangent plane does and its height above the fitted surface is within [`SAME_SURFACE_RMS`]
    /// times the fit's rms residual. On a noisy frame the depth noise alone carries many points past the first
    /// bound (a D435's σ at 1.75 m is ~12 mm); a point of another surface across a depth edge fails both.
    #[inline(always)]
    fn serves(&self, p: &Vector3<f64>, bound2: f64) -> bool {
        let d = p - self.origin;
        d.norm_squared() <= bound2 || self.serves_beyond(&d, bound2)
    }

    /// [`Self::serves`] for the offset `d` from the origin past `bound2`: the noise may have put it there.
    #[inline(never)]
    fn serves_beyond(&self, d: &Vector3<f64>, bound2: f64) -> bool {
        let (u, v, n) = (self.u.cast::<f64>(), self.v.cast::<f64>(), self.n.cast::<f64>());
        let (x, y) = (u.dot(d), v.dot(d));
        if x * x + y * y > bound2 {
            return false;
        }
        let c = self.coef.map(f64::from);
        let fitted = c[0] * x * x + c[1] * x * y + c[2] * y * y + c[3] * x + c[4] * y + self.height0 as f64;
        (n.dot(d) - fitted).abs() <= SAME_SURFACE_RMS * self.rms as f64
    }

    /// Normal, principal curvatures and direction of the fitted surface at the point above/below `q`: one lane of
    /// [`Self::at4`].
    fn at(&self, q: &[f32; 3]) -> Estimate {
        Self::at4([self; 4], [q; 4])[0]
    }

    /// Normal, principal curvatures and direction of four fitted surfaces, each at its own point, in SIMD lanes (IEEE
    /// add, multiply, divide and square root are exact per lane: a lane's bits do not depend on the others).
    #[inline(always)]
    fn at4(qs: [&Quadric; 4], ps: [&[f32; 3]; 4]) -> [Estimate; 4] {
        let lanes = if qs[1..].iter().all(|q| std::ptr::eq(*q, qs[0])) {
            Self::lanes::<4, wide::f32x4>(qs, ps, true)
        } else {
            Self::lanes::<4, wide::f32x4>(qs, ps, false)
        };
        std::array::from_fn(|i| lanes.estimate(i, qs[i]))
    }

    /// [`Self::at4`] of this one quadric at `N` points in lanes of `L`, left in lanes.
    #[inline(always)]
    fn run<const N: usize, L: Lanes<N>>(&self, ps: [&[f32; 3]; N]) -> LaneEstimates<N> {
        Self::lanes::<N, L>([self; N], ps, true)
    }

    /// [`Self::at4`] in `N` lanes of the vector type `L`, left in lanes; `same`: the quadrics are one, whose fields
    /// fill every lane at once.
    #[inline(always)]
    fn lanes<const N: usize, L: Lanes<N>>(qs: [&Quadric; N], ps: [&[f32; 3]; N], same: bool) -> LaneEstimates<N> {
        // Functions, not closures, so that they inline into the AVX2 build whatever its size.
        /// The field `f` of each lane's quadric.
        #[inline(always)]
        fn field<const N: usize, L: Lanes<N>>(qs: &[&Quadric; N], same: bool, f: impl Fn(&Quadric) -> f32) -> L {
            if same { L::splat(f(qs[0])) } else { L::from_array(std::array::from_fn(|i| f(qs[i]))) }
        }
        /// Coordinate `k` of each lane's point from its quadric's origin.
        #[inline(always)]
        fn offset<const N: usize, L: Lanes<N>>(qs: &[&Quadric; N], ps: &[&[f32; 3]; N], k: usize) -> L {
            L::from_array(std::array::from_fn(|i| (ps[i][k] as f64 - qs[i].origin[k]) as f32))
        }
        let of = |f: fn(&Quadric) -> f32| field::<N, L>(&qs, same, f);
        let d = |k: usize| offset::<N, L>(&qs, &ps, k);
        let (d0, d1, d2) = (d(0), d(1), d(2));
        let (u0, u1, u2) = (of(|q| q.u.x), of(|q| q.u.y), of(|q| q.u.z));
        let (v0, v1, v2) = (of(|q| q.v.x), of(|q| q.v.y), of(|q| q.v.z));
        let (n0, n1, n2) = (of(|q| q.n.x), of(|q| q.n.y), of(|q| q.n.z));
        let (x, y) = (d0 * u0 + d1 * u1 + d2 * u2, d0 * v0 + d1 * v1 + d2 * v2);
        let (a, b, c) = (of(|q| q.coef[0]), of(|q| q.coef[1]), of(|q| q.coef[2]));
        let (dx0, dy0) = (of(|q| q.coef[3]), of(|q| q.coef[4]));
        let (zero, one, two) = (L::splat(0.0), L::splat(1.0), L::splat(2.0));
        let (hx, hy) = (two * a * x + b * y + dx0, b * x + two * c * y + dy0);
        let ig = one / (one + hx * hx + hy * hy).sqrt();
        let ig3 = ig * ig * ig;
        let (e, f, gg) = (one + hx * hx, hx * hy, one + hy * hy);
        let (w00, w01) = ((gg * two * a - f * b) * ig3, (gg * b - f * two * c) * ig3);
        let (w10, w11) = ((e * b - f * two * a) * ig3, (e * two * c - f * b) * ig3);
        let (tr, det) = (w00 + w11, w00 * w11 - w01 * w10);
        let half = L::splat(0.5);
        let disc = (L::splat(0.25) * tr * tr - det).max(zero).sqrt();
        let (e_hi, e_lo) = (half * tr + disc, half * tr - disc);
        let (k1, k2) = (-e_lo, -e_hi);
        let (c1, c2) = ((w01, e_lo - w00), (e_lo - w11, w10));
        let (m1, m2) = (c1.0 * c1.0 + c1.1 * c1.1, c2.0 * c2.0 + c2.1 * c2.1);
        let stands = m1.max(m2).gt(L::splat(1e-20) * (tr * tr + L::splat(1e-30)));
        let first = m1.ge(m2);
        let dir0 = stands.select(first.select(c1.0, c2.0), one);
        let dir1 = stands.select(first.select(c1.1, c2.1), zero);
        let s = hx * dir0 + hy * dir1;
        let (t0, t1, t2) =
            (u0 * dir0 + v0 * dir1 + n0 * s, u1 * dir0 + v1 * dir1 + n1 * s, u2 * dir0 + v2 * dir1 + n2 * s);
        let norm = (t0 * t0 + t1 * t1 + t2 * t2).sqrt();
        let (t0, t1, t2) = ((t0 / norm).to_array(), (t1 / norm).to_array(), (t2 / norm).to_array());
        let (f0, f1, f2) = (
            ((n0 - u0 * hx - v0 * hy) * ig).to_array(),
            ((n1 - u1 * hx - v1 * hy) * ig).to_array(),
            ((n2 - u2 * hx - v2 * hy) * ig).to_array(),
        );
        let k_max = k1.abs().max(k2.abs());
        let t = k_max * of(|q| q.extent);
        let truncation = k_max * (t * t) / L::splat(4.0);
        let ks = of(|q| q.k_sigma);
        let k_sigma = (ks * ks + truncation * truncation).sqrt().to_array();
        LaneEstimates { n: [f0, f1, f2], k1: k1.to_array(), k2: k2.to_array(), d1: [t0, t1, t2], k_sigma }
    }
}

/// `N` points' estimates in lanes, each field lane by lane ([`Quadric::lanes`]).
struct LaneEstimates<const N: usize> {
    n: [[f32; N]; 3],
    k1: [f32; N],
    k2: [f32; N],
    d1: [[f32; N]; 3],
    k_sigma: [f32; N],
}

impl<const N: usize> LaneEstimates<N> {
    /// Lane `i`'s estimate, of the quadric `q`.
    #[inline(always)]
    fn estimate(&self, i: usize, q: &Quadric) -> Estimate {
        Estimate {
            n: [self.n[0][i], self.n[1][i], self.n[2][i]],
            k1: self.k1[i],
            k2: self.k2[i],
            d1: [self.d1[0][i], self.d1[1][i], self.d1[2][i]],
            quality: q.quality,
            count: q.count,
            k_sigma: self.k_sigma[i],
        }
    }
}

/// The unit eigenvector of the symmetric positive semi-definite `a`'s smallest eigenvalue (a patch's normal): by
/// powers of its adjugate, whose dominant eigenvector it is (eigenvalues λ₁λ₂ ≫ λ₀λ₂ ≥ λ₀λ₁ for a surface patch,
/// λ₀ ≪ λ₁ ≤ λ₂): the adjugate's longest column, then products until it settles, each shrinking the error by
/// λ₀/λ₁ (two or three for a surface). When the two smallest eigenvalues are close (no plane stands out, or it
/// does not settle in 12) or the matrix is degenerate, the full symmetric eigendecomposition. When every eigenvalue
/// exceeds the plane test's bound (noise that no plane stands out of, most of a far wall's patches), at once
/// [`spread_least_axis`].
#[inline(always)]
fn least_axis(a: &Matrix3<f64>) -> Vector3<f64> {
    let (a00, a01, a02, a11, a12, a22) = (a[(0, 0)], a[(0, 1)], a[(0, 2)], a[(1, 1)], a[(1, 2)], a[(2, 2)]);
    let tr = a00 + a11 + a22;
    // Every eigenvalue above the bound the Rayleigh quotient is held to below (A − sI positive definite: its
    // leading minors): any unit vector's quotient is at least λ₀, so the iteration's answer would be refused.
    // Straight to the closed form (a patch that noise dominates: no plane stands out).
    let s = PLANE_RAYLEIGH * tr * (1.0 + 1e-9);
    let (b00, b11, b22) = (a00 - s, a11 - s, a22 - s);
    let minor2 = b00 * b11 - a01 * a01;
    if b00 > 0.0
        && minor2 > 0.0
        && b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02) + a02 * (a01 * a12 - b11 * a02) > 0.0
    {
        return spread_least_axis(a);
    }
    let adj = Matrix3::new(
        a11 * a22 - a12 * a12,
        a02 * a12 - a01 * a22,
        a01 * a12 - a02 * a11,
        a02 * a12 - a01 * a22,
        a00 * a22 - a02 * a02,
        a01 * a02 - a00 * a12,
        a01 * a12 - a02 * a11,
        a01 * a02 - a00 * a12,
        a00 * a11 - a01 * a01,
    );
    let col =
        (0..3).max_by(|&i, &j| adj.column(i).norm_squared().total_cmp(&adj.column(j).norm_squared())).unwrap_or(0);
    let mut x = adj.column(col).into_owned();
    let scale = x.norm();
    // λ₁λ₂ ≥ 1e-6·tr²: the two larger eigenvalues are both well above rounding (not a line or a point).
    if scale > 1e-6 * tr * tr && scale.is_finite() {
        x /= scale;
        for _ in 0..12 {
            let y = adj * x;
            let y = y / y.norm();
            let step = (y - x).norm_squared();
            x = y;
            if step < 1e-24 {
                // Settled; the Rayleigh quotient against the trace tells the smallest axis from a plane's two
                // larger ones (λ₀ ≤ tr/20).
                if x.dot(&(a * x)) <= PLANE_RAYLEIGH * tr {
                    return x;
                }
                break;
            }
        }
    }
    full_least_axis(a)
}

/// [`least_axis`]'s plane test: the smallest axis's eigenvalue is at most this fraction of the trace.
const PLANE_RAYLEIGH: f64 = 0.05;

/// Two eigenvalues this fraction of the largest apart are distinct enough for [`spread_least_axis`]'s eigenvector
/// (its error ~ε‖A‖ over their distance: ~1e-13 at this bound).
const DISTINCT_EIGENVALUES: f64 = 1e-3;

/// [`least_axis`] of a matrix whose eigenvalues are all well above zero (a patch that noise dominates): the
/// smallest from the closed form ([`eig::sym3_eigenvalues`]), its eigenvector the longest cross product of two rows
/// of A − λ₀I ([`eig::sym3_eigenvector`]) where λ₀ stands apart from λ₁; else the full decomposition.
fn spread_least_axis(a: &Matrix3<f64>) -> Vector3<f64> {
    let m: eig::Mat<3> = std::array::from_fn(|i| std::array::from_fn(|j| a[(i, j)]));
    if let Ok(w) = eig::sym3_eigenvalues(&m)
        && w[1] - w[0] > DISTINCT_EIGENVALUES * w[2]
        && let Some(x) = eig::sym3_eigenvector(&m, w[0])
    {
        return Vector3::from(x);
    }
    full_least_axis(a)
}

/// [`least_axis`] by the full symmetric eigendecomposition.
#[inline(never)]
fn full_least_axis(a: &Matrix3<f64>) -> Vector3<f64> {
    let se = SymmetricEigen::new(*a);
    let i_min = (0..3).min_by(|&i, &j| se.eigenvalues[i].total_cmp(&se.eigenvalues[j])).unwrap_or(0);
    se.eigenvectors.column(i_min).into_owned()
}

/// Fits a normal (PCA) and a quadric at `p` from `nbrs`, the normal oriented toward `view`.
fn fit_quadric(p: &[f32; 3], nbrs: &[[f32; 3]], view: &[f32; 3], min_n: usize) -> Option<Quadric> {
    let p64 = Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64);
    let mut m = Moments::default();
    for q in nbrs {
        m.add([q[0] as f64 - p64.x, q[1] as f64 - p64.y, q[2] as f64 - p64.z]);
    }
    fit_moments(&m, &p64, &p64, view, min_n)
}

/// Fits a normal (PCA about the centroid, oriented toward `view`) and a quadric height field in the tangent frame
/// at `p` from a patch's power sums `m`, taken about `origin`. Fewer than `min_n` (at least 6) points: None.
#[inline(always)]
fn fit_moments(m: &Moments, origin: &Vector3<f64>, p: &Vector3<f64>, view: &[f32; 3], min_n: usize) -> Option<Quadric> {
    let count = m.count();
    if count < min_n.max(6) as f64 {
        return None;
    }
    let mut n = least_axis(&m.scatter());
    let to_view = Vector3::new(view[0] as f64, view[1] as f64, view[2] as f64) - p;
    if n.dot(&to_view) < 0.0 {
        n = -n;
    }
    let (u, v) = tangent_basis(&n);
    let sums = m.in_frame(&(p - origin), &u, &v, &n);
    let (coef, rss, r) = moments::solve_height_field(&sums)?;
    let rms = (rss / count).sqrt();
    let quality = ((1.0 - rms / r).clamp(0.0, 1.0) * (count / 30.0).min(1.0)) as f32;
    Some(Quadric {
        origin: *p,
        u: u.cast(),
        v: v.cast(),
        n: n.cast(),
        coef: [coef[0] as f32, coef[1] as f32, coef[2] as f32, coef[3] as f32, coef[4] as f32],
        height0: coef[5] as f32,
        rms: rms as f32,
        quality,
        count: count as u32,
        k_sigma: (8.0 * rms / (r * r * count.sqrt())) as f32,
        extent: r as f32,
    })
}

/// Row length of [`fill`] for clouds without an image.
const ROW: usize = 1 << 12;

fn collect(est: Vec<Estimate>) -> LocalGeometry {
    fill(est.len(), ROW, |row, i| Eval::Done(est[row * ROW + i]))
}

/// A point whose height above a cell's fitted surface lies within this many of the fit's rms residuals is on that
/// surface, however far the depth noise has carried it from the cell's centre (organized path).
pub const SAME_SURFACE_RMS: f64 = 3.0;

/// Where its seeds hold many points, the kd-tree path sums them into voxels this fraction of the patch radius wide:
/// a patch is then the voxels whose centroids lie within the radius of its seed.
pub const VOXEL_SPACING: f32 = 0.35;

/// The kd-tree path's seeds (where it fits) gather the points in cubes this fraction of the patch radius wide, as
/// wide as the organized path's cells ([`ORGANIZED_SEED_SPACING`]): each point evaluates its seed's quadric at its
/// own position.
pub const SEED_SPACING: f32 = 0.7;
const _: () = assert!(SEED_SPACING == 2.0 * VOXEL_SPACING, "a seed's cube holds 2 × 2 × 2 voxels");

/// Cell width of the organized path, as a fraction of the patch radius at the frame's median depth (in pixels:
/// this × r × fx / z, at least 1): each pixel evaluates its cell's quadric at its own position.
pub const ORGANIZED_SEED_SPACING: f32 = 0.7;

/// On the organized path each cell that spans a depth edge is split into this many sub-cells a side (when that
/// makes them wider than a pixel: cells of 5 px or more): a patch whose ball holds a sub-cell's bounds whole takes
/// its sums, one that misses them skips it, and only the sub-cells its sphere cuts are read a pixel at a time.
pub const SUB_CELLS: usize = 4;

/// Adds the point `q` to the sums `m` about `origin`: by [`Moments::add_avx`] when `AVX`, which only the organized
/// path's AVX2 builds set ([`crate::isa`]: they run where the CPU has it), else by [`Moments::add_point`]; the same
/// bits either way.
#[inline(always)]
fn add_point_as<const AVX: bool>(m: &mut Moments, q: &[f32; 3], origin: &Vector3<f64>) {
    #[cfg(target_arch = "x86_64")]
    if AVX {
        // SAFETY: AVX is set only by the AVX2 builds, which run where the CPU has it.
        unsafe { m.add_avx(moments::offset(q, origin)) };
        return;
    }
    m.add_point(q, origin);
}

/// A voxel or pixel block's power sums about the frame's origin, and its points' bounds.
#[derive(Debug, Clone, Copy)]
struct Cell {
    sums: Moments,
    lo: [f32; 3],
    hi: [f32; 3],
}

impl Default for Cell {
    fn default() -> Self {
        Self { sums: Moments::default(), lo: [f32::INFINITY; 3], hi: [f32::NEG_INFINITY; 3] }
    }
}

impl Cell {
    /// Adds the finite points of `qs` (`AVX` as in [`add_point_as`]); plain comparisons grow the bounds
    /// (`f32::min`'s care for NaN costs more than the sums' adds).
    #[inline(always)]
    fn add_finite<const AVX: bool>(&mut self, qs: &[[f32; 3]], origin: &Vector3<f64>) {
        for q in qs.iter().filter(|q| is_finite(q)) {
            add_point_as::<AVX>(&mut self.sums, q, origin);
            self.bound(q);
        }
    }

    /// Grows the bounds to `q`.
    #[inline(always)]
    fn bound(&mut self, q: &[f32; 3]) {
        for ((lo, hi), &x) in self.lo.iter_mut().zip(&mut self.hi).zip(q) {
            *lo = if x < *lo { x } else { *lo };
            *hi = if x > *hi { x } else { *hi };
        }
    }

    fn is_empty(&self) -> bool {
        self.sums.count() == 0.0
    }

    /// The centroid in the cloud's frame.
    fn centroid(&self, origin: &Vector3<f64>) -> Vector3<f64> {
        Vector3::from(self.sums.centroid()) + origin
    }

    /// Whether all of this cell's points lie within `r` of `p` (`Some(true)`: its bounds' farthest corner does),
    /// none does (`Some(false)`: their nearest point is farther), or it cannot tell (`None`).
    #[inline(always)]
    fn in_ball(&self, p: &[f32; 3], r: f32) -> Option<bool> {
        let (mut near, mut far) = (0.0, 0.0);
        for ((lo, hi), x) in self.lo.iter().zip(&self.hi).zip(p) {
            let (below, above) = (lo - x, x - hi);
            near += below.max(above).max(0.0).powi(2);
            far += below.abs().max(above.abs()).powi(2);
        }
        if far <= r * r {
            Some(true)
        } else if near > r * r {
            Some(false)
        } else {
            None
        }
    }

    fn diagonal2(&self) -> f32 {
        (0..3).map(|k| (self.hi[k] - self.lo[k]).powi(2)).sum()
    }
}

/// An origin near the points for the power sums (their precision falls with the distance from it): a valid point
/// at the middle of the cloud's order, or 0.
fn sums_origin(positions: &[[f32; 3]]) -> Vector3<f64> {
    let mid = positions.len() / 2;
    positions[mid..]
        .iter()
        .chain(&positions[..mid])
        .find(|p| is_finite(p))
        .map(|p| Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64))
        .unwrap_or_else(Vector3::zeros)
}

/// Local geometry of every point of `cloud` (kd-tree search; any cloud). Invalid points get NaN.
///
/// In radius mode the points are gathered into seeds, cubes [`SEED_SPACING`] × r wide. A seed's patch is every
/// point within r of its points' centroid, and the quadric fitted there from the patch's power sums (up to degree 4,
/// [`moments`]) serves each of the seed's points at its own position. Where the seeds hold many points the patch
/// takes them through voxels [`VOXEL_SPACING`] × r wide instead, each voxel's sums if its centroid lies within r
/// ([`SPARSE_SEED`]). k-NN mode fits at every point from its neighbours.
pub fn estimate(cloud: &PointCloud, params: &GeometryParams) -> LocalGeometry {
    let r = match params.neighbourhood {
        Neighbourhood::Radius(r) => r,
        Neighbourhood::Knn(k) => return estimate_knn(cloud, k, params.min_neighbours),
    };
    estimate_radius(cloud, r, params, None)
}

/// [`estimate`] in radius mode, its patches made of points (`Some(true)`), of voxels (`Some(false)`) or as the
/// seeds' density chooses (`None`, [`SPARSE_SEED`]).
fn estimate_radius(cloud: &PointCloud, r: f32, params: &GeometryParams, points: Option<bool>) -> LocalGeometry {
    let view = cloud.viewpoint;
    let pos = &cloud.positions;
    let origin = sums_origin(pos);
    // The seeds: the points in cubes SEED_SPACING × r wide, each seed at the centroid of its points.
    let voxel = VOXEL_SPACING * r;
    let (seed_of, seeds) = filter::voxel_slots(pos, 2.0 * voxel);
    if seeds == 0 {
        return collect(vec![NONE; cloud.len()]);
    }
    let mut seed_sums = vec![[0.0f64; 4]; seeds];
    for (q, &s) in pos.iter().zip(&seed_of) {
        if s != u32::MAX {
            let d = moments::offset(q, &origin);
            let t = &mut seed_sums[s as usize];
            (t[0], t[1], t[2], t[3]) = (t[0] + 1.0, t[1] + d[0], t[2] + d[1], t[3] + d[2]);
        }
    }
    let valid: f64 = seed_sums.iter().map(|t| t[0]).sum();
    // A patch's members, in a grid of their points or centroids: where seeds hold few points (far walls), the
    // points themselves, each added once; else voxels of them, each merged once.
    let (grid, members) = if points.unwrap_or(valid < SPARSE_SEED * seeds as f64) {
        let index: Vec<u32> = (0..pos.len() as u32).filter(|&i| seed_of[i as usize] != u32::MAX).collect();
        let points: Vec<[f32; 3]> = index.iter().map(|&i| pos[i as usize]).collect();
        let seed = index.iter().map(|&i| seed_of[i as usize]).collect();
        (CentroidGrid::new(&points, r), Members::Points { seed })
    } else {
        voxel_members(pos, &seed_of, seeds, voxel, &origin, r)
    };
    let (Members::Points { seed: member_seed } | Members::Voxels { seed: member_seed, .. }) = &members;
    // The seeds in the order the grid first meets them (a cube's seeds together).
    let mut fit_of = vec![u32::MAX; seeds];
    let mut at: Vec<Vector3<f64>> = Vec::with_capacity(seeds);
    for &i in &grid.order {
        let s = member_seed[i as usize] as usize;
        if fit_of[s] == u32::MAX {
            fit_of[s] = at.len() as u32;
            let m = &seed_sums[s];
            at.push(Vector3::new(m[1] / m[0], m[2] / m[0], m[3] / m[0]) + origin);
        }
    }
    // Each seed's quadric, or the points its patch held when none could be fitted: its patch is every member whose
    // centroid lies within r of it, the 27 neighbouring cubes looked up once for all the seeds of a cube.
    let fits: Vec<Result<Quadric, u32>> = at
        .par_iter()
        .map_init(
            || (u64::MAX, [(0, 0); 27]),
            |(key, near), p| {
                let q = p.map(|x| x as f32).into();
                let c = grid.cube(&q);
                if *key != CentroidGrid::key(c) {
                    (*key, *near) = (CentroidGrid::key(c), grid.neighbour_runs(c));
                }
                let mut patch = Moments::default();
                match &members {
                    Members::Points { .. } => {
                        grid.within(&q, c, near, r * r, |m| patch.add_point(&grid.sorted[m], &origin))
                    }
                    Members::Voxels { cells, .. } => {
                        grid.within(&q, c, near, r * r, |m| patch.merge(&cells[grid.order[m] as usize]))
                    }
                }
                fit_moments(&patch, &origin, p, &view, params.min_neighbours).ok_or(patch.count() as u32)
            },
        )
        .collect();
    fill(cloud.len(), ROW, |row, j| match fit_of.get(seed_of[row * ROW + j] as usize).map(|&k| &fits[k as usize]) {
        Some(Ok(q)) => Eval::At(q, &pos[row * ROW + j]),
        Some(&Err(count)) => Eval::Done(Estimate { count, ..NONE }),
        None => Eval::Done(NONE),
    })
}

/// [`estimate_radius`]'s members where its seeds are dense: the valid points of `pos` summed into voxels `voxel`
/// (m) wide, a seed's cube (`seed_of`, of `seeds`) holding eight of them, and the grid of their centroids.
fn voxel_members(
    pos: &[[f32; 3]],
    seed_of: &[u32],
    seeds: usize,
    voxel: f32,
    origin: &Vector3<f64>,
    r: f32,
) -> (CentroidGrid, Members) {
    // Each seed's cube holds eight voxels' (a floor over the voxel size is twice the floor over the seed's, or
    // one more: the quotients are exact halvings of each other), numbered by seed and then octant, the empty
    // ones left out.
    let half = voxel as f64;
    let octant: Vec<u8> = pos
        .par_iter()
        .zip(seed_of)
        .map(|(q, &s)| {
            let bit = |a: usize| {
                let x = q[a] as f64;
                (filter::voxel_floor(x / half) - 2.0 * filter::voxel_floor(x / (2.0 * half)) >= 1.0) as u8
            };
            if s == u32::MAX { 0 } else { bit(0) | bit(1) << 1 | bit(2) << 2 }
        })
        .collect();
    let mut mask = vec![0u8; seeds];
    for (&s, &o) in seed_of.iter().zip(&octant) {
        if s != u32::MAX {
            mask[s as usize] |= 1 << o;
        }
    }
    let mut base = Vec::with_capacity(seeds);
    let mut voxels = 0u32;
    for &m in &mask {
        base.push(voxels);
        voxels += m.count_ones();
    }
    let slots: Vec<u32> = seed_of
        .iter()
        .zip(&octant)
        .map(|(&s, &o)| {
            if s == u32::MAX { u32::MAX } else { base[s as usize] + (mask[s as usize] & ((1u8 << o) - 1)).count_ones() }
        })
        .collect();
    let voxels = voxels as usize;
    // Each job sums the points of one range of voxels, reading every point's slot: one array of sums, where
    // an array of every voxel's for each half of the points cost its pages and a merge.
    let mut cells = vec![Moments::default(); voxels];
    let chunk = voxels.div_ceil(4 * rayon::current_num_threads()).max(1);
    cells.par_chunks_mut(chunk).enumerate().for_each(|(n, part)| {
        let first = (n * chunk) as u32;
        for (q, &s) in pos.iter().zip(&slots) {
            if let Some(cell) = part.get_mut(s.wrapping_sub(first) as usize).filter(|_| s != u32::MAX) {
                cell.add_point(q, origin);
            }
        }
    });
    let centroids: Vec<[f32; 3]> =
        cells.iter().map(|c| (Vector3::from(c.centroid()) + origin).map(|x| x as f32).into()).collect();
    let mut seed = vec![0; voxels];
    for (s, (&b, &m)) in base.iter().zip(&mask).enumerate() {
        seed[b as usize..(b + m.count_ones()) as usize].fill(s as u32);
    }
    (CentroidGrid::new(&centroids, r), Members::Voxels { cells, seed })
}

/// The kd-tree path's patches are made of its points where its seeds hold fewer than this many points on average
/// (about 4 a voxel on a surface, where merging a voxel's sums costs what adding its points does), else of voxels.
const SPARSE_SEED: f64 = 16.0;

/// What the kd-tree path's patches are made of, in its grid's index order: the valid points, or voxels
/// [`VOXEL_SPACING`] × r wide (their sums); with each member's seed.
enum Members {
    Points { seed: Vec<u32> },
    Voxels { cells: Vec<Moments>, seed: Vec<u32> },
}

/// Points (a cloud's, or its voxels' centroids) bucketed in cubes a little over the patch radius wide, each cube's
/// points together in index order: a point within the radius of another lies in one of the 27 cubes about the
/// other's, so a radius query reads those where a k-d tree descends and scans buckets of 32 (three quarters of the
/// kd-tree path's time on a frame of far walls, each query returning ~30 voxels). The queries of one cube share the
/// 27 lookups ([`Self::neighbour_runs`]), and each skips the cubes whose box lies beyond its radius
/// ([`Self::within`]). The same points as kiddo's `within_unsorted` ([`dist2_kd`], bound included), in cube and then
/// index order.
struct CentroidGrid {
    /// Cube width (m).
    cube: f64,
    /// Each occupied cube's run in `order`, by [`Self::key`].
    runs: std::collections::HashMap<u64, (u32, u32), foldhash::fast::FixedState>,
    /// Point indices by cube, then index: the grid's order.
    order: Vec<u32>,
    /// The points in that order.
    sorted: Vec<[f32; 3]>,
}

/// Bits of each cube coordinate in [`CentroidGrid::key`].
const CUBE_BITS: u32 = 21;

impl CentroidGrid {
    /// The grid of `points` (finite) for queries of radius `r` (m).
    fn new(points: &[[f32; 3]], r: f32) -> Self {
        // Wider than r by more than rounding: two points within r of each other fall in neighbouring cubes however
        // their quotients round.
        let cube = r as f64 * (1.0 + 1e-6);
        let keys: Vec<u64> = points.par_iter().map(|p| Self::key(Self::cube_of(cube, p))).collect();
        let mut order: Vec<u32> = (0..points.len() as u32).collect();
        order.par_sort_unstable_by_key(|&i| (keys[i as usize], i));
        let mut runs = std::collections::HashMap::with_hasher(foldhash::fast::FixedState::default());
        let mut start = 0;
        for k in 1..=order.len() {
            if k == order.len() || keys[order[k] as usize] != keys[order[start] as usize] {
                runs.insert(keys[order[start] as usize], (start as u32, k as u32));
                start = k;
            }
        }
        let sorted = order.iter().map(|&i| points[i as usize]).collect();
        Self { cube, runs, order, sorted }
    }

    /// The cube of the point `p`.
    fn cube(&self, p: &[f32; 3]) -> [i64; 3] {
        Self::cube_of(self.cube, p)
    }

    /// The cube of `p`: each coordinate over the width, floored (saturating far beyond any frame).
    fn cube_of(cube: f64, p: &[f32; 3]) -> [i64; 3] {
        p.map(|x| (x as f64 / cube).floor() as i64)
    }

    /// A cube's key: its coordinates' low [`CUBE_BITS`] bits each. Cubes 2²¹ apart share a key, so a query may meet
    /// points 42 km away (at r = 20 mm), which the distance test drops; the 27 about one cube never share one.
    fn key(c: [i64; 3]) -> u64 {
        let low = |x: i64| x as u64 & ((1 << CUBE_BITS) - 1);
        low(c[0]) | low(c[1]) << CUBE_BITS | low(c[2]) << (2 * CUBE_BITS)
    }

    /// The runs of the 27 cubes about cube `c` (empty where a cube holds no point), x fastest, then y, then z, each
    /// from −1 to +1. The same for every cube that shares `c`'s key.
    fn neighbour_runs(&self, c: [i64; 3]) -> [(u32, u32); 27] {
        std::array::from_fn(|n| {
            let d = [n % 3, n / 3 % 3, n / 9].map(|x| x as i64 - 1);
            let at = [0, 1, 2].map(|a| c[a].wrapping_add(d[a]));
            self.runs.get(&Self::key(at)).copied().unwrap_or((0, 0))
        })
    }

    /// `f(m)` of every grid position m within √`r2` of the point `q`, whose cube is `c` and its neighbours `near`
    /// ([`Self::neighbour_runs`] of `c` or of a cube sharing its key): in cube and then index order, skipping each
    /// cube whose box lies farther than the radius (the gaps to its faces less a slack of 1e-6 (1 + |x|) m, far more
    /// than the rounding of the cube's quotient or of [`dist2_kd`]'s f32 sum: a skipped cube held no point within).
    #[inline(always)]
    fn within(&self, q: &[f32; 3], c: [i64; 3], near: &[(u32, u32); 27], r2: f32, mut f: impl FnMut(usize)) {
        // Per axis, the gap to the cube below, to its own (none) and to the one above.
        let gap: [[f64; 3]; 3] = std::array::from_fn(|a| {
            let (x, lo) = (q[a] as f64, c[a] as f64 * self.cube);
            let slack = 1e-6 * (1.0 + x.abs());
            [(x - lo - slack).max(0.0), 0.0, (lo + self.cube - x - slack).max(0.0)].map(|g| g * g)
        });
        for (n, &(s, e)) in near.iter().enumerate() {
            if s == e || gap[0][n % 3] + gap[1][n / 3 % 3] + gap[2][n / 9] > r2 as f64 {
                continue;
            }
            let (s, e) = (s as usize, e as usize);
            for (m, p) in (s..e).zip(&self.sorted[s..e]) {
                if dist2_kd(p, q) <= r2 {
                    f(m);
                }
            }
        }
    }
}

/// k-NN mode of [`estimate`]: a fit at every point from its k nearest valid points.
fn estimate_knn(cloud: &PointCloud, k: usize, min_n: usize) -> LocalGeometry {
    let view = cloud.viewpoint;
    let support: Vec<[f32; 3]> = cloud.positions.iter().copied().filter(is_finite).collect();
    if support.is_empty() {
        return collect(vec![NONE; cloud.len()]);
    }
    let tree: ImmutableKdTree<f32, 3> = ImmutableKdTree::new_from_slice(&support);
    let k = std::num::NonZero::new(k.max(1)).expect("k ≥ 1");
    let est = cloud
        .positions
        .par_iter()
        .map_init(Vec::new, |buf, p| {
            if !is_finite(p) {
                return NONE;
            }
            buf.clear();
            buf.extend(tree.nearest_n::<SquaredEuclidean>(p, k).iter().map(|nb| support[nb.item as usize]));
            fit_quadric(p, buf, &view, min_n).map(|q| q.at(p)).unwrap_or(Estimate { count: buf.len() as u32, ..NONE })
        })
        .collect();
    collect(est)
}

/// How [`estimate_at`] finds the support points within its radius of each query.
#[derive(Debug, Clone, Copy)]
pub enum Search<'a> {
    /// A k-d tree over the support that the caller already has (built by `ImmutableKdTree::new_from_slice(support)`,
    /// so its items index the support).
    Tree(&'a ImmutableKdTree<f32, 3>),
    /// A k-d tree built for the call: for many queries.
    Build,
    /// Every support point tested against each query: for a few queries, where building a tree costs more than the
    /// tests (~600 instructions a point against ~10 a point and query).
    Scan,
}

/// Local geometry at arbitrary `queries` (for example a model's contact points, which need not be cloud points)
/// from the `support` points within `radius` of each, the normal oriented toward `view`. NaN where fewer than
/// `min_neighbours` support points are near. `search`: how the points within `radius` are found (the same points
/// by any of them). The queries run in parallel.
pub fn estimate_at(
    support: &[[f32; 3]],
    search: Search,
    queries: &[[f32; 3]],
    radius: f32,
    view: [f32; 3],
    min_neighbours: usize,
) -> LocalGeometry {
    if support.is_empty() {
        return collect(vec![NONE; queries.len()]);
    }
    let built;
    let tree = match search {
        Search::Tree(t) => Some(t),
        Search::Build => {
            built = ImmutableKdTree::new_from_slice(support);
            Some(&built)
        }
        Search::Scan => None,
    };
    let r2 = radius * radius;
    // The queries side by side (a plan's report measures a few dozen contacts, each a fit over hundreds to
    // thousands of points), each its own search and fit, in order.
    let est = queries
        .par_iter()
        .map_init(Vec::new, |buf, q| {
            buf.clear();
            match tree {
                Some(t) => {
                    buf.extend(t.within_unsorted::<SquaredEuclidean>(q, r2).iter().map(|n| support[n.item as usize]))
                }
                None => buf.extend(support.iter().filter(|p| dist2_kd(p, q) <= r2)),
            }
            fit_quadric(q, buf, &view, min_neighbours)
                .map(|f| f.at(q))
                .unwrap_or(Estimate { count: buf.len() as u32, ..NONE })
        })
        .collect();
    collect(est)
}

/// The squared distance as kiddo's `SquaredEuclidean` sums it (x, y, then z, from zero), so a scan and a k-d tree
/// search agree on the points at the bound.
pub fn dist2_kd(a: &[f32; 3], b: &[f32; 3]) -> f32 {
    let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    0.0 + d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
}

/// The organized fast path: the image in square cells [`ORGANIZED_SEED_SPACING`] × r wide at the median depth,
/// each holding its pixels' power sums ([`moments`]). The patch about a point is the block of cells that a
/// `radius` patch covers at its depth, less those whose centroid lies farther than 1.25 r from it (another surface,
/// or the block's far corners on a slanted one); a cell that spans more than 2 r beyond its own footprint (a depth
/// edge runs through it) adds only its pixels within r. The quadric fitted at each cell's centroid serves each of
/// its pixels at its own position; a pixel farther from it than twice the cell's frontal half-diagonal at its depth
/// (a 60° slope), unless the noise put it there (it lies within that bound along the tangent plane and within
/// [`SAME_SURFACE_RMS`] rms residuals of the fitted surface), takes the nearest neighbouring cell's that serves it,
/// and failing that (at a depth edge) a patch of its own about itself. Needs intrinsics; otherwise (or in k-NN mode)
/// it is [`estimate`].
pub fn estimate_organized(cloud: &PointCloud, params: &GeometryParams) -> LocalGeometry {
    let mut ws = Workspace::default();
    ws.estimate_organized(cloud, params);
    ws.out
}

/// The buffers of [`estimate_organized`], kept between frames by a caller that estimates many (a frame's output
/// alone is 18 MB at 848×480, and fresh pages cost more than the estimates).
#[derive(Debug, Default)]
pub struct Workspace {
    cells: Vec<Cell>,
    mixed: Vec<bool>,
    /// The depth-edge cells that have sub-cells, their sub-cells ([`SubCells`]) in that order, and each cell's
    /// first.
    edge_cells: Vec<u32>,
    subs: Vec<Cell>,
    sub_first: Vec<u32>,
    centre: Vec<Vector3<f64>>,
    fits: Vec<Option<Quadric>>,
    pixel_cell: Vec<u32>,
    out: LocalGeometry,
    /// The build of the hot loops that runs.
    isa: Isa,
    /// Tests: fill a row at a time ([`fill_into`]) instead of by cells ([`fill_cells`]), to compare the two.
    #[cfg(test)]
    fill_by_rows: bool,
    /// Tests: read depth-edge cells a pixel at a time, without sub-cells, to compare the two.
    #[cfg(test)]
    no_sub_cells: bool,
}

impl Workspace {
    /// An empty workspace whose estimates run the `isa` build of their loops ([`Workspace::default`]: the CPU's
    /// best).
    pub fn new(isa: Isa) -> Self {
        Self { isa, ..Default::default() }
    }

    /// [`estimate_organized`] into this workspace's buffers; the estimate stays here until the next call.
    pub fn estimate_organized(&mut self, cloud: &PointCloud, params: &GeometryParams) -> &LocalGeometry {
        let (Some((w, h)), Some(intr), Neighbourhood::Radius(r)) =
            (cloud.organized, cloud.intrinsics, params.neighbourhood)
        else {
            self.out = estimate(cloud, params);
            return &self.out;
        };
        let view = cloud.viewpoint;
        let pos = &cloud.positions;
        // Cell width (px) from the median depth: cells ~ORGANIZED_SEED_SPACING·r wide on the surface.
        let mut zs: Vec<f32> = pos.iter().step_by(97).filter(|p| is_finite(p)).map(|p| p[2]).collect();
        if zs.is_empty() {
            fill_into(&mut self.out, pos.len(), w, Isa::Portable, &|_, _| Eval::Done(NONE));
            return &self.out;
        }
        zs.sort_by(f32::total_cmp);
        let z_med = zs[zs.len() / 2] as f64;
        let stride = ((ORGANIZED_SEED_SPACING as f64 * r as f64 * intr.fx / z_med).floor() as usize).max(1);
        let (gw, gh) = (w.div_ceil(stride), h.div_ceil(stride));
        let origin = sums_origin(pos);
        // The cells, a band of image rows at a time.
        self.cells.resize(gw * gh, Cell::default());
        let isa = self.isa;
        let image = Image { pos, w, h, stride };
        self.cells.par_chunks_mut(gw).enumerate().for_each(|(gy, band)| {
            #[cfg(target_arch = "x86_64")]
            if isa.avx2() {
                // SAFETY: the CPU has AVX2.
                return unsafe { image.sum_band_avx2(band, gy, &origin) };
            }
            image.sum_band::<false>(band, gy, &origin)
        });
        let cells = &self.cells;
        // A cell spans more than its own footprint (its pixels' width at its depth) and 2 r: a depth edge runs
        // through it.
        let px = stride as f32 / intr.fx as f32;
        self.mixed.clear();
        self.mixed.extend(
            cells.iter().map(|c| !c.is_empty() && c.diagonal2() > (2.0 * r + px * 0.75 * (c.lo[2] + c.hi[2])).powi(2)),
        );
        self.centre.clear();
        self.centre.extend(cells.iter().map(|c| c.centroid(&origin)));
        // The depth-edge cells' sub-cells, where a sub-cell holds more than a pixel.
        let grid = SubGrid::of(stride);
        #[cfg(test)]
        let grid = if self.no_sub_cells { SubGrid { side: 0, ..grid } } else { grid };
        let per_cell = grid.side * grid.side;
        self.edge_cells.clear();
        if per_cell > 0 {
            self.edge_cells.extend((0..self.mixed.len() as u32).filter(|&k| self.mixed[k as usize]));
        }
        self.sub_first.clear();
        self.sub_first.resize(gw * gh, u32::MAX);
        for (n, &k) in self.edge_cells.iter().enumerate() {
            self.sub_first[k as usize] = (n * per_cell) as u32;
        }
        self.subs.clear();
        self.subs.resize(self.edge_cells.len() * per_cell, Cell::default());
        if per_cell > 0 {
            self.subs.par_chunks_mut(per_cell).zip(&self.edge_cells).for_each(|(subs, &k)| {
                #[cfg(target_arch = "x86_64")]
                if isa.avx2() {
                    // SAFETY: the CPU has AVX2.
                    return unsafe { image.sum_subs_avx2(subs, k as usize, grid, &origin) };
                }
                image.sum_subs::<false>(subs, k as usize, grid, &origin)
            });
        }
        let subs = SubCells { cells: &self.subs, first: &self.sub_first, grid };
        let (mixed, centre) = (&self.mixed, &self.centre);
        let patches = Patches {
            image,
            cells,
            mixed,
            centre,
            gw,
            gh,
            r,
            fx: intr.fx,
            origin,
            view,
            min_n: params.min_neighbours,
            isa,
            subs,
        };
        self.fits.clear();
        (0..gw * gh)
            .into_par_iter()
            .map(|g| {
                if cells[g].is_empty() || mixed[g] {
                    return None;
                }
                patches.fit_isa(&centre[g], g % gw, g / gw)
            })
            .collect_into_vec(&mut self.fits);
        let fits = &self.fits;
        // A cell's quadric serves points within twice its frontal half-diagonal at their depth (a 60° slope).
        let reach_px = 2.0 * (stride as f64 / intr.fx).powi(2);
        // The cell of each image column, and of each row (a division per pixel costs more than the lookup).
        self.pixel_cell.clear();
        self.pixel_cell.extend((0..w.max(h)).map(|u| (u / stride) as u32));
        let cell_of = &self.pixel_cell;
        let serving = Serving { patches: &patches, fits, cell_of, reach_px };
        #[cfg(test)]
        if self.fill_by_rows {
            fill_into(&mut self.out, pos.len(), w, isa, &serving);
            return &self.out;
        }
        fill_cells(&mut self.out, isa, &serving);
        &self.out
    }
}

/// What a fill asks of each point: its estimate, or the quadric to evaluate at it.
trait PointEval<'a>: Sync {
    /// The point at `row` × row length + `column`.
    fn eval(&self, row: usize, column: usize) -> Eval<'a>;
}

impl<'a, F: Fn(usize, usize) -> Eval<'a> + Sync> PointEval<'a> for F {
    fn eval(&self, row: usize, column: usize) -> Eval<'a> {
        self(row, column)
    }
}

/// Which quadric serves each pixel on the organized path: its own cell's, if the pixel lies within `reach_px` ×
/// its depth² (m²) of the cell's fit or the noise put it there ([`Quadric::serves`]); else see
/// [`Patches::across_edge`].
struct Serving<'a> {
    patches: &'a Patches<'a>,
    fits: &'a [Option<Quadric>],
    /// The cell of each image column, and of each row (a division per pixel costs more than the lookup).
    cell_of: &'a [u32],
    reach_px: f64,
}

impl<'a> PointEval<'a> for Serving<'a> {
    #[inline(always)]
    fn eval(&self, v: usize, u: usize) -> Eval<'a> {
        let Image { pos, w, .. } = self.patches.image;
        let p = &pos[v * w + u];
        if !is_finite(p) {
            return Eval::Done(NONE);
        }
        let p64 = Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64);
        let (gx, gy) = (self.cell_of[u] as usize, self.cell_of[v] as usize);
        let bound2 = self.reach_px * p64.z * p64.z;
        if let Some(q) = self.fits[gy * self.patches.gw + gx].as_ref().filter(|q| q.serves(&p64, bound2)) {
            return Eval::At(q, p);
        }
        // Across a depth edge the cell's seed lies on another surface (or has none).
        self.patches.across_edge(self.fits, p, &p64, gx, gy, bound2)
    }
}

/// An organized cloud's pixels (row-major, `w` × `h`) and the cells' width in pixels.
#[derive(Clone, Copy)]
struct Image<'a> {
    pos: &'a [[f32; 3]],
    w: usize,
    h: usize,
    stride: usize,
}

impl Image<'_> {
    /// Sums the finite pixels of cell row `gy` into its cells `band`, about `origin`; `AVX`: by
    /// [`Moments::add_avx`] (only in the AVX2 build).
    #[inline(always)]
    fn sum_band<const AVX: bool>(&self, band: &mut [Cell], gy: usize, origin: &Vector3<f64>) {
        let (w, stride) = (self.w, self.stride);
        band.fill(Cell::default());
        for v in gy * stride..((gy + 1) * stride).min(self.h) {
            for (cell, row) in band.iter_mut().zip(self.pos[v * w..(v + 1) * w].chunks(stride)) {
                cell.add_finite::<AVX>(row, origin);
            }
        }
    }

    /// Sums the finite pixels of cell `k` into its sub-cells `subs` (of `grid`), about `origin`; `AVX` as in
    /// [`Self::sum_band`].
    #[inline(always)]
    fn sum_subs<const AVX: bool>(&self, subs: &mut [Cell], k: usize, grid: SubGrid, origin: &Vector3<f64>) {
        for (j, sub) in subs.iter_mut().enumerate() {
            let (us, vs) = grid.pixels(j, k, self);
            for v in vs {
                sub.add_finite::<AVX>(&self.pos[v * self.w + us.start..v * self.w + us.end], origin);
            }
        }
    }

    /// [`Self::sum_subs`] compiled for AVX2 ([`crate::isa`]).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn sum_subs_avx2(&self, subs: &mut [Cell], k: usize, grid: SubGrid, origin: &Vector3<f64>) {
        self.sum_subs::<true>(subs, k, grid, origin)
    }

    /// [`Self::sum_band`] compiled for AVX2 ([`crate::isa`]), its sums in AVX registers.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn sum_band_avx2(&self, band: &mut [Cell], gy: usize, origin: &Vector3<f64>) {
        self.sum_band::<true>(band, gy, origin)
    }
}

/// How the organized path's depth-edge cells are split ([`SUB_CELLS`]): `side` × `side` sub-cells `stride` px wide
/// a cell, row by row (`side` 0: none).
#[derive(Clone, Copy)]
struct SubGrid {
    stride: usize,
    side: usize,
}

impl SubGrid {
    /// The split of cells `cell_stride` px wide: sub-cells where they are wider than a pixel.
    fn of(cell_stride: usize) -> Self {
        let stride = cell_stride.div_ceil(SUB_CELLS);
        Self { stride, side: if stride >= 2 { cell_stride.div_ceil(stride) } else { 0 } }
    }

    /// The pixel columns and rows of sub-cell `j` of cell `k` (of a grid `image.w` / stride cells wide): empty past
    /// the image's edge.
    fn pixels(&self, j: usize, k: usize, image: &Image<'_>) -> (Range<usize>, Range<usize>) {
        let (cell, gw) = (image.stride, image.w.div_ceil(image.stride));
        let span = |start: usize, first: usize, len: usize| {
            let lo = (first + start * self.stride).min(len);
            lo..(lo + self.stride).min(first + cell).min(len).max(lo)
        };
        (span(j % self.side, k % gw * cell, image.w), span(j / self.side, k / gw * cell, image.h))
    }
}

/// The depth-edge cells' sub-cells: cell k's `grid.side`² start at `first[k]` in `cells` (`u32::MAX`: none).
#[derive(Clone, Copy)]
struct SubCells<'a> {
    cells: &'a [Cell],
    first: &'a [u32],
    grid: SubGrid,
}

impl<'a> SubCells<'a> {
    /// Cell `k`'s sub-cells, if it has them.
    #[inline(always)]
    fn of(&self, k: usize) -> Option<&'a [Cell]> {
        let at = *self.first.get(k)? as usize;
        self.cells.get(at..at + self.grid.side * self.grid.side)
    }
}

/// What the organized path's patch fits read: the image, its cells (power sums, depth-edge flags, centroids) on
/// a `gw` × `gh` grid, the patch radius `r` (m) and the focal length `fx` (px).
struct Patches<'a> {
    image: Image<'a>,
    cells: &'a [Cell],
    mixed: &'a [bool],
    centre: &'a [Vector3<f64>],
    gw: usize,
    gh: usize,
    r: f32,
    fx: f64,
    origin: Vector3<f64>,
    view: [f32; 3],
    min_n: usize,
    isa: Isa,
    subs: SubCells<'a>,
}

impl Patches<'_> {
    /// The fit of the patch about `p`, a point of cell (gx, gy); `AVX` as in [`add_point_as`] for the points of
    /// depth-edge cells.
    #[inline(always)]
    fn fit<const AVX: bool>(&self, p: &Vector3<f64>, gx: usize, gy: usize) -> Option<Quadric> {
        let Image { w, h, stride, .. } = self.image;
        let (gw, gh, r) = (self.gw, self.gh, self.r);
        let reach2 = (1.25 * r as f64).powi(2);
        let m = ((r as f64 * self.fx / (p.z * stride as f64) - 0.5).round() as usize).clamp(1, 16);
        let pf = [p.x as f32, p.y as f32, p.z as f32];
        let mut patch = Moments::default();
        for ny in gy.saturating_sub(m)..=(gy + m).min(gh - 1) {
            for nx in gx.saturating_sub(m)..=(gx + m).min(gw - 1) {
                let k = ny * gw + nx;
                if self.cells[k].is_empty() {
                    continue;
                }
                if !self.mixed[k] {
                    if (self.centre[k] - p).norm_squared() <= reach2 {
                        patch.merge(&self.cells[k].sums);
                    }
                    continue;
                }
                // A depth-edge cell (more than 2 r across, so never inside the ball whole): nothing if it lies
                // outside the ball, else its sub-cells (each whole, skipped or read by pixels), or its pixels.
                if self.cells[k].in_ball(&pf, r) == Some(false) {
                    continue;
                }
                let (u0, v0) = (nx * stride, ny * stride);
                let Some(subs) = self.subs.of(k) else {
                    self.add_within::<AVX>(&mut patch, v0..(v0 + stride).min(h), u0..(u0 + stride).min(w), &pf);
                    continue;
                };
                for (j, sub) in subs.iter().enumerate() {
                    if sub.is_empty() {
                        continue;
                    }
                    match sub.in_ball(&pf, r) {
                        Some(true) => {
                            patch.merge(&sub.sums);
                            continue;
                        }
                        Some(false) => continue,
                        None => {}
                    }
                    let (us, vs) = self.subs.grid.pixels(j, k, &self.image);
                    self.add_within::<AVX>(&mut patch, vs, us, &pf);
                }
            }
        }
        fit_moments(&patch, &self.origin, p, &self.view, self.min_n)
    }

    /// Adds the finite points of the pixels `vs` × `us` that lie within r of `pf` to `patch` (`AVX`: as in
    /// [`Self::fit`]).
    #[inline(always)]
    fn add_within<const AVX: bool>(&self, patch: &mut Moments, vs: Range<usize>, us: Range<usize>, pf: &[f32; 3]) {
        let Image { pos, w, .. } = self.image;
        let r = self.r;
        for v in vs {
            for q in &pos[v * w + us.start..v * w + us.end] {
                if is_finite(q) && dist2(q, pf) <= r * r {
                    add_point_as::<AVX>(patch, q, &self.origin);
                }
            }
        }
    }

    /// The estimate of the point `p` (`p64` in f64) of cell (gx, gy) that its own cell's quadric (of `fits`) does not
    /// serve within `bound2` (m²): the nearest neighbouring cell's that serves it, else a patch about the point
    /// itself (unless the cells are single pixels). Kept out of the fill's loop (only pixels at depth edges come
    /// here).
    #[inline(never)]
    fn across_edge<'f>(
        &self,
        fits: &'f [Option<Quadric>],
        p: &'f [f32; 3],
        p64: &Vector3<f64>,
        gx: usize,
        gy: usize,
        bound2: f64,
    ) -> Eval<'f> {
        let (gw, gh) = (self.gw, self.gh);
        let mut best: Option<(f64, &Quadric)> = None;
        for ny in gy.saturating_sub(1)..=(gy + 1).min(gh - 1) {
            for nx in gx.saturating_sub(1)..=(gx + 1).min(gw - 1) {
                if let Some(q) = fits[ny * gw + nx].as_ref().filter(|q| q.serves(p64, bound2)) {
                    let d = (q.origin - p64).norm_squared();
                    if best.is_none_or(|(b, _)| d < b) {
                        best = Some((d, q));
                    }
                }
            }
        }
        match best {
            Some((_, q)) => Eval::At(q, p),
            // Cells of one pixel: the pixel's own patch is its cell's, which has no fit (it would serve the pixel).
            None if self.image.stride == 1 => Eval::Done(NONE),
            None => Eval::Done(self.fit_isa(p64, gx, gy).map_or(NONE, |q| q.at(p))),
        }
    }

    /// [`Self::fit`] by the build `self.isa` chooses.
    fn fit_isa(&self, p: &Vector3<f64>, gx: usize, gy: usize) -> Option<Quadric> {
        #[cfg(target_arch = "x86_64")]
        if self.isa.avx2() {
            // SAFETY: the CPU has AVX2.
            return unsafe { self.fit_avx2(p, gx, gy) };
        }
        self.fit::<false>(p, gx, gy)
    }

    /// [`Self::fit`] compiled for AVX2 ([`crate::isa`]).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn fit_avx2(&self, p: &Vector3<f64>, gx: usize, gy: usize) -> Option<Quadric> {
        self.fit::<true>(p, gx, gy)
    }
}

/// A point's estimate as a fill's closure gives it: done, or its quadric evaluated at the point (which [`fill_into`]
/// batches four at a time, [`Quadric::at4`]).
enum Eval<'a> {
    Done(Estimate),
    At(&'a Quadric, &'a [f32; 3]),
}

/// Each of `n` points' estimate from `f(row, column)` for the point row × `row_len` + column, written straight
/// into the output's arrays, a row at a time in parallel.
fn fill<'a>(n: usize, row_len: usize, f: impl Fn(usize, usize) -> Eval<'a> + Sync) -> LocalGeometry {
    let mut g = LocalGeometry::default();
    fill_into(&mut g, n, row_len, Isa::Portable, &f);
    g
}

/// [`fill`] into `g`'s arrays, which keep their memory (a frame's 18 MB of fresh pages cost more than the estimates).
fn fill_into<'a>(g: &mut LocalGeometry, n: usize, row_len: usize, isa: Isa, f: &impl PointEval<'a>) {
    fill_chunks(g, n, row_len.max(1), |row, out| {
        #[cfg(target_arch = "x86_64")]
        if isa.avx2() {
            // SAFETY: the CPU has AVX2.
            return unsafe { fill_row_avx2(row, out, f) };
        }
        fill_row(row, out, f)
    });
}

/// Sizes `g`'s arrays to `n` points and fills them `chunk` points at a time in parallel: `fill(k, out)` writes
/// chunk k's points (`out`'s rows are as long as the chunk, the last one shorter).
fn fill_chunks(g: &mut LocalGeometry, n: usize, chunk: usize, fill: impl Fn(usize, RowOut<'_>) + Sync) {
    let LocalGeometry { normals, k1, k2, d1, quality, neighbours, curvature_sigma } = g;
    normals.resize(n, [0.0; 3]);
    k1.resize(n, 0.0);
    k2.resize(n, 0.0);
    d1.resize(n, [0.0; 3]);
    quality.resize(n, 0.0);
    neighbours.resize(n, 0);
    curvature_sigma.resize(n, 0.0);
    (
        normals.par_chunks_mut(chunk),
        k1.par_chunks_mut(chunk),
        k2.par_chunks_mut(chunk),
        d1.par_chunks_mut(chunk),
        quality.par_chunks_mut(chunk),
        neighbours.par_chunks_mut(chunk),
        curvature_sigma.par_chunks_mut(chunk),
    )
        .into_par_iter()
        .enumerate()
        .for_each(|(k, (n, k1, k2, d1, q, nb, ks))| {
            // All seven as long as the chunk: `RowOut::put` relies on it.
            let len = n.len();
            let out = RowOut {
                n,
                k1: &mut k1[..len],
                k2: &mut k2[..len],
                d1: &mut d1[..len],
                quality: &mut q[..len],
                neighbours: &mut nb[..len],
                k_sigma: &mut ks[..len],
            };
            fill(k, out)
        });
}

/// The organized path's fill ([`Workspace::estimate_organized`]): one cell row (`stride` image rows) at a time in
/// parallel, each cell's pixels together, so that the pixels its own quadric serves (nearly all) fill whole
/// vectors: eight AVX lanes in the AVX2 build, four SSE lanes in the portable one. Pixels of another cell's quadric
/// wait together for a vector of mixed quadrics. The same bits as [`fill_into`] with `serving`, a row at a time.
fn fill_cells(g: &mut LocalGeometry, isa: Isa, serving: &Serving<'_>) {
    let Image { pos, w, stride, .. } = serving.patches.image;
    fill_chunks(g, pos.len(), w * stride, |gy, out| {
        #[cfg(target_arch = "x86_64")]
        if isa.avx2() {
            // SAFETY: the CPU has AVX2.
            return unsafe { fill_band_avx2(gy, out, serving) };
        }
        fill_band::<4, wide::f32x4>(gy, out, serving)
    });
}

/// A cell's pixels waiting for its quadric in [`fill_band`] (index in the band, point), and how many.
type Run<'p, const N: usize> = ([(usize, &'p [f32; 3]); N], usize);

/// Evaluates the first `count` of `run` (of the one quadric `q`) in `N` lanes of `L` and writes them; lanes past
/// `count` repeat the first point. A function, not a closure, so that it inlines into the AVX2 build.
#[inline(always)]
fn put_run<const N: usize, L: Lanes<N>>(
    out: &mut RowOut<'_>,
    q: &Quadric,
    run: &[(usize, &[f32; 3]); N],
    count: usize,
) {
    let lanes = q.run::<N, L>(std::array::from_fn(|k| run[if k < count { k } else { 0 }].1));
    run[..count].iter().enumerate().for_each(|(k, l)| out.put(l.0, lanes.estimate(k, q)));
}

/// Pixels of differing quadrics waiting in [`fill_band`] for a vector of `N` lanes: (index in the band, quadric,
/// point).
struct Mixed<'q, const N: usize> {
    waiting: [(usize, &'q Quadric, &'q [f32; 3]); N],
    count: usize,
}

impl<'q, const N: usize> Mixed<'q, N> {
    /// Adds a pixel, evaluating the vector when it is full.
    #[inline(always)]
    fn push<L: Lanes<N>>(&mut self, out: &mut RowOut<'_>, pixel: (usize, &'q Quadric, &'q [f32; 3])) {
        self.waiting[self.count] = pixel;
        self.count += 1;
        if self.count == N {
            self.flush::<L>(out);
        }
    }

    /// Evaluates and writes the waiting pixels (lanes past them repeat the first).
    #[inline(always)]
    fn flush<L: Lanes<N>>(&mut self, out: &mut RowOut<'_>) {
        if self.count == 0 {
            return;
        }
        let first = self.waiting[0];
        let w: [_; N] = std::array::from_fn(|k| if k < self.count { self.waiting[k] } else { first });
        let lanes = Quadric::lanes::<N, L>(w.map(|l| l.1), w.map(|l| l.2), false);
        w[..self.count].iter().enumerate().for_each(|(k, l)| out.put(l.0, lanes.estimate(k, l.1)));
        self.count = 0;
    }
}

/// Cell row `gy` of [`fill_cells`] in `N` lanes of `L`; `out` holds its image rows.
#[inline(always)]
fn fill_band<const N: usize, L: Lanes<N>>(gy: usize, mut out: RowOut<'_>, serving: &Serving<'_>) {
    let Image { w, stride, .. } = serving.patches.image;
    let gw = serving.patches.gw;
    let rows = out.n.len() / w;
    let blank = Quadric::default();
    let mut mixed = Mixed::<N> { waiting: [(0, &blank, &[0.0; 3]); N], count: 0 };
    // Each cell's pixels waiting for its own quadric, a vector's worth at most; the image is read a row at a time
    // (the cells' pixels across the band's rows together would read and write a stream per row).
    let no_point: &[f32; 3] = &[0.0; 3];
    let mut runs: Vec<Run<'_, N>> = vec![([(0, no_point); N], 0); gw];
    let fits = &serving.fits[gy * gw..(gy + 1) * gw];
    for dv in 0..rows {
        for ((gx, own), (run, in_run)) in fits.iter().enumerate().zip(&mut runs) {
            for u in gx * stride..((gx + 1) * stride).min(w) {
                let i = dv * w + u;
                match serving.eval(gy * stride + dv, u) {
                    Eval::Done(e) => out.put(i, e),
                    Eval::At(q, p) if own.as_ref().is_some_and(|o| std::ptr::eq(o, q)) => {
                        run[*in_run] = (i, p);
                        *in_run += 1;
                        if *in_run == N {
                            put_run::<N, L>(&mut out, q, run, N);
                            *in_run = 0;
                        }
                    }
                    Eval::At(q, p) => mixed.push::<L>(&mut out, (i, q, p)),
                }
            }
        }
    }
    // Each cell's last few: a vector of their own if they fill half of one, else they wait with the mixed.
    for (own, (run, in_run)) in fits.iter().zip(&runs) {
        let (Some(q), in_run) = (own.as_ref(), *in_run) else { continue };
        if 2 * in_run >= N {
            put_run::<N, L>(&mut out, q, run, in_run);
        } else {
            run[..in_run].iter().for_each(|&(i, p)| mixed.push::<L>(&mut out, (i, q, p)));
        }
    }
    mixed.flush::<L>(&mut out);
}

/// [`fill_band`] in eight AVX lanes, compiled for AVX2 ([`crate::isa`]).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn fill_band_avx2(gy: usize, out: RowOut<'_>, serving: &Serving<'_>) {
    fill_band::<8, lanes::Avx8>(gy, out, serving)
}

/// Row `row` of [`fill_into`]: each point's estimate from `f(row, column)`.
#[inline(always)]
fn fill_row<'a>(row: usize, mut out: RowOut<'_>, f: &impl PointEval<'a>) {
    let len = out.n.len();
    // Points waiting for their quadric, evaluated four at a time: a run of points of one quadric (a cell's
    // pixels along the row) fills the lanes from that quadric alone; what is left of a run when the quadric
    // changes waits with other runs' leftovers ([`Mixed`], as in [`fill_band`]).
    let mut run: Option<&Quadric> = None;
    let mut run_points: [(usize, &[f32; 3]); 4] = [(0, &[0.0; 3]); 4];
    let mut in_run = 0;
    let blank = Quadric::default(); // fills the lanes no point is waiting in
    let mut leftovers = Mixed::<4> { waiting: [(0, &blank, &[0.0; 3]); 4], count: 0 };
    for i in 0..len {
        match f.eval(row, i) {
            Eval::Done(e) => out.put(i, e),
            Eval::At(quadric, p) => {
                if !run.is_some_and(|r| std::ptr::eq(r, quadric)) {
                    if let Some(r) = run {
                        for &(j, pj) in &run_points[..in_run] {
                            leftovers.push::<wide::f32x4>(&mut out, (j, r, pj));
                        }
                    }
                    (run, in_run) = (Some(quadric), 0);
                }
                run_points[in_run] = (i, p);
                in_run += 1;
                if in_run == 4 {
                    let lanes = quadric.run::<4, wide::f32x4>(run_points.map(|l| l.1));
                    out.put_run(run_points.map(|l| l.0), &lanes, quadric);
                    in_run = 0;
                }
            }
        }
    }
    if let Some(r) = run.filter(|_| in_run > 0) {
        put_run::<4, wide::f32x4>(&mut out, r, &run_points, in_run);
    }
    leftovers.flush::<wide::f32x4>(&mut out);
}

/// [`fill_row`] compiled for AVX2 ([`crate::isa`]).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn fill_row_avx2<'a>(row: usize, out: RowOut<'_>, f: &impl PointEval<'a>) {
    fill_row(row, out, f)
}

/// One row of a fill's output arrays, all of one length (made only in [`fill_chunks`]).
struct RowOut<'r> {
    n: &'r mut [[f32; 3]],
    k1: &'r mut [f32],
    k2: &'r mut [f32],
    d1: &'r mut [[f32; 3]],
    quality: &'r mut [f32],
    neighbours: &'r mut [u32],
    k_sigma: &'r mut [f32],
}

impl RowOut<'_> {
    /// Writes point `i`'s estimate.
    #[inline(always)]
    fn put(&mut self, i: usize, e: Estimate) {
        assert!(i < self.n.len(), "a point of the row");
        // SAFETY: i < n's length, which is each of the seven's ([`fill_chunks`], the one place that makes a RowOut,
        // cuts the other six to it). The compiler cannot see that (it reloads their lengths from memory), and
        // the six checks it would repeat for each write cost more than the stores.
        unsafe {
            *self.n.get_unchecked_mut(i) = e.n;
            *self.k1.get_unchecked_mut(i) = e.k1;
            *self.k2.get_unchecked_mut(i) = e.k2;
            *self.d1.get_unchecked_mut(i) = e.d1;
            *self.quality.get_unchecked_mut(i) = e.quality;
            *self.neighbours.get_unchecked_mut(i) = e.count;
            *self.k_sigma.get_unchecked_mut(i) = e.k_sigma;
        }
    }

    /// Writes the four points `at`'s estimates, all of the quadric `q`: four lanes at once when the points are
    /// consecutive.
    #[inline(always)]
    fn put_run(&mut self, at: [usize; 4], lanes: &LaneEstimates<4>, q: &Quadric) {
        let i = at[0];
        if at[3] != i + 3 || i + 4 > self.n.len() {
            at.iter().enumerate().for_each(|(lane, &j)| self.put(j, lanes.estimate(lane, q)));
            return;
        }
        let block = i..i + 4;
        for (lane, (n, d1)) in self.n[block.clone()].iter_mut().zip(&mut self.d1[block.clone()]).enumerate() {
            *n = [lanes.n[0][lane], lanes.n[1][lane], lanes.n[2][lane]];
            *d1 = [lanes.d1[0][lane], lanes.d1[1][lane], lanes.d1[2][lane]];
        }
        self.k1[block.clone()].copy_from_slice(&lanes.k1);
        self.k2[block.clone()].copy_from_slice(&lanes.k2);
        self.k_sigma[block.clone()].copy_from_slice(&lanes.k_sigma);
        self.quality[block.clone()].fill(q.quality);
        self.neighbours[block].fill(q.count);
    }
}

fn dist2(a: &[f32; 3], b: &[f32; 3]) -> f32 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A reproducible uniform sequence in [0, 1) (an LCG's top 53 bits).
    fn uniform(mut seed: u64) -> impl FnMut() -> f64 {
        move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    #[test]
    fn the_centroid_grid_finds_what_the_kd_tree_finds() {
        // Clouds of surfaces, noise slabs and scattered points; points exactly r apart along an axis and on cube
        // boundaries; repeats; points 2²¹ cubes apart (their cubes share a key) and at coordinates whose cubes
        // saturate i64: each radius query gives the same set as kiddo's, each point once.
        let mut rnd = uniform(13);
        let r = 0.02f32;
        let mut pts: Vec<[f32; 3]> = Vec::new();
        for _ in 0..3000 {
            let (x, y) = (rnd() as f32 * 0.3, rnd() as f32 * 0.3);
            pts.push([x, y, 1.0 + 0.01 * (20.0 * x).sin()]);
            pts.push([x, y + 0.5, 2.0 + 0.06 * (rnd() as f32 - 0.5)]);
            pts.push([rnd() as f32 - 0.5, rnd() as f32 - 0.5, 3.0 * rnd() as f32]);
        }
        let cube = r as f64 * (1.0 + 1e-6);
        for k in 0..20 {
            let x = (k as f64 * cube) as f32;
            pts.extend([[x, 0.0, 0.5], [x + r, 0.0, 0.5], [x, r, 0.5], [x, 0.0, 0.5 + r], [x, 0.0, 0.5]]);
        }
        let far = (cube * (1u64 << CUBE_BITS) as f64) as f32;
        pts.extend([[0.01, 0.01, 1.0], [0.01 + far, 0.01, 1.0], [0.01, 0.01 - far, 1.0 + far]]);
        pts.extend([[3e38, 3e38, 3e38], [3e38, 3e38, 3e38], [-3e38, 0.0, 1.0], [3.0e38, 3e38, 2.9e38]]);
        // Pairs r (1 ± 1e-6) apart in every direction, across cube faces, edges and corners (the skipped cubes'
        // bound), near the origin and 1 km out (where an f32 step is 6e-5 m).
        for k in 0..4000 {
            let at = if k % 4 == 0 { 1000.0 } else { 1.0 };
            let q = [at * (1.0 + rnd()), rnd(), 1.0 + rnd()];
            let u = Vector3::new(rnd() - 0.5, rnd() - 0.5, rnd() - 0.5).normalize();
            let d = r as f64 * (1.0 + 2e-6 * (rnd() - 0.5));
            pts.push(q.map(|x| x as f32));
            pts.push([0, 1, 2].map(|a| (q[a] + d * u[a]) as f32));
        }
        let grid = CentroidGrid::new(&pts, r);
        let tree: ImmutableKdTree<f32, 3> = ImmutableKdTree::new_from_slice(&pts);
        let mut checked = Vec::new();
        // As `estimate` reads it: queries in the grid's order, the neighbours of the first of each run of one key.
        // Each point, and a point up to r off it (seeds lie between the points).
        let off: Vec<[f32; 3]> =
            (0..pts.len()).map(|_| [0; 3].map(|_| ((rnd() - 0.5) * 1.1 * r as f64) as f32)).collect();
        for pass in 0..2 {
            let mut near = (u64::MAX, [(0, 0); 27]);
            for k in 0..pts.len() {
                let i = grid.order[k] as usize;
                assert_eq!(grid.sorted[k], pts[i]);
                let q = if pass == 0 { pts[i] } else { [0, 1, 2].map(|a| pts[i][a] + off[i][a]) };
                let c = grid.cube(&q);
                if CentroidGrid::key(c) != near.0 {
                    near = (CentroidGrid::key(c), grid.neighbour_runs(c));
                }
                let mut got = Vec::new();
                grid.within(&q, c, &near.1, r * r, |m| got.push(grid.order[m] as usize));
                let mut want: Vec<usize> =
                    tree.within_unsorted::<SquaredEuclidean>(&q, r * r).iter().map(|nb| nb.item as usize).collect();
                got.sort_unstable();
                want.sort_unstable();
                assert_eq!(got, want, "query {i} (pass {pass}) at {q:?}");
                if pass == 0 {
                    checked.push((i, got.len()));
                }
            }
        }
        // Every point queried once.
        checked.sort_unstable();
        assert!(checked.iter().enumerate().all(|(n, &(i, _))| n == i) && checked.len() == pts.len());
        let found: usize = checked.iter().map(|c| c.1).sum();
        assert!(found > 10 * pts.len(), "{found} neighbours in all");
    }

    #[test]
    fn the_kd_tree_path_s_patches_of_points_and_of_voxels_give_a_sphere_s_curvature() {
        // A sphere of radius 50 mm seen from 0.3 m (424 px focal length), every pixel and every third: the seeds
        // density picks voxels for the first and points for the second, and either kind of patch, on either
        // cloud, gives the curvature 20 1/m within 2 % (median) and the normal within 0.5° on the sphere's middle.
        let (zc, rs, f) = (0.3f64, 0.05f64, 424.0f64);
        for (step, auto_points) in [(1, false), (3, true)] {
            let mut pts = Vec::new();
            for v in (0..200).step_by(step) {
                for u in (0..200).step_by(step) {
                    let d = Vector3::new((u as f64 + 0.5 - 100.0) / f, (v as f64 + 0.5 - 100.0) / f, 1.0).normalize();
                    let b = d.z * zc;
                    let disc = b * b - (zc * zc - rs * rs);
                    if disc > 0.0 {
                        let p = d * (b - disc.sqrt());
                        pts.push([p.x as f32, p.y as f32, p.z as f32]);
                    }
                }
            }
            let cloud = PointCloud::from_positions(pts);
            let params = GeometryParams::default();
            let seeds = filter::voxel_slots(&cloud.positions, SEED_SPACING * 0.01).1;
            assert_eq!(
                (cloud.len() as f64) < SPARSE_SEED * seeds as f64,
                auto_points,
                "{} points, {seeds} seeds",
                cloud.len()
            );
            for points in [false, true] {
                let g = estimate_radius(&cloud, 0.01, &params, Some(points));
                let (mut errs, mut worst_normal) = (Vec::new(), 0.0f64);
                for (i, p) in cloud.positions.iter().enumerate() {
                    if (p[0] as f64).hypot(p[1] as f64) > 0.025 {
                        continue;
                    }
                    assert!(g.k1[i].is_finite(), "step {step}, points {points}: no estimate at {p:?}");
                    errs.push(((g.k1[i] + g.k2[i]) as f64 / 2.0 - 1.0 / rs).abs() * rs);
                    let out = (Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64 - zc)).normalize();
                    let n = Vector3::new(g.normals[i][0] as f64, g.normals[i][1] as f64, g.normals[i][2] as f64);
                    worst_normal = worst_normal.max(n.dot(&out).clamp(-1.0, 1.0).acos().to_degrees());
                }
                errs.sort_by(f64::total_cmp);
                let median = errs[errs.len() / 2];
                assert!(errs.len() > 100 && median < 0.02, "step {step}, points {points}: median error {median}");
                assert!(worst_normal < 0.5, "step {step}, points {points}: normal {worst_normal}°");
            }
        }
    }

    /// A rotation about a random axis by a random angle (four draws of `rnd`).
    fn random_rotation(rnd: &mut impl FnMut() -> f64) -> nalgebra::Rotation3<f64> {
        let axis = Vector3::new(rnd() - 0.5, rnd() - 0.5, rnd() - 0.5).normalize();
        nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), 6.0 * rnd())
    }

    /// The symmetric matrix with eigenvalues `l` along `rot`'s columns.
    fn with_spectrum(rot: &nalgebra::Rotation3<f64>, l: [f64; 3]) -> Matrix3<f64> {
        rot.matrix() * Matrix3::from_diagonal(&Vector3::from(l)) * rot.matrix().transpose()
    }

    #[test]
    fn least_axis_is_the_smallest_eigenvector_and_falls_back_when_none_stands_out() {
        // Random rotations of diag(λ₀, λ₁, λ₂) with λ₀/λ₁ from 1e-9 to 0.5 (the fallback's range included), and a
        // rank-one matrix (a line: no plane).
        let mut rnd = uniform(7);
        for i in 0..500 {
            let rot = random_rotation(&mut rnd);
            let l1 = 1e-4 * (1.0 + rnd());
            let l0 = l1 * 10f64.powf(-9.0 + 8.7 * (i as f64 / 500.0));
            let a = with_spectrum(&rot, [l0, l1, l1 * (1.0 + 3.0 * rnd())]);
            let want = rot.matrix().column(0).into_owned();
            let got = least_axis(&a);
            assert!(1.0 - got.dot(&want).abs() < 5e-13, "{i}: λ₀/λ₁ {:.1e}, {got:?} vs {want:?}", l0 / l1);
        }
        let line = Vector3::new(0.0, 0.6, 0.8);
        let got = least_axis(&(line * line.transpose()));
        assert!(got.dot(&line).abs() < 1e-9 && (got.norm() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn a_scatter_that_noise_dominates_takes_its_least_axis_from_the_closed_form() {
        // Every eigenvalue above the plane test's bound (a far wall's patch): λ₀'s axis to ~ε over the gap, as the
        // full decomposition gives it; a pair closer than the closed form's bound (no single least axis) goes to
        // the full decomposition, which answers within the pair's plane.
        let mut rnd = uniform(11);
        for i in 0..2000 {
            let rot = random_rotation(&mut rnd);
            let l1 = 1e-4 * (1.0 + rnd());
            let l0 = if i % 4 == 0 { l1 * (1.0 - 1e-5 * rnd()) } else { l1 * (0.2 + 0.79 * rnd()) };
            let l2 = l1 * (1.01 + rnd());
            let a = with_spectrum(&rot, [l0, l1, l2]);
            let tr = l0 + l1 + l2;
            assert!(l0 > 1.01 * PLANE_RAYLEIGH * tr);
            let got = least_axis(&a);
            assert!((got.norm() - 1.0).abs() < 1e-12);
            if i % 4 == 0 {
                assert!(got.dot(&rot.matrix().column(2)).abs() < 1e-9, "{i}: not in the pair's plane");
            } else {
                let off = got.cross(&rot.matrix().column(0)).norm();
                assert!(off < 50.0 * f64::EPSILON * l2 / (l1 - l0), "{i}: λ₀/λ₁ {:.3}, off by {off:e}", l0 / l1);
                assert!(got.cross(&full_least_axis(&a)).norm() < 1e-12);
            }
        }
    }

    #[test]
    fn a_point_the_noise_carried_off_is_served_if_it_lies_near_the_fitted_surface() {
        // A noisy 20 mm patch of the plane z = 1 (heights within ±6 mm of it, rms ~3.5 mm): a point 5 mm along the
        // plane from the fit's origin and 8 mm off it is past an 8 mm bound but within 3 rms of the surface; 30 mm
        // off the plane (another surface), or 9 mm from the origin along it, it is not served.
        let pts: Vec<[f32; 3]> = (0..400)
            .map(|i| {
                let (x, y) = ((i % 20) as f32 * 0.001 - 0.0095, (i / 20) as f32 * 0.001 - 0.0095);
                [x, y, 1.0 + 0.006 * ((i * 7919 % 21) as f32 / 10.0 - 1.0)]
            })
            .collect();
        let q = fit_quadric(&[0.0, 0.0, 1.0], &pts, &[0.0, 0.0, 0.0], 10).expect("a fit");
        assert!(q.rms > 0.003 && q.rms < 0.004, "rms {}", q.rms);
        let bound2 = 0.008f64.powi(2);
        let at = |x: f64, z: f64| q.serves(&Vector3::new(x, 0.0, 1.0 + z), bound2);
        assert!(at(0.005, 0.0) && at(0.005, 0.006), "within the bound");
        assert!(at(0.005, 0.008) && at(0.005, -0.008), "the noise carried it past the bound");
        assert!(!at(0.005, 0.03) && !at(0.005, -0.03), "another surface");
        assert!(!at(0.009, 0.0), "too far along the plane");
    }

    #[test]
    fn on_a_noisy_plane_each_cell_s_pixels_keep_its_fit() {
        // A frontal plane at 1.75 m seen at 424 px focal length, a depth image in mm with σ = 10 mm of depth noise (a
        // D435's at 1.6 m): the noise carries some pixel of most cells past the 3 px cell's distance bound (~17 mm),
        // yet they lie near the cell's surface, so a cell's pixels take its one fit and report its one neighbour
        // count. Measured: 92 % of the cells (the rest are cells whose range of depths marks them as a depth edge, or fits
        // that the noise tilted); without the rule 60 %, the others mixing neighbours' fits and single-pixel patches.
        let (w, h, f, z) = (120usize, 120usize, 424.0f64, 1.75f64);
        const SIGMA: f64 = 0.010;
        let mut u = uniform(3);
        let depth: Vec<u16> = (0..w * h)
            .map(|_| {
                let g = (-2.0 * (1.0 - u()).ln()).sqrt() * (std::f64::consts::TAU * u()).cos();
                ((z + SIGMA * g) * 1000.0).round() as u16
            })
            .collect();
        let intr =
            crate::cloud::Intrinsics { fx: f, fy: f, cx: 59.5, cy: 59.5, depth_scale: 0.001, width: w, height: h };
        let cloud = crate::cloud::io::depth_to_cloud(&depth, w, h, &intr);
        let g = estimate_organized(&cloud, &GeometryParams::default());
        let stride = (ORGANIZED_SEED_SPACING as f64 * 0.02 * f / z).floor() as usize;
        assert_eq!(stride, 3);
        let (mut cells, mut one_fit) = (0, 0);
        for cy in 0..h / stride {
            for cx in 0..w / stride {
                let counts: Vec<u32> = (0..stride * stride)
                    .map(|k| g.neighbours[(cy * stride + k / stride) * w + cx * stride + k % stride])
                    .collect();
                cells += 1;
                one_fit += counts.iter().all(|&c| c == counts[0] && c > 0) as usize;
            }
        }
        let share = one_fit as f64 / cells as f64;
        assert!(share > 0.9, "{one_fit} of {cells} cells report one fit");
    }

    #[test]
    fn the_fill_by_cells_gives_the_fill_by_rows_bits_in_either_build() {
        // The lab scene (stride 3 at its median depth: cells of 9 pixels, depth edges, far noisy walls), a real
        // RealSense frame, and both at r = 10 mm (stride 1-2): every field of every pixel as the row fill gives it,
        // in the AVX2 build (eight lanes where the CPU has them) and the portable one (four).
        let files = ["data/star24c-lab-depth.png", "../shared/real/6dof_graspnet/white_bowl-depth.png"];
        for file in files {
            let cloud = crate::cloud::io::read(std::path::Path::new(file), None).expect(file);
            for r in [0.02, 0.01] {
                let params = GeometryParams { neighbourhood: Neighbourhood::Radius(r), ..Default::default() };
                let by_rows = Workspace { fill_by_rows: true, ..Workspace::new(Isa::Portable) }
                    .estimate_organized(&cloud, &params)
                    .clone();
                let bits = |g: &LocalGeometry| -> Vec<u32> {
                    let f = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                    let flat = |v: &[[f32; 3]]| v.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
                    [flat(&g.normals), f(&g.k1), f(&g.k2), flat(&g.d1), f(&g.quality), g.neighbours.clone()]
                        .into_iter()
                        .chain([f(&g.curvature_sigma)])
                        .flatten()
                        .collect()
                };
                let want = bits(&by_rows);
                assert!(by_rows.k1.iter().filter(|k| k.is_finite()).count() > cloud.len() / 4, "{file}: estimates");
                for isa in [Isa::Portable, Isa::Detect] {
                    let got = bits(Workspace::new(isa).estimate_organized(&cloud, &params));
                    let first = got.iter().zip(&want).position(|(a, b)| a != b);
                    assert!(first.is_none(), "{file}, r {r}, {isa:?}: first difference at word {first:?}");
                }
            }
        }
    }

    #[test]
    fn sub_cells_give_the_patches_of_the_pixels_they_hold() {
        // Real RealSense frames (17 px cells at r = 20 mm, 8-9 px at 10 mm) and a synthetic close-up: a patch
        // reading a depth-edge cell by its sub-cells takes the same points as reading it pixel by pixel, only
        // summed in another order, so every estimate agrees to rounding (amplified where a patch is ill-conditioned:
        // 2e-5 rad measured) and the same pixels get one.
        let files = [
            "../shared/real/6dof_graspnet/blue_mug-depth.png",
            "../shared/real/6dof_graspnet/green_bowl-depth.png",
            "data/star13b-cone-depth.png",
        ];
        for file in files {
            let cloud = crate::cloud::io::read(std::path::Path::new(file), None).expect(file);
            for r in [0.02, 0.01] {
                let params = GeometryParams { neighbourhood: Neighbourhood::Radius(r), ..Default::default() };
                let by_pixels = Workspace { no_sub_cells: true, ..Workspace::default() }
                    .estimate_organized(&cloud, &params)
                    .clone();
                let mut ws = Workspace::default();
                let by_subs = ws.estimate_organized(&cloud, &params).clone();
                assert!(!ws.subs.is_empty(), "{file}, r {r}: no sub-cells");
                let (mut changed, mut worst_angle, mut worst_k) = (0, 0.0f64, 0.0f64);
                for i in 0..cloud.len() {
                    let (a, b) = ((by_pixels.normals[i], by_pixels.k1[i]), (by_subs.normals[i], by_subs.k1[i]));
                    assert_eq!(a.1.is_finite(), b.1.is_finite(), "{file}, r {r}: pixel {i} estimated by one only");
                    if !a.1.is_finite() || a == b {
                        continue;
                    }
                    changed += 1;
                    let (na, nb) = (Vector3::from(a.0).cast::<f64>(), Vector3::from(b.0).cast::<f64>());
                    worst_angle = worst_angle.max(na.cross(&nb).norm().asin());
                    let (ka, kb) = ([a.1, by_pixels.k2[i]], [b.1, by_subs.k2[i]]);
                    for (x, y) in ka.iter().zip(&kb) {
                        worst_k = worst_k.max(((x - y).abs() / x.abs().max(y.abs()).max(1.0)) as f64);
                    }
                }
                eprintln!(
                    "{file}, r {r}: {changed} estimates differ in their bits; worst {worst_angle:.1e} rad, {worst_k:.1e}"
                );
                assert!(worst_angle < 1e-4 && worst_k < 1e-3, "{file}, r {r}: {worst_angle} rad, κ {worst_k}");
            }
        }
    }

    /// The scalar form of [`Quadric::at4`], one point at a time, as the planner had it before the lanes.
    fn scalar_at(this: &Quadric, q: &[f32; 3]) -> Estimate {
        let o = &this.origin;
        let d = Vector3::new((q[0] as f64 - o.x) as f32, (q[1] as f64 - o.y) as f32, (q[2] as f64 - o.z) as f32);
        let (x, y) = (d.dot(&this.u), d.dot(&this.v));
        let [a, b, c, dx0, dy0] = this.coef;
        let (hx, hy) = (2.0 * a * x + b * y + dx0, b * x + 2.0 * c * y + dy0);
        // First fundamental form (E, F, G), whose determinant is g², and the second ∇²h / g; the shape operator
        // W = I⁻¹ II (similar to a symmetric matrix, so its eigenvalues are real) is then adj(I) ∇²h / g³.
        let ig = 1.0 / (1.0 + hx * hx + hy * hy).sqrt();
        let ig3 = ig * ig * ig;
        let (e, f, gg) = (1.0 + hx * hx, hx * hy, 1.0 + hy * hy);
        let (w00, w01) = ((gg * 2.0 * a - f * b) * ig3, (gg * b - f * 2.0 * c) * ig3);
        let (w10, w11) = ((e * b - f * 2.0 * a) * ig3, (e * 2.0 * c - f * b) * ig3);
        let (tr, det) = (w00 + w11, w00 * w11 - w01 * w10);
        let disc = (0.25 * tr * tr - det).max(0.0).sqrt();
        let (e_hi, e_lo) = (0.5 * tr + disc, 0.5 * tr - disc);
        // k = −eig: the surface bending away from n (h decreasing) is convex, positive.
        let (k1, k2) = (-e_lo, -e_hi);
        // k1's direction in the tangent plane: a column of W − e_lo·I's adjugate (the longer; any length, as
        // the 3-D direction is normalised below).
        let (c1, c2) = ((w01, e_lo - w00), (e_lo - w11, w10));
        let (n1, n2) = (c1.0 * c1.0 + c1.1 * c1.1, c2.0 * c2.0 + c2.1 * c2.1);
        let dir = if n1.max(n2) > 1e-20 * (tr * tr + 1e-30) { if n1 >= n2 { c1 } else { c2 } } else { (1.0, 0.0) };
        let d3 = (this.u * dir.0 + this.v * dir.1 + this.n * (hx * dir.0 + hy * dir.1)).normalize();
        let nf = (this.n - this.u * hx - this.v * hy) * ig;
        let k_max = k1.abs().max(k2.abs());
        let truncation = k_max * (k_max * this.extent).powi(2) / 4.0;
        Estimate {
            n: nf.into(),
            k1,
            k2,
            d1: d3.into(),
            quality: this.quality,
            count: this.count,
            k_sigma: (this.k_sigma * this.k_sigma + truncation * truncation).sqrt(),
        }
    }

    #[test]
    fn four_lanes_give_the_scalar_evaluations_bits() {
        // Random quadrics (umbilic and flat ones among them, where k1's direction falls back to u) at random points,
        // four different quadrics at a time: every field of every estimate bit for bit as the scalar form gives it,
        // and as one quadric alone in every lane (`at`) does.
        let mut u = uniform(11);
        let mut rnd = || u() - 0.5;
        let quadrics: Vec<Quadric> = (0..400)
            .map(|i| {
                let n = Vector3::new(rnd(), rnd(), rnd() - 1.0).normalize();
                let (u, v) = tangent_basis(&n);
                let k = 40.0 * rnd() as f32;
                let coef = match i % 4 {
                    0 => [k, 0.0, k, 0.0, 0.0],
                    1 => [0.0; 5],
                    _ => [k, 30.0 * rnd() as f32, 40.0 * rnd() as f32, rnd() as f32, rnd() as f32],
                };
                Quadric {
                    origin: Vector3::new(rnd(), rnd(), 1.0 + rnd()),
                    u: u.cast(),
                    v: v.cast(),
                    n: n.cast(),
                    coef,
                    height0: 0.0,
                    rms: 0.0,
                    quality: rnd() as f32,
                    count: i,
                    k_sigma: rnd().abs() as f32,
                    extent: 0.02,
                }
            })
            .collect();
        let points: Vec<[f32; 3]> = quadrics
            .iter()
            .map(|q| {
                [
                    (q.origin.x + 0.03 * rnd()) as f32,
                    (q.origin.y + 0.03 * rnd()) as f32,
                    (q.origin.z + 0.03 * rnd()) as f32,
                ]
            })
            .collect();
        let bits = |e: &Estimate| {
            let mut b: Vec<u32> = e.n.iter().chain(&e.d1).map(|x| x.to_bits()).collect();
            b.extend([e.k1, e.k2, e.quality, e.k_sigma].map(f32::to_bits));
            b.push(e.count);
            b
        };
        for i in (0..400).step_by(4) {
            let idx = [i, (i + 101) % 400, (i + 202) % 400, (i + 303) % 400];
            let four = Quadric::at4(idx.map(|j| &quadrics[j]), idx.map(|j| &points[j]));
            for (k, &j) in idx.iter().enumerate() {
                assert_eq!(bits(&four[k]), bits(&scalar_at(&quadrics[j], &points[j])), "quadric {j}");
                assert_eq!(bits(&four[k]), bits(&quadrics[j].at(&points[j])), "quadric {j} alone");
            }
            // One quadric in every lane (a cell's run of pixels), each at another quadric's point.
            let one = Quadric::at4([&quadrics[i]; 4], idx.map(|j| &points[j]));
            for (k, &j) in idx.iter().enumerate() {
                assert_eq!(bits(&one[k]), bits(&scalar_at(&quadrics[i], &points[j])), "quadric {i} at point {j}");
            }
        }
    }
}
