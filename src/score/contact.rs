//! One finger–object contact: frames, curvature matrices (paper Eqs. 1–2) and the contact stiffness K_c
//! (paper Eq. 4, as decoded in ism.md §2).

use nalgebra::{Matrix2, Matrix3, Matrix6, Vector2, Vector3};
use serde::Serialize;

use super::compliance::{self, Compliance, Material, StiffnessOverride};
use super::error::ContactError;

/// A point contact between a fingertip (body A) and the object (body B), in world coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct Contact {
    /// Contact point (m, world frame).
    pub position: Vector3<f64>,
    /// The object's outward unit normal z_B at the contact; the finger pushes along its negative.
    pub object_normal: Vector3<f64>,
    /// The object's first principal direction x_B (the direction of `object_curvatures[0]`), ⟂ the normal.
    pub object_direction: Vector3<f64>,
    /// Object principal curvatures (k_b1, k_b2) (1/m), signed: + convex, − concave.
    pub object_curvatures: [f64; 2],
    /// Finger principal curvatures (k_a1, k_a2) (1/m) along the finger frame's x and y: 1/r_f for a sphere,
    /// 0 for a planar pad.
    pub finger_curvatures: [f64; 2],
    /// Angle ψ (rad) between the finger's and the object's principal frames: [x_A y_A] = [x_B y_B]·R_ψ.
    pub psi: f64,
    /// Normal force F_n > 0 (N) the finger applies to the object, along z_A = −z_B.
    pub normal_force: f64,
    /// Tangential preload F_t (N) on the object, in the finger frame's (x_A, y_A).
    pub tangential_force: Vector2<f64>,
    /// Torsional preload M_o (N·m) on the object about z_A.
    pub torsional_moment: f64,
    /// Fingertip material (for the Hertz model); `None` when stiffness is fully given.
    pub finger_material: Option<Material>,
    /// Object material (for the Hertz model); `None` when stiffness is fully given.
    pub object_material: Option<Material>,
    /// Per-contact stiffness overrides.
    pub stiffness: StiffnessOverride,
}

/// How the contact was modelled.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "model", rename_all = "snake_case")]
pub enum ContactModel {
    /// A single Hertzian point contact with relative curvatures κ₁ ≤ κ₂ (1/m), eig(−(L_A + L_B)).
    Hertzian {
        /// Relative curvatures κ (1/m), ascending.
        kappa: [f64; 2],
    },
    /// A planar pad on a surface with `flat_directions` zero principal curvatures (a cylinder-like wall: 1,
    /// a plane: 2): the limit of a sphere of radius → ∞. Its geometric terms are the finite limit of K_c; rolling
    /// about the axis across the contact line is rigid (infinite stiffness) and removed from the eigenproblem as a
    /// constraint. The compliances must be given, since Hertz's point-contact model does not apply.
    PlanarLimit {
        /// Number of object principal directions with zero curvature.
        flat_directions: usize,
        /// The curved direction is concave (a flat pad inside a bore): the real pad then bears on its two edges,
        /// so the line-contact limit is only indicative.
        concave: bool,
    },
}

/// The contact stiffness and everything derived for one contact.
#[derive(Debug, Clone, PartialEq)]
pub struct ContactStiffness {
    /// K_c in the contact frame, order (u_x, u_y, u_z, θ_x, θ_y, θ_z); δW = −K_c δx.
    pub k_c: Matrix6<f64>,
    /// Finger (contact) frame rotation R_i = [x_A y_A z_A] in world coordinates.
    pub frame: Matrix3<f64>,
    /// Contact point (m, world).
    pub position: Vector3<f64>,
    /// k_n, k_t, k_θ used.
    pub compliance: Compliance,
    /// The contact model.
    pub model: ContactModel,
    /// Rotation directions (world, unit) about which the contact is rigid (planar limit only).
    pub rigid_rotations: Vec<Vector3<f64>>,
    /// The wrench this contact applies on the object: force (N) and moment (N·m) about the contact point, world.
    pub force: Vector3<f64>,
    /// Moment about the contact point (N·m, world): the torsional preload.
    pub moment: Vector3<f64>,
    /// E: the non-conservative part of K_c in the contact frame (ism.md §2), K_c − K_cᵀ = C(f, m) + E for the
    /// follower preloads F_t, M_o; zero with the normal force alone.
    pub e_c: Matrix6<f64>,
}

/// Λ = [[0, 1], [−1, 0]] (paper Eq. 4).
pub fn lambda() -> Matrix2<f64> {
    Matrix2::new(0.0, 1.0, -1.0, 0.0)
}

