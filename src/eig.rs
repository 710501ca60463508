//! Fixed-size symmetric eigenvalue solvers (N × N on stack arrays, N ≥ 2; the scoring core uses 6 and 3) for the hot
//! path.
//!
//! Householder reduction to tridiagonal form followed by the QL algorithm (root-free, with the implicit one as its
//! fallback), eigenvalues only; λ_min alone by Laguerre's method on the Sturm pivots. A 6×6 is a few hundred flops,
//! several times faster than a general dynamic solver. A 3×3 also has a solver without iteration
//! ([`sym3_eigenvalues`]) and the eigenvector of a simple eigenvalue ([`sym3_eigenvector`]). [`crate::score::ism`]
//! and [`crate::geometry`] use them; the tests check them against nalgebra's `SymmetricEigen`.

// Index loops mirror the textbook algorithms (and their triangular bounds) far more readably than iterators.
#![allow(clippy::needless_range_loop)]

/// An N × N matrix as row arrays (row-major), the layout the fast path works in.
pub type Mat<const N: usize> = [[f64; N]; N];

/// The 6×6 one.
pub type Mat6 = Mat<6>;

/// Reduces the symmetric matrix `a` (only its lower triangle is read) to tridiagonal form by Householder
/// reflections. Returns the diagonal `d` and the sub-diagonal `e` (`e[i]` couples `d[i]` and `d[i+1]`, `e[N − 1] = 0`).
pub fn tridiagonalize<const N: usize>(a: &Mat<N>) -> ([f64; N], [f64; N]) {
    const { assert!(N >= 2) };
    let mut a = *a;
    let mut d = [0.0; N];
    let mut e = [0.0; N];
    for k in 0..N - 2 {
        d[k] = a[k][k];
        // x = a[k+1.., k]
        let mut norm2 = 0.0;
        for i in k + 1..N {
            norm2 += a[i][k] * a[i][k];
        }
        let norm = norm2.sqrt();
        if norm == 0.0 {
            e[k] = 0.0;
            continue;
        }
        let x0 = a[k + 1][k];
        let alpha = if x0 > 0.0 { -norm } else { norm };
        e[k] = alpha;
        let mut v = [0.0; N];
        for i in k + 1..N {
            v[i] = a[i][k];
        }
        v[k + 1] -= alpha;
        // |v|² = |x|² − 2 α x0 + α² = 2(|x|² − α x0)
        let vnorm2 = 2.0 * (norm2 - alpha * x0);
        if vnorm2 <= f64::MIN_POSITIVE {
            continue;
        }
        let inv = 1.0 / vnorm2.sqrt();
        for vi in v.iter_mut().skip(k + 1) {
            *vi *= inv;
        }
        // p = A_sub v (symmetric: use full trailing block built from the lower triangle)
        let mut p = [0.0; N];
        for i in k + 1..N {
            let mut s = 0.0;
            for j in k + 1..N {
                let aij = if j <= i { a[i][j] } else { a[j][i] };
                s += aij * v[j];
            }
            p[i] = s;
        }
        let mut kk = 0.0;
        for i in k + 1..N {
            kk += v[i] * p[i];
        }
        let mut q = [0.0; N];
        for i in k + 1..N {
            q[i] = p[i] - kk * v[i];
        }
        for i in k + 1..N {
            for j in k + 1..=i {
                a[i][j] -= 2.0 * (v[i] * q[j] + q[i] * v[j]);
            }
        }
    }
    d[N - 2] = a[N - 2][N - 2];
    d[N - 1] = a[N - 1][N - 1];
    e[N - 2] = a[N - 1][N - 2];
    e[N - 1] = 0.0;
    (d, e)
}

/// Why a spectrum could not be computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum EigenError {
    /// The matrix has a NaN or infinite entry.
    #[error("the matrix has a non-finite entry")]
    NonFinite,
    /// The QL iteration did not converge within its 64 sweeps per eigenvalue.
    #[error("the eigenvalue iteration did not converge in 64 sweeps")]
    NotConverged,
}

/// Eigenvalues of a symmetric tridiagonal matrix (diagonal `d`, sub-diagonal `e` as from [`tridiagonalize`]) by
/// implicit QL iterations, in no particular order; an error for non-finite input or when an eigenvalue does not
/// converge in 64 sweeps (which finite symmetric input does not reach).
pub fn tridiagonal_eigenvalues<const N: usize>(mut d: [f64; N], mut e: [f64; N]) -> Result<[f64; N], EigenError> {
    if !(d.iter().chain(&e).all(|x| x.is_finite())) {
        return Err(EigenError::NonFinite);
    }
    for l in 0..N {
        let mut iter = 0;
        loop {
            let mut m = l;
            while m < N - 1 {
                let dd = d[m].abs() + d[m + 1].abs();
                if e[m].abs() <= f64::EPSILON * dd {
                    break;
                }
                m += 1;
            }
            if m == l {
                break;
            }
            iter += 1;
            if iter > 64 {
                return Err(EigenError::NotConverged);
            }
            let mut g = (d[l + 1] - d[l]) / (2.0 * e[l]);
            let mut r = (g * g + 1.0).sqrt();
            g = d[m] - d[l] + e[l] / (g + if g >= 0.0 { r } else { -r });
            let (mut s, mut c, mut p) = (1.0, 1.0, 0.0);
            let mut underflow = false;
            let mut i = m;
            while i > l {
                i -= 1;
                let f = s * e[i];
                let b = c * e[i];
                r = (f * f + g * g).sqrt();
                e[i + 1] = r;
                if r == 0.0 {
                    d[i + 1] -= p;
                    e[m] = 0.0;
                    underflow = true;
                    break;
                }
                let inv_r = 1.0 / r;
                s = f * inv_r;
                c = g * inv_r;
                g = d[i + 1] - p;
                r = (d[i] - g) * s + 2.0 * c * b;
                p = s * r;
                d[i + 1] = g + p;
                g = c * r - b;
            }
            if underflow {
                continue;
            }
            d[l] -= p;
            e[l] = g;
            e[m] = 0.0;
        }
    }
    if d.iter().all(|x| x.is_finite()) { Ok(d) } else { Err(EigenError::NonFinite) }
}

