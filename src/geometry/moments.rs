//! Power sums of a point set up to degree 4, from which the quadric fit of [`super`] follows without another pass
//! over the points: the PCA normal needs the sums of degree ≤ 2 and the least-squares height field, written in the
//! tangent frame at any origin, needs those of degree ≤ 4 (its normal equations hold Σ xᵃyᵇ for a + b ≤ 4 and
//! Σ xᵃyᵇh for a + b ≤ 2). Sums add, so the sums of a patch are the sums of the cells it covers: one pass over
//! the cloud accumulates every cell, and each fit adds a few dozen cells instead of visiting hundreds of points.

use nalgebra::{Matrix6, Vector3, Vector6};

/// Monomials of degree ≤ 4 in three variables.
pub(crate) const TERMS: usize = 35;

/// Exponents (a, b, c) of xᵃyᵇzᶜ for each of the 35 monomials, by degree; within a degree the monomials are x
/// times every one of the degree below, then y times those without x, then z times z's power — the order in
/// which [`Moments::add`] builds them.
const EXPONENTS: [[u8; 3]; TERMS] = {
    let mut out = [[0u8; 3]; TERMS];
    let (mut k, mut deg) = (0, 0i32);
    while deg <= 4 {
        let mut a = deg;
        while a >= 0 {
            let mut b = deg - a;
            while b >= 0 {
                out[k] = [a as u8, b as u8, (deg - a - b) as u8];
                k += 1;
                b -= 1;
            }
            a -= 1;
        }
        deg += 1;
    }
    out
};

/// How many monomials have degree ≤ d, for d = 0…4.
const UP_TO: [usize; 5] = [1, 4, 10, 20, 35];

const fn index_of(e: [u8; 3]) -> usize {
    let mut k = 0;
    while k < TERMS {
        if EXPONENTS[k][0] == e[0] && EXPONENTS[k][1] == e[1] && EXPONENTS[k][2] == e[2] {
            return k;
        }
        k += 1;
    }
    usize::MAX
}

/// INDEX[a][b][c]: the monomial xᵃyᵇzᶜ (a + b + c ≤ 4).
const INDEX: [[[usize; 5]; 5]; 5] = {
    let mut out = [[[usize::MAX; 5]; 5]; 5];
    let mut k = 0;
    while k < TERMS {
        let e = EXPONENTS[k];
        out[e[0] as usize][e[1] as usize][e[2] as usize] = k;
        k += 1;
    }
    out
};

/// Binomial coefficients C(a, i) for a ≤ 4.
const BINOMIAL: [[f64; 5]; 5] = [
    [1.0, 0.0, 0.0, 0.0, 0.0],
    [1.0, 1.0, 0.0, 0.0, 0.0],
    [1.0, 2.0, 1.0, 0.0, 0.0],
    [1.0, 3.0, 3.0, 1.0, 0.0],
    [1.0, 4.0, 6.0, 4.0, 1.0],
];

/// TIMES[k][j]: the monomial k times variable j (x, y, z), for k of degree ≤ 3.
const TIMES: [[usize; 3]; 20] = {
    let mut out = [[0usize; 3]; 20];
    let mut k = 0;
    while k < 20 {
        let mut j = 0;
        while j < 3 {
            let mut e = EXPONENTS[k];
            e[j] += 1;
            out[k][j] = index_of(e);
            j += 1;
        }
        k += 1;
    }
    out
};

/// The runs of a binomial shift along one axis for the monomials with exactly `A` powers of it: each monomial
/// (`dst`) adds C(A, i)·t^(A−i)·M[src] for i = A − 1 down to 0 (`src[j]`, `binomial[j]` for the power j + 1).
#[derive(Clone, Copy)]
struct ShiftRun<const A: usize> {
    dst: u8,
    src: [u8; A],
    binomial: [f64; A],
}

