//! Grasp assembly K_o = Σ T_iᵀ K_c,i T_i (+ gravity) (paper Eqs. 5–6, ism.md §4), the spatial mass matrix and
//! the stability measure: the generalised eigenvalues of K_o v = λ M v (Bruyninckx et al. 1998; ism.md §5).

use nalgebra::{DMatrix, Matrix3, Matrix6, SymmetricEigen, Vector3, Vector6};
use serde::Serialize;

use super::compliance::ComplianceSource;
use super::contact::{Contact, ContactModel, ContactStiffness};
use super::eig;
use super::error::{ContactError, ScoreError};

/// Rigid-body mass properties.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MassProperties {
    /// Mass m (kg).
    pub mass: f64,
    /// Centre of mass (m, world frame).
    pub com: Vector3<f64>,
    /// Inertia tensor about the COM, world axes (kg·m²).
    pub inertia: Matrix3<f64>,
}

/// [v×], the cross-product matrix.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

fn blocks(m: &Matrix6<f64>) -> [Matrix3<f64>; 4] {
    [
        m.fixed_view::<3, 3>(0, 0).into_owned(),
        m.fixed_view::<3, 3>(0, 3).into_owned(),
        m.fixed_view::<3, 3>(3, 0).into_owned(),
        m.fixed_view::<3, 3>(3, 3).into_owned(),
    ]
}

fn from_blocks(a: &Matrix3<f64>, b: &Matrix3<f64>, c: &Matrix3<f64>, d: &Matrix3<f64>) -> Matrix6<f64> {
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(a);
    m.fixed_view_mut::<3, 3>(0, 3).copy_from(b);
    m.fixed_view_mut::<3, 3>(3, 0).copy_from(c);
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(d);
    m
}

impl MassProperties {
    /// Checks m > 0 and a symmetric positive-definite inertia that satisfies the triangle inequality.
    pub fn validate(&self) -> Result<(), super::error::ValueError> {
        self.validate_message().map_err(super::error::ValueError)
    }

    fn validate_message(&self) -> Result<(), String> {
        if !(self.mass.is_finite() && self.mass > 0.0) {
            return Err(format!("mass must be positive (kg), got {}", self.mass));
        }
        if !self.com.iter().all(|x| x.is_finite()) {
            return Err("com must be finite".into());
        }
        let i = &self.inertia;
        if !i.iter().all(|x| x.is_finite()) || (i - i.transpose()).norm() > 1e-9 * i.norm() {
            return Err("inertia must be a finite symmetric 3×3 matrix".into());
        }
        let p = SymmetricEigen::new(*i).eigenvalues;
        let (mut a, mut b, mut c) = (p[0], p[1], p[2]);
        if a > b {
            std::mem::swap(&mut a, &mut b);
        }
        if b > c {
            std::mem::swap(&mut b, &mut c);
        }
        if a > b {
            std::mem::swap(&mut a, &mut b);
        }
        if a <= 0.0 {
            return Err(format!("inertia must be positive definite, principal moments {a}, {b}, {c} kg·m²"));
        }
        if a + b < c * (1.0 - 1e-9) {
            return Err(format!("inertia violates the triangle inequality (principal moments {a}, {b}, {c} kg·m²)"));
        }
        Ok(())
    }

    /// The spatial mass matrix about `reference` (world axes), twist order (v, ω):
    /// M = [[m I, −m[c×]], [m[c×], I_c − m[c×][c×]]] with c = COM − reference.
    pub fn spatial_matrix(&self, reference: &Vector3<f64>) -> Matrix6<f64> {
        let c = skew(&(self.com - reference));
        let m = self.mass;
        from_blocks(&(Matrix3::identity() * m), &(-c * m), &(c * m), &(self.inertia - c * c * m))
    }

    /// Mass and inertia scaled by `factor` (same shape, same COM).
    pub fn scaled(&self, factor: f64) -> Self {
        Self { mass: self.mass * factor, com: self.com, inertia: self.inertia * factor }
    }

    /// The same body seen in another frame: `rotation` maps this frame's coordinates to the new one's, then
    /// `translation` is added (x' = R x + t).
    pub fn transformed(&self, rotation: &Matrix3<f64>, translation: &Vector3<f64>) -> Self {
        Self {
            mass: self.mass,
            com: rotation * self.com + translation,
            inertia: rotation * self.inertia * rotation.transpose(),
        }
    }
}

/// Adds contact `s`'s T_iᵀ K_c T_i to `k_o` for reference point `reference`, with
/// T_i = [[R_iᵀ, −R_iᵀ[p_i×]], [0, R_iᵀ]] and p_i = contact − reference (paper Eq. 5).
pub fn add_contact(k_o: &mut Matrix6<f64>, s: &ContactStiffness, reference: &Vector3<f64>) {
    *k_o += to_reference(&s.k_c, s, reference);
}

