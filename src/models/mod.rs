//! The world as data: materials and targets from `models/`. The shipped files are embedded in the binary, so
//! names like `star24c` and `aluminium` work from any directory; a path to a file of the same form works too.

pub mod target;

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::OnceLock;

use serde::Deserialize;

use crate::error::InputError;
use crate::score::Material;

pub use crate::score::WallSite;
pub use target::{NozzleProfile, Target};

const MATERIALS_TOML: &str = include_str!("../../models/materials/materials.toml");

// Every shipped model file is embedded here, and only here: (name, file content). Each kind's type parses its own
// (`Target::from_toml`, `Gripper`, `Robot`, `Setup`) through [`load_model`].

/// The shipped robots.
pub const ROBOTS: &[(&str, &str)] =
    &[("ur5", include_str!("../../models/robots/ur5.toml")), ("ur10", include_str!("../../models/robots/ur10.toml"))];

/// The shipped grippers.
pub const GRIPPERS: &[(&str, &str)] = &[
    ("robotiq-2f85", include_str!("../../models/grippers/robotiq-2f85.toml")),
    ("robotiq-2f85-sphere8", include_str!("../../models/grippers/robotiq-2f85-sphere8.toml")),
    ("robotiq-2f85-sphere10", include_str!("../../models/grippers/robotiq-2f85-sphere10.toml")),
    ("robotiq-2f85-sphere12", include_str!("../../models/grippers/robotiq-2f85-sphere12.toml")),
    ("onrobot-rg2", include_str!("../../models/grippers/onrobot-rg2.toml")),
];

/// The shipped setups.
pub const SETUPS: &[(&str, &str)] = &[("testbed", include_str!("../../models/setups/testbed.toml"))];

/// The shipped target files.
pub const TARGETS: &[(&str, &str)] = &[
    ("star13b", include_str!("../../models/targets/star13b.toml")),
    ("star24c", include_str!("../../models/targets/star24c.toml")),
    ("star48b", include_str!("../../models/targets/star48b.toml")),
];

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct MaterialEntry {
    #[allow(dead_code)]
    description: String,
    #[serde(default)]
    aliases: Vec<String>,
    youngs_modulus: f64,
    poisson_ratio: f64,
}

fn normalise(name: &str) -> String {
    name.trim().to_ascii_lowercase().replace(['_', ' '], "-")
}

fn material_table() -> &'static BTreeMap<String, MaterialEntry> {
    static TABLE: OnceLock<BTreeMap<String, MaterialEntry>> = OnceLock::new();
    TABLE.get_or_init(|| {
        toml::from_str(MATERIALS_TOML).expect("models/materials/materials.toml is valid (checked by tests)")
    })
}

/// The model key of a target's display name, as [`target`] takes it ("STAR-48B (long nozzle)" → `star48b`).
pub fn target_key(name: &str) -> String {
    name.split_whitespace().next().unwrap_or(name).to_ascii_lowercase().replace('-', "")
}

/// Looks up a shipped material by name or alias (case-insensitive).
pub fn material(name: &str) -> Result<Material, InputError> {
    let table = material_table();
    let want = normalise(name);
    for (key, e) in table {
        if normalise(key) == want || e.aliases.iter().any(|a| normalise(a) == want) {
            return Ok(Material::new(key.as_str(), e.youngs_modulus, e.poisson_ratio));
        }
    }
    Err(InputError::UnknownModel {
        kind: "material",
        name: name.to_string(),
        known: table.keys().cloned().collect::<Vec<_>>().join(", "),
    })
}

const FRICTION_TOML: &str = include_str!("../../models/materials/friction.toml");