/// Eigenvalues of a symmetric tridiagonal matrix (as for [`tridiagonal_eigenvalues`]), ascending, by the
/// root-free QL iteration of Pal, Walker and Kahan (EISPACK's `tqlrat`): it works on the squared off-diagonal and
/// needs one division per rotation on its critical path where the implicit QL needs a square root and a division,
/// about half the time. Convergence is judged against ε·‖T‖ (absolute), which meets the scoring core's accuracy of
/// 1e-12·λ_max. `None` for non-finite input or when an eigenvalue takes over 30 sweeps (the caller then uses
/// [`tridiagonal_eigenvalues`]).
pub fn tridiagonal_eigenvalues_rational<const N: usize>(mut d: [f64; N], e: [f64; N]) -> Option<[f64; N]> {
    if !(d.iter().chain(&e).all(|x| x.is_finite())) {
        return None;
    }
    let mut e2 = [0.0; N];
    for i in 0..N - 1 {
        e2[i] = e[i] * e[i];
    }
    let (mut f, mut t, mut b, mut c) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for l in 0..N {
        let h = d[l].abs() + e2[l].sqrt();
        if t < h {
            t = h;
            b = f64::EPSILON * t;
            c = b * b;
        }
        let mut m = l;
        while m < N - 1 && e2[m] > c {
            m += 1;
        }
        // m stays: the block's end is found once (as in `tqlrat`); the sweeps shrink e2[l] until it converges.
        for sweep in 0.. {
            if m == l {
                break;
            }
            if sweep == 30 {
                return None;
            }
            // The shift: the eigenvalue of the leading 2×2 block nearer d[l].
            let s = e2[l].sqrt();
            let g = d[l];
            let p = (d[l + 1] - g) / (2.0 * s);
            // √(p² + 1) without libm's hypot (a call as dear as the sweep); p² overflows only beyond 1e154.
            let r = if p.abs() < 1e150 { (p * p + 1.0).sqrt() } else { p.abs() };
            d[l] = s / (p + r.copysign(p));
            let h = g - d[l];
            for di in d.iter_mut().skip(l + 1) {
                *di -= h;
            }
            f += h;
            // One rational QL sweep from m up to l.
            let mut g = if d[m] == 0.0 { b } else { d[m] };
            let (mut h, mut s) = (g, 0.0);
            for i in (l..m).rev() {
                let p = g * h;
                let r = p + e2[i];
                let inv_r = 1.0 / r;
                e2[i + 1] = s * r;
                s = e2[i] * inv_r;
                d[i + 1] = h + s * (h + d[i]);
                g = d[i] - e2[i] / g;
                if g == 0.0 {
                    g = b;
                }
                h = g * p * inv_r;
            }
            e2[l] = s * g;
            d[l] = h;
            // Converged, guarding the test against underflow.
            if h == 0.0 || e2[l].abs() <= (c / h).abs() {
                break;
            }
            e2[l] *= h;
            if e2[l] == 0.0 {
                break;
            }
        }
        // d[..l] holds the eigenvalues found so far, ascending: insert this one.
        let p = d[l] + f;
        let mut i = l;
        while i > 0 && p < d[i - 1] {
            d[i] = d[i - 1];
            i -= 1;
        }
        d[i] = p;
    }
    d.iter().all(|x| x.is_finite()).then_some(d)
}

/// The symmetric matrix whose lower triangle is `a`'s, with rows and columns in reverse order (same eigenvalues).
/// Stiffness pencils put the large translational entries first; QL converges fastest, and most accurately, on
/// matrices graded the other way.
fn reversed<const N: usize>(a: &Mat<N>) -> Mat<N> {
    std::array::from_fn(|i| std::array::from_fn(|j| a[N - 1 - i.min(j)][N - 1 - i.max(j)]))
}

/// Every entry finite (the whole matrix: a NaN in the triangle not read is still a broken input).
fn finite<const N: usize>(a: &Mat<N>) -> Result<(), EigenError> {
    if a.iter().flatten().all(|x| x.is_finite()) { Ok(()) } else { Err(EigenError::NonFinite) }
}

/// Every eigenvalue of a symmetric N × N matrix (lower triangle read), ascending.
pub fn sym_eigenvalues<const N: usize>(a: &Mat<N>) -> Result<[f64; N], EigenError> {
    finite(a)?;
    let (d, e) = tridiagonalize(&reversed(a));
    if let Some(w) = tridiagonal_eigenvalues_rational(d, e) {
        return Ok(w);
    }
    let mut w = tridiagonal_eigenvalues(d, e)?;
    // Insertion sort: a few values, no call overhead.
    for i in 1..N {
        let x = w[i];
        let mut j = i;
        while j > 0 && w[j - 1] > x {
            w[j] = w[j - 1];
            j -= 1;
        }
        w[j] = x;
    }
    Ok(w)
}

/// All six eigenvalues of a symmetric 6×6 matrix (lower triangle read), ascending: [`sym_eigenvalues`].
pub fn sym6_eigenvalues(a: &Mat6) -> Result<[f64; 6], EigenError> {
    sym_eigenvalues(a)
}