/// Tᵀ X T for a contact-frame 6×6 matrix X of contact `s` (Eq. 5's transform to world axes about `reference`).
pub fn to_reference(x: &Matrix6<f64>, s: &ContactStiffness, reference: &Vector3<f64>) -> Matrix6<f64> {
    about(&world_blocks(x, &s.frame), &s.position, reference)
}

/// The half of [`to_reference`] that does not depend on the reference point: X's 3×3 blocks in world axes,
/// R A Rᵀ, R B Rᵀ, R C Rᵀ, R D Rᵀ for the contact frame R.
fn world_blocks(x: &Matrix6<f64>, r: &Matrix3<f64>) -> [Matrix3<f64>; 4] {
    let rt = r.transpose();
    let [a, b, c, d] = blocks(x);
    [r * a * rt, r * b * rt, r * c * rt, r * d * rt]
}

/// The other half: world-axis blocks of a contact at `position` moved to `reference` (p = position − reference:
/// B − A[p×], [p×]A + C, [p×](B − A[p×]) − C[p×] + D).
fn about(w: &[Matrix3<f64>; 4], position: &Vector3<f64>, reference: &Vector3<f64>) -> Matrix6<f64> {
    let [a, b, c, d] = w;
    let p = skew(&(position - reference));
    let b2 = b - a * p;
    let c2 = p * a + c;
    let d2 = p * b2 - c * p + d;
    from_blocks(a, &b2, &c2, &d2)
}

/// The gravity term of Eq. 5: force f_g = m g at the COM adds [[0, 0], [[f_g×], −[f_g×][c×]]], c = COM − reference.
pub fn gravity_stiffness(body: &MassProperties, gravity: &Vector3<f64>, reference: &Vector3<f64>) -> Matrix6<f64> {
    let fg = skew(&(gravity * body.mass));
    let c = skew(&(body.com - reference));
    let z = Matrix3::zeros();
    from_blocks(&z, &z, &fg, &(-fg * c))
}

/// A grasp: contacts on a body, the reference point O_w and gravity.
#[derive(Debug, Clone, PartialEq)]
pub struct Grasp {
    /// The contacts.
    pub contacts: Vec<Contact>,
    /// The grasped body.
    pub body: MassProperties,
    /// Reference point O_w (m, world); the λ do not depend on it.
    pub reference_point: Vector3<f64>,
    /// Gravitational acceleration (m/s², world); zero in orbit (Eq. 6).
    pub gravity: Vector3<f64>,
}

/// Stability class from the sign of λ_min (paper §2.3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StabilityClass {
    /// All λ > 0: asymptotically stable.
    Stable,
    /// λ_min ≈ 0 (within the relative tolerance) with the rest positive.
    Marginal,
    /// Some λ < 0.
    Unstable,
}

impl std::fmt::Display for StabilityClass {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Stable => "stable",
            Self::Marginal => "marginal",
            Self::Unstable => "unstable",
        })
    }
}

/// Options of the stability evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScoreOptions {
    /// |λ_min| ≤ tol · max|λ| counts as zero (marginal). Default 1e-9: well above round-off (~1e-15) and well
    /// below any physical stiffness ratio of a real grasp.
    pub marginal_tolerance: f64,
    /// The grasp is out of equilibrium when its net force exceeds this fraction of the summed contact force
    /// magnitudes (or its net moment the same times the largest lever arm). Default 1e-9.
    pub balance_tolerance: f64,
}

impl Default for ScoreOptions {
    fn default() -> Self {
        Self { marginal_tolerance: 1e-9, balance_tolerance: 1e-9 }
    }
}

/// Classifies ascending eigenvalues (+∞ entries are rigid modes and only count as positive); a NaN is an error,
/// never a class.
pub fn classify(eigenvalues: &[f64], tol: f64) -> Result<StabilityClass, eig::EigenError> {
    if eigenvalues.iter().any(|x| x.is_nan() || *x == f64::NEG_INFINITY) {
        return Err(eig::EigenError::NonFinite);
    }
    let scale = eigenvalues.iter().filter(|x| x.is_finite()).fold(0.0f64, |m, x| m.max(x.abs()));
    let min = eigenvalues.iter().copied().fold(f64::INFINITY, f64::min);
    Ok(if min < -tol * scale {
        StabilityClass::Unstable
    } else if min <= tol * scale {
        StabilityClass::Marginal
    } else {
        StabilityClass::Stable
    })
}

/// Per-contact part of the stability report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ContactReport {
    /// Normal stiffness k_n (N/m).
    pub k_n: f64,
    /// Tangential stiffness k_t (N/m).
    pub k_t: f64,
    /// Torsional stiffness k_θ (N·m/rad).
    pub k_theta: f64,
    /// Hertz contact radius a (m), when evaluated.
    pub contact_radius: Option<f64>,
    /// Hertz effective radius R_e (m), when evaluated.
    pub effective_radius: Option<f64>,
    /// Where k_n, k_t, k_θ came from.
    pub stiffness_source: ComplianceSource,
    /// The contact model (Hertzian point, or planar line-contact limit).
    pub contact_model: ContactModel,
}