/// The friction coefficient μ of two shipped materials in contact (`models/materials/friction.toml`, either
/// order, names or aliases).
pub fn friction(a: &str, b: &str) -> Result<f64, InputError> {
    static TABLE: OnceLock<BTreeMap<String, f64>> = OnceLock::new();
    let table = TABLE.get_or_init(|| {
        toml::from_str(FRICTION_TOML).expect("models/materials/friction.toml is valid (checked by tests)")
    });
    let key = |m: &str| -> Result<String, InputError> { Ok(normalise(material(m)?.name.unwrap_or(m))) };
    let (a, b) = (key(a)?, key(b)?);
    table
        .iter()
        .find(|(k, _)| {
            k.split_once('/').is_some_and(|(x, y)| {
                (normalise(x) == a && normalise(y) == b) || (normalise(x) == b && normalise(y) == a)
            })
        })
        .map(|(_, &mu)| mu)
        .ok_or_else(|| InputError::UnknownModel {
            kind: "friction pair",
            name: format!("{a}/{b}"),
            known: table.keys().cloned().collect::<Vec<_>>().join(", "),
        })
}

/// Names of the shipped materials.
pub fn material_names() -> Vec<&'static str> {
    material_table().keys().map(String::as_str).collect()
}

/// Loads a model of `kind` (its shipped files in `models/{dir}/`) by shipped name — compared after `key` has
/// normalised it — or from a TOML file path, parsing with `parse(text, path)`. Unknown names list the shipped ones.
pub fn load_model<T>(
    kind: &'static str,
    dir: &str,
    shipped: &[(&str, &str)],
    name_or_path: &str,
    key: impl Fn(&str) -> String,
    parse: impl Fn(&str, &Path) -> Result<T, InputError>,
) -> Result<T, InputError> {
    let k = key(name_or_path);
    if let Some((n, text)) = shipped.iter().find(|(n, _)| *n == k) {
        return parse(text, Path::new(&format!("models/{dir}/{n}.toml")));
    }
    let path = Path::new(name_or_path);
    if path.exists() || name_or_path.ends_with(".toml") {
        let text = std::fs::read_to_string(path).map_err(|source| InputError::Io { path: path.into(), source })?;
        return parse(&text, path);
    }
    Err(InputError::UnknownModel {
        kind,
        name: name_or_path.to_string(),
        known: format!(
            "{} (or a path to a {kind} .toml file)",
            shipped.iter().map(|t| t.0).collect::<Vec<_>>().join(", ")
        ),
    })
}

/// Loads a target by shipped name (`star13b`, `star24c`, `star48b`, case-insensitive, dashes ignored) or from a
/// TOML file path.
pub fn target(name_or_path: &str) -> Result<Target, InputError> {
    load_model("target", "targets", TARGETS, name_or_path, |n| normalise(n).replace('-', ""), Target::from_toml)
}

/// The grasp defaults wherever neither a setup nor a flag gives its own (one place for the candidates, the
/// collision check's approach and setups without a `[grasp]` section).
pub mod defaults {
    /// Gripper yaw range ψ (deg): the paper's ±30° about the nominal ψ = 0.
    pub const PSI_RANGE_DEG: [f64; 2] = [-30.0, 30.0];
    /// Pre-grasp offset back along the approach (m): the paper's 0.3 m.
    pub const PREGRASP_OFFSET_M: f64 = 0.3;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn materials_resolve_by_name_and_alias() {
        let al = material("Aluminum").unwrap();
        assert_eq!((al.youngs_modulus, al.poisson_ratio), (68.9e9, 0.33));
        assert_eq!(material("ti-6al-4v").unwrap().name, Some("titanium"));
        assert!(material("unobtainium").unwrap_err().to_string().contains("aluminium"));
        assert_eq!(material_names().len(), 4);
    }

    #[test]
    fn every_shipped_target_loads() {
        for (name, _) in TARGETS {
            let t = target(name).unwrap();
            t.mass.validate().unwrap();
        }
        assert!(target("STAR-24C").is_ok());
        assert!(matches!(target("star99"), Err(InputError::UnknownModel { .. })));
    }
}
