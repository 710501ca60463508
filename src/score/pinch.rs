//! The nozzle pinch (paper Fig. 2, ism.md §6): one finger on the convex outer wall, one on the concave inner wall,
//! pressing toward each other with equal force. This is what the grasp planner scores for every candidate.

use nalgebra::{Matrix3, Matrix6, Vector2, Vector3};
use serde::Serialize;

use super::compliance::{self, Material, StiffnessOverride};
use super::contact::{CURVATURE_ZERO_TOL, Contact};
use super::eig;
use super::error::{ContactError, ScoreError};
use super::ism::{self, Grasp, MassProperties, Metric, ScoreOptions, Stability};

/// Fingertip shape.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FingerShape {
    /// A spherical tip of radius r_f (m): k_a1 = k_a2 = 1/r_f.
    Sphere {
        /// Tip radius r_f (m).
        radius: f64,
    },
    /// A flat pad: k_a = 0. On the cylinder-like wall it is a line contact, scored by the planar limit.
    Planar,
}

impl std::fmt::Display for FingerShape {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Sphere { radius } => write!(f, "sphere r_f {radius} m"),
            Self::Planar => f.write_str("planar pad"),
        }
    }
}

impl std::str::FromStr for FingerShape {
    type Err = crate::error::ValueError;
    /// `planar` (any case), or a sphere's radius in metres (positive).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s.eq_ignore_ascii_case("planar") {
            return Ok(Self::Planar);
        }
        match s.trim().parse::<f64>() {
            Ok(radius) if radius > 0.0 && radius.is_finite() => Ok(Self::Sphere { radius }),
            _ => Err(crate::error::ValueError(format!("expected a positive radius in metres or 'planar', got '{s}'"))),
        }
    }
}

impl FingerShape {
    /// (k_a1, k_a2) (1/m).
    pub fn curvatures(&self) -> [f64; 2] {
        match *self {
            Self::Sphere { radius } => [1.0 / radius, 1.0 / radius],
            Self::Planar => [0.0, 0.0],
        }
    }
}

/// A fingertip: shape, material and optional stiffness overrides (both fingers of the pinch use it).
#[derive(Debug, Clone, PartialEq)]
pub struct Fingertip {
    /// Shape.
    pub shape: FingerShape,
    /// Material (Hertz model).
    pub material: Material,
    /// Overrides of k_n, k_t, k_θ (required in full for planar pads).
    pub stiffness: StiffnessOverride,
}

/// A point on the nozzle wall's mid-surface, with its local frame (target frame): where a pinch is placed. The target model (`models`) computes it from its contour; the
/// score takes it as data.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WallSite {
    /// Mid-wall point (m).
    pub point: Vector3<f64>,
    /// Circumferential unit vector x.
    pub circumferential: Vector3<f64>,
    /// Unit vector y along the wall generator, toward the exit.
    pub generator: Vector3<f64>,
    /// Outward wall normal z (away from the axis).
    pub normal: Vector3<f64>,
    /// Inner-surface radius at this depth (m, from the axis).
    pub inner_radius: f64,
    /// Contour angle to the axis here (rad).
    pub half_angle: f64,
    /// Hoop (circumferential) radius of curvature of the mid-wall surface, r_mid / cos α (m).
    pub hoop_radius: f64,
}

/// The pinch's parameters at one wall site.
#[derive(Debug, Clone, PartialEq)]
pub struct PinchParams {
    /// Hoop radius of curvature r of the wall's mid-surface at the contact (m) (the paper's r).
    pub hoop_radius: f64,
    /// Wall thickness t (m); the contacts sit at ±t/2 from the mid-surface, r₁ = r + t/2, r₂ = r − t/2.
    pub wall_thickness: f64,
    /// Grip force F_n of each finger (N).
    pub force: f64,
    /// Gripper yaw ψ (rad) about the outward wall normal (right-hand rule). Both fingers turn with the gripper,
    /// so the inner contact's ψ, measured in its own (flipped) object frame, is −ψ.
    pub psi: f64,
    /// The fingertip.
    pub finger: Fingertip,
    /// The wall's material.
    pub wall_material: Material,
}