/// R_ψ = [[cos ψ, sin ψ], [sin ψ, −cos ψ]], a reflection (R_ψ² = I).
pub fn r_psi(psi: f64) -> Matrix2<f64> {
    let (s, c) = psi.sin_cos();
    Matrix2::new(c, s, s, -c)
}

/// L_A = −diag(k_a1, k_a2) (paper Eq. 1).
pub fn finger_curvature_matrix(k_a: [f64; 2]) -> Matrix2<f64> {
    Matrix2::new(-k_a[0], 0.0, 0.0, -k_a[1])
}

/// L_B = R_ψ·(−diag(k_b1, k_b2))·R_ψ, the object's curvature in the finger frame (paper Eq. 2).
pub fn object_curvature_matrix(k_b: [f64; 2], psi: f64) -> Matrix2<f64> {
    let r = r_psi(psi);
    r * Matrix2::new(-k_b[0], 0.0, 0.0, -k_b[1]) * r
}

/// Eigenvalues (ascending) and unit eigenvectors of a symmetric 2×2 matrix.
fn sym2_eigen(m: &Matrix2<f64>) -> ([f64; 2], [Vector2<f64>; 2]) {
    let (a, b, d) = (m[(0, 0)], m[(0, 1)], m[(1, 1)]);
    let mean = 0.5 * (a + d);
    let h = (0.25 * (a - d).powi(2) + b * b).sqrt();
    let (l0, l1) = (mean - h, mean + h);
    // Eigenvector for l1 (the larger); the other is its perpendicular.
    let v1 = if b.abs() > 1e-300 {
        Vector2::new(b, l1 - a).normalize()
    } else if a >= d {
        Vector2::new(1.0, 0.0)
    } else {
        Vector2::new(0.0, 1.0)
    };
    let v0 = Vector2::new(-v1.y, v1.x);
    ([l0, l1], [v0, v1])
}

fn place2(k: &mut Matrix6<f64>, r: usize, c: usize, m: &Matrix2<f64>) {
    for i in 0..2 {
        for j in 0..2 {
            k[(r + i, c + j)] = m[(i, j)];
        }
    }
}

/// Relative tolerance below which a curvature counts as zero (relative to the largest curvature at the contact).
pub const CURVATURE_ZERO_TOL: f64 = 1e-9;

impl Contact {
    /// The finger frame [x_A y_A z_A] in world coordinates: z_A = −z_B, [x_A y_A] = [x_B y_B]·R_ψ.
    pub fn finger_frame(&self) -> Matrix3<f64> {
        let z_b = self.object_normal;
        let x_b = self.object_direction;
        let y_b = z_b.cross(&x_b);
        let (s, c) = self.psi.sin_cos();
        let x_a = x_b * c + y_b * s;
        let y_a = x_b * s - y_b * c;
        Matrix3::from_columns(&[x_a, y_a, -z_b])
    }

