//! The nozzle pinch (paper Fig. 2, ism.md §6): one finger on the convex outer wall, one on the concave inner wall,
//! pressing toward each other with equal force. This is what the grasp planner scores for every candidate.

use nalgebra::{Matrix3, Matrix6, Vector2, Vector3};
use serde::Serialize;

use super::compliance::{Material, StiffnessOverride};
use super::contact::Contact;
use super::ism::{self, Grasp, MassProperties, Metric, ScoreOptions, Stability};
use crate::error::{ContactError, ScoreError};
use crate::models::WallSite;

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
    let r =
        Matrix3::from_rows(&[site.circumferential.transpose(), site.generator.transpose(), site.normal.transpose()]);
    let body = body.transformed(&r, &(-(r * site.point)));
    let contacts = pinch_contacts(&Vector3::zeros(), &Vector3::x(), &Vector3::z(), p)?;
    Ok(Grasp { contacts: contacts.to_vec(), body, reference_point: Vector3::zeros(), gravity: Vector3::zeros() })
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

/// Scores many pinches on one target fast: the mass matrix about the COM is factored once, contacts are built in
/// the target frame, and the fixed-size eigen-solver gives the λ. Same λ as [`evaluate_pinch`] (the λ do not depend
/// on the reference point).
#[derive(Debug, Clone, Copy)]
pub struct PinchScorer {
    body: MassProperties,
    metric: Metric,
}

impl PinchScorer {
    /// For a body given in the target frame.
    pub fn new(body: &MassProperties) -> Result<Self, ScoreError> {
        body.validate().map_err(ScoreError::Mass)?;
        let metric = Metric::new(&body.spatial_matrix(&body.com))
            .ok_or_else(|| ScoreError::Mass("mass matrix not positive definite".into()))?;
        Ok(Self { body: *body, metric })
    }

    /// K_o about the COM (target axes) for the pinch at `site`. Planar pads are not handled here (their rigid
    /// modes need the constrained problem): use [`evaluate_pinch`].
    pub fn stiffness(&self, site: &WallSite, p: &PinchParams) -> Result<Matrix6<f64>, ScoreError> {
        let contacts = pinch_contacts(&site.point, &site.circumferential, &site.normal, p)?;
        let mut k = Matrix6::zeros();
        for (i, c) in contacts.iter().enumerate() {
            let s = c.stiffness(i)?;
            if !s.rigid_rotations.is_empty() {
                return Err(
                    ContactError::Singular { index: i, reason: "planar pad: use the full evaluation".into() }.into()
                );
            }
            ism::add_contact(&mut k, &s, &self.body.com);
        }
        Ok(k)
    }

    /// All six λ (s⁻²), ascending.
    pub fn eigenvalues(&self, site: &WallSite, p: &PinchParams) -> Result<[f64; 6], ScoreError> {
        Ok(self.metric.eigenvalues(&self.stiffness(site, p)?))
    }

    /// λ_min only (s⁻²).
    pub fn lambda_min(&self, site: &WallSite, p: &PinchParams) -> Result<f64, ScoreError> {
        Ok(self.metric.lambda_min(&self.stiffness(site, p)?))
    }

    /// Positive definiteness only (every λ > 0).
    pub fn is_stable(&self, site: &WallSite, p: &PinchParams) -> Result<bool, ScoreError> {
        Ok(Metric::is_stable(&self.stiffness(site, p)?))
    }
}
