//! Two-finger parallel grippers as data (`models/grippers/*.toml`): stroke, grip force, pad shape and material for
//! the stability model, and finger, pad and palm boxes for collision.
//!
//! Gripper frame (docs/report.md): origin at the TCP, midway between the pad contact points; z = approach (from the
//! gripper toward the target), y = closing direction (outer finger toward inner finger), x = y × z. The contact
//! sits at the middle of each pad, so each fingertip reaches `pad.length / 2` beyond the TCP along z.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::InputError;
use crate::score::{FingerShape, Fingertip, StiffnessOverride};

pub use crate::models::GRIPPERS;

/// The pad (fingertip) that touches the wall.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Pad {
    /// Shape for the stability model.
    pub shape: FingerShape,
    /// Size across the finger, gripper x (m).
    pub width: f64,
    /// Size along the approach, gripper z (m).
    pub length: f64,
    /// Material name (for the report).
    pub material: String,
    /// Stiffness overrides (required in full for planar pads).
    pub stiffness: StiffnessOverride,
}

/// A finger's body behind its pad (a box).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FingerBody {
    /// From the palm face to the fingertip, along the approach (m).
    pub length: f64,
    /// Gripper x (m).
    pub width: f64,
    /// Gripper y, behind the pad face (m).
    pub thickness: f64,
}