/// The full stability analysis of a grasp.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Stability {
    /// Generalised eigenvalues λ of K_o v = λ M v (s⁻²), ascending; `null` in JSON (∞ here) for rigid modes.
    pub eigenvalues: Vec<f64>,
    /// λ_min (s⁻²), the score.
    pub lambda_min: f64,
    /// Stability class.
    pub class: StabilityClass,
    /// √λ_min / 2π (Hz), the softest natural frequency; `None` unless λ_min > 0.
    pub softest_mode_hz: Option<f64>,
    /// The softest mode as a twist (v m/s, ω rad/s) about the reference point, world axes, M-normalised.
    pub softest_mode: [f64; 6],
    /// The component (tx, ty, tz, rx, ry, rz) holding most of the softest mode's kinetic energy.
    pub softest_mode_axis: &'static str,
    /// K_o (rows), about the reference point, world axes; not symmetrised.
    pub stiffness_matrix: [[f64; 6]; 6],
    /// M (rows), about the reference point, world axes.
    pub mass_matrix: [[f64; 6]; 6],
    /// Net wrench on the object (force N; moment N·m about the reference point), world: zero at equilibrium.
    pub net_wrench: [f64; 6],
    /// ‖K_o − K_oᵀ‖_F / ‖K_o‖_F: the two parts below together (ism.md §4: K_o − K_oᵀ = C(W_net) + Σ T_iᵀ E_i T_i).
    pub asymmetry: f64,
    /// ‖C(W_net)‖_F / ‖K_o‖_F: the part the net wrench makes, zero at equilibrium.
    pub imbalance_asymmetry: f64,
    /// ‖Σ T_iᵀ E_i T_i‖_F / ‖K_o‖_F: the circulatory (non-conservative) part of the follower preloads F_t and M_o,
    /// which stays at equilibrium; zero with normal forces alone. The eigenvalues are those of K_o's symmetric
    /// part either way.
    pub nonconservative: f64,
    /// `false` when the net wrench is not zero (see [`ScoreOptions::balance_tolerance`]): the eigenvalues are then
    /// those of K_o's symmetric part, and the imbalance is reported, not hidden.
    pub balanced: bool,
    /// Number of rigid modes (planar pads' line contacts) removed as constraints.
    pub rigid_modes: usize,
    /// Per-contact compliances and models.
    pub contacts: Vec<ContactReport>,
}

fn rows(m: &Matrix6<f64>) -> [[f64; 6]; 6] {
    std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)]))
}

const AXES: [&str; 6] = ["tx", "ty", "tz", "rx", "ry", "rz"];

fn validate_contact(i: usize, c: &Contact) -> Result<(), ContactError> {
    let bad = |field: &'static str, reason: String| ContactError::Invalid { index: i, field, reason };
    let finite3 = |v: &Vector3<f64>| v.iter().all(|x| x.is_finite());
    if !finite3(&c.position) {
        return Err(bad("position", "must be finite".into()));
    }
    let n = c.object_normal.norm();
    if !finite3(&c.object_normal) || (n - 1.0).abs() > 1e-6 {
        return Err(bad("object_normal", format!("must be a unit vector, has length {n}")));
    }
    let d = c.object_direction.norm();
    if !finite3(&c.object_direction) || (d - 1.0).abs() > 1e-6 {
        return Err(bad("object_direction", format!("must be a unit vector, has length {d}")));
    }
    let dot = c.object_normal.dot(&c.object_direction);
    if dot.abs() > 1e-6 {
        return Err(bad("object_direction", format!("must be perpendicular to object_normal (dot product {dot})")));
    }
    if !c.object_curvatures.iter().chain(&c.finger_curvatures).all(|k| k.is_finite()) {
        return Err(bad("curvatures", "must be finite".into()));
    }
    if c.finger_curvatures.iter().any(|k| *k < 0.0) {
        return Err(bad("finger_curvatures", "a fingertip must be convex or flat (curvatures ≥ 0)".into()));
    }
    if !(c.normal_force.is_finite() && c.normal_force > 0.0) {
        return Err(bad("normal_force", format!("must be positive (N), got {}", c.normal_force)));
    }
    if !c.psi.is_finite() {
        return Err(bad("psi", "must be finite".into()));
    }
    if !(c.tangential_force.iter().all(|x| x.is_finite()) && c.torsional_moment.is_finite()) {
        return Err(bad("tangential_force", "preloads must be finite".into()));
    }
    for (field, m) in [("finger_material", &c.finger_material), ("object_material", &c.object_material)] {
        if let Some(m) = m {
            m.validate().map_err(|r| bad(field, r.0))?;
        }
    }
    for (field, v) in [
        ("stiffness.normal", c.stiffness.normal),
        ("stiffness.tangential", c.stiffness.tangential),
        ("stiffness.torsional", c.stiffness.torsional),
    ] {
        if let Some(v) = v
            && !(v.is_finite() && v > 0.0)
        {
            return Err(bad(field, format!("must be positive, got {v}")));
        }
    }
    Ok(())
}