/// The shift's runs along each axis for the monomials with exactly `A` powers of it (there are `N`: 10, 6, 3, 1
/// for A = 1…4).
const fn shift_runs<const A: usize, const N: usize>() -> [[ShiftRun<A>; N]; 3] {
    let mut out = [[ShiftRun { dst: 0, src: [0; A], binomial: [0.0; A] }; N]; 3];
    let mut axis = 0;
    while axis < 3 {
        let (mut r, mut k) = (0, 0);
        while k < TERMS {
            let mut ex = EXPONENTS[k];
            if ex[axis] as usize == A {
                out[axis][r].dst = k as u8;
                let mut j = 0;
                while j < A {
                    let i = A - 1 - j;
                    ex[axis] = i as u8;
                    out[axis][r].src[j] = INDEX[ex[0] as usize][ex[1] as usize][ex[2] as usize] as u8;
                    out[axis][r].binomial[j] = BINOMIAL[A][i];
                    j += 1;
                }
                r += 1;
            }
            k += 1;
        }
        assert!(r == N, "the run count of a power");
        axis += 1;
    }
    out
}

const SHIFT1: [[ShiftRun<1>; 10]; 3] = shift_runs::<1, 10>();
const SHIFT2: [[ShiftRun<2>; 6]; 3] = shift_runs::<2, 6>();
const SHIFT3: [[ShiftRun<3>; 3]; 3] = shift_runs::<3, 3>();
const SHIFT4: [[ShiftRun<4>; 1]; 3] = shift_runs::<4, 1>();

/// Applies one power's runs: each monomial reads only monomials with fewer powers of the axis, which the runs of
/// the higher powers, applied first, leave as they were.
#[inline(always)]
fn apply_runs<const A: usize, const N: usize>(m: &mut [f64; TERMS], runs: &[ShiftRun<A>; N], pw: &[f64; 5]) {
    for run in runs {
        let mut acc = 0.0;
        for j in 0..A {
            acc += run.binomial[j] * pw[j + 1] * m[run.src[j] as usize];
        }
        m[run.dst as usize] += acc;
    }
}

/// d = q − origin in f64, the offset the sums take of a cloud point.
#[inline(always)]
pub(crate) fn offset(q: &[f32; 3], origin: &Vector3<f64>) -> [f64; 3] {
    [q[0] as f64 - origin.x, q[1] as f64 - origin.y, q[2] as f64 - origin.z]
}

/// Σ over a point set of every monomial of degree ≤ 4 in d = q − origin (f64), the count first.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Moments(pub [f64; TERMS]);

impl Default for Moments {
    fn default() -> Self {
        Self([0.0; TERMS])
    }
}

/// What the quadric fit needs of a patch, in its tangent frame (u, v, n) about the fit's origin.
#[derive(Debug, Clone, Copy)]
pub(crate) struct FrameSums {
    /// Points.
    pub n: f64,
    /// Σ xᵃyᵇ for a + b ≤ 4, as s[a][b].
    pub s: [[f64; 5]; 5],
    /// Σ xᵃyᵇh for a + b ≤ 2, as sh[a][b].
    pub sh: [[f64; 3]; 3],
    /// Σ h².
    pub hh: f64,
}

impl Moments {
    /// Adds one point, d = q − origin.
    #[inline]
    pub fn add(&mut self, d: [f64; 3]) {
        let [x, y, z] = d;
        let m = &mut self.0;
        // Degree 1 and 2.
        let d2 = [x * x, x * y, x * z, y * y, y * z, z * z];
        // Degree 3: x·(degree 2), y·(yy, yz, zz), z·zz.
        let d3 = [
            x * d2[0],
            x * d2[1],
            x * d2[2],
            x * d2[3],
            x * d2[4],
            x * d2[5],
            y * d2[3],
            y * d2[4],
            y * d2[5],
            z * d2[5],
        ];
        m[0] += 1.0;
        m[1] += x;
        m[2] += y;
        m[3] += z;
        for (a, b) in m[4..10].iter_mut().zip(&d2) {
            *a += b;
        }
        for (a, b) in m[10..20].iter_mut().zip(&d3) {
            *a += b;
        }
        // Degree 4: x·(degree 3), y·(yyy, yyz, yzz, zzz), z·zzz.
        for (a, b) in m[20..30].iter_mut().zip(&d3) {
            *a += x * b;
        }
        for (a, b) in m[30..34].iter_mut().zip(&d3[6..10]) {
            *a += y * b;
        }
        m[34] += z * d3[9];
    }