/// A parallel two-finger gripper.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Gripper {
    /// Display name.
    pub name: String,
    /// Largest opening between the pad faces (m).
    pub stroke: f64,
    /// Grip force range per finger (N).
    pub force_range: [f64; 2],
    /// Default grip force per finger (N).
    pub force: f64,
    /// Gap each side between pad face and wall on the approach (m); the pre-grasp opening is the wall thickness plus
    /// twice this.
    pub approach_clearance: f64,
    /// The pads.
    pub pad: Pad,
    /// The finger bodies.
    pub finger: FingerBody,
    /// Palm box size x, y, z (m), behind the palm face.
    pub palm: [f64; 3],
    #[serde(skip)]
    fingertip: Fingertip,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PadFile {
    shape: String,
    radius: Option<f64>,
    width: f64,
    length: f64,
    material: String,
    #[serde(default)]
    stiffness: StiffnessOverride,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PalmFile {
    size: [f64; 3],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct GripperFile {
    name: String,
    stroke: f64,
    force_range: [f64; 2],
    force: f64,
    approach_clearance: f64,
    pad: PadFile,
    finger: FingerBody,
    palm: PalmFile,
}

impl Gripper {
    /// Loads a shipped gripper (see [`GRIPPERS`]) or a gripper TOML file.
    pub fn load(name_or_path: &str) -> Result<Self, InputError> {
        crate::models::load_model(
            "gripper",
            "grippers",
            GRIPPERS,
            name_or_path,
            |n| n.trim().to_ascii_lowercase().replace(['_', ' '], "-"),
            Self::from_toml,
        )
    }

    /// Parses a gripper TOML (`path` names it in errors).
    pub fn from_toml(text: &str, path: &Path) -> Result<Self, InputError> {
        let f: GripperFile = toml::from_str(text).map_err(|e| InputError::invalid(path, e.to_string()))?;
        let bad = |m: String| InputError::invalid(path, m);
        let pos = |v: f64, name: &str| {
            if v.is_finite() && v > 0.0 { Ok(v) } else { Err(bad(format!("{name} must be positive, got {v}"))) }
        };
        pos(f.stroke, "stroke (m)")?;
        pos(f.force, "force (N)")?;
        pos(f.pad.width, "pad.width (m)")?;
        pos(f.pad.length, "pad.length (m)")?;
        pos(f.finger.length, "finger.length (m)")?;
        pos(f.finger.width, "finger.width (m)")?;
        pos(f.finger.thickness, "finger.thickness (m)")?;
        for (i, s) in f.palm.size.iter().enumerate() {
            pos(*s, &format!("palm.size[{i}] (m)"))?;
        }
        if !(f.approach_clearance.is_finite() && f.approach_clearance >= 0.0) {
            return Err(bad("approach_clearance must be >= 0 (m)".into()));
        }
        let [lo, hi] = f.force_range;
        if !(lo.is_finite() && hi.is_finite() && 0.0 < lo && lo <= f.force && f.force <= hi) {
            return Err(bad(format!("force {} N must lie in force_range [{lo}, {hi}] N with 0 < min", f.force)));
        }
        if f.pad.length > f.finger.length {
            return Err(bad("pad.length must not exceed finger.length".into()));
        }
        let shape = match (f.pad.shape.as_str(), f.pad.radius) {
            ("sphere", Some(r)) => FingerShape::Sphere { radius: pos(r, "pad.radius (m)")? },
            ("sphere", None) => return Err(bad("pad.shape = \"sphere\" needs pad.radius (m)".into())),
            ("planar", None) => FingerShape::Planar,
            ("planar", Some(_)) => return Err(bad("pad.radius applies to spherical pads only".into())),
            (s, _) => return Err(bad(format!("pad.shape: expected \"sphere\" or \"planar\", got \"{s}\""))),
        };
        let s = f.pad.stiffness;
        if shape == FingerShape::Planar && (s.normal.is_none() || s.tangential.is_none() || s.torsional.is_none()) {
            return Err(bad(
                "planar pads need pad.stiffness = { normal, tangential, torsional } (N/m, N/m, N·m/rad): \
                 Hertz theory has no contact size for a flat pad"
                    .into(),
            ));
        }
        let material = crate::models::material(&f.pad.material).map_err(|e| bad(format!("pad.material: {e}")))?;
        Ok(Self {
            name: f.name,
            stroke: f.stroke,
            force_range: f.force_range,
            force: f.force,
            approach_clearance: f.approach_clearance,
            pad: Pad {
                shape,
                width: f.pad.width,
                length: f.pad.length,
                material: material.name.unwrap_or("custom").to_string(),
                stiffness: s,
            },
            finger: f.finger,
            palm: f.palm.size,
            fingertip: Fingertip { shape, material, stiffness: s },
        })
    }

    /// The fingertip for the stability model.
    pub fn fingertip(&self) -> Fingertip {
        self.fingertip.clone()
    }

    /// Opening between the pad faces before closing on a wall of thickness `wall` (m), or `None` when the stroke
    /// is too short.
    pub fn pregrasp_opening(&self, wall: f64) -> Option<f64> {
        let o = wall + 2.0 * self.approach_clearance;
        if o <= self.stroke {
            Some(o)
        } else if wall + 0.002 <= self.stroke {
            Some(self.stroke)
        } else {
            None
        }
    }

    /// Deepest contact below the exit plane that keeps the palm face `clearance` (m) above the rim when the
    /// approach runs along the wall: the finger length less the pad's half-length beyond the contact.
    pub fn max_insertion(&self, clearance: f64) -> f64 {
        self.finger.length - 0.5 * self.pad.length - clearance
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn every_shipped_gripper_has_a_friction_coefficient_on_every_shipped_wall() {
        // The pull resistance needs μ for each pad material against each target's wall (friction.toml).
        for (g, _) in super::GRIPPERS {
            let pad = super::Gripper::load(g).unwrap().pad.material;
            for (t, _) in crate::models::TARGETS {
                let wall = crate::models::target(t).unwrap().nozzle.material.name.unwrap();
                let mu = crate::models::friction(&pad, wall).unwrap();
                assert!(mu > 0.0 && mu < 3.0, "{g} on {t}: μ {mu}");
                assert_eq!(crate::models::friction(wall, &pad).unwrap(), mu, "either order");
            }
        }
        assert_eq!(crate::models::friction("aluminium", "al").unwrap(), 1.6, "the paper's value, aliases too");
        assert!(crate::models::friction("pla", "pla").is_err(), "an unlisted pair is an error, not a guess");
    }

    use super::*;

    #[test]
    fn every_shipped_gripper_loads() {
        for (name, _) in GRIPPERS {
            let g = Gripper::load(name).unwrap();
            assert!(g.pregrasp_opening(0.002).is_some(), "{name}");
            assert!(g.max_insertion(0.005) > 0.0, "{name}");
        }
        let g = Gripper::load("robotiq-2f85").unwrap();
        assert_eq!((g.stroke, g.force_range[1]), (0.085, 235.0));
        assert_eq!(g.pad.shape, FingerShape::Planar);
        let s = Gripper::load("Robotiq_2F85-sphere10").unwrap();
        assert_eq!(s.pad.shape, FingerShape::Sphere { radius: 0.010 });
        assert_eq!(Gripper::load("onrobot-rg2").unwrap().stroke, 0.110);
    }

    #[test]
    fn malformed_grippers_name_the_problem() {
        let p = Path::new("g.toml");
        let base = GRIPPERS[0].1;
        let e = Gripper::from_toml(&base.replace("stiffness = {", "#"), p).unwrap_err().to_string();
        assert!(e.contains("g.toml") && e.contains("planar pads need"), "{e}");
        let e = Gripper::from_toml(&base.replace("force = 150.0", "force = 300.0"), p).unwrap_err().to_string();
        assert!(e.contains("force_range"), "{e}");
        let e = Gripper::from_toml(&base.replace("shape = \"planar\"", "shape = \"cube\""), p).unwrap_err().to_string();
        assert!(e.contains("pad.shape"), "{e}");
        assert!(matches!(Gripper::load("schunk-egp"), Err(InputError::UnknownModel { .. })));
    }
}