/// K_o of a grasp with its parts.
#[derive(Debug, Clone, PartialEq)]
pub struct Assembly {
    /// K_o about the reference point (with gravity), not symmetrised.
    pub k_o: Matrix6<f64>,
    /// Every contact's K_c and frame.
    pub contacts: Vec<ContactStiffness>,
    /// Net wrench on the object (force; moment about the reference point).
    pub net_wrench: Vector6<f64>,
}

/// Builds every contact's K_c (validating inputs), K_o about the reference point (with gravity) and the net wrench.
pub fn assemble(grasp: &Grasp) -> Result<Assembly, ScoreError> {
    if grasp.contacts.is_empty() {
        return Err(ScoreError::NoContacts);
    }
    grasp.body.validate().map_err(|e| ScoreError::Mass(e.0))?;
    let o = grasp.reference_point;
    let mut k_o = Matrix6::zeros();
    let mut wrench = Vector6::zeros();
    let mut stiff = Vec::with_capacity(grasp.contacts.len());
    for (i, c) in grasp.contacts.iter().enumerate() {
        validate_contact(i, c)?;
        let s = c.stiffness(i)?;
        add_contact(&mut k_o, &s, &o);
        let moment = (s.position - o).cross(&s.force) + s.moment;
        wrench += Vector6::new(s.force.x, s.force.y, s.force.z, moment.x, moment.y, moment.z);
        stiff.push(s);
    }
    if grasp.gravity != Vector3::zeros() {
        k_o += gravity_stiffness(&grasp.body, &grasp.gravity, &o);
        let fg = grasp.gravity * grasp.body.mass;
        let mg = (grasp.body.com - o).cross(&fg);
        wrench += Vector6::new(fg.x, fg.y, fg.z, mg.x, mg.y, mg.z);
    }
    Ok(Assembly { k_o, contacts: stiff, net_wrench: wrench })
}