/// The two contacts of the pinch in the frame whose origin is the mid-wall point, with x along `x_dir`
/// (circumferential) and z along `normal` (radially outward), given in any world frame.
pub fn pinch_contacts(
    mid_point: &Vector3<f64>,
    x_dir: &Vector3<f64>,
    normal: &Vector3<f64>,
    p: &PinchParams,
) -> Result<[Contact; 2], ScoreError> {
    let (r, t) = (p.hoop_radius, p.wall_thickness);
    if !(r.is_finite() && r > 0.0) {
        return Err(ContactError::Invalid {
            index: 0,
            field: "hoop_radius",
            reason: format!("must be positive, got {r}"),
        }
        .into());
    }
    if !(t.is_finite() && t >= 0.0 && t < 2.0 * r) {
        return Err(ContactError::Invalid {
            index: 1,
            field: "wall_thickness",
            reason: format!("must lie in [0, 2r) = [0, {}) m, got {t}", 2.0 * r),
        }
        .into());
    }
    if let FingerShape::Sphere { radius } = p.finger.shape
        && !(radius.is_finite() && radius > 0.0)
    {
        return Err(ContactError::Invalid {
            index: 0,
            field: "finger_radius",
            reason: format!("must be positive, got {radius}"),
        }
        .into());
    }
    let (r1, r2) = (r + 0.5 * t, r - 0.5 * t);
    let make = |sign: f64, k_b: f64, psi: f64| Contact {
        position: mid_point + normal * (sign * 0.5 * t),
        object_normal: normal * sign,
        object_direction: *x_dir,
        object_curvatures: [k_b, 0.0],
        finger_curvatures: p.finger.shape.curvatures(),
        psi,
        normal_force: p.force,
        tangential_force: Vector2::zeros(),
        torsional_moment: 0.0,
        finger_material: Some(p.finger.material),
        object_material: Some(p.wall_material),
        stiffness: p.finger.stiffness,
    };
    Ok([make(1.0, 1.0 / r1, p.psi), make(-1.0, -1.0 / r2, -p.psi)])
}

/// The pinch as a grasp in the *pinch frame* of ism.md §6: origin at the mid-wall point, x circumferential,
/// y along the generator toward the exit, z radially outward; the body is `body` (target frame) moved there.
pub fn pinch_grasp(body: &MassProperties, site: &WallSite, p: &PinchParams) -> Result<Grasp, ScoreError> {
    let body = pinch_body(body, site);
    let contacts = pinch_contacts(&Vector3::zeros(), &Vector3::x(), &Vector3::z(), p)?;
    Ok(Grasp { contacts: contacts.to_vec(), body, reference_point: Vector3::zeros(), gravity: Vector3::zeros() })
}

/// `body` (target frame) in the pinch frame of `site`: what [`pinch_grasp`] holds. The pinch's contacts there depend
/// on [`PinchParams`] alone, so one [`super::ism::ContactPencil`] of them scores every site.
pub fn pinch_body(body: &MassProperties, site: &WallSite) -> MassProperties {
    let r = pinch_rotation(site);
    body.transformed(&r, &(-(r * site.point)))
}

/// Full stability analysis of a pinch (in the pinch frame).
pub fn evaluate_pinch(
    body: &MassProperties,
    site: &WallSite,
    p: &PinchParams,
    opts: &ScoreOptions,
) -> Result<Stability, ScoreError> {
    ism::evaluate(&pinch_grasp(body, site, p)?, opts)
}

/// Scores many pinches on one target fast. [`PinchScorer::at`] factors the mass matrix once per wall site (in the
/// pinch frame about the mid-wall point); [`SiteScorer`] then builds K_o for each parameter set — in closed form for
/// spherical tips, whose K_o does not depend on ψ (ism.md §6, claim 4) — and the fixed-size eigen-solver gives the λ.
/// Same λ as [`evaluate_pinch`].
#[derive(Debug, Clone, Copy)]
pub struct PinchScorer {
    body: MassProperties,
}

/// A [`PinchScorer`] bound to one wall site: the hot path.
#[derive(Debug, Clone, Copy)]
pub struct SiteScorer {
    metric: Metric,
    /// The site's mirror split, when its mass matrix has one ([`MirrorMetric`]).
    mirror: Option<MirrorMetric>,
}

/// Pinch-frame coordinates that the mirror through the nozzle axis and the site (the plane of the generator and the
/// normal) reverses: u_x, θ_y, θ_z.
const MIRROR_ODD: [usize; 3] = [0, 4, 5];
/// Those it keeps: u_y, θ_x, u_z.
const MIRROR_EVEN: [usize; 3] = [1, 3, 2];

/// Largest ‖L_odd⁻¹ M_odd,even L_even⁻ᵀ‖_F (the mass coupling across the mirror, relative to the mass) that the
/// split ignores: it moves every λ by at most this fraction of itself (Rayleigh quotients), far inside the scoring
/// core's 1e-12·λ_max.
const MIRROR_TOL: f64 = 1e-13;

/// The mass matrix of a site split by the mirror: a spherical-tip pinch's K_o couples nothing across
/// [`MIRROR_ODD`] and [`MIRROR_EVEN`] ([`SphereStiffness`]); when the body is symmetric about the mirror too (an
/// axisymmetric target: every site of the shipped ones), M has no coupling across them either and the 6×6 pencil
/// is two independent 3×3 ones, each reduced by its own block's L⁻¹ (lower triangular). Two 3×3 solves cost a
/// fraction of one 6×6.
#[derive(Debug, Clone, Copy)]
struct MirrorMetric {
    odd: Matrix3<f64>,
    even: Matrix3<f64>,
}