    /// K_c (ism.md §2) with its compliance; `index` names the contact in errors.
    pub fn stiffness(&self, index: usize) -> Result<ContactStiffness, ContactError> {
        let l_a = finger_curvature_matrix(self.finger_curvatures);
        let l_b = object_curvature_matrix(self.object_curvatures, self.psi);
        let sum = l_a + l_b;
        let (mu, _) = sym2_eigen(&(-sum));
        let scale = self.finger_curvatures.iter().chain(&self.object_curvatures).fold(0.0f64, |m, k| m.max(k.abs()));
        let tol = CURVATURE_ZERO_TOL * scale;
        let planar_finger = self.finger_curvatures == [0.0, 0.0];
        let f_n = self.normal_force;

        // The four products K_c is built from: L_A S L_B, L_A S, S L_B and S (S = (L_A + L_B)⁻¹).
        let (la_s_lb, la_s, s_lb, s, model, rigid_local, hertz) = if mu[0] > tol {
            let s = sum.try_inverse().ok_or_else(|| ContactError::Singular { index, reason: singular_reason(self) })?;
            (l_a * s * l_b, l_a * s, s * l_b, s, ContactModel::Hertzian { kappa: mu }, vec![], Some(mu))
        } else if planar_finger {
            // Limit κ_A = ε → 0 with L_B = Σ μ_j e_j e_jᵀ: L_A S L_B → 0, L_A S → P_null, S L_B → P_range,
            // S → L_B⁺ − P_null/ε. The divergent part is rolling about Λe (e a null direction): rigid.
            let (mb, vb) = sym2_eigen(&l_b);
            let bscale = mb[0].abs().max(mb[1].abs());
            let mut p_null = Matrix2::zeros();
            let mut pinv = Matrix2::zeros();
            let mut rigid = Vec::new();
            let mut flat = 0;
            let mut concave = false;
            for j in 0..2 {
                let outer = vb[j] * vb[j].transpose();
                if mb[j].abs() <= CURVATURE_ZERO_TOL * bscale || bscale == 0.0 {
                    p_null += outer;
                    rigid.push(lambda() * vb[j]);
                    flat += 1;
                } else {
                    concave |= mb[j] > 0.0;
                    pinv += outer / mb[j];
                }
            }
            if flat == 0 {
                return Err(ContactError::NotSingleContact {
                    index,
                    reason: "a planar pad on a surface curved concavely in every direction touches along its edges, \
                             not at a point or line"
                        .into(),
                });
            }
            let p_range = Matrix2::identity() - p_null;
            let model = ContactModel::PlanarLimit { flat_directions: flat, concave };
            (Matrix2::zeros(), p_null, p_range, pinv, model, rigid, None)
        } else if mu[0] < -tol {
            return Err(ContactError::NotSingleContact { index, reason: indefinite_reason(self) });
        } else {
            return Err(ContactError::Singular { index, reason: singular_reason(self) });
        };

        // Compliance.
        let computed = match (hertz, &self.finger_material, &self.object_material) {
            (Some(kappa), Some(fm), Some(om)) => Some(compliance::hertz(kappa, f_n, fm, om)),
            _ => None,
        };
        let comp = compliance::with_overrides(computed, &self.stiffness).ok_or_else(|| {
            if hertz.is_none() {
                ContactError::NeedsStiffness {
                    index,
                    reason: "a planar pad makes a line contact, for which the Hertz point-contact model gives no \
                             stiffness: give stiffness.normal, .tangential and .torsional"
                        .into(),
                }
            } else {
                ContactError::NeedsStiffness {
                    index,
                    reason: "give finger_material and object_material, or all three stiffness values".into(),
                }
            }
        })?;

        let lam = lambda();
        let m_o = self.torsional_moment;
        let f_t = self.tangential_force;
        let mut k = Matrix6::zeros();
        place2(&mut k, 0, 0, &(la_s_lb * f_n + Matrix2::identity() * comp.k_t));
        place2(&mut k, 0, 3, &(-(la_s * lam) * f_n));
        place2(&mut k, 3, 0, &(la_s_lb * m_o - lam * s_lb * f_n));
        place2(&mut k, 3, 3, &(lam * s * lam * f_n - la_s * lam * m_o));
        k[(2, 2)] = comp.k_n;
        k[(5, 5)] = comp.k_theta;
        let nt = -(f_t.transpose() * la_s_lb);
        let nr = f_t.transpose() * la_s * lam;
        let st = f_t.transpose() * lam * s_lb;
        let sr = -(f_t.transpose() * lam * s * lam);
        for j in 0..2 {
            k[(2, j)] = nt[j];
            k[(2, 3 + j)] = nr[j];
            k[(5, j)] = st[j];
            k[(5, 3 + j)] = sr[j];
        }

        // The non-conservative part E (upper blocks; lower = −upperᵀ), which depends on F_t and M_o only.
        let mut e = Matrix6::zeros();
        let e_tn = la_s_lb * f_t;
        let e_tr = -(la_s_lb * m_o);
        let e_ts = -(la_s * lam * f_t);
        let e_nr = -(f_t.transpose() * s_lb.transpose() * lam);
        let e_rr = lam * (m_o * (1.0 - la_s.trace()));
        let e_rs = lam * s * lam * f_t;
        for i in 0..2 {
            e[(i, 2)] = e_tn[i];
            e[(i, 5)] = e_ts[i];
            e[(3 + i, 5)] = e_rs[i];
            e[(2, 3 + i)] = e_nr[i];
            for j in 0..2 {
                e[(i, 3 + j)] = e_tr[(i, j)];
                e[(3 + i, 3 + j)] = e_rr[(i, j)];
            }
        }
        for i in 0..6 {
            for j in 0..i {
                if !((3..5).contains(&i) && j >= 3) {
                    e[(i, j)] = -e[(j, i)];
                }
            }
        }

        let frame = self.finger_frame();
        let force = frame * Vector3::new(f_t.x, f_t.y, f_n);
        let moment = frame.column(2) * m_o;
        let rigid_rotations =
            rigid_local.iter().map(|e| (frame.column(0) * e.x + frame.column(1) * e.y).normalize()).collect();
        Ok(ContactStiffness {
            k_c: k,
            frame,
            position: self.position,
            compliance: comp,
            model,
            rigid_rotations,
            force,
            moment,
            e_c: e,
        })
    }
}