/// Scores a grasp: all generalised eigenvalues, λ_min, class, softest mode, net wrench and asymmetry.
///
/// The paper's nominal pinch (Table 1: STAR-24C, 180 N, 10 mm aluminium tips, r = 40 mm, 2 mm wall, 10 mm below
/// the exit), built as a [`Grasp`] and scored:
/// ```
/// use nozzle_grasp::score::{self, FingerShape, Fingertip, Material, PinchParams, ScoreOptions, StiffnessOverride};
/// let al = Material::new("al", 70e9, 0.33);
/// let target = nozzle_grasp::models::target("star24c").unwrap();
/// let finger = Fingertip {
///     shape: FingerShape::Sphere { radius: 0.01 },
///     material: al,
///     stiffness: StiffnessOverride::default(),
/// };
/// let p = PinchParams { hoop_radius: 0.04, wall_thickness: 0.002, force: 180.0, psi: 0.0, finger, wall_material: al };
/// let grasp = score::pinch_grasp(&target.mass, &target.wall_site(0.01, 0.0), &p).unwrap();
/// let s = score::evaluate(&grasp, &ScoreOptions::default()).unwrap();
/// assert_eq!(s.class, score::StabilityClass::Stable);
/// assert!(s.balanced && s.nonconservative == 0.0);
/// println!("λ_min {:.4} s⁻², softest mode {:.3} Hz", s.lambda_min, s.softest_mode_hz.unwrap());
/// ```
///
/// K_o and M are reported about the grasp's reference point; the eigenproblem itself is solved about the COM
/// (assembled there directly), where it is best conditioned: the λ are invariant to the reference point, and this
/// way they are also numerically independent of it (a far reference point would otherwise cost digits through
/// the cancellation of large lever-arm terms).
pub fn evaluate(grasp: &Grasp, opts: &ScoreOptions) -> Result<Stability, ScoreError> {
    let Assembly { k_o, contacts: stiff, net_wrench: wrench } = assemble(grasp)?;
    let o = grasp.reference_point;
    let com = grasp.body.com;
    let m = grasp.body.spatial_matrix(&o);
    let knorm = k_o.norm();
    let rel = |x: f64| if knorm > 0.0 { x / knorm } else { 0.0 };
    let asymmetry = rel((k_o - k_o.transpose()).norm());
    let circulatory: Matrix6<f64> = stiff.iter().map(|s| to_reference(&s.e_c, s, &o)).sum();
    let nonconservative = rel(circulatory.norm());
    let imbalance_asymmetry = rel((k_o - k_o.transpose() - circulatory).norm());

    let (k_s, m_com) = pencil_about_com(&grasp.body, &grasp.gravity, &stiff);
    let rigid = rigid_directions(&stiff);
    let (q, n_rigid) = constraint_complement(&rigid);
    let kq = q.transpose() * DMatrix::from_column_slice(6, 6, k_s.as_slice()) * &q;
    let mq = q.transpose() * DMatrix::from_column_slice(6, 6, m_com.as_slice()) * &q;
    let chol = mq.cholesky().ok_or_else(|| ScoreError::Mass("mass matrix is not positive definite".into()))?;
    let l_inv = chol.l().try_inverse().ok_or_else(|| ScoreError::Mass("mass matrix is singular".into()))?;
    let a = &l_inv * &kq * l_inv.transpose();
    let a = (&a + a.transpose()) * 0.5;
    if a.iter().any(|x| !x.is_finite()) {
        return Err(eig::EigenError::NonFinite.into());
    }
    let se = SymmetricEigen::new(a);
    let mut order: Vec<usize> = (0..se.eigenvalues.len()).collect();
    order.sort_by(|&i, &j| se.eigenvalues[i].total_cmp(&se.eigenvalues[j]));
    let mut eigenvalues: Vec<f64> = order.iter().map(|&i| se.eigenvalues[i]).collect();
    eigenvalues.extend(std::iter::repeat_n(f64::INFINITY, n_rigid));
    let lambda_min = eigenvalues[0];
    let class = classify(&eigenvalues, opts.marginal_tolerance)?;
    // Mode as a twist about the COM, x = Q L⁻ᵀ y, then moved to the reference point: v_o = v_c + ω × (o − c).
    let y = se.eigenvectors.column(order[0]).into_owned();
    let x = &q * (l_inv.transpose() * y);
    let (v_c, w) = (Vector3::new(x[0], x[1], x[2]), Vector3::new(x[3], x[4], x[5]));
    let v_o = v_c + w.cross(&(o - com));
    let x6 = Vector6::new(v_o.x, v_o.y, v_o.z, w.x, w.y, w.z);
    let mx = m * x6;
    let axis = (0..6).max_by(|&i, &j| (x6[i] * mx[i]).abs().total_cmp(&(x6[j] * mx[j]).abs())).unwrap_or(0);

    // Equilibrium from the net wrench itself, scaled by the contact forces and lever arms.
    let f_scale: f64 = stiff.iter().map(|s| s.force.norm()).sum::<f64>() + grasp.body.mass * grasp.gravity.norm();
    let l_scale = stiff.iter().map(|s| (s.position - o).norm()).fold(1e-3, f64::max);
    let tol = opts.balance_tolerance * f_scale;
    let balanced = Vector3::new(wrench[0], wrench[1], wrench[2]).norm() <= tol
        && Vector3::new(wrench[3], wrench[4], wrench[5]).norm() <= tol * l_scale;

    Ok(Stability {
        softest_mode_hz: (class == StabilityClass::Stable).then(|| lambda_min.sqrt() / (2.0 * std::f64::consts::PI)),
        eigenvalues,
        lambda_min,
        class,
        softest_mode: std::array::from_fn(|i| x6[i]),
        softest_mode_axis: AXES[axis],
        stiffness_matrix: rows(&k_o),
        mass_matrix: rows(&m),
        net_wrench: std::array::from_fn(|i| wrench[i]),
        asymmetry,
        imbalance_asymmetry,
        nonconservative,
        balanced,
        rigid_modes: n_rigid,
        contacts: stiff
            .iter()
            .map(|s| ContactReport {
                k_n: s.compliance.k_n,
                k_t: s.compliance.k_t,
                k_theta: s.compliance.k_theta,
                contact_radius: s.compliance.contact_radius,
                effective_radius: s.compliance.effective_radius,
                stiffness_source: s.compliance.source,
                contact_model: s.model,
            })
            .collect(),
    })
}

/// sym(K) (gravity and contacts) and M about the COM: the eigenproblem is solved there whatever the reference point.
fn pencil_about_com(
    body: &MassProperties,
    gravity: &Vector3<f64>,
    stiff: &[ContactStiffness],
) -> (Matrix6<f64>, Matrix6<f64>) {
    pencil_about_com_with(body, gravity, |k_com, com| stiff.iter().for_each(|s| add_contact(k_com, s, com)))
}

/// [`pencil_about_com`] with the contacts' terms added to K about the COM by `add_contacts(K, COM)`.
fn pencil_about_com_with(
    body: &MassProperties,
    gravity: &Vector3<f64>,
    add_contacts: impl Fn(&mut Matrix6<f64>, &Vector3<f64>),
) -> (Matrix6<f64>, Matrix6<f64>) {
    let com = body.com;
    let mut k_com = gravity_stiffness(body, gravity, &com);
    add_contacts(&mut k_com, &com);
    ((k_com + k_com.transpose()) * 0.5, body.spatial_matrix(&com))
}

/// Rigid rotation directions (planar pads) as twists: they become constraints, and the eigenproblem is restricted
/// to their complement. A pure rotation constraint reads the same about any point.
fn rigid_directions(stiff: &[ContactStiffness]) -> Vec<Vector6<f64>> {
    stiff.iter().flat_map(|s| s.rigid_rotations.iter().map(|d| Vector6::new(0.0, 0.0, 0.0, d.x, d.y, d.z))).collect()
}