impl MirrorMetric {
    /// The split of the pinch-frame mass matrix `m`, or `None` when its coupling across the mirror exceeds
    /// [`MIRROR_TOL`] (or a block is not positive definite).
    fn new(m: &Matrix6<f64>) -> Option<Self> {
        let block = |rows: [usize; 3], cols: [usize; 3]| Matrix3::from_fn(|i, j| m[(rows[i], cols[j])]);
        let l_inv = |b: Matrix3<f64>| b.cholesky().and_then(|c| c.l().try_inverse());
        let (odd, even) = (l_inv(block(MIRROR_ODD, MIRROR_ODD))?, l_inv(block(MIRROR_EVEN, MIRROR_EVEN))?);
        let coupling = odd * block(MIRROR_ODD, MIRROR_EVEN) * even.transpose();
        (coupling.norm() <= MIRROR_TOL).then_some(Self { odd, even })
    }

    /// L⁻¹ S L⁻ᵀ of one block for S = [[a, c, 0], [c, b, 0], [0, 0, z]] (lower triangle filled; L⁻¹ lower
    /// triangular).
    fn reduce_block(l: &Matrix3<f64>, a: f64, b: f64, c: f64, z: f64) -> eig::Mat<3> {
        // B = L⁻¹ S by rows: row i of L⁻¹ has entries 0..=i.
        let bm: [[f64; 3]; 3] = std::array::from_fn(|i| {
            let (l0, l1, l2) = (l[(i, 0)], l[(i, 1)], l[(i, 2)]);
            [l0 * a + l1 * c, l0 * c + l1 * b, l2 * z]
        });
        // A = B L⁻ᵀ: A_ij = Σ_{k ≤ j} B_ik L⁻¹_jk.
        let mut out = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..=i {
                out[i][j] = (0..=j).map(|k| bm[i][k] * l[(j, k)]).sum();
            }
        }
        out
    }

    /// The two reduced blocks of a spherical-tip pinch's sym(K_o): odd, even.
    fn blocks(&self, k: &SphereStiffness) -> [eig::Mat<3>; 2] {
        let (d, xr, yr) = k.symmetric();
        [Self::reduce_block(&self.odd, d[0], d[4], xr, d[5]), Self::reduce_block(&self.even, d[1], d[3], yr, d[2])]
    }

    /// All six λ of a spherical-tip pinch's sym(K_o), ascending: the two reduced blocks' three each.
    fn eigenvalues(&self, k: &SphereStiffness) -> Result<[f64; 6], eig::EigenError> {
        let [odd, even] = self.blocks(k);
        Ok(merge_ascending(eig::sym3_eigenvalues(&odd)?, eig::sym3_eigenvalues(&even)?))
    }

    /// λ_min alone: the least eigenvalue of the block that likely holds it, by Newton's method from below
    /// ([`eig::sym3_min_eigenvalue_from_harmonic`], else the closed form), then the other block only when A − λ I
    /// is not positive definite there (a 3×3 LDLᵀ: its λ_min lies below λ). The likely block is the one with the
    /// smaller harmonic sum of its eigenvalues (Newton's first step from 0, [`eig::sym3_newton_step`]), or the one
    /// that is not positive definite. That sum is a lower bound on the other block's λ_min, so where it is at least
    /// λ no test is needed. A test that passes on rounding where the other block's λ_min lies within ~ε‖A‖ below λ
    /// errs by that much, inside the scoring core's 1e-12·λ_max.
    fn lambda_min(&self, k: &SphereStiffness) -> Result<f64, eig::EigenError> {
        let [odd, even] = self.blocks(k);
        let (h_odd, h_even) = (eig::sym3_newton_step(&odd, 0.0), eig::sym3_newton_step(&even, 0.0));
        let odd_first = match (h_odd, h_even) {
            (Some(a), Some(b)) => a <= b,
            (Some(_), None) => false,
            (None, _) => true,
        };
        let (first, second, h, h_second) =
            if odd_first { (odd, even, h_odd, h_even) } else { (even, odd, h_even, h_odd) };
        let lambda = match h.and_then(|h| eig::sym3_min_eigenvalue_from_harmonic(&first, h)) {
            Some(l) => l,
            None => eig::sym3_eigenvalues(&first)?[0],
        };
        // The other block's harmonic sum is a lower bound on its λ_min already.
        if h_second.is_some_and(|hs| hs >= lambda) || eig::sym3_is_positive_definite_above(&second, lambda) {
            return Ok(lambda);
        }
        Ok(lambda.min(eig::sym3_eigenvalues(&second)?[0]))
    }
}

impl PinchScorer {
    /// For a body given in the target frame.
    pub fn new(body: &MassProperties) -> Result<Self, ScoreError> {
        body.validate().map_err(|e| ScoreError::Mass(e.0))?;
        Ok(Self { body: *body })
    }