fn singular_reason(c: &Contact) -> String {
    if c.finger_curvatures == [0.0, 0.0] {
        "planar pad: L_A + L_B is singular".into()
    } else {
        format!(
            "L_A + L_B is singular: the fingertip conforms to the surface (finger curvatures {:?} 1/m against object \
             curvatures {:?} 1/m), a conforming contact, not a single Hertzian point",
            c.finger_curvatures, c.object_curvatures
        )
    }
}

fn indefinite_reason(c: &Contact) -> String {
    format!(
        "L_A + L_B is not negative definite: the fingertip is flatter than the concave surface it sits in (finger \
         curvatures {:?} 1/m, object curvatures {:?} 1/m), so it touches at two points, not one",
        c.finger_curvatures, c.object_curvatures
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn base_contact() -> Contact {
        Contact {
            position: Vector3::zeros(),
            object_normal: Vector3::z(),
            object_direction: Vector3::x(),
            object_curvatures: [25.0, 0.0],
            finger_curvatures: [100.0, 100.0],
            psi: 0.0,
            normal_force: 180.0,
            tangential_force: Vector2::zeros(),
            torsional_moment: 0.0,
            finger_material: None,
            object_material: None,
            stiffness: StiffnessOverride::full(1e7, 1e7, 1.0),
        }
    }

    #[test]
    fn finger_frame_is_right_handed_and_pushes_into_the_object() {
        for psi in [-1.0, 0.0, 0.3, 2.0] {
            let c = Contact { psi, ..base_contact() };
            let r = c.finger_frame();
            assert!((r.determinant() - 1.0).abs() < 1e-12);
            assert!((r.transpose() * r - Matrix3::identity()).norm() < 1e-12);
            assert!((r.column(2) + c.object_normal).norm() < 1e-12);
        }
    }

    #[test]
    fn r_psi_is_a_reflection() {
        let r = r_psi(0.7);
        assert!((r * r - Matrix2::identity()).norm() < 1e-15);
    }

    #[test]
    fn sanity_values_for_isotropic_contacts() {
        // Convex sphere on sphere: translational −F_n κAκB/(κA+κB), rolling F_n/(κA+κB).
        let c = Contact { object_curvatures: [40.0, 40.0], ..base_contact() };
        let k = c.stiffness(0).unwrap().k_c;
        let (ka, kb, f) = (100.0, 40.0, 180.0);
        assert!((k[(0, 0)] - (1e7 - f * ka * kb / (ka + kb))).abs() < 1e-6);
        assert!((k[(3, 3)] - f / (ka + kb)).abs() < 1e-12);
        // Concave: stabilising +F_n/(R − ρ_A).
        let c = Contact { object_curvatures: [-1.0 / 0.04, -1.0 / 0.04], ..base_contact() };
        let k = c.stiffness(0).unwrap().k_c;
        assert!((k[(0, 0)] - 1e7 - f / (0.04 - 0.01)).abs() < 1e-6);
    }

    #[test]
    fn antisymmetric_part_is_the_normal_force_cross_matrix() {
        let c = Contact { psi: 0.4, ..base_contact() };
        let k = c.stiffness(0).unwrap().k_c;
        let skew = k - k.transpose();
        // [[0, [f×]], [[f×], 0]] with f = F_n z: [f×] = F_n [[0,−1,0],[1,0,0],[0,0,0]].
        let mut expect = Matrix6::zeros();
        for (r, c0) in [(0, 3), (3, 0)] {
            expect[(r, c0 + 1)] = -180.0;
            expect[(r + 1, c0)] = 180.0;
        }
        assert!((skew - expect).norm() < 1e-9, "{skew}");
    }

    fn cross(v: &Vector3<f64>) -> Matrix3<f64> {
        Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
    }

    #[test]
    fn with_tangential_and_torsional_preloads_the_antisymmetric_part_is_c_plus_e() {
        // ism.md §2: K_c − K_cᵀ = C(f, m) + E, f = (F_t, F_n), m = M_o z, for anisotropic curvatures at several ψ,
        // convex and concave objects; E is zero without F_t and M_o and depends on neither F_n.
        for (psi, kb, ft, mo) in [
            (0.4, [25.0, 3.0], [12.0, -7.0], 0.35),
            (-1.1, [-20.0, 5.0], [-4.0, 9.0], -0.2),
            (0.0, [40.0, 40.0], [0.0, 15.0], 0.0),
            (2.3, [10.0, -2.0], [0.0, 0.0], 0.8),
        ] {
            let c = Contact {
                psi,
                object_curvatures: kb,
                finger_curvatures: [100.0, 60.0],
                tangential_force: Vector2::new(ft[0], ft[1]),
                torsional_moment: mo,
                ..base_contact()
            };
            let s = c.stiffness(0).unwrap();
            let f = Vector3::new(ft[0], ft[1], 180.0);
            let m = Vector3::new(0.0, 0.0, mo);
            let mut cfm = Matrix6::zeros();
            cfm.fixed_view_mut::<3, 3>(0, 3).copy_from(&cross(&f));
            cfm.fixed_view_mut::<3, 3>(3, 0).copy_from(&cross(&f));
            cfm.fixed_view_mut::<3, 3>(3, 3).copy_from(&cross(&m));
            let lhs = s.k_c - s.k_c.transpose();
            let scale = s.k_c.norm();
            assert!((lhs - cfm - s.e_c).norm() <= 1e-12 * scale, "ψ {psi}: {}", lhs - cfm - s.e_c);
            assert!((s.e_c + s.e_c.transpose()).norm() < 1e-12 * scale, "E is antisymmetric");
            if ft != [0.0, 0.0] {
                assert!(s.e_c.norm() > 1e-6, "F_t makes the follower law non-conservative");
            }
            let doubled = Contact { normal_force: 360.0, ..c.clone() }.stiffness(0).unwrap();
            assert!((doubled.e_c - s.e_c).norm() <= 1e-12 * scale, "E does not depend on F_n");
        }
        let plain = base_contact().stiffness(0).unwrap();
        assert_eq!(plain.e_c, Matrix6::zeros());
    }

    #[test]
    fn invalid_contacts_are_typed_errors() {
        let conforming = Contact { object_curvatures: [-100.0, 0.0], ..base_contact() };
        assert!(matches!(conforming.stiffness(3), Err(ContactError::Singular { index: 3, .. })));
        let two_point = Contact { object_curvatures: [-120.0, 0.0], ..base_contact() };
        assert!(matches!(two_point.stiffness(1), Err(ContactError::NotSingleContact { index: 1, .. })));
        let planar_no_stiffness = Contact {
            finger_curvatures: [0.0, 0.0],
            stiffness: StiffnessOverride::default(),
            finger_material: Some(Material::new("al", 70e9, 0.33)),
            object_material: Some(Material::new("al", 70e9, 0.33)),
            ..base_contact()
        };
        assert!(matches!(planar_no_stiffness.stiffness(0), Err(ContactError::NeedsStiffness { .. })));
    }

    #[test]
    fn planar_pad_on_a_cylinder_is_the_large_sphere_limit() {
        let planar = Contact { finger_curvatures: [0.0, 0.0], psi: 0.3, ..base_contact() };
        let st = planar.stiffness(0).unwrap();
        assert_eq!(st.model, ContactModel::PlanarLimit { flat_directions: 1, concave: false });
        assert_eq!(st.rigid_rotations.len(), 1);
        // Compare the finite entries with a very large sphere (the rigid rolling entry diverges like F_n/κ_A).
        let eps = 1e-7;
        let big = Contact { finger_curvatures: [eps, eps], ..planar.clone() };
        let kb = big.stiffness(0).unwrap().k_c;
        let kp = st.k_c;
        // Project out the rigid rolling direction (finger-frame rotation components).
        let e = st.frame.transpose() * st.rigid_rotations[0];
        let q = Vector2::new(-e.y, e.x); // the free rolling direction in the finger frame
        for (i, j) in [(0, 0), (0, 1), (1, 1), (2, 2), (5, 5)] {
            assert!((kb[(i, j)] - kp[(i, j)]).abs() < 1e-3, "({i},{j}) {} vs {}", kb[(i, j)], kp[(i, j)]);
        }
        let rr_b = Matrix2::new(kb[(3, 3)], kb[(3, 4)], kb[(4, 3)], kb[(4, 4)]);
        let rr_p = Matrix2::new(kp[(3, 3)], kp[(3, 4)], kp[(4, 3)], kp[(4, 4)]);
        assert!(((q.transpose() * rr_b * q)[0] - (q.transpose() * rr_p * q)[0]).abs() < 1e-3);
        // The large-sphere rolling stiffness about the rigid axis diverges.
        let ev = Vector2::new(e.x, e.y);
        assert!((ev.transpose() * rr_b * ev)[0] > 1e8);
    }
}