/// The λ of a grasp, and its class, without the rest of [`evaluate`] (the softest mode, the asymmetry measures, the
/// per-contact report): the same pencil restricted to the same complement of the rigid directions, on fixed-size
/// matrices and the [`eig`] solver. The complement of dimension d < 6 is padded to 6 with decoupled rows whose
/// eigenvalue lies above the whole spectrum (twice a Gershgorin bound) and is then dropped. Same λ as
/// [`evaluate`] to rounding; the planner scores every candidate with it.
pub fn spectrum(grasp: &Grasp, opts: &ScoreOptions) -> Result<Spectrum, ScoreError> {
    if grasp.contacts.is_empty() {
        return Err(ScoreError::NoContacts);
    }
    grasp.body.validate().map_err(|e| ScoreError::Mass(e.0))?;
    ContactPencil::new(&grasp.contacts)?.spectrum(&grasp.body, &grasp.gravity, opts)
}

/// The contacts' half of [`spectrum`]: their stiffness and the complement of their rigid directions, which do not
/// depend on the body. Scoring one set of contacts against many bodies (one pinch geometry at many wall sites,
/// each placing the target differently in the pinch frame) computes it once.
#[derive(Debug, Clone)]
pub struct ContactPencil {
    /// Each contact's K_c in world axes ([`world_blocks`]) and its position: the per-body part of Eq. 5 is then
    /// only the move to the body's COM.
    world: Vec<([Matrix3<f64>; 4], Vector3<f64>)>,
    /// Columns: the free directions (the three translations, then the rotations off the rigid directions' span),
    /// padded to 6 with zero columns.
    q: Matrix6<f64>,
    free: usize,
}

impl ContactPencil {
    /// From the contacts (validated as [`evaluate`] does).
    pub fn new(contacts: &[Contact]) -> Result<Self, ScoreError> {
        if contacts.is_empty() {
            return Err(ScoreError::NoContacts);
        }
        let mut stiff = Vec::with_capacity(contacts.len());
        for (i, c) in contacts.iter().enumerate() {
            validate_contact(i, c)?;
            stiff.push(c.stiffness(i)?);
        }
        // Free directions by the rule of `constraint_complement`, on the rotational 3×3 block where all of D Dᵀ
        // lives.
        let mut ddt = Matrix3::zeros();
        for d in rigid_directions(&stiff) {
            let w = Vector3::new(d[3], d[4], d[5]);
            ddt += w * w.transpose();
        }
        let mut q = Matrix6::<f64>::zeros();
        for i in 0..3 {
            q[(i, i)] = 1.0;
        }
        let mut free = 3;
        if ddt == Matrix3::zeros() {
            for i in 3..6 {
                q[(i, i)] = 1.0;
            }
            free = 6;
        } else {
            let se = SymmetricEigen::new(ddt);
            let top = se.eigenvalues.iter().fold(0.0f64, |m, x| m.max(*x));
            for i in 0..3 {
                if se.eigenvalues[i] <= 1e-9 * top {
                    let v = se.eigenvectors.column(i);
                    for r in 0..3 {
                        q[(3 + r, free)] = v[r];
                    }
                    free += 1;
                }
            }
        }
        let world = stiff.iter().map(|s| (world_blocks(&s.k_c, &s.frame), s.position)).collect();
        Ok(Self { world, q, free })
    }

    /// [`spectrum`] of these contacts holding `body` (valid: [`MassProperties::validate`], which is not repeated
    /// here) under `gravity`.
    pub fn spectrum(
        &self,
        body: &MassProperties,
        gravity: &Vector3<f64>,
        opts: &ScoreOptions,
    ) -> Result<Spectrum, ScoreError> {
        let free = self.free;
        let (k_s, m_com) = pencil_about_com_with(body, gravity, |k_com, com| {
            self.world.iter().for_each(|(w, position)| *k_com += about(w, position, com))
        });
        let n_rigid = 6 - free;
        let mut a = self.reduced(&k_s, &m_com)?;
        let bound = (0..free).map(|i| (0..free).map(|j| a[(i, j)].abs()).sum::<f64>()).fold(0.0f64, f64::max);
        for i in free..6 {
            a[(i, i)] = 2.0 * bound + 1.0;
        }
        let all = eig::sym6_eigenvalues(&a.data.0)?;
        let mut eigenvalues: Vec<f64> = all[..free].to_vec();
        eigenvalues.extend(std::iter::repeat_n(f64::INFINITY, n_rigid));
        let class = classify(&eigenvalues, opts.marginal_tolerance)?;
        Ok(Spectrum { lambda_min: eigenvalues[0], eigenvalues, class })
    }