/// Closest a 3×3's invariant r = det(B)/(2p³) (B = A − tr(A)/3·I, p² = ‖B‖²_F/6) may come to ±1 for
/// [`sym3_eigenvalues`] to take all three eigenvalues from the trigonometric closed form. Near ±1 two eigenvalues are
/// close compared with the third's distance, the angle acos(r)/3 is ill-conditioned and the pair's error grows to
/// ~ε‖A‖/√(1 − |r|) (5e-15·‖A‖ at this bound); closer, the pair comes from a deflation instead.
const SYM3_CLOSED_MARGIN: f64 = 1e-4;

/// The three eigenvalues of a symmetric 3×3 matrix (lower triangle read), ascending, accurate to a few ε·‖A‖ in
/// absolute terms, without iteration.
///
/// Smith's trigonometric solution of the characteristic cubic gives them when no two are close compared with the
/// third ([`SYM3_CLOSED_MARGIN`]). A stiffness block (one translation stiff, two rotations soft) is the other case:
/// there the closed form still gives the isolated eigenvalue to rounding (its derivative in the ill-conditioned angle
/// vanishes), its eigenvector is the largest cross product of two rows of A − λI, and the pair are the eigenvalues of
/// A projected on the plane normal to it (a 2×2, in closed form). Non-finite input is an error.
pub fn sym3_eigenvalues(a: &Mat<3>) -> Result<[f64; 3], EigenError> {
    finite(a)?;
    let (m, p, r) = sym3_invariants(a);
    if p == 0.0 {
        // A multiple of the identity.
        return Ok([m; 3]);
    }
    // λ_k = m + 2p cos(φ + 2πk/3), φ = acos(r)/3 ∈ [0, π/3]: k = 0 the largest, k = 1 the smallest.
    let (s, c) = (r.acos() * (1.0 / 3.0)).sin_cos();
    let hi = m + 2.0 * p * c;
    let lo = m - p * (c + 3f64.sqrt() * s);
    let mut w = if 1.0 - r.abs() >= SYM3_CLOSED_MARGIN {
        [lo, 3.0 * m - hi - lo, hi]
    } else {
        // r ≈ 1: the two smaller are the pair, the largest isolated; r ≈ −1 the other way round.
        let iso = if r > 0.0 { hi } else { lo };
        let (x, y) = deflated_pair(a, iso);
        if r > 0.0 { [x, y, iso] } else { [iso, x, y] }
    };
    // Rounding can swap neighbours that are a few ε‖A‖ apart.
    if w[1] < w[0] {
        w.swap(0, 1);
    }
    if w[2] < w[1] {
        w.swap(1, 2);
    }
    Ok(w)
}

/// (m, p, r) of the symmetric 3×3 `a` (lower triangle read): its mean eigenvalue tr(A)/3, p = ‖B‖_F/√6 for
/// B = A − mI, and r = det(B)/(2p³) clamped to [−1, 1] (0 when p = 0).
fn sym3_invariants(a: &Mat<3>) -> (f64, f64, f64) {
    let (a00, a11, a22, a10, a20, a21) = (a[0][0], a[1][1], a[2][2], a[1][0], a[2][0], a[2][1]);
    let m = (a00 + a11 + a22) * (1.0 / 3.0);
    let (b00, b11, b22) = (a00 - m, a11 - m, a22 - m);
    let p2 = (b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * (a10 * a10 + a20 * a20 + a21 * a21)) * (1.0 / 6.0);
    if p2 == 0.0 {
        return (m, 0.0, 0.0);
    }
    let p = p2.sqrt();
    let det = b00 * (b11 * b22 - a21 * a21) - a10 * (a10 * b22 - a21 * a20) + a20 * (a10 * a21 - b11 * a20);
    (m, p, (det / (2.0 * p2 * p)).clamp(-1.0, 1.0))
}

/// The cross product of two of three vectors (a symmetric 3×3 minus an eigenvalue's multiple of I: its rows) that
/// is longest: with the rows spanning a plane (rank 2), the eigenvector's direction, the longest being the best
/// conditioned.
fn largest_cross(c0: [f64; 3], c1: [f64; 3], c2: [f64; 3]) -> [f64; 3] {
    best(best(cross(c0, c1), cross(c0, c2)), cross(c1, c2))
}

fn cross(u: [f64; 3], v: [f64; 3]) -> [f64; 3] {
    [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]]
}

fn dot(u: [f64; 3], v: [f64; 3]) -> f64 {
    u[0] * v[0] + u[1] * v[1] + u[2] * v[2]
}

/// The rows of A − λI for the symmetric 3×3 `a` (lower triangle read).
fn shifted_rows(a: &Mat<3>, lambda: f64) -> [[f64; 3]; 3] {
    let sym = |i: usize, j: usize| if i >= j { a[i][j] } else { a[j][i] };
    std::array::from_fn(|i| [0, 1, 2].map(|j| sym(i, j) - if i == j { lambda } else { 0.0 }))
}

/// The longer of two vectors (the first when they tie).
fn best(u: [f64; 3], v: [f64; 3]) -> [f64; 3] {
    if dot(u, u) >= dot(v, v) { u } else { v }
}

/// The unit eigenvector of the symmetric 3×3 `a` (lower triangle read) for its eigenvalue `lambda`, which must be
/// simple: the longest cross product of two rows of A − λI, accurate to about ε‖A‖ over the distance to the nearest
/// other eigenvalue. `None` where A − λI has no plane of rows (λ not simple, or not finite); its sign is arbitrary.
pub fn sym3_eigenvector(a: &Mat<3>, lambda: f64) -> Option<[f64; 3]> {
    let [c0, c1, c2] = shifted_rows(a, lambda);
    let n = largest_cross(c0, c1, c2);
    let nn = dot(n, n);
    (nn > 0.0 && nn.is_finite()).then(|| n.map(|x| x / nn.sqrt()))
}