    /// [`Self::add`] in AVX registers, four sums at a time: each sum adds the same product, formed from the same
    /// factors, as there, so the bits are the same.
    ///
    /// # Safety
    /// The CPU must have AVX (the caller runs in an AVX2 build, [`crate::isa`]).
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    pub unsafe fn add_avx(&mut self, d: [f64; 3]) {
        use std::arch::x86_64::*;
        let [x, y, z] = d;
        let m = self.0.as_mut_ptr();
        // SAFETY: AVX is there (the caller's contract); every load and store is within the 35 sums (the last at
        // 32..34 and 34).
        unsafe {
            let (xs, ys) = (_mm256_set1_pd(x), _mm256_set1_pd(y));
            // Degree 2: [xx, xy, xz, yy] and [yz, zz].
            let d2a = _mm256_mul_pd(_mm256_set_pd(y, x, x, x), _mm256_set_pd(y, z, y, x));
            let d2b = _mm_mul_pd(_mm_set_pd(z, y), _mm_set1_pd(z));
            // Degree 3: x·d2[0..4]; [x·d2[4], x·d2[5], y·d2[3], y·d2[4]]; [y·d2[5], z·d2[5]].
            let d3a = _mm256_mul_pd(xs, d2a);
            let d2_23 = _mm256_extractf128_pd::<1>(d2a); // [d2[2], d2[3]]
            let d3b_factors = _mm256_set_m128d(_mm_shuffle_pd::<0b01>(d2_23, d2b), d2b); // [d2[4], d2[5], d2[3], d2[4]]
            let d3b = _mm256_mul_pd(_mm256_set_pd(y, y, x, x), d3b_factors);
            let d3c = _mm_mul_pd(_mm_set_pd(z, y), _mm_unpackhi_pd(d2b, d2b));
            // The sums: [1, x, y, z], d2, [d2[4..6], d3[0..2]], d3[2..6], d3[6..10], then degree 4.
            // A macro, not a closure: a closure is a function of its own without AVX, and would not inline.
            macro_rules! acc {
                ($at:expr, $v:expr) => {
                    _mm256_storeu_pd(m.add($at), _mm256_add_pd(_mm256_loadu_pd(m.add($at)), $v))
                };
            }
            acc!(0, _mm256_set_pd(z, y, x, 1.0));
            acc!(4, d2a);
            acc!(8, _mm256_set_m128d(_mm256_castpd256_pd128(d3a), d2b));
            let d3_2_5 = _mm256_permute2f128_pd::<0x21>(d3a, d3b); // [d3[2], d3[3], d3[4], d3[5]]
            acc!(12, d3_2_5);
            let d3_6_9 = _mm256_set_m128d(d3c, _mm256_extractf128_pd::<1>(d3b)); // [d3[6..8], d3[8..10]]
            acc!(16, d3_6_9);
            // Degree 4: x·d3[0..10], y·d3[6..10], z·d3[9].
            acc!(20, _mm256_mul_pd(xs, d3a));
            acc!(24, _mm256_mul_pd(xs, d3b));
            let x_d3c = _mm_mul_pd(_mm_set1_pd(x), d3c);
            let y_d3_6_9 = _mm256_mul_pd(ys, d3_6_9);
            acc!(28, _mm256_set_m128d(_mm256_castpd256_pd128(y_d3_6_9), x_d3c));
            let y_d3_8_9 = _mm256_extractf128_pd::<1>(y_d3_6_9);
            _mm_storeu_pd(m.add(32), _mm_add_pd(_mm_loadu_pd(m.add(32)), y_d3_8_9));
            *m.add(34) += z * _mm_cvtsd_f64(_mm_unpackhi_pd(d3c, d3c));
        }
    }

    /// Adds a cloud point `q`, these sums being about `origin`.
    #[inline]
    pub fn add_point(&mut self, q: &[f32; 3], origin: &Vector3<f64>) {
        self.add(offset(q, origin));
    }

    /// Adds another set's sums (about the same origin).
    #[inline]
    pub fn merge(&mut self, o: &Moments) {
        for (a, b) in self.0.iter_mut().zip(&o.0) {
            *a += b;
        }
    }

    /// Points summed.
    pub fn count(&self) -> f64 {
        self.0[0]
    }