    /// L⁻¹ qᵀKq L⁻ᵀ, symmetrised, with L Lᵀ = qᵀMq (its padding rows unit): the pencil on the free directions as
    /// an ordinary symmetric eigenproblem. q = diag(I₃, Q) (the translations, then the free rotations) and M about
    /// the COM = diag(m I₃, J), so L = diag(√m I₃, L_J) and each 3×3 block is reduced on its own: the products,
    /// factors and inverse of the 6×6 form without their zero blocks, in the same order, so the same values
    /// (`the_pencil_reduced_by_blocks_is_the_full_reduction` holds them to the bit).
    fn reduced(&self, k_s: &Matrix6<f64>, m_com: &Matrix6<f64>) -> Result<Matrix6<f64>, ScoreError> {
        let not_pd = || ScoreError::Mass("mass matrix is not positive definite".into());
        let singular = || ScoreError::Mass("mass matrix is singular".into());
        let block = |m: &Matrix6<f64>, r: usize, c: usize| -> Matrix3<f64> { m.fixed_view::<3, 3>(r, c).into_owned() };
        let q = block(&self.q, 3, 3);
        let qt = q.transpose();
        let (ktt, ktr, krt, krr) = (block(k_s, 0, 0), block(k_s, 0, 3), block(k_s, 3, 0), block(k_s, 3, 3));
        // (qᵀ K) q, as the 6×6 product associates.
        let (kq_tr, kq_rt, kq_rr) = (ktr * q, qt * krt, qt * krr * q);
        let mut mq_rr = qt * block(m_com, 3, 3) * q;
        for i in self.free..6 {
            mq_rr[(i - 3, i - 3)] = 1.0;
        }
        debug_assert!(
            block(m_com, 0, 3) == Matrix3::zeros() && block(m_com, 3, 0) == Matrix3::zeros(),
            "about the COM"
        );
        let m = m_com[(0, 0)];
        if m.is_nan() || m <= 0.0 {
            return Err(not_pd());
        }
        let l_rr = mq_rr.cholesky().ok_or_else(not_pd)?.l();
        // The LU inverse that the 6×6 form takes (a 3×3's `try_inverse` is a closed form, other bits).
        let li = nalgebra::LU::new(l_rr).try_inverse().ok_or_else(singular)?;
        let s = 1.0 / m.sqrt();
        // (L⁻¹ kq) L⁻ᵀ by blocks: L⁻¹ = diag(s I₃, li).
        let (x_tt, x_tr, x_rt, x_rr) = (ktt * s, kq_tr * s, li * kq_rt, li * kq_rr);
        let lit = li.transpose();
        let (a_tt, a_tr, a_rt, a_rr) = (x_tt * s, x_tr * lit, x_rt * s, x_rr * lit);
        let a = from_blocks(&a_tt, &a_tr, &a_rt, &a_rr);
        Ok((a + a.transpose()) * 0.5)
    }
}

/// A grasp's λ and class ([`spectrum`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Spectrum {
    /// λ ascending (s⁻²); +∞ for each rigid (constrained) direction.
    pub eigenvalues: Vec<f64>,
    /// The smallest λ (s⁻²).
    pub lambda_min: f64,
    /// Stable, marginal or unstable ([`classify`]).
    pub class: StabilityClass,
}

/// An orthonormal basis (6 × (6 − r)) of the complement of the span of `dirs`, and r, the span's rank.
fn constraint_complement(dirs: &[Vector6<f64>]) -> (DMatrix<f64>, usize) {
    if dirs.is_empty() {
        return (DMatrix::identity(6, 6), 0);
    }
    let d = DMatrix::from_columns(
        &dirs.iter().map(|v| nalgebra::DVector::from_column_slice(v.as_slice())).collect::<Vec<_>>(),
    );
    // Eigen-decompose the projector-like D Dᵀ: eigenvectors with ~0 eigenvalue span the complement.
    let se = SymmetricEigen::new(&d * d.transpose());
    let top = se.eigenvalues.iter().fold(0.0f64, |m, x| m.max(*x));
    let free: Vec<usize> = (0..6).filter(|&i| se.eigenvalues[i] <= 1e-9 * top).collect();
    let q = DMatrix::from_columns(&free.iter().map(|&i| se.eigenvectors.column(i).into_owned()).collect::<Vec<_>>());
    (q, 6 - free.len())
}

/// Precomputed Cholesky reduction for one mass matrix: the hot path for scoring many grasps of one target
/// about one reference point. Eigenvalues come from the fixed-size solver in [`eig`].
#[derive(Debug, Clone, Copy)]
pub struct Metric {
    l_inv: Matrix6<f64>,
}

impl Metric {
    /// From a symmetric positive-definite mass matrix M; `None` when M is not positive definite.
    pub fn new(m: &Matrix6<f64>) -> Option<Self> {
        let l_inv = m.cholesky()?.l().try_inverse()?;
        Some(Self { l_inv })
    }