/// The other two eigenvalues of the symmetric 3×3 `a` (lower triangle read), ascending, given an isolated one: those
/// of `a` on the plane normal to its eigenvector.
fn deflated_pair(a: &Mat<3>, iso: f64) -> (f64, f64) {
    let sym = |i: usize, j: usize| if i >= j { a[i][j] } else { a[j][i] };
    let [c0, c1, c2] = shifted_rows(a, iso);
    let n = largest_cross(c0, c1, c2);
    let u = best(best(c0, c1), c2);
    let (nn, uu) = (dot(n, n), dot(u, u));
    if !(nn > 0.0 && uu > 0.0 && nn.is_finite()) {
        // A − λI vanishes (the pair equals the isolated value to rounding).
        return (iso, iso);
    }
    let u = u.map(|x| x / uu.sqrt());
    let v = cross(n, u).map(|x| x / nn.sqrt());
    let au = [0, 1, 2].map(|i| dot([sym(i, 0), sym(i, 1), sym(i, 2)], u));
    let av = [0, 1, 2].map(|i| dot([sym(i, 0), sym(i, 1), sym(i, 2)], v));
    let (p, q, o) = (dot(u, au), dot(v, av), 0.5 * (dot(u, av) + dot(v, au)));
    let (mean, half) = (0.5 * (p + q), 0.5 * (p - q));
    let rad = (half * half + o * o).sqrt();
    (mean - rad, mean + rad)
}

/// Newton steps [`sym3_min_eigenvalue_from_harmonic`] takes before it gives up.
const SYM3_NEWTON_STEPS: usize = 8;

/// The LDLᵀ of A − λ I for the symmetric 3×3 `a` (lower triangle read): the last pivot d₂, the reciprocals of the
/// first two, and L's l10, l20, l21; `None` as soon as a pivot is not positive (A − λ I not positive definite; a
/// NaN included).
fn sym3_ldlt(a: &Mat<3>, lambda: f64) -> Option<(f64, [f64; 2], [f64; 3])> {
    let d0 = a[0][0] - lambda;
    if d0.is_nan() || d0 <= 0.0 {
        return None;
    }
    // One reciprocal a pivot.
    let i0 = 1.0 / d0;
    let (l10, l20) = (a[1][0] * i0, a[2][0] * i0);
    let d1 = a[1][1] - lambda - l10 * a[1][0];
    if d1.is_nan() || d1 <= 0.0 {
        return None;
    }
    let i1 = 1.0 / d1;
    let l21 = (a[2][1] - l20 * a[1][0]) * i1;
    let d2 = a[2][2] - lambda - l20 * a[2][0] - l21 * l21 * d1;
    if d2.is_nan() || d2 <= 0.0 {
        return None;
    }
    Some((d2, [i0, i1], [l10, l20, l21]))
}

/// Newton's step on det(A − λ I) at `lambda`, for the symmetric 3×3 `a` (lower triangle read): 1/tr (A − λ I)⁻¹,
/// from the LDLᵀ of A − λ I (backward stable for a positive definite matrix, as a determinant by cofactors is
/// not: its error grows as ‖A‖³). At λ = 0 it is the harmonic sum 1/Σ 1/λᵢ of A's eigenvalues, within a factor of
/// 3 below λ_min. `None` where A − λ I is not positive definite (a NaN included).
pub fn sym3_newton_step(a: &Mat<3>, lambda: f64) -> Option<f64> {
    let (d2, [i0, i1], [l10, l20, l21]) = sym3_ldlt(a, lambda)?;
    // tr (L D Lᵀ)⁻¹ = Σ_j ‖row j of L⁻¹‖² / d_j, L⁻¹ = [[1], [−l10, 1], [l10 l21 − l20, −l21, 1]].
    let r2 = l10 * l21 - l20;
    Some(1.0 / (i0 + (1.0 + l10 * l10) * i1 + (1.0 + l21 * l21 + r2 * r2) / d2))
}

/// The least eigenvalue of a positive definite symmetric 3×3 (lower triangle read) by Newton's method on
/// det(A − λ I), continued from `h`, its first step from 0 ([`sym3_newton_step`]`(a, 0.0)`, the harmonic sum of the
/// eigenvalues): from the left of the least root of a polynomial whose roots are all real the iterates rise to it
/// without passing it. A least eigenvalue well apart from the next (a stiffness block's soft rotation) takes one
/// or two more steps. It stops where the error left after the last step s, predicted from quadratic convergence
/// as s³/s_prev², is below tol/4 with tol = 1e-13·tr A (where convergence is only linear, at a near-double or
/// triple least eigenvalue, the prediction is low by at most 4.5×: the error then stays within about tol, inside
/// 1e-12·λ_max), or where A − λ I is no longer positive definite (the root within rounding). `None` where the
/// steps have not settled after [`SYM3_NEWTON_STEPS`] (near-equal least eigenvalues): the caller then takes
/// [`sym3_eigenvalues`].
pub fn sym3_min_eigenvalue_from_harmonic(a: &Mat<3>, h: f64) -> Option<f64> {
    let tol = 1e-13 * (a[0][0] + a[1][1] + a[2][2]).abs();
    let (mut lambda, mut last) = (h, h);
    for _ in 0..SYM3_NEWTON_STEPS {
        let Some(step) = sym3_newton_step(a, lambda) else { return Some(lambda) };
        lambda += step;
        if step * step * step <= 0.25 * tol * last * last {
            return Some(lambda);
        }
        last = step;
    }
    None
}

/// Whether A − λ I is positive definite, for the symmetric 3×3 `a` (its lower triangle read): its LDLᵀ pivots, each
/// tested before it divides (a NaN fails).
pub fn sym3_is_positive_definite_above(a: &Mat<3>, lambda: f64) -> bool {
    sym3_ldlt(a, lambda).is_some()
}