    /// The scorer for pinches at `site`: the body's mass matrix about the mid-wall point in pinch axes, factored.
    pub fn at(&self, site: &WallSite) -> Result<SiteScorer, ScoreError> {
        let r = pinch_rotation(site);
        let body = self.body.transformed(&r, &(-(r * site.point)));
        let m = body.spatial_matrix(&Vector3::zeros());
        let metric = Metric::new(&m).ok_or_else(|| ScoreError::Mass("mass matrix not positive definite".into()))?;
        Ok(SiteScorer { metric, mirror: MirrorMetric::new(&m) })
    }

    /// All six λ (s⁻²), ascending, for one pinch (factors the site's mass matrix each call: prefer [`Self::at`]).
    pub fn eigenvalues(&self, site: &WallSite, p: &PinchParams) -> Result<[f64; 6], ScoreError> {
        self.at(site)?.eigenvalues(p)
    }

    /// λ_min only (s⁻²).
    pub fn lambda_min(&self, site: &WallSite, p: &PinchParams) -> Result<f64, ScoreError> {
        self.at(site)?.lambda_min(p)
    }

    /// Positive definiteness only (every λ > 0).
    pub fn is_stable(&self, site: &WallSite, p: &PinchParams) -> Result<bool, ScoreError> {
        SiteScorer::is_stable(&self.at(site)?, p)
    }
}

/// Rows: the pinch axes (circumferential, generator, normal) in target coordinates.
fn pinch_rotation(site: &WallSite) -> Matrix3<f64> {
    Matrix3::from_rows(&[site.circumferential.transpose(), site.generator.transpose(), site.normal.transpose()])
}

impl SiteScorer {
    /// The site's metric (M's Cholesky reduction about the site), for callers that reduce K_o themselves.
    pub fn metric(&self) -> &Metric {
        &self.metric
    }

    /// K_o of the pinch in the pinch frame about the mid-wall point. Spherical tips use the closed form below;
    /// other tips go through the general contact model (planar pads are refused here: their rigid modes need the
    /// constrained problem of [`evaluate_pinch`]).
    pub fn stiffness(&self, p: &PinchParams) -> Result<Matrix6<f64>, ScoreError> {
        if let Some(k) = sphere(p) {
            return Ok(k.matrix());
        }
        let contacts = pinch_contacts(&Vector3::zeros(), &Vector3::x(), &Vector3::z(), p)?;
        let mut k = Matrix6::zeros();
        for (i, c) in contacts.iter().enumerate() {
            let s = c.stiffness(i)?;
            if !s.rigid_rotations.is_empty() {
                return Err(
                    ContactError::Singular { index: i, reason: "planar pad: use the full evaluation".into() }.into()
                );
            }
            ism::add_contact(&mut k, &s, &Vector3::zeros());
        }
        Ok(k)
    }

    /// `true` when this site's pencil splits by the mirror ([`MirrorMetric`]): spherical-tip pinches are then two
    /// 3×3 solves.
    pub fn is_mirror_split(&self) -> bool {
        self.mirror.is_some()
    }

    /// All six λ (s⁻²), ascending.
    pub fn eigenvalues(&self, p: &PinchParams) -> Result<[f64; 6], ScoreError> {
        match (sphere(p), &self.mirror) {
            (Some(k), Some(mirror)) => Ok(mirror.eigenvalues(&k)?),
            (Some(k), None) => Ok(eig::sym6_eigenvalues(&k.reduce(&self.metric))?),
            (None, _) => Ok(self.metric.eigenvalues(&self.stiffness(p)?)?),
        }
    }

    /// λ_min only (s⁻²).
    pub fn lambda_min(&self, p: &PinchParams) -> Result<f64, ScoreError> {
        match (sphere(p), &self.mirror) {
            // One block by Newton from below; the other bounded by its harmonic sum or tested, in most cases.
            (Some(k), Some(mirror)) => Ok(mirror.lambda_min(&k)?),
            (Some(k), None) => Ok(eig::sym6_min_eigenvalue(&k.reduce(&self.metric))?),
            (None, _) => Ok(self.metric.lambda_min(&self.stiffness(p)?)?),
        }
    }

    /// Positive definiteness only (every λ > 0, as M is): for spherical tips K_o's four blocks, else one 6×6
    /// Cholesky of sym(K_o).
    pub fn is_stable(&self, p: &PinchParams) -> Result<bool, ScoreError> {
        match sphere(p) {
            Some(k) => Ok(k.is_positive_definite()),
            None => Ok(Metric::is_stable(&self.stiffness(p)?)),
        }
    }
}