    /// L⁻¹ sym(K) L⁻ᵀ, whose ordinary eigenvalues are the generalised λ (lower triangle filled; L⁻¹ is lower
    /// triangular, which the products exploit).
    pub fn reduce(&self, k: &Matrix6<f64>) -> Matrix6<f64> {
        let l = &self.l_inv;
        // B = L⁻¹ sym(K): row i of L⁻¹ has entries 0..=i.
        let mut b = Matrix6::zeros();
        for j in 0..6 {
            for i in 0..6 {
                let mut s = 0.0;
                for m in 0..=i {
                    s += l[(i, m)] * 0.5 * (k[(m, j)] + k[(j, m)]);
                }
                b[(i, j)] = s;
            }
        }
        // A = B L⁻ᵀ, lower triangle: A_ij = Σ_{m ≤ j} B_im L_jm.
        let mut a = Matrix6::zeros();
        for i in 0..6 {
            for j in 0..=i {
                let mut s = 0.0;
                for m in 0..=j {
                    s += b[(i, m)] * l[(j, m)];
                }
                a[(i, j)] = s;
                a[(j, i)] = s;
            }
        }
        a
    }

    /// L⁻¹ S L⁻ᵀ (row arrays, full) for a symmetric S given by each column's nonzeros as (row, value), at most two
    /// per column (a zero value pads a column with one): the reduction of a sparse K_o in about half the flops of
    /// [`Self::reduce`].
    pub fn reduce_sparse(&self, columns: &[[(usize, f64); 2]; 6]) -> eig::Mat6 {
        let l = &self.l_inv;
        // B = L⁻¹ S, by columns: column j is Σ value · (column `row` of L⁻¹, zero above `row`).
        let mut b = [[0.0; 6]; 6];
        for (bj, col) in b.iter_mut().zip(columns) {
            for &(m, v) in col {
                for i in m..6 {
                    bj[i] += v * l[(i, m)];
                }
            }
        }
        // A = B L⁻ᵀ: A_ij = Σ_{m ≤ j} B_im L⁻¹_jm, lower triangle mirrored.
        let mut a = [[0.0; 6]; 6];
        for i in 0..6 {
            for j in 0..=i {
                let mut s = 0.0;
                for m in 0..=j {
                    s += b[m][i] * l[(j, m)];
                }
                a[i][j] = s;
                a[j][i] = s;
            }
        }
        a
    }

    /// All six λ, ascending; an error for a non-finite stiffness or a solve that does not converge.
    pub fn eigenvalues(&self, k: &Matrix6<f64>) -> Result<[f64; 6], eig::EigenError> {
        eig::sym6_eigenvalues(&self.reduce(k).data.0)
    }

    /// λ_min only; errors as [`Self::eigenvalues`].
    pub fn lambda_min(&self, k: &Matrix6<f64>) -> Result<f64, eig::EigenError> {
        eig::sym6_min_eigenvalue(&self.reduce(k).data.0)
    }

    /// `true` when every λ > 0, i.e. sym(K_o) is positive definite (M is): one 6×6 Cholesky, no reduction.
    pub fn is_stable(k: &Matrix6<f64>) -> bool {
        let ks = (k + k.transpose()) * 0.5;
        eig::is_positive_definite6(&ks.data.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn the_pencil_reduced_by_blocks_is_the_full_reduction() {
        // Random stiffness, free rotations (0 to 3 of them, as a rotation block's columns) and bodies about their
        // COM: `ContactPencil::reduced` gives the 6×6 form's matrix, every entry equal.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(14);
        for case in 0..3000 {
            let free = 3 + case % 4;
            let axis =
                Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
            let r = nalgebra::Rotation3::new(axis * 3.0);
            let mut q = Matrix6::<f64>::zeros();
            for i in 0..3 {
                q[(i, i)] = 1.0;
            }
            for c in 3..free {
                for k in 0..3 {
                    q[(3 + k, c)] = r[(k, c - 3)];
                }
            }
            let scale = 10f64.powf(rng.random_range(-2.0..6.0));
            let k_s = Matrix6::from_fn(|_, _| rng.random_range(-1.0..1.0) * scale);
            let k_s = (k_s + k_s.transpose()) * 0.5;
            let g = nalgebra::Matrix3::from_fn(|_, _| rng.random_range(-1.0..1.0));
            let body = MassProperties {
                mass: 10f64.powf(rng.random_range(-1.0..3.0)),
                com: Vector3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                ),
                inertia: g * g.transpose() + Matrix3::identity() * 0.01,
            };
            let m_com = body.spatial_matrix(&body.com);
            let pencil = ContactPencil { world: Vec::new(), q, free };
            let blocks = pencil.reduced(&k_s, &m_com).unwrap();
            let kq = q.transpose() * k_s * q;
            let mut mq = q.transpose() * m_com * q;
            for i in free..6 {
                mq[(i, i)] = 1.0;
            }
            let l_inv = mq.cholesky().unwrap().l().try_inverse().unwrap();
            let a = l_inv * kq * l_inv.transpose();
            let full = (a + a.transpose()) * 0.5;
            assert_eq!(blocks, full, "case {case}, {free} free");
        }
    }
}