/// The smallest eigenvalue of a symmetric N × N matrix (lower triangle read): the tridiagonal form's, by
/// [`tridiagonal_min_eigenvalue`], without the others.
pub fn sym_min_eigenvalue<const N: usize>(a: &Mat<N>) -> Result<f64, EigenError> {
    finite(a)?;
    let (d, e) = tridiagonalize(&reversed(a));
    tridiagonal_min_eigenvalue(d, e)
}

/// The smallest eigenvalue of a symmetric 6×6 matrix: [`sym_min_eigenvalue`].
pub fn sym6_min_eigenvalue(a: &Mat6) -> Result<f64, EigenError> {
    sym_min_eigenvalue(a)
}

/// The smallest eigenvalue of a symmetric tridiagonal matrix (as from [`tridiagonalize`]) by Laguerre's method on
/// its characteristic polynomial p(x) = det(T − xI), from zero when T is positive definite, else from below the
/// Gershgorin bound.
///
/// p is evaluated as the product of the LDLᵀ pivots q_i = d_i − x − e²_{i−1}/q_{i−1} (the Sturm sequence, which does
/// not overflow on widely spread spectra), with their first and second derivatives by the same recurrence, giving
/// G = (ln p)′ and H = −(ln p)″. Below every root all pivots are positive and Laguerre's iterates rise
/// monotonically to the smallest root, cubically once near it. In floating point an iterate can pass it (a pivot
/// ≤ 0): that point becomes an upper bound, and a later step that would reach it is replaced by the midpoint. A
/// step, or a bracket, below 4 ulp of the spectrum's scale ends the iteration. A run that does not settle in 40
/// steps falls back to the full QL solve, so the answer always agrees with [`tridiagonal_eigenvalues`] to rounding.
pub fn tridiagonal_min_eigenvalue<const N: usize>(d: [f64; N], e: [f64; N]) -> Result<f64, EigenError> {
    if !(d.iter().chain(&e).all(|x| x.is_finite())) {
        return Err(EigenError::NonFinite);
    }
    match laguerre_min(&d, &e) {
        Some(x) => Ok(x),
        None => Ok(tridiagonal_eigenvalues(d, e)?.into_iter().fold(f64::INFINITY, f64::min)),
    }
}

/// G = (ln p)′ and H = −(ln p)″ of p(x) = det(T − xI) at x from the pivots and their derivatives, or `None` when a
/// pivot is ≤ 0 (x is above the smallest eigenvalue: a Sturm count ≥ 1).
fn laguerre_terms<const N: usize>(d: &[f64; N], e: &[f64; N], x: f64) -> Option<(f64, f64)> {
    let (mut q, mut q1, mut q2) = (d[0] - x, -1.0f64, 0.0f64);
    if q.is_nan() || q <= 0.0 {
        return None;
    }
    let mut inv = 1.0 / q;
    let (mut g, mut h) = (q1 * inv, q1 * q1 * inv * inv);
    for i in 1..N {
        let r = e[i - 1] * e[i - 1] * inv;
        let nq = d[i] - x - r;
        if nq.is_nan() || nq <= 0.0 {
            return None;
        }
        (q1, q2) = (-1.0 + r * q1 * inv, r * inv * (q2 - 2.0 * q1 * q1 * inv));
        q = nq;
        inv = 1.0 / q;
        let a = q1 * inv;
        g += a;
        h += a * a - q2 * inv;
    }
    Some((g, h))
}

/// [`tridiagonal_min_eigenvalue`]'s iteration (finite input): Laguerre steps from a lower bound `lo`, safeguarded by
/// an upper bound `hi` (a point with a non-positive pivot): a step that reaches `hi` is replaced by the midpoint.
/// `None` when it does not settle in 40 steps.
fn laguerre_min<const N: usize>(d: &[f64; N], e: &[f64; N]) -> Option<f64> {
    let off = |i: usize| if i == 0 { 0.0 } else { e[i - 1].abs() } + if i < N - 1 { e[i].abs() } else { 0.0 };
    let (mut lo, mut scale) = (f64::INFINITY, 0.0f64);
    for i in 0..N {
        lo = lo.min(d[i] - off(i));
        scale = scale.max(d[i].abs() + off(i));
    }
    if scale == 0.0 {
        return Some(0.0);
    }
    let tol = 4.0 * f64::EPSILON * scale;
    // From zero when T is positive definite (a stable grasp: Laguerre is then a few steps from λ_min, the other
    // roots far above), else from strictly below the Gershgorin bound (which a diagonal matrix attains).
    let mut hi = f64::INFINITY;
    let mut terms = match laguerre_terms(d, e, 0.0) {
        Some(t) if lo < 0.0 => {
            lo = 0.0;
            t
        }
        other => {
            if other.is_none() {
                hi = 0.0;
            }
            lo -= 0.01 * scale;
            laguerre_terms(d, e, lo)?
        }
    };
    let n = N as f64;
    for _ in 0..40 {
        let (g, h) = terms;
        // g < 0 below every root; the denominator of the larger magnitude takes the step up.
        let disc = ((n - 1.0) * (n * h - g * g)).max(0.0).sqrt();
        let step = -n / (g - disc);
        if !(step.is_finite() && step >= 0.0) {
            return None;
        }
        if step <= tol {
            return Some(lo + step);
        }
        let mut x = lo + step;
        if x >= hi {
            x = 0.5 * (lo + hi);
        }
        match laguerre_terms(d, e, x) {
            Some(t) => (lo, terms) = (x, t),
            None => hi = x,
        }
        if hi - lo <= tol {
            return Some(0.5 * (lo + hi));
        }
    }
    None
}