/// Two ascending triples merged into one ascending list.
fn merge_ascending(a: [f64; 3], b: [f64; 3]) -> [f64; 6] {
    let (mut out, mut i, mut j) = ([0.0; 6], 0, 0);
    for o in &mut out {
        if j == 3 || (i < 3 && a[i] <= b[j]) {
            *o = a[i];
            i += 1;
        } else {
            *o = b[j];
            j += 1;
        }
    }
    out
}

/// The closed form's K_o when the tip is a sphere and the pinch in its domain.
fn sphere(p: &PinchParams) -> Option<SphereStiffness> {
    match p.finger.shape {
        FingerShape::Sphere { radius } => sphere_pinch(radius, p),
        FingerShape::Planar => None,
    }
}

/// A spherical-tip pinch's K_o by its nonzero entries (pinch frame, about the mid-wall point): u_x couples only
/// with θ_y, u_y only with θ_x, and u_z and θ_z stand alone, so K_o is four blocks (2×2, 2×2, 1, 1) and the scoring
/// core works on those instead of a dense 6×6.
#[derive(Debug, Clone, Copy, PartialEq)]
struct SphereStiffness {
    /// K_ii (i = x, y, z, θx, θy, θz).
    diag: [f64; 6],
    /// K_{x,θy} and K_{θy,x} (not equal: the preload's K is not symmetric).
    x_ry: [f64; 2],
    /// K_{y,θx} and K_{θx,y}.
    y_rx: [f64; 2],
}

/// The pinch's K_o ([`SphereStiffness`]) for spherical tips of radius `r_f`, in the pinch frame about the mid-wall
/// point, in closed form.
/// At ψ = 0 every 2×2 block of Eq. 4 is diagonal: with q_a = k_f/(k_f + k_b), g = −k_f k_b/(k_f + k_b),
/// q_b = k_b/(k_f + k_b): K_tt = diag(F g + k_t, k_t), K_tr = [[0, −F q_a], [F, 0]], K_rt = [[0, 0], [F q_b, 0]],
/// K_rr = diag(F r_f, F/(k_f + k_b)), K_nn = k_n, K_ss = k_θ. An isotropic tip makes K_o independent of ψ.
/// Returns `None` when the parameters are out of the valid domain (the general path then reports why).
fn sphere_pinch(r_f: f64, p: &PinchParams) -> Option<SphereStiffness> {
    let (r, t, f) = (p.hoop_radius, p.wall_thickness, p.force);
    let (r1, r2) = (r + 0.5 * t, r - 0.5 * t);
    let k_f = 1.0 / r_f;
    if !(r_f > 0.0 && r2 > 0.0 && t >= 0.0 && f > 0.0 && k_f - 1.0 / r2 > CURVATURE_ZERO_TOL * k_f) {
        return None;
    }
    // E*, G* and Σ1/G as `compliance` defines them, from the two compliances 1/E (one division each; this runs
    // for every candidate): 1/G = 2(1 + ν)/E.
    let (fm, om) = (&p.finger.material, &p.wall_material);
    let (inv_e1, inv_e2) = (1.0 / fm.youngs_modulus, 1.0 / om.youngs_modulus);
    let (inv_g1, inv_g2) = (2.0 * (1.0 + fm.poisson_ratio) * inv_e1, 2.0 * (1.0 + om.poisson_ratio) * inv_e2);
    let inv_e_star = (1.0 - fm.poisson_ratio.powi(2)) * inv_e1 + (1.0 - om.poisson_ratio.powi(2)) * inv_e2;
    let e_star = 1.0 / inv_e_star;
    let g_star = 1.0 / ((2.0 - fm.poisson_ratio) * inv_g1 + (2.0 - om.poisson_ratio) * inv_g2);
    let torsion = 4.0 * f * inv_e_star / (inv_g1 + inv_g2);
    let o = &p.finger.stiffness;
    let mut k = SphereStiffness { diag: [0.0; 6], x_ry: [0.0; 2], y_rx: [0.0; 2] };
    // (k_b, position h along z, the sign of the finger frame's y and z in the pinch frame: the outer finger's
    // frame is (x, −y, −z), the inner one's (x, y, z)).
    for (k_b, h, sy) in [(1.0 / r1, 0.5 * t, -1.0), (-1.0 / r2, -0.5 * t, 1.0)] {
        // Hertz with κ₁κ₂ = k_f (k_f + k_b); k_θ = (16/3) a³ / Σ1/G = 4 F R_e / (E* Σ1/G).
        let r_e = 1.0 / (k_f * (k_f + k_b)).sqrt();
        let a = compliance::cbrt(0.75 * f * r_e / e_star);
        let k_n = o.normal.unwrap_or(2.0 * e_star * a);
        let k_t = o.tangential.unwrap_or(8.0 * g_star * a);
        let k_th = o.torsional.unwrap_or(torsion * r_e);
        let den = 1.0 / (k_f + k_b);
        let (qa, qb, g) = (k_f * den, k_b * den, -k_f * k_b * den);
        // The contact's entries in the pinch axes (R = diag(1, s_y, s_y) on both halves flips the x–θy and y–θx
        // couplings by s_y), then moved to the mid-wall point: Wᵀ c W with W = I + h e₀e₄ᵀ − h e₁e₃ᵀ
        // (u_x += h θ_y, u_y −= h θ_x).
        let (c00, c11, c04, c40, c13) = (f * g + k_t, k_t, -f * qa * sy, f * qb * sy, f * sy);
        let (c33, c44) = (f * r_f, f * den);
        k.diag[0] += c00;
        k.diag[1] += c11;
        k.diag[2] += k_n;
        k.diag[3] += c33 - h * c13 + h * h * c11;
        k.diag[4] += c44 + h * (c40 + c04) + h * h * c00;
        k.diag[5] += k_th;
        k.x_ry[0] += c04 + h * c00;
        k.x_ry[1] += c40 + h * c00;
        k.y_rx[0] += c13 - h * c11;
        k.y_rx[1] -= h * c11;
    }
    Some(k)
}