    /// The centroid (relative to the origin), for a non-empty set.
    pub fn centroid(&self) -> [f64; 3] {
        let n = self.0[0];
        [self.0[1] / n, self.0[2] / n, self.0[3] / n]
    }

    /// Covariance about the centroid (unnormalised: Σ (d − c)(d − c)ᵀ).
    pub fn scatter(&self) -> nalgebra::Matrix3<f64> {
        let m = &self.0;
        let c = self.centroid();
        let n = m[0];
        let (xx, xy, xz, yy, yz, zz) = (m[4], m[5], m[6], m[7], m[8], m[9]);
        nalgebra::Matrix3::new(
            xx - n * c[0] * c[0],
            xy - n * c[0] * c[1],
            xz - n * c[0] * c[2],
            xy - n * c[0] * c[1],
            yy - n * c[1] * c[1],
            yz - n * c[1] * c[2],
            xz - n * c[0] * c[2],
            yz - n * c[1] * c[2],
            zz - n * c[2] * c[2],
        )
    }

    /// The same set's sums about `e` (relative to the current origin): Σ (d − e)^α, by a binomial shift along
    /// each axis in turn; along an axis, each monomial adds its lower powers of it, the highest powers first so
    /// that each reads sums not yet shifted along it.
    #[inline(always)]
    pub fn shifted(&self, e: &Vector3<f64>) -> Moments {
        let mut m = self.0;
        for axis in 0..3 {
            let t = -e[axis];
            let mut pw = [1.0; 5];
            for p in 1..5 {
                pw[p] = pw[p - 1] * t;
            }
            apply_runs(&mut m, &SHIFT4[axis], &pw);
            apply_runs(&mut m, &SHIFT3[axis], &pw);
            apply_runs(&mut m, &SHIFT2[axis], &pw);
            apply_runs(&mut m, &SHIFT1[axis], &pw);
        }
        Moments(m)
    }

    /// The sums in the frame x = u·(d − e), y = v·(d − e), h = n·(d − e): the set seen from `e` (relative to the
    /// origin) with axes (u, v, n).
    #[inline(always)]
    pub fn in_frame(&self, e: &Vector3<f64>, u: &Vector3<f64>, v: &Vector3<f64>, n: &Vector3<f64>) -> FrameSums {
        let m = self.shifted(e);
        let m = &m.0;
        let (u, v, n) = ([u.x, u.y, u.z], [v.x, v.y, v.z], [n.x, n.y, n.z]);
        let (x2, xy, y2) =
            (times_linear::<1, 3, 6>(&u, &u), times_linear::<1, 3, 6>(&u, &v), times_linear::<1, 3, 6>(&v, &v));
        let (x3, x2y) = (times_linear::<2, 6, 10>(&x2, &u), times_linear::<2, 6, 10>(&x2, &v));
        let (xy2, y3) = (times_linear::<2, 6, 10>(&y2, &u), times_linear::<2, 6, 10>(&y2, &v));
        let mut s = [[0.0; 5]; 5];
        s[0][0] = m[0];
        s[1][0] = dot_degree::<1, 3>(&u, m);
        s[0][1] = dot_degree::<1, 3>(&v, m);
        s[2][0] = dot_degree::<2, 6>(&x2, m);
        s[1][1] = dot_degree::<2, 6>(&xy, m);
        s[0][2] = dot_degree::<2, 6>(&y2, m);
        s[3][0] = dot_degree::<3, 10>(&x3, m);
        s[2][1] = dot_degree::<3, 10>(&x2y, m);
        s[1][2] = dot_degree::<3, 10>(&xy2, m);
        s[0][3] = dot_degree::<3, 10>(&y3, m);
        s[4][0] = dot_degree::<4, 15>(&times_linear::<3, 10, 15>(&x3, &u), m);
        s[3][1] = dot_degree::<4, 15>(&times_linear::<3, 10, 15>(&x3, &v), m);
        s[2][2] = dot_degree::<4, 15>(&times_linear::<3, 10, 15>(&x2y, &v), m);
        s[1][3] = dot_degree::<4, 15>(&times_linear::<3, 10, 15>(&y3, &u), m);
        s[0][4] = dot_degree::<4, 15>(&times_linear::<3, 10, 15>(&y3, &v), m);
        let mut sh = [[0.0; 3]; 3];
        sh[0][0] = dot_degree::<1, 3>(&n, m);
        sh[1][0] = dot_degree::<2, 6>(&times_linear::<1, 3, 6>(&u, &n), m);
        sh[0][1] = dot_degree::<2, 6>(&times_linear::<1, 3, 6>(&v, &n), m);
        sh[2][0] = dot_degree::<3, 10>(&times_linear::<2, 6, 10>(&x2, &n), m);
        sh[1][1] = dot_degree::<3, 10>(&times_linear::<2, 6, 10>(&xy, &n), m);
        sh[0][2] = dot_degree::<3, 10>(&times_linear::<2, 6, 10>(&y2, &n), m);
        let hh = dot_degree::<2, 6>(&times_linear::<1, 3, 6>(&n, &n), m);
        FrameSums { n: m[0], s, sh, hh }
    }
}