/// In-place Cholesky factorisation of a symmetric 6×6 matrix (lower triangle read, lower factor written).
/// Returns `false` as soon as a pivot is not positive, i.e. the matrix is not positive definite.
pub fn cholesky6(a: &mut Mat6) -> bool {
    const N: usize = 6;
    for j in 0..N {
        let mut s = a[j][j];
        for k in 0..j {
            s -= a[j][k] * a[j][k];
        }
        if s.is_nan() || s <= 0.0 {
            return false;
        }
        let ljj = s.sqrt();
        a[j][j] = ljj;
        let inv = 1.0 / ljj;
        for i in j + 1..N {
            let mut s = a[i][j];
            for k in 0..j {
                s -= a[i][k] * a[j][k];
            }
            a[i][j] = s * inv;
        }
    }
    true
}

/// `true` when the symmetric 6×6 matrix (lower triangle read) is positive definite (one Cholesky pass).
pub fn is_positive_definite6(a: &Mat6) -> bool {
    let mut m = *a;
    cholesky6(&mut m)
}

#[cfg(test)]
mod tests {
    use super::*;
    const N: usize = 6;
    use nalgebra::{Matrix6, SymmetricEigen};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn to_na(a: &Mat6) -> Matrix6<f64> {
        Matrix6::from_fn(|i, j| a[i][j])
    }

    fn check(a: &Mat6) {
        let ours = sym6_eigenvalues(a).unwrap();
        let mut reference: Vec<f64> = SymmetricEigen::new(to_na(a)).eigenvalues.iter().copied().collect();
        reference.sort_by(f64::total_cmp);
        let scale = reference.iter().fold(0.0f64, |m, x| m.max(x.abs())).max(1e-300);
        for (x, y) in ours.iter().zip(&reference) {
            assert!((x - y).abs() <= 1e-12 * scale, "ours {ours:?} vs nalgebra {reference:?}");
        }
        assert!((sym6_min_eigenvalue(a).unwrap() - reference[0]).abs() <= 1e-12 * scale);
        if reference[0] > 1e-9 * scale {
            assert!(is_positive_definite6(a));
        } else if reference[0] < -1e-9 * scale {
            assert!(!is_positive_definite6(a));
        }
    }

