//! The N-contact JSON input of `score --contacts` (schema in README.md).

use std::path::Path;

use nalgebra::{Matrix3, Vector2, Vector3};
use serde::Deserialize;

use crate::error::{ContactError, InputError, ScoreError};
use crate::models;
use crate::score::{Contact, Grasp, MassProperties, Material, StiffnessOverride};

/// A material by shipped name, or by its constants.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum MaterialSpec {
    /// A name from `models/materials/materials.toml`.
    Name(String),
    /// Explicit constants.
    Constants {
        /// Young's modulus (Pa).
        youngs_modulus: f64,
        /// Poisson's ratio.
        poisson_ratio: f64,
    },
}

impl MaterialSpec {
    fn resolve(&self) -> Result<Material, InputError> {
        match self {
            Self::Name(n) => models::material(n),
            Self::Constants { youngs_modulus, poisson_ratio } => {
                Ok(Material { name: None, youngs_modulus: *youngs_modulus, poisson_ratio: *poisson_ratio })
            }
        }
    }
}

/// The target's mass properties.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TargetSpec {
    /// Mass (kg).
    pub mass: f64,
    /// Centre of mass (m, world).
    pub com: [f64; 3],
    /// Inertia about the COM, world axes (kg·m²).
    pub inertia: [[f64; 3]; 3],
}

/// One contact of the file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactSpec {
    /// Contact point (m, world).
    pub position: [f64; 3],
    /// The object's outward normal z_B (normalised on reading).
    pub object_normal: [f64; 3],
    /// The object's first principal direction x_B, ⟂ the normal (normalised on reading).
    pub object_direction: [f64; 3],
    /// Object principal curvatures (1/m), + convex.
    pub object_curvatures: [f64; 2],
    /// Finger principal curvatures (1/m); [0, 0] is a planar pad.
    pub finger_curvatures: [f64; 2],
    /// ψ (rad).
    #[serde(default)]
    pub psi: f64,
    /// Normal force F_n (N).
    pub normal_force: f64,
    /// Tangential preload F_t (N) in the finger frame.
    #[serde(default)]
    pub tangential_force: [f64; 2],
    /// Torsional preload M_o (N·m).
    #[serde(default)]
    pub torsional_moment: f64,
    /// Fingertip material.
    pub finger_material: Option<MaterialSpec>,
    /// Object material.
    pub object_material: Option<MaterialSpec>,
    /// Stiffness overrides.
    #[serde(default)]
    pub stiffness: StiffnessOverride,
}

/// The whole file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactsFile {
    /// Reference point O_w (m, world); default the origin.
    #[serde(default)]
    pub reference_point: [f64; 3],
    /// Target mass properties.
    pub target: TargetSpec,
    /// Gravity (m/s², world); default zero (orbit).
    #[serde(default)]
    pub gravity: [f64; 3],
    /// The contacts.
    pub contacts: Vec<ContactSpec>,
}

fn unit(v: [f64; 3], field: &str, i: usize) -> Result<Vector3<f64>, String> {
    let v = Vector3::from(v);
    let n = v.norm();
    if !(n.is_finite() && n > 1e-12) {
        return Err(format!("contacts[{i}].{field}: must be a non-zero finite vector"));
    }
    Ok(v / n)
}

impl ContactsFile {
    /// Parses JSON text; errors name the JSON path of the offending field.
    pub fn parse(text: &str) -> Result<Self, crate::error::FormatError> {
        Self::parse_message(text).map_err(crate::error::FormatError)
    }

    fn parse_message(text: &str) -> Result<Self, String> {
        let de = &mut serde_json::Deserializer::from_str(text);
        serde_path_to_error::deserialize(de).map_err(|e| {
            let path = e.path().to_string();
            if path == "." { e.into_inner().to_string() } else { format!("{path}: {}", e.into_inner()) }
        })
    }

    /// Reads and parses a file.
    pub fn read(path: &Path) -> Result<Self, InputError> {
        let text = std::fs::read_to_string(path).map_err(|source| InputError::Io { path: path.into(), source })?;
        Self::parse(&text).map_err(|m| InputError::invalid(path, m))
    }

    /// The grasp this file describes (`path` names it in errors).
    pub fn to_grasp(&self, path: &Path) -> Result<Grasp, InputError> {
        let bad = |m: String| InputError::invalid(path, m);
        let t = &self.target;
        let body = MassProperties {
            mass: t.mass,
            com: Vector3::from(t.com),
            inertia: Matrix3::from_fn(|r, c| t.inertia[r][c]),
        };
        body.validate().map_err(|e| bad(format!("target: {e}")))?;
        let mut contacts = Vec::with_capacity(self.contacts.len());
        for (i, c) in self.contacts.iter().enumerate() {
            let material = |m: &Option<MaterialSpec>, f: &str| -> Result<Option<Material>, InputError> {
                m.as_ref().map(|m| m.resolve().map_err(|e| bad(format!("contacts[{i}].{f}: {e}")))).transpose()
            };
            contacts.push(Contact {
                position: Vector3::from(c.position),
                object_normal: unit(c.object_normal, "object_normal", i).map_err(bad)?,
                object_direction: unit(c.object_direction, "object_direction", i).map_err(bad)?,
                object_curvatures: c.object_curvatures,
                finger_curvatures: c.finger_curvatures,
                psi: c.psi,
                normal_force: c.normal_force,
                tangential_force: Vector2::from(c.tangential_force),
                torsional_moment: c.torsional_moment,
                finger_material: material(&c.finger_material, "finger_material")?,
                object_material: material(&c.object_material, "object_material")?,
                stiffness: c.stiffness,
            });
        }
        if contacts.is_empty() {
            return Err(bad("contacts: at least one contact is needed".into()));
        }
        Ok(Grasp {
            contacts,
            body,
            reference_point: Vector3::from(self.reference_point),
            gravity: Vector3::from(self.gravity),
        })
    }
}

/// Puts the file's name and the JSON path (`contacts[i].field`) on a scoring error.
pub fn describe_score_error(path: &Path, e: &ScoreError) -> InputError {
    let msg = match e {
        ScoreError::Contact(ContactError::Invalid { index, field, reason }) => {
            format!("contacts[{index}].{field}: {reason}")
        }
        ScoreError::Contact(c) => format!("contacts[{}]: {c}", contact_index(c)),
        other => other.to_string(),
    };
    InputError::invalid(path, msg)
}

fn contact_index(e: &ContactError) -> usize {
    match e {
        ContactError::Singular { index, .. }
        | ContactError::NotSingleContact { index, .. }
        | ContactError::NeedsStiffness { index, .. }
        | ContactError::Invalid { index, .. } => *index,
    }
}