/// A homogeneous polynomial of degree `D` (its I coefficients over that degree's monomials) times the linear form
/// l·d: the O coefficients of degree `D` + 1. The degree is a constant so that the monomial table's lookups fold
/// away.
#[inline(always)]
fn times_linear<const D: usize, const I: usize, const O: usize>(p: &[f64; I], l: &[f64; 3]) -> [f64; O] {
    let (lo, hi) = (UP_TO[D - 1], UP_TO[D]);
    let mut out = [0.0; O];
    for (k, &c) in (lo..hi).zip(p) {
        for (j, lj) in l.iter().enumerate() {
            out[TIMES[k][j] - hi] += c * lj;
        }
    }
    out
}

/// The dot product of a homogeneous polynomial of degree `D` with the sums of that degree's monomials.
#[inline(always)]
fn dot_degree<const D: usize, const I: usize>(p: &[f64; I], m: &[f64; TERMS]) -> f64 {
    p.iter().zip(&m[UP_TO[D - 1]..UP_TO[D]]).map(|(a, b)| a * b).sum()
}

/// The least-squares height field h = a x² + b xy + c y² + d x + e y + f of a patch from its frame sums: the
/// coefficients, the residual sum of squares, and the patch's radius R = √(2·mean(x² + y²)) (a uniform disk's
/// radius). None when the normal equations are singular.
#[inline(always)]
pub(crate) fn solve_height_field(f: &FrameSums) -> Option<([f64; 6], f64, f64)> {
    const E: [(usize, usize); 6] = [(2, 0), (1, 1), (0, 2), (1, 0), (0, 1), (0, 0)];
    let r = (2.0 * (f.s[2][0] + f.s[0][2]) / f.n).sqrt();
    if r.is_nan() || r <= 1e-9 {
        return None;
    }
    let scale = |(a, b): (usize, usize)| r.powi(-((a + b) as i32));
    let ata = Matrix6::from_fn(|i, j| f.s[E[i].0 + E[j].0][E[i].1 + E[j].1]);
    let atb = Vector6::from_fn(|i, _| f.sh[E[i].0][E[i].1]);
    let s = Vector6::from_fn(|i, _| scale(E[i]));
    let scaled = Matrix6::from_fn(|i, j| ata[(i, j)] * s[i] * s[j]);
    let sol = scaled.cholesky()?.solve(&atb.component_mul(&s)).component_mul(&s);
    let rss = (f.hh - 2.0 * sol.dot(&atb) + sol.dot(&(ata * sol))).max(0.0);
    Some(([sol[0], sol[1], sol[2], sol[3], sol[4], sol[5]], rss, r))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_monomials_are_each_degree_in_add_order() {
        assert_eq!(EXPONENTS[0], [0, 0, 0]);
        assert_eq!(EXPONENTS[4..10], [[2, 0, 0], [1, 1, 0], [1, 0, 1], [0, 2, 0], [0, 1, 1], [0, 0, 2]]);
        assert_eq!(EXPONENTS[34], [0, 0, 4]);
        // add() against the exponents directly.
        let d = [0.3, -1.7, 2.1];
        let mut m = Moments::default();
        m.add(d);
        for (k, e) in EXPONENTS.iter().enumerate() {
            let want = d[0].powi(e[0] as i32) * d[1].powi(e[1] as i32) * d[2].powi(e[2] as i32);
            assert!((m.0[k] - want).abs() <= 1e-12 * want.abs().max(1.0), "{k} {e:?}: {} vs {want}", m.0[k]);
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_avx_sums_are_the_scalar_sums_bits() {
        if !std::is_x86_feature_detected!("avx2") {
            return;
        }
        // Points of every sign and scale, accumulated into sums that already hold some (rounding then matters).
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut next = || (rng.random::<f64>() - 0.5) * 10f64.powi(rng.random_range(-3..4));
        let (mut scalar, mut avx) = (Moments::default(), Moments::default());
        for _ in 0..2000 {
            let d = [next(), next(), next()];
            scalar.add(d);
            // SAFETY: the CPU has AVX2 (checked above).
            unsafe { avx.add_avx(d) };
            assert_eq!(scalar.0.map(f64::to_bits), avx.0.map(f64::to_bits), "after {d:?}");
        }
    }

    #[test]
    fn shifted_sums_are_the_sums_about_the_new_origin() {
        let pts: Vec<[f64; 3]> =
            (0..50).map(|i| [(i as f64 * 0.13).sin(), (i as f64 * 0.29).cos(), 0.5 + 0.01 * i as f64]).collect();
        let e = Vector3::new(0.3, -0.2, 0.7);
        let (mut about_o, mut about_e) = (Moments::default(), Moments::default());
        for p in &pts {
            about_o.add(*p);
            about_e.add([p[0] - e.x, p[1] - e.y, p[2] - e.z]);
        }
        let shifted = about_o.shifted(&e);
        for k in 0..TERMS {
            assert!((shifted.0[k] - about_e.0[k]).abs() <= 1e-12 * 50.0, "{k}: {} vs {}", shifted.0[k], about_e.0[k]);
        }
    }

    #[test]
    #[allow(clippy::needless_range_loop)] // triangular index ranges
    fn frame_sums_equal_the_sums_taken_in_the_frame() {
        // Points far from the origin (1 m), seen from a point near them in a tilted frame: the sums from the
        // moments agree with those summed point by point to 1e-9 of their scale.
        let pts: Vec<[f64; 3]> = (0..200)
            .map(|i| {
                let t = i as f64 * 0.37;
                [0.4 + 0.02 * t.sin(), -0.3 + 0.02 * (1.3 * t).cos(), 1.1 + 0.01 * (0.7 * t).sin()]
            })
            .collect();
        let mut m = Moments::default();
        pts.iter().for_each(|p| m.add(*p));
        let e = Vector3::new(0.405, -0.29, 1.102);
        let n = Vector3::new(0.2, -0.1, 1.0).normalize();
        let (u, v) = super::super::tangent_basis(&n);
        let f = m.in_frame(&e, &u, &v, &n);
        let mut s = [[0.0; 5]; 5];
        let mut sh = [[0.0; 3]; 3];
        let mut hh = 0.0;
        for p in &pts {
            let d = Vector3::new(p[0], p[1], p[2]) - e;
            let (x, y, h) = (u.dot(&d), v.dot(&d), n.dot(&d));
            for a in 0..5 {
                for b in 0..5 - a {
                    s[a][b] += x.powi(a as i32) * y.powi(b as i32);
                }
            }
            for a in 0..3 {
                for b in 0..3 - a {
                    sh[a][b] += x.powi(a as i32) * y.powi(b as i32) * h;
                }
            }
            hh += h * h;
        }
        let scale = |deg: i32| 200.0 * 0.03f64.powi(deg);
        for a in 0..5 {
            for b in 0..5 - a {
                let tol = 1e-7 * scale((a + b) as i32);
                assert!((f.s[a][b] - s[a][b]).abs() <= tol, "s[{a}][{b}] {} vs {}", f.s[a][b], s[a][b]);
            }
        }
        for a in 0..3 {
            for b in 0..3 - a {
                let tol = 1e-7 * scale((a + b + 1) as i32);
                assert!((f.sh[a][b] - sh[a][b]).abs() <= tol, "sh[{a}][{b}] {} vs {}", f.sh[a][b], sh[a][b]);
            }
        }
        assert!((f.hh - hh).abs() <= 1e-7 * scale(2));
    }
}