    #[test]
    fn matches_nalgebra_on_random_symmetric_matrices() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for _ in 0..2000 {
            let mut a = [[0.0; 6]; 6];
            let scale = 10f64.powf(rng.random_range(-3.0..8.0));
            for i in 0..6 {
                for j in 0..=i {
                    let x = rng.random_range(-1.0..1.0) * scale;
                    a[i][j] = x;
                    a[j][i] = x;
                }
            }
            check(&a);
        }
    }

    #[test]
    fn laguerre_settles_on_its_own_and_agrees_with_ql() {
        // Random matrices over eleven decades and stiffness-like pencils (translations 1e7, rotations O(1)):
        // the λ_min-only path seldom needs its fallback, and is as accurate as the full solve.
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let (mut settled, mut total) = (0, 0);
        for k in 0..3000 {
            let a: Mat6 = if k % 2 == 0 {
                let scale = 10f64.powf(rng.random_range(-3.0..8.0));
                let mut a = [[0.0; 6]; 6];
                for i in 0..6 {
                    for j in 0..=i {
                        a[i][j] = rng.random_range(-1.0..1.0) * scale;
                        a[j][i] = a[i][j];
                    }
                }
                a
            } else {
                let q = nalgebra::Matrix6::<f64>::from_fn(|_, _| rng.random_range(-1.0..1.0)).qr().q();
                let w = nalgebra::Vector6::from_fn(|i, _| {
                    if i < 3 { rng.random_range(1e6..5e7) } else { rng.random_range(-1.0..6.0) }
                });
                let m = q * Matrix6::from_diagonal(&w) * q.transpose();
                std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)]))
            };
            let (d, e) = tridiagonalize(&reversed(&a));
            let ql = tridiagonal_eigenvalues(d, e).unwrap().into_iter().fold(f64::INFINITY, f64::min);
            let scale = d.iter().chain(&e).fold(0.0f64, |m, x| m.max(x.abs()));
            total += 1;
            if let Some(x) = laguerre_min(&d, &e) {
                settled += 1;
                assert!((x - ql).abs() <= 1e-12 * scale, "Laguerre {x} vs QL {ql} (scale {scale})");
            }
            assert!((tridiagonal_min_eigenvalue(d, e).unwrap() - ql).abs() <= 1e-12 * scale);
        }
        assert!(settled * 100 >= total * 99, "{settled} of {total} settled");
    }

    #[test]
    fn the_rational_ql_settles_and_agrees_with_the_implicit_ql() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for k in 0..3000 {
            let scale = 10f64.powf(rng.random_range(-3.0..8.0));
            let mut d: [f64; N] = std::array::from_fn(|_| rng.random_range(-1.0..1.0) * scale);
            let mut e: [f64; N] = std::array::from_fn(|_| rng.random_range(-1.0..1.0) * scale);
            e[N - 1] = 0.0;
            // Some with split blocks, repeated or graded diagonals.
            match k % 4 {
                1 => e[2] = 0.0,
                2 => d = [d[0]; N],
                3 => d = std::array::from_fn(|i| d[i] * 10f64.powi(-(2 * i as i32))),
                _ => {}
            }
            let fast = tridiagonal_eigenvalues_rational(d, e).expect("settles");
            let mut ql = tridiagonal_eigenvalues(d, e).unwrap();
            ql.sort_by(f64::total_cmp);
            let norm = d.iter().chain(&e).fold(0.0f64, |m, x| m.max(x.abs()));
            for (a, b) in fast.iter().zip(&ql) {
                assert!((a - b).abs() <= 1e-13 * norm, "{fast:?} vs {ql:?}");
            }
        }
    }

    #[test]
    fn only_the_lower_triangle_is_read() {
        // The solvers reverse the order of rows and columns; the reversed matrix must still come from the lower
        // triangle (a zero upper triangle once made the 3×3 blocks read as diagonal).
        let mut rng = ChaCha8Rng::seed_from_u64(17);
        for _ in 0..200 {
            let mut full = [[0.0; 6]; 6];
            for i in 0..6 {
                for j in 0..=i {
                    full[i][j] = rng.random_range(-1.0..1.0);
                    full[j][i] = full[i][j];
                }
            }
            let lower: Mat6 = std::array::from_fn(|i| std::array::from_fn(|j| if j <= i { full[i][j] } else { 0.0 }));
            assert_eq!(sym6_eigenvalues(&lower), sym6_eigenvalues(&full));
            assert_eq!(sym6_min_eigenvalue(&lower), sym6_min_eigenvalue(&full));
        }
    }

    #[test]
    fn the_3x3_closed_form_matches_nalgebra_on_spread_clustered_and_random_spectra() {
        // Q diag(w) Qᵀ for random rotations Q: random spectra over sixteen decades, near pairs (both the smaller
        // two and the larger two), stiffness-like blocks (one stiff translation, two soft rotations, as every
        // pinch block has: the deflation), near multiples of the identity, and exact repeats.
        let mut rng = ChaCha8Rng::seed_from_u64(23);
        let mut deflated = 0;
        for k in 0..30_000 {
            let q = nalgebra::Matrix3::<f64>::from_fn(|_, _| rng.random_range(-1.0..1.0)).qr().q();
            let mut u = || rng.random_range(-1.0..1.0f64);
            let w: [f64; 3] = match k % 7 {
                0 => [u(), u() * 10f64.powf(8.0 * u()), u()],
                1 => {
                    let x = u();
                    [x, x * (1.0 + 1e-3 * u().powi(5)), u()]
                }
                2 => {
                    let x = u() * 1e6;
                    [x, x + 1e-6 * u().powi(3) * x.abs(), u()]
                }
                3 => [u() * 10.0, u() * 100.0, 1e7 * (1.5 + u())],
                4 => [-1e7 * (1.5 + u()), u() * 1e3, u() * 1e-3],
                5 => [1.0 + 1e-9 * u(), 1.0 + 1e-12 * u(), 1.0],
                _ => [2.0, 2.0, u()],
            };
            let m = q * nalgebra::Matrix3::from_diagonal(&w.into()) * q.transpose();
            let a: Mat<3> = std::array::from_fn(|i| std::array::from_fn(|j| if j <= i { m[(i, j)] } else { 0.0 }));
            let ours = sym3_eigenvalues(&a).unwrap();
            let mut reference: Vec<f64> = m.symmetric_eigenvalues().iter().copied().collect();
            reference.sort_by(f64::total_cmp);
            let scale = reference.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            for (x, y) in ours.iter().zip(&reference) {
                assert!((x - y).abs() <= 1e-13 * scale, "case {k}: {ours:?} vs nalgebra {reference:?}");
            }
            assert!(ours[0] <= ours[1] && ours[1] <= ours[2]);
            deflated += (1.0 - sym3_invariants(&a).2.abs() < SYM3_CLOSED_MARGIN) as usize;
        }
        // Both ways are exercised (most spread spectra deflate: a pair close next to a distant third).
        assert!(deflated > 8000 && deflated < 29_000, "{deflated} of 30000 deflated");
        let mut nan = [[1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 3.0]];
        assert_eq!(sym3_eigenvalues(&nan), Ok([1.0, 2.0, 3.0]));
        nan[2][1] = f64::NAN;
        assert_eq!(sym3_eigenvalues(&nan), Err(EigenError::NonFinite));
    }

    #[test]
    fn the_3x3_eigenvector_of_a_simple_eigenvalue_is_the_rotation_s_axis() {
        // Random rotations of spectra whose three eigenvalues are simple (the spread of a noisy patch's scatter, a
        // pair 1e-3 apart, a widely spread one): each closed-form eigenvalue's vector is the rotation's column to
        // ~ε‖A‖ over the distance to the nearest other eigenvalue. A double eigenvalue has no single vector.
        let mut rng = ChaCha8Rng::seed_from_u64(31);
        for k in 0..30_000 {
            let q = nalgebra::Matrix3::<f64>::from_fn(|_, _| rng.random_range(-1.0..1.0)).qr().q();
            let mut u = || rng.random_range(0.0..1.0f64);
            let w: [f64; 3] = match k % 3 {
                0 => [1e-4 * (0.3 + u()), 1e-4 * (1.4 + u()), 1e-4 * (2.5 + u())],
                1 => {
                    let x = 1.0 + u();
                    [x, x * (1.0 + 1e-3), 5.0 * x]
                }
                _ => [u() + 1e-6, 10.0 + 10f64.powf(3.0 * u()), 1e6],
            };
            let m = q * nalgebra::Matrix3::from_diagonal(&w.into()) * q.transpose();
            let a: Mat<3> = std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)]));
            let l = sym3_eigenvalues(&a).unwrap();
            for i in 0..3 {
                let x = sym3_eigenvector(&a, l[i]).unwrap();
                let gap = (0..3).filter(|&j| j != i).map(|j| (w[j] - w[i]).abs()).fold(f64::INFINITY, f64::min);
                // The sine of the angle between them.
                let off = nalgebra::Vector3::from(x).cross(&q.column(i)).norm();
                assert!(off <= 20.0 * f64::EPSILON * w[2] / gap + 1e-15, "case {k}, λ{i}: {off:e} (gap {gap:e})");
            }
        }
        let double = [[2.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 1.0]];
        assert_eq!(sym3_eigenvector(&double, 2.0), None);
        assert_eq!(sym3_eigenvector(&double, f64::NAN), None);
        assert_eq!(sym3_eigenvector(&double, 1.0).map(|x| x[2].abs()), Some(1.0));
    }

    #[test]
    fn the_3x3_least_eigenvalue_by_newton_from_below_matches_nalgebra_or_declines() {
        // Positive definite spectra as the pinch blocks have them (a soft least eigenvalue well below the rest),
        // spread ones, a near double least pair (linear convergence: it may decline), and indefinite ones (it
        // must decline).
        let mut rng = ChaCha8Rng::seed_from_u64(29);
        let (mut taken, mut declined_pd, mut pinch_like_declined) = (0, 0, 0);
        for k in 0..30_000 {
            let q = nalgebra::Matrix3::<f64>::from_fn(|_, _| rng.random_range(-1.0..1.0)).qr().q();
            let mut u = || rng.random_range(0.0..1.0f64);
            let w: [f64; 3] = match k % 5 {
                0 => [1e-2 * u() + 1e-9, 10.0 * u() + 1.0, 1e6 * (1.0 + u())],
                1 => [u() + 1e-12, u() * 10f64.powf(6.0 * u()) + 1e-12, 10f64.powf(8.0 * u())],
                2 => {
                    let x = u() + 1e-3;
                    [x, x * (1.0 + 1e-4 * u()), 1e5 * (1.0 + u())]
                }
                3 => [1.0, 1.0 + u(), 2.0 + u()],
                _ => [-u() - 1e-9, u(), 1e6 * u()],
            };
            let m = q * nalgebra::Matrix3::from_diagonal(&w.into()) * q.transpose();
            let a: Mat<3> = std::array::from_fn(|i| std::array::from_fn(|j| if j <= i { m[(i, j)] } else { 0.0 }));
            let mut reference: Vec<f64> = m.symmetric_eigenvalues().iter().copied().collect();
            reference.sort_by(f64::total_cmp);
            match sym3_newton_step(&a, 0.0).and_then(|h| sym3_min_eigenvalue_from_harmonic(&a, h)) {
                Some(l) => {
                    assert!(reference[0] > 0.0, "case {k}: {l} for an indefinite {reference:?}");
                    assert!((l - reference[0]).abs() <= 1e-12 * reference[2], "case {k}: {l} vs {reference:?}");
                    taken += 1;
                }
                None => {
                    declined_pd += (reference[0] > 0.0) as usize;
                    // (Not a least eigenvalue at the rounding level of the largest: numerically singular.)
                    pinch_like_declined += (k % 5 == 0 && reference[0] > 1e-9 * reference[2]) as usize;
                }
            }
        }
        // Every pinch-like spectrum is taken; near or equal least pairs may decline (to the closed form).
        assert_eq!(pinch_like_declined, 0);
        assert!(taken > 12_000, "{taken} taken, {declined_pd} positive definite declined");
    }

    #[test]
    fn handles_diagonal_repeated_and_zero_matrices() {
        let mut a = [[0.0; 6]; 6];
        check(&a);
        for (i, row) in a.iter_mut().enumerate() {
            row[i] = [3.0, 3.0, 3.0, -1.0, 0.0, 1e9][i];
        }
        check(&a);
        assert_eq!(sym6_eigenvalues(&a), Ok([-1.0, 0.0, 3.0, 3.0, 3.0, 1e9]));
        // Rank-one matrix: five zero eigenvalues and 6.
        let b = [[1.0; 6]; 6];
        check(&b);
        let w = sym6_eigenvalues(&b).unwrap();
        assert!((w[5] - 6.0).abs() < 1e-12 && w[0].abs() < 1e-12);
    }

    #[test]
    fn widely_spread_spectrum_keeps_small_eigenvalue_accuracy() {
        // Stiffness-like spectrum: 1e7 translations, O(1) rotation; rotated by a random orthogonal matrix.
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let q = nalgebra::Matrix6::<f64>::from_fn(|_, _| rng.random_range(-1.0..1.0)).qr().q();
        let diag = Matrix6::from_diagonal(&nalgebra::Vector6::new(2.0e7, 4.9e7, 2.1e7, 3.1, 0.7, 5.6));
        let m = q * diag * q.transpose();
        let a: Mat6 = std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)]));
        let w = sym6_eigenvalues(&a).unwrap();
        assert!((w[0] - 0.7).abs() < 1e-7, "{w:?}");
        assert!((w[1] - 3.1).abs() < 1e-7);
    }

    #[test]
    fn cholesky_detects_indefinite() {
        let mut a = [[0.0; 6]; 6];
        for (i, row) in a.iter_mut().enumerate() {
            row[i] = 1.0;
        }
        assert!(is_positive_definite6(&a));
        a[4][4] = -1e-12;
        assert!(!is_positive_definite6(&a));
    }

    #[test]
    fn a_nan_anywhere_is_an_error_not_a_spectrum() {
        let mut a = [[0.0; 6]; 6];
        for (i, row) in a.iter_mut().enumerate() {
            row[i] = 1.0 + i as f64;
        }
        a[3][1] = f64::NAN;
        assert_eq!(sym6_eigenvalues(&a), Err(EigenError::NonFinite));
        assert_eq!(sym6_min_eigenvalue(&a), Err(EigenError::NonFinite));
        a[3][1] = f64::INFINITY;
        assert_eq!(sym6_eigenvalues(&a), Err(EigenError::NonFinite));
        assert!(crate::score::ism::classify(&[f64::NAN, 1.0], 1e-9).is_err());
        assert!(crate::score::ism::classify(&[1.0, f64::INFINITY], 1e-9).is_ok());
    }
}