impl SphereStiffness {
    /// The dense K_o.
    fn matrix(&self) -> Matrix6<f64> {
        let mut k = Matrix6::from_diagonal(&self.diag.into());
        (k[(0, 4)], k[(4, 0)]) = (self.x_ry[0], self.x_ry[1]);
        (k[(1, 3)], k[(3, 1)]) = (self.y_rx[0], self.y_rx[1]);
        k
    }

    /// sym(K_o) as its diagonal and the two couplings (x–θy, y–θx).
    fn symmetric(&self) -> ([f64; 6], f64, f64) {
        (self.diag, 0.5 * (self.x_ry[0] + self.x_ry[1]), 0.5 * (self.y_rx[0] + self.y_rx[1]))
    }

    /// sym(K_o) positive definite: each of its blocks is (the 2×2 ones by their pivot and determinant).
    fn is_positive_definite(&self) -> bool {
        let (d, xr, yr) = self.symmetric();
        // Written so that a NaN fails every test.
        d[2] > 0.0
            && d[5] > 0.0
            && d[0] > 0.0
            && d[1] > 0.0
            && d[0] * d[4] - xr * xr > 0.0
            && d[1] * d[3] - yr * yr > 0.0
    }

    /// L⁻¹ sym(K_o) L⁻ᵀ for M = L Lᵀ, using K_o's zeros.
    fn reduce(&self, metric: &Metric) -> eig::Mat6 {
        let (d, xr, yr) = self.symmetric();
        // Nonzeros of each column of sym(K_o): (row, value) pairs.
        let cols = [
            [(0, d[0]), (4, xr)],
            [(1, d[1]), (3, yr)],
            [(2, d[2]), (2, 0.0)],
            [(3, d[3]), (1, yr)],
            [(4, d[4]), (0, xr)],
            [(5, d[5]), (5, 0.0)],
        ];
        metric.reduce_sparse(&cols)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models;

    fn params(rf: f64, r: f64, t: f64, f: f64, psi: f64, fm: Material) -> PinchParams {
        let al = models::material("aluminium").unwrap();
        PinchParams {
            hoop_radius: r,
            wall_thickness: t,
            force: f,
            psi,
            finger: Fingertip {
                shape: FingerShape::Sphere { radius: rf },
                material: fm,
                stiffness: StiffnessOverride::default(),
            },
            wall_material: al,
        }
    }

    #[test]
    fn spectrum_gives_evaluate_s_eigenvalues_for_pads_and_spheres() {
        // The planner's fast path (fixed-size, padded complement) against the full analysis: the default 2F-85 flat
        // pads (two rigid directions) and spherical tips (none), around the rim, at several depths, ψ and forces.
        let g = crate::gripper::Gripper::load("robotiq-2f85").unwrap();
        let al = models::material("aluminium").unwrap();
        let opts = ScoreOptions::default();
        let mut checked = 0;
        for name in ["star13b", "star24c", "star48b"] {
            let target = models::target(name).unwrap();
            for (k, (depth, az)) in [(0.005, 0.0), (0.012, 1.1), (0.02, 2.9), (0.03, 4.4)].into_iter().enumerate() {
                let site = target.wall_site(depth, az);
                for psi in [-0.5, 0.0, 0.3] {
                    for finger in [g.fingertip(), params(0.01, 0.1, 0.002, 1.0, 0.0, al).finger] {
                        let p = PinchParams {
                            hoop_radius: site.hoop_radius,
                            wall_thickness: target.nozzle.wall_thickness,
                            force: 60.0 + 50.0 * k as f64,
                            psi,
                            finger,
                            wall_material: target.nozzle.material,
                        };
                        let grasp = pinch_grasp(&target.mass, &site, &p).unwrap();
                        let full = ism::evaluate(&grasp, &opts).unwrap();
                        let fast = ism::spectrum(&grasp, &opts).unwrap();
                        assert_eq!(fast.class, full.class);
                        assert_eq!(fast.eigenvalues.len(), full.eigenvalues.len());
                        let scale =
                            full.eigenvalues.iter().filter(|x| x.is_finite()).fold(0.0f64, |m, x| m.max(x.abs()));
                        for (a, b) in fast.eigenvalues.iter().zip(&full.eigenvalues) {
                            assert!(a == b || (a - b).abs() <= 1e-12 * scale, "{name} {a} vs {b} (scale {scale})");
                        }
                        checked += 1;
                    }
                }
            }
        }
        assert_eq!(checked, 72);
    }

    #[test]
    fn closed_form_sphere_stiffness_equals_the_general_contact_model() {
        let al = models::material("aluminium").unwrap();
        let pla = models::material("pla").unwrap();
        for (rf, r, t, f, psi, fm) in [
            (0.01, 0.04, 0.002, 180.0, 0.0, al),
            (0.008, 0.1, 0.005, 50.0, 0.4, pla),
            (0.03, 0.035, 0.0, 220.0, -1.0, al),
        ] {
            let p = params(rf, r, t, f, psi, fm);
            let closed = sphere_pinch(rf, &p).unwrap().matrix();
            let contacts = pinch_contacts(&Vector3::zeros(), &Vector3::x(), &Vector3::z(), &p).unwrap();
            let mut general = Matrix6::zeros();
            for (i, c) in contacts.iter().enumerate() {
                ism::add_contact(&mut general, &c.stiffness(i).unwrap(), &Vector3::zeros());
            }
            let err = (closed - general).norm() / general.norm();
            assert!(err < 1e-12, "r_f {rf} r {r} t {t} psi {psi}: relative difference {err}\n{closed}\n{general}");
        }
    }

    #[test]
    fn closed_form_declines_invalid_contacts() {
        let al = models::material("aluminium").unwrap();
        let p = params(0.039, 0.04, 0.002, 180.0, 0.0, al);
        assert!(sphere_pinch(0.039, &p).is_none());
        let t = models::target("star24c").unwrap();
        let s = PinchScorer::new(&t.mass).unwrap().at(&t.wall_site(0.01, 0.0)).unwrap();
        assert!(matches!(s.eigenvalues(&p), Err(ScoreError::Contact(ContactError::Singular { index: 1, .. }))));
    }

    #[test]
    fn the_block_fast_paths_agree_with_the_dense_reduction_and_cholesky() {
        let al = models::material("aluminium").unwrap();
        let pla = models::material("pla").unwrap();
        let t = models::target("star24c").unwrap();
        let scorer = PinchScorer::new(&t.mass).unwrap();
        let mut stable = [0, 0];
        for i in 0..200 {
            let x = i as f64 / 200.0;
            let site = scorer.at(&t.wall_site(0.002 + 0.03 * x, 6.0 * x)).unwrap();
            let fm = if i % 2 == 0 { al } else { pla };
            // Forces from 2 N to 400 N and tips from 2 mm to 30 mm.
            let mut p = params(0.002 + 0.028 * ((i * 7) % 200) as f64 / 200.0, 0.04, 0.002, 2.0 + 398.0 * x, 0.0, fm);
            // Physical pinches here are all stable; overrides (a soft or negative tangential stiffness, which only
            // the algebra sees) make indefinite K_o for the positive-definiteness test to tell apart.
            if i % 3 == 0 {
                p.finger.stiffness.tangential = Some(-2e4 + 4e4 * x);
            }
            let k = site.stiffness(&p).unwrap();
            let dense = eig::sym6_eigenvalues(&site.metric().reduce(&k).data.0).unwrap();
            let fast = site.eigenvalues(&p).unwrap();
            let scale = dense.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            for (a, b) in fast.iter().zip(&dense) {
                assert!((a - b).abs() <= 1e-12 * scale, "{fast:?} vs {dense:?}");
            }
            assert!((site.lambda_min(&p).unwrap() - dense[0]).abs() <= 1e-12 * scale);
            let chol = Metric::is_stable(&k);
            assert_eq!(site.is_stable(&p).unwrap(), chol, "{dense:?}");
            stable[chol as usize] += 1;
        }
        assert!(stable[0] > 0 && stable[1] > 0, "both kinds of pinch: {stable:?}");
    }

    #[test]
    fn lambda_min_alone_is_the_least_of_all_six_on_stable_and_unstable_pinches() {
        // Finger radii up to the hoop radius, forces, ψ, wall thicknesses and stiffness overrides (a soft tangential
        // or torsional one makes some pinches unstable): λ_min alone (Newton on the likely block, a test or a
        // solve of the other) against the least of the two blocks' closed forms.
        let al = models::material("aluminium").unwrap();
        let (mut negative, mut positive) = (0, 0);
        for name in ["star13b", "star24c", "star48b"] {
            let t = models::target(name).unwrap();
            let scorer = PinchScorer::new(&t.mass).unwrap();
            for i in 0..12 {
                let site = t.wall_site(0.002 + 0.004 * i as f64, 0.5 * i as f64);
                let at = scorer.at(&site).unwrap();
                for (j, (rf_frac, f, psi, wall)) in [
                    (0.05, 5.0, 0.0, 0.001),
                    (0.2, 60.0, 0.4, 0.002),
                    (0.5, 180.0, -0.7, 0.003),
                    (0.9, 400.0, 1.2, 0.002),
                ]
                .into_iter()
                .enumerate()
                {
                    for stiffness in [
                        StiffnessOverride::default(),
                        StiffnessOverride { tangential: Some(1e-3), ..Default::default() },
                        StiffnessOverride { torsional: Some(1e-9), normal: Some(1e9), ..Default::default() },
                    ] {
                        let mut p = params(rf_frac * site.hoop_radius, site.hoop_radius, wall, f, psi, al);
                        p.finger.stiffness = stiffness;
                        let Ok(all) = at.eigenvalues(&p) else { continue };
                        let scale = all.iter().fold(0.0f64, |m, x| m.max(x.abs()));
                        let l = at.lambda_min(&p).unwrap();
                        assert!((l - all[0]).abs() <= 1e-12 * scale, "{name} site {i} case {j}: {l} vs {all:?}");
                        (negative, positive) = (negative + (all[0] < 0.0) as usize, positive + (all[0] > 0.0) as usize);
                    }
                }
            }
        }
        assert!(negative > 10 && positive > 100, "{negative} unstable, {positive} stable");
    }

    #[test]
    fn the_mirror_split_holds_on_axisymmetric_targets_only_and_gives_the_full_evaluation_s_lambda() {
        let al = models::material("aluminium").unwrap();
        let opts = ScoreOptions::default();
        for name in ["star13b", "star24c", "star48b"] {
            let t = models::target(name).unwrap();
            // The same body with its COM moved off the axis and its inertia tilted: no mirror plane.
            let mut skew = t.mass;
            skew.com += Vector3::new(0.01, -0.02, 0.0);
            skew.inertia[(0, 1)] += 0.05 * skew.inertia[(0, 0)];
            skew.inertia[(1, 0)] = skew.inertia[(0, 1)];
            for (body, split) in [(t.mass, true), (skew, false)] {
                let scorer = PinchScorer::new(&body).unwrap();
                for i in 0..24 {
                    let site = t.wall_site(0.003 + 0.001 * i as f64, 0.27 * i as f64);
                    let at = scorer.at(&site).unwrap();
                    assert_eq!(at.is_mirror_split(), split, "{name} site {i}");
                    let p = params(0.004 + 0.001 * i as f64, site.hoop_radius, 0.002, 20.0 + 15.0 * i as f64, 0.3, al);
                    let full = evaluate_pinch(&body, &site, &p, &opts).unwrap().eigenvalues;
                    let fast = at.eigenvalues(&p).unwrap();
                    let scale = full.iter().fold(0.0f64, |m, x| m.max(x.abs()));
                    for (a, b) in fast.iter().zip(&full) {
                        assert!((a - b).abs() <= 1e-12 * scale, "{name} {split}: {fast:?} vs {full:?}");
                    }
                    assert!((at.lambda_min(&p).unwrap() - full[0]).abs() <= 1e-12 * scale);
                }
            }
        }
    }

    #[test]
    fn one_contact_pencil_scores_every_site_as_the_whole_spectrum_does() {
        // Pads and spheres: the pinch's contacts do not depend on the site, so their pencil, built once, gives
        // each site exactly the λ of the grasp built there.
        let g = crate::gripper::Gripper::load("robotiq-2f85").unwrap();
        let al = models::material("aluminium").unwrap();
        let t = models::target("star24c").unwrap();
        let opts = ScoreOptions::default();
        for finger in [g.fingertip(), params(0.01, 0.04, 0.002, 180.0, 0.0, al).finger] {
            let p = PinchParams { finger, ..params(0.01, 0.15, 0.002, 120.0, 0.3, al) };
            let pencil =
                ism::ContactPencil::new(&pinch_contacts(&Vector3::zeros(), &Vector3::x(), &Vector3::z(), &p).unwrap())
                    .unwrap();
            for i in 0..12 {
                let site = t.wall_site(0.005 + 0.002 * i as f64, 0.52 * i as f64);
                let whole = ism::spectrum(&pinch_grasp(&t.mass, &site, &p).unwrap(), &opts).unwrap();
                let shared = pencil.spectrum(&pinch_body(&t.mass, &site), &Vector3::zeros(), &opts).unwrap();
                assert_eq!(whole, shared);
            }
        }
    }
}
